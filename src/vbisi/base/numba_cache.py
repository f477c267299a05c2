"""Whether numba's on-disk cache holds the kernels of some modules (cheap; no compilation).

The kernels are compiled with ``cache=True``: once per installation (into the package's
``__pycache__``, or numba's user-wide cache when that is not writable, or
``NUMBA_CACHE_DIR``), then loaded from disk. :func:`cache_is_cold` lets the command line say
"compiling (first run only)" before the first, slow run. :func:`ensure_writable_cache` (called
by every module with cached kernels before it defines them) points numba at a temporary folder
when neither of its own places is writable: a read-only install run by a user without a
writable home, where numba's ``cache=True`` would otherwise fail at import.
"""

from __future__ import annotations

import glob
import hashlib
import importlib
import os
import sys
import tempfile
from collections.abc import Iterable

__all__ = ["cache_is_cold", "drop_stale_kernels", "ensure_writable_cache"]

_checked: list[str | None] = []


def _writable(folder: str) -> bool:
    """numba's own test of a cache folder: create it, then a temporary file in it."""
    try:
        os.makedirs(folder, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def ensure_writable_cache(package_cache: str | None = None, user_cache: str | None = None) -> str | None:
    """Give numba a writable cache folder when neither of its own choices is writable.

    numba caches a kernel in the ``__pycache__`` beside its source file, else in the user-wide
    cache folder (``~/.cache/numba`` on Linux), else nowhere: ``cache=True`` then raises
    ``RuntimeError`` when the kernel is defined. With both unwritable (and no
    ``NUMBA_CACHE_DIR``), this sets numba's cache folder to ``<tmp>/vbisi-numba-cache-<uid>``.
    The check runs once per process (its answer is remembered) unless folders are given.

    Parameters
    ----------
    package_cache, user_cache : str, optional
        The two folders to test; default the package's ``__pycache__`` and numba's user-wide
        cache folder.

    Returns
    -------
    str or None
        The folder set, or None when numba's own choice (or ``NUMBA_CACHE_DIR``) serves.
    """
    explicit = package_cache is not None or user_cache is not None
    if _checked and not explicit:
        return _checked[0]
    from numba.core import config

    found: str | None = None
    if not config.CACHE_DIR:
        if package_cache is None:
            package_cache = os.path.join(os.path.dirname(os.path.abspath(__file__)), "__pycache__")
        if user_cache is None:
            from numba.misc.appdirs import AppDirs

            user_cache = AppDirs(appname="numba", appauthor=False).user_cache_dir
        if not _writable(package_cache) and not _writable(user_cache):
            uid = os.getuid() if hasattr(os, "getuid") else "user"
            found = os.path.join(tempfile.gettempdir(), f"vbisi-numba-cache-{uid}")
            os.makedirs(found, exist_ok=True)
            config.CACHE_DIR = found
    if not explicit:
        _checked.append(found)
    return found


def drop_stale_kernels(module_file: str, depends_on: Iterable[str], folder: str | None = None) -> bool:
    """Remove numba's cached kernels of ``module_file`` when a module they call has changed.

    numba keys a cached kernel on its own source file only: a kernel that calls a compiled
    function of another module (``fast.py`` calling ``newmark.modal_coefficients``) keeps the
    old machine code after that module alone is edited (an editable install), and gives results
    of the old function. A stamp of the other modules' contents beside the cache
    (``<stem>.deps-<python>.sha256``) tells when to drop them. Only the package's own
    ``__pycache__`` is looked at (where an editable install caches); an unwritable one is left.

    Parameters
    ----------
    module_file : str
        The ``__file__`` of the module whose kernels call into the others.
    depends_on : iterable of str
        The source files of the modules whose compiled functions those kernels call.
    folder : str, optional
        The cache folder (default: ``__pycache__`` beside ``module_file``).

    Returns
    -------
    bool
        Whether cached kernels were removed.
    """
    folder = folder or os.path.join(os.path.dirname(os.path.abspath(module_file)), "__pycache__")
    stem = os.path.splitext(os.path.basename(module_file))[0]
    digest = hashlib.sha256()
    for path in depends_on:
        try:
            with open(path, "rb") as fh:
                digest.update(fh.read())
        except OSError:
            return False
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    stamp = os.path.join(folder, f"{stem}.deps-{tag}.sha256")
    try:
        with open(stamp, encoding="ascii") as fh:
            if fh.read().strip() == digest.hexdigest():
                return False
    except OSError:
        pass
    removed = False
    try:
        os.makedirs(folder, exist_ok=True)
        for path in glob.glob(os.path.join(glob.escape(folder), f"{stem}.*.nb[ic]")):
            os.remove(path)
            removed = True
        tmp = f"{stamp}.{os.getpid()}.tmp"  # whole or absent for a process reading it meanwhile
        with open(tmp, "w", encoding="ascii") as fh:
            fh.write(digest.hexdigest())
        os.replace(tmp, stamp)
    except OSError:  # a read-only install: its cache is as installed
        return removed
    return removed


def _index_paths(module, names: Iterable[str] | None = None) -> list[str]:
    from numba.core.registry import CPUDispatcher

    paths = []
    values = vars(module).values() if names is None else [getattr(module, n) for n in names]
    for value in values:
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
        Module names, e.g. ``("vbisi.model.integration", "vbisi.inverse.compiled")`` (every cached kernel
        of the
        module), or ``"module:kernel"`` for one kernel (``"vbisi.inverse.compiled:_residual_one"``): a run
        compiles only the kernels it calls, so name those (a module's kernels that this run
        never calls would read "cold" forever). They are imported.
    """
    try:
        for entry in modules:
            name, _, kernel = entry.partition(":")
            names = [kernel] if kernel else None
            for path in _index_paths(importlib.import_module(name), names):
                if not os.path.exists(path):
                    return True
    except Exception:  # a numba without these internals: say nothing rather than fail
        return False
    return False
