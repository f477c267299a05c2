"""Stack-allocated scratch arrays for compiled kernels.

A small work array allocated with ``np.empty`` inside a numba kernel lives on the heap, and LLVM
cannot tell that it aliases nothing else, so a loop that accumulates into it reloads and stores
it on every pass. The same array on the stack (an ``alloca`` of a compile-time size) is known to
be private: the recursions of :mod:`vbisi.inverse.kalman` run about 1.7x faster with it. Such an array
must not outlive the kernel that allocates it (never return it or store it in another array).
"""

from __future__ import annotations

import numba
from numba import carray, types
from numba.core import cgutils
from numba.extending import intrinsic

from vbisi.base.numba_cache import ensure_writable_cache

ensure_writable_cache()  # before the kernels: numba needs a writable cache folder

__all__ = ["stack_empty"]


@intrinsic
def _stack_pointer(typingctx, size, dtype):  # pragma: no cover - compiled
    def codegen(context, builder, signature, args):
        # In the entry block, so ``size`` must be a constant (a tuple's length, a literal).
        return cgutils.alloca_once(builder, context.get_value_type(dtype.dtype), size=args[0])

    return types.CPointer(dtype.dtype)(types.intp, dtype), codegen


@numba.njit(inline="always", cache=True)
def stack_empty(size, dtype):  # pragma: no cover - compiled
    """An uninitialised 1-D array of ``size`` elements on the calling kernel's stack.

    ``size`` must be known at compile time (``len`` of a tuple argument, a literal).
    """
    return carray(_stack_pointer(size, dtype), (size,))
