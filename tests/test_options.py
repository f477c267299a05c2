"""IdentifyOptions: the [method] settings checked once, and the one optimizer rule of a joint fit."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

import vbisi.cli.commands
from vbisi.errors import InputError
from vbisi.inverse.options import JOINT_OPTIMIZERS, OPTIMIZERS, IdentifyOptions
from vbisi.io.config import parse_identification, parse_scenario
from vbisi.io.templates import identification_template


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"optimizer": "simplex"}, "method.optimizer"),
        ({"max_evaluations": 0}, "method.max_evaluations"),
        ({"prior_sigma": 0.0}, "method.prior_sigma"),
        ({"prior_sigma": [0.1, np.nan]}, "method.prior_sigma"),
        ({"weighting": "heavy"}, "method.weighting"),
        ({"nuisance_method": "grid"}, "nuisance_method"),
        ({"optimizer": "multistart", "starts": 0}, "method.starts"),
    ],
)
def test_bad_options_are_refused_when_built(kw, field):
    with pytest.raises(InputError) as err:
        IdentifyOptions(**kw)
    assert err.value.field == field


def test_options_are_frozen_and_hold_a_per_parameter_width_as_a_tuple():
    o = IdentifyOptions(prior_sigma=np.array([0.1, 0.2]))
    assert o.prior_sigma == (0.1, 0.2)
    np.testing.assert_array_equal(o.sigma, [0.1, 0.2])
    assert IdentifyOptions(prior_sigma=None).sigma is None
    with pytest.raises(AttributeError):
        o.optimizer = "least-squares"  # type: ignore[misc]


def test_options_from_the_method_table():
    scenario = parse_scenario(tomllib.loads(vbisi.cli.commands._preset_text("paper")), "preset:paper")
    doc = tomllib.loads(identification_template(scenario.vehicle, scenario.beam))
    doc["method"].update(optimizer="multistart", starts=3, prior_sigma="none", weighting="prewhiten")
    o = IdentifyOptions.from_method(parse_identification(doc).method)
    assert (o.optimizer, o.starts, o.prior_sigma, o.weighting) == ("multistart", 3, None, "prewhiten")
    nm = IdentifyOptions(optimizer="nelder-mead")
    assert IdentifyOptions.from_method({}, optimizer="nelder-mead") == nm


def test_the_joint_optimizer_rule_is_one_place():
    for name in OPTIMIZERS:
        o, note = IdentifyOptions(optimizer=name).for_joint()
        if name in JOINT_OPTIMIZERS:
            assert o.optimizer == name and note is None
        else:
            assert o.optimizer == "least-squares"
            assert note == f"{name} is not available for a joint fit: least-squares ran"
    with pytest.raises(InputError, match="joint fit") as err:
        IdentifyOptions(weighting="residual").for_joint()
    assert err.value.field == "method.weighting"


def test_identify_takes_the_options_or_the_keywords_alike(paper_case):
    from vbisi.inverse.identify import identify
    from vbisi.inverse.objective import Objective

    c = paper_case
    obj = Objective(c.measurement, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    prior = c.truth * np.random.default_rng(3).uniform(0.95, 1.05, c.truth.size)
    kw = {"optimizer": "least-squares", "max_evaluations": 200, "prior_sigma": 0.12}
    a = identify(obj, prior, rng=0, noise_rms=None, **kw)
    b = identify(obj, prior, rng=0, noise_rms=None, options=IdentifyOptions(**kw))
    np.testing.assert_array_equal(a.x, b.x)
    assert (a.nfev, a.message) == (b.nfev, b.message)
    with pytest.raises(TypeError, match="not both"):
        identify(obj, prior, options=IdentifyOptions(**kw), optimizer="nelder-mead")
