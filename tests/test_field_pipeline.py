"""Preprocessing accuracy against the independent generator's truth (``vbisi.synth.independent``).

The raw session is made by :func:`vbisi.synth.independent_raw.synthesize_session` from a full-FE
simulation that is not vbisi's model; every expected number below comes from what went into
it (``truth``: engine lines, noise levels, GPS latency and bias), never from vbisi's output.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

from vbisi import field
from vbisi.errors import InputError
from vbisi.field.engine_lines import fit_lines


def test_fit_lines_resolves_two_close_lines_and_extrapolates():
    """Two lines 0.057 Hz apart (less than one bin of a 7 s segment), as an engine line next to
    the axle hop: both found, and the fit extrapolated 25 s ahead still removes them."""
    rng = np.random.default_rng(3)
    fs, m = 1000.0, 12
    amp = np.stack([rng.uniform(0.03, 0.08, m), rng.uniform(0.01, 0.03, m)])
    ph = rng.uniform(0, 2 * np.pi, (2, m))
    hz = np.array([13.0, 13.057])

    def lines(t):
        return sum(amp[k] * np.sin(2 * np.pi * hz[k] * t[:, None] + ph[k]) for k in range(2))

    t = 500.0 + np.arange(7000) / fs
    y = lines(t) + 0.03 * rng.standard_normal((t.size, m))
    fit = fit_lines(t, y, band=(1.0, 80.0))
    np.testing.assert_allclose(fit.hz, hz, atol=0.003)
    np.testing.assert_allclose(fit.amplitude(), amp, rtol=0.15, atol=0.003)
    later = t + 25.0
    left = lines(later) - fit.evaluate(later)
    # (phase error from the frequency error, lines closer than a bin: a few times the
    # single-line Cramer-Rao bound of 2 pi 4e-4 Hz x 28 s = 7 % for the weak line)
    assert np.sqrt(np.mean(left**2)) < 0.25 * np.sqrt(np.mean(lines(later) ** 2))
    # white noise alone: no line
    assert fit_lines(t, 0.03 * rng.standard_normal((t.size, m)), band=(1.0, 80.0)).hz.size == 0


@pytest.fixture(scope="module")
def generated():
    """A van on the 20 m bridge (axle hop 9.7 Hz), speed +10 % / -20 %, engine lines at
    13 Hz and at the axle hop, GPS latency 0.15 s."""
    from vbisi.experiments import robustness as R
    from vbisi.synth.independent_raw import synthesize_session

    vehicle, beam = R.VEHICLES["van"], R.BRIDGES["L20-6.0Hz"]
    res = R._crossing(vehicle, beam, 21, variable=True)
    session, truth = synthesize_session(res, vehicle, beam, np.random.default_rng(7), latency_s=0.15)
    return session, truth, res


def _truth_on(run, truth, res):
    ts = run.t_start + run.t - truth["timeline"]["t_move"]
    x = np.column_stack([np.interp(ts, res.t, res.x_axles[:, i]) for i in range(2)])
    acc = make_interp_spline(res.t, res.zdd, k=3, axis=0)(ts)
    v = np.interp(ts, res.t, res.v_axles[:, 0])
    return x, acc, v


def _band_rms(e, fs, lo, hi):
    spec = np.fft.rfft(e - e.mean(axis=0), axis=0)
    f = np.fft.rfftfreq(e.shape[0], 1 / fs)
    sel = (f >= lo) & (f < hi)
    return np.sqrt(2 * np.sum(np.abs(spec[sel]) ** 2, axis=0)) / e.shape[0]


def test_engine_lines_measured_at_standstill_and_subtracted(generated):
    session, truth, res = generated
    out = field.preprocess(session)
    hz_true = sorted(line["hz"] for line in truth["sensors"]["body_front"]["engine_lines"])
    found = sorted(line["hz"] for line in out.engine_lines)
    np.testing.assert_allclose(found, hz_true, atol=0.005)
    run = out.runs[0]
    _, acc, _ = _truth_on(run, truth, res)
    rates = np.array([truth["sensors"][r]["rate_hz"] for r in field.ROLES])
    noise = np.array([truth["sensors"][r]["noise_rms"] for r in field.ROLES])
    kept = field.preprocess(session, replace(session.options, engine_lines=False)).runs[0]
    _, acc_kept, _ = _truth_on(kept, truth, res)  # (its cut may differ by a sample)
    for lo, hi in ((8.0, 11.5), (11.5, 15.0)):
        # the white noise's share of the band, from the injected level and the sensor's rate
        floor = noise * np.sqrt((hi - lo) / (rates / 2))
        err = _band_rms(run.acc - acc, out.rate, lo, hi)
        # (the detected stationary segment runs ~2 s into the gentle start, where the axle hop
        # is already excited: the hop line's fit is off by ~3 standard errors, which leaves
        # up to ~1.9 x the floor on the axles)
        assert np.all(err < 2.5 * floor), (lo, hi, err / floor)
        err_kept = _band_rms(kept.acc - acc_kept, out.rate, lo, hi)
        assert np.all(err_kept > 3 * floor), (lo, hi, err_kept / floor)


def test_gps_latency_measured_and_taken_out(generated):
    session, truth, res = generated
    g = truth["gps"]
    out = field.preprocess(session)
    lat = out.gps["latency"]
    assert lat["estimated"] and lat["applied"]
    assert lat["measured_s"] == pytest.approx(g["latency_s"], abs=max(3 * lat["sigma_s"], 0.02))
    assert lat["sigma_s"] < 0.03
    run = out.runs[0]
    x, _, v = _truth_on(run, truth, res)
    err = float(np.mean(run.x[:, 0] - x[:, 0]))
    lo, hi = g["bias_range"]
    # left: the GPS's own along-track bias (not observable from the sensors)
    v_mean = float(np.mean(v))
    slack = v_mean * abs(lat["measured_s"] - g["latency_s"]) + 0.1
    assert lo - slack <= err <= hi + slack
    # with the latency left in, the positions lag by speed x latency on top of the bias
    raw = field.preprocess(session, replace(session.options, gps_latency=0.0)).runs[0]
    x0, _, _ = _truth_on(raw, truth, res)
    err0 = float(np.mean(raw.x[:, 0] - x0[:, 0]))
    lag = v_mean * g["latency_s"]
    assert lo - lag - 0.15 <= err0 <= hi - lag + 0.15
    # a given latency is used as given
    given = field.preprocess(session, replace(session.options, gps_latency=g["latency_s"]))
    assert given.gps["latency"] == {"s": g["latency_s"], "estimated": False}
    with pytest.raises(InputError, match="gps_latency"):
        field.PreprocessOptions(gps_latency=9.0)
