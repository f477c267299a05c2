"""Benchmark of the VBISI objective and its workflows: ``python benchmarks/bench_objective.py``.

A thin script around :mod:`vbisi.experiments.bench` (also ``vbisi bench``); see there for what is measured.
Options: ``--repeats N``, ``--quick``, ``--cold``, ``--batch K``.
"""

from __future__ import annotations

import sys

from vbisi.cli.commands import bench_main as main

if __name__ == "__main__":
    sys.exit(main())
