"""The tyre-damping suites' shared cases (tests/test_tyre.py, tests/test_tyre_identified.py,
tests/test_tyre_screen.py).

A tyre-damped truck, a 20 m bridge, its crossing by the independent full-FE generator
(:mod:`vbisi.synth.independent`, not vbisi's simulator; computed once per process), and the
identification file both suites edit.
"""

from __future__ import annotations

import dataclasses
import functools
import tomllib
from pathlib import Path

import numpy as np

from vbisi.model.params import TRUCK_VEHICLE, Beam, HalfCar, pack, parameter_names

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


VBI2D = HalfCar(10000.0, 2.0, 2.0, 1000.0, 1000.0, 1e4, 1e4, 1e6, 1e6, 1e6, 1e6,
                inertia=20000.0, cu1=CU, cu2=CU)  # fmt: skip
"""VBI-2D's shipped two-axle truck (``A01_VBI_input_and_run.m``, Vehicle_2): cu = 1e4 N s/m a
tyre, tyre time constant 10 ms (``benchmarks/bench_tyre.py``'s ``vbi2d``)."""


def vbi2d_noisy_session(folder: Path) -> tuple[Path, dict]:
    """``benchmarks/bench_tyre.py``'s ``vbi2d`` truck, 30 m bridge, ``noise`` session (seed 10):
    the independent generator's crossing at 8.1 m/s, white noise 0.02 / 0.05 m/s^2 on body /
    axles, written to ``folder/run.csv``; and the identification file of that benchmark's prior
    (truth x U(0.8, 1.2), seed 17; cu identified).

    Returns
    -------
    (Path, dict)
        The run CSV and the generator's truth (``bridge_frequencies_hz`` from its fine mesh).
    """
    from vbisi.experiments.robustness import BRIDGES, LEAD, NOISE, SPEED
    from vbisi.io.files import write_csv
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import exact_run

    beam = BRIDGES["L30-3.05Hz"]
    road = iso8608_profile("A", -60.0, beam.length + VBI2D.wheelbase + 60.0, np.random.default_rng(10))
    res = simulate_crossing(VBI2D, beam, road, SPEED, x_start=-40.0, x_after=LEAD + 15.0)
    run = folder / "run.csv"
    write_csv(
        run, exact_run(res, beam.length, lead=LEAD, noise_rms=NOISE, rng=np.random.default_rng(500_010))
    )
    return run, dict(res.truth)


def vbi2d_identification() -> str:
    """The identification file (TOML) of :func:`vbi2d_noisy_session`'s prior, cu identified."""
    from vbisi.experiments.robustness import BRIDGES

    beam = BRIDGES["L30-3.05Hz"]
    names = parameter_names(beam.n_elements, tyre_damping=True)
    truth = pack(VBI2D, beam, tyre_damping=True)
    factors = np.random.default_rng(17 + 900_000).uniform(0.8, 1.2, truth.size)
    prior = dict(zip(names, truth * factors, strict=True))
    inertia = VBI2D.pitch_inertia / (VBI2D.ms * VBI2D.d1 * VBI2D.d2)
    lines = ["[known]", f"M = {VBI2D.total_mass}", f"D = {VBI2D.wheelbase}", f"length = {beam.length}",
             f"elements = {beam.n_elements}", f"inertia_factor = {inertia!r}", "[prior]"]  # fmt: skip
    lines += [f"{k} = {float(v)!r}" for k, v in prior.items() if not k.startswith("EI_")]
    lines.append(
        "EI = [" + ", ".join(repr(float(prior[f"EI_{j + 1}"])) for j in range(beam.n_elements)) + "]"
    )
    return "\n".join(lines)


@functools.cache
def _road():
    from vbisi.model.road import iso8608_profile

    return iso8608_profile("A", -60.0, BEAM.length + 80.0, np.random.default_rng(5), band=(0.01, 4.0))


def raw_session(seed: int, k: int):
    """Crossing ``k`` of the series ``seed``: 7-10 m/s, a run-up, braking on the bridge; the raw
    session and the synthesis' truth (every draw from ``numpy.random.default_rng([seed, k])``)."""
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import synthesize_session

    rng = np.random.default_rng([seed, k])
    v0 = float(rng.uniform(7.0, 10.0))
    changes = ((-35.0, -15.0, 0.1), (0.0, BEAM.length, -float(rng.uniform(0.1, 0.25))))
    res = simulate_crossing(DAMPED, BEAM, _road(), v0, changes=changes, x_start=-40.0, x_after=25.0)
    return synthesize_session(res, DAMPED, BEAM, rng, engine=True)


def true_positions(run, truth) -> np.ndarray:
    """Both axles' true along-track positions on a preprocessed run of :func:`raw_session` (m),
    from the synthesis' speed profile and the run's own axle spacing."""
    from vbisi.synth.independent import SpeedProfile

    path = truth["path"]
    changes = tuple(tuple(c) for c in path["changes"])
    prof = SpeedProfile(path["x0"], path["v0"], changes, x_end=path["x0"] + 500)
    x, _, _ = prof.kinematics(run.t_start + run.t - truth["timeline"]["t_move"])
    return np.column_stack([x, x - (run.x[:, 0] - run.x[:, 1])])


@functools.cache
def exact_measurement():
    """:func:`independent_crossing` as a run's measurement (exact data, ``LEAD`` m each side)."""
    from vbisi.inverse.objective import Measurement
    from vbisi.synth.independent_raw import exact_run

    cols = exact_run(independent_crossing(), BEAM.length, lead=LEAD)
    acc = np.column_stack([cols[c] for c in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")])
    return Measurement(cols["t"], np.column_stack([cols["x1"], cols["x2"]]), acc)


def assert_compiled_equals_plain(plain, fast, thetas) -> np.ndarray:
    """The compiled objective ``fast``'s batch and each residual at ``thetas`` equal the plain
    NumPy ``plain``'s (1e-9 of the largest); returns the plain residuals, (len(thetas), m)."""
    ref = np.array([plain.residual(t) for t in thetas])
    scale = np.abs(ref).max()
    np.testing.assert_allclose(fast.residuals(thetas), ref, atol=1e-9 * scale)
    for t, r in zip(thetas, ref, strict=True):
        np.testing.assert_allclose(fast.residual(t), r, atol=1e-9 * scale)
    return ref


def assert_noise_equals_plain(plain, fast, theta, noise) -> None:
    """The compiled noise propagation at ``theta`` equals the plain path's, realisation by
    realisation (``noise``: (K, n_steps, 4), m/s^2)."""
    got = fast.noise_residuals(theta, noise)
    want = np.array([plain.with_accelerations(n, gravity=0.0).residual(theta) for n in noise])
    np.testing.assert_allclose(got, want, atol=1e-9 * np.abs(want).max())
