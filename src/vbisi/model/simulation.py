"""Coupled vehicle-bridge forward simulation (paper Sec. 4.4 and 4.6.2).

The vehicle is integrated by Newmark-beta and the bridge mode by mode over the whole run, and
the two are iterated: vehicle on ``u = r + bridge profile`` -> contact forces (Eq. 25) ->
bridge -> new bridge profile under the axles (Eq. 24) -> vehicle again, until the relative
change of the vehicle displacement history (Eq. 54) is at most ``tol``. The bridge's modes take
the exact one-step recurrence for contact forces linear between samples
(:func:`vbisi.model.integration.exact_modal`, the identification model's; no period error), or with
``bridge_integration="newmark"`` modal Newmark, whose fixed point is the monolithic Newmark
solution of the coupled equations. Where a deck end stands on a bearing (no rigid support), the
input under a tyre steps by the end's deflection as the wheel enters or leaves the deck, between
two samples: both integrations get the exact difference over that interval as a change of state
at the sample after (:mod:`vbisi.model.steps`); on rigid supports nothing changes.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vbisi.base.blas import single_threaded
from vbisi.base.heap import reserve_heap
from vbisi.errors import ConvergenceError, InputError
from vbisi.model.bridge import ModalBasis, modal_basis
from vbisi.model.integration import MODAL_METHODS, ModalIntegrator, NewmarkIntegrator, Response
from vbisi.model.params import GRAVITY, Beam
from vbisi.model.steps import (
    Crossing,
    VehicleSteps,
    deck_end_crossings,
    free_ends,
    joint_kicks,
)

if TYPE_CHECKING:
    from vbisi.model.road import RoadProfile
from vbisi.model.vehicle import VehicleMatrices


@dataclass(frozen=True)
class Trajectory:
    """The front axle's trajectory.

    Attributes
    ----------
    t : ndarray, shape (n_steps,)
        Time, s, uniform step ``dt`` from 0.
    x : ndarray, shape (n_steps,)
        Front axle position, m (bridge entrance at 0).
    speed : ndarray, shape (n_steps,)
        Front axle speed dx/dt, m/s.
    """

    t: np.ndarray
    x: np.ndarray
    speed: np.ndarray

    @property
    def dt(self) -> float:
        """Time step, s."""
        return float(self.t[1] - self.t[0])


def constant_speed_path(
    speed: float, dt: float, x_start: float, x_end: float, wheelbase: float = 0.0
) -> Trajectory:
    """Constant speed from ``x_start`` until the rear axle reaches ``x_end``.

    Parameters
    ----------
    speed : float
        m/s, > 0.
    dt : float
        Time step, s.
    x_start : float
        Front axle at ``t = 0``, m.
    x_end : float
        The run ends at the first step where the rear axle (``wheelbase`` behind) is at or past
        ``x_end``, m.
    wheelbase : float
        Distance from the front to the last axle, m.
    """
    if not speed > 0:
        raise InputError(f"must be > 0, got {speed!r}", field="speed")
    if not dt > 0:
        raise InputError(f"must be > 0, got {dt!r}", field="dt")
    distance = x_end + wheelbase - x_start
    if not distance > 0:
        raise InputError(
            f"x_end ({x_end}) must lie ahead of the rear axle's start ({x_start - wheelbase})",
            field="x_end",
        )
    n_steps = int(np.ceil(distance / (speed * dt) - 1e-9)) + 1
    t = np.arange(n_steps) * dt
    return Trajectory(t, x_start + speed * t, np.full(n_steps, float(speed)))


MIN_SPEED = 1.0
"""Default lowest front-axle speed of a crossing, m/s (a slower truck counts as stopped)."""


@dataclass(frozen=True)
class SpeedProfile:
    """Front-axle speed as a function of its position, at piecewise constant acceleration.

    Between consecutive knots ``(x[k], v[k])`` the truck brakes or accelerates evenly, so
    ``v^2`` is linear in ``x`` (acceleration ``(v[k+1]^2 - v[k]^2) / (2 (x[k+1] - x[k]))``);
    before the first knot and after the last the speed is constant. One knot: constant speed.

    Attributes
    ----------
    x : tuple of float
        Front-axle positions, m, strictly increasing.
    v : tuple of float
        Speeds there, m/s (a value <= 0 means the truck stops; paths reject it).
    """

    x: tuple[float, ...]
    v: tuple[float, ...]

    def __post_init__(self):
        x = tuple(float(a) for a in np.atleast_1d(self.x))
        v = tuple(float(a) for a in np.atleast_1d(self.v))
        if len(x) != len(v) or not x:
            raise InputError(
                f"needs as many positions as speeds, got {len(x)} and {len(v)}", field="speed_at"
            )
        if not all(np.isfinite(x)) or not all(np.isfinite(v)):
            raise InputError("every position and speed must be finite", field="speed")
        if any(b <= a for a, b in itertools.pairwise(x)):
            raise InputError("positions must increase strictly", field="speed_at")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "v", v)

    @classmethod
    def constant_acceleration(
        cls, speed: float, acceleration: float, x_from: float, x_to: float
    ) -> SpeedProfile:
        """``speed`` up to ``x_from``, then ``acceleration`` (m/s^2) until ``x_to`` (front axle).

        VBI-2D's law. Where the truck would stop before ``x_to`` the profile ends at the stop
        with speed 0 (a path rejects it, naming where the speed falls below its minimum).
        """
        if not x_to > x_from:
            raise InputError(f"must lie ahead of accel_from ({x_from:g} m), got {x_to:g}", field="accel_to")
        v2 = speed * speed + 2.0 * acceleration * (x_to - x_from)
        if v2 > 0:
            return cls((x_from, x_to), (speed, float(np.sqrt(v2))))
        return cls((x_from, x_from + speed * speed / (-2.0 * acceleration)), (speed, 0.0))

    def _segments(self, x_start: float, x_stop: float):
        """Breakpoints ``xs``, speeds ``vs`` and accelerations ``acc`` over [x_start, x_stop]."""
        kx, kv = np.asarray(self.x), np.asarray(self.v)
        xs = np.unique(np.r_[x_start, kx[(kx > x_start) & (kx < x_stop)], x_stop])
        vs = self.speed_at(xs)
        acc = np.zeros(xs.size - 1)
        for j in range(xs.size - 1):
            mid = 0.5 * (xs[j] + xs[j + 1])
            k = np.searchsorted(kx, mid) - 1
            if 0 <= k < kx.size - 1:
                acc[j] = (kv[k + 1] ** 2 * np.sign(kv[k + 1]) - kv[k] ** 2 * np.sign(kv[k])) / (
                    2.0 * (kx[k + 1] - kx[k])
                )
        return xs, vs, acc

    def speed_at(self, x: np.ndarray) -> np.ndarray:
        """Speed at front-axle positions ``x``, m/s (``v^2`` interpolated linearly; <= 0: stopped)."""
        kx, kv = np.asarray(self.x), np.asarray(self.v)
        v2 = np.interp(np.asarray(x, dtype=float), kx, kv * np.abs(kv))
        return np.sign(v2) * np.sqrt(np.abs(v2))


def profile_path(
    profile: SpeedProfile,
    dt: float,
    x_start: float,
    x_end: float,
    wheelbase: float = 0.0,
    min_speed: float = MIN_SPEED,
) -> Trajectory:
    """The front axle's path under a speed profile, from ``x_start`` until the rear axle reaches ``x_end``.

    Exact for the profile's law: on each segment of constant acceleration ``a`` from
    ``(x_j, v_j)`` at time ``t_j``, ``x = x_j + v_j s + a s^2 / 2`` and ``v = v_j + a s`` with
    ``s = t - t_j``; the knot times are ``t_{j+1} = t_j + 2 (x_{j+1} - x_j) / (v_j + v_{j+1})``.

    Parameters
    ----------
    profile : SpeedProfile
    dt : float
        Time step, s.
    x_start : float
        Front axle at ``t = 0``, m.
    x_end : float
        The run ends at the first step where the rear axle (``wheelbase`` behind) is at or past
        ``x_end``, m.
    wheelbase : float
        Distance from the front to the last axle, m.
    min_speed : float
        Lowest speed allowed anywhere on the run, m/s.

    Raises
    ------
    InputError
        If the speed falls below ``min_speed`` (a truck stopping or reversing) before the end,
        naming the time and the front axle's position where it does.
    """
    if not dt > 0:
        raise InputError(f"must be > 0, got {dt!r}", field="dt")
    if not min_speed > 0:
        raise InputError(f"must be > 0, got {min_speed!r}", field="min_speed")
    x_stop = x_end + wheelbase
    if not x_stop > x_start:
        raise InputError(
            f"x_end ({x_end}) must lie ahead of the rear axle's start ({x_start - wheelbase})",
            field="x_end",
        )
    xs, vs, acc = profile._segments(x_start, x_stop)
    # Extend by one step's travel at the end speed, so that the last sample lies at/after x_stop.
    ts = np.zeros(xs.size)
    for j in range(xs.size - 1):
        if vs[j] < min_speed or vs[j + 1] < min_speed:
            a, v0 = acc[j], max(vs[j], 0.0)
            if vs[j] < min_speed:  # only at the start
                xc, tc = xs[j], ts[j]
            else:  # v^2 linear in x: where it reaches min_speed^2, and the time it takes
                xc = xs[j] + (min_speed**2 - v0**2) / (2.0 * a)
                tc = ts[j] + 2.0 * (xc - xs[j]) / (v0 + min_speed)
            stop = "stops" if min(vs[j + 1], vs[j]) <= 0 else "slows down"
            raise InputError(
                f"the vehicle {stop}: its speed falls below min_speed = {min_speed:g} m/s at "
                f"t = {tc:.4g} s, front axle at x = {xc:.4g} m",
                field="speed",
            )
        ts[j + 1] = ts[j] + 2.0 * (xs[j + 1] - xs[j]) / (vs[j] + vs[j + 1])
    n_steps = int(np.ceil(ts[-1] / dt - 1e-9)) + 1
    if n_steps > 5_000_000:
        raise InputError(f"the run would take {n_steps:.3g} time steps (more than 5e6)", field="speed")
    t = np.arange(n_steps) * dt
    j = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, xs.size - 1)
    a = np.r_[acc, 0.0][j]  # beyond the end: constant speed
    s = t - ts[j]
    x = xs[j] + vs[j] * s + 0.5 * a * s * s
    return Trajectory(t, x, vs[j] + a * s)


def accelerating_path(
    speed0: float, acceleration: float, dt: float, x_start: float, n_steps: int
) -> Trajectory:
    """Constant acceleration from ``speed0`` at ``x_start`` for ``n_steps`` steps."""
    t = np.arange(n_steps) * dt
    return Trajectory(t, x_start + speed0 * t + 0.5 * acceleration * t * t, speed0 + acceleration * t)


@dataclass(frozen=True)
class SimulationResult:
    """A simulated crossing. Time is on axis 0 of every array.

    Attributes
    ----------
    t : ndarray, shape (n_steps,)
        Time, s.
    x_axles : ndarray, shape (n_steps, n_axles)
        Axle positions, m.
    z, zd, zdd : ndarray, shape (n_steps, n_dof)
        Vehicle displacement (m), velocity (m/s), acceleration (m/s^2), noise-free.
    u : ndarray, shape (n_steps, n_axles)
        Input profile (road plus bridge profile), m.
    r : ndarray, shape (n_steps, n_axles)
        Road elevation under each axle, m.
    bridge_profile : ndarray, shape (n_steps, n_axles)
        Bridge deflection under each axle, m (zero off the bridge).
    V : ndarray, shape (n_steps, n_axles)
        Axle force on the bridge, N, gravity included, downward negative.
    q : ndarray, shape (n_steps, n_modes)
        Bridge modal displacements (``y = Phi @ q``).
    y_mid : ndarray, shape (n_steps,)
        Bridge mid-span deflection (at :attr:`vbisi.model.params.Beam.midspan`), m, up positive.
    modes : ModalBasis
        The bridge's modes.
    iterations : int
        Coupling iterations (bridge solves) to convergence.
    residuals : tuple of float
        Eq. 54's relative change after each iteration.
    wall_s : float
        Wall time of the simulation, s.
    speed : ndarray, shape (n_steps,) or None
        Speed of the vehicle (every axle), m/s, from the path.
    """

    t: np.ndarray
    x_axles: np.ndarray
    z: np.ndarray
    zd: np.ndarray
    zdd: np.ndarray
    u: np.ndarray
    r: np.ndarray
    bridge_profile: np.ndarray
    V: np.ndarray
    q: np.ndarray
    y_mid: np.ndarray
    modes: ModalBasis
    iterations: int
    residuals: tuple[float, ...]
    wall_s: float
    speed: np.ndarray | None = None

    def nodal_displacements(self) -> np.ndarray:
        """Bridge free-DOF displacement history ``y = q Phi^T``, shape (n_steps, n_free)."""
        return self.q @ self.modes.Phi.T


def bridge_modal_response(
    modes: ModalBasis,
    x_axles: np.ndarray,
    forces: np.ndarray,
    dt: float,
    *,
    phi: np.ndarray | None = None,
    method: str = "exact",
):
    """Bridge response to moving point forces (no coupling), mode by mode.

    Parameters
    ----------
    modes : ModalBasis
    x_axles : ndarray, shape (n_steps, n_axles)
        Load positions, m.
    forces : ndarray, shape (n_steps, n_axles)
        Forces, N, up positive.
    dt : float
        Time step, s.
    phi : ndarray, shape (n_steps, n_axles, n_modes), optional
        ``modes.at(x_axles)``, when already computed.
    method : {"exact", "newmark"}
        :func:`vbisi.model.integration.modal_response`: the exact one-step recurrence of each mode for a
        force linear between samples (default), or average-acceleration Newmark.

    Returns
    -------
    q : Response
        Modal displacement, velocity and acceleration, each (n_steps, n_modes).
    profile : ndarray, shape (n_steps, n_axles)
        Bridge deflection under each load, m.
    """
    if phi is None:
        phi = modes.at(x_axles)
    return _bridge_pass(ModalIntegrator(modes.w2, modes.cm, dt, method), phi, forces)


def _bridge_pass(bridge: ModalIntegrator, phi: np.ndarray, forces: np.ndarray):
    """:func:`bridge_modal_response` with the modes' integrator and shapes under the loads."""
    q = bridge(np.einsum("kim,ki->km", phi, forces))
    return q, np.einsum("kim,km->ki", phi, q.x)


@single_threaded
def simulate(
    vehicle: VehicleMatrices,
    beam: Beam,
    road: RoadProfile,
    path: Trajectory,
    *,
    tol: float = 1e-6,
    max_iter: int = 100,
    road_rate: str = "exact",
    bridge_integration: str = "exact",
    callback: Callable[[int, float], None] | None = None,
) -> SimulationResult:
    """Simulate a vehicle crossing a bridge, with vehicle-bridge interaction.

    Parameters
    ----------
    vehicle : VehicleMatrices
        The vehicle (see :mod:`vbisi.model.vehicle`); its static loads carry the gravity used.
    beam : Beam
        The bridge, spanning ``0 <= x <= beam.length``.
    road : RoadProfile
        Road elevation along the path, on and off the bridge, m; must cover every axle position.
    path : Trajectory
        Front axle trajectory on a uniform time grid.
    tol : float
        Convergence threshold of Eq. 54.
    max_iter : int
        Most coupling iterations before :class:`~vbisi.errors.ConvergenceError`.
    road_rate : {"exact", "backward"}
        Only for vehicles with a damper to the road (``Cu != 0``, e.g. tyre damping): the road's
        rate under an axle as ``R'(x) x'`` ("exact") or as the backward difference of the sampled
        heights ``(r_k - r_{k-1})/dt`` ("backward", VBI-2D's convention and scheme). With
        "exact" the damper's impulse over each step is integrated exactly (``Cu (u_k -
        u_{k-1})``) and the accelerations hold the rate at the samples; the rate includes the
        bridge's, ``N(x) . y' + x' N'(x) . y`` (the convective term), either way.
    bridge_integration : {"exact", "newmark"}
        The bridge's modes between samples: the exact one-step recurrence for contact forces
        linear between samples (default; no period error, the identification model's), or
        average-acceleration Newmark (period error ``(w dt)^2 / 12``). The vehicle is always
        integrated by Newmark (the identification integrates its measured accelerations by
        Newmark's kinematic relations and needs no vehicle model in time).
    callback : callable, optional
        ``callback(iteration, residual)`` after each iteration.

    Returns
    -------
    SimulationResult

    Notes
    -----
    Initial state (docs/interface.md): the vehicle at rest in static equilibrium on the input under
    its axles at ``t = 0``, ``K z0 = Ku u0``; the bridge at rest and undeformed. Off the bridge
    the shape functions vanish, so an axle there loads nothing and sees no bridge profile.

    A wheel enters or leaves the deck at its crossing time between samples (positions linear
    between them). At a deck end on a bearing its input steps there by the end's deflection:
    the vehicle's Newmark gets the exact response to the step (in ``Ku u``, the bridge's rate
    in ``Cu u'`` and, with ``road_rate="exact"``, the damper's impulse ``Cu * step``) less that
    to the load linear between the samples, and the bridge's recurrence the exact response to
    the axle's load switched at that time, each as a change of state at the sample after
    (:class:`vbisi.model.steps.VehicleSteps`, :func:`vbisi.model.steps.joint_kicks`). A beam
    whose ends are both rigid supports has no step and takes the plain integrations.
    """
    t0 = time.perf_counter()
    if not tol > 0:
        raise InputError(f"must be > 0, got {tol!r}", field="tol")
    dt = path.dt
    # the iteration's history-sized arrays from the allocator's heap, whose freed pages are reused
    reserve_heap(12 * path.t.size * (2 * beam.n_elements + 2) * 8)
    x_axles = path.x[:, None] - vehicle.axle_offsets[None, :]
    speed = path.speed[:, None] * np.ones_like(x_axles)
    r = road.elevation_at(x_axles)
    if road_rate not in ("exact", "backward"):
        raise InputError(f"must be 'exact' or 'backward', got {road_rate!r}", field="road_rate")
    if bridge_integration not in MODAL_METHODS:
        raise InputError(
            f"must be one of {', '.join(MODAL_METHODS)}, got {bridge_integration!r}",
            field="bridge_integration",
        )
    rd = np.zeros_like(r)
    if vehicle.has_input_rate and road_rate == "exact":
        rd = road.slope_at(x_axles) * speed
    elif vehicle.has_input_rate:
        rd[1:] = np.diff(r, axis=0) / dt
    modes = modal_basis(beam)
    if vehicle.has_input_rate:
        phi, dphi = modes.at(x_axles, derivative=True)
    else:
        phi, dphi = modes.at(x_axles), None

    rate_map = np.linalg.solve(vehicle.M, vehicle.Cu) if vehicle.has_input_rate else None
    # the same vehicle and bridge are integrated once per iteration: their matrices built once
    newmark = NewmarkIntegrator(vehicle.M, vehicle.C, vehicle.K, dt)
    bridge = ModalIntegrator(modes.w2, modes.cm, dt, bridge_integration)
    joints = _Joints.at(vehicle, beam, modes, x_axles, phi, dt, road_rate, bridge_integration)

    def vehicle_pass(u, ud, kicks=None):
        z0 = vehicle.static_displacement(u[0])
        v0 = np.zeros(vehicle.n_dof)
        if rate_map is None:
            return newmark(u @ vehicle.Ku.T, z0, v0, kicks)
        # A damper to the road ("exact" rate): its load's step integral is Cu (u_k - u_{k-1})
        # exactly, whatever u' does between samples (on a road of linear segments it jumps at
        # every knot). Newmark's state depends on the load only through f_{k-1} + f_k, so the rate
        # is replaced by the one whose trapezoid gives those increments; the accelerations are
        # then put back on the true rate at each sample (the equation of motion holds there with
        # u'_k). "backward" keeps VBI-2D's scheme: Newmark on the backward-difference rate.
        ue = _increment_rate(u, ud[0], dt) if road_rate == "exact" else ud
        resp = newmark(u @ vehicle.Ku.T + ue @ vehicle.Cu.T, z0, v0, kicks)
        return Response(resp.x, resp.v, resp.a + (ud - ue) @ rate_map.T)

    def bridge_pass(V):
        if joints is None:
            return _bridge_pass(bridge, phi, V)
        q = bridge(np.einsum("kim,ki->km", phi, V), kicks=joints.bridge_kicks(V))
        return q, np.einsum("kim,km->ki", phi, q.x)

    u, ud = r, rd
    resp = vehicle_pass(u, ud)
    residuals: list[float] = []
    for it in range(1, max_iter + 1):
        V = vehicle.contact_forces(resp.a)
        q = profile = None  # the last pass's bridge response, freed before the next is made
        q, profile = bridge_pass(V)
        u = r + profile
        if vehicle.has_input_rate:
            ud = rd + np.einsum("kim,km->ki", phi, q.v)
            ud = ud + speed * np.einsum("kim,km->ki", dphi, q.x)
        kicks = None
        if joints is not None:  # the steps at the deck's free ends, from the bridge's new profile
            kicks = joints.steps.kicks(profile, ud - rd if vehicle.has_input_rate else None)
        new = vehicle_pass(u, ud, kicks)
        norm = np.linalg.norm(new.x)
        eps = float(np.linalg.norm(new.x - resp.x) / norm) if norm > 0 else 0.0
        resp = new
        residuals.append(eps)
        if callback is not None:
            callback(it, eps)
        if eps <= tol:
            break
    else:
        raise ConvergenceError(
            f"vehicle-bridge coupling did not converge in {max_iter} iterations "
            f"(last relative change {residuals[-1]:.3g} > tol {tol:g})"
        )
    V = vehicle.contact_forces(resp.a)
    q, profile = bridge_pass(V)
    y_mid = q.x @ modes.at(np.array([beam.midspan]))[0]
    return SimulationResult(
        t=path.t,
        x_axles=x_axles,
        z=resp.x,
        zd=resp.v,
        zdd=resp.a,
        u=r + profile,
        r=r,
        bridge_profile=profile,
        V=V,
        q=q.x,
        y_mid=y_mid,
        modes=modes,
        iterations=len(residuals),
        residuals=tuple(residuals),
        wall_s=time.perf_counter() - t0,
        speed=np.asarray(path.speed, dtype=float),
    )


@dataclass(frozen=True)
class _Joints:
    """The wheels' steps at the deck's free ends (:mod:`vbisi.model.steps`) of one simulation.

    Attributes
    ----------
    steps : VehicleSteps
        The vehicle's state changes after each crossing.
    crossings : tuple of Crossing
    bridge_unit : tuple of (int, int, int, ndarray, ndarray)
        Per crossing: the sample after it, the sample its axle is on the deck, the axle, and the bridge's
        modal state change per newton there (:func:`vbisi.model.steps.joint_kicks`).
    """

    steps: VehicleSteps
    crossings: tuple[Crossing, ...]
    bridge_unit: tuple[tuple[int, int, int, np.ndarray, np.ndarray], ...]

    @classmethod
    def at(cls, vehicle, beam, modes, x_axles, phi, dt, road_rate, method) -> _Joints | None:
        """The joints of a crossing, or None where no axle passes a free deck end (every rigid
        support's beam: the simulation then is the plain one, bit for bit)."""
        ends = free_ends(beam.n_elements, beam.rigid_nodes)
        crossings = deck_end_crossings(x_axles, beam.length, beam.n_elements, ends) if ends else ()
        if not crossings:
            return None
        steps = VehicleSteps(
            vehicle.M, vehicle.C, vehicle.K, vehicle.Ku, vehicle.Cu, crossings, dt, road_rate
        )
        unit = []
        for c in crossings:
            on = c.step + 1 if c.entering else c.step
            if c.step + 1 >= x_axles.shape[0]:
                continue
            end = modes.at(np.array([0.0 if c.node == 0 else beam.length]))[0]
            dq, dv = joint_kicks(
                modes.w2, modes.cm, dt, method == "exact", c.fraction, c.entering, phi[on, c.axle], end
            )
            unit.append((c.step + 1, on, c.axle, dq, dv))
        return cls(steps, crossings, tuple(unit))

    def bridge_kicks(self, V: np.ndarray) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """The bridge's modal state changes for the contact forces ``V`` (n_steps, n_axles), N."""
        out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for k, on, axle, dq, dv in self.bridge_unit:
            gq, gv = out.get(k, (0.0, 0.0))
            out[k] = (gq + dq * V[on, axle], gv + dv * V[on, axle])
        return out


def _increment_rate(u: np.ndarray, ud0: np.ndarray, dt: float) -> np.ndarray:
    """The rate ``v`` with ``v_0 = ud0`` and ``dt (v_{k-1} + v_k) / 2 = u_k - u_{k-1}``, (n_steps, m)."""
    du = 2.0 * np.diff(u, axis=0) / dt
    sign = np.where(np.arange(1, u.shape[0]) % 2 == 0, 1.0, -1.0)[:, None]
    # v_k = (-1)^k (v_0 + sum_{j<=k} (-1)^j du_j)
    acc = np.cumsum(sign * du, axis=0)
    v = np.empty_like(u)
    v[0] = ud0
    v[1:] = sign * (ud0[None, :] + acc)
    return v


def add_noise(acc: np.ndarray, rms: float | np.ndarray, rng: np.random.Generator | int) -> np.ndarray:
    """Measured accelerations: ``acc`` plus white Gaussian noise of standard deviation ``rms``.

    Parameters
    ----------
    acc : ndarray, shape (n_steps, n_channels)
        m/s^2.
    rms : float or ndarray, shape (n_channels,)
        Noise standard deviation per channel, m/s^2.
    rng : numpy.random.Generator or int
        The noise source (an int seeds a new generator).
    """
    rng = np.random.default_rng(rng)  # a Generator is returned as it is
    rms = np.broadcast_to(np.asarray(rms, dtype=float), (acc.shape[1],))
    return acc + rng.standard_normal(acc.shape) * rms


__all__ = [
    "GRAVITY",
    "MIN_SPEED",
    "SimulationResult",
    "SpeedProfile",
    "Trajectory",
    "accelerating_path",
    "add_noise",
    "bridge_modal_response",
    "constant_speed_path",
    "profile_path",
    "simulate",
]
