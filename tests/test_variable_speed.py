"""Variable speed: objective, identification and simulation against VBI-2D's peer runs.

Independent truth: two VBI-2D runs of the same truck, bridge and road (tests/data/vbi2d_runs,
README there), one at 12 m/s and one braking at 0.8 m/s^2 on the bridge. The exact signals
(VBI-2D's accelerations and axle positions) must give an objective at the true parameters as
small when braking as at constant speed (the identity R1(x) = R2(x) does not depend on the
speed), identification must return the truth, and ``vbisi simulate`` of the braking scenario
must reproduce VBI-2D's accelerations and contact forces.
"""

from __future__ import annotations

import csv
import gzip
from pathlib import Path as FsPath

import numpy as np
import pytest

from vbisi.app.workflows import identify_runs
from vbisi.cli.commands import main
from vbisi.errors import InputError
from vbisi.inverse.objective import Measurement, Objective
from vbisi.inverse.signals import detrend_basis
from vbisi.io.config import parse_identification
from vbisi.model.bridge import modal_basis
from vbisi.model.params import Beam, HalfCar, Known, pack, parameter_names
from vbisi.model.simulation import SpeedProfile, constant_speed_path, profile_path

DATA = FsPath(__file__).parent / "data" / "vbi2d_runs"
RUNS = {"const": "e01truck_const12_isoA_damp3.csv.gz", "braking": "e01truck_braking_isoA_damp3.csv.gz"}
G = 9.81
# The README's truck and bridge (VBI-2D's E01 example); inertia 0.762 ms d1 d2 as in the README.
TRUCK = HalfCar(
    ms=10500.0, d1=2.5, d2=2.5, mu1=900.0, mu2=900.0, cs1=1e4, cs2=1e4, ks1=6e6, ks2=6e6,
    ku1=1.75e6, ku2=1.75e6, inertia=0.762 * 10500.0 * 2.5 * 2.5,
)  # fmt: skip


def _beam(n_elements: int) -> Beam:
    return Beam(
        length=25.0, n_elements=n_elements, EI=3.5e10 * 1.3901, rhoA=18358.0, alpha=1.234, beta=4.668e-4
    )


def _known(n_elements: int) -> Known:
    return Known(M=12300.0, D=5.0, length=25.0, n_elements=n_elements, inertia_factor=0.762)


def load_run(name: str) -> dict[str, np.ndarray]:
    with gzip.open(DATA / RUNS[name], "rt") as fh:
        rows = list(csv.reader(fh))
    data = np.array(rows[1:], dtype=float)
    return {key: data[:, j] for j, key in enumerate(rows[0])}


def measurement(run: dict[str, np.ndarray], x_from: float = -10.0) -> Measurement:
    """The exact signals from the front axle at ``x_from`` on (the integration starts there)."""
    k = run["x1_front_m"] >= x_from
    t = run["t_s"][k]
    t = t[0] + (t[-1] - t[0]) / (t.size - 1) * np.arange(t.size)  # the file's 10 digits
    acc = [run[c][k] for c in ("zs1_acc_m_s2", "zs2_acc_m_s2", "zu1_acc_m_s2", "zu2_acc_m_s2")]
    return Measurement(t, np.column_stack([run["x1_front_m"][k], run["x2_rear_m"][k]]), np.column_stack(acc))


@pytest.fixture(scope="module")
def runs():
    return {name: load_run(name) for name in RUNS}


# ---------------------------------------------------------------------------------------------
# Objective


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_objective_at_truth_is_as_small_braking_as_at_constant_speed(runs, backend):
    """Observed: 1.9e-10 (constant) and 1.6e-10 (braking); 3.3e-6 braking before the fix.

    From x1 = -10 m the integration starts in motion: each channel's unknown initial velocity
    adds a drift v0 t, which at variable speed is not a polynomial in x.
    """
    known, theta = _known(40), pack(TRUCK, _beam(40))
    J = {}
    for name, run in runs.items():
        obj = Objective(
            measurement(run), known, gravity=G, backend=backend, highpass_hz=2.0, lowpass_per_m=3.0
        )
        J[name] = obj(theta)
    assert J["const"] < 1e-9
    assert J["braking"] < 10 * J["const"]


def test_drift_of_integration_constants_is_removed_at_variable_speed(runs):
    """A drift ``c + v0 t_i(x)`` of either axle's road is removed; polynomials in x keep it."""
    from vbisi.inverse.signals import ResidualFilter

    m = measurement(runs["braking"])
    obj = Objective(m, _known(40), gravity=G, backend="numpy", highpass_hz=2.0, lowpass_per_m=3.0)
    f = obj.filter
    plain = ResidualFilter(f.step, f.detrend_degree, f.highpass_per_m, f.lowpass_per_m)
    for i in range(2):
        drift = obj._interp[i] @ (0.3 + 0.15 * (m.t - m.t[0]))
        assert np.linalg.norm(f(drift)) < 1e-9 * np.linalg.norm(drift)
        assert np.linalg.norm(plain(drift)) > 1e-5 * np.linalg.norm(drift)  # 2.8e-5 observed


def test_trend_basis_reduces_to_polynomials_in_x_at_constant_speed(runs):
    obj = Objective(measurement(runs["const"]), _known(40), gravity=G, backend="numpy")
    Q = obj.filter.trend_basis(obj.grid.size)
    np.testing.assert_array_equal(Q, detrend_basis(obj.grid.size, 1))
    obj = Objective(measurement(runs["braking"]), _known(40), gravity=G, backend="numpy")
    Q = obj.filter.trend_basis(obj.grid.size)
    assert Q.shape[1] == 4  # 1, x, t1(x), t2(x)
    np.testing.assert_allclose(Q.T @ Q, np.eye(4), atol=1e-12)


# ---------------------------------------------------------------------------------------------
# Identification


def _identification(prior: np.ndarray, n_elements: int) -> dict:
    names = parameter_names(n_elements)
    return {
        "known": {"M": 12300.0, "D": 5.0, "length": 25.0, "elements": n_elements, "inertia_factor": 0.762},
        "prior": {
            **{n: float(v) for n, v in zip(names[:12], prior[:12], strict=True)},
            "EI": prior[12:].tolist(),
        },
        # Exact data: the whole band, plain least squares (no noise, so no prior weight).
        "method": {
            "highpass_hz": "none",
            "lowpass_per_m": "none",
            "prior_sigma": "none",
            "noise_rms": "none",
        },
        "physics": {"gravity": G},
    }


@pytest.mark.parametrize("name", ["braking", "const"])
def test_identification_from_a_20_percent_prior_returns_the_truth(runs, name):
    """Observed (7 elements, seed 3): braking f1 4e-5, median 0.2 %; constant 2e-5, 0.1 %."""
    ne = 7
    theta = pack(TRUCK, _beam(ne))
    prior = theta * np.random.default_rng(3).uniform(0.8, 1.2, theta.size)
    cfg = parse_identification(_identification(prior, ne))
    res = identify_runs(measurement(runs[name]), cfg)
    f1 = np.sqrt(modal_basis(_beam(40)).w2[0]) / (2 * np.pi)  # VBI-2D's 40-element bridge
    assert abs(res.frequencies_hz[0] / f1 - 1) < 1e-3
    assert np.median(np.abs(res.x / theta - 1)) < 1e-2


@pytest.mark.parametrize("name", ["braking", "const"])
def test_identification_with_the_default_method_gets_f1(runs, name):
    """The CLI's default band and MAP estimator: f1 within 0.1 % at both speeds.

    Observed (seeds 0-5): |f1 error| 5e-6 .. 5.6e-4; the median |ratio - 1| is 0.8-3.5 % at
    both speeds alike (the default band leaves the per-axle scale weakly determined).
    """
    ne = 7
    theta = pack(TRUCK, _beam(ne))
    prior = theta * np.random.default_rng(0).uniform(0.8, 1.2, theta.size)
    doc = _identification(prior, ne)
    del doc["method"]
    res = identify_runs(measurement(runs[name]), parse_identification(doc))
    f1 = np.sqrt(modal_basis(_beam(40)).w2[0]) / (2 * np.pi)
    assert abs(res.frequencies_hz[0] / f1 - 1) < 1e-3
    assert np.median(np.abs(res.x / theta - 1)) < 0.05


# ---------------------------------------------------------------------------------------------
# Paths and bad input


def test_profile_path_is_vbi2d_braking_law(runs):
    run = runs["braking"]
    dt = (run["t_s"][-1] - run["t_s"][0]) / (run["t_s"].size - 1)
    prof = SpeedProfile.constant_acceleration(12.0, -0.8, 0.0, 30.0)
    p = profile_path(prof, dt, -15.0, 25.005, 5.0)
    assert p.t.size == run["t_s"].size
    np.testing.assert_allclose(p.x, run["x1_front_m"], atol=1e-8)  # the file's 10 digits
    # closed form: v^2 = 144 - 1.6 x on the bridge, t = 1.25 + 2 x / (12 + v)
    v_end = np.sqrt(144.0 - 1.6 * 30.0)
    assert p.speed[-1] == pytest.approx(v_end, rel=1e-4)
    same = profile_path(SpeedProfile((-15.0, 0.0, 30.0), (12.0, 12.0, v_end)), dt, -15.0, 25.005, 5.0)
    np.testing.assert_allclose(same.x, p.x, atol=1e-12)
    np.testing.assert_allclose(
        np.gradient(p.x, p.t)[1:-1], p.speed[1:-1], rtol=1e-4
    )  # a dt / 4v at the switch


def test_a_single_knot_is_the_constant_speed_path():
    a = profile_path(SpeedProfile((0.0,), (8.1,)), 1e-3, -3.0, 33.0, 4.85)
    b = constant_speed_path(8.1, 1e-3, -3.0, 33.0, 4.85)
    assert a.t.size == b.t.size
    np.testing.assert_allclose(a.x, b.x, atol=1e-12)


@pytest.mark.parametrize(
    ("profile", "where"),
    [
        # brakes at 3 m/s^2 from x = 0: v^2 = 144 - 6 x; 1 m/s at x = 23.83 m, t = 1.25 + 11/3 s
        (SpeedProfile.constant_acceleration(12.0, -3.0, 0.0, 30.0), "t = 4.917 s, front axle at x = 23.83 m"),
        (SpeedProfile((-15.0, 0.0, 10.0), (12.0, 12.0, 0.5)), "x = 9.948 m"),  # v^2 = 144 - 14.375 x
        (SpeedProfile((-15.0, 0.0, 10.0), (12.0, 12.0, -3.0)), "stops"),
    ],
)
def test_stopping_or_crawling_is_bad_input_naming_time_and_position(profile, where):
    with pytest.raises(InputError, match="min_speed") as exc:
        profile_path(profile, 1e-3, -15.0, 25.0, 5.0)
    assert where in str(exc.value)


def _scenario(tmp_path: FsPath, run_keys: str, road: str = 'kind = "smooth"') -> FsPath:
    text = f"""[vehicle]
ms = 10500.0
d1 = 2.5
d2 = 2.5
mu1 = 900.0
mu2 = 900.0
cs1 = 1e4
cs2 = 1e4
ks1 = 6e6
ks2 = 6e6
ku1 = 1.75e6
ku2 = 1.75e6
inertia = 50000.0

[bridge]
length = 25.0
elements = 40
EI = 4.865e10
rhoA = 18358.0
alpha = {1.234}
beta = {4.668e-4}

[road]
{road}

[run]
{run_keys}
gravity = 9.81
"""
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("keys", "field", "words"),
    [
        ("speed = 12.0\nacceleration = -3.0\naccel_from = 0.0", "run.speed", ("x = 23.83 m", "t = 4.917 s")),
        ("speed = [12.0, 12.0, 0.0]\nspeed_at = [-15.0, 0.0, 20.0]", "run.speed", ("stops", "x = 19.")),
        ("speed = [12.0, 1.5]\nspeed_at = [0.0, 20.0]\nmin_speed = 2.0", "run.speed", ("min_speed = 2",)),
        ("speed = [12.0, 9.0]", "run.speed_at", ()),
        ("speed = [12.0, 9.0]\nspeed_at = [0.0]", "run.speed", ()),
        ("speed = [12.0, 9.0]\nspeed_at = [5.0, 0.0]", "run.speed_at", ()),
        ("speed = 12.0\naccel_from = 0.0", "run.accel_from", ()),
        ("speed = 0.5", "run.speed", ("min_speed",)),
    ],
)
def test_bad_speed_profile_exits_2_naming_file_and_field(tmp_path, capsys, keys, field, words):
    path = _scenario(tmp_path, f"{keys}\ndt = 1e-3\nx_start = -15.0\nx_end = 25.0")
    out = tmp_path / "out"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert str(path) in err and field in err
    for w in words:
        assert w in err
    assert not out.exists() or not any(out.iterdir())


def test_identify_rejects_a_stopping_run(runs):
    run = runs["braking"]
    m = measurement(run)
    x = m.x.copy()
    x[2000:2100] = x[2000]  # the truck stands still for 0.1 s
    x[2100:] -= x[2100, 0] - x[2000, 0]
    with pytest.raises(InputError, match="min_speed") as exc:
        Measurement(m.t, x + np.arange(x.shape[0])[:, None] * 1e-9, m.acc)
    assert f"t = {m.t[2000]:.4g} s" in str(exc.value)


# ---------------------------------------------------------------------------------------------
# Simulation against the braking peer run


@pytest.mark.parametrize(
    ("name", "speed_keys"),
    [
        ("braking", "speed = 12.0\nacceleration = -0.8\naccel_from = 0.0\naccel_to = 25.0\nx_end = 25.005"),
        ("const", "speed = 12.0\nx_end = 25.0"),
    ],
)
def test_simulate_scenario_matches_vbi2d(tmp_path, runs, name, speed_keys):
    """Observed (braking / constant): accelerations within 1.9e-5 / 1.4e-5 of their peak,
    contact forces within 4.9e-6 / 4.1e-6 (VBI-2D's time grid and its road under the wheels).
    Acceptance: 1 % and 0.1 %."""
    run = runs[name]
    t = run["t_s"]
    dt = float((t[-1] - t[0]) / (t.size - 1))
    # The road VBI-2D put under the wheels, both axles' samples together.
    x = np.r_[run["x1_front_m"], run["x2_rear_m"]]
    h = np.r_[run["h1_m"], run["h2_m"]]
    order = np.argsort(x)
    x, h = x[order], h[order]
    keep = np.r_[True, np.diff(x) > 1e-9]
    x, h = np.r_[x[keep], x[-1] + 0.05], np.r_[h[keep], h[-1]]  # beyond the file's 10 digits
    road = tmp_path / "road.csv"
    road.write_text("x,elevation\n" + "".join(f"{a:.17g},{b:.17g}\n" for a, b in zip(x, h, strict=True)))
    keys = f"{speed_keys}\ndt = {dt!r}\nx_start = -15.0"
    path = _scenario(tmp_path, keys, f'kind = "file"\npath = "{road}"')
    out = tmp_path / "out"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 0
    with open(out / "run.csv") as fh:
        rows = list(csv.reader(fh))
    sim = {key: np.array([r[j] for r in rows[1:]], dtype=float) for j, key in enumerate(rows[0])}
    assert sim["t"].size == t.size
    np.testing.assert_allclose(sim["x1"], run["x1_front_m"], atol=1e-8)
    errs = {}
    for mine, theirs in (
        ("acc_s1", "zs1_acc_m_s2"),
        ("acc_s2", "zs2_acc_m_s2"),
        ("acc_u1", "zu1_acc_m_s2"),
        ("acc_u2", "zu2_acc_m_s2"),
    ):
        ref = run[theirs]
        errs[mine] = np.max(np.abs(sim[mine] - ref)) / np.max(np.abs(ref))
    for mine, theirs in (("V1", "F1_N"), ("V2", "F2_N")):
        ref = run[theirs]
        on = np.isfinite(ref)
        errs[mine] = np.max(np.abs(sim[mine][on] - ref[on])) / np.max(np.abs(ref[on]))
    for ch in ("acc_s1", "acc_s2", "acc_u1", "acc_u2"):
        assert errs[ch] < 1e-2, (ch, errs)
    for ch in ("V1", "V2"):
        assert errs[ch] < 1e-3, (ch, errs)


# ---------------------------------------------------------------------------------------------
# Raw field logs of a braking crossing


def test_raw_synthesis_follows_the_speed_profile():
    """simulate --raw's synthesiser: positions and the GPS speed column follow the braking.

    The truck (paper preset) drives 8.1 m/s until its front axle reaches the bridge, then
    brakes at 0.6 m/s^2 (5.4 m/s at the end); preprocessing recovers the positions over the
    bridge to the GPS accuracy (0.3 m, as at constant speed) and the run's speed to 0.15 m/s
    (the axle delays correlate the rear axle's time-stretched signal).
    """
    import tomllib

    from vbisi import field, synth
    from vbisi.app.workflows import simulate_scenario
    from vbisi.cli.commands import _preset_text
    from vbisi.io.config import parse_scenario

    text = (
        _preset_text("paper")
        .replace("speed = 8.1          # m/s, constant", "speed = 8.1\nacceleration = -0.6\naccel_from = 0.0")
        .replace("x_start = -3.0 ", "x_start = -10.0 ")
    )
    sc = parse_scenario(tomllib.loads(text))
    crossing = simulate_scenario(sc)
    res = crossing.result
    v_end = np.sqrt(8.1**2 - 2 * 0.6 * (33.0 + 4.85))
    assert res.speed[-1] == pytest.approx(v_end, abs=0.01)
    raw = synth.synthesize_raw(crossing, np.random.default_rng(2))
    # the GPS speed column: the profile's speed plus its 0.1 m/s noise
    g = raw.gps
    tl = raw.truth.timeline
    v_true = np.interp(g.t - raw.truth.t_move, res.t, res.speed)
    on = (g.t > raw.truth.t_move) & (g.t < raw.truth.t_move + res.t[-1])
    assert np.abs(np.mean(g.speed[on] - v_true[on])) < 0.05
    assert np.std(g.speed[on] - v_true[on]) < 0.15
    run = field.preprocess(raw).runs[0]
    tr = synth.truth_on_clock(crossing, raw.truth, run.t + run.t_start)
    bridge = (tr["x"][:, 0] >= 0) & (tr["x"][:, 1] <= 30.0)
    assert np.abs(run.x - tr["x"])[bridge].max() < 0.3
    v_run = np.interp(run.t + run.t_start - raw.truth.t_move, res.t, res.speed)
    assert np.abs(run.speed - v_run)[bridge].max() < 0.15  # 0.09; 0.2 without the stretch
    assert np.interp(raw.truth.t_move, tl["t"], tl["x1"]) == pytest.approx(-10.0)


def test_slow_reference_equals_the_objective_when_braking(runs):
    """The independent per-step reference (its own trend columns) agrees at variable speed."""
    from vbisi.inverse.reference import ReferenceObjective

    ne = 7
    theta = pack(TRUCK, _beam(ne)) * 1.05
    m = measurement(runs["braking"], x_from=-3.0)
    obj = Objective(m, _known(ne), gravity=G, highpass_hz=2.0, lowpass_per_m=3.0)
    ref = ReferenceObjective(m, _known(ne), gravity=G, interpolation="lagrange6")
    r_obj, r_ref = obj.residual(theta), ref.residual(theta)
    assert np.linalg.norm(r_obj - r_ref) < 1e-6 * np.linalg.norm(r_obj)


def test_fast_residual_equals_the_plain_one_when_braking(runs):
    known = _known(40)
    theta = pack(TRUCK, _beam(40)) * np.random.default_rng(1).uniform(0.95, 1.05, 52)
    m = measurement(runs["braking"])
    plain = Objective(m, known, gravity=G, backend="numpy", highpass_hz=2.0, lowpass_per_m=3.0)
    fast = Objective(m, known, gravity=G, backend="numba", highpass_hz=2.0, lowpass_per_m=3.0)
    r0, r1 = plain.residual(theta), fast.residual(theta)
    assert np.linalg.norm(r1 - r0) < 1e-9 * np.linalg.norm(r0)
    R = fast.residuals(np.stack([theta, theta * 1.01]))
    np.testing.assert_allclose(R[0], r1, rtol=0, atol=1e-12 * np.abs(r1).max())


def test_identify_cli_rejects_a_run_that_stops(runs, tmp_path, capsys):
    m = measurement(runs["braking"])
    x = m.x.copy()
    x[2000:] = x[2000]  # stops for good at row 2000
    cols = {"t": m.t, "x1": x[:, 0], "x2": x[:, 1]}
    cols.update({c: m.acc[:, j] for j, c in enumerate(("acc_s1", "acc_s2", "acc_u1", "acc_u2"))})
    run_csv = tmp_path / "run.csv"
    with run_csv.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        w.writerows(np.column_stack(list(cols.values())).tolist())
    theta = pack(TRUCK, _beam(7))
    doc = _identification(theta, 7)
    lines = ["[known]", *(f"{k} = {v!r}" for k, v in doc["known"].items()), "[prior]"]
    lines += [f"{k} = {v!r}" for k, v in doc["prior"].items()]
    config = tmp_path / "id.toml"
    config.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    assert main(["identify", str(run_csv), "--config", str(config), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(run_csv) in err and "x1" in err
    assert f"t = {m.t[2000]:.4g} s" in err and f"x = {x[2000, 0]:.4g} m" in err and "stops" in err
    assert not out.exists() or not any(out.iterdir())
