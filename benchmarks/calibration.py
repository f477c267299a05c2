"""Interval calibration on noisy crossings: ``python benchmarks/calibration.py [--seeds N] [--noise F]``.

Four vehicles on the 30 m and 20 m bridges (vbisi's simulation), white noise of ``F`` times each
channel's RMS (known to the estimator), prior truth × U(0.8, 1.2), the default estimator. Prints
the share of (parameter, session) pairs and of the f1 values whose 95 % interval holds the
truth, the fit-quality flags, and every interval that misses the truth by more than two widths
(with whether it came with a flag).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from convergence import BRIDGES, VEHICLES, crossing, objective_for
from vbisi.bridge import natural_frequencies
from vbisi.identify import identify


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--noise", type=float, default=0.03)
    parser.add_argument("--bridges", default="30m-3Hz,20m-6Hz")
    args = parser.parse_args()
    hits = total = f1_hits = sessions = flagged = far = far_flagged = 0
    for vname, vehicle in VEHICLES.items():
        for bname in args.bridges.split(","):
            beam = BRIDGES[bname]
            meas, truth = crossing(vehicle, beam)
            f1 = natural_frequencies(beam, 1)[0]
            for seed in range(args.seeds):
                rng = np.random.default_rng(seed)
                std = args.noise * meas.acc.std(axis=0)
                m = dataclasses.replace(meas, acc=meas.acc + rng.standard_normal(meas.acc.shape) * std)
                prior = truth * rng.uniform(0.8, 1.2, truth.size)
                prior[0] = min(prior[0], 0.95 * vehicle.wheelbase)
                obj = objective_for(m, vehicle, beam)
                r = identify(obj, prior, rng=seed, prior_sigma=0.12, noise_rms=std)
                u = r.uncertainty
                flag = r.extra["fit_quality"] != "consistent"
                flagged += flag
                sessions += 1
                for i, name in enumerate(r.names):
                    lo, hi = u["parameters"][name]["ci95"]
                    total += 1
                    hits += lo <= truth[i] <= hi
                    width = np.log(hi / lo)
                    miss = max(np.log(lo / truth[i]), np.log(truth[i] / hi), 0.0)
                    if miss > 2 * width:
                        far += 1
                        far_flagged += flag
                lo, hi = u["f1_hz"]["ci95"]
                f1_hits += lo <= f1 <= hi
                ef = r.frequencies_hz[0] / f1 - 1
                band = f"[{lo / f1 - 1:+.2%}, {hi / f1 - 1:+.2%}]"
                print(
                    f"{vname:<12} {bname:<11} seed {seed}: f1 {ef:+.2%} {band} fit {'flag' if flag else 'ok'}"
                )
    print(
        f"noise {args.noise:.0%}: coverage {hits}/{total} = {hits / total:.3f} of (parameter, session) "
        f"pairs; f1 {f1_hits}/{sessions}; flagged {flagged}/{sessions}; misses > 2 widths {far} "
        f"({far_flagged} flagged)"
    )


if __name__ == "__main__":
    main()
