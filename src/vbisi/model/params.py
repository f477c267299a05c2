"""Parameter sets (frozen, validated), presets, and the 19-unknown pack/unpack (21 with the tyre damping).

All values are SI: m, s, kg, N. The identification unknowns map to and from the parameter
objects here and nowhere else (:func:`parameter_names`, :func:`pack`, :func:`unpack`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from vbisi.errors import InputError

GRAVITY = 9.80665
"""Standard gravity, m/s^2."""

#: The four measured vehicle accelerations (m/s^2) in the order of the half-car's degrees of
#: freedom ``[z_s1, z_s2, z_u1, z_u2]``: a run file's columns and axis 1 of every ``acc`` array.
CHANNELS = ("acc_s1", "acc_s2", "acc_u1", "acc_u2")

MAX_ELEMENTS = 2000
"""Most beam elements accepted (the FE matrices are dense)."""


def _check_positive(
    obj: object,
    names: tuple[str, ...],
    *,
    allow_zero: tuple[str, ...] = (),
    optional: tuple[str, ...] = ("inertia",),
):
    for name in names:
        value = getattr(obj, name)
        if value is None and name in optional:
            continue
        if not isinstance(value, int | float | np.floating | np.integer) or isinstance(value, bool):
            raise InputError(f"must be a number, got {value!r}", field=name)
        if not math.isfinite(value):
            raise InputError(f"must be finite, got {value!r}", field=name)
        if name in allow_zero:
            if value < 0:
                raise InputError(f"must be >= 0, got {value!r}", field=name)
        elif value <= 0:
            raise InputError(f"must be > 0, got {value!r}", field=name)


_HALF_CAR_FIELDS = (
    "ms",
    "d1",
    "d2",
    "mu1",
    "mu2",
    "cs1",
    "cs2",
    "ks1",
    "ks2",
    "ku1",
    "ku2",
    "inertia",
    "cu1",
    "cu2",
)


@dataclass(frozen=True)
class HalfCar:
    """Two-axle half-car (paper Fig. 2, Eqs. 1-7).

    Attributes
    ----------
    ms : float
        Sprung (body) mass, kg.
    d1, d2 : float
        Distance from the centre of gravity to the front / rear axle, m.
    mu1, mu2 : float
        Unsprung (axle) masses, front / rear, kg.
    cs1, cs2 : float
        Suspension damping, N s/m (zero allowed).
    ks1, ks2 : float
        Suspension stiffness, N/m.
    ku1, ku2 : float
        Tyre stiffness, N/m.
    inertia : float or None
        Pitch moment of inertia of the body, kg m^2; ``None`` means ``ms * d1 * d2`` (Eq. 7).
    cu1, cu2 : float
        Tyre damping, front / rear, N s/m (default 0: the paper's pure tyre springs). A tyre
        damper acts on the rate of the tyre's deflection, ``cu (z'_u - u')`` (docs/method.md).
    """

    ms: float
    d1: float
    d2: float
    mu1: float
    mu2: float
    cs1: float
    cs2: float
    ks1: float
    ks2: float
    ku1: float
    ku2: float
    inertia: float | None = None
    cu1: float = 0.0
    cu2: float = 0.0

    def __post_init__(self):
        _check_positive(self, _HALF_CAR_FIELDS, allow_zero=("cs1", "cs2", "cu1", "cu2"))

    @property
    def tyre_damped(self) -> bool:
        """Whether either tyre has damping (``cu1`` or ``cu2`` nonzero)."""
        return self.cu1 != 0 or self.cu2 != 0

    @property
    def wheelbase(self) -> float:
        """Axle spacing D = d1 + d2, m."""
        return self.d1 + self.d2

    @property
    def total_mass(self) -> float:
        """M = ms + mu1 + mu2, kg."""
        return self.ms + self.mu1 + self.mu2

    @property
    def pitch_inertia(self) -> float:
        """I, kg m^2 (``ms d1 d2`` unless given)."""
        return self.ms * self.d1 * self.d2 if self.inertia is None else self.inertia

    def to_dict(self) -> dict[str, float]:
        """All fields with the default inertia resolved; ``cu1, cu2`` only for damped tyres
        (so that a vehicle without tyre damping writes the same keys as before they existed)."""
        d = asdict(self)
        d["inertia"] = self.pitch_inertia
        if not self.tyre_damped:
            del d["cu1"], d["cu2"]
        return d


@dataclass(frozen=True)
class SprungMass:
    """1-DOF sprung mass on a spring (and damper) to the contact point (VBI-2D's vehicle).

    Attributes
    ----------
    m : float
        Mass, kg.
    k : float
        Spring stiffness, N/m.
    c : float
        Damping, N s/m (zero allowed).
    """

    m: float
    k: float
    c: float = 0.0

    def __post_init__(self):
        _check_positive(self, ("m", "k", "c"), allow_zero=("c",))


@dataclass(frozen=True)
class QuarterCar:
    """2-DOF quarter car: body mass on a suspension, axle mass on a tyre.

    Attributes
    ----------
    ms, mu : float
        Sprung / unsprung mass, kg.
    ks, cs : float
        Suspension stiffness (N/m) and damping (N s/m).
    ku : float
        Tyre stiffness, N/m.
    cu : float
        Tyre damping, N s/m (zero allowed).
    """

    ms: float
    mu: float
    ks: float
    cs: float
    ku: float
    cu: float = 0.0

    def __post_init__(self):
        _check_positive(self, ("ms", "mu", "ks", "cs", "ku", "cu"), allow_zero=("cs", "cu"))


class SupportedSpan:
    """The supports of a bridge: what :class:`Beam` and :class:`Known` derive from their fields.

    A base of dataclasses with the fields ``length`` (m), ``n_elements``, ``supports`` (m, or
    None: both ends) and ``support_stiffness`` (N/m, or None: all rigid), validated by
    ``_check_supports``.
    """

    length: float
    n_elements: int
    supports: tuple[float, ...] | None
    support_stiffness: tuple[float, ...] | None

    @property
    def support_positions(self) -> tuple[float, ...]:
        """The supports' positions, m (``(0, length)`` where ``supports`` is None)."""
        return (0.0, float(self.length)) if self.supports is None else self.supports

    @property
    def simply_supported(self) -> bool:
        """Whether the bridge is the default: rigid supports at both ends only."""
        return self.supports is None and self.support_stiffness is None

    @property
    def midspan(self) -> float:
        """Middle of the span nearest the bridge's middle, m (``length / 2`` when simply supported).

        The point whose deflection a run reports as mid-span (``y_mid``); the first such span on
        a tie (two equal spans: the middle of the first).
        """
        return _midspan(self.support_positions, self.length)

    @property
    def support_nodes(self) -> tuple[int, ...]:
        """Node index of each support (nodes ``j = 0..n_elements`` at ``j length / n_elements``)."""
        return tuple(round(x * self.n_elements / self.length) for x in self.support_positions)

    @property
    def rigid_nodes(self) -> tuple[int, ...]:
        """Nodes whose deflection a rigid support holds at zero."""
        k = self.support_stiffness or (math.inf,) * len(self.support_positions)
        return tuple(j for j, kj in zip(self.support_nodes, k, strict=True) if math.isinf(kj))

    @property
    def springs(self) -> tuple[tuple[int, float], ...]:
        """``(node, stiffness N/m)`` of each elastic support."""
        k = self.support_stiffness or (math.inf,) * len(self.support_positions)
        return tuple((j, kj) for j, kj in zip(self.support_nodes, k, strict=True) if not math.isinf(kj))


@dataclass(frozen=True)
class Beam(SupportedSpan):
    """Simply supported Euler-Bernoulli beam (paper Eqs. 8-20).

    Attributes
    ----------
    length : float
        Span L, m.
    n_elements : int
        Number of equal cubic Hermite elements.
    EI : tuple of float
        Bending stiffness of each element, N m^2 (length ``n_elements``); a scalar is broadcast.
    rhoA : float
        Mass per unit length, kg/m.
    alpha, beta : float
        Rayleigh damping, C = alpha M + beta K (1/s and s); zero allowed.
    supports : tuple of float or None
        Positions of the supports, m from the entrance, strictly increasing in ``[0, length]``,
        at least two (None: the two ends, the simply supported span; ``[0, length]`` given is
        stored as None, so that ends follow a changed length). Each must fall on a
        node of the mesh of ``n_elements`` equal elements (``x n_elements / length`` whole),
        so ``n_elements`` counts the elements of all spans together: a span of length ``s``
        has ``s n_elements / length`` of them.
    support_stiffness : tuple of float or None
        Vertical stiffness of each support, N/m (one per support; ``inf`` or None for a rigid
        one).
        None: every support rigid (a constraint on the deflection at its node); a finite
        value is a spring on that deflection (an elastic bearing).
    """

    length: float
    n_elements: int
    EI: tuple[float, ...] | float
    rhoA: float
    alpha: float = 0.0
    beta: float = 0.0
    supports: tuple[float, ...] | None = None
    support_stiffness: tuple[float, ...] | None = None

    def __post_init__(self):
        if isinstance(self.n_elements, bool) or not isinstance(self.n_elements, int | np.integer):
            raise InputError(f"must be a whole number, got {self.n_elements!r}", field="elements")
        if not 1 <= self.n_elements <= MAX_ELEMENTS:
            raise InputError(f"must be 1..{MAX_ELEMENTS}, got {self.n_elements}", field="elements")
        ei = self.EI
        if np.ndim(ei) == 0:
            ei = (float(ei),) * int(self.n_elements)
        else:
            ei = tuple(float(v) for v in np.asarray(ei, dtype=float).ravel())
        if len(ei) != self.n_elements:
            raise InputError(
                f"needs one value or {self.n_elements} (one per element), got {len(ei)}", field="EI"
            )
        for v in ei:
            if not math.isfinite(v) or v <= 0:
                raise InputError(f"must be finite and > 0, got {v!r}", field="EI")
        object.__setattr__(self, "EI", ei)
        object.__setattr__(self, "n_elements", int(self.n_elements))
        _check_positive(self, ("length", "rhoA", "alpha", "beta"), allow_zero=("alpha", "beta"))
        sup, kst = _check_supports(self.supports, self.support_stiffness, self.length, self.n_elements)
        object.__setattr__(self, "supports", sup)
        object.__setattr__(self, "support_stiffness", kst)

    def to_dict(self) -> dict[str, object]:
        """Fields as plain Python values (EI as a list; the supports only where not the default)."""
        out: dict[str, object] = {
            "length": self.length,
            "elements": self.n_elements,
            "EI": list(self.EI),
            "rhoA": self.rhoA,
            "alpha": self.alpha,
            "beta": self.beta,
        }
        if not self.simply_supported:
            out["supports"] = list(self.support_positions)
        if self.support_stiffness is not None:
            out["support_stiffness"] = list(self.support_stiffness)
        return out


def _check_supports(supports, stiffness, length: float, n_elements: int):
    """Validated ``(supports, support_stiffness)`` of a :class:`Beam` (see its docstring)."""
    if supports is None:
        sup = (0.0, float(length))
    else:
        try:
            sup = tuple(float(v) for v in np.asarray(supports, dtype=float).ravel())
        except (TypeError, ValueError):
            raise InputError(f"must be a list of positions (m), got {supports!r}", field="supports") from None
        if len(sup) < 2:
            raise InputError(f"needs at least two positions, got {len(sup)}", field="supports")
        for v in sup:
            if not math.isfinite(v) or not 0.0 <= v <= length:
                raise InputError(f"must lie in [0, length = {length:g}] m, got {v!r}", field="supports")
        if any(b <= a for a, b in itertools.pairwise(sup)):
            raise InputError(f"must increase strictly, got {list(sup)}", field="supports")
        if not _on_nodes(sup, length, n_elements):
            fit = next((n for n in range(n_elements, MAX_ELEMENTS + 1) if _on_nodes(sup, length, n)), None)
            hint = f"; {fit} elements put every support on a node" if fit else ""
            raise InputError(
                f"every support must fall on a node of the {n_elements} equal elements "
                f"(element length {length / n_elements:g} m), got {list(sup)}{hint}",
                field="supports",
            )
    # The ends spelled out are the default, None: they follow the length (dataclasses.replace).
    field_value = None if sup == (0.0, float(length)) else sup
    if stiffness is None:
        return field_value, None
    try:
        items = [stiffness] if np.ndim(stiffness) == 0 else list(np.asarray(stiffness, dtype=object).ravel())
        # None (JSON's null for inf, as vbisi's files write it) is a rigid support.
        kst = tuple(math.inf if v is None else float(v) for v in items)
    except (TypeError, ValueError):
        raise InputError(
            f"must be a list of stiffnesses (N/m), got {stiffness!r}", field="support_stiffness"
        ) from None
    if len(kst) != len(sup):
        raise InputError(
            f"needs one value per support ({len(sup)}), got {len(kst)}", field="support_stiffness"
        )
    for v in kst:
        if math.isnan(v) or v <= 0:
            raise InputError(f"must be > 0 (inf: rigid), got {v!r}", field="support_stiffness")
    if all(math.isinf(v) for v in kst):
        return field_value, None
    return field_value, kst


def _midspan(supports: tuple[float, ...], length: float) -> float:
    """:attr:`Beam.midspan` of supports at ``supports`` (an overhang counts as a span)."""
    edges = sorted({0.0, float(length), *supports})
    mids = [0.5 * (a + b) for a, b in itertools.pairwise(edges)]
    between = [m for m in mids if supports[0] <= m <= supports[-1]] or mids
    return min(between, key=lambda m: abs(m - 0.5 * length))


def _on_nodes(sup: tuple[float, ...], length: float, n_elements: int) -> bool:
    """Whether every position is a node of ``n_elements`` equal elements (to 1e-9 of one)."""
    return all(abs(x * n_elements / length - round(x * n_elements / length)) <= 1e-9 for x in sup)


# --------------------------------------------------------------------------------------------
# Presets
# --------------------------------------------------------------------------------------------

PAPER_VEHICLE = HalfCar(
    ms=13060.0,
    d1=2.18,
    d2=2.67,
    mu1=320.0,
    mu2=320.0,
    cs1=3.0e4,
    cs2=3.0e4,
    ks1=4.0e3,
    ks2=4.0e3,
    ku1=4.0e5,
    ku2=4.0e5,
)
"""The paper's Table 2 vehicle (m_u = 320 kg: the table's 3.20e3 is a typo, docs/method.md)."""

PAPER_BEAM = Beam(length=30.0, n_elements=7, EI=5.5e10, rhoA=1.8e4, alpha=0.7024, beta=0.0052)
"""The paper's Table 2 bridge."""

# A two-axle rigid truck of about the paper's mass with realistic suspension and tyres.
# Sources for the orders of magnitude: Cebon, "Handbook of Vehicle-Road Interaction" (1999),
# Table 3.1 (heavy-vehicle body bounce 1.5-4 Hz, axle hop 8-15 Hz); Harris, OBrien & González,
# "Reduction of bridge dynamic amplification through adjustment of vehicle suspension damping",
# J. Sound Vib. 302 (2007) (two-axle truck: sprung 1-2 Hz, axle 10-15 Hz; suspension
# ~0.4-1.0 MN/m per axle, tyres ~1.5-3.5 MN/m per axle). Values chosen here give body bounce
# and pitch at ~1.4 Hz and axle hop at ~11.7-11.9 Hz (tests/test_vehicle.py checks the bands).
TRUCK_VEHICLE = HalfCar(
    ms=12400.0,
    d1=2.18,
    d2=2.67,
    mu1=650.0,
    mu2=650.0,
    cs1=2.0e4,
    cs2=2.5e4,
    ks1=6.0e5,
    ks2=5.0e5,
    ku1=3.0e6,
    ku2=3.0e6,
)
"""A realistic two-axle 13.7 t truck (body ~1.4 Hz, axle hop ~12 Hz)."""


# --------------------------------------------------------------------------------------------
# The identification unknowns
# --------------------------------------------------------------------------------------------

VEHICLE_UNKNOWNS = ("d1", "cs1", "cs2", "ks1", "ks2", "mu1", "mu2", "ku1", "ku2")
BRIDGE_UNKNOWNS = ("rhoA", "alpha", "beta")
TYRE_UNKNOWNS = ("cu1", "cu2")
"""The tyre damping, N s/m: unknowns after the element stiffnesses when identified
(``Known.cu_identified``; ``[prior] cu1, cu2``), else known values of :class:`Known`."""


@dataclass(frozen=True)
class Known(SupportedSpan):
    """What identification takes as known (paper Sec. 4.5.2).

    Attributes
    ----------
    M : float
        Total vehicle mass ms + mu1 + mu2, kg.
    D : float
        Wheelbase d1 + d2, m.
    length : float
        Bridge span, m.
    n_elements : int
        Number of beam elements (one EI unknown each).
    inertia_factor : float
        Pitch inertia as ``inertia_factor * ms d1 d2`` (1.0: Eq. 7).
    cu1, cu2 : float
        Tyre damping, front / rear, N s/m, taken as known (default 0: none, the paper's model).
        Not used when ``cu_identified``.
    supports, support_stiffness : tuple of float or None
        The bridge's supports (m) and their stiffness (N/m), as :class:`Beam`'s (None: rigid
        supports at both ends); :class:`SupportedSpan` derives the same positions, nodes and
        mid-span from them.
    cu_identified : bool
        Whether the tyre damping is identified (default False): ``theta`` then ends with
        ``cu1, cu2`` (:data:`TYRE_UNKNOWNS`), 14 + Ne values instead of 12 + Ne.
    """

    M: float
    D: float
    length: float
    n_elements: int
    inertia_factor: float = 1.0
    cu1: float = 0.0
    cu2: float = 0.0
    supports: tuple[float, ...] | None = None
    support_stiffness: tuple[float, ...] | None = None
    cu_identified: bool = False

    def __post_init__(self):
        _check_positive(self, ("M", "D", "length", "inertia_factor"))
        _check_positive(self, ("cu1", "cu2"), allow_zero=("cu1", "cu2"))
        if not isinstance(self.cu_identified, bool):
            raise InputError(f"must be true or false, got {self.cu_identified!r}", field="cu_identified")
        if self.cu_identified and (self.cu1 or self.cu2):
            raise InputError(
                "the tyre damping is either known ([known] cu1, cu2) or identified ([prior] cu1, cu2), "
                "not both",
                field="known.cu1",
            )
        if isinstance(self.n_elements, bool) or not isinstance(self.n_elements, int | np.integer):
            raise InputError(f"must be a whole number, got {self.n_elements!r}", field="elements")
        if not 1 <= self.n_elements <= MAX_ELEMENTS:
            raise InputError(f"must be 1..{MAX_ELEMENTS}", field="elements")
        sup, kst = _check_supports(self.supports, self.support_stiffness, self.length, self.n_elements)
        object.__setattr__(self, "supports", sup)
        object.__setattr__(self, "support_stiffness", kst)

    @classmethod
    def from_truth(cls, vehicle: HalfCar, beam: Beam, *, cu_identified: bool = False) -> Known:
        """The knowns of a simulated case (``cu_identified``: its tyre damping left to identify)."""
        factor = 1.0
        if vehicle.inertia is not None:
            factor = vehicle.inertia / (vehicle.ms * vehicle.d1 * vehicle.d2)
        return cls(
            vehicle.total_mass,
            vehicle.wheelbase,
            beam.length,
            beam.n_elements,
            factor,
            cu1=0.0 if cu_identified else vehicle.cu1,
            cu2=0.0 if cu_identified else vehicle.cu2,
            cu_identified=cu_identified,
            supports=beam.supports,
            support_stiffness=beam.support_stiffness,
        )

    @property
    def tyre_damped(self) -> bool:
        """Whether the tyres may damp: a known tyre damping is nonzero, or it is identified (the
        direct input then solves a lag)."""
        return self.cu_identified or self.cu1 != 0 or self.cu2 != 0

    @property
    def n_unknowns(self) -> int:
        """Length of ``theta``: 12 + Ne, plus 2 where the tyre damping is identified."""
        return 12 + self.n_elements + (len(TYRE_UNKNOWNS) if self.cu_identified else 0)

    @property
    def names(self) -> tuple[str, ...]:
        """The unknowns' names in the order of ``theta`` (:func:`parameter_names`)."""
        return parameter_names(self.n_elements, tyre_damping=self.cu_identified)


def parameter_names(n_elements: int, *, tyre_damping: bool = False) -> tuple[str, ...]:
    """Names of the identification unknowns, in the order of the vector ``theta``.

    ``tyre_damping=True`` appends ``cu1, cu2`` (identified tyre damping, ``[prior] cu1, cu2``).

    >>> parameter_names(3)
    ('d1', 'cs1', 'cs2', 'ks1', 'ks2', 'mu1', 'mu2', 'ku1', 'ku2', 'rhoA', 'alpha', 'beta', \
'EI_1', 'EI_2', 'EI_3')
    """
    tyre = TYRE_UNKNOWNS if tyre_damping else ()
    return VEHICLE_UNKNOWNS + BRIDGE_UNKNOWNS + tuple(f"EI_{j + 1}" for j in range(n_elements)) + tyre


def pack(vehicle: HalfCar, beam: Beam, *, tyre_damping: bool = False) -> np.ndarray:
    """The unknowns of a vehicle and beam as the vector ``theta`` (see :func:`parameter_names`;
    ``tyre_damping=True``: with the vehicle's ``cu1, cu2`` at the end)."""
    v = [getattr(vehicle, n) for n in VEHICLE_UNKNOWNS]
    b = [beam.rhoA, beam.alpha, beam.beta]
    tyre = [vehicle.cu1, vehicle.cu2] if tyre_damping else []
    return np.array(v + b + list(beam.EI) + tyre, dtype=float)


def is_feasible(theta: np.ndarray, known: Known) -> bool:
    """Paper Sec. 4.5.3: every value non-negative, mu1 + mu2 < M, d1 < D (and all finite);
    an identified tyre damping strictly positive (the identification works on its log)."""
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (known.n_unknowns,) or not np.all(np.isfinite(theta)):
        return False
    if np.any(theta < 0):
        return False
    d1, mu1, mu2 = theta[0], theta[5], theta[6]
    # Strictly positive where a zero makes the model singular (masses, stiffnesses, d1, rhoA, EI).
    positive = np.r_[theta[[0, 3, 4, 5, 6, 7, 8, 9]], theta[12:]]
    if np.any(positive <= 0):
        return False
    return bool(mu1 + mu2 < known.M and d1 < known.D)


def unpack(theta: np.ndarray, known: Known) -> tuple[HalfCar, Beam]:
    """Vehicle and beam from ``theta`` and the knowns (ms = M - mu1 - mu2, d2 = D - d1).

    Raises
    ------
    InputError
        If ``theta`` is infeasible (see :func:`is_feasible`).
    """
    theta = np.asarray(theta, dtype=float)
    if not is_feasible(theta, known):
        raise InputError("infeasible parameter vector", field="theta")
    vals = dict(zip(VEHICLE_UNKNOWNS, theta[:9].tolist(), strict=True))
    ms = known.M - vals["mu1"] - vals["mu2"]
    d2 = known.D - vals["d1"]
    inertia = None
    if known.inertia_factor != 1.0:
        inertia = known.inertia_factor * ms * vals["d1"] * d2
    ne = known.n_elements
    cu1, cu2 = known.cu1, known.cu2
    if known.cu_identified:
        cu1, cu2 = float(theta[12 + ne]), float(theta[13 + ne])
    vehicle = HalfCar(ms=ms, d2=d2, inertia=inertia, cu1=cu1, cu2=cu2, **vals)
    beam = Beam(
        length=known.length,
        n_elements=ne,
        EI=tuple(theta[12 : 12 + ne].tolist()),
        rhoA=float(theta[9]),
        alpha=float(theta[10]),
        beta=float(theta[11]),
        supports=known.supports,
        support_stiffness=known.support_stiffness,
    )
    return vehicle, beam


@dataclass(frozen=True)
class NoiseSpec:
    """White measurement noise on the acceleration channels.

    Attributes
    ----------
    rms : tuple of float
        Standard deviation per channel, m/s^2 (one per vehicle DOF).
    seed : int
        Seed of the noise generator.
    """

    rms: tuple[float, ...] = field(default=(0.0,))
    seed: int = 0

    def __post_init__(self):
        for v in self.rms:
            if not math.isfinite(v) or v < 0:
                raise InputError(f"must be finite and >= 0, got {v!r}", field="noise_rms")


def dataclass_fields(cls) -> tuple[str, ...]:
    """Field names of a parameter dataclass (used by the config loaders)."""
    return tuple(f.name for f in fields(cls))
