"""Identification on elastic bearings: the deck's ends as a step under the tyre (issue 27).

A 30 m span (7 elements, the paper's EI, rhoA and Rayleigh damping) on two equal end bearings
``k`` (or rigid supports), crossed at 10 m/s by the paper's truck on an ISO 8608 class A road
(the fixture of tests/test_supports.py), simulated by the independent generator
(:mod:`vbisi.synth.independent`, HHT-alpha at ``substeps`` internal steps per 1 ms sample) and
cut as ``preprocess`` cuts it, exact accelerations. For each bearing stiffness and generator
step the table gives the objective's floor ``J(truth)`` and the identification from a prior
within +-15 % (plain least squares, as the test) -- **before** (the objective as it was: the
joint's step sampled at 1 ms, the bridge's load ramped in from the sample before) and
**after** (the step's crossing time modelled: the axle's acceleration jump integrated at it,
the bridge's load switched at it; docs/method.md "Supports").

The generator switches a wheel's contact at its own internal steps (0.25 ms at the default 4),
so its data carry a timing error of the joint's step of up to half an internal step: the floor
"after" falls with the generator's step, while "before" stays at the 1 ms sampling's.
``--sampling`` also evaluates the objective on the generator's 0.25 ms samples (its step a
quarter of the first ``--substeps``'), on the same road grid: the floor "before" falls ~16x
(a sampling effect).

``--simulator vbisi`` takes the data from vbisi's own simulator instead (the same truck, bridge,
road and cut, 1 ms, :func:`vbisi.model.simulation.simulate`; ``--substeps`` is then ignored):
it places each wheel's step at the joint at its crossing time (:mod:`vbisi.model.steps`); run
it with another checkout's ``src`` first on ``PYTHONPATH`` to see a simulator that did not.

Run: ``PYTHONPATH=src python benchmarks/bench_bearings.py [--stiffness rigid 1e10 1e9 1e8]
[--substeps 4 16 64] [--sampling] [--no-identify] [--simulator independent|vbisi]``. Prints a
Markdown table (with each row's wall and CPU time).
"""

from __future__ import annotations

import argparse
import copy
import math
import time

import numpy as np

from vbisi.inverse.identify import identify
from vbisi.inverse.objective import Measurement, Objective
from vbisi.model.bridge import natural_frequencies
from vbisi.model.params import PAPER_VEHICLE, Beam, Known, pack
from vbisi.model.road import iso8608_profile
from vbisi.model.simulation import constant_speed_path, simulate
from vbisi.model.vehicle import half_car
from vbisi.synth.independent import simulate_crossing

EI, RHOA, ALPHA, BETA = 5.5e10, 1.8e4, 0.7024, 0.0052
LENGTH, ELEMENTS, SPEED, LEAD = 30.0, 7, 10.0, 10.0


def crossing(
    stiffness: float, substeps: int, dt: float = 1e-3, simulator: str = "independent"
) -> tuple[Beam, Measurement]:
    """The fixture's bridge on bearings ``stiffness`` (N/m; inf: rigid) and its exact run, from
    the independent generator (at ``substeps`` internal steps a sample) or vbisi's simulator."""
    springs = None if math.isinf(stiffness) else [stiffness, stiffness]
    beam = Beam(LENGTH, ELEMENTS, EI, RHOA, ALPHA, BETA, support_stiffness=springs)
    road = iso8608_profile("A", -60.0, 120.0, np.random.default_rng(3))
    if simulator == "vbisi":
        path = constant_speed_path(SPEED, dt, -25.0, LENGTH + 15.0, PAPER_VEHICLE.wheelbase)
        res = simulate(half_car(PAPER_VEHICLE), beam, road, path)
        t, x, acc = res.t, res.x_axles, res.zdd
    else:
        res = simulate_crossing(
            PAPER_VEHICLE, beam, road, SPEED, x_start=-25.0, x_after=15.0, dt=dt, substeps=substeps
        )
        t, x, acc = res.t, res.x_axles, res.zdd
    keep = np.flatnonzero((x[:, 0] >= -LEAD) & (x[:, 1] <= LENGTH + LEAD))
    return beam, Measurement(t[keep] - t[keep[0]], x[keep], acc[keep])


def as_before(objective: Objective) -> Objective:
    """The objective without the joints' modelling: the step sampled as it was before it."""
    old = copy.copy(objective)
    old._ends, old._crossings = (), ()
    old._fast = old._base_fast = None
    old._prepare_data(old.measurement.acc)
    return old


def fit(objective: Objective, beam: Beam) -> tuple[float, float, float]:
    """f1 error, median and largest parameter error (all %) from the fixture's prior."""
    truth = pack(PAPER_VEHICLE, beam)
    prior = truth * np.random.default_rng(7).uniform(0.85, 1.15, truth.size)
    r = identify(objective, prior, rng=0, prior_sigma=None, noise_rms=None)
    err = np.abs(r.x / truth - 1)
    f1 = natural_frequencies(beam, 1)[0]
    return 100 * (r.frequencies_hz[0] / f1 - 1), 100 * float(np.median(err)), 100 * float(err.max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stiffness", nargs="+", default=["rigid", "1e10", "1e9", "1e8"])
    ap.add_argument("--substeps", nargs="+", type=int, default=[4, 16, 64])
    ap.add_argument("--sampling", action="store_true", help="also the objective on 0.25 ms samples")
    ap.add_argument("--no-identify", action="store_true")
    ap.add_argument(
        "--simulator",
        choices=("independent", "vbisi"),
        default="independent",
        help="the data's source: the independent generator or vbisi's simulator (1 ms)",
    )
    args = ap.parse_args()
    vbisi_data = args.simulator == "vbisi"
    ident = not args.no_identify
    head = "| bearings N/m | generator step | J(truth) before | J(truth) after |"
    if ident:
        head += " f1 % before | median % before | f1 % after | median % after | max % after |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for text in args.stiffness:
        k = math.inf if text == "rigid" else float(text)
        for sub in [1] if vbisi_data else args.substeps:
            t0, c0 = time.perf_counter(), time.process_time()
            beam, meas = crossing(k, sub, simulator=args.simulator)
            known = Known.from_truth(PAPER_VEHICLE, beam)
            truth = pack(PAPER_VEHICLE, beam)
            new = Objective(meas, known)
            old = as_before(new)
            step = "vbisi, 1 ms" if vbisi_data else f"{1.0 / sub:.4g} ms"
            row = f"| {text} | {step} | {old(truth):.2e} | {new(truth):.2e} |"
            if ident:
                fb, mb, _ = fit(old, beam)
                fa, ma, xa = fit(new, beam)
                row += f" {fb:+.3f} | {mb:.2f} | {fa:+.3f} | {ma:.2f} | {xa:.1f} |"
            print(
                row + f"  ({time.perf_counter() - t0:.0f} s, {time.process_time() - c0:.0f} CPU s)",
                flush=True,
            )
            if args.sampling and not vbisi_data and sub == args.substeps[0]:
                g = new.grid
                spec = (float(g[0]), float(g[-1]), float(g[1] - g[0]))
                _, fine = crossing(k, sub, dt=2.5e-4)
                new4 = Objective(fine, known, grid_spec=spec)
                print(f"| {text} | 0.25 ms samples, {0.25 / sub:.4g} ms step | "
                      f"{as_before(new4)(truth):.2e} | {new4(truth):.2e} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
