"""Steps in the input profile where a wheel passes a deck end on a bearing between two samples.

A deck end that no rigid support holds (on an elastic bearing, or overhanging) deflects under
the traffic, so the input profile under a tyre, ``u = r + N(x) . y``, steps by the end's
deflection where the wheel enters or leaves the deck, at the crossing time
``t_e = t_k + fraction dt`` between two samples (:func:`deck_end_crossings`). Integrators that
take loads linear between samples (Newmark's trapezoid for the vehicle, the exact modal
recurrence for the bridge) would place that step on the samples and smear it over the step:
a velocity error for the rest of the record. Both get the exact difference over the crossing's
interval as a change of state at the sample after, ``t_{k+1}``:

- the vehicle (:class:`VehicleSteps`): the exact response, over ``[t_k, t_{k+1}]``, to the true
  load less its linear interpolant between the samples (the step in ``Ku u`` at ``t_e``, the
  bridge's rate starting there in ``Cu u'``, and with the ``"exact"`` road rate the damper's
  impulse ``Cu * step`` at ``t_e``), from the phi-functions of the vehicle's state matrix;
- the bridge (:func:`joint_kicks`): the modal response to the axle's load switched on (or off)
  at ``t_e`` less the recurrence's ramp, per newton of the contact force.

The integrators take those state changes as their ``kicks``
(:class:`vbisi.model.integration.NewmarkIntegrator`, :class:`~vbisi.model.integration.ModalIntegrator`).
Pure numerics: arrays in, arrays out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from vbisi.model.integration import (
    modal_coefficients,
)

__all__ = [
    "Crossing",
    "VehicleSteps",
    "deck_end_crossings",
    "free_ends",
    "joint_kicks",
    "phi_functions",
]


@dataclass(frozen=True)
class Crossing:
    """An axle passing one of the deck's ends between two samples.

    Attributes
    ----------
    axle : int
        0 front, 1 rear.
    step : int
        ``k``: the axle is at the end at ``t_k + fraction dt``, between samples ``k`` and ``k + 1``.
    fraction : float
        ``(t_c - t_k) / dt`` in ``[0, 1]``, the crossing time ``t_c`` from the positions linear
        between samples.
    entering : bool
        True where the axle comes onto the deck (off at sample ``k``, on at ``k + 1``), False
        where it leaves (on at ``k``, off at ``k + 1``).
    node : int
        The end's node, ``0`` (at ``x = 0``) or ``n_elements`` (at ``x = length``).
    """

    axle: int
    step: int
    fraction: float
    entering: bool
    node: int


def free_ends(n_elements: int, rigid_nodes: tuple[int, ...]) -> tuple[int, ...]:
    """The deck's end nodes (``0``, ``n_elements``) that no rigid support holds: ends on
    elastic bearings (or overhanging), whose deflection is a step in the road under a tyre."""
    return tuple(j for j in (0, n_elements) if j not in rigid_nodes)


def deck_end_crossings(
    x: np.ndarray, length: float, n_elements: int, nodes: tuple[int, ...]
) -> tuple[Crossing, ...]:
    """Where each axle crosses the deck's end nodes ``nodes`` between two samples.

    An axle is on the deck where ``0 <= x <= length`` (as :func:`vbisi.model.bridge.shape_values`
    has it): it enters between samples ``k`` and ``k + 1`` where ``x_k < 0 <= x_{k+1}`` and leaves
    where ``x_k <= length < x_{k+1}``; the crossing time is that of the positions linear between
    the samples.

    Parameters
    ----------
    x : ndarray, shape (n_steps, n_axles)
        Axle positions, m, increasing in time.
    length : float
        m.
    n_elements : int
    nodes : tuple of int
        The end nodes to report, among ``0`` and ``n_elements`` (the ends whose deflection is free:
        a deck end on an elastic bearing).

    Returns
    -------
    tuple of Crossing
        Sorted by step (then axle).
    """
    x = np.asarray(x, dtype=float)
    out = []
    for axle in range(x.shape[1]):
        xa = x[:, axle]
        for node in nodes:
            if node == 0:
                steps, end = np.flatnonzero((xa[:-1] < 0.0) & (xa[1:] >= 0.0)), 0.0
            elif node == n_elements:
                steps, end = np.flatnonzero((xa[:-1] <= length) & (xa[1:] > length)), float(length)
            else:
                raise ValueError(f"node {node} is not an end of a beam of {n_elements} elements")
            for k in steps:
                frac = float(np.clip((end - xa[k]) / (xa[k + 1] - xa[k]), 0.0, 1.0))
                out.append(Crossing(axle, int(k), frac, node == 0, int(node)))
    return tuple(sorted(out, key=lambda c: (c.step, c.axle)))


# ---------------------------------------------------------------------------------------------
# The bridge: an axle's load switched on or off between samples


def joint_kicks(
    w2: np.ndarray,
    cm: np.ndarray,
    dt: float,
    exact: bool,
    fraction: float,
    entering: bool,
    phi_axle: np.ndarray,
    phi_end: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The modal state change, per newton of an axle's load, of its crossing a deck end between samples.

    The bridge's recurrence (:func:`vbisi.model.integration.modal_coefficients`) takes each modal
    load linear between samples ``k`` and ``k + 1``. An axle that **enters** at
    ``t_c = t_k + fraction dt`` loads the deck from ``t_c`` on, from the end's mode shapes
    ``phi_end`` to those under it at ``t_{k+1}``, ``phi_axle`` (linear between), where the
    recurrence ramps its load from zero at ``t_k``; one that **leaves** loads it from
    ``phi_axle`` (at ``t_k``) to ``phi_end`` until ``t_c`` and not after, where the recurrence
    ramps from ``phi_axle`` down to zero at ``t_{k+1}``. The exact responses of both loads over
    the interval are the same recurrence over its sub-steps ``fraction dt`` and
    ``(1 - fraction) dt``: the returned ``(dq, dv)`` at ``t_{k+1}`` is the true one less the
    recurrence's (times the axle's contact force at the sample it is on the deck, ``k + 1``
    entering and ``k`` leaving). At a rigid support ``phi_end = 0`` and the load grows from zero
    as the axle comes on: the ramp is the recurrence's own approximation there (not corrected).

    Parameters
    ----------
    w2, cm : ndarray, shape (n,)
        The modes' squared circular frequencies (rad^2/s^2) and damping (1/s).
    dt : float
        s.
    exact : bool
        The exact recurrence (True) or Newmark's (``bridge_integration="newmark"``).
    fraction : float
        ``(t_c - t_k) / dt`` in ``[0, 1]``.
    entering : bool
    phi_axle, phi_end : ndarray, shape (n,)
        Mass-normalised mode shapes at the axle's on-deck sample and at the end.

    Returns
    -------
    dq, dv : ndarray, shape (n,)
        Per newton of the contact force: m / N and m / (s N) per unit modal mass.
    """

    def coefficients(h):
        if h <= 0.0:  # no time: the state unchanged, no load's work
            out = np.zeros((8, np.size(w2)))
            out[0] = out[3] = 1.0
            return out
        return modal_coefficients(w2, cm, h, exact)

    full = coefficients(dt)
    after = coefficients((1.0 - fraction) * dt)
    if entering:
        dq = after[4] * phi_end + (after[5] - full[5]) * phi_axle
        dv = after[6] * phi_end + (after[7] - full[7]) * phi_axle
        return dq, dv
    before = coefficients(fraction * dt)
    qc = before[4] * phi_axle + before[5] * phi_end
    vc = before[6] * phi_axle + before[7] * phi_end
    dq = after[0] * qc + after[1] * vc - full[4] * phi_axle
    dv = after[2] * qc + after[3] * vc - full[6] * phi_axle
    return dq, dv


# ---------------------------------------------------------------------------------------------
# The vehicle: a step in its input between samples


def phi_functions(A: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``exp(A h)``, ``h phi_1(A h)`` and ``h^2 phi_2(A h)`` of a square matrix ``A``.

    For ``s' = A s + g(t)`` from rest at ``t = 0``: a constant ``g`` gives ``s(h) = h phi_1 g``
    and a ramp ``g t`` gives ``s(h) = h^2 phi_2 g`` (``phi_1(Z) = sum Z^j / (j + 1)!``,
    ``phi_2(Z) = sum Z^j / (j + 2)!``); an impulse ``g delta(t)`` gives ``exp(A h) g``. All three are
    blocks of the exponential of ``[[A h, I, 0], [0, 0, I], [0, 0, 0]]``.

    Returns
    -------
    E, P1, P2 : ndarray, shape of ``A``
    """
    m = A.shape[0]
    aug = np.zeros((3 * m, 3 * m))
    aug[:m, :m] = A * h
    aug[:m, m : 2 * m] = np.eye(m)
    aug[m : 2 * m, 2 * m :] = np.eye(m)
    X = expm(aug)
    return X[:m, :m], h * X[:m, m : 2 * m], h * h * X[:m, 2 * m :]


class VehicleSteps:
    """The vehicle's state changes at the samples after its axles' steps at deck ends.

    Over a crossing's interval ``[t_k, t_{k+1}]`` the bridge's part of the input under the axle,
    ``b = N(x) . y``, is zero on one side of ``t_e`` and on the other the line through its two
    nearest on-deck samples (``k + 1, k + 2`` entering, ``k - 1, k`` leaving); the integrator saw
    the line between ``b_k`` and ``b_{k+1}``. The vehicle's load from it, ``Ku b`` and ``Cu b'``,
    differs from what the integrator took by ``d(t)``, zero at both samples (but with the
    ``"exact"`` road rate, whose step integral ``Cu (b_{k+1} - b_k)`` the integrator takes
    as a constant load over the interval, and the true rate holds the impulse ``Cu b(t_e)``
    at ``t_e``). The change of state at ``t_{k+1}`` is the exact response to ``d``,
    ``integral exp(A (t_{k+1} - t)) B d(t) dt``, for the state ``s = [z, z']``,
    ``A = [[0, I], [-M^-1 K, -M^-1 C]]``, ``B = [0; M^-1]``: sums of ``phi_functions`` times
    the load's pieces. Newmark's average acceleration is the trapezoid of that first-order
    system, so beside its own ``(w dt)^2 / 12`` error nothing of the step is left.

    Parameters
    ----------
    M, C, K : ndarray, shape (n, n)
        The vehicle's matrices.
    Ku, Cu : ndarray, shape (n, n_axles)
        Its input maps (``Cu = 0`` without a damper to the road).
    crossings : tuple of Crossing
    dt : float
        s.
    road_rate : {"exact", "backward"}
        As :func:`vbisi.model.simulation.simulate`'s: with "exact" the integrator took the
        damper's load from the input's increments (with the step's impulse), with "backward" from
        the sampled rate (the bridge's ``N(x) . y' + x' N'(x) . y``, no impulse).
    """

    def __init__(
        self,
        M: np.ndarray,
        C: np.ndarray,
        K: np.ndarray,
        Ku: np.ndarray,
        Cu: np.ndarray,
        crossings: tuple[Crossing, ...],
        dt: float,
        road_rate: str = "exact",
    ):
        n = M.shape[0]
        Minv = np.linalg.inv(M)
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -Minv @ K
        A[n:, n:] = -Minv @ C
        self.crossings, self.dt, self.road_rate = crossings, float(dt), road_rate
        self.has_rate = bool(np.any(Cu != 0))
        _, L0, L1 = phi_functions(A, dt)  # a constant and a ramp over the whole interval
        self._maps = []
        for c in crossings:
            E, H0, H1 = phi_functions(A, (1.0 - c.fraction) * dt)  # the same from t_e on
            # columns: impulse at t_e, step at t_e, ramp from t_e, constant, ramp from t_k; each
            # (2n,) per unit of the axle's input through Ku and through Cu
            G = np.stack([E[:, n:], H0[:, n:], H1[:, n:], L0[:, n:], L1[:, n:]]) @ Minv  # (5, 2n, n)
            self._maps.append((G @ Ku[:, c.axle], G @ Cu[:, c.axle]))

    def _pieces(self, c: Crossing, p: np.ndarray) -> np.ndarray:
        """Coefficients of the 5 pieces of ``p``'s true course less its linear interpolant.

        Entering: ``p = H(t - t_e) l(t)`` against the line from 0 to ``p_{k+1}``; leaving:
        ``p = (1 - H(t - t_e)) l(t)`` against the line from ``p_k`` to 0; ``l`` the line through
        the two nearest on-deck samples."""
        k, dt, n = c.step, self.dt, p.shape[0]
        h = (1.0 - c.fraction) * dt
        if c.entering:
            slope = (p[k + 2] - p[k + 1]) / dt if k + 2 < n else 0.0
            at = p[k + 1] - slope * h  # l(t_e)
            return np.array([0.0, at, slope, 0.0, -p[k + 1] / dt])
        slope = (p[k] - p[k - 1]) / dt if k >= 1 else 0.0
        at = p[k] + slope * c.fraction * dt
        return np.array([0.0, -at, -slope, 0.0, slope + p[k] / dt])

    def _rate_pieces(self, c: Crossing, b: np.ndarray) -> np.ndarray:
        """The same for the damper's input with the "exact" rate: ``b'`` (an impulse at ``t_e``)
        against the constant ``(b_{k+1} - b_k) / dt`` the integrator took from the increment."""
        k, dt, n = c.step, self.dt, b.shape[0]
        h = (1.0 - c.fraction) * dt
        if c.entering:
            slope = (b[k + 2] - b[k + 1]) / dt if k + 2 < n else 0.0
            at = b[k + 1] - slope * h
            return np.array([at, slope, 0.0, -b[k + 1] / dt, 0.0])
        slope = (b[k] - b[k - 1]) / dt if k >= 1 else 0.0
        at = b[k] + slope * c.fraction * dt
        return np.array([-at, -slope, 0.0, slope + b[k] / dt, 0.0])

    def kicks(self, b: np.ndarray, b_rate: np.ndarray | None = None) -> dict[int, np.ndarray]:
        """The state changes ``[dz, dz']`` at each crossing's sample after, summed per sample.

        Parameters
        ----------
        b : ndarray, shape (n_steps, n_axles)
            The bridge's deflection under each axle at the samples, m (zero off the deck).
        b_rate : ndarray, shape (n_steps, n_axles), optional
            Its rate as the integrator took it with the "backward" road rate (``N(x) . y' +
            x' N'(x) . y``), m/s; needed only then, for a vehicle with a damper to the road.

        Returns
        -------
        dict
            Sample index ``k + 1`` -> ndarray, shape (2 n,).
        """
        out: dict[int, np.ndarray] = {}
        for c, (gk, gc) in zip(self.crossings, self._maps, strict=True):
            if c.step + 1 >= b.shape[0]:
                continue
            ds = self._pieces(c, b[:, c.axle]) @ gk
            if self.has_rate and self.road_rate == "exact":
                ds = ds + self._rate_pieces(c, b[:, c.axle]) @ gc
            elif self.has_rate:
                if b_rate is None:
                    raise ValueError("the backward road rate needs the bridge's rate b_rate")
                ds = ds + self._pieces(c, b_rate[:, c.axle]) @ gc
            out[c.step + 1] = out.get(c.step + 1, 0.0) + ds
        return out


# ---------------------------------------------------------------------------------------------
# The integrators' recurrences with state changes
