"""Simulated bridge lives: a healthy period, then damage; many varied crossings (docs/monitoring.md).

A life is a list of planned crossings (:func:`plan_life`), each a full scenario: the base
scenario with

- the crossing's speed drawn uniformly in ``speed_range``;
- the vehicle's loading: the body mass ``ms`` times U(1 - mass_spread, 1 + mass_spread);
- its own road seed and noise seed;
- the season: temperature ``T = T_mean - T_amp cos(2 pi day / 365.25)`` (coldest at the start
  of the year) and every element's EI times ``g(T)^2`` with ``g(T) = 1 - A (T - T_mean) / T_amp``,
  so that f1 swings by +-A (``seasonal_f1``); the recorded temperature has a sensor error;
- the named damage (``[bridge] damage`` entries), each from its own ``month`` (months from the
  start; default ``months_healthy``).

:func:`simulate_life_crossing` simulates one planned crossing -- with vbisi's simulator
(``generator="fast"``) or with the independent generator (``"independent"``:
:mod:`vbisi.synth.independent`, a monolithic full-FE model with another integrator, about 10 times
slower) -- and adds white noise of ``noise_fraction`` times each acceleration channel's RMS.
The planning is pure; the simulation calls a simulator; :func:`write_life` (an edge) writes
each crossing's ``run.csv``, ``truth.json`` and ``crossing.json`` for ``vbisi batch`` and
``vbisi monitor add``.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.io.config import Scenario
from vbisi.model.damage import damage_factors
from vbisi.model.params import CHANNELS

__all__ = [
    "GENERATORS",
    "LifeCrossing",
    "LifeSpec",
    "damage_onsets",
    "plan_life",
    "simulate_life_crossing",
    "write_life",
]

GENERATORS = ("fast", "independent")
"""Simulators of a life's crossings: vbisi's own, or :mod:`vbisi.synth.independent`."""

YEAR_DAYS = 365.25
MONTH_DAYS = YEAR_DAYS / 12


@dataclass(frozen=True)
class LifeSpec:
    """How a bridge's life is simulated.

    Attributes
    ----------
    months_healthy, months_damaged : int
        Length of the healthy period and of the damaged one after it.
    per_month : int
        Crossings a month (at uniformly random times within it).
    damage : tuple of mappings
        ``[bridge] damage`` entries; each starts at its ``month`` key (months from the start,
        a whole number), else after the healthy period.
    speed_range : (float, float)
        m/s.
    mass_spread : float
        Relative spread of the body mass (loading), uniform.
    noise_fraction : float
        Sensor noise as a fraction of each acceleration channel's RMS.
    seasonal_f1 : float
        Amplitude of the seasonal f1 swing (0.03: +-3 %); 0 for none.
    temperature_mean, temperature_amplitude, temperature_error : float
        deg C: seasonal mean and amplitude, and the recorded temperature's error (sd).
    start : str
        ISO date of the first month.
    seed : int
    """

    months_healthy: int = 12
    months_damaged: int = 6
    per_month: int = 20
    damage: tuple[Mapping[str, Any], ...] = ()
    speed_range: tuple[float, float] = (7.0, 10.0)
    mass_spread: float = 0.10
    noise_fraction: float = 0.05
    seasonal_f1: float = 0.0
    temperature_mean: float = 10.0
    temperature_amplitude: float = 12.0
    temperature_error: float = 0.5
    start: str = "2024-01-01"
    seed: int = 0


@dataclass(frozen=True)
class LifeCrossing:
    """One planned crossing of a life.

    Attributes
    ----------
    index : int
    time : datetime.datetime
        UTC.
    day : float
        Days since the life's start.
    temperature : float
        Recorded temperature, deg C (sensor error included).
    temperature_factor : float
        The season's factor on every EI (``g(T)^2``, true temperature).
    damaged : bool
    scenario : Scenario
        The full scenario of this crossing (noise is added by :func:`simulate_life_crossing`).
    noise_fraction : float
    noise_seed : int
    """

    index: int
    time: dt.datetime
    day: float
    temperature: float
    temperature_factor: float
    damaged: bool
    scenario: Scenario
    noise_fraction: float
    noise_seed: int


def season(day: np.ndarray, spec: LifeSpec) -> tuple[np.ndarray, np.ndarray]:
    """True temperature (deg C) and the EI factor ``g(T)^2`` on given days."""
    day = np.asarray(day, float)
    T = spec.temperature_mean - spec.temperature_amplitude * np.cos(2 * np.pi * day / YEAR_DAYS)
    g = 1.0 - spec.seasonal_f1 * (T - spec.temperature_mean) / spec.temperature_amplitude
    return T, g**2


def damage_onsets(spec: LifeSpec) -> list[tuple[int, dict[str, Any]]]:
    """Each damage entry's onset month and the entry without its ``month`` key.

    Raises
    ------
    InputError
        A ``month`` that is not a whole number in ``0 .. months - 1``.
    """
    from vbisi.errors import InputError

    months = spec.months_healthy + spec.months_damaged
    out = []
    for i, entry in enumerate(spec.damage):
        if not isinstance(entry, Mapping):
            raise InputError(
                "must be a table such as {element = 4, factor = 0.9}", field=f"bridge.damage[{i}]"
            )
        d = dict(entry)
        m = d.pop("month", spec.months_healthy)
        if isinstance(m, bool) or not isinstance(m, int) or not 0 <= m < max(months, 1):
            raise InputError(
                f"must be a whole month 0..{max(months - 1, 0)} of the life, got {m!r}",
                field=f"bridge.damage[{i}].month",
            )
        out.append((m, d))
    return out


def plan_life(base: Scenario, spec: LifeSpec) -> list[LifeCrossing]:
    """Plan every crossing of a life (pure: no simulation).

    Parameters
    ----------
    base : Scenario
        The bridge and vehicle as built (healthy, at the mean temperature).
    spec : LifeSpec

    Returns
    -------
    list of LifeCrossing
        In time order.
    """
    rng = np.random.default_rng(spec.seed)
    start = dt.datetime.fromisoformat(spec.start)
    months = spec.months_healthy + spec.months_damaged
    beam = base.beam
    onsets = damage_onsets(spec)
    factors = [(m, damage_factors([d], beam.length, beam.n_elements)) for m, d in onsets]
    days = np.concatenate(
        [np.sort(m * MONTH_DAYS + rng.uniform(0, MONTH_DAYS, spec.per_month)) for m in range(months)]
    )
    T, factor = season(days, spec)
    out = []
    for i, day in enumerate(days):
        dmg = np.ones(beam.n_elements)
        for m, f in factors:
            if day >= m * MONTH_DAYS:
                dmg = dmg * f
        damaged = bool(np.any(dmg != 1.0))
        ei = np.asarray(beam.EI) * factor[i] * dmg
        speed = float(rng.uniform(*spec.speed_range))
        ms = base.vehicle.ms * float(rng.uniform(1 - spec.mass_spread, 1 + spec.mass_spread))
        road_seed, noise_seed = (int(v) for v in rng.integers(0, 2**31 - 1, 2))
        sc = dataclasses.replace(
            base,
            vehicle=dataclasses.replace(base.vehicle, ms=ms),
            beam=dataclasses.replace(beam, EI=tuple(float(v) for v in ei)),
            road=dataclasses.replace(base.road, seed=road_seed),
            run=dataclasses.replace(base.run, speed=speed, noise_rms=(0.0,) * 4, noise_seed=noise_seed),
        )
        out.append(
            LifeCrossing(
                index=i,
                time=start + dt.timedelta(days=float(day)),
                day=float(day),
                temperature=float(T[i] + rng.normal(0.0, spec.temperature_error)),
                temperature_factor=float(factor[i]),
                damaged=bool(damaged),
                scenario=sc,
                noise_fraction=spec.noise_fraction,
                noise_seed=noise_seed,
            )
        )
    return out


def simulate_life_crossing(c: LifeCrossing, generator: str = "fast"):
    """Simulate a planned crossing; noise of ``noise_fraction`` x each channel's RMS.

    Parameters
    ----------
    c : LifeCrossing
    generator : {"fast", "independent"}
        vbisi's simulator, or :func:`vbisi.synth.independent.simulate_crossing` (the same bridge,
        vehicle, road and speed; started 40 m before the bridge with the road faded in, cut
        to the scenario's run window: front axle from ``x_start``, rear axle to
        ``length - x_start``).

    Returns
    -------
    vbisi.app.workflows.Crossing or IndependentCrossing
        ``acc`` holds the noisy accelerations; ``columns()`` and ``truth()`` give the run.csv
        columns and the truth.json document.
    """
    from vbisi.model.simulation import add_noise

    if generator == "independent":
        return _simulate_independent(c)
    if generator != "fast":
        raise ValueError(f"generator must be one of {GENERATORS}, got {generator!r}")
    from vbisi.app.workflows import simulate_scenario

    cr = simulate_scenario(c.scenario)
    rms = np.sqrt(np.mean(cr.result.zdd**2, axis=0))
    acc = add_noise(cr.result.zdd, c.noise_fraction * rms, np.random.default_rng(c.noise_seed))
    return dataclasses.replace(cr, acc=acc)


@dataclass(frozen=True)
class IndependentCrossing:
    """A crossing made by the independent generator, cut like a scenario's run.

    Attributes
    ----------
    t : ndarray (n,)
    x_axles : ndarray (n, 2)
    acc : ndarray (n, 4)
        Noisy accelerations, m/s^2.
    truth_doc : dict
    """

    t: np.ndarray
    x_axles: np.ndarray
    acc: np.ndarray
    truth_doc: dict[str, Any]

    def columns(self) -> dict[str, np.ndarray]:
        """The run.csv columns (``t, x1, x2, acc_s1..acc_u2``)."""

        cols = {"t": self.t, "x1": self.x_axles[:, 0], "x2": self.x_axles[:, 1]}
        cols.update({name: self.acc[:, i] for i, name in enumerate(CHANNELS)})
        return cols

    def truth(self) -> dict[str, Any]:
        """The truth.json document."""
        return self.truth_doc


def _simulate_independent(c: LifeCrossing) -> IndependentCrossing:
    from vbisi.app.workflows import build_road
    from vbisi.model.simulation import add_noise
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import exact_run

    sc = c.scenario
    beam, vehicle = sc.beam, sc.vehicle
    lead = -float(sc.run.x_start)
    road = build_road(sc.road, -45.0 - vehicle.wheelbase, beam.length + vehicle.wheelbase + 45.0)
    speed = sc.run.speed if np.isscalar(sc.run.speed) else sc.run.speed[0]
    res = simulate_crossing(
        vehicle,
        beam,
        road,
        float(speed),
        x_start=-40.0,
        x_after=lead + 10.0,
        dt=sc.run.dt,
        gravity=sc.run.gravity,
    )
    cols = exact_run(res, beam.length, lead=lead)
    acc = np.column_stack([cols[k] for k in CHANNELS])
    rms = np.sqrt(np.mean(acc**2, axis=0))
    acc = add_noise(acc, c.noise_fraction * rms, c.noise_seed)
    truth = dict(res.truth)
    truth["known"] = {
        "M": vehicle.total_mass,
        "D": vehicle.wheelbase,
        "length": beam.length,
        "elements": beam.n_elements,
    }
    truth["noise_fraction"] = c.noise_fraction
    return IndependentCrossing(cols["t"], np.column_stack([cols["x1"], cols["x2"]]), acc, truth)


def identification_text(base: Scenario, c: LifeCrossing) -> str:
    """The identification TOML of a crossing: the blueprint (healthy base bridge) as the prior,
    the loaded vehicle's total mass as known."""
    from vbisi.io.templates import identification_template

    return identification_template(c.scenario.vehicle, base.beam)


def write_life(
    out: str | Path,
    base: Scenario,
    crossings: Sequence[LifeCrossing],
    *,
    bridge: str,
    temperature: bool = True,
    generator: str = "fast",
    callback=None,
) -> list[Path]:
    """Simulate and write each crossing into ``out/crossing_NNNN/`` (an edge function).

    Each folder gets ``run.csv`` (with a ``temperature`` column when ``temperature``),
    ``truth.json`` (plus ``life`` with the crossing's true EI, season factor and damage state),
    ``crossing.json`` (time, bridge, direction 1, and the recorded temperature when
    ``temperature``) and ``identification.toml`` (blueprint prior, the loaded mass known).
    ``out/identification.toml`` is the blueprint with the nominal mass (for ``vbisi batch``,
    which takes one configuration).

    Returns
    -------
    list of Path
        The run files.
    """
    from vbisi.io.files import atomic_write_text, prepare_out_dir, write_csv, write_json
    from vbisi.io.templates import identification_template

    root = prepare_out_dir(out)
    atomic_write_text(root / "identification.toml", identification_template(base.vehicle, base.beam))
    runs = []
    for k, c in enumerate(crossings):
        folder = root / f"crossing_{c.index:04d}"
        folder.mkdir(exist_ok=True)
        cr = simulate_life_crossing(c, generator)
        cols = cr.columns()
        if temperature:
            cols["temperature"] = np.full(np.asarray(cols["t"]).size, round(c.temperature, 2))
        truth = cr.truth()
        truth["life"] = {
            "generator": generator,
            "EI": list(c.scenario.beam.EI),
            "temperature_true_factor": c.temperature_factor,
            "damaged": c.damaged,
            "speed": c.scenario.run.speed,
            "ms": c.scenario.vehicle.ms,
        }
        write_csv(folder / "run.csv", cols)
        write_json(folder / "truth.json", truth)
        atomic_write_text(folder / "identification.toml", identification_text(base, c))
        meta: dict[str, Any] = {"time": c.time.isoformat() + "Z", "bridge": bridge, "direction": 1}
        if temperature:
            meta["temperature"] = round(c.temperature, 2)
        write_json(folder / "crossing.json", meta)
        runs.append(folder / "run.csv")
        if callback is not None:
            callback(k + 1, len(crossings))
    return runs
