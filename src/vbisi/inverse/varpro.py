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

With damped tyres (docs/method.md, "Tyre damping") the direct input is each tyre's lag of
``z_ui + tau_i v_ui + c_i . (a_ui, v_ui - v_si, z_ui - z_si)``, ``tau_i = cu_i / ku_i``: for fixed
time constants still affine in the same coefficients, over the lagged basis, with the lags' free
responses fitted out of every column as the residual fits them out. The projection holds
``tau`` fixed (:meth:`VehicleProjection.set_lag`); :func:`screen_lags` picks the time constants
at the prior's bridge, since the data fix their ratio to a few percent and a prior's ratio 20 %
off left the projected J tens of chi-square units above the fit's (then no side start ran).

:func:`screen_bridge` evaluates the projected residual on a grid of the bridge's stiffness
scale and mass scale around the prior and returns the best full parameter vector: a start
from which the MAP least squares of :mod:`vbisi.inverse.identify` converges to the global optimum in
cases where the prior's vehicle would lead it into a local one.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vbisi.inverse.signals import ar_whiten, lag_basis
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
        self._white = getattr(objective, "whitening", None)
        self.damped = bool(vehicle.tyre_damped)
        """Whether the tyres are damped (the basis then goes through their lags, :meth:`set_lag`)."""
        self.set_lag(vehicle)

    def set_lag(self, vehicle) -> None:
        """The vehicle basis at ``vehicle``'s tyre time constants ``cu/ku`` (nothing else of it
        is used; undamped tyres: the objective's pre-filtered basis)."""
        self._lag_q = None
        if self.damped:
            ut0, ut1 = self._lagged_basis(vehicle)
        else:
            ut0, ut1 = self.objective.filtered_input_basis
        # The objective's prewhitening (if any) is the residual's last, linear stage (after the
        # lags' free responses are fitted out): applied to the basis here and to the bridge columns.
        self._r0 = ar_whiten(self._project(ut0[:, 0] - ut1[:, 0]), self._white)
        av = np.column_stack([ut0[:, 1:], -ut1[:, 1:]])  # (m, 6): c1, -c2
        self._av = ar_whiten(self._project(av.T), self._white).T

    def _lagged_basis(self, vehicle) -> list[np.ndarray]:
        """Each axle's filtered input basis through its tyre's lag, at the prior's ``tau = cu/ku``.

        With damped tyres the direct input is ``lag_tau(B c + tau v_u)`` (docs/method.md, "Tyre
        damping"): for a fixed ``tau`` it is linear in the same coefficients ``c = (1, mu/ku,
        cs/ku, ks/ku)``, over the lagged basis, the constant column also carrying ``tau v_u``.
        The screen holds ``tau`` at the prior's (``ku`` moves it: the projection is then
        approximate, as it is for a pitch-inertia factor); the lags' free responses at that
        ``tau`` are fitted out of every column (:meth:`_project`), as the residual's are.
        Each lagged column is :meth:`~vbisi.inverse.objective.Objective.axle_input` of a unit
        coefficient less that of none (the lag is linear).
        """
        obj = self.objective
        out = []
        lag = np.zeros((obj.grid.size, 2))
        for i, (cu, ku) in enumerate(((vehicle.cu1, vehicle.ku1), (vehicle.cu2, vehicle.ku2))):
            u0 = obj.axle_input(i, 0.0, 0.0, 0.0, ku, cu)  # lag(z_u + tau v_u)
            cols = [u0]
            for unit in ((ku, 0.0, 0.0), (0.0, ku, 0.0), (0.0, 0.0, ku)):  # mu/ku, cs/ku, ks/ku = 1
                cols.append(obj.axle_input(i, *unit, ku, cu) - u0)
            out.append(obj.filter(obj.interpolation[i] @ np.column_stack(cols)))
        h = obj.lag_modes(vehicle)
        for i in range(2):
            lag[:, i] = obj.filter(obj.interpolation[i] @ h[:, i])
        q = lag_basis(lag)
        if q.shape[1]:
            self._lag_q = q
        return out

    def _project(self, x: np.ndarray) -> np.ndarray:
        """``x`` (rows of grid values) less its fit by the lags' free responses (none undamped)."""
        q = self._lag_q
        return x if q is None else x - (x @ q) @ q.T

    def bridge_columns(self, beam) -> np.ndarray:
        """Filtered bridge-profile difference under each unit force signal, shape (m, 5).

        On the compiled backend each column is one bridge part of
        :class:`vbisi.inverse.compiled.FastResidual` (gravity off, the signals as body accelerations of a
        vehicle whose contact weights are known); otherwise the plain modal path, integrated
        as the objective integrates its bridge (``bridge_integration``).
        """
        obj = self.objective
        if self.damped:  # the lags' free responses fitted out before the whitening
            return self.finish_columns(self.raw_bridge_columns(beam))
        if getattr(obj, "backend", None) == "numba":
            return self._bridge_columns_fast(beam)
        return ar_whiten(self.raw_bridge_columns(beam).T, self._white).T

    def finish_columns(self, raw: np.ndarray) -> np.ndarray:
        """:meth:`raw_bridge_columns` as the residual sees them at the current lags: less their
        fit by the lags' free responses, then prewhitened."""
        return ar_whiten(self._project(raw.T), self._white).T

    def raw_bridge_columns(self, beam) -> np.ndarray:
        """:meth:`bridge_columns` before the lags' free responses are fitted out and before the
        objective's prewhitening (compiled where it has none, else the plain modal path)."""
        obj = self.objective
        if getattr(obj, "backend", None) == "numba" and self._white is None:
            return self._bridge_columns_fast(beam)
        modes = modal_basis(beam)
        phi = [S @ modes.Phi for S in obj.axle_shapes]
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
        return obj.filter(cols)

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
        return self.solve_columns(self.bridge_columns(beam))

    def solve_columns(self, B: np.ndarray) -> tuple[np.ndarray, float]:
        """:meth:`solve` from a beam's :meth:`bridge_columns` ``B``."""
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


LAG_RATIOS = np.geomspace(1 / 1.8, 1.8, 17)
"""Damped tyres: the screen's factors on the ratio of the two tyres' time constants ``cu/ku``
to the prior's (:func:`screen_lags`; steps of 7.6 %: the data fix the ratio to a few percent)."""
LAG_SCALES = np.geomspace(0.5, 2.0, 9)
"""Damped tyres: the screen's factors on both time constants together (the data fix their common
scale far less than their ratio)."""

SCREEN_STIFFNESS = np.geomspace(0.6, 1.6, 9)
"""The bridge screen's factors on every EI_j (:func:`screen_bridge`)."""
SCREEN_MASS = np.geomspace(0.7, 1.4, 5)
"""The bridge screen's factors on rhoA."""


def screen_lags(proj: VehicleProjection, prior: np.ndarray) -> tuple[float, float]:
    """The tyres' time constants ``cu/ku`` the screen holds, as factors on the prior's.

    The projected J at the prior's bridge over :data:`LAG_RATIOS` (both constants' ratio, their
    product at the prior's), then :data:`LAG_SCALES` (their common scale) at the best ratio, then
    the ratio again on a grid a step either side: a screen at the prior's time constants is no
    screen where the prior's ratio is some 20 % off (docs/method.md: the projected J at the
    truth's bridge rises by tens of chi-square units). Leaves ``proj`` at the factors found.

    Parameters
    ----------
    proj : VehicleProjection
        Of a tyre-damped objective (:attr:`VehicleProjection.damped`).
    prior : ndarray
        Its prior theta (the bridge the search is made at, the time constants it scales).

    Returns
    -------
    (float, float)
        The front and rear tyre's factor.
    """
    vehicle, beam0 = unpack(prior, proj.known)
    raw = proj.raw_bridge_columns(beam0)
    seen: dict[tuple[float, float], float] = {}

    def cost(f: tuple[float, float]) -> float:
        if f not in seen:
            proj.set_lag(dataclasses.replace(vehicle, cu1=vehicle.cu1 * f[0], cu2=vehicle.cu2 * f[1]))
            seen[f] = proj.solve_columns(proj.finish_columns(raw))[1]
        return seen[f]

    def best(cands) -> tuple[float, float]:
        return min(cands, key=cost)

    f = best([(float(np.sqrt(r)), float(1 / np.sqrt(r))) for r in LAG_RATIOS])
    f = best([(f[0] * c, f[1] * c) for c in LAG_SCALES])
    step = float(LAG_RATIOS[1] / LAG_RATIOS[0])
    f = best([(f[0] * r**0.5, f[1] / r**0.5) for r in np.geomspace(1 / step, step, 5)])
    proj.set_lag(dataclasses.replace(vehicle, cu1=vehicle.cu1 * f[0], cu2=vehicle.cu2 * f[1]))
    return f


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
        whichever gives the smaller J there. With damped tyres the projection holds their time
        constants at :func:`screen_lags`'s, and an identified ``cu`` starts at that time
        constant times the start's ``ku``.
    info : dict
        ``grid`` (the J of every point, stiffness x mass), ``best`` (its factors), ``J``; with
        damped tyres ``lag`` (:func:`screen_lags`'s factors).
    """
    stiffness = SCREEN_STIFFNESS if stiffness is None else np.asarray(stiffness, float)
    mass = SCREEN_MASS if mass is None else np.asarray(mass, float)
    known = objective.known
    proj = VehicleProjection(objective, prior)
    lag = screen_lags(proj, prior) if proj.damped else None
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
    if lag is not None and known.cu_identified:  # the screen's time constants cu/ku kept
        ne = known.n_elements
        tau = prior[12 + ne : 14 + ne] / prior[7:9] * np.asarray(lag)
        for th in (theta, projected):
            th[12 + ne : 14 + ne] = tau * th[7:9]
    if is_feasible(projected, known) and objective(projected) <= objective(theta):
        theta = projected
    info = {"grid": grid.tolist(), "best": [ks, ms], "J": J}
    if lag is not None:
        info["lag"] = [float(lag[0]), float(lag[1])]
    return theta, info
