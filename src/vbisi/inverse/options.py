"""The settings of an identification (``[method]`` of the identification file), checked once.

:class:`IdentifyOptions` holds what :func:`vbisi.inverse.identify.identify` does with one
crossing or many (:class:`vbisi.inverse.joint.JointObjective`): the optimizer and its budget,
the prior's width, the noise propagation, the intervals, the weighting and how nuisances are
estimated. It is validated when it is built (:meth:`IdentifyOptions.from_method` builds it from
the parsed ``[method]`` table); the data-dependent inputs (the prior, the start, the noise
levels, the nuisances, a measured frequency) stay arguments of ``identify``.

The optimizer rule for a joint fit (one place, :meth:`IdentifyOptions.for_joint`): a joint fit
runs ``"robust"``, ``"least-squares"`` or ``"nelder-mead"`` (:data:`JOINT_OPTIMIZERS`);
``"multistart"`` and ``"differential-evolution"``, which draw starts of one crossing's
parameter vector, run as ``"least-squares"`` and the result says so (its ``optimizer`` is
``"least-squares"``, its ``message`` ends with the note, ``extra["optimizer_requested"]`` holds
the name asked for). ``weighting`` other than ``"none"`` is refused for a joint fit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from vbisi.errors import InputError
from vbisi.inverse._optimizers import DEFAULT_OPTIMIZER, OPTIMIZERS
from vbisi.inverse.nuisance import NUISANCE_METHODS
from vbisi.inverse.prior import DEFAULT_PRIOR, PRIOR_GROUPS, LogPrior, PriorWidths

__all__ = [
    "DEFAULT_OPTIMIZER", "DEFAULT_WEIGHTING", "JOINT_OPTIMIZERS", "OPTIMIZERS", "WEIGHTINGS",
    "IdentifyOptions",
]  # fmt: skip

WEIGHTINGS = ("none", "prewhiten", "residual")
"""How the residual is weighted (:func:`vbisi.inverse.identify.identify`'s ``weighting``,
``[method] weighting``)."""
DEFAULT_WEIGHTING = "none"

JOINT_OPTIMIZERS = ("robust", "least-squares", "nelder-mead")
"""The optimizers a joint fit runs as named; any other runs as :data:`JOINT_FALLBACK`."""
JOINT_FALLBACK = "least-squares"


@dataclass(frozen=True)
class IdentifyOptions:
    """How to identify (``[method]``), for one crossing and for many alike.

    Attributes
    ----------
    optimizer : str
        One of :data:`vbisi.inverse._optimizers.OPTIMIZERS` (default ``"robust"``).
    start_spread : float
        Half-width of a drawn start, relative (the start is ``prior * (1 +- start_spread)``;
        paper: 0.2); in [0, 1) where a start is drawn (checked there).
    max_evaluations : int
        Budget of objective evaluations (residual vectors; a joint evaluation evaluates every
        crossing), >= 1; per start for ``"multistart"``.
    prior_sigma : PriorWidths, float, tuple of float, or None
        The log-normal prior around the prior guess (:mod:`vbisi.inverse.prior`): structured
        widths per group with a common stiffness factor (default :data:`DEFAULT_PRIOR`: vehicle
        0.25, rhoA 0.2, alpha and beta 0.7, the EIs' common factor 0.3 and their element
        variation 0.1, log units; a mapping of group names is taken as one); or independent
        standard deviations in log units, one for all or one per parameter, each > 0 (0.12:
        known within about +-20 %); a :class:`~vbisi.inverse.prior.LogPrior` of the problem's
        parameters as it is; None: no prior (plain least squares).
    noise_samples : int
        Monte-Carlo samples of the propagated noise (each a residual vector).
    starts, workers : int
        Starts and processes of ``"multistart"`` (``starts`` >= 1 there).
    uncertainty : bool
        Standard errors and 95 % intervals (the Laplace approximation at the estimate).
    weighting : str
        One of :data:`WEIGHTINGS`.
    nuisance_method : str
        ``"profile"`` or ``"joint"`` (:data:`vbisi.inverse.nuisance.NUISANCE_METHODS`).
    """

    optimizer: str = DEFAULT_OPTIMIZER
    start_spread: float = 0.2
    max_evaluations: int = 20000
    prior_sigma: PriorWidths | LogPrior | float | tuple[float, ...] | None = DEFAULT_PRIOR
    noise_samples: int = 16
    starts: int = 8
    workers: int = 1
    uncertainty: bool = True
    weighting: str = DEFAULT_WEIGHTING
    nuisance_method: str = "profile"

    def __post_init__(self):
        if self.optimizer not in OPTIMIZERS:
            raise InputError(
                f"must be one of {', '.join(OPTIMIZERS)}, got {self.optimizer!r}", field="method.optimizer"
            )
        if self.max_evaluations < 1:
            raise InputError("must be >= 1", field="method.max_evaluations")
        ps = self.prior_sigma
        if isinstance(ps, Mapping):
            unknown = sorted(set(ps) - set(PRIOR_GROUPS))
            if unknown:
                raise InputError(
                    f"unknown prior group {unknown[0]!r} (groups: {', '.join(PRIOR_GROUPS)})",
                    field="method.prior_sigma",
                )
            object.__setattr__(self, "prior_sigma", PriorWidths(**ps))
        elif isinstance(ps, bool):
            raise InputError(
                "must be a number > 0, a table of group widths or None", field="method.prior_sigma"
            )
        elif ps is not None and not isinstance(ps, PriorWidths | LogPrior):
            if not np.isscalar(ps):
                object.__setattr__(self, "prior_sigma", tuple(float(v) for v in np.ravel(ps)))
            arr = np.asarray(self.prior_sigma, dtype=float)
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise InputError("must be > 0", field="method.prior_sigma")
        if self.weighting not in WEIGHTINGS:
            raise InputError(
                f"must be one of {', '.join(WEIGHTINGS)}, got {self.weighting!r}", field="method.weighting"
            )
        if self.nuisance_method not in NUISANCE_METHODS:
            raise InputError(f"must be one of {', '.join(NUISANCE_METHODS)}", field="nuisance_method")
        if self.optimizer == "multistart" and self.starts < 1:
            raise InputError("must be >= 1", field="method.starts")

    @classmethod
    def from_method(cls, method: Mapping[str, Any], **overrides) -> IdentifyOptions:
        """The options of a parsed ``[method]`` table (:func:`vbisi.io.config.parse_identification`'s
        ``config.method``; its input, filter, seed and noise keys are not identify's options)."""
        keys = (
            "optimizer",
            "start_spread",
            "max_evaluations",
            "starts",
            "workers",
            "prior_sigma",
            "weighting",
        )
        kw = {k: method[k] for k in keys if k in method}
        return cls(**(kw | overrides))

    @property
    def sigma(self) -> PriorWidths | float | np.ndarray | None:
        """:attr:`prior_sigma` with a tuple as an array."""
        ps = self.prior_sigma
        return np.asarray(ps, dtype=float) if isinstance(ps, tuple) else ps

    def log_prior(self, names) -> LogPrior | None:
        """The prior over the parameters ``names`` (:meth:`vbisi.inverse.prior.LogPrior.of`;
        None: no prior)."""
        return LogPrior.of(self.prior_sigma, names)

    def for_joint(self) -> tuple[IdentifyOptions, str | None]:
        """The options a joint fit runs with, and the note when the optimizer was replaced.

        The one optimizer rule for several crossings (this module's docstring): optimizers of
        :data:`JOINT_OPTIMIZERS` as they are, any other as :data:`JOINT_FALLBACK`; a
        ``weighting`` other than ``"none"`` is bad input.
        """
        if self.weighting != "none":
            raise InputError(
                f"weighting {self.weighting!r} is not available for a joint fit yet", field="method.weighting"
            )
        if self.optimizer in JOINT_OPTIMIZERS:
            return self, None
        note = f"{self.optimizer} is not available for a joint fit: {JOINT_FALLBACK} ran"
        return dataclasses.replace(self, optimizer=JOINT_FALLBACK), note
