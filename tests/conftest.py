"""Shared fixtures: simulated crossings of the paper's case (cached per session)."""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

from vbisi.config import parse_scenario
from vbisi.objective import Measurement
from vbisi.params import Known, pack


def paper_data(**run_changes):
    from vbisi.cli import _preset_text

    data = tomllib.loads(_preset_text("paper"))
    for key, value in run_changes.items():
        if key == "road":
            data["road"] = value
        else:
            data["run"][key] = value
    return data


def simulate_paper(**run_changes):
    from vbisi.workflows import simulate_scenario

    sc = parse_scenario(paper_data(coupling_tol=1e-12, **run_changes))
    return simulate_scenario(sc)


@dataclasses.dataclass(frozen=True)
class Case:
    crossing: object
    measurement: Measurement
    known: Known
    truth: np.ndarray


def _case(crossing, acc=None):
    res = crossing.result
    sc = crossing.scenario
    m = Measurement(res.t, res.x_axles, crossing.acc if acc is None else acc)
    return Case(crossing, m, Known.from_truth(sc.vehicle, sc.beam), pack(sc.vehicle, sc.beam))


@pytest.fixture(scope="session")
def paper_case():
    """The paper's case, noise-free, default speed (front-rear shift not a whole number of samples)."""
    return _case(simulate_paper())


@pytest.fixture(scope="session")
def paper_case_aligned():
    """Smooth rigid road and a speed at which the wheelbase is exactly 600 samples."""
    return _case(simulate_paper(speed=4.85 / 600 / 1e-3, road={"kind": "iso8608", "class": "A", "seed": 1}))
