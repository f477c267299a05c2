"""The prior of an identification (vbisi.inverse.prior): one covariance, its rows and its variances.

Checked against linear algebra done here independently (a solve, not the class's Cholesky
factor), the closed form of the common-factor covariance, and the identification file.
"""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest

from vbisi.errors import InputError
from vbisi.inverse.options import IdentifyOptions
from vbisi.inverse.prior import DEFAULT_PRIOR, PRIOR_GROUPS, LogPrior, PriorWidths
from vbisi.model.params import parameter_names

NAMES = parameter_names(7)


def test_the_rows_square_to_the_inverse_covariance_and_the_precision_is_its_inverse():
    lp = LogPrior.structured(
        NAMES, PriorWidths(vehicle=0.3, mass=0.15, damping=0.6, stiffness=0.35, element=0.08)
    )
    p = np.random.default_rng(0).normal(0.0, 0.3, len(NAMES))
    direct = float(p @ np.linalg.solve(lp.covariance, p))  # p' Sigma^-1 p by a solve
    assert lp.cost(p) == pytest.approx(direct, rel=1e-10)
    assert float(lp.rows(p) @ lp.rows(p)) == pytest.approx(direct, rel=1e-10)
    np.testing.assert_allclose(lp.precision @ lp.covariance, np.eye(len(NAMES)), atol=1e-9)
    np.testing.assert_allclose(lp.gradient(p), np.linalg.solve(lp.covariance, p), rtol=1e-9)
    assert not lp.is_diagonal


def test_the_stiffness_block_is_a_common_factor_plus_element_variation():
    """Cov(log EI_i, log EI_j) = s_c^2 + s_e^2 [i = j]: the mean log EI (a stiffness index) has
    variance s_c^2 + s_e^2 / Ne, an element's ratio to another 2 s_e^2 (the common factor cancels)."""
    w = DEFAULT_PRIOR
    lp = LogPrior.structured(NAMES, w)
    ei = np.array([n.startswith("EI_") for n in NAMES])
    ne = int(ei.sum())
    g_mean = np.where(ei, 1.0 / ne, 0.0)
    assert lp.variance(g_mean) == pytest.approx(w.stiffness**2 + w.element**2 / ne, rel=1e-12)
    g_ratio = np.zeros(len(NAMES))
    g_ratio[NAMES.index("EI_4")], g_ratio[NAMES.index("EI_1")] = 1.0, -1.0
    assert lp.variance(g_ratio) == pytest.approx(2 * w.element**2, rel=1e-12)
    # f1 ~ sqrt(EI / rhoA): the prior of f1 is about half the stiffness and mass widths together,
    # no longer the +-6.6 % of independent 12 % EIs.
    g_f1 = np.where(ei, 0.5 / ne, 0.0)
    g_f1[NAMES.index("rhoA")] = -0.5
    expected = 0.5 * math.sqrt(w.stiffness**2 + w.element**2 / ne + w.mass**2)
    assert math.sqrt(lp.variance(g_f1)) == pytest.approx(expected, rel=1e-12)
    old = LogPrior.independent(NAMES, 0.12)
    assert math.sqrt(old.variance(g_f1)) == pytest.approx(0.5 * 0.12 * math.sqrt(1 / ne + 1), rel=1e-12)
    # the vehicle and the bridge's mass and damping are independent of everything else
    cov = lp.covariance
    for i, n in enumerate(NAMES):
        if not n.startswith("EI_"):
            assert np.count_nonzero(cov[i]) == 1


def test_independent_widths_as_before_and_on_a_joint_layout_by_name():
    lp = LogPrior.independent(NAMES, 0.12)
    np.testing.assert_allclose(lp.covariance, np.eye(len(NAMES)) * 0.0144)
    assert lp.is_diagonal
    p = np.linspace(-0.3, 0.3, len(NAMES))
    np.testing.assert_allclose(lp.rows(p), p / 0.12)
    per = np.linspace(0.1, 0.4, len(NAMES))
    joint = tuple(f"{n}[{i}]" for i in range(2) for n in NAMES[:9]) + NAMES[9:]
    lj = LogPrior.independent(joint, per)
    np.testing.assert_allclose(lj.std, np.concatenate([per[:9], per[:9], per[9:]]))
    with pytest.raises(InputError, match=r"method\.prior_sigma"):
        LogPrior.independent(NAMES, [0.1, 0.2])
    with pytest.raises(InputError, match="> 0"):
        LogPrior.independent(NAMES, -0.1)


def test_a_joint_layout_repeats_the_vehicle_block_and_shares_the_bridge_and_nuisances_extend_it():
    names = tuple(f"{n}[{i}]" for i in range(2) for n in NAMES[:9]) + NAMES[9:]
    lp = LogPrior.structured(names)
    assert np.allclose(lp.std[:18], DEFAULT_PRIOR.vehicle)
    ext = lp.extended(("offset_m[0]", "offset_m[1]"), [0.5, 0.25])
    assert ext.names[-2:] == ("offset_m[0]", "offset_m[1]")
    np.testing.assert_allclose(ext.covariance[:-2, :-2], lp.covariance)
    np.testing.assert_allclose(ext.covariance[-2:, -2:], np.diag([0.25, 0.0625]))
    assert not np.any(ext.covariance[:-2, -2:])


@pytest.mark.parametrize("group", PRIOR_GROUPS)
def test_every_group_width_must_be_positive(group):
    with pytest.raises(InputError, match=f"method.prior_sigma.{group}"):
        PriorWidths(**{group: 0.0})


def test_options_take_a_table_of_groups_a_number_or_none():
    assert IdentifyOptions().prior_sigma == DEFAULT_PRIOR
    o = IdentifyOptions(prior_sigma={"stiffness": 0.5})
    assert o.prior_sigma == PriorWidths(stiffness=0.5)
    assert o.log_prior(NAMES).variance(np.eye(len(NAMES))[NAMES.index("EI_1")]) == pytest.approx(0.26)
    assert IdentifyOptions(prior_sigma=None).log_prior(NAMES) is None
    np.testing.assert_allclose(IdentifyOptions(prior_sigma=0.12).log_prior(NAMES).std, 0.12)
    with pytest.raises(InputError, match="unknown prior group 'bridge'"):
        IdentifyOptions(prior_sigma={"bridge": 0.3})


def _ident(method: str) -> dict:
    from vbisi.io.templates import identification_template
    from vbisi.model.params import PAPER_BEAM, PAPER_VEHICLE

    text = identification_template(PAPER_VEHICLE, PAPER_BEAM)
    head, _, tail = text.partition("[method]")
    tail = "\n".join(line for line in tail.splitlines() if not line.startswith(("prior_sigma", " ")))
    return tomllib.loads(head + "[method]\n" + method + "\n" + tail)


def test_the_identification_file_reads_the_structured_prior_and_keeps_a_number_working():
    from vbisi.io.config import METHOD_DEFAULTS, parse_identification

    assert parse_identification(_ident("")).method["prior_sigma"] == DEFAULT_PRIOR.to_dict()
    assert METHOD_DEFAULTS["prior_sigma"] == DEFAULT_PRIOR.to_dict()
    c = parse_identification(_ident("prior_sigma = { stiffness = 0.4 }"))
    assert c.method["prior_sigma"] == {**DEFAULT_PRIOR.to_dict(), "stiffness": 0.4}
    assert IdentifyOptions.from_method(c.method).prior_sigma == PriorWidths(stiffness=0.4)
    assert parse_identification(_ident("prior_sigma = 0.12")).method["prior_sigma"] == 0.12
    assert parse_identification(_ident('prior_sigma = "none"')).method["prior_sigma"] is None
    per = parse_identification(_ident(f"prior_sigma = {json.dumps([0.2] * 19)}")).method["prior_sigma"]
    assert per == [0.2] * 19
    with pytest.raises(InputError, match=r"method\.prior_sigma\.bridge"):
        parse_identification(_ident("prior_sigma = { bridge = 0.3 }"))
    with pytest.raises(InputError, match=r"method\.prior_sigma\.element"):
        parse_identification(_ident("prior_sigma = { element = -0.1 }"))
    with pytest.raises(InputError, match="needs 19 values"):
        parse_identification(_ident("prior_sigma = [0.1, 0.2]"))


def test_a_bad_prior_group_is_refused_by_the_command_naming_the_key(tmp_path, capsys):
    from vbisi.cli.commands import main

    sim = tmp_path / "sim"
    assert main(["simulate", "--preset", "paper", "--out", str(sim), "--quiet"]) == 0
    text = (sim / "identification.toml").read_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith("prior_sigma")]
    i = lines.index(next(ln for ln in lines if ln.startswith("[method]")))
    lines.insert(i + 1, "prior_sigma = { stiffness = 0.3, elements = 0.1 }")
    bad = tmp_path / "bad.toml"
    bad.write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    code = main(["identify", str(sim / "run.csv"), "--config", str(bad), "--out", str(tmp_path / "id")])
    err = capsys.readouterr().err
    assert code == 2
    assert "method.prior_sigma.elements" in err and "element" in err


class _Linear:
    """A residual linear in log(theta): ``A (log theta - log theta0)``, so the Laplace
    covariance is exactly ``(A'A / s2 + Sigma^-1)^-1``."""

    def __init__(self, A, theta0, known):
        self.A, self.log0, self.known, self.names = A, np.log(theta0), known, NAMES

    def residual(self, theta):
        return self.A @ (np.log(theta) - self.log0)


def test_laplace_covariance_and_prior_shares_use_the_full_prior_covariance():
    from vbisi.inverse._intervals import laplace_uncertainty
    from vbisi.inverse.identifiability import derived_log_gradients
    from vbisi.inverse.noise import NoiseModel
    from vbisi.model.params import PAPER_BEAM, PAPER_VEHICLE, Known, pack

    theta = pack(PAPER_VEHICLE, PAPER_BEAM)
    known = Known(PAPER_VEHICLE.total_mass, PAPER_VEHICLE.wheelbase, PAPER_BEAM.length, 7)
    rng = np.random.default_rng(3)
    A = rng.normal(size=(40, len(NAMES))) * np.linspace(0.1, 3.0, len(NAMES))  # some well, some poorly seen
    s2 = 4.0
    noise = NoiseModel(np.zeros(4), s2 * 10.0, 10.0, 0)  # s2 = expected_J / n_eff; no fit check
    assert noise.s2 == pytest.approx(s2)
    lp = LogPrior.structured(NAMES)
    unc, fit = laplace_uncertainty(_Linear(A, theta, known), theta, theta, lp, noise)
    assert fit is None
    C = np.linalg.inv(A.T @ A / s2 + np.linalg.inv(lp.covariance))
    np.testing.assert_allclose(np.array(unc["covariance_log"]), C, rtol=1e-6, atol=1e-12)
    F = A.T @ A / s2  # the data's information; C = C F C + C P C, the prior's part the second

    def part(g):
        return 1.0 - (g @ C @ F @ C @ g) / (g @ C @ g)

    for i, name in enumerate(NAMES):
        e = unc["parameters"][name]
        g = np.eye(len(NAMES))[i]
        assert e["prior_std_log"] == pytest.approx(math.sqrt(lp.covariance[i, i]))
        assert e["prior_part"] == pytest.approx(part(g), rel=1e-5, abs=1e-9)
        ratio = min(1.0, C[i, i] / lp.covariance[i, i])
        assert e["prior_share"] == pytest.approx(max(ratio, part(g)), rel=1e-5)
    g = derived_log_gradients(theta, known)["f1_hz"][1]
    f1 = unc["derived"]["f1_hz"]
    assert f1["prior_std_log"] == pytest.approx(math.sqrt(g @ lp.covariance @ g), rel=1e-9)
    ratio = (g @ C @ g) / (g @ lp.covariance @ g)
    assert f1["prior_share"] == pytest.approx(max(ratio, part(g)), rel=1e-5)
    # a diagonal prior would call f1 far better known beforehand (its EIs' errors averaging out)
    assert f1["prior_std_log"] > 2 * math.sqrt(g @ LogPrior.independent(NAMES, 0.12).covariance @ g)
