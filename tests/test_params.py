"""Parameter sets (vbisi.model.params): presets, validation, and the 19-unknown pack/unpack."""

from __future__ import annotations

import math
from dataclasses import FrozenInstanceError, replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vbisi.errors import InputError
from vbisi.model.params import (
    GRAVITY,
    PAPER_BEAM,
    PAPER_VEHICLE,
    TRUCK_VEHICLE,
    Beam,
    Known,
    QuarterCar,
    SprungMass,
    is_feasible,
    pack,
    parameter_names,
    unpack,
)

VEHICLE_FIELDS = ("ms", "d1", "d2", "mu1", "mu2", "cs1", "cs2", "ks1", "ks2", "ku1", "ku2")


def test_paper_presets_are_table_2():
    """docs/method.md's reference values (mu = 320 kg: Table 2's 3.20e3 is a typo)."""
    v = PAPER_VEHICLE
    assert (v.d1, v.d2, v.ms, v.mu1, v.mu2) == (2.18, 2.67, 13060.0, 320.0, 320.0)
    assert (v.cs1, v.cs2, v.ks1, v.ks2, v.ku1, v.ku2) == (3.0e4, 3.0e4, 4.0e3, 4.0e3, 4.0e5, 4.0e5)
    assert v.inertia is None and v.pitch_inertia == pytest.approx(13060.0 * 2.18 * 2.67)
    assert v.total_mass == 13700.0 and v.wheelbase == pytest.approx(4.85)
    b = PAPER_BEAM
    assert (b.length, b.n_elements, b.rhoA, b.alpha, b.beta) == (30.0, 7, 1.8e4, 0.7024, 0.0052)
    assert b.EI == (5.5e10,) * 7
    assert GRAVITY == 9.80665


def test_truck_preset_mass_and_geometry():
    v = TRUCK_VEHICLE
    assert v.total_mass == pytest.approx(13700.0)
    assert v.wheelbase == pytest.approx(PAPER_VEHICLE.wheelbase)


def test_parameter_sets_are_frozen():
    with pytest.raises(FrozenInstanceError):
        PAPER_VEHICLE.ms = 1.0  # type: ignore[misc]
    with pytest.raises(FrozenInstanceError):
        PAPER_BEAM.rhoA = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("name", VEHICLE_FIELDS)
@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf, "12", True, [1.0]])
def test_half_car_rejects_bad_values_naming_the_field(name, bad):
    with pytest.raises(InputError) as info:
        replace(PAPER_VEHICLE, **{name: bad})
    assert info.value.field == name


def test_half_car_rejects_none_for_required_fields():
    for name in VEHICLE_FIELDS:
        with pytest.raises(InputError):
            replace(PAPER_VEHICLE, **{name: None})


@pytest.mark.parametrize("name", ["cs1", "cs2"])
def test_zero_damping_allowed_zero_stiffness_not(name):
    assert replace(PAPER_VEHICLE, **{name: 0.0}).to_dict()[name] == 0.0
    with pytest.raises(InputError):
        replace(PAPER_VEHICLE, ks1=0.0)
    with pytest.raises(InputError) as info:
        replace(PAPER_VEHICLE, inertia=-5.0)
    assert info.value.field == "inertia"


def test_beam_validation():
    with pytest.raises(InputError) as info:
        Beam(30.0, 7, [5.5e10] * 6, 1.8e4)
    assert info.value.field == "EI" and "7" in str(info.value)
    for bad in (0, -1, 2.5, True, "7"):
        with pytest.raises(InputError) as info:
            Beam(30.0, bad, 5.5e10, 1.8e4)  # type: ignore[arg-type]
        assert info.value.field == "elements"
    for ei in (-1.0, math.nan, [5.5e10, 0.0, 5.5e10]):
        with pytest.raises(InputError):
            Beam(30.0, 3, ei, 1.8e4)
    for field, kwargs in (
        ("length", {"length": -30.0}),
        ("rhoA", {"rhoA": math.nan}),
        ("alpha", {"alpha": -0.1}),
        ("beta", {"beta": math.inf}),
    ):
        with pytest.raises(InputError) as info:
            Beam(**({"length": 30.0, "n_elements": 3, "EI": 1e10, "rhoA": 1e4} | kwargs))
        assert info.value.field == field
    b = Beam(30.0, 3, np.array([1e10, 2e10, 3e10]), 1e4)
    assert b.EI == (1e10, 2e10, 3e10) and isinstance(b.EI, tuple)
    assert Beam(30.0, np.int64(2), 1e10, 1e4).n_elements == 2


def test_other_vehicles_validate():
    for bad in ({"m": 0.0}, {"k": -1.0}, {"c": -1.0}):
        with pytest.raises(InputError):
            SprungMass(**({"m": 1.0, "k": 1.0} | bad))
    with pytest.raises(InputError):
        QuarterCar(1.0, 1.0, 1.0, 0.0, math.nan)


def test_input_error_message_names_source_and_field():
    err = InputError("must be > 0, got -1", source="scenario.toml", field="vehicle.ms")
    assert str(err) == "scenario.toml: vehicle.ms: must be > 0, got -1"
    assert isinstance(err, ValueError)
    assert (err.source, err.field, err.reason) == ("scenario.toml", "vehicle.ms", "must be > 0, got -1")


# ---------------------------------------------------------------------------------------------
# the 19 unknowns
# ---------------------------------------------------------------------------------------------


def test_parameter_names_are_the_19_of_method_md():
    names = parameter_names(7)
    assert names == (
        "d1",
        "cs1",
        "cs2",
        "ks1",
        "ks2",
        "mu1",
        "mu2",
        "ku1",
        "ku2",
        "rhoA",
        "alpha",
        "beta",
        "EI_1",
        "EI_2",
        "EI_3",
        "EI_4",
        "EI_5",
        "EI_6",
        "EI_7",
    )
    assert len(set(names)) == 19


def test_pack_puts_values_in_name_order():
    ei = (5.0e10, 5.1e10, 5.2e10, 5.3e10, 5.4e10, 5.5e10, 5.6e10)
    beam = replace(PAPER_BEAM, EI=ei)
    theta = pack(TRUCK_VEHICLE, beam)
    expected = {n: getattr(TRUCK_VEHICLE, n) for n in VEHICLE_FIELDS if n not in ("ms", "d2")}
    expected |= {"rhoA": beam.rhoA, "alpha": beam.alpha, "beta": beam.beta}
    expected |= {f"EI_{j + 1}": v for j, v in enumerate(ei)}
    assert dict(zip(parameter_names(7), theta.tolist(), strict=True)) == expected


@pytest.mark.parametrize("vehicle", [PAPER_VEHICLE, TRUCK_VEHICLE, replace(TRUCK_VEHICLE, inertia=3.1e4)])
def test_pack_unpack_round_trip(vehicle):
    beam = replace(PAPER_BEAM, EI=tuple(5.5e10 * (1 + 0.01 * j) for j in range(7)))
    known = Known.from_truth(vehicle, beam)
    assert (known.M, known.D, known.length, known.n_elements) == (
        vehicle.total_mass,
        vehicle.wheelbase,
        beam.length,
        beam.n_elements,
    )
    v2, b2 = unpack(pack(vehicle, beam), known)
    assert b2 == beam
    for name in (*VEHICLE_FIELDS, "pitch_inertia"):
        assert getattr(v2, name) == pytest.approx(getattr(vehicle, name), rel=1e-14), name
    np.testing.assert_array_equal(pack(v2, b2), pack(vehicle, beam))


@given(st.lists(st.floats(0.5, 2.0), min_size=19, max_size=19))
@settings(max_examples=50, deadline=None)
def test_unpack_pack_round_trip_from_random_feasible_theta(scale):
    known = Known.from_truth(PAPER_VEHICLE, PAPER_BEAM)
    theta = pack(PAPER_VEHICLE, PAPER_BEAM) * np.array(scale)
    theta[0] = min(theta[0], 0.9 * known.D)  # d1 < D
    theta[5:7] = np.minimum(theta[5:7], 0.4 * known.M)  # mu1 + mu2 < M
    assert is_feasible(theta, known)
    v, b = unpack(theta, known)
    np.testing.assert_allclose(pack(v, b), theta, rtol=1e-15)
    assert v.total_mass == pytest.approx(known.M) and v.wheelbase == pytest.approx(known.D)


def test_infeasible_theta_detected():
    known = Known.from_truth(PAPER_VEHICLE, PAPER_BEAM)
    theta = pack(PAPER_VEHICLE, PAPER_BEAM)
    assert is_feasible(theta, known)
    names = parameter_names(7)
    cases = []
    for i, name in enumerate(names):
        bad = theta.copy()
        bad[i] = -abs(theta[i]) - 1.0
        cases.append((f"negative {name}", bad))
    bad = theta.copy()
    bad[5] = bad[6] = known.M / 2  # mu1 + mu2 = M: no body left
    cases.append(("mu1 + mu2 = M", bad))
    bad = theta.copy()
    bad[5], bad[6] = known.M, 1.0
    cases.append(("mu1 + mu2 > M", bad))
    bad = theta.copy()
    bad[0] = known.D
    cases.append(("d1 = D", bad))
    bad = theta.copy()
    bad[0] = known.D + 0.1
    cases.append(("d1 > D", bad))
    bad = theta.copy()
    bad[2] = np.nan
    cases.append(("nan", bad))
    cases.append(("wrong length", theta[:-1]))
    for label, bad in cases:
        assert not is_feasible(bad, known), label
        with pytest.raises(InputError):
            unpack(bad, known)
    # zero damping is feasible, zero mass or stiffness is not
    zero_c = theta.copy()
    zero_c[[1, 2, 10, 11]] = 0.0
    assert is_feasible(zero_c, known)
    zero_k = theta.copy()
    zero_k[3] = 0.0
    assert not is_feasible(zero_k, known)


def test_known_validation():
    with pytest.raises(InputError):
        Known(M=-1.0, D=4.85, length=30.0, n_elements=7)
    with pytest.raises(InputError):
        Known(M=13700.0, D=4.85, length=30.0, n_elements=0)
    k = Known.from_truth(replace(PAPER_VEHICLE, inertia=2 * PAPER_VEHICLE.pitch_inertia), PAPER_BEAM)
    assert k.inertia_factor == pytest.approx(2.0)
