"""The bridge's frequencies with a parked vehicle on it: forced versus free vibration.

- :func:`coupled_frequencies`: undamped frequencies of the beam with a vehicle parked on it
  (the tyre springs coupling both), and of the beam alone.
- :func:`vehicle_frequency_shift`: how much the vehicle on the span lowers the first frequency
  (what a forced segment's spectrum shows against a free-vibration one; docs/modal.md).

Pure core: parameters in, arrays out, no I/O.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vbisi.base.blas import single_threaded


@single_threaded
def coupled_frequencies(beam, vehicle, x_front: float, *, n: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Undamped frequencies of the bridge with a parked vehicle on it, and the bridge alone.

    Parameters
    ----------
    beam : vbisi.model.params.Beam
    vehicle : vbisi.model.params.HalfCar, SprungMass or QuarterCar
    x_front : float
        Front axle position from the entrance, m (axles off the span are not coupled).
    n : int
        Frequencies returned.

    Returns
    -------
    coupled : ndarray, shape (n,)
        Frequency of the coupled mode that continues each of the bridge's first ``n`` modes,
        Hz: among the coupled modes whose bridge part is more than half that bridge mode
        (``M_b``-weighted), the one nearest its frequency; ``coupled[0]`` is the first bridge
        mode with the vehicle on it.
    bridge : ndarray, shape (n,)
        The bridge alone, Hz.

    Notes
    -----
    Mass ``diag(M_b, M_v)``; stiffness ``[[K_b + N^T diag(k_t) N, -N^T K_u^T], [-K_u N, K_v]]``
    with ``N`` the beam's shape rows at the axles (:func:`vbisi.model.bridge.shape_matrix`), ``K_u``
    the vehicle's road-input stiffness (:func:`vbisi.model.vehicle.vehicle_matrices`) and
    ``k_t`` its column sums (the tyre stiffnesses): the quadratic form of the tyre springs
    ``(1/2) k_t (z_axle - y(x_axle))^2``. The vehicle's mass lowers the first bridge frequency
    (what the forced segment shows); its springs decouple it above the vehicle's own modes.
    """
    import scipy.linalg

    from vbisi.model.bridge import beam_matrices, shape_matrix
    from vbisi.model.vehicle import vehicle_matrices

    bm = beam_matrices(beam)
    vm = vehicle_matrices(vehicle)
    xa = x_front - np.asarray(vm.axle_offsets, dtype=float)
    on = (xa > 0) & (xa < beam.length)
    N = (
        shape_matrix(np.clip(xa, 0.0, beam.length), beam.length, beam.n_elements, beam.rigid_nodes)
        * on[:, None]
    )
    ku = np.asarray(vm.Ku, dtype=float)
    kt = ku.sum(axis=0)
    nb, nv = bm.M.shape[0], vm.M.shape[0]
    M = np.zeros((nb + nv, nb + nv))
    K = np.zeros_like(M)
    M[:nb, :nb] = bm.M
    M[nb:, nb:] = vm.M
    K[:nb, :nb] = bm.K + N.T @ (kt[:, None] * N)
    K[nb:, nb:] = vm.K
    K[nb:, :nb] = -ku @ N
    K[:nb, nb:] = K[nb:, :nb].T
    w2b, phib = scipy.linalg.eigh(bm.K, bm.M)
    # the vehicle's rows are force and moment balances (not symmetric): a general eigenproblem
    w2, phi = scipy.linalg.eig(K, M)
    w2, phi = w2.real, phi.real
    ok = np.isfinite(w2) & (w2 > 0)
    w2, phi = w2[ok], phi[:, ok]
    f_b = np.sqrt(np.maximum(w2b[:n], 0)) / (2 * np.pi)
    f_c = np.sqrt(w2) / (2 * np.pi)
    # bridge part of each coupled mode, M_b-normalised; c[j, k]^2: share of bridge mode j in it
    pb = phi[:nb, :]
    pb = pb / np.sqrt(np.maximum(np.einsum("ik,ij,jk->k", pb, bm.M, pb), 1e-300))
    share = (phib[:, :n].T @ bm.M @ pb) ** 2
    coupled = np.empty(n)
    for j in range(n):
        cand = np.flatnonzero(share[j] > 0.5)
        if cand.size == 0:
            cand = np.array([int(np.argmax(share[j]))])
        coupled[j] = f_c[cand[np.argmin(np.abs(np.log(f_c[cand] / f_b[j])))]]
    return coupled, f_b


@single_threaded
def vehicle_frequency_shift(beam, vehicle, *, n_positions: int = 41) -> dict[str, Any]:
    """How much the vehicle on the bridge lowers (or raises) its first frequency.

    Parameters
    ----------
    beam : vbisi.model.params.Beam
    vehicle : vbisi.model.params.HalfCar, SprungMass or QuarterCar
    n_positions : int
        Front-axle positions averaged over the crossing (entry to rear-axle exit).

    Returns
    -------
    dict
        ``bridge_alone_hz`` (first frequency of the beam), ``coupled_midspan_hz`` (the
        vehicle's axles centred on mid-span, :attr:`vbisi.model.params.Beam.midspan`),
        ``coupled_crossing_mean_hz`` (mean over the positions with an axle on the span: what a
        forced segment's spectrum averages),
        ``ratio_midspan`` and ``ratio_crossing_mean`` (coupled / alone), and ``position_m`` (the
        mid-span front-axle position).
    """
    from vbisi.model.vehicle import vehicle_matrices

    offsets = np.asarray(vehicle_matrices(vehicle).axle_offsets, dtype=float)
    x_mid = beam.midspan + float(offsets.mean())
    c_mid, f_b = coupled_frequencies(beam, vehicle, x_mid, n=1)
    xs = np.linspace(0.0, beam.length + float(offsets.max()), n_positions + 2)[1:-1]
    c_all = np.array([coupled_frequencies(beam, vehicle, x, n=1)[0][0] for x in xs])
    return {
        "bridge_alone_hz": float(f_b[0]),
        "coupled_midspan_hz": float(c_mid[0]),
        "coupled_crossing_mean_hz": float(c_all.mean()),
        "ratio_midspan": float(c_mid[0] / f_b[0]),
        "ratio_crossing_mean": float(c_all.mean() / f_b[0]),
        "position_m": x_mid,
    }
