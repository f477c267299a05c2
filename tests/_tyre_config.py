"""The identification file of a tyre-damped truck's shared-road campaign, as a user would write it
(TOML through the real parser), for the campaign tests (test_tyre_campaign.py,
test_tyre_joint_info.py)."""

from __future__ import annotations

import json
import tomllib

import numpy as np

from vbisi.io.config import parse_identification
from vbisi.model.params import Beam, HalfCar, parameter_names


def shared_road_config(vehicle: HalfCar, beam: Beam, prior: np.ndarray, *, identified: bool, source: str):
    """``[known]`` the truck's mass, wheelbase (and pitch inertia factor where it is not 1) and
    the bridge's span and elements; ``[prior]`` ``prior`` (the 19 + 2 values of
    ``parameter_names(..., tyre_damping=True)``, the tyre dampings left out unless ``identified``);
    ``[joint] road = "shared"``."""
    names = parameter_names(beam.n_elements, tyre_damping=True)
    p = dict(zip(names, np.asarray(prior).tolist(), strict=True))
    if not identified:
        del p["cu1"], p["cu2"]
    known = {"M": vehicle.total_mass, "D": vehicle.wheelbase}
    known.update(length=beam.length, elements=beam.n_elements)
    factor = vehicle.pitch_inertia / (vehicle.ms * vehicle.d1 * vehicle.d2)
    if abs(factor - 1.0) > 1e-12:
        known["inertia_factor"] = factor
    tab = {k: v for k, v in p.items() if not k.startswith("EI_")}
    tab["EI"] = [p[f"EI_{j + 1}"] for j in range(beam.n_elements)]
    tables = {"known": known, "prior": tab, "joint": {"road": "shared"}}
    text = "\n".join(
        f"[{sec}]\n" + "\n".join(f"{k} = {json.dumps(v)}" for k, v in d.items()) for sec, d in tables.items()
    )
    return parse_identification(tomllib.loads(text), source)
