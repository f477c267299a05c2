"""A campaign of a tyre-damped truck: the joint fit identifies the shared tyre damping (issue 27).

Four crossings of the 20 m bridge of the robustness grid by a 13.7 t truck with tyre dampers
(``cu = 1e4 N s/m`` per axle, ``benchmarks/bench_tyre.py``'s ``truck``) over one ISO 8608 class A
road, each at its own speed, made by the independent generator (:mod:`vbisi.synth.independent`:
a monolithic full-FE model with the dampers' convective term, not vbisi's simulator), cut as
preprocessing cuts a run, white noise 0.02 / 0.05 m/s^2 on body / axles, the positions of each
shifted by a GPS-like bias. Identified as ``vbisi batch --joint`` does with ``[joint] road =
"shared"`` (:func:`vbisi.app.workflows.identify_runs`), the prior the truth x U(0.8, 1.2) per
value (cu's included), once with ``[prior] cu1, cu2`` and once with the tyres as pure springs
(the model before issue 27). Single crossings of this kind do not determine ``cu``
(``docs/method.md``); the campaign's joint fit is held to: not a misfit, f1's and each cu's
intervals holding the truth, a determined cu within 10 %; and the pure-spring joint on the same
data worse (a misfit, or f1 further off), so the test fails on a wrong tyre model. The same
campaign cut where its GPS says, with biases spread wider than the shared road's margin, is held
to the same (the shared road's grid at the registered offsets).
"""

from __future__ import annotations

import dataclasses
import functools
import json

import numpy as np
import pytest

from _tyre_config import shared_road_config
from vbisi.experiments.robustness import BRIDGES, LEAD, NOISE
from vbisi.inverse.objective import Measurement
from vbisi.model.params import TRUCK_VEHICLE, pack

pytestmark = pytest.mark.slow

CU = 1.0e4
"""Tyre damping per axle, N s/m."""
TRUCK = dataclasses.replace(TRUCK_VEHICLE, cu1=CU, cu2=CU)
BRIDGE = "L20-6.0Hz"
SPEEDS = (7.4, 8.3, 9.1, 10.0)
"""The crossings' speeds, m/s."""
BIASES = (0.31, -0.22, 0.45, -0.4)
"""The crossings' position errors, m (a GPS bias each)."""


WIDE_BIASES = (1.2, -0.9, 0.35, -0.5)
"""Position errors spread 2.1 m (field GPS biases), for runs cut where their GPS says."""


@functools.cache
def campaign(cut_measured: bool = False) -> tuple[list[Measurement], float]:
    """The crossings' measurements and the generator's fine-mesh f1 (Hz): each run cut at true
    positions and then biased by :data:`BIASES`, or (``cut_measured``) biased by
    :data:`WIDE_BIASES` and cut at its measured positions, as preprocessing cuts field runs."""
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import exact_run

    beam = BRIDGES[BRIDGE]
    road = iso8608_profile("A", -60.0, beam.length + 60.0, np.random.default_rng(27), band=(0.01, 4.0))
    room = 2.0 if cut_measured else 0.0
    out, f1 = [], 0.0
    for k, (v, b) in enumerate(zip(SPEEDS, WIDE_BIASES if cut_measured else BIASES, strict=True)):
        res = simulate_crossing(TRUCK, beam, road, v, x_start=-25.0 - room, x_after=LEAD + 5.0 + room)
        f1 = float(res.truth["bridge_frequencies_hz"][0])
        cols = exact_run(
            res, beam.length, lead=LEAD + room, noise_rms=NOISE, rng=np.random.default_rng(270 + k)
        )
        x = np.column_stack([cols["x1"], cols["x2"]]) + b
        keep = (x[:, 0] >= -LEAD) & (x[:, 1] <= beam.length + LEAD) if cut_measured else slice(None)
        acc = np.column_stack([cols[c] for c in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")])
        t = cols["t"][keep] - cols["t"][keep][0]
        out.append(Measurement(t, x[keep], acc[keep], source=f"crossing-{k}"))
    return out, f1


def config(identified: bool):
    """The identification file a user would write (TOML text), cu in ``[prior]`` or not at all."""
    beam = BRIDGES[BRIDGE]
    truth = pack(TRUCK, beam, tyre_damping=True)
    prior = truth * np.random.default_rng(2700).uniform(0.8, 1.2, truth.size)
    return shared_road_config(TRUCK, beam, prior, identified=identified, source="<test_tyre_campaign>")


@functools.cache
def fit(identified: bool, cut_measured: bool = False) -> dict:
    from vbisi.app.workflows import identify_runs, result_document

    runs, _ = campaign(cut_measured)
    cfg = config(identified)
    return result_document(identify_runs(runs, cfg), cfg, source=[r.source for r in runs])


def _status(doc: dict) -> str:
    fq = doc["fit_quality"]
    return fq if isinstance(fq, str) else str(fq["status"])


def _holds_the_truth(doc: dict, f1_true: float) -> None:
    """Not a misfit; f1's and each cu's intervals hold the truth; a determined cu within 10 %."""
    print(json.dumps({k: doc[k] for k in ("fit_quality", "bridge_frequencies_hz")}, default=str))
    assert _status(doc) != "misfit"
    lo, hi = doc["uncertainty"]["f1_hz"]["ci95"]
    assert lo <= f1_true <= hi
    for key in ("cu1", "cu2"):
        e = doc["uncertainty"]["parameters"][key]
        print(key, doc["parameters"][key] / CU - 1, e["rel_std"], e["determined"])
        assert e["ci95"][0] <= CU <= e["ci95"][1]
        if e["determined"]:
            assert abs(doc["parameters"][key] / CU - 1) <= 0.1


def test_the_joint_fit_identifies_the_shared_tyre_damping():
    _, f1_true = campaign()
    _holds_the_truth(fit(True), f1_true)


def test_pure_spring_tyres_fit_the_same_campaign_worse():
    _, f1_true = campaign()
    damped, springs = fit(True), fit(False)
    print(json.dumps({k: springs[k] for k in ("fit_quality", "bridge_frequencies_hz")}, default=str))

    def err(doc):
        return abs(doc["bridge_frequencies_hz"][0] / f1_true - 1)

    assert _status(springs) == "misfit" or err(springs) > err(damped)


def test_runs_cut_where_their_gps_says_share_their_road():
    """Runs cut at the same measured positions with biases spread 2.1 m, wider than the shared
    road's margin: the block's grid follows the registered offsets, so no run's road is read
    past its end (before, such a field-like campaign's joint was misfit 2.69x with cu -70 %)."""
    _, f1_true = campaign(True)
    _holds_the_truth(fit(True, True), f1_true)
