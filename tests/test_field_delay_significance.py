"""Trustworthy delays (issue 25): every axle delay states its significance, and the track falls
back to GPS speed and the accelerometers' longitudinal axis where the delays are noise.

Truths that vbisi's own pipeline did not make:

- *no delay at all*: two independent noise records (no common signal): the share of windows
  called significant is the false-alarm level, and a crossing's delays are never kept;
- *a tone common to both axles* (a line in the band, as a wheel's imbalance or an engine
  harmonic): its correlation peaks are high at every lag, and the surrogates say so;
- *a road* in closed form (the sine sum of tests/test_field_axle_delays.py): every window is
  significant and the delays are exact;
- *a trajectory in closed form* seen by tilted horizontal axes with a bias, and a GPS with white
  speed error: the longitudinal acceleration and the track's speed against it;
- sessions of the independent generator (:mod:`vbisi.synth.independent`) on an ISO 8608 road with
  and without its short waves, through the real ``vbisi preprocess`` command.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vbisi.field import BridgeSite, GpsLog, axle_delays, fit_track
from vbisi.field.geodesy import enu_to_geodetic
from vbisi.field.track import AXLE_DELAY_FALSE_ALARM, longitudinal_acceleration

RATE = 1000.0
D = 3.3
V = 9.0


def _t(seconds=8.0):
    return np.arange(0.0, seconds, 1.0 / RATE)


def test_noise_alone_is_significant_at_the_false_alarm_level():
    """No common signal: about 1 % of windows pass (the p-values are those of the null), no
    crossing's delays are kept, and each crossing's test says why."""
    t = _t()
    v = np.full(t.size, V)
    sig, windows = 0, 0
    for seed in range(8):
        rng = np.random.default_rng(seed)
        d = axle_delays(t, rng.standard_normal(t.size), rng.standard_normal(t.size), v, D)
        (test,) = d.tests
        assert d.t.size == 0 and not test.kept and test.reason
        assert test.false_alarm == AXLE_DELAY_FALSE_ALARM
        sig += test.significant
        windows += test.windows
    # binomial(~560, 0.01): mean 5.6; 16 or more has probability below 1e-4 (windows overlap
    # and share noise, which widens the count; the bound leaves room for it)
    assert windows > 400
    assert sig / windows <= 0.03, (sig, windows)


def test_without_the_test_noise_gives_delays():
    """The same noise without the test (``false_alarm=None``, the behaviour before): windows
    above ``min_corr`` become delays with random lags over the whole search."""
    t = _t()
    rng = np.random.default_rng(1)
    d = axle_delays(t, rng.standard_normal(t.size), rng.standard_normal(t.size), np.full(t.size, V), D,
                    false_alarm=None)  # fmt: skip
    assert d.t.size > 3
    lag = d.tau * V
    assert np.ptp(lag) > 0.1 * D  # spread over the search: noise


def test_a_tone_common_to_both_axles_is_not_a_delay():
    """A 30 Hz line in both axles (in the band): every lag a period apart peaks near 1, so the
    peak is no evidence of the wheelbase; the surrogates have the same peaks."""
    t = _t()
    rng = np.random.default_rng(4)
    tone = np.sin(2 * np.pi * 30.0 * t)
    d = axle_delays(
        t, tone + 0.2 * rng.standard_normal(t.size), tone + 0.2 * rng.standard_normal(t.size),
        np.full(t.size, V), D,
    )  # fmt: skip
    (test,) = d.tests
    assert test.corr_median > 0.8  # high peaks ...
    assert not test.kept and d.t.size == 0  # ... and not significant


def _road_acc(t, offset, seed=3):
    """Vertical acceleration of a rigid wheel at ``V t - offset`` on a sine-sum road."""
    rng = np.random.default_rng(seed)
    lam = np.geomspace(0.15, 8.0, 60)
    k = 2 * np.pi / lam
    ph = rng.uniform(0, 2 * np.pi, lam.size)
    x = V * t - offset
    return -np.sin(np.outer(x, k) + ph) @ (2e-4 * lam * k**2) * V**2


def test_a_road_makes_every_window_significant_and_exact():
    t = _t()
    rng = np.random.default_rng(2)
    af, ar = _road_acc(t, 0.0), _road_acc(t, D)
    noise = 0.2 * np.std(af)
    d = axle_delays(
        t, af + noise * rng.standard_normal(t.size), ar + noise * rng.standard_normal(t.size),
        np.full(t.size, V), D,
    )  # fmt: skip
    (test,) = d.tests
    assert test.kept and test.significant == test.windows > 40
    assert np.all(d.p_value <= AXLE_DELAY_FALSE_ALARM)
    assert test.corr_median > test.threshold
    # the lag's standard error describes the scatter about the exact delay D / V
    err = (d.tau - D / V) * V
    assert np.sqrt(np.mean(err**2)) < 3 * np.median(d.sigma) + 5e-4, err
    assert np.all(np.isfinite(d.psr)) and np.all(d.psr >= 1.0)


# ---------------------------------------------------------------------------------------------
# the longitudinal axis
# ---------------------------------------------------------------------------------------------


def _motion(t):
    """At rest 5 s, raised-cosine run-up to 8 m/s over 8 s, then a 20 % braking over 4 s."""
    u = np.clip((t - 5.0) / 8.0, 0.0, 1.0)
    v = 8.0 * (u - np.sin(2 * np.pi * u) / (2 * np.pi))
    a = np.where((u > 0) & (u < 1), (8.0 / 8.0) * (1 - np.cos(2 * np.pi * u)), 0.0)
    s = np.clip((t - 16.0) / 4.0, 0.0, 1.0)
    v = v - 1.6 * (3 * s**2 - 2 * s**3)
    a = a - 1.6 * 6 * s * (1 - s) / 4.0
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    return x, v, a


def test_longitudinal_acceleration_from_turned_biased_axes():
    """Two sensors turned by their own headings, each with a constant bias after levelling and
    white noise: the along-track acceleration comes back to the noise's level."""
    t = np.arange(0.0, 24.0, 1e-3)
    _, v, a = _motion(t)
    rng = np.random.default_rng(0)
    cols = []
    for psi, bias in ((0.7, (0.03, -0.02)), (2.9, (-0.01, 0.04))):
        h = np.column_stack([a * np.cos(psi), a * np.sin(psi)]) + np.asarray(bias)
        cols.append(h + rng.normal(0.0, 0.05, h.shape))
    tf = np.arange(0.0, 24.0, 0.1)
    vf = np.interp(tf, t, v) + rng.normal(0.0, 0.1, tf.size)
    est, info = longitudinal_acceleration(t, np.hstack(cols), (500, 4500), tf, vf)
    assert info["sensors"] == 2
    np.testing.assert_allclose(info["scale"], 1.0, atol=0.02, err_msg=str(info))
    inner = slice(2000, -2000)
    assert np.sqrt(np.mean((est - a)[inner] ** 2)) < 0.02


def _gps(t_fix, x, speed, site: BridgeSite):
    lat, lon, _ = enu_to_geodetic(np.column_stack([x, np.zeros_like(x), np.zeros_like(x)]), *site.start)
    return GpsLog(t_fix, lat, lon, np.zeros_like(x), speed)


def test_the_longitudinal_axis_steadies_the_track_speed():
    """GPS speed with 0.1 m/s white error at 10 Hz: the track's speed against the truth is
    better with the accelerometers' longitudinal axis than with the white-acceleration prior
    alone, and within 0.05 m/s RMS."""
    site = BridgeSite((36.08, 140.1), (36.08, 140.1003), 27.0)
    t = np.arange(0.0, 24.0, 1e-3)
    x, v, a = _motion(t)
    rng = np.random.default_rng(7)
    tf = np.arange(0.0, 24.0, 0.1)
    xf = np.interp(tf, t, x) + rng.normal(0.0, 1.5, tf.size)
    vf = np.abs(np.interp(tf, t, v) + rng.normal(0.0, 0.1, tf.size))
    gps = _gps(tf, xf, vf, site)
    a_meas = a + rng.normal(0.0, 0.05, t.size)
    plain = fit_track(gps, site)
    imu = fit_track(gps, site, accel=(t, a_meas))
    moving = (t > 6.0) & (t < 23.0)
    err = {
        k: np.sqrt(np.mean((tr.speed_at(t[moving]) - v[moving]) ** 2))
        for k, tr in (("plain", plain), ("imu", imu))
    }
    assert err["imu"] < 0.85 * err["plain"], err
    assert err["imu"] < 0.05, err


# ---------------------------------------------------------------------------------------------
# sessions of the independent generator, through `vbisi preprocess`
# ---------------------------------------------------------------------------------------------


def _session(folder: Path, top: float, seed: int) -> Path:
    from vbisi.experiments.robustness import BRIDGES, VEHICLES
    from vbisi.io.files import write_json
    from vbisi.io.sessions import write_session
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import synthesize_session

    vehicle, beam = VEHICLES["stiff"], BRIDGES["L20-6.0Hz"]
    road = iso8608_profile("A", -60.0, beam.length + vehicle.wheelbase + 60.0, seed, band=(0.01, top))
    res = simulate_crossing(vehicle, beam, road, 8.1, x_start=-30.0, x_after=15.0)
    session, truth = synthesize_session(res, vehicle, beam, np.random.default_rng(seed + 1))
    write_session(folder, session)
    write_json(folder / "truth.json", truth)
    return folder


def _speed_error(pre: Path, raw: Path) -> float:
    from vbisi.io.files import read_csv_columns
    from vbisi.synth.independent import SpeedProfile

    truth = json.loads((raw / "truth.json").read_text())
    path = truth["path"]
    prof = SpeedProfile(path["x0"], path["v0"], (), x_end=path["x0"] + 500.0)
    start = json.loads((pre / "summary.json").read_text())["crossings"][0]["t_start"]
    run = read_csv_columns(pre / "crossing_01" / "run.csv", ("t", "speed"), {})
    _, v, _ = prof.kinematics(start + run["t"] - truth["timeline"]["t_move"])
    return float(np.sqrt(np.mean((run["speed"] - v) ** 2)))


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    root = tmp_path_factory.mktemp("delays")
    return {name: _session(root / name, top, 11) for name, top in (("smooth", 1.0), ("short-wave", 4.0))}


def test_preprocess_drops_noise_delays_and_says_so(sessions, tmp_path, capsys):
    """A road without waves shorter than 1 m (nothing above 8 Hz at 8.1 m/s): the delays are
    dropped, the command says so, run.json states the test, and the track's speed is the
    truth's within 0.05 m/s RMS (with the delays taken at face value, as before, it was off by
    0.2-1 m/s on such sessions)."""
    from vbisi.cli.commands import main

    assert main(["preprocess", str(sessions["smooth"] / "session.toml"), "--out", str(tmp_path / "pre")]) == 0
    out = capsys.readouterr().out
    said = "positions from GPS, longitudinal axis: axle delays dropped, not significant at 1 % false alarm"
    assert said in out
    doc = json.loads((tmp_path / "pre" / "crossing_01" / "run.json").read_text())
    assert doc["positions_from"] == "GPS, longitudinal axis" and doc["longitudinal_used"] is True
    test = doc["axle_delay_test"]
    assert test["kept"] is False and test["delays"] == 0 and test["false_alarm"] == 0.01
    assert test["windows"] > 20 and test["reason"]
    assert _speed_error(tmp_path / "pre", sessions["smooth"]) < 0.05


def test_preprocess_keeps_real_delays(sessions, tmp_path, capsys):
    """The same road with its short waves: every window significant, the delays kept."""
    from vbisi.cli.commands import main

    assert (
        main(["preprocess", str(sessions["short-wave"] / "session.toml"), "--out", str(tmp_path / "pre")])
        == 0
    )
    assert "positions from GPS, longitudinal axis, axle delays (" in capsys.readouterr().out
    doc = json.loads((tmp_path / "pre" / "crossing_01" / "run.json").read_text())
    assert doc["positions_from"] == "GPS, longitudinal axis, axle delays"
    test = doc["axle_delay_test"]
    assert test["kept"] is True and test["delays"] > 20 and test["significant"] >= 0.9 * test["windows"]
    assert test["corr_median"] > test["threshold"]
    assert _speed_error(tmp_path / "pre", sessions["short-wave"]) < 0.05


def test_longitudinal_false_goes_through_the_session_file(sessions, tmp_path, capsys):
    """``[preprocess] longitudinal = false`` read from session.toml: the track rests on the GPS
    alone, and run.json and the printed line say so."""
    import shutil

    from vbisi.cli.commands import main

    raw = tmp_path / "raw"
    shutil.copytree(sessions["smooth"], raw)
    toml = (raw / "session.toml").read_text()
    (raw / "session.toml").write_text(toml.replace("[preprocess]", "[preprocess]\nlongitudinal = false", 1))
    assert main(["preprocess", str(raw / "session.toml"), "--out", str(tmp_path / "pre")]) == 0
    assert "positions from GPS: axle delays dropped" in capsys.readouterr().out
    doc = json.loads((tmp_path / "pre" / "crossing_01" / "run.json").read_text())
    assert doc["positions_from"] == "GPS" and doc["longitudinal_used"] is False
    summary = json.loads((tmp_path / "pre" / "summary.json").read_text())
    assert summary["options"]["longitudinal"] is False
