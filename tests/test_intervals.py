"""What the data determine (vbisi.inverse._intervals): prior_share and determined.

The share is the posterior's variance over the prior's for each quantity, in log. For a
Gaussian prior of log-sd ``sp`` and data whose information alone gives log-sd ``sd``, the
posterior variance is ``1 / (1/sp^2 + 1/sd^2)``: the share is ``sd^2 / (sp^2 + sd^2)``, one half
when the two carry the same information (the threshold of ``determined``).
"""

from __future__ import annotations

import json
import math

import pytest

from vbisi.cli.commands import interval_text, main
from vbisi.inverse._intervals import DETERMINED_SHARE, mark_determined, prior_share
from vbisi.inverse.prior import DEFAULT_PRIOR


def _posterior_sd(prior_sd: float, data_sd: float) -> float:
    return 1.0 / math.sqrt(1.0 / prior_sd**2 + 1.0 / data_sd**2)


@pytest.mark.parametrize("data_over_prior", [0.1, 0.5, 1.0, 2.0, 10.0])
def test_prior_share_is_the_posterior_over_the_prior_variance(data_over_prior):
    sp = 0.12
    sd = data_over_prior * sp
    expected = sd**2 / (sp**2 + sd**2)  # the Gaussian update in closed form
    assert prior_share(_posterior_sd(sp, sd), sp) == pytest.approx(expected, rel=1e-12)


def test_three_times_the_prior_information_is_the_threshold_and_a_widened_interval_counts_as_less_learnt():
    sp = 0.12
    # the data carry three times the prior's information: the posterior sd is half the prior's
    assert prior_share(_posterior_sd(sp, sp / math.sqrt(3)), sp) == pytest.approx(DETERMINED_SHARE)
    assert prior_share(0.5, sp) == 1.0  # wider than the prior (joined modes): capped at 1
    assert prior_share(0.01, None) == 0.0  # no prior: everything is the data's


def test_mark_determined_on_every_parameter_and_derived_quantity():
    unc = {
        "parameters": {
            "ku1": {"std_log": 0.01, "prior_std_log": 0.12},  # data dominate
            "ks1": {"std_log": 0.119, "prior_std_log": 0.12},  # the prior's
            "EI_1": {"std_log": 10.0, "prior_std_log": None},  # no prior, the data leave it free
        },
        "derived": {"f1_hz": {"std_log": 0.02, "prior_std_log": None}},
    }
    mark_determined(unc)
    p, d = unc["parameters"], unc["derived"]
    assert p["ku1"]["determined"] and p["ku1"]["prior_share"] == pytest.approx((0.01 / 0.12) ** 2)
    assert not p["ks1"]["determined"] and p["ks1"]["prior_share"] > 0.98
    assert not p["EI_1"]["determined"] and p["EI_1"]["prior_share"] == 0.0
    assert d["f1_hz"]["determined"]


@pytest.mark.parametrize(
    ("lo", "hi", "text"),
    [(3.0511, 3.0514, "3.0511..3.0514"), (2.469, 3.184, "2.469..3.184"), (3.05100001, 3.05100004, None)],
)
def test_an_interval_is_printed_with_the_digits_that_make_its_ends_differ(lo, hi, text):
    out = interval_text(lo, hi)
    a, b = out.split("..")
    assert a != b
    if text is not None:
        assert out == text


def test_exact_data_determine_everything_and_the_field_walk_through_does_not_determine_f1(tmp_path, capsys):
    """Exact data: every quantity determined. The README's field walk-through (a raw session,
    preprocessed; one crossing, its prior within 12 %): f1 is the prior's, and the line says so."""
    sim = tmp_path / "sim"
    assert main(["simulate", "--preset", "paper", "--out", str(sim), "--quiet"]) == 0
    out = tmp_path / "id"
    assert main(["identify", str(sim / "run.csv"), "--config", str(sim / "identification.toml"),
                 "--out", str(out)]) == 0  # fmt: skip
    line = capsys.readouterr().out
    assert "not determined" not in line
    unc = json.loads((out / "result.json").read_text())["uncertainty"]
    for group in ("parameters", "derived"):
        for name, entry in unc[group].items():
            assert entry["determined"], name
            assert 0.0 <= entry["prior_share"] < 0.05, name
    # f1 ~ sqrt(EI / rhoA): under the default prior its log-sd is half the common stiffness and
    # mass widths together, plus at most half the element width (the EIs' weights sum to 1/2)
    w = DEFAULT_PRIOR
    lo, hi = 0.5 * math.hypot(w.stiffness, w.mass), 0.5 * math.sqrt(w.stiffness**2 + w.mass**2 + w.element**2)
    assert lo <= unc["derived"]["f1_hz"]["prior_std_log"] <= hi

    raw, runs = tmp_path / "raw", tmp_path / "runs"
    assert main(["simulate", "--preset", "paper", "--raw", "--out", str(raw), "--quiet"]) == 0
    assert main(["preprocess", str(raw / "session.toml"), "--out", str(runs), "--quiet"]) == 0
    capsys.readouterr()
    out = tmp_path / "idraw"
    assert main(["identify", str(runs / "crossing_01" / "run.csv"), "--config",
                 str(raw / "identification.toml"), "--out", str(out)]) == 0  # fmt: skip
    line = capsys.readouterr().out
    f1 = json.loads((out / "result.json").read_text())["uncertainty"]["derived"]["f1_hz"]
    assert f1["determined"] is False and f1["prior_share"] > DETERMINED_SHARE
    assert "f1 not determined by this crossing" in line and f"prior share {f1['prior_share']:.2f}" in line
