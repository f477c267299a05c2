"""Vehicle modes named by their shape and paired by shape (vbisi.model.vehicle).

The reference is a symmetric half-car (d1 = d2 = d, equal axles), whose equations split into
two independent two-degree-of-freedom systems: the in-phase one (body heave h over both axles
in phase) with masses ms, 2 mu and springs 2 ks, 2 ku, and the antiphase one (body pitch,
coordinate d theta, over the axles in antiphase) with masses I/d^2, 2 mu and the same springs.
Each has the closed-form frequencies of a two-mass chain; the lower root of each is a body mode
(bounce, pitch), the upper an axle mode with half its energy in each axle.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vbisi.model.params import PAPER_VEHICLE, TRUCK_VEHICLE, HalfCar
from vbisi.model.vehicle import VEHICLE_MODE_NAMES, half_car, match_vehicle_modes, vehicle_mode_labels

MS, MU, KS, KU, D_HALF = 10_000.0, 500.0, 4.0e5, 2.0e6, 2.0


def _chain_hz(m1: float, m2: float, k1: float, k2: float) -> tuple[float, float]:
    """Frequencies (Hz) of mass m1 on spring k1 on mass m2 on spring k2 to the ground."""
    a, b, c = m1 * m2, -(k1 * m2 + (k1 + k2) * m1), k1 * k2
    disc = math.sqrt(b * b - 4 * a * c)
    lo, hi = (-b - disc) / (2 * a), (-b + disc) / (2 * a)
    return math.sqrt(lo) / (2 * math.pi), math.sqrt(hi) / (2 * math.pi)


def _symmetric(inertia_factor: float) -> dict[str, float]:
    car = dict(ms=MS, d1=D_HALF, d2=D_HALF, mu1=MU, mu2=MU, cs1=1e4, cs2=1e4, ks1=KS, ks2=KS, ku1=KU, ku2=KU)
    car["inertia"] = inertia_factor * MS * D_HALF**2
    return car


def _closed_form(inertia_factor: float) -> list[tuple[float, str]]:
    """(frequency, the motion that dominates it) for the four modes, from the two chains."""
    bounce, hop_in_phase = _chain_hz(MS, 2 * MU, 2 * KS, 2 * KU)
    pitch, hop_antiphase = _chain_hz(inertia_factor * MS, 2 * MU, 2 * KS, 2 * KU)
    return sorted(
        [(bounce, "body bounce"), (pitch, "body pitch"), (hop_in_phase, "hop"), (hop_antiphase, "hop")]
    )


@pytest.mark.parametrize("inertia_factor", [0.5, 2.0])
def test_a_symmetric_half_car_has_the_closed_form_modes_and_names(inertia_factor):
    car = _symmetric(inertia_factor)
    expected = _closed_form(inertia_factor)
    f = half_car(HalfCar(**car)).natural_frequencies()
    assert f == pytest.approx([e[0] for e in expected], rel=1e-9)
    labels = vehicle_mode_labels(car)
    for (_, motion), label in zip(expected, labels, strict=True):
        if motion != "hop":
            assert label == motion
    # the two axle modes are each half front, half rear: the tie rule gives the lower "front"
    hops = [label for (_, motion), label in zip(expected, labels, strict=True) if motion == "hop"]
    assert hops == ["front axle hop", "rear axle hop"]


def test_identified_modes_are_paired_with_the_true_mode_of_the_same_shape_not_the_same_order():
    """With I = 2 ms d^2 the pitch lies below the bounce; with 0.5 ms d^2 above it."""
    low_pitch, high_pitch = _symmetric(2.0), _symmetric(0.5)
    assert vehicle_mode_labels(low_pitch)[:2] == ["body pitch", "body bounce"]
    assert vehicle_mode_labels(high_pitch)[:2] == ["body bounce", "body pitch"]
    pairing = match_vehicle_modes(low_pitch, high_pitch)
    assert pairing[:2] == [1, 0]
    assert sorted(pairing) == [0, 1, 2, 3]
    assert match_vehicle_modes(high_pitch, high_pitch) == [0, 1, 2, 3]


def test_every_mode_gets_its_own_name_and_an_axle_mode_is_named_by_its_axle():
    """Random trucks (seeded), including strongly coupled bounce and pitch (the paper's vehicle,
    55/45 % of the body modes' energy): four distinct names. Where one axle is much lighter and
    stiffer, its hop is the highest mode and is named after it (its frequency near
    sqrt((ks + ku)/mu), the axle on springs to a fixed body and the road)."""
    rng = np.random.default_rng(3)
    for base in (PAPER_VEHICLE.to_dict(), TRUCK_VEHICLE.to_dict()):
        for _ in range(40):
            car = {k: v * rng.uniform(0.6, 1.4) for k, v in base.items()}
            car["inertia"] = car["ms"] * car["d1"] * car["d2"] * rng.uniform(0.6, 1.4)
            labels = vehicle_mode_labels(car)
            assert sorted(labels) == sorted(VEHICLE_MODE_NAMES)
    car = TRUCK_VEHICLE.to_dict()
    car.update(mu1=0.2 * car["mu1"], ku1=3 * car["ku1"])
    f = half_car(HalfCar(**car)).natural_frequencies()
    assert f[-1] == pytest.approx(math.sqrt((car["ks1"] + car["ku1"]) / car["mu1"]) / (2 * math.pi), rel=0.02)
    assert vehicle_mode_labels(car)[-1] == "front axle hop"


def test_parameters_that_are_not_a_half_car_have_no_names():
    car = _symmetric(1.5)
    assert vehicle_mode_labels({k: v for k, v in car.items() if k != "ku2"}) is None
    assert vehicle_mode_labels({**car, "ms": -1.0}) is None
    assert match_vehicle_modes(car, {}) is None
