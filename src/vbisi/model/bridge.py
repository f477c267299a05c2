"""Simply supported Euler-Bernoulli beam with cubic Hermite elements (paper Eqs. 8-20, 23-26).

Nodes ``j = 0..Ne`` at ``x_j = j L/Ne`` carry a deflection (m, up positive) and a rotation
(rad, dy/dx). The two end deflections are removed by the supports, leaving ``2 Ne`` DOFs in the
order ``[theta_0, y_1, theta_1, ..., y_{Ne-1}, theta_{Ne-1}, theta_Ne]``.

With Rayleigh damping ``C = alpha M + beta K`` the beam is exactly modal: :class:`ModalBasis`
holds all ``2 Ne`` mass-normalised modes, and a load ``P`` at ``x`` enters mode ``m`` as
``phi_m(x) P`` with ``phi_m(x) = N(x) . Phi[:, m]`` (Eq. 26), the same shape functions that give
the bridge profile under an axle ``N(x) . y`` (Eq. 24).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from vbisi.base.blas import single_threaded
from vbisi.model.params import Beam


@dataclass(frozen=True)
class BeamMatrices:
    """Assembled FE matrices of a beam after removing the support DOFs.

    Attributes
    ----------
    M, K, C : ndarray, shape (2 Ne, 2 Ne)
        Consistent mass (kg), stiffness (N/m) and Rayleigh damping (N s/m) matrices
        (``rhoA`` and ``EI`` inside the integrals of Eqs. 17-18, docs/method.md).
    element_length : float
        Length of one element, m.
    """

    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    element_length: float


def element_matrices(length: float, EI: float, rhoA: float) -> tuple[np.ndarray, np.ndarray]:
    """Hermite beam element stiffness and consistent mass matrices, DOFs ``[y1, th1, y2, th2]``.

    Returns
    -------
    ke, me : ndarray, shape (4, 4)
    """
    l = length
    ke = (EI / l**3) * np.array(
        [
            [12.0, 6 * l, -12.0, 6 * l],
            [6 * l, 4 * l * l, -6 * l, 2 * l * l],
            [-12.0, -6 * l, 12.0, -6 * l],
            [6 * l, 2 * l * l, -6 * l, 4 * l * l],
        ]
    )
    me = (rhoA * l / 420.0) * np.array(
        [
            [156.0, 22 * l, 54.0, -13 * l],
            [22 * l, 4 * l * l, 13 * l, -3 * l * l],
            [54.0, 13 * l, 156.0, -22 * l],
            [-13 * l, -3 * l * l, -22 * l, 4 * l * l],
        ]
    )
    return ke, me


def free_dofs(n_elements: int) -> np.ndarray:
    all_dofs = np.arange(2 * (n_elements + 1))
    return np.delete(all_dofs, [0, 2 * n_elements])


def beam_matrices(beam: Beam) -> BeamMatrices:
    """Assemble M, K and C of a simply supported beam.

    Parameters
    ----------
    beam : Beam

    Returns
    -------
    BeamMatrices
    """
    ne = beam.n_elements
    l = beam.length / ne
    n = 2 * (ne + 1)
    M = np.zeros((n, n))
    K = np.zeros((n, n))
    for e in range(ne):
        ke, me = element_matrices(l, beam.EI[e], beam.rhoA)
        idx = slice(2 * e, 2 * e + 4)
        K[idx, idx] += ke
        M[idx, idx] += me
    free = free_dofs(ne)
    M = M[np.ix_(free, free)]
    K = K[np.ix_(free, free)]
    return BeamMatrices(M, K, beam.alpha * M + beam.beta * K, l)


def _locate(x: np.ndarray, length: float, n_elements: int):
    """Element index, local coordinate in [0, 1] and on-bridge mask of each position."""
    x = np.asarray(x, dtype=float)
    on = (x >= 0.0) & (x <= length)
    l = length / n_elements
    e = np.clip(np.floor(x / l).astype(np.int64), 0, n_elements - 1)
    xi = np.where(on, x / l - e, 0.0)
    return e, xi, on, l


def shape_values(x: np.ndarray, length: float, n_elements: int):
    """Hermite shape functions at positions ``x`` (Eqs. 12-13), zero off the bridge.

    Parameters
    ----------
    x : ndarray, shape (...)
        Positions, m.
    length : float
        Span, m.
    n_elements : int

    Returns
    -------
    dofs : ndarray of int, shape (..., 4)
        Indices into the free DOFs of the element's four DOFs; ``-1`` for a support DOF.
    N : ndarray, shape (..., 4)
        Shape function values (deflection per unit DOF).
    dN : ndarray, shape (..., 4)
        Their derivatives d/dx, 1/m.
    """
    e, xi, on, l = _locate(x, length, n_elements)
    xi2, xi3 = xi * xi, xi * xi * xi
    N = np.stack(
        [1 - 3 * xi2 + 2 * xi3, l * (xi - 2 * xi2 + xi3), 3 * xi2 - 2 * xi3, l * (xi3 - xi2)],
        axis=-1,
    )
    dN = np.stack(
        [(-6 * xi + 6 * xi2) / l, 1 - 4 * xi + 3 * xi2, (6 * xi - 6 * xi2) / l, 3 * xi2 - 2 * xi],
        axis=-1,
    )
    N = np.where(on[..., None], N, 0.0)
    dN = np.where(on[..., None], dN, 0.0)
    # Global DOF g = 2e..2e+3 -> free index: the end deflections (g = 0 and g = 2 Ne) are
    # removed, so g -> g - 1 before the right support and g -> g - 2 after it.
    g = 2 * e[..., None] + np.arange(4)
    dofs = g - 1 - (g > 2 * n_elements)
    dofs = np.where((g == 0) | (g == 2 * n_elements), -1, dofs)
    return dofs, N, dN


def shape_matrix(x: np.ndarray, length: float, n_elements: int) -> np.ndarray:
    """Dense ``N(x)`` rows for positions ``x``.

    Returns
    -------
    ndarray, shape (len(x), 2 Ne)
        ``y(x) = N(x) @ y`` for free DOF vector ``y``.
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    dofs, N, _ = shape_values(x, length, n_elements)
    out = np.zeros((x.size, 2 * n_elements))
    rows = np.repeat(np.arange(x.size), 4)
    d = dofs.reshape(-1)
    keep = d >= 0
    np.add.at(out, (rows[keep], d[keep]), N.reshape(-1)[keep])
    return out


@dataclass(frozen=True)
class ModalBasis:
    """All modes of a beam, mass-normalised (``Phi.T M Phi = I``).

    Attributes
    ----------
    w2 : ndarray, shape (n_modes,)
        Squared circular natural frequencies, rad^2/s^2, ascending.
    cm : ndarray, shape (n_modes,)
        Modal damping ``alpha + beta w2``, 1/s (twice damping ratio times omega).
    Phi : ndarray, shape (2 Ne, n_modes)
        Mode shapes in the free DOFs (mass-normalised, so per sqrt(kg)).
    length : float
    n_elements : int
    """

    w2: np.ndarray
    cm: np.ndarray
    Phi: np.ndarray
    length: float
    n_elements: int

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Natural frequencies, Hz."""
        return np.sqrt(self.w2) / (2 * np.pi)

    @property
    def damping_ratios(self) -> np.ndarray:
        """Modal damping ratios ``cm / (2 omega)``."""
        return self.cm / (2 * np.sqrt(self.w2))

    def at(self, x: np.ndarray, derivative: bool = False) -> np.ndarray:
        """Mode shapes evaluated at positions ``x`` (zero off the bridge).

        Parameters
        ----------
        x : ndarray, shape (...)
            Positions, m.
        derivative : bool
            Also return d/dx of the mode shapes.

        Returns
        -------
        phi : ndarray, shape (..., n_modes)
        dphi : ndarray, shape (..., n_modes)
            Only when ``derivative`` is true.
        """
        dofs, N, dN = shape_values(x, self.length, self.n_elements)
        # Support DOFs (-1) carry zero shape function values by construction of the BCs.
        Phi_ext = np.vstack([self.Phi, np.zeros((1, self.Phi.shape[1]))])
        rows = Phi_ext[dofs]  # (..., 4, n_modes)
        phi = np.einsum("...k,...km->...m", N, rows)
        if not derivative:
            return phi
        return phi, np.einsum("...k,...km->...m", dN, rows)


@single_threaded
def modal_basis(beam: Beam) -> ModalBasis:
    """Solve the generalised eigenproblem ``K phi = w^2 M phi`` of the assembled beam."""
    mats = beam_matrices(beam)
    w2, Phi = scipy.linalg.eigh(mats.K, mats.M)
    return ModalBasis(w2, beam.alpha + beam.beta * w2, Phi, beam.length, beam.n_elements)


@single_threaded
def natural_frequencies(beam: Beam, n: int | None = None) -> np.ndarray:
    """The beam's first ``n`` natural frequencies, Hz (all ``2 Ne`` when ``n`` is None)."""
    mats = beam_matrices(beam)
    w2 = scipy.linalg.eigh(mats.K, mats.M, eigvals_only=True)
    f = np.sqrt(w2) / (2 * np.pi)
    return f if n is None else f[:n]


def analytical_frequencies(beam_length: float, EI: float, rhoA: float, n: int) -> np.ndarray:
    """Closed-form frequencies of a uniform simply supported beam, Hz.

    ``f_k = (k pi / L)^2 sqrt(EI / rhoA) / (2 pi)``.
    """
    k = np.arange(1, n + 1)
    return (k * np.pi / beam_length) ** 2 * np.sqrt(EI / rhoA) / (2 * np.pi)
