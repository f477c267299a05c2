"""VBISI identification of one crossing or several: one pipeline (paper Sec. 4.5.3; docs/method.md).

One front door, :func:`identify`, for an :class:`~vbisi.inverse.objective.Objective` and a
:class:`~vbisi.inverse.joint.JointObjective` alike, with one
:class:`~vbisi.inverse.options.IdentifyOptions`. The optimizer (``optimizer``;
:mod:`vbisi.inverse._optimizers`):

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

A joint fit runs the first three; the other two run as ``"least-squares"``, with a note
(:meth:`vbisi.inverse.options.IdentifyOptions.for_joint`, the one place of that rule).

The pipeline: the start and the noise model (:func:`_noise_setup`), the strategy, the free
nuisances (:func:`_fit_nuisances`), the residual-weighted refit (:func:`_residual_refit`), the
intervals and the result (:func:`_one_result`); several crossings (:func:`_identify_many`) are
one :class:`~vbisi.inverse.joint.JointProblem` through the same strategies and intervals
(:func:`_joint_setup`, :func:`_joint_result`).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from vbisi.base.blas import single_threaded
from vbisi.errors import InputError
from vbisi.inverse._intervals import (
    FIT_SAMPLES,
    MODE_COST,
    hull_intervals,
    join_modes,
    laplace_uncertainty,
    other_optima,
    rescored_runs,
)
from vbisi.inverse._optimizers import (
    DEFAULT_OPTIMIZER,
    OPTIMIZERS,
    Counter,
    budget_left,
    check_budget_and_prior_width,
    check_frequency_measurement,
    draw_start,
    frequency_row,
    joint_budget,
    least_squares,
    map_cost,
    never_worse_than_seen,
    run_strategy,
)
from vbisi.inverse.joint import (
    STIFFNESS_LADDER,
    JointObjective,
    JointProblem,
    RunNuisance,
    draw_joint_start,
    noise_weighted,
    register_runs,
    run_label,
    run_nuisances,
)
from vbisi.inverse.noise import (
    NoiseModel,
    estimate_noise_rms,
    noise_model,
    propagated_noise,
    residual_whitening_filter,
    whitening_filter,
)
from vbisi.inverse.nuisance import (
    NUISANCE_METHODS,
    NUISANCE_NAMES,
    NUISANCE_STEPS,
    NUISANCE_TOL,
    OFFSET_STEP,
    Nuisance,
    nuisance_columns,
    nuisance_objective,
)
from vbisi.inverse.objective import Objective
from vbisi.inverse.options import DEFAULT_WEIGHTING, JOINT_OPTIMIZERS, WEIGHTINGS, IdentifyOptions
from vbisi.inverse.prior import DEFAULT_PRIOR, LogPrior, PinnedPrior, PriorWidths
from vbisi.inverse.profile import profile_f1
from vbisi.inverse.result import IdentificationResult, JointResult
from vbisi.inverse.signals import ar_whiten
from vbisi.model.bridge import natural_frequencies
from vbisi.model.params import is_feasible, unpack

__all__ = [  # (the names this module has always offered, several now defined elsewhere)
    "DEFAULT_OPTIMIZER", "DEFAULT_WEIGHTING", "FIT_SAMPLES", "JOINT_OPTIMIZERS", "MODE_COST",
    "NUISANCE_METHODS", "NUISANCE_NAMES", "NUISANCE_STEPS", "NUISANCE_TOL", "OFFSET_STEP",
    "OPTIMIZERS", "RESIDUAL_INTERVALS", "RESIDUAL_PASSES", "WEIGHTINGS", "IdentificationResult",
    "IdentifyOptions", "JointResult", "Nuisance", "draw_start", "identify", "identify_joint",
    "nuisance_columns", "nuisance_objective",
]  # fmt: skip

RESIDUAL_PASSES = 1
"""Refits of ``weighting = "residual"``: each fits the AR filter to the (unwhitened) filtered
residual at the previous optimum and refits from there (docs/robustness.md: one is enough)."""

RESIDUAL_INTERVALS = "hull"
"""Intervals of ``weighting = "residual"``: ``"hull"``, the hull of the weighted fit's and the
unweighted fit's 95 % intervals (a misfit the weighting moves the estimate by is not a
scatter the weighted fit's narrower intervals describe; docs/robustness.md measured them to
cover 68-87 % of the pairs alone), or ``"weighted"``, the weighted fit's own."""


@single_threaded
def identify(
    objective: Objective | JointObjective,
    prior: np.ndarray,
    *,
    options: IdentifyOptions | None = None,
    optimizer: str = DEFAULT_OPTIMIZER,
    start: np.ndarray | None = None,
    start_spread: float = 0.2,
    rng: np.random.Generator | int | None = None,
    max_evaluations: int = 20000,
    prior_sigma: PriorWidths | LogPrior | float | np.ndarray | None = DEFAULT_PRIOR,
    noise_rms: str | np.ndarray | Sequence | None = "auto",
    noise_samples: int = 16,
    starts: int = 8,
    workers: int = 1,
    uncertainty: bool = True,
    callback: Callable[[int, float], None] | None = None,
    nuisance: Nuisance | Sequence[Nuisance] | None = None,
    frequency_measurement: tuple[float, float] | None = None,
    weighting: str = DEFAULT_WEIGHTING,
    nuisance_method: str = "profile",
) -> IdentificationResult:
    """Identify the vehicle and bridge parameters of one crossing or of several together.

    One pipeline (:func:`_identify_one`, :func:`_identify_many`) over the optimizers of
    :mod:`vbisi.inverse._optimizers`, the nuisance fits of :mod:`vbisi.inverse.nuisance` and the
    intervals of :mod:`vbisi.inverse._intervals`. The method settings are one
    :class:`~vbisi.inverse.options.IdentifyOptions`, validated once: pass ``options`` (e.g.
    ``IdentifyOptions.from_method(config.method)``) or the keywords below (``optimizer`` ..
    ``nuisance_method``), not both.

    Parameters
    ----------
    objective : Objective or JointObjective
        J(theta) of the measured crossing; a :class:`~vbisi.inverse.joint.JointObjective` of
        several crossings is fitted as one problem (the shared bridge, and the vehicle when
        shared; see :func:`_identify_many` for what differs: the optimizer rule of
        :meth:`~vbisi.inverse.options.IdentifyOptions.for_joint`, no weighting yet,
        per-crossing noise levels and nuisances).
    prior : ndarray, shape (12 + Ne,)
        The prior guess of every unknown (order of :func:`vbisi.model.params.parameter_names`);
        for a joint objective also its joint vector's length.
    options : IdentifyOptions, optional
        The method settings (replacing the keywords ``optimizer`` .. ``nuisance_method``).
    optimizer : str
        One of :data:`vbisi.inverse._optimizers.OPTIMIZERS`.
    start : ndarray, optional
        The start; by default drawn in ``prior * (1 +- start_spread)`` with ``rng``.
    start_spread : float
        Half-width of the start draw (paper: 0.2).
    rng : numpy.random.Generator or int, optional
    max_evaluations : int
        Budget of objective evaluations (per start for ``multistart``).
    prior_sigma : PriorWidths, LogPrior, float or ndarray, optional
        The log-normal prior around ``prior`` (:mod:`vbisi.inverse.prior`). Default
        :data:`~vbisi.inverse.prior.DEFAULT_PRIOR`, the identification file's default:
        structured widths (vehicle 0.25, rhoA 0.2, alpha and beta 0.7 each, the element EIs a
        common factor 0.3 with element variation 0.1, log units). A float or one value per
        parameter: independent log-sds (0.12: known within about +-20 %). None: no prior
        (plain least squares, the paper's estimator).
    noise_rms : "auto", ndarray of shape (4,), or None (joint: also one entry per crossing)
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
    nuisance : Nuisance, optional (joint: also one per crossing)
        A common along-track position offset, a GPS latency and a speed scale, each fixed or
        free (free ones estimated jointly with theta, :func:`profile_nuisance`; their values,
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
        (:func:`profile_nuisance`, default) or as extra parameters of one least-squares fit
        (:func:`joint_nuisance`).

    Returns
    -------
    IdentificationResult
        A :class:`~vbisi.inverse.result.JointResult` for a joint objective.
    """
    method = {
        "optimizer": optimizer, "start_spread": start_spread, "max_evaluations": max_evaluations,
        "prior_sigma": prior_sigma, "noise_samples": noise_samples, "starts": starts, "workers": workers,
        "uncertainty": uncertainty, "weighting": weighting, "nuisance_method": nuisance_method,
    }  # fmt: skip
    if options is None:
        options = IdentifyOptions(**method)
    elif any(not _is_default(k, v) for k, v in method.items()):
        raise TypeError("identify() takes options or the method keywords, not both")
    data = {"start": start, "rng": rng, "noise_rms": noise_rms, "callback": callback, "nuisance": nuisance}
    if getattr(objective, "is_joint", False):  # several crossings of one bridge
        return _identify_many(objective, prior, options, frequency_measurement=frequency_measurement, **data)
    return _identify_one(objective, prior, options, frequency_measurement=frequency_measurement, **data)


def _is_default(name: str, value) -> bool:
    """Whether a method keyword of :func:`identify` was left at its default."""
    default = getattr(IdentifyOptions(), name)
    return value is default or (isinstance(value, (str, int, float, PriorWidths)) and value == default)


def identify_joint(joint: JointObjective, prior: np.ndarray, **kwargs) -> JointResult:
    """Deprecated: :func:`identify` of the :class:`~vbisi.inverse.joint.JointObjective` (the one
    path for one crossing and many; kept for this release, takes :func:`identify`'s keywords)."""
    return identify(joint, prior, **kwargs)  # type: ignore[return-value]


# ---------------------------------------------------------------------------------------------
# One crossing
# ---------------------------------------------------------------------------------------------


def _identify_one(
    objective, prior, o: IdentifyOptions, *, start, rng, noise_rms, callback, nuisance, frequency_measurement
) -> IdentificationResult:
    """:func:`identify` of one crossing's objective."""
    t0 = time.perf_counter()
    known = objective.known
    prior = np.asarray(prior, dtype=float)
    if not is_feasible(prior, known):
        raise InputError("the prior is infeasible (every value > 0, mu1 + mu2 < M, d1 < D)", field="prior")
    log_prior = o.log_prior(objective.names)
    check_budget_and_prior_width(o.max_evaluations, log_prior, prior.shape)
    rng = np.random.default_rng(rng)
    start = draw_start(prior, o.start_spread, rng, known) if start is None else np.asarray(start, float)
    if not is_feasible(start, known):
        raise InputError("the start is infeasible", field="start")
    if isinstance(noise_rms, str):
        if noise_rms != "auto":
            raise InputError(f"must be 'auto' or four numbers, got {noise_rms!r}", field="method.noise_rms")
        noise_rms = estimate_noise_rms(objective.measurement.acc, objective.dt)
    nuisance = Nuisance() if nuisance is None else nuisance
    measured = objective  # the objective of the positions as measured
    if nuisance.moves():  # fixed values applied; the free ones start at their prior means
        objective = nuisance_objective(measured, nuisance.values(), nuisance.road())
    objective, measured, noise, whitening = _noise_setup(
        objective, measured, prior, noise_rms, rng, o, nuisance
    )
    freq = check_frequency_measurement(frequency_measurement, noise.s2)
    counter = Counter(objective, callback)
    kw = {"log_prior": log_prior, "s2": noise.s2, "freq": freq}
    fit = run_strategy(
        o.optimizer, counter, prior, start, known, o.max_evaluations, o.start_spread, rng, noise,
        o.starts, o.workers, kw,
    )  # fmt: skip
    theta, fun, nit, ok, msg, extra = fit
    if freq is None:
        theta, fun = never_worse_than_seen(counter, theta, fun, log_prior, noise.s2)
    fixed = {
        NUISANCE_NAMES[i]: {"value": float(v), "std": 0.0, "fixed": True}
        for i, (v, m0) in enumerate(zip(nuisance.values(), nuisance.means(), strict=True))
        if i not in nuisance.free() and v != m0
    }
    cols: tuple = ()
    if nuisance.free():
        (theta, fun, nit, ok, msg, ex), objective, cols, doc = _fit_nuisances(
            measured, counter, prior, theta, kw, budget_left(o.max_evaluations, counter.nfev, prior.size),
            nuisance, o.nuisance_method, fixed,
        )  # fmt: skip
        extra = {**extra, **ex, "nuisance_method": o.nuisance_method, "nuisance": doc}
    elif fixed:
        extra["nuisance"] = fixed
    state = {
        "objective": objective, "measured": measured, "noise": noise, "counter": counter, "cols": cols,
        "log_prior": log_prior,
    }  # fmt: skip
    fit = (theta, fun, nit, ok, msg)
    passes, unc_none = 0, None
    if o.weighting == "residual" and noise.samples_E is not None and hasattr(objective, "with_whitening"):
        fit, passes, unc_none, whitening = _residual_refit(
            state, fit, extra, prior, rng, o, freq, callback, nuisance, fixed
        )
    return _one_result(state, fit, extra, start, prior, rng, o, freq, whitening, passes, unc_none, fixed, t0)


def _noise_setup(objective, measured, prior, noise_rms, rng, o: IdentifyOptions, nuisance: Nuisance):
    """The noise model propagated at the prior and, with ``weighting = "prewhiten"``, the
    prewhitened objectives. Returns ``(objective, measured, noise, whitening or None)``."""
    road = nuisance.road()
    # (on the grid the residual will have: a latency or scale's shorter one)
    noise = (
        NoiseModel(np.zeros(4), 0.0, 0.0, 0)
        if noise_rms is None
        else propagated_noise(
            objective if road else measured,
            prior,
            noise_rms,
            np.random.default_rng(rng.integers(2**32)),
            o.noise_samples,
            keep_samples=o.weighting in ("prewhiten", "residual"),
        )
    )  # fmt: skip
    whitening = None
    if o.weighting == "prewhiten" and noise.samples_E is not None and hasattr(objective, "with_whitening"):
        whitening = whitening_filter(noise.samples_E)
        objective = objective.with_whitening(whitening)
        measured = measured.with_whitening(whitening)  # nuisance objectives are built from it
        noise = noise_model(ar_whiten(noise.samples_E, whitening), noise.noise_rms)
    return objective, measured, noise, whitening


def _fit_nuisances(measured, counter, prior, theta, kw, budget, nuisance: Nuisance, method: str, fixed):
    """The free nuisances with theta from ``theta`` (:data:`vbisi.inverse.nuisance.NUISANCE_METHODS`).

    Returns the fit's ``(theta, fun, nit, ok, msg, extra)``, the objective at the nuisances
    found, their Laplace columns and their ``extra["nuisance"]`` entry.
    """
    free, road = nuisance.free(), nuisance.road()
    values, theta, fun, nit, ok, msg, ex = NUISANCE_METHODS[method](
        measured, counter, prior, theta, measured.known, budget, nuisance, **kw
    )
    C = nuisance_columns(measured, theta, values, free, road)
    sig = nuisance.sigmas()
    cols = tuple((NUISANCE_NAMES[i], float(values[i]), C[:, a], float(sig[i])) for a, i in enumerate(free))
    doc = {
        **fixed,
        **{NUISANCE_NAMES[i]: {"value": float(values[i]), "std": None, "ci95": None} for i in free},
    }
    return (theta, fun, nit, ok, msg, ex), nuisance_objective(measured, values, road), cols, doc


def _residual_refit(state: dict, fit, extra, prior, rng, o: IdentifyOptions, freq, callback, nuisance, fixed):
    """``weighting = "residual"``: the AR filter of what the model does not explain at the
    unweighted optimum, and the fit redone on the whitened residual (:data:`RESIDUAL_PASSES`).

    Updates ``state`` (objective, measured, noise, counter, cols) and ``extra`` in place;
    returns ``(fit, passes, the unweighted fit's intervals or None, the last filter)``.
    """
    theta, fun, nit, ok, msg = fit
    objective, measured, noise, counter = (
        state["objective"],
        state["measured"],
        state["noise"],
        state["counter"],
    )
    samples_E, nfev = noise.samples_E, counter.nfev
    extra["nfev_unweighted"] = nfev
    unc_none = None
    if o.uncertainty and noise.n_eff > 0 and RESIDUAL_INTERVALS == "hull":
        unc_none, check_none = laplace_uncertainty(
            objective, theta, prior, state["log_prior"], noise, freq, int(rng.integers(2**32)), state["cols"],
            conflicts=False,  # (this fit's verdict is not reported)
        )  # fmt: skip
        if unc_none is not None:  # the unweighted fit's intervals as a plain fit reports them
            unc_none, _ = _checked_intervals(
                unc_none, check_none, extra, objective, theta, prior, state["log_prior"], noise.s2, freq
            )
    passes, whitening = 0, None
    for passes in range(1, RESIDUAL_PASSES + 1):
        # The AR filter of what the model does not explain at the current optimum.
        whitening = residual_whitening_filter(objective.with_whitening(None).residual(theta))
        measured = measured.with_whitening(whitening)
        objective = objective.with_whitening(whitening)
        noise = noise_model(ar_whiten(samples_E, whitening), noise.noise_rms)
        kw = {"log_prior": state["log_prior"], "s2": noise.s2, "freq": freq}
        counter = Counter(objective, callback)
        left = budget_left(o.max_evaluations, nfev, prior.size)
        if nuisance.free():
            (theta, fun, nit, ok, msg, _), objective, state["cols"], extra["nuisance"] = _fit_nuisances(
                measured, counter, prior, theta, kw, left, nuisance, o.nuisance_method, fixed
            )
        else:
            theta, fun, nit, ok, msg, _ = least_squares(counter, prior, theta, objective.known, left, **kw)
        nfev += counter.nfev
        msg = f"{msg}; residual-weighted refit {passes}"
    counter.nfev = nfev
    extra["runs"] = rescored_runs(
        extra.get("runs"), objective, theta, prior, state["log_prior"], noise.s2, freq, objective.known
    )
    state.update(objective=objective, measured=measured, noise=noise, counter=counter)
    return (theta, fun, nit, ok, msg), passes, unc_none, whitening


def _checked_intervals(unc, check, extra, objective, theta, prior, log_prior, s2, freq):
    """One crossing's Laplace intervals as reported: joined over the strategy's other optima as
    probable (:func:`join_modes`), then f1's checked by the MAP cost's profile (only widens;
    :func:`vbisi.inverse.profile.profile_f1`). Returns ``(unc, check)``."""
    unc, check = join_modes(unc, check, other_optima(extra.get("runs")), objective.known)
    profile_f1(unc, objective, theta, prior, log_prior, s2, freq)
    return unc, check


def _one_result(state, fit, extra, start, prior, rng, o, freq, whitening, passes, unc_none, fixed, t0):
    """The intervals, the fit check and the :class:`IdentificationResult` of one crossing."""
    objective, noise, counter = state["objective"], state["noise"], state["counter"]
    theta, fun, nit, ok, msg = fit
    known = objective.known
    s2 = noise.s2
    vehicle, beam = unpack(theta, known)
    unc = None
    check = None
    if o.uncertainty and noise.n_eff > 0:
        unc, check = laplace_uncertainty(
            objective, theta, prior, state["log_prior"], noise, freq, int(rng.integers(2**32)), state["cols"]
        )
        if unc is not None:
            unc, check = _checked_intervals(
                unc, check, extra, objective, theta, prior, state["log_prior"], s2, freq
            )
        if unc is not None and passes and unc_none is not None:
            hull_intervals(unc, unc_none)
        if unc is not None and "nuisance" in unc:
            extra["nuisance"] = {**fixed, **unc["nuisance"]}
    extra["fit_quality"] = None if check is None else check.to_json()
    extra["fit"] = check
    if freq is not None:
        extra["bridge_measurement"] = {
            "measured_f1_hz": freq[0],
            "measured_std_hz": freq[1],
            "identified_f1_hz": float(natural_frequencies(beam, 1)[0]),
            "residual": float(frequency_row(theta, known, freq)[0]),
        }
    extra["noise"] = {
        "noise_rms": noise.noise_rms.tolist(),
        "expected_J": noise.expected_J,
        "n_eff": noise.n_eff,
        "s2": s2,
        "engine_lines_hz": list(getattr(objective, "lines_hz", ())),
    }
    extra["weighting"] = {"method": o.weighting if whitening is not None else "none"}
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
        optimizer=o.optimizer,
        input=objective.input,
        extra=extra,
        uncertainty=unc,
    )


# ---------------------------------------------------------------------------------------------
# Several crossings
# ---------------------------------------------------------------------------------------------


def _identify_many(
    joint: JointObjective, prior, o: IdentifyOptions, *, start, rng, noise_rms, callback, nuisance,
    frequency_measurement,
) -> JointResult:  # fmt: skip
    """:func:`identify` of a :class:`~vbisi.inverse.joint.JointObjective`.

    The joint vector and the free per-crossing nuisances are one parameter vector of a
    :class:`~vbisi.inverse.joint.JointProblem`, solved by the same strategies
    (:func:`vbisi.inverse._optimizers.run_strategy`) under the joint optimizer rule
    (:meth:`IdentifyOptions.for_joint`); each crossing's residual is weighted by its own
    propagated noise (:func:`vbisi.inverse.joint.noise_weighted`); the intervals are the same
    Laplace approximation with the nuisances as columns, and the fit check on the stacked
    residual. A measured bridge frequency (``frequency_measurement``) is one more row, as for one
    crossing, on the shared bridge; a residual weighting is not available yet. The default
    ``max_evaluations`` follows the problem's size (:func:`joint_budget`, :data:`JOINT_RUNS`); a
    budget given otherwise is kept.
    """
    t0 = time.perf_counter()
    o, note = o.for_joint()
    prior, start, rng, joint, runs, s2, noise_info, n_eff = _joint_setup(
        joint, prior, o, start, rng, noise_rms, nuisance
    )
    freq = check_frequency_measurement(frequency_measurement, s2)
    if freq is not None and not joint.share_vehicle:  # the bridge after every crossing's vehicle
        freq = (*freq, joint.n_parameters - len(joint.single_names) + 9)
    problem = JointProblem(joint, runs)
    k = problem.n_nuisance
    prior_x = np.concatenate([prior, np.ones(k)])
    start_x = np.concatenate([start, np.ones(k)])
    log_prior = o.log_prior(joint.names)
    log_prior_x = log_prior
    if k and s2 > 0:  # the nuisances' Gaussian priors N(mean, sigma^2) as the rows (u - mean) / sigma
        base = LogPrior.independent(joint.names, 1e8) if log_prior is None else log_prior
        log_prior_x = base.extended(
            problem.names[len(joint.names) :], np.concatenate([r.sigma[r.free] for r in runs])
        )
    model = NoiseModel(np.full(4, np.nan), s2 * n_eff, n_eff, o.noise_samples if s2 > 0 else 0)
    counter = Counter(problem, callback)  # type: ignore[arg-type]
    kw = {"log_prior": log_prior_x, "s2": s2, "freq": freq}
    budget = o.max_evaluations
    if _is_default("max_evaluations", budget):  # the default follows the problem's size
        budget = joint_budget(budget, prior_x.size, JOINT_RUNS)
    theta_x, fun, nit, ok, msg, extra = run_strategy(
        o.optimizer, counter, prior_x, start_x, joint.known, budget, o.start_spread, rng, model,
        o.starts, o.workers, kw,
    )  # fmt: skip
    if freq is None:  # (the best J seen ignores the measured frequency's row)
        theta_x, fun = never_worse_than_seen(counter, theta_x, fun, log_prior_x, s2)
    if COMMON_OFFSET_PROFILE and joint.share_road and s2 > 0:  # the offset the road cannot see
        (theta_x, fun, nit, ok, msg), extra["common_offset"] = common_offset_profile(
            counter, prior_x, (theta_x, fun, nit, ok, msg), kw
        )
    extra = {k: v for k, v in extra.items() if k not in ("jac", "p")}
    if note is not None:
        msg = f"{msg}; {note}"
        extra["optimizer_requested"] = note.split(" ", 1)[0]
    if noise_info:
        extra["noise"] = {"runs": noise_info, "s2": s2}
    fit = (theta_x, fun, nit, ok, msg)
    return _joint_result(
        problem, runs, counter, fit, extra, prior, start, rng, o, model, s2, t0, freq, log_prior,
        log_prior_x=log_prior_x,
    )  # fmt: skip


JOINT_RUNS = 2 + len(STIFFNESS_LADDER)
"""The least-squares runs of a joint fit's ``"robust"`` strategy (the given start, the joint
screen's and the stiffness ladder's): the default budget is that many runs of
:data:`vbisi.inverse._optimizers.RUN_JACOBIANS` Jacobians (:func:`joint_budget`)."""
JOINT_PROFILE = True
"""Whether a joint fit's f1 interval is checked by the profile of the MAP cost
(:func:`vbisi.inverse.profile.profile_f1` over the joint vector; benchmarks compare)."""
COMMON_OFFSET_PROFILE = True
"""Whether a shared-road joint fit ends with :func:`common_offset_profile` (benchmarks compare)."""
COMMON_OFFSET_STEP = 0.05
"""m: the profile's first shifts, each side of the fit's common offset."""
COMMON_OFFSET_LIMIT = 0.3
"""m: the profile's largest shift (about the GPS biases' own range)."""
COMMON_OFFSET_JACOBIANS = 4
"""Jacobians of each brief refit of :func:`common_offset_profile` (the polish gets twice as many)."""
COMMON_OFFSET_STEPS = 3
"""The profile's parabolic steps at most (each one brief refit)."""
COMMON_OFFSET_GAIN = 1.0
"""The least fall of the MAP cost (chi-square units) for which the profile replaces the fit."""
COMMON_OFFSET_PIN = 1e-3
"""m: the width of the row that holds the runs' mean offset at its shift during a refit."""


def common_offset_profile(counter: Counter, prior_x: np.ndarray, fit: tuple, kw: dict) -> tuple[tuple, dict]:
    """A one-dimensional profile of a shared-road joint fit over the runs' common offset.

    The shared road's block is blind to a common shift of every run's offset by construction;
    only the runs' bridge responses and the offsets' prior see it, a narrow curved valley in
    which a least-squares fit can stop short of the optimum, with f1 coupled to the common
    offset (docs/robustness.md, "Error against the number of crossings"). From the fit, every
    run's offset is shifted together by ``-+ COMMON_OFFSET_STEP`` and the rest refitted briefly
    with the runs' mean offset held there (:data:`COMMON_OFFSET_JACOBIANS` Jacobians of least
    squares, one more row pinning the mean to :data:`COMMON_OFFSET_PIN`); a parabola through
    the three least MAP costs gives the next shift (within ``+- COMMON_OFFSET_LIMIT``), refitted
    alike, up to :data:`COMMON_OFFSET_STEPS` times.
    Where a shift lowers the MAP cost by more than :data:`COMMON_OFFSET_GAIN`, the best is
    polished with everything free and the least MAP cost kept; otherwise the fit is returned
    as it came (a fit at the optimum is not changed).

    Parameters
    ----------
    counter : Counter
        Of the :class:`~vbisi.inverse.joint.JointProblem` fitted.
    prior_x : ndarray
        The problem's reference vector (theta's prior, 1 for each free nuisance).
    fit : tuple
        ``(x, J, nit, success, message)`` of the fit.
    kw : dict
        ``log_prior``, ``s2``, ``freq``: the fit's MAP terms (as the strategies take them).

    Returns
    -------
    (fit, info)
        The fit kept, and ``info``: ``shifts_m`` (each refit's common offset less the fit's, m),
        ``map_costs`` and ``f1_hz`` of the fit and of each refit, ``moved_m`` (the shift kept, 0
        where the fit is kept); None without two free offsets.
    """
    problem = counter.objective
    idx = [k for k, name in enumerate(problem.names) if name.startswith("offset_m[")]
    if len(idx) < 2:
        return fit, None
    known = problem.known
    x0 = np.asarray(fit[0], dtype=float)
    base = float(np.mean(np.log(x0[idx] / prior_x[idx])))  # p = u - u0 of each offset

    def cost(x) -> float:
        return float(map_cost({}, counter, x, prior_x, kw["log_prior"], kw["s2"], kw["freq"], known))

    def mean_offset(p: np.ndarray) -> float:
        return np.mean(p[idx])

    def refit(x, shift: float | None, jacobians: int):
        s0 = np.array(x, dtype=float)
        args = dict(kw)
        if shift is not None:  # held at base + shift
            s0[idx] *= np.exp(shift)
            pin = PinnedPrior(kw["log_prior"], x0.size, mean_offset, base + shift, COMMON_OFFSET_PIN)
            args["log_prior"] = pin
        th, j, nit, ok, msg, _ = least_squares(counter, prior_x, s0, known, jacobians * (x0.size + 1), **args)
        return cost(th), float(np.mean(np.log(th[idx] / prior_x[idx]))) - base, (th, j, nit, ok, msg)

    h = COMMON_OFFSET_STEP
    points = [(cost(x0), 0.0, tuple(fit))]
    points += [refit(x0, d, COMMON_OFFSET_JACOBIANS) for d in (-h, h)]
    c0 = points[0][0]
    for _ in range(COMMON_OFFSET_STEPS):  # parabolas through the three least costs
        three = sorted(points, key=lambda p: p[0])[:3]
        s, c = np.array([p[1] for p in three]), np.array([p[0] for p in three])
        if not np.all(np.isfinite(c)) or np.ptp(s) < 0.1 * h:
            break
        curv, slope, _ = np.polyfit(s, c, 2)
        step = -slope / (2 * curv) if curv > 0 else s[0] + 2 * h * np.sign(s[0] - np.mean(s))
        step = float(np.clip(step, -COMMON_OFFSET_LIMIT, COMMON_OFFSET_LIMIT))
        if min(abs(p[1] - step) for p in points) < 0.1 * h:
            break
        points.append(refit(x0, step, COMMON_OFFSET_JACOBIANS))
    best = min(points, key=lambda p: p[0])
    if best[0] < c0 - COMMON_OFFSET_GAIN:
        points.append(refit(best[2][0], None, 2 * COMMON_OFFSET_JACOBIANS))  # the polish
        best = min(points, key=lambda p: p[0])

    def f1(x) -> float:
        beam = unpack(problem.joint.split(x[: problem.n_theta])[0], known)[1]
        return float(natural_frequencies(beam, 1)[0])

    info = {
        "shifts_m": [p[1] for p in points[1:]],
        "map_costs": [p[0] for p in points],
        "f1_hz": [f1(p[2][0]) for p in points],
        "moved_m": 0.0,
    }
    if not best[0] < c0 - COMMON_OFFSET_GAIN:
        return tuple(fit), info
    th, j, nit, ok, _ = best[2]
    info["moved_m"] = best[1]
    note = f"{fit[4]}; the common-offset profile moved the runs' mean offset by {best[1]:+.3f} m"
    return (th, j, fit[2] + nit, ok, note), info


def _joint_setup(joint: JointObjective, prior, o: IdentifyOptions, start, rng, noise_rms, nuisance):
    """The joint prior and start (checked), the per-crossing nuisances applied, and the runs'
    noise weights. Returns ``(prior, start, rng, joint, runs, s2, noise_info, n_eff)``."""
    prior = np.asarray(prior, dtype=float)
    n_single = len(joint.single_names)
    if prior.shape == (n_single,):
        prior = joint.combine(prior)
    if prior.shape != (joint.n_parameters,):
        raise InputError(
            f"needs {n_single} or {joint.n_parameters} values, got shape {prior.shape}", field="prior"
        )
    if not joint.feasible(prior):
        raise InputError("the prior is infeasible (every value > 0, mu1 + mu2 < M, d1 < D)", field="prior")
    check_budget_and_prior_width(o.max_evaluations, o.log_prior(joint.names), prior.shape)
    rng = np.random.default_rng(rng)
    if start is None:
        start = draw_joint_start(joint, prior, o.start_spread, rng)
    start = np.asarray(start, dtype=float)
    if not joint.feasible(start):
        raise InputError("the start is infeasible", field="start")
    runs = [
        RunNuisance(obj, n)
        for obj, n in zip(joint.objectives, run_nuisances(nuisance, joint.n_runs), strict=True)
    ]
    registered = joint.share_road and joint.n_runs > 1
    if registered:  # registered on the road first (register_runs)
        runs, _ = register_runs(joint, runs, prior)
    if any(r.moves for r in runs):  # fixed values applied; the free ones start at their prior means
        # (the shared road's grid set where the registration put the runs: JointObjective.like)
        joint = joint.like([r.objective(r.values()) for r in runs], regrid=registered)
    s2, n_eff = 0.0, 0.0
    noise_info: list[dict[str, Any]] = []
    if noise_rms is not None:
        joint, s2, noise_info = noise_weighted(joint, prior, noise_rms, rng, o.noise_samples)
        n_eff = float(sum(r["n_eff"] for r in noise_info))
        for info, obj in zip(noise_info, joint.objectives, strict=True):
            info["engine_lines_hz"] = list(getattr(obj, "lines_hz", ()))
    return prior, start, rng, joint, runs, s2, noise_info, n_eff


def _joint_result(
    problem: JointProblem,
    runs,
    counter,
    fit,
    extra,
    prior,
    start,
    rng,
    o,
    model,
    s2,
    t0,
    freq=None,
    log_prior=None,
    *,
    log_prior_x=None,
) -> JointResult:
    """The intervals, the fit check and the :class:`JointResult` of a joint fit.

    A shared vehicle's intervals are the Laplace approximation's, joined over the strategy's
    other optima (:func:`join_modes`), then f1's checked by the profile of the MAP cost over the
    joint vector, theta and the free nuisances (``log_prior_x``: the fit's prior with the
    nuisances' rows; :func:`vbisi.inverse.profile.profile_f1` with ``n_theta``, only widens).
    """
    theta_x, fun, nit, ok, msg = fit
    joint = problem.joint
    theta, values = problem.split(theta_x)
    joint_d = problem.at(values)
    over = joint_d.road_overrun()
    if over.max() > 0.0:  # an offset moved further than the grid's margin (JointObjective.like)
        i = int(np.argmax(over))
        warnings.warn(
            f"the shared road is read {over[i]:.3g} m past the end of run {i}'s road at the fitted "
            "offsets (its grid was set at the registered ones): the road block holds that run's "
            "road at its end value there, and the fit may be biased; check the runs' offsets",
            RuntimeWarning,
            stacklevel=2,
        )
    if problem.structured:  # the nuisances' columns by blocks (O(N m) memory, not O(N^2 m))
        cols, col_blocks = problem.column_blocks(theta, values)
    else:
        cols, col_blocks = problem.columns(theta, values), None
    nuisance_doc: dict[str, Any] = {}
    for i, (r, v) in enumerate(zip(runs, values, strict=True)):
        for j, name in enumerate(r.names):
            if j in r.free:
                nuisance_doc[f"{name}[{i}]"] = {"value": float(v[j]), "std": None, "ci95": None}
            elif v[j] != r.mean[j]:
                nuisance_doc[f"{name}[{i}]"] = {"value": float(v[j]), "std": 0.0, "fixed": True}
    unc, check = None, None
    if o.uncertainty and joint.share_vehicle and s2 > 0:
        unc, check = laplace_uncertainty(
            joint_d, theta, prior, log_prior, model, freq, int(rng.integers(2**32)), cols, col_blocks
        )  # type: ignore[arg-type]
        if unc is not None:
            optima = other_optima(extra.get("runs"), lambda th: problem.split(th)[0])
            unc, check = join_modes(unc, check, optima, joint.known)
            if JOINT_PROFILE:
                prior_x = np.concatenate([prior, np.ones(problem.n_nuisance)])
                lp_x = log_prior if log_prior_x is None else log_prior_x
                profile_f1(unc, problem, theta_x, prior_x, lp_x, s2, freq, n_theta=problem.n_theta)
        if unc is not None and "nuisance" in unc:
            nuisance_doc.update(unc["nuisance"])
    if nuisance_doc:
        extra["nuisance"] = nuisance_doc
    if joint.registration is not None:  # the shared road: the registration and the road itself
        extra["registration"] = joint.registration.to_json()
        extra["shared_road"] = joint_d.shared_road(theta)
    extra["fit_quality"] = None if check is None else check.to_json()
    extra["fit"] = check
    run_x = tuple(joint_d.split(theta))
    vehicle, beam = unpack(run_x[0], joint.known)
    if freq is not None:  # as one crossing's (_one_result)
        extra["bridge_measurement"] = {
            "measured_f1_hz": freq[0],
            "measured_std_hz": freq[1],
            "identified_f1_hz": float(natural_frequencies(beam, 1)[0]),
            "residual": float(frequency_row(theta_x, joint.known, freq)[0]),
        }
    return JointResult(
        x=run_x[0],
        names=joint.single_names,
        vehicle=vehicle,
        beam=beam,
        fun=float(fun),
        nfev=counter.nfev,
        nit=int(nit),
        success=bool(ok),
        message=str(msg),
        start=joint.split(start)[0],
        road=joint_d.road(theta),
        bridge=joint_d.bridge(theta),
        frequencies_hz=natural_frequencies(beam, 5),
        wall_s=time.perf_counter() - t0,
        optimizer=o.optimizer,
        input=joint.input,
        extra=extra,
        uncertainty=unc,
        theta_joint=np.asarray(theta, dtype=float).copy(),
        joint_names=joint.names,
        run_x=run_x,
        run_fun=tuple(float(v) for v in joint_d.run_values(theta)),
        runs=tuple(run_label(obj, i) for i, obj in enumerate(joint.objectives)),
        share_vehicle=joint.share_vehicle,
        share_road=joint.share_road,
        weights=tuple(float(w) for w in joint.weights),
        run_offsets=tuple(float(v[0]) for v in values),
    )
