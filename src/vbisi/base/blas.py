"""Run small dense linear algebra on one BLAS thread.

vbisi's matrices are small (a 4-DOF vehicle, a beam of tens of DOFs), where a threaded BLAS
only adds synchronisation: on a busy 2-core machine ``eigh`` of an 80x80 beam took ~20 ms
threaded against ~2 ms on one thread. The hot entry points are wrapped with
:func:`single_threaded`, which limits BLAS (via threadpoolctl) for the duration of the call and is
cheap to re-enter.

Where the environment already pins NumPy's and SciPy's BLAS to one thread (e.g.
``OPENBLAS_NUM_THREADS=1`` or ``OMP_NUM_THREADS=1``, read by the library when it loads), there
is nothing to limit: the wrapper then calls the function
as it is and never builds threadpoolctl's controller, whose first construction scans every
loaded shared library (~130 in a vbisi process, ~15-20 ms: as long as a whole simulation of the
paper's crossing). The environment is read once, at the first wrapped call.
"""

from __future__ import annotations

import functools
import os
import threading
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_state = threading.local()
_controller = None

THREAD_VARIABLES: dict[str, tuple[str, ...]] = {
    "openblas": ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS"),
    "mkl": ("MKL_NUM_THREADS", "OMP_NUM_THREADS"),
    "blis": ("BLIS_NUM_THREADS", "OMP_NUM_THREADS"),
    "accelerate": ("VECLIB_MAXIMUM_THREADS",),
}
"""The environment variables each BLAS family reads for its thread count, most specific first."""


def pin_one_thread(environ: dict[str, str], modules: Mapping[str, Any] | None = None) -> bool:
    """Give every BLAS family one thread through ``environ`` before NumPy loads, unless the
    user set a thread count.

    Sets each family's most specific variable of :data:`THREAD_VARIABLES` to ``1`` (so that
    :func:`pinned_by_environment` holds and :func:`single_threaded` need not scan libraries),
    only where NumPy is not imported yet (the variables are read when its BLAS loads) and none
    of the variables is set (``modules``: the process's imported modules, default
    ``sys.modules``). Returns whether it did.
    """
    import sys

    loaded = sys.modules if modules is None else modules
    names = {v for variables in THREAD_VARIABLES.values() for v in variables}
    if "numpy" in loaded or any(k in environ for k in names):
        return False
    for variables in THREAD_VARIABLES.values():
        environ[variables[0]] = "1"
    return True


def blas_family(name: str) -> str | None:
    """The family of a BLAS build name as NumPy's and SciPy's ``show_config`` report it.

    ``"scipy-openblas"``, ``"openblas64"`` -> ``"openblas"``; ``"mkl-sdl"`` -> ``"mkl"``; an
    unknown name (FlexiBLAS, whose backend may change at run time, included) -> None.
    """
    name = name.lower()
    if "flexiblas" in name:
        return None
    for family in THREAD_VARIABLES:
        if family in name:
            return family
    return None


def pinned_by_environment(families: list[str | None], environ: Mapping[str, str]) -> bool:
    """Whether ``environ`` pins every BLAS of ``families`` to one thread.

    Conservative: for each family at least one of its variables (:data:`THREAD_VARIABLES`) is
    set and every one that is set reads ``1``; an unknown family (None) is never pinned.
    """
    if not families:
        return False
    for family in families:
        if family is None:
            return False
        values = [environ[k].strip() for k in THREAD_VARIABLES[family] if k in environ]
        if not values or any(v != "1" for v in values):
            return False
    return True


def _loaded_blas_families() -> list[str | None]:
    """The BLAS families NumPy and SciPy were built against (their ``show_config`` dicts)."""
    import numpy

    configs = [numpy.show_config(mode="dicts")]
    try:
        import scipy

        configs.append(scipy.show_config(mode="dicts"))
    except ImportError:  # pragma: no cover - scipy is a dependency
        pass
    try:
        return [blas_family(str(c["Build Dependencies"]["blas"]["name"])) for c in configs]
    except (KeyError, TypeError):
        return [None]


@functools.cache
def limiting_needed() -> bool:
    """Whether :func:`single_threaded` must limit BLAS in this process (decided once).

    False where the environment pins NumPy's and SciPy's BLAS to one thread
    (:func:`pinned_by_environment`); True otherwise.
    """
    return not pinned_by_environment(_loaded_blas_families(), os.environ)


def _get_controller():
    global _controller
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller


def single_threaded(func: F) -> F:
    """Decorator: call ``func`` with BLAS limited to one thread (re-entrant, per thread).

    Where BLAS cannot run threaded anyway (:func:`limiting_needed` is false) ``func`` is called
    as it is.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        depth = getattr(_state, "depth", 0)
        if depth or not limiting_needed():
            return func(*args, **kwargs)
        _state.depth = 1
        try:
            with _get_controller().limit(limits=1, user_api="blas"):
                return func(*args, **kwargs)
        finally:
            _state.depth = 0

    return wrapper  # type: ignore[return-value]
