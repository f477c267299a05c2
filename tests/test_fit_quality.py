"""The fit check against the propagated noise, misfit-aware intervals, resampled noise floors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

from vbisi.identify import identify
from vbisi.noise import estimate_noise_rms
from vbisi.objective import Measurement, Objective
from vbisi.workflows import result_document


def _noisy(case, level, seed):
    rng = np.random.default_rng(seed)
    acc = case.measurement.acc
    std = level * acc.std(axis=0)
    return acc + rng.standard_normal(acc.shape) * std, std


def test_noise_only_misfit_is_consistent_and_a_position_bias_is_flagged(paper_case):
    c = paper_case
    acc, std = _noisy(c, 0.05, 7)
    prior = c.truth * np.random.default_rng(3).uniform(0.9, 1.1, c.truth.size)
    m = dataclasses.replace(c.measurement, acc=acc)
    obj = Objective(m, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    r = identify(obj, prior, rng=0, prior_sigma=0.12, noise_rms=std)
    assert r.extra["fit_quality"] == "consistent"
    assert r.uncertainty["fit_quality"] == "consistent"
    assert result_document(r)["fit_quality"] == "consistent"
    # Both axles 0.36 m ahead of where the positions say (a GPS bias): the same noise cannot
    # explain the misfit; the check says so and the intervals widen by the misfit ratio.
    shifted = Measurement(m.t, m.x + 0.36, acc)
    obj2 = Objective(shifted, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    r2 = identify(obj2, prior, rng=0, prior_sigma=0.12, noise_rms=std * 0.05)
    fq = r2.extra["fit_quality"]
    assert isinstance(fq, dict) and fq["status"] == "misfit"
    assert fq["ratio"] > 3 and fq["intervals_widened_by"] == pytest.approx(np.sqrt(fq["ratio"]))
    assert fq["band"][0] < fq["band"][1]
    assert r2.uncertainty["inflation"] == pytest.approx(fq["ratio"])
    assert "misfit" in r2.extra["fit"].summary()


def test_noise_floor_of_a_channel_resampled_from_200_hz(paper_case):
    # Body sensors at 200 Hz with white noise 0.02 m/s^2, spline-resampled onto the 1 kHz record
    # (as `vbisi preprocess` does): no floor near the record's Nyquist frequency. The estimate
    # reads the floor below the channel's band edge and returns the equivalent white noise at
    # the record's rate, 0.02 sqrt(1000 / 200).
    c = paper_case
    t = c.measurement.t
    rng = np.random.default_rng(5)
    acc = c.measurement.acc.copy()
    ts = t[::5]
    for j in (0, 1):
        sensor = acc[::5, j] + 0.02 * rng.standard_normal(ts.size)
        acc[:, j] = make_interp_spline(ts, sensor, k=3)(t)
    acc[:, 2:] += 0.05 * rng.standard_normal((t.size, 2))
    est = estimate_noise_rms(acc, 1e-3)
    assert np.all(np.abs(est[:2] / (0.02 * np.sqrt(5.0)) - 1) < 0.2)
    assert np.all(np.abs(est[2:] / 0.05 - 1) < 0.1)
    # What the fixed band at 30-90 % of the record's Nyquist frequency read (issue 11).
    old = estimate_noise_rms(acc, 1e-3, band_hz=(150.0, 450.0))
    assert np.all(old[:2] < 0.2 * 0.02 * np.sqrt(5.0))


def test_fit_check_is_calibrated_on_an_exact_linear_gaussian_null():
    # A linear MAP fit of coloured Gaussian noise (a red spectrum like the residual's: few
    # effective degrees of freedom) with a Gaussian prior: the residual at the optimum is
    # exactly (I - H) e - J A^-1 Lambda (theta0 - prior). fit_check, given only noise samples and
    # J, must flag about its level under this null, and a misfit the fit cannot absorb.
    from vbisi.noise import fit_check

    rng = np.random.default_rng(42)
    m, p, trials = 240, 6, 200
    kernel = np.exp(-np.arange(60) / 12.0)  # red noise: n_eff of a few tens

    def noise(k):
        w = rng.standard_normal((k, m + kernel.size))
        return np.array([np.convolve(row, kernel, mode="valid")[:m] for row in w])

    s2 = float(np.mean(np.sum(noise(64) ** 2, axis=1))) / 30.0
    lam = np.full(p, 1.0 / 0.12**2)
    flags = detected = 0
    x = np.linspace(0, 1, m)
    for _ in range(trials):
        J = noise(p).T * 3.0  # columns that follow the noise's band
        theta0 = rng.standard_normal(p) * 0.12  # truth drawn from the prior around 0
        e = noise(1)[0]
        y = J @ theta0 + e
        A = J.T @ J / s2 + np.diag(lam)
        est = np.linalg.solve(A, J.T @ y / s2)
        r = y - J @ est
        fq = fit_check(r, noise(32), 1.0, J, s2, lam, level=0.01, rng=rng)
        flags += not fq.consistent
        bump = 4.0 * np.sqrt(s2) * np.sin(2 * np.pi * 40 * x)  # a misfit outside J's span
        yb = y + bump
        rb = yb - J @ np.linalg.solve(A, J.T @ yb / s2)
        detected += not fit_check(rb, noise(32), 1.0, J, s2, lam, level=0.01, rng=rng).consistent
    assert flags / trials < 0.035  # level 0.01 (Bonferroni over the bands: at most that)
    assert detected / trials > 0.9


def test_a_gross_misfit_asks_about_units_a_moderate_one_does_not():
    from vbisi.noise import UNITS_HINT_RATIO, FitQuality

    def fq(ratio):
        return FitQuality(False, ratio, (0.25, 0.5), ratio, 40.0, 1e-9, [])

    assert "m/s^2, not g" in fq(2 * UNITS_HINT_RATIO).summary()
    assert "not g" not in fq(0.5 * UNITS_HINT_RATIO).summary()
    assert "intervals widened by" in fq(2 * UNITS_HINT_RATIO).summary()
