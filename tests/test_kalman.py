"""Tests of vbisi.inverse.kalman against independent truth.

Truth used here: simulated linear-Gaussian systems with known Q and R (innovation whiteness
and chi-square consistency), the discrete Riccati equation, a batch (whole-trajectory)
least-squares smoother and an information-form filter written below, matrix exponentials by a
different route, and a half-car response simulated with scipy.signal.lsim.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
import scipy.stats

from vbisi.errors import ConvergenceError, InputError
from vbisi.inverse import kalman as kf

DT = 1e-3  # s


# --------------------------------------------------------------------------------------------
# Models
# --------------------------------------------------------------------------------------------


def half_car(d1=2.18, d2=2.67, ms=13060.0, mu=320.0, cs=3e4, ks=4e3, ku=4e5):
    """Half-car M, C, K, Fu (paper Eqs. 4-6, Table 2 values; SI)."""
    D = d1 + d2
    I = ms * d1 * d2
    M = np.array([[d2 * ms / D, d1 * ms / D, 0, 0], [I / D, -I / D, 0, 0], [0, 0, mu, 0], [0, 0, 0, mu]])
    C = np.array(
        [
            [cs, cs, -cs, -cs],
            [d1 * cs, -d2 * cs, -d1 * cs, d2 * cs],
            [-cs, 0, cs, 0],
            [0, -cs, 0, cs],
        ]
    )
    K = np.array(
        [
            [ks, ks, -ks, -ks],
            [d1 * ks, -d2 * ks, -d1 * ks, d2 * ks],
            [-ks, 0, ks + ku, 0],
            [0, -ks, 0, ks + ku],
        ]
    )
    Fu = np.zeros((4, 2))
    Fu[2, 0] = ku
    Fu[3, 1] = ku
    return M, C, K, Fu


def sprung_mass():
    """1-DOF mass on a spring-damper over the road (n = 1, m = 1)."""
    return np.array([[500.0]]), np.array([[2e3]]), np.array([[2e5]]), np.array([[2e5]])


def quarter_car(ms=400.0, mu=40.0, cs=1.5e3, ks=2e4, ku=2e5):
    """Quarter car [z_s, z_u] (n = 2, m = 1)."""
    M = np.diag([ms, mu])
    C = np.array([[cs, -cs], [-cs, cs]])
    K = np.array([[ks, -ks], [-ks, ks + ku]])
    Fu = np.array([[0.0], [ku]])
    return M, C, K, Fu


VEHICLES = {"half_car": half_car, "sprung_mass": sprung_mass, "quarter_car": quarter_car}


def oscillator(dt=0.01):
    """Damped 2-DOF oscillator discretised exactly, 3 noisy sensors; returns F, H, Q, R, P0."""
    M = np.diag([1.0, 2.0])  # kg
    K = np.array([[700.0, -300.0], [-300.0, 300.0]])  # N/m
    C = 0.02 * K + 0.1 * M  # Rayleigh, N s/m
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ K, -Mi @ C]])
    F = scipy.linalg.expm(A * dt)
    H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])  # two positions, one velocity
    L = np.random.default_rng(1).normal(size=(4, 4)) * 1e-3
    Q = L @ L.T + 1e-8 * np.eye(4)  # full, correlated process noise
    R = np.diag([1e-4, 2e-4, 1e-2])
    P0 = 1e-4 * np.eye(4)
    return F, H, Q, R, P0


def half_car_extended():
    """Extended half-car model with paper Table 3 Q and R; returns F, H, Q, R, P0."""
    model = kf.extended_model(*half_car(), DT)
    P0 = np.diag(np.r_[np.full(4, 1e-4), np.full(4, 1e-2), np.full(2, 1e-4), np.full(2, 1e-2)])
    return model.F, model.H, np.diag(kf.TABLE3_Q), np.diag(kf.TABLE3_R), P0


SYSTEMS = {"oscillator": oscillator, "half_car": half_car_extended}


def simulate(F, H, Q, R, P0, n_steps, rng):
    """x_0 ~ N(0, P0), x_{k+1} = F x_k + w_k, s_k = H x_k + e_k; returns x, s."""
    n, m = F.shape[0], H.shape[0]
    w = rng.multivariate_normal(np.zeros(n), Q, size=n_steps)
    e = rng.multivariate_normal(np.zeros(m), R, size=n_steps)
    x = np.empty((n_steps, n))
    x[0] = rng.multivariate_normal(np.zeros(n), P0)
    for k in range(1, n_steps):
        x[k] = F @ x[k - 1] + w[k]
    return x, x @ H.T + e


def rel(a, b):
    """Max-norm relative difference of a from b."""
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


def whitened(res):
    """Innovations whitened by the Cholesky factor of each S[k]: shape (n_steps, m)."""
    L = np.linalg.cholesky(res.S)
    return np.linalg.solve(L, res.innovations[..., None])[..., 0]


def ljung_box(rho, N):
    """Ljung-Box statistic per channel from autocorrelations rho (n_lags, m) at lags 1.."""
    lags = np.arange(1, rho.shape[0] + 1)[:, None]
    return N * (N + 2) * np.sum(rho**2 / (N - lags), axis=0)


def autocorr(v, lags):
    v = v - v.mean(axis=0)
    den = np.sum(v * v, axis=0)
    return np.array([np.sum(v[lag:] * v[:-lag], axis=0) / den for lag in lags])


# --------------------------------------------------------------------------------------------
# Extended model
# --------------------------------------------------------------------------------------------


def expm_taylor(A, squarings=10, terms=24):
    """exp(A) by a scaled Taylor series and repeated squaring (independent of scipy's Padé)."""
    B = A / 2.0**squarings
    E = np.eye(A.shape[0])
    term = np.eye(A.shape[0])
    for j in range(1, terms):
        term = term @ B / j
        E = E + term
    for _ in range(squarings):
        E = E @ E
    return E


@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_extended_model_F_equals_expm_by_series(name):
    M, C, K, Fu = VEHICLES[name]()
    model = kf.extended_model(M, C, K, Fu, DT)
    n, m = Fu.shape
    N = 2 * n + 2 * m
    assert model.F.shape == (N, N) and model.H.shape == (2 * n, N)
    assert (model.n_dof, model.n_input, model.n_state) == (n, m, N)
    assert rel(model.F, expm_taylor(model.Ac * DT)) < 1e-10
    # input block: u_{k+1} = u_k + dt u̇_k, u̇_{k+1} = u̇_k exactly (docs/method.md's Eq. 32 fix)
    blk = model.F[2 * n :, 2 * n :]
    want = np.block([[np.eye(m), DT * np.eye(m)], [np.zeros((m, m)), np.eye(m)]])
    np.testing.assert_allclose(blk, want, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(model.F[2 * n :, : 2 * n], 0.0)


def test_extended_model_vehicle_block_equals_eigendecomposition():
    """Paper Eq. 31 route (U diag(exp(D)) U⁻¹) for the diagonalisable vehicle block."""
    M, C, K, Fu = half_car()
    model = kf.extended_model(M, C, K, Fu, DT)
    Av = model.Ac[:8, :8]
    lam, U = np.linalg.eig(Av * DT)
    Fv = (U @ np.diag(np.exp(lam)) @ np.linalg.inv(U)).real
    assert rel(model.F[:8, :8], Fv) < 1e-10


@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_extended_model_H_reproduces_equation_of_motion(name):
    M, C, K, Fu = VEHICLES[name]()
    model = kf.extended_model(M, C, K, Fu, DT)
    n, m = Fu.shape
    rng = np.random.default_rng(3)
    for _ in range(5):
        z, zd = rng.normal(size=(2, n))
        u, ud = rng.normal(size=(2, m))
        zdd = np.linalg.solve(M, Fu @ u - C @ zd - K @ z)  # the equation of motion
        Z = np.concatenate([z, zd, u, ud])
        s = model.H @ Z
        np.testing.assert_allclose(s[:n], zdd, rtol=1e-12, atol=1e-12 * np.abs(zdd).max())
        np.testing.assert_array_equal(s[n:], z)
        # Ac Z = dZ/dt = [ż, z̈, u̇, 0]
        np.testing.assert_allclose(
            model.Ac @ Z, np.concatenate([zd, zdd, ud, np.zeros(m)]), rtol=1e-12, atol=1e-9
        )


def test_extended_model_rejects_bad_input():
    M, C, K, Fu = half_car()
    with pytest.raises(InputError, match="Fu"):
        kf.extended_model(M, C, K, Fu[:3], DT)
    with pytest.raises(InputError, match="dt"):
        kf.extended_model(M, C, K, Fu, 0.0)
    with pytest.raises(InputError, match="M"):
        kf.extended_model(np.zeros((4, 4)), C, K, Fu, DT)
    with pytest.raises(InputError, match="K"):
        kf.extended_model(M, C, K[:, :3], Fu, DT)


# --------------------------------------------------------------------------------------------
# Filter statistics on simulated linear-Gaussian systems
# --------------------------------------------------------------------------------------------

N_STAT = {"oscillator": 20000, "half_car": 6000}


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_innovations_white_and_consistent_with_S(name):
    F, H, Q, R, P0 = SYSTEMS[name]()
    N = N_STAT[name]
    _, s = simulate(F, H, Q, R, P0, N, np.random.default_rng(10))
    res = kf.kalman_filter(F, H, Q, R, s, np.zeros(F.shape[0]), P0)
    m = H.shape[0]
    v = whitened(res)
    # normalised innovation squared: sum ~ chi²(N m) under the correct model
    nis = float(np.sum(v * v))
    lo, hi = scipy.stats.chi2.ppf([0.0005, 0.9995], N * m)
    assert lo < nis < hi, (nis / N, m)
    # whitened innovations: unit covariance across channels, white in time (lags 1..20).
    # Each normalised autocorrelation is ~N(0, 1/N); with m x 20 of them a few beyond 3/sqrt(N)
    # are expected (0.27 % each), so: 99 % within 3/sqrt(N), all within 4.5/sqrt(N)
    # (Bonferroni, p ~ 1e-3) and a Ljung-Box test per channel at 0.1 % / m.
    bound = 3.0 / np.sqrt(N)
    cov = v.T @ v / N
    assert np.max(np.abs(cov - np.eye(m))[~np.eye(m, dtype=bool)]) < bound
    lags = np.arange(1, 21)
    rho = autocorr(v, lags)
    assert np.mean(np.abs(rho) < bound) >= 0.99
    assert np.max(np.abs(rho)) < 1.5 * bound, np.max(np.abs(rho)) * np.sqrt(N)
    lb_max = scipy.stats.chi2.ppf(1 - 0.001 / m, len(lags))
    assert np.all(ljung_box(rho, N) < lb_max)
    # and the same tests catch a mis-specified filter (process noise 100x too small)
    bad = kf.kalman_filter(F, H, Q / 100.0, R, s, np.zeros(F.shape[0]), P0)
    vb = whitened(bad)
    rho_bad = autocorr(vb, lags)
    assert np.sum(vb * vb) > hi
    assert np.max(np.abs(rho_bad)) > 1.5 * bound
    assert np.any(ljung_box(rho_bad, N) > lb_max)


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_P_pred_converges_to_riccati_solution(name):
    F, H, Q, R, P0 = SYSTEMS[name]()
    n_steps = {"oscillator": 3000, "half_car": 8000}[name]
    s = np.zeros((n_steps, H.shape[0]))  # covariances do not depend on the data
    res = kf.kalman_filter(F, H, Q, R, s, np.zeros(F.shape[0]), P0)
    P_dare = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)
    assert rel(res.P_pred[-1], P_dare) < 1e-8
    for method in ("scipy", "doubling"):
        G, P = kf.steady_state_gain(F, H, Q, R, method=method)
        # put the solution back into the Riccati equation
        resid = F @ P @ F.T - F @ P @ H.T @ np.linalg.solve(H @ P @ H.T + R, H @ P @ F.T) + Q - P
        assert rel(resid + P, P) < 1e-10
        assert rel(P, P_dare) < 1e-9
        G_filter = res.P_pred[-1] @ H.T @ np.linalg.inv(res.S[-1])
        assert rel(G, G_filter) < 1e-7


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_smoother_beats_filter_and_is_consistent(name):
    F, H, Q, R, P0 = SYSTEMS[name]()
    N = 4000
    x, s = simulate(F, H, Q, R, P0, N, np.random.default_rng(11))
    res = kf.kalman_filter(F, H, Q, R, s, np.zeros(F.shape[0]), P0)
    xs, Ps = kf.rts_smoother(F, res.x_filt, res.P_filt, res.x_pred, res.P_pred)
    rms_f = np.sqrt(np.mean((res.x_filt - x) ** 2, axis=0))
    rms_s = np.sqrt(np.mean((xs - x) ** 2, axis=0))
    assert np.all(rms_s < rms_f)
    # smoothed errors are consistent with P_smooth: mean of e^T P_s^-1 e ~ chi²(n N) / N
    e = xs - x
    nees = float(np.sum(e * np.linalg.solve(Ps, e[..., None])[..., 0]))
    n = F.shape[0]
    lo, hi = scipy.stats.chi2.ppf([0.0005, 0.9995], n * N)
    # smoothed errors are correlated in time, so allow 3x the white-noise chi-square width
    half = 3 * (hi - lo) / 2
    assert abs(nees - n * N) < half, nees / N


# --------------------------------------------------------------------------------------------
# Agreement with independent textbook implementations
# --------------------------------------------------------------------------------------------


def information_filter(F, H, Q, R, s, x0, P0):
    """Paper Eq. 41 form: fuse N(F x, F P F^T + Q) with the measurement in information form."""
    n = F.shape[0]
    Ri = np.linalg.inv(R)
    xf = np.empty((len(s), n))
    Pf = np.empty((len(s), n, n))
    x, P = x0, P0
    for k in range(len(s)):
        if k:
            x = F @ xf[k - 1]
            P = F @ Pf[k - 1] @ F.T + Q
        Y = np.linalg.inv(P) + H.T @ Ri @ H
        Pf[k] = np.linalg.inv(Y)
        xf[k] = Pf[k] @ (np.linalg.solve(P, x) + H.T @ Ri @ s[k])
    return xf, Pf


def batch_smoother(F, H, Q, R, s, x0, P0):
    """Smoothed means and covariances from the whole-trajectory Gaussian posterior."""
    N, n = len(s), F.shape[0]
    Qi, Ri, P0i = np.linalg.inv(Q), np.linalg.inv(R), np.linalg.inv(P0)
    Lam = np.zeros((N * n, N * n))
    eta = np.zeros(N * n)
    Lam[:n, :n] += P0i
    eta[:n] += P0i @ x0
    for k in range(N):
        b = slice(k * n, (k + 1) * n)
        Lam[b, b] += H.T @ Ri @ H
        eta[b] += H.T @ Ri @ s[k]
        if k:
            a = slice((k - 1) * n, k * n)
            Lam[b, b] += Qi
            Lam[a, a] += F.T @ Qi @ F
            Lam[a, b] -= F.T @ Qi
            Lam[b, a] -= Qi @ F
    cov = np.linalg.inv(Lam)
    mean = cov @ eta
    Ps = np.array([cov[k * n : (k + 1) * n, k * n : (k + 1) * n] for k in range(N)])
    return mean.reshape(N, n), Ps


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_filter_and_smoother_equal_textbook_forms(backend):
    F, H, Q, R, P0 = oscillator(dt=0.05)
    N = 150
    _, s = simulate(F, H, Q, R, P0, N, np.random.default_rng(12))
    x0 = np.full(4, 0.01)
    res = kf.kalman_filter(F, H, Q, R, s, x0, P0, backend=backend)
    xf, Pf = information_filter(F, H, Q, R, s, x0, P0)
    assert rel(res.x_filt, xf) < 1e-10
    assert rel(res.P_filt, Pf) < 1e-10
    xs, Ps = kf.rts_smoother(F, res.x_filt, res.P_filt, res.x_pred, res.P_pred, backend=backend)
    xb, Pb = batch_smoother(F, H, Q, R, s, x0, P0)
    assert rel(xs, xb) < 1e-10
    assert rel(Ps, Pb) < 1e-10
    # the filtered estimate at the last step is the batch estimate there
    assert rel(res.x_filt[-1], xb[-1]) < 1e-10
    # log-likelihood: sum of Gaussian innovation densities
    ll = sum(
        scipy.stats.multivariate_normal.logpdf(d, cov=S) for d, S in zip(res.innovations, res.S, strict=True)
    )
    assert abs(res.loglik - ll) < 1e-10 * abs(ll)


def test_rts_smoother_recomputes_predictions_from_Q():
    F, H, Q, R, P0 = oscillator()
    _, s = simulate(F, H, Q, R, P0, 300, np.random.default_rng(13))
    res = kf.kalman_filter(F, H, Q, R, s, np.zeros(4), P0)
    xs, Ps = kf.rts_smoother(F, res.x_filt, res.P_filt, res.x_pred, res.P_pred)
    xs2, Ps2 = kf.rts_smoother(F, res.x_filt, res.P_filt, Q=Q)
    assert rel(xs2, xs) < 1e-12 and rel(Ps2, Ps) < 1e-12
    with pytest.raises(InputError, match="Q"):
        kf.rts_smoother(F, res.x_filt, res.P_filt)


# --------------------------------------------------------------------------------------------
# Compiled path equals the NumPy reference
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("adaptive", [False, True])
def test_numba_filter_and_smoother_equal_numpy(adaptive):
    F, H, Q, R, P0 = half_car_extended()
    _, s = simulate(F, H, Q, R, P0, 400, np.random.default_rng(14))
    kw = dict(adaptive=adaptive, alpha_q=lambda k: 0.5 / (k + 20), alpha_r=0.01)
    a = kf.kalman_filter(F, H, Q, 0.5 * R, s, np.zeros(12), P0, backend="numpy", **kw)
    b = kf.kalman_filter(F, H, Q, 0.5 * R, s, np.zeros(12), P0, backend="numba", **kw)
    for field in ("x_filt", "P_filt", "x_pred", "P_pred", "innovations", "S", "Q", "R"):
        assert rel(getattr(b, field), getattr(a, field)) < 1e-9, field
    assert abs(b.loglik - a.loglik) < 1e-9 * abs(a.loglik)
    if adaptive:
        assert rel(b.R, 0.5 * R) > 1e-3  # adaptation did something
    sa = kf.rts_smoother(F, a.x_filt, a.P_filt, a.x_pred, a.P_pred, backend="numpy")
    sb = kf.rts_smoother(F, a.x_filt, a.P_filt, a.x_pred, a.P_pred, backend="numba")
    assert rel(sb[0], sa[0]) < 1e-9 and rel(sb[1], sa[1]) < 1e-9


# --------------------------------------------------------------------------------------------
# Robbins–Monro adaptation
# --------------------------------------------------------------------------------------------


def test_robbins_monro_recovers_R_and_lowers_state_error():
    F, H, Q, R, P0 = oscillator()
    N = 20000
    x, s = simulate(F, H, Q, R, P0, N, np.random.default_rng(15))
    R0 = R / 4.0  # the guess is 4x too small
    x0 = np.zeros(4)
    fixed = kf.kalman_filter(F, H, Q, R0, s, x0, P0)
    adapt = kf.kalman_filter(F, H, Q, R0, s, x0, P0, adaptive=True, alpha_q=0.0)
    # diagonal within 5 % of the truth (measured: 2 %), correlations below 0.05 (measured 0.002)
    np.testing.assert_allclose(np.diag(adapt.R), np.diag(R), rtol=0.05)
    corr = adapt.R / np.sqrt(np.outer(np.diag(adapt.R), np.diag(adapt.R)))
    assert np.max(np.abs(corr - np.eye(3))) < 0.05
    np.testing.assert_array_equal(adapt.Q, Q)  # alpha_q = 0 keeps Q
    assert np.all(np.linalg.eigvalsh(adapt.R) > 0)
    burn = slice(1000, None)
    err_fixed = np.sqrt(np.mean((fixed.x_filt - x)[burn] ** 2))
    err_adapt = np.sqrt(np.mean((adapt.x_filt - x)[burn] ** 2))
    assert err_adapt < 0.9 * err_fixed  # measured 0.84 (and 1.0005x the correct-R filter)
    # adapting both Q and R keeps them symmetric PSD
    both = kf.kalman_filter(F, H, Q, R0, s, x0, P0, adaptive=True)
    for A in (both.Q, both.R):
        np.testing.assert_array_equal(A, A.T)
        assert np.linalg.eigvalsh(A).min() > -1e-15 * np.abs(A).max()


def test_robbins_monro_steps():
    np.testing.assert_allclose(kf.robbins_monro_steps(None, 3), 1.0 / (np.arange(1, 4) + kf.RM_K0))
    np.testing.assert_array_equal(kf.robbins_monro_steps(0.2, 2), [0.2, 0.2])
    np.testing.assert_allclose(kf.robbins_monro_steps(lambda k: 1.0 / k, 3), [1, 0.5, 1 / 3])
    with pytest.raises(InputError, match="alpha"):
        kf.robbins_monro_steps(1.5, 3)
    with pytest.raises(InputError, match="alpha_r"):
        kf.kalman_filter(
            np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.zeros((3, 1)), [0.0], np.eye(1),
            adaptive=True, alpha_r=lambda k: -1.0,
        )  # fmt: skip


# --------------------------------------------------------------------------------------------
# estimate_input on a simulated half-car response
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def half_car_response():
    """Noise-free half-car response to smooth sinusoidal input profiles (lsim, exact for the
    piecewise-linear input through the samples)."""
    M, C, K, Fu = half_car()
    n_steps = 5000
    t = np.arange(n_steps) * DT
    u = np.column_stack([0.01 * np.sin(2 * np.pi * 1.5 * t + 0.3), 0.008 * np.sin(2 * np.pi * 2.1 * t - 0.5)])
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((4, 4)), np.eye(4)], [-Mi @ K, -Mi @ C]])
    B = np.vstack([np.zeros((4, 2)), Mi @ Fu])
    _, _, X = scipy.signal.lsim((A, B, np.eye(8), np.zeros((8, 2))), u, t)
    z, zd = X[:, :4], X[:, 4:]
    acc = np.linalg.solve(M, Fu @ u.T - C @ zd.T - K @ z.T).T
    return (M, C, K, Fu), acc, z, u


Q_NOISE_FREE = np.r_[np.full(10, 1e-9), 1.0, 1.0]  # paper: 1e-9 for elements 1-8
R_NOISE_FREE = np.full(8, 1e-9)


@pytest.mark.parametrize(
    ("kw", "tol_all", "tol_after"),
    [
        # measured: 1.9e-4 / 3.3e-8, 1.7e-4 / 1.9e-8, 4.8e-4 / 1.1e-7, 1.7e-2 / 2.6e-7
        (dict(), 1e-3, 1e-6),
        (dict(adaptive=False), 1e-3, 1e-6),
        (dict(smoother=False), 2e-3, 1e-6),
        (dict(adaptive=False, gain="steady"), 5e-2, 1e-5),
    ],
)
def test_estimate_input_recovers_noise_free_input(half_car_response, kw, tol_all, tol_after):
    (M, C, K, Fu), acc, z, u = half_car_response
    est = kf.estimate_input(M, C, K, Fu, acc, z, DT, Q_NOISE_FREE, R_NOISE_FREE, **kw)
    assert est.u.shape == u.shape and est.u_dot.shape == u.shape and est.x.shape == (len(u), 12)
    scale = np.max(np.abs(u))
    err = np.abs(est.u - u) / scale
    # initial transient: u_0 is guessed from disp (zero tyre deflection), true u_2(0) = -3.8 mm
    assert err.max() < tol_all
    assert err[200:].max() < tol_after  # after 0.2 s
    z_err = np.abs(est.x[:, :4] - z) / np.abs(z).max()
    assert z_err.max() < tol_all and z_err[200:].max() < tol_after
    assert est.smoothed == kw.get("smoother", True)


def test_estimate_input_steady_gain_equals_exact_started_at_steady_state(half_car_response):
    (M, C, K, Fu), acc, z, _ = half_car_response
    rng = np.random.default_rng(16)
    acc = acc + 0.05 * rng.normal(size=acc.shape)
    z = z + 1e-3 * rng.normal(size=z.shape)
    model = kf.extended_model(M, C, K, Fu, DT)
    Q, R = np.diag(kf.TABLE3_Q), np.diag(kf.TABLE3_R)
    _, P_ss = kf.steady_state_gain(model.F, model.H, Q, R, method="doubling")
    steady = kf.estimate_input(M, C, K, Fu, acc, z, DT, adaptive=False, gain="steady")
    exact = kf.estimate_input(M, C, K, Fu, acc, z, DT, adaptive=False, P0=P_ss)
    assert rel(steady.x, exact.x) < 1e-9
    assert abs(steady.loglik - exact.loglik) < 1e-9 * abs(exact.loglik)
    ref = kf.estimate_input(M, C, K, Fu, acc, z, DT, adaptive=False, gain="steady", backend="numpy")
    assert rel(steady.x, ref.x) < 1e-9 and abs(steady.loglik - ref.loglik) < 1e-9 * abs(ref.loglik)
    # against the exact filter from the default P0: only the start differs (measured: 9.5 % of
    # max |u| at step 0, 1.1e-8 after 0.2 s, 2e-10 after 2 s)
    default = kf.estimate_input(M, C, K, Fu, acc, z, DT, adaptive=False)
    du = np.abs(steady.u - default.u) / np.max(np.abs(default.u))
    assert du[200:].max() < 1e-6 and du[2000:].max() < 1e-8
    filt = kf.estimate_input(M, C, K, Fu, acc, z, DT, adaptive=False, gain="steady", smoother=False)
    assert rel(filt.x, steady.x) > 1e-6  # smoothing changed the estimate


@pytest.mark.parametrize("adaptive", [False, True])
def test_estimate_input_numba_equals_numpy(half_car_response, adaptive):
    (M, C, K, Fu), acc, z, _ = half_car_response
    rng = np.random.default_rng(17)
    acc = acc[:1500] + 0.05 * rng.normal(size=(1500, 4))
    z = z[:1500] + 1e-3 * rng.normal(size=(1500, 4))
    a = kf.estimate_input(M, C, K, Fu, acc, z, DT, adaptive=adaptive, backend="numpy")
    b = kf.estimate_input(M, C, K, Fu, acc, z, DT, adaptive=adaptive, backend="numba")
    assert rel(b.x, a.x) < 1e-9 and rel(b.Q, a.Q) < 1e-9 and rel(b.R, a.R) < 1e-9
    assert abs(b.loglik - a.loglik) < 1e-9 * abs(a.loglik)


def test_estimate_input_other_vehicles():
    """Generic Fu: a quarter car (one input) recovers its input profile."""
    M, C, K, Fu = quarter_car()
    n_steps = 3000
    t = np.arange(n_steps) * DT
    u = 0.01 * np.sin(2 * np.pi * 1.2 * t)[:, None]
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ K, -Mi @ C]])
    B = np.vstack([np.zeros((2, 1)), Mi @ Fu])
    _, _, X = scipy.signal.lsim((A, B, np.eye(4), np.zeros((4, 1))), u, t)
    acc = np.linalg.solve(M, Fu @ u.T - C @ X[:, 2:].T - K @ X[:, :2].T).T
    q = np.r_[np.full(5, 1e-9), 1.0]
    est = kf.estimate_input(M, C, K, Fu, acc, X[:, :2], DT, q, np.full(4, 1e-9))
    assert est.u.shape == (n_steps, 1)
    assert np.max(np.abs(est.u - u)[200:]) < 1e-6 * 0.01
    with pytest.raises(InputError, match="half car"):
        kf.estimate_input(M, C, K, Fu, acc, X[:, :2], DT)


def test_estimate_input_rejects_bad_input(half_car_response):
    (M, C, K, Fu), acc, z, _ = half_car_response
    with pytest.raises(InputError, match="adaptive=False"):
        kf.estimate_input(M, C, K, Fu, acc, z, DT, gain="steady")
    with pytest.raises(InputError, match="gain"):
        kf.estimate_input(M, C, K, Fu, acc, z, DT, gain="fast")
    with pytest.raises(InputError, match="P0"):
        kf.estimate_input(M, C, K, Fu, acc, z, DT, adaptive=False, gain="steady", P0=np.eye(12))
    with pytest.raises(InputError, match="disp"):
        kf.estimate_input(M, C, K, Fu, acc, z[:-1], DT)
    with pytest.raises(InputError, match="q"):
        kf.estimate_input(M, C, K, Fu, acc, z, DT, np.ones(11), R_NOISE_FREE)
    with pytest.raises(InputError, match="r"):
        kf.estimate_input(M, C, K, Fu, acc, z, DT, Q_NOISE_FREE, -R_NOISE_FREE)
    with pytest.raises(InputError, match="backend"):
        kf.estimate_input(M, C, K, Fu, acc, z, DT, backend="cuda")
    with pytest.raises(InputError, match="acc"):
        kf.estimate_input(M, C, K, Fu, acc[:, :3], z, DT)


# --------------------------------------------------------------------------------------------
# Errors and purity
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_filter_errors(backend):
    F, H, Q, R, P0 = oscillator()
    s = np.zeros((5, 3))
    with pytest.raises(InputError, match="Q"):
        kf.kalman_filter(F, H, Q + np.triu(np.ones((4, 4)), 1), R, s, np.zeros(4), P0)
    with pytest.raises(InputError, match="s"):
        kf.kalman_filter(F, H, Q, R, s[:, :2], np.zeros(4), P0)
    with pytest.raises(InputError, match="s"):
        kf.kalman_filter(F, H, Q, R, np.full((5, 3), np.nan), np.zeros(4), P0)
    with pytest.raises(ConvergenceError, match="step 0"):  # S = 0
        kf.kalman_filter(F, H, Q, 0 * R, s, np.zeros(4), 0 * P0, backend=backend)
    res = kf.kalman_filter(F, H, 0 * Q, R, s, np.zeros(4), P0, backend=backend)
    with pytest.raises(ConvergenceError, match="P_pred"):  # singular P_pred in the smoother
        kf.rts_smoother(F, res.x_filt, 0 * res.P_filt, res.x_pred, 0 * res.P_pred, backend=backend)
    with pytest.raises(InputError, match="method"):
        kf.steady_state_gain(F, H, Q, R, method="newton")


def test_core_imports_no_gui_or_cli():
    code = (
        "import sys, vbisi.inverse.kalman; "
        "bad = [m for m in ('matplotlib', 'vbisi.cli.commands', 'vbisi.present.plots') if m in sys.modules]; "
        "sys.exit(1 if bad else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_docstring_examples():
    import doctest

    failures, _ = doctest.testmod(kf, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert failures == 0


@pytest.mark.parametrize("n", [4, 5, 12])
def test_steady_closed_loop_equals_plain_loop(n):
    """The compiled closed-loop filter/smoother (stack work vectors for n = 4, 12; the general
    kernel for n = 5) gives the predict / update / RTS loop's states and innovations."""
    rng = np.random.default_rng(n)
    m = max(1, n - 2)
    F = scipy.linalg.expm(DT * 50.0 * (rng.standard_normal((n, n)) - 2.0 * np.eye(n)))
    H = rng.standard_normal((m, n))
    Q = np.diag(rng.uniform(0.1, 1.0, n)) * 1e-3
    R = np.diag(rng.uniform(0.1, 1.0, m)) * 1e-2
    s = rng.standard_normal((700, m))
    x0 = rng.standard_normal(n)
    G, P = kf.steady_state_gain(F, H, Q, R)
    L = np.eye(n) - G @ H
    J = np.linalg.solve(P, F @ (L @ P @ L.T + G @ R @ G.T)).T
    for smooth in (True, False):
        got = kf._steady_closed_loop(F, H, G, J, s, x0, smooth)
        ref = kf._steady_numpy(F, H, G, J, s, x0, smooth)
        for a, b in zip(got, ref, strict=True):
            assert a.shape == b.shape
            if b.size:
                assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()


@pytest.mark.parametrize("smoother", [True, False])
def test_steady_input_equals_estimate_input(half_car_response, smoother):
    """SteadyInput (the objective's hot path) is estimate_input(gain="steady") for any vehicle."""
    (M, C, K, Fu), acc, z, _ = half_car_response
    rng = np.random.default_rng(21)
    acc = acc + 0.05 * rng.normal(size=acc.shape)
    z = z + 1e-3 * rng.normal(size=z.shape)
    steady = kf.SteadyInput(acc, z, DT, kf.TABLE3_Q, kf.TABLE3_R, tyre_rows=[2, 3], smoother=smoother)
    for scale in (1.0, 1.3):  # the same record, another vehicle
        Ks = K * scale
        ref = kf.estimate_input(
            M, C, Ks, Fu * scale, acc, z, DT, adaptive=False, gain="steady", smoother=smoother
        )
        got = steady(M, C, Ks, Fu * scale)
        assert got.shape == ref.u.shape
        assert np.abs(got - ref.u).max() <= 1e-12 * np.abs(ref.u).max()
    with pytest.raises(InputError, match="r"):
        kf.SteadyInput(acc, z, DT, kf.TABLE3_Q, -kf.TABLE3_R, tyre_rows=[2, 3])
    with pytest.raises(InputError):
        kf.SteadyInput(acc, z[:, :3], DT, kf.TABLE3_Q, kf.TABLE3_R, tyre_rows=[2, 3])
