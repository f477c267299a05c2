"""GPS track: penalised least-squares fit of the antenna's along-track position, axle delays from
the cross-correlation of the two axles' accelerations, and the axle positions.

Every position measurement states its own significance: each axle delay its correlation peak's
p-value against circularly shifted surrogates, its peak-to-sidelobe ratio and standard error,
and each crossing's delays a :class:`DelayTest` (kept or dropped, and why); the latency its
standard error; the track its fixes' and speed's errors. The accelerometers' longitudinal axis
(:func:`longitudinal_acceleration`) carries the track's speed between the GPS fixes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.integrate
import scipy.signal
import scipy.sparse
import scipy.sparse.linalg
from scipy.interpolate import make_interp_spline

from vbisi.field.geodesy import geodetic_to_enu
from vbisi.field.logs import BridgeSite, GpsLog

LONGITUDINAL_ERROR_PSD = 5e-3
"""Spectral density of the longitudinal accelerometers' error in the track's prior, m^2/s^3
(a tenth of the plain prior's default; it covers a vehicle's pitch, which tilts the body's axes,
and what the levelling leaves)."""

LONGITUDINAL_LOWPASS_HZ = 2.0
"""Low-pass of the horizontal accelerations before they enter the track, Hz."""


# ---------------------------------------------------------------------------------------------
# GPS track
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackFit:
    """The smoothed along-track motion of the GPS antenna.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Fine grid, s.
    s : ndarray, shape (N,)
        Along-track position of the antenna from the bridge entrance, m.
    along : ndarray, shape (n_fix,)
        Raw along-track position of each fix, m.
    cross : ndarray, shape (n_fix,)
        Signed cross-track offset of each fix from the bridge axis (left +), m.
    residual : ndarray, shape (n_fix,)
        ``along`` minus the fit at the fix times, m.
    sigma_position : float
        Estimated along-track error of a fix (robust standard deviation), m.
    sigma_speed : float or None
        Estimated speed error, m/s (None without speed).
    """

    t: np.ndarray
    s: np.ndarray
    along: np.ndarray
    cross: np.ndarray
    residual: np.ndarray
    sigma_position: float
    sigma_speed: float | None

    def _spline(self):
        return make_interp_spline(self.t, self.s, k=3)

    def position_at(self, t: np.ndarray) -> np.ndarray:
        """Along-track position at times ``t`` (s), m; NaN outside the GPS record."""
        t = np.asarray(t, dtype=float)
        out = np.asarray(self._spline()(t))
        return np.where((t >= self.t[0]) & (t <= self.t[-1]), out, np.nan)

    def speed_at(self, t: np.ndarray) -> np.ndarray:
        """Along-track velocity at times ``t`` (s), m/s; NaN outside the GPS record."""
        t = np.asarray(t, dtype=float)
        out = np.asarray(self._spline().derivative()(t))
        return np.where((t >= self.t[0]) & (t <= self.t[-1]), out, np.nan)


def _robust_sigma(r: np.ndarray) -> float:
    r = np.asarray(r, dtype=float)
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def _interp_weights(tg, h, t):
    n = tg.size
    j = np.clip(np.floor((t - tg[0]) / h).astype(int), 0, n - 2)
    return j, (t - tg[j]) / h


def _solve_track(tg, h, t, s, v, w_s, w_v, accel_psd, delays=None, accel=None):
    """Penalised least squares: fixes, (signed) speeds, axle delays, white-acceleration prior
    (about ``accel``, the along-track acceleration at the grid nodes, where given)."""
    n = tg.size
    rows, cols, vals, rhs = [], [], [], []
    r = 0
    # position fixes: linear interpolation between grid nodes
    j = np.clip(np.floor((t - tg[0]) / h).astype(int), 0, n - 2)
    w = (t - tg[j]) / h
    k = np.arange(t.size)
    rows += [k, k]
    cols += [j, j + 1]
    vals += [(1 - w) * w_s, w * w_s]
    rhs.append(s * w_s)
    r = t.size
    if v is not None:
        # node velocities by central differences, interpolated linearly
        jj = np.clip(j, 1, n - 3)
        ww = np.clip((t - tg[jj]) / h, 0.0, 1.0)
        kk = r + np.arange(t.size)
        c = w_v / (2 * h)
        rows += [kk, kk, kk, kk]
        cols += [jj - 1, jj + 1, jj, jj + 2]
        vals += [-(1 - ww) * c, (1 - ww) * c, -ww * c, ww * c]
        rhs.append(v * w_v)
        r += t.size
    if delays is not None and delays.t.size:
        # s(t + tau) - s(t) = distance (the wheelbase, signed by the travel direction)
        ja, wa = _interp_weights(tg, h, delays.t)
        jb, wb = _interp_weights(tg, h, delays.t + delays.tau)
        kk = r + np.arange(delays.t.size)
        c = 1.0 / delays.sigma
        rows += [kk, kk, kk, kk]
        cols += [jb, jb + 1, ja, ja + 1]
        vals += [(1 - wb) * c, wb * c, -(1 - wa) * c, -wa * c]
        rhs.append(delays.distance * c)
        r += delays.t.size
    # prior: (x_{j+1} - 2 x_j + x_{j-1}) / h^2 * sqrt(h / q)
    m = np.arange(1, n - 1)
    kp = r + np.arange(m.size)
    c = np.sqrt(h / np.broadcast_to(np.asarray(accel_psd, dtype=float), m.shape)) / h**2
    rows += [kp, kp, kp]
    cols += [m - 1, m, m + 1]
    vals += [c, -2 * c, c]
    rhs.append(np.zeros(m.size) if accel is None else np.asarray(accel)[m] * (c * h**2))
    r += m.size
    A = scipy.sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(r, n)
    )
    b = np.concatenate(rhs)
    # Pin the free constant weakly (the fixes already do; this keeps the system regular).
    N = (A.T @ A + 1e-12 * scipy.sparse.identity(n)).tocsc()
    return scipy.sparse.linalg.spsolve(N, A.T @ b)


def fit_track(
    gps: GpsLog,
    bridge: BridgeSite,
    *,
    step: float = 0.02,
    accel_psd: float = 0.05,
    delays: AxleDelays | None = None,
    accel: tuple[np.ndarray, np.ndarray] | None = None,
    accel_error_psd: float = LONGITUDINAL_ERROR_PSD,
) -> TrackFit:
    """Along-track antenna motion from the GPS fixes (and speed, where given).

    Parameters
    ----------
    gps : GpsLog
    bridge : BridgeSite
        Its entrance is the origin, its axis (entrance -> exit) the direction of ``s``.
    step : float
        Grid step of the fit, s.
    accel_psd : float
        White-acceleration spectral density ``q`` of the prior, m^2/s^3.
    delays : AxleDelays, optional
        Axle-delay observations (:func:`axle_delays`): ``s(t + tau) - s(t) = distance``.
    accel : (ndarray, ndarray), optional
        Times (s) and the antenna's along-track acceleration there (m/s^2, signed along
        ``s``; :func:`longitudinal_acceleration`): the prior becomes ``s'' - a`` white with
        spectral density ``accel_error_psd`` (m^2/s^3) inside the span of ``accel`` (outside
        it ``accel_psd`` about zero, as without).
    accel_error_psd : float
        The accelerometers' error spectral density, m^2/s^3.

    Returns
    -------
    TrackFit

    Notes
    -----
    Minimises ``sum ((s_i - s(t_i)) / sigma_s)^2 + sum ((v_i - s'(t_i)) / sigma_v)^2
    + integral s''(t)^2 dt / q`` over ``s`` on the grid (linear interpolation for the fixes,
    central differences for the speed): the MAP estimate of a constant-velocity Kalman model,
    i.e. its RTS-smoothed mean, solved as one sparse banded system. GPS speed is a magnitude:
    its sign is taken from a position-only fit where that moves faster than 0.5 m/s; slower
    epochs enter as an along-track speed of 0 with standard deviation ``hypot(sigma_v, speed)``.
    ``sigma_s`` and ``sigma_v`` are the residuals' robust standard deviations of a first fit.

    Axle delays, where given, tie the distance travelled in each delay to the wheelbase: GPS
    speed alone leaves the distance between the times the two axles pass one point uncertain by
    centimetres, which misaligns the two road estimates of identification. Where they are
    not (dropped as not significant, :func:`axle_delays`), the accelerometers' longitudinal
    axis carries the speed between the GPS fixes: the GPS speed's white error is then smoothed
    over seconds rather than fractions of one.
    """
    lat0, lon0 = bridge.start
    enu = geodetic_to_enu(gps.lat, gps.lon, lat0, lon0)[:, :2]
    axis = bridge.axis_enu()
    axis = axis / np.linalg.norm(axis)
    along = enu @ axis
    cross = axis[0] * enu[:, 1] - axis[1] * enu[:, 0]
    t = gps.t
    n = math.ceil((t[-1] - t[0]) / step - 1e-9) + 1
    n = max(n, 4)
    tg = t[0] + step * np.arange(n)
    tg[-1] = max(tg[-1], t[-1])
    sig_s, sig_v = 3.0, 0.3
    a_node, q = None, accel_psd
    if accel is not None:
        ta, aa = (np.asarray(x, dtype=float) for x in accel)
        inside = (tg >= ta[0]) & (tg <= ta[-1])
        a_node = np.where(inside, np.interp(tg, ta, aa), 0.0)
        # one density per node: the accelerometers' error inside, the plain prior outside
        q = np.where(inside, accel_error_psd, accel_psd)[1:-1]
    x = _solve_track(tg, step, t, along, None, np.full(t.size, 1 / sig_s), None, q, None, a_node)
    sigma_speed = None
    if gps.speed is not None:
        v_pos = np.interp(t, tg[1:-1], (x[2:] - x[:-2]) / (2 * step))
        sign = np.where(np.abs(v_pos) >= 0.5, np.sign(v_pos), 0.0)
        v_obs = sign * gps.speed
        for _ in range(2):
            sd = np.where(sign != 0, sig_v, np.hypot(sig_v, gps.speed))
            x = _solve_track(tg, step, t, along, v_obs, np.full(t.size, 1 / sig_s), 1 / sd, q, delays, a_node)
            res = along - np.interp(t, tg, x)
            vfit = np.interp(t, tg[1:-1], (x[2:] - x[:-2]) / (2 * step))
            sig_s = max(_robust_sigma(res), 0.05)
            moving = sign != 0
            sig_v = max(_robust_sigma((v_obs - vfit)[moving]) if moving.sum() > 5 else 0.1, 0.005)
        sigma_speed = sig_v
    else:
        for _ in range(2):
            res = along - np.interp(t, tg, x)
            sig_s = max(_robust_sigma(res), 0.05)
            x = _solve_track(tg, step, t, along, None, np.full(t.size, 1 / sig_s), None, q, delays, a_node)
    res = along - np.interp(t, tg, x)
    return TrackFit(tg, x, along, cross, res, _robust_sigma(res), sigma_speed)


def longitudinal_acceleration(
    t: np.ndarray,
    horizontal: np.ndarray,
    still: tuple[int, int],
    t_fix: np.ndarray,
    v_fix: np.ndarray,
    *,
    lowpass_hz: float = LONGITUDINAL_LOWPASS_HZ,
    min_speed: float = 0.5,
) -> tuple[np.ndarray, dict]:
    """The antenna's along-track acceleration from the accelerometers' levelled horizontal axes.

    Each sensor's two levelled horizontal components (its heading in the vehicle unknown) are
    low-passed (zero phase, ``lowpass_hz``) and projected onto their principal direction while
    moving (the longitudinal axis: on the straight approach to a bridge the vehicle's speed
    changes, not its heading), ``A_j(t)``, which is integrated from the middle of the
    stationary segment; the along-track velocity ``v_fix`` at the fix times is fitted as
    ``u_j integral A_j + b_j (t - t_mid) + c_j`` by least squares (``u_j`` the sign and a
    scale, ``b_j`` a constant bias the levelling leaves along the axis, as when the stationary
    segment runs into a gentle start). The acceleration is the mean over the sensors of
    ``u_j A_j(t) + b_j``.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Common clock, s (uniform).
    horizontal : ndarray, shape (n, 2 k)
        Levelled horizontal components of ``k`` sensors, m/s^2.
    still : (int, int)
        Stationary segment, half-open index range into ``t``.
    t_fix, v_fix : ndarray, shape (n_fix,)
        Fix times (s, on the clock of ``t``) and the signed along-track velocity there (m/s).
    lowpass_hz : float
    min_speed : float
        m/s: the fit needs motion; with fewer than 10 fixes inside the record faster than this
        the result is None.

    Returns
    -------
    a : ndarray, shape (n,) or None
        Along-track acceleration on ``t``, m/s^2.
    info : dict
        ``sensors`` (k), ``fit_rms_mps`` (the velocity fit's residual RMS, m/s), ``scale`` per
        sensor (``|u_j|``, about 1 for a sensor that reads specific force in m/s^2).
    """
    t = np.asarray(t, dtype=float)
    dt = float(t[1] - t[0])
    sos = scipy.signal.butter(4, lowpass_hz, fs=1.0 / dt, output="sos")
    a = scipy.signal.sosfiltfilt(sos, np.asarray(horizontal, dtype=float), axis=0)
    mid = (still[0] + still[1]) // 2
    t_fix, v_fix = np.asarray(t_fix, dtype=float), np.asarray(v_fix, dtype=float)
    use = (t_fix >= t[0]) & (t_fix <= t[-1]) & np.isfinite(v_fix)
    if np.count_nonzero(use & (np.abs(v_fix) >= min_speed)) < 10:
        return None, {"sensors": 0, "reason": "too few fixes in motion"}
    tf, y = t_fix[use], v_fix[use]
    moving = np.abs(np.interp(t, tf, y)) >= min_speed
    k = a.shape[1] // 2
    out = np.zeros(t.size)
    rms, scale = [], []
    for j in range(k):
        h = a[:, 2 * j : 2 * j + 2]
        _, vecs = np.linalg.eigh(h[moving].T @ h[moving])
        along = h @ vecs[:, -1]
        V = scipy.integrate.cumulative_trapezoid(along, dx=dt, initial=0.0)
        A = np.column_stack([np.interp(tf, t, V - V[mid]), tf - t[mid], np.ones(tf.size)])
        c_, *_ = np.linalg.lstsq(A, y, rcond=None)
        rms.append(float(np.sqrt(np.mean((y - A @ c_) ** 2))))
        scale.append(float(abs(c_[0])))
        out += c_[0] * along + c_[1]
    return out / k, {"sensors": k, "fit_rms_mps": rms, "scale": scale}


AXLE_DELAY_BAND = (20.0, 45.0)
"""Default band of :func:`axle_delays`, Hz: above the axle-hop resonances."""

AXLE_DELAY_FALSE_ALARM = 0.01
"""Default false-alarm level of a window's correlation peak (:func:`axle_delays`)."""

AXLE_DELAY_SURROGATES = 24
"""Circular shifts of the rear axle's signal that make the null distribution of a crossing's peaks."""

AXLE_DELAY_MIN_WINDOWS = 3
"""Least number of independent significant windows, with one lag, that a crossing's delays need."""


@dataclass(frozen=True)
class DelayTest:
    """The significance test of one crossing's axle delays (:func:`axle_delays`).

    Attributes
    ----------
    windows : int
        Windows correlated (moving, inside the record).
    significant : int
        Windows whose correlation peak is significant at ``false_alarm`` (and at least
        ``min_corr``).
    consistent : int
        Of those, windows whose lag agrees with the others' (the delays kept when ``kept``).
    independent : int
        Of those, windows at least a window length apart (what ``kept`` counts).
    false_alarm : float
        The false-alarm level of one window's peak.
    threshold : float
        Correlation a window's peak must exceed: the ``1 - false_alarm`` quantile of the peaks
        of the same correlation on the surrogates (the rear signal circularly shifted).
    corr_median : float
        Median peak correlation of the windows tried.
    psr_median : float
        Median peak-to-sidelobe ratio of the consistent windows (NaN if none).
    sigma_median : float
        Median standard error of the consistent windows' delays, in distance, m (NaN if none).
    kept : bool
        Whether this crossing's delays are used.
    reason : str
        Why they are not (empty when kept).
    t_span : tuple of float
        First and last time of the record tested, s.
    """

    windows: int
    significant: int
    consistent: int
    independent: int
    false_alarm: float
    threshold: float
    corr_median: float
    psr_median: float
    sigma_median: float
    kept: bool
    reason: str = ""
    t_span: tuple[float, float] = (float("nan"), float("nan"))

    def to_dict(self) -> dict:
        """JSON-able (NaN as None; ``t_span`` as a list)."""
        out: dict = {}
        for k, v in self.__dict__.items():
            if isinstance(v, tuple):
                v = [float(x) for x in v]
            out[k] = None if isinstance(v, float) and not math.isfinite(v) else v
        return out


@dataclass(frozen=True)
class AxleDelays:
    """Times for the rear axle to reach where the front axle was.

    Attributes
    ----------
    t : ndarray, shape (k,)
        Session time of the front axle's passage (window centre), s.
    tau : ndarray, shape (k,)
        Delay, s.
    distance : ndarray, shape (k,)
        Signed along-track distance the antenna covers in ``tau`` (``+-D``), m.
    sigma : ndarray, shape (k,)
        Standard deviation given to each observation, m.
    corr : ndarray, shape (k,)
        Peak normalised cross-correlation.
    p_value : ndarray, shape (k,)
        The peak's p-value against the surrogates' peaks (:func:`axle_delays`).
    psr : ndarray, shape (k,)
        Peak-to-sidelobe ratio: the peak over the largest correlation more than one period of
        the band's centre frequency away from it.
    tests : tuple of DelayTest
        One per crossing measured (also those whose delays were all dropped).
    """

    t: np.ndarray
    tau: np.ndarray
    distance: np.ndarray
    sigma: np.ndarray
    corr: np.ndarray
    p_value: np.ndarray
    psr: np.ndarray
    tests: tuple[DelayTest, ...] = ()

    _ARRAYS = ("t", "tau", "distance", "sigma", "corr", "p_value", "psr")

    @staticmethod
    def empty(tests: tuple[DelayTest, ...] = ()) -> AxleDelays:
        """No delays (with the tests that dropped them)."""
        e = np.zeros(0)
        return AxleDelays(e, e, e, e, e, e, e, tests)

    @staticmethod
    def concatenate(parts: list[AxleDelays]) -> AxleDelays:
        """One set from several."""
        if not parts:
            return AxleDelays.empty()
        arrays = (np.concatenate([getattr(p, k) for p in parts]) for k in AxleDelays._ARRAYS)
        return AxleDelays(*arrays, tests=tuple(x for p in parts for x in p.tests))


def _window_peaks(fp, rp, starts, nw, lo, hi):
    """Normalised correlation of ``fp[i0:i0+nw]`` with ``rp`` at lags ``lo..hi`` (samples) for
    every window start ``i0``: shape (n_windows, hi - lo + 1)."""
    out = np.empty((len(starts), hi - lo + 1))
    for m, i0 in enumerate(starts):
        seg = fp[i0 : i0 + nw]
        win = np.lib.stride_tricks.sliding_window_view(rp[i0 + lo : i0 + nw + hi], nw)
        den = np.linalg.norm(seg) * np.linalg.norm(win, axis=1)
        out[m] = (win @ seg) / np.maximum(den, 1e-300)
    return out


def axle_delays(
    t: np.ndarray,
    a_front: np.ndarray,
    a_rear: np.ndarray,
    speed: np.ndarray,
    wheelbase: float,
    *,
    direction: int = 1,
    window_s: float = 0.25,
    step_s: float = 0.1,
    band: tuple[float, float] = AXLE_DELAY_BAND,
    search: float = 0.15,
    min_corr: float = 0.6,
    sigma: float = 0.002,
    min_speed: float = 1.0,
    false_alarm: float | None = AXLE_DELAY_FALSE_ALARM,
    surrogates: int = AXLE_DELAY_SURROGATES,
    consistency: float = 0.02,
    min_windows: int = AXLE_DELAY_MIN_WINDOWS,
) -> AxleDelays:
    """Axle delays by windowed cross-correlation of the two axle accelerations, in distance.

    The rear axle rolls over the road the front axle rolled over ``tau = D / v`` earlier, so
    its acceleration is the front's, delayed (exactly so for equal axles on a rigid road;
    nearly so otherwise). When the vehicle brakes or accelerates, ``tau`` changes within a
    window and the rear's signal is the front's *warped* in time, not shifted. Both signals are
    therefore resampled (cubic spline) onto a uniform grid of the distance travelled,
    ``P(t) = integral |v| dt`` from ``speed``, where one road point is one grid point for both
    axles, and band-passed there (zero phase, the band in time at the median speed: filtered
    in time, a road wave would pass differently for axles that cross it at different speeds).
    The rear's signal is then the front's shifted by ``L = D + e(t_r) - e(t_f)`` (``e`` the
    error of ``P``); each window's peak lag (front window centred at ``t_f``) gives the rear's
    passage ``t_r = P^-1(P(t_f) + L)``, and ``tau = t_r - t_f`` is free of ``P``'s error
    where ``L`` is constant over the window. What is left is ``L``'s curvature over a window,
    about ``W^2 L'' / 24`` (``W`` the window in distance): short windows, and a second pass
    along the track fitted to the first delays (preprocessing makes three), keep it at a
    millimetre. (The correlation in time with a linear stretch ``v(t_f) / v(t_r)`` used
    before left the warp's curvature: over a smooth 20 % braking on a 20 m bridge its 1 s
    windows were off by up to 20-30 mm of travel, 12 mm RMS, on a road seen by rigid wheels.)

    The default band lies above the axle-hop resonances (5-13 Hz for cars and trucks): an
    axle's response lags the road by its group delay, largest near the hop, and at a speed
    change the two axles pass a point at different speeds, so that lag's distance
    ``v tau_g`` differs between them by ``(v_f - v_r) tau_g``. With the exact speed, in
    1-40 Hz this left 2-15 mm (20 % braking, the independent generator's van and stiff
    truck), in 20-45 Hz 0.3-1.4 mm.

    **Significance.** A road with little content in the band at the driving speed (a smooth
    surface, tyres that envelop the short waves) leaves noise in both signals, and the
    largest of a window's correlations over the search is then a random lag; tied to the
    track with a millimetre's standard deviation such a delay moves the track's speed by
    metres per second. So each window's peak is tested against the peaks of the *same*
    correlation on surrogates that share everything but the delay: the rear's band-passed
    signal circularly shifted by ``surrogates`` distances spread over the record (at least a
    window and the search away from the true lag), which keeps both signals' spectra, noise
    and nonstationarity and any line common to both axles (a tone gives a high peak at every
    shift, and is not taken for a delay). A window's p-value is the share of the surrogate
    windows' peaks at least as high as its own (pooled over the crossing's windows; with the
    default 24 shifts a crossing of 60 windows has 1,440); it is significant at
    ``false_alarm``. The delays of a crossing are then kept only where they tell one story:
    the significant windows whose lag lies within ``consistency`` (relative) of their median
    lag, at least ``min_windows`` of them a window length apart. Under the null (no delay in
    the data), about ``false_alarm`` of the windows pass, each with a lag uniform over the
    search: ``min_windows`` independent ones within the consistency band happen in well under
    one crossing in a thousand (``false_alarm = 0.01``, 24 independent windows). Each kept
    delay also states its peak-to-sidelobe ratio and its standard error (below).

    Parameters
    ----------
    t : ndarray, shape (m,)
        Uniform clock, s.
    a_front, a_rear : ndarray, shape (m,)
        Vertical accelerations of the front and rear axle, m/s^2.
    speed : ndarray, shape (m,)
        Approximate speed (GPS, or the track's), m/s: it sets the distance grid; the search is
        ``D (1 +- search)`` in distance.
    wheelbase : float
        m.
    direction : {1, -1}
        Sign of the antenna's along-track motion.
    window_s, step_s : float
        Correlation window (of the front axle's signal, the distance ``window_s`` times the
        median speed) and the step between the windows' centres, s.
    band : tuple of float
        Band, Hz at the median speed (its top is kept below 0.45 of the rate).
    search : float
        Relative half-width of the delay search.
    min_corr : float
        Windows whose peak normalised correlation is lower are dropped.
    sigma : float
        Least standard deviation of an observation, m. Each window's own is the lag's
        standard error from its correlation peak, ``sqrt((1 - rho) / (rho N beta^2))`` with
        ``rho`` the peak, ``beta^2`` its relative curvature and ``N = 2 B W`` the independent
        samples of the window (``B`` the band's width), times ``sqrt(window_s / step_s)`` for
        the overlap of the windows; the floor covers what that misses (the axles' dynamics
        and the speed's error, about a millimetre each).
    min_speed : float
        m/s; windows centred where the speed is lower are skipped.
    false_alarm : float or None
        False-alarm level of one window's peak; None keeps every window above ``min_corr``
        (no test: the behaviour before the test).
    surrogates : int
        Circular shifts of the rear signal that make the null distribution.
    consistency : float
        Relative half-width, about the significant windows' median lag, of the lags kept.
    min_windows : int
        Least number of consistent significant windows a window length apart.

    Returns
    -------
    AxleDelays
        Sub-sample delays (parabolic interpolation of the correlation peak), and the
        crossing's :class:`DelayTest` (in ``tests``; with ``false_alarm=None`` none).
    """
    t = np.asarray(t, dtype=float)
    dt = float(t[1] - t[0])
    fs = 1.0 / dt
    hi_hz = min(band[1], 0.45 * fs)
    lo_hz = min(band[0], 0.5 * hi_hz)
    v = np.abs(np.asarray(speed, dtype=float))
    moving = np.isfinite(v) & (v >= min_speed)
    nan = float("nan")
    span = (float(t[0]), float(t[-1]))

    def nothing(windows: int, reason: str, corr_median=nan, threshold=nan) -> AxleDelays:
        if false_alarm is None:
            return AxleDelays.empty()
        test = DelayTest(
            windows, 0, 0, 0, false_alarm, threshold, corr_median, nan, nan, False, reason, span
        )  # fmt: skip
        return AxleDelays.empty((test,))

    if not moving.any() or t.size < 16:
        return nothing(0, "the vehicle does not move in the record")
    # a wide zero-phase band in time first (drift and what lies far above the band) ...
    sos = scipy.signal.butter(4, [0.5 * lo_hz, min(2.0 * hi_hz, 0.45 * fs)], "bandpass", fs=fs, output="sos")
    f = scipy.signal.sosfiltfilt(sos, np.asarray(a_front, dtype=float))
    r = scipy.signal.sosfiltfilt(sos, np.asarray(a_rear, dtype=float))
    # distance travelled, kept strictly increasing where the vehicle (nearly) stands
    p_t = scipy.integrate.cumulative_trapezoid(
        np.maximum(np.where(np.isfinite(v), v, 0.0), 1e-3 * min_speed), t, initial=0.0
    )
    v_med = float(np.median(v[moving]))
    ds = v_med * dt
    p = np.arange(0.0, p_t[-1], ds)
    if p.size < 16:
        return nothing(0, "the record is too short")
    tp = np.interp(p, p_t, t)
    # ... then the band in distance (the band in time at the median speed), the same for both
    # axles: filtered in time, a road wave would pass differently for the two axles whenever
    # they cross it at different speeds
    sos = scipy.signal.butter(4, [lo_hz / v_med, hi_hz / v_med], "bandpass", fs=1.0 / ds, output="sos")
    fp = scipy.signal.sosfiltfilt(sos, make_interp_spline(t, f, k=3)(tp))
    rp = scipy.signal.sosfiltfilt(sos, make_interp_spline(t, r, k=3)(tp))
    nw = max(8, round(window_s * fs))
    lo = math.floor((1 - search) * wheelbase / ds)
    hi = math.ceil((1 + search) * wheelbase / ds)
    overlap = math.sqrt(max(1.0, window_s / step_s))  # overlapping windows share their noise
    starts, centres = [], []
    for c in range(0, t.size, max(1, round(step_s * fs))):
        if not moving[c]:
            continue
        i0 = round(p_t[c] / ds) - nw // 2
        if i0 < 0:
            continue
        if i0 + nw + hi + 1 > p.size:
            break
        starts.append(i0)
        centres.append(c)
    if not starts:
        return nothing(0, "no window fits in the record")
    cc_all = _window_peaks(fp, rp, starts, nw, lo, hi)
    kmax = np.argmax(cc_all, axis=1)
    peak = cc_all[np.arange(len(starts)), kmax]
    corr_median = float(np.median(peak))
    # sidelobes: more than one period of the band's centre frequency from the peak
    lobe = max(1, round(v_med / (0.5 * (lo_hz + hi_hz)) / ds))
    lags = np.arange(cc_all.shape[1])
    far = np.abs(lags[None, :] - kmax[:, None]) > lobe
    side = np.max(np.where(far, cc_all, -np.inf), axis=1)
    psr = np.where(side > 0, peak / np.where(side > 0, side, 1.0), np.inf)
    # the null: the same correlations with the rear signal circularly shifted
    threshold = nan
    p_val = np.zeros(len(starts))
    if false_alarm is not None:
        gap = nw + hi + lo
        room = p.size - 2 * gap
        if room < surrogates or surrogates < 1:
            return nothing(len(starts), "the record is too short for the significance test", corr_median)
        shifts = gap + np.round(np.linspace(0, room, surrogates, endpoint=False) + 0.5 * room / surrogates)
        null = np.concatenate(
            [_window_peaks(fp, np.roll(rp, int(k)), starts, nw, lo, hi).max(axis=1) for k in shifts]
        )
        null.sort()
        p_val = (1.0 + null.size - np.searchsorted(null, peak, side="left")) / (1.0 + null.size)
        threshold = float(np.quantile(null, 1.0 - false_alarm))
    ok = (peak >= min_corr) & (kmax > 0) & (kmax < cc_all.shape[1] - 1)
    if false_alarm is not None:
        ok &= p_val <= false_alarm
    n_sig = int(ok.sum())
    out_t, out_tau, out_c, out_s, out_p, out_r = [], [], [], [], [], []
    lag_m = []
    for m in np.flatnonzero(ok):
        cc, k, i0 = cc_all[m], int(kmax[m]), starts[m]
        y0, y1, y2 = cc[k - 1 : k + 2]
        d = y0 - 2 * y1 + y2
        frac = 0.5 * (y0 - y2) / d if d < 0 else 0.0
        p_front = (i0 + 0.5 * (nw - 1)) * ds
        lag = (lo + k + frac) * ds
        t_front, t_rear = np.interp([p_front, p_front + lag], p_t, t)
        out_t.append(t_front)
        out_tau.append(t_rear - t_front)
        out_c.append(cc[k])
        out_p.append(p_val[m])
        out_r.append(psr[m])
        lag_m.append(lag)
        # lag's standard error from the peak's sharpness and height (N independent samples)
        beta2 = -d / (y1 * ds**2) if d < 0 else np.inf
        n_eff = max(2.0 * (hi_hz - lo_hz) * window_s, 1.0)
        out_s.append(overlap * math.sqrt(max(1.0 - y1, 1e-12) / max(y1, 1e-12) / (n_eff * beta2)))
    n = len(out_t)
    windows = len(starts)
    if false_alarm is None:
        if n == 0:
            return AxleDelays.empty()
        keep = np.ones(n, dtype=bool)
    else:
        if n == 0:
            return nothing(windows, "no correlation peak is significant", corr_median, threshold)
        lag_a = np.asarray(lag_m)
        keep = np.abs(lag_a - np.median(lag_a)) <= consistency * wheelbase
        # independent: greedy, window centres at least a window apart
        indep, last = 0, -np.inf
        for tc in np.asarray(out_t)[keep]:
            if tc - last >= window_s:
                indep, last = indep + 1, tc
        sig = np.maximum(np.asarray(out_s), sigma)[keep]
        kept = indep >= min_windows
        reason = (
            ""
            if kept
            else f"{indep} independent significant window(s) with one lag, fewer than {min_windows}"
        )
        test = DelayTest(
            windows, n_sig, int(keep.sum()), indep, false_alarm, threshold, corr_median,
            float(np.median(np.asarray(out_r)[keep])) if keep.any() else nan,
            float(np.median(sig)) if sig.size else nan, kept, reason, span,
        )  # fmt: skip
        if not kept:
            return AxleDelays.empty((test,))
    sel = np.flatnonzero(keep)

    def arr(x):
        return np.asarray(x, dtype=float)[sel]

    return AxleDelays(
        arr(out_t),
        arr(out_tau),
        np.full(sel.size, direction * wheelbase),
        np.maximum(arr(out_s), sigma),
        arr(out_c),
        arr(out_p),
        arr(out_r),
        () if false_alarm is None else (test,),
    )


def axle_positions(
    s: np.ndarray, *, direction: int, length: float, gps_offset: float, wheelbase: float
) -> np.ndarray:
    """Front and rear axle positions from the antenna's along-track position.

    Parameters
    ----------
    s : ndarray, shape (n,)
        Antenna along-track position from the entrance, m.
    direction : {1, -1}
        Travel direction (-1: from the exit, so x runs from the exit).
    length, gps_offset, wheelbase : float
        m.

    Returns
    -------
    ndarray, shape (n, 2)
        ``x1, x2`` in m, from the bridge end the vehicle enters by.
    """
    xi = s if direction > 0 else length - s
    x1 = xi - gps_offset
    return np.column_stack([x1, x1 - wheelbase])


# ---------------------------------------------------------------------------------------------
# GPS latency from the accelerometers
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Latency:
    """The GPS receiver's latency measured against the accelerometers.

    Attributes
    ----------
    tau : float
        Latency, s: a fix stamped ``t`` describes the vehicle at ``t - tau``.
    sigma : float
        Its standard error, s (from the curvature of the misfit).
    fixes : int
        Fixes used.
    residual_rms : float
        RMS misfit at ``tau`` (m/s with a speed column, else m).
    """

    tau: float
    sigma: float
    fixes: int
    residual_rms: float


def gps_latency(
    t: np.ndarray,
    horizontal: np.ndarray,
    still: tuple[int, int],
    gps: GpsLog,
    along: np.ndarray,
    *,
    max_latency: float = 1.0,
    lowpass_hz: float = 1.0,
    min_speed: float = 0.5,
    drift: bool = True,
) -> Latency:
    """The delay of the GPS behind the accelerometers, from the speed changes.

    The horizontal specific force of each sensor, levelled at standstill, is low-passed and
    integrated from the stationary segment (where the vehicle is at rest) into a horizontal
    velocity ``V(t)`` (2 components in the sensor's unknown heading). The GPS speed (or, without
    a speed column, the along-track position against the integral of ``V``) is fitted as
    ``u . V(t_i - tau)`` per sensor (``u`` takes the heading, the sign and a scale; against
    positions plus a constant, the position at rest) for every ``tau`` on a 5 ms grid; the
    latency minimises the misfit summed over the sensors. It is
    identified by the speed changes (the run-up from standstill, braking); at constant speed
    it is confounded with an along-track position bias.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Common clock, s (uniform).
    horizontal : ndarray, shape (n, 2 k)
        Levelled horizontal components of ``k`` sensors, m/s^2 (zero mean at standstill).
    still : (int, int)
        Stationary segment, half-open index range into ``t``.
    gps : GpsLog
    along : ndarray, shape (n_fixes,)
        Along-track position of each fix, m.
    max_latency : float
        Search range ``[-max_latency / 4, max_latency]``, s.
    lowpass_hz : float
        Low-pass of the accelerations before integration, Hz.
    min_speed : float
        Speed fixes below this (m/s) are not used (the speed is a clipped magnitude there).
    drift : bool
        Fit, per sensor, the drift a constant horizontal bias of the levelled accelerations
        leaves in ``V`` (a ramp from the stationary segment's middle; in the position, its
        integral): such a bias, as left by a stationary segment that runs into the first
        seconds of a gentle start, otherwise lengthens the latency.

    Returns
    -------
    Latency
    """
    import scipy.integrate
    import scipy.signal

    t = np.asarray(t, dtype=float)
    dt = float(t[1] - t[0])
    sos = scipy.signal.butter(4, lowpass_hz, fs=1.0 / dt, output="sos")
    a = scipy.signal.sosfiltfilt(sos, np.asarray(horizontal, dtype=float), axis=0)
    V = scipy.integrate.cumulative_trapezoid(a, dx=dt, axis=0, initial=0.0)
    mid = (still[0] + still[1]) // 2
    V -= V[mid]
    if gps.speed is not None:
        obs, ref, use, extra = gps.speed, V, gps.speed >= min_speed, 0
    else:
        S = scipy.integrate.cumulative_trapezoid(V, dx=dt, axis=0, initial=0.0)
        obs, ref, use, extra = along, S - S[mid], np.ones(gps.t.size, dtype=bool), 1
    k = ref.shape[1] // 2
    taus = np.arange(-0.25 * max_latency, max_latency + 1e-9, 0.005)
    inside = (gps.t - taus[-1] >= t[0]) & (gps.t - taus[0] <= t[-1]) & use
    tg, y = gps.t[inside], obs[inside]
    if tg.size < 10:
        return Latency(0.0, float("inf"), int(tg.size), float("nan"))
    cost = np.empty(taus.size)
    for i, tau in enumerate(taus):
        r2 = 0.0
        for j in range(k):
            cols = [np.interp(tg - tau, t, ref[:, 2 * j + c]) for c in range(2)]
            if drift:  # the drift of a constant bias, from V = 0 at t[mid]
                span = tg - tau - t[mid]
                cols.append(span if extra == 0 else 0.5 * span**2)
            A = np.column_stack([*cols, np.ones((tg.size, extra))])
            c_, *_ = np.linalg.lstsq(A, y, rcond=None)
            r2 += float(np.sum((y - A @ c_) ** 2))
        cost[i] = r2 / k
    i = int(np.argmin(cost))
    tau, sigma = float(taus[i]), float("inf")
    if 0 < i < taus.size - 1:
        c0, c1, c2 = cost[i - 1], cost[i], cost[i + 1]
        curv = (c0 - 2 * c1 + c2) / 0.005**2
        if curv > 0:
            tau += 0.005 * 0.5 * (c0 - c2) / (c0 - 2 * c1 + c2)
            s2 = c1 / max(tg.size - 2 - extra - int(drift), 1)
            sigma = math.sqrt(2 * s2 / curv)
    return Latency(float(tau), sigma, int(tg.size), math.sqrt(float(cost[i]) / tg.size))


# ---------------------------------------------------------------------------------------------
# Positions that can drift within a run
# ---------------------------------------------------------------------------------------------

DRIFT_SCALE_SIGMA = 1.5e-3
"""The least prior sd of a free speed scale for positions that no axle delay registered
(:func:`drift_scale_sigma`): the RMS of the linear part of the position error about mid-span
(its slope) over the independent generator's 132 smooth-road sessions of the 30 m and 20 m
bridges at 7-10 m/s was 1.5e-3 (largest 5.7e-3), 1.13 times their ``run.json``'s
``speed_scale_sigma`` in RMS (median 1.4e-3)."""


DELAY_SCALE_SIGMA = 1e-3
"""The prior sd of a free speed scale for positions that axle delays registered
(:func:`drift_scale_sigma`). The delays tie the distance travelled to the wheelbase, but in the
delay band the two axles respond to the road with different phases (their masses, tyres and
dampers differ), so each delay's distance is off by a few millimetres the same way in every
window, and the positions are stretched: on the independent generator's short-wave roads the
13.7 t tyre-damped truck's 12 crossings of the 30 m bridge (7-10 m/s) were stretched by -3.9 to
-5.4e-4 (RMS 4.9e-4; 6-8 mm standard deviation within a run, 0.5-0.8 mm of it left about a
line), the stiff truck's by -1.5 to -2.1e-4 under braking. Twice the largest seen."""


def drift_scale_sigma(sidecar: dict | None) -> float | None:
    """The prior sd of a crossing's speed scale when its positions can drift within the run, else None.

    A preprocessed crossing's positions come from the GPS track (``run.json``'s
    ``positions_from``, :func:`vbisi.io.sessions.run_sidecar`). Where none of the crossing's
    axle delays was kept (``axle_delay_test`` refused them, or the test was not run) the
    positions between the fixes are the track's integral of its speed, which drifts through the
    run: on the independent generator's smooth-road sessions the position error's standard
    deviation within a run is 15-25 mm at a campaign's median. Where the delays were kept
    (``", axle delays"``) they register the axles to the road every window and what is left is
    mostly a stretch, from the axles' differing dynamics in the delay band
    (:data:`DELAY_SCALE_SIGMA`): 6-8 mm on short-wave roads, 2-3 mm on smooth ones. A per-run
    speed scale about mid-span (and a drift beside it) takes the linear part of either (a joint
    fit with a shared road: ``[joint] speed_scale = "auto"``): 57-71 % of the variance without
    delays (a quadratic would take 80-89 %), over 98 % with them.

    Parameters
    ----------
    sidecar : dict or None
        The crossing's ``run.json`` document (None: none, e.g. a simulated run).

    Returns
    -------
    float or None
        With axle delays :data:`DELAY_SCALE_SIGMA`; without, the larger of the sidecar's
        ``speed_scale_sigma`` (the mean speed's standard error) and :data:`DRIFT_SCALE_SIGMA`;
        None where the positions are not GPS positions.
    """
    if not isinstance(sidecar, dict):
        return None
    source = sidecar.get("positions_from")
    if not isinstance(source, str) or not source.startswith("GPS"):
        return None
    if "axle delays" in source:
        return DELAY_SCALE_SIGMA
    stated = sidecar.get("speed_scale_sigma")
    ok = isinstance(stated, (int, float)) and not isinstance(stated, bool)
    ok = ok and math.isfinite(stated) and stated > 0
    return max(float(stated), DRIFT_SCALE_SIGMA) if ok else DRIFT_SCALE_SIGMA
