"""Whether numba's on-disk cache holds the kernels of some modules (cheap; no compilation).

The kernels are compiled with ``cache=True``: once per installation (into the package's
``__pycache__``, or numba's user-wide cache when that is not writable, or
``NUMBA_CACHE_DIR``), then loaded from disk. :func:`cache_is_cold` lets the command line say
"compiling (first run only)" before the first, slow run.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Iterable

__all__ = ["cache_is_cold"]


def _index_paths(module) -> list[str]:
    from numba.core.registry import CPUDispatcher

    paths = []
    for value in vars(module).values():
        if (
            isinstance(value, CPUDispatcher)
            and value._cache is not None
            and getattr(value.py_func, "__module__", None) == module.__name__
            and value.targetoptions.get("inline", "never") != "always"  # inlined: never cached alone
        ):
            impl = getattr(value._cache, "_cache_file", None)
            path = getattr(impl, "_index_path", None) or getattr(value._cache, "_index_path", None)
            if path:
                paths.append(path)
    return paths


def cache_is_cold(modules: Iterable[str]) -> bool:
    """True when a cached kernel of any of ``modules`` (dotted names) has no index on disk.

    Parameters
    ----------
    modules : iterable of str
        Module names, e.g. ``("vbisi.newmark", "vbisi.fast")``; they are imported.
    """
    try:
        for name in modules:
            for path in _index_paths(importlib.import_module(name)):
                if not os.path.exists(path):
                    return True
    except Exception:  # a numba without these internals: say nothing rather than fail
        return False
    return False
