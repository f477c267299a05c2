"""SLOW REFERENCE of the direct-input objective (paper Eq. 46), for benchmarks only.

This is the straightforward implementation, written independently of :mod:`vbisi.inverse.objective`
and :mod:`vbisi.inverse.compiled`: one Python loop over the time steps that integrates the measured
accelerations, forms the direct input profile (rows 3-4 of Eq. 1) and the axle forces (the
half car's momentum balance, Eq. 25), and advances the *full* finite-element bridge (consistent
mass, Rayleigh damping, Hermite shape functions, Eqs. 8-26) by one step on the assembled
matrices: the exact state transition for nodal forces linear between samples (``bridge="exact"``,
from the matrix exponential of the whole system, no modes) or one Newmark step (average
acceleration, Eqs. 47-53, ``bridge="newmark"``). The road under each axle is resampled
onto the common grid by *linear* interpolation (or, with ``interpolation="lagrange6"``, by the
objective's 6-point operator), and the result filtered by the same
:class:`vbisi.inverse.signals.ResidualFilter` as the objective.

It is the baseline of ``vbisi bench`` (``benchmarks/bench_objective.py``): evaluations per
second, and an independent check: with ``interpolation="lagrange6"`` it equals
:meth:`vbisi.inverse.objective.Objective.residual` to rounding; with linear interpolation (the default)
it differs by the interpolation error. It is not used by the library.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from vbisi.inverse.signals import ResidualFilter
from vbisi.model.params import GRAVITY

__all__ = ["ReferenceObjective"]


def _hermite(xi: float, l: float) -> np.ndarray:
    """Cubic Hermite shape functions on one element, DOFs ``[y_a, th_a, y_b, th_b]``."""
    return np.array(
        [
            1.0 - 3.0 * xi**2 + 2.0 * xi**3,
            l * (xi - 2.0 * xi**2 + xi**3),
            3.0 * xi**2 - 2.0 * xi**3,
            l * (xi**3 - xi**2),
        ]
    )


def _exact_transition(M, C, K, dt):
    """``(Phi, G0, G1)``: ``[y; v]_k = Phi [y; v]_{k-1} + G0 F_{k-1} + G1 F_k`` exactly.

    For ``M y'' + C y' + K y = F`` with F linear between samples: the matrix exponential of the
    system augmented with its load ``[y, v, M^-1 F, d/dt M^-1 F]`` over one step, taken with
    the displacements scaled by ``s = max(sqrt(max eig(M^-1 K)), 1/dt)`` and the load rate by
    ``dt`` so that every block is of order one or below.
    """
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    s = max(float(np.sqrt(np.max(scipy.linalg.eigvalsh(K, M)))), 1.0 / dt)
    T = np.zeros((4 * n, 4 * n))
    eye = np.eye(n)
    T[:n, n : 2 * n] = s * dt * eye
    T[n : 2 * n, :n] = -(Minv @ K) * dt / s
    T[n : 2 * n, n : 2 * n] = -(Minv @ C) * dt
    T[n : 2 * n, 2 * n : 3 * n] = dt * eye
    T[2 * n : 3 * n, 3 * n :] = eye
    # back to the unscaled variables: exp(E dt) = D^-1 exp(T) D with D = diag(s, 1, 1, dt)
    d = np.concatenate([np.full(n, s), np.ones(n), np.ones(n), np.full(n, dt)])
    E = (scipy.linalg.expm(T) / d[:, None]) * d[None, :]
    Phi = E[: 2 * n, : 2 * n]
    P, Q = E[: 2 * n, 2 * n : 3 * n], E[: 2 * n, 3 * n :] / dt
    return Phi, (P - Q) @ Minv, Q @ Minv


class ReferenceObjective:
    """The plain per-step reference of ``Objective(input="direct").residual`` (slow).

    Parameters
    ----------
    measurement : vbisi.inverse.objective.Measurement
        Time (s), axle positions (m) and accelerations (m/s^2) of one crossing.
    known : vbisi.model.params.Known
        Total mass (kg), wheelbase (m), span (m), element count, pitch-inertia factor.
    highpass_hz, lowpass_per_m, detrend_degree
        The residual filter, as for :class:`vbisi.inverse.objective.Objective`.
    gravity : float
        m/s^2.
    interpolation : {"linear", "lagrange6"}
        Resampling of the road under each axle onto the grid.
    bridge : {"exact", "newmark"}
        Time stepping of the bridge (the objective's ``bridge_integration``).
    """

    def __init__(
        self,
        measurement,
        known,
        highpass_hz: float | None = 2.0,
        lowpass_per_m: float | None = 3.0,
        detrend_degree: int | None = 1,
        gravity: float = GRAVITY,
        interpolation: str = "linear",
        bridge: str = "exact",
    ):
        if interpolation not in ("linear", "lagrange6"):
            raise ValueError(f"interpolation must be 'linear' or 'lagrange6', got {interpolation!r}")
        if bridge not in ("exact", "newmark"):
            raise ValueError(f"bridge must be 'exact' or 'newmark', got {bridge!r}")
        self.bridge = bridge
        self.interpolation = interpolation
        self.t = np.asarray(measurement.t, dtype=float)
        self.x = np.asarray(measurement.x, dtype=float)
        self.acc = np.asarray(measurement.acc, dtype=float)
        self.known = known
        self.gravity = gravity
        self.dt = (self.t[-1] - self.t[0]) / (self.t.size - 1)
        x1, x2 = self.x[:, 0], self.x[:, 1]
        lo, hi = max(x1[0], x2[0]), min(x1[-1], x2[-1])
        step = float(np.median(np.diff(x1)))
        self.grid = lo + step * np.arange(int(np.floor((hi - lo) / step + 1e-9)) + 1)
        speed = float(np.mean(np.diff(x1)) / self.dt)
        # Integration constants drift as polynomials in each axle's time at x (variable speed).
        trend = None
        if detrend_degree:
            tau = (self.t - 0.5 * (self.t[0] + self.t[-1])) / (0.5 * (self.t[-1] - self.t[0]))
            cols = [self._resample(tau**k, i) for i in range(2) for k in range(1, detrend_degree + 1)]
            trend = np.column_stack(cols)
        self.filter = ResidualFilter(
            step=step,
            detrend_degree=detrend_degree,
            highpass_per_m=None if highpass_hz is None else highpass_hz / speed,
            lowpass_per_m=lowpass_per_m,
            trend=trend,
        )

    def _resample(self, f: np.ndarray, axle: int) -> np.ndarray:
        """Samples ``f`` at axle ``axle``'s positions onto the grid (the chosen interpolation)."""
        if self.interpolation == "linear":
            return np.interp(self.grid, self.x[:, axle], f)
        from vbisi.inverse.signals import interpolation_matrix

        return interpolation_matrix(self.x[:, axle], self.grid) @ f

    def residual(self, theta: np.ndarray) -> np.ndarray:
        """``F(R1 - R2)`` on the grid, shape (m,), m; all inf if theta is infeasible."""
        theta = np.asarray(theta, dtype=float)
        k = self.known
        ne = k.n_elements
        if theta.shape != (12 + ne,) or not np.all(np.isfinite(theta)) or np.any(theta < 0):
            return np.full(self.grid.size, np.inf)
        d1, cs1, cs2, ks1, ks2, mu1, mu2, ku1, ku2, rhoA, alpha, beta = theta[:12]
        EI = theta[12:]
        if min(d1, ks1, ks2, mu1, mu2, ku1, ku2, rhoA, EI.min()) <= 0 or mu1 + mu2 >= k.M or d1 >= k.D:
            return np.full(self.grid.size, np.inf)
        ms = k.M - mu1 - mu2
        D = k.D
        d2 = D - d1
        inertia = k.inertia_factor * ms * d1 * d2
        g = self.gravity

        # Full FE bridge: 2 (Ne + 1) DOFs [y_0, th_0, ..., y_Ne, th_Ne], supports y_0 = y_Ne = 0.
        L = k.length
        le = L / ne
        nfull = 2 * (ne + 1)
        Mb = np.zeros((nfull, nfull))
        Kb = np.zeros((nfull, nfull))
        for e in range(ne):
            kk = (EI[e] / le**3) * np.array(
                [
                    [12, 6 * le, -12, 6 * le],
                    [6 * le, 4 * le**2, -6 * le, 2 * le**2],
                    [-12, -6 * le, 12, -6 * le],
                    [6 * le, 2 * le**2, -6 * le, 4 * le**2],
                ]
            )
            mm = (rhoA * le / 420) * np.array(
                [
                    [156, 22 * le, 54, -13 * le],
                    [22 * le, 4 * le**2, 13 * le, -3 * le**2],
                    [54, 13 * le, 156, -22 * le],
                    [-13 * le, -3 * le**2, -22 * le, 4 * le**2],
                ]
            )
            Kb[2 * e : 2 * e + 4, 2 * e : 2 * e + 4] += kk
            Mb[2 * e : 2 * e + 4, 2 * e : 2 * e + 4] += mm
        free = np.array([j for j in range(nfull) if j not in (0, 2 * ne)])
        Mb, Kb = Mb[np.ix_(free, free)], Kb[np.ix_(free, free)]
        Cb = alpha * Mb + beta * Kb
        index = np.full(nfull, -1)
        index[free] = np.arange(free.size)

        def load_rows(x):
            """Global free-DOF indices and shape-function values at position x (empty off-span)."""
            if x < 0.0 or x > L:
                return np.zeros(0, dtype=int), np.zeros(0)
            e = min(int(x // le), ne - 1)
            dofs = index[2 * e : 2 * e + 4]
            N = _hermite(x / le - e, le)
            keep = dofs >= 0
            return dofs[keep], N[keep]

        dt = self.dt
        gam, bet = 0.5, 0.25
        lu = scipy.linalg.lu_factor(Mb + gam * dt * Cb + bet * dt * dt * Kb)
        n = free.size
        if self.bridge == "exact":
            Phi, G0, G1 = _exact_transition(Mb, Cb, Kb, dt)
            f_prev = np.zeros(n)
        y = np.zeros(n)
        v = np.zeros(n)
        a = np.zeros(n)
        z = np.zeros(4)
        zd = np.zeros(4)
        n_steps = self.t.size
        r = np.zeros((n_steps, 2))
        mu = (mu1, mu2)
        cs = (cs1, cs2)
        ks = (ks1, ks2)
        ku = (ku1, ku2)
        for step in range(n_steps):
            acc = self.acc[step]
            if step > 0:  # Newmark kinematics of the measured accelerations
                prev = self.acc[step - 1]
                z = z + dt * zd + dt * dt * ((0.5 - bet) * prev + bet * acc)
                zd = zd + dt * ((1 - gam) * prev + gam * acc)
            # Direct input, u_i = z_ui + (mu_i z''_ui + cs_i (z'_ui - z'_si) + ks_i (z_ui - z_si)) / ku_i.
            u = []
            for i in range(2):
                force_over_ku = mu[i] * acc[2 + i] + cs[i] * (zd[2 + i] - zd[i]) + ks[i] * (z[2 + i] - z[i])
                u.append(z[2 + i] + force_over_ku / ku[i])
            # Axle forces on the bridge (up positive): weight plus the body's and axle's inertia.
            a_cg = (d2 * acc[0] + d1 * acc[1]) / D
            pitch = (acc[0] - acc[1]) / D
            body = ((d2 * ms * a_cg + inertia * pitch) / D, (d1 * ms * a_cg - inertia * pitch) / D)
            weight = (g * (d2 * ms / D + mu1), g * (d1 * ms / D + mu2))
            force = np.zeros(n)
            rows = []
            for i in range(2):
                dofs, N = load_rows(self.x[step, i])
                rows.append((dofs, N))
                force[dofs] += N * -(weight[i] + body[i] + mu[i] * acc[2 + i])
            if self.bridge == "exact":
                if step > 0:
                    state = Phi @ np.concatenate([y, v]) + G0 @ f_prev + G1 @ force
                    y, v = state[:n], state[n:]
                f_prev = force
            elif step == 0:
                a = np.linalg.solve(Mb, force - Cb @ v - Kb @ y)
            else:
                yp = y + dt * v + dt * dt * (0.5 - bet) * a
                vp = v + dt * (1 - gam) * a
                a = scipy.linalg.lu_solve(lu, force - Cb @ vp - Kb @ yp)
                y = yp + bet * dt * dt * a
                v = vp + gam * dt * a
            for i, (dofs, N) in enumerate(rows):
                r[step, i] = u[i] - N @ y[dofs]
        if self.interpolation == "linear":
            R1 = np.interp(self.grid, self.x[:, 0], r[:, 0])
            R2 = np.interp(self.grid, self.x[:, 1], r[:, 1])
        else:
            from vbisi.inverse.signals import interpolation_matrix

            R1 = interpolation_matrix(self.x[:, 0], self.grid) @ r[:, 0]
            R2 = interpolation_matrix(self.x[:, 1], self.grid) @ r[:, 1]
        return self.filter(R1 - R2)
