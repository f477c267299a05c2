"""Shared fixtures: simulated crossings of the paper's case (cached per session)."""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

from vbisi.inverse.objective import Measurement
from vbisi.io.config import parse_scenario
from vbisi.model.params import Known, pack


def paper_data(**run_changes):
    from vbisi.cli.commands import _preset_text

    data = tomllib.loads(_preset_text("paper"))
    for key, value in run_changes.items():
        if key == "road":
            data["road"] = value
        else:
            data["run"][key] = value
    return data


def simulate_paper(**run_changes):
    from vbisi.app.workflows import simulate_scenario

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


# A small scenario shared by the reliability and bad-input suites.
SMALL = {
    "length = 30.0": "length = 10.0",
    "elements = 7 ": "elements = 3 ",
    "x_start = -3.0": "x_start = -6.0",
    "x_end = 33.0": "x_end = 12.0",
    "dt = 1.0e-3": "dt = 2.0e-3",
}


def small_scenario_text(**replace: str) -> str:
    """The paper's vehicle on a 10 m, 3-element bridge: ~1,400 rows at 500 Hz."""
    from vbisi.cli.commands import _preset_text

    text = _preset_text("paper")
    for a, b in {**SMALL, **replace}.items():
        assert a in text, a
        text = text.replace(a, b)
    return text
