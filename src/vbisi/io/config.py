"""TOML configuration files: scenarios (``vbisi simulate``) and identification (``vbisi identify``).

Loaders reject unknown and missing keys with an :class:`~vbisi.errors.InputError` that names the
file and the key. A relative path inside a TOML file is relative to that file's folder.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.errors import InputError
from vbisi.inverse.prior import DEFAULT_PRIOR, PRIOR_GROUPS
from vbisi.io.files import MAX_RUN_ROWS, excerpt, read_input_bytes, resolve_inside
from vbisi.model.params import GRAVITY, MAX_ELEMENTS, Beam, HalfCar

SCENARIO_SECTIONS = ("vehicle", "bridge", "road", "run")
VEHICLE_KEYS = ("ms", "d1", "d2", "mu1", "mu2", "cs1", "cs2", "ks1", "ks2", "ku1", "ku2")
VEHICLE_OPTIONAL = ("inertia", "cu1", "cu2")
TYRE_DAMPING_KEYS = ("cu1", "cu2")
"""Tyre damping, N s/m (optional, default 0), in ``[vehicle]`` and ``[known]``; in ``[prior]``
(both, > 0) it is identified instead (``Known.cu_identified``)."""
BRIDGE_KEYS = ("length", "elements", "EI", "rhoA", "alpha", "beta")
BRIDGE_OPTIONAL = ("damage", "supports", "support_stiffness")  # damage: docs/monitoring.md
SUPPORT_KEYS = ("supports", "support_stiffness")
"""The bridge's supports (m from the entrance) and their stiffness (N/m; ``inf``: rigid), optional
in ``[bridge]`` and ``[known]`` (default: rigid supports at both ends)."""
RUN_KEYS = ("speed", "dt", "x_start", "x_end")
MAX_MAGNITUDE = 1.0e20
"""Largest magnitude of any number in a TOML file (SI units): beyond every physical value vbisi
reads (the stiffest bridge's EI is ~1e14 N m^2), so a larger one is a typo or corrupt."""
MAX_INTEGER = 2**53
"""Largest whole number in a TOML file (seeds, counts): exactly representable as a float."""
MIN_RUN_STEPS = 16
"""Fewest rows a simulated run, and samples its crossing of the span, may have."""
MAX_TOML_BYTES = 16 << 20
"""Largest TOML file vbisi reads, bytes (16 MiB: a configuration is a few kB)."""
"""Fewest rows a simulated run, and samples its crossing of the span, may have."""
RUN_OPTIONAL = {
    "speed_at": None,
    "acceleration": None,
    "accel_from": None,
    "accel_to": None,
    "min_speed": 1.0,
    "noise_rms": 0.0,
    "noise_seed": 0,
    "gravity": GRAVITY,
    "coupling_tol": 1e-6,
    "max_iterations": 100,
}
ROAD_KINDS = {
    "iso8608": (("class", "seed"), ("dx", "band", "waviness")),
    "file": (("path",), ()),
    "smooth": ((), ()),
}


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning every failure into an :class:`InputError` naming the file.

    The one reader of every TOML file vbisi reads: a regular file (:func:`~vbisi.io.files.open_input`),
    UTF-8 with or without a byte-order mark (as the CSV readers accept one).
    """
    path = Path(path)
    if path.is_dir():
        inside = sorted(p.name for p in path.glob("*.toml"))[:5]
        hint = f" (it holds {', '.join(excerpt(n, 40) for n in inside)})" if inside else ""
        raise InputError(f"cannot read a folder, expected a TOML file{hint}", source=str(path))
    raw = read_input_bytes(path, what="a TOML file", max_bytes=MAX_TOML_BYTES)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(
            f"cannot read file ({exc.__class__.__name__}: {excerpt(exc, 160)})", source=str(path)
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {excerpt(exc, 160)}", source=str(path)) from None


class _Section:
    """Strict access to one TOML table: every key must be known, required keys present."""

    def __init__(self, data: Any, name: str, source: str):
        if not isinstance(data, dict):
            raise InputError("must be a table", source=source, field=f"[{name}]")
        self.data, self.name, self.source = data, name, source

    def field(self, key: str) -> str:
        return f"{self.name}.{key}"

    def check_keys(self, required: tuple[str, ...], optional: tuple[str, ...] = ()):
        for key in self.data:
            if key not in required and key not in optional:
                allowed = ", ".join((*required, *optional)) or "none"
                raise InputError(
                    f"unknown key (allowed: {allowed})", source=self.source, field=self.field(key)
                )
        for key in required:
            if key not in self.data:
                raise InputError("missing required key", source=self.source, field=self.field(key))

    def number(
        self,
        key: str,
        *,
        default: float | None = None,
        positive: bool = False,
        nonnegative: bool = False,
    ) -> float:
        if key not in self.data:
            if default is None:
                raise InputError("missing required key", source=self.source, field=self.field(key))
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(
                f"must be a number, got {excerpt(repr(value))}", source=self.source, field=self.field(key)
            )
        value = float(value)
        if not math.isfinite(value):
            raise InputError(f"must be finite, got {value!r}", source=self.source, field=self.field(key))
        if abs(value) > MAX_MAGNITUDE:
            raise InputError(
                f"out of range: |{value:.6g}| > {MAX_MAGNITUDE:g}", source=self.source, field=self.field(key)
            )
        if positive and value <= 0:
            raise InputError(f"must be > 0, got {value!r}", source=self.source, field=self.field(key))
        if nonnegative and value < 0:
            raise InputError(f"must be >= 0, got {value!r}", source=self.source, field=self.field(key))
        return value

    def integer(self, key: str, *, default: int | None = None, minimum: int | None = None) -> int:
        if key not in self.data:
            if default is None:
                raise InputError("missing required key", source=self.source, field=self.field(key))
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(
                f"must be a whole number, got {excerpt(repr(value))}",
                source=self.source,
                field=self.field(key),
            )
        if minimum is not None and value < minimum:
            raise InputError(f"must be >= {minimum}, got {value}", source=self.source, field=self.field(key))
        if abs(value) > MAX_INTEGER:
            raise InputError(
                f"out of range: {value} > {MAX_INTEGER}", source=self.source, field=self.field(key)
            )
        return value

    def numbers(
        self,
        key: str,
        length: int | None = None,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        allow_scalar: bool = True,
    ) -> tuple[float, ...]:
        value = self.data.get(key)
        items = [value] if (allow_scalar and not isinstance(value, list)) else value
        if not isinstance(items, list) or not items:
            raise InputError("must be a list of numbers", source=self.source, field=self.field(key))
        if length is not None and not (len(items) == length or (allow_scalar and len(items) == 1)):
            raise InputError(
                f"needs {'one value or ' if allow_scalar else ''}{length} values, got {len(items)}",
                source=self.source,
                field=self.field(key),
            )
        out = []
        for v in items:
            sub = _Section({key: v}, self.name, self.source)
            out.append(sub.number(key, positive=positive, nonnegative=nonnegative))
        if length is not None and len(out) == 1 and allow_scalar:
            out = out * length
        return tuple(out)

    def string(self, key: str, *, choices: tuple[str, ...] | None = None, default: str | None = None) -> str:
        if key not in self.data:
            if default is None:
                raise InputError("missing required key", source=self.source, field=self.field(key))
            return default
        value = self.data[key]
        if not isinstance(value, str):
            raise InputError(
                f"must be a string, got {excerpt(repr(value))}", source=self.source, field=self.field(key)
            )
        if choices is not None and value not in choices:
            raise InputError(
                f"must be one of {', '.join(choices)}; got {excerpt(repr(value))}",
                source=self.source,
                field=self.field(key),
            )
        return value

    def boolean(self, key: str, default: bool) -> bool:
        value = self.data.get(key, default)
        if not isinstance(value, bool):
            raise InputError(
                f"must be true or false, got {excerpt(repr(value))}",
                source=self.source,
                field=self.field(key),
            )
        return value


def sections(data: dict, source: str, required: tuple[str, ...], optional: tuple[str, ...] = ()):
    """The tables of a parsed TOML file, checked: each ``required`` one there, none unknown.

    Returns ``{name: section}`` (each with ``check_keys``, ``number``, ``integer``... naming
    ``source`` and ``[name] key`` in its errors) plus ``"_top"`` (the file itself).

    Raises
    ------
    InputError
        A missing section, or one neither ``required`` nor ``optional``.
    """
    top = _Section(data, "file", source)
    for key in data:
        if key not in required and key not in optional:
            raise InputError(
                f"unknown section [{key}] (allowed: {', '.join(required + optional)})",
                source=source,
            )
    for key in required:
        if key not in data:
            raise InputError(f"missing section [{key}]", source=source)
    return {k: _Section(v, k, source) for k, v in data.items()} | {"_top": top}


_sections = sections  # the name parse_identification's [method] part still calls


@dataclass(frozen=True)
class RoadSpec:
    """How the scenario's road is made.

    Attributes
    ----------
    kind : {"iso8608", "file", "smooth"}
    road_class : str
        ISO 8608 class A..H (``kind = "iso8608"``).
    seed : int
        Seed of the random profile.
    path : Path or None
        Measured profile file (``kind = "file"``), resolved against the scenario's folder.
    options : dict
        ``dx`` (m), ``band`` (cycles/m, two values), ``waviness`` for generated profiles.
    """

    kind: str
    road_class: str = "A"
    seed: int = 0
    path: Path | None = None
    options: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The road table as written to truth.json."""
        if self.kind == "iso8608":
            return {"kind": self.kind, "class": self.road_class, "seed": self.seed, **self.options}
        if self.kind == "file":
            return {"kind": self.kind, "path": str(self.path)}
        return {"kind": self.kind}


@dataclass(frozen=True)
class RunSpec:
    """The ``[run]`` table: the crossing's speed, time step and extent, measurement noise (SI).

    Attributes
    ----------
    speed : float or tuple of float
        m/s: constant, the speed before ``acceleration`` starts, or the speeds at ``speed_at``.
    speed_at : tuple of float or None
        Front-axle positions (m, increasing) of the ``speed`` values: the truck brakes or
        accelerates evenly between them (``v^2`` linear in x), constant speed outside.
    acceleration : float or None
        m/s^2 (negative: braking), from when the front axle reaches ``accel_from`` until the
        rear axle reaches ``accel_to`` (VBI-2D's ``a``); not with ``speed_at``.
    accel_from, accel_to : float or None
        m; defaults ``x_start`` and ``x_end`` (to the end of the run).
    min_speed : float
        Lowest speed allowed anywhere on the run, m/s (a slower truck is taken as stopped).
    dt : float
        Time step, s.
    x_start : float
        Front axle position at t = 0, m.
    x_end : float
        The run ends when the rear axle reaches this position, m.
    noise_rms : tuple of float
        White noise standard deviation on (acc_s1, acc_s2, acc_u1, acc_u2), m/s^2.
    noise_seed : int
    gravity : float
        m/s^2.
    coupling_tol : float
        Eq. 54's threshold.
    max_iterations : int
        Most coupling iterations.
    """

    speed: float | tuple[float, ...]
    dt: float
    x_start: float
    x_end: float
    speed_at: tuple[float, ...] | None = None
    acceleration: float | None = None
    accel_from: float | None = None
    accel_to: float | None = None
    min_speed: float = 1.0
    noise_rms: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    noise_seed: int = 0
    gravity: float = GRAVITY
    coupling_tol: float = 1e-6
    max_iterations: int = 100

    def speed_profile(self, wheelbase: float):
        """The front axle's :class:`~vbisi.model.simulation.SpeedProfile` (``wheelbase``: front to rear,
        m)."""
        from vbisi.model.simulation import SpeedProfile

        if self.speed_at is not None:
            return SpeedProfile(tuple(self.speed_at), tuple(np.atleast_1d(self.speed)))
        speed = float(np.atleast_1d(self.speed)[0])
        if self.acceleration is None or self.acceleration == 0:
            return SpeedProfile((self.x_start,), (speed,))
        x_from = self.x_start if self.accel_from is None else self.accel_from
        x_to = (self.x_end if self.accel_to is None else self.accel_to) + wheelbase
        if x_to <= x_from:
            raise InputError(
                f"the rear axle reaches accel_to before the front axle reaches accel_from ({x_from:g} m)",
                field="accel_to",
            )
        return SpeedProfile.constant_acceleration(speed, self.acceleration, x_from, x_to)

    def path(self, wheelbase: float):
        """The front axle's :class:`~vbisi.model.simulation.Path` (exact for the profile's law).

        Raises
        ------
        InputError
            If the speed falls below ``min_speed`` (stopping, reversing), naming where and when.
        """
        from vbisi.model.simulation import constant_speed_path, profile_path

        if self.speed_at is None and not self.acceleration and not isinstance(self.speed, tuple):
            if self.speed < self.min_speed:
                raise InputError(
                    f"the speed {self.speed:g} m/s is below min_speed = {self.min_speed:g} m/s "
                    f"at t = 0 s, front axle at x = {self.x_start:g} m",
                    field="speed",
                )
            return constant_speed_path(self.speed, self.dt, self.x_start, self.x_end, wheelbase)
        return profile_path(
            self.speed_profile(wheelbase), self.dt, self.x_start, self.x_end, wheelbase, self.min_speed
        )


@dataclass(frozen=True)
class Scenario:
    """A resolved scenario file."""

    vehicle: HalfCar
    beam: Beam
    road: RoadSpec
    run: RunSpec
    source: str = ""

    def to_dict(self) -> dict[str, Any]:
        """Every value as resolved (defaults filled in)."""
        run = {k: v for k, v in self.run.__dict__.items() if v is not None}
        run["noise_rms"] = list(run["noise_rms"])
        for key in ("speed", "speed_at"):
            if isinstance(run.get(key), tuple):
                run[key] = list(run[key])
        return {
            "vehicle": self.vehicle.to_dict(),
            "bridge": self.beam.to_dict(),
            "road": self.road.to_dict(),
            "run": run,
        }


def _wrap(source: str, name: str, build):
    try:
        return build()
    except InputError as exc:
        if exc.source:
            raise
        raise InputError(
            exc.reason, source=source, field=f"{name}.{exc.field}" if exc.field else name
        ) from None


def _supports(sec: _Section) -> dict[str, tuple[float, ...]]:
    """``supports`` and ``support_stiffness`` of a ``[bridge]`` or ``[known]`` section (as given)."""
    out: dict[str, tuple[float, ...]] = {}
    if "supports" in sec.data:
        out["supports"] = sec.numbers("supports", nonnegative=True, allow_scalar=False)
    if "support_stiffness" in sec.data:
        if "supports" not in sec.data:
            raise InputError(
                "needs supports (the positions the stiffnesses belong to)",
                source=sec.source,
                field=sec.field("support_stiffness"),
            )
        raw = sec.data["support_stiffness"]
        if not isinstance(raw, list) or not raw:
            raise InputError(
                "must be a list of numbers", source=sec.source, field=sec.field("support_stiffness")
            )
        vals = []
        for v in raw:
            if isinstance(v, float) and math.isinf(v) and v > 0:
                vals.append(math.inf)  # a rigid support among elastic ones
            else:
                vals.append(_Section({"k": v}, sec.name, sec.source).number("k", positive=True))
        out["support_stiffness"] = tuple(vals)
    return out


def _damaged(b: _Section, n_el: int) -> tuple[float, ...]:
    """``[bridge] EI`` with the optional ``damage`` list applied (docs/monitoring.md)."""
    ei = b.numbers("EI", n_el, positive=True)
    if "damage" not in b.data:
        return ei
    from vbisi.model.damage import damage_factors

    if not isinstance(b.data["damage"], list):
        raise InputError(
            "must be a list such as [{element = 4, factor = 0.9}]", source=b.source, field="bridge.damage"
        )
    length = b.number("length", positive=True)
    try:
        factors = damage_factors(b.data["damage"], length, n_el)
    except InputError as exc:
        raise InputError(exc.reason, source=b.source, field=exc.field) from None
    return tuple(float(v) for v in np.asarray(ei) * factors)


def parse_scenario(data: dict[str, Any], source: str = "<scenario>", base: Path | None = None) -> Scenario:
    """Validate a parsed scenario table (see docs/interface.md) into a :class:`Scenario`."""
    base = Path(".") if base is None else base
    s = sections(data, source, SCENARIO_SECTIONS)
    v = s["vehicle"]
    v.check_keys(VEHICLE_KEYS, VEHICLE_OPTIONAL)
    vals = {
        k: v.number(k, nonnegative=k in ("cs1", "cs2"), positive=k not in ("cs1", "cs2"))
        for k in VEHICLE_KEYS
    }
    inertia = v.number("inertia", positive=True) if "inertia" in v.data else None
    for key in TYRE_DAMPING_KEYS:
        vals[key] = v.number(key, nonnegative=True) if key in v.data else 0.0
    vehicle = _wrap(source, "vehicle", lambda: HalfCar(inertia=inertia, **vals))

    b = s["bridge"]
    b.check_keys(BRIDGE_KEYS, BRIDGE_OPTIONAL)
    n_el = b.integer("elements", minimum=1)
    if n_el > MAX_ELEMENTS:
        raise InputError(f"must be <= {MAX_ELEMENTS}, got {n_el}", source=source, field="bridge.elements")
    beam = _wrap(
        source,
        "bridge",
        lambda: Beam(
            length=b.number("length", positive=True),
            n_elements=n_el,
            EI=_damaged(b, n_el),
            rhoA=b.number("rhoA", positive=True),
            alpha=b.number("alpha", nonnegative=True),
            beta=b.number("beta", nonnegative=True),
            **_supports(b),
        ),
    )

    r = s["road"]
    kind = r.string("kind", choices=tuple(ROAD_KINDS))
    req, opt = ROAD_KINDS[kind]
    r.check_keys(("kind", *req), opt)
    if kind == "iso8608":
        cls = r.string("class", choices=tuple("ABCDEFGH"))
        options: dict[str, Any] = {}
        if "dx" in r.data:
            options["dx"] = r.number("dx", positive=True)
        if "waviness" in r.data:
            options["waviness"] = r.number("waviness", positive=True)
        if "band" in r.data:
            band = r.numbers("band", 2, positive=True, allow_scalar=False)
            if not band[0] < band[1]:
                raise InputError(
                    "must be [n_min, n_max] with n_min < n_max", source=source, field="road.band"
                )
            options["band"] = list(band)
        road = RoadSpec(kind, cls, r.integer("seed", minimum=0), options=options)
    elif kind == "file":
        road = RoadSpec(kind, path=resolve_inside(r.string("path"), base, source=source, field="road.path"))
    else:
        road = RoadSpec(kind)

    u = s["run"]
    u.check_keys(RUN_KEYS, tuple(RUN_OPTIONAL))
    speed_at = None
    if "speed_at" in u.data:
        if "acceleration" in u.data:
            raise InputError(
                "give either speed_at (speeds at positions) or acceleration, not both",
                source=source,
                field="run.acceleration",
            )
        speed_at = u.numbers("speed_at", allow_scalar=False)
        if any(b <= a for a, b in itertools.pairwise(speed_at)):
            raise InputError("positions must increase strictly", source=source, field="run.speed_at")
        speed = u.numbers("speed", len(speed_at), allow_scalar=False)
    elif isinstance(u.data.get("speed"), list):
        raise InputError(
            "a list of speeds needs speed_at (the front-axle positions where they apply)",
            source=source,
            field="run.speed_at",
        )
    else:
        speed = u.number("speed", positive=True)
    for key in ("accel_from", "accel_to"):
        if key in u.data and "acceleration" not in u.data:
            raise InputError("needs acceleration", source=source, field=f"run.{key}")
    run = RunSpec(
        speed=speed,
        dt=u.number("dt", positive=True),
        x_start=u.number("x_start"),
        x_end=u.number("x_end"),
        speed_at=speed_at,
        acceleration=u.number("acceleration") if "acceleration" in u.data else None,
        accel_from=u.number("accel_from") if "accel_from" in u.data else None,
        accel_to=u.number("accel_to") if "accel_to" in u.data else None,
        min_speed=u.number("min_speed", default=1.0, positive=True),
        noise_rms=u.numbers("noise_rms", 4, nonnegative=True) if "noise_rms" in u.data else (0.0,) * 4,
        noise_seed=u.integer("noise_seed", default=0, minimum=0),
        gravity=u.number("gravity", default=GRAVITY, positive=True),
        coupling_tol=u.number("coupling_tol", default=1e-6, positive=True),
        max_iterations=u.integer("max_iterations", default=100, minimum=1),
    )
    if run.x_end <= run.x_start - vehicle.wheelbase:
        raise InputError(
            f"must lie ahead of the rear axle's start ({run.x_start - vehicle.wheelbase:g} m)",
            source=source,
            field="run.x_end",
        )
    if run.dt > 0.05:
        raise InputError(
            f"must be <= 0.05 s for a meaningful simulation, got {run.dt}",
            source=source,
            field="run.dt",
        )
    if speed_at is None and not run.acceleration:
        n_steps = (run.x_end + vehicle.wheelbase - run.x_start) / (run.speed * run.dt)
        if n_steps > MAX_RUN_ROWS:
            raise InputError(
                f"the run would take {n_steps:.3g} time steps, more than the {MAX_RUN_ROWS} rows a run "
                'may have (docs/interface.md, "Input files")',
                source=source,
                field="run",
            )
    # The path is cheap: build it here so that a stop, a reversal or a crawl is bad input.
    path = _wrap(source, "run", lambda: run.path(vehicle.wheelbase))
    if path.x.size > MAX_RUN_ROWS:
        raise InputError(
            f"the run would have {path.x.size} rows, more than the {MAX_RUN_ROWS} a run may have "
            '(docs/interface.md, "Input files")',
            source=source,
            field="run",
        )
    step = float(np.max(np.diff(path.x))) if path.x.size > 1 else math.inf
    on_bridge = beam.length / step
    if path.x.size < MIN_RUN_STEPS or on_bridge < MIN_RUN_STEPS:
        raise InputError(
            f"{float(np.max(np.atleast_1d(run.speed))):g} m/s at dt = {run.dt:g} s outruns the sampling: "
            f"the run would have {path.x.size} rows and {on_bridge:.3g} samples on the "
            f"{beam.length:g} m span (at least {MIN_RUN_STEPS} of each are needed; lower run.speed "
            "or run.dt)",
            source=source,
            field="run.speed",
        )
    scenario = Scenario(vehicle, beam, road, run, source)
    check_scenario_values(scenario)
    return scenario


def check_scenario_values(scenario: Scenario) -> None:
    """A scenario's vehicle, bridge, speed and noise within the plausibility bounds.

    docs/interface.md, "Plausibility bounds": each ``[vehicle]`` value, the span, ``EI``,
    ``rhoA`` and the bridge's first frequency, the speed, and a noise below
    :data:`vbisi.model.plausibility.NOISE_MAX` (a larger one would write a run whose peaks
    exceed the run limit, which ``identify`` refuses).

    Raises
    ------
    InputError
        Naming the scenario file and ``section.key``, often with the likely unit.
    """
    from vbisi.model.plausibility import NOISE_MAX, check_bridge, check_value, check_vehicle

    src, v, b, run = scenario.source or None, scenario.vehicle, scenario.beam, scenario.run
    check_vehicle({k: getattr(v, k) for k in VEHICLE_KEYS + TYRE_DAMPING_KEYS}, source=src)
    check_bridge(b.length, b.EI, b.rhoA, source=src)
    for speed in np.atleast_1d(np.asarray(run.speed, dtype=float)):
        check_value("speed", float(speed), source=src, field="run.speed")
    noise = np.atleast_1d(np.asarray(run.noise_rms, dtype=float))
    if np.any(noise > NOISE_MAX):
        raise InputError(
            f"must be <= {NOISE_MAX:g} m/s^2, got {float(np.max(noise)):g}: the noise's peaks (5-6 times "
            "its RMS) would exceed the 50 g run limit that identify refuses (in mm/s^2?)",
            source=src,
            field="run.noise_rms",
        )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file."""
    path = Path(path)
    return parse_scenario(read_toml(path), str(path), path.parent)


def resolve_noise(values: tuple[float, ...], n: int) -> np.ndarray:
    """Noise standard deviations broadcast to ``n`` channels."""
    return np.broadcast_to(np.asarray(values, dtype=float), (n,)).copy()


# ---------------------------------------------------------------------------------------------
# Identification files
# ---------------------------------------------------------------------------------------------

PRIOR_KEYS = (
    "d1",
    "cs1",
    "cs2",
    "ks1",
    "ks2",
    "mu1",
    "mu2",
    "ku1",
    "ku2",
    "rhoA",
    "alpha",
    "beta",
    "EI",
)
NUISANCE_DEFAULTS: dict[str, Any] = {
    "offset": "auto",
    "offset_sigma": None,
    "latency": 0.0,
    "latency_sigma": None,
    "speed_scale": 1.0,
    "speed_scale_sigma": None,
}
"""``[nuisance]`` defaults: ``offset = "auto"`` estimates a common position offset when the run's
positions come from GPS (a ``run.json`` sidecar of ``vbisi preprocess`` states their uncertainty) and
fixes it at 0 otherwise (simulated runs have exact positions); ``"free"`` always estimates it, a number
fixes it. A free offset's prior width is ``offset_sigma`` or, when None, the crossing's ``run.json``
position uncertainty, else 0.5 m. ``latency`` (s) defaults to 0 (fixed: on preprocessed sessions, whose
track the axle delays already register, freeing it did not improve f1; docs/robustness.md);
``"auto"`` estimates it when the sidecar states its uncertainty (``latency_sigma_s``) and fixes it at 0
otherwise; ``latency_sigma`` defaults to that, else 0.2 s. ``speed_scale`` (default 1, fixed) can be
``"free"`` with ``speed_scale_sigma`` (default the sidecar's ``speed_scale_sigma``, else 0.02)."""
JOINT_DEFAULTS: dict[str, Any] = {"road": "own", "speed_scale": "auto"}
"""``[joint]`` defaults (``vbisi batch --joint``): ``road = "own"`` identifies each crossing's road on its
own; ``road = "shared"`` puts one road under every crossing of the campaign: the crossings are
registered on it (road-to-road correlation, :mod:`vbisi.inverse.registration`) and each crossing's
along-track offset is estimated in the joint fit with the registration as its prior
(:class:`vbisi.inverse.joint.JointObjective`, docs/interface.md). ``speed_scale = "auto"`` (with
``road = "shared"`` only) also frees the speed scale of each crossing whose GPS positions no axle
delay registered (its ``run.json``, :func:`vbisi.field.track.drift_scale_sigma`: positions that
can drift within the run), unless ``[nuisance]`` sets it; ``"fixed"`` leaves it to ``[nuisance]``."""
JOINT_SPEED_SCALES = ("auto", "fixed")
"""The values of ``[joint] speed_scale``."""
METHOD_DEFAULTS: dict[str, Any] = {
    "input": "direct",
    "optimizer": "robust",
    "max_evaluations": 20000,
    "start_spread": 0.2,
    "seed": 0,
    "starts": 8,
    "workers": 1,
    "highpass_hz": 2.0,
    "lowpass_per_m": 3.0,
    "detrend_degree": 1,
    "prior_sigma": DEFAULT_PRIOR.to_dict(),
    "noise_rms": "auto",
    "weighting": "none",
    "engine_lines": "auto",
}


@dataclass(frozen=True)
class IdentificationConfig:
    """A resolved identification file (docs/interface.md, ``vbisi identify``).

    Attributes
    ----------
    known : Known
    prior : ndarray
        Prior guess of the unknowns, order of :attr:`vbisi.model.params.Known.names` (the tyre
        damping last where ``[prior] cu1, cu2`` identify it).
    method : dict
        ``input``, ``optimizer``, ``max_evaluations``, ``start_spread``, ``seed``, ``starts``,
        ``workers``, ``highpass_hz``, ``lowpass_per_m``, ``detrend_degree``, ``prior_sigma``,
        ``noise_rms``, ``weighting``, ``engine_lines`` (``"auto"``, False or a list of Hz:
        :func:`vbisi.app.workflows.make_objective`).
    kalman : KalmanOptions
    gravity : float
    source : str
    nuisance : dict
        ``[nuisance]``: ``offset`` ("free" or m) and ``offset_sigma`` (m); see
        :class:`vbisi.inverse.identify.Nuisance`.
    bridge_measurement : dict or None
        ``[bridge_measurement]``: ``f1_hz`` and ``std_hz`` (Hz), the bridge's first frequency
        measured on the bridge (``file``: where they were read from, or None).
    joint : dict
        ``[joint]``: ``road`` ("own" or "shared") and ``speed_scale`` ("auto" or "fixed"), used
        by joint identification only (:data:`JOINT_DEFAULTS`).
    """

    known: Any
    prior: np.ndarray
    method: dict[str, Any]
    kalman: Any
    gravity: float = GRAVITY
    source: str = ""
    nuisance: dict[str, Any] = field(default_factory=lambda: dict(NUISANCE_DEFAULTS))
    bridge_measurement: dict[str, Any] | None = None
    joint: dict[str, Any] = field(default_factory=lambda: dict(JOINT_DEFAULTS))

    def to_dict(self) -> dict[str, Any]:
        """The resolved file as written beside results."""
        names = self.known.names  # the 19 unknowns (+ cu1, cu2 where identified)
        return {
            "known": {
                "M": self.known.M,
                "D": self.known.D,
                "length": self.known.length,
                "elements": self.known.n_elements,
                # Tyre damping only where given: files without it read and write as before.
                **{key: getattr(self.known, key) for key in ("cu1", "cu2") if getattr(self.known, key, 0.0)},
                # Supports only where not the default (rigid at both ends).
                **({} if self.known.simply_supported else {"supports": list(self.known.support_positions)}),
                **(
                    {}
                    if self.known.support_stiffness is None
                    else {"support_stiffness": list(self.known.support_stiffness)}
                ),
            },
            "prior": dict(zip(names, self.prior.tolist(), strict=True)),
            "method": dict(self.method),
            "nuisance": dict(self.nuisance),
            **({} if self.joint == JOINT_DEFAULTS else {"joint": dict(self.joint)}),
            "kalman": {
                "q": list(self.kalman.q),
                "r": list(self.kalman.r),
                "adaptive": self.kalman.adaptive,
                "smoother": self.kalman.smoother,
            },
            **(
                {}
                if self.bridge_measurement is None
                else {"bridge_measurement": dict(self.bridge_measurement)}
            ),
        }


def parse_identification(data: dict[str, Any], source: str = "<identification>") -> IdentificationConfig:
    """Validate a parsed identification table into an :class:`IdentificationConfig`."""
    from vbisi.inverse.objective import INPUT_METHODS, KALMAN_Q, KALMAN_R, KalmanOptions
    from vbisi.inverse.options import OPTIMIZERS
    from vbisi.model.params import Known

    s = _sections(
        data,
        source,
        ("known", "prior"),
        ("method", "kalman", "physics", "nuisance", "bridge_measurement", "joint"),
    )
    k = s["known"]
    k.check_keys(("M", "D", "length", "elements"), ("inertia_factor", *TYRE_DAMPING_KEYS, *SUPPORT_KEYS))
    n_el = k.integer("elements", minimum=1)
    if n_el > MAX_ELEMENTS:
        raise InputError(f"must be <= {MAX_ELEMENTS}, got {n_el}", source=source, field="known.elements")
    known = _wrap(
        source,
        "known",
        lambda: Known(
            M=k.number("M", positive=True),
            D=k.number("D", positive=True),
            length=k.number("length", positive=True),
            n_elements=n_el,
            inertia_factor=k.number("inertia_factor", default=1.0, positive=True),
            **{key: k.number(key, nonnegative=True) for key in TYRE_DAMPING_KEYS if key in k.data},
            **_supports(k),
        ),
    )
    p = s["prior"]
    p.check_keys(PRIOR_KEYS, TYRE_DAMPING_KEYS)
    tyre_prior = [key for key in TYRE_DAMPING_KEYS if key in p.data]
    if tyre_prior:
        # [prior] cu1, cu2: the tyre damping is identified (both, after the element stiffnesses).
        if len(tyre_prior) != len(TYRE_DAMPING_KEYS):
            missing = next(key for key in TYRE_DAMPING_KEYS if key not in p.data)
            raise InputError(
                "needs both cu1 and cu2 to identify the tyre damping (or neither)",
                source=source,
                field=f"prior.{missing}",
            )
        given = [key for key in TYRE_DAMPING_KEYS if key in k.data]
        if given:
            raise InputError(
                "the tyre damping is either known ([known] cu1, cu2) or identified ([prior] cu1, cu2), "
                "not both",
                source=source,
                field=f"known.{given[0]}",
            )
        known = dataclasses.replace(known, cu_identified=True)
    prior = [p.number(key, positive=key not in ("cs1", "cs2", "alpha", "beta")) for key in PRIOR_KEYS[:-1]]
    for key in ("cs1", "cs2", "alpha", "beta"):
        if p.number(key) <= 0:
            raise InputError(
                "must be > 0 (identification works on log-parameters)",
                source=source,
                field=f"prior.{key}",
            )
    prior += list(p.numbers("EI", n_el, positive=True))
    for key in tyre_prior:
        if p.number(key) <= 0:
            raise InputError(
                "must be > 0 (identification works on log-parameters; a known zero goes in [known])",
                source=source,
                field=f"prior.{key}",
            )
        prior.append(p.number(key))
    prior_arr = np.array(prior, dtype=float)
    if prior_arr[0] >= known.D:
        raise InputError(
            f"must be < the wheelbase D = {known.D:g} m ([known] D; both in m)",
            source=source,
            field="prior.d1",
        )
    if prior_arr[5] + prior_arr[6] >= known.M:
        raise InputError(
            f"mu1 + mu2 = {prior_arr[5] + prior_arr[6]:g} kg must be < the total mass M = {known.M:g} kg "
            "([known] M; both in kg, not tonnes)",
            source=source,
            field="prior.mu1",
        )

    method = dict(METHOD_DEFAULTS)
    method["prior_sigma"] = DEFAULT_PRIOR.to_dict()  # (a copy of its own)
    if "method" in s:
        m = s["method"]
        m.check_keys((), tuple(METHOD_DEFAULTS))
        if "input" in m.data:
            method["input"] = m.string("input", choices=INPUT_METHODS)
        if "optimizer" in m.data:
            method["optimizer"] = m.string("optimizer", choices=OPTIMIZERS)
        if "max_evaluations" in m.data:
            method["max_evaluations"] = m.integer("max_evaluations", minimum=1)
        if "start_spread" in m.data:
            spread = m.number("start_spread", nonnegative=True)
            if spread >= 1:
                raise InputError("must be < 1", source=source, field="method.start_spread")
            method["start_spread"] = spread
        for key in ("seed", "starts", "workers"):
            if key in m.data:
                method[key] = m.integer(key, minimum=0 if key == "seed" else 1)
        for key in ("highpass_hz", "lowpass_per_m"):
            if key in m.data:
                value = m.data[key]
                method[key] = None if value in (False, "none") else m.number(key, positive=True)
        if "detrend_degree" in m.data:
            method["detrend_degree"] = m.integer("detrend_degree", minimum=0)
        if "prior_sigma" in m.data:
            method["prior_sigma"] = _prior_sigma(m, len(prior_arr))
        if "weighting" in m.data:
            from vbisi.inverse.options import WEIGHTINGS

            method["weighting"] = m.string("weighting", choices=WEIGHTINGS)
        if "noise_rms" in m.data:
            value = m.data["noise_rms"]
            if value == "auto":
                method["noise_rms"] = "auto"
            elif value in (False, "none"):
                method["noise_rms"] = None
            else:
                method["noise_rms"] = list(m.numbers("noise_rms", 4, nonnegative=True))
        if "engine_lines" in m.data:
            value = m.data["engine_lines"]
            if value == "auto" or value is False or value == []:
                method["engine_lines"] = "auto" if value == "auto" else False
            elif isinstance(value, str) or value is True:
                raise InputError(
                    f'must be "auto", false or a list of frequencies in Hz, got {value!r}',
                    source=source,
                    field="method.engine_lines",
                )
            else:
                method["engine_lines"] = list(m.numbers("engine_lines", positive=True))

    kalman = KalmanOptions()
    if "kalman" in s:
        kk = s["kalman"]
        kk.check_keys((), ("q", "r", "adaptive", "smoother"))
        kalman = KalmanOptions(
            q=kk.numbers("q", 12, positive=True, allow_scalar=False) if "q" in kk.data else KALMAN_Q,
            r=kk.numbers("r", 8, positive=True, allow_scalar=False) if "r" in kk.data else KALMAN_R,
            adaptive=kk.boolean("adaptive", True),
            smoother=kk.boolean("smoother", True),
        )
    gravity = GRAVITY
    if "physics" in s:
        ph = s["physics"]
        ph.check_keys((), ("gravity",))
        gravity = ph.number("gravity", default=GRAVITY, positive=True)
    nuisance = dict(NUISANCE_DEFAULTS)
    if "nuisance" in s:
        nu = s["nuisance"]
        nu.check_keys((), tuple(NUISANCE_DEFAULTS))
        words = {"offset": ("free", "auto"), "latency": ("free", "auto"), "speed_scale": ("free",)}
        for key, allowed in words.items():
            if key in nu.data:
                value = nu.data[key]
                if isinstance(value, str) and value not in allowed:
                    raise InputError(
                        f"must be {' or '.join(repr(a) for a in allowed)} or a number, "
                        f"got {excerpt(repr(value))}",
                        source=nu.source,
                        field=nu.field(key),
                    )
                nuisance[key] = (
                    value if isinstance(value, str) else nu.number(key, positive=key == "speed_scale")
                )
            if key + "_sigma" in nu.data:
                nuisance[key + "_sigma"] = nu.number(key + "_sigma", positive=True)
        scale = nuisance["speed_scale"]
        if not isinstance(scale, str) and not 0.5 < scale < 2.0:
            raise InputError(
                f"must be in (0.5, 2), got {scale!r}", source=nu.source, field=nu.field("speed_scale")
            )
    bridge = _bridge_measurement(s["bridge_measurement"], source) if "bridge_measurement" in s else None
    joint = dict(JOINT_DEFAULTS)
    if "joint" in s:
        jt = s["joint"]
        jt.check_keys((), tuple(JOINT_DEFAULTS))
        if "road" in jt.data:
            value = jt.data["road"]
            if value not in ("own", "shared"):
                raise InputError(
                    f"must be 'own' or 'shared', got {excerpt(repr(value))}",
                    source=jt.source,
                    field=jt.field("road"),
                )
            joint["road"] = value
        if "speed_scale" in jt.data:
            value = jt.data["speed_scale"]
            if value not in JOINT_SPEED_SCALES:
                raise InputError(
                    f"must be 'auto' or 'fixed', got {excerpt(repr(value))}",
                    source=jt.source,
                    field=jt.field("speed_scale"),
                )
            joint["speed_scale"] = value
    config = IdentificationConfig(
        known, prior_arr, method, kalman, gravity, source, nuisance=nuisance, bridge_measurement=bridge,
        joint=joint,
    )  # fmt: skip
    check_identification_values(config)
    return config


def check_identification_values(config: IdentificationConfig) -> None:
    """An identification's ``[known]``, ``[prior]`` and residual band within the plausibility bounds.

    The same bounds as a scenario's (docs/interface.md, "Plausibility bounds"), plus
    ``highpass_hz <= 50 Hz`` and ``lowpass_per_m >= 0.01`` cycles/m; the band against a
    run's sampling is checked with the run (:func:`vbisi.model.plausibility.check_filter_band`).

    Raises
    ------
    InputError
        Naming the file and ``section.key``.
    """
    from vbisi.model.plausibility import HIGHPASS_MAX_HZ, LOWPASS_MIN_PER_M, check_prior

    src, known, m = config.source or None, config.known, config.method
    names = known.names
    if len(config.prior) == len(names):
        check_prior(names, config.prior, known, source=src)
    hp, lp = m.get("highpass_hz"), m.get("lowpass_per_m")
    if hp is not None and hp > HIGHPASS_MAX_HZ:
        raise InputError(
            f"must be <= {HIGHPASS_MAX_HZ:g} Hz (above the first frequency of any bridge), got {hp:g}",
            source=src,
            field="method.highpass_hz",
        )
    if lp is not None and lp < LOWPASS_MIN_PER_M:
        raise InputError(
            f"must be >= {LOWPASS_MIN_PER_M:g} cycles/m (a 100 m wavelength), got {lp:g} (cycles/m, not "
            "cycles/mm)",
            source=src,
            field="method.lowpass_per_m",
        )
    sigma = m.get("prior_sigma")
    widths = (
        sigma.values() if isinstance(sigma, dict) else sigma if isinstance(sigma, list | tuple) else [sigma]
    )
    for v in widths if sigma is not None else ():
        if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
            raise InputError(
                f'must be > 0, got {v!r}; for no prior give prior_sigma = "none" (None in Python)',
                source=src,
                field="method.prior_sigma",
            )
    unknown = sorted(set(sigma) - set(PRIOR_GROUPS)) if isinstance(sigma, dict) else []
    if unknown:
        raise InputError(
            f"unknown prior group {unknown[0]!r} (groups: {', '.join(PRIOR_GROUPS)})",
            source=src,
            field="method.prior_sigma",
        )


def _prior_sigma(m: _Section, n_parameters: int) -> float | list[float] | dict[str, float] | None:
    """``[method] prior_sigma``: a table of group widths (the structured prior, missing groups at
    their defaults), one width for every parameter or one per parameter (independent), or
    ``"none"`` (no prior). See :mod:`vbisi.inverse.prior`."""
    value = m.data["prior_sigma"]
    if isinstance(value, dict):
        table = _Section(value, "method.prior_sigma", m.source)
        table.check_keys((), PRIOR_GROUPS)
        return {**DEFAULT_PRIOR.to_dict(), **{k: table.number(k, positive=True) for k in value}}
    if not isinstance(value, bool) and value in (0, 0.0):
        # 0 read as "no prior" was a trap (a width of 0 would be an exact prior)
        raise InputError(
            'must be > 0 (a log-normal width, e.g. 0.12); for no prior say prior_sigma = "none"',
            source=m.source,
            field="method.prior_sigma",
        )
    if value in (False, "none"):
        return None
    if isinstance(value, list):
        return list(m.numbers("prior_sigma", n_parameters, positive=True, allow_scalar=False))
    return m.number("prior_sigma", positive=True)


def _bridge_measurement(sec, source: str) -> dict[str, Any]:
    """``[bridge_measurement]``: ``f1_hz`` and ``std_hz``, or ``file`` (a bridge-frequency JSON)."""
    import json

    sec.check_keys((), ("f1_hz", "std_hz", "file"))
    if "file" in sec.data:
        if "f1_hz" in sec.data or "std_hz" in sec.data:
            raise InputError(
                "give either file or f1_hz and std_hz", source=source, field="bridge_measurement.file"
            )
        key = "bridge_measurement.file"
        path = resolve_inside(sec.string("file"), Path(source).parent, source=source, field=key)
        raw = read_input_bytes(path, what="a bridge-frequency JSON file", max_bytes=MAX_TOML_BYTES)
        try:
            doc = json.loads(raw.decode("utf-8-sig"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError(
                f"not a bridge-frequency JSON file ({excerpt(exc, 160)})", source=str(path)
            ) from None
        if isinstance(doc, dict) and "f1_hz" not in doc and isinstance(doc.get("bridge_frequency"), dict):
            doc = doc["bridge_frequency"]  # a preprocessed session's summary.json
        values = {}
        for key in ("f1_hz", "std_hz"):
            v = doc.get(key) if isinstance(doc, dict) else None
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
                raise InputError(
                    f"needs a positive number (from `vbisi bridge-frequency --json`), got {excerpt(repr(v))}",
                    source=str(path),
                    field=key,
                )
            values[key] = float(v)
        return {**values, "file": str(path)}
    if "f1_hz" not in sec.data or "std_hz" not in sec.data:
        raise InputError("needs f1_hz and std_hz (Hz), or file", source=source, field="bridge_measurement")
    return {
        "f1_hz": sec.number("f1_hz", positive=True),
        "std_hz": sec.number("std_hz", positive=True),
        "file": None,
    }


def load_identification(path: str | Path) -> IdentificationConfig:
    """Read and validate an identification TOML file."""
    path = Path(path)
    return parse_identification(read_toml(path), str(path))
