"""Why a session that reaches the bridge has no complete crossing: the message of the stop.

A complete crossing (:func:`vbisi.field.detect_crossings`) is one stretch of continuous motion
in which the front axle starts before the entrance and the rear axle ends past the exit. When
none exists, the stretch that covers most of the bridge says why: it begins or ends where the
GPS record or the accelerometers' common record does (a 1 Hz GPS whose last fix comes before
the rear axle leaves), or where the vehicle's speed falls below ``min_speed``.
"""

from __future__ import annotations

import numpy as np

from vbisi.errors import InputError
from vbisi.field.clock import mask_runs
from vbisi.field.track import axle_positions

__all__ = ["explain_no_crossing"]


def explain_no_crossing(
    fallback: InputError,
    t: np.ndarray,
    s: np.ndarray,
    v: np.ndarray,
    *,
    gps_span: tuple[float, float],
    length: float,
    wheelbase: float,
    gps_offset: float,
    min_speed: float,
    sensors_source: str | None = None,
) -> InputError:
    """The error to stop with when :func:`detect_crossings` found no crossing.

    Parameters
    ----------
    fallback : InputError
        What the caller would say (kept when it is not the "no complete crossing" one, or when
        no stretch of motion gets onto the bridge).
    t : ndarray, shape (m,)
        The common clock, s.
    s, v : ndarray, shape (m,)
        Antenna along-track position (m) and velocity (m/s) on it (NaN outside the GPS record).
    gps_span : tuple of float
        First and last GPS fix, s.
    length, wheelbase, gps_offset, min_speed : float
        m, m, m, m/s.
    sensors_source : str, optional
        The session file, named when the accelerometers' record is what cuts the crossing.

    Returns
    -------
    InputError
    """
    if fallback.field != "speed":
        return fallback
    best = None  # (covered, d, a, b, x)
    for d in (1, -1):
        x = axle_positions(s, direction=d, length=length, gps_offset=gps_offset, wheelbase=wheelbase)
        moving = np.nan_to_num(d * v, nan=0.0) > min_speed
        for a, b in mask_runs(moving):
            x1 = x[a:b, 0]
            covered = min(float(x1[-1]), length + wheelbase) - max(float(x1[0]), 0.0)
            if covered > 0 and (best is None or covered > best[0]):
                best = (covered, d, a, b, x)
    if best is None:
        return fallback
    _, _d, a, b, x = best
    gps_src = fallback.source
    if x[a, 0] >= 0:  # the stretch begins with the front axle already on the bridge
        where = f"the front axle is at {x[a, 0]:.1f} m, past the entrance (0 m)"
        if a == 0:
            return InputError(
                f"no complete crossing: the accelerometers' common record starts at t = {t[0]:.2f} s, "
                f"when {where}",
                source=sensors_source or gps_src,
                field="sensors",
            )
        if not np.isfinite(s[a - 1]):
            return InputError(
                f"no complete crossing: the first GPS fix (t = {gps_span[0]:.2f} s) comes after the front "
                f"axle entered the bridge ({where})",
                source=gps_src,
                field="t",
            )
        return InputError(
            f"no complete crossing: the vehicle is below min_speed = {min_speed:g} m/s until "
            f"t = {t[a]:.2f} s, when {where}",
            source=gps_src,
            field="speed",
        )
    i = b - 1  # the stretch ends before the rear axle leaves the bridge
    speed = abs(float(v[i]))
    leaves = (
        f"; at {speed:.1f} m/s it would leave at about t = {t[i] + (length - x[i, 1]) / speed:.2f} s"
        if speed > 0
        else ""
    )
    where = f"the rear axle is at {x[i, 1]:.1f} m of the bridge's {length:g} m"
    if b < t.size and not np.isfinite(s[b]):
        return InputError(
            f"no complete crossing: the last GPS fix (t = {gps_span[1]:.2f} s) comes before the rear axle "
            f"leaves the bridge ({where}{leaves}); the GPS record must outlast the crossing",
            source=gps_src,
            field="t",
        )
    if b >= t.size:
        return InputError(
            f"no complete crossing: the accelerometers' common record ends at t = {t[-1]:.2f} s, before "
            f"the rear axle leaves the bridge ({where}{leaves})",
            source=sensors_source or gps_src,
            field="sensors",
        )
    return InputError(
        f"no complete crossing: the vehicle falls below min_speed = {min_speed:g} m/s at t = {t[b]:.2f} s, "
        f"before the rear axle leaves the bridge ({where})",
        source=gps_src,
        field="speed",
    )
