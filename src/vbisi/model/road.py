"""Road profiles: measured and ISO 8608 random profiles, their PSD, and the IRI.

Conventions (``docs/conventions.md``): SI units, elevation positive **up**, ``x`` the position
along the vehicle path in m with the bridge entrance at ``x = 0``. Wavenumbers ``n`` are in
cycles/m and one-sided displacement PSDs ``Gd(n)`` in m^2/(cycle/m) = m^3.

This module is part of the pure core: arrays in, arrays out; no file access, printing or
plotting. File readers for profiles live in :mod:`vbisi.io.profiles`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import scipy.linalg

from vbisi.errors import InputError

__all__ = [
    "ISO8608_FIT_BAND",
    "IRIResult",
    "RoadProfile",
    "iri",
    "iso8608_class",
    "iso8608_profile",
    "iso8608_psd",
    "profile_psd",
    "remove_trend",
    "smooth_road",
]

#: Coverage tolerance (m): query points this far outside a profile are clipped, not rejected.
COVERAGE_TOL = 1e-9

#: ISO 8608 reference wavenumber n0 (cycles/m).
ISO8608_N0 = 0.1

#: ISO 8608:2016 Table 1: Gd(n0) in m^3 (geometric mean of each class band), classes A-H.
ISO8608_GD0 = MappingProxyType({c: 16e-6 * 4.0**i for i, c in enumerate("ABCDEFGH")})

#: ASTM E1926 "Golden Car" parameters, normalised by the sprung mass:
#: k1 = k_tyre/m_s (1/s^2), k2 = k_susp/m_s (1/s^2), c = c_susp/m_s (1/s), mu = m_u/m_s (-).
GOLDEN_CAR = MappingProxyType({"k1": 653.0, "k2": 63.3, "c": 6.0, "mu": 0.15})

#: ASTM E1926 moving-average base length (m): the slope is averaged over round(0.25 m / dx)
#: samples, i.e. smoothing starts below dx = 0.167 m.
IRI_BASE_LENGTH = 0.25

_INTERPOLATIONS = ("cubic", "linear")


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------
def _xy_arrays(x, elevation, *, x_field: str = "x", e_field: str = "elevation"):
    """Validate a sampled profile and return float copies ``(x, elevation)``.

    Raises
    ------
    InputError
        If the arrays are not 1-D of the same length >= 2, not finite, or ``x`` is not
        strictly increasing.
    """
    try:
        xa = np.array(x, dtype=float)
        ea = np.array(elevation, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"cannot convert to float arrays: {exc}", field=x_field) from None
    if xa.ndim != 1:
        raise InputError(f"must be 1-D, got shape {xa.shape}", field=x_field)
    if ea.ndim != 1:
        raise InputError(f"must be 1-D, got shape {ea.shape}", field=e_field)
    if xa.size != ea.size:
        raise InputError(f"length {ea.size} differs from the length of {x_field} ({xa.size})", field=e_field)
    if xa.size < 2:
        raise InputError(f"needs at least 2 samples, got {xa.size}", field=x_field)
    for arr, name in ((xa, x_field), (ea, e_field)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise InputError(f"non-finite value {float(arr[bad[0]])!r} at index {bad[0]}", field=name)
    steps = np.diff(xa)
    bad = np.flatnonzero(~(steps > 0))
    if bad.size:
        i = bad[0] + 1
        raise InputError(
            f"must be strictly increasing: x[{i}] = {float(xa[i])!r} <= x[{i - 1}] = {float(xa[i - 1])!r}",
            field=x_field,
        )
    return xa, ea


def _positive(value, field: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"must be a number, got {value!r}", field=field) from None
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"must be a finite positive number, got {value!r}", field=field)
    return v


def _uniform_spacing(x: np.ndarray, rtol: float = 1e-6) -> float | None:
    """Spacing of ``x`` if it is uniform within ``rtol`` of the mean spacing, else None."""
    h = (x[-1] - x[0]) / (x.size - 1)
    if np.max(np.abs(np.diff(x) - h)) <= rtol * h:
        return float(h)
    return None


# --------------------------------------------------------------------------------------------
# RoadProfile
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class RoadProfile:
    """A road elevation profile R(x), up positive, x along the path (m), bridge entrance at x = 0.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Positions along the path (m), strictly increasing, n >= 2.
    elevation : ndarray, shape (n,)
        Road elevation R(x) at ``x`` (m), positive up.
    interpolation : {"cubic", "linear"}, default "cubic"
        ``"cubic"``: a C2 cubic spline with not-a-knot end conditions (exact for cubic
        polynomials), meant for generated smooth profiles; ``"linear"``: piecewise-linear,
        meant for measured profiles.
    name : str, optional
        A label (for reports).

    Raises
    ------
    InputError
        On construction, if the arrays are not 1-D of the same length >= 2, are not finite,
        ``x`` is not strictly increasing, or ``interpolation`` is unknown.

    Notes
    -----
    The arrays are stored as read-only float copies. Two profiles compare equal when their
    arrays, interpolation and name are equal. ``elevation_at`` and ``slope_at`` refuse
    positions outside ``[x_min, x_max]`` (beyond :data:`COVERAGE_TOL` = 1e-9 m) rather than
    extrapolate.

    Examples
    --------
    >>> p = RoadProfile(np.array([0.0, 1.0, 2.0]), np.array([0.0, 0.01, 0.0]), "linear")
    >>> float(p.elevation_at(0.5)), float(p.slope_at(1.5))
    (0.005, -0.01)
    """

    x: np.ndarray
    elevation: np.ndarray
    interpolation: str = "cubic"
    name: str = ""

    def __post_init__(self) -> None:
        x, e = _xy_arrays(self.x, self.elevation)
        if self.interpolation not in _INTERPOLATIONS:
            raise InputError(
                f"unknown interpolation {self.interpolation!r}; use one of {_INTERPOLATIONS}",
                field="interpolation",
            )
        if not isinstance(self.name, str):
            raise InputError(f"must be a string, got {type(self.name).__name__}", field="name")
        x.setflags(write=False)
        e.setflags(write=False)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "elevation", e)
        if self.interpolation == "cubic":
            from scipy.interpolate import CubicSpline  # here: scipy.interpolate costs ~0.4 s

            spline = CubicSpline(x, e, bc_type="not-a-knot", extrapolate=False)
            object.__setattr__(self, "_spline", spline)
            object.__setattr__(self, "_dspline", spline.derivative(1))

    # -- equality on values (arrays compared element-wise) -----------------------------------
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RoadProfile):
            return NotImplemented
        return (
            self.interpolation == other.interpolation
            and self.name == other.name
            and np.array_equal(self.x, other.x)
            and np.array_equal(self.elevation, other.elevation)
        )

    def __hash__(self) -> int:
        return hash((self.x.tobytes(), self.elevation.tobytes(), self.interpolation, self.name))

    def __reduce__(self):
        # Rebuild through the constructor: revalidates, re-fits the spline, keeps arrays read-only.
        return (type(self), (self.x, self.elevation, self.interpolation, self.name))

    @property
    def x_min(self) -> float:
        """First position covered (m)."""
        return float(self.x[0])

    @property
    def x_max(self) -> float:
        """Last position covered (m)."""
        return float(self.x[-1])

    def _query(self, x) -> np.ndarray:
        try:
            q = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise InputError("positions must be numbers", field="road") from None
        if q.size == 0:
            return q
        if not np.all(np.isfinite(q)):
            raise InputError("the path positions contain non-finite values", field="road")
        lo, hi = float(q.min()), float(q.max())
        if lo < self.x_min - COVERAGE_TOL or hi > self.x_max + COVERAGE_TOL:
            raise InputError(
                f"the road profile covers {self.x_min:g}..{self.x_max:g} m "
                f"but the path needs {lo:g}..{hi:g} m",
                field="road",
            )
        return np.clip(q, self.x_min, self.x_max)

    def elevation_at(self, x) -> np.ndarray:
        """Road elevation R(x) (m).

        Parameters
        ----------
        x : float or array_like, any shape
            Positions along the path (m), inside ``[x_min, x_max]`` (1e-9 m tolerance).

        Returns
        -------
        ndarray, same shape as ``x``
            Elevation (m), positive up.

        Raises
        ------
        InputError
            ``field="road"`` if any position lies outside the profile.
        """
        q = self._query(x)
        if self.interpolation == "cubic":
            return np.asarray(self._spline(q))
        return np.asarray(np.interp(q, self.x, self.elevation))

    def slope_at(self, x) -> np.ndarray:
        """Road slope dR/dx (m/m).

        Parameters
        ----------
        x : float or array_like, any shape
            Positions along the path (m), inside ``[x_min, x_max]`` (1e-9 m tolerance).

        Returns
        -------
        ndarray, same shape as ``x``
            Slope (-). For ``interpolation="linear"`` the slope is piecewise constant; at a
            knot it is the slope of the interval to its right (at the last knot, to its left).

        Raises
        ------
        InputError
            ``field="road"`` if any position lies outside the profile.
        """
        q = self._query(x)
        if self.interpolation == "cubic":
            return np.asarray(self._dspline(q))
        seg = np.clip(np.searchsorted(self.x, q, side="right") - 1, 0, self.x.size - 2)
        slopes = np.diff(self.elevation) / np.diff(self.x)
        return np.asarray(slopes[seg])


def smooth_road(x_min: float, x_max: float) -> RoadProfile:
    """A perfectly smooth road, R(x) = 0 on ``[x_min, x_max]``.

    Parameters
    ----------
    x_min, x_max : float
        Covered stretch (m), ``x_min < x_max``.

    Returns
    -------
    RoadProfile
        Two knots, zero elevation, linear interpolation, name ``"smooth"``.
    """
    return RoadProfile(
        np.array([x_min, x_max], dtype=float), np.zeros(2), interpolation="linear", name="smooth"
    )


# --------------------------------------------------------------------------------------------
# ISO 8608
# --------------------------------------------------------------------------------------------
def _gd0(road_class: str) -> float:
    key = road_class.strip().upper() if isinstance(road_class, str) else None
    if key not in ISO8608_GD0:
        raise InputError(f"unknown ISO 8608 road class {road_class!r}; use one of A..H", field="class")
    return ISO8608_GD0[key]


def iso8608_psd(road_class: str, n: np.ndarray, waviness: float = 2.0) -> np.ndarray:
    """ISO 8608 one-sided displacement PSD Gd(n) = Gd(n0) (n/n0)^-w.

    Parameters
    ----------
    road_class : {"A", "B", "C", "D", "E", "F", "G", "H"}
        ISO 8608 class (case-insensitive).
    n : array_like, any shape
        Spatial frequencies (cycles/m), > 0.
    waviness : float, default 2.0
        Exponent w (-).

    Returns
    -------
    ndarray, same shape as ``n``
        Gd(n) in m^3 (m^2 per cycle/m).

    Raises
    ------
    InputError
        ``field="class"`` for an unknown class, ``field="n"`` for non-positive frequencies.

    Notes
    -----
    ISO 8608:2016, Table 1: n0 = 0.1 cycle/m; Gd(n0) is the geometric mean of each class band,
    16e-6 m^3 for class A and four times more for each following class (B 64e-6, C 256e-6, ...,
    H 262144e-6).

    Examples
    --------
    >>> float(iso8608_psd("B", 0.1)), float(iso8608_psd("B", 0.2))
    (6.4e-05, 1.6e-05)
    """
    gd0 = _gd0(road_class)
    w = float(waviness)
    if not math.isfinite(w):
        raise InputError(f"must be finite, got {waviness!r}", field="waviness")
    na = np.asarray(n, dtype=float)
    if not np.all(np.isfinite(na) & (na > 0)):
        raise InputError("spatial frequencies must be finite and > 0 cycles/m", field="n")
    return gd0 * (na / ISO8608_N0) ** (-w)


def _gd_integral(gd0: float, w: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Closed-form integral of Gd(n) = gd0 (n/n0)^-w from ``lo`` to ``hi`` (m^2)."""
    n0 = ISO8608_N0
    if abs(w - 1.0) < 1e-12:
        return gd0 * n0 * np.log(hi / lo)
    return gd0 * n0**w * (hi ** (1.0 - w) - lo ** (1.0 - w)) / (1.0 - w)


def iso8608_profile(
    road_class: str,
    x_min: float,
    x_max: float,
    rng: np.random.Generator | int,
    dx: float = 0.05,
    band: tuple[float, float] = (0.01, 4.0),
    waviness: float = 2.0,
) -> RoadProfile:
    """A random stationary road profile of ISO 8608 class ``road_class``.

    Parameters
    ----------
    road_class : {"A", ..., "H"}
        ISO 8608 class.
    x_min, x_max : float
        Stretch to cover (m), ``x_min < x_max``.
    rng : numpy.random.Generator or int
        Source of the random phases (an int seeds a new generator).
    dx : float, default 0.05
        Largest allowed sample spacing (m); the spacing used is ``(x_max - x_min) / m`` with
        ``m = ceil((x_max - x_min) / dx)`` so that the grid ends exactly at ``x_max``.
    band : (float, float), default (0.01, 4.0)
        Wavenumber band (cycles/m) outside which the PSD is zero; ``0 < band[0] < band[1]``
        and ``band[1]`` below the Nyquist wavenumber ``1 / (2 dx)``.
    waviness : float, default 2.0
        PSD exponent w.

    Returns
    -------
    RoadProfile
        Knots on the uniform grid, ``interpolation="cubic"``, name ``"ISO 8608 class X"``.

    Raises
    ------
    InputError
        For an unknown class, a bad stretch, ``dx`` or ``band``.

    Notes
    -----
    The PSD and its classes are those of ISO 8608:2016 (see :func:`iso8608_psd`). The method
    is the random-phase harmonic superposition usual with ISO 8608 spectra (e.g. Cebon 1999,
    *Handbook of Vehicle-Road Interaction*; Agostinacchio et al. 2014, Eur. Transp. Res. Rev.
    6:267), evaluated by one inverse real FFT: on a periodic grid of ``M`` samples of spacing
    ``h`` the profile is

        R(x_j) = sum_k a_k cos(2 pi n_k (x_j - x_min) + phi_k),   n_k = k / (M h),

    with independent phases ``phi_k ~ U(0, 2 pi)`` drawn from ``rng`` and deterministic
    amplitudes ``a_k = sqrt(2 * integral of Gd(n) dn over [n_k - dn/2, n_k + dn/2] ∩ band)``,
    ``dn = 1 / (M h)``. The one-sided PSD is thus Gd(n) inside ``band`` and zero outside, and
    the variance over one period equals the integral of Gd over the band exactly (no
    discretisation error in the RMS). ``M`` is the number of grid points ``N`` covering
    ``[x_min, x_max]`` when that period is at least ``1 / band[0]``; otherwise the synthesis
    period is extended to ``M = ceil(1 / (band[0] h))`` samples so that the longest
    wavelength in the band is represented, and the first ``N`` samples are returned (then
    the stretch is not periodic and its sample RMS fluctuates around the band value).
    The amplitudes are not randomised (a "random phase" rather than a Gaussian sample); the
    profile's values are still close to Gaussian by the central limit theorem.
    """
    gd0 = _gd0(road_class)
    x0 = float(x_min)
    x1 = float(x_max)
    if not (math.isfinite(x0) and math.isfinite(x1) and x1 > x0):
        raise InputError(f"need finite x_min < x_max, got {x_min!r}, {x_max!r}", field="x_max")
    dx = _positive(dx, "dx")
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool):
        rng = np.random.default_rng(int(rng))
    if not isinstance(rng, np.random.Generator):
        raise InputError("must be a numpy.random.Generator or an int seed", field="rng")
    try:
        n_lo, n_hi = (float(b) for b in band)
    except (TypeError, ValueError):
        raise InputError(f"must be two numbers (cycles/m), got {band!r}", field="band") from None
    if not (math.isfinite(n_lo) and math.isfinite(n_hi) and 0 < n_lo < n_hi):
        raise InputError(f"need 0 < band[0] < band[1], got {band!r}", field="band")
    w = float(waviness)
    if not math.isfinite(w):
        raise InputError(f"must be finite, got {waviness!r}", field="waviness")

    length = x1 - x0
    n_steps = max(1, math.ceil(length / dx - 1e-9))
    h = length / n_steps
    n_pts = n_steps + 1
    m = max(n_pts, math.ceil(1.0 / (n_lo * h) - 1e-9))
    dn = 1.0 / (m * h)
    k_max = (m - 1) // 2  # highest harmonic below Nyquist (the Nyquist term is never used)
    if n_hi > (k_max + 0.5) * dn:
        raise InputError(
            f"band upper edge {n_hi:g} cycles/m is not below the Nyquist wavenumber "
            f"{0.5 / h:g} cycles/m of the grid (spacing {h:g} m); reduce dx",
            field="band",
        )
    k = np.arange(1, k_max + 1)
    lo = np.clip((k - 0.5) * dn, n_lo, n_hi)
    hi = np.clip((k + 0.5) * dn, n_lo, n_hi)
    var = np.where(hi > lo, _gd_integral(gd0, w, np.maximum(lo, 1e-300), hi), 0.0)
    amp = np.sqrt(2.0 * var)
    phase = rng.uniform(0.0, 2.0 * np.pi, size=k.size)
    spectrum = np.zeros(m // 2 + 1, dtype=complex)
    spectrum[1 : k_max + 1] = 0.5 * m * amp * np.exp(1j * phase)
    elevation = np.fft.irfft(spectrum, n=m)[:n_pts]
    x = x0 + h * np.arange(n_pts)
    x[-1] = x1
    label = road_class.strip().upper()
    return RoadProfile(x, elevation, interpolation="cubic", name=f"ISO 8608 class {label}")


def profile_psd(profile_or_x, elevation=None, *, nperseg: int | None = None):
    """One-sided PSD of a road profile by Welch's method.

    Parameters
    ----------
    profile_or_x : RoadProfile or array_like, shape (n,)
        A profile, or positions x (m) with ``elevation`` given.
    elevation : array_like, shape (n,), optional
        Elevation (m) at ``profile_or_x`` when that is an array.
    nperseg : int, optional
        Welch segment length (samples). Default: the largest power of two <= n / 8, but not
        less than ``min(n, 256)``.

    Returns
    -------
    n : ndarray, shape (nperseg // 2 + 1,)
        Spatial frequencies (cycles/m), starting at 0.
    G : ndarray, shape (nperseg // 2 + 1,)
        One-sided displacement PSD (m^3), normalised so that ``sum(G) * dn`` is the variance.

    Raises
    ------
    InputError
        For bad arrays or ``nperseg``.

    Notes
    -----
    Uniform samples (spacing uniform within 1e-6 relative) are used as they are. Otherwise the
    profile is resampled onto a uniform grid from ``x[0]`` with the median spacing: a
    :class:`RoadProfile` by its own interpolation, bare arrays linearly. Welch: Hann window,
    50 % overlap, constant detrend (``scipy.signal.welch``).
    """
    if isinstance(profile_or_x, RoadProfile):
        if elevation is not None:
            raise InputError("give either a RoadProfile or x and elevation", field="elevation")
        x, e = profile_or_x.x, profile_or_x.elevation
        resample = profile_or_x.elevation_at
    else:
        if elevation is None:
            raise InputError("elevation is required with an x array", field="elevation")
        x, e = _xy_arrays(profile_or_x, elevation)

        def resample(q):
            return np.interp(q, x, e)

    h = _uniform_spacing(x)
    if h is None:
        h = float(np.median(np.diff(x)))
        count = math.floor((x[-1] - x[0]) / h + 1e-9) + 1
        e = resample(np.minimum(x[0] + h * np.arange(count), x[-1]))
    n_samples = e.size
    if nperseg is None:
        seg = 1 << max(0, math.floor(math.log2(max(n_samples / 8.0, 1.0))))
        seg = max(seg, min(n_samples, 256))
    else:
        if isinstance(nperseg, bool) or not isinstance(nperseg, (int, np.integer)):
            raise InputError(f"must be an integer, got {nperseg!r}", field="nperseg")
        seg = int(nperseg)
        if not 2 <= seg <= n_samples:
            raise InputError(
                f"must be between 2 and the number of samples ({n_samples}), got {seg}",
                field="nperseg",
            )
    import scipy.signal  # here: scipy.signal's import costs ~1 s (it loads scipy.stats)

    freq, psd = scipy.signal.welch(
        e, fs=1.0 / h, window="hann", nperseg=seg, detrend="constant", scaling="density"
    )
    return freq, psd


#: ISO 8608 fit band (cycles/m) for assigning a class to a measured or estimated PSD: the
#: standard's lower range (cap its upper end where the estimate is not constrained, e.g. at a
#: low-pass of the identification).
ISO8608_FIT_BAND = (0.05, 2.83)


def iso8608_class(n: np.ndarray, g: np.ndarray, band: tuple[float, float] = ISO8608_FIT_BAND):
    """The ISO 8608 class of a displacement PSD: ``Gd(n0)`` fitted with waviness 2.

    ``Gd(n0) = geometric mean of g(n) (n / n0)^2`` over ``band`` (n0 = 0.1 cycle/m); the class
    is the one whose range (its mean / 2 .. its mean x 2; A from 0) contains it.

    Parameters
    ----------
    n : array_like, shape (k,)
        Spatial frequencies (cycles/m), e.g. from :func:`profile_psd`.
    g : array_like, shape (k,)
        One-sided displacement PSD (m^3) at ``n``; non-positive or non-finite values are left out.
    band : (float, float), default :data:`ISO8608_FIT_BAND`
        The band (cycles/m, inclusive) the fit uses.

    Returns
    -------
    (str, float) or None
        The class letter and the fitted ``Gd(n0)`` (m^3); None without two PSD values in the band.
    """
    n, g = np.asarray(n, dtype=float), np.asarray(g, dtype=float)
    keep = (n >= band[0]) & (n <= band[1]) & (g > 0) & np.isfinite(g)
    if keep.sum() < 2:
        return None
    gd0 = float(np.exp(np.mean(np.log(g[keep] * (n[keep] / ISO8608_N0) ** 2))))
    for letter, mean in ISO8608_GD0.items():
        if gd0 < 2.0 * mean:
            return letter, gd0
    return "H", gd0


def remove_trend(r: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """``r`` less its least-squares fit in the span of ``basis``'s orthonormal columns.

    An estimated road has lost its trend (integration constants are unknown): remove the same
    span from a true road on the estimate's grid to compare the two. Used alike by the report
    (:mod:`vbisi.present.report`) and the validation (:mod:`vbisi.experiments.validate`).

    Parameters
    ----------
    r : ndarray, shape (m,) or (m, k)
        Road elevation (m) on the grid, axis 0 along the road.
    basis : ndarray, shape (m, j)
        Orthonormal columns of the trend (e.g. ``vbisi.inverse.signals.trend_basis``).

    Returns
    -------
    ndarray, same shape as ``r``
        ``r - basis @ (basis.T @ r)``.
    """
    return r - basis @ (basis.T @ r)


# --------------------------------------------------------------------------------------------
# IRI (ASTM E1926, Sayers' algorithm)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class IRIResult:
    """International Roughness Index per segment.

    Attributes
    ----------
    start, end : ndarray, shape (n_segments,)
        Segment limits (m).
    iri : ndarray, shape (n_segments,)
        IRI of each segment (m/km, numerically equal to mm/m).
    overall : float
        IRI over all segments together (m/km): the mean of ``iri`` (segments are equally long).
    dx : float
        Spacing of the uniform grid the quarter car was run on (m).
    base_length : float
        Moving-average base length applied to the slope (m); equal to ``dx`` when none.
    """

    start: np.ndarray
    end: np.ndarray
    iri: np.ndarray
    overall: float
    dx: float
    base_length: float


def _quarter_car_matrices():
    """Golden Car state matrix A (4, 4) and input vector b (4,), time in s.

    ``dZ/dt = A Z + b u`` with state ``Z = [z_s, dz_s/dt, z_u, dz_u/dt]`` and input ``u`` the
    road elevation; :func:`iri` drives it with the slope instead (see its Notes).
    """
    k1, k2, c, mu = (GOLDEN_CAR[key] for key in ("k1", "k2", "c", "mu"))
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-k2, -c, k2, c],
            [0.0, 0.0, 0.0, 1.0],
            [k2 / mu, c / mu, -(k1 + k2) / mu, -c / mu],
        ]
    )
    b = np.array([0.0, 0.0, 0.0, k1 / mu])
    return a, b


def _sayers_matrices(h: float, speed: float):
    """Exact discretisation for a slope held constant over a step of length ``h`` (m).

    Returns ``S = expm(A dt)`` (4, 4) and ``P = integral_0^dt expm(A s) ds b`` (4,), with
    ``dt = h / speed``; computed together from the exponential of the augmented matrix
    ``[[A, b], [0, 0]] dt`` (Van Loan), so A is never inverted.
    """
    a, b = _quarter_car_matrices()
    aug = np.zeros((5, 5))
    aug[:4, :4] = a
    aug[:4, 4] = b
    e = scipy.linalg.expm(aug * (h / speed))
    return e[:4, :4], e[:4, 4]


def iri(
    x: np.ndarray,
    elevation: np.ndarray,
    segment_length: float | None = None,
    *,
    start: float | None = None,
    speed_kmh: float = 80.0,
    init_length: float = 11.0,
) -> IRIResult:
    """International Roughness Index of a longitudinal profile (ASTM E1926, Sayers' algorithm).

    Parameters
    ----------
    x : array_like, shape (n,)
        Positions (m), strictly increasing.
    elevation : array_like, shape (n,)
        Profile elevation (m).
    segment_length : float, optional
        Length of the consecutive, non-overlapping segments (m), e.g. 20 or 100. Default: one
        segment from ``start`` to the end of the profile. An incomplete last segment is dropped.
    start : float, optional
        Where the first segment (and the simulation) starts (m). Default ``x[0]``.
    speed_kmh : float, default 80.0
        Simulated speed (km/h). The IRI is defined at 80 km/h.
    init_length : float, default 11.0
        Initialisation length (m): the quarter car starts at rest relative to the mean slope
        of the profile over ``[start, start + init_length]`` (Sayers: 11 m, about 0.5 s at
        80 km/h; 0.5 s is exactly 11.11 m).

    Returns
    -------
    IRIResult
        Segment limits and IRI values (m/km).

    Raises
    ------
    InputError
        For bad arrays, a ``start`` outside the profile, a profile shorter than one segment or
        than the initialisation length, or non-positive lengths or speed.

    Notes
    -----
    The "Golden Car" quarter car of ASTM E1926-08 (Sayers, Gillespie & Queiroz 1986, World Bank
    Technical Paper 46; Sayers 1995, TRR 1501): k1 = 653, k2 = 63.3, c = 6 (per unit sprung
    mass, SI), mu = 0.15, state ``[z_s, z_s', z_u, z_u']``. Driven by the road **slope** instead
    of the elevation, the linear system's state is the original state's time derivative over
    the speed v, so ``Z1 - Z3 = (dz_s/dt - dz_u/dt) / v`` and the IRI is the mean of
    ``|Z1 - Z3|`` (m/m, x 1000 for m/km).

    The profile is run on a uniform grid of spacing ``h`` starting at ``start``. If ``x`` is
    already uniform (within 1e-6 relative), ``start`` lies on it and ``segment_length`` is a
    multiple of its spacing, the samples are used as they are. Otherwise the profile is
    **interpolated linearly** onto the grid ``start + j h`` with
    ``h = L / ceil(L / h0)``, ``L = segment_length`` (or the length after ``start``) and
    ``h0`` the input spacing (uniform input) or ``min(median spacing, 0.25 m)``.

    Each step uses the exact state-transition discretisation for a slope held constant over
    the step, ``Z_{j+1} = S Z_j + P s_j`` with ``S = expm(A h / v)``; for a linearly
    interpolated profile this is exact (no integration error). The slope is
    ``s_j = (Y_{j+k} - Y_j) / (k h)`` with ``k = max(1, round(0.25 / h))``: the ASTM E1926
    250 mm moving average, which is no smoothing at all for ``h >= 0.167 m``. Within the last
    ``k - 1`` steps of the profile the base shrinks to what remains. The initial state is
    ``Z = [s0, 0, s0, 0]`` with ``s0`` the slope from ``start`` to ``start + init_length`` (linear
    interpolation on the grid). The state carries over from one segment to the next, and each
    step's ``|Z1 - Z3|`` (evaluated at the step's end) counts for the segment the step lies in.
    """
    xa, ea = _xy_arrays(x, elevation)
    speed = _positive(speed_kmh, "speed_kmh") / 3.6
    init = _positive(init_length, "init_length")
    x_start = float(xa[0]) if start is None else float(start)
    if not (math.isfinite(x_start) and xa[0] - COVERAGE_TOL <= x_start < xa[-1]):
        raise InputError(f"must lie inside the profile {xa[0]:g}..{xa[-1]:g} m, got {start!r}", field="start")
    x_start = max(x_start, float(xa[0]))
    available = float(xa[-1]) - x_start
    if segment_length is None:
        seg_len = available
    else:
        seg_len = _positive(segment_length, "segment_length")
        if seg_len > available * (1 + 1e-12):
            raise InputError(
                f"the profile after start covers {available:g} m, less than one segment ({seg_len:g} m)",
                field="segment_length",
            )

    # --- the uniform grid --------------------------------------------------------------------
    h_in = _uniform_spacing(xa)
    y = None
    if h_in is not None:
        offset = (x_start - xa[0]) / h_in
        steps_per_seg = seg_len / h_in
        if abs(offset - round(offset)) <= 1e-6 and abs(steps_per_seg - round(steps_per_seg)) <= 1e-6 * max(
            1.0, steps_per_seg
        ):
            h = h_in
            y = ea[round(offset) :]
            m = round(steps_per_seg)
    if y is None:
        h0 = h_in if h_in is not None else min(float(np.median(np.diff(xa))), IRI_BASE_LENGTH)
        m = max(1, math.ceil(seg_len / h0 - 1e-9))
        h = seg_len / m
        n_grid = math.floor(available / h + 1e-9) + 1
        y = np.interp(np.minimum(x_start + h * np.arange(n_grid), xa[-1]), xa, ea)
    n_steps = y.size - 1
    n_seg = n_steps // m
    if n_seg < 1:  # pragma: no cover - guarded by the segment-length check above
        raise InputError("the profile is shorter than one segment", field="segment_length")
    if init > n_steps * h * (1 + 1e-12):
        raise InputError(
            f"the profile after start ({n_steps * h:g} m) is shorter than the initialisation "
            f"length ({init:g} m)",
            field="init_length",
        )

    # --- smoothed slope (ASTM E1926 moving average) -----------------------------------------
    k = max(1, round(IRI_BASE_LENGTH / h))
    j = np.arange(n_steps)
    ahead = np.minimum(j + k, n_steps)
    slope = (y[ahead] - y[j]) / ((ahead - j) * h)

    # --- initialisation and simulation ------------------------------------------------------
    grid = h * np.arange(y.size)
    s0 = (np.interp(init, grid, y) - y[0]) / init
    s_mat, p_vec = _sayers_matrices(h, speed)
    n_used = n_seg * m
    rectified = np.empty(n_used)
    z = np.array([s0, 0.0, s0, 0.0])
    for i in range(n_used):
        z = s_mat @ z + p_vec * slope[i]
        rectified[i] = abs(z[0] - z[2])
    values = 1000.0 * rectified.reshape(n_seg, m).mean(axis=1)
    starts = x_start + seg_len * np.arange(n_seg)
    return IRIResult(
        start=starts,
        end=starts + seg_len,
        iri=values,
        overall=float(values.mean()),
        dx=float(h),
        base_length=float(k * h),
    )
