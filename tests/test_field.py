"""Field preprocessing (vbisi.field): geodesy, tilt, clocks, GPS, crossings, bridge frequency.

Truth comes from independent sources: closed-form geometry (WGS84 constants, rotations), signals
with known content (sines, damped sinusoids), and simulated crossings turned into raw logs by
:func:`vbisi.synth.synthesize_raw`, whose ground truth (tilts, engine line, positions) is known.
"""

from __future__ import annotations

import itertools
import subprocess
import sys
import tomllib
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vbisi import field, synth
from vbisi.app.workflows import simulate_scenario
from vbisi.cli.commands import _preset_text
from vbisi.errors import InputError
from vbisi.inverse.objective import Measurement
from vbisi.io.config import parse_identification, parse_scenario
from vbisi.io.templates import identification_template
from vbisi.model.bridge import natural_frequencies
from vbisi.model.road import profile_psd
from vbisi.synth.session import random_rotation_with_tilt


@pytest.fixture(scope="module")
def paper():
    return simulate_scenario(parse_scenario(tomllib.loads(_preset_text("paper"))))


@pytest.fixture(scope="module")
def truck():
    return simulate_scenario(parse_scenario(tomllib.loads(_preset_text("truck"))))


@pytest.fixture(scope="module")
def paper_session(paper):
    raw = synth.synthesize_raw(paper, np.random.default_rng(1))
    return raw, field.preprocess(raw)


def _on_bridge(x, length):
    return ((x[:, 0] >= 0) & (x[:, 0] <= length)) | ((x[:, 1] >= 0) & (x[:, 1] <= length))


# ---------------------------------------------------------------------------------------------
# geodesy
# ---------------------------------------------------------------------------------------------


def test_ecef_of_reference_points():
    xyz = field.geodetic_to_ecef(np.array([0.0, 90.0]), np.array([0.0, 0.0]))
    b = field.WGS84_A * (1 - field.WGS84_F)  # semi-minor axis
    np.testing.assert_allclose(xyz[0], [field.WGS84_A, 0, 0], atol=1e-6)
    np.testing.assert_allclose(xyz[1], [0, 0, b], atol=1e-6)


def test_enu_round_trip_and_distances():
    rng = np.random.default_rng(0)
    enu = rng.uniform(-2000, 2000, (50, 3))
    enu[:, 2] = rng.uniform(-50, 50, 50)
    lat, lon, h = field.enu_to_geodetic(enu, 36.08, 140.1, 25.0)
    back = field.geodetic_to_enu(lat, lon, 36.08, 140.1, h, 25.0)
    np.testing.assert_allclose(back, enu, atol=1e-6)
    # one arc-second of latitude at 36 deg is M dphi (meridian radius of curvature M)
    phi = np.radians(36.08)
    M = field.WGS84_A * (1 - field.WGS84_E2) / (1 - field.WGS84_E2 * np.sin(phi) ** 2) ** 1.5
    d = field.geodetic_to_enu(np.array([36.08 + 1 / 3600]), np.array([140.1]), 36.08, 140.1)
    assert d[0, 1] == pytest.approx(M * np.radians(1 / 3600), rel=1e-6)


# ---------------------------------------------------------------------------------------------
# tilt, clocks, resampling
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_tilt_rotation_recovers_vertical(seed):
    rng = np.random.default_rng(seed)
    tilt = rng.uniform(2, 6)
    rot = random_rotation_with_tilt(rng, tilt)  # sensor -> world
    g_sensor = rot.inv().apply([0.0, 0.0, 9.81])
    est = field.tilt_rotation(g_sensor)
    np.testing.assert_allclose(est.apply(g_sensor), [0, 0, 9.81], atol=1e-12)
    assert field.tilt_angles(g_sensor)["tilt_deg"] == pytest.approx(tilt, abs=1e-9)
    # any vertical motion is recovered exactly, whatever the sensor's heading
    a_world = np.array([0.3, -0.2, 1.7])
    assert est.apply(rot.inv().apply(a_world))[2] == pytest.approx(1.7, abs=1e-12)


def test_check_clock_errors():
    t = np.arange(100) * 0.005
    assert field.check_clock(t, source="a.csv") == pytest.approx(0.005)
    with pytest.raises(InputError, match=r"a\.csv: t: time gap of 0\.02 s"):
        field.check_clock(np.r_[t[:50], t[53:]], source="a.csv")
    bad = t.copy()
    bad[[10, 11]] = bad[[11, 10]]
    with pytest.raises(InputError, match="does not increase at data row 12"):
        field.check_clock(bad, source="a.csv")
    with pytest.raises(InputError, match="NaN or infinite time at data row 4"):
        field.check_clock(np.r_[t[:3], np.nan, t[4:]])


def test_resample_onto_common_clock():
    f = 13.0
    t200 = 0.00137 + np.arange(2000) / 200.0
    t500 = 0.0021 + np.arange(5000) / 500.0
    logs = [
        field.SensorLog(t200, np.column_stack([np.sin(2 * np.pi * f * t200)] * 3)),
        field.SensorLog(t500, np.column_stack([np.sin(2 * np.pi * f * t500)] * 3)),
    ]
    t = field.common_clock(logs, 1000.0)
    assert t[0] >= t500[0] and t[-1] <= t200[-1]
    np.testing.assert_allclose(t * 1000, np.round(t * 1000), atol=1e-6)
    for log in logs:
        y = field.resample(log.t, log.acc, t, rate=1000.0)
        err = y[:, 0] - np.sin(2 * np.pi * f * t)
        # cubic spline: (2 pi f/fs)^4/384 of the amplitude, away from the end conditions
        assert np.max(np.abs(err[200:-200])) < 2e-4


def test_resample_anti_alias_when_downsampling():
    t = np.arange(5000) / 500.0
    x = np.sin(2 * np.pi * 5 * t) + np.sin(2 * np.pi * 60 * t)  # 60 Hz aliases at 100 Hz
    t_new = np.arange(100, 900) / 100.0
    y = field.resample(t, x, t_new, rate=100.0)
    np.testing.assert_allclose(y, np.sin(2 * np.pi * 5 * t_new), atol=2e-3)


def test_detect_stationary_needs_a_quiet_standstill():
    rng = np.random.default_rng(0)
    t = np.arange(20000) / 1000.0
    norms = 9.81 + 0.02 * rng.standard_normal((t.size, 2))
    norms[8000:] += 0.4 * rng.standard_normal((12000, 2))  # driving from 8 s
    speed = np.where(t < 8, 0.0, 8.0)
    i0, i1 = field.detect_stationary(t, norms, speed)
    assert 0 <= t[i0] < 1.0 and 7.0 < t[i1 - 1] <= 8.0
    with pytest.raises(InputError, match="no stationary segment found"):
        field.detect_stationary(t, norms, np.full(t.size, 8.0))


# ---------------------------------------------------------------------------------------------
# synthesised sessions, end to end
# ---------------------------------------------------------------------------------------------


def test_core_imports_no_plotting_or_cli():
    code = (
        "import sys, vbisi.field; "
        "bad = [m for m in ('matplotlib', 'vbisi.cli.commands', 'vbisi.cli.field', 'vbisi.io.sessions') "
        "if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


def test_synthesis_reads_g_at_rest_and_tilts(paper_session):
    raw, out = paper_session
    truth = raw.truth
    assert out.stationary_detected
    # the stationary segment starts in the true standstill and ends before the vehicle, which
    # starts gently (raised-cosine acceleration), has moved 0.2 m
    assert truth.t_stand[0] <= out.stationary[0] < truth.t_stand[1]
    moved = np.interp(out.stationary[1], truth.timeline["t"], truth.timeline["x1"]) - truth.x_stop
    assert 0 <= moved < 0.2
    assert out.stationary[1] - out.stationary[0] > 4.0
    for role in field.ROLES:
        s = out.sensors[role]
        assert s["gravity_read"] == pytest.approx(9.80665, abs=0.05)
        # the bias (0.01 m/s^2 rms per axis) tilts the estimate by ~0.06 deg
        assert s["tilt_deg"] == pytest.approx(truth.tilt_deg[role], abs=0.3)
        assert 2.0 <= truth.tilt_deg[role] <= 6.0
    rates = [raw.sensors[r].rate for r in field.ROLES]
    assert rates == pytest.approx([200.0, 250.0, 500.0, 500.0])


def test_paper_session_positions_and_accelerations(paper, paper_session):
    raw, out = paper_session
    assert len(out.runs) == 1
    run = out.runs[0]
    assert run.direction == 1
    assert out.gps["sigma_position_m"] == pytest.approx(1.5, rel=0.3)
    tr = synth.truth_on_clock(paper, raw.truth, run.t + run.t_start)
    on = _on_bridge(tr["x"], 30.0)
    err = np.abs(run.x - tr["x"])[on]
    assert err.max() < 0.3  # acceptance: within 0.3 m over the bridge
    np.testing.assert_allclose(run.x[:, 0] - run.x[:, 1], 4.85, atol=1e-9)
    assert np.all(np.diff(run.x[:, 0]) > 0)
    # vertical accelerations: the truth within the sensors' white noise (0.02 m/s^2 per axis),
    # the engine line measured at standstill and subtracted; no offset left from gravity,
    # tilt or bias
    d = run.acc - tr["acc"]
    noise = np.array([raw.truth.noise_rms[r] for r in field.ROLES])
    assert np.all(np.sqrt(np.mean(d**2, axis=0)) < 1.1 * noise)
    assert np.all(np.abs(d.mean(axis=0)) < 0.005)
    lines = out.summary()["engine_lines"]
    assert [line["hz"] for line in lines] == [pytest.approx(raw.truth.engine_hz, abs=0.002)]
    # kept in (engine_lines = false), the engine line is in the run as real vibration
    kept = field.preprocess(raw, replace(raw.options, engine_lines=False)).runs[0]
    d0 = kept.acc - tr["acc"]
    assert np.all(np.sqrt(np.mean(d0**2, axis=0)) > noise)
    d1 = kept.acc - (tr["acc"] + tr["engine"])
    assert np.all(np.sqrt(np.mean(d1**2, axis=0)) < 1.1 * noise)
    # the paper's "average zeroing" removes each channel's mean over the run
    demeaned = field.preprocess(raw, replace(raw.options, demean=True)).runs[0].acc
    np.testing.assert_allclose(demeaned.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(demeaned - demeaned[0], run.acc - run.acc[0], atol=1e-12)
    # the run is a valid Measurement
    Measurement(run.t, run.x, run.acc)


@pytest.mark.parametrize("seed", [2, 3])
def test_truck_session_positions(truck, seed):
    raw = synth.synthesize_raw(truck, np.random.default_rng(seed))
    run = field.preprocess(raw).runs[0]
    tr = synth.truth_on_clock(truck, raw.truth, run.t + run.t_start)
    on = _on_bridge(tr["x"], 30.0)
    assert np.abs(run.x - tr["x"])[on].max() < 0.3
    # the suggested lead keeps the cut 0.5 m inside the simulated run (truck x_start = -10 m)
    assert raw.options.lead == 9.5
    assert run.x[0, 0] == pytest.approx(-9.5, abs=0.05)
    d = run.acc - tr["acc"]  # the engine line measured at standstill and subtracted
    assert np.all(np.sqrt(np.mean(d**2, axis=0)) < 0.022)


def test_crossing_from_the_exit_side(paper, paper_session):
    raw, out = paper_session
    b = raw.bridge
    rev = replace(raw, bridge=field.BridgeSite(b.end, b.start, b.length))
    run_rev = field.preprocess(rev).runs[0]
    run = out.runs[0]
    assert run_rev.direction == -1
    # x counts from the end the vehicle enters by: the same positions as before
    np.testing.assert_allclose(run_rev.x, run.x, atol=0.02)


def test_given_stationary_segment(paper_session):
    raw, _ = paper_session
    opts = replace(raw.options, stationary=(raw.truth.t_stand[0] + 1, raw.truth.t_stand[1] - 1))
    out2 = field.preprocess(raw, opts)
    assert not out2.stationary_detected
    assert out2.stationary == pytest.approx(opts.stationary, abs=1e-3)
    for role in field.ROLES:
        assert out2.sensors[role]["tilt_deg"] == pytest.approx(raw.truth.tilt_deg[role], abs=0.3)
    with pytest.raises(InputError, match="outside the sensors' common record"):
        field.preprocess(raw, replace(raw.options, stationary=(0.0, 5.0)))


def test_no_standstill_is_an_error(paper):
    raw = synth.synthesize_raw(paper, np.random.default_rng(4), stand_s=0.0)
    with pytest.raises(InputError, match="no stationary segment found"):
        field.preprocess(raw)


def test_sensor_in_g_units_is_reported(paper_session):
    raw, _ = paper_session
    log = raw.sensors["axle_rear"]
    bad = field.SensorLog(log.t, log.acc / 9.80665, source="acc_axle_rear.csv")
    with pytest.raises(InputError, match=r"acc_axle_rear\.csv: az: .*in g rather than m/s\^2"):
        field.preprocess(replace(raw, sensors={**raw.sensors, "axle_rear": bad}))


def test_track_that_never_reaches_the_bridge(paper_session):
    raw, _ = paper_session
    b = raw.bridge
    far = field.BridgeSite((b.start[0] + 0.01, b.start[1]), (b.end[0] + 0.01, b.end[1]), 30.0)
    with pytest.raises(InputError, match="never reaches the bridge"):
        field.preprocess(replace(raw, bridge=far))


def test_gps_log_validation():
    t = np.arange(10) * 0.1
    lat = np.full(10, 36.0)
    with pytest.raises(InputError, match=r"gps\.csv: lat: 95\.0 at data row 3 is outside"):
        field.GpsLog(t, np.r_[lat[:2], 95.0, lat[3:]], lat + 100, source="gps.csv")
    with pytest.raises(InputError, match="lon: NaN or infinite value at data row 1"):
        field.GpsLog(t, lat, np.r_[np.nan, lat[1:] + 100])


# ---------------------------------------------------------------------------------------------
# bridge frequency
# ---------------------------------------------------------------------------------------------


def _decay_record(f0, zeta, fs=300.0, noise=0.002, seed=0):
    """Forced part (3.1 Hz and 0.985 f0, larger), then a free decay at f0, zeta; plus g."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, 20, 1 / fs)
    x = np.zeros_like(t)
    forced = (t >= 2) & (t < 6)
    x[forced] = np.sin(2 * np.pi * 3.1 * t[forced]) + 0.6 * np.sin(2 * np.pi * 0.985 * f0 * t[forced])
    wn = 2 * np.pi * f0
    tf = t - 6
    dec = tf >= 0
    x[dec] = 0.5 * np.exp(-zeta * wn * tf[dec]) * np.sin(wn * np.sqrt(1 - zeta**2) * tf[dec] + 0.3)
    return t, 9.81 + x + noise * rng.standard_normal(t.size)


@pytest.mark.parametrize(
    ("f0", "zeta", "fs"),
    [(18.6, 0.02, 300.0), (18.6, 0.005, 300.0), (18.33, 0.05, 200.0), (3.05, 0.068, 300.0)],
)
def test_bridge_frequency_of_a_decaying_sinusoid(f0, zeta, fs):
    t, az = _decay_record(f0, zeta, fs)
    res = field.bridge_frequency(t, az)
    assert res.natural_frequency_hz == pytest.approx(f0, rel=0.005)
    assert res.damping_ratio == pytest.approx(zeta, rel=0.2)
    assert res.half_power_width_hz == pytest.approx(2 * zeta * f0, rel=0.2)
    assert 6.0 <= res.segment[0] < 7.0  # the tail, not the larger forced part
    assert res.forced_segment is not None and res.forced_segment[0] < 2.5


def test_bridge_frequency_without_a_tail_is_an_error():
    t = np.arange(0, 10, 1 / 300)
    az = np.sin(2 * np.pi * 5 * t) * (t < 9.99)
    with pytest.raises(InputError, match="no free-vibration tail"):
        field.bridge_frequency(t, az)


def test_bridge_tail_of_the_simulation(paper):
    t, acc = synth.bridge_midspan_acceleration(paper.result, tail_s=5.0)
    n = paper.result.t.size
    assert t.size == n + 5000
    # Newmark-consistent: the central second difference of the simulated mid-span deflection
    y = paper.result.y_mid
    dd = (y[2:] - 2 * y[1:-1] + y[:-2]) / 1e-6
    scale = np.max(np.abs(acc[:n]))
    assert np.max(np.abs(dd - acc[1 : n - 1])) < 0.02 * scale
    # the tail is free vibration at the FE model's first frequency and damping
    res = field.bridge_frequency(t, acc + 1e-5 * np.random.default_rng(0).standard_normal(t.size))
    f1 = natural_frequencies(paper.scenario.beam, 1)[0]
    zeta1 = paper.result.modes.damping_ratios[0]
    assert res.segment[0] >= t[n - 1]
    assert res.frequency_hz == pytest.approx(f1, rel=0.01)
    assert res.damping_ratio == pytest.approx(zeta1, rel=0.2)


def test_bridge_frequency_of_the_synthesised_sensor(paper, paper_session):
    raw, _ = paper_session
    res = field.bridge_frequency(raw.bridge_acc.t, raw.bridge_acc.az)
    f1 = natural_frequencies(paper.scenario.beam, 1)[0]
    assert res.frequency_hz == pytest.approx(f1, rel=0.01)
    assert res.segment[0] > raw.truth.t_move + paper.result.t[-1] - 0.5


# ---------------------------------------------------------------------------------------------
# identification from a preprocessed run
# ---------------------------------------------------------------------------------------------


def _band_ratios(road_est, road_true, edges=(0.1, 0.2, 0.4, 0.8, 1.6, 2.0)):
    """PSD ratio estimate / truth in bands, both detrended alike (degree 1) on the same grid."""
    x = road_est.x
    truth = road_true.elevation_at(x)
    truth = truth - np.polyval(np.polyfit(x, truth, 1), x)
    out = []
    for R in (road_est.R1, road_est.R2):
        f, ge = profile_psd(x, R, nperseg=x.size // 2)
        _, gt = profile_psd(x, truth, nperseg=x.size // 2)
        out.append(
            [
                ge[(f >= a) & (f < b)].mean() / gt[(f >= a) & (f < b)].mean()
                for a, b in itertools.pairwise(edges)
            ]
        )
    return np.array(out)


def _identify(crossing, run):
    from vbisi.app.workflows import identify_runs

    sc = crossing.scenario
    cfg = parse_identification(tomllib.loads(identification_template(sc.vehicle, sc.beam)))
    return identify_runs(Measurement(run.t, run.x, run.acc), cfg)


def test_identification_from_a_field_run(truck):
    """Truck preset, default synthesis: 2-6 deg tilts, 13 Hz engine line, 0.02 m/s^2 noise,
    200/250/500 Hz sensors, 10 Hz GPS with 1.5 m error; identification with the default
    method from the prior at the truth (start drawn within +-20 %)."""
    raw = synth.synthesize_raw(truck, np.random.default_rng(1))
    run = field.preprocess(raw).runs[0]
    res = _identify(truck, run)
    f1 = natural_frequencies(truck.scenario.beam, 1)[0]
    assert res.frequencies_hz[0] == pytest.approx(f1, rel=0.05)
    ratios = _band_ratios(res.road, truck.road)
    assert np.all((ratios > 1 / 1.5) & (ratios < 1.5)), ratios


def test_identification_from_a_paper_run_with_the_engine_notched(paper):
    """The paper's vehicle (k_s = 4e3 N/m) barely moves its body (0.06 m/s^2 rms), so the 13 Hz
    engine line (0.04-0.08 m/s^2) swamps the body channels; notched out, the first bridge
    frequency's 95 % interval holds the truth, and where the crossing determines f1 it is within
    5 %. (Under the default prior, 18 % on f1, this one crossing leaves f1 mostly to the prior:
    prior share 0.6, +5.2 %, not determined; the old 6.6 % prior at the truth had pulled it within
    5 %. Its road PSD above 0.8 cycles/m comes out 2-5x low, also without the engine line: the
    identification's, not the preprocessing's.)"""
    raw = synth.synthesize_raw(paper, np.random.default_rng(1))
    run = field.preprocess(raw, replace(raw.options, notch_hz=(13.0,))).runs[0]
    res = _identify(paper, run)
    f1 = natural_frequencies(paper.scenario.beam, 1)[0]
    entry = res.uncertainty["derived"]["f1_hz"]
    assert entry["ci95"][0] <= f1 <= entry["ci95"][1]
    if entry["determined"]:
        assert res.frequencies_hz[0] == pytest.approx(f1, rel=0.05)


@pytest.mark.slow
def test_identification_from_the_default_paper_run(paper, paper_session):
    # Was an expected failure (the engine line swamped the paper vehicle's body channels) until
    # preprocess measured the line at standstill and subtracted it by default (field/lines.py).
    # Under the default prior (18 % on f1) the promise is the interval, and 5 % where determined.
    _, out = paper_session
    res = _identify(paper, out.runs[0])
    f1 = natural_frequencies(paper.scenario.beam, 1)[0]
    entry = res.uncertainty["derived"]["f1_hz"]
    assert entry["ci95"][0] <= f1 <= entry["ci95"][1]
    if entry["determined"]:
        assert res.frequencies_hz[0] == pytest.approx(f1, rel=0.05)
    # The road's level follows the axles' m_u/k_u: within 1.5x where the crossing determines
    # both, else only within a factor 3 (under the default prior this soft truck's m_u/k_u is
    # not determined by one noisy crossing; the road's bands came out 0.65-1.16 of the truth).
    derived = res.uncertainty["derived"]
    tight = all(derived[k]["determined"] for k in ("mu1/ku1", "mu2/ku2"))
    bound = 1.5 if tight else 3.0
    ratios = _band_ratios(res.road, paper.road)
    assert np.all((ratios > 1 / bound) & (ratios < bound)), ratios


def test_notch_removes_the_engine_line(paper, paper_session):
    raw, _ = paper_session
    run = field.preprocess(raw, replace(raw.options, notch_hz=(13.0,))).runs[0]
    tr = synth.truth_on_clock(paper, raw.truth, run.t + run.t_start)
    # the truth through the same notch (it also takes the road's 13 Hz from the axles)
    import scipy.signal

    b, a = scipy.signal.iirnotch(13.0, 30.0, fs=1000.0)
    ref = scipy.signal.filtfilt(b, a, tr["acc"], axis=0)
    inner = slice(300, -300)  # clear of the filter's ends
    rms = np.sqrt(np.mean((run.acc - ref)[inner] ** 2, axis=0))
    assert np.all(rms < 1.1 * 0.02), rms
    with pytest.raises(InputError, match="notch_hz"):
        field.PreprocessOptions(notch_hz=(600.0,))


def test_axle_delays_align_the_axles(paper, paper_session):
    """GPS alone leaves the distance covered between the axles' passages uncertain by cm; the
    axle delays bring it to mm (what identification's R1 - R2 needs)."""
    raw, out = paper_session
    run = out.runs[0]
    tr = synth.truth_on_clock(paper, raw.truth, run.t + run.t_start)
    lag = round(4.85 / 8.1 * 1000)
    err = run.x[:, 0] - tr["x"][:, 0]
    assert np.std(err[lag:] - err[:-lag]) < 0.006
    assert out.gps["axle_delays"] > 20
    gps_only = field.preprocess(raw, replace(raw.options, axle_delay=False)).runs[0]
    tr0 = synth.truth_on_clock(paper, raw.truth, gps_only.t + gps_only.t_start)
    err0 = gps_only.x[:, 0] - tr0["x"][:, 0]
    assert np.std(err0[lag:] - err0[:-lag]) > 2 * np.std(err[lag:] - err[:-lag])


def test_rotation_helper_is_a_proper_rotation():
    r = random_rotation_with_tilt(np.random.default_rng(9), 4.0)
    m = r.as_matrix()
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(m) == pytest.approx(1.0)
    assert isinstance(field.tilt_rotation(np.array([0.0, 0.0, 9.81])), Rotation)


def test_docstring_examples():
    import doctest
    import importlib
    import pkgutil

    failed = attempted = 0
    for info in pkgutil.iter_modules(field.__path__):
        module = importlib.import_module(f"vbisi.field.{info.name}")
        res = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
        failed += res.failed
        attempted += res.attempted
    assert failed == 0 and attempted >= 4
