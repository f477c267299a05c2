"""Several crossings of one bridge as one identification problem.

Each crossing has its own :class:`~vbisi.inverse.objective.Objective` (its residual ``F(R1 - R2)``).
Several crossings of the same bridge share its parameters (``rhoA``, ``alpha``, ``beta``,
``EI_1 .. EI_Ne``); the vehicle parameters are shared too when every run is the same truck
(``share_vehicle=True``), or free per run. :class:`JointObjective` stacks the runs' residuals
into one least-squares problem in the joint vector ``theta_joint``;
:func:`vbisi.inverse.identify.identify` solves it as it solves one crossing (the same
optimizers, noise model and intervals; a :class:`JointProblem` adds each crossing's free
nuisances to the vector). The measurement noise of different crossings is independent, so the
shared parameters average it out (docs/method.md, "What is known about
noise": sixteen crossings tighten the Fisher information ~4x).

:func:`run_statistics` (of :mod:`vbisi.inverse.statistics`, importable from here as before)
summarises separately identified runs instead.

A pure core module: NumPy arrays and parameter objects in, results out; no files, no printing.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from vbisi.errors import InputError
from vbisi.inverse._optimizers import draw_start
from vbisi.inverse.noise import estimate_noise_rms, propagated_noise
from vbisi.inverse.nuisance import NUISANCE_NAMES, NUISANCE_STEPS, OFFSET_STEP, Nuisance, nuisance_objective
from vbisi.inverse.objective import BridgeEstimate, Objective, RoadEstimate, bridge_positions
from vbisi.inverse.prior import LogPrior
from vbisi.inverse.result import JointResult
from vbisi.inverse.signals import LINE_RTOL, ResidualFilter, span_basis, uniform_grid
from vbisi.inverse.statistics import run_statistics
from vbisi.model.params import BRIDGE_UNKNOWNS, VEHICLE_UNKNOWNS, is_feasible, unpack

__all__ = ["JointObjective", "JointProblem", "JointResult", "run_statistics"]

N_VEHICLE = len(VEHICLE_UNKNOWNS)


class JointObjective:
    """The stacked residual of several crossings of one bridge.

    Parameters
    ----------
    objectives : list of Objective
        One per crossing, all for the same bridge (same span and element count). The first
        run's road and bridge estimates stand for the joint result.
    share_vehicle : bool
        True: every run is the same vehicle, so the 9 vehicle unknowns are shared and
        ``theta_joint`` has the single-run layout (:func:`vbisi.model.params.parameter_names`), 12 + Ne
        values; the runs must then agree on the known mass, wheelbase, inertia factor and tyre
        damping. Where the tyre damping is identified (``Known.cu_identified``) ``cu1, cu2`` are
        the vehicle's, shared with it: the single-run layout's last two values.
        False: each run has its own vehicle unknowns; ``theta_joint`` is
        ``[vehicle of run 0 (9), ..., vehicle of run N-1 (9), rhoA, alpha, beta, EI_1..EI_Ne]``,
        9 N + 3 + Ne values, named ``d1[0]``, ..., ``ku2[N-1]``, then the bridge names; the
        tyre damping must then be known (identified per run it is refused: not implemented).
    road : {"own", "shared"}
        ``"own"`` (default): each run's road is its own (only ``R1 - R2`` within a run).
        ``"shared"``: all runs drove the same lane, so one road lies under every run: the
        residual then also holds, on a grid common to all runs, each run's road (the mean of
        its axles' estimates) at its along-track offset minus the runs' mean road (the shared
        road, profiled out), through the same kind of filter as the per-run residual.
        :func:`vbisi.inverse.identify.identify` then registers the runs on their road first
        (:func:`register_runs`) and estimates every run's offset with the registration as its
        prior. See Notes.
    share_road : bool, optional
        Deprecated spelling of ``road="shared"``.
    weights : sequence of float, optional
        Weight of each run's squared residual. By default ``mean(m) / m_i`` with ``m_i`` the
        length of run i's residual, so that every run counts equally whatever its length.
    reverse : sequence of bool, optional
        The runs driven the other way than run 0 (default none): their positions run from the
        bridge's other end (``length - x`` in run 0's positions, the bridge's ``known.length``),
        so their ``EI_j`` is run 0's ``EI_(Ne+1-j)`` (:meth:`split`) and their road is read
        mirrored in the shared-road block; their offsets (:attr:`offsets`) are along their own
        direction of travel, as :func:`vbisi.inverse.registration.register` states them. Flags
        are taken relative to run 0 (all True is all False). ``theta_joint`` is in run 0's frame.
    road_grid : ndarray, optional
        The shared road's grid, m in run 0's positions (default: the runs' common stretch at
        their offsets, :data:`ROAD_MARGIN` inside every run's own; :meth:`like` passes it on).

    Attributes
    ----------
    objectives : tuple of Objective
    known : Known
        The first run's knowns (the bridge knowns are common to all runs).
    names : tuple of str
        Names of the entries of ``theta_joint``.
    n_runs : int
    weights : ndarray, shape (N,)
        Each run's weight.
    grid : ndarray, shape (size,)
        Position (m) of each entry of the stacked residual: the runs' grids one after the
        other (then the common grid once per run for the shared-road block).
    size : int
        Length of the stacked residual.
    input : str
        The runs' input method (``"mixed"`` when they differ).
    nfev : int
        Joint evaluations so far (each evaluates every run once, twice with the shared road).
    registration : Registration or None
        The runs' registration on their road (:func:`register_runs`), once made.

    Notes
    -----
    The stacked residual is ``[sqrt(w_0) r_0(theta_0), ..., sqrt(w_{N-1}) r_{N-1}(theta_{N-1})]``
    (then the shared-road block), with ``r_i`` run i's filtered residual ``F(R1 - R2)``, so
    ``J(theta_joint) = sum_i w_i J_i(theta_i)``: with the default weights and runs of equal
    length, the plain sum of the runs' objectives (Eq. 46 of each). Any infeasible run makes the
    whole vector infinite, as :meth:`vbisi.inverse.objective.Objective.residual` does.

    The shared-road block compares estimated roads at the same x, so it needs positions that
    agree between runs to well under the road's shortest wavelength of interest (a few cm for
    the default band), which field GPS does not give: each run's road is read at its own
    along-track offset (:attr:`Objective.offset`), which the registration and then the fit
    estimate (the block's derivative in an offset is minus the road's slope, so the block
    registers the runs to the road's resolution). For runs at the same speed with the same
    vehicle, the bridge part of each road is the same in every run and cancels in the block:
    it then informs the offsets but not the bridge; it informs the bridge when the runs' speeds
    or vehicles differ. Each evaluation computes each run's road in a second pass
    (:meth:`vbisi.inverse.objective.Objective.road`; on the compiled backend by :func:`road_rows`,
    the bridge's deflection under the axles from the compiled time loop, equal to rounding).
    """

    def __init__(
        self,
        objectives: Sequence[Objective],
        *,
        share_vehicle: bool = True,
        road: str = "own",
        weights: Sequence[float] | None = None,
        share_road: bool | None = None,
        reverse: Sequence[bool] | None = None,
        road_grid: np.ndarray | None = None,
    ):
        if share_road is not None:
            warnings.warn(
                "JointObjective(share_road=...) is deprecated: use road='shared' or road='own'",
                DeprecationWarning,
                stacklevel=2,
            )
            road = "shared" if share_road else "own"
        if road not in ROAD_MODES:
            raise InputError(
                f"must be one of {', '.join(map(repr, ROAD_MODES))}, got {road!r}", field="joint.road"
            )
        objectives = tuple(objectives)
        if not objectives:
            raise InputError("needs at least one run", field="runs")
        k0 = objectives[0].known
        for i, obj in enumerate(objectives[1:], start=1):
            k = obj.known
            if k.n_elements != k0.n_elements or not math.isclose(k.length, k0.length):
                raise InputError(
                    f"run {i} has a {k.length:g} m bridge of {k.n_elements} elements, run 0 a "
                    f"{k0.length:g} m bridge of {k0.n_elements}: a joint identification needs "
                    "one bridge",
                    source=run_label(obj, i),
                    field="known",
                )
            if k.cu_identified != k0.cu_identified:
                raise InputError(
                    f"run {i} {'identifies' if k.cu_identified else 'states'} the tyre damping, run 0 "
                    f"{'identifies' if k0.cu_identified else 'states'} it: a joint identification "
                    "needs one of the two ([prior] or [known] cu1, cu2) for every run",
                    source=run_label(obj, i),
                    field="prior.cu1",
                )
            if share_vehicle:
                for name in ("M", "D", "inertia_factor", "cu1", "cu2"):
                    a, b = getattr(k, name), getattr(k0, name)
                    if not math.isclose(a, b, rel_tol=1e-12):
                        raise InputError(
                            f"run {i} has {name} = {a:g}, run 0 {b:g}: a shared vehicle needs "
                            "the same knowns (use share_vehicle=False for different vehicles)",
                            source=run_label(obj, i),
                            field=f"known.{name}",
                        )
        if k0.cu_identified and not share_vehicle:
            raise InputError(
                "the tyre damping is identified only with a shared vehicle (share_vehicle=True); "
                "for a vehicle per run state it known ([known] cu1, cu2)",
                source=run_label(objectives[0], 0),
                field="prior.cu1",
            )
        self.objectives = objectives
        self.known = k0
        self.n_runs = len(objectives)
        flags = np.zeros(self.n_runs, dtype=bool) if reverse is None else np.asarray(reverse, dtype=bool)
        if flags.shape != (self.n_runs,):
            raise InputError(f"needs {self.n_runs} flags (one per run)", field="reverse")
        self.reverse = flags ^ flags[0]
        single = len(k0.names)
        ei = np.arange(12, 12 + k0.n_elements)
        self._perm = []  # run i's theta is theta_joint's (own bridge part) at these entries
        for r in self.reverse:
            perm = np.arange(single)
            if r:
                perm[ei] = ei[::-1]
            self._perm.append(perm)
        self.share_vehicle = bool(share_vehicle)
        self.road_mode = road
        self.registration: Any = None
        self.n_elements = k0.n_elements
        self.single_names = k0.names  # 12 + Ne (+ cu1, cu2 where identified: the vehicle's)
        bridge_names = BRIDGE_UNKNOWNS + tuple(f"EI_{j + 1}" for j in range(self.n_elements))
        if self.share_vehicle:
            self.names = self.single_names
        else:
            self.names = (
                tuple(f"{n}[{i}]" for i in range(self.n_runs) for n in VEHICLE_UNKNOWNS) + bridge_names
            )
        lengths = np.array([obj.grid.size for obj in objectives], dtype=float)
        if weights is None:
            w = lengths.mean() / lengths
        else:
            w = np.asarray(weights, dtype=float)
            if w.shape != (self.n_runs,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
                raise InputError(f"needs {self.n_runs} finite values > 0 (one per run)", field="weights")
        self.weights = w
        self.sqrt_weights = np.sqrt(w)
        inputs = {obj.input for obj in objectives}
        self.input = inputs.pop() if len(inputs) == 1 else "mixed"
        self._road = (
            _SharedRoad(objectives, self.reverse, k0.length, road_grid)
            if road == "shared" and self.n_runs > 1
            else None
        )
        grids = [obj.grid for obj in objectives]
        if self._road is not None:
            grids += [self._road.grid] * self.n_runs
        self.grid = np.concatenate(grids)
        self.size = self.grid.size
        self.nfev = 0
        self.noise_rms: np.ndarray | None = None  # (N, 4) once noise-weighted (identify)
        self.executor: Any = None
        """Where a joint problem's per-crossing Jacobian blocks are computed: None (here), or an
        object with ``scatter(list) -> list`` and ``map(fn, *iterables) -> list`` (a Dask
        cluster's: :class:`vbisi.app.cluster.RunMap`); the same numbers either way."""

    is_joint = True
    """:func:`vbisi.inverse.identify.identify` dispatches on it."""

    @property
    def share_road(self) -> bool:
        """Whether the runs share one road (``road == "shared"``)."""
        return self.road_mode == "shared"

    def reweighted(self, weights: Sequence[float]) -> JointObjective:
        """The same runs with other weights (nothing is recomputed per run)."""
        return self.like(self.objectives, weights)

    def like(self, objectives, weights=None, *, regrid: bool = False) -> JointObjective:
        """A joint objective of other ``objectives`` (the same crossings with corrected positions,
        say) posed as this one (sharing, weights unless ``weights`` is given, noise levels, the
        shared road's grid).

        ``regrid``: the shared road's grid set again where ``objectives`` are (their offsets:
        :class:`_SharedRoad`), as after the runs' registration; otherwise kept, so that the
        stacked residual keeps its rows while a fit moves the offsets.
        """
        keep = self._road is not None and not regrid
        new = JointObjective(
            objectives,
            share_vehicle=self.share_vehicle,
            road=self.road_mode,
            weights=self.weights if weights is None else weights,
            reverse=self.reverse,
            road_grid=self._road.grid if keep else None,
        )
        new.noise_rms = self.noise_rms
        new.executor = self.executor
        new.registration = self.registration
        return new

    def road_overrun(self) -> np.ndarray:
        """How far (m) each run reads the shared road's grid past its own road's ends, shape (N,).

        0 where the reading lies inside the run's grid (and for every run without a shared
        road). The grid is set ``ROAD_MARGIN`` inside every run's road at the offsets it was
        set at (:meth:`like` with ``regrid``); a fit that moves an offset further reads past the
        end, where the road is held at its end value.
        """
        if self._road is None:
            return np.zeros(self.n_runs)
        road = self._road
        out = np.zeros(self.n_runs)
        for i, (obj, rd) in enumerate(zip(self.objectives, road.readings(self.objectives), strict=True)):
            x = road.reading_at(i, rd, obj)
            out[i] = max(0.0, float(obj.grid[0] - x.min()), float(x.max() - obj.grid[-1]))
        return out

    @property
    def offsets(self) -> np.ndarray:
        """Each run's along-track position offset, m (:meth:`Objective.with_offset`), shape (N,)."""
        return np.array([float(getattr(o, "offset", 0.0)) for o in self.objectives])

    def with_offsets(self, offsets: Sequence[float] | np.ndarray) -> JointObjective:
        """The same runs, run i's axles ``offsets[i]`` m further along than its positions say.

        Each crossing has its own GPS bias: :meth:`vbisi.inverse.objective.Objective.with_offset` per
        run (added to any offset the run already has); the weights are kept.
        """
        d = np.asarray(offsets, dtype=float)
        if d.shape != (self.n_runs,) or not np.all(np.isfinite(d)):
            raise InputError(f"needs {self.n_runs} finite values (one per run)", field="offsets")
        objs = [o if v == 0.0 else o.with_offset(float(v)) for o, v in zip(self.objectives, d, strict=True)]
        return self.like(objs)

    def run_slices(self) -> list[slice]:
        """Where each run's block lies in the stacked residual."""
        edges = np.cumsum([0] + [o.grid.size for o in self.objectives])
        return [slice(int(a), int(b)) for a, b in itertools.pairwise(edges)]

    def noise_samples(self, theta_joint: np.ndarray, samples: int, seed) -> np.ndarray | None:
        """Propagated noise residuals of the stacked residual at ``theta_joint``, shape (K, size).

        Each run's own noise (:attr:`noise_rms`, set by the noise weighting of
        :func:`vbisi.inverse.identify.identify`) through :meth:`Objective.noise_residuals`, weighted as
        the run is; None without a noise level per run. With the shared road the same draws
        also go through each run's road (:meth:`Objective.with_accelerations`, no gravity) into
        the shared-road block.
        """
        if self.noise_rms is None:
            return None
        rng = np.random.default_rng(seed)
        parts, roads = [], []
        thetas = self.split(theta_joint)
        for obj, t, s, rms in zip(self.objectives, thetas, self.sqrt_weights, self.noise_rms, strict=True):
            if not (hasattr(obj, "noise_residuals") and np.all(np.isfinite(rms))):
                return None
            draws = rng.standard_normal((samples, *obj.measurement.acc.shape)) * rms
            parts.append(s * obj.noise_residuals(t, draws))
            if self._road is not None:
                roads.append(draws)
        if self._road is not None:
            runs = self._road.noise_roads(thetas, self.objectives, roads)  # per run (m, K)
            blocks = [
                self._road.block(np.column_stack([r[:, k] for r in runs]), self.sqrt_weights)
                for k in range(samples)
            ]
            parts.append(np.array(blocks))
        return np.hstack(parts)

    # ------------------------------------------------------------------ parameter maps

    @property
    def n_parameters(self) -> int:
        """Length of ``theta_joint``."""
        return len(self.names)

    def split(self, theta_joint: np.ndarray) -> list[np.ndarray]:
        """Per-run parameter vectors from the joint one.

        Parameters
        ----------
        theta_joint : ndarray, shape (n_parameters,)

        Returns
        -------
        list of ndarray, each shape (12 + Ne,)
            Run i's ``theta`` in the single-run order of :func:`vbisi.model.params.parameter_names`
            (a reversed run's ``EI_j`` in its own direction: :attr:`reverse`).
        """
        theta_joint = np.asarray(theta_joint, dtype=float)
        if theta_joint.shape != (self.n_parameters,):
            raise InputError(
                f"needs {self.n_parameters} values, got shape {theta_joint.shape}", field="theta"
            )
        if self.share_vehicle:
            return [theta_joint[perm] for perm in self._perm]
        bridge = theta_joint[N_VEHICLE * self.n_runs :]
        return [
            np.concatenate([theta_joint[N_VEHICLE * i : N_VEHICLE * (i + 1)], bridge])[perm]
            for i, perm in enumerate(self._perm)
        ]

    def combine(self, thetas: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
        """The joint vector from per-run vectors (the inverse of :meth:`split`).

        Parameters
        ----------
        thetas : sequence of ndarray, each shape (12 + Ne,); or one ndarray of that shape
            Per-run parameter vectors; a single vector stands for every run (e.g. a prior).

        Returns
        -------
        ndarray, shape (n_parameters,)
            A parameter shared by the runs takes the geometric mean of their values (every
            unknown is positive), so ``combine(split(t)) == t`` and a single vector maps to
            itself for the shared entries.
        """
        single = len(self.single_names)
        arr = np.asarray(thetas, dtype=float)
        if arr.shape == (single,):
            if np.any(arr <= 0):
                raise InputError("every value must be > 0", field="theta")
            if self.share_vehicle:
                return arr.copy()
            return np.concatenate([np.tile(arr[:N_VEHICLE], self.n_runs), arr[N_VEHICLE:]])
        if arr.shape != (self.n_runs, single):
            raise InputError(
                f"needs one vector of {single} values or {self.n_runs} of them, got shape {arr.shape}",
                field="theta",
            )
        if np.any(arr <= 0):
            raise InputError("every value must be > 0", field="theta")
        arr = np.array([a[perm] for a, perm in zip(arr, self._perm, strict=True)])  # run 0's frame
        bridge = _geomean(arr[:, N_VEHICLE:])
        if self.share_vehicle:
            return np.concatenate([_geomean(arr[:, :N_VEHICLE]), bridge])
        return np.concatenate([arr[:, :N_VEHICLE].ravel(), bridge])

    def feasible(self, theta_joint: np.ndarray) -> bool:
        """Whether every run's parameters are feasible (paper Sec. 4.5.3)."""
        theta_joint = np.asarray(theta_joint, dtype=float)
        if theta_joint.shape != (self.n_parameters,):
            return False
        return all(
            is_feasible(t, obj.known) for t, obj in zip(self.split(theta_joint), self.objectives, strict=True)
        )

    # ------------------------------------------------------------------ evaluation

    def residual(self, theta_joint: np.ndarray) -> np.ndarray:
        """The stacked, weighted residual, shape (size,); all inf if any run is infeasible."""
        self.nfev += 1
        if not self.feasible(theta_joint):
            return np.full(self.size, np.inf)
        thetas = self.split(theta_joint)
        parts = [
            s * obj.residual(t) for s, obj, t in zip(self.sqrt_weights, self.objectives, thetas, strict=True)
        ]
        if self._road is not None:
            parts.append(self._road.residual(thetas, self.sqrt_weights))
        return np.concatenate(parts)

    def __call__(self, theta_joint: np.ndarray) -> float:
        """J(theta_joint) = sum of the squared stacked residual; inf if infeasible."""
        r = self.residual(theta_joint)
        if not np.all(np.isfinite(r)):
            return np.inf
        return float(r @ r)

    def run_values(self, theta_joint: np.ndarray) -> np.ndarray:
        """Each run's own (unweighted) objective J_i at its part of ``theta_joint``, shape (N,)."""
        if not self.feasible(theta_joint):
            return np.full(self.n_runs, np.inf)
        return np.array([obj(t) for obj, t in zip(self.objectives, self.split(theta_joint), strict=True)])

    def road(self, theta_joint: np.ndarray) -> RoadEstimate:
        """The first run's road estimate at its part of ``theta_joint``."""
        return self.objectives[0].road(self.split(theta_joint)[0])

    def shared_road(self, theta_joint: np.ndarray) -> SharedRoadEstimate | None:
        """The road under every run at ``theta_joint`` and the runs' offsets (None unless
        ``road == "shared"`` with two or more runs)."""
        if self._road is None:
            return None
        return self._road.estimate(self.split(theta_joint), self.objectives)

    def bridge(self, theta_joint: np.ndarray) -> BridgeEstimate:
        """The first run's bridge estimate at its part of ``theta_joint``."""
        return self.objectives[0].bridge(self.split(theta_joint)[0])


ROAD_MODES = ("own", "shared")
"""How a joint fit treats the road: each crossing's own (``"own"``), or one road under every
crossing, the crossings registered on it (``"shared"``; ``[joint] road`` of the identification file)."""

ROAD_MARGIN = 1.0
"""m: the shared road's grid stops this far inside the runs' common stretch at their offsets
(room for the offsets to move in the fit: the grid is set where the runs are registered,
:meth:`JointObjective.like` with ``regrid``)."""

SCALE_SLOPES = 2
"""``slopes`` of :meth:`_SharedRoad.run_parts` for the offsets' slope and the speed scales' terms."""


def slope_terms(offset_cols, scale_cols=None) -> int:
    """``slopes`` of :meth:`_SharedRoad.run_parts` for these free columns: :data:`SCALE_SLOPES`
    with any free speed scale or drift, 1 with a free offset only, else 0."""
    if scale_cols is not None and any(tuple(c) != (None, None) for c in scale_cols):
        return SCALE_SLOPES
    return int(any(c is not None for c in offset_cols))


DRIFT_FREE = True
"""Whether a crossing whose speed scale is free in a shared-road fit also has a free quadratic
drift (:func:`scaled`; benchmarks compare)."""

DRIFT_SIGMA = 0.01
"""m: prior sd of a free drift (the quadratic part of the position error, its value at the
bridge's ends relative to mid-span): the RMS of that coefficient over the independent
generator's smooth-road sessions without axle delays was 8.8 mm (largest 29 mm;
``benchmarks/joint_acceptance.py --drift-shape``)."""

DRIFT_STEP = 1e-3
"""m: central-difference step of the residual's derivative in the drift."""


def speed_scale_of(obj) -> float:
    """A crossing's speed scale in a joint fit (1 unless :func:`scaled_objective` built it)."""
    return float(getattr(obj, "speed_scale", 1.0))


def drift_of(obj) -> float:
    """A crossing's drift in a joint fit, m, in its own direction (0 unless :func:`scaled_objective`
    built it)."""
    return float(getattr(obj, "drift", 0.0))


def scaled_objective(measured: Objective, values, cache: dict | None = None) -> Objective:
    """A crossing's objective at its nuisance ``values`` (offset m, latency 0, speed scale; and a
    drift, m, where given) for a shared-road fit.

    The bridge sees the measured positions corrected as
    :func:`vbisi.inverse.objective.bridge_positions` corrects them, the axles' mean ``xbar``
    moved to ``y(xbar) = L/2 + s (xbar - L/2) + q ((xbar - L/2) / h)^2 + d`` (``q`` the drift,
    ``h = L/2``) with the wheelbase kept (:meth:`Objective.with_bridge_positions`). The road stays
    on the measured grid and the shared-road block reads it where the corrections put the common
    grid (:meth:`_SharedRoad.where`): the objective carries ``offset``, ``speed_scale`` and
    ``drift`` for it. The two axles' roads are registered against each other on that grid
    (:func:`registered_roads`): under a local scale ``y'`` a wheelbase ``D`` spans ``D / y'`` of
    the measured positions, so the front and the rear axle's roads are read ``D (1 - 1/y') / 2``
    behind and ahead of their measured positions (a scale 5e-4 off on a 4.85 m wheelbase moves
    them 2.4 mm against each other, which on a road with short waves is a misfit the fit check
    sees). ``cache`` (a dict, optional) keeps the registered roads per ``(s, q)``: the offset
    moves only the bridge. With the scale at 1 and no drift this is exactly the offset's
    objective (:meth:`Objective.with_nuisance`).
    """
    d, tau, s = (float(v) for v in values[:3])
    q = float(values[3]) if len(values) > 3 else 0.0
    if tau != 0.0:
        raise InputError("a scaled objective takes no latency", field="nuisance.latency")
    if s == 1.0 and q == 0.0:
        return measured.with_nuisance(d)
    m = measured.measurement
    L = measured.known.length
    x = bridge_positions(m.t, m.x, L, d, 0.0, s)
    if q != 0.0:
        w = (m.x.mean(axis=1, keepdims=True) - 0.5 * L) / (0.5 * L)
        x = x + q * w**2
    key = (s, q)
    roads = None if cache is None else cache.get(key)
    if roads is None:
        roads = registered_roads(measured, s, q)
        if cache is not None:
            if len(cache) >= REGISTERED_CACHE:
                cache.pop(next(iter(cache)))
            cache[key] = roads
    new = roads.with_bridge_positions(x)
    new.offset = d
    new.speed_scale = s
    new.drift = q
    return new


REGISTERED_CACHE = 4
"""Registered roads (:func:`registered_roads`) kept per crossing, by ``(scale, drift)``: the
offset's columns of a Jacobian reuse the estimate's (an offset moves only the bridge); the scale's
and the drift's central differences each build their own."""


def registered_roads(measured: Objective, s: float, q: float = 0.0) -> Objective:
    """``measured`` with its two axles' roads registered against each other under a speed scale
    ``s`` and drift ``q`` (m) about mid-span (:func:`scaled_objective`), on its own grid.

    The true mean position is ``y(xbar)``, the axles ``D/2`` ahead of and behind it; in the
    measured positions they sit ``D / (2 y'(xbar))`` from ``xbar`` (``y' = s + 2 q (xbar -
    L/2) / h^2``, ``h = L/2``), so each axle's samples are moved by ``+-(D/2)(1/y' - 1)`` along
    the grid (``D`` the measured spacing). Where that uncovers an end of the grid (the front's
    first sample moved ahead, the rear's last moved back), the grid point or two beyond it are
    extrapolated linearly from the axle's two end samples (:attr:`Objective.grid_reach`): the
    move is a centimetre at most for a 0.5 % scale, about a sample step. (Tapering the move to
    0 near the ends instead distorted the road read there, and the residual's filters carried
    that metres in: 3-4e-4 RMS over the first and last 5 m of an independent-generator
    crossing at a 0.5 % scale for a 0.25 m taper.) Everything is rebuilt on the moved positions
    (:meth:`Objective.with_positions`, ~25 ms); the bridge still sees the measured positions.
    """
    m = measured.measurement
    L = measured.known.length
    xbar = m.x.mean(axis=1)
    half = 0.5 * (m.x[:, 0] - m.x[:, 1])
    slope = s + 2.0 * q * (xbar - 0.5 * L) / (0.5 * L) ** 2
    if not np.all(slope > 0.5):
        raise InputError("the speed scale and drift fold the positions back", field="nuisance.speed_scale")
    move = half * (1.0 / slope - 1.0)
    x = np.column_stack([m.x[:, 0] + move, m.x[:, 1] - move])
    return measured.with_positions(x, reach=float(np.max(np.abs(move))) * (1.0 + 1e-9))


@dataclasses.dataclass(frozen=True)
class SharedRoadEstimate:
    """The road under every crossing of a campaign (:meth:`JointObjective.shared_road`).

    Attributes
    ----------
    x : ndarray, shape (m,)
        Grid, m, in the first crossing's positions corrected by its offset (where the road is).
    r : ndarray, shape (m,)
        The runs' mean road (both axles of each), m, linear trend removed.
    std : ndarray, shape (m,)
        Its standard error, m: the runs' scatter about it over ``sqrt(N)``.
    runs : ndarray, shape (m, N)
        Each run's road (mean of its axles) at the grid, at its offset.
    """

    x: np.ndarray
    r: np.ndarray
    std: np.ndarray
    runs: np.ndarray


class JointJacobian:
    """A joint problem's Jacobian by blocks (:meth:`JointProblem.structured_jac`).

    Rows: each run's own residual (its ``rows`` slice) in its parameter columns ``idx`` and
    its nuisances' columns; then the shared-road block (:class:`RoadJacobian`, or none); then
    ``extra`` (dense, the prior's rows). Zeros elsewhere.

    Parameters
    ----------
    n_x : int
        Columns.
    size : int
        Rows of the stacked residual (the runs' and the road block's), before ``extra``.
    """

    def __init__(self, n_x: int, size: int):
        self.n_x, self.size = int(n_x), int(size)
        self.runs: list[tuple[slice, np.ndarray, np.ndarray]] = []
        self.road: RoadJacobian | None = None
        self.extra = np.zeros((0, self.n_x))

    def add_run(self, rows: slice, idx: np.ndarray, block: np.ndarray, cols: np.ndarray, nb: np.ndarray):
        """Run rows ``rows``: ``block`` in columns ``idx``, ``nb`` in columns ``cols``."""
        self.runs.append((rows, np.concatenate([idx, cols]).astype(int), np.column_stack([block, nb])))

    @property
    def shape(self) -> tuple[int, int]:
        return (self.size + self.extra.shape[0], self.n_x)

    def dense(self) -> np.ndarray:
        """The Jacobian as one matrix."""
        out = np.zeros(self.shape)
        for rows, cols, B in self.runs:
            out[rows, cols] += B
        if self.road is not None:
            out[self.size - self.road.size : self.size] = self.road.dense()
        out[self.size :] = self.extra
        return out

    def gram(self) -> np.ndarray:
        """``J'J``, shape (n_x, n_x)."""
        out = self.extra.T @ self.extra
        for _, cols, B in self.runs:
            out[np.ix_(cols, cols)] += B.T @ B
        if self.road is not None:
            out += self.road.gram()
        return out

    def rmatvec(self, f: np.ndarray) -> np.ndarray:
        """``J' f``, shape (n_x,)."""
        f = np.asarray(f, dtype=float)
        out = self.extra.T @ f[self.size :]
        for rows, cols, B in self.runs:
            out[cols] += B.T @ f[rows]
        if self.road is not None:
            out += self.road.rmatvec(f[self.size - self.road.size : self.size])
        return out

    def matvec(self, v: np.ndarray) -> np.ndarray:
        """``J v``, shape (rows,)."""
        v = np.asarray(v, dtype=float)
        out = np.zeros(self.shape[0])
        for rows, cols, B in self.runs:
            out[rows] += B @ v[cols]
        if self.road is not None:
            out[self.size - self.road.size : self.size] = self.road.matvec(v)
        out[self.size :] = self.extra @ v
        return out


def fitted_out(rows: np.ndarray, q: np.ndarray | None) -> np.ndarray:
    """``rows`` (on axis 0) less their least-squares fit by the orthonormal columns ``q`` (None:
    ``rows`` themselves): the shared-road block's lines removed (:meth:`_SharedRoad.block`,
    :class:`RoadJacobian`)."""
    return rows if q is None else rows - q @ (q.T @ rows)


class RoadJacobian:
    """The shared-road block's Jacobian by runs (:meth:`_SharedRoad.jacobian_parts`).

    Row block i (the grid's ``m`` rows of run i) is ``c_i (Z_i - Zbar)``, ``Zbar`` the runs'
    mean of ``Z_k``, with ``Z_i = FA_i E_i + Fs_i w_i' + Ga_i a_i' + Gb_i b_i'``: ``FA_i`` (m,
    len(index[i])) the filtered derivatives of run i's road in its own log-parameters, placed at
    ``index[i]`` by ``E_i``; ``Fs_i`` its filtered slope (signed by the direction its road is
    read in, over its speed scale); ``w_i`` over the columns of the free offsets, ``1/N`` each
    less 1 at run i's own, each signed by that run's direction (an offset along a reversed run's
    way moves it back in run 0's positions). With free speed scales (:class:`_SharedRoad`,
    "Notes"), ``Ga_i`` and ``Gb_i`` are its filtered, signed slope times ``(g - L/2) / s_i`` and
    ``(u_i - L/2) / s_i`` (``g`` the grid, ``u_i`` where run i reads it), over the columns of
    the free scales by ``a_i`` (``1/N`` each) and ``b_i`` (-1 at run i's own); with free drifts
    alike ``Qa_i``, ``Qb_i`` with ``((g - L/2) / h)^2`` and ``((u_i - L/2) / h)^2`` (``h = L/2``)
    over the drifts' columns (``signs_k / N`` each, ``-signs_i`` at its own). Everything the
    optimizers need (the dense matrix, ``J'J``, ``J'f``) is formed from these in O(N m) work per
    column group, never the (N m, n_x) matrix unless asked.

    Parameters
    ----------
    n_x : int
        Columns.
    index : list of ndarray of int
        Each run's parameter columns.
    fa : list of ndarray
        Each run's ``FA_i``, shape (m, len(index[i])).
    fs : ndarray, shape (m, N)
        Each run's filtered slope (zeros without free offsets).
    offset_cols : list of int or None
        Each run's free offset column.
    c : ndarray, shape (N,)
        Each run's row weight.
    signs : ndarray, shape (N,), optional
        Each run's direction (1, or -1 reversed: :class:`JointObjective` ``reverse``).
    gs : ndarray, shape (m, N, 4), optional
        Each run's ``Ga_i``, ``Gb_i``, ``Qa_i``, ``Qb_i`` (needed with free scales or drifts).
    scale_cols : list of (int or None, int or None), optional
        Each run's free speed-scale and drift columns (default none).
    lines : ndarray, shape (N m, j), optional
        Orthonormal columns fitted out of the block last (the runs' engine lines' residue,
        :meth:`_SharedRoad.stacked_lines`): the Jacobian is then ``(I - Q Q') J``.
    """

    def __init__(self, n_x, index, fa, fs, offset_cols, c, signs=None, gs=None, scale_cols=None, lines=None):
        self.n_x, self.index, self.fa, self.fs = int(n_x), index, fa, np.asarray(fs, dtype=float)
        self.lines = lines
        self.offset_cols, self.c = offset_cols, np.asarray(c, dtype=float)
        self.n = len(fa)
        self.m = self.fs.shape[0]
        self.size = self.n * self.m
        free = [k for k, col in enumerate(offset_cols) if col is not None]
        self._free = np.array(free, dtype=int)
        self._cols = np.array([offset_cols[k] for k in free], dtype=int)
        W = np.full((self.n, self._free.size), 1.0 / self.n)  # row i: w_i over the free columns
        W[self._free, np.arange(self._free.size)] -= 1.0
        if signs is not None:
            W *= np.asarray(signs, dtype=float)[self._free][None, :]
        self._W = W
        pairs = [(None, None)] * self.n if scale_cols is None else [tuple(c) for c in scale_cols]
        # The scale and drift terms: (vectors (m, N), weights (N, k), their k columns).
        self._terms: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        sg = np.ones(self.n) if signs is None else np.asarray(signs, dtype=float)
        for q in range(2):  # 0: the scales (Ga, Gb), 1: the drifts (Qa, Qb)
            free_q = [k for k, c in enumerate(pairs) if c[q] is not None]
            if not free_q:
                continue
            g = np.asarray(gs, dtype=float)
            if g.shape != (self.m, self.n, 4):
                raise InputError(f"needs the scale terms of shape {(self.m, self.n, 4)}", field="gs")
            cols = np.array([pairs[k][q] for k in free_q], dtype=int)
            Wa = np.full((self.n, cols.size), 1.0 / self.n)
            Wb = np.zeros((self.n, cols.size))
            Wb[np.array(free_q, dtype=int), np.arange(cols.size)] = -1.0
            if q == 1:  # a drift along a reversed run's way moves it back in run 0's positions
                Wa *= sg[np.array(free_q, dtype=int)][None, :]
                Wb *= sg[:, None]
            self._terms += [(g[:, :, 2 * q], Wa, cols), (g[:, :, 2 * q + 1], Wb, cols)]

    def _zbar(self, weights=None) -> np.ndarray:
        """``sum_k weights_k Z_k`` (default the mean), shape (m, n_x)."""
        a = np.full(self.n, 1.0 / self.n) if weights is None else np.asarray(weights, dtype=float)
        out = np.zeros((self.m, self.n_x))
        for k in range(self.n):
            out[:, self.index[k]] += a[k] * self.fa[k]
        if self._cols.size:
            out[:, self._cols] += (self.fs * a[None, :]) @ self._W
        for V, W, cols in self._terms:
            out[:, cols] += (V * a[None, :]) @ W
        return out

    def _z(self, i: int) -> np.ndarray:
        out = np.zeros((self.m, self.n_x))
        out[:, self.index[i]] += self.fa[i]
        if self._cols.size:
            out[:, self._cols] += np.outer(self.fs[:, i], self._W[i])
        for V, W, cols in self._terms:
            out[:, cols] += np.outer(V[:, i], W[i])
        return out

    def _project(self, rows: np.ndarray) -> np.ndarray:
        """``rows`` (the block's N m on axis 0) less their fit by :attr:`lines` (none: themselves)."""
        return fitted_out(rows, self.lines)

    def dense(self) -> np.ndarray:
        """The block's Jacobian, shape (N m, n_x)."""
        zbar = self._zbar()
        out = np.empty((self.size, self.n_x))
        for i in range(self.n):
            out[i * self.m : (i + 1) * self.m] = self.c[i] * (self._z(i) - zbar)
        return self._project(out)

    def gram(self) -> np.ndarray:
        """``J'J`` of the block, shape (n_x, n_x): ``sum_i c_i^2 Z_i'Z_i - Zbar'K - K'Zbar +
        sum(c^2) Zbar'Zbar`` with ``K = sum_i c_i^2 Z_i``."""
        c2 = self.c**2
        out = np.zeros((self.n_x, self.n_x))
        for i in range(self.n):
            B = np.column_stack([self.fa[i], self.fs[:, i]])
            G = c2[i] * (B.T @ B)
            idx = self.index[i]
            k = idx.size
            out[np.ix_(idx, idx)] += G[:k, :k]
            if self._cols.size:
                w = self._W[i]
                cross = np.outer(G[:k, k], w)
                out[np.ix_(idx, self._cols)] += cross
                out[np.ix_(self._cols, idx)] += cross.T
                out[np.ix_(self._cols, self._cols)] += G[k, k] * np.outer(w, w)
            if self._terms:  # the scales' and drifts' terms: M maps [Ga_i, Gb_i, ...] onto columns
                V = np.column_stack([t[0][:, i] for t in self._terms])
                M = np.zeros((len(self._terms), self.n_x))
                for r, (_, W, cols) in enumerate(self._terms):
                    M[r, cols] += W[i]
                G12, G22 = c2[i] * (B.T @ V), c2[i] * (V.T @ V)
                cross = G12[:k] @ M
                out[idx, :] += cross
                out[:, idx] += cross.T
                out += M.T @ G22 @ M
                if self._cols.size:
                    w = np.zeros(self.n_x)
                    w[self._cols] = self._W[i]
                    oc = np.outer(w, G12[k] @ M)
                    out += oc + oc.T
        zbar, K = self._zbar(), self._zbar(c2)
        ZK = zbar.T @ K
        out = out - ZK - ZK.T + c2.sum() * (zbar.T @ zbar)
        if self.lines is not None:  # less what the lines take: J'(I - QQ')J = J'J - U'U, U = Q'J
            u = np.zeros((self.lines.shape[1], self.n_x))
            for i in range(self.n):
                u += self.lines[i * self.m : (i + 1) * self.m].T @ (self.c[i] * (self._z(i) - zbar))
            out -= u.T @ u
        return out

    def rmatvec(self, f: np.ndarray) -> np.ndarray:
        """``J' f`` of the block for ``f`` of shape (N m,)."""
        F = self._project(np.asarray(f, dtype=float)).reshape(self.n, self.m)  # run after run
        out = np.zeros(self.n_x)
        cf = self.c[:, None] * F
        for i in range(self.n):
            out[self.index[i]] += self.fa[i].T @ cf[i]
        if self._cols.size:
            out[self._cols] += self._W.T @ np.einsum("mi,im->i", self.fs, cf)
        for V, W, cols in self._terms:
            out[cols] += W.T @ np.einsum("mi,im->i", V, cf)
        return out - self._zbar().T @ cf.sum(axis=0)

    def matvec(self, v: np.ndarray) -> np.ndarray:
        """``J v`` of the block, shape (N m,)."""
        v = np.asarray(v, dtype=float)
        zv = np.empty((self.n, self.m))
        u = self._W @ v[self._cols] if self._cols.size else np.zeros(self.n)
        us = [W @ v[cols] for _, W, cols in self._terms]
        for i in range(self.n):
            zv[i] = self.fa[i] @ v[self.index[i]] + self.fs[:, i] * u[i]
            for (V, _, _), ui in zip(self._terms, us, strict=True):
                zv[i] += V[:, i] * ui[i]
        return self._project((self.c[:, None] * (zv - zv.mean(axis=0))).ravel())


class _SharedRoad:
    """The shared-road block: each run's road (the mean of its two axles' estimates) at the
    common grid through its offset, minus the runs' mean road, band-filtered.

    The mean is the least-squares road given the runs (variable projection: one road profile
    on the grid, profiled out). The per-run residual ``R1 - R2`` is orthogonal to the axle mean,
    so the block adds only what differs between runs. Scaled by ``2 sqrt(N / (N - 1))`` so that
    independent axle noise of equal level has the per-sample variance of the runs' own blocks
    (``var(R1 - R2) = 2 s^2``, ``var(Rbar_i - mean) = (1 - 1/N) s^2 / 2``).

    Notes
    -----
    A run may also carry a speed scale ``s_i`` (:func:`scaled_objective`: its true positions
    ``L/2 + s_i (x - L/2) + d_i`` from its measured ``x``; positions that drift within the run,
    a distance travelled a little off). The grid point ``g`` is then the true position
    ``L/2 + sbar (g - L/2) + mean(d)`` (``sbar`` the runs' mean scale: the block does not change
    when every scale moves together, as for the offsets), which run i reads at its measured
    ``u_i = L/2 + (sbar (g - L/2) + mean(d) - d_i) / s_i`` (:meth:`where`), so that
    ``d u_i / d s_k = (g - L/2) / (N s_i) - [i == k] (u_i - L/2) / s_i``: the road's slope
    times the distance from mid-span (:class:`RoadJacobian`). With every scale 1 it is the
    offsets' reading exactly.
    """

    def __init__(self, objectives: tuple[Objective, ...], reverse=None, length: float = 0.0, grid=None):
        n = len(objectives)
        self.reverse = np.zeros(n, dtype=bool) if reverse is None else np.asarray(reverse, dtype=bool)
        self.length = float(length)
        self.signs = np.where(self.reverse, -1.0, 1.0)
        step = max(obj.filter.step for obj in objectives)
        if grid is not None:  # a joint posed again at other nuisance values keeps its rows
            self.grid = np.asarray(grid, dtype=float)
        else:
            # Run i reads the grid at grid + shift_i (its offset against the runs' mean): the
            # grid is where every run's reading lies ROAD_MARGIN inside its own stretch, so
            # that no reading runs off a road's end (np.interp would hold the end value there,
            # a step the block then charges to the vehicle) at offsets spread wider than that.
            shifts = self.shifts(objectives)
            ends = [
                (self.length - float(o.grid[-1]) - d, self.length - float(o.grid[0]) - d)
                if r
                else (float(o.grid[0]) - d, float(o.grid[-1]) - d)
                for o, r, d in zip(objectives, self.reverse, shifts, strict=True)
            ]  # each run's stretch in run 0's positions, less its shift
            lo = max(e[0] for e in ends) + ROAD_MARGIN
            hi = min(e[1] for e in ends) - ROAD_MARGIN
            if hi - lo < 1.0:
                raise InputError(
                    f"the runs' roads overlap on less than 1 m ({lo:.3g}..{hi:.3g} m): a shared "
                    "road needs runs over the same stretch",
                    field="joint.road",
                )
            self.grid = uniform_grid(lo, hi, step)
        cutoffs = [obj.filter.highpass_per_m for obj in objectives]
        f0 = objectives[0].filter
        self.filter = ResidualFilter(
            step=step,
            detrend_degree=f0.detrend_degree,
            highpass_per_m=None if any(c is None for c in cutoffs) else max(cutoffs),
            lowpass_per_m=f0.lowpass_per_m,
        )
        self._objectives = objectives
        self.scale = 2.0 * math.sqrt(n / (n - 1)) if n > 1 else 0.0
        self.size = self.grid.size * n
        self.compiled = True
        """Whether runs on the compiled backend compute their roads by :func:`road_rows`'s
        compiled path (False: :meth:`Objective.road`, the plain path it is held equal to)."""
        self._trends: dict[int, tuple] = {}
        self.line_bases = self._line_bases(objectives)
        """Each run's orthonormal columns (m, j) of its engine lines' residue in its road as the
        block reads it (None without lines): :meth:`stacked_lines`."""
        self._stacked: tuple[bytes, np.ndarray | None] | None = None

    def _line_bases(self, objectives) -> list[np.ndarray | None]:
        """What a residue of each run's lines (:attr:`Objective.lines_hz`) adds to its road (the
        axles' mean, each less its trend as :func:`road_rows` takes it) where the block reads
        it, filtered and orthonormalised; set where the runs are now (the offsets move the
        readings by centimetres in a fit: a sinusoid's span barely turns)."""
        reads = self.readings(objectives)
        out: list[np.ndarray | None] = []
        for i, (obj, rd) in enumerate(zip(objectives, reads, strict=True)):
            cols = [obj.line_columns((a,)) for a in (0, 1)]
            if cols[0] is None:
                out.append(None)
                continue
            own = np.column_stack(
                [c - Q @ (Q.T @ c) for c, Q in zip(cols, self._trend_bases(obj), strict=True)]
            )
            read = self.filter(interp_columns(self.reading_at(i, rd, obj), obj.grid, own))
            q = span_basis(read, LINE_RTOL)
            out.append(q if q.shape[1] else None)
        return out

    def stacked_lines(self, sqrt_w: np.ndarray) -> np.ndarray | None:
        """Orthonormal columns (N m, j) of what the runs' lines' residue adds to the block at
        run weights ``sqrt_w`` (None without lines), fitted out of it last (:meth:`block`).

        A residue ``Q_k a`` in run k's road adds ``c_i ([i == k] - 1/N) Q_k a`` to run i's
        deviation from the runs' mean (``c_i`` the row weight): fitted out together over the
        runs, a run's residue goes from the mean's share in every other run's rows too. A road
        does not lie in that span (it is the same under every run, so the deviations lose it).
        """
        key = np.asarray(sqrt_w, dtype=float).tobytes()
        if self._stacked is not None and self._stacked[0] == key:
            return self._stacked[1]
        n, m = len(self.line_bases), self.grid.size
        c = np.asarray(sqrt_w, dtype=float)
        cols = []
        for k, q in enumerate(self.line_bases):
            if q is None:
                continue
            block = np.zeros((n * m, q.shape[1]))
            for i in range(n):
                block[i * m : (i + 1) * m] = c[i] * (float(i == k) - 1.0 / n) * q
            cols.append(block)
        out = span_basis(np.column_stack(cols), LINE_RTOL) if cols else None
        self._stacked = (key, out if out is None or out.shape[1] else None)
        return self._stacked[1]

    def _road_rows(self, obj, thetas, acc=None) -> np.ndarray:
        """``road_rows`` with this block's cache of trend bases (the plain path if not compiled)."""
        if not self.compiled:
            return road_rows(obj, thetas, acc, compiled=False)
        return road_rows(obj, thetas, acc, trends=self._trend_bases(obj))

    def _trend_bases(self, obj) -> tuple[np.ndarray, np.ndarray]:
        """``obj``'s :meth:`Objective.road_trend_basis` of each axle, cached by its grid operators."""
        key = id(obj.interpolation)
        hit = self._trends.get(key)
        if hit is None or hit[0] is not obj.interpolation:
            if len(self._trends) > 4 * len(self._objectives):
                self._trends.clear()
            hit = (obj.interpolation, obj.road_trend_basis(0), obj.road_trend_basis(1))
            self._trends[key] = hit
        return hit[1:]

    def run_roads(self, thetas, objectives=None) -> tuple[np.ndarray, list[np.ndarray]]:
        """Each run's axle-mean road at the grid through its offset (and speed scale), shape
        (m, N), and the roads on the runs' own grids."""
        objectives = self._objectives if objectives is None else objectives
        reads = self.readings(objectives)
        cols, own = [], []
        for i, (obj, t, rd) in enumerate(zip(objectives, thetas, reads, strict=True)):
            rbar = self._road_rows(obj, np.asarray(t, dtype=float)[None, :])[:, 0]
            if not np.all(np.isfinite(rbar)):
                raise InputError("infeasible parameter vector", field="theta")
            own.append(rbar)
            cols.append(np.interp(self.reading_at(i, rd, obj), obj.grid, rbar))
        return np.column_stack(cols), own

    def noise_roads(self, thetas, objectives, draws) -> list[np.ndarray]:
        """Each run's road of noise-only accelerations (no gravity) at the grid, per draw:
        a list over runs of (m, K) arrays (``draws[i]`` of shape (K, n_steps, 4))."""
        reads = self.readings(objectives)
        out = []
        for i, (obj, t, rd, D) in enumerate(zip(objectives, thetas, reads, draws, strict=True)):
            t2 = np.asarray(t, dtype=float)[None, :]
            rows = np.column_stack([self._road_rows(obj, t2, acc)[:, 0] for acc in D])
            out.append(interp_columns(self.reading_at(i, rd, obj), obj.grid, rows))
        return out

    def where(
        self,
        i: int,
        shift: float,
        mean_scale: float = 1.0,
        scale: float = 1.0,
        mean_drift: float = 0.0,
        drift: float = 0.0,
    ) -> np.ndarray:
        """Run i's measured positions of the grid at its ``shift`` (:meth:`shifts`): ``grid +
        shift``, or from the other end ``length - (grid + shift)`` for a reversed run.

        With speed scales (:func:`speed_scale_of`: the run's own ``scale``, the runs' mean
        ``mean_scale``) and drifts (:func:`drift_of`, here in run 0's direction: the run's own
        ``drift``, the runs' mean ``mean_drift``): the measured ``u = L/2 + v`` of the true
        ``L/2 + mean_scale G + mean_drift (G/h)^2 + mean(d)`` (``G = grid - L/2``, ``h = L/2``;
        see Notes of :class:`_SharedRoad`), ``scale v + drift (v/h)^2 = mean_scale G +
        mean_drift (G/h)^2 + shift`` solved to first order in the drift, mirrored alike for a
        reversed run.
        """
        if scale == 1.0 and mean_scale == 1.0 and drift == 0.0 and mean_drift == 0.0:
            x = self.grid + shift
        else:
            mid = 0.5 * self.length
            G = self.grid - mid
            A = mean_scale * G + mean_drift * (G / mid) ** 2 + shift
            v = A / scale
            x = mid + (A - drift * (v / mid) ** 2) / scale
        return self.length - x if self.reverse[i] else x

    def reading_at(self, i: int, reading, obj) -> np.ndarray:
        """:meth:`where` of run i (objective ``obj``) at its ``reading`` (:meth:`readings`)."""
        shift, mean_scale, mean_drift = reading
        return self.where(
            i, shift, mean_scale, speed_scale_of(obj), mean_drift, self.signs[i] * drift_of(obj)
        )

    def shifts(self, objectives) -> np.ndarray:
        """Where each run's road is read: at its measured positions ``grid + mean(d) - d_i``.

        The road at true position ``X`` lies at measured ``X - d_i`` (:meth:`Objective.with_offset`);
        the grid follows the runs' mean offset, so that the block does not change when every
        offset moves together (no road comparison sees that: only the bridge and the positions'
        prior do). Without it the block's Gauss-Newton information on the common offset would
        be its noise's own slope, information it does not have.

        The offsets ``d`` are here in run 0's direction: a reversed run's own offset (along its
        own way) with its sign changed; it reads its road at :meth:`where`.
        """
        d = self.signs * np.array([float(getattr(o, "offset", 0.0)) for o in objectives])
        return d.mean() - d

    def readings(self, objectives) -> list[tuple[float, float, float]]:
        """Each run's ``(shift, mean scale, mean drift)`` for :meth:`where`: its :meth:`shifts`,
        the runs' mean speed scale (:func:`speed_scale_of`; 1 where none is scaled) and their
        mean drift in run 0's direction (:func:`drift_of`; 0 where none drifts)."""
        mean_scale = float(np.mean([speed_scale_of(o) for o in objectives]))
        mean_drift = float(np.mean(self.signs * np.array([drift_of(o) for o in objectives])))
        return [(float(v), mean_scale, mean_drift) for v in self.shifts(objectives)]

    def residual(self, thetas: list[np.ndarray], sqrt_w: np.ndarray, objectives=None) -> np.ndarray:
        R, _ = self.run_roads(thetas, objectives)
        return self.block(R, sqrt_w)

    def block(self, R: np.ndarray, sqrt_w: np.ndarray) -> np.ndarray:
        """The block of the runs' roads ``R`` (m, N) at the grid: their deviations from the
        mean, filtered and weighted, run after run."""
        dev = self.filter(R - R.mean(axis=1, keepdims=True))
        out = (dev * (self.scale * sqrt_w)[None, :]).ravel(order="F")
        return fitted_out(out, self.stacked_lines(sqrt_w))  # the runs' lines' residue: not road

    def jacobian_parts(
        self, objectives, thetas, p_runs, prior_runs, index, n_x, offset_cols, sqrt_w, scale, scale_cols=None
    ) -> RoadJacobian:
        """The block's Jacobian as per-run parts (:class:`RoadJacobian`), without the dense matrix.

        Run i's road ``R_i`` at the grid depends on its own log-parameters (forward differences,
        ``A_i``) and on the offsets through ``grid + mean(d) - d_i``: ``d R_i / d d_k = s_i (1/N -
        [i == k])`` with ``s_i`` its slope (over its speed scale, and the scales' columns of
        :class:`RoadJacobian` where ``scale_cols`` has free ones). The block is ``c_i F(R_i -
        mean_k R_k)`` with the linear filter ``F``, so its Jacobian is ``c_i (Z_i - mean_k Z_k)``
        with ``Z_i`` the filtered ``[A_i, s_i]`` mapped onto the columns: O(N m) numbers instead of
        O(N^2 m).
        """
        reads = self.readings(objectives)
        slopes = slope_terms(offset_cols, scale_cols)
        fa, fs = [], []
        for i, (obj, t, pr) in enumerate(zip(objectives, thetas, prior_runs, strict=True)):
            fa_i, fs_i = self.run_parts(i, obj, t, pr, p_runs[i], len(index[i]), reads[i], slopes)
            fa.append(fa_i)
            fs.append(fs_i)
        return self.assemble(n_x, index, fa, np.column_stack(fs), offset_cols, sqrt_w, scale, scale_cols)

    def assemble(self, n_x, index, fa, fs, offset_cols, sqrt_w, scale, scale_cols=None) -> RoadJacobian:
        """The :class:`RoadJacobian` of the runs' parts (:meth:`run_parts`): ``fs`` their slopes,
        shape (m, N), or with the speed scales' and drifts' terms (m, 5 N), run after run."""
        c = scale * self.scale * np.asarray(sqrt_w, dtype=float)
        n = len(fa)
        fs = np.asarray(fs, dtype=float)
        gs = None
        if fs.ndim == 2 and fs.shape[1] == 5 * n:  # each run's [slope, Ga, Gb, Qa, Qb] (SCALE_SLOPES)
            fs5 = fs.reshape(fs.shape[0], n, 5)
            fs, gs = fs5[:, :, 0], fs5[:, :, 1:]
        return RoadJacobian(
            n_x,
            [np.asarray(v) for v in index],
            fa,
            fs,
            list(offset_cols),
            c,
            self.signs,
            gs,
            scale_cols,
            self.stacked_lines(sqrt_w),
        )

    def run_parts(self, i, obj, t, pr, p_i, n_idx, shift, slopes) -> tuple[np.ndarray, np.ndarray]:
        """Run i's part of the block's Jacobian: its road's filtered forward differences in its
        first ``n_idx`` log-parameters ``p_i`` (shape (m, n_idx)) and its filtered, signed slope
        (shape (m,); zeros unless ``slopes``), read at its ``shift`` (:meth:`shifts`; or its
        ``(shift, mean scale, mean drift)``, :meth:`readings`).

        ``slopes``: 0 (False) none, 1 (True) the offsets' slope, :data:`SCALE_SLOPES` also the
        speed scales' and drifts' terms (:class:`RoadJacobian` ``gs``): then the second value has
        shape (m, 5), ``[slope, Ga, Gb, Qa, Qb]``.
        """
        reading = (float(shift), 1.0, 0.0) if np.ndim(shift) == 0 else tuple(float(v) for v in shift)
        s_i = speed_scale_of(obj)
        p_i = np.asarray(p_i, dtype=float)
        # One call for the road at t (the offsets' slope), at p_i and at each forward step.
        hs = np.array([1e-6 * max(1.0, abs(v)) for v in p_i[:n_idx]])
        Q = np.repeat(p_i[None, :], n_idx + 1, axis=0)
        Q[1 + np.arange(n_idx), np.arange(n_idx)] += hs
        rows = np.vstack([np.asarray(t, dtype=float)[None, :], pr * np.exp(Q)])
        own = self._road_rows(obj, rows)
        x = self.reading_at(i, reading, obj)
        F = interp_columns(x, obj.grid, own[:, 1:])
        fa = self.filter(np.nan_to_num((F[:, 1:] - F[:, :1]) / hs[None, :]))
        fs = np.zeros(self.grid.size)
        if slopes:
            # d x / d d_k = signs_i signs_k (1/N - [i == k]) / s_i: the slope signed by the reading
            # direction here, by the offset's in RoadJacobian's w
            slope = np.interp(x, obj.grid, np.gradient(own[:, 0], obj.grid))
            if s_i == 1.0 and reading[1:] == (1.0, 0.0) and drift_of(obj) == 0.0:
                fs = self.signs[i] * self.filter(slope)
            else:
                fs = self.filter(self.signs[i] * slope / s_i)
            if slopes == SCALE_SLOPES:
                # d u_i / d s_k = (g - L/2) / (N s_i) - [i == k] (u_i - L/2) / s_i, u_i the
                # reading in run 0's positions; a drift's alike with ((. - L/2) / h)^2
                mid = 0.5 * self.length
                u = self.length - x if self.reverse[i] else x
                signed = self.signs[i] * slope / s_i
                G, v = self.grid - mid, u - mid
                terms = [signed * G, signed * v, signed * (G / mid) ** 2, signed * (v / mid) ** 2]
                fs = np.column_stack([fs, *(self.filter(q) for q in terms)])
        return fa, fs

    def __getstate__(self):
        # A copy for another process (a cluster's worker, run_parts only): without the runs'
        # objectives (each worker holds its own runs) and the trend cache.
        state = dict(self.__dict__)
        state["_objectives"], state["_trends"] = (), {}
        return state

    def estimate(self, thetas, objectives=None) -> SharedRoadEstimate:
        objectives = self._objectives if objectives is None else objectives
        R, _ = self.run_roads(thetas, objectives)
        x0 = float(getattr(objectives[0], "offset", 0.0)) + float(self.shifts(objectives)[0])
        _, mean_scale, mean_drift = self.readings(objectives)[0]
        if mean_scale == 1.0 and mean_drift == 0.0:
            x = self.grid + x0
        else:  # where the grid is (where)
            mid = 0.5 * self.length
            G = self.grid - mid
            x = mid + mean_scale * G + mean_drift * (G / mid) ** 2 + x0
        t = self.grid - self.grid.mean()
        R = R - np.outer(np.ones(t.size), R.mean(axis=0)) - np.outer(t, (t @ R) / (t @ t))
        r = R.mean(axis=1)
        n = R.shape[1]
        std = R.std(axis=1, ddof=1) / math.sqrt(n) if n > 1 else np.full(r.size, np.nan)
        return SharedRoadEstimate(x, r, std, R)


_BRIDGE_COLUMNS = np.array([0, 5, 6, 9, 10, 11])
"""The entries of theta besides the EI_j that the bridge's deflection depends on (d1, mu1, mu2:
the contact forces; rhoA, alpha, beta: the beam)."""


def road_rows(obj: Objective, thetas: np.ndarray, acc=None, *, compiled=True, trends=None) -> np.ndarray:
    """A run's road (the mean of its axles' :meth:`Objective.road`) on its grid for several theta.

    Parameters
    ----------
    obj : Objective
    thetas : ndarray, shape (k, 12 + Ne), or (k, 14 + Ne) where the tyre damping is identified
        (``Known.cu_identified``: ``cu1, cu2`` last)
    acc : ndarray, shape (n_steps, 4), optional
        Noise-only accelerations (no gravity) instead of the record's: the road they add
        (:meth:`Objective.with_accelerations` with ``gravity=0``).
    compiled : bool
        On an objective of the compiled backend with the direct input, the bridge's deflection
        under the axles comes from :func:`vbisi.inverse.compiled.axle_profiles` (all rows in one
        call, the eigenproblem shared by rows with the same beam) and the rest is the plain
        path's arithmetic (the input profile, the interpolation, the trend removal); equal to
        :meth:`Objective.road` to rounding (tests/test_joint_road_speed.py). False, or another
        objective: :meth:`Objective.road` row by row.
    trends : (ndarray, ndarray), optional
        The objective's :meth:`Objective.road_trend_basis` of each axle (computed if not given).

    Returns
    -------
    ndarray, shape (m, k)
        m; a column of NaN where a row is infeasible.
    """
    thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
    src = obj if acc is None else obj.with_accelerations(np.asarray(acc, dtype=float), gravity=0.0)
    out = np.full((obj.grid.size, thetas.shape[0]), np.nan)
    if not (compiled and obj.backend == "numba" and obj.input == "direct"):
        for r, t in enumerate(thetas):
            try:
                est = src.road(t)
            except InputError:
                continue
            out[:, r] = 0.5 * (est.R1 + est.R2)
        return out
    from vbisi.inverse.compiled import axle_profiles

    k = obj.known
    # Rows equal in the contact forces and the beam (d1, mu1, mu2, rhoA, alpha, beta, EI; e.g. a
    # Jacobian's cs, ks, ku or identified cu steps) share one bridge profile.
    cols = np.r_[_BRIDGE_COLUMNS, 12 : 12 + k.n_elements]
    uniq, inverse = np.unique(thetas[:, cols], axis=0, return_inverse=True)
    first = np.array([np.flatnonzero(inverse.ravel() == g)[0] for g in range(uniq.shape[0])])
    profiles, ok = axle_profiles(obj.fast, thetas[first], acc, None if acc is None else 0.0)
    group = inverse.ravel()
    keep = np.flatnonzero(ok[group] & _feasible_rows(thetas, obj.known))
    if not keep.size:
        return out
    # The direct input of each row (Objective.direct_input of its vehicle, without building it);
    # an identified tyre damping is the row's own (vbisi.model.params.unpack).
    ne = k.n_elements
    u = np.empty((obj.measurement.n_steps, 2, keep.size))
    for a, r in enumerate(keep):
        t = thetas[r]
        cu1, cu2 = (t[12 + ne], t[13 + ne]) if k.cu_identified else (k.cu1, k.cu2)
        u[:, 0, a] = src.axle_input(0, t[5], t[1], t[3], t[7], cu1)
        u[:, 1, a] = src.axle_input(1, t[6], t[2], t[4], t[8], cu2)
    roads = u - np.transpose(profiles[group[keep]], (2, 1, 0))
    Qs = trends if trends is not None else (obj.road_trend_basis(0), obj.road_trend_basis(1))
    R = 0.0
    for i, (A, Q) in enumerate(zip(obj.interpolation, Qs, strict=True)):
        Ri = A @ roads[:, i, :]
        R = R + (Ri - Q @ (Q.T @ Ri))
    out[:, keep] = 0.5 * R
    return out


def _feasible_rows(thetas: np.ndarray, known) -> np.ndarray:
    """:func:`vbisi.model.params.is_feasible` of every row, shape (k,) (an identified tyre
    damping, the last two values, strictly positive like the EIs before it)."""
    t = np.asarray(thetas, dtype=float)
    if t.ndim != 2 or t.shape[1] != known.n_unknowns:
        return np.zeros(t.shape[0], dtype=bool)
    positive = np.concatenate([t[:, [0, 3, 4, 5, 6, 7, 8, 9]], t[:, 12:]], axis=1)
    with np.errstate(invalid="ignore"):
        return (
            np.all(np.isfinite(t), axis=1)
            & np.all(t >= 0, axis=1)
            & np.all(positive > 0, axis=1)
            & (t[:, 5] + t[:, 6] < known.M)
            & (t[:, 0] < known.D)
        )


def interp_columns(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """:func:`numpy.interp` of every column of ``fp`` (shape (len(xp), k)) at ``x``, shape (len(x), k).

    Linear between the nodes of the increasing ``xp``, the end values beyond them (as
    :func:`numpy.interp`, to rounding).
    """
    x = np.asarray(x, dtype=float)
    j = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, xp.size - 2)
    w = np.clip((x - xp[j]) / (xp[j + 1] - xp[j]), 0.0, 1.0)[:, None]
    return fp[j] * (1.0 - w) + fp[j + 1] * w


def _geomean(a: np.ndarray) -> np.ndarray:
    """Column-wise geometric mean; exactly the common value where a column's values agree."""
    same = np.all(a == a[:1], axis=0)
    return np.where(same, a[0], np.exp(np.mean(np.log(a), axis=0)))


def run_label(obj: Objective, i: int) -> str:
    return obj.measurement.source or f"run {i}"


# ---------------------------------------------------------------------------------------------
# Identification
# ---------------------------------------------------------------------------------------------


def run_nuisances(nuisance, n_runs: int) -> list[Nuisance]:
    """One :class:`Nuisance` per run from None, one for all, or a sequence of N."""
    if nuisance is None:
        return [Nuisance()] * n_runs
    if isinstance(nuisance, Nuisance):
        return [nuisance] * n_runs
    out = list(nuisance)
    if len(out) != n_runs or not all(isinstance(n, Nuisance) for n in out):
        raise InputError(f"needs one Nuisance or {n_runs} of them (one per run)", field="nuisance")
    return out


def register_runs(joint: JointObjective, runs: Sequence[RunNuisance], prior: np.ndarray):
    """The runs registered on their road at ``prior``, each run's offset freed with the
    registration as its prior (the step before a shared-road fit).

    Each run's road (both axles) at its part of ``prior`` (the road barely depends on the
    bridge's parameters: the bridge's deflection is a small part of the axles' input) through
    :func:`vbisi.inverse.registration.register`, with the runs' own offset priors (their mean
    width as the GPS bias scatter). A registered run's offset becomes free with prior
    N(its registered offset, sigma^2), ``sigma`` the biases' scatter (the larger of the runs'
    width and the registered offsets' own): independent priors of that width about the registered
    offsets give the runs' mean offset the prior ``sigma^2 / N`` that the GPS gives it, and the
    shared-road block measures the relative offsets again inside the fit. An unregistered run
    keeps its own prior (its offset freed).

    Returns
    -------
    (list of RunNuisance, Registration)
        The runs' nuisances for :class:`JointProblem`; the registration (also set as
        ``joint.registration``).
    """
    from vbisi.inverse.registration import register

    runs = [scaled(r) for r in runs]
    thetas = joint.split(prior)
    xs, roads, mus, sigmas = [], [], [], []
    for r, t in zip(runs, thetas, strict=True):
        obj = r.objective(r.values())
        est = obj.road(t)
        xs.append(est.x + float(getattr(obj, "offset", 0.0)) - float(r.values()[0]))
        roads.append(np.column_stack([est.R1, est.R2]))
        mus.append(float(r.values()[0]))
        sigmas.append(float(r.sigma[0]))
    reg = register(
        xs, roads, prior_mean=mus, prior_sigma=float(np.mean(sigmas)),
        reverse=joint.reverse if joint.reverse.any() else None, length=joint.known.length,
    )  # fmt: skip
    out = []
    for i, r in enumerate(runs):
        new = copy.copy(r)
        new.free = sorted({0, *r.free})
        new.base, new.mean, new.sigma = r.base.copy(), r.mean.copy(), r.sigma.copy()
        if reg.registered[i]:
            new.mean[0] = float(reg.offsets[i])
            new.sigma[0] = float(reg.sigma)
        new.moves = True
        out.append(new)
    joint.registration = reg
    return out, reg


def scaled(run: RunNuisance) -> RunNuisance:
    """``run`` built by :func:`scaled_objective` where its speed scale is free or fixed away from
    1 and its latency fixed at 0 (a shared-road fit; else ``run`` itself): the bridge sees the
    scaled positions, the shared-road block reads the run's road at them. A free scale brings a
    free drift ``drift_m`` (prior N(0, :data:`DRIFT_SIGMA`^2)) where :data:`DRIFT_FREE`."""
    if len(run.names) < 3 or 1 in run.free or run.base[1] != 0.0 or not (2 in run.free or run.base[2] != 1.0):
        return run
    new = copy.copy(run)
    measured = run.measured
    cache: dict = {}
    new._build = lambda v: scaled_objective(measured, v, cache)
    new.road = False
    if DRIFT_FREE and 2 in run.free:  # a free quadratic drift beside the scale
        new.names = (*run.names, "drift_m")
        new.steps = np.append(run.steps, DRIFT_STEP)
        new.free = [*run.free, len(run.names)]
        new.base, new.mean = np.append(run.base, 0.0), np.append(run.mean, 0.0)
        new.sigma = np.append(run.sigma, DRIFT_SIGMA)
    return new


STIFFNESS_LADDER = (0.64, 1.5625)
"""Factors on every EI_j of the prior for the joint ``"robust"`` strategy's further starts."""


class RunNuisance:
    """One crossing's nuisance parameters (:class:`vbisi.inverse.nuisance.Nuisance`) in a joint fit.

    ``values`` are the full vector (the along-track offset, and the GPS latency and speed scale
    where :class:`~vbisi.inverse.nuisance.Nuisance` has them, :data:`vbisi.inverse.nuisance.NUISANCE_NAMES`
    order); ``free`` the indices estimated; each crossing's objective at ``values`` is built
    from its measured positions (:func:`vbisi.inverse.nuisance.nuisance_objective` where it exists,
    else :meth:`Objective.with_offset`).
    """

    def __init__(self, measured: Objective, nuisance: Nuisance):
        self.measured = measured
        if hasattr(nuisance, "free"):  # offset, latency, speed scale
            self.names = tuple(NUISANCE_NAMES)
            self.steps = np.asarray(NUISANCE_STEPS, dtype=float)
            self.free = list(nuisance.free())
            self.base = np.asarray(nuisance.values(), dtype=float)
            self.mean = np.asarray(nuisance.means(), dtype=float)
            self.sigma = np.asarray(nuisance.sigmas(), dtype=float)
            self.road = bool(nuisance.road())
            self.moves = bool(nuisance.moves())
            self._build = lambda v: nuisance_objective(measured, v, self.road)
        else:  # the along-track offset alone
            self.names = ("offset_m",)
            self.steps = np.array([OFFSET_STEP])
            self.free = [0] if nuisance.offset_free else []
            self.base = np.array([0.0 if nuisance.offset_free else float(nuisance.offset)])
            self.mean = np.zeros(1)
            self.sigma = np.array([float(nuisance.offset_sigma)])
            self.road = False
            self.moves = bool(self.free) or self.base[0] != 0.0
            self._build = lambda v: measured if v[0] == 0.0 else measured.with_offset(float(v[0]))

    def values(self, u: np.ndarray | None = None) -> np.ndarray:
        """The full vector with the free entries at ``u`` (default: their prior means)."""
        v = self.base.copy()
        v[self.free] = self.mean[self.free] if u is None else u
        return v

    def objective(self, values: np.ndarray) -> Objective:
        return self._build(np.asarray(values, dtype=float)) if self.moves else self.measured


START_SUBSET_ABOVE = 16
"""Above this many crossings the joint ``"robust"`` strategy runs its starts on a subset
(:meth:`JointProblem.start_subset`); at or below it, on all of them. Measured
(``benchmarks/joint_scale.py``, one thread, 2026-12-25, load 7-9): the four full starts were
49 s of a 25-crossing fit's 80.6 s CPU (cProfile, load 0.9) and most of 362 s at N = 100; with
the starts on 12 crossings N = 25 took 58.8 s and N = 100 130 s CPU, the N = 25 estimate within
0.072 posterior sd of the full starts' in every parameter and offset, its 95 % intervals' widths
within 3.1 %. (16 and 12 are not tuned: a 12-crossing fit is ~40 s CPU, and the starts' subset
should see the bridge at several speeds.)"""
START_SUBSET = 12
"""The crossings of that subset (spread evenly over the campaign, run 0 first)."""


STRUCTURED_RUNS = 8
"""From this many crossings a joint fit's least squares takes its Jacobian by blocks and steps
from its normal equations (:func:`vbisi.inverse._optimizers.trf_blocks`, scipy's TRF from
``J'J`` and ``J'f``): the dense Jacobian's SVD costs O(N^3 m) and its memory O(N^2 m) with N
crossings of m samples; below it, :func:`scipy.optimize.least_squares`'s TRF on the dense
Jacobian (the same iterates, to rounding)."""


class _RunWork:
    """One crossing's share of a joint problem's work: its objective at nuisance values (cached
    per value), its nuisances' columns and its Jacobian blocks (:meth:`jacobian`), so that it can
    be computed where the crossing's data are (a cluster's worker holds a copy of this)."""

    def __init__(self, run: RunNuisance, objective: Objective, road: _SharedRoad | None):
        self.run, self.base_objective, self.road = run, objective, road
        self.base = run.values()
        self.cache: dict[tuple, Objective] = {}

    def objective(self, values: np.ndarray) -> Objective:
        if np.array_equal(values, self.base):
            return self.base_objective
        key = tuple(map(float, values))
        if key not in self.cache:
            if len(self.cache) > 8:
                self.cache.clear()
            self.cache[key] = self.run.objective(values)
        return self.cache[key]

    def nuisance_block(self, theta_i: np.ndarray, values: np.ndarray) -> np.ndarray:
        """d (the run's residual) / d (its free nuisances), central differences, shape (m, k)."""
        r = self.run
        m = self.base_objective.grid.size
        cols = []
        for k in r.free:
            e = np.zeros(values.size)
            e[k] = r.steps[k]
            try:
                diff = self.objective(values + e).residual(theta_i) - self.objective(values - e).residual(
                    theta_i
                )
            except InputError:  # corrected positions off the crossing's grid: no information
                diff = np.zeros(m)
            cols.append(np.where(np.isfinite(diff), diff / (2 * r.steps[k]), 0.0))
        return np.column_stack(cols) if cols else np.zeros((m, 0))

    def jacobian(self, i, values, theta_i, pri_i, lo_i, hi_i, diff_step, s, fill, fill_v, shift, slopes):
        """The run's blocks at ``theta_i`` and its nuisance ``values``: ``(block, nb, fa, fs)``,
        its residual's forward differences in its log-parameters and its nuisances' columns (both
        times ``s``), and its part of the shared-road block (:meth:`_SharedRoad.run_parts`; None
        without it)."""
        obj = self.objective(values)
        p_i = np.log(theta_i / pri_i)
        if getattr(obj, "backend", None) == "numba" and obj.input == "direct":
            block = obj.fast.least_squares_jac(pri_i, (lo_i, hi_i), diff_step, scale=s, fill=fill)(p_i)
        else:
            block = _forward_jac(lambda q: obj.residual(pri_i * np.exp(q)), p_i, s, fill_v)
        nb = s * self.nuisance_block(theta_i, values) if self.run.free else np.zeros((block.shape[0], 0))
        if self.road is None:
            return block, nb, None, None
        fa, fs = self.road.run_parts(i, obj, theta_i, pri_i, p_i, lo_i.size, shift, slopes)
        return block, nb, fa, fs


def _run_jacobian(work: _RunWork, task: tuple):
    """:meth:`_RunWork.jacobian` as a task of a cluster (``task`` its arguments)."""
    return work.jacobian(*task)


class JointProblem:
    """A joint objective and its free per-crossing nuisances as one vector for identify's strategies.

    The vector is ``[theta_joint, exp(u - u0) for each crossing's free nuisances]`` (u0 their
    prior means): with the reference value 1 in the prior, the optimizers' log-parameter
    ``log(x / prior)`` of a nuisance is ``u - u0`` itself (m, s or 1), and their log-normal
    prior row ``p / sigma`` is its Gaussian prior N(u0, ``sigma``^2). Each crossing's objective
    at its nuisance values is cached per value (a Jacobian's columns share it).
    """

    def __init__(self, joint: JointObjective, runs: Sequence[RunNuisance] | None = None):
        self.joint = joint
        if runs is None:
            runs = [RunNuisance(o, Nuisance()) for o in joint.objectives]
        self.runs = list(runs)
        for r in self.runs:
            # Each crossing's compiled residual built once on its measured positions, so that
            # every moved copy (a new offset: with_bridge_positions) rebuilds only the axles'
            # shape functions, not the whole compiled residual (the same numbers).
            if r.measured.backend == "numba" and r.measured.input == "direct":
                r.measured.fast  # noqa: B018 - built on first use
        self.n_theta = joint.n_parameters
        self.n_nuisance = sum(len(r.free) for r in self.runs)
        self.known = joint.known
        self.grid = joint.grid
        self.size = joint.size
        self.input = joint.input
        self.names = joint.names + tuple(
            f"{r.names[k]}[{i}]" for i, r in enumerate(self.runs) for k in r.free
        )
        self.nfev = 0
        self.structured = joint.n_runs >= STRUCTURED_RUNS
        """Whether :func:`vbisi.inverse._optimizers.least_squares` takes the Jacobian by blocks
        (:meth:`structured_jac`; else the dense one, :meth:`least_squares_jac`)."""
        self._index = self._theta_index()
        self._work = [_RunWork(r, o, joint._road) for r, o in zip(self.runs, joint.objectives, strict=True)]
        self._scattered: list | None = None  # the work on joint.executor's workers, once sent

    def _theta_index(self) -> list[np.ndarray]:
        """For each run, where its 12 + Ne values sit in ``theta_joint``."""
        j = self.joint
        single = len(j.single_names)
        if j.share_vehicle:
            return [np.arange(single)[perm] for perm in j._perm]
        bridge = np.arange(N_VEHICLE * j.n_runs, self.n_theta)
        return [
            np.concatenate([np.arange(N_VEHICLE * i, N_VEHICLE * (i + 1)), bridge])[perm]
            for i, perm in enumerate(j._perm)
        ]

    def split(self, x: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """``(theta_joint, values)``: each run's full nuisance vector."""
        x = np.asarray(x, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            p = np.log(x[self.n_theta :])
        values, a = [], 0
        for r in self.runs:
            k = len(r.free)
            values.append(r.values(r.mean[r.free] + p[a : a + k]))
            a += k
        return x[: self.n_theta], values

    def _run(self, i: int, values: np.ndarray) -> Objective:
        return self._work[i].objective(values)

    def at(self, values: Sequence[np.ndarray]) -> JointObjective:
        """The joint objective with every crossing at its nuisance values (weights kept)."""
        return self.joint.like([self._run(i, v) for i, v in enumerate(values)])

    def _nuisance_block(self, i: int, theta_i: np.ndarray, values: np.ndarray) -> np.ndarray:
        """d (run i's residual) / d (its free nuisances), central differences, shape (m_i, k_i)."""
        return self._work[i].nuisance_block(theta_i, values)

    def _free_columns(self) -> list[np.ndarray]:
        """For each run, the columns of its free nuisances in the problem's vector (in ``r.free``'s
        order, after theta's; :meth:`split`'s layout)."""
        out, a = [], self.n_theta
        for r in self.runs:
            out.append(np.arange(a, a + len(r.free)))
            a += len(r.free)
        return out

    def _offset_columns(self) -> list[int | None]:
        """For each run, the column of its free offset in the problem's vector (None: fixed)."""
        return [
            int(c[r.free.index(0)]) if 0 in r.free and r.names[0] == "offset_m" else None
            for r, c in zip(self.runs, self._free_columns(), strict=True)
        ]

    def _scale_columns(self) -> list[tuple[int | None, int | None]]:
        """For each run, the columns of its free speed scale and drift in the problem's vector
        (None: fixed)."""
        out = []
        for r, c in zip(self.runs, self._free_columns(), strict=True):
            cols = []
            for k, name in ((2, "speed_scale"), (3, "drift_m")):
                free = k in r.free and len(r.names) > k and r.names[k] == name
                cols.append(int(c[r.free.index(k)]) if free else None)
            out.append((cols[0], cols[1]))
        return out

    def _nuisance_road(self, theta: np.ndarray, values: Sequence[np.ndarray]) -> RoadJacobian | None:
        """The shared-road block's Jacobian in the free nuisances' columns alone (theta's
        parameters not differenced), by runs; None without a shared road."""
        j = self.joint
        if j._road is None:
            return None
        objs = [self._run(i, v) for i, v in enumerate(values)]
        thetas = j.split(theta)
        zero = [np.zeros_like(t) for t in thetas]
        return j._road.jacobian_parts(
            objs, thetas, zero, thetas, [np.zeros(0, dtype=int)] * j.n_runs, self.n_theta + self.n_nuisance,
            self._offset_columns(), j.sqrt_weights, 1.0, self._scale_columns(),
        )  # fmt: skip

    def columns(self, theta: np.ndarray, values: Sequence[np.ndarray]) -> tuple:
        """The free nuisances as :func:`vbisi.inverse._intervals.laplace_uncertainty`'s columns of the
        stacked residual (with the shared-road block's part where the runs share one road)."""
        j = self.joint
        slices = j.run_slices()
        parts = self._nuisance_road(theta, values)
        road = None if parts is None else parts.dense()
        out, c = [], self.n_theta
        for i, (r, v, t) in enumerate(zip(self.runs, values, j.split(theta), strict=True)):
            block = self._nuisance_block(i, t, v)
            for a, k in enumerate(r.free):
                col = np.zeros(j.size)
                col[slices[i]] = j.sqrt_weights[i] * block[:, a]
                if road is not None:
                    col[j.size - j._road.size :] = road[:, c]
                out.append((f"{r.names[k]}[{i}]", float(v[k]), col, float(r.sigma[k])))
                c += 1
        return tuple(out)

    def column_blocks(self, theta: np.ndarray, values: Sequence[np.ndarray]) -> tuple[tuple, JointJacobian]:
        """:meth:`columns` by blocks: ``(entries, blocks)``, the entries without their vectors (None)
        and the columns as a :class:`JointJacobian` over ``[theta, nuisances]`` (theta's columns
        zero): each run's own rows in its nuisances' columns and the shared-road block by runs
        (:class:`RoadJacobian`), O(N m) numbers instead of :meth:`columns`' O(N^2 m). For
        :func:`vbisi.inverse._intervals.laplace_uncertainty`'s ``nuisance_jac``."""
        j = self.joint
        slices = j.run_slices()
        out = JointJacobian(self.n_theta + self.n_nuisance, j.size)
        thetas = j.split(theta)
        out.road = self._nuisance_road(theta, values)
        entries, free = [], self._free_columns()
        for i, (r, v, t, cols) in enumerate(zip(self.runs, values, thetas, free, strict=True)):
            if cols.size:
                block = j.sqrt_weights[i] * self._nuisance_block(i, t, v)
                out.add_run(slices[i], np.zeros(0, dtype=int), np.zeros((block.shape[0], 0)), cols, block)
            for kk in r.free:
                entries.append((f"{r.names[kk]}[{i}]", float(v[kk]), None, float(r.sigma[kk])))
        return tuple(entries), out

    def feasible(self, x: np.ndarray) -> bool:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_theta + self.n_nuisance,) or not np.all(np.isfinite(x)) or np.any(x <= 0):
            return False
        return self.joint.feasible(x[: self.n_theta])

    def residual(self, x: np.ndarray) -> np.ndarray:
        self.nfev += 1
        if not self.feasible(x):
            return np.full(self.size, np.inf)
        theta, values = self.split(x)
        j = self.joint
        try:
            objs = [self._run(i, v) for i, v in enumerate(values)]
        except InputError:  # corrected positions off a crossing's grid: not a candidate
            return np.full(self.size, np.inf)
        thetas = j.split(theta)
        parts = [s * o.residual(t) for s, o, t in zip(j.sqrt_weights, objs, thetas, strict=True)]
        if j._road is not None:
            parts.append(j._road.residual(thetas, j.sqrt_weights, objs))
        return np.concatenate(parts)

    def __call__(self, x: np.ndarray) -> float:
        r = self.residual(x)
        if not np.all(np.isfinite(r)):
            return np.inf
        return float(r @ r)

    def draw_start(self, prior_x: np.ndarray, spread: float, rng: np.random.Generator) -> np.ndarray:
        """A start drawn as :func:`vbisi.inverse._optimizers.draw_start` draws one, nuisances at their
        prior."""
        theta = draw_joint_start(self.joint, prior_x[: self.n_theta], spread, rng)
        return np.concatenate([theta, prior_x[self.n_theta :]])

    def least_squares_jac(self, prior, bounds, diff_step=1e-5, *, scale=1.0, fill=None, extra=None):
        """A ``jac=`` for :func:`scipy.optimize.least_squares` in ``p = log(x / prior)``, per run.

        Each run's block is its own forward differences in its own parameters (the compiled
        :meth:`vbisi.inverse.compiled.FastResidual.least_squares_jac` where the run has it), its nuisances'
        columns central differences in that run only (:meth:`_nuisance_block`); zeros elsewhere
        (a run does not depend on another run's vehicle or nuisances). The rows of ``extra``
        (the prior) by forward differences. The dense form of :meth:`structured_jac`.
        """
        parts = self.structured_jac(prior, bounds, diff_step, scale=scale, fill=fill, extra=extra)

        def jac(p, *args, **kwargs):
            return parts(p).dense()

        return jac

    def structured_jac(self, prior, bounds, diff_step=1e-5, *, scale=1.0, fill=None, extra=None):
        """As :meth:`least_squares_jac`, the Jacobian as its blocks (:class:`JointJacobian`).

        Returns a function of ``p`` (shape (n_x,)) giving the :class:`JointJacobian` there:
        each run's own rows in its own columns and the shared-road block by runs
        (:class:`RoadJacobian`), so that ``J'J`` and ``J'f`` cost O(N) per run's columns.
        """
        prior = np.asarray(prior, dtype=float)
        lo, hi = (np.asarray(b, dtype=float) for b in bounds)
        j = self.joint
        n_x = prior.size
        slices = j.run_slices()
        fill_v = np.inf if fill is None else float(fill)

        def jac(p, *args, **kwargs):
            p = np.asarray(p, dtype=float)
            x = prior * np.exp(p)
            theta, values = self.split(x)
            out = JointJacobian(n_x, j.size)
            try:
                objs = [self._run(i, v) for i, v in enumerate(values)] if self.feasible(x) else None
            except InputError:
                objs = None
            if objs is not None:
                pri = j.split(prior[: self.n_theta])
                thetas = j.split(theta)
                offset_cols, scale_cols = self._offset_columns(), self._scale_columns()
                road = j._road
                shifts = road.readings(objs) if road is not None else np.zeros(j.n_runs)
                slopes = slope_terms(offset_cols, scale_cols)
                tasks = [
                    (i, values[i], thetas[i], pri[i], lo[self._index[i]], hi[self._index[i]], diff_step,
                     scale * j.sqrt_weights[i], fill, fill_v, shifts[i], slopes)
                    for i in range(j.n_runs)
                ]  # fmt: skip
                if j.executor is None:
                    parts = [w.jacobian(*t) for w, t in zip(self._work, tasks, strict=True)]
                else:  # each crossing's work sent once to the workers, its blocks computed there
                    if self._scattered is None:
                        self._scattered = list(j.executor.scatter(self._work))
                    parts = list(j.executor.map(_run_jacobian, self._scattered, tasks))
                a = self.n_theta
                for i, (block, nb, _, _) in enumerate(parts):
                    k = len(self.runs[i].free)
                    out.add_run(slices[i], np.asarray(self._index[i]), block, np.arange(a, a + k), nb)
                    a += k
                if road is not None:  # the shared-road block couples the runs through the mean
                    fs = np.column_stack([q[3] for q in parts])
                    out.road = road.assemble(
                        n_x,
                        self._index,
                        [q[2] for q in parts],
                        fs,
                        offset_cols,
                        j.sqrt_weights,
                        scale,
                        scale_cols,
                    )
                self.nfev += n_x + 1
            if extra is not None:
                out.extra = _forward_jac(extra, p, 1.0, 0.0)
            return out

        return jac

    def start_subset(self, prior_x: np.ndarray, start_x: np.ndarray, log_prior) -> tuple | None:
        """The ``"robust"`` strategy's starts on :data:`START_SUBSET` of the crossings, spread over
        the campaign (:func:`vbisi.inverse._optimizers.robust_by_subset`); None from
        :data:`START_SUBSET_ABOVE` crossings down, or with a vehicle per crossing.

        Returns ``(problem, prior, start, log_prior, embed, info)``: the subset's problem (its
        crossings with their weights, nuisances and registered positions; run 0 among them, so
        that its frame is the problem's), its reference vector, start and prior (the full
        prior's marginal: the nuisances are independent of theta and of each other), ``embed``
        (the subset's vector into the full one, every other crossing's nuisances at their prior
        means: their registered values, or ``base``'s, a full vector, where given) and ``info``
        (``runs``: the subset's crossings, ``of``: how many in all).
        """
        j = self.joint
        if j.n_runs <= START_SUBSET_ABOVE or not j.share_vehicle:
            return None
        idx = np.unique(np.round(np.linspace(0, j.n_runs - 1, START_SUBSET)).astype(int))
        sub_joint = JointObjective(
            [j.objectives[i] for i in idx], share_vehicle=True, road=j.road_mode, weights=j.weights[idx],
            reverse=j.reverse[idx],
        )  # fmt: skip
        sub_joint.noise_rms = None if j.noise_rms is None else j.noise_rms[idx]
        sub_joint.executor, sub_joint.registration = j.executor, j.registration
        problem = JointProblem(sub_joint, [self.runs[i] for i in idx])
        free = self._free_columns()
        keep = np.concatenate([np.arange(self.n_theta), *(free[i] for i in idx)])
        size = self.n_theta + self.n_nuisance
        sub_prior = log_prior
        if log_prior is not None and log_prior.n == size:
            sub_prior = LogPrior(
                tuple(log_prior.names[k] for k in keep), log_prior.covariance[np.ix_(keep, keep)]
            )

        def embed(x_sub: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
            x = np.ones(size) if base is None else np.array(base, dtype=float)
            x[keep] = x_sub
            return x

        prior_x, start_x = np.asarray(prior_x, dtype=float), np.asarray(start_x, dtype=float)
        info = {"runs": [int(i) for i in idx], "of": j.n_runs}
        return problem, prior_x[keep], start_x[keep], sub_prior, embed, info

    def screen_starts(self, prior_x: np.ndarray) -> tuple[list[tuple[str, np.ndarray]], dict]:
        """The further starts of the ``"robust"`` strategy for a joint problem.

        The bridge screen of all crossings together (:meth:`screen_bridge`), then the prior
        with every ``EI_j`` scaled by each factor of :data:`STIFFNESS_LADDER` (f1 x 0.8 and
        x 1.25, the edges of a prior known to +-20 %). On field-like crossings the screen's grid
        is nearly flat (engine lines and misfit dominate its projected J) and a fit from the
        prior can stop in a local minimum of the stiffness-to-mass ratio 17 % off, which a
        start from the other side of it avoids (benchmarks/joint_robustness.py); the least
        MAP cost of all runs wins.
        """
        screened, info = self.screen_bridge(prior_x)
        starts = [("screen", screened)]
        n_single = len(self.joint.single_names)
        for k in STIFFNESS_LADDER:
            theta = prior_x.copy()
            for idx in self._index:
                theta[idx[12:n_single]] = prior_x[idx[12:n_single]] * k
            starts.append((f"EI x {k:g}", theta))
        return starts, info

    def screen_bridge(self, prior_x: np.ndarray) -> tuple[np.ndarray, dict]:
        """:func:`vbisi.inverse.varpro.screen_bridge` of all crossings together (nuisances at their means).

        On the same grid of bridge stiffness and mass scales, each run's vehicle by its own
        projection (:class:`vbisi.inverse.varpro.VehicleProjection`) and the runs' projected J
        summed with their weights; at the best grid point the vehicle is the prior's or one
        run's projected vehicle (implausible values repaired), whichever gives the least joint J.
        """
        from vbisi.inverse.varpro import VehicleProjection, repair_vehicle

        j = self.joint
        if any(o.input != "direct" for o in j.objectives):
            raise ValueError("the bridge screen needs the direct input")
        theta0 = np.asarray(prior_x[: self.n_theta], dtype=float)
        pri = j.split(theta0)
        projs = [VehicleProjection(o, p) for o, p in zip(j.objectives, pri, strict=True)]
        stiffness, mass = np.geomspace(0.6, 1.6, 9), np.geomspace(0.7, 1.4, 5)
        _, beam0 = unpack(pri[0], j.known)
        grid = np.full((stiffness.size, mass.size), np.inf)
        best: tuple[float, Any, Any] = (np.inf, None, None)
        for a, ks in enumerate(stiffness):
            for b, ms in enumerate(mass):
                beam = dataclasses.replace(beam0, EI=tuple(e * ks for e in beam0.EI), rhoA=beam0.rhoA * ms)
                sols = [pr.solve(beam) for pr in projs]
                J = float(sum(w * s[1] for w, s in zip(j.weights, sols, strict=True)))
                grid[a, b] = J
                if J < best[0]:
                    best = (J, [s[0] for s in sols], (float(ks), float(ms)))
        J, vehicles, (ks, ms) = best
        n_single = len(j.single_names)
        scaled = [p.copy() for p in pri]
        for t in scaled:
            t[9] *= ms
            t[12 : 12 + j.known.n_elements] *= ks  # the EIs (not an identified cu after them)
        tail = prior_x[self.n_theta :]
        candidates = [j.combine(np.array(scaled))]
        repaired = [
            repair_vehicle(v, p, o.known) for v, p, o in zip(vehicles, pri, j.objectives, strict=True)
        ]
        if j.share_vehicle:
            candidates += [np.concatenate([v, scaled[0][N_VEHICLE:n_single]]) for v in repaired]
        else:
            candidates.append(
                j.combine(
                    np.array(
                        [np.concatenate([v, t[N_VEHICLE:]]) for v, t in zip(repaired, scaled, strict=True)]
                    )
                )
            )
        xs = [np.concatenate([c, tail]) for c in candidates]
        values = [self(x) if self.feasible(x) else np.inf for x in xs]
        return xs[int(np.argmin(values))], {"grid": grid.tolist(), "best": [ks, ms], "J": J}


def _forward_jac(fun, p: np.ndarray, scale: float, fill: float, rel: float = 1e-6) -> np.ndarray:
    """Forward-difference Jacobian of ``scale * fun(p)`` (non-finite values replaced by ``fill``)."""
    f0 = np.asarray(fun(p), dtype=float) * scale
    f0 = np.where(np.isfinite(f0), f0, fill)
    out = np.zeros((f0.size, p.size))
    for k in range(p.size):
        h = rel * max(1.0, abs(p[k]))
        q = p.copy()
        q[k] += h
        f1 = np.asarray(fun(q), dtype=float) * scale
        out[:, k] = (np.where(np.isfinite(f1), f1, fill) - f0) / h
    return out


def draw_joint_start(joint, prior, spread, rng) -> np.ndarray:
    parts = joint.split(prior)
    first = draw_start(parts[0], spread, rng, joint.known)
    if joint.share_vehicle:
        return first
    vehicles = [first[:N_VEHICLE]] + [
        draw_start(p, spread, rng, o.known)[:N_VEHICLE]
        for p, o in zip(parts[1:], joint.objectives[1:], strict=True)
    ]
    return np.concatenate([*vehicles, first[N_VEHICLE:]])


def noise_weighted(joint, prior, noise_rms, rng, samples):
    """The joint objective re-weighted by each run's propagated noise, and its data scale.

    ``noise_rms``: "auto", four values for every run, or one entry per run (N x 4 values, or
    a sequence whose entries are "auto" or four values). The returned objective holds each
    run's levels (:attr:`JointObjective.noise_rms`, for the fit check).
    """
    n = joint.n_runs
    bad = InputError(
        f"must be 'auto', four finite values >= 0, or one such entry per run ({n} runs)",
        field="method.noise_rms",
    )
    if isinstance(noise_rms, str):
        if noise_rms != "auto":
            raise bad
        entries: list[Any] = ["auto"] * n
    elif (
        isinstance(noise_rms, (list, tuple))
        and len(noise_rms) == n
        and any(isinstance(e, str) for e in noise_rms)
    ):
        entries = list(noise_rms)
    else:
        try:
            arr = np.asarray(noise_rms, dtype=float)
        except (TypeError, ValueError):
            raise bad from None
        if arr.shape in ((4,), ()):
            arr = np.tile(np.broadcast_to(arr, (4,)), (n, 1))
        if arr.shape != (n, 4):
            raise bad
        entries = list(arr)
    rms = []
    for e, o in zip(entries, joint.objectives, strict=True):
        if isinstance(e, str):
            if e != "auto":
                raise bad
            rms.append(estimate_noise_rms(o.measurement.acc, o.dt))
            continue
        a = np.asarray(e, dtype=float)
        if a.shape != (4,) or not np.all(np.isfinite(a)) or np.any(a < 0):
            raise bad
        rms.append(a)
    models = [
        propagated_noise(o, t, r, rng, samples)
        for o, t, r in zip(joint.objectives, joint.split(prior), rms, strict=True)
    ]
    s2_runs = np.array([m.s2 for m in models])
    info = [
        {"noise_rms": m.noise_rms.tolist(), "s2": m.s2, "n_eff": m.n_eff, "expected_J": m.expected_J}
        for m in models
    ]
    if np.any(s2_runs <= 0):
        return joint, 0.0, info  # a noise-free run: no data scale, keep the given weights
    # w_i = s2 / s2_i with s2 their harmonic mean: mean(w) = 1 and J_joint / s2 = sum J_i / s2_i.
    s2 = float(n / np.sum(1.0 / s2_runs))
    out = joint.reweighted(s2 / s2_runs)
    out.noise_rms = np.array([m.noise_rms for m in models])
    return out, s2, info
