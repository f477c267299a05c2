"""Plausibility bounds of physical quantities, and checks of a run's content.

A value that parses as a number can still be impossible for a vehicle crossing a bridge: a
tyre stiffness in kN/m, a mass in tonnes, a bridge whose first frequency is 1e18 Hz, an
accelerometer that recorded only zeros, or one in g. These checks refuse such input (an
:class:`~vbisi.errors.InputError` naming the key or the channel, often with the likely unit)
before any numerical work, and list the values that are possible but suspicious as warnings.
The bounds are stated in docs/interface.md ("Plausibility bounds"); the numerical core does
no I/O, so warnings are returned as strings for the command line to print.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vbisi.errors import InputError

__all__ = [
    "ACC_CHANNELS",
    "BOUNDS",
    "DEAD_RMS",
    "F1_PRIOR_RATIO",
    "F1_RANGE_HZ",
    "GRAVITY_MEAN_TOL",
    "HIGHPASS_MAX_HZ",
    "LOWPASS_MIN_PER_M",
    "MAX_SPEED",
    "NOISE_MAX",
    "SATURATION_CONTRAST",
    "SATURATION_FRACTION",
    "SATURATION_MIN_SAMPLES",
    "Bound",
    "beam_f1_hz",
    "check_bridge",
    "check_filter_band",
    "check_prior",
    "check_run_content",
    "check_value",
    "check_vehicle",
    "f1_prior_warning",
    "vehicle_warnings",
]

STANDARD_GRAVITY = 9.80665  # m/s^2 (as vbisi.io.files; the model layer cannot import io)
ACC_CHANNELS = ("acc_s1", "acc_s2", "acc_u1", "acc_u2")


@dataclass(frozen=True)
class Bound:
    """The range a quantity may take: refused outside ``[low, high]``.

    Attributes
    ----------
    low, high : float
        Smallest and largest accepted value (SI units).
    unit : str
        The SI unit, for messages.
    hint_low, hint_high : str
        The unit slip that usually produces a value below ``low`` (above ``high``).
    why : str
        Why the range, in a few words.
    """

    low: float
    high: float
    unit: str
    hint_low: str = ""
    hint_high: str = ""
    why: str = ""


#: The plausibility bounds of docs/interface.md, by quantity. Vehicle keys apply to
#: ``[vehicle]`` and to ``[prior]``; ``M``, ``D`` and ``length`` to ``[known]`` as well.
BOUNDS: dict[str, Bound] = {
    "ms": Bound(10.0, 2.0e5, "kg", "in tonnes?", "", "a body of 10 kg to 200 t"),
    "mu": Bound(0.1, 2.0e4, "kg", "in tonnes?", "", "an axle of 0.1 kg to 20 t"),
    "M": Bound(100.0, 2.0e5, "kg", "in tonnes?", "", "a vehicle of 100 kg to 200 t"),
    "ks": Bound(100.0, 1.0e8, "N/m", "in kN/m?", "", "a suspension of 100 N/m to 1e8 N/m"),
    "ku": Bound(1.0e4, 1.0e8, "N/m", "in kN/m?", "", "a tyre of 1e4 N/m to 1e8 N/m"),
    "cs": Bound(0.0, 1.0e7, "N s/m", "", "", "a damper up to 1e7 N s/m"),
    "cu": Bound(0.0, 1.0e6, "N s/m", "", "in N s/mm?", "a tyre's damping up to 1e6 N s/m"),
    "d": Bound(0.05, 30.0, "m", "in m?", "in mm?", "a lever arm of 5 cm to 30 m"),
    "D": Bound(0.1, 30.0, "m", "in m?", "in mm?", "a wheelbase of 10 cm to 30 m"),
    "length": Bound(1.0, 1000.0, "m", "in km?", "in mm?", "a span of 1 m to 1 km"),
    "rhoA": Bound(10.0, 1.0e6, "kg/m", "in t/m?", "", "a deck of 10 kg/m to 1000 t/m"),
    "EI": Bound(1.0e4, 1.0e15, "N m^2", "in kN m^2 or MN m^2?", "", "a beam of 1e4 to 1e15 N m^2"),
    "speed": Bound(0.0, 100.0, "m/s", "", "in km/h?", "a road vehicle up to 100 m/s (360 km/h)"),
}
F1_RANGE_HZ = (0.1, 100.0)
"""First bending frequency a bridge may have, Hz (from its span, EI and rhoA)."""
F1_PRIOR_RATIO = 3.0
"""An identified first frequency this many times above (or below) the prior's is warned about:
with the default ``prior_sigma = 0.12`` it is 9 prior widths away, which data in m/s^2 and a
prior in SI units do not produce."""
MAX_SPEED = BOUNDS["speed"].high
NOISE_MAX = 50.0
"""Largest measurement noise a scenario may add, m/s^2 (about 5 g): the peaks of a run's
Gaussian noise reach 5-6 times its RMS, and the run limit is 50 g (vbisi.io.files.ACC_LIMIT)."""
HIGHPASS_MAX_HZ = 50.0
"""Largest ``[method] highpass_hz``: beyond the first frequency of any bridge vbisi identifies."""
LOWPASS_MIN_PER_M = 0.01
"""Smallest ``[method] lowpass_per_m`` (cycles/m; a 100 m wavelength)."""
DEAD_RMS = 1.0e-6
"""Smallest RMS about its mean an acceleration channel may have, m/s^2 (0.1 micro-g, below the
noise floor of any accelerometer): below it the channel is dead (constant, e.g. all zero)."""
SATURATION_MIN_SAMPLES = 20
SATURATION_FRACTION = 0.01
"""A channel is saturated when at least ``max(SATURATION_MIN_SAMPLES, SATURATION_FRACTION * n)``
of its ``n`` samples sit at exactly its largest (or smallest) value: a flat top."""
SATURATION_CONTRAST = 10
"""... and at least ``SATURATION_CONTRAST`` times as many as at any of the three next levels."""
GRAVITY_MEAN_TOL = 0.15
"""A run whose four channels all have a mean within 15 % of +-1 (or of +-9.81) and vary less than
it is in g (or carries gravity): the run's accelerations are m/s^2 without gravity."""


def _hint(text: str) -> str:
    return f" ({text})" if text else ""


def check_value(
    key: str, value: float, *, bound: str | None = None, source: str | None = None, field: str | None = None
) -> None:
    """Refuse ``value`` outside the bound of ``BOUNDS[bound or key]``, naming ``field``.

    Raises
    ------
    InputError
        ``"must be L..H UNIT (WHY), got V (HINT)"``.
    """
    b = BOUNDS[bound or key]
    v = float(value)
    if b.low <= v <= b.high:
        return
    hint = b.hint_low if v < b.low else b.hint_high
    raise InputError(
        f"must be {b.low:g}..{b.high:g} {b.unit} ({b.why}), got {v:g}{_hint(hint)}",
        source=source,
        field=field or key,
    )


def beam_f1_hz(length: float, EI: float | Sequence[float], rhoA: float) -> float:
    """First bending frequency of a simply supported uniform beam, Hz: ``pi/(2 L^2) sqrt(EI/rhoA)``.

    A list of element stiffnesses (damage) is taken at its mean.
    """
    ei = float(np.mean(np.asarray(EI, dtype=float)))
    return math.pi / (2.0 * length**2) * math.sqrt(ei / rhoA)


def check_bridge(
    length: float, EI, rhoA: float, *, source: str | None = None, section: str = "bridge"
) -> None:
    """Span, stiffness, mass per length and first frequency of a bridge within their bounds.

    Raises
    ------
    InputError
        Naming ``SECTION.KEY`` (``section.EI`` for a first frequency out of
        :data:`F1_RANGE_HZ`, stating it).
    """
    check_value("length", length, source=source, field=f"{section}.length")
    check_value("rhoA", rhoA, source=source, field=f"{section}.rhoA")
    for ei in np.atleast_1d(np.asarray(EI, dtype=float)):
        check_value("EI", float(ei), source=source, field=f"{section}.EI")
    f1 = beam_f1_hz(length, EI, rhoA)
    lo, hi = F1_RANGE_HZ
    if not lo <= f1 <= hi:
        raise InputError(
            f"the bridge's first frequency pi/(2 L^2) sqrt(EI/rhoA) would be {f1:.3g} Hz, outside "
            f"{lo:g}..{hi:g} Hz (length {length:g} m, EI {float(np.mean(EI)):g} N m^2, rhoA {rhoA:g} kg/m: "
            "check their units)",
            source=source,
            field=f"{section}.EI",
        )


_VEHICLE_BOUNDS = {
    "ms": "ms",
    "mu1": "mu",
    "mu2": "mu",
    "ks1": "ks",
    "ks2": "ks",
    "ku1": "ku",
    "ku2": "ku",
    "cs1": "cs",
    "cs2": "cs",
    "cu1": "cu",
    "cu2": "cu",
    "d1": "d",
    "d2": "d",
}


def check_vehicle(values: dict[str, float], *, source: str | None = None, section: str = "vehicle") -> None:
    """The half-car's values (those of ``values`` among ms, d1, d2, mu, cs, ks, ku, cu) within bounds.

    The total mass below 100 kg is not refused here: a small vehicle can be simulated
    (:func:`vehicle_warnings`), and ``[known] M`` is refused by identification.
    """
    for key, bound in _VEHICLE_BOUNDS.items():
        if key in values:
            check_value(key, values[key], bound=bound, source=source, field=f"{section}.{key}")


def vehicle_warnings(ms: float, mu1: float, mu2: float) -> list[str]:
    """The possible-but-suspicious vehicle values of a scenario, as ``FIELD: message`` lines."""
    total = ms + mu1 + mu2
    light = [k for k, v in (("ms", ms), ("mu1", mu1), ("mu2", mu2)) if v < (100.0 if k == "ms" else 10.0)]
    if total < BOUNDS["M"].low or light:
        field = light[0] if light else "ms"
        return [
            f"vehicle.{field}: the vehicle weighs {total:g} kg in all (ms {ms:g}, mu1 {mu1:g}, mu2 {mu2:g}; "
            "masses in tonnes? vbisi's masses are in kg)"
        ]
    return []


def check_prior(names: Sequence[str], prior: Sequence[float], known, *, source: str | None = None) -> None:
    """An identification's ``[prior]`` and ``[known]`` within the bounds (the same as a scenario's).

    ``names`` are the prior's keys in order (``d1, cs1, ..., EI_1..EI_Ne``, then ``cu1, cu2``
    where the tyre damping is identified).
    """
    check_value("M", known.M, source=source, field="known.M")
    check_value("D", known.D, source=source, field="known.D")
    check_value("length", known.length, source=source, field="known.length")
    for key in ("cu1", "cu2"):
        check_value(key, getattr(known, key, 0.0), bound="cu", source=source, field=f"known.{key}")
    values = dict(zip(names, (float(v) for v in prior), strict=True))
    check_vehicle(values, source=source, section="prior")
    ei = [v for k, v in values.items() if k.startswith("EI")]
    check_bridge(known.length, ei, values["rhoA"], source=source, section="prior")


def check_filter_band(
    dt: float,
    speed: float,
    highpass_hz: float | None,
    lowpass_per_m: float | None,
    *,
    source: str | None = None,
) -> None:
    """The ``[method]`` residual band against a run's sampling: below its Nyquist and not empty.

    The filter works along the road with a sample every ``speed * dt`` m: its Nyquist is
    ``1 / (2 speed dt)`` cycles/m. The high-pass (``highpass_hz / speed`` cycles/m) must lie
    below the low-pass and both below the Nyquist.

    Raises
    ------
    InputError
        Naming ``method.highpass_hz`` or ``method.lowpass_per_m`` (with the run's rate), or the
        run (``t``) when its rate is below what the band needs.
    """
    fs = 1.0 / dt
    nyq = 1.0 / (2.0 * speed * dt)  # cycles/m
    rate = f"the run's {fs:.4g} Hz at {speed:.3g} m/s gives a Nyquist of {nyq:.3g} cycles/m"
    if lowpass_per_m is not None and not lowpass_per_m < nyq:
        raise InputError(
            f"{rate}, at or below lowpass_per_m = {lowpass_per_m:g} cycles/m: the run needs at least "
            f"{2 * lowpass_per_m * speed:.3g} Hz (sampled too slowly for the bridge's band, or lower "
            "[method] lowpass_per_m)",
            source=source,
            field="t",
        )
    if highpass_hz is not None:
        hp = highpass_hz / speed
        if not hp < nyq:
            raise InputError(
                f"{highpass_hz:g} Hz is {hp:.3g} cycles/m at the run's {speed:.3g} m/s, at or above the "
                f"Nyquist {nyq:.3g} cycles/m of its {fs:.4g} Hz",
                source=source,
                field="method.highpass_hz",
            )
        if lowpass_per_m is not None and not hp < lowpass_per_m:
            raise InputError(
                f"{highpass_hz:g} Hz is {hp:.3g} cycles/m at the run's {speed:.3g} m/s, at or above "
                f"lowpass_per_m = {lowpass_per_m:g} cycles/m: the band is empty (highpass_hz must be "
                f"below lowpass_per_m * speed = {lowpass_per_m * speed:.3g} Hz)",
                source=source,
                field="method.highpass_hz",
            )


def check_run_content(
    t: np.ndarray,
    x: np.ndarray,
    acc: np.ndarray,
    *,
    source: str | None = None,
    names: Sequence[str] = ACC_CHANNELS,
) -> None:
    """Refuse a run whose content cannot be a vehicle crossing a bridge.

    Each acceleration channel must be finite, alive (RMS about its mean at least
    :data:`DEAD_RMS`) and not saturated (a flat top: see :data:`SATURATION_FRACTION`); the run
    must not be in g or carry gravity (all four channels' means near +-1 or +-9.81 with less
    variation than that, :data:`GRAVITY_MEAN_TOL`).

    Raises
    ------
    InputError
        Naming the channel (``acc_s1`` ...) and what is wrong.
    """
    for name, col in (("t", np.asarray(t, dtype=float)), ("x1", np.asarray(x, dtype=float))):
        if not np.all(np.isfinite(col)):
            raise InputError("NaN or infinite value", source=source, field=name)
    acc = np.asarray(acc, dtype=float)
    n = acc.shape[0]
    means = []
    for i, name in enumerate(names):
        a = acc[:, i]
        bad = ~np.isfinite(a)
        if bad.any():
            raise InputError(
                f"row {int(np.argmax(bad)) + 1}: NaN or infinite value", source=source, field=name
            )
        mean = float(np.mean(a))
        rms = float(np.sqrt(np.mean((a - mean) ** 2)))
        if rms < DEAD_RMS:
            what = "all zero" if not np.any(a) else f"constant at {mean:.6g}"
            raise InputError(
                f"a dead channel: {what} (RMS about its mean {rms:.3g} m/s^2, below {DEAD_RMS:g} m/s^2) - "
                "no vehicle crossing a bridge records that: check the logger and the column",
                source=source,
                field=name,
            )
        need = max(SATURATION_MIN_SAMPLES, math.ceil(SATURATION_FRACTION * n))
        levels, counts = np.unique(a, return_counts=True)
        for value, count, inner in (
            (levels[-1], counts[-1], counts[-4:-1]),
            (levels[0], counts[0], counts[1:4]),
        ):
            # a flat top stands out of the levels next to it; a coarsely quantized signal
            # dwells at its peak too, but about as long (2-3 times) as at the levels next to it
            if count >= need and count >= SATURATION_CONTRAST * int(np.max(inner, initial=1)):
                raise InputError(
                    f"saturated: {int(count)} of its {n} samples sit at exactly {float(value):.6g} m/s^2 "
                    "(a flat top: the sensor's range was exceeded): the run cannot be identified",
                    source=source,
                    field=name,
                )
        means.append((mean, rms))
    for g, unit in ((1.0, "in g?"), (STANDARD_GRAVITY, "gravity included?")):
        if all(abs(abs(m) - g) <= GRAVITY_MEAN_TOL * g and r < abs(m) for m, r in means):
            hint = (
                "the accelerations look like they are in g with gravity (multiply by 9.81 and remove the 1 g)"
                if g == 1.0
                else "the accelerations carry gravity (subtract the static 9.81 m/s^2)"
            )
            listed = ", ".join(f"{name} {m:.3g}" for name, (m, _) in zip(names, means, strict=True))
            raise InputError(
                f"every channel's mean is about {g:.3g} ({listed}; {unit}): {hint}; run.csv holds "
                "m/s^2 about static equilibrium",
                source=source,
                field=names[0],
            )


def f1_prior_warning(prior_f1_hz: float, f1_hz: float) -> str | None:
    """A warning when an identified first frequency is :data:`F1_PRIOR_RATIO` times off the prior's.

    The identification is possible (it is a result), but far more often a unit slip: the
    accelerations in g, or a prior in other units. None when within the ratio.
    """
    if not (math.isfinite(prior_f1_hz) and math.isfinite(f1_hz) and prior_f1_hz > 0 and f1_hz > 0):
        return None
    ratio = f1_hz / prior_f1_hz
    if 1.0 / F1_PRIOR_RATIO <= ratio <= F1_PRIOR_RATIO:
        return None
    return (
        f"f1: the identified first frequency {f1_hz:.4g} Hz is {ratio:.3g} times the prior's "
        f"{prior_f1_hz:.4g} Hz (accelerations in m/s^2, not g? [prior] EI and rhoA in N m^2 and kg/m?)"
    )
