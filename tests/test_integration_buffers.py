"""The integrators' memory (vbisi.model.integration): reused buffers, chunked runs, shared plans;
and :func:`vbisi.base.heap.reserve_heap`.

The integrators keep their recurrence's buffers between calls and run it in chunks, and plans
are shared between integrators of equal matrices. None of that may change a result: each
path is held to the plain definition (the recurrence stepped one sample at a time, or Newmark's
reference loop), and a call's outputs must survive later calls. The memory claim itself (a
repeated call allocates little beyond its outputs) is checked with tracemalloc, which counts
bytes, not time.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import threading
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from vbisi.base import heap
from vbisi.model import integration as integ
from vbisi.model.integration import (
    ModalIntegrator,
    NewmarkIntegrator,
    RecurrencePlan,
    exact_modal,
    newmark_reference,
    shared_plan,
)


def _stepped(A: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The definition ``s_k = A s_{k-1} + w_k``, ``s_{-1} = 0``, one step at a time."""
    s = np.empty_like(w)
    state = np.zeros(w.shape[:-2] + w.shape[-1:])
    for k in range(w.shape[-2]):
        state = np.einsum("...ij,...j->...i", A, state) + w[..., k, :]
        s[..., k, :] = state
    return s


def _blocks(plan: RecurrencePlan, w: np.ndarray) -> np.ndarray:
    """``w`` laid out as :meth:`RecurrencePlan.run_in_place` takes it (zero padded blocks)."""
    *batch, n_steps, m = w.shape
    W = np.zeros((*batch, plan.n_blocks * plan.L, m))
    W[..., :n_steps, :] = w
    return W.reshape(*batch, plan.n_blocks, plan.L * m)


@pytest.mark.parametrize("n_steps", [1, 7, 16, 100, 517, 1200])
@pytest.mark.parametrize("chunk", [1, 3, 32, 1000])
def test_run_in_place_equals_stepping(n_steps, chunk):
    """Any length (one block, a partial last block, many chunks) and any chunk size."""
    rng = np.random.default_rng(n_steps + 7 * chunk)
    A = 0.45 * rng.standard_normal((3, 2, 2))  # a stack, spectral radius < 1 for most draws
    A /= np.maximum(1.0, 1.05 * np.abs(np.linalg.eigvals(A)).max(axis=-1))[:, None, None]
    w = rng.standard_normal((3, n_steps, 2))
    plan = RecurrencePlan(A, n_steps)
    W = _blocks(plan, w)
    plan.run_in_place(W, np.empty((3, min(chunk, plan.n_blocks), plan.L * 2)))
    s = W.reshape(3, -1, 2)[:, :n_steps]
    want = _stepped(A, w)
    np.testing.assert_allclose(s, want, rtol=0, atol=1e-12 * np.abs(want).max())
    np.testing.assert_allclose(s, plan(w), rtol=0, atol=1e-13 * np.abs(want).max())


def test_run_in_place_dense_system_without_batch():
    """The vehicle's case: one dense system (no batch axis), 8 states."""
    rng = np.random.default_rng(3)
    A = rng.standard_normal((8, 8))
    A *= 0.9 / np.abs(np.linalg.eigvals(A)).max()
    w = rng.standard_normal((2000, 8))
    plan = RecurrencePlan(A, 2000)
    W = _blocks(plan, w)
    plan.run_in_place(W, np.empty((5, plan.L * 8)))
    want = _stepped(A, w)
    np.testing.assert_allclose(W.reshape(-1, 8)[:2000], want, rtol=0, atol=1e-12 * np.abs(want).max())


def _system(rng, n=4):
    a = rng.standard_normal((n, n))
    M = a @ a.T + n * np.eye(n)
    b = rng.standard_normal((n, n))
    K = 1e3 * (b @ b.T + n * np.eye(n))
    c = rng.standard_normal((n, n))
    return M, 5.0 * (c @ c.T + np.eye(n)), K


def test_outputs_survive_later_calls_and_equal_the_reference():
    """The buffers are reused, the outputs never: a held result is not changed by the next call."""
    rng = np.random.default_rng(4)
    M, C, K = _system(rng)
    nm = NewmarkIntegrator(M, C, K, 1e-3)
    w2, cm = rng.uniform(10.0, 1e5, 6), rng.uniform(0.0, 4.0, 6)
    modal = ModalIntegrator(w2, cm, 1e-3)
    held = []
    for _ in range(3):
        f = rng.standard_normal((900, 4)) * 100.0
        fm = rng.standard_normal((900, 6))
        x0, v0 = rng.standard_normal(4) * 1e-3, rng.standard_normal(4) * 1e-2
        r, q = nm(f, x0, v0), modal(fm)
        held.append((f, fm, x0, v0, r, q, r.x.copy(), r.a.copy(), q.x.copy(), q.a.copy()))
    for f, fm, x0, v0, r, q, rx, ra, qx, qa in held:
        np.testing.assert_array_equal(r.x, rx)
        np.testing.assert_array_equal(r.a, ra)
        np.testing.assert_array_equal(q.x, qx)
        np.testing.assert_array_equal(q.a, qa)
        ref = newmark_reference(M, C, K, f, 1e-3, x0, v0)
        for name in ("x", "v", "a"):
            got, want = getattr(r, name), getattr(ref, name)
            assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max(), name
        # the exact modal recurrence: each mode against its own one-step definition
        coef = integ.exact_coefficients(w2, cm, 1e-3)
        A = coef[:4].T.reshape(6, 2, 2)
        w = np.zeros((6, 900, 2))
        w[:, 1:, 0] = (coef[4] * fm[:-1] + coef[5] * fm[1:]).T
        w[:, 1:, 1] = (coef[6] * fm[:-1] + coef[7] * fm[1:]).T
        s = _stepped(A, w)
        np.testing.assert_allclose(q.x, s[..., 0].T, rtol=0, atol=1e-12 * np.abs(s).max())
        np.testing.assert_allclose(q.v, s[..., 1].T, rtol=0, atol=1e-12 * np.abs(s).max())
        np.testing.assert_allclose(q.a, fm - cm * q.v - w2 * q.x, rtol=0, atol=1e-12 * np.abs(q.a).max())


def test_concurrent_calls_get_their_own_buffers():
    """Threads sharing one integrator: a call that finds the buffers lent out gets its own."""
    rng = np.random.default_rng(5)
    w2, cm = rng.uniform(10.0, 1e4, 5), rng.uniform(0.0, 2.0, 5)
    modal = ModalIntegrator(w2, cm, 2e-3)
    loads = [rng.standard_normal((3000, 5)) for _ in range(8)]
    want = [exact_modal(w2, cm, f, 2e-3).x for f in loads]
    got: dict[int, np.ndarray] = {}
    barrier = threading.Barrier(4)

    def work(j):
        barrier.wait()
        for i in range(j, len(loads), 4):
            got[i] = modal(loads[i]).x

    # the buffers held by one thread while the others run: the lock path is taken
    with modal._work.buffers(3000):
        threads = [threading.Thread(target=work, args=(j,)) for j in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    for i, w in enumerate(want):
        np.testing.assert_array_equal(got[i], w)


def test_shared_plan_is_reused_only_for_equal_matrices_and_length():
    rng = np.random.default_rng(6)
    A = 0.3 * rng.standard_normal((4, 2, 2))
    p = shared_plan(A, 500)
    assert shared_plan(A.copy(), 500) is p
    assert shared_plan(A, 501) is not p
    B = A.copy()
    B[0, 0, 0] += 1e-15 * max(1.0, abs(B[0, 0, 0]))  # one bit: another system
    assert shared_plan(B, 500) is not p
    w = rng.standard_normal((4, 500, 2))
    np.testing.assert_array_equal(p(w), RecurrencePlan(A, 500)(w))


def test_shared_plan_keeps_a_bounded_number_and_memory():
    rng = np.random.default_rng(7)
    for k in range(integ.PLAN_CACHE_SIZE + 5):
        shared_plan(rng.standard_normal((2, 2)) * 0.1, 50 + k)
    assert len(integ._PLANS) <= integ.PLAN_CACHE_SIZE
    big = shared_plan(0.1 * rng.standard_normal((80, 2, 2)), 5045)  # a 40-element beam's modes
    g = big
    want = 0
    while g is not None:  # the plan's own matrices at every level
        want += g.G.nbytes + g.powers.nbytes + g._powers_t.nbytes
        g = g.carry
    assert big.nbytes == want > 1_000_000
    for _ in range(3 * integ.PLAN_CACHE_BYTES // want):
        shared_plan(0.1 * rng.standard_normal((80, 2, 2)), 5045)
    assert sum(p.nbytes for p in integ._PLANS.values()) <= integ.PLAN_CACHE_BYTES


def test_a_repeated_call_allocates_little_beyond_its_outputs():
    """After the first call of a length, a call allocates its outputs (x, v, a) and small
    arrays only: no temporary the size of the history, the memory whose first touch (page
    faults) dominated a fresh process's first simulation."""
    rng = np.random.default_rng(8)
    n_steps, n_modes = 5045, 14
    modal = ModalIntegrator(rng.uniform(10.0, 1e5, n_modes), rng.uniform(0.1, 3.0, n_modes), 1e-3)
    M, C, K = _system(rng)
    nm = NewmarkIntegrator(M, C, K, 1e-3)
    fm, f = rng.standard_normal((n_steps, n_modes)), rng.standard_normal((n_steps, 4))
    modal(fm), nm(f)  # the first calls: plans and buffers
    for call, n in ((lambda: modal(fm), n_modes), (lambda: nm(f), 4)):
        outputs = 3 * n_steps * n * 8
        tracemalloc.start()
        tracemalloc.reset_peak()
        r = call()
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        del r
        # the outputs, plus less than one more history-sized array (NumPy's iteration buffers
        # of 64 KiB, the block carries): the plain recurrence allocated six to eight of them
        assert peak <= outputs + n_steps * n * 8 + 256 * 1024, (n, peak, outputs)


_HEAP_SCRIPT = """
import resource, sys
import numpy as np
from vbisi.base.heap import reserve_heap
if sys.argv[1] == "1":
    reserve_heap(8 << 20)
f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for mb in (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5):  # each larger than the last (below NumPy's 4 MiB
    a = np.empty(int(mb * 2**20) // 8)  # huge-page advice)
    a.fill(1.0)
    del a
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
"""


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc")
def test_reserve_heap_keeps_freed_arrays_pages():
    """Fresh processes writing arrays of growing size (0.5-3.5 MiB, 14 MiB in all): without the
    reservation each is a fresh mmap (a page fault per 4 KiB page, ~3,600), with it they come from
    the heap, which keeps their pages (~the largest one's, ~900)."""
    faults = []
    for reserve in ("0", "1"):
        out = subprocess.run(
            [sys.executable, "-c", _HEAP_SCRIPT, reserve],
            capture_output=True, text=True, check=True, env=_child_env(),
        )  # fmt: skip
        faults.append(int(out.stdout.split()[-1]))
    without, with_reserve = faults
    assert without >= 0.8 * 14 * 256  # every page of every array faulted
    assert with_reserve <= 0.5 * without


def test_reserve_heap_once_per_size():
    before = heap._reserved[0]
    try:
        heap._reserved[0] = 0
        assert heap.reserve_heap(1 << 20) == 1 << 20
        assert heap.reserve_heap(1 << 20) == 0  # not larger: nothing to do
        assert heap.reserve_heap(1 << 19) == 0
        assert heap.reserve_heap(1 << 40) == heap.MAX_RESERVE  # capped at glibc's largest
    finally:
        heap._reserved[0] = max(before, heap._reserved[0])


def _child_env() -> dict[str, str]:
    src = str(Path(integ.__file__).resolve().parents[2])
    return dict(os.environ, PYTHONPATH=src + os.pathsep + os.environ.get("PYTHONPATH", ""))
