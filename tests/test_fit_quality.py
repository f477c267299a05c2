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
