"""Optimizers on the noise-free paper case: ``python benchmarks/compare_optimizers.py [--seeds N]``.

Prints, per optimizer and budget, the evaluations used and the largest and median
|identified/true - 1| for starts at truth x U(0.8, 1.2) (the table in docs/identification.md).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vbisi.app.workflows import simulate_scenario
from vbisi.experiments.validate import paper_scenario
from vbisi.inverse.identify import identify
from vbisi.inverse.objective import Measurement, Objective
from vbisi.model.params import Known, pack


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2)
    args = parser.parse_args()
    crossing = simulate_scenario(paper_scenario(False))
    sc, res = crossing.scenario, crossing.result
    truth = pack(sc.vehicle, sc.beam)
    objective = Objective(
        Measurement(res.t, res.x_axles, crossing.acc), Known.from_truth(sc.vehicle, sc.beam),
        highpass_hz=0.1, lowpass_per_m=None,
    )  # fmt: skip
    print(
        f"{'optimizer':<24} {'budget':>7} {'seed':>4} {'evals':>6} {'max err':>9} {'median':>9} {'wall s':>7}"
    )
    for optimizer, budget in (("least-squares", 20000), ("nelder-mead", 1000), ("nelder-mead", 20000),
                              ("differential-evolution", 20000), ("multistart", 4000)):  # fmt: skip
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            r = identify(objective, truth, optimizer=optimizer, rng=seed, max_evaluations=budget,
                         prior_sigma=None, noise_rms=None, uncertainty=False, starts=2)  # fmt: skip
            e = np.abs(r.x / truth - 1)
            print(f"{optimizer:<24} {budget:>7} {seed:>4} {r.nfev:>6} {e.max():>9.2e} {np.median(e):>9.2e} "
                  f"{time.perf_counter() - t0:>7.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
