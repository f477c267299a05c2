"""Simulated bridge lives: a healthy period, then damage; many varied crossings (docs/monitoring.md).

A life is a list of planned crossings (:func:`plan_life`), each a full scenario: the base
scenario with

- the crossing's speed drawn uniformly in ``speed_range``;
- the vehicle's loading: the body mass ``ms`` times U(1 - mass_spread, 1 + mass_spread);
- its own road seed and noise seed;
- the season: temperature ``T = T_mean - T_amp cos(2 pi day / 365.25)`` (coldest at the start
  of the year) and every element's EI times ``g(T)^2`` with ``g(T) = 1 - A (T - T_mean) / T_amp``,
  so that f1 swings by +-A (``seasonal_f1``); the recorded temperature has a sensor error;
- after ``months_healthy`` months, the named damage (``[bridge] damage`` entries).

:func:`simulate_life_crossing` simulates one planned crossing and adds white noise of
``noise_fraction`` times each acceleration channel's RMS. The planning is pure; the simulation
calls the simulator; :func:`write_life` (an edge) writes each crossing's ``run.csv``,
``truth.json`` and ``crossing.json`` for ``vbisi batch`` and ``vbisi monitor add``.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.config import Scenario
from vbisi.monitor.damage import damage_factors

__all__ = ["LifeCrossing", "LifeSpec", "plan_life", "simulate_life_crossing", "write_life"]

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
        ``[bridge] damage`` entries that start after the healthy period.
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
    dmg = damage_factors(list(spec.damage), beam.length, beam.n_elements)
    days = np.concatenate(
        [np.sort(m * MONTH_DAYS + rng.uniform(0, MONTH_DAYS, spec.per_month)) for m in range(months)]
    )
    T, factor = season(days, spec)
    out = []
    for i, day in enumerate(days):
        damaged = day >= spec.months_healthy * MONTH_DAYS
        ei = np.asarray(beam.EI) * factor[i] * (dmg if damaged else 1.0)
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


def simulate_life_crossing(c: LifeCrossing):
    """Simulate a planned crossing; noise of ``noise_fraction`` x each channel's RMS.

    Returns
    -------
    vbisi.workflows.Crossing
        ``acc`` holds the noisy accelerations.
    """
    from vbisi.simulate import add_noise
    from vbisi.workflows import simulate_scenario

    cr = simulate_scenario(c.scenario)
    rms = np.sqrt(np.mean(cr.result.zdd**2, axis=0))
    acc = add_noise(cr.result.zdd, c.noise_fraction * rms, np.random.default_rng(c.noise_seed))
    return dataclasses.replace(cr, acc=acc)


def identification_text(base: Scenario, c: LifeCrossing) -> str:
    """The identification TOML of a crossing: the blueprint (healthy base bridge) as the prior,
    the loaded vehicle's total mass as known."""
    from vbisi.config import identification_template

    return identification_template(c.scenario.vehicle, base.beam)


def write_life(
    out: str | Path, base: Scenario, crossings: Sequence[LifeCrossing], *, bridge: str
) -> list[Path]:
    """Simulate and write each crossing into ``out/crossing_NNNN/`` (an edge function).

    Each folder gets ``run.csv``, ``truth.json``, ``crossing.json`` (time, recorded temperature,
    bridge) and ``identification.toml`` (blueprint prior, the loaded mass known).

    Returns
    -------
    list of Path
        The run files.
    """
    from vbisi.io import atomic_write_text, prepare_out_dir, write_json
    from vbisi.workflows import write_crossing

    root = prepare_out_dir(out)
    runs = []
    for c in crossings:
        folder = root / f"crossing_{c.index:04d}"
        folder.mkdir(exist_ok=True)
        write_crossing(folder, simulate_life_crossing(c))
        atomic_write_text(folder / "identification.toml", identification_text(base, c))
        write_json(
            folder / "crossing.json",
            {"time": c.time.isoformat() + "Z", "temperature": round(c.temperature, 2), "bridge": bridge},
        )
        runs.append(folder / "run.csv")
    return runs
