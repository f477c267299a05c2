"""Crossings of the 20 m bridge by the stiff truck from the independent generator
(:mod:`vbisi.synth.independent`, not vbisi's simulator), over one ISO 8608 class A road: a
campaign for the joint-fit tests that hold vbisi to data it did not make."""

from __future__ import annotations

import numpy as np

from vbisi.experiments import robustness as R
from vbisi.inverse.objective import Measurement
from vbisi.model.params import Known, pack
from vbisi.model.road import iso8608_profile
from vbisi.synth.independent import simulate_crossing
from vbisi.synth.independent_raw import exact_run


def generator_crossings(biases, speeds, noise, *, road_seed, noise_seed, band=(0.01, 4.0), source="c"):
    """The crossings' measurements at ``speeds`` (m/s), cut as preprocessing cuts them, white noise
    ``noise`` (m/s^2 per channel; seeded ``noise_seed + k``), positions shifted by ``biases`` (m);
    the road seeded ``road_seed`` with wavenumbers in ``band`` (cycles/m).

    Returns ``(measurements, truth, f1, known)``: the true parameter vector, the generator's own
    fine-mesh f1 (Hz) and the knowns of the truth.
    """
    veh, beam = R.VEHICLES["stiff"], R.BRIDGES["L20-6.0Hz"]
    road = iso8608_profile("A", -40.0, beam.length + 60.0, np.random.default_rng(road_seed), band=band)
    out, f1 = [], None
    for k, (b, v) in enumerate(zip(biases, speeds, strict=True)):
        res = simulate_crossing(veh, beam, road, v, x_start=-20.0, x_after=12.0)
        f1 = float(res.truth["bridge_frequencies_hz"][0])
        cols = exact_run(
            res, beam.length, lead=8.0, noise_rms=noise, rng=np.random.default_rng(noise_seed + k)
        )
        x = np.column_stack([cols["x1"], cols["x2"]]) + b
        acc = np.column_stack([cols[c] for c in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")])
        out.append(Measurement(cols["t"], x, acc, source=f"{source}{k}"))
    return out, pack(veh, beam), f1, Known.from_truth(veh, beam)
