"""VBISI identification: optimizers, starts and budgets (paper Sec. 4.5.3; docs/method.md).

One front door, :func:`identify`, dispatching on ``optimizer``:

- ``"robust"`` (default): ``"least-squares"`` from the start and a second least-squares run
  from the bridge screen of :mod:`vbisi.inverse.varpro` (the vehicle by variable projection on a
  grid of bridge stiffness and mass scales); the one with the least MAP cost is kept.
- ``"least-squares"``: :func:`scipy.optimize.least_squares` (trust-region reflective)
  on the residual vector ``F(R1 - R2)`` in log-parameters relative to the prior, with bounds
  that keep theta feasible. It uses the sum-of-squares structure that Nelder-Mead ignores.
- ``"nelder-mead"``: the paper's adaptive Nelder-Mead (Gao & Han 2012) on theta / prior, as
  :func:`scipy.optimize.minimize` implements it.
- ``"multistart"``: ``starts`` least-squares runs from starts drawn in prior x (1 +- spread),
  spread over ``workers`` processes; the best is kept.
- ``"differential-evolution"``: :func:`scipy.optimize.differential_evolution` over
  prior x [1 - spread, 1 + spread] (log-scaled), polished by least squares.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize

from vbisi.base.blas import single_threaded
from vbisi.errors import InputError
from vbisi.inverse.objective import BridgeEstimate, Objective, RoadEstimate
from vbisi.model.bridge import natural_frequencies
from vbisi.model.params import Beam, HalfCar, Known, is_feasible, unpack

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


FIT_SAMPLES = 32
"""Noise realisations propagated at the estimate for the fit check (~0.1 s on one core)."""

OPTIMIZERS = ("robust", "least-squares", "nelder-mead", "multistart", "differential-evolution")
DEFAULT_OPTIMIZER = "robust"
WEIGHTINGS = ("none", "prewhiten", "residual")
"""How the residual is weighted (:func:`identify`'s ``weighting``, ``[method] weighting``)."""
DEFAULT_WEIGHTING = "none"
RESIDUAL_PASSES = 1
"""Refits of ``weighting = "residual"``: each fits the AR filter to the (unwhitened) filtered
residual at the previous optimum and refits from there (docs/robustness.md: one is enough)."""
RESIDUAL_INTERVALS = "hull"
"""Intervals of ``weighting = "residual"``: ``"hull"``, the hull of the weighted fit's and the
unweighted fit's 95 % intervals (a misfit the weighting moves the estimate by is not a
scatter the weighted fit's narrower intervals describe; docs/robustness.md measured them to
cover 68-87 % of the pairs alone), or ``"weighted"``, the weighted fit's own."""


@dataclass(frozen=True)
class IdentificationResult:
    """The outcome of :func:`identify` (SciPy's result vocabulary).

    Attributes
    ----------
    x : ndarray, shape (12 + Ne,)
        Identified theta (order of :func:`vbisi.model.params.parameter_names`).
    names : tuple of str
    vehicle : HalfCar
    beam : Beam
    fun : float
        J at ``x``.
    nfev : int
        Objective evaluations (residual vectors) used.
    nit : int
        Optimizer iterations.
    success : bool
    message : str
    start : ndarray
        The start theta.
    road : RoadEstimate
    bridge : BridgeEstimate
    frequencies_hz : ndarray
        The identified bridge's first natural frequencies, Hz.
    wall_s : float
    optimizer : str
    input : str
    extra : dict
        Optimizer-specific details (e.g. every start of a multistart) and the noise model.
    uncertainty : dict or None
        Standard errors and 95 % intervals (see :func:`identify`), when a noise level is known.
    """

    x: np.ndarray
    names: tuple[str, ...]
    vehicle: HalfCar
    beam: Beam
    fun: float
    nfev: int
    nit: int
    success: bool
    message: str
    start: np.ndarray
    road: RoadEstimate
    bridge: BridgeEstimate
    frequencies_hz: np.ndarray
    wall_s: float
    optimizer: str
    input: str
    extra: dict[str, Any] = field(default_factory=dict)
    uncertainty: dict[str, Any] | None = None

    @property
    def params(self) -> dict[str, float]:
        """Identified parameters by name, plus the derived ``ms`` and ``d2``."""
        out = dict(zip(self.names, self.x.tolist(), strict=True))
        out["ms"] = self.vehicle.ms
        out["d2"] = self.vehicle.d2
        return out


def draw_start(prior: np.ndarray, spread: float, rng: np.random.Generator, known: Known) -> np.ndarray:
    """A start drawn uniformly in ``prior * (1 +- spread)`` (paper: 0.8-1.2), kept feasible."""
    if not 0 <= spread < 1:
        raise InputError(f"must be in [0, 1), got {spread!r}", field="method.start_spread")
    for _ in range(1000):
        start = prior * rng.uniform(1 - spread, 1 + spread, size=prior.size)
        if is_feasible(start, known):
            return start
    raise InputError("no feasible start found around the prior", field="prior")


def _log_bounds(prior: np.ndarray, known: Known, width: float = np.log(1e3)):
    lo = np.full(prior.size, -width)
    hi = np.full(prior.size, width)
    # d1 < D and mu1 + mu2 < M: keep each mass below M/2 and d1 below D.
    hi[0] = min(hi[0], np.log(known.D * (1 - 1e-9) / prior[0]))
    for i in (5, 6):
        hi[i] = min(hi[i], np.log(0.5 * known.M * (1 - 1e-9) / prior[i]))
    return lo, hi


class _Counter:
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


def _least_squares(
    counter: _Counter, prior, start, known, max_evaluations, *, prior_sigma=None, s2=0.0, freq=None, tol=1e-15
):
    """TRF least squares in p = log(theta / prior); a MAP estimate when ``prior_sigma`` is set.

    The MAP residual is ``[r(theta) / sqrt(s2), p / prior_sigma]``: a log-normal prior centred
    on the prior guess, and the data term scaled so that its noise part has the expectation
    ``n_eff`` of a chi-square (see :mod:`vbisi.inverse.noise`). A measured bridge frequency ``freq``
    appends :func:`_frequency_row` (the data term then scaled the same way, prior or not).
    """
    lo, hi = _log_bounds(prior, known)
    p0 = np.clip(np.log(start / prior), lo + 1e-12, hi - 1e-12)
    big = 1e3
    use_prior = prior_sigma is not None and s2 > 0
    use_freq = freq is not None and s2 > 0
    scale = 1.0 / np.sqrt(s2) if use_prior or use_freq else 1.0
    w = np.broadcast_to(np.asarray(prior_sigma if use_prior else 1.0, dtype=float), prior.shape)

    def rows(p):
        prior_rows = p / w if use_prior else np.zeros(0)
        return np.concatenate(
            [prior_rows, _frequency_row(prior * np.exp(p), known, freq if use_freq else None)]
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


def _penalty(prior, theta, prior_sigma, s2, freq=None, known=None):
    """The MAP prior term and data scale for the scalar optimizers (1, 0 without a prior).

    A measured bridge frequency ``freq`` adds the square of :func:`_frequency_row`.
    """
    if (prior_sigma is None and freq is None) or s2 <= 0:
        return 1.0, 0.0
    pen = 0.0 if prior_sigma is None else float(np.sum((np.log(theta / prior) / prior_sigma) ** 2))
    return 1.0 / s2, pen + float(np.sum(_frequency_row(theta, known, freq) ** 2))


def _frequency_row(theta, known, freq) -> np.ndarray:
    """A measured first bridge frequency as one residual row (none when ``freq`` is None).

    ``freq = (f_meas, std)`` in Hz gives ``(log f1(theta) - log f_meas) / (std / f_meas)``:
    a log-normal likelihood of the measurement (:mod:`vbisi.field.modal` measures it).
    """
    if freq is None:
        return np.zeros(0)
    f_meas, std = freq
    return np.array([(_log_modal(theta, known)[0] - np.log(f_meas)) / (std / f_meas)])


def _nelder_mead(
    counter: _Counter, prior, start, known, max_evaluations, *, prior_sigma=None, s2=0.0, freq=None
):
    def fun(x):
        theta = prior * x
        j = counter.value(theta)
        if not np.isfinite(j):
            return j
        scale, pen = _penalty(prior, theta, prior_sigma, s2, freq, known)
        return j * scale + pen

    sol = scipy.optimize.minimize(
        fun,
        start / prior,
        method="Nelder-Mead",
        options={"adaptive": True, "maxfev": int(max_evaluations), "xatol": 1e-10, "fatol": 0.0},
    )
    theta = prior * sol.x
    return theta, float(counter.objective(theta)), sol.nit, bool(sol.success), str(sol.message), {}


def _ls_worker(args):
    objective, prior, start, known, budget, prior_sigma, s2, freq = args
    counter = _Counter(objective)
    theta, fun, nit, ok, msg, _ = _least_squares(
        counter, prior, start, known, budget, prior_sigma=prior_sigma, s2=s2, freq=freq
    )
    return theta, fun, counter.nfev, nit, ok, msg


@single_threaded
def identify(
    objective: Objective,
    prior: np.ndarray,
    *,
    optimizer: str = DEFAULT_OPTIMIZER,
    start: np.ndarray | None = None,
    start_spread: float = 0.2,
    rng: np.random.Generator | int | None = None,
    max_evaluations: int = 20000,
    prior_sigma: float | np.ndarray | None = 0.12,
    noise_rms: str | np.ndarray | None = "auto",
    noise_samples: int = 16,
    starts: int = 8,
    workers: int = 1,
    uncertainty: bool = True,
    callback: Callable[[int, float], None] | None = None,
    nuisance: Nuisance | None = None,
    frequency_measurement: tuple[float, float] | None = None,
    weighting: str = DEFAULT_WEIGHTING,
    nuisance_method: str = "profile",
) -> IdentificationResult:
    """Identify the vehicle and bridge parameters of one crossing.

    Parameters
    ----------
    objective : Objective
        J(theta) of the measured crossing.
    prior : ndarray, shape (12 + Ne,)
        The prior guess of every unknown (order of :func:`vbisi.model.params.parameter_names`).
    optimizer : str
        One of :data:`OPTIMIZERS`.
    start : ndarray, optional
        The start; by default drawn in ``prior * (1 +- start_spread)`` with ``rng``.
    start_spread : float
        Half-width of the start draw (paper: 0.2).
    rng : numpy.random.Generator or int, optional
    max_evaluations : int
        Budget of objective evaluations (per start for ``multistart``).
    prior_sigma : float or ndarray, optional
        Standard deviation of a log-normal prior on each parameter around ``prior``. Default
        0.12 (a prior known within about +-20 %), the identification file's default. None: no
        prior (plain least squares, the paper's estimator).
    noise_rms : "auto", ndarray of shape (4,), or None
        Acceleration noise standard deviations (m/s^2) for the data weight of the MAP
        estimate and the uncertainty; "auto" estimates them from the accelerations'
        high-frequency floor (:func:`vbisi.inverse.noise.estimate_noise_rms`); None: noise-free.
    noise_samples : int
        Monte-Carlo samples of the propagated noise.
    starts, workers : int
        Starts and processes for ``multistart``.
    uncertainty : bool
        Compute standard errors and 95 % intervals (Laplace approximation at the estimate).
    callback : callable, optional
        ``callback(nfev, best_J)`` after each evaluation (in this process).
    nuisance : Nuisance, optional
        A common along-track position offset, a GPS latency and a speed scale, each fixed or
        free (free ones estimated jointly with theta, :func:`_profile_nuisance`; their values,
        intervals and correlations in ``uncertainty["nuisance"]`` and ``extra["nuisance"]``,
        and theta's intervals include their uncertainty). Default: none.
    frequency_measurement : (float, float), optional
        The bridge's first frequency measured on the bridge and its standard error, Hz
        (``[bridge_measurement]``): one more residual row
        ``(log f1(theta) - log f_meas) / (std / f_meas)`` in every optimizer and in the
        uncertainty; needs a noise level (the data term's weight).
    weighting : {"none", "prewhiten", "residual"}
        ``"prewhiten"``: the residual is prewhitened by an AR filter fitted to the noise
        propagated at the prior (:func:`vbisi.inverse.noise.whitening_filter`, applied as the
        objective's last stage, :meth:`~vbisi.inverse.objective.Objective.with_whitening`), so the fit
        is a generalised least squares; ``"residual"``: a feasible GLS in two stages, the
        unweighted fit (nuisances included), then the AR filter fitted to the filtered residual
        at its optimum (:func:`vbisi.inverse.noise.residual_whitening_filter`: noise and model misfit
        together, so a band the model does not explain is down-weighted, not trusted) and
        the fit redone from that optimum on the whitened residual (:data:`RESIDUAL_PASSES`
        times); the noise propagation, the fit check and the intervals then see the whitened
        residual, and the intervals are widened to the hull of the unweighted fit's
        (:data:`RESIDUAL_INTERVALS`). ``"none"``: the filtered residual as it is (an
        unweighted sum of squares). Without a noise level (``noise_rms=None``) nothing is
        whitened. Only objectives with ``with_whitening`` are whitened.
    nuisance_method : {"profile", "joint"}
        How free nuisances are estimated: Gauss-Newton on the profile over inner theta fits
        (:func:`_profile_nuisance`, default) or as extra parameters of one least-squares fit
        (:func:`_joint_nuisance`).

    Returns
    -------
    IdentificationResult
    """
    if optimizer not in OPTIMIZERS:
        raise InputError(
            f"must be one of {', '.join(OPTIMIZERS)}, got {optimizer!r}", field="method.optimizer"
        )
    if getattr(objective, "is_joint", False):  # several crossings of one bridge: vbisi.inverse.joint
        if weighting != "none":
            raise InputError(
                f"weighting {weighting!r} is not available for a joint fit yet", field="method.weighting"
            )
        from vbisi.inverse.joint import _identify_joint

        return _identify_joint(
            objective, prior, optimizer=optimizer, start=start, start_spread=start_spread, rng=rng,
            max_evaluations=max_evaluations, prior_sigma=prior_sigma, noise_rms=noise_rms,
            noise_samples=noise_samples, starts=starts, workers=workers, uncertainty=uncertainty,
            callback=callback, nuisance=nuisance, frequency_measurement=frequency_measurement,
        )  # fmt: skip
    from vbisi.inverse.noise import (
        NoiseModel,
        estimate_noise_rms,
        noise_model,
        propagated_noise,
        residual_whitening_filter,
        whitening_filter,
    )
    from vbisi.inverse.signals import ar_whiten

    t0 = time.perf_counter()
    known = objective.known
    prior = np.asarray(prior, dtype=float)
    if not is_feasible(prior, known):
        raise InputError("the prior is infeasible (every value > 0, mu1 + mu2 < M, d1 < D)", field="prior")
    _check_budget_and_prior_width(max_evaluations, prior_sigma, prior.shape)
    rng = np.random.default_rng(rng)
    start = draw_start(prior, start_spread, rng, known) if start is None else np.asarray(start, float)
    if not is_feasible(start, known):
        raise InputError("the start is infeasible", field="start")
    if isinstance(noise_rms, str):
        if noise_rms != "auto":
            raise InputError(f"must be 'auto' or four numbers, got {noise_rms!r}", field="method.noise_rms")
        noise_rms = estimate_noise_rms(objective.measurement.acc, objective.dt)
    if weighting not in WEIGHTINGS:
        raise InputError(
            f"must be one of {', '.join(WEIGHTINGS)}, got {weighting!r}", field="method.weighting"
        )
    nuisance = Nuisance() if nuisance is None else nuisance
    if nuisance_method not in NUISANCE_METHODS:
        raise InputError(f"must be one of {', '.join(NUISANCE_METHODS)}", field="nuisance_method")
    measured = objective  # the objective of the positions as measured
    free = nuisance.free()
    road = nuisance.road()
    if nuisance.moves():  # fixed values applied; the free ones start at their prior means
        objective = nuisance_objective(measured, nuisance.values(), road)
    # (on the grid the residual will have: a latency or scale's shorter one)
    noise = (
        NoiseModel(np.zeros(4), 0.0, 0.0, 0)
        if noise_rms is None
        else propagated_noise(
            objective if road else measured,
            prior,
            noise_rms,
            np.random.default_rng(rng.integers(2**32)),
            noise_samples,
            keep_samples=weighting in ("prewhiten", "residual"),
        )
    )  # fmt: skip
    whitening = None
    if weighting == "prewhiten" and noise.samples_E is not None and hasattr(objective, "with_whitening"):
        whitening = whitening_filter(noise.samples_E)
        objective = objective.with_whitening(whitening)
        measured = measured.with_whitening(whitening)  # nuisance objectives are built from it
        noise = noise_model(ar_whiten(noise.samples_E, whitening), noise.noise_rms)
    s2 = noise.s2
    freq = _check_frequency_measurement(frequency_measurement, s2)
    counter = _Counter(objective, callback)
    kw = {"prior_sigma": prior_sigma, "s2": s2, "freq": freq}
    theta, fun, nit, ok, msg, extra = _strategy(
        optimizer,
        counter,
        prior,
        start,
        known,
        max_evaluations,
        start_spread,
        rng,
        noise,
        starts,
        workers,
        kw,
    )
    if freq is None:
        theta, fun = _never_worse_than_seen(counter, theta, fun, prior_sigma, s2)
    cols = ()
    fixed = {
        NUISANCE_NAMES[i]: {"value": float(v), "std": 0.0, "fixed": True}
        for i, (v, m0) in enumerate(zip(nuisance.values(), nuisance.means(), strict=True))
        if i not in free and v != m0
    }

    def left(spent):  # every stage shares max_evaluations
        return _budget_left(max_evaluations, spent, prior.size)

    def fit_nuisances(measured, counter, theta, kw, budget):
        """The free nuisances with theta from ``theta``: the fit's outputs, the objective at the
        nuisances found, their Laplace columns and their ``extra["nuisance"]`` entry."""
        values, theta, fun, nit, ok, msg, ex = NUISANCE_METHODS[nuisance_method](
            measured, counter, prior, theta, known, budget, nuisance, **kw
        )
        C = nuisance_columns(measured, theta, values, free, road)
        sig = nuisance.sigmas()
        cols = tuple(
            (NUISANCE_NAMES[i], float(values[i]), C[:, a], float(sig[i])) for a, i in enumerate(free)
        )
        doc = {
            **fixed,
            **{NUISANCE_NAMES[i]: {"value": float(values[i]), "std": None, "ci95": None} for i in free},
        }
        return (theta, fun, nit, ok, msg, ex), nuisance_objective(measured, values, road), cols, doc

    if free:
        (theta, fun, nit, ok, msg, ex), objective, cols, doc = fit_nuisances(
            measured, counter, theta, kw, left(counter.nfev)
        )
        extra = {**extra, **ex, "nuisance_method": nuisance_method, "nuisance": doc}
    elif fixed:
        extra["nuisance"] = fixed
    passes, unc_none = 0, None
    if weighting == "residual" and noise.samples_E is not None and hasattr(objective, "with_whitening"):
        samples_E, nfev = noise.samples_E, counter.nfev
        extra["nfev_unweighted"] = nfev
        if uncertainty and noise.n_eff > 0 and RESIDUAL_INTERVALS == "hull":
            unc_none, _ = _uncertainty(
                objective, theta, prior, prior_sigma, noise, freq, int(rng.integers(2**32)), cols
            )
        for passes in range(1, RESIDUAL_PASSES + 1):
            # The AR filter of what the model does not explain at the current optimum.
            whitening = residual_whitening_filter(objective.with_whitening(None).residual(theta))
            measured = measured.with_whitening(whitening)
            objective = objective.with_whitening(whitening)
            noise = noise_model(ar_whiten(samples_E, whitening), noise.noise_rms)
            s2 = noise.s2
            kw = {"prior_sigma": prior_sigma, "s2": s2, "freq": freq}
            counter = _Counter(objective, callback)
            if free:
                (theta, fun, nit, ok, msg, _), objective, cols, extra["nuisance"] = fit_nuisances(
                    measured, counter, theta, kw, left(nfev)
                )
            else:
                theta, fun, nit, ok, msg, _ = _least_squares(counter, prior, theta, known, left(nfev), **kw)
            nfev += counter.nfev
            msg = f"{msg}; residual-weighted refit {passes}"
        counter.nfev = nfev
        extra["runs"] = _rescored_runs(
            extra.get("runs"), objective, theta, prior, prior_sigma, s2, freq, known
        )
    vehicle, beam = unpack(theta, known)
    unc = None
    fit = None
    if uncertainty and noise.n_eff > 0:
        unc, fit = _uncertainty(
            objective, theta, prior, prior_sigma, noise, freq, int(rng.integers(2**32)), cols
        )
        if unc is not None:
            unc, fit = _join_modes(unc, fit, _other_optima(extra.get("runs")), known)
        if unc is not None and passes and unc_none is not None:
            _hull_intervals(unc, unc_none)
        if unc is not None and "nuisance" in unc:
            extra["nuisance"] = {**fixed, **unc["nuisance"]}
    extra["fit_quality"] = None if fit is None else fit.to_json()
    extra["fit"] = fit
    if freq is not None:
        extra["bridge_measurement"] = {
            "measured_f1_hz": freq[0],
            "measured_std_hz": freq[1],
            "identified_f1_hz": float(natural_frequencies(beam, 1)[0]),
            "residual": float(_frequency_row(theta, known, freq)[0]),
        }
    extra["noise"] = {
        "noise_rms": noise.noise_rms.tolist(),
        "expected_J": noise.expected_J,
        "n_eff": noise.n_eff,
        "s2": s2,
    }
    extra["weighting"] = {"method": weighting if whitening is not None else "none"}
    if whitening is not None:
        extra["weighting"]["ar_order"] = int(whitening.size)
    if passes:
        extra["weighting"]["passes"] = passes
    extra["noise"]["weighting"] = extra["weighting"]["method"]
    extra.pop("jac", None)
    extra.pop("p", None)
    return IdentificationResult(
        x=theta,
        names=objective.names,
        vehicle=vehicle,
        beam=beam,
        fun=fun,
        nfev=counter.nfev,
        nit=int(nit),
        success=bool(ok),
        message=str(msg),
        start=start,
        road=objective.road(theta),
        bridge=objective.bridge(theta),
        frequencies_hz=natural_frequencies(beam, 5),
        wall_s=time.perf_counter() - t0,
        optimizer=optimizer,
        input=objective.input,
        extra=extra,
        uncertainty=unc,
    )


def _strategy(
    optimizer, counter, prior, start, known, max_evaluations, start_spread, rng, noise, starts, workers, kw
):
    """Run ``optimizer``'s strategy on ``counter.objective`` (one crossing or a joint problem).

    Returns ``(theta, fun, nit, ok, msg, extra)``.
    """
    if optimizer == "robust":
        theta, fun, nit, ok, msg, extra = _robust(
            counter, prior, start, known, max_evaluations, start_spread, rng, noise, **kw
        )
    elif optimizer == "least-squares":
        theta, fun, nit, ok, msg, extra = _least_squares(counter, prior, start, known, max_evaluations, **kw)
    elif optimizer == "nelder-mead":
        theta, fun, nit, ok, msg, extra = _nelder_mead(counter, prior, start, known, max_evaluations, **kw)
    elif optimizer == "multistart":
        theta, fun, nit, ok, msg, extra = _multistart(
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
        theta, fun, nit, ok, msg, extra = _differential_evolution(
            counter, prior, start, known, max_evaluations, start_spread, rng, **kw
        )
    return theta, fun, nit, ok, msg, extra


def _check_frequency_measurement(freq, s2: float):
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


def _check_budget_and_prior_width(max_evaluations: int, prior_sigma, shape) -> None:
    """Validate the evaluation budget and the prior's log-width (shared with joint fits)."""
    if max_evaluations < 1:
        raise InputError("must be >= 1", field="method.max_evaluations")
    if prior_sigma is not None:
        ps = np.broadcast_to(np.asarray(prior_sigma, dtype=float), shape)
        if not np.all(np.isfinite(ps)) or np.any(ps <= 0):
            raise InputError("must be > 0", field="method.prior_sigma")


def _never_worse_than_seen(counter: _Counter, theta, fun, prior_sigma, s2):
    """Plain least squares reports the best point it evaluated (a MAP fit its own optimum)."""
    if (prior_sigma is None or s2 <= 0) and counter.best_x is not None and counter.best < fun:
        return counter.best_x, counter.best
    return theta, fun


def _log_modal(theta: np.ndarray, known: Known) -> tuple[float, float]:
    """log f1 (Hz) and log zeta1 (first mode's damping ratio) of theta's bridge."""
    from vbisi.model.bridge import modal_basis

    modes = modal_basis(unpack(theta, known)[1])
    return float(np.log(modes.frequencies_hz[0])), float(np.log(modes.damping_ratios[0]))


def _derived_log_gradients(theta: np.ndarray, known: Known) -> dict[str, tuple[float, np.ndarray]]:
    """Value and d log(q) / d log(theta) of the quantities reported beside the parameters."""
    n = theta.size
    out: dict[str, tuple[float, np.ndarray]] = {}
    lf, lz = _log_modal(theta, known)
    gf, gz = np.zeros(n), np.zeros(n)
    h = 1e-5
    for j in range(9, n):  # only rhoA, alpha, beta and EI change the bridge's modes
        e = np.zeros(n)
        e[j] = h
        f, z = _log_modal(theta * np.exp(e), known)
        gf[j], gz[j] = (f - lf) / h, (z - lz) / h
    out["f1_hz"] = (float(np.exp(lf)), gf)
    out["zeta1"] = (float(np.exp(lz)), gz)
    idx = {name: i for i, name in enumerate(("d1", "cs1", "cs2", "ks1", "ks2", "mu1", "mu2", "ku1", "ku2"))}
    for axle in ("1", "2"):
        for num in ("cs", "mu"):
            g = np.zeros(n)
            g[idx[num + axle]], g[idx["ku" + axle]] = 1.0, -1.0
            out[f"{num}{axle}/ku{axle}"] = (float(theta[idx[num + axle]] / theta[idx["ku" + axle]]), g)
    return out


def _uncertainty(
    objective: Objective, theta, prior, prior_sigma, noise, freq=None, fit_seed=0, nuisance_cols=()
):
    """Laplace approximation of the posterior of log(theta) at the estimate, and the fit check.

    Covariance ``(J'J / s2 + diag(1 / prior_sigma^2))^-1`` with ``J`` the residual's Jacobian
    in log-parameters (:func:`vbisi.inverse.identifiability.log_jacobian`); without a prior the pseudo-inverse
    of the data term (directions the data do not determine get huge intervals, honestly).

    The residual at the estimate is then tested against the null distribution of the fit
    (:func:`vbisi.inverse.noise.fit_check`: :data:`FIT_SAMPLES` noise realisations propagated at the
    estimate and projected by the MAP fit's hat matrix). ``p_eff = tr(J'J / s2 Cov)`` is
    reported (the degrees of freedom the fit absorbed). When the test rejects, the misfit is
    not noise: the data term's weight ``1 / s2`` was too large by the Birge ratio (``J`` over
    its null mean), and the posterior is
    recomputed with ``s2`` scaled by it (the prior's weight unchanged); the intervals widen
    where the data determined the parameters, not where the prior did.

    Returns
    -------
    (dict or None, FitQuality or None)
    """
    from vbisi.inverse.identifiability import log_jacobian
    from vbisi.inverse.noise import fit_check

    known = objective.known
    res = objective.residual(theta)
    if not np.all(np.isfinite(res)):
        return None, None
    jac = log_jacobian(objective, theta)
    jac = np.where(np.isfinite(jac), jac, 0.0)  # a column with no finite difference: no information
    n = theta.size
    lam = np.zeros(n)
    if prior_sigma is not None:
        lam = 1.0 / np.broadcast_to(np.asarray(prior_sigma, float), theta.shape) ** 2
    derived = _derived_log_gradients(theta, known)
    # Free nuisance parameters (a position offset, ...): their columns beside theta's, their
    # Gaussian priors beside theta's, so that theta's intervals carry their uncertainty.
    if nuisance_cols:
        jac = np.column_stack([jac, *[c[2] for c in nuisance_cols]])
        lam = np.concatenate([lam, [1.0 / c[3] ** 2 for c in nuisance_cols]])
    data_info = jac.T @ jac
    prior_info = np.diag(lam)
    if freq is not None:  # the measured frequency's row: gradient of log f1 over its log-std
        g = np.zeros(lam.size)
        g[:n] = derived["f1_hz"][1] / (freq[1] / freq[0])
        prior_info = prior_info + np.outer(g, g)
    cov = np.linalg.pinv(data_info / noise.s2 + prior_info, rcond=1e-14, hermitian=True)
    p_eff = float(np.trace(data_info @ cov) / noise.s2)
    fit = None
    E = _fit_noise_samples(objective, theta, noise, fit_seed)
    if E is not None:
        # The null distribution of the residual at the optimum: noise samples propagated at
        # the estimate and projected by the fit's hat matrix (noise.fit_check).
        step = float(objective.grid[1] - objective.grid[0])
        info = prior_info if np.any(prior_info != 0) else None
        fit = fit_check(res, E, step, jac, noise.s2, info, rng=fit_seed)
        if fit.inflation > 1.0:
            cov = np.linalg.pinv(
                data_info / (noise.s2 * fit.inflation) + prior_info, rcond=1e-14, hermitian=True
            )
    # A direction the data and the prior leave free has a huge variance: cap the log-sd at 10
    # (a factor e^10 either way), which reads as "not determined" without overflowing.
    sd_all = np.sqrt(np.clip(np.diag(cov), 0, None))
    nuis = {}
    gf = derived["f1_hz"][1]
    sd_f1 = float(np.sqrt(max(gf @ cov[:n, :n] @ gf, 0.0)))
    for i, (name, value, _, _) in enumerate(nuisance_cols):
        sd_n = float(sd_all[n + i])
        entry: dict[str, Any] = {
            "value": float(value),
            "std": sd_n,
            "ci95": [value - 1.96 * sd_n, value + 1.96 * sd_n],
        }
        corr = {}  # with the other free nuisances and with (log) f1
        for j, other in enumerate(nuisance_cols):
            if j != i and sd_n > 0 and sd_all[n + j] > 0:
                corr[other[0]] = float(cov[n + i, n + j] / (sd_n * sd_all[n + j]))
        if sd_n > 0 and sd_f1 > 0:
            corr["f1_hz"] = float(cov[n + i, :n] @ gf / (sd_n * sd_f1))
        if corr:
            entry["correlation"] = corr
        nuis[name] = entry
    cov = cov[:n, :n]
    sd = np.minimum(sd_all[:n], 10.0)
    out: dict[str, Any] = {"method": "laplace", "n_eff": noise.n_eff, "s2": noise.s2, "p_eff": p_eff}
    if nuis:
        out["nuisance"] = nuis
    if fit is not None:
        out["fit_quality"] = fit.to_json()
        out["inflation"] = fit.inflation
    params = {}
    for name, value, s in zip(objective.names, theta, sd, strict=True):
        params[name] = {
            "value": float(value),
            "std_log": float(s),
            "rel_std": float(np.expm1(s)),
            "ci95": [float(value * np.exp(-1.96 * s)), float(value * np.exp(1.96 * s))],
        }
    out["parameters"] = params
    # Derived quantities the data determine best (docs/method.md), by the delta method in log space.
    out["derived"] = {}
    for name, (value, g) in derived.items():
        s_q = float(min(np.sqrt(max(g @ cov @ g, 0.0)), 10.0))
        out["derived"][name] = {
            "value": value,
            "std_log": s_q,
            "rel_std": float(np.expm1(s_q)),
            "ci95": [value * float(np.exp(-1.96 * s_q)), value * float(np.exp(1.96 * s_q))],
        }
    out["f1_hz"] = out["derived"]["f1_hz"]
    out["covariance_log"] = cov.tolist()
    return out, fit


MODE_COST = 6.0
"""Another optimum of the strategy's starts whose MAP cost (chi-square units, divided by the fit
check's inflation) is within this of the best's, i.e. a posterior density at least e^-3 of the
estimate's, and whose f1 lies outside the estimate's interval, is reported in ``fit_quality``
(``"ambiguous"``) and the intervals are joined over both: the Laplace interval describes one
mode only."""


def _rescored_runs(runs, objective, theta, prior, prior_sigma, s2, freq, known):
    """The strategy's runs (``extra["runs"]``) rescored on the weighted ``objective``, for the
    modes check (:func:`_join_modes`): the weighted estimate ``theta`` first, then every other
    mode the unweighted strategy found (runs whose f1 differs from its best run's by more than
    0.1 %; the best's own mode is the one refined) at its MAP cost under this weighting (an upper
    bound of that mode's cost there: it was not refitted)."""
    runs = [r for r in (runs or []) if "theta" in r and np.isfinite(r.get("map_cost", np.inf))]
    if not runs:
        return runs

    def f1(th):
        return float(_derived_log_gradients(np.asarray(th, float), known)["f1_hz"][0])

    f1_best = f1(min(runs, key=lambda r: r["map_cost"])["theta"])
    c = _Counter(objective)
    out = [{"start": "residual-weighted", "theta": np.array(theta, float),
            "map_cost": _map_cost({}, c, theta, prior, prior_sigma, s2, freq, known)}]  # fmt: skip
    for r in runs:
        if abs(f1(r["theta"]) / f1_best - 1.0) >= 1e-3:
            cost = _map_cost({}, c, np.asarray(r["theta"], float), prior, prior_sigma, s2, freq, known)
            out.append({**r, "map_cost": cost})
    return out


def _other_optima(runs, split=None) -> list[tuple[str, float, np.ndarray]]:
    """``(start, MAP cost above the best, theta)`` of the strategy's other runs (``extra["runs"]``)."""
    runs = [r for r in (runs or []) if "theta" in r and np.isfinite(r.get("map_cost", np.inf))]
    if len(runs) < 2:
        return []
    best = min(r["map_cost"] for r in runs)
    out = []
    for r in runs:
        d = float(r["map_cost"] - best)
        if d > 0:
            out.append((str(r["start"]), d, r["theta"] if split is None else split(r["theta"])))
    return out


def _join_modes(unc: dict, fit, optima, known) -> tuple[dict, Any]:
    """Join the 95 % intervals over the other optima as probable as the estimate (:data:`MODE_COST`).

    Each other mode's interval is its value with the estimate's log-sd (the Laplace width at the
    best mode); every parameter's and derived quantity's ``ci95`` becomes the span of both, its
    ``std_log`` at least the span's half-width in log / 1.96. Returns ``(unc, fit)`` with
    ``fit.modes`` set (unchanged when no mode qualifies).
    """
    import dataclasses

    if fit is None or not optima:
        return unc, fit
    modes = []
    for label, dcost, th in optima:
        if dcost / fit.inflation > MODE_COST:
            continue
        derived = _derived_log_gradients(np.asarray(th, float), known)
        f1_alt = float(derived["f1_hz"][0])
        lo, hi = unc["f1_hz"]["ci95"]
        if lo <= f1_alt <= hi or any(abs(m["f1_hz"] / f1_alt - 1) < 1e-3 for m in modes):
            continue  # the interval spans it already, or the same mode from another start
        modes.append({"start": label, "map_cost_above_best": dcost, "f1_hz": f1_alt})
        for name, value in zip(unc["parameters"], th, strict=True):
            _span(unc["parameters"][name], float(value))
        for name, (value, _) in derived.items():
            _span(unc["derived"][name], float(value))
    if not modes:
        return unc, fit
    unc["modes"] = modes
    return unc, dataclasses.replace(fit, modes=tuple(modes))


def _hull_intervals(unc: dict, other: dict) -> None:
    """Widen every parameter's and derived quantity's ``ci95`` in ``unc`` to the hull of it and
    ``other``'s (another fit's intervals of the same quantities), in place; ``std_log`` at least
    the hull's half-width in log / 1.96; ``unc["intervals"]`` says so."""
    for group in ("parameters", "derived"):
        for name, entry in unc[group].items():
            o = other.get(group, {}).get(name)
            if o is None:
                continue
            lo, hi = min(entry["ci95"][0], o["ci95"][0]), max(entry["ci95"][1], o["ci95"][1])
            entry["ci95"] = [float(lo), float(hi)]
            if lo > 0:
                entry["std_log"] = max(float(entry["std_log"]), float(np.log(hi / lo)) / (2 * 1.96))
                entry["rel_std"] = float(np.expm1(entry["std_log"]))
    unc["f1_hz"] = unc["derived"]["f1_hz"]
    unc["intervals"] = "hull of the residual-weighted and the unweighted fit's"


def _span(entry: dict, value: float) -> None:
    """Widen ``entry``'s ci95 to hold ``value`` with the entry's own log-width (in place)."""
    s = float(entry["std_log"])
    lo, hi = entry["ci95"]
    lo, hi = min(lo, value * float(np.exp(-1.96 * s))), max(hi, value * float(np.exp(1.96 * s)))
    entry["ci95"] = [lo, hi]
    entry["std_log"] = max(s, float(np.log(hi / lo)) / (2 * 1.96))
    entry["rel_std"] = float(np.expm1(entry["std_log"]))


def _fit_noise_samples(objective, theta, noise, seed) -> np.ndarray | None:
    """:data:`FIT_SAMPLES` propagated noise residuals at ``theta`` for the fit check (None: none).

    A joint problem propagates each crossing's own noise (its ``noise_samples``).
    """
    if noise.samples <= 0:
        return None
    if hasattr(objective, "noise_samples"):
        return objective.noise_samples(theta, FIT_SAMPLES, seed)
    if not (hasattr(objective, "noise_residuals") and np.all(np.isfinite(noise.noise_rms))):
        return None
    draws = np.random.default_rng(seed).standard_normal((FIT_SAMPLES, *objective.measurement.acc.shape))
    return objective.noise_residuals(theta, draws * noise.noise_rms)


def _multistart(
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
    prior_sigma=None,
    s2=0.0,
    freq=None,
):
    if starts < 1:
        raise InputError("must be >= 1", field="method.starts")
    all_starts = [start] + [draw_start(prior, spread, rng, known) for _ in range(starts - 1)]
    jobs = [(objective, prior, s, known, budget, prior_sigma, s2, freq) for s in all_starts]
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers) as pool:
            results = list(pool.map(_ls_worker, jobs))
    else:
        results = [_ls_worker(j) for j in jobs]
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


def _differential_evolution(
    counter, prior, start, known, budget, spread, rng, *, prior_sigma=None, s2=0.0, freq=None
):
    lo = np.log(np.full(prior.size, 1 - spread))
    hi = np.log(np.full(prior.size, 1 + spread))
    _, hi_b = _log_bounds(prior, known)
    hi = np.minimum(hi, hi_b)
    lo = np.minimum(lo, hi - 1e-6)

    def fun(p):
        theta = prior * np.exp(p)
        j = counter.value(theta)
        if not np.isfinite(j):
            return 1e300
        scale, pen = _penalty(prior, theta, prior_sigma, s2, freq, known)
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
    theta, fun_ls, nit, ok, msg, _ = _least_squares(
        counter, prior, theta0, known, remaining, prior_sigma=prior_sigma, s2=s2, freq=freq
    )
    return (
        theta,
        fun_ls,
        sol.nit + nit,
        ok,
        f"DE ({sol.nit} generations) + least squares: {msg}",
        {},
    )


def _map_cost(
    extra: dict, counter: _Counter, theta: np.ndarray, prior, prior_sigma, s2, freq=None, known=None
) -> float:
    """The MAP objective ``J / s2 + |log(theta / prior) / prior_sigma|^2`` (+ the measured
    frequency's row squared; plain J without a prior or a noise level)."""
    j = counter.objective(theta)
    if (prior_sigma is None and freq is None) or s2 <= 0:
        return j
    scale, pen = _penalty(prior, theta, prior_sigma, s2, freq, known)
    return j * scale + pen


def _robust(counter, prior, start, known, budget, spread, rng, noise, *, prior_sigma=None, s2=0.0, freq=None):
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

    kw = {"prior_sigma": prior_sigma, "s2": s2, "freq": freq}
    theta, fun, nit, ok, msg, extra = _least_squares(counter, prior, start, known, budget, **kw)
    cost0 = _map_cost(extra, counter, theta, prior, prior_sigma, s2, freq, known)
    runs = [{"start": "given", "fun": fun, "map_cost": cost0, "theta": np.array(theta, float)}]
    best = (runs[0]["map_cost"], theta, fun, nit, ok, msg, extra)
    starts = []
    own = getattr(counter.objective, "screen_starts", None)  # a joint problem's (vbisi.inverse.joint)
    try:
        if own is not None:
            more, info = own(prior)
            starts += more
        else:
            screened, info = screen_bridge(counter.objective, prior)
            starts.append(("screen", screened))
    except (np.linalg.LinAlgError, ValueError):  # pragma: no cover - a degenerate record
        info = None
    for label, s0 in starts:
        left = budget - counter.nfev  # the evaluation budget is the whole strategy's
        if left < 2 * (prior.size + 1):
            break
        th, fu, ni, o, m, ex = _least_squares(counter, prior, s0, known, left, **kw)
        cost = _map_cost(ex, counter, th, prior, prior_sigma, s2, freq, known)
        runs.append({"start": label, "fun": fu, "map_cost": cost, "theta": np.array(th, float)})
        if cost < best[0]:
            best = (cost, th, fu, ni, o, m, ex)
    if info is not None and len(runs) > 1:
        runs[1]["screen"] = info["best"]
    _, theta, fun, nit, ok, msg, extra = best
    extra = dict(extra)
    extra["runs"] = runs
    return theta, fun, nit, ok, f"robust ({len(runs)} run{'s' * (len(runs) > 1)}): {msg}", extra


def _profile_offset(
    objective, counter, prior, theta0, known, budget, sigma, *, prior_sigma=None, s2=0.0, freq=None
):
    """A free offset alone by :func:`_profile_nuisance`.

    Returns ``(offset, theta, fun, nit, ok, msg, extra)``.
    """
    values, *rest = _profile_nuisance(
        objective, counter, prior, theta0, known, budget, Nuisance(offset="free", offset_sigma=sigma),
        prior_sigma=prior_sigma, s2=s2, freq=freq,
    )  # fmt: skip
    return (float(values[0]), *rest)


def _nuisance_setup(nuisance: Nuisance, prior, prior_sigma, s2):
    """Free indices, full-vector builder, prior means / widths / weights of the free nuisances."""
    free = list(nuisance.free())
    base = nuisance.values()
    mean, sig = nuisance.means()[free], nuisance.sigmas()[free]
    lam_n = 1.0 / sig**2 if s2 > 0 else np.zeros(len(free))
    lam = np.zeros(prior.size)
    if prior_sigma is not None and s2 > 0:
        lam = 1.0 / np.broadcast_to(np.asarray(prior_sigma, float), prior.shape) ** 2

    def full(u):
        v = base.copy()
        v[free] = u
        return v

    return free, full, mean, sig, lam_n, lam


def _budget_left(total: int, spent: int, n: int) -> int:
    """The evaluations ``spent`` leave of ``total``; a stage started when none are left still
    gets two Jacobians (``n + 1`` evaluations each), so ``total`` is passed by a few Jacobians
    at most."""
    return max(int(total) - spent, 2 * (n + 1))


def _profile_nuisance(
    objective,
    counter,
    prior,
    theta0,
    known,
    budget,
    nuisance: Nuisance,
    *,
    prior_sigma=None,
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
    free, full, mean, sig, lam_n, lam = _nuisance_setup(nuisance, prior, prior_sigma, s2)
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
        c = _Counter(obj_u)
        out = _least_squares(
            c, prior, start, known, _budget_left(budget, spent, prior.size), prior_sigma=prior_sigma,
            s2=s2, freq=freq, tol=tol,
        )  # fmt: skip
        counter.nfev += c.nfev
        th, fun = out[0], out[1]
        p = np.log(th / prior)
        cost = fun * ws + float(np.sum(lam * p**2)) + float(np.sum(lam_n * (u - mean) ** 2))
        if freq is not None:
            cost += float(np.sum(_frequency_row(th, known, freq) ** 2))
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
        N = A.T @ A * ws + np.diag(np.concatenate([lam, lam_n]))
        g = A.T @ r * ws + np.concatenate([lam * np.log(th / prior), lam_n * (u - mean)])
        if freq is not None:  # the measured frequency's row (it does not depend on u)
            gf = np.concatenate(
                [_derived_log_gradients(th, known)["f1_hz"][1] / (freq[1] / freq[0]), np.zeros(k)]
            )
            N = N + np.outer(gf, gf)
            g = g + gf * _frequency_row(th, known, freq)[0]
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


def _joint_nuisance(
    objective,
    counter,
    prior,
    theta0,
    known,
    budget,
    nuisance: Nuisance,
    *,
    prior_sigma=None,
    s2=0.0,
    freq=None,
):
    """The free nuisances as extra parameters of one least-squares fit (the alternative to
    :func:`_profile_nuisance`; same cost function, same return value).

    Unknowns ``(log(theta / prior), z)`` with ``u = u0 + sigma_u z``; the residual
    ``[r_u(theta) / sqrt(s2), prior rows, frequency row, z]``. Theta's Jacobian columns come
    from the compiled forward differences of the objective at the current ``u``
    (:meth:`vbisi.inverse.compiled.FastResidual.least_squares_jac`), the nuisances' by
    :func:`nuisance_columns`.
    """
    free, full, mean, sig, _, _ = _nuisance_setup(nuisance, prior, prior_sigma, s2)
    road = nuisance.road()
    n, k = prior.size, len(free)
    lo, hi = _log_bounds(prior, known)
    zmax = 8.0
    lo_q, hi_q = np.concatenate([lo, np.full(k, -zmax)]), np.concatenate([hi, np.full(k, zmax)])
    p0 = np.clip(np.log(theta0 / prior), lo + 1e-12, hi - 1e-12)
    q0 = np.concatenate([p0, np.zeros(k)])
    big = 1e3
    use_prior = prior_sigma is not None and s2 > 0
    use_freq = freq is not None and s2 > 0
    scale = 1.0 / np.sqrt(s2) if s2 > 0 else 1.0
    w = np.broadcast_to(np.asarray(prior_sigma if use_prior else 1.0, dtype=float), prior.shape)
    z_rows = s2 > 0

    def rows(p):
        pr = p / w if use_prior else np.zeros(0)
        return np.concatenate([pr, _frequency_row(prior * np.exp(p), known, freq if use_freq else None)])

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


NUISANCE_METHODS = {"profile": _profile_nuisance, "joint": _joint_nuisance}
