"""The compiled residual (vbisi.inverse.compiled) against the plain objective (vbisi.inverse.objective)
and SciPy.

Tolerances. The two paths differ only in rounding: the modes are the same bits (the same
LAPACK routine on the same matrices), the filter is scipy's arithmetic, and the remaining
differences are the order of a few sums (BLAS, einsum and sparse products in the plain path).
Away from the truth the residual agrees to 1e-9 of its own magnitude (in practice ~1e-11). At the
noise-free truth the residual is ~1e-5 of its two cancelling parts (vehicle part and bridge
part), i.e. at the rounding floor of the plain path itself (reordering one dot product there
changes the plain residual by ~2e-8 of its size), so there the tolerance is 1e-9 of the parts.
"""

from __future__ import annotations

import dataclasses

import numba
import numpy as np
import pytest
import scipy.optimize
import scipy.signal
from scipy.optimize._numdiff import approx_derivative

from vbisi.app.workflows import simulate_scenario
from vbisi.errors import InputError
from vbisi.experiments.validate import paper_scenario
from vbisi.inverse.compiled import FastResidual, _element_patterns, _modes, _section_dc_gains, _sosfiltfilt
from vbisi.inverse.objective import Measurement, Objective
from vbisi.model.bridge import element_matrices, modal_basis
from vbisi.model.params import Known, pack, unpack

RTOL = 1e-9
FILTERS = {
    "method-defaults": (2.0, 3.0),  # vbisi.io.config.METHOD_DEFAULTS
    "highpass-only": (2.0, None),
    "none": (None, None),
}


def _case(noise: bool, n_elements: int | None = None):
    sc = paper_scenario(noise)
    if n_elements is not None:
        sc = dataclasses.replace(
            sc, beam=dataclasses.replace(sc.beam, n_elements=n_elements, EI=sc.beam.EI[0])
        )
    crossing = simulate_scenario(sc)
    res = crossing.result
    meas = Measurement(res.t, res.x_axles, crossing.acc)
    return meas, Known.from_truth(sc.vehicle, sc.beam), pack(sc.vehicle, sc.beam)


@pytest.fixture(scope="module")
def clean():
    return _case(False)


@pytest.fixture(scope="module")
def noisy():
    return _case(True)


@pytest.fixture(scope="module")
def clean20():
    return _case(False, 20)


def _thetas(truth: np.ndarray, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [
        truth * 1.01,
        truth * rng.uniform(0.8, 1.2, truth.size),
        truth * rng.uniform(0.95, 1.05, truth.size),
    ]


def _assert_close(fast: FastResidual, obj: Objective, theta: np.ndarray, parts_scale: bool = False):
    ref = obj.residual(theta)
    got = fast.residual(theta)
    scale = np.abs(ref).max()
    if parts_scale:
        scale = max(scale, np.abs(fast.bridge_part(theta)).max())
    err = np.abs(got - ref).max()
    assert err <= RTOL * scale, f"max |fast - plain| = {err:.3g}, {err / scale:.3g} of {scale:.3g}"


@pytest.mark.parametrize("name", FILTERS)
@pytest.mark.parametrize("case", ["clean", "noisy"])
def test_equals_objective_paper_case(name, case, request):
    meas, known, truth = request.getfixturevalue(case)
    hp, lp = FILTERS[name]
    obj = Objective(meas, known, highpass_hz=hp, lowpass_per_m=lp, backend="numpy")
    fast = FastResidual(obj)
    for theta in _thetas(truth):
        _assert_close(fast, obj, theta)
    # At the truth: noisy, the residual is the propagated noise; noise-free, the rounding floor.
    _assert_close(fast, obj, truth, parts_scale=case == "clean")


def test_equals_objective_objective_defaults(clean):
    """The objective's own defaults (0.1 Hz high-pass, no low-pass): a near-unit-circle filter."""
    meas, known, truth = clean
    obj = Objective(meas, known, backend="numpy")
    fast = FastResidual(obj)
    for theta in [truth, *_thetas(truth, 1)]:
        _assert_close(fast, obj, theta, parts_scale=True)


@pytest.mark.parametrize("name", ["method-defaults", "none"])
def test_equals_objective_20_elements(name, clean20):
    meas, known, truth = clean20
    hp, lp = FILTERS[name]
    obj = Objective(meas, known, highpass_hz=hp, lowpass_per_m=lp, backend="numpy")
    fast = FastResidual(obj)
    for theta in _thetas(truth, 2):
        _assert_close(fast, obj, theta)


def test_detrend_degrees_and_inertia(clean):
    """Other detrend degrees (none, 0, 3) and a pitch inertia other than ms d1 d2."""
    meas, known, truth = clean
    known = dataclasses.replace(known, inertia_factor=1.3)
    for degree in (None, 0, 3):
        obj = Objective(
            meas, known, highpass_hz=2.0, lowpass_per_m=3.0, detrend_degree=degree, backend="numpy"
        )
        _assert_close(FastResidual(obj), obj, truth * 1.02)


def test_infeasible_theta_is_inf(clean):
    meas, known, truth = clean
    obj = Objective(meas, known, highpass_hz=2.0, lowpass_per_m=3.0, backend="numpy")
    fast = FastResidual(obj)
    bad = []
    for j, value in ((1, -1.0), (0, known.D), (5, known.M), (12, 0.0), (9, 0.0), (3, np.nan), (7, np.inf)):
        theta = truth.copy()
        theta[j] = value
        bad.append(theta)
    for theta in bad:
        assert np.all(np.isinf(obj.residual(theta)))
        assert np.all(np.isinf(fast.residual(theta)))
        assert fast(theta) == np.inf
    batch = np.vstack([truth, *bad, truth * 1.01])
    out = fast.residuals(batch)
    assert np.all(np.isinf(out[1:-1]))
    assert np.array_equal(out[0], fast.residual(truth))
    assert np.array_equal(out[-1], fast.residual(truth * 1.01))


def test_bad_input(clean):
    meas, known, truth = clean
    with pytest.raises(InputError, match="direct"):
        FastResidual(Objective(meas, known, input="kalman", backend="numpy"))
    fast = FastResidual(Objective(meas, known, backend="numpy"))
    with pytest.raises(InputError, match="theta"):
        fast.residual(truth[:-1])
    with pytest.raises(InputError, match="theta"):
        fast.residuals(truth)


@pytest.mark.parametrize("threads", [1, 2])
def test_parallel_equals_serial(threads, clean):
    meas, known, truth = clean
    fast = FastResidual(Objective(meas, known, highpass_hz=2.0, lowpass_per_m=3.0, backend="numpy"))
    rng = np.random.default_rng(3)
    distinct = truth * rng.uniform(0.8, 1.2, (5, truth.size))
    # Rows that differ only in parameters the bridge does not see share one bridge part.
    shared = np.repeat(truth[None, :], 4, axis=0)
    shared[1:, [1, 3, 7]] *= np.array([1.1, 0.9, 1.05])
    before = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        for batch in (distinct, shared, np.vstack([distinct, shared])):
            out = fast.residuals(batch)
            assert out.shape == (batch.shape[0], fast.size)
            for row, theta in zip(out, batch, strict=True):
                assert np.array_equal(row, fast.residual(theta))
    finally:
        numba.set_num_threads(before)
    assert fast.nfev > 0


def test_rows_sharing_the_beam_reuse_its_modes(clean):
    """Rows that share rhoA and EI (the d1, mu, alpha, beta columns of a Jacobian) reuse the
    previous row's eigenproblem; every row is still its own residual, bit for bit, and the
    plain objective's to rounding (interleaved with rows that change the beam)."""
    meas, known, truth = clean
    obj = Objective(meas, known, highpass_hz=2.0, lowpass_per_m=3.0, backend="numpy")
    fast = FastResidual(obj)
    rows = [truth]
    for j, f in ((0, 1.02), (5, 0.97), (6, 1.04), (10, 1.3), (11, 0.8), (12, 1.05), (10, 0.9), (9, 1.01)):
        t = rows[-1].copy()
        t[j] *= f
        rows.append(t)  # alpha after an EI change: shares the new beam's modes
    batch = np.vstack(rows)
    out = fast.residuals(batch, workers=1)
    for row, theta in zip(out, batch, strict=True):
        assert np.array_equal(row, FastResidual(obj).residual(theta))
        ref = obj.residual(theta)
        # (the truth's residual is at the rounding floor of its two parts: their scale)
        scale = max(np.abs(ref).max(), np.abs(fast.bridge_part(theta)).max())
        assert np.abs(row - ref).max() <= RTOL * scale


def test_jacobian_base_row_reuses_the_last_residual(clean):
    """A batch whose first row is the last residual's theta takes that bridge part: the same
    bits as a fresh object's batch; a moved copy (other axle positions) does not take it."""
    meas, known, truth = clean
    obj = Objective(meas, known, highpass_hz=2.0, lowpass_per_m=3.0, backend="numpy")
    theta = truth * 1.02
    batch = np.vstack([theta, theta * np.r_[1.01, np.ones(truth.size - 1)], theta * 0.99])
    fresh = FastResidual(obj).residuals(batch, workers=1)
    fast = FastResidual(obj)
    fast.residual(theta)
    assert fast._last is not None
    assert np.array_equal(fast.residuals(batch, workers=1), fresh)
    moved = fast.with_bridge_positions(meas.x + 0.3)
    ref = obj.with_offset(0.3)
    got = moved.residuals(batch, workers=1)
    for row, t in zip(got, batch, strict=True):
        r = ref.residual(t)
        assert np.abs(row - r).max() <= RTOL * np.abs(r).max()
    fast.residual(np.r_[-1.0, theta[1:]])  # infeasible: nothing kept
    assert fast._last is None


def test_jacobian_equals_differences_of_objective(clean):
    meas, known, truth = clean
    obj = Objective(meas, known, highpass_hz=2.0, lowpass_per_m=3.0, backend="numpy")
    fast = FastResidual(obj)
    theta = truth * np.random.default_rng(4).uniform(0.9, 1.1, truth.size)
    h = 1e-5
    J = fast.jacobian(theta, h)
    r0 = obj.residual(theta)
    cols = []
    for j in range(theta.size):
        t = theta.copy()
        t[j] = theta[j] * np.exp(h)
        cols.append((obj.residual(t) - r0) / h)
    J_ref = np.column_stack(cols)
    # A residual difference of d (~1e-11 |r|) moves a column by d / h.
    assert np.abs(J - J_ref).max() <= 1e-9 * np.abs(r0).max() / h + 1e-9 * np.abs(J_ref).max()


def test_least_squares_jac_equals_scipy_difference(clean):
    """The jac= callable reproduces least_squares' own 2-point Jacobian, steps and bounds included."""
    meas, known, truth = clean
    obj = Objective(meas, known, highpass_hz=2.0, lowpass_per_m=3.0, backend="numpy")
    fast = FastResidual(obj)
    prior = truth * 1.1
    lo = np.full(truth.size, -np.log(1e3))
    hi = np.full(truth.size, np.log(1e3))
    p = np.log(truth / prior)
    p[4] = 0.0  # scipy's fallback step where rel_step * |p| is zero
    hi[6] = p[6] + 1e-7  # a step that must turn back at the bound
    jac = fast.least_squares_jac(prior, (lo, hi), 1e-5)
    J = jac(p)
    J_ref = approx_derivative(
        lambda q: obj.residual(prior * np.exp(q)), p, method="2-point", rel_step=1e-5, bounds=(lo, hi)
    )
    r0 = obj.residual(prior * np.exp(p))
    step = np.abs(np.diff(np.vstack([p, p + 1e-5 * np.abs(p)]), axis=0)).min()
    assert J.shape == J_ref.shape == (fast.size, truth.size)
    tol = 1e-9 * np.abs(r0).max() / max(step, 1.5e-8) + 1e-9 * np.abs(J_ref).max()
    assert np.abs(J - J_ref).max() <= tol


def test_least_squares_with_jac_follows_the_plain_path(clean):
    """least_squares with jac= takes the very steps it takes with its own 2-point differences."""
    meas, known, truth = clean
    obj = Objective(meas, known, highpass_hz=2.0, lowpass_per_m=3.0, backend="numpy")
    fast = FastResidual(obj)
    prior = truth * 1.05
    p0 = np.log(np.random.default_rng(7).uniform(0.9, 1.1, truth.size))
    lo, hi = np.full(truth.size, -5.0), np.full(truth.size, 5.0)

    def run(fun, jac, max_nfev):
        return scipy.optimize.least_squares(
            fun, p0, jac=jac, bounds=(lo, hi), method="trf", x_scale=1.0, diff_step=1e-5,
            max_nfev=max_nfev, ftol=1e-15, xtol=1e-15, gtol=1e-15,
        )  # fmt: skip

    def fun(p):
        return fast.residual(prior * np.exp(p))

    own = run(fun, "2-point", 6)
    quick = run(fun, fast.least_squares_jac(prior, (lo, hi), 1e-5), 6)
    assert quick.nfev == own.nfev
    assert np.array_equal(quick.x, own.x)
    assert np.array_equal(quick.jac, own.jac)
    # identify's MAP form: scaled data rows (a non-finite residual replaced) and prior rows.
    scale, big, w = 1e4, 1e3, 0.12

    def fun_map(p):
        res = fast.residual(prior * np.exp(p))
        if not np.all(np.isfinite(res)):
            res = np.full(res.size, big / scale)
        return np.concatenate([res * scale, p / w])

    jac_map = fast.least_squares_jac(
        prior, (lo, hi), 1e-5, scale=scale, fill=big / scale, extra=lambda p: p / w
    )
    own = run(fun_map, "2-point", 6)
    quick = run(fun_map, jac_map, 6)
    assert np.array_equal(quick.x, own.x)
    assert np.array_equal(quick.jac, own.jac)
    # The plain objective: the same minimum. (Not the same steps: a forward difference over a
    # relative step ~1e-6 turns the paths' 1e-11 rounding differences into ~1e-5 of a Jacobian
    # with condition number ~5e4.)
    plain = run(lambda p: obj.residual(prior * np.exp(p)), "2-point", 25)
    quick = run(fun, fast.least_squares_jac(prior, (lo, hi), 1e-5), 25)
    start = 0.5 * np.sum(fun(p0) ** 2)
    assert plain.cost < 1e-7 * start and quick.cost < 1e-7 * start
    np.testing.assert_allclose(np.exp(quick.x) * prior / truth, 1.0, atol=2e-3)
    np.testing.assert_allclose(np.exp(plain.x) * prior / truth, 1.0, atol=2e-3)


def test_modes_are_scipys_bits(clean20):
    meas, known, truth = clean20
    theta = truth * np.random.default_rng(5).uniform(0.9, 1.1, truth.size)
    ne = known.n_elements
    fast = FastResidual(Objective(meas, known, backend="numpy"))
    c = fast._consts
    w2, cm, phi, info = _modes(theta, ne, c[6], c[7], c[8], c[9], c[10], c[11], c[31])
    ref = modal_basis(unpack(theta, known)[1])
    assert info == 0
    n = 2 * ne
    assert np.array_equal(w2[:n], ref.w2)
    assert np.array_equal(cm[:n], ref.cm)
    assert np.array_equal(phi[:n, :n], ref.Phi)
    assert not np.any(w2[n:]) and not np.any(phi[:, n:]) and not np.any(phi[n])


def test_element_patterns_match_bridge():
    for length in (30.0 / 7, 0.37, 12.5):
        ke_pat, me_pat = _element_patterns(length)
        for EI, rhoA in ((5.5e10, 1.8e4), (1.0, 3.0)):
            ke, me = element_matrices(length, EI, rhoA)
            assert np.array_equal(ke, (EI / length**3) * ke_pat)
            assert np.array_equal(me, (rhoA * length / 420.0) * me_pat)


@pytest.mark.parametrize("band", [(0.25, 3.0), (0.25, None), (None, 3.0)])
@pytest.mark.parametrize("offset", [0.0, 40.0])
def test_sosfiltfilt_is_scipys(band, offset):
    """Direct form I with steady-state starts is scipy's sosfiltfilt to rounding."""
    from vbisi.inverse.signals import ResidualFilter

    filt = ResidualFilter(step=0.0081, detrend_degree=None, highpass_per_m=band[0], lowpass_per_m=band[1])
    sos = filt.sos
    # A large offset and a trend make the steady-state initial conditions matter.
    x = np.random.default_rng(6).standard_normal(777) + offset * (1.0 + np.linspace(0.0, 1.0, 777))
    ntaps = 2 * sos.shape[0] + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum())
    out = np.empty_like(x)
    _sosfiltfilt(sos, _section_dc_gains(sos), 3 * ntaps, x, out)
    ref = scipy.signal.sosfiltfilt(sos, x)
    assert np.abs(out - ref).max() <= 1e-12 * np.abs(x).max()
    assert np.abs(filt(x) - ref).max() == 0.0  # the plain path is scipy's


@pytest.mark.parametrize("order", [1, 3, 5])
def test_direct_form_one_any_sections(order):
    """Odd orders (a first-order section) and more than two sections (the general loop)."""
    sos = scipy.signal.butter(order, [0.02, 0.3], btype="bandpass", output="sos")
    x = np.random.default_rng(order).standard_normal(900) + 3.0
    ntaps = 2 * sos.shape[0] + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum())
    out = np.empty_like(x)
    _sosfiltfilt(sos, _section_dc_gains(sos), 3 * ntaps, x, out)
    ref = scipy.signal.sosfiltfilt(sos, x)
    assert np.abs(out - ref).max() <= 1e-11 * np.abs(x).max()
    hp = scipy.signal.butter(3, 0.1, btype="highpass", output="sos")  # 2 sections, one first-order
    _sosfiltfilt(hp, _section_dc_gains(hp), 3 * (2 * 2 + 1 - 1), x, out)
    assert np.abs(out - scipy.signal.sosfiltfilt(hp, x)).max() <= 1e-12 * np.abs(x).max()


def test_parts_give_the_kalman_objective(clean):
    """input_part(u) - bridge_part(theta) is the residual of any input estimate u."""
    meas, known, truth = clean
    kal = Objective(meas, known, input="kalman", highpass_hz=2.0, lowpass_per_m=3.0, backend="numpy")
    fast = FastResidual(Objective(meas, known, highpass_hz=2.0, lowpass_per_m=3.0, backend="numpy"))
    theta = truth * 1.02
    got = fast.input_part(kal.input_profile(theta)) - fast.bridge_part(theta)
    ref = kal.residual(theta)
    assert np.abs(got - ref).max() <= RTOL * np.abs(ref).max()
    with pytest.raises(InputError, match="shape"):
        fast.input_part(np.zeros((3, 2)))


@pytest.mark.parametrize("bridge", ["exact", "newmark"])
def test_equals_independent_reference(clean, bridge):
    """The slow per-step reference (full FE matrices, no modes) with the same interpolation.

    ``exact``: the reference steps the whole FE system by its matrix exponential (no modes);
    ``newmark``: by a Newmark step on the assembled matrices. Both ~4e-12 apart observed.
    """
    from vbisi.inverse.reference import ReferenceObjective

    meas, known, truth = clean
    obj = Objective(
        meas, known, highpass_hz=2.0, lowpass_per_m=3.0, backend="numpy", bridge_integration=bridge
    )
    fast = FastResidual(obj)
    ref = ReferenceObjective(meas, known, 2.0, 3.0, interpolation="lagrange6", bridge=bridge)
    theta = truth * np.random.default_rng(8).uniform(0.9, 1.1, truth.size)
    expected = ref.residual(theta)
    assert np.abs(fast.residual(theta) - expected).max() <= 1e-8 * np.abs(expected).max()
    assert np.abs(obj.residual(theta) - expected).max() <= 1e-8 * np.abs(expected).max()
    bad = truth.copy()
    bad[0] = known.D
    assert np.all(np.isinf(ref.residual(bad)))


def test_bench_parser():
    from vbisi.cli.commands import bench_parser

    args = bench_parser().parse_args(["--quick", "--repeats", "3"])
    assert args.quick and args.repeats == 3 and not args.cold
