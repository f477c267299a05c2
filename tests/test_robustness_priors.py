"""The robustness grid's prior draws (vbisi.experiments.robustness): within +-20 % as before,
and 20-30 % off the truth with the stiffnesses off by one common factor."""

from __future__ import annotations

import numpy as np
import pytest

from vbisi.experiments import robustness as R
from vbisi.model.params import Known, pack


@pytest.mark.parametrize("seed", range(5))
def test_a_prior_20_to_30_percent_off_moves_every_parameter_so_and_the_stiffnesses_together(seed):
    veh, beam = R.VEHICLES["stiff"], R.BRIDGES["L20-6.0Hz"]
    truth = pack(veh, beam)
    known = Known(veh.total_mass, veh.wheelbase, beam.length, beam.n_elements)
    prior = R.draw_prior(truth, beam.n_elements, "off20-30", np.random.default_rng(seed), known)
    f = prior / truth
    ne = beam.n_elements
    off = np.abs(f[:-ne] - 1.0)
    assert np.all((off >= 0.2 - 1e-12) & (off <= 0.3 + 1e-12))
    ei = f[-ne:]
    common = np.exp(np.mean(np.log(ei)))  # the element scatter U(0.95, 1.05) about it
    assert 0.2 - 0.06 <= abs(common - 1.0) <= 0.3 + 0.06
    assert np.max(ei) / np.min(ei) <= 1.05 / 0.95 + 1e-12
    assert np.all(np.sign(ei - 1.0) == np.sign(common - 1.0))


def test_the_default_draw_is_the_grid_s_old_one():
    veh, beam = R.VEHICLES["paper"], R.BRIDGES["L30-3.05Hz"]
    truth = pack(veh, beam)
    old = truth * np.random.default_rng(123).uniform(0.8, 1.2, truth.size)
    new = R.draw_prior(truth, beam.n_elements, "within20", np.random.default_rng(123))
    np.testing.assert_array_equal(new, old)
    with pytest.raises(ValueError, match="prior_draw"):
        R.draw_prior(truth, beam.n_elements, "wide", np.random.default_rng(0))


def test_the_command_offers_the_grid_s_draws():
    from vbisi.cli.commands import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if getattr(a, "choices", None) and "validate" in a.choices)
    opt = next(a for a in sub.choices["validate"]._actions if "--prior-draw" in a.option_strings)
    assert tuple(opt.choices) == R.PRIOR_DRAWS and opt.default == "within20"


def test_determined_scores_count_only_determined_quantities():
    unc = {
        "parameters": {
            "ku1": {"ci95": [0.9, 1.1], "determined": True},
            "ks1": {"ci95": [0.1, 0.2], "determined": False},
        },
        "derived": {"f1_hz": {"ci95": [3.0, 3.1], "determined": True}},
    }
    # ku1 covered; f1 missed by 0.5 (five widths); ks1 missed but not determined
    assert R.determined_scores(unc, {"ku1": 1.0, "ks1": 1.0, "f1_hz": 3.6}) == (2, 1, 1)
