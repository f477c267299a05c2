"""A profile check of the headline's interval: the MAP cost along f1 at the Laplace interval's ends.

The Laplace interval (:func:`vbisi.inverse._intervals.laplace_uncertainty`) is the curvature of
the MAP cost at the optimum, by Gauss-Newton (``J'J``). In a valley that is not quadratic, or
where the residual is large enough that ``J'J`` overstates the curvature, it is too narrow and a
wrong f1 reads as ``determined``. :func:`profile_f1` holds f1 at each end of its 95 % interval
by one more residual row (:class:`~vbisi.inverse.prior.PinnedPrior`), refits the rest briefly,
and where the MAP cost rose by less than the chi-square(1) 95 % point :data:`PROFILE_LEVEL` it
moves that end out to where the profile reaches it (a few secant steps, bounded) and widens the
intervals to hold the quantities' values there. Where both ends rise by at least that (less
:data:`PROFILE_TOL`), the intervals are left as they are (bit for bit). It runs after the modes'
join, so it only widens.

One crossing (:func:`vbisi.inverse.identify.identify`), or a joint fit of several crossings with
a shared vehicle (``n_theta``: the vector refitted is the joint theta and each crossing's free
nuisances, :class:`~vbisi.inverse.joint.JointProblem`'s; the pin acts on f1 of the shared theta).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from vbisi.inverse._intervals import mark_determined, prior_share, widen_entry, within_shares
from vbisi.inverse._optimizers import Counter, least_squares, penalty
from vbisi.inverse.identifiability import derived_log_gradients, log_modal
from vbisi.inverse.prior import PinnedPrior

PROFILE_LEVEL = 3.841458820694124
"""The chi-square(1) distribution's 95 % point: the rise of the (inflated) MAP cost at the ends
of a 95 % profile interval (``scipy.stats.chi2.ppf(0.95, 1)``)."""
PROFILE_JACOBIANS = 4
"""Jacobians of each brief refit with f1 held (as :data:`vbisi.inverse.identify.COMMON_OFFSET_JACOBIANS`)."""
PROFILE_STEPS = 3
"""Secant steps at most, each side, where an end is moved (each one brief refit)."""
PROFILE_TOL = 0.25
"""Chi-square units: an end is moved where its rise is below :data:`PROFILE_LEVEL` by more than
this, and a moved end is accepted where its rise is within this of it (the held f1 falls short
of its target by a little, :data:`PROFILE_PIN` against the data's pull: a quadratic valley's end
rises by a hair less than the level)."""
PROFILE_GROW = 4.0
"""A step moves an end at most this many times its distance from the estimate (in log f1)."""
PROFILE_REACH = 3.0
"""The farthest an end is moved: this many of f1's prior log-sds from the estimate (1 in log
without a prior); an end that does not reach :data:`PROFILE_LEVEL` there stops there."""
PROFILE_PIN = 0.01
"""The width of the row that holds log f1 at its target during a refit, as a fraction of f1's
Laplace log-sd: the pin carries 10^4 times the information the data and the prior have on
log f1, so the held f1 falls short of its target by about 10^-4 of the distance."""


def posterior_cost(j: float, theta, prior, log_prior, s2: float, known, freq=None) -> float:
    """The MAP cost of ``theta`` whose objective value is ``j``, the data term weighted by
    ``1 / s2``: ``j / s2 + p' Sigma^-1 p`` (+ the measured frequency's row squared),
    ``p = log(theta / prior)``; ``inf`` where ``j`` is not finite.

    With ``s2`` the noise level times the fit check's inflation this is twice the negative
    log posterior density (up to a constant) whose curvature the Laplace interval describes.
    """
    if not np.isfinite(j):
        return np.inf
    # (penalty's prior term at unit data scale: it is 0 without a prior and a frequency, where
    # penalty would also return the data term unscaled; here it is always weighted by 1 / s2)
    return float(j) / s2 + float(penalty(prior, theta, log_prior, 1.0, freq, known)[1])


def narrow(entry: dict) -> bool:
    """Whether a quantity's interval makes a claim the profile check tries: its posterior
    variance at most :data:`~vbisi.inverse.result.DETERMINED_SHARE` of its prior's and its
    log-sd below :data:`~vbisi.inverse.result.DETERMINED_STD_LOG` (what ``determined`` was
    before ``prior_part``). Not ``determined`` itself: an interval that the other parameters'
    priors make narrow (``prior_part`` near 1) is a promise all the same."""
    std_log = float(entry["std_log"])
    return within_shares(prior_share(std_log, entry.get("prior_std_log")), std_log)


def profile_f1(
    unc: dict,
    objective,
    theta: np.ndarray,
    prior: np.ndarray,
    log_prior,
    s2: float,
    freq=None,
    *,
    n_theta: int | None = None,
    level: float = PROFILE_LEVEL,
    jacobians: int = PROFILE_JACOBIANS,
    steps: int = PROFILE_STEPS,
) -> dict:
    """Check f1's 95 % interval by the profile of the MAP cost at its ends; widen it where short.

    Where ``unc["f1_hz"]``'s interval is :func:`narrow`, each end of its ``ci95`` (the Laplace interval,
    joined over other optima by :func:`~vbisi.inverse._intervals.join_modes` where it was: the
    check comes after it, so an interval is never narrower than without it) is tried: from the
    estimate moved there along the Laplace posterior's regression on log f1 (``C g / g'C g``),
    the rest is refitted briefly (:data:`PROFILE_JACOBIANS` Jacobians of least squares) with log
    f1 held by a :class:`~vbisi.inverse.prior.PinnedPrior`, and the rise of
    :func:`posterior_cost` (data weighted by ``1 / (s2 * inflation)``, the fit check's
    inflation, as the Laplace covariance is) over the estimate's is taken. An end whose rise is
    below ``level`` (by more than :data:`PROFILE_TOL`) is moved out by secant steps in
    ``sqrt(rise)`` (at most ``steps``, each at most :data:`PROFILE_GROW` times the distance,
    within :data:`PROFILE_REACH` prior log-sds) to where the rise reaches ``level`` (within
    :data:`PROFILE_TOL`; between two tried points, interpolated). Then every parameter's and
    derived quantity's ``ci95`` is widened to hold its value at that end (f1's end is the
    profile's), its ``std_log`` at least the new half-width in log / 1.96, and
    :func:`mark_determined` is applied again. A refit that finds a lower cost than the
    estimate's makes that the reference of every rise. One crossing's free nuisances are held
    at their values (their own columns are in the Laplace interval, not in the profile); a
    joint fit's (``n_theta``) are refitted with the rest. In place; returns ``unc``.

    Parameters
    ----------
    unc : dict
        :func:`~vbisi.inverse._intervals.laplace_uncertainty`'s intervals (``covariance_log``,
        ``inflation``, ``parameters``, ``derived``).
    objective : Objective or JointProblem
        The objective of the vector refitted: the intervals' own (whitened, nuisances applied,
        as fitted), or a joint fit's problem (with ``n_theta``).
    theta : ndarray
        The estimate (a joint problem's vector: the joint theta, then the free nuisances).
    prior : ndarray
        The prior guess (the fit's reference vector; 1 for each of a joint problem's nuisances).
    log_prior : LogPrior or None
        The fit's prior (a joint problem's: with the nuisances' rows).
    s2 : float
        The noise level of the data term (before the inflation).
    freq : tuple, optional
        A measured bridge frequency (:func:`vbisi.inverse._optimizers.frequency_row`).
    n_theta : int, optional
        The first ``n_theta`` values of ``theta`` are those of ``unc`` (its parameters and
        ``covariance_log``), the rest nuisances refitted at each point (a joint problem's
        ``n_theta``); None: all of them (one crossing).
    level : float
        The rise that ends a 95 % interval (:data:`PROFILE_LEVEL`).
    jacobians, steps : int
        Each refit's Jacobians; the secant steps each side.

    Returns
    -------
    dict
        ``unc``, with ``unc["profile"]``: ``level``, ``inflation``, ``widened`` (bool),
        ``refits``, ``nfev``, ``cpu_s`` (this process's CPU seconds) and per end (``ends``:
        ``lower``, ``upper``) the Laplace end (Hz) and its ``laplace_rise``, the profile's points
        (``f1_hz``, ``rise``), the end kept ``f1_hz`` and whether ``reached`` (the level found)
        and ``moved``. No ``"profile"`` where f1's interval is not narrow or not finite.
    """
    f1 = unc.get("f1_hz")
    if f1 is None or not narrow(f1) or s2 <= 0:
        return unc
    t0 = time.process_time()
    theta = np.asarray(theta, dtype=float)
    n = theta.size if n_theta is None else int(n_theta)
    known = objective.known
    infl = max(1.0, float(unc.get("inflation") or 1.0))
    s2i = s2 * infl
    counter = Counter(objective)
    lf0 = log_modal(theta[:n], known)[0]
    cov = np.asarray(unc["covariance_log"], dtype=float)
    g = derived_log_gradients(theta[:n], known)["f1_hz"][1]
    var = float(g @ cov @ g)
    if not np.isfinite(var) or var <= 0:
        return unc
    direction = cov @ g / var  # d log(theta) per d log f1 under the Laplace posterior
    if n < theta.size:  # a joint problem's nuisances start each refit at their values
        direction = np.concatenate([direction, np.zeros(theta.size - n)])
    c0 = posterior_cost(counter.value(theta), theta, prior, log_prior, s2i, known, freq)
    prior_sd = f1.get("prior_std_log")
    reach = PROFILE_REACH * prior_sd if prior_sd else 1.0

    reference = np.asarray(prior, dtype=float)

    def log_f1(p: np.ndarray) -> float:
        return log_modal((reference * np.exp(p))[:n], known)[0]

    def point(d: float):
        """(log f1 - lf0, cost, theta) of the brief refit with log f1 held at lf0 + d."""
        start = theta * np.exp(direction * d)
        pin = PinnedPrior(log_prior, theta.size, log_f1, lf0 + d, PROFILE_PIN * np.sqrt(var))
        th = least_squares(counter, prior, start, known, jacobians * (theta.size + 1), log_prior=pin, s2=s2i,
                           freq=freq)[0]  # fmt: skip
        cost = posterior_cost(counter.value(th), th, prior, log_prior, s2i, known, freq)
        return log_modal(th[:n], known)[0] - lf0, cost, th

    ends: dict[str, list] = {}
    for side, edge in (("lower", f1["ci95"][0]), ("upper", f1["ci95"][1])):
        d = float(np.log(edge) - lf0)
        if not np.isfinite(d) or d == 0:
            return unc
        ends[side] = [point(d)]
    ref = min(c0, *(p[1] for pts in ends.values() for p in pts))
    for side, pts in ends.items():  # move the short ends out
        sign = -1.0 if side == "lower" else 1.0
        for _ in range(steps):
            pts.sort(key=lambda p: abs(p[0]))
            d = [abs(p[0]) for p in pts]
            z = [np.sqrt(max(p[1] - ref, 0.0)) for p in pts]
            rises = [p[1] - ref for p in pts]
            if rises[0] >= level - PROFILE_TOL or any(abs(r - level) <= PROFILE_TOL for r in rises):
                break
            above = [k for k, r in enumerate(rises) if r >= level]
            if above:  # bracketed: the secant in sqrt(rise) between the last below and the first above
                k = above[0]
                w = (np.sqrt(level) - z[k - 1]) / (z[k] - z[k - 1])
                dn = d[k - 1] + w * (d[k] - d[k - 1])
            else:  # beyond the farthest: the secant through it and the one before (the estimate first)
                if d[-1] >= reach * (1 - 1e-3):  # (a held f1 falls a hair short of the reach)
                    break
                d1, z1 = (0.0, 0.0) if len(pts) < 2 else (d[-2], z[-2])
                slope = (z[-1] - z1) / (d[-1] - d1) if d[-1] > d1 else 0.0
                far = d[-1] * PROFILE_GROW
                dn = far if slope <= 0 else min(far, d[-1] + (np.sqrt(level) - z[-1]) / slope)
                dn = min(dn, reach)
            pts.append(point(sign * float(dn)))
            ref = min(ref, pts[-1][1])
    out: dict[str, Any] = {"level": level, "inflation": infl, "widened": False, "ends": {}}
    lo, hi = f1["ci95"]
    for side, pts in ends.items():
        pts.sort(key=lambda p: abs(p[0]))
        rises = [p[1] - ref for p in pts]
        end = _end(pts, rises, level)
        info = {
            "laplace_f1_hz": float(lo if side == "lower" else hi),
            "laplace_rise": float(rises[0]),
            "points": [
                {"f1_hz": float(np.exp(lf0 + p[0])), "rise": float(r)}
                for p, r in zip(pts, rises, strict=True)
            ],
            "moved": False,
            "reached": bool(max(rises) >= level - PROFILE_TOL),
        }
        lt, th_end = end
        edge = float(np.log(lo if side == "lower" else hi) - lf0)
        if rises[0] < level - PROFILE_TOL and abs(lt) > abs(edge):  # the end lies beyond Laplace's
            info["moved"] = True
            info["f1_hz"] = float(np.exp(lf0 + lt))
            _widen(unc, th_end[:n], float(np.exp(lf0 + lt)), known)
            out["widened"] = True
        out["ends"][side] = info
    out["refits"] = sum(len(p) for p in ends.values())
    out["nfev"] = counter.nfev
    out["cpu_s"] = time.process_time() - t0
    unc["profile"] = out
    if out["widened"]:
        mark_determined(unc)
    return unc


def _end(pts, rises, level):
    """(log f1 shift, theta) of an end: interpolated in sqrt(rise) between the last point below
    ``level`` and the first at or above it; else extrapolated so through the two farthest,
    where the farthest is within :data:`PROFILE_TOL` below ``level``; else the farthest point
    tried (an end that stopped short)."""
    z = [np.sqrt(max(r, 0.0)) for r in rises]
    for k in range(1, len(pts)):
        if rises[k] >= level > rises[k - 1]:
            w = (np.sqrt(level) - z[k - 1]) / (z[k] - z[k - 1])
            return _between(pts[k - 1], pts[k], w)
    if rises[0] >= level:  # the first point already reaches it: the Laplace end's own
        return pts[0][0], pts[0][2]
    if len(pts) > 1 and rises[-1] >= level - PROFILE_TOL and z[-1] > z[-2]:
        return _between(pts[-2], pts[-1], (np.sqrt(level) - z[-2]) / (z[-1] - z[-2]))
    return pts[-1][0], pts[-1][2]


def _between(a, b, w: float):
    """(log f1 shift, theta) at ``w`` of the way from profile point ``a`` to ``b`` (in log)."""
    d = (1 - w) * a[0] + w * b[0]
    return d, np.exp((1 - w) * np.log(a[2]) + w * np.log(b[2]))


def _widen(unc: dict, theta_end: np.ndarray, f1_end: float, known) -> None:
    """Every parameter's and derived quantity's ``ci95`` widened to hold its value at
    ``theta_end`` (f1's to ``f1_end``), ``std_log`` at least the half-width in log / 1.96."""
    values = {"parameters": dict(zip(unc["parameters"], theta_end, strict=True))}
    values["derived"] = {k: v for k, (v, _) in derived_log_gradients(theta_end, known).items()}
    values["derived"]["f1_hz"] = f1_end
    for group, vals in values.items():
        for name, v in vals.items():
            entry = unc[group].get(name)
            if entry is None or not np.isfinite(v) or v <= 0:
                continue
            widen_entry(entry, float(v), float(v))
