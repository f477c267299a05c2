"""Euler-Bernoulli beam on supports with cubic Hermite elements (paper Eqs. 8-20, 23-26).

Nodes ``j = 0..Ne`` at ``x_j = j L/Ne`` carry a deflection (m, up positive) and a rotation
(rad, dy/dx), global DOFs ``[y_0, theta_0, y_1, ..., y_Ne, theta_Ne]``. A rigid support at node
``j`` removes ``y_j`` (a constraint); an elastic bearing adds its stiffness to ``K`` at ``y_j``
(a spring to ground). The remaining *free* DOFs keep the global order: for the default simply
supported span (rigid supports at nodes 0 and Ne) they are the paper's ``2 Ne`` DOFs
``[theta_0, y_1, theta_1, ..., y_{Ne-1}, theta_{Ne-1}, theta_Ne]``. The supports sit on nodes
(:class:`vbisi.model.params.Beam` checks it), so every span is meshed by whole elements.

With Rayleigh damping ``C = alpha M + beta K`` the beam is exactly modal: :class:`ModalBasis`
holds all mass-normalised modes, and a load ``P`` at ``x`` enters mode ``m`` as
``phi_m(x) P`` with ``phi_m(x) = N(x) . Phi[:, m]`` (Eq. 26), the same shape functions that give
the bridge profile under an axle ``N(x) . y`` (Eq. 24). (``K`` includes the bearings' springs, so
Rayleigh's ``beta K`` damps them too: the paper's damping model, kept.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from vbisi.base.blas import single_threaded
from vbisi.model.params import Beam


@dataclass(frozen=True)
class BeamMatrices:
    """Assembled FE matrices of a beam after removing the rigid supports' DOFs.

    Attributes
    ----------
    M, K, C : ndarray, shape (n_free, n_free)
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


def free_dofs(n_elements: int, rigid_nodes: tuple[int, ...] | None = None) -> np.ndarray:
    """Global DOFs left free by rigid supports at ``rigid_nodes`` (default: both ends).

    Parameters
    ----------
    n_elements : int
    rigid_nodes : tuple of int or None
        Nodes whose deflection ``y_j`` (global DOF ``2 j``) is held; None: ``(0, n_elements)``.

    Returns
    -------
    ndarray of int, shape (2 (n_elements + 1) - len(rigid_nodes),)
    """
    rigid = (0, n_elements) if rigid_nodes is None else rigid_nodes
    return np.delete(np.arange(2 * (n_elements + 1)), [2 * j for j in rigid])


def dof_index(n_elements: int, rigid_nodes: tuple[int, ...] | None = None) -> np.ndarray:
    """Free index of each global DOF, ``-1`` for a rigid support's deflection.

    Returns
    -------
    ndarray of int, shape (2 (n_elements + 1),)
    """
    idx = np.full(2 * (n_elements + 1), -1, dtype=np.int64)
    free = free_dofs(n_elements, rigid_nodes)
    idx[free] = np.arange(free.size)
    return idx


def beam_matrices(beam: Beam) -> BeamMatrices:
    """Assemble M, K and C of a beam on its supports (rigid ones removed, bearings as springs).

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
    for j, k in beam.springs:
        K[2 * j, 2 * j] += k
    free = free_dofs(ne, beam.rigid_nodes)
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


def shape_values(
    x: np.ndarray,
    length: float,
    n_elements: int,
    rigid_nodes: tuple[int, ...] | None = None,
    derivatives: bool = True,
):
    """Hermite shape functions at positions ``x`` (Eqs. 12-13), zero off the bridge.

    Parameters
    ----------
    x : ndarray, shape (...)
        Positions, m.
    length : float
        Bridge length, m.
    n_elements : int
    rigid_nodes : tuple of int or None
        Nodes of the rigid supports (:attr:`vbisi.model.params.Beam.rigid_nodes`); None: both ends.
    derivatives : bool
        False: ``dN`` is not computed (None; a moved crossing's axles need ``N`` alone).

    Returns
    -------
    dofs : ndarray of int, shape (..., 4)
        Indices into the free DOFs of the element's four DOFs; ``-1`` for a support DOF.
    N : ndarray, shape (..., 4)
        Shape function values (deflection per unit DOF).
    dN : ndarray, shape (..., 4), or None
        Their derivatives d/dx, 1/m.
    """
    e, xi, on, l = _locate(x, length, n_elements)
    xi2 = xi * xi
    xi3 = xi2 * xi
    off = ~on
    # Filled in place (the same expressions, so the same bits as stacking them): a moved
    # crossing rebuilds its axles' shapes at every offset a joint fit tries.
    N = np.empty((*xi.shape, 4))
    N[..., 0] = 1 - 3 * xi2 + 2 * xi3
    N[..., 1] = l * (xi - 2 * xi2 + xi3)
    N[..., 2] = 3 * xi2 - 2 * xi3
    N[..., 3] = l * (xi3 - xi2)
    N[off] = 0.0
    dN = None
    if derivatives:
        dN = np.empty_like(N)
        dN[..., 0] = (-6 * xi + 6 * xi2) / l
        dN[..., 1] = 1 - 4 * xi + 3 * xi2
        dN[..., 2] = (6 * xi - 6 * xi2) / l
        dN[..., 3] = 3 * xi2 - 2 * xi
        dN[off] = 0.0
    # Global DOF g = 2e..2e+3 -> free index (-1: a rigid support's deflection), by element.
    table = dof_index(n_elements, rigid_nodes)[2 * np.arange(n_elements)[:, None] + np.arange(4)]
    dofs = table[e]
    return dofs, N, dN


def shape_matrix(
    x: np.ndarray, length: float, n_elements: int, rigid_nodes: tuple[int, ...] | None = None
) -> np.ndarray:
    """Dense ``N(x)`` rows for positions ``x`` (``rigid_nodes`` as :func:`shape_values`).

    Returns
    -------
    ndarray, shape (len(x), n_free)
        ``y(x) = N(x) @ y`` for free DOF vector ``y``.
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    dofs, N, _ = shape_values(x, length, n_elements, rigid_nodes)
    n_free = 2 * (n_elements + 1) - (2 if rigid_nodes is None else len(rigid_nodes))
    out = np.zeros((x.size, n_free))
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
    Phi : ndarray, shape (n_free, n_modes)
        Mode shapes in the free DOFs (mass-normalised, so per sqrt(kg)).
    length : float
    n_elements : int
    rigid_nodes : tuple of int or None
        Nodes of the rigid supports (None: both ends, the simply supported span).
    mid : float or None
        :attr:`vbisi.model.params.Beam.midspan`, m (None: ``length / 2``).
    """

    w2: np.ndarray
    cm: np.ndarray
    Phi: np.ndarray
    length: float
    n_elements: int
    rigid_nodes: tuple[int, ...] | None = None
    mid: float | None = None

    @property
    def midspan(self) -> float:
        """Where a run's mid-span deflection is read, m (:attr:`vbisi.model.params.Beam.midspan`)."""
        return 0.5 * self.length if self.mid is None else self.mid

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
        dofs, N, dN = shape_values(x, self.length, self.n_elements, self.rigid_nodes)
        # Rigid support DOFs (-1) read the zero row: their deflection is held at zero.
        Phi_ext = np.vstack([self.Phi, np.zeros((1, self.Phi.shape[1]))])
        phi = _shape_sum(N, dofs, Phi_ext)
        if not derivative:
            return phi
        return phi, _shape_sum(dN, dofs, Phi_ext)


def _shape_sum(N: np.ndarray, dofs: np.ndarray, Phi_ext: np.ndarray) -> np.ndarray:
    """``sum_k N[..., k] Phi_ext[dofs[..., k]]``, without the ``(..., 4, n_modes)`` gather.

    ``mode="wrap"`` reads the index -1 as the last (zero) row of ``Phi_ext``, as indexing does.
    """
    out = np.take(Phi_ext, dofs[..., 0], axis=0, mode="wrap")
    out *= N[..., 0, None]
    term = np.empty_like(out)
    for k in range(1, dofs.shape[-1]):
        np.take(Phi_ext, dofs[..., k], axis=0, out=term, mode="wrap")
        term *= N[..., k, None]
        out += term
    return out


@single_threaded
def modal_basis(beam: Beam) -> ModalBasis:
    """Solve the generalised eigenproblem ``K phi = w^2 M phi`` of the assembled beam (all modes)."""
    mats = beam_matrices(beam)
    w2, Phi = scipy.linalg.eigh(mats.K, mats.M)
    rigid = None if beam.rigid_nodes == (0, beam.n_elements) else beam.rigid_nodes
    mid = None if beam.simply_supported else beam.midspan
    return ModalBasis(w2, beam.alpha + beam.beta * w2, Phi, beam.length, beam.n_elements, rigid, mid)


@single_threaded
def natural_frequencies(beam: Beam, n: int | None = None) -> np.ndarray:
    """The beam's first ``n`` natural frequencies, Hz (all ``n_free`` when ``n`` is None)."""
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
