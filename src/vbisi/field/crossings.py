"""Crossings of the bridge and the preprocessing pipeline (raw session -> runs)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy.signal
import scipy.sparse
import scipy.sparse.linalg

from vbisi.base.spectra import white_noise_rms
from vbisi.errors import InputError
from vbisi.field.clock import common_clock, mask_runs, resample
from vbisi.field.engine_lines import fit_lines
from vbisi.field.logs import (
    GPS_RATE_HZ,
    MIN_BRIDGE_RATE_HZ,
    MIN_SENSOR_RATE_HZ,
    ROLES,
    PreprocessOptions,
    RawSession,
    check_rate,
)
from vbisi.field.stationary import detect_stationary, tilt_angles, tilt_rotation
from vbisi.field.track import (
    AXLE_DELAY_BAND,
    AxleDelays,
    TrackFit,
    axle_delays,
    axle_positions,
    fit_track,
    gps_latency,
    longitudinal_acceleration,
)
from vbisi.model.params import CHANNELS

AXLE_DELAY_PASSES = 3
"""Times the axle delays are measured, each along the track fitted to the previous ones."""

# ---------------------------------------------------------------------------------------------
# Crossings
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CrossingWindow:
    """Where one crossing lies on the common clock.

    Attributes
    ----------
    i0, i1 : int
        Half-open cut ``[i0, i1)``.
    i_enter : int
        First sample with the front axle on the bridge.
    i_exit : int
        First sample with the rear axle past the exit.
    direction : int
        +1 entrance -> exit, -1 exit -> entrance.
    """

    i0: int
    i1: int
    i_enter: int
    i_exit: int
    direction: int


def detect_crossings(
    s: np.ndarray,
    v: np.ndarray,
    *,
    length: float,
    wheelbase: float,
    gps_offset: float = 0.0,
    lead: float = 10.0,
    min_speed: float = 1.0,
) -> list[CrossingWindow]:
    """Complete crossings in a smoothed track.

    Parameters
    ----------
    s, v : ndarray, shape (m,)
        Antenna along-track position (m) and velocity (m/s) on the common clock (NaN where
        the GPS does not cover).
    length, wheelbase, gps_offset, lead : float
        m.
    min_speed : float
        m/s.

    Returns
    -------
    list of CrossingWindow
        In time order.
    """
    out = []
    for d in (1, -1):
        x = axle_positions(s, direction=d, length=length, gps_offset=gps_offset, wheelbase=wheelbase)
        moving = np.nan_to_num(d * v, nan=0.0) > min_speed
        for a, b in mask_runs(moving):
            x1, x2 = x[a:b, 0], x[a:b, 1]
            if not (x1[0] < 0 and x2[-1] >= length):
                continue
            i_enter = a + int(np.argmax(x1 >= 0))
            i_exit = a + int(np.argmax(x2 >= length))
            i0 = a + int(np.argmax(x1 >= -lead)) if x1[0] < -lead else a
            i1 = a + int(np.argmax(x2 > length + lead)) if x2[-1] > length + lead else b
            out.append(CrossingWindow(i0, i1, i_enter, i_exit, d))
    return sorted(out, key=lambda w: w.i0)


# ---------------------------------------------------------------------------------------------
# Preprocessing
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FieldRun:
    """One crossing, preprocessed: the columns of a run.csv.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time from the start of the cut, s (uniform at the common rate).
    x : ndarray, shape (n, 2)
        Front and rear axle positions, m (bridge entrance of this direction at 0).
    acc : ndarray, shape (n, 4)
        Vertical accelerations ``acc_s1, acc_s2, acc_u1, acc_u2``, m/s^2, gravity removed.
    speed : ndarray, shape (n,)
        Smoothed speed, m/s.
    t_start : float
        Session time of ``t = 0``, s.
    t_enter, t_exit : float
        Session times of the front axle entering and the rear axle leaving, s.
    direction : int
        +1 entrance -> exit, -1 exit -> entrance.
    cross_track_rms : float
        RMS cross-track offset of the fixes in the cut, m.
    gps_fixes : int
        GPS fixes in the cut.
    checks : dict
        How its positions were measured and how far to trust them (:func:`position_checks`):
        ``positions_from`` and ``axle_delay_test``.
    """

    t: np.ndarray
    x: np.ndarray
    acc: np.ndarray
    speed: np.ndarray
    t_start: float
    t_enter: float
    t_exit: float
    direction: int
    cross_track_rms: float
    gps_fixes: int = 0
    checks: dict[str, Any] = field(default_factory=dict)

    def columns(self) -> dict[str, np.ndarray]:
        """The run.csv columns (docs/interface.md, without truth), plus ``speed``."""
        cols = {"t": self.t, "x1": self.x[:, 0], "x2": self.x[:, 1]}
        cols.update({name: self.acc[:, i] for i, name in enumerate(CHANNELS)})
        cols["speed"] = self.speed
        return cols

    def summary(self) -> dict[str, Any]:
        """What summary.json says about this crossing."""
        return {
            "direction": "entrance->exit" if self.direction > 0 else "exit->entrance",
            "t_start": self.t_start,
            "t_end": self.t_start + float(self.t[-1]),
            "t_enter": self.t_enter,
            "t_exit": self.t_exit,
            "duration_s": float(self.t[-1]),
            "samples": int(self.t.size),
            "x1_range": [float(self.x[0, 0]), float(self.x[-1, 0])],
            "x2_range": [float(self.x[0, 1]), float(self.x[-1, 1])],
            "speed_mean": float(np.mean(self.speed)),
            "speed_min": float(np.min(self.speed)),
            "speed_max": float(np.max(self.speed)),
            "cross_track_rms_m": self.cross_track_rms,
            **self.checks,
        }


@dataclass(frozen=True)
class PreprocessResult:
    """Outcome of :func:`preprocess`.

    Attributes
    ----------
    runs : list of FieldRun
    stationary : tuple of float
        Session times of the stationary segment used, s.
    stationary_detected : bool
    sensors : dict
        Role -> rate (Hz), samples, span, tilt angles, measured gravity (m/s^2), rotation
        vector (deg).
    gps : dict
        Fixes, rate, speed given, fit residuals.
    track : TrackFit
    t_clock : tuple of float
        First and last time of the common clock, s.
    rate : float
        Hz.
    engine_lines : list of dict
        The lines measured at standstill and subtracted: ``hz``, ``hz_sigma`` (its standard
        error), ``amplitude`` per role (vertical, m/s^2).
    """

    runs: list[FieldRun]
    stationary: tuple[float, float]
    stationary_detected: bool
    sensors: dict[str, dict[str, Any]]
    gps: dict[str, Any]
    track: TrackFit
    t_clock: tuple[float, float]
    rate: float
    engine_lines: list[dict[str, Any]] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """The summary.json document (without file names)."""
        return {
            "rate_hz": self.rate,
            "clock": list(self.t_clock),
            "stationary": {"t": list(self.stationary), "detected": self.stationary_detected},
            "sensors": self.sensors,
            "engine_lines": self.engine_lines,
            "gps": self.gps,
            "crossings": [run.summary() for run in self.runs],
        }


def _never_reaches(track: TrackFit, length: float, source: str | None) -> InputError:
    a, c = track.along, track.cross
    near = (a >= -length) & (a <= 2 * length)
    lo, hi = float(a.min()), float(a.max())
    if hi < 0 or lo > length or not near.any():
        gap = -hi if hi < 0 else lo - length
        return InputError(
            f"the GPS track never reaches the bridge: along the bridge axis it covers "
            f"{lo:.1f}..{hi:.1f} m (bridge 0..{length:g} m), {gap:.1f} m short",
            source=source,
            field="lat",
        )
    off = float(np.median(np.abs(c[near])))
    if off > 25.0:
        return InputError(
            f"the GPS track never reaches the bridge: it passes {off:.0f} m beside it",
            source=source,
            field="lat",
        )
    return InputError(
        "no complete crossing: the vehicle never drives over the whole bridge without "
        "stopping (front axle before the entrance to rear axle past the exit)",
        source=source,
        field="speed",
    )


def sensor_noise(
    t: np.ndarray, acc: np.ndarray, rot, segment: tuple[float, float], rate: float
) -> float | None:
    """White-noise level of a sensor's vertical channel at its own rate, m/s^2 (None if too short).

    Read in the stationary segment from the sensor's own samples (before any resampling):
    the vertical component (``rot``, the tilt correction), the median of its Welch PSD over
    10-90 % of the sensor's Nyquist frequency (a narrow engine line does not move a median),
    as ``sqrt(PSD rate / 2)``: the standard deviation of white noise with that PSD at ``rate``.
    """
    sel = (t >= segment[0]) & (t <= segment[1])
    if sel.sum() < 64:
        return None
    z = rot.apply(np.asarray(acc, dtype=float)[sel])[:, 2]
    f, P = scipy.signal.welch(z, fs=rate, nperseg=min(256, z.size), detrend="linear")
    band = (f >= 0.1 * rate / 2) & (f <= 0.9 * rate / 2)
    if band.sum() < 2:  # pragma: no cover - nperseg >= 64 gives >= 26 lines
        return None
    return white_noise_rms(P[band], rate)


def check_session_rates(session: RawSession) -> None:
    """Refuse, before any work, a session whose clocks cannot be a vehicle on a bridge.

    Every accelerometer at least :data:`~vbisi.field.logs.MIN_SENSOR_RATE_HZ`, the bridge's at
    least :data:`~vbisi.field.logs.MIN_BRIDGE_RATE_HZ`, the GPS within
    :data:`~vbisi.field.logs.GPS_RATE_HZ` (checked in :func:`_common_record`, after the GPS
    clock is checked against the sensors'); a time column in milliseconds or microseconds is
    named as such (:func:`~vbisi.field.logs.check_rate`).
    """
    for role in ROLES:
        log = session.sensors[role]
        check_rate(log.t, MIN_SENSOR_RATE_HZ, what="vehicle accelerometer", source=log.source or None)
    if session.bridge_acc is not None:
        b = session.bridge_acc
        check_rate(b.t, MIN_BRIDGE_RATE_HZ, what="bridge accelerometer", source=b.source or None)


def preprocess(session: RawSession, options: PreprocessOptions | None = None) -> PreprocessResult:
    """Turn a raw session into runs (see the module notes for every step).

    Parameters
    ----------
    session : RawSession
    options : PreprocessOptions, optional
        Default: ``session.options``.

    Returns
    -------
    PreprocessResult

    Raises
    ------
    InputError
        Sensors that do not overlap, a sensor that does not read about ``g`` at rest, no
        stationary segment, a GPS track that never reaches the bridge, no complete crossing.
    """
    opts = session.options if options is None else options
    src = session.source or None
    logs = [session.sensors[r] for r in ROLES]
    check_session_rates(session)
    t, acc = _common_record(session, logs, opts)
    track = fit_track(session.gps, session.bridge, accel_psd=opts.accel_psd)
    s, v = track.position_at(t), track.speed_at(t)
    i0, i1, detected = _stationary_segment(t, acc, v, opts, src)
    vertical, level_still, horizontal, sensors = _level_sensors(t, acc, logs, (i0, i1), opts)
    lines_doc = (
        _remove_engine_lines(t, vertical, level_still, logs, (i0, i1), opts) if opts.engine_lines else []
    )
    # the GPS receiver's latency, measured against the accelerometers (or given), is taken
    # out of the fixes' time stamps
    latency = _latency(t, horizontal, (i0, i1), session.gps, track, opts)
    gps_used = session.gps
    if latency["s"] != 0.0:
        gps_used = replace(session.gps, t=session.gps.t - latency["s"])
        track = fit_track(gps_used, session.bridge, accel_psd=opts.accel_psd)
    # the accelerometers' longitudinal axis carries the speed between the fixes
    accel, longitudinal = None, {"used": False}
    if opts.longitudinal:
        a_long, info = longitudinal_acceleration(
            t, np.concatenate(horizontal, axis=1), (i0, i1), gps_used.t, track.speed_at(gps_used.t)
        )
        longitudinal = {"used": a_long is not None, **info}
        if a_long is not None:
            accel = (t, a_long)
            track = fit_track(gps_used, session.bridge, accel_psd=opts.accel_psd, accel=accel)
    del horizontal
    s, v = track.position_at(t), track.speed_at(t)
    for f0 in opts.notch_hz:
        b, a = scipy.signal.iirnotch(f0, 30.0, fs=opts.rate)
        vertical = scipy.signal.filtfilt(b, a, vertical, axis=0)
    veh, br = session.vehicle, session.bridge

    def crossing_windows(s, v):
        return detect_crossings(
            s, v, length=br.length, wheelbase=veh.D, gps_offset=veh.gps_offset, lead=opts.lead,
            min_speed=opts.min_speed,
        )  # fmt: skip

    windows = crossing_windows(s, v)
    if not windows:
        from vbisi.field.no_crossing import explain_no_crossing

        raise explain_no_crossing(
            _never_reaches(track, br.length, session.gps.source or None), t, s, v,
            gps_span=(float(session.gps.t[0]), float(session.gps.t[-1])), length=br.length, wheelbase=veh.D,
            gps_offset=veh.gps_offset, min_speed=opts.min_speed, sensors_source=src,
        )  # fmt: skip
    delays = AxleDelays.empty()
    if opts.axle_delay:
        # The delays are measured along the distance the current track covers; its speed error
        # warps the two axles' signals against each other within a window, so the track fitted
        # to them gives better delays: measured again on it (AXLE_DELAY_PASSES in all).
        band = _axle_delay_band(logs)
        for _ in range(AXLE_DELAY_PASSES):
            found = AxleDelays.concatenate(
                [
                    axle_delays(
                        t[w.i0 : w.i1],
                        vertical[w.i0 : w.i1, 2],
                        vertical[w.i0 : w.i1, 3],
                        v[w.i0 : w.i1],
                        veh.D,
                        direction=w.direction,
                        band=band,
                        min_speed=opts.min_speed,
                    )
                    for w in windows
                ]
            )
            if found.t.size < 3:
                if not delays.t.size:  # the first pass: why there are none
                    delays = found
                break
            delays = found
            track = fit_track(gps_used, br, accel_psd=opts.accel_psd, delays=delays, accel=accel)
            s, v = track.position_at(t), track.speed_at(t)
            windows = crossing_windows(s, v)
    runs = []
    for w in windows:
        checks = position_checks(w, t, delays, opts, accel is not None)
        runs.append(_cut_run(w, t, s, v, vertical, gps_used, track, session, opts, checks))
    return PreprocessResult(
        runs=runs,
        stationary=(float(t[i0]), float(t[i1 - 1])),
        stationary_detected=detected,
        sensors=sensors,
        gps={**_gps_summary(session, track, delays, latency), "longitudinal": longitudinal},
        engine_lines=lines_doc,
        track=track,
        t_clock=(float(t[0]), float(t[-1])),
        rate=opts.rate,
    )


# ---------------------------------------------------------------------------------------------
# The steps of preprocess
# ---------------------------------------------------------------------------------------------


def _common_record(
    session: RawSession, logs, opts: PreprocessOptions
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Step 1: the common clock, checked against the GPS fixes, and every sensor resampled on it."""
    src = session.source or None
    try:
        t = common_clock(logs, opts.rate)
    except InputError as exc:
        raise InputError(exc.reason, source=src, field="sensors") from None
    gps_t = np.asarray(session.gps.t, dtype=float)
    if np.count_nonzero((gps_t >= t[0]) & (gps_t <= t[-1])) < 2:
        raise InputError(
            f"the GPS fixes ({gps_t[0]:.3f}..{gps_t[-1]:.3f} s) do not overlap the accelerometers' "
            f"common record ({t[0]:.3f}..{t[-1]:.3f} s): every file must be on one clock, in seconds "
            "(are the times in ms, or on another clock?)",
            source=session.gps.source or src,
            field="t",
        )
    check_rate(gps_t, *GPS_RATE_HZ, what="GPS", source=session.gps.source or None)
    acc = {
        r: resample(log.t, log.acc, t, rate=opts.rate, lowpass_hz=opts.lowpass_hz)
        for r, log in zip(ROLES, logs, strict=True)
    }
    return t, acc


def _stationary_segment(t, acc, v, opts: PreprocessOptions, src) -> tuple[int, int, bool]:
    """Step 4: the stationary segment ``[i0, i1)`` on the common clock, detected or given (checked)."""
    if opts.stationary is None:
        norms = np.column_stack([np.linalg.norm(acc[r], axis=1) for r in ROLES])
        try:
            i0, i1 = detect_stationary(t, norms, v)
        except InputError as exc:
            raise InputError(exc.reason, source=src, field=exc.field) from None
        return i0, i1, True
    a, b = opts.stationary
    i0, i1 = int(np.searchsorted(t, a)), int(np.searchsorted(t, b, side="right"))
    if i1 - i0 < 10:
        raise InputError(
            f"[{a:g}, {b:g}] s lies outside the sensors' common record ({t[0]:.3f}..{t[-1]:.3f} s)",
            source=src,
            field="preprocess.stationary",
        )
    still = np.abs(v[i0:i1])
    if np.median(still) > opts.min_speed:  # levelling on a moving truck takes its braking for tilt
        raise InputError(
            f"the vehicle is moving over [{a:g}, {b:g}] s (GPS speed {still.min():.1f}.."
            f"{still.max():.1f} m/s, median {np.median(still):.1f}): give a segment where it "
            "stands still, or leave stationary out to detect one",
            source=src,
            field="preprocess.stationary",
        )
    return i0, i1, False


def _level_sensors(t, acc, logs, segment: tuple[int, int], opts: PreprocessOptions):
    """Step 5: each sensor levelled in the stationary segment, gravity removed.

    Returns the vertical accelerations ``(n, 4)``, each sensor's levelled samples in the segment
    and its levelled horizontal components (lists in :data:`ROLES` order), and the sensors'
    summary.
    """
    i0, i1 = segment
    vertical = np.empty((t.size, 4))
    level_still, horizontal = [], []
    sensors: dict[str, dict[str, Any]] = {}
    for j, (r, log) in enumerate(zip(ROLES, logs, strict=True)):
        f_mean = acc[r][i0:i1].mean(axis=0)
        g_read = float(np.linalg.norm(f_mean))
        if not 0.8 * opts.gravity <= g_read <= 1.2 * opts.gravity:
            hint = " (are the values in g rather than m/s^2?)" if 0.8 <= g_read <= 1.2 else ""
            raise InputError(
                f"reads |a| = {g_read:.4g} m/s^2 while standing still "
                f"(t = {t[i0]:.2f}..{t[i1 - 1]:.2f} s), expected about g = {opts.gravity:g}{hint}",
                source=log.source or None,
                field="az",
            )
        rot = tilt_rotation(f_mean)
        level = rot.apply(acc[r])
        vertical[:, j] = level[:, 2] - g_read
        level_still.append(level[i0:i1])
        horizontal.append(level[:, :2])
        sensors[r] = {
            "file": log.source,
            "rate_hz": log.rate,
            "samples": int(log.t.size),
            "t_first": float(log.t[0]),
            "t_last": float(log.t[-1]),
            "gravity_read": g_read,
            **tilt_angles(f_mean),
            "rotation_vector_deg": np.degrees(rot.as_rotvec()).tolist(),
            "noise_rms": sensor_noise(log.t, log.acc, rot, (float(t[i0]), float(t[i1 - 1])), log.rate),
        }
    return vertical, level_still, horizontal, sensors


def _remove_engine_lines(
    t, vertical, level_still, logs, segment: tuple[int, int], opts
) -> list[dict[str, Any]]:
    """Step 5: the lines common to every sensor's three axes while standing still (engine
    idling), searched inside every sensor's own band, extrapolated and subtracted from
    ``vertical`` (in place); their summary.
    """
    i0, i1 = segment
    top = min(0.35 * min(log.rate for log in logs), 0.45 * opts.rate)
    # (on the whole segment: lines closer than a bin, as an engine line next to the axle
    # hop, need its length; trimming the segment's end where a gentle start already
    # excites the axle hop cost more than it gained on the independent generator)
    lines = fit_lines(t[i0:i1], np.concatenate(level_still, axis=1), band=(1.0, top))
    if not lines.hz.size:
        return []
    vertical -= lines.evaluate(t)[:, 2::3]
    amp = lines.amplitude()[:, 2::3]
    return [
        {
            "hz": float(lines.hz[k]),
            "hz_sigma": float(lines.hz_sigma[k]),
            "amplitude": dict(zip(ROLES, amp[k].tolist(), strict=True)),
        }
        for k in range(lines.hz.size)
    ]


def _latency(t, horizontal, segment: tuple[int, int], gps, track: TrackFit, opts) -> dict[str, Any]:
    """Step 5: the GPS receiver's latency, given or measured (taken out only where the data tell
    it from zero, 2 standard errors: ``z``, the measured value over its standard error, > 2);
    ``s`` is what to take out of the fixes' times.
    """
    if opts.gps_latency is not None:
        return {"s": float(opts.gps_latency), "estimated": False}
    lat = gps_latency(t, np.concatenate(horizontal, axis=1), segment, gps, track.along)
    if not math.isfinite(lat.sigma):
        return {"s": 0.0, "estimated": False}
    applied = bool(abs(lat.tau) > 2.0 * lat.sigma)
    return {
        "s": float(lat.tau) if applied else 0.0,
        "measured_s": float(lat.tau),
        "sigma_s": lat.sigma,
        "estimated": True,
        "applied": applied,
        "z": float(abs(lat.tau) / lat.sigma) if lat.sigma > 0 else None,
        "fixes": lat.fixes,
    }


def _axle_delay_band(logs) -> tuple[float, float]:
    """Step 6: the band above the axle hop, below what the axle sensors record, Hz."""
    top = min(AXLE_DELAY_BAND[1], 0.4 * min(log.rate for log in logs[2:]))
    return (min(AXLE_DELAY_BAND[0], 0.5 * top), top)


def position_checks(
    w: CrossingWindow, t: np.ndarray, delays: AxleDelays, opts, longitudinal: bool = False
) -> dict[str, Any]:
    """What a crossing's positions come from, and the significance test of its axle delays.

    Returns ``positions_from`` (``"GPS"``, followed by ``", longitudinal axis"`` where the
    accelerometers' longitudinal axis carried the track's speed (``longitudinal``) and by
    ``", axle delays"`` where the crossing's delays passed their test) and ``axle_delay_test``
    (:meth:`DelayTest.to_dict`, with ``delays``: the observations kept in the crossing; None
    with ``axle_delay = false``).
    """
    source = "GPS, longitudinal axis" if longitudinal else "GPS"
    if not opts.axle_delay:
        return {"positions_from": source, "axle_delay_test": None}
    te = float(t[w.i_enter])
    test = next((x for x in delays.tests if x.t_span[0] <= te <= x.t_span[1]), None)
    inside = (delays.t >= t[w.i0]) & (delays.t <= t[w.i1 - 1])
    n = int(inside.sum())
    doc = {"delays": n} if test is None else {**test.to_dict(), "delays": n}
    doc.pop("t_span", None)
    return {"positions_from": f"{source}, axle delays" if n else source, "axle_delay_test": doc}


def _cut_run(
    w: CrossingWindow, t, s, v, vertical, gps_used, track: TrackFit, session: RawSession, opts, checks
) -> FieldRun:
    """Step 7: one crossing's run: axle positions from the antenna, the vertical accelerations."""
    veh, br = session.vehicle, session.bridge
    sl = slice(w.i0, w.i1)
    x = axle_positions(
        s[sl],
        direction=w.direction,
        length=br.length,
        gps_offset=veh.gps_offset,
        wheelbase=veh.D,
    )
    a = vertical[sl].copy()
    if opts.demean:
        a -= a.mean(axis=0)
    in_cut = (gps_used.t >= t[w.i0]) & (gps_used.t <= t[w.i1 - 1])
    cross = track.cross[in_cut]
    return FieldRun(
        t=t[sl] - t[w.i0],
        x=x,
        acc=a,
        speed=np.abs(v[sl]),
        t_start=float(t[w.i0]),
        t_enter=float(t[w.i_enter]),
        t_exit=float(t[w.i_exit]),
        direction=w.direction,
        cross_track_rms=float(np.sqrt(np.mean(cross**2))) if cross.size else float("nan"),
        gps_fixes=int(in_cut.sum()),
        checks=checks,
    )


def _gps_summary(
    session: RawSession, track: TrackFit, delays: AxleDelays, latency: dict[str, Any]
) -> dict[str, Any]:
    """The GPS part of the preprocessing summary (the fit, the axle delays, the latency)."""
    gps, br = session.gps, session.bridge
    gps_doc = {
        "file": gps.source,
        "fixes": int(gps.t.size),
        "rate_hz": gps.rate,
        "speed_given": gps.speed is not None,
        "fit_residual_rms_m": float(np.sqrt(np.mean(track.residual**2))),
        "sigma_position_m": track.sigma_position,
        "sigma_speed_mps": track.sigma_speed,
        "cross_track_rms_m": float(np.sqrt(np.mean(track.cross**2))),
        "bridge_chord_m": br.chord,
        "axle_delays": int(delays.t.size),
        "latency": latency,
    }
    if delays.t.size:
        miss = track.position_at(delays.t + delays.tau) - track.position_at(delays.t)
        gps_doc["axle_delay_residual_rms_m"] = float(np.sqrt(np.nanmean((miss - delays.distance) ** 2)))
        gps_doc["axle_delay_correlation_median"] = float(np.median(delays.corr))
    if delays.tests:
        gps_doc["axle_delay_tests"] = [x.to_dict() for x in delays.tests]
    return gps_doc
