"""The VBISI objective J(theta) (paper Sec. 4.5, Eq. 46; docs/method.md "Identification").

For trial parameters theta (the 19 unknowns of :func:`vbisi.model.params.parameter_names`):

1. input profile under each axle, either *direct* (rows 3-4 of Eq. 1 solved for u) or from
   the Kalman filter on the extended state (:mod:`vbisi.inverse.kalman`);
2. contact forces from the measured accelerations (Eq. 25);
3. bridge response under those moving forces (the exact modal recurrence of
   :func:`vbisi.model.integration.exact_modal`, no coupling iteration); where a deck end
   stands on a bearing its deflection is a step in the road under the tyre, taken at its
   exact crossing time between samples (:attr:`Objective.crossings`): the axle's
   acceleration jumps there (:func:`vbisi.inverse.signals.integrate_across_jumps`) and the
   axle's load on the bridge switches there (:func:`vbisi.model.steps.joint_kicks`);
4. road under each axle r_i = u_i - N(x_i) . y, resampled onto one x grid over the stretch both
   axles covered;
5. J = sum(W F(R1 - R2)^2), with F the linear :class:`~vbisi.inverse.signals.ResidualFilter` and W an
   optional AR prewhitening of the filtered residual (``whitening``, :func:`vbisi.inverse.signals.ar_whiten`;
   ``[method] weighting``).

Everything that does not depend on theta is computed once in :class:`Objective`: integrated
velocities and displacements, the shape functions at the axle positions, the interpolation
operators, and the filtered vehicle-part basis signals (u is linear in four fixed signals per
axle with theta-dependent coefficients, and F and the interpolation are linear).
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse

from vbisi.base.blas import single_threaded
from vbisi.errors import InputError
from vbisi.inverse.signals import (
    Crossing,
    ResidualFilter,
    ar_whiten,
    deck_end_crossings,
    free_ends,
    integrate_across_jumps,
    interpolation_matrix,
    project_lag_modes,
    trend_basis,
    uniform_grid,
)
from vbisi.model.bridge import modal_basis, shape_matrix
from vbisi.model.integration import (
    MODAL_METHODS,
    Response,
    linear_recurrence,
    modal_coefficients,
    modal_response,
)
from vbisi.model.params import CHANNELS, GRAVITY, Known, is_feasible, unpack
from vbisi.model.simulation import MIN_SPEED
from vbisi.model.steps import joint_kicks
from vbisi.model.vehicle import half_car, tyre_lag

INPUT_METHODS = ("direct", "kalman")

MS_HINT_MAX_SPEED = 100.0
"""m/s: a run too slow for ``min_speed`` whose speed times 1000 is at most this (and at least
``min_speed``) is named as having its times in ms."""

KALMAN_Q = (
    1.35e-4,
    1.47e-4,
    1.84e-4,
    1.85e-4,
    5.11e-4,
    5.73e-4,
    1.2e-3,
    1.2e-3,
    1e-9,
    1e-9,
    1.0,
    1.0,
)
"""Paper Table 3: initial diagonal of the process noise covariance Q (12 states)."""
KALMAN_R = (4.5e-3, 5.2e-3, 3.34e-3, 3.34e-3, 1.25e-4, 1.37e-4, 1.74e-4, 1.75e-4)
"""Paper Table 3: initial diagonal of the observation noise covariance R (8 observations)."""


@dataclass(frozen=True)
class Measurement:
    """One crossing as measured: time, axle positions and four vehicle accelerations.

    Attributes
    ----------
    t : ndarray, shape (n_steps,)
        Time, s, uniformly sampled.
    x : ndarray, shape (n_steps, 2)
        Front and rear axle positions, m (bridge entrance at 0).
    acc : ndarray, shape (n_steps, 4)
        Accelerations ``[acc_s1, acc_s2, acc_u1, acc_u2]``, m/s^2.
    source : str
        Where the data came from (named in errors).
    min_speed : float
        Lowest axle speed accepted, m/s: a vehicle that stops, reverses or crawls is bad input
        (the error names the time and position).
    """

    t: np.ndarray
    x: np.ndarray
    acc: np.ndarray
    source: str = ""
    min_speed: float = MIN_SPEED

    def __post_init__(self):
        src = self.source or None
        t = np.asarray(self.t, dtype=float)
        x = np.asarray(self.x, dtype=float)
        acc = np.asarray(self.acc, dtype=float)
        if t.ndim != 1 or t.size < 8:
            raise InputError("needs at least 8 samples", source=src, field="t")
        if x.shape != (t.size, 2):
            raise InputError(f"axle positions must have shape ({t.size}, 2)", source=src, field="x1")
        if acc.shape != (t.size, 4):
            raise InputError(f"accelerations must have shape ({t.size}, 4)", source=src, field="acc_s1")
        for name, arr in (("t", t), ("x1", x[:, 0]), ("x2", x[:, 1])):
            if not np.all(np.isfinite(arr)):
                raise InputError(
                    f"NaN or infinite value at row {int(np.argmin(np.isfinite(arr))) + 1}",
                    source=src,
                    field=name,
                )
        for i, name in enumerate(CHANNELS):
            if not np.all(np.isfinite(acc[:, i])):
                raise InputError(
                    f"NaN or infinite value at row {int(np.argmin(np.isfinite(acc[:, i]))) + 1}",
                    source=src,
                    field=name,
                )
        dt = np.diff(t)
        if np.any(dt <= 0):
            raise InputError(
                f"time must increase strictly (row {int(np.argmax(dt <= 0)) + 2})",
                source=src,
                field="t",
            )
        if np.max(np.abs(dt - dt.mean())) > 1e-6 * dt.mean() + 1e-12:
            raise InputError(
                "time must be uniformly sampled (resample first, e.g. with `vbisi preprocess`)",
                source=src,
                field="t",
            )
        for i, name in enumerate(("x1", "x2")):
            speed = np.diff(x[:, i]) / dt
            slow = speed < self.min_speed
            if np.any(slow):
                k = int(np.argmax(slow))
                typical = float(np.median(speed))
                if typical < self.min_speed <= 1000.0 * typical <= MS_HINT_MAX_SPEED:
                    raise InputError(
                        f"the axles' speed is {typical:.3g} m/s (median), below min_speed = "
                        f"{self.min_speed:g} m/s: are the times in ms? (t must be in s; read as ms, "
                        f"the speed is {1000.0 * typical:.3g} m/s)",
                        source=src,
                        field="t",
                    )
                what = "reverses" if speed[k] < 0 else "stops" if speed[k] == 0 else "slows down"
                raise InputError(
                    f"the vehicle {what}: the axle's speed is {speed[k]:.3g} m/s, below "
                    f"min_speed = {self.min_speed:g} m/s, at t = {t[k]:.4g} s, x = {x[k, i]:.4g} m "
                    "(axle positions must increase: the vehicle must keep moving forward)",
                    source=src,
                    field=name,
                )
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "acc", acc)

    @property
    def dt(self) -> float:
        """Sample interval, s."""
        return float((self.t[-1] - self.t[0]) / (self.t.size - 1))

    @property
    def n_steps(self) -> int:
        """Number of samples."""
        return self.t.size


@dataclass(frozen=True)
class KalmanOptions:
    """Settings of the Kalman-filter input estimate (paper Table 3 by default).

    Attributes
    ----------
    q : tuple of float
        Initial diagonal of Q (12).
    r : tuple of float
        Initial diagonal of R (8).
    adaptive : bool
        Robbins-Monro adaptation of Q and R (Eqs. 44-45).
    smoother : bool
        Rauch-Tung-Striebel smoothing after the filter.
    """

    q: tuple[float, ...] = KALMAN_Q
    r: tuple[float, ...] = KALMAN_R
    adaptive: bool = True
    smoother: bool = True

    def __post_init__(self):
        if len(self.q) != 12:
            raise InputError(f"needs 12 values, got {len(self.q)}", field="kalman.q")
        if len(self.r) != 8:
            raise InputError(f"needs 8 values, got {len(self.r)}", field="kalman.r")
        for name, vals in (("kalman.q", self.q), ("kalman.r", self.r)):
            if any((not np.isfinite(v)) or v <= 0 for v in vals):
                raise InputError("every value must be finite and > 0", field=name)


@dataclass(frozen=True)
class RoadEstimate:
    """Road under both axles on the common grid.

    Attributes
    ----------
    x : ndarray, shape (m,)
        Grid positions, m.
    R1, R2 : ndarray, shape (m,)
        Road estimated from the front / rear axle, m. Integration constants are unknown, so
        each has the residual filter's polynomial trend (degree ``detrend_degree``, at least
        the mean, in x and in the axle's time) removed.
    """

    x: np.ndarray
    R1: np.ndarray
    R2: np.ndarray


@dataclass(frozen=True)
class BridgeEstimate:
    """Bridge response under the measured axle forces.

    Attributes
    ----------
    t : ndarray, shape (n_steps,)
    y_mid : ndarray, shape (n_steps,)
        Mid-span deflection, m, up positive.
    profile : ndarray, shape (n_steps, 2)
        Bridge deflection under each axle, m.
    acc_mid : ndarray, shape (n_steps,)
        Mid-span acceleration, m/s^2.
    """

    t: np.ndarray
    y_mid: np.ndarray
    profile: np.ndarray
    acc_mid: np.ndarray


@dataclass
class _Evaluation:
    u: np.ndarray
    r: np.ndarray
    profile: np.ndarray
    q: object
    modes: object
    residual: np.ndarray


def _input_basis(acc: np.ndarray, vel: np.ndarray, disp: np.ndarray, axis: int = 1) -> list[np.ndarray]:
    """Per axle, the signals whose combination is the direct input profile (Eq. 1 rows 3-4).

    ``u_i = z_ui + (mu/ku) a_ui + (cs/ku)(v_ui - v_si) + (ks/ku)(z_ui - z_si)``: the four
    signals ``[z_ui, a_ui, v_ui - v_si, z_ui - z_si]`` stacked on ``axis``, for accelerations
    with the channels ``[z_s1, z_s2, z_u1, z_u2]`` on ``axis`` (shape (n_steps, 4) by default;
    (K, 4, n_steps) with ``axis=1`` too).
    """

    def ch(a, j):
        return np.take(a, j, axis=axis)

    out = []
    for i in range(2):
        s, a = i, 2 + i
        sig = [ch(disp, a), ch(acc, a), ch(vel, a) - ch(vel, s), ch(disp, a) - ch(disp, s)]
        out.append(np.stack(sig, axis=axis))
    return out


def _input_coefficients(vehicle) -> list[np.ndarray]:
    """Per axle, the weights of :func:`_input_basis`: ``[1, mu/ku, cs/ku, ks/ku]``."""
    return [
        np.array([1.0, vehicle.mu1 / vehicle.ku1, vehicle.cs1 / vehicle.ku1, vehicle.ks1 / vehicle.ku1]),
        np.array([1.0, vehicle.mu2 / vehicle.ku2, vehicle.cs2 / vehicle.ku2, vehicle.ks2 / vehicle.ku2]),
    ]


def bridge_positions(
    t: np.ndarray,
    x: np.ndarray,
    length: float,
    offset: float = 0.0,
    latency: float = 0.0,
    speed_scale: float = 1.0,
) -> np.ndarray:
    """Axle positions as the bridge sees them, from the measured ones and the nuisances.

    ``x_b(t) = L/2 + s (xbar(t + tau) - L/2) + (x(t + tau) - xbar(t + tau)) + d``: the
    positions ``x`` read ``tau = latency`` seconds later (the GPS stamped its fixes ``tau``
    late, so the measured position at ``t`` is where the axles were at ``t - tau``; the sign
    of ``vbisi preprocess``'s measured latency), the axles' mean ``xbar`` scaled by
    ``s = speed_scale`` about mid-span ``L/2`` (a distance or speed scale error; the wheelbase
    kept), then ``d = offset`` added (the axles were ``d`` further along). ``x(t + tau)`` is
    interpolated linearly in ``t`` (extrapolated with the end speeds).

    Parameters
    ----------
    t : ndarray, shape (n,)
        s, increasing.
    x : ndarray, shape (n, 2)
        Measured front and rear axle positions, m.
    length : float
        Span, m (the scale's fixed point is mid-span).
    offset, latency, speed_scale : float
        m, s, 1.

    Returns
    -------
    ndarray, shape (n, 2)
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if latency != 0.0:
        tq = t + float(latency)
        out = np.empty_like(x)
        for i in range(x.shape[1]):
            xi = np.interp(tq, t, x[:, i])
            v0 = (x[1, i] - x[0, i]) / (t[1] - t[0])
            v1 = (x[-1, i] - x[-2, i]) / (t[-1] - t[-2])
            xi = np.where(tq < t[0], x[0, i] + v0 * (tq - t[0]), xi)
            out[:, i] = np.where(tq > t[-1], x[-1, i] + v1 * (tq - t[-1]), xi)
        x = out
    if speed_scale != 1.0:
        mid = 0.5 * float(length)
        xbar = x.mean(axis=1, keepdims=True)
        x = mid + float(speed_scale) * (xbar - mid) + (x - xbar)
    return x + float(offset)


@dataclass
class Objective:
    """J(theta) of one crossing: a callable that precomputes all that does not depend on theta.

    Parameters
    ----------
    measurement : Measurement
    known : Known
        Total mass, wheelbase, span and element count.
    input : {"direct", "kalman"}
        How the input profile is estimated.
    kalman : KalmanOptions, optional
        Settings for ``input="kalman"``.
    highpass_hz : float or None
        High-pass of the residual, given as a time frequency (Hz) and converted to
        cycles/m with the mean speed. Default 2.0, the identification file's default
        (:data:`vbisi.io.config.METHOD_DEFAULTS`); the paper (Sec. 5.1) used 0.1. None: trend
        removal only.
    lowpass_per_m : float or None
        Low-pass of the residual, cycles/m (band-limiting to where the signal-to-noise ratio
        is good). Default 3.0, the identification file's default; None: no low-pass (the
        paper).
    detrend_degree : int or None
        Degree of the polynomial trend removed from the residual.
    gravity : float
        m/s^2.
    backend : {"numba", "numpy"}
        ``"numba"`` (default) evaluates the residual with the compiled
        :class:`vbisi.inverse.compiled.FastResidual` (equal to the plain path to rounding, ~10x faster);
        ``"numpy"`` with the plain NumPy path, the reference the fast one is tested against.
    whitening : ndarray, optional
        AR coefficients ``a`` of a prewhitening applied to the filtered residual,
        ``W r[t] = r[t] - sum_j a_j r[t - j]`` (first ``len(a)`` values 0;
        :func:`vbisi.inverse.signals.ar_whiten`), e.g. from :func:`vbisi.inverse.noise.whitening_filter` of
        the propagated noise (:meth:`with_whitening`). None (default): the residual as filtered.
        Every output of the residual (:meth:`residual`, :meth:`residuals`,
        :meth:`noise_residuals`, the compiled path, hence Jacobians and the fit check) is
        whitened alike; :meth:`road` and :meth:`bridge` are not.
    grid_spec : (float, float, float), optional
        ``(first, last, step)`` of the road grid, m (default: the axles' common road at the
        front axle's median step); the positions must cover it. :meth:`with_positions` keeps
        one grid across corrected positions.
    grid_reach : float
        m: how far the given grid's ends may lie beyond an axle's positions, extrapolated linearly
        from its two end samples (default 0). A joint fit's speed scale registers the two axles'
        roads against each other by moving each by a few millimetres
        (:func:`vbisi.inverse.joint.registered_roads`), which can uncover a grid end by that much.
    bridge_integration : {"exact", "newmark"}
        How the bridge's modes are integrated between samples: ``"exact"`` (default) by the
        exact one-step recurrence of each damped mode for a load linear between samples
        (:func:`vbisi.model.integration.exact_modal`: no period error at any frequency), ``"newmark"`` by
        average-acceleration Newmark (:func:`vbisi.model.integration.newmark_modal`; its period error
        ``(w dt)^2 / 12``, 1.1e-3 at 18.6 Hz and 1 ms, goes into the identified stiffness).
    lines_hz : tuple of float
        Frequencies (Hz) of narrow lines whose residue the accelerations may still carry (engine
        lines subtracted by ``vbisi preprocess``, extrapolated from where the vehicle stood:
        ``run.json``'s ``engine_lines_hz``). A line of any amplitude and phase in any channel
        adds ``a cos(w t_i(x)) + b sin(w t_i(x))`` to axle ``i``'s road, ``t_i(x)`` the time at
        which it is at ``x`` (the vehicle's inverse is linear and time-invariant), so
        :attr:`filter` fits these columns (2 per line at constant speed, where the rear axle's
        are the front's shifted; up to 4), filtered, out of ``R1 - R2`` after its band-pass
        (:class:`vbisi.inverse.signals.ResidualFilter`'s ``lines``). Empty (default): none.

    Notes
    -----
    ``J(theta) = inf`` (and :meth:`residual` is all ``inf``) for an infeasible theta (paper
    Sec. 4.5.3). ``nfev`` counts evaluations.
    """

    measurement: Measurement
    known: Known
    input: str = "direct"
    kalman: KalmanOptions | None = None
    highpass_hz: float | None = 2.0
    lowpass_per_m: float | None = 3.0
    detrend_degree: int | None = 1
    gravity: float = GRAVITY
    backend: str = "numba"
    whitening: np.ndarray | None = field(default=None, compare=False, repr=False)
    grid_spec: tuple[float, float, float] | None = None
    grid_reach: float = 0.0
    bridge_integration: str = "exact"
    lines_hz: tuple[float, ...] = ()
    nfev: int = field(default=0, init=False)

    @single_threaded
    def __post_init__(self):
        if self.input not in INPUT_METHODS:
            raise InputError(
                f"must be one of {', '.join(INPUT_METHODS)}, got {self.input!r}",
                field="method.input",
            )
        if self.input == "kalman" and self.kalman is None:
            self.kalman = KalmanOptions()
        if self.backend not in ("numba", "numpy"):
            raise InputError(f"must be 'numba' or 'numpy', got {self.backend!r}", field="backend")
        if self.bridge_integration not in MODAL_METHODS:
            raise InputError(
                f"must be one of {', '.join(MODAL_METHODS)}, got {self.bridge_integration!r}",
                field="bridge_integration",
            )
        self.lines_hz = self._checked_lines(self.lines_hz)
        self._fast = None
        self._base_fast = None
        self.offset = 0.0
        self._xb = None  # the axle positions the bridge sees, when not the measured ones
        m, k = self.measurement, self.known
        self.names = k.names  # 12 + Ne unknowns (+ cu1, cu2 where identified)
        self.dt = m.dt
        x1, x2 = m.x[:, 0], m.x[:, 1]
        lo, hi = max(x1[0], x2[0]), min(x1[-1], x2[-1])
        if hi - lo < 1.0:
            raise InputError(
                f"the front and rear axle cover less than 1 m of common road ({lo:.3g}..{hi:.3g} m)",
                source=m.source or None,
                field="x2",
            )
        on = ((x1 >= 0) & (x1 <= k.length)) | ((x2 >= 0) & (x2 <= k.length))
        if not on.any():
            raise InputError(
                f"no axle is ever on the bridge (0..{k.length:g} m)",
                source=m.source or None,
                field="x1",
            )
        step = float(np.median(np.diff(x1)))
        if self.grid_spec is not None:
            g0, g1, step = (float(v) for v in self.grid_spec)
            tol = 1e-9 * max(1.0, abs(g0), abs(g1)) + max(self.grid_reach, 0.0)
            if g0 < lo - tol or g1 > hi + tol or not step > 0:
                raise InputError(
                    f"the axles' common road {lo:.6g}..{hi:.6g} m does not cover the grid "
                    f"{g0:.6g}..{g1:.6g} m",
                    source=m.source or None,
                    field="x",
                )
            lo, hi = g0, g1
        self.grid = uniform_grid(lo, hi, step)
        reach = max(self.grid_reach, 0.0) if self.grid_spec is not None else 0.0
        self._interp = [
            interpolation_matrix(x1, self.grid, reach=reach),
            interpolation_matrix(x2, self.grid, reach=reach),
        ]
        speed = float(np.mean(np.diff(x1)) / self.dt)
        self.filter = ResidualFilter(
            step=step,
            detrend_degree=self.detrend_degree,
            highpass_per_m=None if self.highpass_hz is None else self.highpass_hz / speed,
            lowpass_per_m=self.lowpass_per_m,
            trend=self._time_trend((0, 1)),
            lines=self.line_columns((0, 1)),
        )
        # Shape functions at the axles (:attr:`axle_shapes`), built on first use: the compiled
        # path builds its own, and a moved copy (with_bridge_positions) replaces them.
        rigid = k.rigid_nodes  # the supports' held deflections
        self._S = None
        self._S_mid = shape_matrix(np.array([k.midspan]), k.length, k.n_elements, rigid)[0]
        # The deck's ends whose deflection is free (on elastic bearings): a step in the road
        # under the tyre where an axle passes one ("Supports" in docs/method.md).
        self._ends = free_ends(k.n_elements, rigid)
        self._crossings = deck_end_crossings(m.x, k.length, k.n_elements, self._ends)
        self._prepare_data(m.acc)

    def _time_trend(self, axles: tuple[int, ...]) -> np.ndarray | None:
        """Powers 1..``detrend_degree`` of each axle's time at the grid points, (m, k).

        Integration constants add a polynomial in time to each axle's road, ``c + v0 t_i(x)``
        (``+ b t_i(x)^2 / 2`` for an acceleration bias), evaluated at the time ``t_i(x)`` at
        which axle ``i`` is at ``x``: the columns are those polynomials as the residual sees
        them (sampled in time, interpolated onto the grid by the axle's own operator), so the
        trend removal cancels them exactly at any speed. Time is centred and scaled to [-1, 1].
        """
        if not self.detrend_degree:
            return None
        t = self.measurement.t
        tau = (t - 0.5 * (t[0] + t[-1])) / (0.5 * (t[-1] - t[0]))
        cols = [self._interp[i] @ tau**k for i in axles for k in range(1, self.detrend_degree + 1)]
        return np.column_stack(cols)

    def _checked_lines(self, lines) -> tuple[float, ...]:
        """:attr:`lines_hz` as floats, each finite, positive and below the record's Nyquist."""
        try:
            hz = tuple(float(f) for f in np.atleast_1d(np.asarray(lines, dtype=float)))
        except (TypeError, ValueError):
            raise InputError(
                f"must be a list of frequencies in Hz, got {lines!r}", field="method.engine_lines"
            ) from None
        nyquist = 0.5 / float(self.measurement.dt)
        for f in hz:
            if not (np.isfinite(f) and 0.0 < f < nyquist):
                raise InputError(
                    f"a line at {f:g} Hz: each must be > 0 and below the record's Nyquist "
                    f"frequency {nyquist:g} Hz",
                    source=self.measurement.source or None,
                    field="method.engine_lines",
                )
        return hz

    def line_columns(self, axles: tuple[int, ...] = (0, 1)) -> np.ndarray | None:
        """``cos`` and ``sin`` of each of :attr:`lines_hz` at each axle's time on the grid, shape
        (m, 2 len(lines_hz) len(axles)); None without lines.

        Sampled in time and interpolated onto the grid by the axle's own operator, like the
        time trend: at any speed, a line's residue in an axle's road lies in their span.
        """
        if not self.lines_hz:
            return None
        t = self.measurement.t - self.measurement.t[0]
        cols = []
        for i in axles:
            for f in self.lines_hz:
                w = 2.0 * np.pi * f * t
                cols += [self._interp[i] @ np.cos(w), self._interp[i] @ np.sin(w)]
        return np.column_stack(cols)

    def _prepare_data(self, acc: np.ndarray) -> None:
        """Everything that depends on the measured accelerations (not on the axle positions)."""
        vel, disp = integrate_across_jumps(acc, self.dt, self._jumps())
        self._acc, self._vel, self._disp = acc, vel, disp
        self._steady = None  # the steady-gain Kalman input of these data (built on first use)
        self._u_basis = _input_basis(acc, vel, disp)
        self._u_basis_f = [self.filter(self._interp[i] @ self._u_basis[i]) for i in range(2)]

    @property
    def interpolation(self) -> list:
        """The two axles' interpolation operators from the record's samples onto :attr:`grid`
        (sparse, (grid.size, n_steps) each; axle 1 first): ``A_i @ r_i`` is axle i's road
        (m) on the common grid. The objective's own operators, not copies: do not modify."""
        return self._interp

    @property
    def accelerations(self) -> np.ndarray:
        """The accelerations the residual uses, m/s^2, (n_steps, 4): ``zdd_s1, zdd_s2,
        zdd_u1, zdd_u2`` (the objective's own array, not a copy)."""
        return self._acc

    @property
    def filtered_input_basis(self) -> list:
        """Each axle's input basis (the columns the direct input's contact-force terms are
        linear in, :func:`_input_basis`), interpolated onto :attr:`grid` and passed through
        :attr:`filter`: a list of two (grid.size, k) arrays (the objective's own, not copies)."""
        return self._u_basis_f

    # ------------------------------------------------------------------ evaluation

    def feasible(self, theta: np.ndarray) -> bool:
        """Whether theta is feasible (Sec. 4.5.3)."""
        return is_feasible(theta, self.known)

    def direct_input(self, vehicle) -> np.ndarray:
        """The direct input profile of ``vehicle`` at the record's samples, (n_steps, 2), m.

        Rows 3-4 of Eq. 1 solved for ``u`` (:func:`vbisi.model.vehicle.direct_input`): a
        combination of the record's basis signals, through the tyre's first-order lag
        (:func:`vbisi.model.vehicle.tyre_lag`) where the tyres are damped.
        """
        v = vehicle
        return np.column_stack(
            [
                self.axle_input(0, v.mu1, v.cs1, v.ks1, v.ku1, v.cu1),
                self.axle_input(1, v.mu2, v.cs2, v.ks2, v.ku2, v.cu2),
            ]
        )

    def axle_input(
        self, axle: int, mu: float, cs: float, ks: float, ku: float, cu: float = 0.0
    ) -> np.ndarray:
        """One axle's direct input at the record's samples, (n_steps,), m (:meth:`direct_input`).

        Parameters
        ----------
        axle : {0, 1}
            Front or rear.
        mu, cs, ks, ku, cu : float
            That axle's mass (kg), suspension damping (N s/m) and stiffness (N/m), tyre
            stiffness (N/m) and damping (N s/m).
        """
        u = self._u_basis[axle] @ np.array([1.0, mu / ku, cs / ku, ks / ku])
        if cu:
            u = tyre_lag(u + cu / ku * self._vel[:, 2 + axle], cu / ku, self.dt)
        return u

    def lag_modes(self, vehicle) -> np.ndarray:
        """The free responses of the damped tyres' lags at the samples, (n_steps, 2).

        Column ``i`` is ``exp(-t/tau_i)`` (``tau_i = cu_i/ku_i``; zero for an undamped tyre):
        the direct input of a damped tyre is known only up to a multiple of it, as the
        displacements are up to their integration constants (:func:`tyre_lag` starts at
        ``u'_0 = 0``). The residual of a tyre-damped direct input is made free of both modes
        (:func:`vbisi.inverse.signals.project_lag_modes`).
        """
        t = self.measurement.t - self.measurement.t[0]
        h = np.zeros((t.size, 2))
        for i, (cu, ku) in enumerate(((vehicle.cu1, vehicle.ku1), (vehicle.cu2, vehicle.ku2))):
            if cu:
                h[:, i] = np.exp(-t / (cu / ku))
        return h

    def _input(self, vehicle) -> np.ndarray:
        if self.input == "direct":
            return self.direct_input(vehicle)
        from vbisi.inverse.kalman import estimate_input

        vm = half_car(vehicle, self.gravity)
        opts = self.kalman
        if not opts.adaptive:
            # Without adaptation the gain converges within ~0.2 s: the steady-state filter is
            # ~30x faster and differs only in that transient. The record's part is set up once.
            if self._steady is None or self._steady[0] != opts:
                from vbisi.inverse.kalman import SteadyInput

                tyre_rows = np.argmax(np.abs(vm.Ku), axis=0)
                steady = SteadyInput(
                    self._acc, self._disp, self.dt, np.asarray(opts.q), np.asarray(opts.r), tyre_rows,
                    smoother=opts.smoother,
                )  # fmt: skip
                self._steady = (opts, steady)
            return self._steady[1](vm.M, vm.C, vm.K, vm.Ku, vm.Cu if vehicle.tyre_damped else None)
        est = estimate_input(
            vm.M,
            vm.C,
            vm.K,
            vm.Ku,
            self._acc,
            self._disp,
            self.dt,
            np.asarray(opts.q),
            np.asarray(opts.r),
            adaptive=True,
            smoother=opts.smoother,
            gain="exact",
            Cu=vm.Cu if vehicle.tyre_damped else None,
        )
        return np.asarray(est.u)

    def _bridge(self, vehicle, beam):
        vm = half_car(vehicle, self.gravity)
        V = vm.contact_forces(self._acc)
        modes = modal_basis(beam)
        phi = [S @ modes.Phi for S in self._shapes()]
        f = phi[0] * V[:, :1] + phi[1] * V[:, 1:]
        q = modal_response(modes.w2, modes.cm, f, self.dt, self.bridge_integration)
        if self._crossings:
            dq = self.joint_response(modes, V, phi)
            q = Response(q.x + dq.x, q.v + dq.v, q.a + dq.a)
        profile = np.column_stack([np.einsum("km,km->k", p, q.x) for p in phi])
        return profile, q, modes

    @property
    def crossings(self) -> tuple[Crossing, ...]:
        """Where the axles (as the bridge sees them, :attr:`bridge_x`) pass a deck end on an
        elastic bearing (:func:`vbisi.inverse.signals.deck_end_crossings`); empty where both
        ends are rigid supports."""
        return self._crossings

    def _jumps(self) -> tuple[tuple[int, int, float], ...]:
        """The axle accelerations' jumps at the joints: ``(channel, step, fraction)``
        (:func:`vbisi.inverse.signals.integrate_across_jumps`; the axle channels are 2 and 3)."""
        return tuple((2 + c.axle, c.step, c.fraction) for c in self._crossings)

    def joint_response(self, modes, V: np.ndarray, phi: list | None = None) -> Response:
        """The bridge's modal response to switching each axle's load at its deck-end crossing's
        exact time (:attr:`crossings`, :func:`vbisi.model.steps.joint_kicks`); zero without crossings.

        The recurrence takes each modal load linear between samples, so an axle that comes onto
        the deck at ``t_c`` between samples loads it from the sample before, along a ramp; at a
        deck end on a bearing its load is not small there (the end's mode shapes are not zero).
        The difference is a change of the modal state at the sample after ``t_c``; its free
        response (the recurrence with no load) is what is returned, to be added to the response
        to the sampled loads (the bridge is linear and its loads are measured).

        Parameters
        ----------
        modes : ModalBasis
            The beam's modes (:func:`vbisi.model.bridge.modal_basis`).
        V : ndarray, shape (n_steps, 2)
            Each axle's contact force, N (the loads of the response it is added to).
        phi : list of two ndarray (n_steps, n_modes), optional
            The mode shapes under each axle at the samples (default: from the bridge positions).

        Returns
        -------
        Response
            Modal displacement, velocity and acceleration, each (n_steps, n_modes).
        """
        known, dt = self.known, self.dt
        exact = self.bridge_integration == "exact"
        n_steps, n = V.shape[0], modes.w2.size
        if phi is None:
            phi = [S @ modes.Phi for S in self._shapes()]
        dx, dv = np.zeros((n_steps, n)), np.zeros((n_steps, n))
        if not self._crossings:
            return Response(dx, dv, np.zeros((n_steps, n)))
        ends = {
            node: shape_matrix(np.array([node * known.length / known.n_elements]), known.length,
                               known.n_elements, known.rigid_nodes)[0] @ modes.Phi
            for node in self._ends
        }  # fmt: skip
        w = np.zeros((n, n_steps, 2))
        for c in self._crossings:
            s = c.step + 1 if c.entering else c.step  # the sample with the axle on the deck
            gx, gv = joint_kicks(modes.w2, modes.cm, dt, exact, c.fraction, c.entering,
                                 phi[c.axle][s], ends[c.node])  # fmt: skip
            w[:, c.step + 1, 0] += gx * V[s, c.axle]
            w[:, c.step + 1, 1] += gv * V[s, c.axle]
        j0 = self._crossings[0].step + 1
        A = modal_coefficients(modes.w2, modes.cm, dt, exact)[:4].T.reshape(n, 2, 2)
        state = linear_recurrence(A, w[:, j0:])
        dx[j0:], dv[j0:] = state[..., 0].T, state[..., 1].T
        return Response(dx, dv, -modes.cm * dv - modes.w2 * dx)

    @property
    def bridge_x(self) -> np.ndarray:
        """Axle positions the bridge sees, (n_steps, 2), m: the measured ones unless moved
        (:meth:`with_offset`, :meth:`with_bridge_positions`, :meth:`with_nuisance`)."""
        return self.measurement.x + self.offset if self._xb is None else self._xb

    @property
    def axle_shapes(self) -> list:
        """Sparse shape-function matrices at the axles as the bridge sees them (:attr:`bridge_x`),
        (n_steps, n_free) each (4 entries a row), axle 1 first (the objective's own: do not modify)."""
        return self._shapes()

    def _shapes(self) -> list:
        """:attr:`axle_shapes`, built on first use (sparse: a dense BLAS product here is slow
        and thread-contended)."""
        if self._S is None:
            k, x = self.known, self.bridge_x
            self._S = [
                scipy.sparse.csr_matrix(shape_matrix(x[:, i], k.length, k.n_elements, k.rigid_nodes))
                for i in range(2)
            ]
        return self._S

    @single_threaded
    def _evaluate(self, theta: np.ndarray) -> _Evaluation | None:
        self.nfev += 1
        theta = np.asarray(theta, dtype=float)
        if not self.feasible(theta):
            return None
        vehicle, beam = unpack(theta, self.known)
        profile, q, modes = self._bridge(vehicle, beam)
        if self.input == "direct" and not vehicle.tyre_damped:
            # Linear combination of the pre-filtered basis: only the bridge part is filtered here.
            coef = _input_coefficients(vehicle)
            veh_part = self._u_basis_f[0] @ coef[0] - self._u_basis_f[1] @ coef[1]
            br = self._interp[0] @ profile[:, 0] - self._interp[1] @ profile[:, 1]
            residual = veh_part - self.filter(br)
            u = np.column_stack([self._u_basis[i] @ coef[i] for i in range(2)])
        else:
            u = self._input(vehicle)
            r = u - profile
            residual = self.filter(self._interp[0] @ r[:, 0] - self._interp[1] @ r[:, 1])
            if self.input == "direct":
                h = self.lag_modes(vehicle)
                lag = np.column_stack(
                    [self.filter(self._interp[0] @ h[:, 0]), self.filter(self._interp[1] @ h[:, 1])]
                )
                residual = project_lag_modes(residual, lag)
        return _Evaluation(u, u - profile, profile, q, modes, ar_whiten(residual, self.whitening))

    @single_threaded
    def with_accelerations(self, acc: np.ndarray, *, gravity: float | None = None) -> Objective:
        """The same objective on other accelerations (same axle positions, grid and filter).

        Reuses every operator that depends only on the positions, so it is much cheaper than a
        new :class:`Objective`; used to propagate noise realisations (:mod:`vbisi.inverse.noise`). The
        copy evaluates on the plain path (a compiled path would cost more to build than one
        evaluation saves).
        """
        new = copy.copy(self)
        new.measurement = dataclasses.replace(self.measurement, acc=acc)
        new.gravity = self.gravity if gravity is None else float(gravity)
        new.backend = "numpy"
        new._fast = None
        new.nfev = 0
        new._prepare_data(new.measurement.acc)
        return new

    def with_offset(self, offset: float) -> Objective:
        """The same objective with both axles ``offset`` metres further along than measured.

        A common along-track position error (a GPS bias) only moves where the bridge is
        relative to the axles: the shape functions at the axles and the on-bridge window
        change, the road part is the same on the same grid (shifting the grid with the
        positions would give the same values at shifted nodes). So only the bridge sees
        ``x + offset``; the grid, interpolation and vehicle basis are shared with ``self``
        (on a deck end on a bearing the axles' acceleration jumps move with the crossings,
        so there the vehicle basis is integrated again: :attr:`crossings`). Exactly the
        objective of positions ``x + offset`` up to that relabelling of the grid. Offsets add
        up (on top of this objective's :attr:`bridge_x`).

        Parameters
        ----------
        offset : float
            m (positive: the axles were further on the bridge than the positions say).
        """
        offset = float(offset)
        new = self.with_bridge_positions(self.bridge_x + offset)
        new.offset = self.offset + offset
        return new

    def with_bridge_positions(self, x: np.ndarray) -> Objective:
        """The same objective with the bridge seeing the axles at ``x`` (grid and road unchanged).

        The general form of :meth:`with_offset`: any position error that only moves where the
        bridge is relative to the axles (an offset, a GPS latency, a distance scale; see
        :func:`bridge_positions`). Only the shape functions at the axles and the on-bridge
        window are rebuilt (:meth:`vbisi.inverse.compiled.FastResidual.with_bridge_positions`).

        Parameters
        ----------
        x : ndarray, shape (n_steps, 2)
            Front and rear axle positions the bridge sees, m.
        """
        x = np.asarray(x, dtype=float)
        if x.shape != self.measurement.x.shape or not np.all(np.isfinite(x)):
            raise InputError(
                f"bridge positions must be finite with shape {self.measurement.x.shape}, got {x.shape}",
                field="x",
            )
        new = copy.copy(self)
        new._xb = x
        new._S = None  # the plain path's shape matrices, built on first use (_shapes)
        k = self.known
        new._crossings = deck_end_crossings(x, k.length, k.n_elements, self._ends)
        if new._crossings != self._crossings:  # the axles' jumps at the joints moved in time
            new._prepare_data(new.measurement.acc)
        new._fast = None if self._fast is None else self._fast.with_bridge_positions(x, new)
        new._base_fast = self._base_fast if self._base_fast is not None else self._fast
        new.nfev = 0
        return new

    def with_whitening(self, a: np.ndarray | None) -> Objective:
        """The same objective with the residual prewhitened by AR coefficients ``a`` (None: off).

        Shares every precomputed operator (and the compiled path) with ``self``; only the
        last, linear stage of the residual changes (:func:`vbisi.inverse.signals.ar_whiten`).
        """
        a = None if a is None else np.asarray(a, dtype=float).copy()
        new = copy.copy(self)
        new.whitening = a
        new._fast = None if self._fast is None else self._fast.with_whitening(a)
        new._base_fast = None if self._base_fast is None else self._base_fast.with_whitening(a)
        new.nfev = 0
        return new

    def with_positions(
        self, x: np.ndarray, grid_spec: tuple[float, float, float] | None = None, reach: float = 0.0
    ) -> Objective:
        """The objective of axle positions ``x`` on a given road grid (default this one's), whose
        ends may lie up to ``reach`` (m) beyond the positions (:attr:`grid_reach`).

        Unlike :meth:`with_offset` everything is rebuilt (grid interpolation, filter, vehicle
        basis, compiled residual: ~0.1 s): a position error that is not the same at every
        point of the road (a GPS latency under a changing speed, a distance scale) also
        misregisters the front and the rear axle's roads, which only the road part sees.
        Keeping the grid keeps residuals of different corrections comparable.
        """
        if grid_spec is None:
            grid_spec = (float(self.grid[0]), float(self.grid[-1]), float(self.grid[1] - self.grid[0]))
        m = dataclasses.replace(self.measurement, x=np.asarray(x, dtype=float))
        return dataclasses.replace(self, measurement=m, grid_spec=grid_spec, grid_reach=float(reach))

    def nuisance_grid(self, margin: float = 3.0) -> tuple[float, float, float]:
        """This grid less ``margin`` metres at each end (on its nodes): a grid that positions
        corrected by up to ``margin`` still cover (:meth:`with_nuisance`)."""
        g, step = self.grid, float(self.grid[1] - self.grid[0])
        k = int(np.ceil(margin / step - 1e-9))
        if g.size - 2 * k < 8:
            raise InputError(f"the record's road is too short for a {margin:g} m nuisance margin", field="x")
        return float(g[k]), float(g[-1 - k]), step

    def with_nuisance(
        self, offset: float = 0.0, latency: float = 0.0, speed_scale: float = 1.0, *, road: bool = False
    ) -> Objective:
        """The objective of the measured positions corrected by :func:`bridge_positions`.

        Relative to the *measured* positions (not to this objective's :attr:`bridge_x`), so
        that an estimator can try values without composing them. A pure offset with ``road``
        False moves only the bridge (:meth:`with_offset`, exact relabelling); otherwise (a
        latency, a speed scale, or ``road``) the whole objective is rebuilt on the corrected
        positions (:meth:`with_positions`) on :meth:`nuisance_grid` (the same for every
        correction; :class:`~vbisi.errors.InputError` where a correction moves the axles off
        it).
        """
        m = self.measurement
        if not road and latency == 0.0 and speed_scale == 1.0:
            new = self.with_bridge_positions(m.x + float(offset))
            new.offset = float(offset)
            return new
        x = bridge_positions(m.t, m.x, self.known.length, offset, latency, speed_scale)
        return self.with_positions(x, self.nuisance_grid())

    def noise_residuals(self, theta: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """Residuals at ``theta`` of noise-only accelerations (no gravity), one per realisation.

        Row ``k`` is ``with_accelerations(noise[k], gravity=0.0).residual(theta)``: the part of
        the residual that measurement noise ``noise[k]`` adds (the residual is linear in the
        accelerations). For the direct input on the compiled backend the realisations are
        integrated together, each one's input profile is formed at ``theta`` before it is
        interpolated and filtered (both are linear), and the bridge part is the compiled one
        under the noise's contact forces.

        Parameters
        ----------
        theta : ndarray, shape (12 + Ne,)
        noise : ndarray, shape (K, n_steps, 4)
            Acceleration noise realisations, m/s^2.

        Returns
        -------
        ndarray, shape (K, m)
        """
        noise = np.asarray(noise, dtype=float)
        if noise.ndim != 3 or noise.shape[1:] != self.measurement.acc.shape:
            raise InputError(
                f"noise must have shape (K, {self.measurement.n_steps}, 4), got {noise.shape}", field="noise"
            )
        if self.backend != "numba" or self.input != "direct":
            return np.array([self.with_accelerations(n, gravity=0.0).residual(theta) for n in noise])
        if not self.feasible(theta):
            return np.full((noise.shape[0], self.grid.size), np.inf)
        # Time on the last axis: the running sums of the integration are contiguous there.
        acc_t = np.ascontiguousarray(np.swapaxes(noise, 1, 2))  # (K, 4, n_steps)
        vel_t, disp_t = integrate_across_jumps(acc_t, self.dt, self._jumps(), axis=-1, channel_axis=1)
        basis = _input_basis(acc_t, vel_t, disp_t, axis=1)  # per axle (K, 4, n_steps)
        vehicle = unpack(theta, self.known)[0]
        coef = _input_coefficients(vehicle)
        # Interpolation and filter are linear: combine the basis first, filter once per axle pair.
        u = np.stack([np.einsum("kcn,c->nk", basis[i], coef[i]) for i in range(2)], axis=1)
        for i, (cu, ku) in enumerate(((vehicle.cu1, vehicle.ku1), (vehicle.cu2, vehicle.ku2))):
            if cu:  # the damped tyre's lag (linear too), on each realisation
                u[:, i] = tyre_lag(u[:, i] + cu / ku * vel_t[:, 2 + i].T, cu / ku, self.dt)
        fast = self.fast
        out = np.array(
            [
                fast.input_part(np.ascontiguousarray(u[:, :, j]))
                - fast.bridge_part_on(theta, np.ascontiguousarray(noise[j]), gravity=0.0)
                for j in range(noise.shape[0])
            ]
        )
        if vehicle.tyre_damped:  # the lags' free responses are fitted out, as in the residual
            h = self.lag_modes(vehicle)
            modes = np.column_stack([fast.input_part(np.column_stack([h[:, 0], 0 * h[:, 0]])),
                                     fast.input_part(np.column_stack([0 * h[:, 1], h[:, 1]]))])  # fmt: skip
            out = project_lag_modes(out, modes)
        return out

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_fast"] = None  # compiled state is rebuilt where the objective is unpickled
        state["_base_fast"] = None
        state["_steady"] = None  # and so is the Kalman set-up (a copy of the record)
        return state

    @property
    def fast(self):
        """The compiled :class:`vbisi.inverse.compiled.FastResidual` of this objective (built on first
        use)."""
        if self._fast is None:
            from vbisi.inverse.compiled import FastResidual

            if self._base_fast is not None:  # a moved copy of an objective that had one
                self._fast = self._base_fast.with_bridge_positions(self.bridge_x, self)
            else:
                base = self if self.input == "direct" else dataclasses.replace(self, input="direct")
                self._fast = FastResidual(base)
                if self._xb is not None or self.offset != 0.0:
                    self._fast = self._fast.with_bridge_positions(self.bridge_x, self)
        return self._fast

    @single_threaded
    def _kalman_residual(self, theta: np.ndarray) -> np.ndarray:
        # The filter's whole-record products are small: threaded BLAS would only add waits.
        vehicle, _ = unpack(theta, self.known)
        return self.fast.input_part(self._input(vehicle)) - self.fast.bridge_part(theta)

    def residual(self, theta: np.ndarray) -> np.ndarray:
        """The filtered residual ``F(R1 - R2)`` on the grid, shape (m,); all inf if infeasible."""
        if self.backend == "numba":
            theta = np.asarray(theta, dtype=float)
            self.nfev += 1
            if theta.shape != (len(self.names),) or not self.feasible(theta):
                return np.full(self.grid.size, np.inf)
            if self.input == "direct":
                return self.fast.residual(theta)
            return self._kalman_residual(theta)
        ev = self._evaluate(theta)
        if ev is None:
            return np.full(self.grid.size, np.inf)
        return ev.residual

    def residuals(self, thetas: np.ndarray) -> np.ndarray:
        """Residuals of several theta at once, shape (k, m) (in parallel for the direct input)."""
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        if self.backend == "numba" and self.input == "direct" and thetas.shape[1] == len(self.names):
            self.nfev += thetas.shape[0]
            return self.fast.residuals(thetas)
        return np.array([self.residual(t) for t in thetas])

    def __call__(self, theta: np.ndarray) -> float:
        """J(theta) = sum of squared filtered residual (Eq. 46); inf if infeasible."""
        r = self.residual(theta)
        if not np.all(np.isfinite(r)):
            return np.inf
        return float(r @ r)

    # ------------------------------------------------------------------ estimates

    def road(self, theta: np.ndarray) -> RoadEstimate:
        """Road under the front and rear axle on the grid, for parameters theta.

        Integration constants are unknown, so each road is returned with its trend of the
        residual filter's degree removed (its mean when ``detrend_degree`` is 0 or None): the
        polynomials in x and in the axle's own time ``t_i(x)`` (the same at constant speed).
        """
        ev = self._evaluate(theta)
        if ev is None:
            raise InputError("infeasible parameter vector", field="theta")
        R = []
        for i in range(2):
            Q = self.road_trend_basis(i)
            r = self._interp[i] @ ev.r[:, i]
            R.append(r - Q @ (Q.T @ r))
        return RoadEstimate(self.grid.copy(), R[0], R[1])

    def road_trend_basis(self, axle: int) -> np.ndarray:
        """Orthonormal columns (m, k) of the trend :meth:`road` removes from axle ``axle``'s road.

        Polynomials in x of degree ``detrend_degree`` (at least the mean) and in the axle's
        time ``t_i(x)`` (inside the first at constant speed). Remove the same from a true road
        on the grid to compare it with the estimate.
        """
        deg = 0 if not self.detrend_degree else self.detrend_degree
        return trend_basis(self.grid.size, deg, self._time_trend((axle,)))

    def bridge(self, theta: np.ndarray) -> BridgeEstimate:
        """Bridge response (mid-span and under each axle) for parameters theta."""
        ev = self._evaluate(theta)
        if ev is None:
            raise InputError("infeasible parameter vector", field="theta")
        Phi = ev.modes.Phi
        phi_mid = self._S_mid @ Phi
        return BridgeEstimate(self.measurement.t, ev.q.x @ phi_mid, ev.profile, ev.q.a @ phi_mid)

    def input_profile(self, theta: np.ndarray) -> np.ndarray:
        """Estimated input profile under each axle, shape (n_steps, 2), m (up to a constant)."""
        ev = self._evaluate(theta)
        if ev is None:
            raise InputError("infeasible parameter vector", field="theta")
        return ev.u
