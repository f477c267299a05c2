"""The tyre-damping suites' shared cases (tests/test_tyre.py, tests/test_tyre_identified.py).

A tyre-damped truck, a 20 m bridge, its crossing by the independent full-FE generator
(:mod:`vbisi.synth.independent`, not vbisi's simulator; computed once per process), and the
identification file both suites edit.
"""

from __future__ import annotations

import dataclasses
import functools
import tomllib

import numpy as np

from vbisi.model.params import TRUCK_VEHICLE, Beam

CU = 1.0e4
"""The front tyre's damping, N s/m (the rear's is 1.5 times it)."""

DAMPED = dataclasses.replace(TRUCK_VEHICLE, cu1=CU, cu2=1.5 * CU)
BEAM = Beam(length=20.0, n_elements=5, EI=2.8e10, rhoA=1.2e4, alpha=0.5, beta=5e-4)
LEAD = 10.0
"""Metres of run kept before and after the bridge (``exact_run``'s ``lead``), m."""


@functools.cache
def independent_crossing():
    """``DAMPED`` over ``BEAM`` at 10 m/s on an ISO 8608 class A road, by the independent generator.

    Returns
    -------
    CoupledResult
        :func:`vbisi.synth.independent.simulate_crossing`'s result (``exact_run(res,
        BEAM.length, lead=LEAD)`` makes it a run's columns).
    """
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing

    road = iso8608_profile("A", -60.0, 90.0, np.random.default_rng(11))
    return simulate_crossing(DAMPED, BEAM, road, 10.0, x_start=-25.0, x_after=15.0)


IDENTIFICATION = """
[known]
M = 13700
D = 4.85
length = 30
elements = 7
{known}
[prior]
d1 = 2.18
cs1 = 2e4
cs2 = 2.5e4
ks1 = 6e5
ks2 = 5e5
mu1 = 650
mu2 = 650
ku1 = 3e6
ku2 = 3e6
rhoA = 1.8e4
alpha = 0.7
beta = 0.005
EI = 5.5e10
{prior}
"""
"""The truck's identification file, with lines to add to ``[known]`` and ``[prior]``."""


def identification(known: str = "", prior: str = "") -> dict:
    """:data:`IDENTIFICATION` with ``known`` and ``prior`` lines added, parsed as TOML."""
    return tomllib.loads(IDENTIFICATION.format(known=known, prior=prior))
