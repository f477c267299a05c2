"""A measured bridge frequency's residual row on every layout of the parameter vector.

One crossing's theta, a joint vector with a shared vehicle, one with a vehicle per crossing,
each with nuisances appended (a joint problem's ``[theta_joint, nuisances]``): the row must be
``(log f1 - log f_meas) / (std / f_meas)`` of the one shared bridge, with f1 the closed form of
a uniform simply supported Euler-Bernoulli beam, ``pi / (2 L^2) sqrt(EI / rhoA)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vbisi.inverse._optimizers import frequency_row
from vbisi.model.params import Known

L, NE, EI, RHOA = 25.0, 10, 2.1e10, 1.4e4
VEHICLE = np.array([2.3, 3.0e4, 3.1e4, 3.6e5, 3.4e5, 300.0, 310.0, 1.5e6, 1.6e6])
OTHER = VEHICLE * 1.3  # a second crossing's own vehicle
BRIDGE = np.array([RHOA, 1e-6, 1e-9, *([EI] * NE)])  # (damping ~0: f1 is undamped)


def _row_expected(f_meas, std):
    f1 = math.pi / (2 * L**2) * math.sqrt(EI / RHOA)
    return (math.log(f1) - math.log(f_meas)) / (std / f_meas), f1


@pytest.fixture
def known():
    return Known(M=13700.0, D=4.85, length=L, n_elements=NE)


def test_the_row_is_the_shared_bridges_on_every_layout(known):
    freq = (3.1, 0.01)
    expected, _ = _row_expected(*freq)
    nuisances = np.array([0.3, -0.2, 0.1])  # offsets: must not be read as EI
    single = np.concatenate([VEHICLE, BRIDGE])
    shared = np.concatenate([single, nuisances])
    per_run = np.concatenate([VEHICLE, OTHER, BRIDGE, nuisances])
    tol = 1e-5 / (freq[1] / freq[0])  # 10 Hermite elements: the FE f1 within 1e-5 of it
    assert frequency_row(single, known, freq)[0] == pytest.approx(expected, abs=tol)
    assert frequency_row(shared, known, freq)[0] == pytest.approx(expected, abs=tol)
    assert frequency_row(per_run, known, (*freq, 2 * VEHICLE.size))[0] == pytest.approx(expected, abs=tol)
    # the same row on all three, to rounding
    rows = [
        frequency_row(single, known, freq)[0],
        frequency_row(shared, known, freq)[0],
        frequency_row(per_run, known, (*freq, 2 * VEHICLE.size))[0],
    ]
    assert np.ptp(rows) < 1e-9
    assert frequency_row(single, known, None).size == 0
