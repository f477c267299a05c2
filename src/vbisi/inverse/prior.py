"""The prior of an identification: a Gaussian in p = log(theta / prior), with a covariance.

What a user knows before the data is one object, :class:`LogPrior`: a covariance ``Sigma`` of
the log-parameters (their names beside it), its whitening rows ``W p`` with ``W'W = Sigma^-1``
(the MAP residual's prior rows), its precision ``Sigma^-1`` (the Laplace covariance's prior
term) and the prior variance ``g' Sigma g`` of any linearised log-quantity (what a quantity's
``prior_share`` is measured against).

It is built from the ``[method] prior_sigma`` of an identification file
(:meth:`LogPrior.of`):

- a number or one number per parameter: independent widths (``Sigma`` diagonal), as before 0.4;
- :class:`PriorWidths` (the default): widths per group, and for the element stiffnesses a common
  factor with element-to-element variation around it,
  ``Sigma_EI = s_c^2 11' + s_e^2 I`` (docs/method.md, "The prior");
- None: no prior.

The names may carry a run suffix (``d1[0]``, a joint fit's per-crossing vehicle): a parameter's
group is its name's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from vbisi.errors import InputError
from vbisi.model.params import TYRE_UNKNOWNS, VEHICLE_UNKNOWNS, parameter_names

__all__ = [
    "DEFAULT_PRIOR",
    "PRIOR_GROUPS",
    "LogPrior",
    "PinnedPrior",
    "PriorWidths",
    "common_update",
    "spread_common_variance",
]

PRIOR_GROUPS = ("vehicle", "mass", "damping", "stiffness", "element", "tyre_damping")
"""The groups of :class:`PriorWidths` (``[method] prior_sigma = {vehicle = ..., ...}``)."""

RELAX_FACTOR = 2.0
"""How much wider a group's prior is taken when the fit check asks whether the prior is what the
data disagree with (:meth:`LogPrior.relaxed_groups`, :func:`vbisi.inverse._intervals.prior_conflicts`)."""


@dataclass(frozen=True)
class PriorWidths:
    """Structured prior widths (log units: 0.25 is a factor e^0.25 = 1.28 at one standard deviation).

    The default says "the truck is known roughly, the bridge poorly": a vehicle datasheet and a
    weighbridge, a bridge drawing whose as-built stiffness (concrete modulus, cracking,
    composite action, bearings) is uncertain by tens of percent in common, and less so from
    element to element.

    Attributes
    ----------
    vehicle : float
        Each vehicle parameter (d1, cs, ks, mu, ku), independent; default 0.25.
    mass : float
        The bridge's mass per length rhoA; default 0.2.
    damping : float
        Each Rayleigh coefficient (alpha, beta), independent; default 0.7 (a damping ratio of
        2 % is 1-4 % at one standard deviation).
    stiffness : float
        The common factor of every element's EI; default 0.3.
    element : float
        Each element's EI about the common factor; default 0.1.
    tyre_damping : float
        Each tyre's damping cu1, cu2, independent, where it is identified (``[prior] cu1, cu2``);
        default 0.7: a tyre's damping is rarely on a datasheet, and the literature's values for
        one truck tyre span a factor of about 2-3 (a few 1e3 to 1e4 N s/m).
    """

    vehicle: float = 0.25
    mass: float = 0.2
    damping: float = 0.7
    stiffness: float = 0.3
    element: float = 0.1
    tyre_damping: float = 0.7

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
                raise InputError(f"must be a number > 0, got {v!r}", field=f"method.prior_sigma.{f.name}")
            object.__setattr__(self, f.name, float(v))

    def to_dict(self) -> dict[str, float]:
        """The widths by group name (as ``result.json``'s ``config.method.prior_sigma`` holds them)."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


DEFAULT_PRIOR = PriorWidths()
"""The default prior of :func:`vbisi.inverse.identify.identify` and of ``[method]``."""


def _base(name: str) -> str:
    return name.split("[", 1)[0]


@dataclass(frozen=True, eq=False)
class LogPrior:
    """A Gaussian prior of the log-parameters ``p = log(theta / prior)``: ``p ~ N(0, Sigma)``.

    Attributes
    ----------
    names : tuple of str
        The parameters, in the order of ``covariance``'s rows.
    covariance : ndarray, shape (n, n)
        ``Sigma`` (log units squared), symmetric positive definite.
    """

    names: tuple[str, ...]
    covariance: np.ndarray

    def __post_init__(self):
        cov = np.array(self.covariance, dtype=float)
        n = len(self.names)
        if cov.shape != (n, n) or not np.all(np.isfinite(cov)) or not np.allclose(cov, cov.T, rtol=1e-12):
            raise InputError(f"needs a finite symmetric {n} x {n} covariance", field="method.prior_sigma")
        try:
            chol = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            raise InputError(
                "the prior covariance is not positive definite", field="method.prior_sigma"
            ) from None
        diagonal = bool(np.count_nonzero(cov - np.diag(np.diag(cov))) == 0)
        if diagonal:
            w = np.diag(1.0 / np.sqrt(np.diag(cov)))
        else:
            import scipy.linalg

            w = scipy.linalg.solve_triangular(chol, np.eye(n), lower=True)
        cov.setflags(write=False)
        w.setflags(write=False)
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "covariance", cov)
        object.__setattr__(self, "_w", w)
        object.__setattr__(self, "_diagonal", diagonal)
        prec = w.T @ w
        prec.setflags(write=False)
        object.__setattr__(self, "_precision", prec)

    # -- construction -------------------------------------------------------------------------

    @classmethod
    def independent(cls, names: Sequence[str], sigma) -> LogPrior:
        """Independent widths: one for all, one per name, or one per single-run parameter
        (12 + Ne values, mapped onto a joint layout's ``name[i]`` by the name)."""
        names = tuple(names)
        s = np.ravel(np.asarray(sigma, dtype=float))
        if s.size == 1:
            s = np.full(len(names), s[0])
        elif s.size != len(names):
            single = _single_names(names)
            if s.size != len(single):
                raise InputError(
                    f"needs one width or {len(single)}, got {s.size}", field="method.prior_sigma"
                )
            index = {n: i for i, n in enumerate(single)}
            if any(_base(n) not in index for n in names):
                raise InputError(f"needs {len(names)} widths, got {s.size}", field="method.prior_sigma")
            s = np.array([s[index[_base(n)]] for n in names])
        if not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise InputError("must be > 0", field="method.prior_sigma")
        return cls(names, np.diag(s**2))

    @classmethod
    def structured(cls, names: Sequence[str], widths: PriorWidths = DEFAULT_PRIOR) -> LogPrior:
        """The structured prior of :class:`PriorWidths` over ``names``.

        Vehicle parameters (of every run), the tyre damping (``tyre_damping``) and the
        bridge's rhoA, alpha, beta are independent;
        the element stiffnesses ``EI_j`` share a common factor:
        ``Cov(log EI_i, log EI_j) = stiffness^2 + element^2 [i = j]``.
        """
        names = tuple(names)
        n = len(names)
        cov = np.zeros((n, n))
        ei = []
        for i, name in enumerate(names):
            b = _base(name)
            if b in VEHICLE_UNKNOWNS:
                cov[i, i] = widths.vehicle**2
            elif b == "rhoA":
                cov[i, i] = widths.mass**2
            elif b in ("alpha", "beta"):
                cov[i, i] = widths.damping**2
            elif b.startswith("EI_"):
                ei.append(i)
            elif b in TYRE_UNKNOWNS:
                cov[i, i] = widths.tyre_damping**2
            else:
                raise InputError(f"no prior group for the parameter {name!r}", field="method.prior_sigma")
        if ei:
            idx = np.array(ei)
            cov[np.ix_(idx, idx)] = widths.stiffness**2
            cov[idx, idx] += widths.element**2
        return cls(names, cov)

    @classmethod
    def of(cls, spec, names: Sequence[str]) -> LogPrior | None:
        """The prior that a ``prior_sigma`` value stands for over ``names`` (None: no prior).

        ``spec``: None, a :class:`PriorWidths`, a :class:`LogPrior` (returned as it is when its
        names are ``names``), a number or a sequence of numbers (independent widths).
        """
        if spec is None:
            return None
        if isinstance(spec, LogPrior):
            if spec.names != tuple(names):
                raise InputError("the prior's parameters are not the problem's", field="method.prior_sigma")
            return spec
        if isinstance(spec, PriorWidths):
            return cls.structured(names, spec)
        return cls.independent(names, spec)

    def extended(self, names: Sequence[str], sigma) -> LogPrior:
        """This prior with more parameters after it, independent of it and of each other
        (widths ``sigma``, one per name): a joint fit's nuisances."""
        names = tuple(names)
        s = np.broadcast_to(np.asarray(sigma, dtype=float), (len(names),))
        n, k = len(self.names), len(names)
        cov = np.zeros((n + k, n + k))
        cov[:n, :n] = self.covariance
        cov[n:, n:] = np.diag(s**2)
        return LogPrior(self.names + names, cov)

    # -- use -------------------------------------------------------------------------------------

    @property
    def n(self) -> int:
        return len(self.names)

    @property
    def precision(self) -> np.ndarray:
        """``Sigma^-1``, shape (n, n) (read-only)."""
        return self._precision  # type: ignore[attr-defined]

    @property
    def whitening(self) -> np.ndarray:
        """``W`` with ``W'W = Sigma^-1`` (lower triangular, ``L^-1`` of ``Sigma = L L'``)."""
        return self._w  # type: ignore[attr-defined]

    @property
    def is_diagonal(self) -> bool:
        """Whether the parameters are independent under this prior."""
        return self._diagonal  # type: ignore[attr-defined]

    @property
    def std(self) -> np.ndarray:
        """Each parameter's own prior log-sd, shape (n,)."""
        return np.sqrt(np.diag(self.covariance))

    def rows(self, p: np.ndarray) -> np.ndarray:
        """The MAP residual's prior rows ``W p`` (their squares sum to ``p' Sigma^-1 p``)."""
        p = np.asarray(p, dtype=float)
        if self._diagonal:  # type: ignore[attr-defined]
            return p * np.diag(self._w)  # type: ignore[attr-defined]
        return self._w @ p  # type: ignore[attr-defined]

    def cost(self, p: np.ndarray) -> float:
        """``p' Sigma^-1 p``, the prior's part of the MAP cost."""
        r = self.rows(p)
        return float(r @ r)

    def gradient(self, p: np.ndarray) -> np.ndarray:
        """``Sigma^-1 p`` (half the gradient of :meth:`cost`)."""
        return self._precision @ np.asarray(p, dtype=float)  # type: ignore[attr-defined]

    def variance(self, g: np.ndarray) -> float:
        """The prior variance ``g' Sigma g`` of a linearised log-quantity with gradient ``g``."""
        g = np.asarray(g, dtype=float)
        return float(g @ self.covariance @ g)

    def relaxed_groups(self, factor: float = RELAX_FACTOR) -> dict[str, LogPrior]:
        """This prior with one group's widths ``factor`` times wider, for each group it has.

        The groups are :data:`PRIOR_GROUPS`' (``[method] prior_sigma``'s keys), read from the
        names: ``vehicle`` (d1, cs, ks, mu, ku of every run), ``mass`` (rhoA), ``damping``
        (alpha, beta), ``tyre_damping`` (cu). A stiffness block of the structured form
        ``c 11' + e^2 I`` (:meth:`structured`) gives two, ``stiffness`` (its common ``c``) and
        ``element`` (``e^2``), each scaled by ``factor^2`` alone; any other stiffness block is
        one group, ``stiffness``. A group's rows and columns are scaled by ``factor``
        (``D Sigma D``), its correlations with the rest kept.

        Parameters
        ----------
        factor : float
            > 1.

        Returns
        -------
        dict
            ``{group: LogPrior}`` in :data:`PRIOR_GROUPS` order, the groups this prior has.
        """
        f = float(factor)
        if not f > 1.0:
            raise InputError("must be > 1", field="factor")
        base = [_base(n) for n in self.names]
        members = {
            "vehicle": [i for i, b in enumerate(base) if b in VEHICLE_UNKNOWNS],
            "mass": [i for i, b in enumerate(base) if b == "rhoA"],
            "damping": [i for i, b in enumerate(base) if b in ("alpha", "beta")],
            "tyre_damping": [i for i, b in enumerate(base) if b in TYRE_UNKNOWNS],
        }
        ei = np.array([i for i, b in enumerate(base) if b.startswith("EI_")], dtype=int)
        cov = self.covariance
        out: dict[str, LogPrior] = {}

        def scaled(idx) -> LogPrior:
            d = np.ones(self.n)
            d[idx] = f
            return LogPrior(self.names, d[:, None] * cov * d[None, :])

        blocks: dict[str, LogPrior] = {}
        if ei.size:
            B = cov[np.ix_(ei, ei)]
            off = B[~np.eye(ei.size, dtype=bool)]
            c = float(off[0]) if off.size else 0.0
            e2 = float(np.diag(B)[0]) - c
            structured = (
                ei.size > 1
                and c > 0
                and e2 > 0
                and np.allclose(off, c, rtol=1e-9, atol=0.0)
                and np.allclose(np.diag(B), c + e2, rtol=1e-9, atol=0.0)
            )
            if structured:
                for name, add in (("stiffness", np.full(B.shape, c)), ("element", e2 * np.eye(ei.size))):
                    new = cov.copy()
                    new[np.ix_(ei, ei)] += (f * f - 1.0) * add
                    blocks[name] = LogPrior(self.names, new)
            else:
                blocks["stiffness"] = scaled(ei)
        for group in PRIOR_GROUPS:
            if group in blocks:
                out[group] = blocks[group]
            elif members.get(group):
                out[group] = scaled(members[group])
        return out

    def to_json(self) -> dict:
        """The prior as written in ``result.json`` (``uncertainty.prior``): each parameter's own
        log-sd, and the correlated stiffness block when there is one."""
        out: dict = {"std_log": dict(zip(self.names, self.std.tolist(), strict=True))}
        if not self.is_diagonal:
            out["covariance_log"] = self.covariance.tolist()
        return out


class PinnedPrior:
    """A :class:`LogPrior`'s rows (or none) and one more, ``(value(p) - target) / width``: the
    prior of a brief refit with one function of the log-parameters held near ``target`` (a
    profile's point: :func:`vbisi.inverse.profile.profile_f1`,
    :func:`vbisi.inverse.identify.common_offset_profile`).

    Parameters
    ----------
    base : LogPrior or None
        The fit's prior (its rows ``base.rows(p)``).
    n : int
        The number of log-parameters ``p``.
    value : callable
        ``value(p) -> float``, the held quantity (e.g. log f1, or the runs' mean log-offset).
    target : float
        The value to hold, in ``value``'s units.
    width : float
        The row's width in those units (narrow: the pin carries far more information than the
        data and the prior on that quantity).
    """

    def __init__(self, base, n: int, value, target: float, width: float):
        self.base, self.n, self.value = base, int(n), value
        self.target, self.width = float(target), float(width)

    def rows(self, p: np.ndarray) -> np.ndarray:
        """The prior's rows and the pin's, at ``p = log(theta / prior)``."""
        own = np.zeros(0) if self.base is None else self.base.rows(p)
        return np.append(own, (self.value(p) - self.target) / self.width)

    def cost(self, p: np.ndarray) -> float:
        """The rows' sum of squares."""
        r = self.rows(p)
        return float(r @ r)


def spread_common_variance(values, sigma, level: float = 0.95) -> float:
    """The common variance ``c`` that the spread of several runs' estimates says their mean has.

    Runs' speed scales are independent draws ``s_i ~ N(1, sigma_s^2)`` with ``sigma_s`` unknown;
    their prior ``N(1, sigma_i^2)`` states a width per run. A joint fit with a shared road sees the
    scales' differences (to a few 1e-4) but not their mean (the road block follows the runs' mean
    scale; the bridge adds nothing measurable: docs/robustness.md), so the mean's interval is its
    prior's, ``sqrt(sum sigma_i^2) / N``, however far the runs spread. With ``sigma_s``
    estimated from the runs' own spread ``S^2`` (``N - 1`` degrees of freedom), ``(mean - 1) /
    (S / sqrt(N))`` is Student-t, so the Gaussian interval of the mean at ``level`` holds it when
    its variance is ``tau^2 S^2 / N``, ``tau = t_{N-1} / z`` at ``level`` (1.123 for 12 runs at 95
    %). ``c`` is what that lacks of the prior's ``sum sigma_i^2 / N^2``: added to every pair of
    the runs' prior covariance (``D + c 11'``, :func:`common_update`) it gives the mean that
    variance and leaves the differences' prior as it was (exactly where the widths are equal).

    Parameters
    ----------
    values : array_like, shape (N,)
        The runs' estimates (dimensionless speed scales, or any quantity in the units of ``sigma``).
    sigma : array_like, shape (N,)
        Their prior standard deviations, same units.
    level : float
        The intervals' level.

    Returns
    -------
    float
        ``max(0, tau^2 S^2 / N - sum sigma_i^2 / N^2)``, units of ``sigma`` squared; 0 for fewer
        than three runs (a spread of two says too little) or a spread within the prior's.
    """
    import scipy.stats  # (scipy.stats is slow to import: only here)

    v = np.ravel(np.asarray(values, dtype=float))
    s = np.ravel(np.asarray(sigma, dtype=float))
    n = v.size
    if n < 3 or s.size != n:
        return 0.0
    q = 0.5 + 0.5 * level
    tau = float(scipy.stats.t.ppf(q, n - 1) / scipy.stats.norm.ppf(q))
    c = tau**2 * float(np.var(v, ddof=1)) / n - float(np.sum(s**2)) / n**2
    return max(c, 0.0)


def common_update(
    mean: np.ndarray | None, cov: np.ndarray, idx, sigma, c: float, center: float = 1.0
) -> tuple[np.ndarray | None, np.ndarray]:
    """A Gaussian posterior recomputed for a common component added to some parameters' prior.

    The posterior ``N(mean, cov)`` was obtained with the prior of the parameters ``idx``
    independent, ``N(center, diag(sigma^2))``; this is the posterior, exactly (a Gaussian
    likelihood, as the Laplace approximation's), under the prior ``N(center, D + c 11')`` on them
    instead, every other prior term unchanged. With ``g = D^-1 1`` (zero off ``idx``),
    ``(D + c 11')^-1 = D^-1 - gamma g g'``, ``gamma = c / (1 + c 1'D^-1 1)``, so the posterior
    precision loses ``gamma g g'`` (Sherman-Morrison):

    ``cov' = cov + gamma (cov g)(cov g)' / (1 - gamma g' cov g)``,
    ``mean' = mean + gamma g'(mean - center) cov' g``.

    Parameters
    ----------
    mean : ndarray, shape (m,), or None
        Posterior mean (the MAP estimate); None: the covariance only.
    cov : ndarray, shape (m, m)
        Its covariance.
    idx : sequence of int
        The parameters that share the common component (at least one).
    sigma : array_like, shape (len(idx),)
        Their independent prior standard deviations (the units of ``mean``).
    c : float
        The common component's variance (>= 0; :func:`spread_common_variance`).
    center : float
        Their prior mean.

    Returns
    -------
    (ndarray, ndarray)
        ``mean'`` (None with ``mean`` None) and ``cov'``; the inputs themselves where ``c`` is 0.
    """
    if not c > 0:
        return mean, cov
    idx = np.asarray(idx, dtype=int)
    g = np.zeros(cov.shape[0])
    g[idx] = 1.0 / np.asarray(sigma, dtype=float) ** 2
    gamma = c / (1.0 + c * g.sum())
    cg = cov @ g
    new_cov = cov + gamma * np.outer(cg, cg) / (1.0 - gamma * (g @ cg))
    if mean is None:
        return None, new_cov
    return mean + gamma * float(g[idx] @ (mean[idx] - center)) * (new_cov @ g), new_cov


def _single_names(names: Sequence[str]) -> tuple[str, ...]:
    """The single-run parameter names a (possibly joint) layout is made of, in their order."""
    n_el = sum(1 for n in names if _base(n).startswith("EI_"))
    return parameter_names(n_el, tyre_damping=any(_base(n) in TYRE_UNKNOWNS for n in names))
