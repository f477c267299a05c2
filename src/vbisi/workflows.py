"""Orchestration shared by the CLI, ``vbisi demo`` and ``vbisi validate`` (an edge module).

Each workflow loads nothing by itself from the command line: it takes resolved configuration
objects, calls the numerical core and returns results; writers put them into files.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.bridge import natural_frequencies
from vbisi.config import RoadSpec, Scenario
from vbisi.errors import InputError
from vbisi.io import write_csv, write_json
from vbisi.simulate import SimulationResult, add_noise, constant_speed_path, simulate
from vbisi.vehicle import half_car

ACC_CHANNELS = ("acc_s1", "acc_s2", "acc_u1", "acc_u2")
DOF_NAMES = ("z_s1", "z_s2", "z_u1", "z_u2")
ROAD_MARGIN = 1.0  # m of road generated beyond the axles' reach


def build_road(spec: RoadSpec, x_min: float, x_max: float):
    """The road profile of a scenario covering ``[x_min, x_max]`` (m)."""
    from vbisi import road as road_mod

    if spec.kind == "smooth":
        return road_mod.smooth_road(x_min - ROAD_MARGIN, x_max + ROAD_MARGIN)
    if spec.kind == "iso8608":
        rng = np.random.default_rng(spec.seed)
        return road_mod.iso8608_profile(
            spec.road_class, x_min - ROAD_MARGIN, x_max + ROAD_MARGIN, rng, **spec.options
        )
    from vbisi.io_profiles import read_profile_csv

    profile = read_profile_csv(spec.path)
    if profile.x_min > x_min + 1e-9 or profile.x_max < x_max - 1e-9:
        raise InputError(
            f"the road profile covers {profile.x_min:g}..{profile.x_max:g} m but the run needs "
            f"{x_min:g}..{x_max:g} m (both axles, from x_start - D to x_end + D)",
            source=str(spec.path),
            field="road.path",
        )
    return profile


@dataclass(frozen=True)
class Crossing:
    """A simulated crossing with its measured (noisy) accelerations.

    Attributes
    ----------
    scenario : Scenario
    result : SimulationResult
    acc : ndarray, shape (n_steps, 4)
        Measured accelerations (noise included), m/s^2.
    road : RoadProfile
    """

    scenario: Scenario
    result: SimulationResult
    acc: np.ndarray
    road: Any

    def columns(self) -> dict[str, np.ndarray]:
        """The run.csv columns (INTERFACE.md)."""
        res = self.result
        cols: dict[str, np.ndarray] = {"t": res.t, "x1": res.x_axles[:, 0], "x2": res.x_axles[:, 1]}
        cols.update({name: self.acc[:, i] for i, name in enumerate(ACC_CHANNELS)})
        cols.update({name: res.z[:, i] for i, name in enumerate(DOF_NAMES)})
        cols.update({"u1": res.u[:, 0], "u2": res.u[:, 1], "r1": res.r[:, 0], "r2": res.r[:, 1]})
        cols.update({"V1": res.V[:, 0], "V2": res.V[:, 1], "y_mid": res.y_mid})
        return cols

    def truth(self) -> dict[str, Any]:
        """The truth.json document."""
        res = self.result
        return {
            "scenario": self.scenario.to_dict(),
            "known": {
                "M": self.scenario.vehicle.total_mass,
                "D": self.scenario.vehicle.wheelbase,
                "length": self.scenario.beam.length,
                "elements": self.scenario.beam.n_elements,
            },
            "bridge_frequencies_hz": natural_frequencies(self.scenario.beam, 5).tolist(),
            "vehicle_frequencies_hz": half_car(self.scenario.vehicle)
            .natural_frequencies()
            .tolist(),
            "coupling_iterations": res.iterations,
            "coupling_residuals": list(res.residuals),
            "n_steps": int(res.t.size),
            "wall_s": res.wall_s,
        }


def simulate_scenario(scenario: Scenario, callback=None) -> Crossing:
    """Simulate a scenario file's crossing and add its measurement noise."""
    run, vehicle = scenario.run, scenario.vehicle
    D = vehicle.wheelbase
    path = constant_speed_path(run.speed, run.dt, run.x_start, run.x_end, D)
    road = build_road(scenario.road, run.x_start - D, float(path.x[-1]))
    matrices = half_car(vehicle, run.gravity)
    result: SimulationResult = simulate(
        matrices,
        scenario.beam,
        road,
        path,
        tol=run.coupling_tol,
        max_iter=run.max_iterations,
        callback=callback,
    )
    rng = np.random.default_rng(run.noise_seed)
    acc = add_noise(result.zdd, np.asarray(run.noise_rms), rng)
    return Crossing(scenario, result, acc, road)


def write_crossing(out: Path, crossing: Crossing) -> list[Path]:
    """Write ``run.csv`` and ``truth.json`` into ``out`` (atomically, each whole or absent)."""
    run_csv, truth_json = out / "run.csv", out / "truth.json"
    write_csv(run_csv, crossing.columns())
    write_json(truth_json, crossing.truth())
    return [run_csv, truth_json]
