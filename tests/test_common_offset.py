"""The shared-road joint fit's profile over the runs' common offset (identify's
``common_offset_profile``, issue 25).

On three crossings of the 20 m bridge from the independent generator (``vbisi.synth.independent``,
not vbisi's simulator), positions shifted by known GPS biases, white noise:

- where the fit reached its optimum the profile keeps it: the result is the one without the profile;
- a fit that stopped away from the optimum along the common offset (the optimizer's result
  moved by +25 cm in every run's offset, with the rest where it was) is brought back: the MAP cost
  to the optimum's (within the profile's gain), the runs' mean offset and f1 within a quarter of
  their standard errors of the optimum's, and the truth inside f1's and each offset's interval.
"""

from __future__ import annotations

import numpy as np
import pytest

import vbisi.inverse.identify as identify_mod
from _generator_campaign import generator_crossings
from _paper_campaign import identification_config
from vbisi.app.workflows import make_objective
from vbisi.inverse.joint import JointObjective
from vbisi.inverse.nuisance import Nuisance

BIASES = (0.42, -0.31, 0.55)
SPEEDS = (8.1, 9.6, 7.4)
SHIFT = 0.25
"""m: the common shift the perturbed fit is left at (about four of its standard errors here)."""


@pytest.fixture(scope="module")
def campaign():
    from vbisi.experiments import robustness as R

    noise = 0.5 * np.array(R.NOISE)
    measured, truth, f1, known = generator_crossings(BIASES, SPEEDS, noise, road_seed=11, noise_seed=40)
    config = identification_config(known)
    runs = [make_objective(m, config) for m in measured]
    prior = truth * np.random.default_rng(3).uniform(0.8, 1.2, truth.size)
    return runs, prior, noise, f1


def _fit(campaign):
    runs, prior, noise, _ = campaign
    nu = Nuisance(offset="free", offset_sigma=0.5)
    return identify_mod.identify(
        JointObjective(runs, road="shared"), prior, rng=0, noise_rms=noise, nuisance=nu
    )


def _offsets(res) -> np.ndarray:
    return np.array([res.extra["nuisance"][f"offset_m[{i}]"]["value"] for i in range(len(BIASES))])


@pytest.fixture(scope="module")
def fits(campaign):
    mp = pytest.MonkeyPatch()
    try:
        mp.setattr(identify_mod, "COMMON_OFFSET_PROFILE", False)
        plain = _fit(campaign)
        mp.setattr(identify_mod, "COMMON_OFFSET_PROFILE", True)
        profiled = _fit(campaign)
        strategy = identify_mod.run_strategy

        def stopped_short(optimizer, counter, *args):
            x, _, nit, ok, msg, extra = strategy(optimizer, counter, *args)
            x = np.array(x, dtype=float)
            idx = [k for k, name in enumerate(counter.objective.names) if name.startswith("offset_m[")]
            x[idx] *= np.exp(SHIFT)  # x = exp(u - u0): every offset + SHIFT
            return x, counter.objective(x), nit, ok, msg, extra

        mp.setattr(identify_mod, "run_strategy", stopped_short)
        perturbed = _fit(campaign)
    finally:
        mp.undo()
    return plain, profiled, perturbed


@pytest.mark.slow
def test_a_fit_at_its_optimum_is_kept(fits, campaign):
    plain, profiled, _ = fits
    info = profiled.extra["common_offset"]
    assert info["moved_m"] == 0.0
    # no shift found a MAP cost lower by the gain that would replace the fit
    assert min(info["map_costs"]) > info["map_costs"][0] - identify_mod.COMMON_OFFSET_GAIN
    assert (
        len(info["shifts_m"]) >= 2 and max(np.abs(info["shifts_m"])) > 0.5 * identify_mod.COMMON_OFFSET_STEP
    )
    np.testing.assert_array_equal(profiled.x, plain.x)
    np.testing.assert_array_equal(_offsets(profiled), _offsets(plain))
    lo, hi = profiled.uncertainty["f1_hz"]["ci95"]
    assert lo < campaign[3] < hi
    assert "common_offset" not in plain.extra


@pytest.mark.slow
def test_a_fit_stopped_along_the_common_offset_is_brought_back(fits, campaign):
    plain, profiled, perturbed = fits
    info = perturbed.extra["common_offset"]
    assert info["moved_m"] < -0.5 * SHIFT  # it moved back, not forward
    # to the optimum's MAP cost (within the gain), from well above it
    optimum = profiled.extra["common_offset"]["map_costs"][0]
    assert info["map_costs"][0] > optimum + 10 * identify_mod.COMMON_OFFSET_GAIN
    assert min(info["map_costs"]) < optimum + identify_mod.COMMON_OFFSET_GAIN
    # the runs' mean offset and f1 within a quarter of their standard errors of the optimum's
    sd_offset = np.median([plain.extra["nuisance"][f"offset_m[{i}]"]["std"] for i in range(len(BIASES))])
    assert abs(_offsets(perturbed).mean() - _offsets(plain).mean()) < 0.25 * sd_offset
    sd_f1 = plain.uncertainty["f1_hz"]["rel_std"] * plain.frequencies_hz[0]
    assert abs(perturbed.frequencies_hz[0] - plain.frequencies_hz[0]) < 0.25 * sd_f1
    lo, hi = perturbed.uncertainty["f1_hz"]["ci95"]
    assert lo < campaign[3] < hi
    for i, b in enumerate(BIASES):
        ci = perturbed.extra["nuisance"][f"offset_m[{i}]"]["ci95"]
        assert ci[0] < -b < ci[1], (i, ci)
