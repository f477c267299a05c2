"""The result of an identification (:func:`vbisi.inverse.identify.identify`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vbisi.inverse.objective import BridgeEstimate, RoadEstimate
from vbisi.model.params import Beam, HalfCar

DETERMINED_SHARE = 0.25
"""A quantity is ``determined`` by the data when its posterior variance (in log) is at most this
fraction of its prior's: the data at least halved the prior's standard deviation, i.e. carry at
least three times the prior's information about it (the information of a Gaussian prior and
data add: posterior variance ``1 / (1/prior + 1/data)``, a quarter of the prior's when the data
carry three times as much). Under the wide default prior (:mod:`vbisi.inverse.prior`) "as much
as the prior" (0.5) called f1 determined with log-sds of 10-12 % whose intervals missed the
truth on 5 of 27 grid sessions with priors 20-30 % off (docs/robustness.md, "Honest default
priors"); at 0.25 none of the crossings that determined f1 before lost the verdict."""

DETERMINED_STD_LOG = 1.0
"""Without a prior a quantity is ``determined`` when its log-sd is below this (a factor e at one
standard deviation): the capped log-sd 10 of a direction the data leave free is not."""


MODE_COST = 6.0
"""Another optimum of the strategy's starts whose MAP cost (chi-square units, divided by the fit
check's inflation) is within this of the best's, i.e. a posterior density at least e^-3 of the
estimate's, and whose f1 lies outside the estimate's interval, is reported in ``fit_quality``
(``"ambiguous"``) and the intervals are joined over both: the Laplace interval describes one
mode only."""


@dataclass(frozen=True)
class IdentificationResult:
    """The outcome of :func:`vbisi.inverse.identify.identify` (SciPy's result vocabulary).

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
        Standard errors and 95 % intervals (see :func:`vbisi.inverse.identify.identify`), when a noise
        level is known.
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


@dataclass(frozen=True)
class JointResult(IdentificationResult):
    """The outcome of :func:`vbisi.inverse.identify.identify` of several crossings.

    (A :class:`~vbisi.inverse.joint.JointObjective`.)

    The inherited fields describe the first run, exactly as a single-run
    :class:`IdentificationResult` would (``x`` is run 0's ``theta`` of 12 + Ne
    values in :func:`~vbisi.model.params.parameter_names` order, ``vehicle`` its vehicle, ``road`` and
    ``bridge`` its estimates), except that ``fun`` is the joint objective and ``nfev`` counts
    joint evaluations (each evaluates every run).

    Attributes
    ----------
    theta_joint : ndarray, shape (n_parameters,)
        The identified joint vector (:attr:`JointObjective.names` order).
    joint_names : tuple of str
    run_x : tuple of ndarray
        Each run's identified ``theta`` (12 + Ne values).
    run_fun : tuple of float
        Each run's own objective J_i at ``run_x[i]`` (unweighted).
    runs : tuple of str
        Each run's source (its file, when it was read from one).
    share_vehicle, share_road : bool
        How the joint problem was posed.
    weights : tuple of float
        Each run's weight in the joint objective.
    run_offsets : tuple of float
        Each run's along-track offset at the estimate, m (0 unless fixed or free,
        ``nuisance``); ``extra["nuisance"]`` holds the free ones' intervals.
    """

    theta_joint: np.ndarray = field(default_factory=lambda: np.empty(0))
    joint_names: tuple[str, ...] = ()
    run_x: tuple[np.ndarray, ...] = ()
    run_fun: tuple[float, ...] = ()
    runs: tuple[str, ...] = ()
    share_vehicle: bool = True
    share_road: bool = False
    weights: tuple[float, ...] = ()
    run_offsets: tuple[float, ...] = ()

    @property
    def joint_params(self) -> dict[str, float]:
        """The joint vector by name (:attr:`joint_names`)."""
        return dict(zip(self.joint_names, self.theta_joint.tolist(), strict=True))
