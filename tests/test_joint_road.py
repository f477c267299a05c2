"""One road under every crossing of a joint fit (``[joint] road = "shared"``, issue 25).

- the shared-road block reads each run's road at its along-track offset: runs made over one road
  at positions shifted by known biases give a block at the truth (offsets = minus the biases) far
  below the block at zero offsets, and the block's Jacobian (analytic in the offsets, differences
  in theta) agrees with central differences of the residual itself;
- ``register_runs`` frees every offset with the registration as its prior: the biases that made
  the positions come back;
- ``[joint] road`` in the identification file, and a bad value refused by ``vbisi batch``;
- (slow) a campaign from the independent generator: offsets, road and f1 against the truth that
  made it.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import tomllib
import warnings

import numpy as np
import pytest

import vbisi.cli.commands
from _paper_campaign import simulated_runs
from vbisi.app.workflows import make_objective
from vbisi.errors import InputError
from vbisi.inverse.joint import JointObjective, JointProblem, RunNuisance, register_runs
from vbisi.inverse.nuisance import Nuisance
from vbisi.inverse.objective import Measurement
from vbisi.io.config import parse_identification, parse_scenario
from vbisi.io.files import write_csv
from vbisi.io.templates import identification_template
from vbisi.model.params import Known, pack

BIASES = (0.35, -0.28, 0.5)
"""m added to the true positions of each crossing (its GPS bias): true offsets are minus these."""
SPEEDS = (8.1, 10.0, 9.0)


@pytest.fixture(scope="module")
def shifted():
    return simulated_runs(BIASES, SPEEDS)


def test_the_block_reads_each_road_at_its_offset(shifted):
    objs, truth, _ = shifted
    joint = JointObjective(objs, road="shared")
    n = sum(o.grid.size for o in objs)
    at_zero = np.linalg.norm(joint.residual(truth)[n:])
    at_truth = np.linalg.norm(joint.with_offsets(-np.array(BIASES)).residual(truth)[n:])
    assert at_truth < 0.2 * at_zero
    # a common shift of every offset is what no road comparison sees: the block barely moves
    # (only through the bridge part of each road), a relative shift of the same size moves it
    base = joint.with_offsets(-np.array(BIASES)).residual(truth)[n:]
    common = joint.with_offsets(-np.array(BIASES) + 0.1).residual(truth)[n:]
    relative = joint.with_offsets(-np.array(BIASES) + [0.1, 0.0, 0.0]).residual(truth)[n:]
    assert np.linalg.norm(common - base) < 0.05 * np.linalg.norm(relative - base)
    est = joint.with_offsets(-np.array(BIASES)).shared_road(truth)
    assert est.x[0] == pytest.approx(joint._road.grid[0] + np.mean(-np.array(BIASES)))
    assert est.runs.shape == (est.x.size, 3)
    assert np.all(est.std >= 0) and est.r.shape == est.x.shape
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(DeprecationWarning):
            JointObjective(objs, share_road=True)
    with pytest.raises(InputError, match="own"):
        JointObjective(objs, road="both")


WIDE = (1.3, -0.9, 0.2)
"""Biases spread 2.2 m, wider than twice :data:`vbisi.inverse.joint.ROAD_MARGIN` (field GPS)."""


def test_a_road_read_at_offsets_wider_than_the_margin_stays_on_its_runs():
    """Runs cut at the same measured positions (as field runs are) but with biases spread
    2.2 m: posed at its registered offsets (``like(..., regrid=True)``), the block's grid lies
    ``ROAD_MARGIN`` inside every run's road at its shift, so no run is read past its road's end.
    At the true offsets the block is then at the noise floor of biases spread 0.8 m (the same
    roads, noise and speeds); on the grid of offsets 0 one run is read 0.1 m past its end
    (``np.interp`` holds the end value there) and the block is ~36x that floor, a step a fit
    can only charge to the vehicle (a field-like campaign's joint: misfit 2.7x, tyre damping
    -70 %, before the grid followed the registration)."""
    import vbisi.inverse.joint as joint_module

    narrow_objs, truth, _ = simulated_runs(BIASES, SPEEDS, cut_measured=True)
    wide_objs, _, _ = simulated_runs(WIDE, SPEEDS, cut_measured=True)
    narrow = JointObjective(narrow_objs, road="shared").with_offsets(-np.array(BIASES))
    kept = JointObjective(wide_objs, road="shared").with_offsets(-np.array(WIDE))  # grid of offsets 0
    wide = kept.like(kept.objectives, regrid=True)
    road = wide._road
    for i, (obj, rd) in enumerate(zip(wide.objectives, road.readings(wide.objectives), strict=True)):
        x = road.reading_at(i, rd, obj)
        assert x[0] >= obj.grid[0] + joint_module.ROAD_MARGIN - 1e-9
        assert x[-1] <= obj.grid[-1] - joint_module.ROAD_MARGIN + 1e-9
    assert wide.like(wide.objectives)._road.grid is road.grid  # kept while a fit moves offsets
    np.testing.assert_array_equal(wide.road_overrun(), 0.0)
    over = kept.road_overrun()  # the grid of offsets 0: the 1.1 m shifts pass the 1 m margin
    assert over.max() == pytest.approx(0.1, abs=0.01)
    np.testing.assert_array_equal(JointObjective(narrow_objs, road="own").road_overrun(), 0.0)

    def rms(joint):
        n = joint.size - joint._road.size
        return float(np.sqrt(np.mean(joint.residual(truth)[n:] ** 2)))

    floor = rms(narrow)
    assert rms(wide) < 1.3 * floor
    assert rms(kept) > 10.0 * floor


def test_a_fit_that_reads_past_a_road_says_so(shifted, monkeypatch):
    """A grid set past the runs' roads (a negative margin stands in for offsets that moved
    further than the margin in the fit): the joint fit warns, naming how far and which run."""
    import vbisi.inverse.joint as joint_module
    from vbisi.inverse.identify import identify

    objs, truth, _ = shifted
    monkeypatch.setattr(joint_module, "ROAD_MARGIN", -0.5)
    joint = JointObjective(objs[:2], road="shared")
    with pytest.warns(RuntimeWarning, match=r"read 0\.[45]\d* m past the end of run"):
        identify(
            joint, truth, optimizer="least-squares", max_evaluations=60, noise_rms=np.full(4, 0.002),
            nuisance=Nuisance(offset="free", offset_sigma=0.5), uncertainty=False,
        )  # fmt: skip


@pytest.mark.parametrize("lines", [(), (13.0, 7.4)])
def test_the_blocks_jacobian_matches_differences_of_the_residual(shifted, lines):
    objs, truth, _ = shifted
    objs = [dataclasses.replace(o, lines_hz=lines) for o in objs]
    joint = JointObjective(objs, road="shared")
    runs = [RunNuisance(o, Nuisance(offset="free", offset_sigma=0.5)) for o in objs]
    problem = JointProblem(joint, runs)
    x = np.concatenate([truth, np.exp(-np.array(BIASES) + 0.01)])  # offsets 1 cm off the truth
    prior = x.copy()
    lo, hi = np.full(x.size, -5.0), np.full(x.size, 5.0)
    jac = problem.least_squares_jac(prior, (lo, hi))(np.zeros(x.size))
    rows = slice(joint.size - joint._road.size, joint.size)
    for k in (12, 9, 19, 20, 21):  # EI_1, rhoA, each offset
        h = 1e-4 if k >= 19 else 1e-5
        up, dn = np.zeros(x.size), np.zeros(x.size)
        up[k], dn[k] = h, -h
        num = (problem.residual(prior * np.exp(up)) - problem.residual(prior * np.exp(dn)))[rows] / (2 * h)
        scale = np.linalg.norm(num)
        assert scale > 0
        assert np.linalg.norm(jac[rows, k] - num) < 0.05 * scale, k
    cols = problem.columns(truth, problem.split(x)[1])
    for c, k in zip(cols, (19, 20, 21), strict=True):
        np.testing.assert_allclose(
            c[2][rows], jac[rows, k], rtol=1e-6, atol=1e-9 * np.abs(jac[rows, k]).max()
        )


@pytest.mark.parametrize("lines", [(), (13.0, 7.4)])
def test_noise_samples_reach_the_road_block_as_the_residual_does(shifted, lines):
    """The fit check's noise draws: the road block of a noise draw is the block of the runs'
    roads made from the noise accelerations alone (the block is linear in the accelerations)."""
    objs, truth, _ = shifted
    objs = [dataclasses.replace(o, lines_hz=lines) for o in objs]
    joint = JointObjective(objs, road="shared").with_offsets(-np.array(BIASES))
    joint.noise_rms = np.full((3, 4), 0.01)
    E = joint.noise_samples(truth, 3, 7)
    assert E.shape == (3, joint.size)
    n = joint.size - joint._road.size
    rng = np.random.default_rng(7)  # the same draws in the same order
    per_run = [rng.standard_normal((3, *o.measurement.acc.shape)) * 0.01 for o in joint.objectives]
    noisy = joint.like(
        [o.with_accelerations(d[1], gravity=0.0) for o, d in zip(joint.objectives, per_run, strict=True)]
    )
    np.testing.assert_allclose(E[1, n:], noisy.residual(truth)[n:], rtol=1e-9, atol=1e-12)
    assert np.std(E[:, n:]) > 0


def test_register_runs_frees_each_offset_at_its_registered_value(shifted):
    objs, truth, _ = shifted
    joint = JointObjective(objs, road="shared")
    runs = [RunNuisance(o, Nuisance()) for o in objs]  # offsets fixed at 0 by the user
    out, reg = register_runs(joint, runs, truth)
    assert joint.registration is reg
    assert reg.registered.all()
    true = -np.array(BIASES)
    np.testing.assert_allclose(reg.relative, true - true.mean(), atol=0.01)
    for r, v in zip(out, reg.offsets, strict=True):
        assert 0 in r.free and r.mean[0] == v and r.sigma[0] == reg.sigma
    assert reg.sigma >= 0.5  # the runs' own prior width (Nuisance's default 0.5 m)


def test_the_identification_file_has_a_joint_road(shifted, tmp_path):
    scenario = parse_scenario(tomllib.loads(vbisi.cli.commands._preset_text("paper")), "preset:paper")
    text = identification_template(scenario.vehicle, scenario.beam)
    assert parse_identification(tomllib.loads(text)).joint == {"road": "own", "speed_scale": "auto"}
    cfg = parse_identification(tomllib.loads(text + '\n[joint]\nroad = "shared"\n'))
    assert cfg.joint == {"road": "shared", "speed_scale": "auto"}
    assert cfg.to_dict()["joint"] == {"road": "shared", "speed_scale": "auto"}
    fixed = parse_identification(tomllib.loads(text + '\n[joint]\nroad = "shared"\nspeed_scale = "fixed"\n'))
    assert fixed.joint["speed_scale"] == "fixed"
    with pytest.raises(InputError, match="'auto' or 'fixed'") as err:
        parse_identification(tomllib.loads(text + '\n[joint]\nspeed_scale = "free"\n'))
    assert err.value.field == "joint.speed_scale"
    assert "joint" not in parse_identification(tomllib.loads(text)).to_dict()
    bad = tmp_path / "id.toml"
    bad.write_text(text + '\n[joint]\nroad = "mine"\n')
    objs, _, _ = shifted
    paths = []
    for k, o in enumerate(objs[:2]):
        m = o.measurement
        cols = {"t": m.t, "x1": m.x[:, 0], "x2": m.x[:, 1]}
        cols.update({c: m.acc[:, j] for j, c in enumerate(("acc_s1", "acc_s2", "acc_u1", "acc_u2"))})
        paths.append(tmp_path / f"run{k}.csv")
        write_csv(paths[-1], cols)
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "vbisi",
            "batch",
            *map(str, paths),
            "--config",
            str(bad),
            "--joint",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode != 0
    assert "joint.road" in out.stderr and "'own' or 'shared'" in out.stderr, out.stderr


@pytest.mark.slow
def test_a_campaign_from_the_independent_generator_shares_its_road():
    """Four crossings of the 20 m bridge by the stiff truck (vbisi.synth.independent, not vbisi's
    simulator) over one road at 7.4-9.6 m/s, white noise, positions shifted by known GPS biases."""
    from vbisi.experiments import robustness as R
    from vbisi.inverse.identify import identify
    from vbisi.inverse.registration import bandpass
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import exact_run

    veh, beam = R.VEHICLES["stiff"], R.BRIDGES["L20-6.0Hz"]
    road = iso8608_profile("A", -40.0, beam.length + 60.0, np.random.default_rng(11))
    known = Known.from_truth(veh, beam)
    biases, speeds = (0.42, -0.31, 0.22, -0.55), (8.1, 9.6, 7.4, 8.8)
    objs, f1 = [], None
    for k, (b, v) in enumerate(zip(biases, speeds, strict=True)):
        res = simulate_crossing(veh, beam, road, v, x_start=-20.0, x_after=12.0)
        f1 = float(res.truth["bridge_frequencies_hz"][0])
        noise = 0.5 * np.array(R.NOISE)
        cols = exact_run(res, beam.length, lead=8.0, noise_rms=noise, rng=np.random.default_rng(40 + k))
        x = np.column_stack([cols["x1"], cols["x2"]]) + b
        acc = np.column_stack([cols[c] for c in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")])
        objs.append(make_objective(Measurement(cols["t"], x, acc, source=f"c{k}"), _config(known)))
    truth = pack(veh, beam)
    prior = truth * np.random.default_rng(3).uniform(0.8, 1.2, truth.size)
    nu = Nuisance(offset="free", offset_sigma=0.5)
    out = identify(JointObjective(objs, road="shared"), prior, rng=0, noise_rms=noise, nuisance=nu)
    true = -np.array(biases)
    reg = out.extra["registration"]
    rel = np.array(reg["relative_m"])
    assert all(reg["registered"])
    assert np.sqrt(np.mean((rel - (true - true.mean())) ** 2)) < 0.03
    for i, t in enumerate(true):
        off = out.extra["nuisance"][f"offset_m[{i}]"]
        assert off["ci95"][0] < t < off["ci95"][1], (i, off)
    est = np.array([out.extra["nuisance"][f"offset_m[{i}]"]["value"] for i in range(4)])
    assert np.sqrt(np.mean(((est - est.mean()) - (true - true.mean())) ** 2)) < 0.03
    sr = out.extra["shared_road"]
    step = float(sr.x[1] - sr.x[0])
    cut = slice(int(2 / step), sr.x.size - int(2 / step))
    t_band = bandpass(road.elevation_at(sr.x), step, 0.15, 2.0)[cut]
    e_band = bandpass(sr.r, step, 0.15, 2.0)[cut]
    assert np.sqrt(np.mean((e_band - t_band) ** 2)) < 0.3 * np.sqrt(np.mean(t_band**2))
    lo, hi = out.uncertainty["f1_hz"]["ci95"]
    assert lo < f1 < hi


def _config(known):
    scenario = parse_scenario(tomllib.loads(vbisi.cli.commands._preset_text("paper")), "preset:paper")
    config = parse_identification(tomllib.loads(identification_template(scenario.vehicle, scenario.beam)))
    return dataclasses.replace(config, known=known)


def test_an_engine_lines_residue_leaves_the_runs_and_the_shared_road(shifted):
    """Each run's accelerations carry a residue of two engine lines (amplitudes and phases of its
    own): given their frequencies, it is fitted out of every run's residual and of the shared
    road's block (the runs' residues fitted out of the deviations together: a run's also from
    the mean's share in the others' rows). Measured: 0.2 % of it left in each part, the bridge's
    response to the residue's contact forces (tests/test_objective_lines.py)."""
    objs, truth, _ = shifted
    rng = np.random.default_rng(3)
    residues = []
    for o in objs:
        t = o.measurement.t
        r = np.zeros_like(o.measurement.acc)
        for f in (13.0, 7.4):
            phase = rng.uniform(0, 2 * np.pi, 4)
            r += rng.uniform(0.005, 0.03, 4) * np.cos(2 * np.pi * f * t[:, None] + phase)
        residues.append(r)
    moved = {}
    for lines in ((), (13.0, 7.4)):
        clean = [dataclasses.replace(o, lines_hz=lines) for o in objs]
        joint = JointObjective(clean, road="shared").with_offsets(-np.array(BIASES))
        dirty = joint.like(
            [
                o.with_accelerations(o.measurement.acc + r)
                for o, r in zip(joint.objectives, residues, strict=True)
            ]
        )
        n = joint.size - joint._road.size
        d = dirty.residual(truth) - joint.residual(truth)
        moved[lines] = (np.linalg.norm(d[:n]), np.linalg.norm(d[n:]))
    before, after = moved[()], moved[(13.0, 7.4)]
    assert after[0] < 1e-2 * before[0] and after[1] < 1e-2 * before[1], moved
