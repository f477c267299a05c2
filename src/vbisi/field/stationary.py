"""Stationary segment detection and sensor tilt (the rotation that maps the mean specific force
to the vertical).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from vbisi.errors import InputError
from vbisi.field.clock import mask_runs, rolling_std

# ---------------------------------------------------------------------------------------------
# Stationary segment and tilt
# ---------------------------------------------------------------------------------------------


def detect_stationary(
    t: np.ndarray,
    norms: np.ndarray,
    speed: np.ndarray | None = None,
    *,
    window_s: float = 1.0,
    min_duration_s: float = 2.0,
    max_speed: float = 0.3,
    max_std: float = 0.5,
    factor: float = 3.0,
) -> tuple[int, int]:
    """The longest stretch where the vehicle stands still.

    Parameters
    ----------
    t : ndarray, shape (m,)
        Common clock, s (uniform).
    norms : ndarray, shape (m, n_sensors)
        ``|a|`` of each sensor, m/s^2.
    speed : ndarray, shape (m,), optional
        Smoothed GPS speed, m/s, averaged over the window (NaN where unknown: there only the
        accelerations decide).
    window_s : float
        Rolling window of the standard deviation, s.
    min_duration_s : float
        Shortest acceptable segment, s.
    max_speed : float
        m/s.
    max_std : float
        Absolute cap on the rolling standard deviation of ``|a|``, m/s^2.
    factor : float
        A sensor is quiet below ``factor`` times its quietest level (its 2nd percentile).

    Returns
    -------
    (i0, i1) : tuple of int
        Half-open index range into ``t``.

    Raises
    ------
    InputError
        If no such stretch exists.
    """
    t = np.asarray(t, dtype=float)
    norms = np.atleast_2d(np.asarray(norms, dtype=float).T).T
    dt = float(t[1] - t[0])
    n = max(3, round(window_s / dt))
    quiet = np.ones(t.size, dtype=bool)
    for j in range(norms.shape[1]):
        s = rolling_std(norms[:, j], n)
        level = float(np.percentile(s, 2.0))
        quiet &= s <= min(max(factor * level, 0.005), max_std)
    if speed is not None:
        sp = np.asarray(speed, dtype=float)
        unknown = ~np.isfinite(sp)
        c = np.concatenate([[0.0], np.cumsum(np.where(unknown, 0.0, sp))])
        i = np.arange(sp.size)
        lo = np.clip(i - n // 2, 0, sp.size)
        hi = np.clip(lo + n, 0, sp.size)
        mean = (c[hi] - c[lo]) / np.maximum(hi - lo, 1)
        quiet &= unknown | (np.abs(mean) <= max_speed)
    best = (0, 0)
    for a, b in mask_runs(quiet):
        a2, b2 = a + n // 2, b - n // 2  # keep clear of the window's reach
        if b2 - a2 > best[1] - best[0]:
            best = (a2, b2)
    if (best[1] - best[0]) * dt < min_duration_s:
        raise InputError(
            f"no stationary segment found: the vehicle never stands still for {min_duration_s:g} s "
            "with low vibration and GPS speed (give [preprocess] stationary = [t0, t1])",
            field="preprocess.stationary",
        )
    return best


def tilt_rotation(f_mean: np.ndarray) -> Rotation:
    """The minimal rotation mapping a sensor's mean specific force at rest to the vertical.

    Parameters
    ----------
    f_mean : ndarray, shape (3,)
        Mean specific force in the sensor's axes while standing still, m/s^2.

    Returns
    -------
    scipy.spatial.transform.Rotation
        Sensor -> level axes: ``R.apply(f_mean)`` is ``(0, 0, |f_mean|)``. The heading about
        the vertical is not observable from gravity and left as the sensor's.

    Examples
    --------
    >>> r = tilt_rotation(np.array([0.0, np.sin(0.05), np.cos(0.05)]) * 9.81)
    >>> (np.round(r.apply([0.0, np.sin(0.05), np.cos(0.05)]), 12) + 0.0).tolist()
    [0.0, 0.0, 1.0]
    """
    f = np.asarray(f_mean, dtype=float)
    rot, _ = Rotation.align_vectors(np.array([[0.0, 0.0, 1.0]]), f[None, :] / np.linalg.norm(f))
    return rot


def tilt_angles(f_mean: np.ndarray) -> dict[str, float]:
    """Tilt of a sensor from its mean specific force at rest, degrees.

    Returns
    -------
    dict
        ``tilt_deg`` (angle between the sensor's z axis and the vertical), ``roll_deg``
        (about the sensor's x axis), ``pitch_deg`` (about its y axis).
    """
    fx, fy, fz = (float(v) for v in f_mean)
    g = math.sqrt(fx * fx + fy * fy + fz * fz)
    return {
        "tilt_deg": math.degrees(math.acos(max(-1.0, min(1.0, fz / g)))),
        "roll_deg": math.degrees(math.atan2(fy, fz)),
        "pitch_deg": math.degrees(math.atan2(-fx, math.hypot(fy, fz))),
    }
