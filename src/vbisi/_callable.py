"""Make a submodule callable, forwarding to a function of :mod:`vbisi.api` (import on call).

``vbisi.simulate`` and ``vbisi.identify`` are both submodules (the core simulator and
optimizer) and the package's two workflow functions: the submodule's class is swapped for one
with ``__call__``, so ``vbisi.simulate(scenario)`` calls :func:`vbisi.api.simulate` while
``vbisi.simulate.simulate`` and ``from vbisi.simulate import simulate`` keep their meaning.
"""

from __future__ import annotations

import importlib
import sys
import types


def make_callable(module_name: str, api_name: str) -> None:
    """Let ``sys.modules[module_name](...)`` call ``vbisi.api.<api_name>(...)``."""
    module = sys.modules[module_name]

    class _CallableModule(types.ModuleType):
        def __call__(self, *args, **kwargs):
            return getattr(importlib.import_module("vbisi.api"), api_name)(*args, **kwargs)

    _CallableModule.__call__.__doc__ = f"Call :func:`vbisi.api.{api_name}` (see its docstring)."
    module.__class__ = _CallableModule
