"""Newmark-beta time stepping (paper Sec. 4.6.1, Eqs. 47-53), effective matrix factorised once.

Step ``k-1 -> k`` for ``M a + C v + K x = f`` (the correction of Eq. 49, docs/method.md):

    x_p = x_{k-1} + dt v_{k-1} + dt^2 (1/2 - beta) a_{k-1}
    v_p = v_{k-1} + dt (1 - gamma) a_{k-1}
    (M + gamma dt C + beta dt^2 K) a_k = f_k - C v_p - K x_p          (Eqs. 51-53)
    x_k = x_p + beta dt^2 a_k,   v_k = v_p + gamma dt a_k

Two implementations of that one step: :func:`newmark_reference` (plain NumPy, the definition) and
one linear recurrence for the whole history in blocked matrix products (dense and modal, no
compiled kernel); tests hold them equal to 1e-12.

Average-acceleration Newmark has no amplitude error but a period error: a mode of circular
frequency ``w`` oscillates at ``(2/dt) arctan(w dt/2)``, ``(w dt)^2/12`` slow (1.1e-3 at
18.6 Hz and 1 ms). :func:`exact_modal` integrates decoupled modes without it: the exact
state transition of each damped modal oscillator over one sample step for a load that is
linear between samples (Nigam and Jennings' recurrence, here from the matrix exponential and
the phi-functions of each mode's 2 x 2 state matrix), so its only error is that of the linear
load between samples. It is the identification model's bridge integration (:func:`modal_response`).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

GAMMA = 0.5
BETA = 0.25

MODAL_METHODS = ("exact", "newmark")
"""Modal integrations of :func:`modal_response`: the exact recurrence, or Newmark-beta."""


@dataclass(frozen=True)
class Response:
    """A time history. Each array has shape (n_steps, n_dof), time on axis 0.

    Attributes
    ----------
    x, v, a : ndarray
        Displacement, velocity and acceleration.
    """

    x: np.ndarray
    v: np.ndarray
    a: np.ndarray


def _initial_acceleration(M, C, K, f0, x0, v0):
    return np.linalg.solve(M, f0 - C @ v0 - K @ x0)


def newmark_reference(
    M: np.ndarray,
    C: np.ndarray,
    K: np.ndarray,
    f: np.ndarray,
    dt: float,
    x0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    gamma: float = GAMMA,
    beta: float = BETA,
) -> Response:
    """Plain NumPy Newmark-beta integration (the reference implementation).

    Parameters
    ----------
    M, C, K : ndarray, shape (n, n)
        Constant system matrices.
    f : ndarray, shape (n_steps, n)
        Load at each time step ``t_k = k dt``.
    dt : float
        Time step, s.
    x0, v0 : ndarray, shape (n,), optional
        Initial displacement and velocity (zero by default); the initial acceleration
        satisfies the equation of motion at ``t = 0``.
    gamma, beta : float
        Newmark parameters (average acceleration by default).

    Returns
    -------
    Response
    """
    f = np.asarray(f, dtype=float)
    n_steps, n = f.shape
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
    v0 = np.zeros(n) if v0 is None else np.asarray(v0, dtype=float)
    import scipy.linalg

    lu = scipy.linalg.lu_factor(M + gamma * dt * C + beta * dt * dt * K)
    x = np.empty((n_steps, n))
    v = np.empty((n_steps, n))
    a = np.empty((n_steps, n))
    x[0], v[0], a[0] = x0, v0, _initial_acceleration(M, C, K, f[0], x0, v0)
    for k in range(1, n_steps):
        xp = x[k - 1] + dt * v[k - 1] + dt * dt * (0.5 - beta) * a[k - 1]
        vp = v[k - 1] + dt * (1 - gamma) * a[k - 1]
        a[k] = scipy.linalg.lu_solve(lu, f[k] - C @ vp - K @ xp)
        x[k] = xp + beta * dt * dt * a[k]
        v[k] = vp + gamma * dt * a[k]
    return Response(x, v, a)


# ---------------------------------------------------------------------------------------------
# Linear recurrences without a compiled kernel
# ---------------------------------------------------------------------------------------------
# A step of Newmark (or of the exact modal recurrence) is linear in the state and the load, so a
# whole time history is one linear recurrence s_k = A s_{k-1} + w_k, run in blocked matrix
# products (:func:`linear_recurrence`), a stack of 2 x 2 systems for the decoupled modes. No numba
# here: a fresh process pays numba's ~0.2 s start-up on its first compiled call, ten times a
# whole simulation of the paper's case. The matrices of a recurrence depend only on the system and
# the step: :class:`NewmarkIntegrator` and :class:`ModalIntegrator` build them once
# (:class:`RecurrencePlan`) for the loads of every coupling iteration.


def linear_recurrence(A: np.ndarray, w: np.ndarray, block: int = 16) -> np.ndarray:
    """``s_k = A s_{k-1} + w_k`` with ``s_{-1} = 0``, for a stack of systems.

    Parameters
    ----------
    A : ndarray, shape (..., m, m)
    w : ndarray, shape (..., n_steps, m)

    Returns
    -------
    ndarray, shape (..., n_steps, m)

    Notes
    -----
    In blocks of ``block`` steps: within a block the state is the convolution of its inputs
    with the powers ``A^j`` (one matrix product for all blocks at once), plus ``A^(j+1)`` times
    the state carried in from the block before (the same recurrence over the blocks, with
    ``A^block``, solved the same way: no loop over time steps). The powers come
    from repeated products, so the rounding is that of stepping ``A`` itself: no eigenvalues
    are computed, whose perturbations a lightly damped mode's long memory would accumulate.
    :class:`RecurrencePlan` holds those matrices for reuse with other inputs.
    """
    A = np.broadcast_to(A, (*w.shape[:-2], *A.shape[-2:]))
    return RecurrencePlan(A, w.shape[-2], block)(w)


class RecurrencePlan:
    """The matrices of :func:`linear_recurrence` for one ``A`` and history length, for reuse.

    Building them (the powers of ``A`` and the block convolution matrix, at every level of
    the recursion over blocks) costs about as much as running the recurrence once on a short
    history; an iteration that integrates the same system many times builds them once.

    Parameters
    ----------
    A : ndarray, shape (..., m, m)
        The stack of step matrices; the inputs must have the same leading (batch) shape.
    n_steps : int
        Length of the histories.
    block : int
        Steps per block.
    """

    def __init__(self, A: np.ndarray, n_steps: int, block: int = 16):
        *batch, m, _ = A.shape
        L = max(1, min(block, n_steps))
        P = np.empty((*batch, L + 1, m, m))
        P[..., 0, :, :] = np.eye(m)
        for j in range(1, L + 1):
            P[..., j, :, :] = A @ P[..., j - 1, :, :]
        self.n_steps, self.m, self.L = n_steps, m, L
        self.n_blocks = -(-n_steps // L)
        G = np.zeros((*batch, L, m, L, m))  # G[..., j, :, i, :] = A^(j - i) for i <= j
        row, col = np.tril_indices(L)
        # advanced indices first: the values as (L (L + 1) / 2, ..., m, m)
        G[..., row, :, col, :] = np.moveaxis(P[..., row - col, :, :], -3, 0)
        self.G = G.reshape(*batch, L * m, L * m)
        self.powers = P[..., 1:, :, :].reshape(*batch, L * m, m)  # A^1 .. A^L stacked
        self._powers_t = np.ascontiguousarray(np.swapaxes(self.powers, -1, -2))
        # the state entering each block: itself a linear recurrence, with A^L, over the blocks
        self.carry = RecurrencePlan(P[..., L, :, :], self.n_blocks - 1, block) if self.n_blocks > 1 else None

    @property
    def nbytes(self) -> int:
        """Memory of the plan's matrices, at every level of the recursion, bytes."""
        own = self.G.nbytes + self.powers.nbytes + self._powers_t.nbytes
        return own + (self.carry.nbytes if self.carry is not None else 0)

    def __call__(self, w: np.ndarray) -> np.ndarray:
        """The states ``s``, shape (..., n_steps, m), for the inputs ``w`` of that shape."""
        *batch, n_steps, m = w.shape
        if n_steps != self.n_steps or m != self.m:
            raise ValueError(f"plan for {self.n_steps} steps of {self.m} states, got {w.shape}")
        L, n_blocks = self.L, self.n_blocks
        W = np.zeros((*batch, n_blocks * L, m))
        W[..., :n_steps, :] = w
        W = W.reshape(*batch, n_blocks, L * m)
        conv = (W @ np.swapaxes(self.G, -1, -2)).reshape(*batch, n_blocks, L, m)
        carries = np.zeros((*batch, n_blocks, m))
        if self.carry is not None:
            carries[..., 1:, :] = self.carry(conv[..., :-1, L - 1, :])
        free = self.powers @ np.swapaxes(carries, -1, -2)
        s = conv + np.moveaxis(free.reshape(*batch, L, m, n_blocks), -1, -3)
        return s.reshape(*batch, n_blocks * L, m)[..., :n_steps, :]

    def run_in_place(self, W: np.ndarray, work: np.ndarray) -> None:
        """:meth:`__call__` on inputs laid out in blocks, the states written over them.

        For the integrators, which run the same plan once per coupling iteration: nothing the
        size of the history is allocated here. The states entering the blocks come first (the
        block-end states of the inputs alone, :attr:`carry` over them), then each chunk of
        blocks is convolved into ``work`` and added to its carried-in state's free response,
        written over its inputs.

        Parameters
        ----------
        W : ndarray, shape (..., n_blocks, block * m), C-contiguous
            The inputs ``w`` (zero past ``n_steps``), replaced by the states ``s``.
        work : ndarray, shape (..., chunk, block * m)
            Scratch (any ``chunk`` >= 1 blocks; overwritten).
        """
        m, n_blocks = self.m, self.n_blocks
        g_t = np.swapaxes(self.G, -1, -2)
        batch, chunk = W.shape[:-2], work.shape[-2]
        if self.carry is None:
            for c0 in range(0, n_blocks, chunk):
                c1 = min(c0 + chunk, n_blocks)
                conv = np.matmul(W[..., c0:c1, :], g_t, out=work[..., : c1 - c0, :])
                W[..., c0:c1, :] = conv
            return
        # The states entering the blocks, carries[b] (zero for the first): the recurrence with
        # A^L over the states each block's inputs alone leave at its end (the convolution's
        # last rows), run the same way in place, in blocks of the carry's plan.
        carry = self.carry
        carries = np.zeros((*batch, 1 + carry.n_blocks * carry.L, m))
        np.matmul(W[..., :-1, :], g_t[..., -m:], out=carries[..., 1:n_blocks, :])
        inner = carries[..., 1:, :]
        inner.shape = (*batch, carry.n_blocks, carry.L * m)  # a view (raises rather than copy)
        size = carry.L * m
        k = max(1, min(carry.n_blocks, chunk * work.shape[-1] // size))
        scratch = work.reshape(*batch, -1)[..., : k * size]
        scratch.shape = (*batch, k, size)
        carry.run_in_place(inner, scratch)
        for c0 in range(0, n_blocks, chunk):
            c1 = min(c0 + chunk, n_blocks)
            conv = np.matmul(W[..., c0:c1, :], g_t, out=work[..., : c1 - c0, :])
            block = W[..., c0:c1, :]
            np.matmul(carries[..., c0:c1, :], self._powers_t, out=block)  # the carried-in state's
            np.add(block, conv, out=block)  # free response, plus the block's own


_PLANS: OrderedDict[tuple, RecurrencePlan] = OrderedDict()
_PLANS_LOCK = threading.Lock()
PLAN_CACHE_SIZE = 16
"""Most plans :func:`shared_plan` keeps (the least recently used goes first)."""

PLAN_CACHE_BYTES = 32 * 2**20
"""Most memory the kept plans may hold together (a 40-element beam's plan: ~2 MB)."""


def shared_plan(A: np.ndarray, n_steps: int, block: int = 16) -> RecurrencePlan:
    """The :class:`RecurrencePlan` of ``A`` for ``n_steps``, kept for later calls with equal ``A``.

    Each coupled simulation builds a vehicle's and a bridge's integrators again, with the same
    step matrices when it simulates the same system and step (a campaign of crossings, a
    parameter study, repeated runs): their plans (a few hundred kB, a fraction of a
    millisecond each to build) are kept here, keyed by the matrices' values, the length and the
    block size, for :data:`PLAN_CACHE_SIZE` recent ones. A plan is read-only once built, so one
    is shared by every caller and thread.
    """
    A = np.ascontiguousarray(A, dtype=float)
    key = (A.shape, A.tobytes(), int(n_steps), int(block))
    with _PLANS_LOCK:
        plan = _PLANS.get(key)
        if plan is not None:
            _PLANS.move_to_end(key)
            return plan
    plan = RecurrencePlan(A, n_steps, block)
    with _PLANS_LOCK:
        _PLANS[key] = plan
        while len(_PLANS) > 1 and (
            len(_PLANS) > PLAN_CACHE_SIZE or sum(p.nbytes for p in _PLANS.values()) > PLAN_CACHE_BYTES
        ):
            _PLANS.popitem(last=False)
    return plan


CHUNK_BLOCKS = 512
"""Blocks per chunk of :meth:`RecurrencePlan.run_in_place` in the integrators (its scratch).

Histories of up to 8,192 steps (the paper's crossing: 5,045) run as one product per stage:
each further chunk costs a BLAS call per system and packing (callgrind, paper case: chunks of
64 blocks 150 M instructions a first call and 142 M a repeated one, one chunk 138 M and
128 M) and saves only its scratch's first touch (~290 page faults in a fresh process)."""


class _Workspace:
    """A plan and its buffers, reused by every call of one integrator.

    A coupled simulation integrates the same vehicle and bridge once per iteration: with the
    buffers kept, the recurrence's inputs and states occupy the same memory on every call, and
    the rest of a call works in chunks and in its own outputs, so that a call touches little
    memory beyond its outputs (the first call of a process spends more on page faults, the
    kernel's first touch of each fresh page, than on the arithmetic). One length is kept (the
    last one asked for). The buffers are lent to one call at a time: a concurrent call (another
    thread) gets its own, so integrators stay safe to share.
    """

    def __init__(self, A: np.ndarray):
        self.A = A
        self._plans: dict[int, RecurrencePlan] = {}
        self._n_steps = -1
        self._buffers: tuple[np.ndarray, np.ndarray] | None = None
        self._lock = threading.Lock()

    def plan(self, n_steps: int) -> RecurrencePlan:
        """The plan for histories of ``n_steps`` (built once per length, :func:`shared_plan`)."""
        plan = self._plans.get(n_steps)
        if plan is None:
            plan = self._plans[n_steps] = shared_plan(self.A, n_steps)
        return plan

    def _new_buffers(self, plan: RecurrencePlan) -> tuple[np.ndarray, np.ndarray]:
        batch = self.A.shape[:-2]
        W = np.empty((*batch, plan.n_blocks, plan.L * plan.m))
        return W, np.empty((*batch, min(CHUNK_BLOCKS, plan.n_blocks), plan.L * plan.m))

    @contextmanager
    def buffers(self, n_steps: int):
        """The plan, the states' buffer ``(..., n_blocks, block * m)`` and the chunk scratch of
        :meth:`RecurrencePlan.run_in_place` (contents undefined)."""
        plan = self.plan(n_steps)
        if not self._lock.acquire(blocking=False):  # in use by another thread: its own buffers
            yield (plan, *self._new_buffers(plan))
            return
        try:
            if self._buffers is None or self._n_steps != n_steps:
                self._buffers = self._new_buffers(plan)
                self._n_steps = n_steps
            yield (plan, *self._buffers)
        finally:
            self._lock.release()


class NewmarkIntegrator:
    """:func:`newmark` for one system and step, its matrices built once for many loads.

    Parameters
    ----------
    M, C, K : ndarray, shape (n, n)
        Constant system matrices.
    dt : float
        Time step, s.
    gamma, beta : float
        Newmark parameters (average acceleration by default).
    """

    def __init__(
        self,
        M: np.ndarray,
        C: np.ndarray,
        K: np.ndarray,
        dt: float,
        gamma: float = GAMMA,
        beta: float = BETA,
    ):
        M, C, K = (np.asarray(m, dtype=float) for m in (M, C, K))
        n = M.shape[0]
        self.M, self.C, self.K, self.n = M, C, K, n
        self.Minv = np.linalg.inv(M)
        Ainv = np.linalg.inv(M + gamma * dt * C + beta * dt * dt * K)
        unit = np.eye(4 * n)  # columns: x, v at k - 1, f_{k-1}, f_k
        x, v, f0, f1 = unit[:n], unit[n : 2 * n], unit[2 * n : 3 * n], unit[3 * n :]
        a0 = self.Minv @ (f0 - C @ v - K @ x)
        xp = x + dt * v + dt * dt * (0.5 - beta) * a0
        vp = v + dt * (1.0 - gamma) * a0
        a1 = Ainv @ (f1 - C @ vp - K @ xp)
        self.step = np.vstack([xp + beta * dt * dt * a1, vp + gamma * dt * a1])  # (2n, 4n)
        self.static = bool(np.linalg.cond(K) < 1e12)
        self._work = _Workspace(self.step[:, : 2 * n])

    def __call__(
        self, f: np.ndarray, x0: np.ndarray | None = None, v0: np.ndarray | None = None, kicks=None
    ) -> Response:
        """The response to the load ``f``, shape (n_steps, n), from ``x0``, ``v0`` (zero by default).

        ``kicks``: state changes ``{sample: [dx, dv]}`` (shape (2 n,)) added to the state at those
        samples, entering the recurrence as inputs (a load the samples cannot place, e.g. a
        wheel's step between two: :mod:`vbisi.model.steps`); the accelerations are the equation
        of motion at each sample.
        """
        f = np.asarray(f, dtype=float)
        n_steps, n = f.shape
        x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
        v0 = np.zeros(n) if v0 is None else np.asarray(v0, dtype=float)
        K, step = self.K, self.step
        # About the static equilibrium of the first load (a vehicle's weight): the recurrence's
        # rounding then scales with the dynamic part alone, and a constant load stays exactly static.
        x_static = np.linalg.solve(K, f[0]) if self.static else np.zeros(n)
        out = np.empty((3, n_steps, n))  # x, v, a: one block (a vehicle's history is kept whole)
        xs, vs, a = out
        with self._work.buffers(n_steps) as (plan, W, work):
            w = W.reshape(-1, 2 * n)  # time-major; the rows past n_steps pad the last block
            # the inputs' terms in the outputs' memory (written over below)
            df = np.subtract(f, K @ x_static, out=a)
            tmp = out[:2].reshape(-1)[: (n_steps - 1) * 2 * n].reshape(n_steps - 1, 2 * n)
            w[0, :n], w[0, n:] = x0 - x_static, v0  # the initial state as the first "input" (s_{-1} = 0)
            np.matmul(df[:-1], step[:, 2 * n : 3 * n].T, out=w[1:n_steps])
            w[1:n_steps] += np.matmul(df[1:], step[:, 3 * n :].T, out=tmp)
            for k, ds in (kicks or {}).items():
                w[k] += ds
            w[n_steps:] = 0.0
            plan.run_in_place(W, work)
            np.add(w[:n_steps, :n], x_static, out=xs)
            vs[...] = w[:n_steps, n:]
            xs[0], vs[0] = x0, v0
            # the equation of motion at each sample, (f - C v - K x) M^-1 (its terms in w)
            t1 = W.reshape(-1)[: n_steps * n].reshape(n_steps, n)
            t2 = W.reshape(-1)[n_steps * n : 2 * n_steps * n].reshape(n_steps, n)
            np.matmul(vs, self.C.T, out=t1)
            np.subtract(f, t1, out=t1)
            t1 -= np.matmul(xs, K.T, out=t2)
            np.matmul(t1, self.Minv.T, out=a)
        return Response(xs, vs, a)


def newmark(
    M: np.ndarray,
    C: np.ndarray,
    K: np.ndarray,
    f: np.ndarray,
    dt: float,
    x0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    gamma: float = GAMMA,
    beta: float = BETA,
) -> Response:
    """Newmark-beta integration of a small dense system (same as the reference to rounding).

    Parameters and returns as :func:`newmark_reference`. One step maps ``(x, v)`` at ``k - 1``
    and the loads ``f_{k-1}, f_k`` linearly to ``(x, v)`` at ``k`` (the acceleration is the
    equation of motion at each sample): that map, applied to unit inputs, gives the matrices
    of one linear recurrence for the whole history, run by :func:`linear_recurrence`
    (:class:`NewmarkIntegrator` keeps them for further loads).
    """
    return NewmarkIntegrator(M, C, K, dt, gamma, beta)(f, x0, v0)


def _modal_start(w2, cm, f, q0, qd0):
    """Float inputs and the initial modal state (zero by default)."""
    f = np.asarray(f, dtype=float)
    n = f.shape[1]
    w2 = np.asarray(w2, dtype=float)
    cm = np.asarray(cm, dtype=float)
    q0 = np.zeros(n) if q0 is None else np.broadcast_to(np.asarray(q0, dtype=float), (n,))
    qd0 = np.zeros(n) if qd0 is None else np.broadcast_to(np.asarray(qd0, dtype=float), (n,))
    return f, w2, cm, q0, qd0


class ModalIntegrator:
    """Decoupled unit-mass modes ``q'' + cm q' + w2 q = f``: one-step coefficients built once.

    :func:`exact_modal` and :func:`newmark_modal` for one set of modes and step, for many
    loads (a coupled iteration integrates the same bridge once per iteration).

    Parameters
    ----------
    w2, cm : ndarray, shape (n_modes,)
        The modes' squared circular frequencies (rad^2/s^2) and damping ``alpha + beta w2``
        (1/s), as :func:`exact_modal`'s.
    dt : float
        Time step, s.
    method : {"exact", "newmark"}
        The exact one-step recurrence for a load linear between samples
        (:func:`exact_coefficients`) or Newmark-beta (:func:`newmark_coefficients`).
    gamma, beta : float
        Newmark's parameters (average acceleration by default; only for "newmark").
    """

    def __init__(
        self,
        w2: np.ndarray,
        cm: np.ndarray,
        dt: float,
        method: str = "exact",
        gamma: float = GAMMA,
        beta: float = BETA,
    ):
        self.w2 = np.asarray(w2, dtype=float)
        self.cm = np.asarray(cm, dtype=float)
        if method == "exact":
            self.coef = exact_coefficients(self.w2, self.cm, float(dt))
        elif method == "newmark":
            self.coef = newmark_coefficients(self.w2, self.cm, float(dt), gamma, beta)
        else:
            raise ValueError(f"method must be one of {MODAL_METHODS}, got {method!r}")
        self.A = self.coef[:4].T.reshape(self.w2.size, 2, 2)  # rows a11, a12, a21, a22
        self._work = _Workspace(self.A)

    def __call__(
        self, f: np.ndarray, q0: np.ndarray | None = None, qd0: np.ndarray | None = None, kicks=None
    ) -> Response:
        """The modal response to the forces ``f``, shape (n_steps, n_modes), from ``q0``, ``qd0``.

        ``kicks``: modal state changes ``{sample: (dq, dv)}`` added at those samples, entering the
        recurrence as inputs (as :class:`NewmarkIntegrator`'s)."""
        f, w2, cm, q0, qd0 = _modal_start(self.w2, self.cm, f, q0, qd0)
        coef = self.coef
        n_steps, n = f.shape
        # three arrays (a result that keeps only q, as SimulationResult does, keeps no more)
        q, qd, a = np.empty((n_steps, n)), np.empty((n_steps, n)), np.empty((n_steps, n))
        with self._work.buffers(n_steps) as (plan, W, work):
            w = W.reshape(n, -1, 2)  # mode by mode; the steps past n_steps pad the last block
            w[:, 0, 0], w[:, 0, 1] = q0, qd0  # the initial state as the first "input" (s_{-1} = 0)
            for row, state, tmp in ((4, 0, q[1:]), (6, 1, qd[1:])):  # (terms in the outputs)
                term = np.multiply(coef[row], f[:-1], out=a[1:])
                np.add(term, np.multiply(coef[row + 1], f[1:], out=tmp), out=w[:, 1:n_steps, state].T)
            for k, (dq, dv) in (kicks or {}).items():
                w[:, k, 0] += dq
                w[:, k, 1] += dv
            w[:, n_steps:] = 0.0
            plan.run_in_place(W, work)
            q[...], qd[...] = w[:, :n_steps, 0].T, w[:, :n_steps, 1].T
            q[0], qd[0] = q0, qd0
            # the equation of motion at each sample, f - cm q' - w2 q (a term in w)
            np.multiply(cm, qd, out=a)
            np.subtract(f, a, out=a)
            a -= np.multiply(w2, q, out=W.reshape(-1)[: n_steps * n].reshape(n_steps, n))
        return Response(q, qd, a)


def newmark_modal(
    w2: np.ndarray,
    cm: np.ndarray,
    f: np.ndarray,
    dt: float,
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
    gamma: float = GAMMA,
    beta: float = BETA,
) -> Response:
    """Newmark-beta integration of decoupled unit-mass modes ``q'' + cm q' + w2 q = f``.

    With Rayleigh damping a beam's M, C, K diagonalise together, and Newmark commutes with that
    change of basis, so integrating every mode this way equals integrating the full system.

    Parameters
    ----------
    w2 : ndarray, shape (n_modes,)
        Squared circular frequencies, rad^2/s^2.
    cm : ndarray, shape (n_modes,)
        Modal damping ``alpha + beta w2``, 1/s.
    f : ndarray, shape (n_steps, n_modes)
        Modal forces (per unit modal mass).
    dt : float
        Time step, s.
    q0, qd0 : ndarray, shape (n_modes,), optional
        Initial modal displacement and velocity (zero by default).

    Returns
    -------
    Response
    """
    return ModalIntegrator(w2, cm, dt, "newmark", gamma, beta)(f, q0, qd0)


# ---------------------------------------------------------------------------------------------
# One-step coefficients of a decoupled mode
# ---------------------------------------------------------------------------------------------


def exact_coefficients(w2: np.ndarray, cm: np.ndarray, dt: float) -> np.ndarray:
    """The exact one-step recurrence of ``q'' + cm q' + w2 q = f`` for a load linear in a step.

    Returns ``(8, n)``: per mode ``a11, a12, a21, a22, b10, b11, b20, b21`` of

        q_k  = a11 q_{k-1} + a12 v_{k-1} + b10 f_{k-1} + b11 f_k
        v_k  = a21 q_{k-1} + a22 v_{k-1} + b20 f_{k-1} + b21 f_k

    For the state ``s = [q, v]``, ``s' = A s + e_2 f`` with ``f`` linear in the step,
    ``s_k = exp(A dt) s_{k-1} + dt phi_1(A dt) e_2 f_{k-1} + dt phi_2(A dt) e_2 (f_k - f_{k-1})``
    (variation of constants). ``exp``, ``phi_1`` and ``phi_2`` are blocks of the exponential of
    the augmented matrix ``[[Z, e_2, 0], [0, 0, 1], [0, 0, 0]]`` (scipy's ``expm``, all modes at
    once), with ``Z = D A D^-1 dt``, ``D = diag(s, 1)``, ``s = max(w, 1/dt)``: entries ``w dt``
    (or 1 and ``(w dt)^2``) and ``cm dt``, well scaled for every mode, a zero mode too. The
    compiled objective computes the same numbers by its own Taylor series
    (:func:`vbisi.inverse.compiled.modal_coefficients`); tests hold the two equal.
    """
    w2 = np.asarray(w2, dtype=float)
    cm = np.asarray(cm, dtype=float)
    s = np.maximum(np.sqrt(np.maximum(w2, 0.0)), 1.0 / dt)
    aug = np.zeros((*w2.shape, 4, 4))
    aug[..., 0, 1] = s * dt
    aug[..., 1, 0] = -w2 * dt / s
    aug[..., 1, 1] = -cm * dt
    aug[..., 1, 2] = 1.0
    aug[..., 2, 3] = 1.0
    E = expm(aug)
    p1, p2 = E[..., :2, 2], E[..., :2, 3]  # phi_1(Z) e_2 and phi_2(Z) e_2
    return np.stack(
        [
            E[..., 0, 0],
            E[..., 0, 1] / s,
            E[..., 1, 0] * s,
            E[..., 1, 1],
            dt * (p1[..., 0] - p2[..., 0]) / s,
            dt * p2[..., 0] / s,
            dt * (p1[..., 1] - p2[..., 1]),
            dt * p2[..., 1],
        ]
    )


def newmark_coefficients(
    w2: np.ndarray, cm: np.ndarray, dt: float, gamma: float = GAMMA, beta: float = BETA
) -> np.ndarray:
    """Newmark-beta's step as the same two-state recurrence as :func:`exact_coefficients`.

    With the acceleration from the equation of motion at every step, ``a = f - cm v - w2 q``,
    one Newmark step is linear in ``(q, v, f_{k-1}, f_k)``: its coefficients are the step
    applied to each unit input.
    """
    w2 = np.asarray(w2, dtype=float)[None, :]
    cm = np.asarray(cm, dtype=float)[None, :]
    x, v, f0, f1 = (np.eye(4)[:, j : j + 1] for j in range(4))  # unit inputs as rows
    inv = 1.0 / (1.0 + gamma * dt * cm + beta * dt * dt * w2)
    a = f0 - cm * v - w2 * x
    xp = x + dt * v + dt * dt * (0.5 - beta) * a
    vp = v + dt * (1.0 - gamma) * a
    a1 = (f1 - cm * vp - w2 * xp) * inv
    xk, vk = xp + beta * dt * dt * a1, vp + gamma * dt * a1  # (4 inputs, n)
    return np.stack([xk[0], xk[1], vk[0], vk[1], xk[2], xk[3], vk[2], vk[3]])


def modal_coefficients(w2: np.ndarray, cm: np.ndarray, dt: float, exact: bool) -> np.ndarray:
    """``(8, n)`` one-step coefficients of the exact recurrence (``exact``) or of Newmark.

    Rows ``a11, a12, a21, a22, b10, b11, b20, b21`` (:func:`exact_coefficients`).
    """
    return exact_coefficients(w2, cm, dt) if exact else newmark_coefficients(w2, cm, dt)


def exact_modal(
    w2: np.ndarray,
    cm: np.ndarray,
    f: np.ndarray,
    dt: float,
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
) -> Response:
    """Decoupled unit-mass modes ``q'' + cm q' + w2 q = f`` by their exact one-step recurrence.

    The load is taken linear between its samples; for such a load the result is the exact
    solution at the samples (no period or amplitude error at any ``w dt``, any damping:
    under-, critically or over-damped). The acceleration is the equation of motion at each
    sample, ``f - cm q' - w2 q``. Same arguments and returns as :func:`newmark_modal`.

    Parameters
    ----------
    w2 : ndarray, shape (n_modes,)
        Squared circular frequencies, rad^2/s^2 (>= 0).
    cm : ndarray, shape (n_modes,)
        Modal damping ``alpha + beta w2``, 1/s.
    f : ndarray, shape (n_steps, n_modes)
        Modal forces (per unit modal mass) at ``t_k = k dt``.
    dt : float
        Time step, s.
    q0, qd0 : ndarray, shape (n_modes,), optional
        Initial modal displacement and velocity (zero by default).

    Returns
    -------
    Response
    """
    return ModalIntegrator(w2, cm, dt)(f, q0, qd0)


def modal_response(
    w2: np.ndarray,
    cm: np.ndarray,
    f: np.ndarray,
    dt: float,
    method: str = "exact",
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
) -> Response:
    """Decoupled modes by :func:`exact_modal` (``method="exact"``) or :func:`newmark_modal`."""
    return ModalIntegrator(w2, cm, dt, method)(f, q0, qd0)


def integrate_acceleration(
    acc: np.ndarray,
    dt: float,
    v0: np.ndarray | float = 0.0,
    x0: np.ndarray | float = 0.0,
    gamma: float = GAMMA,
    beta: float = BETA,
    axis: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and displacement from a measured acceleration by Newmark's kinematic relations.

    Parameters
    ----------
    acc : ndarray, shape (n_steps, ...)
        Acceleration, time on axis 0 (or ``axis``), m/s^2.
    dt : float
        Time step, s.
    v0, x0 : float or ndarray
        Initial velocity (m/s) and displacement (m), broadcast against ``acc`` without its time
        axis.
    axis : int
        The time axis. Many signals integrate fastest with time on the last axis of a
        C-ordered array (NumPy's running sums are then contiguous); the values are the same.

    Returns
    -------
    vel, disp : ndarray, same shape as ``acc``
    """
    acc = np.asarray(acc, dtype=float)
    axis = axis % acc.ndim

    def at(part):
        idx = [slice(None)] * acc.ndim
        idx[axis] = part
        return tuple(idx)

    def along(value):  # an initial value (shape of acc without its time axis) against a slab
        return np.expand_dims(value, axis) if np.ndim(value) else value

    head, tail, first = at(slice(None, -1)), at(slice(1, None)), at(0)
    dv = dt * ((1 - gamma) * acc[head] + gamma * acc[tail])
    vel = np.empty_like(acc)
    vel[first] = v0
    vel[tail] = along(v0) + np.cumsum(dv, axis=axis)
    dx = dt * vel[head] + dt * dt * ((0.5 - beta) * acc[head] + beta * acc[tail])
    disp = np.empty_like(acc)
    disp[first] = x0
    disp[tail] = along(x0) + np.cumsum(dx, axis=axis)
    return vel, disp
