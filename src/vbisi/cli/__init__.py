"""The ``vbisi`` command (:func:`main`); its subcommands' parsers and handlers."""

from vbisi.cli.commands import main

__all__ = ["main"]
