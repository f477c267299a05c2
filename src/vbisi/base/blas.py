"""Run small dense linear algebra on one BLAS thread.

vbisi's matrices are small (a 4-DOF vehicle, a beam of tens of DOFs), where a threaded BLAS
only adds synchronisation: on a busy 2-core machine ``eigh`` of an 80x80 beam took ~20 ms
threaded against ~2 ms on one thread. The hot entry points are wrapped with
:func:`single_threaded`, which limits BLAS (via threadpoolctl) for the duration of the call and is
cheap to re-enter.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_state = threading.local()
_controller = None


def _get_controller():
    global _controller
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller


def single_threaded(func: F) -> F:
    """Decorator: call ``func`` with BLAS limited to one thread (re-entrant, per thread)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        depth = getattr(_state, "depth", 0)
        if depth:
            return func(*args, **kwargs)
        _state.depth = 1
        try:
            with _get_controller().limit(limits=1, user_api="blas"):
                return func(*args, **kwargs)
        finally:
            _state.depth = 0

    return wrapper  # type: ignore[return-value]
