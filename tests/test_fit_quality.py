"""The fit check against the propagated noise, misfit-aware intervals, resampled noise floors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

from vbisi.app.workflows import result_document
from vbisi.inverse.identify import identify
from vbisi.inverse.noise import estimate_noise_rms
from vbisi.inverse.objective import Measurement, Objective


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
    from vbisi.inverse.noise import fit_check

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


def test_misfit_names_the_band_the_tests_reject_not_the_largest_ratio():
    # White noise (exact null: 64 white samples, nothing fitted). The residual's lowest band (two
    # frequencies, ~4 degrees of freedom) is 3.5x the noise, as chance gives it now and then
    # (p ~ 0.007, above the Bonferroni threshold 0.01 / 11); the 0.125-0.25 band (256 frequencies) is
    # 1.6x, which no chance gives. The verdict has to name the second, with its p-value.
    import scipy.stats

    from vbisi.inverse.noise import FIT_LEVEL, fit_check

    rng = np.random.default_rng(11)
    m = 2048
    E = rng.standard_normal((64, m))
    R = np.fft.rfft(rng.standard_normal(m))
    k = np.fft.rfftfreq(m)
    R[1:3] = np.sqrt(3.5 * m) * np.exp(1j * rng.uniform(0, 2 * np.pi, 2))  # noise: E|R_k|^2 = m
    loud = (k > 0.125) & (k <= 0.25)
    R[loud] *= np.sqrt(1.6)
    fq = fit_check(np.fft.irfft(R, m), E, 1.0)
    assert not fq.consistent
    threshold = FIT_LEVEL / (1 + len(fq.bands))
    by_ratio = max(fq.bands, key=lambda b: b["ratio"])
    assert by_ratio["band"][1] <= 2 / m and by_ratio["p_value"] > threshold  # chance, not rejected
    assert fq.band == (0.125, 0.25)
    assert fq.band_ratio == pytest.approx(1.6, rel=0.15)
    assert fq.band_p_value < threshold
    b = next(b for b in fq.bands if b["band"] == [0.125, 0.25])
    assert (
        fq.band_p_value == b["p_value"] == pytest.approx(scipy.stats.chi2.sf(b["ratio"] * b["dof"], b["dof"]))
    )
    assert fq.to_json()["band_p_value"] == fq.band_p_value
    assert f"0.125-0.25 cycles/m, {fq.band_ratio:.3g}x, p {fq.band_p_value:.2g}" in fq.summary()


def test_a_gross_misfit_asks_about_units_a_moderate_one_does_not():
    from vbisi.inverse.noise import UNITS_HINT_RATIO, FitQuality

    def fq(ratio):
        return FitQuality(False, ratio, (0.25, 0.5), ratio, 40.0, 1e-9, [])

    assert "m/s^2, not g" in fq(2 * UNITS_HINT_RATIO).summary()
    assert "not g" not in fq(0.5 * UNITS_HINT_RATIO).summary()
    assert "intervals widened by" in fq(2 * UNITS_HINT_RATIO).summary()
    # an underflowed p-value reads as a bound, not as "p 0"
    gross = dataclasses.replace(fq(2 * UNITS_HINT_RATIO), band_p_value=0.0)
    assert "x, p < 1e-300)" in gross.summary() and "p 0)" not in gross.summary()


def _unc(values, s, f1, s_f1):
    """An uncertainty document (the layout of ``identify``'s) with log-sd ``s`` everywhere."""
    ci = lambda v, w: [v * float(np.exp(-1.96 * w)), v * float(np.exp(1.96 * w))]  # noqa: E731
    f1_entry = {"value": f1, "std_log": s_f1, "rel_std": float(np.expm1(s_f1)), "ci95": ci(f1, s_f1)}
    return {
        "parameters": {k: {"value": v, "std_log": s, "ci95": ci(v, s)} for k, v in values.items()},
        "derived": {"f1_hz": f1_entry},
        "f1_hz": f1_entry,
    }


def test_intervals_join_a_second_optimum_as_probable_as_the_estimate(monkeypatch, paper_case):
    # Closed-form bookkeeping: a second optimum with f1 outside the estimate's interval and a
    # MAP cost within MODE_COST (after the fit check's inflation) widens every interval to span
    # both modes (each with the estimate's log-width) and flags the fit; one farther off, or one
    # the interval already spans, changes nothing.
    import vbisi.inverse._intervals as I
    from vbisi.inverse.noise import FitQuality

    names = ("a", "b")
    best, alt = np.array([1.0, 2.0]), np.array([1.5, 2.0])
    monkeypatch.setattr(I, "derived_log_gradients", lambda th, known: {"f1_hz": (3.0 * th[0], np.zeros(2))})
    ok = FitQuality(True, 1.0, (0.1, 0.2), 1.0, 50.0, 0.5, [])
    misfit = dataclasses.replace(ok, consistent=False, ratio=4.0)
    s = 0.05

    def base():
        return _unc(dict(zip(names, best, strict=True)), s, 3.0, s)

    unc, fit = I.join_modes(base(), ok, [("screen", 2.0, alt)], None)
    assert fit.modes == ({"start": "screen", "map_cost_above_best": 2.0, "f1_hz": 4.5},)
    assert fit.to_json() == {"status": "ambiguous", "modes": list(fit.modes)}
    assert "AMBIGUOUS" in fit.summary() and "4.5 Hz" in fit.summary()
    lo, hi = unc["f1_hz"]["ci95"]
    assert lo == pytest.approx(3.0 * np.exp(-1.96 * s)) and hi == pytest.approx(4.5 * np.exp(1.96 * s))
    assert unc["derived"]["f1_hz"]["ci95"] == [lo, hi]
    assert unc["f1_hz"]["std_log"] == pytest.approx(np.log(hi / lo) / 3.92)
    assert unc["parameters"]["a"]["ci95"][1] == pytest.approx(1.5 * np.exp(1.96 * s))
    assert unc["parameters"]["b"]["ci95"] == pytest.approx([2.0 * np.exp(-1.96 * s), 2.0 * np.exp(1.96 * s)])
    # 8 units above: beyond MODE_COST = 6 when consistent, within it after a misfit of 4x
    _, fit = I.join_modes(base(), ok, [("screen", 8.0, alt)], None)
    assert fit.modes == () and fit.to_json() == "consistent"
    unc, fit = I.join_modes(base(), misfit, [("screen", 8.0, alt)], None)
    assert fit.to_json()["status"] == "misfit" and fit.to_json()["modes"][0]["f1_hz"] == pytest.approx(4.5)
    # a mode inside the interval: nothing to join
    near = np.array([1.02, 2.0])
    unc, fit = I.join_modes(base(), ok, [("given", 1.0, near)], None)
    assert fit.modes == () and unc["f1_hz"]["ci95"][1] == pytest.approx(3.0 * np.exp(1.96 * s))


@pytest.mark.slow
def test_a_bimodal_crossing_is_flagged_and_its_interval_holds_the_truth(tmp_path):
    # The paper's case with heavy white noise (0.05 m/s^2 on every channel, noise seed 2): the
    # robust strategy's two starts end in two optima of the mass/stiffness trade-off with MAP
    # costs a fraction of a unit apart. The interval must span both and hold the true f1 (the
    # beam's closed-form first frequency), and the fit says AMBIGUOUS.
    import json

    from vbisi.cli.commands import main

    sc = tmp_path / "s.toml"
    text = _cli_text(["scenario", "--preset", "paper"])
    sc.write_text(
        text.replace("noise_rms = 0.0 ", "noise_rms = 0.05").replace("noise_seed = 0", "noise_seed = 2")
    )
    (tmp_path / "id.toml").write_text(_cli_text(["scenario", "--preset", "paper", "--identification"]))
    assert main(["simulate", str(sc), "--out", str(tmp_path / "sim"), "--quiet"]) == 0
    argv = ["identify", str(tmp_path / "sim" / "run.csv"), "--config", str(tmp_path / "id.toml")]
    assert main([*argv, "--out", str(tmp_path / "res"), "--quiet"]) == 0
    doc = json.loads((tmp_path / "res" / "result.json").read_text())
    truth = json.loads((tmp_path / "sim" / "truth.json").read_text())["bridge_frequencies_hz"][0]
    modes = doc["fit_quality"]["modes"]
    lo, hi = doc["uncertainty"]["f1_hz"]["ci95"]
    f1 = doc["bridge_frequencies_hz"][0]
    assert lo <= f1 <= hi and all(lo <= m["f1_hz"] <= hi for m in modes)
    assert lo <= truth <= hi


def _cli_text(argv):
    import contextlib
    import io

    from vbisi.cli.commands import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(argv) == 0
    return buf.getvalue()


@pytest.mark.parametrize("ratio", [10.5, 420.0])
def test_model_error_on_valid_runs_does_not_ask_about_units(ratio):
    """The misfits of valid runs (the independent generator's exact sessions: 10.5x; a
    tyre-damped truck fitted without tyre damping: ~420x) are model errors, not a units slip."""
    from vbisi.inverse.noise import FitQuality

    line = FitQuality(False, ratio, (0.25, 0.5), ratio, 40.0, 1e-9, []).summary()
    assert "misfit" in line and "not g" not in line


def test_a_run_divided_by_g_asks_about_units(tmp_path, capsys):
    """The paper's exact run with its accelerations divided by g (no offset, so the up-front check
    cannot see it): a misfit of ~1e6x, and the line asks."""
    import csv

    from vbisi.cli.commands import main

    sim = tmp_path / "sim"
    assert main(["simulate", "--preset", "paper", "--out", str(sim), "--quiet"]) == 0
    rows = list(csv.reader((sim / "run.csv").open()))
    acc = [rows[0].index(c) for c in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")]
    with (tmp_path / "g.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(rows[0])
        for r in rows[1:]:
            w.writerow([repr(float(v) / 9.80665) if i in acc else v for i, v in enumerate(r)])
    capsys.readouterr()
    rc = main(["identify", str(tmp_path / "g.csv"), "--config", str(sim / "identification.toml"),
               "--out", str(tmp_path / "id")])  # fmt: skip
    assert rc == 0
    assert "accelerations in m/s^2, not g?" in capsys.readouterr().out
