"""``python -m vbisi.cli``: the ``vbisi`` command."""

import sys

from vbisi.cli import main

if __name__ == "__main__":
    sys.exit(main())
