"""Nuisance parameters of an identification: a position offset, a GPS latency, a speed scale.

:class:`Nuisance` says which are fixed and which free (``[nuisance]`` of the identification
file); :func:`nuisance_objective` is an objective of the positions they correct;
:func:`profile_nuisance` (Gauss-Newton on the profile over inner fits, the default) and
:func:`joint_nuisance` (extra parameters of one least-squares fit) estimate the free ones with
theta (:data:`NUISANCE_METHODS`, :func:`vbisi.inverse.identify.identify`'s ``nuisance_method``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from vbisi.errors import InputError
from vbisi.inverse._optimizers import Counter, budget_left, frequency_row, least_squares, log_bounds
from vbisi.inverse.identifiability import derived_log_gradients
from vbisi.inverse.objective import Objective
from vbisi.model.params import is_feasible

NUISANCE_NAMES = ("offset_m", "latency_s", "speed_scale")
"""The nuisance parameters, in the order of :meth:`Nuisance.values` (result.json's keys)."""


NUISANCE_STEPS = (0.01, 0.002, 1e-3)
"""Central-difference steps of the residual's derivative in each nuisance (m, s, 1)."""


NUISANCE_TOL = (1e-3, 1e-4, 5e-5)
"""A nuisance step below these (m, s, 1; ~1 mm of position) ends the Gauss-Newton search."""


OFFSET_STEP = NUISANCE_STEPS[0]
"""m: central-difference step of the residual's derivative in the offset (its interval)."""


@dataclass(frozen=True)
class Nuisance:
    """Nuisance parameters estimated with theta (``[nuisance]`` of the identification file).

    All three only move where the bridge is relative to the axles
    (:func:`vbisi.inverse.objective.bridge_positions`,
    :meth:`vbisi.inverse.objective.Objective.with_nuisance`).
    A number fixes one; ``"free"`` estimates it with theta under a Gaussian prior.

    Attributes
    ----------
    offset : "free" or float
        Common along-track offset of both axles, m: the axles were ``offset`` further along
        than the positions say (a GPS bias). Prior N(0, ``offset_sigma``^2).
    offset_sigma : float
        Prior standard deviation of a free offset, m (the crossing's position uncertainty).
    latency : "free" or float
        GPS-to-accelerometer time offset, s: the fixes were stamped ``latency`` late, so the
        bridge sees the positions ``latency`` later (``x(t + latency)``). Prior
        N(0, ``latency_sigma``^2) (what preprocessing left of the receiver latency). At
        constant speed it is the offset ``v latency``: the priors tell them apart (their
        correlation is reported).
    latency_sigma : float
        s.
    speed_scale : "free" or float
        Scale of the distance travelled about mid-span (the axles' mean position
        ``L/2 + s (xbar - L/2)``); default 1 (fixed). Prior N(1, ``speed_scale_sigma``^2).
    speed_scale_sigma : float
    """

    offset: str | float = 0.0
    offset_sigma: float = 0.5
    latency: str | float = 0.0
    latency_sigma: float = 0.2
    speed_scale: str | float = 1.0
    speed_scale_sigma: float = 0.02

    def __post_init__(self):
        for name in ("offset", "latency", "speed_scale"):
            value = getattr(self, name)
            if isinstance(value, str):
                if value != "free":
                    raise InputError(f"must be 'free' or a number, got {value!r}", field=f"nuisance.{name}")
            elif isinstance(value, bool) or not np.isfinite(float(value)):
                raise InputError("must be finite", field=f"nuisance.{name}")
            sig = getattr(self, name + "_sigma")
            if isinstance(sig, bool) or not (np.isfinite(float(sig)) and float(sig) > 0):
                raise InputError("must be > 0", field=f"nuisance.{name}_sigma")
        if not isinstance(self.speed_scale, str) and not 0.5 < float(self.speed_scale) < 2.0:
            raise InputError(f"must be in (0.5, 2), got {self.speed_scale!r}", field="nuisance.speed_scale")

    @property
    def offset_free(self) -> bool:
        return isinstance(self.offset, str)

    def free(self) -> tuple[int, ...]:
        """Indices (into :data:`NUISANCE_NAMES`) of the free nuisances."""
        vals = (self.offset, self.latency, self.speed_scale)
        return tuple(i for i, v in enumerate(vals) if isinstance(v, str))

    def values(self) -> np.ndarray:
        """(offset, latency, speed_scale): the fixed values, the prior means of the free ones."""
        vals = (self.offset, self.latency, self.speed_scale)
        return np.array(
            [m if isinstance(v, str) else float(v) for v, m in zip(vals, (0.0, 0.0, 1.0), strict=True)]
        )

    def means(self) -> np.ndarray:
        """Prior means (0 m, 0 s, 1)."""
        return np.array([0.0, 0.0, 1.0])

    def sigmas(self) -> np.ndarray:
        return np.array([self.offset_sigma, self.latency_sigma, self.speed_scale_sigma], dtype=float)

    def road(self) -> bool:
        """Whether a latency or a speed scale is free or fixed away from neutral: then every
        correction also re-registers the axles' roads (:meth:`Objective.with_nuisance`)."""
        v = self.values()
        return bool({1, 2} & set(self.free())) or v[1] != 0.0 or v[2] != 1.0

    def moves(self) -> bool:
        """Whether any nuisance is free or fixed away from its neutral value."""
        return bool(self.free()) or bool(np.any(self.values() != self.means()))


def nuisance_objective(objective: Objective, values, road: bool = False) -> Objective:
    """``objective`` (of the measured positions) with the positions corrected by ``values``
    (offset m, latency s, speed scale; :data:`NUISANCE_NAMES` order); ``road``:
    :meth:`Nuisance.road` (:meth:`vbisi.inverse.objective.Objective.with_nuisance`)."""
    d, tau, s = (float(v) for v in values)
    return objective.with_nuisance(d, tau, s, road=road)


def nuisance_columns(objective: Objective, theta, values, free, road: bool = False) -> np.ndarray:
    """d residual / d nuisance at ``theta`` for the free indices (central differences), (m, k).

    ``objective`` is the uncorrected one (its measured positions); ``values`` the full
    nuisance vector at which to differentiate.
    """
    values = np.asarray(values, dtype=float)
    cols = []
    for i in free:
        h = NUISANCE_STEPS[i]
        e = np.zeros(3)
        e[i] = h
        rp = nuisance_objective(objective, values + e, road).residual(theta)
        rm = nuisance_objective(objective, values - e, road).residual(theta)
        cols.append((rp - rm) / (2 * h))
    return np.column_stack(cols) if cols else np.zeros((objective.grid.size, 0))


def profile_offset(
    objective, counter, prior, theta0, known, budget, sigma, *, log_prior=None, s2=0.0, freq=None
):
    """A free offset alone by :func:`profile_nuisance`.

    Returns ``(offset, theta, fun, nit, ok, msg, extra)``.
    """
    values, *rest = profile_nuisance(
        objective, counter, prior, theta0, known, budget, Nuisance(offset="free", offset_sigma=sigma),
        log_prior=log_prior, s2=s2, freq=freq,
    )  # fmt: skip
    return (float(values[0]), *rest)


def _nuisance_setup(nuisance: Nuisance, prior, log_prior, s2):
    """Free indices, full-vector builder, prior means / widths / weights of the free nuisances,
    and theta's prior precision (zeros without a prior or a noise level)."""
    free = list(nuisance.free())
    base = nuisance.values()
    mean, sig = nuisance.means()[free], nuisance.sigmas()[free]
    lam_n = 1.0 / sig**2 if s2 > 0 else np.zeros(len(free))
    lam = np.zeros((prior.size, prior.size))
    if log_prior is not None and s2 > 0:
        lam = log_prior.precision

    def full(u):
        v = base.copy()
        v[free] = u
        return v

    return free, full, mean, sig, lam_n, lam


def profile_nuisance(
    objective,
    counter,
    prior,
    theta0,
    known,
    budget,
    nuisance: Nuisance,
    *,
    log_prior=None,
    s2=0.0,
    freq=None,
):
    """The free nuisances ``u`` and theta minimising
    ``C(theta, u) = J_u(theta) / s2 + prior(theta) + |(u - u0) / sigma_u|^2``.

    Gauss-Newton on the profile: at an inner optimum theta(u) (least squares on
    :func:`nuisance_objective`, warm-started), the augmented normal equations of
    ``(log theta, u)`` (theta's Jacobian from the inner fit, the nuisances' columns by
    :func:`nuisance_columns`) give the step in ``u`` (each clipped to one prior width) and the
    warm start of the next inner fit; a step that does not lower the cost is halved. Stops when
    every step is below :data:`NUISANCE_TOL` (3-5 inner fits). Without a noise level (plain
    least squares) the cost is J and the nuisances have no prior (a direction the data leave
    free gets the least-norm step). Returns ``(values, theta, fun, nit, ok, msg, extra)`` of the
    best fit, ``values`` the full (offset, latency, speed scale) vector.
    """
    free, full, mean, sig, lam_n, lam = _nuisance_setup(nuisance, prior, log_prior, s2)
    road = nuisance.road()
    ws = 1.0 / s2 if s2 > 0 else 1.0
    tol_u = np.asarray(NUISANCE_TOL)[free]
    trials = []
    nfev0 = counter.nfev

    def inner(u, start, tol=1e-10):
        spent = counter.nfev - nfev0  # the inner fits share the stage's budget
        if trials and spent >= budget:
            return None, np.inf, None
        try:
            obj_u = nuisance_objective(objective, full(u), road)
        except InputError:  # corrected positions off the common grid: not a candidate
            return None, np.inf, None
        c = Counter(obj_u)
        out = least_squares(
            c, prior, start, known, budget_left(budget, spent, prior.size), log_prior=log_prior,
            s2=s2, freq=freq, tol=tol,
        )  # fmt: skip
        counter.nfev += c.nfev
        th, fun = out[0], out[1]
        p = np.log(th / prior)
        cost = fun * ws + float(p @ lam @ p) + float(np.sum(lam_n * (u - mean) ** 2))
        if freq is not None:
            cost += float(np.sum(frequency_row(th, known, freq) ** 2))
        trials.append((full(u).tolist(), float(cost)))
        return obj_u, cost, out

    u = mean.copy()
    obj_u, cost, out = inner(u, theta0)
    k = len(free)
    for _ in range(12):
        th, ex = out[0], out[5]
        m = obj_u.grid.size
        J = np.asarray(ex["jac"])[:m] / ex["scale"]
        r = obj_u.residual(th)
        counter.nfev += 1 + 2 * k
        A = np.column_stack([J, nuisance_columns(objective, th, full(u), free, road)])
        N = A.T @ A * ws + scipy.linalg.block_diag(lam, np.diag(lam_n))
        g = A.T @ r * ws + np.concatenate([lam @ np.log(th / prior), lam_n * (u - mean)])
        if freq is not None:  # the measured frequency's row (it does not depend on u)
            gf = np.concatenate(
                [derived_log_gradients(th, known)["f1_hz"][1] / (freq[1] / freq[0]), np.zeros(k)]
            )
            N = N + np.outer(gf, gf)
            g = g + gf * frequency_row(th, known, freq)[0]
        step = -np.linalg.lstsq(N, g, rcond=1e-12)[0]
        # At most one prior width per step, the direction kept (an offset and a latency can be
        # nearly collinear: clipping each alone would turn the step off their valley).
        shrink = min(1.0, 1.0 / max(float(np.max(np.abs(step[-k:]) / sig)), 1e-300))
        du, dp = step[-k:] * shrink, step[:-k] * shrink
        accepted = False
        for _ in range(4):
            start = th * np.exp(np.clip(dp, -0.5, 0.5))
            start = start if is_feasible(start, known) else th
            cand = inner(u + du, start)
            if cand[1] < cost:
                u, (obj_u, cost, out), accepted = u + du, cand, True
                break
            du, dp = du / 2, dp / 2
        if not accepted or np.all(np.abs(du) < tol_u):
            break
    # The search's fits stop at 1e-10; polish the chosen one as the plain optimizers do.
    polished = inner(u, out[0], tol=1e-15)
    if polished[1] <= cost:
        out = polished[2]
    th, fun, nit, ok, msg, ex = out
    ex = dict(ex)
    ex["nuisance_trials"] = trials
    if free == [0]:
        ex["offset_trials"] = [(t[0], c) for t, c in trials]
    names = "+".join(NUISANCE_NAMES[i] for i in free)
    return full(u), th, fun, nit, ok, f"{msg}; {names} by Gauss-Newton over {len(trials)} fits", ex


def joint_nuisance(
    objective,
    counter,
    prior,
    theta0,
    known,
    budget,
    nuisance: Nuisance,
    *,
    log_prior=None,
    s2=0.0,
    freq=None,
):
    """The free nuisances as extra parameters of one least-squares fit (the alternative to
    :func:`profile_nuisance`; same cost function, same return value).

    Unknowns ``(log(theta / prior), z)`` with ``u = u0 + sigma_u z``; the residual
    ``[r_u(theta) / sqrt(s2), prior rows, frequency row, z]``. Theta's Jacobian columns come
    from the compiled forward differences of the objective at the current ``u``
    (:meth:`vbisi.inverse.compiled.FastResidual.least_squares_jac`), the nuisances' by
    :func:`nuisance_columns`.
    """
    free, full, mean, sig, _, _ = _nuisance_setup(nuisance, prior, log_prior, s2)
    road = nuisance.road()
    n, k = prior.size, len(free)
    lo, hi = log_bounds(prior, known)
    zmax = 8.0
    lo_q, hi_q = np.concatenate([lo, np.full(k, -zmax)]), np.concatenate([hi, np.full(k, zmax)])
    p0 = np.clip(np.log(theta0 / prior), lo + 1e-12, hi - 1e-12)
    q0 = np.concatenate([p0, np.zeros(k)])
    big = 1e3
    use_prior = log_prior is not None and s2 > 0
    use_freq = freq is not None and s2 > 0
    scale = 1.0 / np.sqrt(s2) if s2 > 0 else 1.0
    z_rows = s2 > 0

    def rows(p):
        pr = log_prior.rows(p) if use_prior else np.zeros(0)
        return np.concatenate([pr, frequency_row(prior * np.exp(p), known, freq if use_freq else None)])

    def obj_at(q):
        return nuisance_objective(objective, full(mean + sig * q[n:]), road)

    def fun(q):
        counter.nfev += 1
        try:
            res = obj_at(q).residual(prior * np.exp(q[:n]))
        except InputError:  # corrected positions off the common grid
            res = np.full(m0, np.inf)
        if not np.all(np.isfinite(res)):
            res = np.full(res.size, big / scale)
        return np.concatenate([res * scale, rows(q[:n]), q[n:] if z_rows else np.zeros(0)])

    m0 = obj_at(q0).grid.size
    fast = getattr(objective, "backend", None) == "numba" and objective.input == "direct"

    def jac(q, *args, **kwargs):
        obj = obj_at(q)
        p = q[:n]
        theta = prior * np.exp(p)
        if fast:
            jt = obj.fast.least_squares_jac(prior, (lo, hi), 1e-5, scale=scale, fill=big / scale, extra=rows)(
                p
            )
            counter.nfev += n + 1
        else:
            f0 = np.concatenate([obj.residual(theta) * scale, rows(p)])
            jt = np.empty((f0.size, n))
            for j in range(n):
                e = np.zeros(n)
                e[j] = 1e-6
                fj = np.concatenate([obj.residual(prior * np.exp(p + e)) * scale, rows(p + e)])
                jt[:, j] = (fj - f0) / 1e-6
            counter.nfev += n + 1
        m = obj.grid.size
        jn = np.zeros((jt.shape[0], k))
        jn[:m] = nuisance_columns(objective, theta, full(mean + sig * q[n:]), free, road) * (scale * sig)
        counter.nfev += 2 * k
        top = np.column_stack([jt, jn])
        if not z_rows:
            return top
        return np.vstack([top, np.column_stack([np.zeros((k, n)), np.eye(k)])])

    max_nfev = max(1, int(budget // (n + 1 + 2 * k)))
    sol = scipy.optimize.least_squares(
        fun, q0, jac=jac, bounds=(lo_q, hi_q), method="trf", x_scale=1.0,
        ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=max_nfev,
    )  # fmt: skip
    theta = prior * np.exp(sol.x[:n])
    u = mean + sig * sol.x[n:]
    data = sol.fun[:m0] / scale
    names = "+".join(NUISANCE_NAMES[i] for i in free)
    ex = {"njev": sol.njev, "map": use_prior, "scale": scale}
    msg = f"{sol.message}; {names} jointly with theta"
    return full(u), theta, float(data @ data), sol.nfev, sol.status > 0, msg, ex


NUISANCE_METHODS = {"profile": profile_nuisance, "joint": joint_nuisance}
