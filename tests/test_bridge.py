"""Hermite beam FE (vbisi.model.bridge) against closed forms of the Euler-Bernoulli beam.

Independent truth only: the simply supported beam's natural frequencies and mode shapes, the
static deflection under a point load, rigid-body invariants of the element matrices, the shape
functions' exactness for linear fields, and Rayleigh damping's modal form. Nothing here is
compared with numbers vbisi produced earlier.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vbisi.model.bridge import (
    beam_matrices,
    element_matrices,
    modal_basis,
    natural_frequencies,
    shape_matrix,
    shape_values,
)
from vbisi.model.params import Beam

L = 30.0  # m
EI = 5.5e10  # N m^2
RHOA = 1.8e4  # kg/m


def closed_form_frequencies(n_modes: int, length=L, ei=EI, rhoa=RHOA) -> np.ndarray:
    """f_n = (n pi / L)^2 sqrt(EI / rhoA) / 2 pi, Hz (uniform simply supported beam)."""
    n = np.arange(1, n_modes + 1)
    return (n * np.pi / length) ** 2 * np.sqrt(ei / rhoa) / (2 * np.pi)


# ---------------------------------------------------------------------------------------------
# natural frequencies
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n_elements", [7, 40])
def test_frequencies_match_closed_form_with_hermite_h4_error(n_elements):
    """Modes 1-3 vs (n pi/L)^2 sqrt(EI/rhoA)/2pi.

    Cubic Hermite elements with a consistent mass matrix overestimate the frequency (Rayleigh-Ritz
    upper bound) by a relative error whose leading term is (k h)^4 / 1440, k = n pi / L, h the
    element length (the eigenvalue error is (k h)^4 / 720). Observed (L = 30 m):
    7 elements: 2.8e-5, 4.4e-4, 2.2e-3; 40 elements: 2.7e-8, 4.2e-7, 2.1e-6. The test asserts
    the sign and that the error lies within 10 % of the leading term, which a wrong element
    matrix (lumped mass, a factor in K) or a wrong assembly would miss by orders of magnitude.
    """
    f = natural_frequencies(Beam(L, n_elements, EI, RHOA), 3)
    exact = closed_form_frequencies(3)
    rel = f / exact - 1.0
    k_h = np.arange(1, 4) * np.pi / n_elements
    leading = k_h**4 / 1440.0
    assert np.all(rel > 0), rel  # Rayleigh-Ritz: consistent-mass FE frequencies are upper bounds
    np.testing.assert_allclose(rel, leading, rtol=0.10)
    if n_elements == 40:
        assert np.max(np.abs(rel)) < 3e-6


def test_frequency_error_converges_as_h4():
    """Halving the element length divides the frequency error by 2^4 = 16 (+- 5 %)."""
    exact = closed_form_frequencies(2)
    err = [natural_frequencies(Beam(L, ne, EI, RHOA), 2) / exact - 1 for ne in (8, 16, 32)]
    for coarse, fine in itertools.pairwise(err):
        np.testing.assert_allclose(coarse / fine, 16.0, rtol=0.05)


def test_all_modes_count_and_order():
    """2 Ne modes (free DOFs), ascending, positive."""
    f = natural_frequencies(Beam(L, 7, EI, RHOA))
    assert f.shape == (14,)
    assert np.all(np.diff(f) > 0) and f[0] > 0


# ---------------------------------------------------------------------------------------------
# static deflection
# ---------------------------------------------------------------------------------------------


def _static(beam: Beam, x_load: float, P: float) -> np.ndarray:
    """Free-DOF deflection under a point load P at x_load: K y = N(x_load)^T P."""
    mats = beam_matrices(beam)
    return np.linalg.solve(mats.K, shape_matrix(np.array([x_load]), beam.length, beam.n_elements)[0] * P)


def _closed_form_deflection(x, a, P, length=L, ei=EI):
    """Point load P (up positive) at distance a from the left support: y(x), Roark / Gere.

    For x <= a: y = P b x (L^2 - b^2 - x^2) / (6 L EI), b = L - a; mirror for x > a.
    """
    x = np.asarray(x, dtype=float)
    b = length - a
    left = P * b * x * (length**2 - b**2 - x**2) / (6 * length * ei)
    xr = length - x
    right = P * a * xr * (length**2 - a**2 - xr**2) / (6 * length * ei)
    return np.where(x <= a, left, right)


@pytest.mark.parametrize("n_elements", [8, 40])
def test_midspan_point_load_gives_PL3_over_48EI(n_elements):
    """A load P at the mid-span node deflects it by P L^3 / 48 EI (downward load, negative).

    Hermite cubics contain the exact solution (piecewise cubic between loads), so with the
    load on a node the FE deflection is exact to round-off everywhere.
    """
    beam = Beam(L, n_elements, EI, RHOA)
    P = -1.0e5  # N, downward
    y = _static(beam, L / 2, P)
    y_mid = shape_matrix(np.array([L / 2]), L, n_elements)[0] @ y
    exact = P * L**3 / (48 * EI)
    assert y_mid == pytest.approx(exact, rel=1e-10)
    x = np.linspace(0, L, 121)
    np.testing.assert_allclose(
        shape_matrix(x, L, n_elements) @ y, _closed_form_deflection(x, L / 2, P), atol=1e-10 * abs(exact)
    )


def test_off_centre_nodal_load_matches_closed_form_everywhere():
    """Load at node 2 of 7 (x = 2L/7): y(x) = P b x (L^2 - b^2 - x^2)/(6 L EI), exact in FE."""
    beam = Beam(L, 7, EI, RHOA)
    a, P = 2 * L / 7, -2.0e5
    y = _static(beam, a, P)
    x = np.linspace(0, L, 211)
    expected = _closed_form_deflection(x, a, P)
    np.testing.assert_allclose(shape_matrix(x, L, 7) @ y, expected, atol=1e-10 * np.max(np.abs(expected)))
    # the rotation at the left support, dy/dx(0) = P a b (L + b) / (6 L EI), is DOF 0
    b = L - a
    assert y[0] == pytest.approx(P * a * b * (L + b) / (6 * L * EI), rel=1e-10)


def test_load_inside_element_is_exact_at_nodes():
    """Load between nodes (x = 0.37 L, 7 elements): the nodal deflections are still exact.

    The consistent load N(x)^T P makes the FE solution the exact one at the nodes (the beam's
    Green's function is cubic on each element); inside the loaded element it is not exact.
    """
    beam = Beam(L, 7, EI, RHOA)
    a, P = 0.37 * L, -1.0e5
    y = _static(beam, a, P)
    nodes = np.arange(1, 7) * L / 7
    expected = _closed_form_deflection(nodes, a, P)
    np.testing.assert_allclose(y[1:-1:2], expected, rtol=1e-10)


def test_varying_EI_static_deflection_by_virtual_work():
    """Element-wise EI: mid-span deflection under a mid-span load vs the unit-load method.

    delta = integral of M(x)^2 / (P EI(x)) dx with M(x) = P x / 2 for x <= L/2 (symmetric), done
    in closed form per element: for a stiffer middle half the exact value is known.
    """
    ne = 8
    ei = np.full(ne, EI)
    ei[2:6] *= 2.0  # the middle half twice as stiff
    beam = Beam(L, ne, tuple(ei), RHOA)
    P = -1.0e5
    y = _static(beam, L / 2, P)
    y_mid = shape_matrix(np.array([L / 2]), L, ne)[0] @ y
    # delta = 2 * int_0^{L/2} (x/2)^2 P / EI(x) dx; EI on [0, L/4] and 2 EI on [L/4, L/2]
    q = L / 4
    integral = (q**3 / 3) / EI + ((2 * q) ** 3 / 3 - q**3 / 3) / (2 * EI)
    exact = 2 * P * integral / 4
    assert y_mid == pytest.approx(exact, rel=1e-10)


# ---------------------------------------------------------------------------------------------
# mass and stiffness invariants
# ---------------------------------------------------------------------------------------------


def _free_free(ne: int, length: float = L, ei: float = EI, rhoa: float = RHOA):
    l = length / ne
    n = 2 * (ne + 1)
    M, K = np.zeros((n, n)), np.zeros((n, n))
    for e in range(ne):
        ke, me = element_matrices(l, ei, rhoa)
        M[2 * e : 2 * e + 4, 2 * e : 2 * e + 4] += me
        K[2 * e : 2 * e + 4, 2 * e : 2 * e + 4] += ke
    x = np.linspace(0, length, ne + 1)
    translation = np.zeros(n)
    translation[0::2] = 1.0
    rotation = np.zeros(n)  # y = x - L/2, theta = 1
    rotation[0::2] = x - length / 2
    rotation[1::2] = 1.0
    return M, K, translation, rotation


def test_free_free_mass_is_total_mass_and_rigid_modes_are_stress_free():
    """rigid translation r: r^T M r = rhoA L; rigid rotation about the centre: rhoA L^3 / 12.

    K r = 0 for both rigid-body fields (no strain energy).
    """
    M, K, tr, rot = _free_free(7)
    assert tr @ M @ tr == pytest.approx(RHOA * L, rel=1e-13)
    assert rot @ M @ rot == pytest.approx(RHOA * L**3 / 12, rel=1e-12)
    assert tr @ M @ rot == pytest.approx(0.0, abs=1e-9 * RHOA * L**2)
    scale = np.max(np.abs(K))
    np.testing.assert_allclose(K @ tr, 0.0, atol=1e-12 * scale)
    np.testing.assert_allclose(K @ rot, 0.0, atol=1e-12 * scale * L)


def test_integral_of_shape_functions_is_the_element_load_of_a_uniform_mass():
    """int rhoA N dx over one element = rhoA [l/2, l^2/12, l/2, -l^2/12] (closed form).

    Gauss-Legendre quadrature (exact for cubics) of the shape values from shape_values.
    """
    ne = 5
    l = L / ne
    e = 2
    g, w = np.polynomial.legendre.leggauss(4)
    x = e * l + (g + 1) * l / 2
    _, N, _ = shape_values(x, L, ne)
    integral = RHOA * (w[:, None] * N).sum(axis=0) * l / 2
    np.testing.assert_allclose(integral, RHOA * np.array([l / 2, l**2 / 12, l / 2, -(l**2) / 12]), rtol=1e-13)
    # summed over the span (supports included) the translational parts give the total mass
    x_all = (np.arange(ne)[:, None] * l + (g[None, :] + 1) * l / 2).ravel()
    _, N_all, _ = shape_values(x_all, L, ne)
    total = RHOA * (np.tile(w, ne)[:, None] * N_all[:, [0, 2]]).sum() * l / 2
    assert total == pytest.approx(RHOA * L, rel=1e-13)


def test_assembled_matrices_symmetric_positive_definite():
    mats = beam_matrices(Beam(L, 7, EI, RHOA, alpha=0.7, beta=0.005))
    for A in (mats.M, mats.K, mats.C):
        np.testing.assert_allclose(A, A.T, rtol=0, atol=1e-12 * np.max(np.abs(A)))
        assert np.all(np.linalg.eigvalsh(A) > 0)
    assert mats.M.shape == (14, 14)
    assert mats.element_length == pytest.approx(L / 7)


def test_element_stiffness_and_mass_from_shape_function_integrals():
    """ke = int EI N'' N''^T dx and me = int rhoA N N^T dx (Eqs. 17-18 with rhoA, EI inside).

    Quadrature of the shape values of shape_values (N) and of the closed-form second derivatives
    of the Hermite cubics, written here.
    """
    ne = 4
    l = L / ne
    g, w = np.polynomial.legendre.leggauss(6)
    xi = (g + 1) / 2
    x = l + xi * l  # element 1
    _, N, _ = shape_values(x, L, ne)
    d2N = np.stack(
        [(-6 + 12 * xi) / l**2, (-4 + 6 * xi) / l, (6 - 12 * xi) / l**2, (6 * xi - 2) / l], axis=-1
    )
    me = RHOA * np.einsum("q,qi,qj->ij", w, N, N) * l / 2
    ke = EI * np.einsum("q,qi,qj->ij", w, d2N, d2N) * l / 2
    ke_ref, me_ref = element_matrices(l, EI, RHOA)
    np.testing.assert_allclose(me, me_ref, rtol=1e-12, atol=1e-12 * np.max(me_ref))
    np.testing.assert_allclose(ke, ke_ref, rtol=1e-12, atol=1e-12 * np.max(ke_ref))


# ---------------------------------------------------------------------------------------------
# damping and mode shapes
# ---------------------------------------------------------------------------------------------


def test_rayleigh_modal_damping_is_alpha_plus_beta_w2():
    """Phi^T C Phi = diag(alpha + beta w^2), Phi^T M Phi = I, Phi^T K Phi = diag(w^2)."""
    beam = Beam(L, 7, EI, RHOA, alpha=0.7024, beta=0.0052)
    mats = beam_matrices(beam)
    modes = modal_basis(beam)
    Phi = modes.Phi
    n = Phi.shape[1]
    np.testing.assert_allclose(Phi.T @ mats.M @ Phi, np.eye(n), atol=1e-10)
    w2 = np.diag(Phi.T @ mats.K @ Phi)
    np.testing.assert_allclose(Phi.T @ mats.K @ Phi, np.diag(w2), atol=1e-9 * w2.max())
    cm = beam.alpha + beam.beta * w2
    np.testing.assert_allclose(Phi.T @ mats.C @ Phi, np.diag(cm), atol=1e-9 * cm.max())
    np.testing.assert_allclose(modes.cm, cm, rtol=1e-10)
    np.testing.assert_allclose(modes.w2, w2, rtol=1e-10)
    np.testing.assert_allclose(modes.damping_ratios, cm / (2 * np.sqrt(w2)), rtol=1e-12)
    np.testing.assert_allclose(mats.C, 0.7024 * mats.M + 0.0052 * mats.K, rtol=1e-14)


@pytest.mark.parametrize("n_elements", [7, 40])
def test_mode_shapes_are_mass_normalised_sines(n_elements):
    """Mode n ~ +-sqrt(2/(rhoA L)) sin(n pi x / L) (continuous mass normalisation).

    The FE mode-shape error is O(h^4) like the eigenvalue's; observed max error / amplitude is
    (k h)^4 / 720 to within a few per cent (40 elements: 5.3e-8, 8.5e-7, 4.3e-6 for modes
    1-3; 7 elements: 5.5e-5, 8.6e-4, 4.2e-3). Asserted: below twice that leading term.
    """
    modes = modal_basis(Beam(L, n_elements, EI, RHOA))
    x = np.linspace(0, L, 301)
    phi = modes.at(x)
    amp = np.sqrt(2 / (RHOA * L))
    for n in range(1, 4):
        exact = amp * np.sin(n * np.pi * x / L)
        sign = np.sign(phi[:, n - 1] @ exact)
        err = np.max(np.abs(sign * phi[:, n - 1] - exact)) / amp
        bound = 2 * (n * np.pi / n_elements) ** 4 / 720
        assert err < bound, (n, err, bound)
    # the frequencies attribute of the basis agrees with the closed form too
    rtol = 2 * (3 * np.pi / n_elements) ** 4 / 1440
    np.testing.assert_allclose(modes.frequencies_hz[:3], closed_form_frequencies(3), rtol=rtol)


def test_mode_shape_derivatives_are_cosines():
    modes = modal_basis(Beam(L, 40, EI, RHOA))
    x = np.linspace(0.1, L - 0.1, 97)
    phi, dphi = modes.at(x, derivative=True)
    amp = np.sqrt(2 / (RHOA * L))
    k = np.pi / L
    s = np.sign(phi[:, 0] @ np.sin(k * x))
    np.testing.assert_allclose(s * dphi[:, 0], amp * k * np.cos(k * x), atol=1e-5 * amp * k)


# ---------------------------------------------------------------------------------------------
# shape functions
# ---------------------------------------------------------------------------------------------


def test_shape_functions_interpolate_linear_fields_exactly():
    """y(x) = a + b x on an unconstrained element: nodal y = a + b x_j, theta = b -> N . dofs.

    Hermite cubics reproduce every cubic; a linear (rigid-body) field is the check that the
    rotational shape functions carry the factor l and the right sign.
    """
    ne = 6
    l = L / ne
    a, b = 0.3, -0.07
    rng = np.random.default_rng(7)
    x = rng.uniform(0, L, 200)
    _, N, dN = shape_values(x, L, ne)
    e = np.clip(np.floor(x / l), 0, ne - 1)
    x_left, x_right = e * l, (e + 1) * l
    local = np.stack([a + b * x_left, np.full_like(x, b), a + b * x_right, np.full_like(x, b)], axis=-1)
    np.testing.assert_allclose((N * local).sum(-1), a + b * x, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose((dN * local).sum(-1), b, rtol=1e-12)
    # partition of unity of the translational shape functions
    np.testing.assert_allclose(N[:, 0] + N[:, 2], 1.0, atol=1e-14)
    # a cubic is reproduced too: y = x^3, theta = 3 x^2
    cubic = np.stack([x_left**3, 3 * x_left**2, x_right**3, 3 * x_right**2], axis=-1)
    np.testing.assert_allclose((N * cubic).sum(-1), x**3, rtol=1e-12)


def test_shape_derivatives_match_finite_differences():
    ne = 7
    x = np.array([0.5, 3.9, 11.0, 17.3, 29.2])
    h = 1e-6
    _, _, dN = shape_values(x, L, ne)
    _, Np, _ = shape_values(x + h, L, ne)
    _, Nm, _ = shape_values(x - h, L, ne)
    np.testing.assert_allclose(dN, (Np - Nm) / (2 * h), rtol=1e-6, atol=1e-7)


def test_shape_functions_vanish_off_the_bridge_and_at_the_supports():
    ne = 7
    x = np.array([-50.0, -1e-6, L + 1e-6, L + 3.0])
    assert np.all(shape_matrix(x, L, ne) == 0.0)
    modes = modal_basis(Beam(L, ne, EI, RHOA))
    assert np.all(modes.at(x) == 0.0)
    # deflection is zero at the supports whatever the DOFs (the end deflections are removed)
    Nends = shape_matrix(np.array([0.0, L]), L, ne)
    np.testing.assert_allclose(Nends, 0.0, atol=1e-15)


def test_shape_matrix_continuous_across_element_boundaries():
    """y(x) = N(x) y is C1: equal values and slopes on both sides of every interior node."""
    ne = 7
    rng = np.random.default_rng(3)
    y = rng.standard_normal(2 * ne)
    nodes = np.arange(1, ne) * L / ne
    eps = 1e-9
    left = shape_matrix(nodes - eps, L, ne) @ y
    right = shape_matrix(nodes + eps, L, ne) @ y
    np.testing.assert_allclose(left, right, atol=1e-7)
    # the deflection at a node is its DOF (y_1 at x = L/ne is free DOF 1)
    np.testing.assert_allclose(shape_matrix(nodes, L, ne) @ y, y[1:-1:2], rtol=1e-12)
