"""Let the C allocator keep the memory of arrays a computation allocates again and again.

glibc's ``malloc`` serves a block of at least its *mmap threshold* (128 KiB at start) with a
fresh ``mmap`` of its own and unmaps it when freed, so each such NumPy array costs the kernel a
page fault on every one of its pages when it is first written. The threshold is dynamic
(mallopt(3), "M_MMAP_THRESHOLD"): when a block that was mmapped is freed, the threshold rises to
that block's size (up to 32 MiB on 64-bit), and the heap's trim threshold to twice that; from
then on smaller blocks come from the heap, whose freed memory is reused without faults, and the
heap is not handed back to the system while less than the trim threshold is free at its top.

A fresh process therefore pays, in a computation of many history-sized temporaries (a coupled
simulation: the integrators' outputs, NumPy's temporaries), a page fault per page of every
such array until some large block happens to be freed: 3,700-3,900 faults, 10-25 ms of system
time, in a fresh process's first simulation of the paper's crossing. :func:`reserve_heap`
raises the threshold the same documented way, by allocating a block of the size asked for and
freeing it at once (it is never written, so it costs two system calls and no page), which is
what any program does that frees a large temporary array; with another allocator (or under
``MALLOC_MMAP_THRESHOLD_``, which fixes the threshold) it is just that allocation. Nothing else
of the process's allocator is changed.
"""

from __future__ import annotations

import threading

import numpy as np

MAX_RESERVE = 32 * 2**20
"""glibc's largest dynamic mmap threshold on 64-bit (``DEFAULT_MMAP_THRESHOLD_MAX``), bytes."""

_reserved = [0]
_lock = threading.Lock()


def reserve_heap(nbytes: int) -> int:
    """Have blocks of up to ``nbytes`` come from (and return to) the allocator's heap.

    Allocates and frees an untouched block of ``nbytes`` (at most :data:`MAX_RESERVE`) once per
    size: a size not larger than one reserved before does nothing.

    Parameters
    ----------
    nbytes : int
        Size of the largest block the caller will allocate and free repeatedly, bytes.

    Returns
    -------
    int
        The size reserved by this call (0 when nothing was done).
    """
    size = min(int(nbytes), MAX_RESERVE)
    with _lock:
        if size <= _reserved[0]:
            return 0
        _reserved[0] = size
    block = np.empty(size, dtype=np.uint8)  # malloc'd (mmapped), never written: no page faults
    del block  # freed: glibc raises its mmap threshold to this size
    return size


__all__ = ["MAX_RESERVE", "reserve_heap"]
