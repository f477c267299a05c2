"""The common along-track position offset: exact relabelling, and recovered when free (issue 11)."""

from __future__ import annotations

import numpy as np
import pytest

from vbisi.errors import InputError
from vbisi.inverse.identify import Nuisance, identify
from vbisi.inverse.objective import Measurement, Objective
from vbisi.model.bridge import natural_frequencies
from vbisi.model.params import unpack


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
    from vbisi.io.config import parse_identification

    base = {
        "known": {"M": 20000.0, "D": 4.85, "length": 30.0, "elements": 2},
        "prior": {"d1": 2.0, "cs1": 1e4, "cs2": 1e4, "ks1": 1e5, "ks2": 1e5, "mu1": 500.0, "mu2": 500.0,
                  "ku1": 1e6, "ku2": 1e6, "rhoA": 1e4, "alpha": 0.5, "beta": 1e-3, "EI": 1e10},
    }  # fmt: skip

    def offset_keys(nu):
        return {k: nu[k] for k in ("offset", "offset_sigma")}

    assert offset_keys(parse_identification(base).nuisance) == {"offset": "auto", "offset_sigma": None}
    assert parse_identification({**base, "nuisance": {"offset": 0.2}}).nuisance["offset"] == 0.2
    cfg = parse_identification({**base, "nuisance": {"offset": "free", "offset_sigma": 0.3}})
    assert offset_keys(cfg.nuisance) == {"offset": "free", "offset_sigma": 0.3}
    assert cfg.to_dict()["nuisance"] == cfg.nuisance
    for bad in ({"offset": "loose"}, {"offset_sigma": -1.0}, {"lag": 0.1}):
        with pytest.raises(InputError) as e:
            parse_identification({**base, "nuisance": bad})
        assert "nuisance" in str(e.value)


# --------------------------------------------------------------------------- latency, speed scale


def test_bridge_positions_undo_a_latency_and_a_speed_scale():
    # Closed form: braking x(t) = x0 + v0 t - a t^2 / 2, the GPS stamped tau late (measured
    # x(t - tau)) and its distances scaled by 1 / s about mid-span (wheelbase kept).
    from vbisi.inverse.objective import bridge_positions

    L, D, tau, s = 20.0, 4.0, 0.12, 1.03
    t = np.arange(0.0, 6.0, 1e-3)

    def front(tt):
        return -10.0 + 9.0 * tt - 0.4 * tt**2

    true = np.column_stack([front(t), front(t) - D])
    lag = np.column_stack([front(t - tau), front(t - tau) - D])
    mean = lag.mean(axis=1, keepdims=True)
    measured = L / 2 + (mean - L / 2) / s + (lag - mean)
    got = bridge_positions(t, measured, L, offset=0.0, latency=tau, speed_scale=s)
    # Linear interpolation of a parabola sampled every 1 ms: error below a dt^2 / 8; the last
    # tau is extrapolated with the end speed (error s a tau^2 / 2 there, a = 0.8 m/s^2).
    inside = t <= t[-1] - tau
    assert np.max(np.abs(got[inside] - true[inside])) < 1e-6
    assert np.max(np.abs(got - true)) < 1.01 * s * 0.4 * tau**2
    moved = bridge_positions(t, true, L, offset=0.3)
    assert np.array_equal(moved, true + 0.3)


def test_nuisance_objective_is_the_objective_of_the_corrected_positions(paper_case):
    # The objective of lagged, scaled positions corrected by with_nuisance is the objective of
    # the true positions on the same grid (an identity, independent of the estimator).
    c = paper_case
    m = c.measurement
    tau, s, L = 0.05, 1.02, c.known.length
    lag = np.column_stack([np.interp(m.t - tau, m.t, m.x[:, i]) for i in range(2)])
    mean = lag.mean(axis=1, keepdims=True)
    keep = m.t >= tau + 0.01
    t = m.t[keep] - m.t[keep][0]
    measured = (L / 2 + (mean - L / 2) / s + (lag - mean))[keep]
    obj = _objective(Measurement(t, measured, m.acc[keep]), c.known)
    corrected = obj.with_nuisance(0.0, tau, s)
    ref = _objective(Measurement(t, m.x[keep], m.acc[keep]), c.known).with_positions(
        m.x[keep], obj.nuisance_grid()
    )
    r, r0 = corrected.residual(c.truth), ref.residual(c.truth)
    assert r.shape == r0.shape
    assert np.max(np.abs(r - r0)) < 1e-6 * np.max(np.abs(obj.residual(c.truth)))
    # the same grid for every correction: the estimator compares their residuals
    assert np.array_equal(corrected.grid, obj.with_nuisance(0.3, -0.02, 0.99).grid)


@pytest.fixture(scope="module")
def braking():
    """Independent generator (vbisi.synth.independent): the stiff truck over the 20 m bridge, +10 %
    on the approach and braking -20 % across the bridge; exact accelerations and positions."""
    from vbisi.experiments.robustness import BRIDGES, VEHICLES, _crossing
    from vbisi.model.params import Known, pack
    from vbisi.synth.independent_raw import exact_run

    veh, beam = VEHICLES["stiff"], BRIDGES["L20-6.0Hz"]
    cols = exact_run(_crossing(veh, beam, 11, variable=True), beam.length, lead=10.0)
    acc = np.column_stack([cols[k] for k in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")])
    known = Known(M=veh.total_mass, D=veh.wheelbase, length=beam.length, n_elements=beam.n_elements)
    truth = pack(veh, beam)
    return cols["t"], np.column_stack([cols["x1"], cols["x2"]]), acc, known, truth, beam


def test_free_latency_and_speed_scale_are_recovered_on_a_braking_crossing(braking):
    t, x, acc, known, truth, beam = braking
    tau, s, L = 0.06, 1.015, beam.length
    lag = np.column_stack([np.interp(t - tau, t, x[:, i]) for i in range(2)])
    mean = lag.mean(axis=1, keepdims=True)
    keep = t >= tau + 0.01
    tk = t[keep] - t[keep][0]
    measured = (L / 2 + (mean - L / 2) / s + (lag - mean))[keep]
    prior = truth * np.random.default_rng(3).uniform(0.9, 1.1, truth.size)
    noise = 1e-3 * acc.std(axis=0)
    f1 = natural_frequencies(beam, 1)[0]
    kw = {"rng": 0, "prior_sigma": 0.12, "noise_rms": noise}
    exact = identify(_objective(Measurement(tk, x[keep], acc[keep]), known), prior, **kw)
    obj = _objective(Measurement(tk, measured, acc[keep]), known)
    nu = Nuisance(offset="free", latency="free", latency_sigma=0.1, speed_scale="free")
    r = identify(obj, prior, nuisance=nu, **kw)
    est = r.extra["nuisance"]
    for name, value in (("offset_m", 0.0), ("latency_s", tau), ("speed_scale", s)):
        e = est[name]
        assert e["std"] > 0 and e["ci95"][0] <= value <= e["ci95"][1], (name, e)
    assert est["latency_s"]["value"] == pytest.approx(tau, abs=0.02)
    assert est["speed_scale"]["value"] == pytest.approx(s, abs=0.005)
    assert "offset_m" in est["latency_s"]["correlation"]
    err, err_exact = abs(r.frequencies_hz[0] / f1 - 1), abs(exact.frequencies_hz[0] / f1 - 1)
    assert err < max(2 * err_exact, 0.003)
    lo, hi = r.uncertainty["f1_hz"]["ci95"]
    assert lo <= f1 <= hi
    # theta's intervals carry the nuisances' uncertainty: wider than with them fixed at the truth
    fixed = identify(obj, prior, nuisance=Nuisance(latency=tau, speed_scale=s), **kw)
    assert fixed.extra["nuisance"]["latency_s"] == {"value": tau, "std": 0.0, "fixed": True}
    w_free, w_fixed = hi - lo, np.diff(fixed.uncertainty["f1_hz"]["ci95"])[0]
    assert w_free > w_fixed
    assert abs(fixed.frequencies_hz[0] / f1 - 1) < max(2 * err_exact, 0.003)


def test_new_nuisance_options_are_checked():
    for bad in (
        {"latency": "loose"},
        {"latency": float("nan")},
        {"latency": "free", "latency_sigma": 0.0},
        {"speed_scale": 0.0},
        {"speed_scale": "auto"},
        {"speed_scale": "free", "speed_scale_sigma": -1.0},
    ):
        with pytest.raises(InputError):
            Nuisance(**bad)
    n = Nuisance(offset="free", latency="free", speed_scale=1.01)
    assert n.free() == (0, 1) and n.road() and n.values().tolist() == [0.0, 0.0, 1.01]
    assert not Nuisance(offset="free").road()


def test_nuisance_table_round_trip_and_bad_values():
    from vbisi.io.config import NUISANCE_DEFAULTS, parse_identification

    base = {
        "known": {"M": 20000.0, "D": 4.85, "length": 30.0, "elements": 2},
        "prior": {"d1": 2.0, "cs1": 1e4, "cs2": 1e4, "ks1": 1e5, "ks2": 1e5, "mu1": 500.0, "mu2": 500.0,
                  "ku1": 1e6, "ku2": 1e6, "rhoA": 1e4, "alpha": 0.5, "beta": 1e-3, "EI": 1e10},
    }  # fmt: skip
    assert parse_identification(base).nuisance == NUISANCE_DEFAULTS
    table = {"offset": 0.1, "latency": "free", "latency_sigma": 0.03, "speed_scale": "free",
             "speed_scale_sigma": 0.004}  # fmt: skip
    cfg = parse_identification({**base, "nuisance": table})
    assert {k: cfg.nuisance[k] for k in table} == table
    again = parse_identification({**base, "nuisance": {k: v for k, v in cfg.to_dict()["nuisance"].items()
                                                       if v is not None}})  # fmt: skip
    assert again.nuisance == cfg.nuisance
    assert parse_identification({**base, "nuisance": {"latency": 0.08}}).nuisance["latency"] == 0.08
    bad_tables = (
        {"latency": "loose"}, {"latency": True}, {"latency_sigma": 0.0}, {"speed_scale": "auto"},
        {"speed_scale": 0.0}, {"speed_scale": 3.0}, {"speed_scale_sigma": -0.1}, {"scale": 1.0},
    )  # fmt: skip
    for bad in bad_tables:
        with pytest.raises(InputError) as e:
            parse_identification({**base, "nuisance": bad})
        assert "nuisance" in str(e.value), bad


def test_resolve_nuisance_against_the_sidecar():
    from vbisi.app.workflows import resolve_nuisance
    from vbisi.io.config import NUISANCE_DEFAULTS

    side = {"position_sigma_m": 0.3, "latency_sigma_s": 0.025, "speed_scale_sigma": 0.002}
    assert NUISANCE_DEFAULTS["latency"] == 0.0  # fixed unless asked for (docs/robustness.md)
    auto = {**NUISANCE_DEFAULTS, "latency": "auto"}
    nu = resolve_nuisance(auto, side)
    assert nu["offset"] == "free" and nu["latency"] == "free" and nu["speed_scale"] == 1.0
    assert (nu["offset_sigma"], nu["latency_sigma"], nu["speed_scale_sigma"]) == (0.3, 0.025, 0.002)
    old = resolve_nuisance(auto, {"position_sigma_m": 0.3})  # a sidecar from before the latency
    assert old["offset"] == "free" and old["latency"] == 0.0
    none = resolve_nuisance(auto, None)
    assert none["offset"] == 0.0 and none["latency"] == 0.0 and none["latency_sigma"] == 0.2
    Nuisance(**nu), Nuisance(**old), Nuisance(**none)


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory):
    from vbisi.cli.commands import main
    from vbisi.io.templates import identification_template
    from vbisi.model.params import PAPER_BEAM, PAPER_VEHICLE

    d = tmp_path_factory.mktemp("sim")
    assert main(["simulate", "--preset", "paper", "--out", str(d), "--quiet"]) == 0
    (d / "id.toml").write_text(identification_template(PAPER_VEHICLE, PAPER_BEAM))
    return d


@pytest.mark.parametrize(
    ("line", "expect"),
    [
        ('latency = "loose"', "nuisance.latency"),
        ("latency_sigma = 0", "nuisance.latency_sigma"),
        ('speed_scale = "auto"', "nuisance.speed_scale"),
        ("speed_scale = -1", "nuisance.speed_scale"),
        ("speed_scale_sigma = -0.5", "nuisance.speed_scale_sigma"),
    ],
)
def test_bad_nuisance_values_exit_2_with_one_line(sim_dir, tmp_path, capsys, line, expect):
    from vbisi.cli.commands import main

    text = (sim_dir / "id.toml").read_text()
    key = line.split(" =")[0]
    lines = [ln for ln in text.splitlines() if not ln.startswith(key + " ")]
    text = "\n".join(lines).replace("[nuisance]", f"[nuisance]\n{line}", 1)
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    code = main(["identify", str(sim_dir / "run.csv"), "--config", str(cfg), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert expect in err and str(cfg) in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_summary_line_names_each_free_nuisance():
    from types import SimpleNamespace

    from vbisi.cli.commands import _fit_line

    nuis = {
        "offset_m": {"value": -0.12, "std": 0.05, "ci95": [-0.218, -0.022]},
        "latency_s": {"value": 0.031, "std": 0.01, "ci95": [0.0114, 0.0506]},
        "speed_scale": {"value": 1.0, "std": 0.0, "fixed": True},
    }
    line = _fit_line(SimpleNamespace(extra={"fit": None, "nuisance": nuis}))
    assert "position offset -0.120 m (+- 0.098)" in line
    assert "GPS latency +0.031 s (+- 0.020)" in line
    assert "speed scale" not in line  # fixed: nothing estimated
