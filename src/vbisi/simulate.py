"""Coupled vehicle-bridge forward simulation (paper Sec. 4.4 and 4.6.2).

The vehicle and the bridge are each integrated by Newmark-beta over the whole run, and the two
are iterated: vehicle on ``u = r + bridge profile`` -> contact forces (Eq. 25) -> bridge
(modal Newmark) -> new bridge profile under the axles (Eq. 24) -> vehicle again, until the
relative change of the vehicle displacement history (Eq. 54) is at most ``tol``. The fixed
point is the monolithic Newmark solution of the coupled equations.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vbisi._blas import single_threaded
from vbisi.bridge import ModalBasis, modal_basis
from vbisi.errors import ConvergenceError, InputError
from vbisi.newmark import newmark, newmark_modal
from vbisi.params import GRAVITY, Beam

if TYPE_CHECKING:
    from vbisi.road import RoadProfile
from vbisi.vehicle import VehicleMatrices


@dataclass(frozen=True)
class Path:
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
) -> Path:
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
    return Path(t, x_start + speed * t, np.full(n_steps, float(speed)))


def accelerating_path(speed0: float, acceleration: float, dt: float, x_start: float, n_steps: int) -> Path:
    """Constant acceleration from ``speed0`` at ``x_start`` for ``n_steps`` steps."""
    t = np.arange(n_steps) * dt
    return Path(t, x_start + speed0 * t + 0.5 * acceleration * t * t, speed0 + acceleration * t)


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
        Bridge mid-span deflection, m, up positive.
    modes : ModalBasis
        The bridge's modes.
    iterations : int
        Coupling iterations (bridge solves) to convergence.
    residuals : tuple of float
        Eq. 54's relative change after each iteration.
    wall_s : float
        Wall time of the simulation, s.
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

    def nodal_displacements(self) -> np.ndarray:
        """Bridge free-DOF displacement history ``y = q Phi^T``, shape (n_steps, 2 Ne)."""
        return self.q @ self.modes.Phi.T


def bridge_modal_response(
    modes: ModalBasis,
    x_axles: np.ndarray,
    forces: np.ndarray,
    dt: float,
    *,
    phi: np.ndarray | None = None,
):
    """Bridge response to moving point forces (no coupling), by modal Newmark.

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

    Returns
    -------
    q : Response
        Modal displacement, velocity and acceleration, each (n_steps, n_modes).
    profile : ndarray, shape (n_steps, n_axles)
        Bridge deflection under each load, m.
    """
    if phi is None:
        phi = modes.at(x_axles)
    f = np.einsum("kim,ki->km", phi, forces)
    q = newmark_modal(modes.w2, modes.cm, f, dt)
    profile = np.einsum("kim,km->ki", phi, q.x)
    return q, profile


@single_threaded
def simulate(
    vehicle: VehicleMatrices,
    beam: Beam,
    road: RoadProfile,
    path: Path,
    *,
    tol: float = 1e-6,
    max_iter: int = 100,
    road_rate: str = "exact",
    callback: Callable[[int, float], None] | None = None,
) -> SimulationResult:
    """Simulate a vehicle crossing a bridge, with vehicle-bridge interaction.

    Parameters
    ----------
    vehicle : VehicleMatrices
        The vehicle (see :mod:`vbisi.vehicle`); its static loads carry the gravity used.
    beam : Beam
        The bridge, spanning ``0 <= x <= beam.length``.
    road : RoadProfile
        Road elevation along the path, on and off the bridge, m; must cover every axle position.
    path : Path
        Front axle trajectory on a uniform time grid.
    tol : float
        Convergence threshold of Eq. 54.
    max_iter : int
        Most coupling iterations before :class:`~vbisi.errors.ConvergenceError`.
    road_rate : {"exact", "backward"}
        Only for vehicles with a damper to the road (``Cu != 0``): the road's rate under an
        axle as ``R'(x) x'`` ("exact") or as the backward difference of the sampled heights
        ``(r_k - r_{k-1})/dt`` ("backward", VBI-2D's convention).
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
    """
    t0 = time.perf_counter()
    if not tol > 0:
        raise InputError(f"must be > 0, got {tol!r}", field="tol")
    dt = path.dt
    x_axles = path.x[:, None] - vehicle.axle_offsets[None, :]
    speed = path.speed[:, None] * np.ones_like(x_axles)
    r = road.elevation_at(x_axles)
    if road_rate not in ("exact", "backward"):
        raise InputError(f"must be 'exact' or 'backward', got {road_rate!r}", field="road_rate")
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

    def vehicle_pass(u, ud):
        load = u @ vehicle.Ku.T + ud @ vehicle.Cu.T
        z0 = vehicle.static_displacement(u[0])
        return newmark(vehicle.M, vehicle.C, vehicle.K, load, dt, z0, np.zeros(vehicle.n_dof))

    u, ud = r, rd
    resp = vehicle_pass(u, ud)
    residuals: list[float] = []
    for it in range(1, max_iter + 1):
        V = vehicle.contact_forces(resp.a)
        q, profile = bridge_modal_response(modes, x_axles, V, dt, phi=phi)
        u = r + profile
        if vehicle.has_input_rate:
            ud = rd + np.einsum("kim,km->ki", phi, q.v)
            ud = ud + speed * np.einsum("kim,km->ki", dphi, q.x)
        new = vehicle_pass(u, ud)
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
    q, profile = bridge_modal_response(modes, x_axles, V, dt, phi=phi)
    y_mid = q.x @ modes.at(np.array([beam.length / 2]))[0]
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
    )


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
    "Path",
    "SimulationResult",
    "accelerating_path",
    "add_noise",
    "bridge_modal_response",
    "constant_speed_path",
    "simulate",
]


from vbisi._callable import make_callable as _make_callable  # noqa: E402

_make_callable(__name__, "simulate")
