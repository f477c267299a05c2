"""The optimizers of :func:`vbisi.inverse.identify.identify`, their starts, budget and counter.

Shared by one crossing's fit and a joint fit of several (:mod:`vbisi.inverse.joint`'s
problem): every function here takes ``counter.objective`` as a residual function of a
parameter vector and a prior of the same length, whatever it stacks.

- :func:`run_strategy` dispatches on the optimizer's name (:data:`OPTIMIZERS`);
- :func:`least_squares` (TRF in log-parameters, the MAP form with a prior and a noise level;
  for a problem whose Jacobian comes by blocks, the same TRF from its normal equations:
  :func:`trf_blocks`),
  :func:`nelder_mead`, :func:`multistart`, :func:`differential_evolution` and :func:`robust`
  (least squares from the start and from the bridge screen);
- :class:`Counter` counts evaluations against the budget (:func:`budget_left`) and keeps the
  best point seen (:func:`never_worse_than_seen`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.optimize

from vbisi.errors import InputError
from vbisi.inverse.identifiability import log_modal
from vbisi.inverse.objective import Objective
from vbisi.inverse.result import MODE_COST
from vbisi.model.params import VEHICLE_UNKNOWNS, Known, is_feasible

OPTIMIZERS = ("robust", "least-squares", "nelder-mead", "multistart", "differential-evolution")


DEFAULT_OPTIMIZER = "robust"


def draw_start(prior: np.ndarray, spread: float, rng: np.random.Generator, known: Known) -> np.ndarray:
    """A start drawn uniformly in ``prior * (1 +- spread)`` (paper: 0.8-1.2), kept feasible."""
    if not 0 <= spread < 1:
        raise InputError(f"must be in [0, 1), got {spread!r}", field="method.start_spread")
    for _ in range(1000):
        start = prior * rng.uniform(1 - spread, 1 + spread, size=prior.size)
        if is_feasible(start, known):
            return start
    raise InputError("no feasible start found around the prior", field="prior")


def log_bounds(prior: np.ndarray, known: Known, width: float = np.log(1e3)):
    lo = np.full(prior.size, -width)
    hi = np.full(prior.size, width)
    # d1 < D and mu1 + mu2 < M: keep each mass below M/2 and d1 below D.
    hi[0] = min(hi[0], np.log(known.D * (1 - 1e-9) / prior[0]))
    for i in (5, 6):
        hi[i] = min(hi[i], np.log(0.5 * known.M * (1 - 1e-9) / prior[i]))
    return lo, hi


class Counter:
    """Wraps an objective function: counts, tracks the best value, reports to a callback."""

    def __init__(self, objective: Objective, callback=None):
        self.objective = objective
        self.callback = callback
        self.best = np.inf
        self.best_x: np.ndarray | None = None
        self.nfev = 0

    def residual(self, theta: np.ndarray) -> np.ndarray:
        res = self.objective.residual(theta)
        self._track(theta, float(res @ res) if np.all(np.isfinite(res)) else np.inf)
        return res

    def value(self, theta: np.ndarray) -> float:
        j = self.objective(theta)
        self._track(theta, j)
        return j

    def _track(self, theta, j):
        self.nfev += 1
        if j < self.best:
            self.best, self.best_x = j, np.array(theta, dtype=float)
        if self.callback is not None:
            self.callback(self.nfev, self.best)


def least_squares(
    counter: Counter, prior, start, known, max_evaluations, *, log_prior=None, s2=0.0, freq=None, tol=1e-15
):
    """TRF least squares in p = log(theta / prior); a MAP estimate when ``log_prior`` is set.

    The MAP residual is ``[r(theta) / sqrt(s2), W p]`` with ``W'W = Sigma^-1`` the
    :class:`~vbisi.inverse.prior.LogPrior`'s whitening rows: a log-normal prior centred
    on the prior guess, and the data term scaled so that its noise part has the expectation
    ``n_eff`` of a chi-square (see :mod:`vbisi.inverse.noise`). A measured bridge frequency ``freq``
    appends :func:`frequency_row` (the data term then scaled the same way, prior or not).
    """
    lo, hi = log_bounds(prior, known)
    p0 = np.clip(np.log(start / prior), lo + 1e-12, hi - 1e-12)
    big = 1e3
    use_prior = log_prior is not None and s2 > 0
    use_freq = freq is not None and s2 > 0
    scale = 1.0 / np.sqrt(s2) if use_prior or use_freq else 1.0
    check_prior_size(log_prior, prior.size)

    def rows(p):
        prior_rows = log_prior.rows(p) if use_prior else np.zeros(0)
        return np.concatenate(
            [prior_rows, frequency_row(prior * np.exp(p), known, freq if use_freq else None)]
        )

    def fun(p):
        res = counter.residual(prior * np.exp(p))
        if not np.all(np.isfinite(res)):
            res = np.full(res.size, big / scale)
        if use_prior or use_freq:
            return np.concatenate([res * scale, rows(p)])
        return res

    n = prior.size
    # least_squares counts only function calls for max_nfev with a finite-difference Jacobian:
    # each Jacobian costs n more evaluations, so convert the evaluation budget.
    max_nfev = max(1, int(max_evaluations // (n + 1)))
    diff_step = 1e-5
    jac: Any = "2-point"
    objective = counter.objective
    own_jac = getattr(objective, "least_squares_jac", None)  # a joint problem's, per crossing
    if own_jac is not None or (
        getattr(objective, "backend", None) == "numba" and objective.input == "direct"
    ):
        # The same forward differences as "2-point", all n + 1 residuals in one parallel call.
        fast_jac = (own_jac or objective.fast.least_squares_jac)(
            prior, (lo, hi), diff_step, scale=scale, fill=big / scale,
            extra=rows if use_prior or use_freq else None,
        )  # fmt: skip

        def jac(p, *args, **kwargs):
            counter.nfev += n + 1
            return fast_jac(p)

    blocks = getattr(objective, "structured_jac", None)
    if blocks is not None and getattr(objective, "structured", False):
        # A joint problem of many crossings: its Jacobian by blocks, the step from J'J and J'f
        # (never the dense (N m, n) matrix nor its SVD).
        parts = blocks(
            prior, (lo, hi), diff_step, scale=scale, fill=big / scale,
            extra=rows if use_prior or use_freq else None,
        )  # fmt: skip

        def block_jac(p):
            counter.nfev += n + 1
            return parts(p)

        x, f, nfev, njev, status, message = trf_blocks(fun, block_jac, p0, lo, hi, tol, max_nfev)
        theta = prior * np.exp(x)
        data = f[: counter.objective.grid.size] / scale
        extra = {"njev": njev, "map": use_prior, "scale": scale, "p": x}
        return theta, float(data @ data), nfev, status > 0, message, extra
    sol = scipy.optimize.least_squares(
        fun,
        p0,
        jac=jac,
        bounds=(lo, hi),
        method="trf",
        x_scale=1.0,
        ftol=tol,
        xtol=tol,
        gtol=tol,
        max_nfev=max_nfev,
        diff_step=diff_step,
    )
    theta = prior * np.exp(sol.x)
    m = counter.objective.grid.size
    data = sol.fun[:m] / scale
    extra = {"njev": sol.njev, "jac": np.asarray(sol.jac), "map": use_prior, "scale": scale, "p": sol.x}
    return theta, float(data @ data), sol.nfev, sol.status > 0, sol.message, extra


def trf_blocks(fun, jac, x0, lb, ub, tol, max_nfev):
    """:func:`scipy.optimize.least_squares`' TRF (bounds, ``x_scale=1``, the exact trust-region
    solver, linear loss) for a Jacobian given by blocks: the same iterates from ``J'J`` and ``J'f``.

    The exact solver needs of ``J`` only its SVD's ``s``, ``V`` and ``U'f`` (of the scaled,
    augmented matrix ``[J d; diag(c)^(1/2)]``) and the quadratic model ``|J_h p|^2``: all of them
    are those of the square ``R`` with ``R'R = J'J`` (``R = sqrt(w) V'`` of ``J'J = V w V'``),
    ``U'f`` being ``s^-1 V' (d J'f)``. So each step costs O(n^3) besides forming ``J'J``
    (``jac(p).gram()``, e.g. :class:`vbisi.inverse.joint.JointJacobian`'s, O(N) per run's columns)
    instead of the dense (N m, n) matrix's SVD. The loop is scipy's ``trf_bounds`` (scipy 1.17)
    with those substitutions.

    Returns
    -------
    (x, f, nfev, njev, status, message)
        ``status`` as :func:`scipy.optimize.least_squares`' (0: the evaluation budget spent).
    """
    from scipy.optimize._lsq.common import (
        CL_scaling_vector,
        check_termination,
        make_strictly_feasible,
        solve_lsq_trust_region,
        update_tr_radius,
    )
    from scipy.optimize._lsq.trf import select_step

    x = make_strictly_feasible(np.asarray(x0, dtype=float), lb, ub)  # as least_squares does
    f = np.asarray(fun(x), dtype=float)
    nfev, njev = 1, 1
    J = jac(x)
    n = x.size
    cost = 0.5 * float(f @ f)
    A, g = J.gram(), J.rmatvec(f)
    v, dv = CL_scaling_vector(x, g, lb, ub)
    Delta = float(np.linalg.norm(x / v**0.5)) or 1.0
    alpha, status = 0.0, None
    while True:
        v, dv = CL_scaling_vector(x, g, lb, ub)
        g_norm = float(np.linalg.norm(g * v, ord=np.inf))
        if g_norm < tol:
            status = 1
        if status is not None or nfev == max_nfev:
            break
        d = v**0.5
        diag_h = g * dv
        g_h = d * g
        w, V = np.linalg.eigh(A)
        R = np.sqrt(np.clip(w, 0.0, None))[:, None] * V.T  # R'R = J'J
        R_h = R * d
        _, sv, Vt = np.linalg.svd(np.vstack([R_h, np.diag(diag_h**0.5)]), full_matrices=False)
        Vs = Vt.T
        with np.errstate(divide="ignore", invalid="ignore"):
            uf = np.where(sv > 0, (Vt @ g_h) / sv, 0.0)
        theta = max(0.995, 1 - g_norm)
        actual_reduction = -1.0
        while actual_reduction <= 0 and nfev < max_nfev:
            p_h, alpha, _ = solve_lsq_trust_region(n, 2 * n, uf, sv, Vs, Delta, initial_alpha=alpha)
            p = d * p_h
            step, step_h, predicted_reduction = select_step(
                x, R_h, diag_h, g_h, p, p_h, d, Delta, lb, ub, theta
            )
            x_new = make_strictly_feasible(x + step, lb, ub, rstep=0)
            f_new = np.asarray(fun(x_new), dtype=float)
            nfev += 1
            step_h_norm = float(np.linalg.norm(step_h))
            if not np.all(np.isfinite(f_new)):
                Delta = 0.25 * step_h_norm
                continue
            cost_new = 0.5 * float(f_new @ f_new)
            actual_reduction = cost - cost_new
            Delta_new, ratio = update_tr_radius(
                Delta, actual_reduction, predicted_reduction, step_h_norm, step_h_norm > 0.95 * Delta
            )
            status = check_termination(
                actual_reduction, cost, float(np.linalg.norm(step)), float(np.linalg.norm(x)), ratio, tol, tol
            )
            if status is not None:
                break
            alpha *= Delta / Delta_new
            Delta = Delta_new
        if actual_reduction > 0:
            x, f, cost = x_new, f_new, cost_new
            J = jac(x)
            njev += 1
            A, g = J.gram(), J.rmatvec(f)
    status = 0 if status is None else status
    return x, f, nfev, njev, status, _TRF_MESSAGES.get(status, "")


_TRF_MESSAGES = {
    0: "The maximum number of function evaluations is exceeded.",
    1: "`gtol` termination condition is satisfied.",
    2: "`ftol` termination condition is satisfied.",
    3: "`xtol` termination condition is satisfied.",
    4: "Both `ftol` and `xtol` termination conditions are satisfied.",
}
"""scipy.optimize.least_squares' messages of its statuses."""


def penalty(prior, theta, log_prior, s2, freq=None, known=None):
    """The MAP prior term and data scale for the scalar optimizers (1, 0 without a prior).

    A measured bridge frequency ``freq`` adds the square of :func:`frequency_row`.
    """
    if (log_prior is None and freq is None) or s2 <= 0:
        return 1.0, 0.0
    pen = 0.0 if log_prior is None else log_prior.cost(np.log(theta / prior))
    return 1.0 / s2, pen + float(np.sum(frequency_row(theta, known, freq) ** 2))


def frequency_row(theta, known, freq) -> np.ndarray:
    """A measured first bridge frequency as one residual row (none when ``freq`` is None).

    ``freq = (f_meas, std)`` in Hz gives ``(log f1(theta) - log f_meas) / (std / f_meas)``:
    a log-normal likelihood of the measurement (:mod:`vbisi.field.modal` measures it).

    ``theta`` may be longer than one crossing's vector: in a joint problem's vector
    ``[theta_joint, nuisances]`` the bridge's ``3 + Ne`` unknowns start at ``freq[2]`` when
    ``freq = (f_meas, std, start)`` (after every crossing's vehicle when the vehicle is not
    shared), else right after the first vehicle (index 9, as in one crossing's vector and a
    joint vector with a shared vehicle); whatever follows them (the nuisances) is ignored.
    """
    if freq is None:
        return np.zeros(0)
    f_meas, std = freq[0], freq[1]
    theta = np.asarray(theta, dtype=float)
    nv = len(VEHICLE_UNKNOWNS)
    at = int(freq[2]) if len(freq) > 2 else nv
    single = np.concatenate([theta[:nv], theta[at : at + 3 + known.n_elements]])
    if known.cu_identified:  # an identified tyre damping (last in theta) leaves the modes alone
        single = np.concatenate([single, [1.0, 1.0]])
    return np.array([(log_modal(single, known)[0] - np.log(f_meas)) / (std / f_meas)])


def nelder_mead(counter: Counter, prior, start, known, max_evaluations, *, log_prior=None, s2=0.0, freq=None):
    def fun(x):
        theta = prior * x
        j = counter.value(theta)
        if not np.isfinite(j):
            return j
        scale, pen = penalty(prior, theta, log_prior, s2, freq, known)
        return j * scale + pen

    sol = scipy.optimize.minimize(
        fun,
        start / prior,
        method="Nelder-Mead",
        options={"adaptive": True, "maxfev": int(max_evaluations), "xatol": 1e-10, "fatol": 0.0},
    )
    theta = prior * sol.x
    return theta, float(counter.objective(theta)), sol.nit, bool(sol.success), str(sol.message), {}


def ls_worker(args):
    objective, prior, start, known, budget, log_prior, s2, freq = args
    counter = Counter(objective)
    theta, fun, nit, ok, msg, _ = least_squares(
        counter, prior, start, known, budget, log_prior=log_prior, s2=s2, freq=freq
    )
    return theta, fun, counter.nfev, nit, ok, msg


def run_strategy(
    optimizer, counter, prior, start, known, max_evaluations, start_spread, rng, noise, starts, workers, kw
):
    """Run ``optimizer``'s strategy on ``counter.objective`` (one crossing or a joint problem).

    Returns ``(theta, fun, nit, ok, msg, extra)``.
    """
    if optimizer == "robust":
        theta, fun, nit, ok, msg, extra = robust(
            counter, prior, start, known, max_evaluations, start_spread, rng, noise, **kw
        )
    elif optimizer == "least-squares":
        theta, fun, nit, ok, msg, extra = least_squares(counter, prior, start, known, max_evaluations, **kw)
    elif optimizer == "nelder-mead":
        theta, fun, nit, ok, msg, extra = nelder_mead(counter, prior, start, known, max_evaluations, **kw)
    elif optimizer == "multistart":
        theta, fun, nit, ok, msg, extra = multistart(
            counter.objective,
            counter,
            prior,
            start,
            known,
            max_evaluations,
            starts,
            start_spread,
            rng,
            workers,
            **kw,
        )
    else:
        theta, fun, nit, ok, msg, extra = differential_evolution(
            counter, prior, start, known, max_evaluations, start_spread, rng, **kw
        )
    return theta, fun, nit, ok, msg, extra


def check_frequency_measurement(freq, s2: float):
    """``(f_hz, std_hz)`` as floats, or None; it needs a noise level to be weighed against."""
    if freq is None:
        return None
    f, s = (float(v) for v in freq)
    if not (np.isfinite(f) and np.isfinite(s) and f > 0 and s > 0):
        raise InputError(f"needs f1_hz > 0 and std_hz > 0, got {f!r}, {s!r}", field="bridge_measurement")
    if s2 <= 0:
        raise InputError(
            "a measured frequency is weighed against the data's noise: set method.noise_rms",
            field="bridge_measurement",
        )
    return f, s


def check_budget_and_prior_width(max_evaluations: int, log_prior, shape) -> None:
    """Validate the evaluation budget and the prior's size (shared with joint fits; the
    prior's widths are checked where it is built, :mod:`vbisi.inverse.prior`)."""
    if max_evaluations < 1:
        raise InputError("must be >= 1", field="method.max_evaluations")
    check_prior_size(log_prior, int(np.prod(shape)))


def check_prior_size(log_prior, n: int) -> None:
    """A :class:`~vbisi.inverse.prior.LogPrior` (or None) over ``n`` parameters."""
    if log_prior is not None and log_prior.n != n:
        raise InputError(
            f"the prior has {log_prior.n} parameters, the problem {n}", field="method.prior_sigma"
        )


def never_worse_than_seen(counter: Counter, theta, fun, log_prior, s2):
    """Plain least squares reports the best point it evaluated (a MAP fit its own optimum)."""
    if (log_prior is None or s2 <= 0) and counter.best_x is not None and counter.best < fun:
        return counter.best_x, counter.best
    return theta, fun


def multistart(
    objective,
    counter,
    prior,
    start,
    known,
    budget,
    starts,
    spread,
    rng,
    workers,
    *,
    log_prior=None,
    s2=0.0,
    freq=None,
):
    if starts < 1:
        raise InputError("must be >= 1", field="method.starts")
    all_starts = [start] + [draw_start(prior, spread, rng, known) for _ in range(starts - 1)]
    jobs = [(objective, prior, s, known, budget, log_prior, s2, freq) for s in all_starts]
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers) as pool:
            results = list(pool.map(ls_worker, jobs))
    else:
        results = [ls_worker(j) for j in jobs]
    for theta, fun, nfev, *_ in results:
        counter.nfev += nfev
        if fun < counter.best:
            counter.best, counter.best_x = fun, theta
        if counter.callback is not None:
            counter.callback(counter.nfev, counter.best)
    best = int(np.argmin([r[1] for r in results]))
    theta, fun, _, nit, ok, msg = results[best]
    extra = {
        "starts": [
            {"start": s.tolist(), "fun": r[1], "nfev": r[2]} for s, r in zip(all_starts, results, strict=True)
        ]
    }
    return theta, fun, nit, ok, f"best of {starts} starts: {msg}", extra


def differential_evolution(
    counter, prior, start, known, budget, spread, rng, *, log_prior=None, s2=0.0, freq=None
):
    lo = np.log(np.full(prior.size, 1 - spread))
    hi = np.log(np.full(prior.size, 1 + spread))
    _, hi_b = log_bounds(prior, known)
    hi = np.minimum(hi, hi_b)
    lo = np.minimum(lo, hi - 1e-6)

    def fun(p):
        theta = prior * np.exp(p)
        j = counter.value(theta)
        if not np.isfinite(j):
            return 1e300
        scale, pen = penalty(prior, theta, log_prior, s2, freq, known)
        return j * scale + pen

    popsize = 10
    n = prior.size
    de_budget = max(1, int(0.5 * budget))
    maxiter = max(1, de_budget // (popsize * n) - 1)
    sol = scipy.optimize.differential_evolution(
        fun,
        list(zip(lo, hi, strict=True)),
        popsize=popsize,
        maxiter=maxiter,
        polish=False,
        rng=rng,
        x0=np.clip(np.log(start / prior), lo, hi),
        tol=1e-12,
        init="sobol",
    )
    theta0 = prior * np.exp(sol.x)
    remaining = max(n + 1, budget - counter.nfev)
    theta, fun_ls, nit, ok, msg, _ = least_squares(
        counter, prior, theta0, known, remaining, log_prior=log_prior, s2=s2, freq=freq
    )
    return (
        theta,
        fun_ls,
        sol.nit + nit,
        ok,
        f"DE ({sol.nit} generations) + least squares: {msg}",
        {},
    )


def map_cost(
    extra: dict, counter: Counter, theta: np.ndarray, prior, log_prior, s2, freq=None, known=None
) -> float:
    """The MAP objective ``J / s2 + p' Sigma^-1 p``, ``p = log(theta / prior)`` (+ the measured
    frequency's row squared; plain J without a prior or a noise level)."""
    j = counter.objective(theta)
    if (log_prior is None and freq is None) or s2 <= 0:
        return j
    scale, pen = penalty(prior, theta, log_prior, s2, freq, known)
    return j * scale + pen


def robust(counter, prior, start, known, budget, spread, rng, noise, *, log_prior=None, s2=0.0, freq=None):
    """Least squares from ``start`` and again from the bridge screen; the least MAP cost wins.

    The second start is the bridge screen of :func:`vbisi.inverse.varpro.screen_bridge` (its
    vehicle by variable projection). It runs always: on noisy crossings a fit whose misfit the
    noise explains can still sit in a local minimum of the bridge's stiffness-to-mass ratio
    (``benchmarks/calibration.py``: 2 of 24 sessions on the 20 m bridge, f1 18-20 % off with a
    "consistent" misfit; the screen's start finds the lower MAP cost and f1 within 0.6 %).
    (A third, drawn start was measured not to change any outcome of
    ``benchmarks/convergence.py`` and cost ~1 s.)
    """
    from vbisi.inverse.varpro import screen_bridge

    kw = {"log_prior": log_prior, "s2": s2, "freq": freq}
    subset = getattr(counter.objective, "start_subset", None)  # a joint problem of many crossings
    plan = subset(prior, start, log_prior) if subset is not None else None
    if plan is not None:
        return robust_by_subset(counter, plan, prior, known, budget, spread, rng, noise, kw)
    own = getattr(counter.objective, "screen_starts", None)  # a joint problem's (vbisi.inverse.joint)
    # Each run within RUN_JACOBIANS Jacobians: one that stalls in a flat valley does not take
    # the budget of the starts after it.
    cap = min(budget, RUN_JACOBIANS * (prior.size + 1))
    theta, fun, nit, ok, msg, extra = least_squares(counter, prior, start, known, cap, **kw)
    cost0 = map_cost(extra, counter, theta, prior, log_prior, s2, freq, known)
    runs = [{"start": "given", "fun": fun, "map_cost": cost0, "theta": np.array(theta, float)}]
    best = (runs[0]["map_cost"], theta, fun, nit, ok, msg, extra)
    starts = []
    try:
        if own is not None:
            more, info = own(prior)
            starts += more
        else:
            screened, info = screen_bridge(counter.objective, prior)
            starts.append(("screen", screened))
    except (np.linalg.LinAlgError, ValueError):  # pragma: no cover - a degenerate record
        info = None

    def run_from(label, s0) -> bool:
        """One least-squares run from ``s0`` into ``runs`` and ``best``; False when out of budget."""
        nonlocal best
        left = budget - counter.nfev  # the evaluation budget is the whole strategy's
        if left < 2 * (prior.size + 1):
            return False
        th, fu, ni, o, m, ex = least_squares(counter, prior, s0, known, min(left, cap), **kw)
        cost = map_cost(ex, counter, th, prior, log_prior, s2, freq, known)
        runs.append({"start": label, "fun": fu, "map_cost": cost, "theta": np.array(th, float)})
        if cost < best[0]:
            best = (cost, th, fu, ni, o, m, ex)
        return True

    for label, s0 in starts:
        if not run_from(label, s0):
            break
    if info is not None and len(runs) > 1:
        runs[1]["screen"] = info["best"]
    expected = float(getattr(noise, "expected_J", 0.0) or 0.0)
    if own is None and info is not None and s2 > 0 and 0 < best[2] <= SIDE_FIT * expected:
        # (Only where the fit is what the noise explains: under a misfit, e.g. positions whose
        # nuisances are not fitted yet, a better fit of the wrong model is no second mode.)
        # A flat screen: the data's J barely changes with the bridge's scale, so a second
        # mode of f1 can hide on either side of the estimate (a wide prior no longer pulls
        # every start into one). A start from the screen's best point below and above the
        # estimate's f1, where that point's J is within SIDE_COST of the estimate's; the
        # intervals then join the modes as probable as the estimate (_intervals.join_modes).
        for label, s0 in side_starts(counter.objective, prior, info, best[1], best[2], s2, known):
            if not run_from(label, s0):
                break
    _, theta, fun, nit, ok, msg, extra = best
    extra = dict(extra)
    extra["runs"] = runs
    return theta, fun, nit, ok, f"robust ({len(runs)} run{'s' * (len(runs) > 1)}): {msg}", extra


def robust_by_subset(counter, plan, prior, known, budget, spread, rng, noise, kw):
    """:func:`robust` of a joint problem of many crossings, its starts run on a subset of them.

    The starts of :func:`robust` exist to find the basin of the bridge's stiffness-to-mass
    ratio (a least-squares fit from the wrong side of it stops in a local minimum 17 % off) and
    to report second optima (``extra["runs"]``, for :func:`vbisi.inverse._intervals.join_modes`).
    Both are properties of the shared bridge and vehicle, which a subset of the crossings spread
    over the campaign already sees; each full start costs O(N) per Jacobian and its iterations
    grow with N. So: every start on the subset (``plan``, the problem's ``start_subset``), then
    one full least-squares run from the subset's best (its shared parameters and its crossings'
    nuisances, the other crossings' at their prior means); each other optimum of the subset is
    rescored on the full problem (its MAP cost at the best full run moved by the optimum's
    difference from the subset's best, in the log-parameters of the shared parameters and the
    subset's nuisances: an upper bound of that mode's cost, not refitted; the subset's values
    put into the full run instead, or with the other crossings' nuisances at their registered
    values, the bound was ~8e4 or ~8e7 above the best at N = 25 for the same mode, useless) and
    refitted fully from there where that bound lies :data:`SUBSET_GAIN` below the best's, or within
    :data:`vbisi.inverse.result.MODE_COST` of the best full run's cost and its f1 differs
    from the subset's best's by more than :data:`SUBSET_SAME_MODE` (another mode that the
    intervals might join). The subset's evaluations count in ``counter.nfev`` (each is of a
    smaller problem).

    ``plan``: ``(problem, prior, start, log_prior, embed, info)``, the subset's problem, reference
    vector, start and prior, ``embed`` mapping the subset's vector into the full one, and
    ``info`` (a dict: which crossings, of how many) for ``extra["start_subset"]`` (with the
    subset's evaluations, ``nfev``).
    """

    problem, sub_prior, sub_start, sub_log_prior, embed, info = plan
    base, callback = counter.nfev, counter.callback
    report = None if callback is None else (lambda n, best: callback(base + n, counter.best))
    sub = Counter(problem, report)
    sub_kw = {**kw, "log_prior": sub_log_prior}
    *_, sub_extra = robust(sub, sub_prior, sub_start, known, budget, spread, rng, noise, **sub_kw)
    counter.nfev += sub.nfev
    found = sorted(sub_extra["runs"], key=lambda r: r["map_cost"])
    n_theta = getattr(counter.objective, "n_theta", prior.size)

    def f1_log(x) -> float:
        return float(log_modal(np.asarray(x, dtype=float)[:n_theta], known)[0])

    runs: list[dict] = []
    best: tuple | None = None

    def refit(r, start) -> None:
        nonlocal best
        left = budget_left(budget, counter.nfev, prior.size)
        th, fu, ni, o, m, ex = least_squares(counter, prior, start, known, left, **kw)
        cost = map_cost(ex, counter, th, prior, kw["log_prior"], kw["s2"], kw["freq"], known)
        runs.append({**r, "fun": fu, "map_cost": cost, "theta": np.array(th, float),
                     "subset_map_cost": r["map_cost"], "refit": True})  # fmt: skip
        if best is None or cost < best[0]:
            best = (cost, th, fu, ni, o, m, ex)

    refit(found[0], embed(found[0]["theta"]))
    assert best is not None
    full_best, sub_best = np.array(best[1], dtype=float), np.asarray(found[0]["theta"], dtype=float)
    f1_best = f1_log(sub_best)
    for r in found[1:]:
        # The other optimum carried over as its difference from the subset's best, applied to
        # the best full run (the crossings' offsets share a common shift that only the bridge
        # sees, which differs between the subset's and the full fit: the subset's own values
        # put into the full fit cost ~8e4 more at N = 25, for the same mode).
        ratio = np.asarray(r["theta"], dtype=float) / sub_best
        x = full_best * embed(ratio, np.ones(full_best.size))
        cost = map_cost({}, counter, x, prior, kw["log_prior"], kw["s2"], kw["freq"], known)
        other = abs(f1_log(r["theta"]) - f1_best) > np.log1p(SUBSET_SAME_MODE)
        if cost < best[0] - SUBSET_GAIN or (other and cost - best[0] <= MODE_COST):
            refit(r, x)
        else:
            runs.append({**r, "map_cost": cost, "theta": x, "subset_map_cost": r["map_cost"], "refit": False})
    assert best is not None
    _, theta, fun, nit, ok, msg, extra = best
    extra = dict(extra)
    extra["runs"] = runs
    extra["start_subset"] = {**info, "nfev": sub.nfev}
    label = f"robust ({len(runs)} runs; the starts on {len(info['runs'])} of {info['of']} crossings)"
    return theta, fun, nit, ok, f"{label}: {msg}", extra


SUBSET_GAIN = 1.0
"""A subset's optimum carried over to the full problem is refitted where its MAP cost there lies
at least this (chi-square units) below the best full run's (a lower point than the fit's, by
more than a least-squares stop's scatter of ~0.1 between starts of one mode)."""
SUBSET_SAME_MODE = 1e-3
"""A subset's optimum whose f1 lies within this fraction of the subset's best's is that mode
(as :func:`vbisi.inverse._intervals.rescored_runs` takes it): rescored, not refitted."""


SIDE_COST = 25.0
"""A screen point below or above the estimate's f1 is a start when its projected J exceeds the
estimate's by at most this, in chi-square units (``J / s2``; it is an upper bound of the best J
at that bridge scale, the rest of the bridge not fitted there)."""
SIDE_FIT = 2.0
"""Side starts only where the best fit's J is at most this many times the noise's expected J
(twice a chi-square's mean is beyond its 99.9 % point for the grid's 30-40 effective degrees
of freedom)."""
SIDE_GAP = 0.05
"""A side start's f1 is at least this fraction below or above the estimate's."""


def side_starts(objective, prior, info, theta, fun, s2, known) -> list[tuple[str, np.ndarray]]:
    """Starts from the bridge screen's best grid point below and above ``theta``'s f1, and on
    each side from the best point beyond that one's f1 (``screen-lower-far``,
    ``screen-upper-far``).

    ``info`` is :func:`vbisi.inverse.varpro.screen_bridge`'s (its ``grid`` over the default
    stiffness and mass factors); a side start's vehicle is projected there as the screen's
    is. None where the screen's J on that side exceeds ``fun`` by more than :data:`SIDE_COST`.
    (The far start: on a flat screen the best point of a side can lie in the estimate's own
    basin; the vbi2d truck's noisy 30 m session had optima at f1 -27 %, -13 %, -4 % and +7 %
    within 2.1 of each other in MAP cost, and only the far start reached the upper ones.)
    """
    from vbisi.inverse.varpro import SCREEN_MASS, SCREEN_STIFFNESS, screen_bridge

    grid = np.asarray(info.get("grid", ()), dtype=float)
    if grid.shape != (SCREEN_STIFFNESS.size, SCREEN_MASS.size):
        return []
    f_ratio = np.exp(log_modal(theta, known)[0] - log_modal(prior, known)[0])
    factor = np.sqrt(SCREEN_STIFFNESS[:, None] / SCREEN_MASS[None, :])
    out = []
    for label, sign in (("screen-lower", -1.0), ("screen-upper", 1.0)):
        bound = f_ratio
        for tag in ("", "-far"):
            side = sign * np.log(factor / bound) > np.log1p(SIDE_GAP)
            J = np.where(side & np.isfinite(grid), grid, np.inf)
            i, j = np.unravel_index(int(np.argmin(J)), J.shape)
            if not np.isfinite(J[i, j]) or (J[i, j] - fun) / s2 > SIDE_COST:
                break
            bound = factor[i, j]
            try:
                start, _ = screen_bridge(
                    objective, prior, stiffness=SCREEN_STIFFNESS[[i]], mass=SCREEN_MASS[[j]]
                )
            except (np.linalg.LinAlgError, ValueError):  # pragma: no cover - a degenerate record
                continue
            if is_feasible(start, known):
                out.append((label + tag, start))
    return out


RUN_JACOBIANS = 150
"""Jacobians at most of each least-squares run of the ``"robust"`` strategy (:func:`robust`;
its starts: the given and the screen's, a joint problem's stiffness ladder, the side starts).

One crossing: on the robustness grid's field-like stiff-L30 session with priors 20-30 % off
(``vbisi validate --robustness --quick --prior-draw off20-30``) the given start's run stalled
for 1013 Jacobians, the whole default budget, at f1 +19.9 % (MAP cost 37.9), so the screen's
start never ran; a run from the truth reached MAP cost 30.3 at f1 -2.8 %. The converged runs of
that command's six fits (both prior draws) took 1-78 Jacobians.

A joint problem: on VBI-2D's 4-crossing campaign on the 20 m bridge
(benchmarks/tyre_campaigns.py, c0) the given start's run converged in 36 Jacobians, and the
screen's stalled in a flat valley (its trust region at 6e-6, its MAP cost 120.035 alike after
730 and 1235 function evaluations) and took the whole budget of the starts after it; at 12
crossings the given start's run took it all (docs/robustness.md). Runs that converged there took
10-115 Jacobians (4-8 crossings): 150 leaves the slowest a third more. At a cap of 300 the
12-crossing campaign's four runs each reached it (their MAP costs within 0.01 of each other) at
2.3 times the CPU of the fit without a cap, for the same estimate."""


def joint_budget(max_evaluations: int, n: int, runs: int) -> int:
    """A joint fit's evaluation budget where ``max_evaluations`` is the default: each of its
    ``runs`` least-squares runs :data:`RUN_JACOBIANS` Jacobians of ``n + 1`` evaluations
    (``n`` the joint problem's parameters: the joint theta and every crossing's free nuisances),
    never less than ``max_evaluations``."""
    return max(int(max_evaluations), int(runs) * RUN_JACOBIANS * (int(n) + 1))


def budget_left(total: int, spent: int, n: int) -> int:
    """The evaluations ``spent`` leave of ``total``; a stage started when none are left still
    gets two Jacobians (``n + 1`` evaluations each), so ``total`` is passed by a few Jacobians
    at most."""
    return max(int(total) - spent, 2 * (n + 1))
