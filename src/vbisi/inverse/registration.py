"""Registration of crossings on their road: relative along-track offsets from road-to-road correlation.

Every crossing of a bridge drives over the same road, so the road each crossing's identification
estimates (:meth:`vbisi.inverse.objective.Objective.road`) is a fingerprint of where that crossing
was. A crossing whose axles were ``d_i`` further along than its positions say (its GPS bias,
:class:`vbisi.inverse.nuisance.Nuisance` ``offset``) sees the road ``R_i(x) = r(x + d_i)`` on its
measured grid ``x``, so two crossings' roads agree when shifted by ``d_j - d_i``.

:func:`register_pair` finds that shift by the normalised cross-correlation of the two roads, coarse
to fine: a search over the whole lag range in a low band (to pick the right lobe), then a refinement
in the full band at the grid step with a parabolic peak. Each peak states its significance against
the correlation of independent roads of the same spectra (Bartlett's variance of a sample
cross-correlation, with the number of independent lags searched); a peak that is not significant is
refused, not used. Its standard error is a delete-one-block jackknife over the overlap.

:func:`register` registers all pairs (or, for many crossings, each with its nearest ones in the
list), solves the significant pairwise offsets for one offset per crossing by weighted least
squares (the closure's chi-square widens the errors when it exceeds its degrees of freedom, and a
pair far off the solution is dropped), and fixes the common level -- which no road-to-road
comparison sees -- by the crossings' own positions: the absolute offset is the mean of the GPS
biases, known to ``sigma / sqrt(n)`` with ``sigma`` the biases' scatter (the user's GPS prior or
the scatter of the registered offsets themselves, whichever is larger).

A pure core module: arrays in SI units in, a frozen result out; no files, no printing.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.fft
import scipy.signal
import scipy.stats

from vbisi.errors import InputError

__all__ = ["BAND", "PairOffset", "Registration", "bandpass", "register", "register_pair"]

BAND = (0.3, 3.0)
"""cycles/m: the wavenumber band of the fine correlation (the roads' content above their noise)."""

COARSE_TOP = 1.0
"""cycles/m: the top of the coarse band (its lobe is wide enough to hold the search's right peak)."""

COARSE_STEP = 0.02
"""m: the grid step of the coarse search."""

STEP = 0.005
"""m: the grid step of the fine correlation."""

MAX_OFFSET = 1.5
"""m: the largest relative offset searched (three times a GPS bias of 0.5 m)."""

ALPHA = 1e-3
"""The chance that two unrelated roads pass as registered (over the whole lag range)."""

MIN_OVERLAP = 5.0
"""m: the least stretch two roads must share beyond the lag range."""

JACKKNIFE_BLOCKS = 8

ALL_PAIRS_UP_TO = 16
"""Up to this many crossings every pair is registered; beyond, each with its 8 nearest in the list."""


@dataclass(frozen=True)
class PairOffset:
    """The registration of crossing ``j`` against crossing ``i``.

    Attributes
    ----------
    i, j : int
        The crossings (their index in :func:`register`'s lists).
    offset : float
        m: ``d_j - d_i``, how much further along crossing ``j``'s axles were than ``i``'s relative to
        their positions (NaN where the overlap is too short).
    std : float
        m: its standard error (jackknife over blocks of the overlap).
    peak : float
        The normalised correlation at the fine peak.
    z : float
        The coarse peak over the standard deviation of the correlation of unrelated roads.
    threshold : float
        The ``z`` a peak needs (:data:`ALPHA` over the independent lags searched).
    overlap : float
        m: the stretch compared at every lag.
    significant : bool
        Whether the peak was significant (coarse and fine) and inside the lag range: only these
        pairs enter the solve.
    reason : str
        Why a pair was refused ("" when significant).
    """

    i: int
    j: int
    offset: float
    std: float
    peak: float
    z: float
    threshold: float
    overlap: float
    significant: bool
    reason: str = ""

    def to_json(self) -> dict[str, Any]:
        return {
            "i": self.i,
            "j": self.j,
            "offset_m": _num(self.offset),
            "std_m": _num(self.std),
            "peak": _num(self.peak),
            "z": _num(self.z),
            "threshold": _num(self.threshold),
            "overlap_m": _num(self.overlap),
            "significant": self.significant,
            "reason": self.reason,
        }


@dataclass(frozen=True)
class Registration:
    """All crossings registered on their road (:func:`register`).

    Attributes
    ----------
    offsets : ndarray, shape (n,)
        m: each crossing's along-track offset (its axles were this much further along than its
        positions say), in the crossing's own direction of travel: the relative offset plus the
        absolute one. An unregistered crossing keeps its prior mean.
    std : ndarray, shape (n,)
        m: their standard deviations (relative and absolute parts together).
    covariance : ndarray, shape (n, n)
        m^2: of ``offsets`` (the absolute part is common to all registered crossings).
    relative, relative_std : ndarray, shape (n,)
        m: the offsets in the forward direction (the first crossing's; a reversed crossing's is
        minus its own) relative to the registered crossings' mean (zero mean), and their standard
        deviations; NaN for an unregistered crossing.
    registered : ndarray of bool, shape (n,)
        The crossings of the largest set connected by significant pairs.
    absolute, absolute_std : float
        m: the registered crossings' mean offset in the forward direction (the mean of their GPS
        biases, with the sign of an offset): the prior means' mean, known to
        ``sigma / sqrt(n_registered)``.
    absolute_ci95 : tuple of float
        m: its 95 % interval (Student's t with ``n - 1`` degrees of freedom when ``sigma`` is the
        registered offsets' own scatter).
    scatter : float
        m: the registered offsets' standard deviation about their mean, less their own errors: the
        GPS biases' scatter the data show.
    sigma : float
        m: the biases' scatter used for the absolute offset: ``max(prior_sigma, scatter)``.
    pairs : tuple of PairOffset
    used : tuple of bool
        Which pairs entered the final solve (significant, and not dropped as far off it).
    chi2 : float
        The solve's closure: weighted squared residuals of the used pairs.
    dof : int
        Its degrees of freedom (used pairs less registered crossings plus one).
    reversed : ndarray of bool, shape (n,)
        The crossings that drove the other way.
    """

    offsets: np.ndarray
    std: np.ndarray
    covariance: np.ndarray
    relative: np.ndarray
    relative_std: np.ndarray
    registered: np.ndarray
    absolute: float
    absolute_std: float
    absolute_ci95: tuple[float, float]
    scatter: float
    sigma: float
    pairs: tuple[PairOffset, ...]
    used: tuple[bool, ...]
    chi2: float
    dof: int
    reversed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def n_registered(self) -> int:
        return int(np.sum(self.registered))

    def to_json(self) -> dict[str, Any]:
        """The registration as result.json's ``registration`` entry."""
        return {
            "offsets_m": [_num(v) for v in self.offsets],
            "std_m": [_num(v) for v in self.std],
            "relative_m": [_num(v) for v in self.relative],
            "relative_std_m": [_num(v) for v in self.relative_std],
            "registered": [bool(v) for v in self.registered],
            "reversed": [bool(v) for v in self.reversed],
            "absolute_m": {
                "value": _num(self.absolute),
                "std": _num(self.absolute_std),
                "ci95": [_num(v) for v in self.absolute_ci95],
            },
            "scatter_m": _num(self.scatter),
            "sigma_m": _num(self.sigma),
            "chi2": _num(self.chi2),
            "dof": int(self.dof),
            "pairs": [dict(p.to_json(), used=u) for p, u in zip(self.pairs, self.used, strict=True)],
        }


def _num(v) -> float | None:
    v = float(v)
    return v if np.isfinite(v) else None


# ---------------------------------------------------------------------------------------------
# One pair
# ---------------------------------------------------------------------------------------------


def bandpass(y: np.ndarray, step: float, lo: float, hi: float) -> np.ndarray:
    """Zero-phase band-pass by FFT with raised-cosine edges (20 % of each edge), linear trend
    removed first and the record padded to twice its length (no wrap-around)."""
    n = y.size
    t = np.arange(n)
    y = y - np.polyval(np.polyfit(t, y, 1), t)
    m = scipy.fft.next_fast_len(2 * n, real=True)
    f = np.fft.rfftfreq(m, step)
    Y = np.fft.rfft(y, m)
    gain = np.ones_like(f)
    wl, wh = 0.2 * lo, 0.2 * hi
    gain[f < lo - wl] = 0.0
    ramp = (f >= lo - wl) & (f < lo + wl)
    gain[ramp] = 0.5 - 0.5 * np.cos(np.pi * (f[ramp] - (lo - wl)) / (2 * wl))
    gain[f > hi + wh] = 0.0
    ramp = (f > hi - wh) & (f <= hi + wh)
    gain[ramp] = 0.5 + 0.5 * np.cos(np.pi * (f[ramp] - (hi - wh)) / (2 * wh))
    return np.fft.irfft(Y * gain, m)[:n]


def _on_grid(x: np.ndarray, r: np.ndarray, lo: float, step: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``r(x)`` on the grid ``lo + step k`` (k < n): values (0 outside ``x``) and the mask inside."""
    g = lo + step * np.arange(n)
    inside = (g >= x[0]) & (g <= x[-1])
    out = np.zeros(n)
    out[inside] = np.interp(g[inside], x, r)
    return out, inside


class _Pair:
    """Two roads on one grid of step ``step``: the template ``b`` on the core, ``a`` everywhere."""

    def __init__(self, xa, ra, xb, rb, step, band, max_offset):
        lo = min(xa[0], xb[0])
        hi = max(xa[-1], xb[-1])
        # (a span of a whole number of steps, as the refinement's template grid has, must not lose
        # its last point to rounding)
        n = int(np.floor((hi - lo) / step + 1e-9)) + 1
        a, ia = _on_grid(xa, ra, lo, step, n)
        b, ib = _on_grid(xb, rb, lo, step, n)
        a[ia] = bandpass(a[ia], step, *band)
        b[ib] = bandpass(b[ib], step, *band)
        self.K = int(np.ceil(max_offset / step))
        g = lo + step * np.arange(n)
        c0, c1 = max(xb[0], xa[0] + max_offset), min(xb[-1], xa[-1] - max_offset)
        # The core by position and, so that every lag |k| <= K reads a inside its array (the
        # positions' bounds hold only to rounding), by index.
        k = np.arange(n)
        self.core = (g >= c0) & (g <= c1) & ib & (k >= self.K) & (k < n - self.K)
        self.overlap = max(0.0, c1 - c0)
        self.a, self.b, self.step = a, b, step
        self.idx = np.flatnonzero(self.core)

    def correlation(self) -> tuple[np.ndarray, np.ndarray]:
        """Lags (m) and normalised correlation ``sum b(x) a(x + s) / sqrt(Eb Ea(s))`` for |s| <= K step."""
        b = np.where(self.core, self.b, 0.0)
        num = scipy.signal.correlate(self.a, b, mode="full", method="fft")
        ea = scipy.signal.correlate(self.a**2, self.core.astype(float), mode="full", method="fft")
        mid = self.a.size - 1
        k = np.arange(-self.K, self.K + 1)
        eb = float(b @ b)
        with np.errstate(divide="ignore", invalid="ignore"):
            c = num[mid + k] / np.sqrt(eb * np.maximum(ea[mid + k], 1e-300))
        return k * self.step, np.where(np.isfinite(c), c, 0.0)

    def null_std(self) -> float:
        """The standard deviation of the normalised correlation of unrelated roads with these
        spectra (Bartlett: ``sum_tau rho_a(tau) rho_b(tau) / n``), on the core."""
        a, b = self.a[self.idx], self.b[self.idx]
        n = a.size
        m = int(2 ** np.ceil(np.log2(2 * n)))
        ra = np.fft.irfft(np.abs(np.fft.rfft(a - a.mean(), m)) ** 2, m)
        rb = np.fft.irfft(np.abs(np.fft.rfft(b - b.mean(), m)) ** 2, m)
        ra, rb = ra / ra[0], rb / rb[0]
        return float(np.sqrt(max(np.sum(ra * rb), 1.0) / n))

    def blocks_peak(self, k0: int, half: int, blocks: int) -> tuple[float, np.ndarray]:
        """The parabolic peak near lag index ``k0`` of all the core, and of the core with each of
        ``blocks`` blocks left out (m)."""
        lags = np.arange(k0 - half, k0 + half + 1)
        idx = self.idx
        P = np.stack([self.b[idx] * self.a[idx + k] for k in lags], axis=1)
        Q = np.stack([self.a[idx + k] ** 2 for k in lags], axis=1)
        eb = self.b[idx] ** 2
        edges = np.linspace(0, idx.size, blocks + 1).astype(int)
        Pb = np.array([P[s:e].sum(0) for s, e in itertools.pairwise(edges)])
        Qb = np.array([Q[s:e].sum(0) for s, e in itertools.pairwise(edges)])
        Eb = np.array([eb[s:e].sum() for s, e in itertools.pairwise(edges)])

        def peak(p, q, e):
            c = p / np.sqrt(e * np.maximum(q, 1e-300))
            m = int(np.argmax(c))
            m = min(max(m, 1), c.size - 2)
            y0, y1, y2 = c[m - 1], c[m], c[m + 1]
            den = y0 - 2 * y1 + y2
            frac = 0.0 if den >= 0 else float(np.clip(0.5 * (y0 - y2) / den, -1.0, 1.0))
            return (lags[m] + frac) * self.step, float(c[m])

        full = peak(Pb.sum(0), Qb.sum(0), Eb.sum())
        jack = np.array(
            [peak(Pb.sum(0) - Pb[k], Qb.sum(0) - Qb[k], Eb.sum() - Eb[k])[0] for k in range(blocks)]
        )
        return full, jack


def register_pair(
    xa: np.ndarray,
    ra: np.ndarray,
    xb: np.ndarray,
    rb: np.ndarray,
    *,
    band: tuple[float, float] = BAND,
    step: float = STEP,
    max_offset: float = MAX_OFFSET,
    alpha: float = ALPHA,
    i: int = 0,
    j: int = 1,
) -> PairOffset:
    """The offset of road ``b`` against road ``a``: ``rb(x) ~ ra(x + offset)``.

    Parameters
    ----------
    xa, xb : ndarray, shape (m_a,), (m_b,)
        Strictly increasing positions of each road's samples, m (the crossings' measured positions,
        in one direction of travel).
    ra, rb : ndarray, shape (m_a,), (m_b,)
        The roads' elevations, m.
    band : (float, float)
        cycles/m: the fine correlation's band; the coarse search uses its low edge up to
        :data:`COARSE_TOP`.
    step : float
        m: the fine grid step (the coarse one is :data:`COARSE_STEP` or ``step``, the larger).
    max_offset : float
        m: the largest offset searched.
    alpha : float
        The chance that unrelated roads pass (Bonferroni over the independent lags searched).
    i, j : int
        Labels stored in the result.

    Returns
    -------
    PairOffset
        ``offset`` is ``d_b - d_a`` in the notation of the module (the shift that maps ``a`` onto
        ``b``); ``significant`` False (with a ``reason``) where the peak does not stand out of the
        correlation of unrelated roads, lies at the edge of the range, or the overlap is short.
    """
    xa, ra, xb, rb = (np.asarray(v, dtype=float) for v in (xa, ra, xb, rb))
    for name, x, r in (("a", xa, ra), ("b", xb, rb)):
        if (
            x.ndim != 1
            or x.shape != r.shape
            or x.size < 8
            or not np.all(np.isfinite(x))
            or np.any(np.diff(x) <= 0)
        ):
            raise InputError(
                "needs 8 or more finite, strictly increasing positions and as many values",
                field=f"road {name}",
            )
        if not np.all(np.isfinite(r)):
            raise InputError("needs finite road values", field=f"road {name}")
    lo, hi = (float(v) for v in band)
    if not (0 < lo < hi) or not (step > 0 and max_offset > step):
        raise InputError("needs 0 < band[0] < band[1], step > 0 and max_offset > step", field="band")

    def refused(reason, overlap=0.0, z=np.nan, thr=np.nan, off=np.nan, peak=np.nan):
        return PairOffset(i, j, off, np.nan, peak, z, thr, overlap, False, reason)

    coarse_step = max(COARSE_STEP, step)
    coarse_band = (lo, min(hi, COARSE_TOP, 0.4 / coarse_step))
    coarse = _Pair(xa, ra, xb, rb, coarse_step, coarse_band, max_offset)
    if coarse.overlap < MIN_OVERLAP:
        return refused(
            f"the roads share {coarse.overlap:.3g} m beyond the lag range (< {MIN_OVERLAP:g} m)",
            coarse.overlap,
        )
    lags, c = coarse.correlation()
    sig0 = coarse.null_std()
    n_eff = 1.0 / sig0**2
    n_lags = max(1.0, 2 * max_offset * n_eff / coarse.overlap)
    thr = float(scipy.stats.norm.isf(alpha / n_lags))
    k = int(np.argmax(c))
    z = float(c[k] / sig0)
    if z < thr:
        return refused(
            f"peak z = {z:.2f} below {thr:.2f}", coarse.overlap, z, thr, float(lags[k]), float(c[k])
        )
    if k in (0, c.size - 1):
        return refused(
            "peak at the edge of the lag range", coarse.overlap, z, thr, float(lags[k]), float(c[k])
        )
    fine = _Pair(xa, ra, xb, rb, step, (lo, hi), max_offset)
    k0 = round(lags[k] / step)
    half = max(2, int(np.ceil(0.25 / coarse_band[1] / step)))
    half = min(half, fine.K - abs(k0))
    if half < 2:
        return refused(
            "peak at the edge of the lag range", coarse.overlap, z, thr, float(lags[k]), float(c[k])
        )
    (off, peak), jack = fine.blocks_peak(k0, half, JACKKNIFE_BLOCKS)
    z_fine = peak / fine.null_std()
    thr_fine = float(scipy.stats.norm.isf(alpha))
    if z_fine < thr_fine:
        return refused(f"fine peak z = {z_fine:.2f} below {thr_fine:.2f}", coarse.overlap, z, thr, off, peak)
    nb = JACKKNIFE_BLOCKS
    std = float(np.sqrt((nb - 1) / nb * np.sum((jack - jack.mean()) ** 2)))
    std = max(std, step / np.sqrt(12.0))  # the grid's own resolution
    return PairOffset(i, j, float(off), std, float(peak), z, thr, coarse.overlap, True)


# ---------------------------------------------------------------------------------------------
# All crossings
# ---------------------------------------------------------------------------------------------


def _pair_list(n: int) -> list[tuple[int, int]]:
    if n <= ALL_PAIRS_UP_TO:
        return [(a, b) for a in range(n) for b in range(a + 1, n)]
    out = set()
    for a in range(n):
        for s in range(1, 5):
            b = (a + s) % n
            out.add((min(a, b), max(a, b)))
    return sorted(out)


def _components(n: int, edges: list[tuple[int, int]]) -> np.ndarray:
    """Label of each node's connected component."""
    parent = list(range(n))

    def root(u):
        while parent[u] != u:
            parent[u] = parent[parent[u]]
            u = parent[u]
        return u

    for a, b in edges:
        parent[root(a)] = root(b)
    return np.array([root(u) for u in range(n)])


def _solve(n, pairs: list[PairOffset]):
    """Weighted least squares of one offset per crossing from pairwise ``d_j - d_i``, on the largest
    connected set: ``(members, relative, covariance, chi2, dof, residuals / std)``."""
    labels = _components(n, [(p.i, p.j) for p in pairs])
    if pairs:
        counts = np.bincount(labels, minlength=n)
        # the component with the most crossings (a lone crossing forms one of size 1)
        best = max(set(labels[[p.i for p in pairs]]), key=lambda lab: counts[lab])
        members = labels == best
    else:
        members = np.zeros(n, dtype=bool)
    rel = np.full(n, np.nan)
    cov = np.full((n, n), np.nan)
    if members.sum() < 2:
        return members, rel, cov, 0.0, 0, np.zeros(len(pairs))
    pos = -np.ones(n, dtype=int)
    pos[members] = np.arange(members.sum())
    inside = [p for p in pairs if members[p.i]]
    A = np.zeros((len(inside), int(members.sum())))
    for r, p in enumerate(inside):
        A[r, pos[p.i]], A[r, pos[p.j]] = -1.0, 1.0
    y = np.array([p.offset for p in inside])
    w = 1.0 / np.array([p.std for p in inside]) ** 2
    L = A.T @ (A * w[:, None])
    Lp = np.linalg.pinv(L, rcond=1e-12, hermitian=True)  # the least-norm (zero-mean) solution
    d = Lp @ (A.T @ (w * y))
    res = (A @ d - y) * np.sqrt(w)
    chi2 = float(res @ res)
    dof = len(inside) - (int(members.sum()) - 1)
    if dof > 0 and chi2 > dof:  # the closure says the pairs' errors are larger than stated
        Lp = Lp * (chi2 / dof)
    rel[members] = d
    cov[np.ix_(members, members)] = Lp
    norm = np.zeros(len(pairs))
    k = 0
    for q, p in enumerate(pairs):
        if members[p.i]:
            norm[q] = res[k]
            k += 1
    return members, rel, cov, chi2, dof, norm


REFINE_RANGE = 0.15
"""m: the lag range of each crossing's registration against the others' mean road."""


def _refine(fx, fr, members, rel, cov, band, step, alpha, sweeps: int = 2):
    """Each member registered against the mean road of the other members (their current offsets),
    twice: ``(offsets, variances)`` in the forward direction (NaN outside the members).

    A crossing's noise shifts its pairwise peaks the same way against every partner, which the
    pairwise solve's closure cannot see; against the others' mean road the shift and its jackknife
    error are the crossing's own (the template's noise is averaged over the others).
    """
    idx = np.flatnonzero(members)
    d = rel.copy()
    var = np.where(members, np.diag(cov), np.nan)
    lo = min(float(fx[i][0] - d[i]) for i in idx)
    hi = max(float(fx[i][-1] - d[i]) for i in idx)
    g = lo + step * np.arange(int(np.floor((hi - lo) / step)) + 1)
    for _ in range(sweeps):
        stack = np.full((idx.size, g.size), np.nan)
        for r, i in enumerate(idx):  # r(X) = R_i(X - d_i)
            inside = (g - d[i] >= fx[i][0]) & (g - d[i] <= fx[i][-1])
            stack[r, inside] = np.interp(g[inside] - d[i], fx[i], fr[i])
        total = np.nansum(stack, axis=0)
        count = np.sum(np.isfinite(stack), axis=0)
        new = d.copy()
        for r, i in enumerate(idx):
            own = np.isfinite(stack[r])
            c = count - own
            ok = c >= max(1, (idx.size - 1) // 2)
            if ok.sum() < 8:
                continue
            template = (total - np.where(own, stack[r], 0.0))[ok] / c[ok]
            gx = g[ok]
            keep = np.concatenate([[True], np.diff(gx) > 0.5 * step])  # one stretch
            p = register_pair(
                gx[keep], template[keep], fx[i] + d[i], fr[i], band=band, step=step,
                max_offset=REFINE_RANGE, alpha=alpha, i=-1, j=int(i),
            )  # fmt: skip
            if p.significant:
                new[i] = d[i] + p.offset
                var[i] = p.std**2
        d = new
    return d, var


def register(
    xs: Sequence[np.ndarray],
    roads: Sequence[np.ndarray],
    *,
    reverse: Sequence[bool] | None = None,
    length: float | None = None,
    prior_mean: Sequence[float] | None = None,
    prior_sigma: float | None = None,
    band: tuple[float, float] = BAND,
    step: float = STEP,
    max_offset: float = MAX_OFFSET,
    alpha: float = ALPHA,
    outlier: float = 5.0,
) -> Registration:
    """Register crossings on their road: one along-track offset per crossing, with errors.

    Parameters
    ----------
    xs : sequence of ndarray, each shape (m_i,)
        Each crossing's road grid: strictly increasing measured positions, m, in its own direction
        of travel (0 at the bridge's entrance it drove onto).
    roads : sequence of ndarray, each shape (m_i,) or (m_i, k)
        Each crossing's identified road, m; ``k`` columns (the front and the rear axle's estimates)
        are averaged where finite.
    reverse : sequence of bool, optional
        The crossings that drove the other way (their positions run from the other end:
        ``length - x`` in the first crossings' direction). Default: none.
    length : float, optional
        The bridge's span, m (needed with ``reverse``).
    prior_mean : sequence of float, optional
        Each crossing's prior offset, m (default 0: GPS without bias on average).
    prior_sigma : float, optional
        m: the standard deviation of one crossing's GPS bias (its position prior); the absolute
        offset's scatter is the larger of it and the registered offsets' own scatter.
    band, step, max_offset, alpha
        Of :func:`register_pair`.
    outlier : float
        A used pair whose residual in the solve exceeds this many standard errors is dropped (the
        worst first) and the solve repeated.

    Returns
    -------
    Registration
        With fewer than two crossings connected by significant pairs nothing is registered: every
        offset keeps its prior (``registered`` all False).

    Notes
    -----
    Let ``d_i`` be crossing i's offset. The pairs measure ``d_j - d_i`` (forward direction); the
    weighted least-squares solution with zero mean is the relative part ``d_rel`` with the
    pseudo-inverse of the graph Laplacian as its covariance (scaled by ``chi2 / dof`` when the
    closure exceeds its degrees of freedom). The common part ``c`` is what the positions say: each
    ``d_i ~ N(mu_i, sigma^2)`` independently, so ``c = mean(mu_i - d_rel_i)`` with variance
    ``sigma^2 / n``: the absolute offset's uncertainty falls as ``1 / sqrt(n)``. With ``sigma`` the
    offsets' own scatter (no ``prior_sigma``, or a smaller one) its interval uses Student's t with
    ``n - 1`` degrees of freedom.
    """
    n = len(xs)
    if n != len(roads) or n < 1:
        raise InputError("needs one road per crossing (and at least one)", field="roads")
    rev = np.zeros(n, dtype=bool) if reverse is None else np.asarray(reverse, dtype=bool)
    if rev.shape != (n,):
        raise InputError(f"needs {n} flags", field="reverse")
    if rev.any() and (length is None or not length > 0):
        raise InputError("crossings in both directions need the bridge's length", field="length")
    mu = np.zeros(n) if prior_mean is None else np.asarray(prior_mean, dtype=float)
    if mu.shape != (n,) or not np.all(np.isfinite(mu)):
        raise InputError(f"needs {n} finite values", field="prior_mean")
    if prior_sigma is not None and not (np.isfinite(prior_sigma) and prior_sigma > 0):
        raise InputError("must be > 0", field="prior_sigma")
    fx, fr = [], []  # forward direction, increasing x
    for i, (x, r) in enumerate(zip(xs, roads, strict=True)):
        x = np.asarray(x, dtype=float)
        r = np.asarray(r, dtype=float)
        if r.ndim == 2:
            with np.errstate(invalid="ignore"):
                r = np.nanmean(np.where(np.isfinite(r), r, np.nan), axis=1)
        if r.shape != x.shape:
            raise InputError(f"crossing {i}: {x.size} positions but road of shape {r.shape}", field="roads")
        keep = np.isfinite(r) & np.isfinite(x)
        x, r = x[keep], r[keep]
        if rev[i]:
            x, r = float(length) - x[::-1], r[::-1]
        fx.append(x)
        fr.append(r)
    pairs = [
        register_pair(
            fx[a], fr[a], fx[b], fr[b], band=band, step=step, max_offset=max_offset, alpha=alpha, i=a, j=b
        )
        for a, b in _pair_list(n)
    ]
    good = [p for p in pairs if p.significant]
    while True:
        members, rel, cov, chi2, dof, norm = _solve(n, good)
        if dof <= 0 or not good or np.max(np.abs(norm)) <= outlier * max(1.0, np.sqrt(chi2 / dof)):
            break
        good.pop(int(np.argmax(np.abs(norm))))
    used_ids = {id(p) for p in good if members[p.i]}
    used = tuple(id(p) in used_ids for p in pairs)
    # Forward-direction offsets -> each crossing's own direction (a reversed crossing's axles
    # further along its own way are further back in the forward direction).
    if int(members.sum()) >= 2:
        rel, rel_var = _refine(fx, fr, members, rel, cov, band, step, alpha)
        # zero mean over the members: cov = P diag(var) P, P the centring projector
        k = int(members.sum())
        P = np.eye(k) - 1.0 / k
        cov = np.full((n, n), np.nan)
        cov[np.ix_(members, members)] = P @ np.diag(rel_var[members]) @ P
        rel = np.where(members, rel - np.mean(rel[members]), np.nan)
    sign = np.where(rev, -1.0, 1.0)
    m = int(members.sum())
    offsets = mu.copy()
    std = np.full(n, np.nan if prior_sigma is None else float(prior_sigma))
    full_cov = np.diag(std**2)
    scatter, sigma, absolute, abs_std, ci = np.nan, np.nan, float(np.mean(mu)), np.nan, (np.nan, np.nan)
    rel_std = np.where(members, np.sqrt(np.abs(np.diag(cov))), np.nan)
    if m >= 2:
        d = rel[members]  # forward direction, zero mean
        var_rel = np.diag(cov)[members]
        scatter = float(np.sqrt(max(np.sum((d - d.mean()) ** 2) / (m - 1) - var_rel.mean(), 0.0)))
        sigma = scatter if prior_sigma is None else max(float(prior_sigma), scatter)
        absolute = float(np.mean((sign * mu)[members] - d))
        abs_std = sigma / np.sqrt(m)
        q = scipy.stats.t.isf(0.025, m - 1) if prior_sigma is None or scatter > prior_sigma else 1.959964
        ci = (absolute - q * abs_std, absolute + q * abs_std)
        offsets[members] = sign[members] * (d + absolute)
        # own-direction covariance: S (cov_rel + abs_std^2) S with S = diag(sign)
        c_mem = (cov[np.ix_(members, members)] + abs_std**2) * np.outer(sign[members], sign[members])
        full_cov[np.ix_(members, members)] = c_mem
        std[members] = np.sqrt(np.diag(c_mem))
        if prior_sigma is None:
            std[~members] = sigma
            out = np.flatnonzero(~members)
            full_cov[out, out] = sigma**2
    return Registration(
        offsets=offsets,
        std=std,
        covariance=full_cov,
        relative=np.where(members, rel, np.nan),
        relative_std=rel_std,
        registered=members,
        absolute=absolute,
        absolute_std=float(abs_std),
        absolute_ci95=(float(ci[0]), float(ci[1])),
        scatter=float(scatter),
        sigma=float(sigma),
        pairs=tuple(pairs),
        used=used,
        chi2=float(chi2),
        dof=int(dof),
        reversed=rev,
    )
