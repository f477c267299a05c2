"""Vehicle models: matrices of the equation of motion and the contact forces.

Every vehicle is reduced to one :class:`VehicleMatrices`, which the simulator and the
identification use without knowing which vehicle it is:

    M z'' + C z' + K z = Ku u + Cu u'            (paper Eq. 1, generalised)

with ``u`` the input profile under each axle (road plus bridge profile, up positive). The dynamic
force of the road on axle ``i`` (up positive) is ``f = W z''`` with the contact matrix ``W``:
for a free vehicle the tyre forces follow from its momentum and moment balance alone, so they
are known from accelerations without any vehicle stiffness or damping (paper Eq. 25). The force
on the bridge (up positive, so downward loads are negative) is ``V = -(static + W z'')``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from vbisi.errors import InputError
from vbisi.model.integration import linear_recurrence
from vbisi.model.params import GRAVITY, HalfCar, QuarterCar, SprungMass


@dataclass(frozen=True)
class VehicleMatrices:
    """A linear vehicle model.

    Attributes
    ----------
    M, C, K : ndarray, shape (n_dof, n_dof)
        Mass (kg), damping (N s/m) and stiffness (N/m) matrices; ``K`` includes the tyres.
    Ku, Cu : ndarray, shape (n_dof, n_axles)
        Map from the input profile ``u`` (m) and its rate ``u'`` (m/s) to generalised forces.
    W : ndarray, shape (n_axles, n_dof)
        Contact matrix: dynamic road force on each axle (N, up positive) is ``W @ z''``.
    static : ndarray, shape (n_axles,)
        Static axle loads, N (positive: weight carried by the road).
    axle_offsets : ndarray, shape (n_axles,)
        Distance of each axle behind the front axle, m (``[0, D]`` for the half-car).
    dof_names : tuple of str
        Name of each DOF, in order.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Ku: np.ndarray
    Cu: np.ndarray
    W: np.ndarray
    static: np.ndarray
    axle_offsets: np.ndarray
    dof_names: tuple[str, ...]

    @property
    def n_dof(self) -> int:
        """Number of degrees of freedom."""
        return self.M.shape[0]

    @property
    def n_axles(self) -> int:
        """Number of contact points."""
        return self.Ku.shape[1]

    @property
    def has_input_rate(self) -> bool:
        """Whether the model needs ``u'`` (a damper between an axle and the road)."""
        return bool(np.any(self.Cu != 0))

    def static_displacement(self, u0: np.ndarray) -> np.ndarray:
        """Static equilibrium ``z`` on input heights ``u0`` (m), solving ``K z = Ku u0``."""
        return np.linalg.solve(self.K, self.Ku @ np.asarray(u0, dtype=float))

    def contact_forces(self, acc: np.ndarray) -> np.ndarray:
        """Force of each axle on the bridge (N, up positive, gravity included), Eq. 25.

        Parameters
        ----------
        acc : ndarray, shape (n_steps, n_dof)
            Vehicle accelerations, m/s^2.

        Returns
        -------
        ndarray, shape (n_steps, n_axles)
        """
        return -(self.static + np.asarray(acc) @ self.W.T)

    def natural_frequencies(self) -> np.ndarray:
        """Undamped natural frequencies, Hz, ascending."""
        w2 = scipy.linalg.eigvals(self.K, self.M)
        return np.sort(np.sqrt(np.abs(w2.real))) / (2 * np.pi)


def half_car(v: HalfCar, gravity: float = GRAVITY) -> VehicleMatrices:
    """Matrices of the half-car (paper Eqs. 4-6), DOFs ``[z_s1, z_s2, z_u1, z_u2]``.

    Row 1 is the body's vertical force balance and row 2 its moment balance about the centre of
    gravity, both divided so that the body DOFs are the sprung-mass heights above the axles.
    Tyre damping ``cu1, cu2`` (default 0) adds ``cu_i (z'_ui - u'_i)`` to the axle rows: ``C``
    gains ``cu_i`` on the axle diagonal and ``Cu`` maps the input rate (``Cu = 0`` without it, the
    paper's model).

    Notes
    -----
    With ``I = ms d1 d2`` (Eq. 7) the contact matrix reduces to Eq. 25,
    ``V1 = -(d2 ms/D)(g + z''_s1) - mu1 (g + z''_u1)``; for another ``I`` the exact momentum
    balance is used: the suspension force on the body at axle 1 is ``(d2 ms a_cg + I th'')/D``.
    """
    D = v.wheelbase
    d1, d2, ms, inertia = v.d1, v.d2, v.ms, v.pitch_inertia
    M = np.array(
        [
            [d2 * ms / D, d1 * ms / D, 0.0, 0.0],
            [inertia / D, -inertia / D, 0.0, 0.0],
            [0.0, 0.0, v.mu1, 0.0],
            [0.0, 0.0, 0.0, v.mu2],
        ]
    )

    def suspension(c1: float, c2: float, t1: float = 0.0, t2: float = 0.0) -> np.ndarray:
        return np.array(
            [
                [c1, c2, -c1, -c2],
                [d1 * c1, -d2 * c2, -d1 * c1, d2 * c2],
                [-c1, 0.0, c1 + t1, 0.0],
                [0.0, -c2, 0.0, c2 + t2],
            ]
        )

    C = suspension(v.cs1, v.cs2, v.cu1, v.cu2)
    K = suspension(v.ks1, v.ks2, v.ku1, v.ku2)
    Ku = np.zeros((4, 2))
    Ku[2, 0], Ku[3, 1] = v.ku1, v.ku2
    Cu = np.zeros((4, 2))
    Cu[2, 0], Cu[3, 1] = v.cu1, v.cu2
    # Tyre force = axle inertia + suspension force on the body; a_cg = (d2 a_s1 + d1 a_s2)/D,
    # th'' = (a_s1 - a_s2)/D.
    W = np.array(
        [
            [
                (d2 * d2 * ms / D + inertia / D) / D,
                (d2 * d1 * ms / D - inertia / D) / D,
                v.mu1,
                0.0,
            ],
            [
                (d1 * d2 * ms / D - inertia / D) / D,
                (d1 * d1 * ms / D + inertia / D) / D,
                0.0,
                v.mu2,
            ],
        ]
    )
    static = gravity * np.array([d2 * ms / D + v.mu1, d1 * ms / D + v.mu2])
    return VehicleMatrices(
        M,
        C,
        K,
        Ku,
        Cu,
        W,
        static,
        np.array([0.0, D]),
        ("z_s1", "z_s2", "z_u1", "z_u2"),
    )


def sprung_mass(v: SprungMass, gravity: float = GRAVITY) -> VehicleMatrices:
    """1-DOF sprung mass, DOF ``[z_s]``: ``m z'' + c (z' - u') + k (z - u) = 0``."""
    return VehicleMatrices(
        M=np.array([[v.m]]),
        C=np.array([[v.c]]),
        K=np.array([[v.k]]),
        Ku=np.array([[v.k]]),
        Cu=np.array([[v.c]]),
        W=np.array([[v.m]]),
        static=np.array([v.m * gravity]),
        axle_offsets=np.array([0.0]),
        dof_names=("z_s",),
    )


def quarter_car(v: QuarterCar, gravity: float = GRAVITY) -> VehicleMatrices:
    """2-DOF quarter car, DOFs ``[z_s, z_u]``."""
    return VehicleMatrices(
        M=np.diag([v.ms, v.mu]),
        C=np.array([[v.cs, -v.cs], [-v.cs, v.cs + v.cu]]),
        K=np.array([[v.ks, -v.ks], [-v.ks, v.ks + v.ku]]),
        Ku=np.array([[0.0], [v.ku]]),
        Cu=np.array([[0.0], [v.cu]]),
        W=np.array([[v.ms, v.mu]]),
        static=np.array([(v.ms + v.mu) * gravity]),
        axle_offsets=np.array([0.0]),
        dof_names=("z_s", "z_u"),
    )


def vehicle_matrices(vehicle: HalfCar | SprungMass | QuarterCar, gravity: float = GRAVITY) -> VehicleMatrices:
    """The :class:`VehicleMatrices` of any supported vehicle parameter set."""
    if isinstance(vehicle, HalfCar):
        return half_car(vehicle, gravity)
    if isinstance(vehicle, SprungMass):
        return sprung_mass(vehicle, gravity)
    if isinstance(vehicle, QuarterCar):
        return quarter_car(vehicle, gravity)
    raise TypeError(f"unsupported vehicle {type(vehicle).__name__}")


def direct_input(
    v: HalfCar, disp: np.ndarray, vel: np.ndarray, acc: np.ndarray, dt: float | None = None
) -> np.ndarray:
    """Input profile from the vehicle response, rows 3-4 of Eq. 1 solved for ``u``.

    ``u_i = z_ui + (mu_i z''_ui + cs_i (z'_ui - z'_si) + ks_i (z_ui - z_si)) / ku_i`` for tyres
    without damping. With tyre damping the rows read ``u_i + tau_i u'_i = s_i`` (``tau_i =
    cu_i / ku_i``, ``s_i`` the right-hand side above plus ``tau_i z'_ui``), solved for ``u`` by
    :func:`tyre_lag`.

    Parameters
    ----------
    v : HalfCar
    disp, vel, acc : ndarray, shape (n_steps, 4)
        Displacement (m), velocity (m/s), acceleration (m/s^2) of ``[z_s1, z_s2, z_u1, z_u2]``.
    dt : float, optional
        Sample step, s; needed only for a tyre-damped vehicle.

    Returns
    -------
    ndarray, shape (n_steps, 2)
        ``[u1, u2]``, m.
    """
    u = np.empty((disp.shape[0], 2))
    axles = ((v.mu1, v.cs1, v.ks1, v.ku1, v.cu1), (v.mu2, v.cs2, v.ks2, v.ku2, v.cu2))
    for i, (mu, cs, ks, ku, cu) in enumerate(axles):
        s, a = i, 2 + i
        u[:, i] = (
            disp[:, a] + (mu * acc[:, a] + cs * (vel[:, a] - vel[:, s]) + ks * (disp[:, a] - disp[:, s])) / ku
        )
        if cu:
            if dt is None:
                raise InputError("a tyre-damped vehicle's direct input needs the sample step", field="dt")
            u[:, i] = tyre_lag(u[:, i] + cu / ku * vel[:, a], cu / ku, dt)
    return u


#: The names of a half-car's modes, in the order the tie rule of :func:`vehicle_mode_labels` uses.
VEHICLE_MODE_NAMES = ("body bounce", "body pitch", "front axle hop", "rear axle hop")


def tyre_lag(s: np.ndarray, tau: float, dt: float, axis: int = 0) -> np.ndarray:
    """The input ``u`` of a damped tyre from ``s = u + tau u'`` (a first-order lag, exactly).

    Each step is the exact solution of ``tau u' + u = s`` for ``s`` linear between samples
    (the analogue of the bridge's exact modal recurrence): with ``a = exp(-dt/tau)`` and
    ``b = (tau/dt)(1 - a)``,

        u_k = a u_{k-1} + (b - a) s_{k-1} + (1 - b) s_k,

    started at rest, ``u_0 = s_0`` (``u'_0 = 0``; a start with ``u'_0 != 0`` leaves an error
    ``tau u'_0 exp(-t/tau)``, gone within a few ``tau``). Stable and free of overshoot at any
    ``dt/tau``; ``tau = 0`` returns ``s``.

    Parameters
    ----------
    s : ndarray
        ``u + tau u'`` at uniform samples on ``axis``, m.
    tau : float
        Time constant ``cu / ku``, s (>= 0).
    dt : float
        Sample step, s.
    axis : int
        The time axis of ``s``.

    Returns
    -------
    ndarray
        ``u``, the shape of ``s``.

    Examples
    --------
    A constant ``s`` is a tyre at rest on a constant input:

    >>> tyre_lag(np.full(3, 0.2), 0.005, 0.001)
    array([0.2, 0.2, 0.2])
    """
    s = np.asarray(s, dtype=float)
    if tau == 0:
        return s.copy()
    a = math.exp(-dt / tau)
    b = tau / dt * -math.expm1(-dt / tau)
    x = np.moveaxis(s, axis, 0)
    # u_k = a u_{k-1} + (b - a) s_{k-1} + (1 - b) s_k from u_0 = s_0: one linear recurrence
    w = np.empty_like(x)
    w[0] = x[0]
    w[1:] = (b - a) * x[:-1] + (1.0 - b) * x[1:]
    cols = w.reshape(len(w), -1).T[:, :, None]  # (n_signals, n_steps, 1)
    u = linear_recurrence(np.full((len(cols), 1, 1), a), cols)[:, :, 0].T
    return np.moveaxis(u.reshape(x.shape), 0, axis)


_MODE_KEYS = ("ms", "d1", "d2", "mu1", "mu2", "cs1", "cs2", "ks1", "ks2", "ku1", "ku2")


def _half_car_modes(params: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Undamped frequencies (Hz, ascending) and modal kinetic energies of a half-car.

    Returns
    -------
    f_hz : ndarray, shape (4,)
    coords : ndarray, shape (4, 4)
        Row ``j``: mode ``j`` in mass-scaled motion coordinates
        ``[sqrt(ms) h, sqrt(I) theta, sqrt(mu1) z_u1, sqrt(mu2) z_u2]`` (centre-of-gravity heave
        ``h = (d2 z_s1 + d1 z_s2)/D``, pitch ``theta = (z_s1 - z_s2)/D``), unit length: its
        squares are the shares of the mode's kinetic energy in each motion.
    """
    inertia = params.get("inertia")
    car = HalfCar(
        **{k: float(params[k]) for k in _MODE_KEYS},
        inertia=None if inertia is None else float(inertia),
    )
    vm = half_car(car)
    w2, vecs = scipy.linalg.eig(vm.K, vm.M)
    order = np.argsort(np.abs(w2.real))
    f_hz = np.sqrt(np.abs(w2.real[order])) / (2 * np.pi)
    z = vecs[:, order].real.T  # (mode, dof)
    D = car.wheelbase
    heave = (car.d2 * z[:, 0] + car.d1 * z[:, 1]) / D
    pitch = (z[:, 0] - z[:, 1]) / D
    weights = np.sqrt([car.ms, car.pitch_inertia, car.mu1, car.mu2])
    coords = np.column_stack([heave, pitch, z[:, 2], z[:, 3]]) * weights
    coords /= np.linalg.norm(coords, axis=1, keepdims=True)
    return f_hz, coords


def vehicle_mode_labels(params: Mapping[str, Any]) -> list[str] | None:
    """Names of the half-car's modes, ascending frequency, from their mode shapes.

    Each mode is named by the motion that holds most of its kinetic energy: the body's
    centre-of-gravity heave ("body bounce", energy ``ms h'^2/2``), its pitch ("body pitch",
    ``I theta'^2/2``) or one axle ("front axle hop", "rear axle hop", ``mu_i z'_ui^2/2``). The
    four names go to the four modes as one assignment (:func:`scipy.optimize.linear_sum_assignment`
    on the energy shares), so no two modes get the same name even where two share a motion (a
    strongly coupled bounce and pitch, or a symmetric truck's axles, whose in-phase and
    antiphase hops are half front, half rear). Tie rule: where two assignments hold the same
    energy, the lower mode takes the name that comes first in :data:`VEHICLE_MODE_NAMES`.

    Parameters
    ----------
    params : mapping
        The half-car's parameters by name (``ms, d1, d2, mu1, mu2, cs1, cs2, ks1, ks2, ku1,
        ku2``, SI units; optional ``inertia``, kg m^2), e.g. result.json's ``parameters``.

    Returns
    -------
    list of str or None
        One name per mode, ascending frequency; None where the parameters do not make a
        half-car (missing, non-numeric or non-positive values).
    """
    from scipy.optimize import linear_sum_assignment

    try:
        _, coords = _half_car_modes(params)
    except (KeyError, TypeError, ValueError, np.linalg.LinAlgError):
        return None
    if not np.all(np.isfinite(coords)):
        return None
    share = coords**2
    rank = np.arange(4)
    # A tie-breaker far below any physical difference: prefers mode j -> name j among equals.
    cost = -share + 1e-9 * (rank[:, None] - rank[None, :]) ** 2
    modes, names = linear_sum_assignment(cost)
    labels = [""] * 4
    for j, k in zip(modes, names, strict=True):
        labels[j] = VEHICLE_MODE_NAMES[k]
    return labels


def match_vehicle_modes(params: Mapping[str, Any], reference: Mapping[str, Any]) -> list[int] | None:
    """For each mode of one half-car, the mode of another with the same shape (by MAC).

    Modes are compared by the modal assurance criterion of their mass-scaled motion
    coordinates (heave, pitch, front and rear axle; see :func:`vehicle_mode_labels`),
    ``MAC = (a . b)^2 / ((a . a)(b . b))``, and paired as one assignment that maximises the
    sum of MACs: an identified bounce is compared with the true bounce even where the
    identified pitch lies below it.

    Parameters
    ----------
    params, reference : mapping
        The two half-cars' parameters by name (as for :func:`vehicle_mode_labels`).

    Returns
    -------
    list of int or None
        Element ``j``: the index (ascending frequency) of the reference's mode paired with mode
        ``j`` of ``params``; None where either is not a half-car.
    """
    from scipy.optimize import linear_sum_assignment

    try:
        _, a = _half_car_modes(params)
        _, b = _half_car_modes(reference)
    except (KeyError, TypeError, ValueError, np.linalg.LinAlgError):
        return None
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return None
    mac = (a @ b.T) ** 2  # rows are unit vectors
    rank = np.arange(4)
    rows, cols = linear_sum_assignment(-mac + 1e-9 * (rank[:, None] - rank[None, :]) ** 2)
    out = [0] * 4
    for j, k in zip(rows, cols, strict=True):
        out[j] = int(k)
    return out
