"""Change detection and localisation over a bridge's crossings (pure numerics: arrays in, results out).

The model (docs/monitoring.md). Each crossing i gives an estimate y_i of log f1 (and of each
log EI_j) with a stated standard deviation s_i (its interval). Over a baseline period

    y_i = x_i' beta + e_i,    e_i ~ N(0, v_i),    x_i = [1, T_i - T_ref]  (T: temperature, optional)

where v_i accounts for both the estimate's interval and the crossing-to-crossing scatter:
``v_i = kappa s_i^2 + tau^2`` (random effects), kappa >= 0 and tau^2 >= 0 by maximum likelihood
over the baseline. Stated intervals that explain the scatter get kappa ~ 1; intervals that
are too wide (a prior dominating an estimate) or that hardly vary with the actual error get
less weight, the scatter tau^2 more -- weighting by intervals that do not predict the error
would understate the variance of a weighted mean and raise the false-alarm rate.
A recent window of crossings is compared with the baseline's prediction: the weighted mean
offset ``delta`` and its variance (the window's own and the baseline fit's), a two-sided z
test. Several windows (the last 30, 60, 90 days, ...) are tested and their smallest p-value is
adjusted for the number of windows by their joint normal distribution (nested windows share
crossings; Bonferroni as an option), so the false-alarm rate of a check is ``alpha``.

Location: the same test on each log EI_j over the window that decided; elements ranked by
their z (the most negative first for a loss), with simultaneous (Sidak) 95 % intervals.

Sizes. Each crossing's estimate is a MAP estimate, shrunk towards the identification's prior:
in the linearised log space its posterior precision is the prior's plus the data's, so a
crossing whose data carry little information reports (nearly) its prior, and a window mean of
such estimates moves by a fraction of the real change. :func:`data_only` removes each
crossing's prior (posterior precision minus prior precision; the data-only estimate
``(P_post m_post - P_prior m_prior) / (P_post - P_prior)``), crossings with no data
information excluded and counted; :func:`change_size` compares the windows of these
data-only estimates with the same random-effects model, so its interval is one of the real
change. :func:`detectable_change` is the change the check would find with 90 % power at its
false-alarm rate, from the same variances.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from statistics import NormalDist

import numpy as np

__all__ = [
    "MAX_PRIOR_SHARE",
    "SIZE_MAX_STD_LOG",
    "BaselineModel",
    "ChangeResult",
    "ChangeSize",
    "DegenerateBaseline",
    "ElementChange",
    "Estimates",
    "ScanResult",
    "StiffnessProjection",
    "change_size",
    "data_only",
    "detect_change",
    "detectable_change",
    "element_series",
    "ewma_chart",
    "f2_sf",
    "fit_baseline",
    "mvn_inside",
    "norm_isf",
    "norm_sf",
    "offset_test",
    "scan_change",
    "scan_covariance",
    "seasonal_test",
    "stiffness_projection",
    "t_isf",
    "window_correlation",
    "window_offsets",
]

YEAR_DAYS = 365.25
RHO_GRID = np.linspace(0.0, 1.0, 21)
"""Shares of the per-crossing variance carried by the stated intervals, tried by :func:`fit_baseline`."""
MIN_TEMPERATURE_SPREAD = 2.0
"""deg C: a baseline whose temperatures span less is not regressed on temperature."""
SCATTER_FLOOR = 1e-9
"""Log scale: a baseline whose estimates scatter less about their fit (RMS) is refused
(:class:`DegenerateBaseline`); rounding alone leaves ~1e-14, real crossings 1e-3 and more."""
RANK_RCOND = 1e-9
"""Directions in which the baseline's bridge estimates scatter less than this share of the
largest (eigenvalues of their covariance) are left out of :func:`stiffness_projection`."""
MAX_PRIOR_SHARE = 0.95
"""A crossing whose estimate's posterior variance is more than this share of its prior's
(``prior_share``; the data carry under 1/19 of the prior's information) gives no data-only
estimate: removing its prior would amplify the estimate's last digits (and the linearisation's
error) by more than 20. Such crossings are left out of :func:`change_size` and counted."""
SIZE_MAX_STD_LOG = 0.25
"""A change's size is ``determined`` when the standard error of its log is at most this (a 95 %
interval within a factor ``exp(+-0.49)``): wider, and the interval says that the crossings do not
carry the size, whatever its centre."""
POWER = 0.9
"""The power at which :func:`detectable_change` states the smallest detectable change."""
MVN_DIRECTIONS = 1 << 18
"""Most directions of the window adjustment's Monte Carlo (:func:`mvn_inside`)."""

# The distribution functions the check needs, from the standard library: importing scipy.stats
# costs 1-2.5 s, more than the check itself over 10,000 crossings (its CLI answers in <= 2 s).
_STD_NORMAL = NormalDist()


def norm_sf(x: float) -> float:
    """Standard normal survival function ``P(Z > x)`` (``scipy.stats.norm.sf``), exact in the tail."""
    return 0.5 * math.erfc(float(x) / math.sqrt(2.0))


def norm_isf(q: float) -> float:
    """Inverse of :func:`norm_sf`: the ``x`` with ``P(Z > x) = q``, ``0 < q < 1``."""
    return -_STD_NORMAL.inv_cdf(float(q))


def t_isf(q: float, df: float) -> float:
    """Student's t upper quantile (``scipy.stats.t.isf``) by Hill's expansion in 1/df.

    The normal quantile plus terms to ``df^-4`` (Abramowitz & Stegun 26.7.5; the check does
    not import ``scipy.stats``): relative error under 0.4 % for df >= 5 and under 2e-4 for
    df >= 10 at the 97.5 % to 99.9 % levels (slightly small, never large).
    """
    z = norm_isf(q)
    g1 = (z**3 + z) / 4.0
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96.0
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384.0
    g4 = (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / 92160.0
    return z + g1 / df + g2 / df**2 + g3 / df**3 + g4 / df**4


def f2_sf(f: float, df2: float) -> float:
    """Survival function of the F distribution with (2, ``df2``) degrees of freedom, in closed form.

    ``F = (X1 / 2) / (X2 / df2)`` with ``X1 ~ chi2(2)``, an exponential of mean 2, so
    ``P(F > f) = E[exp(-f X2 / df2)] = (1 + 2 f / df2) ** (-df2 / 2)`` (the chi2 moment generating
    function).
    """
    return float((1.0 + 2.0 * max(float(f), 0.0) / df2) ** (-df2 / 2.0))


def _chi_cdf(r: np.ndarray, k: int) -> np.ndarray:
    """CDF of the chi distribution with ``k`` degrees of freedom (the length of a k-D standard normal).

    The regularised lower gamma function ``P(k / 2, r^2 / 2)`` for whole ``k`` in closed form:
    ``1 - exp(-x) sum_{j<m} x^j / j!`` for ``k = 2m``, and ``erf(sqrt x) - exp(-x) sum_{j<m}
    x^(j+1/2) / Gamma(j + 3/2)`` for ``k = 2m + 1`` (``x = r^2 / 2``).
    """
    r = np.asarray(r, float)
    fin = np.isfinite(r)
    x = np.where(fin, 0.5 * r**2, 0.0)
    m = k // 2
    if k % 2 == 0:
        terms = sum(x**j / math.factorial(j) for j in range(m))
        out = 1.0 - np.exp(-x) * terms
    else:
        erf = np.frompyfunc(math.erf, 1, 1)
        terms = sum(x ** (j + 0.5) / math.gamma(j + 1.5) for j in range(m)) if m else 0.0
        out = erf(np.sqrt(x)).astype(float) - np.exp(-x) * terms
    return np.where(fin, np.clip(out, 0.0, 1.0), 1.0)


def mvn_inside(
    corr: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    target: float | None = None,
    tol: float = 1e-4,
    directions: int = MVN_DIRECTIONS,
    seed: int = 0,
) -> tuple[float, float]:
    """``P(lower < Z < upper)`` for ``Z ~ N(0, corr)``, by seeded spherical-radial Monte Carlo.

    ``Z = R L d`` with ``L L' = corr``, ``d`` uniform on the unit sphere and ``R`` chi-distributed
    (Deak's method): along each direction the ray meets the box in an interval ``[r0, r1]`` of
    ``R``, whose probability is known in closed form (:func:`_chi_cdf`), so only the direction
    is sampled (in antithetic pairs) -- orders of magnitude less variance than counting points
    in the box. A singular ``corr`` (identical windows) is allowed. Directions are added in
    doubling stages (from 2**11 pairs) until the standard error of ``1 - inside`` is at most
    ``max(tol, |1 - inside - target| / 50)`` (a p-value far from the threshold ``target`` needs
    less precision to be read right) or ``directions`` are spent.

    Parameters
    ----------
    corr : ndarray (k, k)
        Correlation (or covariance) matrix.
    lower, upper : ndarray (k,)
        The box (``-inf`` / ``inf`` allowed).
    target : float, optional
        The threshold a caller compares ``1 - inside`` with (e.g. alpha); None: ``tol`` throughout.
    tol : float
        Standard error wanted near ``target``.
    directions : int
        At most this many directions (pairs count twice).
    seed : int
        Seed of the generator: the same input gives the same answer.

    Returns
    -------
    inside, se : float
        The probability and its Monte Carlo standard error.
    """
    corr = np.asarray(corr, float)
    lam, vec = np.linalg.eigh(corr)
    keep = lam > 1e-12 * max(float(lam.max()), 1e-300)
    root = vec[:, keep] * np.sqrt(lam[keep])  # (k, r): Z = root @ (R d), d in r dimensions
    r = root.shape[1]
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    rng = np.random.default_rng(seed)
    vals: list[np.ndarray] = []
    done, pairs = 0, 1 << 11
    while True:
        d = rng.standard_normal((pairs, r))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        v = np.concatenate([d, -d]) @ root.T  # (2 pairs, k): the ray's direction in Z
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b = lower / v, upper / v
        lo = np.where(v > 0, a, np.where(v < 0, b, np.where((lower < 0) & (upper > 0), -np.inf, np.inf)))
        hi = np.where(v > 0, b, np.where(v < 0, a, np.where((lower < 0) & (upper > 0), np.inf, -np.inf)))
        r0 = np.maximum(np.max(lo, axis=1), 0.0)
        r1 = np.min(hi, axis=1)
        prob = np.where(r1 > r0, _chi_cdf(r1, r) - _chi_cdf(np.where(r1 > r0, r0, 0.0), r), 0.0)
        vals.append(0.5 * (prob[:pairs] + prob[pairs:]))  # antithetic pairs: one value each
        done += 2 * pairs
        allv = np.concatenate(vals)
        p = float(allv.mean())
        se = float(allv.std(ddof=1) / math.sqrt(allv.size))
        want = tol if target is None else max(tol, abs(1.0 - p - target) / 50.0)
        if se <= want or done >= directions:
            return p, se
        pairs = min(2 * pairs, max((directions - done) // 2, 1))  # stages double: a geometric total


@dataclass(frozen=True)
class Estimates:
    """Per-crossing estimates of one quantity on a log scale.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Crossing times, days (any origin, the same for every series compared).
    y : ndarray, shape (n,)
        Logarithm of the estimate (e.g. log f1 with f1 in Hz).
    s : ndarray, shape (n,)
        Stated standard deviation of ``y`` (``std_log``); NaN where unknown (then every
        crossing is weighted alike and the scatter alone sets the variance).
    temperature : ndarray, shape (n,), optional
        deg C; None (or all NaN) when not recorded.
    """

    t: np.ndarray
    y: np.ndarray
    s: np.ndarray
    temperature: np.ndarray | None = None

    def __post_init__(self):
        t, y = np.asarray(self.t, float), np.asarray(self.y, float)
        s = np.broadcast_to(np.asarray(self.s, float), y.shape).copy()
        if t.shape != y.shape or y.ndim != 1:
            raise ValueError("t, y and s must be 1-D arrays of one length")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "s", s)
        if self.temperature is not None:
            temp = np.asarray(self.temperature, float)
            object.__setattr__(self, "temperature", None if np.all(np.isnan(temp)) else temp)

    @property
    def has_temperature(self) -> bool:
        """Whether every crossing has a temperature."""
        return self.temperature is not None and bool(np.all(np.isfinite(self.temperature)))

    def select(self, mask: np.ndarray) -> Estimates:
        """The crossings where ``mask`` is true."""
        temp = None if self.temperature is None else self.temperature[mask]
        return Estimates(self.t[mask], self.y[mask], self.s[mask], temp)


@dataclass(frozen=True)
class BaselineModel:
    """A baseline fit (see the module docstring).

    Attributes
    ----------
    beta : ndarray, shape (p,)
        Intercept (log scale) and, with temperature, the slope per deg C.
    cov : ndarray, shape (p, p)
        Covariance of ``beta``.
    tau2 : float
        Crossing-to-crossing variance added to the stated ones.
    kappa : float
        Factor on the stated variances (about 1 when they explain the scatter).
    t_ref : float
        Reference temperature (the baseline's mean), deg C; NaN without temperature.
    n : int
        Baseline crossings.
    s_fill : float
        Stated standard deviation used where one is unknown.
    """

    beta: np.ndarray
    cov: np.ndarray
    tau2: float
    kappa: float
    t_ref: float
    n: int
    s_fill: float

    @property
    def uses_temperature(self) -> bool:
        """Whether f1 (or the quantity) is regressed on temperature."""
        return self.beta.size == 2

    def scaled(self, factor: float) -> BaselineModel:
        """The same fit with every variance (``cov``, ``tau2``, ``kappa``) times ``factor``."""
        f = float(factor)
        if f == 1.0:
            return self
        return BaselineModel(
            self.beta, self.cov * f, self.tau2 * f, self.kappa * f, self.t_ref, self.n, self.s_fill
        )

    def variances(self, s: np.ndarray) -> np.ndarray:
        """Total per-crossing variance ``kappa s^2 + tau^2``."""
        s = np.where(np.isfinite(s), s, self.s_fill)
        return self.kappa * s**2 + self.tau2

    def design(self, est: Estimates) -> np.ndarray:
        """Rows ``x_i`` for some crossings."""
        cols = [np.ones_like(est.y)]
        if self.uses_temperature:
            if not est.has_temperature:
                raise ValueError("the baseline uses temperature but these crossings have none")
            cols.append(est.temperature - self.t_ref)
        return np.column_stack(cols)


class DegenerateBaseline(ValueError):
    """The baseline's estimates do not scatter: no change test can be calibrated on them.

    Copies of one result (or a quantity the identification held fixed) give every baseline
    crossing the same value; the crossing-to-crossing scatter is then zero and any difference
    in the last digit would read as a change.
    """


def _fill(s: np.ndarray) -> tuple[np.ndarray, float]:
    good = np.isfinite(s) & (s > 0)
    fill = float(np.median(s[good])) if good.any() else 1.0
    return np.where(good, s, fill), fill


def _wls(X, y, v):
    w = 1.0 / v
    A = X.T @ (X * w[:, None])
    cov = np.linalg.inv(A)
    beta = cov @ (X.T @ (w * y))
    r = y - X @ beta
    return beta, cov, float(np.sum(w * r**2))


def fit_baseline(est: Estimates, *, use_temperature: bool | None = None) -> BaselineModel:
    """Fit the baseline model to a period's estimates.

    Parameters
    ----------
    est : Estimates
        At least 3 crossings (4 with temperature).
    use_temperature : bool, optional
        Regress on temperature; default: when every crossing has one.

    Returns
    -------
    BaselineModel
    """
    if use_temperature is None:
        use_temperature = est.has_temperature and np.ptp(est.temperature) >= MIN_TEMPERATURE_SPREAD
    if use_temperature and not est.has_temperature:
        raise ValueError("use_temperature needs a temperature for every baseline crossing")
    n = est.y.size
    p = 2 if use_temperature else 1
    if n < p + 2:
        raise ValueError(f"the baseline needs at least {p + 2} crossings, got {n}")
    s, fill = _fill(est.s)
    t_ref = float(np.mean(est.temperature)) if use_temperature else float("nan")
    cols = [np.ones(n)]
    if use_temperature:
        cols.append(est.temperature - t_ref)
    X = np.column_stack(cols)
    r0 = est.y - X @ np.linalg.lstsq(X, est.y, rcond=None)[0]
    rms = float(np.sqrt(np.mean(r0**2)))
    if not rms > SCATTER_FLOOR:
        raise DegenerateBaseline(
            f"the baseline's {n} estimates do not scatter (RMS {rms:.1e} about their fit, log "
            "scale): copies of one result? A change test needs independent crossings"
        )
    df = n - p
    # v_i = kappa s_i^2 + tau^2 = c (rho s_i^2 / m + 1 - rho): the share rho of the stated
    # variances by maximum likelihood on a grid, the scale c in closed form (df-corrected)
    m2 = float(np.mean(s**2))
    # every share on the grid at once: U[g, i] = rho_g s_i^2 / m2 + 1 - rho_g, WLS per row
    U = RHO_GRID[:, None] * (s**2 / m2)[None, :] + (1.0 - RHO_GRID)[:, None]
    W = 1.0 / U
    A = np.einsum("gi,ij,ik->gjk", W, X, X)
    b = np.linalg.solve(A, np.einsum("gi,ij,i->gj", W, X, est.y)[..., None])[..., 0]
    q = np.sum(W * (est.y[None, :] - b @ X.T) ** 2, axis=1)
    cs = np.maximum(q / df, 1e-300)
    nlls = n * np.log(cs) + np.sum(np.log(U), axis=1)
    best = None
    for nll, rho, c in zip(nlls, RHO_GRID, cs, strict=True):
        if best is None or nll < best[0] - 1e-9:
            best = (float(nll), float(rho), float(c))
    _, rho, c = best
    kappa, tau2 = c * rho / m2, c * (1.0 - rho)
    beta, cov, _ = _wls(X, est.y, kappa * s**2 + tau2)
    return BaselineModel(beta, cov, float(tau2), float(kappa), t_ref, n, fill)


def offset_test(model: BaselineModel, recent: Estimates) -> tuple[float, float, float]:
    """The recent crossings' mean offset from the baseline's prediction.

    Returns
    -------
    delta, se, p : float
        Weighted mean of ``y - x' beta`` (log scale), its standard error (the window's scatter
        and the baseline fit's uncertainty) and the two-sided p-value.
    """
    delta, se = window_offsets(model, recent, [np.ones(recent.y.size, bool)])
    d, s = float(delta[0]), float(se[0])
    return d, s, 2.0 * norm_sf(abs(d) / s)


def window_offsets(
    model: BaselineModel, recent: Estimates, masks: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`offset_test`'s offset and standard error over every window at once.

    Window a's offset is ``delta_a = sum_{i in a} w_i r_i / W_a`` (``w_i = 1 / v_i``, ``r_i``
    the residual from the baseline's prediction), its variance ``1 / W_a + a_a' cov(beta) a_a``
    with ``a_a`` the window's weighted mean design row.

    Returns
    -------
    delta, se : ndarray (len(masks),)
    """
    X = model.design(recent)
    w = 1.0 / model.variances(recent.s)
    win = np.array(masks, float)  # (k, n)
    W = win @ w
    delta = (win @ (w * (recent.y - X @ model.beta))) / W
    a = (win @ (X * w[:, None])) / W[:, None]
    return delta, np.sqrt(1.0 / W + np.einsum("ai,ij,aj->a", a, model.cov, a))


def window_correlation(model: BaselineModel, recent: Estimates, masks: list[np.ndarray]) -> np.ndarray:
    """Correlation of the windows' offset statistics under no change.

    Window a's offset is ``delta_a = sum_{i in a} w_i r_i / W_a`` with ``w_i = 1 / v_i``; two
    windows share their common crossings and the baseline fit, so
    ``cov(delta_a, delta_b) = W_ab / (W_a W_b) + a_a' cov(beta) a_b``.
    """
    X = model.design(recent)
    w = 1.0 / model.variances(recent.s)
    k = len(masks)
    W = np.array([w[m].sum() for m in masks])
    A = np.array([(w[m] @ X[m]) / W[i] for i, m in enumerate(masks)])
    cov = np.empty((k, k))
    for a in range(k):
        for b in range(k):
            cov[a, b] = w[masks[a] & masks[b]].sum() / (W[a] * W[b]) + A[a] @ model.cov @ A[b]
    sd = np.sqrt(np.diag(cov))
    return cov / np.outer(sd, sd)


def _default_temperature(baseline: Estimates, recent: Estimates) -> bool:
    """Regress on temperature by default: every crossing has one and the baseline spans enough."""
    return bool(
        baseline.has_temperature
        and recent.has_temperature
        and np.ptp(baseline.temperature) >= MIN_TEMPERATURE_SPREAD
    )


def _single_p(zk: float, direction: str) -> float:
    """The p-value of one statistic ``zk`` (two-sided for ``"any"``, else one-sided)."""
    if direction == "any":
        return 2.0 * norm_sf(abs(zk))
    return norm_sf(-zk) if direction == "loss" else norm_sf(zk)


def _max_z_p(zk: float, corr: np.ndarray, direction: str, alpha: float, seed: int = 0) -> tuple[float, float]:
    """The p-value of the most extreme ``zk`` of jointly normal statistics with correlation ``corr``.

    ``P(max |Z| >= |zk|)`` (``"any"``), ``P(min Z <= zk)`` (``"loss"``) or ``P(max Z >= zk)``
    (``"gain"``) by :func:`mvn_inside`, to a standard error of ``alpha / 100`` near ``alpha``
    (a 1 % error at the threshold) and of 2 % of the distance to it elsewhere; floored at the
    single statistic's p-value and capped by Bonferroni's. Returns ``(p, Monte Carlo error)``.
    """
    n = corr.shape[0]
    single = _single_p(zk, direction)
    bonf = min(1.0, single * n)
    c = abs(zk)
    if direction == "any":
        lo, hi = np.full(n, -c), np.full(n, c)
    elif direction == "loss":  # P(min Z > zk)
        lo, hi = np.full(n, zk), np.full(n, np.inf)
    else:
        lo, hi = np.full(n, -np.inf), np.full(n, zk)
    inside, err = mvn_inside(corr, lo, hi, target=alpha, tol=alpha / 100.0, seed=seed)
    return float(min(bonf, max(1.0 - float(inside), single))), err


def _windows_p(model, recent, masks, z, k, direction, adjust, alpha=0.01) -> float:
    """The p-value of the most extreme window statistic ``z[k]``, adjusted over the windows
    (Bonferroni, or exactly by their joint normal distribution: :func:`_max_z_p`)."""
    zk = float(z[k])
    if adjust == "bonferroni" or len(masks) == 1:
        return min(1.0, _single_p(zk, direction) * len(masks))
    return _max_z_p(zk, window_correlation(model, recent, masks), direction, alpha)[0]


def seasonal_test(model: BaselineModel, est: Estimates) -> float:
    """p-value of a yearly sinusoid in the baseline's residuals (F test; NaN if under 90 days).

    A small p-value without temperature means a seasonal swing that a change cannot be told
    apart from.
    """
    if est.t.size < 8 or np.ptp(est.t) < 90.0:
        return float("nan")
    X = model.design(est)
    v = model.variances(est.s)
    ph = 2 * np.pi * est.t / YEAR_DAYS
    X2 = np.column_stack([X, np.cos(ph), np.sin(ph)])
    _, _, q1 = _wls(X, est.y, v)
    _, _, q2 = _wls(X2, est.y, v)
    df2 = est.y.size - X2.shape[1]
    if df2 <= 0:
        return float("nan")
    F = ((q1 - q2) / 2.0) / (q2 / df2)
    return f2_sf(F, df2)


@dataclass(frozen=True)
class ElementChange:
    """One element's estimated stiffness change over the deciding window.

    Attributes
    ----------
    element : int
        1-based, in the bridge's frame (x from its entrance).
    ratio : float
        exp(delta): recent EI / baseline EI as estimated.
    lo, hi : float
        Simultaneous (Sidak over the elements) 95 % interval of the ratio.
    z : float
        delta / se.
    size : ChangeSize, optional
        The element's change from its crossings' data alone (every crossing's prior removed:
        :func:`change_size`, Sidak-simultaneous 95 %); ``ratio``/``lo``/``hi`` are the shift of
        the (shrunk) estimates that ranks the elements.
    """

    element: int
    ratio: float
    lo: float
    hi: float
    z: float
    size: ChangeSize | None = None


@dataclass(frozen=True)
class ChangeResult:
    """The outcome of :func:`detect_change`.

    Attributes
    ----------
    changed : bool
        ``p_value < alpha``.
    p_value : float
        Adjusted over the windows tested (``window_adjust``).
    alpha : float
        False-alarm rate of the check.
    ratio, lo, hi : float
        Recent / baseline quantity (e.g. f1) over the deciding window, with its 95 % interval.
    window_days : float
        The deciding window.
    n_baseline, n_recent : int
        Crossings in the baseline and in the deciding window.
    baseline : BaselineModel
    seasonal_p : float
        p-value of a yearly swing left in the baseline residuals (NaN when not testable).
    confounded : bool
        A change cannot be told apart from the season: no temperature model and the baseline
        shows a seasonal swing (``seasonal_p < 0.01``), or the temperature model extrapolates
        (``extrapolated``).
    elements : tuple of ElementChange
        Most likely changed first (empty without element series).
    windows : tuple of (days, delta, se, p)
        Every window tested.
    temperature_range : (float, float) or None
        The baseline's lowest and highest temperature (deg C) when regressed on temperature.
    recent_temperature : float
        Mean temperature of the deciding window (NaN without a temperature model).
    extrapolated : bool
        The deciding window's mean temperature lies outside ``temperature_range``: the
        regression is used where the baseline has no crossings, and a straight line fitted
        over a narrow range (a few weeks of winter) can take a damage for the season.
    size : ChangeSize, optional
        The change's size over the deciding window from the crossings' data alone (given
        ``sizes``); ``ratio``/``lo``/``hi`` are the shift of the estimates as stored, which the
        prior shrinks.
    detectable : float
        The smallest change of the log quantity the check finds with 90 % power
        (:func:`detectable_change`, over every recent crossing; NaN without ``sizes`` or data).
    """

    changed: bool
    p_value: float
    alpha: float
    ratio: float
    lo: float
    hi: float
    window_days: float
    n_baseline: int
    n_recent: int
    baseline: BaselineModel
    seasonal_p: float
    confounded: bool
    elements: tuple[ElementChange, ...] = field(default_factory=tuple)
    windows: tuple[tuple[float, float, float, float], ...] = field(default_factory=tuple)
    temperature_range: tuple[float, float] | None = None
    recent_temperature: float = float("nan")
    extrapolated: bool = False
    size: ChangeSize | None = None
    detectable: float = float("nan")

    @property
    def likely_elements(self) -> tuple[int, ...]:
        """The two elements most likely changed (when a change is found)."""
        return tuple(e.element for e in self.elements[:2]) if self.changed else ()


def detect_change(
    baseline: Estimates,
    recent: Estimates,
    *,
    alpha: float = 0.01,
    windows_days: tuple[float, ...] = (30.0, 60.0, 90.0),
    elements_baseline: list[Estimates] | None = None,
    elements_recent: list[Estimates] | None = None,
    use_temperature: bool | None = None,
    direction: str = "any",
    window_adjust: str = "exact",
    variance_factor: float = 1.0,
    sizes: tuple[Estimates, Estimates] | None = None,
    element_sizes: list[tuple[Estimates, Estimates]] | None = None,
    n_tests: int = 1,
) -> ChangeResult:
    """Test whether the recent crossings differ from the baseline period.

    Parameters
    ----------
    baseline, recent : Estimates
        The quantity watched (log f1) over the baseline period and after it.
    alpha : float
        False-alarm rate of this check (default 1 %).
    windows_days : tuple of float
        Lengths of the recent windows tested, each ending at the last recent crossing; the
        whole recent period is tested too.
    elements_baseline, elements_recent : list of Estimates, optional
        log EI_j per element (same crossings as ``baseline`` / ``recent``), for location.
    use_temperature : bool, optional
        Regress on temperature (default: when every baseline and recent crossing has one).
    direction : {"any", "loss", "gain"}
        ``"any"``: a two-sided test (a loss or a stiffening); ``"loss"`` / ``"gain"``: one-sided,
        only a drop (or a rise) of the quantity counts.
    window_adjust : {"exact", "bonferroni"}
        How the smallest p-value over the windows is adjusted: ``"exact"`` (default) by the
        joint normal distribution of the windows' statistics -- nested windows share
        crossings, so they are strongly correlated and Bonferroni's bound is conservative --
        or by Bonferroni (the number of windows).
    variance_factor : float
        Factor on the baseline model's variances (>= 1): for a series that is itself a
        combination fitted to the baseline (:func:`stiffness_projection`), whose baseline
        scatter understates its scatter elsewhere.
    sizes : (Estimates, Estimates), optional
        The data-only estimates (:func:`data_only`) of the same crossings as ``baseline`` and
        ``recent`` (NaN where a crossing has no data information), for the change's size and
        the detectable change.
    element_sizes : list of (Estimates, Estimates), optional
        The same per element (as ``elements_baseline``), for the elements' sizes.
    n_tests : int
        How many tests share the check's false-alarm rate (for the detectable change).

    Returns
    -------
    ChangeResult
    """
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    if direction not in ("any", "loss", "gain"):
        raise ValueError(f"direction must be 'any', 'loss' or 'gain', got {direction!r}")
    if window_adjust not in ("exact", "bonferroni"):
        raise ValueError(f"window_adjust must be 'exact' or 'bonferroni', got {window_adjust!r}")
    if recent.y.size == 0:
        raise ValueError("no recent crossings to test")
    if use_temperature is None:
        use_temperature = _default_temperature(baseline, recent)
    model = fit_baseline(baseline, use_temperature=use_temperature).scaled(variance_factor)
    masks, lengths = _window_masks(recent.t, windows_days)
    deltas, ses = window_offsets(model, recent, masks)
    tests = [(float(d), float(s), 2.0 * norm_sf(abs(d) / s)) for d, s in zip(deltas, ses, strict=True)]
    z = deltas / ses
    if direction == "any":
        k = int(np.argmax(np.abs(z)))
    else:
        k = int(np.argmin(z) if direction == "loss" else np.argmax(z))
    delta, se, _ = tests[k]
    p_adj = _windows_p(model, recent, masks, z, k, direction, window_adjust, alpha)
    seasonal_p = seasonal_test(model, baseline)
    confounded = (not model.uses_temperature) and bool(np.isfinite(seasonal_p) and seasonal_p < 0.01)
    t_range, t_recent, extrapolated = None, float("nan"), False
    if model.uses_temperature:
        t_range = (float(np.min(baseline.temperature)), float(np.max(baseline.temperature)))
        t_recent = float(np.mean(recent.temperature[masks[k]]))
        extrapolated = not t_range[0] <= t_recent <= t_range[1]
        confounded = confounded or extrapolated
    elements: list[ElementChange] = []
    if elements_baseline and elements_recent:
        n_el = len(elements_baseline)
        zc = norm_isf((1.0 - 0.95 ** (1.0 / n_el)) / 2.0)
        for j, (eb, er) in enumerate(zip(elements_baseline, elements_recent, strict=True)):
            try:
                mj = fit_baseline(eb, use_temperature=use_temperature)
            except DegenerateBaseline:  # an element whose estimate never moves cannot be ranked
                continue
            dj, sj, _ = offset_test(mj, er.select(masks[k]))
            elements.append(
                ElementChange(
                    j + 1,
                    float(np.exp(dj)),
                    float(np.exp(dj - zc * sj)),
                    float(np.exp(dj + zc * sj)),
                    dj / sj,
                )
            )
        if element_sizes:
            by = {e.element: e for e in elements}
            for j, (sb, sr) in enumerate(element_sizes):
                if j + 1 in by:
                    sz = _size_over(sb, sr, masks[k], use_temperature, 1.0 - 2.0 * norm_sf(zc))
                    by[j + 1] = dataclasses.replace(by[j + 1], size=sz)
            elements = list(by.values())
        sign = 1.0 if delta < 0 else -1.0  # a loss: the most negative z first
        elements.sort(key=lambda e: sign * e.z)
    size, detectable = None, float("nan")
    if sizes is not None:
        sb, sr = sizes
        size = _size_over(sb, sr, masks[k], model.uses_temperature, 0.95, variance_factor)
        fb, fr = np.isfinite(sb.y), np.isfinite(sr.y)
        detectable = detectable_change(
            sb.select(fb), sr.select(fr), alpha=alpha, direction=direction, windows_days=windows_days,
            n_tests=n_tests, use_temperature=model.uses_temperature, variance_factor=variance_factor,
        )  # fmt: skip
    return ChangeResult(
        changed=p_adj < alpha,
        p_value=p_adj,
        alpha=alpha,
        ratio=float(np.exp(delta)),
        lo=float(np.exp(delta - 1.96 * se)),
        hi=float(np.exp(delta + 1.96 * se)),
        window_days=lengths[k],
        n_baseline=model.n,
        n_recent=int(masks[k].sum()),
        baseline=model,
        seasonal_p=seasonal_p,
        confounded=confounded,
        elements=tuple(elements),
        windows=tuple((lengths[i], *tests[i]) for i in range(len(tests))),
        temperature_range=t_range,
        recent_temperature=t_recent,
        extrapolated=extrapolated,
        size=size,
        detectable=detectable,
    )


def _size_over(sb: Estimates, sr: Estimates, mask, use_temperature, level, variance_factor=1.0) -> ChangeSize:
    """:func:`change_size` over the recent crossings of ``mask``, NaN estimates left out and counted."""
    fb = np.isfinite(sb.y)
    fr = np.isfinite(sr.y)
    return change_size(
        sb.select(fb),
        sr.select(fr & mask),
        n_excluded=(int(np.sum(~fb)), int(np.sum(mask & ~fr))),
        use_temperature=use_temperature,
        level=level,
        variance_factor=variance_factor,
    )


def data_only(
    y: np.ndarray,
    s: np.ndarray,
    prior_y: np.ndarray,
    prior_s: np.ndarray,
    *,
    max_share: float = MAX_PRIOR_SHARE,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each crossing's estimate with its prior removed (linearised, log scale).

    A crossing's estimate ``y`` (log, posterior sd ``s``) combines its data with a Gaussian log
    prior (centre ``prior_y``, sd ``prior_s``): precisions add, ``1/s^2 = 1/prior_s^2 + P_d``.
    The data-only estimate and its sd are

        P_d = 1/s^2 - 1/prior_s^2,   y_d = (y/s^2 - prior_y/prior_s^2) / P_d,   s_d = P_d^(-1/2),

    i.e. ``y_d = prior_y + (y - prior_y) / (1 - h)`` with the prior share ``h = s^2 / prior_s^2``.
    For a quantity that is a combination of several parameters (f1) this is the scalar form of
    the same operation on the linearised marginal (any Gaussian log prior, diagonal or full:
    ``prior_s`` is its marginal sd).

    Parameters
    ----------
    y, s : ndarray (n,)
        Log estimates and their posterior sds.
    prior_y, prior_s : ndarray (n,)
        The log prior's centre and sd per crossing (NaN: unknown).
    max_share : float
        Crossings with ``h > max_share`` (or an unknown prior, or no sd) are excluded.

    Returns
    -------
    y_d, s_d : ndarray (n,)
        Data-only estimates and sds (NaN where excluded).
    excluded : ndarray of bool (n,)
        Crossings whose data carry (almost) no information beyond the prior, or whose prior is
        unknown.
    """
    y, s = np.asarray(y, float), np.asarray(s, float)
    m0, s0 = np.broadcast_to(prior_y, y.shape).astype(float), np.broadcast_to(prior_s, y.shape).astype(float)
    ok = np.isfinite(y) & np.isfinite(s) & (s > 0) & np.isfinite(m0) & np.isfinite(s0) & (s0 > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(ok, (s / np.where(ok, s0, 1.0)) ** 2, np.inf)
    use = ok & (h <= max_share)
    y_d = np.full(y.shape, np.nan)
    s_d = np.full(y.shape, np.nan)
    y_d[use] = m0[use] + (y[use] - m0[use]) / (1.0 - h[use])
    s_d[use] = s[use] / np.sqrt(1.0 - h[use])
    return y_d, s_d, ~use


@dataclass(frozen=True)
class ChangeSize:
    """The size of a change: recent / baseline quantity from the crossings' data alone.

    Attributes
    ----------
    determined : bool
        Whether the crossings carry the size: enough crossings with data information in both
        periods and a standard error of the log size at most :data:`SIZE_MAX_STD_LOG`.
    ratio, lo, hi : float
        Estimated recent / baseline ratio and its interval (``level``); NaN without enough
        crossings.
    level : float
        The interval's coverage (0.95; Sidak-simultaneous for element sizes).
    std_log : float
        Standard error of the log size (NaN without enough crossings).
    n_baseline, n_recent : int
        Crossings used (with data information).
    excluded_baseline, excluded_recent : int
        Crossings left out: their estimate was the prior's (prior share above
        :data:`MAX_PRIOR_SHARE`) or their prior is unknown (stored before vbisi kept it).
    """

    determined: bool
    ratio: float
    lo: float
    hi: float
    level: float
    std_log: float
    n_baseline: int
    n_recent: int
    excluded_baseline: int = 0
    excluded_recent: int = 0


def change_size(
    baseline: Estimates,
    recent: Estimates,
    *,
    n_excluded: tuple[int, int] = (0, 0),
    use_temperature: bool | None = None,
    level: float = 0.95,
    variance_factor: float = 1.0,
) -> ChangeSize:
    """The size of the change between two periods of data-only estimates (:func:`data_only`).

    The baseline model of :func:`fit_baseline` (random effects: stated variances and the
    crossing-to-crossing scatter, optionally a temperature regression) is fitted to the
    baseline's data-only estimates and the recent crossings' mean offset from its prediction
    is the log size, with the standard error of :func:`offset_test`.

    Parameters
    ----------
    baseline, recent : Estimates
        Data-only estimates (excluded crossings already left out).
    n_excluded : (int, int)
        How many baseline and recent crossings were left out (reported).
    use_temperature : bool, optional
        As :func:`fit_baseline`; a temperature model needs every recent crossing's temperature.
    level : float
        Coverage of the interval (Student's t on the baseline's degrees of freedom: the
        variances are estimated from its scatter).
    variance_factor : float
        As :func:`detect_change`.

    Returns
    -------
    ChangeSize
    """
    nb, nr = int(baseline.y.size), int(recent.y.size)
    nan = float("nan")
    if use_temperature and not (baseline.has_temperature and recent.has_temperature):
        use_temperature = False
    try:
        if nr == 0:
            raise ValueError("no recent crossing with data information")
        model = fit_baseline(baseline, use_temperature=use_temperature).scaled(variance_factor)
    except ValueError:  # too few baseline crossings with data, or no scatter among them
        return ChangeSize(False, nan, nan, nan, level, nan, nb, nr, *n_excluded)
    d, se, _ = offset_test(model, recent)
    # the variances are estimated from the baseline's scatter: Student's t on its degrees of freedom
    z = t_isf((1.0 - level) / 2.0, max(model.n - model.beta.size, 1))
    return ChangeSize(
        bool(se <= SIZE_MAX_STD_LOG),
        float(np.exp(d)),
        float(np.exp(d - z * se)),
        float(np.exp(d + z * se)),
        level,
        float(se),
        nb,
        nr,
        *n_excluded,
    )


def detectable_change(
    baseline: Estimates,
    recent: Estimates,
    *,
    alpha: float = 0.01,
    direction: str = "any",
    windows_days: tuple[float, ...] = (30.0, 60.0, 90.0),
    n_tests: int = 1,
    power: float = POWER,
    use_temperature: bool | None = None,
    variance_factor: float = 1.0,
) -> float:
    """The smallest change (log scale) the check detects with probability ``power``.

    The minimum detectable shift ``(z_crit + z_power) * se``: ``se`` the standard error of the
    window offset of the data-only estimates (:func:`data_only`; the smallest over the windows
    of :func:`detect_change`), ``z_crit`` the normal quantile at the false-alarm rate ``alpha``
    shared by the windows and the tests made (Bonferroni: ``alpha / (windows x tests)``, halved
    for a two-sided test; the check's exact window adjustment is less strict, so the stated
    change is on the safe side). NaN when the crossings carry no data information.

    Returns
    -------
    float
        The detectable change of the log quantity (> 0), or NaN.
    """
    if recent.y.size == 0:
        return float("nan")
    if use_temperature and not (baseline.has_temperature and recent.has_temperature):
        use_temperature = False
    try:
        model = fit_baseline(baseline, use_temperature=use_temperature).scaled(variance_factor)
    except ValueError:
        return float("nan")
    masks, _ = _window_masks(recent.t, windows_days)
    _, ses = window_offsets(model, recent, masks)
    sides = 2 if direction == "any" else 1
    z_crit = norm_isf(alpha / (sides * len(masks) * max(int(n_tests), 1)))
    return float((z_crit + norm_isf(1.0 - power)) * np.min(ses))


def ewma_chart(
    model: BaselineModel, est: Estimates, *, lam: float = 0.2, alpha: float = 0.01
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An EWMA control chart of the standardised residuals from a baseline model.

    Parameters
    ----------
    model : BaselineModel
    est : Estimates
        Crossings in time order.
    lam : float
        Smoothing weight of the newest residual.
    alpha : float
        Two-sided false-alarm probability of each point (exact for independent Gaussian
        residuals: the limit uses the EWMA's time-varying standard deviation).

    Returns
    -------
    z, ewma, limit : ndarray (n,), ndarray (n,), ndarray (n,)
        Standardised residuals, their EWMA, and the +- control limit at each point.
    """
    X = model.design(est)
    pred_var = np.einsum("ij,jk,ik->i", X, model.cov, X)
    z = (est.y - X @ model.beta) / np.sqrt(model.variances(est.s) + pred_var)
    e = np.empty_like(z)
    acc = 0.0
    for i, zi in enumerate(z):
        acc = lam * zi + (1 - lam) * acc
        e[i] = acc
    i = np.arange(1, z.size + 1)
    sd = np.sqrt(lam / (2 - lam) * (1 - (1 - lam) ** (2 * i)))
    return z, e, norm_isf(alpha / 2) * sd


@dataclass(frozen=True)
class StiffnessProjection:
    """Linear combinations of a crossing's bridge estimates that track stiffness changes.

    A crossing's estimates ``z`` (log of ``rhoA, alpha, beta, EI_1..EI_n``: the bridge block)
    are MAP estimates: a change ``D`` of the bridge's true log parameters moves them by about
    ``A D`` with ``A = I - C / sigma^2`` (``C``: the posterior covariance of the bridge block,
    ``sigma``: the log-normal prior's width; ``I - C Sigma^-1`` for a prior covariance
    ``Sigma`` of the block; the linearised MAP's response, vehicle
    parameters marginalised), averaged over the baseline's crossings. A signature ``g = A d``
    (``d``: all EI down alike, or element j alone) is then tested in the baseline's scatter
    ``S`` (the covariance of ``z`` over the baseline crossings, after the temperature
    regression when one is used) by the generalised least-squares combination
    ``c = S^-1 g / (g' S^-1 g)``: ``c' z`` is a scalar series per crossing whose offset
    estimates the change's size (in log EI) with the smallest variance of any linear
    combination that is unbiased for it. The combination uses the whole vector: noise that
    moves f1 together with the mass or the damping is cancelled, which f1 alone cannot do.

    Attributes
    ----------
    names : tuple of str
        The bridge block's quantities, in order.
    stiffness : ndarray (k,)
        ``c`` of the uniform signature (every EI alike): the stiffness index.
    elements : ndarray (n_el, k)
        ``c`` of each element's signature, for location.
    gain : ndarray (k, k)
        ``A``.
    variance_factor : float
        How much the baseline's own scatter of a fitted combination understates its scatter
        on other crossings: ``S`` estimated from n crossings (p regressors) makes the GLS
        combination's variance ``(n-p)(n-p-1) / ((n-p-k+1)(n-p-k))`` times the apparent one
        on average (Wishart moments); pass it to :func:`detect_change`.
    """

    names: tuple[str, ...]
    stiffness: np.ndarray
    elements: np.ndarray
    gain: np.ndarray
    variance_factor: float = 1.0


def stiffness_projection(
    z: np.ndarray,
    covariances: np.ndarray,
    prior_sigma: float,
    names: tuple[str, ...],
    *,
    temperature: np.ndarray | None = None,
) -> StiffnessProjection:
    """The stiffness index and element combinations from a baseline (see :class:`StiffnessProjection`).

    Parameters
    ----------
    z : ndarray (n, k)
        log of each baseline crossing's bridge estimates (``names``; the EI in the bridge's frame).
    covariances : ndarray (n, k, k)
        Their posterior covariances (log scale).
    prior_sigma : float, ndarray (n,), or ndarray (n, k, k)
        The identification's prior width (log scale), one or per crossing; or each crossing's
        prior covariance of the ``names`` block (a prior that is not one width).
    names : tuple of str
        ``EI_j`` entries are the stiffnesses; the others (mass, damping) are held.
    temperature : ndarray (n,), optional
        When given, ``z`` is regressed on it before its scatter is taken.

    Raises
    ------
    ValueError
        Fewer than ``4 k`` crossings, no ``EI_j``, or a baseline that does not scatter in the
        direction of the signature.

    Notes
    -----
    ``S^-1`` is the pseudo-inverse over the directions the baseline scatters in (eigenvalues
    above ``RANK_RCOND`` of the largest): a direction in which every baseline crossing has the
    same estimate (copies of one result, a quantity held fixed) has no scatter to calibrate a
    test against, and an inverse there would weigh rounding in the last digit as a change.
    Real baselines are far from it (the smallest eigenvalue 2e-5 to 3e-4 of the largest on the
    identified crossings of the monitoring benchmark), so for them it is the inverse.
    """
    z = np.asarray(z, float)
    n, k = z.shape
    ei = [i for i, q in enumerate(names) if q.startswith("EI_")]
    if not ei:
        raise ValueError("no EI_j among the quantities")
    if n < 4 * k:
        raise ValueError(f"the stiffness index needs at least {4 * k} baseline crossings, got {n}")
    cols = [np.ones(n)]
    if temperature is not None:
        cols.append(np.asarray(temperature, float) - np.mean(temperature))
    X = np.column_stack(cols)
    beta, *_ = np.linalg.lstsq(X, z, rcond=None)
    r = z - X @ beta
    S = r.T @ r / (n - X.shape[1])
    S_inv = np.linalg.pinv(S, rcond=RANK_RCOND, hermitian=True)
    ps = np.asarray(prior_sigma, float)
    if ps.ndim == 3:  # the shrinkage I - C Sigma^-1 of each crossing's posterior mean
        A = np.eye(k) - np.mean(np.asarray(covariances, float) @ np.linalg.inv(ps), axis=0)
    else:
        sig2 = np.broadcast_to(ps**2, (n,))
        A = np.eye(k) - np.mean(np.asarray(covariances, float) / sig2[:, None, None], axis=0)

    def gls(d):
        g = A @ d
        w = S_inv @ g
        gw = float(g @ w)
        if not gw > 1e-12 * float(g @ g) / max(float(np.trace(S)), 1e-300):
            raise ValueError("the baseline's bridge estimates do not scatter along the stiffness signature")
        return w / gw

    u = np.zeros(k)
    u[ei] = 1.0
    el = np.array([gls(np.eye(k)[i]) for i in sorted(ei, key=lambda i: int(names[i][3:]))])
    m = n - X.shape[1]
    factor = m * (m - 1) / ((m - k + 1) * (m - k))
    return StiffnessProjection(tuple(names), gls(u), el, A, float(factor))


def _window_masks(t: np.ndarray, windows_days: tuple[float, ...]) -> tuple[list[np.ndarray], list[float]]:
    """The windows of :func:`detect_change`: each length up to the last crossing, then the whole period."""
    t_end = float(np.max(t))
    masks, lengths = [], []
    for w in sorted(windows_days):
        m = t > t_end - w
        if not any(np.array_equal(m, k) for k in masks):
            masks.append(m)
            lengths.append(float(w))
    whole = np.ones(t.size, bool)
    if not any(np.array_equal(whole, k) for k in masks):
        masks.append(whole)
        lengths.append(float(t_end - np.min(t)))
    return masks, lengths


@dataclass(frozen=True)
class ScanResult:
    """The outcome of :func:`scan_change`.

    Attributes
    ----------
    changed : bool
        ``p_value < alpha``.
    p_value : float
        The most extreme of the series x windows offset statistics, adjusted for all of them by
        their joint normal distribution.
    alpha : float
    series : int
        Index of the deciding series (in the order given).
    window : int
        Index of the deciding window (into ``window_days``).
    z : ndarray (m, w)
        Every series' offset z over every window.
    window_days : tuple of float
        The windows' lengths (the last: the whole recent period).
    names : tuple of str
        The series' names.
    correlation : ndarray (m, m)
        The series' correlation over crossings (their baseline residuals).
    mc_error : float
        Standard error of the Monte Carlo part of the p-value.
    """

    changed: bool
    p_value: float
    alpha: float
    series: int
    window: int
    z: np.ndarray
    window_days: tuple[float, ...]
    names: tuple[str, ...]
    correlation: np.ndarray
    mc_error: float


def scan_covariance(
    models: list[BaselineModel],
    baseline: list[Estimates],
    recent: list[Estimates],
    masks: list[np.ndarray],
    correlation: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint covariance of every series' window offsets under no change.

    Series q's offset over window a is ``delta_qa = sum_{i in a} w_qi r_qi / W_qa``. Two series
    are correlated crossing by crossing (``R_qr``: the correlation of their standardised
    baseline residuals) and through their baseline fits, so

        cov(delta_qa, delta_rb) = R_qr sum_{i in a, b} 1 / sqrt(v_qi v_ri) / (W_qa W_rb)
                                  + a_qa' M_q Xb' diag(R_qr / sqrt(vb_q vb_r)) Xb M_r a_rb

    (``M_q``: the covariance of series q's baseline coefficients, ``a_qa``: the window's mean
    design row; for q = r it is :func:`window_correlation`'s covariance).

    ``correlation``: ``R`` when known (default: from the baseline residuals).

    Returns
    -------
    cov : ndarray (m w, m w)
        Series-major: entry ``q * w + a``.
    R : ndarray (m, m)
    """
    m, k = len(models), len(masks)
    Xb = [mod.design(b) for mod, b in zip(models, baseline, strict=True)]
    vb = [mod.variances(b.s) for mod, b in zip(models, baseline, strict=True)]
    u = np.array(
        [(b.y - X @ mod.beta) / np.sqrt(v) for mod, b, X, v in zip(models, baseline, Xb, vb, strict=True)]
    )
    nrm = np.sqrt(np.sum(u**2, axis=1))
    R = (u @ u.T) / np.outer(nrm, nrm) if correlation is None else np.asarray(correlation, float)
    Xr = [mod.design(r) for mod, r in zip(models, recent, strict=True)]
    isd = [1.0 / np.sqrt(mod.variances(r.s)) for mod, r in zip(models, recent, strict=True)]
    W = np.array([[np.sum(isd[q][mk] ** 2) for mk in masks] for q in range(m)])
    A = [np.array([(isd[q][mk] ** 2 @ Xr[q][mk]) / W[q, a] for a, mk in enumerate(masks)]) for q in range(m)]
    isb = [1.0 / np.sqrt(v) for v in vb]
    inter = np.array([[a & b for b in masks] for a in masks])
    cov = np.empty((m * k, m * k))
    for q in range(m):
        for r in range(q, m):
            prod = isd[q] * isd[r]
            shared = np.array([[prod[inter[a, b]].sum() for b in range(k)] for a in range(k)])
            K = models[q].cov @ (Xb[q].T @ (Xb[r] * (isb[q] * isb[r])[:, None])) @ models[r].cov
            block = R[q, r] * (shared / np.outer(W[q], W[r]) + A[q] @ K @ A[r].T)
            cov[q * k : (q + 1) * k, r * k : (r + 1) * k] = block
            cov[r * k : (r + 1) * k, q * k : (q + 1) * k] = block.T
    return cov, R


def scan_change(
    baseline: list[Estimates],
    recent: list[Estimates],
    *,
    names: tuple[str, ...] | None = None,
    alpha: float = 0.01,
    windows_days: tuple[float, ...] = (30.0, 60.0, 90.0),
    use_temperature: bool | None = None,
    direction: str = "any",
    variance_factors: tuple[float, ...] | None = None,
    seed: int = 0,
) -> ScanResult:
    """Test several series of the same crossings at once: the most extreme offset, adjusted for all.

    Each series (e.g. log f1, the stiffness index and each element's combination ``c_j' z`` of
    :func:`stiffness_projection`) is fitted to its baseline (:func:`fit_baseline`) and its
    offset z is taken over every window of :func:`detect_change`; the most extreme z of the
    m x w statistics decides, and its p-value is the probability, under no change, that any of
    them is as extreme: from their joint normal distribution (:func:`scan_covariance`), by
    :func:`mvn_inside` (seeded; standard error ``mc_error``, ``alpha / 100`` near ``alpha``),
    floored at the single test's p-value and capped by Bonferroni's.

    Parameters
    ----------
    baseline, recent : list of Estimates
        The series over the baseline and the recent period (each list: the same crossings).
    names : tuple of str, optional
    alpha : float
    windows_days : tuple of float
    use_temperature : bool, optional
        As for :func:`detect_change` (one choice for every series).
    direction : {"any", "loss", "gain"}
        ``"loss"``: only a drop of a series counts (the most negative z decides).
    variance_factors : tuple of float, optional
        Per series, as :func:`detect_change`'s ``variance_factor`` (1 for a series not fitted
        to the baseline, :attr:`StiffnessProjection.variance_factor` for a combination).
    seed : int
        Of :func:`mvn_inside` (the same input gives the same answer).

    Returns
    -------
    ScanResult
    """
    m = len(baseline)
    if m == 0 or len(recent) != m:
        raise ValueError("baseline and recent must hold the same number (>= 1) of series")
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    if direction not in ("any", "loss", "gain"):
        raise ValueError(f"direction must be 'any', 'loss' or 'gain', got {direction!r}")
    if any(b.y.size != baseline[0].y.size for b in baseline) or any(
        r.y.size != recent[0].y.size for r in recent
    ):
        raise ValueError("every series must have the same crossings")
    if recent[0].y.size == 0:
        raise ValueError("no recent crossings to test")
    names = tuple(names) if names is not None else tuple(f"series_{q + 1}" for q in range(m))
    factors = (1.0,) * m if variance_factors is None else tuple(float(f) for f in variance_factors)
    if len(names) != m or len(factors) != m:
        raise ValueError("names and variance_factors need one entry per series")
    r0 = recent[0]
    if use_temperature is None:
        use_temperature = _default_temperature(baseline[0], r0)
    models = [
        fit_baseline(b, use_temperature=use_temperature).scaled(f)
        for b, f in zip(baseline, factors, strict=True)
    ]
    masks, lengths = _window_masks(r0.t, windows_days)
    k = len(masks)
    z = np.array([np.divide(*window_offsets(mod, r, masks)) for mod, r in zip(models, recent, strict=True)])
    flat = z.ravel()
    if direction == "any":
        i = int(np.argmax(np.abs(flat)))
    else:
        i = int(np.argmin(flat) if direction == "loss" else np.argmax(flat))
    cov, R = scan_covariance(models, baseline, recent, masks)
    sd = np.sqrt(np.diag(cov))
    p, err = _max_z_p(float(flat[i]), cov / np.outer(sd, sd), direction, alpha, seed)
    return ScanResult(
        changed=p < alpha,
        p_value=p,
        alpha=alpha,
        series=i // k,
        window=i % k,
        z=z,
        window_days=tuple(lengths),
        names=names,
        correlation=R,
        mc_error=err,
    )


def element_series(z: np.ndarray, proj: StiffnessProjection) -> tuple[np.ndarray, tuple[str, ...]]:
    """The stiffness index and every element's combination of crossings' bridge estimates ``z`` (n, k).

    Returns ``(n, 1 + n_el)`` values (log scale: the index, then ``c_j' z``) and their names.
    """
    Z = np.asarray(z, float)
    cols = np.column_stack([Z @ proj.stiffness, Z @ proj.elements.T])
    return cols, ("stiffness_index", *(f"element_{j + 1}" for j in range(proj.elements.shape[0])))
