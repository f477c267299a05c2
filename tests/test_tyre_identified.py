"""Tyre damping identified (issue 27): ``[prior] cu1, cu2`` put the tyre damping among the
unknowns, after the element stiffnesses.

Independent truths: the independent full-FE generator (:mod:`vbisi.synth.independent`, its own
tyre dampers and their convective term; not vbisi's simulator) for the identification's round
trip through the command; the plain NumPy objective for the compiled path (in
``tests/test_tyre.py``, beside the generator's fixture); the layout's own definition for the
parameter maps; the prior's stated widths for the prior.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib

import numpy as np
import pytest

from _tyre_cases import BEAM, DAMPED, IDENTIFICATION, LEAD, independent_crossing
from _tyre_cases import identification as _ident
from vbisi.cli.commands import main
from vbisi.errors import InputError
from vbisi.inverse.prior import DEFAULT_PRIOR, LogPrior, PriorWidths
from vbisi.io.config import parse_identification
from vbisi.model.params import (
    TRUCK_VEHICLE,
    TYRE_UNKNOWNS,
    Beam,
    Known,
    is_feasible,
    pack,
    parameter_names,
    unpack,
)

# ---------------------------------------------------------------------------------------------
# The layout


def test_identified_tyre_damping_follows_the_element_stiffnesses():
    known = Known.from_truth(DAMPED, BEAM, cu_identified=True)
    names = parameter_names(BEAM.n_elements, tyre_damping=True)
    assert names[:-2] == parameter_names(BEAM.n_elements) and names[-2:] == TYRE_UNKNOWNS
    assert known.names == names and known.n_unknowns == len(names) == 19
    theta = pack(DAMPED, BEAM, tyre_damping=True)
    assert dict(zip(names, theta, strict=True))["cu2"] == DAMPED.cu2
    vehicle, beam = unpack(theta, known)
    assert (vehicle.cu1, vehicle.cu2) == (DAMPED.cu1, DAMPED.cu2)
    assert beam.EI == BEAM.EI  # the EIs stop before cu
    # the 17 values of known tyre damping are not a 19-value theta, and a zero cu is not a log
    assert not is_feasible(pack(DAMPED, BEAM), known)
    zero = theta.copy()
    zero[-1] = 0.0
    assert not is_feasible(zero, known)
    assert len(Known.from_truth(DAMPED, BEAM).names) == 17  # known: the layout of today


def test_known_and_identified_tyre_damping_exclude_each_other():
    with pytest.raises(InputError, match="either known"):
        Known(13700.0, 4.85, 30.0, 7, cu1=1e4, cu_identified=True)


# ---------------------------------------------------------------------------------------------
# The prior


def test_tyre_damping_has_its_own_prior_group():
    names = parameter_names(3, tyre_damping=True)
    cov = LogPrior.structured(names).covariance
    i = names.index("cu1")
    assert cov[i, i] == pytest.approx(DEFAULT_PRIOR.tyre_damping**2)
    assert DEFAULT_PRIOR.tyre_damping == 0.7
    assert np.count_nonzero(cov[i]) == 1  # independent of everything else
    wide = LogPrior.structured(names, PriorWidths(tyre_damping=1.5)).covariance
    assert wide[i, i] == pytest.approx(2.25)
    # per-parameter widths map onto a joint layout's names with cu among the single run's names
    assert LogPrior.independent(names, np.full(len(names), 0.3)).std[i] == pytest.approx(0.3)


def test_the_tyre_damping_group_is_read_from_the_file():
    cfg = parse_identification(
        _ident(prior="cu1 = 1e4\ncu2 = 1e4\n[method]\nprior_sigma = {tyre_damping = 1.2}")
    )
    assert cfg.method["prior_sigma"] == {**DEFAULT_PRIOR.to_dict(), "tyre_damping": 1.2}


# ---------------------------------------------------------------------------------------------
# The identification file


def test_prior_cu_identifies_the_tyre_damping():
    cfg = parse_identification(_ident(prior="cu1 = 8e3\ncu2 = 1.2e4"))
    assert cfg.known.cu_identified and (cfg.known.cu1, cfg.known.cu2) == (0.0, 0.0)
    assert cfg.prior.size == 21 and tuple(cfg.prior[-2:]) == (8e3, 1.2e4)
    written = cfg.to_dict()
    assert list(written["prior"])[-2:] == ["cu1", "cu2"] and "cu1" not in written["known"]
    plain = parse_identification(_ident())
    assert not plain.known.cu_identified and plain.prior.size == 19


def _identify_message(tmp_path, capsys, run_csv, known: str = "", prior: str = "") -> str:
    path = tmp_path / "id.toml"
    path.write_text(IDENTIFICATION.format(known=known, prior=prior))
    capsys.readouterr()
    code = main(["identify", str(run_csv), "--config", str(path), "--out", str(tmp_path / "r"), "--quiet"])
    assert code != 0
    return capsys.readouterr().err


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert main(["simulate", "--preset", "paper", "--out", str(out), "--quiet"]) == 0
    return out / "run.csv"


@pytest.mark.parametrize(
    ("known", "prior", "field", "words"),
    [
        ("", "cu1 = 1e4", "prior.cu2", "needs both cu1 and cu2"),
        ("cu1 = 1e4\ncu2 = 1e4", "cu1 = 1e4\ncu2 = 1e4", "known.cu1", "either known"),
        ("", "cu1 = 0\ncu2 = 1e4", "prior.cu1", "must be > 0"),
        ("", "cu1 = 1e4\ncu2 = 5e7", "prior.cu2", "1e+06 N s/m"),
        ("cu1 = 2e7", "", "known.cu1", "tyre's damping"),
    ],
)
def test_tyre_damping_mistakes_are_named_by_the_command(
    tmp_path, capsys, paper_run, known, prior, field, words
):
    err = _identify_message(tmp_path, capsys, paper_run, known, prior)
    assert field in err and words in err, err


def test_the_template_of_a_tyre_damped_scenario_states_cu_known_and_names_the_prior_keys():
    from vbisi.io.templates import identification_template

    text = identification_template(DAMPED, BEAM)
    cfg = parse_identification(tomllib.loads(text))
    assert (cfg.known.cu1, cfg.known.cu2) == (DAMPED.cu1, DAMPED.cu2) and not cfg.known.cu_identified
    assert "# cu1 = 10000" in text
    # what its comment says to do: the keys into [prior], out of [known]
    moved = text.replace("cu1 = 10000        # N s/m, tyre damping (known)\ncu2 = 15000\n", "")
    moved = moved.replace("# cu1 = 10000", "cu1 = 10000").replace("# cu2 = 15000", "cu2 = 15000")
    cfg2 = parse_identification(tomllib.loads(moved))
    assert cfg2.known.cu_identified and tuple(cfg2.prior[-2:]) == (DAMPED.cu1, DAMPED.cu2)
    assert "cu1" not in identification_template(TRUCK_VEHICLE, BEAM)


# ---------------------------------------------------------------------------------------------
# The joint fit


def test_joint_fit_shares_the_identified_tyre_damping_with_the_vehicle(paper_run):
    from vbisi.app.workflows import read_measurement
    from vbisi.inverse.joint import JointObjective
    from vbisi.inverse.objective import Objective

    meas = read_measurement(paper_run)
    known = Known(13700.0, 4.85, 30.0, 7, cu_identified=True)
    objs = [Objective(meas, known), Objective(meas, known)]
    joint = JointObjective(objs)
    assert joint.names == known.names and joint.names[-2:] == ("cu1", "cu2")
    theta = np.r_[pack(TRUCK_VEHICLE, Beam(30.0, 7, 5.5e10, 1.8e4, 0.7, 0.005)), 1e4, 2e4]
    assert all(np.array_equal(t, theta) for t in joint.split(theta))
    assert np.array_equal(joint.combine(theta), theta)
    with pytest.raises(InputError, match="shared vehicle"):
        JointObjective(objs, share_vehicle=False)
    with pytest.raises(InputError, match="tyre damping"):
        JointObjective([objs[0], Objective(meas, dataclasses.replace(known, cu_identified=False))])


# ---------------------------------------------------------------------------------------------
# Identification through the command on the independent generator's data


@pytest.fixture(scope="module")
def independent_files(tmp_path_factory):
    """A tyre-damped truck over a 20 m bridge by the independent full-FE generator, written as a
    run CSV (exact, and with white noise on the accelerations), and its true f1."""
    from vbisi.io.files import write_csv
    from vbisi.synth.independent_raw import exact_run

    res = independent_crossing()
    out = tmp_path_factory.mktemp("independent")
    write_csv(out / "exact.csv", exact_run(res, BEAM.length, lead=LEAD))
    noise = (0.02, 0.02, 0.05, 0.05)
    write_csv(
        out / "noise.csv",
        exact_run(res, BEAM.length, lead=LEAD, noise_rms=noise, rng=np.random.default_rng(5)),
    )
    return out, float(res.truth["bridge_frequencies_hz"][0])


def _identify_file(folder, prior: np.ndarray) -> str:
    names = parameter_names(BEAM.n_elements, tyre_damping=True)
    p = dict(zip(names, prior.tolist(), strict=True))
    ei = [p.pop(f"EI_{j + 1}") for j in range(BEAM.n_elements)]
    known = {
        "M": DAMPED.total_mass,
        "D": DAMPED.wheelbase,
        "length": BEAM.length,
        "elements": BEAM.n_elements,
    }
    lines = ["[known]", *(f"{k} = {v!r}" for k, v in known.items()), "[prior]"]
    lines += [f"{k} = {v!r}" for k, v in p.items()] + [f"EI = {ei!r}"]
    path = folder / "identification.toml"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["exact", "noise"])
def test_identify_tyre_damping_through_the_command(tmp_path, independent_files, kind):
    """`vbisi identify` with ``[prior] cu1, cu2`` (prior 30 % low and 40 % high) on the
    independent generator's crossing: result.json lists cu1, cu2 with intervals; the fit is
    consistent and f1 within 0.5 % (exact) / 2 % (noise); where cu is called determined it is
    within 10 % and its interval covers the truth, where it is not the interval says so
    (measured: exact data determine both to 0.3-0.5 %; with 0.02/0.05 m/s^2 noise neither is
    determined, prior share ~0.3)."""
    folder, f1_true = independent_files
    truth = pack(DAMPED, BEAM, tyre_damping=True)
    prior = truth * np.r_[np.random.default_rng(3).uniform(0.85, 1.15, truth.size - 2), 0.7, 1.4]
    config = _identify_file(tmp_path, prior)
    out = tmp_path / "res"
    assert (
        main(["identify", str(folder / f"{kind}.csv"), "--config", config, "--out", str(out), "--quiet"]) == 0
    )
    doc = json.loads((out / "result.json").read_text())
    assert list(doc["parameters"])[17:19] == ["cu1", "cu2"] and len(doc["parameters"]) == 21
    assert doc["fit_quality"] == "consistent", doc["fit_quality"]
    f1 = doc["bridge_frequencies_hz"][0]
    assert abs(f1 / f1_true - 1) < (5e-3 if kind == "exact" else 2e-2), (f1, f1_true)
    unc = doc["uncertainty"]["parameters"]
    for i, key in enumerate(("cu1", "cu2")):
        true, got, e = truth[17 + i], doc["parameters"][key], unc[key]
        assert e["prior_std_log"] == pytest.approx(DEFAULT_PRIOR.tyre_damping)
        if e["determined"]:
            assert abs(got / true - 1) < 0.10, (key, got, true)
        assert e["ci95"][0] <= true <= e["ci95"][1], (key, e, true)
    if kind == "exact":
        assert unc["cu1"]["determined"] and unc["cu2"]["determined"]
        # the report's parameter table names them with their unit
        assert main(["report", str(out), "--out", str(tmp_path / "report.html")]) == 0
        html = (tmp_path / "report.html").read_text()
        assert "front tyre damping" in html and "c<sub>u2</sub>" in html


@pytest.mark.slow
def test_joint_fit_identifies_the_shared_tyre_damping():
    """Two crossings (8.1 and 11 m/s) of a tyre-damped truck, one joint fit with ``cu`` the
    shared vehicle's, its prior 30 % low and 40 % high: both within 3 % and determined, f1 within
    0.1 % (measured: -0.7 % and -1.7 %, prior share 0.002). vbisi's simulator makes the data
    (exact tyre-damper impulse per step; the identification inverts the sampled accelerations)."""
    from vbisi.inverse.identify import identify
    from vbisi.inverse.joint import JointObjective
    from vbisi.inverse.objective import Measurement, Objective
    from vbisi.model.bridge import natural_frequencies
    from vbisi.model.params import PAPER_BEAM
    from vbisi.model.road import iso8608_profile
    from vbisi.model.simulation import constant_speed_path, simulate
    from vbisi.model.vehicle import half_car

    road = iso8608_profile("A", -15.0, 50.0, np.random.default_rng(1))
    known = Known.from_truth(DAMPED, PAPER_BEAM, cu_identified=True)
    objs = []
    for speed, x_end in ((8.1, 33.0), (11.0, 31.0)):
        res = simulate(
            half_car(DAMPED),
            PAPER_BEAM,
            road,
            constant_speed_path(speed, 1e-3, -5.0, x_end, DAMPED.wheelbase),
        )
        objs.append(Objective(Measurement(res.t, res.x_axles, res.zdd), known))
    truth = pack(DAMPED, PAPER_BEAM, tyre_damping=True)
    prior = truth * np.r_[np.random.default_rng(0).uniform(0.85, 1.15, truth.size - 2), 0.7, 1.4]
    r = identify(JointObjective(objs), prior, noise_rms=np.full(4, 1e-3))
    assert r.names[-2:] == ("cu1", "cu2")
    np.testing.assert_allclose(r.x[-2:], truth[-2:], rtol=0.03)
    assert all(r.uncertainty["parameters"][k]["determined"] for k in ("cu1", "cu2"))
    f1 = natural_frequencies(PAPER_BEAM, 1)[0]
    assert abs(r.frequencies_hz[0] / f1 - 1) < 1e-3
