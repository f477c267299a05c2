"""An independent truth generator: a monolithic full-FE vehicle-bridge simulation.

Made to test the identification on data that vbisi's own model did not make. It shares no
simulation code with :mod:`vbisi.model.simulation`, :mod:`vbisi.model.integration`,
:mod:`vbisi.model.bridge` or
:mod:`vbisi.inverse.compiled`; only the parameter dataclasses of :mod:`vbisi.model.params` (and, optionally, a
road profile object with ``elevation_at`` / ``slope_at``) come in from vbisi.

What differs from vbisi's simulation:

- **Monolithic.** Vehicle and bridge DOFs form one system. The contact springs (tyres, or the
  spring of VBI-2D's sprung mass) tie a vehicle DOF to the beam at the moving contact point, so
  the coupled damping and stiffness matrices change at every step (no staggered iteration).
- **Fine mesh.** The beam is re-meshed with at least ``min_elements`` (default 40) Hermite
  elements built here; an element-wise ``EI`` is kept by splitting each input element evenly.
- **Another integrator.** HHT-alpha (Hilber, Hughes & Taylor 1977; ``alpha = -0.05`` by default)
  on the full system at ``substeps`` internal steps per output sample (default 4: a 4 kHz
  internal rate for a 1 kHz output). Accelerations are reported from the equation of motion
  at each output step (forces / mass), not from the integrator's weighted average.
- **Variable speed.** The front axle follows a :class:`SpeedProfile` (smooth speed changes along
  the path) or a :class:`UniformAccelerationPath` (VBI-2D's constant acceleration over the
  bridge); the convective term ``c x' N'(x) y`` of a contact damper is kept.
- **Half-car with independent pitch inertia** (``HalfCar.inertia``), in body DOFs
  ``[heave, pitch, z_u1, z_u2]`` converted to vbisi's ``[z_s1, z_s2, z_u1, z_u2]`` on output.

Conventions (docs/conventions.md): SI, up positive, vehicle DOFs measured from static
equilibrium on a flat rigid road, contact forces are the forces on the bridge with gravity
(downward negative), ``x1`` the front axle, ``x2 = x1 - D``, time on axis 0.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Protocol

import numba
import numpy as np
import scipy.interpolate
import scipy.linalg
import threadpoolctl

from vbisi.base.numba_cache import ensure_writable_cache
from vbisi.model.params import GRAVITY, Beam, HalfCar, SprungMass

ensure_writable_cache()  # before the kernels: numba needs a writable cache folder

# ---------------------------------------------------------------------------------------------
# Roads
# ---------------------------------------------------------------------------------------------


class Road(Protocol):
    """What the generator needs of a road: elevation and slope along the path (m, m/m)."""

    def elevation_at(self, x): ...  # pragma: no cover - protocol

    def slope_at(self, x): ...  # pragma: no cover - protocol


@dataclass(frozen=True)
class SineRoad:
    """A sum of sines ``r(x) = sum_k a_k sin(2 pi x / lambda_k + phi_k)`` (m).

    Attributes
    ----------
    amplitudes : tuple of float
        ``a_k``, m.
    wavelengths : tuple of float
        ``lambda_k``, m.
    phases : tuple of float
        ``phi_k``, rad.
    """

    amplitudes: tuple[float, ...] = ()
    wavelengths: tuple[float, ...] = ()
    phases: tuple[float, ...] = ()

    def __post_init__(self):
        if not len(self.amplitudes) == len(self.wavelengths) == len(self.phases):
            raise ValueError("amplitudes, wavelengths and phases need the same length")
        if any(w <= 0 for w in self.wavelengths):
            raise ValueError("wavelengths must be > 0")

    def _terms(self, x):
        x = np.asarray(x, dtype=float)
        a = np.asarray(self.amplitudes, dtype=float)
        k = 2 * np.pi / np.asarray(self.wavelengths, dtype=float)
        arg = x[..., None] * k + np.asarray(self.phases, dtype=float)
        return a, k, arg

    def elevation_at(self, x) -> np.ndarray:
        """Elevation, m, at positions ``x`` (any shape)."""
        a, _, arg = self._terms(x)
        return np.sum(a * np.sin(arg), axis=-1)

    def slope_at(self, x) -> np.ndarray:
        """dr/dx at ``x``."""
        a, k, arg = self._terms(x)
        return np.sum(a * k * np.cos(arg), axis=-1)

    @classmethod
    def random(cls, rng: np.random.Generator, rms: float = 0.003, n: int = 6, band=(0.5, 30.0)) -> SineRoad:
        """``n`` sines with wavelengths log-uniform in ``band`` (m), amplitudes growing with
        the wavelength (a roughly ISO 8608-like slope) scaled to an RMS of ``rms`` (m)."""
        lam = np.exp(rng.uniform(np.log(band[0]), np.log(band[1]), n))
        amp = lam / np.sqrt(np.sum(lam**2) / 2) * rms
        phi = rng.uniform(0, 2 * np.pi, n)
        return cls(tuple(amp.tolist()), tuple(lam.tolist()), tuple(phi.tolist()))


@dataclass(frozen=True)
class FlatRoad:
    """A smooth road, ``r = 0``."""

    def elevation_at(self, x) -> np.ndarray:
        return np.zeros(np.shape(x))

    def slope_at(self, x) -> np.ndarray:
        return np.zeros(np.shape(x))


@dataclass(frozen=True)
class RampRoad:
    """Piecewise-linear road through ``(x, elevation)`` points, flat outside (m)."""

    x: tuple[float, ...]
    elevation: tuple[float, ...]

    def elevation_at(self, x) -> np.ndarray:
        return np.interp(np.asarray(x, dtype=float), self.x, self.elevation)

    def slope_at(self, x) -> np.ndarray:
        xs, es = np.asarray(self.x), np.asarray(self.elevation)
        s = np.diff(es) / np.diff(xs)
        i = np.searchsorted(xs, np.asarray(x, dtype=float), side="right") - 1
        inside = (i >= 0) & (i < s.size)
        return np.where(inside, s[np.clip(i, 0, s.size - 1)], 0.0)


# ---------------------------------------------------------------------------------------------
# Paths (front axle kinematics)
# ---------------------------------------------------------------------------------------------


def _smoothstep(s):
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3 - 2 * s), 6 * s * (1 - s)


@dataclass(frozen=True)
class SpeedProfile:
    """Front-axle speed as a smooth function of its position.

    ``v(x) = v0 (1 + sum_k dv_k S((x - a_k) / (b_k - a_k)))`` with the C1 smoothstep
    ``S(s) = 3 s^2 - 2 s^3`` (zero acceleration at both ends of each change).

    Attributes
    ----------
    x0 : float
        Front-axle position at ``t = 0``, m.
    v0 : float
        Speed at ``x0``, m/s.
    changes : tuple of (float, float, float)
        ``(a_k, b_k, dv_k)``: between front-axle positions ``a_k < b_k`` (m) the speed changes
        by ``dv_k v0`` (``+0.1``: 10 % faster; ``-0.2``: 20 % of ``v0`` slower).
    x_end : float
        Farthest front-axle position the profile must reach, m.
    """

    x0: float
    v0: float
    changes: tuple[tuple[float, float, float], ...] = ()
    x_end: float = 200.0
    _table: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        if not self.v0 > 0:
            raise ValueError("v0 must be > 0")
        if not self.x_end > self.x0:
            raise ValueError("x_end must exceed x0")
        for a, b, _ in self.changes:
            if not b > a:
                raise ValueError("each speed change needs a < b")
        xs = np.linspace(self.x0, self.x_end, max(2001, int((self.x_end - self.x0) / 1e-3) + 1))
        v, _ = self.speed_at(xs)
        if np.any(v <= 0):
            raise ValueError("the speed profile must stay > 0")
        # t(x) = int dx / v by Simpson on a 1 mm grid, then x(t) as a Hermite spline (dx/dt = v)
        inv = 1.0 / v
        h = xs[1] - xs[0]
        tm = np.empty_like(xs)
        tm[0] = 0.0
        xm = 0.5 * (xs[1:] + xs[:-1])
        vm, _ = self.speed_at(xm)
        tm[1:] = np.cumsum(h / 6 * (inv[:-1] + 4 / vm + inv[1:]))
        self._table["t"] = tm
        self._table["x_of_t"] = scipy.interpolate.CubicHermiteSpline(tm, xs, v)

    def speed_at(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Speed (m/s) and its derivative along the path dv/dx (1/s) at positions ``x``."""
        x = np.asarray(x, dtype=float)
        v = np.ones_like(x)
        dv = np.zeros_like(x)
        for a, b, d in self.changes:
            s, ds = _smoothstep((x - a) / (b - a))
            v = v + d * s
            dv = dv + d * ds / (b - a)
        return self.v0 * v, self.v0 * dv

    def kinematics(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Front-axle position (m), speed (m/s) and acceleration (m/s^2) at times ``t`` (s)."""
        x = self._table["x_of_t"](np.asarray(t, dtype=float))
        v, dv = self.speed_at(x)
        return x, v, v * dv

    def time_at(self, x: float) -> float:
        """Time (s) at which the front axle reaches ``x`` (m)."""
        return float(np.interp(x, self._table["x_of_t"](self._table["t"]), self._table["t"]))

    def describe(self) -> dict:
        return {"kind": "speed_profile", "x0": self.x0, "v0": self.v0, "changes": self.changes}


@dataclass(frozen=True)
class UniformAccelerationPath:
    """Constant speed ``v0`` until the front axle reaches ``x_on``, then constant acceleration
    ``accel`` until it reaches ``x_off``, then constant speed again (VBI-2D's ``ACC`` runs).

    Attributes
    ----------
    x0, v0 : float
        Front-axle position (m) and speed (m/s) at ``t = 0``.
    accel : float
        m/s^2 (negative: braking).
    x_on, x_off : float
        Front-axle positions where the acceleration starts and stops, m (``x_on >= x0``).
    """

    x0: float
    v0: float
    accel: float = 0.0
    x_on: float = 0.0
    x_off: float = math.inf

    def __post_init__(self):
        if self.v0 < 0 or self.x_on < self.x0 or self.x_off < self.x_on:
            raise ValueError("needs v0 >= 0 and x0 <= x_on <= x_off")
        if self.v0 == 0 and (self.accel != 0 or self.x_on != self.x0):
            raise ValueError("a parked vehicle (v0 = 0) needs accel = 0 and x_on = x0")
        d = self.x_off - self.x_on
        if self.accel < 0 and math.isfinite(d) and self.v0**2 + 2 * self.accel * d <= 0:
            raise ValueError("the vehicle would stop before x_off")

    def _phases(self):
        t_on = (self.x_on - self.x0) / self.v0 if self.v0 > 0 else 0.0
        a = self.accel
        d = self.x_off - self.x_on
        if a == 0 or not math.isfinite(d):
            return t_on, math.inf, self.v0
        v_off = math.sqrt(self.v0**2 + 2 * a * d)
        return t_on, t_on + (v_off - self.v0) / a, v_off

    def kinematics(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Front-axle position (m), speed (m/s) and acceleration (m/s^2) at times ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        t_on, t_off, v_off = self._phases()
        tau = np.clip(t - t_on, 0.0, t_off - t_on)
        x = self.x0 + self.v0 * np.minimum(t, t_on) + self.v0 * tau + 0.5 * self.accel * tau**2
        v = self.v0 + self.accel * tau
        after = t > t_off
        if math.isfinite(t_off):
            x = np.where(after, self.x_off + v_off * (t - t_off), x)
        v = np.where(after, v_off, v)
        a = np.where((t > t_on) & (t <= t_off), self.accel, 0.0)
        return x, v, a

    def time_at(self, x: float) -> float:
        """Time (s) at which the front axle reaches ``x`` (m)."""
        t_on, t_off, v_off = self._phases()
        if x <= self.x_on:
            return (x - self.x0) / self.v0
        if x >= self.x_off:
            return t_off + (x - self.x_off) / v_off
        if self.accel == 0:
            return t_on + (x - self.x_on) / self.v0
        return t_on + (math.sqrt(self.v0**2 + 2 * self.accel * (x - self.x_on)) - self.v0) / self.accel

    def describe(self) -> dict:
        return {
            "kind": "uniform_acceleration",
            "x0": self.x0,
            "v0": self.v0,
            "accel": self.accel,
            "x_on": self.x_on,
            "x_off": self.x_off,
        }


# ---------------------------------------------------------------------------------------------
# Vehicles
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class VehicleModel:
    """A linear vehicle with contact springs to the road/bridge.

    Attributes
    ----------
    M, C, K : ndarray, shape (nv, nv)
        Mass (kg, kg m^2), damping and stiffness of the vehicle without its contact springs.
    contact_dof : tuple of int
        The vehicle DOF each contact spring is attached to (one per axle).
    contact_k, contact_c : ndarray, shape (na,)
        Contact spring stiffness (N/m) and damping (N s/m).
    static_load : ndarray, shape (na,)
        Weight carried by each contact, N (positive).
    axle_offsets : ndarray, shape (na,)
        Distance of each contact behind the front one, m.
    out : ndarray, shape (n_out, nv)
        Output channels as combinations of the DOFs (half-car: ``[z_s1, z_s2, z_u1, z_u2]``).
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    contact_dof: tuple[int, ...]
    contact_k: np.ndarray
    contact_c: np.ndarray
    static_load: np.ndarray
    axle_offsets: np.ndarray
    out: np.ndarray


def half_car_model(v: HalfCar, gravity: float = GRAVITY) -> VehicleModel:
    """Half-car in DOFs ``[heave of the centre of gravity, pitch, z_u1, z_u2]``.

    The suspension springs/dampers join the body points ``h + d1 theta`` (front) and
    ``h - d2 theta`` (rear) to the axles; the pitch inertia is ``v.pitch_inertia``; the tyres
    are springs ``ku`` with dampers ``cu`` (``v.cu1``, ``v.cu2``, default 0) to the contact point.
    """
    b1 = np.array([1.0, v.d1, -1.0, 0.0])
    b2 = np.array([1.0, -v.d2, 0.0, -1.0])
    K = v.ks1 * np.outer(b1, b1) + v.ks2 * np.outer(b2, b2)
    C = v.cs1 * np.outer(b1, b1) + v.cs2 * np.outer(b2, b2)
    M = np.diag([v.ms, v.pitch_inertia, v.mu1, v.mu2])
    D = v.wheelbase
    static = gravity * np.array([v.mu1 + v.ms * v.d2 / D, v.mu2 + v.ms * v.d1 / D])
    out = np.array([[1.0, v.d1, 0, 0], [1.0, -v.d2, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]], dtype=float)
    return VehicleModel(
        M,
        C,
        K,
        (2, 3),
        np.array([v.ku1, v.ku2]),
        np.array([v.cu1, v.cu2]),  # tyre damping (0: pure springs); its convective term is kept
        static,
        np.array([0.0, D]),
        out,
    )


def sprung_mass_model(v: SprungMass, gravity: float = GRAVITY) -> VehicleModel:
    """VBI-2D's 1-DOF sprung mass: a mass on a spring and damper to the contact point."""
    return VehicleModel(
        np.array([[v.m]]),
        np.zeros((1, 1)),
        np.zeros((1, 1)),
        (0,),
        np.array([v.k]),
        np.array([v.c]),
        np.array([v.m * gravity]),
        np.array([0.0]),
        np.eye(1),
    )


# ---------------------------------------------------------------------------------------------
# Beam (built here: Hermite cubic elements on rigid supports and elastic bearings)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FineBeam:
    """The re-meshed beam.

    Attributes
    ----------
    length : float
        Span, m.
    n_elements : int
    M, K, C : ndarray, shape (nb, nb)
        Free-DOF matrices (kg, N/m, N s/m), DOFs per node ``[y, theta]`` with the deflection of
        each rigid support's node removed (default: ``y_0`` and ``y_Ne``).
    held : tuple of int
        Fine-mesh nodes whose deflection a rigid support holds.
    midspan : float or None
        Where ``y_mid`` is read, m (None: ``length / 2``).
    """

    length: float
    n_elements: int
    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    held: tuple[int, ...] | None = None
    midspan: float | None = None

    @property
    def n_dof(self) -> int:
        return self.M.shape[0]

    def shape(self, x: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Free-DOF indices, shape functions and their x-derivatives at one position.

        Returns ``(idx, N, dN)`` with up to 4 entries (empty off the beam).
        """
        L, ne = self.length, self.n_elements
        if not 0.0 <= x <= L:
            return _EMPTY_I, _EMPTY_F, _EMPTY_F
        le = L / ne
        e = min(int(x / le), ne - 1)
        s = x / le - e
        N = np.array(
            [1 - 3 * s**2 + 2 * s**3, le * (s - 2 * s**2 + s**3), 3 * s**2 - 2 * s**3, le * (s**3 - s**2)]
        )
        dN = np.array(
            [(6 * s**2 - 6 * s) / le, 1 - 4 * s + 3 * s**2, (6 * s - 6 * s**2) / le, 3 * s**2 - 2 * s]
        )
        glob = 2 * e + np.arange(4)
        free = self._free_index[glob]
        keep = free >= 0
        return free[keep], N[keep], dN[keep]

    def shapes(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised :meth:`shape`: ``(idx, N, dN)`` of shape ``x.shape + (4,)``.

        ``idx`` is ``-1`` for a support DOF and everywhere off the beam.
        """
        x = np.asarray(x, dtype=float)
        L, ne = self.length, self.n_elements
        le = L / ne
        on = (x >= 0.0) & (x <= L)
        e = np.clip(np.floor(x / le).astype(np.int64), 0, ne - 1)
        s = np.where(on, x / le - e, 0.0)[..., None]
        N = np.concatenate(
            [1 - 3 * s**2 + 2 * s**3, le * (s - 2 * s**2 + s**3), 3 * s**2 - 2 * s**3, le * (s**3 - s**2)],
            axis=-1,
        )
        dN = np.concatenate(
            [(6 * s**2 - 6 * s) / le, 1 - 4 * s + 3 * s**2, (6 * s - 6 * s**2) / le, 3 * s**2 - 2 * s],
            axis=-1,
        )
        idx = self._free_index[2 * e[..., None] + np.arange(4)]
        idx = np.where(on[..., None], idx, -1)
        return idx, N, dN

    @property
    def _free_index(self) -> np.ndarray:
        ne = self.n_elements
        held = (0, ne) if self.held is None else self.held
        idx = np.full(2 * ne + 2, -1, dtype=np.int64)
        keep = np.ones(2 * ne + 2, dtype=bool)
        keep[[2 * j for j in held]] = False
        idx[keep] = np.arange(keep.sum())
        return idx

    def frequencies_hz(self, n: int = 6) -> np.ndarray:
        """The lowest ``n`` natural frequencies, Hz."""
        w2 = scipy.linalg.eigh(self.K, self.M, eigvals_only=True, subset_by_index=[0, n - 1])
        return np.sqrt(np.maximum(w2, 0.0)) / (2 * np.pi)


_EMPTY_I = np.zeros(0, dtype=np.int64)
_EMPTY_F = np.zeros(0)


def fine_beam(beam: Beam, min_elements: int = 40) -> FineBeam:
    """Re-mesh ``beam`` with ``m * beam.n_elements >= min_elements`` Hermite elements.

    Each input element is split into ``m = ceil(min_elements / Ne)`` equal elements with its
    ``EI``; ``rhoA`` is uniform; Rayleigh damping ``C = alpha M + beta K`` as in ``beam``. The
    supports (on nodes of ``beam``'s mesh, hence of the fine one) hold their node's deflection
    (rigid) or add a spring to ground on it (``support_stiffness``, N/m); ``K`` includes the
    springs, so Rayleigh's ``beta K`` damps them as in vbisi's model.
    """
    m = max(1, math.ceil(min_elements / beam.n_elements))
    ne = m * beam.n_elements
    ei = np.repeat(np.asarray(beam.EI, dtype=float), m)
    le = beam.length / ne
    nd = 2 * ne + 2
    Mg = np.zeros((nd, nd))
    Kg = np.zeros((nd, nd))
    k0 = (
        np.array(
            [
                [12, 6 * le, -12, 6 * le],
                [6 * le, 4 * le**2, -6 * le, 2 * le**2],
                [-12, -6 * le, 12, -6 * le],
                [6 * le, 2 * le**2, -6 * le, 4 * le**2],
            ]
        )
        / le**3
    )
    m0 = (
        np.array(
            [
                [156, 22 * le, 54, -13 * le],
                [22 * le, 4 * le**2, 13 * le, -3 * le**2],
                [54, 13 * le, 156, -22 * le],
                [-13 * le, -3 * le**2, -22 * le, 4 * le**2],
            ]
        )
        * le
        / 420.0
    )
    for e in range(ne):
        s = slice(2 * e, 2 * e + 4)
        Kg[s, s] += ei[e] * k0
        Mg[s, s] += beam.rhoA * m0
    # Supports: the fine-mesh node at each position; rigid ones removed, bearings as springs.
    stiff = beam.support_stiffness or (math.inf,) * len(beam.support_positions)
    held = []
    for x, k in zip(beam.support_positions, stiff, strict=True):
        node = int(np.rint(x / le))
        if math.isinf(k):
            held.append(node)
        else:
            Kg[2 * node, 2 * node] += k
    keep = np.ones(nd, dtype=bool)
    keep[[2 * j for j in held]] = False
    M = Mg[np.ix_(keep, keep)]
    K = Kg[np.ix_(keep, keep)]
    mid = None if beam.simply_supported else beam.midspan
    return FineBeam(beam.length, ne, M, K, beam.alpha * M + beam.beta * K, tuple(held), mid)


# ---------------------------------------------------------------------------------------------
# The coupled simulation
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CoupledResult:
    """Output of :func:`simulate_coupled` at the output rate.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time, s (uniform, from 0).
    x_axles, v_axles : ndarray, shape (n, na)
        Axle positions (m) and speeds (m/s), front first.
    a_long : ndarray, shape (n,)
        Longitudinal acceleration, m/s^2.
    z, zd, zdd : ndarray, shape (n, n_out)
        Output channels (half-car ``[z_s1, z_s2, z_u1, z_u2]``; sprung mass ``[z]``): height
        from static equilibrium (m), velocity, acceleration (from the equation of motion).
    contact_force : ndarray, shape (n, na)
        Force of each contact on the road/bridge, gravity included, downward negative, N.
    on_bridge : ndarray of bool, shape (n, na)
    road : ndarray, shape (n, na)
        Road elevation under each axle, m.
    contact_height : ndarray, shape (n, na)
        Road plus bridge deflection under each axle (the input profile), m.
    y_mid, a_mid : ndarray, shape (n,)
        Bridge mid-span deflection (m, total, gravity included) and acceleration (m/s^2).
    bridge_frequencies_hz : ndarray, shape (6,)
        The fine mesh's lowest natural frequencies, Hz.
    n_elements, substeps : int
        Mesh and internal steps per output step.
    truth : dict
        What went in, JSON-able (filled by :func:`simulate_crossing`: vehicle, beam, path).
    state : tuple of ndarray or None
        ``(X, V)``, each of shape ``(n, nb + nv)``: beam free DOFs then vehicle DOFs, and their
        rates (with ``keep_state=True``).
    """

    t: np.ndarray
    x_axles: np.ndarray
    v_axles: np.ndarray
    a_long: np.ndarray
    z: np.ndarray
    zd: np.ndarray
    zdd: np.ndarray
    contact_force: np.ndarray
    on_bridge: np.ndarray
    road: np.ndarray
    contact_height: np.ndarray
    y_mid: np.ndarray
    a_mid: np.ndarray
    bridge_frequencies_hz: np.ndarray
    n_elements: int
    substeps: int
    truth: dict = field(default_factory=dict)
    state: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)


def simulate_coupled(
    vehicle: VehicleModel,
    beam: Beam | FineBeam,
    road: Road,
    path,
    n_steps: int,
    dt: float = 1e-3,
    *,
    substeps: int = 4,
    alpha: float = -0.05,
    min_elements: int = 40,
    keep_state: bool = False,
) -> CoupledResult:
    """Monolithic HHT-alpha simulation of a vehicle crossing a beam.

    Parameters
    ----------
    vehicle : VehicleModel
        From :func:`half_car_model` or :func:`sprung_mass_model`.
    beam : vbisi.model.params.Beam or FineBeam
        The bridge (re-meshed with :func:`fine_beam` unless already a :class:`FineBeam`).
    road : Road
        ``elevation_at(x)``, ``slope_at(x)`` along the path (m); must cover every axle position.
    path : SpeedProfile or UniformAccelerationPath
        Front-axle kinematics ``kinematics(t) -> (x, v, a)``.
    n_steps : int
        Output samples (``t = k dt``, ``k = 0 .. n_steps - 1``).
    dt : float
        Output step, s.
    substeps : int
        Internal HHT steps per output step.
    alpha : float
        HHT parameter in ``[-1/3, 0]`` (0: Newmark average acceleration).
    min_elements : int
        Least number of beam elements.
    keep_state : bool
        Also return the full state ``[y, z]`` and its rate at every output step
        (``CoupledResult.state``).

    Returns
    -------
    CoupledResult

    Notes
    -----
    Unknowns ``X = [y (beam free DOFs), z (vehicle DOFs)]``. A contact ``i`` at ``x_i`` on the
    beam with shape functions ``N``, ``N' = dN/dx`` has height ``w = r(x_i) + N.y`` and rate
    ``w' = r'(x_i) v + N.y' + v N'.y``; its spring pulls the vehicle DOF ``z_j`` with
    ``k (w - z_j) + c (w' - z_j')`` and loads the beam with ``-(P + k (w - z_j) + c (w' - z_j'))
    N``. HHT-alpha: ``M a_{n+1} = (1 + alpha) r_{n+1} - alpha r_n`` with
    ``r = f(t) - C(t) v - K(t) x``, ``gamma = 1/2 - alpha``, ``beta = (1 - alpha)^2 / 4``.
    The vehicle starts at rest in static equilibrium on the road under its axles, the beam at
    rest and undeformed.
    """
    fb = beam if isinstance(beam, FineBeam) else fine_beam(beam, min_elements)
    with threadpoolctl.threadpool_limits(1):
        res = _integrate(vehicle, fb, road, path, int(n_steps), float(dt), substeps, alpha)
    return res if keep_state else dataclasses.replace(res, state=None)


def _integrate(vehicle, fb, road, path, n_steps, dt, substeps, alpha) -> CoupledResult:
    nb = fb.n_dof
    nv = vehicle.M.shape[0]
    n = nb + nv
    na = len(vehicle.contact_dof)
    zc = np.array([nb + j for j in vehicle.contact_dof])
    kc, cc, P = vehicle.contact_k, vehicle.contact_c, vehicle.static_load
    off = vehicle.axle_offsets

    # constant part: beam and vehicle without their contact springs
    M = np.zeros((n, n))
    C0 = np.zeros((n, n))
    K0 = np.zeros((n, n))
    M[:nb, :nb], C0[:nb, :nb], K0[:nb, :nb] = fb.M, fb.C, fb.K
    M[nb:, nb:], C0[nb:, nb:], K0[nb:, nb:] = vehicle.M, vehicle.C, vehicle.K
    h = dt / substeps
    gam = 0.5 - alpha
    bet = 0.25 * (1 - alpha) ** 2
    wC = (1 + alpha) * gam * h
    wK = (1 + alpha) * bet * h * h
    # A0 must be invertible: keep the contact springs' own terms (they are always present)
    A0 = M + wC * C0 + wK * K0
    for i in range(na):
        A0[zc[i], zc[i]] += wC * cc[i] + wK * kc[i]
    G = np.linalg.inv(A0)

    # everything that depends on time only, at every internal step
    n_int = (n_steps - 1) * substeps
    t_all = np.arange(n_int + 1) * h
    xf_all, vf_all, af_all = (np.asarray(q, dtype=float) for q in path.kinematics(t_all))
    xa_all = xf_all[:, None] - off[None, :]
    r_all = np.asarray(road.elevation_at(xa_all), dtype=float).reshape(xa_all.shape)
    rp_all = np.asarray(road.slope_at(xa_all), dtype=float).reshape(xa_all.shape)
    idx_all, N_all, dN_all = fb.shapes(xa_all)
    # initial state: vehicle at rest in equilibrium on the road, beam undeformed
    x0 = np.zeros(n)
    kv = vehicle.K.copy()
    rhs = np.zeros(nv)
    for i, j in enumerate(vehicle.contact_dof):
        kv[j, j] += kc[i]
        rhs[j] += kc[i] * r_all[0, i]
    x0[nb:] = np.linalg.solve(kv, rhs)
    X, V, A, R = _hht_kernel(
        G,
        np.linalg.inv(M),
        C0,
        K0,
        idx_all,
        N_all,
        dN_all,
        r_all,
        rp_all,
        vf_all,
        zc,
        np.asarray(kc, dtype=float),
        np.asarray(cc, dtype=float),
        np.asarray(P, dtype=float),
        x0,
        float(wC),
        float(wK),
        float(alpha),
        float(gam),
        float(bet),
        float(h),
        int(substeps),
        int(n_steps),
    )

    # outputs at the output steps
    k_int = np.arange(n_steps) * substeps
    t_out = np.arange(n_steps) * dt
    idx, N, dN = idx_all[k_int], N_all[k_int], dN_all[k_int]
    valid = idx >= 0
    safe = np.where(valid, idx, 0)
    rows = np.arange(n_steps)[:, None, None]
    xb = np.where(valid, X[rows, safe], 0.0)
    vb = np.where(valid, V[rows, safe], 0.0)
    vf = vf_all[k_int]
    w = r_all[k_int] + np.sum(N * xb, axis=-1)
    wd = rp_all[k_int] * vf[:, None] + np.sum(N * vb, axis=-1) + vf[:, None] * np.sum(dN * xb, axis=-1)
    F = -(P + kc * (w - X[:, zc]) + cc * (wd - V[:, zc]))
    mid_idx, mid_N, _ = fb.shape(0.5 * fb.length if fb.midspan is None else fb.midspan)
    acc_v = R[:, nb:] @ np.linalg.inv(vehicle.M).T
    return CoupledResult(
        t=t_out,
        x_axles=xa_all[k_int],
        v_axles=np.repeat(vf[:, None], na, axis=1),
        a_long=af_all[k_int],
        z=X[:, nb:] @ vehicle.out.T,
        zd=V[:, nb:] @ vehicle.out.T,
        zdd=acc_v @ vehicle.out.T,
        contact_force=F,
        on_bridge=np.any(valid, axis=-1),
        road=r_all[k_int],
        contact_height=w,
        y_mid=X[:, mid_idx] @ mid_N,
        a_mid=A[:, mid_idx] @ mid_N,
        bridge_frequencies_hz=fb.frequencies_hz(6),
        n_elements=fb.n_elements,
        substeps=substeps,
        state=(X, V),
    )


# ---------------------------------------------------------------------------------------------
# HHT-alpha kernel
# ---------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _build(j, idx_all, N_all, dN_all, r_all, rp_all, vf_all, zc, kc, cc, P, S, dC, dK, f):
    """Coupling at internal step j: fills S[:s], dC/dK[:s, :s] and the load f; returns s."""
    f[:] = 0.0
    s = 0
    na = zc.size
    for i in range(na):
        for q in range(5):
            g = idx_all[j, i, q] if q < 4 else zc[i]
            if g < 0:
                continue
            found = False
            for p in range(s):
                if S[p] == g:
                    found = True
            if not found:
                S[s] = g
                s += 1
    dC[:s, :s] = 0.0
    dK[:s, :s] = 0.0
    vf = vf_all[j]
    loc = np.empty(5, dtype=np.int64)
    nv_ = np.zeros(5)
    mv_ = np.zeros(5)
    for i in range(na):
        m = 0
        for q in range(5):
            g = idx_all[j, i, q] if q < 4 else zc[i]
            if g < 0:
                continue
            for p in range(s):
                if S[p] == g:
                    loc[m] = p
            if q < 4:
                nv_[m] = N_all[j, i, q]
                mv_[m] = dN_all[j, i, q]
            else:
                nv_[m] = -1.0
                mv_[m] = 0.0
            m += 1
        base = kc[i] * r_all[j, i] + cc[i] * rp_all[j, i] * vf
        for a in range(m):
            g = S[loc[a]]
            f[g] -= nv_[a] * base
            if a < m - 1:
                f[g] -= nv_[a] * P[i]
            for b in range(m):
                dC[loc[a], loc[b]] += cc[i] * nv_[a] * nv_[b]
                dK[loc[a], loc[b]] += kc[i] * nv_[a] * nv_[b] + cc[i] * vf * nv_[a] * mv_[b]
    return s


@numba.njit(cache=True)
def _residual(f, C0, K0, S, s, dC, dK, x, v):
    r = f - C0 @ v - K0 @ x
    for a in range(s):
        acc = 0.0
        for b in range(s):
            acc += dC[a, b] * v[S[b]] + dK[a, b] * x[S[b]]
        r[S[a]] -= acc
    return r


@numba.njit(cache=True)
def _hht_kernel(
    G,
    Minv,
    C0,
    K0,
    idx_all,
    N_all,
    dN_all,
    r_all,
    rp_all,
    vf_all,
    zc,
    kc,
    cc,
    P,
    x0,
    wC,
    wK,
    alpha,
    gam,
    bet,
    h,
    substeps,
    n_steps,
):
    n = G.shape[0]
    X = np.empty((n_steps, n))
    V = np.empty((n_steps, n))
    A = np.empty((n_steps, n))
    R = np.empty((n_steps, n))
    smax = 5 * zc.size
    S = np.zeros(smax, dtype=np.int64)
    dC = np.zeros((smax, smax))
    dK = np.zeros((smax, smax))
    f = np.zeros(n)
    x = x0.copy()
    v = np.zeros(n)
    s = _build(0, idx_all, N_all, dN_all, r_all, rp_all, vf_all, zc, kc, cc, P, S, dC, dK, f)
    r_n = _residual(f, C0, K0, S, s, dC, dK, x, v)
    a = Minv @ r_n
    X[0], V[0], A[0], R[0] = x, v, a, r_n
    for k in range(1, n_steps):
        for sub in range(substeps):
            j = (k - 1) * substeps + sub + 1
            s = _build(j, idx_all, N_all, dN_all, r_all, rp_all, vf_all, zc, kc, cc, P, S, dC, dK, f)
            xp = x + h * v + h * h * (0.5 - bet) * a
            vp = v + h * (1 - gam) * a
            b = (1 + alpha) * _residual(f, C0, K0, S, s, dC, dK, xp, vp) - alpha * r_n
            # Woodbury: (A0 + E_S D E_S^T)^-1 b with G = A0^-1 (A0 holds the contact springs'
            # own vehicle terms, which D therefore leaves out)
            D = wC * dC[:s, :s] + wK * dK[:s, :s]
            for i in range(zc.size):
                for p in range(s):
                    if S[p] == zc[i]:
                        D[p, p] -= wC * cc[i] + wK * kc[i]
            y0 = G @ b
            GS = np.empty((n, s))
            for p in range(s):
                GS[:, p] = G[:, S[p]]
            small = np.eye(s) + GS[S[:s], :] @ D
            u = np.linalg.solve(small, y0[S[:s]])
            a = y0 - GS @ (D @ u)
            x = xp + bet * h * h * a
            v = vp + gam * h * a
            r_n = _residual(f, C0, K0, S, s, dC, dK, x, v)
        X[k], V[k], A[k], R[k] = x, v, a, r_n
    return X, V, A, R


# ---------------------------------------------------------------------------------------------
# A crossing as the benchmarks use it
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TaperedRoad:
    """``road`` faded in over ``[x0, x0 + length]`` (zero before): a vehicle that starts at
    ``x0`` in static equilibrium then meets the roughness gradually.

    Attributes
    ----------
    road : Road
    x0, length : float
        Start and length of the fade (raised cosine), m.
    """

    road: object
    x0: float
    length: float = 10.0

    def _w(self, x):
        s = np.clip((np.asarray(x, dtype=float) - self.x0) / self.length, 0.0, 1.0)
        return 0.5 - 0.5 * np.cos(np.pi * s), 0.5 * np.pi / self.length * np.sin(np.pi * s)

    def elevation_at(self, x) -> np.ndarray:
        w, _ = self._w(x)
        xc = np.maximum(np.asarray(x, dtype=float), self.x0)
        return w * np.asarray(self.road.elevation_at(xc))

    def slope_at(self, x) -> np.ndarray:
        w, dw = self._w(x)
        xc = np.maximum(np.asarray(x, dtype=float), self.x0)
        return dw * np.asarray(self.road.elevation_at(xc)) + w * np.asarray(self.road.slope_at(xc))


def vehicle_frequencies_hz(vehicle: HalfCar) -> np.ndarray:
    """Natural frequencies of the half-car on a rigid road, Hz, ascending (4 values)."""
    vm = half_car_model(vehicle)
    K = vm.K.copy()
    for i, j in enumerate(vm.contact_dof):
        K[j, j] += vm.contact_k[i]
    w2 = scipy.linalg.eigh(K, vm.M, eigvals_only=True)
    return np.sqrt(np.maximum(w2, 0.0)) / (2 * np.pi)


def simulate_crossing(
    vehicle: HalfCar,
    beam: Beam,
    road: Road,
    v0: float,
    *,
    changes: tuple[tuple[float, float, float], ...] = (),
    x_start: float = -40.0,
    x_after: float = 30.0,
    gravity: float = GRAVITY,
    dt: float = 1e-3,
    substeps: int = 4,
    min_elements: int = 40,
) -> CoupledResult:
    """One crossing: from ``x_start`` (front axle, m) until the rear axle is ``x_after`` beyond
    the exit, the road faded in over the first 10 m, speed ``v0`` (m/s) changed by
    ``changes`` (see :class:`SpeedProfile`)."""
    L, D = beam.length, vehicle.wheelbase
    x_last = L + D + x_after
    path = SpeedProfile(x_start, v0, tuple(changes), x_end=x_last + 20.0)
    n = math.floor(path.time_at(x_last) / dt) + 1
    res = simulate_coupled(
        half_car_model(vehicle, gravity),
        beam,
        TaperedRoad(road, x_start, 10.0),
        path,
        n,
        dt,
        substeps=substeps,
        min_elements=min_elements,
    )
    truth = {
        "generator": "vbisi.synth.independent (monolithic full-FE HHT-alpha)",
        "vehicle": vehicle.to_dict(),
        "vehicle_frequencies_hz": vehicle_frequencies_hz(vehicle).tolist(),
        "beam": beam.to_dict(),
        "bridge_frequencies_hz": res.bridge_frequencies_hz.tolist(),
        "fine_elements": res.n_elements,
        "substeps": substeps,
        "gravity": gravity,
        "path": {"x0": x_start, "v0": v0, "changes": [list(c) for c in changes]},
        "road_fade_in": [x_start, x_start + 10.0],
    }
    return dataclasses.replace(res, truth=truth)


def bridge_record(
    fs: float,
    f1: float,
    zeta: float,
    *,
    free_s: float,
    t_enter: float = 2.0,
    t_exit: float = 6.0,
    quiet_s: float = 1.0,
    amp: float = 0.08,
    seed: int = 0,
    noise: float = 0.002,
    t0: float = 0.0,
):
    """One bridge accelerometer record of a crossing, in closed form (no FE, no integrator).

    Quiet, then a forced part while the vehicle is on the bridge ``[t_enter, t_exit)`` (a
    quasi-static bump, the first mode shifted 1.5 % down by the vehicle's mass and a 2.2 Hz
    vehicle-bounce line), then from ``t_exit`` on the exact free decay of three damped modes,
    ``sum_k A_k exp(-zeta_k w_k tau) cos(w_k sqrt(1 - zeta_k^2) tau + phi_k)`` (the first at
    ``f1`` with damping ``zeta`` and amplitude ``amp``; 3.9 f1 and 8.7 f1 smaller, those below
    0.4 ``fs`` only), plus gravity (9.81 m/s^2) and white noise. The truth of a modal analysis
    (every f, zeta, the exit time) is known exactly.

    Parameters
    ----------
    fs : float
        Sampling rate, Hz.
    f1, zeta : float
        First bridge frequency (Hz) and damping ratio.
    free_s : float
        Free vibration recorded after the exit, s.
    t_enter, t_exit : float
        When the vehicle enters and leaves the bridge, s.
    quiet_s : float
        Record before the entry, s.
    amp : float
        Amplitude of the first mode's free decay, m/s^2.
    seed : int
        Seed of the noise.
    noise : float
        White noise standard deviation, m/s^2.
    t0 : float
        Added to every time, s.

    Returns
    -------
    t, az : ndarray
        Time (s, from ``t0``) and acceleration (m/s^2, with gravity).
    modes : list of (f, zeta, amplitude, phase)
        The free decay's modes (the first is the target).
    """
    rng = np.random.default_rng(seed)
    t = np.arange(round((t_exit - t_enter + quiet_s + free_s) * fs)) / fs + (t_enter - quiet_s)
    modes = [(f1, zeta, amp, 0.3), (3.9 * f1, 0.01, 0.3 * amp, 1.1), (8.7 * f1, 0.015, 0.1 * amp, 2.0)]
    modes = [m for m in modes if m[0] < 0.4 * fs]
    x = np.zeros_like(t)
    on = (t >= t_enter) & (t < t_exit)
    s = (t[on] - t_enter) / (t_exit - t_enter)
    x[on] = (
        0.6 * amp * np.sin(np.pi * s)
        + 1.5 * amp * np.sin(np.pi * s) * np.sin(2 * np.pi * 0.985 * f1 * t[on])
        + 0.4 * amp * np.sin(2 * np.pi * 2.2 * t[on])
    )
    tau = t - t_exit
    free = tau >= 0
    for f, z, a, ph in modes:
        wn = 2 * np.pi * f
        x[free] += a * np.exp(-z * wn * tau[free]) * np.cos(wn * math.sqrt(1 - z * z) * tau[free] + ph)
    return t + t0, 9.81 + x + noise * rng.standard_normal(t.size), modes
