"""The AR prewhitening of the residual (``[method] weighting = "prewhiten"`` and ``"residual"``).

Truths: a simulated AR(2) process with known coefficients (closed form), the linearity of the
whitening stage (compiled path against the NumPy path), and a crossing of the independent
generator (:mod:`vbisi.synth.independent`) or VBI-2D's peer runs (tests/data/vbi2d_runs) for the
estimator's scatter over noise seeds.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.signal

from vbisi.inverse.noise import noise_model, propagated_noise, whitening_filter
from vbisi.inverse.objective import Objective
from vbisi.inverse.signals import ar_whiten


def _ar2(rng, a, k, m):
    e = rng.standard_normal((k, m + 500))
    x = scipy.signal.lfilter([1.0], [1.0, -a[0], -a[1]], e, axis=1)
    return x[:, 500:], e[:, 500:]


def test_yule_walker_recovers_a_known_ar2_and_whitening_returns_its_innovations():
    rng = np.random.default_rng(1)
    a = np.array([1.6, -0.8])  # poles at radius 0.89: a strongly coloured spectrum
    x, e = _ar2(rng, a, 16, 4000)
    fit = whitening_filter(x, order=2, floor=0.0)
    assert np.allclose(fit, a, atol=0.02)
    y = ar_whiten(x, fit)
    assert np.all(y[:, :2] == 0.0)
    # the innovations, to the fit's error
    assert np.std(y[:, 2:] - e[:, 2:]) < 0.05
    # a higher order fits zeros beyond the true order
    fit8 = whitening_filter(x, order=8, floor=0.0)
    assert np.allclose(fit8[:2], a, atol=0.03) and np.all(np.abs(fit8[2:]) < 0.03)


def test_whitening_is_inf_on_an_infeasible_row_and_identity_without_coefficients():
    x = np.arange(12.0).reshape(2, 6)
    x[1, 3] = np.inf
    y = ar_whiten(x, np.array([0.5]))
    assert np.all(np.isinf(y[1])) and np.all(np.isfinite(y[0]))
    assert ar_whiten(x, None) is not None and np.array_equal(ar_whiten(x[:1], None), x[:1])


@pytest.fixture(scope="module")
def whitened(paper_case):
    obj = Objective(paper_case.measurement, paper_case.known)
    noise = propagated_noise(
        obj,
        paper_case.truth,
        np.array([0.02, 0.02, 0.05, 0.05]),
        np.random.default_rng(3),
        16,
        keep_samples=True,
    )
    a = whitening_filter(noise.samples_E)
    return obj, obj.with_whitening(a), a, noise


def test_whitened_noise_is_nearly_uncorrelated_and_its_chi_square_scale_holds(paper_case, whitened):
    """On fresh realisations (not those the filter was fitted to): inside the residual's band
    the whitened noise's spectrum is flat (the plain one falls with wavenumber), and J / s2 of
    the whitened noise has mean n_eff and the spread of a chi-square with n_eff degrees of
    freedom."""
    obj, wobj, a, _ = whitened
    draws = np.random.default_rng(11).standard_normal((24, *paper_case.measurement.acc.shape))
    noise = draws * np.array([0.02, 0.02, 0.05, 0.05])
    E = obj.noise_residuals(paper_case.truth, noise)
    Ew = wobj.noise_residuals(paper_case.truth, noise)
    p = a.size
    step, hp, lp = obj.filter.step, obj.filter.highpass_per_m, obj.filter.lowpass_per_m

    def spread(X):
        """Largest over smallest mean periodogram of five log-spaced sub-bands of the band."""
        S = np.mean(np.abs(np.fft.rfft(X, axis=1)) ** 2, axis=0)
        k = np.fft.rfftfreq(X.shape[1], step)
        edges = np.geomspace(1.5 * hp, 0.7 * lp, 6)
        b = [S[(k >= lo) & (k < hi)].mean() for lo, hi in itertools.pairwise(edges)]
        return max(b) / min(b)

    s_plain, s_white = spread(E), spread(Ew[:, p:])
    assert s_white < 3.0 and s_plain > 2 * s_white
    assert np.allclose(Ew, ar_whiten(E, a))
    # n_eff: the whitening spreads the noise over many more degrees of freedom
    m_plain, m_white = noise_model(E, noise_rms=np.ones(4)), noise_model(Ew, noise_rms=np.ones(4))
    assert m_white.n_eff > 3 * m_plain.n_eff
    # chi-square scale on a second independent set: J / s2 ~ chi2(n_eff)
    draws2 = np.random.default_rng(12).standard_normal((24, *paper_case.measurement.acc.shape))
    Ew2 = wobj.noise_residuals(paper_case.truth, draws2 * np.array([0.02, 0.02, 0.05, 0.05]))
    q = np.sum(Ew2**2, axis=1) / m_white.s2
    nu = m_white.n_eff
    assert abs(q.mean() / nu - 1) < 4 * np.sqrt(2 / nu / q.size) + 0.05
    assert 0.5 < q.std() / np.sqrt(2 * nu) < 2.0


def test_compiled_and_numpy_paths_agree_with_whitening(paper_case, whitened):
    _, wobj, a, _ = whitened
    ref = Objective(paper_case.measurement, paper_case.known, backend="numpy", whitening=a)
    theta = paper_case.truth * np.exp(0.05 * np.random.default_rng(5).standard_normal(paper_case.truth.size))
    r_fast, r_ref = wobj.residual(theta), ref.residual(theta)
    scale = np.max(np.abs(r_ref))
    assert scale > 0 and np.max(np.abs(r_fast - r_ref)) < 1e-8 * scale
    R = wobj.residuals(np.stack([theta, paper_case.truth]))
    assert np.max(np.abs(R[0] - r_ref)) < 1e-8 * scale
    noise = np.random.default_rng(6).standard_normal((2, *paper_case.measurement.acc.shape)) * 0.05
    En, Er = wobj.noise_residuals(theta, noise), ref.noise_residuals(theta, noise)
    assert np.max(np.abs(En - Er)) < 1e-8 * np.max(np.abs(Er))
    # the whitened residual is the whitening of the plain one (a linear last stage)
    plain = Objective(paper_case.measurement, paper_case.known, backend="numpy")
    assert np.max(np.abs(ar_whiten(plain.residual(theta), a) - r_ref)) < 1e-10 * scale
    # an offset copy and the least-squares Jacobian keep the whitening
    off = wobj.with_offset(0.1)
    ref_off = ref.with_offset(0.1)
    assert np.max(np.abs(off.residual(theta) - ref_off.residual(theta))) < 1e-8 * scale
    J = wobj.fast.jacobian(theta)
    col = (ref.residual(theta * np.exp(1e-5 * (np.arange(theta.size) == 9))) - r_ref) / 1e-5
    assert np.max(np.abs(J[:, 9] - col)) < 1e-4 * np.max(np.abs(col))
    # J(truth) stays zero-ish on exact data: whitening does not create a misfit
    assert wobj(paper_case.truth) < 1e-9 * wobj(theta)


def test_identify_records_the_weighting(paper_case):
    from vbisi.inverse.identify import identify
    from vbisi.model.bridge import natural_frequencies
    from vbisi.model.params import unpack

    obj = Objective(paper_case.measurement, paper_case.known)
    res = identify(
        obj, paper_case.truth, start=paper_case.truth, max_evaluations=400, optimizer="least-squares",
        noise_rms=np.array([0.02, 0.02, 0.05, 0.05]), weighting="prewhiten", rng=0,
    )  # fmt: skip
    assert res.extra["weighting"] == {"method": "prewhiten", "ar_order": 16}
    assert res.extra["noise"]["n_eff"] > 50
    f1_true = natural_frequencies(unpack(paper_case.truth, paper_case.known)[1], 1)[0]
    assert abs(res.frequencies_hz[0] / f1_true - 1) < 5e-3  # exact data: whitening keeps the truth
    with pytest.raises(Exception, match="gls"):
        identify(obj, paper_case.truth, weighting="gls", noise_rms=None)


def test_prewhitening_lowers_the_linearised_f1_scatter_on_a_peer_crossing():
    """VBI-2D's constant-speed run (tests/data/vbi2d_runs, not vbisi's simulator): at the
    truth, with GPS-session-like noise (body 0.04, axles 0.07 m/s^2), the f1 standard deviation
    of the linearised MAP estimator (prior sigma 0.12; sandwich over 48 fresh noise
    realisations, so it holds whatever the weighting) is lower with the residual prewhitened
    than unweighted, and the prewhitened fit's own Laplace sd agrees with that scatter."""
    from test_variable_speed import TRUCK, _beam, _known, load_run, measurement
    from vbisi.inverse.identifiability import derived_log_gradients, log_jacobian
    from vbisi.model.params import pack

    m, known = measurement(load_run("const")), _known(7)
    theta = pack(TRUCK, _beam(7))
    obj = Objective(m, known)
    g = derived_log_gradients(theta, known)["f1_hz"][1]
    lam = np.diag(np.full(theta.size, 1 / 0.12**2))
    levels = np.array([0.04, 0.04, 0.07, 0.07])
    rng = np.random.default_rng(0)
    E_fit = obj.noise_residuals(theta, rng.standard_normal((16, *m.acc.shape)) * levels)
    E = obj.noise_residuals(theta, rng.standard_normal((48, *m.acc.shape)) * levels)
    a = whitening_filter(E_fit)
    J = log_jacobian(obj, theta)

    def scatter(J, E, s2):
        Ai = np.linalg.inv(J.T @ J / s2 + lam)
        JE = E @ J
        V = Ai @ (JE.T @ JE / E.shape[0] / s2**2 + lam) @ Ai
        return float(np.sqrt(g @ V @ g)), float(np.sqrt(g @ Ai @ g))

    sd_none, _ = scatter(J, E, noise_model(E_fit, levels).s2)
    sd_white, laplace_white = scatter(
        ar_whiten(J.T, a).T, ar_whiten(E, a), noise_model(ar_whiten(E_fit, a), levels).s2
    )
    assert sd_white < 0.9 * sd_none
    assert 0.7 < laplace_white / sd_white < 1.5


# ---------------------------------------------------------------------------------------------
# weighting = "residual": the AR filter fitted to the residual itself (feasible GLS)
# ---------------------------------------------------------------------------------------------


def _band_spread(x, n_bands=6):
    """Largest over smallest mean periodogram of ``n_bands`` equal sub-bands of (0, Nyquist)."""
    S = np.abs(np.fft.rfft(x)) ** 2
    b = np.array_split(S[1:], n_bands)
    means = [v.mean() for v in b]
    return max(means) / min(means)


def test_residual_filter_whitens_white_noise_plus_an_ar1_misfit():
    """A residual of white noise (sd 1) plus an AR(1) component (phi 0.95, innovations sd 1:
    a strongly low-wavenumber misfit the noise model would not know of). Closed form: its
    spectrum is 1 + 1 / |1 - phi e^{-iw}|^2; the residual-fitted AR(16) filter's inverse
    response matches it (up to scale) and the whitened residual is flat."""
    from vbisi.inverse.noise import residual_whitening_filter

    rng = np.random.default_rng(4)
    m, phi = 8000, 0.95
    ar1 = scipy.signal.lfilter([1.0], [1.0, -phi], rng.standard_normal(m + 500))[500:]
    r = rng.standard_normal(m) + ar1
    a = residual_whitening_filter(r)
    assert a.shape == (16,)
    y = ar_whiten(r, a)[a.size :]
    assert _band_spread(r) > 20 and _band_spread(y) < 1.5
    w = np.linspace(0.05, np.pi, 40)
    truth = 1.0 + 1.0 / np.abs(1 - phi * np.exp(-1j * w)) ** 2
    _, h = scipy.signal.freqz([1.0], np.concatenate([[1.0], -a]), worN=w)
    model = np.abs(h) ** 2 * np.var(y)
    assert np.max(np.abs(np.log(model / truth))) < 0.35
    # lag-1 to lag-5 correlations of the whitened residual: those of white noise
    rho = [np.corrcoef(y[:-k], y[k:])[0, 1] for k in range(1, 6)]
    assert np.max(np.abs(rho)) < 4 / np.sqrt(y.size)
    with pytest.raises(Exception, match="not finite"):
        residual_whitening_filter(np.array([*r[:100], np.nan]))


def test_residual_weighting_lowers_the_f1_error_under_noise_and_an_engine_line():
    """VBI-2D's constant-speed run (tests/data/vbi2d_runs, not vbisi's simulator) at its truth;
    the accelerations carry white noise at GPS-session levels (what the noise model is told)
    plus a 13 Hz line of random phase on every channel (an engine line, which it is not told of),
    and the prior is drawn around the truth (sigma 0.12). Over 24 seeds the linearised two-stage
    estimator (the unweighted MAP step, the AR filter fitted to the residual at that step, the
    MAP fit redone on the whitened residual) has a smaller f1 error than the unweighted one."""
    from test_variable_speed import TRUCK, _beam, _known, load_run, measurement
    from vbisi.inverse.identifiability import derived_log_gradients, log_jacobian
    from vbisi.inverse.noise import residual_whitening_filter
    from vbisi.model.params import pack

    m, known = measurement(load_run("const")), _known(7)
    theta = pack(TRUCK, _beam(7))
    obj = Objective(m, known)
    g = derived_log_gradients(theta, known)["f1_hz"][1]
    lam = np.full(theta.size, 1 / 0.12**2)
    levels = np.array([0.04, 0.04, 0.07, 0.07])
    rng = np.random.default_rng(10)
    E16 = obj.noise_residuals(theta, rng.standard_normal((16, *m.acc.shape)) * levels)
    s2_none = noise_model(E16, levels).s2
    J = log_jacobian(obj, theta)

    def fit(J, r, s2, p0):  # the linearised MAP estimate of log(theta / truth)
        return np.linalg.solve(J.T @ J / s2 + np.diag(lam), -J.T @ r / s2 + lam * p0)

    err_none, err_res = [], []
    for _ in range(24):
        line = 0.05 * np.sin(2 * np.pi * 13.0 * m.t[:, None] + rng.uniform(0, 2 * np.pi, 4))
        e = obj.noise_residuals(theta, (rng.standard_normal(m.acc.shape) * levels + line)[None])[0]
        p0 = 0.12 * rng.standard_normal(theta.size)  # the prior's error
        d1 = fit(J, e, s2_none, p0)
        err_none.append(g @ d1)
        a = residual_whitening_filter(e + J @ d1)  # the residual at the unweighted optimum
        s2_w = noise_model(ar_whiten(E16, a), levels).s2
        err_res.append(g @ fit(ar_whiten(J.T, a).T, ar_whiten(e, a), s2_w, p0))
    rms_none, rms_res = np.sqrt(np.mean(np.square(err_none))), np.sqrt(np.mean(np.square(err_res)))
    assert rms_res < 0.9 * rms_none, (rms_none, rms_res)


def test_identify_residual_weighting_keeps_exact_data_and_records_itself():
    """VBI-2D's exact constant-speed signals (peer data): the residual-weighted refit from a
    start 5 % off keeps f1 at the truth and records the weighting; a bad value is bad input."""
    from test_variable_speed import TRUCK, _beam, _known, load_run, measurement
    from vbisi.errors import InputError
    from vbisi.inverse.identify import identify
    from vbisi.model.bridge import natural_frequencies
    from vbisi.model.params import pack

    theta = pack(TRUCK, _beam(7))
    obj = Objective(measurement(load_run("const")), _known(7))
    res = identify(
        obj, theta, start=theta * 1.05, max_evaluations=3000, optimizer="least-squares",
        noise_rms=np.array([0.02, 0.02, 0.05, 0.05]), weighting="residual", rng=0,
    )  # fmt: skip
    assert res.extra["weighting"] == {"method": "residual", "ar_order": 16, "passes": 1}
    assert res.extra["noise"]["weighting"] == "residual"
    f1_true = natural_frequencies(_beam(7), 1)[0]
    assert abs(res.frequencies_hz[0] / f1_true - 1) < 5e-3
    assert res.uncertainty is not None and res.extra["fit_quality"] is not None
    # the intervals hold the unweighted fit's (the same start, noise draws and fit-check seed)
    assert res.uncertainty["intervals"].startswith("hull")
    plain = identify(
        obj, theta, start=theta * 1.05, max_evaluations=3000, optimizer="least-squares",
        noise_rms=np.array([0.02, 0.02, 0.05, 0.05]), rng=0,
    )  # fmt: skip
    for name in ("f1_hz", "zeta1"):
        (lo, hi), (lo0, hi0) = (
            res.uncertainty["derived"][name]["ci95"],
            plain.uncertainty["derived"][name]["ci95"],
        )
        assert lo <= lo0 * (1 + 1e-9) and hi >= hi0 * (1 - 1e-9)
    assert res.uncertainty["f1_hz"]["ci95"] == res.uncertainty["derived"]["f1_hz"]["ci95"]
    with pytest.raises(InputError, match="weighting"):
        identify(obj, theta, weighting="residuals", noise_rms=None)
