"""Accuracy and interval coverage of the default estimator at one noise level, many seeds.

``python benchmarks/noise_accuracy.py --level 0.05 --seeds 20`` prints the median |ratio - 1|, the
first frequency's error and the 95 % intervals' coverage (the numbers in docs/identification.md).
"""

from __future__ import annotations

import argparse

import numpy as np

from vbisi.app.workflows import simulate_scenario
from vbisi.experiments.sweep import PRIOR_SIGMA
from vbisi.experiments.validate import paper_scenario
from vbisi.inverse.identify import identify
from vbisi.inverse.objective import Measurement, Objective
from vbisi.model.bridge import natural_frequencies
from vbisi.model.params import Known, pack


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", type=float, default=0.05, help="noise, fraction of each channel's RMS")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--highpass-hz", type=float, default=2.0)
    parser.add_argument("--lowpass-per-m", type=float, default=3.0)
    args = parser.parse_args()
    crossing = simulate_scenario(paper_scenario(False))
    sc, res = crossing.scenario, crossing.result
    truth = pack(sc.vehicle, sc.beam)
    known = Known.from_truth(sc.vehicle, sc.beam)
    f1_true = natural_frequencies(sc.beam, 1)[0]
    inside, f1_inside, med, f1_err = [], [], [], []
    for seed in range(args.seeds):
        rng = np.random.default_rng(100 + seed)
        acc = res.zdd + rng.standard_normal(res.zdd.shape) * args.level * res.zdd.std(axis=0)
        prior = truth * rng.uniform(0.8, 1.2, truth.size)
        obj = Objective(Measurement(res.t, res.x_axles, acc), known, highpass_hz=args.highpass_hz,
                        lowpass_per_m=args.lowpass_per_m)  # fmt: skip
        r = identify(obj, prior, rng=rng, prior_sigma=PRIOR_SIGMA, noise_rms="auto")
        for name, t in zip(r.names, truth, strict=True):
            lo, hi = r.uncertainty["parameters"][name]["ci95"]
            inside.append(lo <= t <= hi)
        lo, hi = r.uncertainty["f1_hz"]["ci95"]
        f1_inside.append(lo <= f1_true <= hi)
        med.append(np.median(np.abs(r.x / truth - 1)))
        f1_err.append(abs(r.frequencies_hz[0] / f1_true - 1))
    f1_err = np.array(f1_err)
    print(f"noise {100 * args.level:g} % of channel RMS, {args.seeds} seeds (prior at truth x U(0.8, 1.2)):")
    print(f"  median |ratio - 1|: {np.median(med):.3f}")
    print(f"  |f1 error|: median {100 * np.median(f1_err):.2f} %, worst {100 * f1_err.max():.2f} %, "
          f"within 2 % in {int(np.sum(f1_err < 0.02))} of {args.seeds}")  # fmt: skip
    print(f"  95 % interval coverage: parameters {np.mean(inside):.3f}, f1 {np.mean(f1_inside):.2f}")


if __name__ == "__main__":
    main()
