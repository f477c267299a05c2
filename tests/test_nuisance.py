"""The common along-track position offset: exact relabelling, and recovered when free (issue 11)."""

from __future__ import annotations

import numpy as np
import pytest

from vbisi.bridge import natural_frequencies
from vbisi.errors import InputError
from vbisi.identify import Nuisance, identify
from vbisi.objective import Measurement, Objective
from vbisi.params import unpack


def _objective(m, known):
    return Objective(m, known, highpass_hz=2.0, lowpass_per_m=3.0)


def test_offset_objective_is_the_objective_of_shifted_positions(paper_case):
    # Shifting the bridge by -d is the same as shifting both axle positions by +d (the grid
    # shifts with them, the road part is unchanged): independent of with_offset's shortcut.
    c = paper_case
    m = c.measurement
    shifted = _objective(Measurement(m.t, m.x + 0.36, m.acc), c.known)
    base = _objective(m, c.known)
    for obj in (base, _objective(m, c.known)):
        obj.residual(c.truth)  # the compiled path built before (base) and after (second) the copy
        r = obj.with_offset(0.36).residual(c.truth)
        ref = shifted.residual(c.truth)
        assert np.max(np.abs(r - ref)) < 1e-8 * np.max(np.abs(ref))
    plain = _objective(m, c.known)
    plain.backend = "numpy"
    r = plain.with_offset(0.36).residual(c.truth)
    assert np.max(np.abs(r - ref)) < 1e-8 * np.max(np.abs(ref))


def test_free_offset_recovers_a_036_m_position_bias(paper_case):
    # Exact accelerations, both axle positions 0.36 m ahead of the truth (issue 11: f1 -2 %
    # with the offset ignored). With the offset free the bias is found and f1 is right.
    c = paper_case
    m = c.measurement
    obj = _objective(Measurement(m.t, m.x + 0.36, m.acc), c.known)
    prior = c.truth * np.random.default_rng(3).uniform(0.9, 1.1, c.truth.size)
    noise = 1e-3 * m.acc.std(axis=0)
    f1 = natural_frequencies(unpack(c.truth, c.known)[1], 1)[0]
    fixed = identify(obj, prior, rng=0, prior_sigma=0.12, noise_rms=noise)
    assert abs(fixed.frequencies_hz[0] / f1 - 1) > 0.01  # the bias matters
    r = identify(obj, prior, rng=0, prior_sigma=0.12, noise_rms=noise, nuisance=Nuisance(offset="free"))
    off = r.extra["nuisance"]["offset_m"]
    assert off["value"] == pytest.approx(-0.36, abs=0.03)
    assert off["ci95"][0] < off["value"] < off["ci95"][1] and off["std"] > 0
    assert abs(r.frequencies_hz[0] / f1 - 1) < 0.005
    assert r.uncertainty["nuisance"]["offset_m"] == off


def test_nuisance_options_are_checked():
    with pytest.raises(InputError):
        Nuisance(offset="loose")
    with pytest.raises(InputError):
        Nuisance(offset="free", offset_sigma=0.0)


def test_nuisance_table_of_the_identification_file():
    from vbisi.config import parse_identification

    base = {
        "known": {"M": 20000.0, "D": 4.85, "length": 30.0, "elements": 2},
        "prior": {"d1": 2.0, "cs1": 1e4, "cs2": 1e4, "ks1": 1e5, "ks2": 1e5, "mu1": 500.0, "mu2": 500.0,
                  "ku1": 1e6, "ku2": 1e6, "rhoA": 1e4, "alpha": 0.5, "beta": 1e-3, "EI": 1e10},
    }  # fmt: skip
    assert parse_identification(base).nuisance == {"offset": "auto", "offset_sigma": None}
    assert parse_identification({**base, "nuisance": {"offset": 0.2}}).nuisance["offset"] == 0.2
    cfg = parse_identification({**base, "nuisance": {"offset": "free", "offset_sigma": 0.3}})
    assert cfg.nuisance == {"offset": "free", "offset_sigma": 0.3}
    assert cfg.to_dict()["nuisance"] == cfg.nuisance
    for bad in ({"offset": "loose"}, {"offset_sigma": -1.0}, {"latency": 0.1}):
        with pytest.raises(InputError) as e:
            parse_identification({**base, "nuisance": bad})
        assert "nuisance" in str(e.value)
