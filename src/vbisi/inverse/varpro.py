"""Variable projection: for a fixed bridge the residual is linear in the vehicle's coefficients.

For the direct input (paper Eq. 1 rows 3-4) the input profile under axle i is

    u_i = z_ui + (mu_i/ku_i) a_ui + (cs_i/ku_i)(v_ui - v_si) + (ks_i/ku_i)(z_ui - z_si),

linear in ``c_i = (mu_i/ku_i, cs_i/ku_i, ks_i/ku_i)``. With the pitch inertia of Eq. 7
(``I = ms d1 d2``) the contact forces are

    V1 = -(s1 (g + a_s1) + mu1 (g + a_u1)),   V2 = -(s2 (g + a_s2) + mu2 (g + a_u2)),

with ``s1 = d2 ms / D`` and ``s2 = d1 ms / D`` (``s1 + s2 + mu1 + mu2 = M``, known), and the
bridge's response is linear in the forces. So for fixed bridge parameters (rhoA, alpha, beta,
EI_j) the filtered residual is affine in nine free coefficients; their least-squares values
give the vehicle in closed form (``mu_i``, ``ku_i = mu_i / c_i0``, ``cs_i = c_i1 ku_i``,
``ks_i = c_i2 ku_i``, ``d1 = D s2 / (s1 + s2)``). A pitch inertia ``I = f ms d1 d2`` with
``f != 1`` adds ``(f - 1) (s1 s2 / ms) (a_s1 - a_s2)`` to V1 (and its negative to V2); that term
is held at the prior's value, so the projection is then approximate (it only screens starts).

:func:`screen_bridge` evaluates the projected residual on a grid of the bridge's stiffness
scale and mass scale around the prior and returns the best full parameter vector: a start
from which the MAP least squares of :mod:`vbisi.inverse.identify` converges to the global optimum in
cases where the prior's vehicle would lead it into a local one.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vbisi.inverse.signals import ar_whiten
from vbisi.model.bridge import modal_basis
from vbisi.model.integration import modal_response
from vbisi.model.params import Known, is_feasible, unpack


class VehicleProjection:
    """The projected residual of a direct-input :class:`~vbisi.inverse.objective.Objective`.

    Parameters
    ----------
    objective : Objective
        Direct-input objective of one crossing (its precomputed basis signals, interpolation
        operators, shape functions and filter are used, not modified).
    prior : ndarray, shape (12 + Ne,)
        Prior theta: its bridge is the screen's centre; its vehicle fixes the small
        ``f != 1`` pitch-inertia term.
    """

    def __init__(self, objective, prior: np.ndarray):
        self.objective = objective
        self.known: Known = objective.known
        acc = objective.accelerations
        g = objective.gravity
        n = acc.shape[0]
        zero = np.zeros(n)
        vehicle, _ = unpack(prior, self.known)
        f = self.known.inertia_factor
        p = (f - 1.0) * (vehicle.d2 * vehicle.ms / vehicle.wheelbase) * (vehicle.d1 / vehicle.wheelbase)
        # Force signals (positive = pushing down) on (front, rear) per linear coefficient:
        # s1, mu1, s2, mu2, then the constant pitch-inertia term.
        self._signals = [
            (g + acc[:, 0], zero),
            (g + acc[:, 2], zero),
            (zero, g + acc[:, 1]),
            (zero, g + acc[:, 3]),
            (p * (acc[:, 0] - acc[:, 1]), -p * (acc[:, 0] - acc[:, 1])),
        ]
        ut0, ut1 = objective.filtered_input_basis
        # The objective's prewhitening (if any) is the residual's last, linear stage: applied
        # to the basis here; the compiled bridge columns come whitened.
        white = getattr(objective, "whitening", None)
        self._r0 = ar_whiten(ut0[:, 0] - ut1[:, 0], white)
        self._av = ar_whiten(np.column_stack([ut0[:, 1:], -ut1[:, 1:]]).T, white).T  # (m, 6): c1, -c2

    def bridge_columns(self, beam) -> np.ndarray:
        """Filtered bridge-profile difference under each unit force signal, shape (m, 5).

        On the compiled backend each column is one bridge part of
        :class:`vbisi.inverse.compiled.FastResidual` (gravity off, the signals as body accelerations of a
        vehicle whose contact weights are known); otherwise the plain modal path, integrated
        as the objective integrates its bridge (``bridge_integration``).
        """
        obj = self.objective
        if getattr(obj, "backend", None) == "numba":
            return self._bridge_columns_fast(beam)
        modes = modal_basis(beam)
        phi = [S @ modes.Phi for S in obj._S]
        nm = modes.w2.size
        k = len(self._signals)
        force = np.empty((phi[0].shape[0], k * nm))
        for j, (v1, v2) in enumerate(self._signals):
            force[:, j * nm : (j + 1) * nm] = phi[0] * v1[:, None] + phi[1] * v2[:, None]
        method = getattr(obj, "bridge_integration", "exact")
        q = modal_response(np.tile(modes.w2, k), np.tile(modes.cm, k), force, obj.dt, method).x
        cols = np.empty((obj.grid.size, k))
        for j in range(k):
            qj = q[:, j * nm : (j + 1) * nm]
            if obj.crossings:  # the loads switched at the deck ends' crossings, as the objective's
                qj = qj + obj.joint_response(modes, np.column_stack(self._signals[j]), phi).x
            p0 = np.einsum("km,km->k", phi[0], qj)
            p1 = np.einsum("km,km->k", phi[1], qj)
            cols[:, j] = obj.interpolation[0] @ p0 - obj.interpolation[1] @ p1
        return ar_whiten(obj.filter(cols).T, getattr(obj, "whitening", None)).T

    def _bridge_columns_fast(self, beam) -> np.ndarray:
        fast = self.objective.fast
        known = self.known
        # A reference vehicle with Eq. 7's inertia: V1 = -(w0 a_s1), V2 = -(w1 a_s2) at zero
        # gravity and zero axle accelerations, w0 = d2 ms / D, w1 = d1 ms / D.
        D, M = known.D, known.M
        d1, mu = 0.5 * D, 0.05 * M
        ms = M - 2 * mu
        w0 = w1 = 0.5 * ms
        theta = np.concatenate([[d1, 1.0, 1.0, 1.0, 1.0, mu, mu, 1.0, 1.0],
                                [beam.rhoA, beam.alpha, beam.beta], beam.EI])  # fmt: skip
        if known.cu_identified:  # the tyre damping leaves the contact forces, hence this part, alone
            theta = np.concatenate([theta, [1.0, 1.0]])
        if known.inertia_factor != 1.0:
            fast = self._unit_inertia_fast()
        n = self._signals[0][0].size
        cols = []
        for v1, v2 in self._signals:
            if not (np.any(v1) or np.any(v2)):  # the pitch-inertia term of f = 1: no force, no response
                cols.append(np.zeros(self.objective.grid.size))
                continue
            acc = np.zeros((n, 4))
            acc[:, 0], acc[:, 1] = v1 / w0, v2 / w1
            cols.append(-fast.bridge_part_on(theta, acc, gravity=0.0))
        return np.column_stack(cols)

    def _unit_inertia_fast(self):
        """A compiled residual of the same crossing whose vehicle has Eq. 7's pitch inertia."""
        if getattr(self, "_fast1", None) is None:
            obj = self.objective
            ref = dataclasses.replace(obj, known=dataclasses.replace(self.known, inertia_factor=1.0))
            self._fast1 = ref.fast
        return self._fast1

    def solve(self, beam) -> tuple[np.ndarray, float]:
        """Least-squares vehicle coefficients for ``beam``: (theta's vehicle part, J).

        Returns
        -------
        vehicle : ndarray, shape (9,)
            ``d1, cs1, cs2, ks1, ks2, mu1, mu2, ku1, ku2`` in closed form from the linear
            coefficients (possibly infeasible: negative values where the data say nothing).
        J : float
            The projected objective (sum of squares of the residual at those coefficients).
        """
        B = self.bridge_columns(beam)
        M = self.known.M
        # Residual = r0 + Av c + sum_k z_k B_k (forces enter with a minus sign twice), with
        # mu2 = M - s1 - mu1 - s2 eliminated.
        r0 = self._r0 + M * B[:, 3] + B[:, 4]
        A = np.column_stack([self._av, B[:, :3] - B[:, 3:4]])
        # Normal equations of the column-normalised system (9 x 9; SVD of the tall matrix costs
        # 30x more, and the Gram matrix of normalised columns is well enough conditioned here).
        norms = np.linalg.norm(A, axis=0)
        norms[norms == 0] = 1.0
        An = A / norms
        G = An.T @ An
        G[np.diag_indices_from(G)] += 1e-13
        x = np.linalg.solve(G, -(An.T @ r0)) / norms
        res = r0 + A @ x
        c1, c2 = x[:3], x[3:6]
        s1, mu1, s2 = x[6:9]
        mu2 = M - s1 - mu1 - s2
        D = self.known.D
        d1 = D * s2 / (s1 + s2) if s1 + s2 != 0 else np.nan
        with np.errstate(divide="ignore", invalid="ignore"):
            ku1, ku2 = mu1 / c1[0], mu2 / c2[0]
            veh = np.array([d1, c1[1] * ku1, c2[1] * ku2, c1[2] * ku1, c2[2] * ku2, mu1, mu2, ku1, ku2])
        return veh, float(res @ res)


def repair_vehicle(vehicle: np.ndarray, prior: np.ndarray, known: Known, limit: float = 3.0) -> np.ndarray:
    """The projected vehicle with non-finite or implausible values (outside prior x/÷ limit) replaced."""
    out = vehicle.copy()
    pv = prior[:9]
    bad = ~np.isfinite(out) | (out <= pv / limit) | (out >= pv * limit)
    out[bad] = pv[bad]
    out[0] = min(out[0], 0.98 * known.D)
    if out[5] + out[6] >= 0.9 * known.M:
        out[5:7] = pv[5:7]
    return out


SCREEN_STIFFNESS = np.geomspace(0.6, 1.6, 9)
"""The bridge screen's factors on every EI_j (:func:`screen_bridge`)."""
SCREEN_MASS = np.geomspace(0.7, 1.4, 5)
"""The bridge screen's factors on rhoA."""


def screen_bridge(
    objective,
    prior: np.ndarray,
    *,
    stiffness: np.ndarray | None = None,
    mass: np.ndarray | None = None,
) -> tuple[np.ndarray, dict]:
    """The best start on a grid of bridge stiffness and mass scales, vehicle by projection.

    Parameters
    ----------
    objective : Objective
        Direct-input objective.
    prior : ndarray, shape (12 + Ne,)
    stiffness, mass : ndarray, optional
        Factors on every EI_j and on rhoA (default 9 and 5 values log-spaced over 0.6-1.6 and
        0.7-1.4: the span of a prior known to about +-25 %, f1 over ~0.65-1.5).

    Returns
    -------
    theta : ndarray, shape (12 + Ne,)
        The grid point with the least projected J, its vehicle from the projection (values
        the data do not fix, or implausible ones, left at the prior) or the prior's vehicle,
        whichever gives the smaller J there.
    info : dict
        ``grid`` (the J of every point, stiffness x mass), ``best`` (its factors), ``J``.
    """
    stiffness = SCREEN_STIFFNESS if stiffness is None else np.asarray(stiffness, float)
    mass = SCREEN_MASS if mass is None else np.asarray(mass, float)
    known = objective.known
    proj = VehicleProjection(objective, prior)
    _, beam0 = unpack(prior, known)
    grid = np.full((stiffness.size, mass.size), np.inf)
    best = (np.inf, None, None)
    for i, ks in enumerate(stiffness):
        for j, ms in enumerate(mass):
            beam = dataclasses.replace(beam0, EI=tuple(e * ks for e in beam0.EI), rhoA=beam0.rhoA * ms)
            veh, J = proj.solve(beam)
            grid[i, j] = J
            if J < best[0]:
                best = (J, veh, (float(ks), float(ms)))
    J, veh, (ks, ms) = best
    theta = prior.copy()
    theta[9] *= ms
    theta[12 : 12 + known.n_elements] *= ks  # the EIs (not an identified cu after them)
    # The projected vehicle where it is plausible, else the prior's; whichever fits better
    # (values the projection had to repair can leave it worse than the prior's vehicle).
    projected = theta.copy()
    projected[:9] = repair_vehicle(veh, prior, known)
    if is_feasible(projected, known) and objective(projected) <= objective(theta):
        theta = projected
    return theta, {"grid": grid.tolist(), "best": [ks, ms], "J": J}
