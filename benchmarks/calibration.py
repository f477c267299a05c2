"""Interval calibration and the fit check: ``python benchmarks/calibration.py [--seeds N] [--case C]``.

Four vehicles on the 30 m and 20 m bridges (vbisi's simulation), white noise of ``F`` times each
channel's RMS (known to the estimator), prior truth × U(0.8, 1.2), the default estimator. Each
(vehicle, bridge, seed) session draws its own noise and prior (seeded by all three, so sessions
are independent). ``--case`` adds a misfit the noise cannot explain:

- ``noise`` (default): none (the model is right): every flag is a false alarm;
- ``bias``: both axle positions 0.36 m ahead of the truth (a GPS bias);
- ``span``: the identification told a span 2 % longer than the simulated one;
- ``resample``: the body channels sampled at 200 Hz and linearly interpolated to the record's
  1 kHz (noise added after, so its level stays right).

``--free-offset`` estimates a common position offset with theta (``[nuisance] offset = "free"``).

Prints per session the f1 error and interval and the verdict, then the share of flagged
sessions (with its count), the share of (parameter, session) pairs and of the f1 values whose
95 % interval holds the truth, and the intervals that miss the truth by more than two widths
(with whether they came with a flag).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from convergence import BRIDGES, VEHICLES, crossing
from vbisi.inverse.identify import Nuisance, identify
from vbisi.inverse.objective import Measurement, Objective
from vbisi.model.bridge import natural_frequencies
from vbisi.model.params import Known

CASES = ("noise", "bias", "span", "resample")


def session(meas: Measurement, vehicle, beam, truth, case: str, noise: float, rng):
    """The measurement and objective of one session with ``case``'s misfit."""
    acc = meas.acc.copy()
    if case == "resample":
        t = meas.t
        for j in (0, 1):
            acc[:, j] = np.interp(t, t[::5], acc[::5, j])
    std = noise * meas.acc.std(axis=0)
    acc = acc + rng.standard_normal(acc.shape) * std
    x = meas.x + 0.36 if case == "bias" else meas.x
    m = Measurement(meas.t, x, acc)
    known = Known.from_truth(vehicle, beam)
    if case == "span":
        known = dataclasses.replace(known, length=known.length * 1.02)
    return Objective(m, known, highpass_hz=2.0, lowpass_per_m=3.0), std


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--noise", type=float, default=0.03)
    parser.add_argument("--bridges", default="30m-3Hz,20m-6Hz")
    parser.add_argument("--case", choices=CASES, default="noise")
    parser.add_argument("--free-offset", action="store_true", help="estimate a position offset")
    args = parser.parse_args()
    hits = total = f1_hits = sessions = flagged = far = far_flagged = 0
    for iv, (vname, vehicle) in enumerate(VEHICLES.items()):
        for ib, bname in enumerate(args.bridges.split(",")):
            beam = BRIDGES[bname]
            meas, truth = crossing(vehicle, beam)
            f1 = natural_frequencies(beam, 1)[0]
            for seed in range(args.seeds):
                rng = np.random.default_rng([seed, iv, ib])
                obj, std = session(meas, vehicle, beam, truth, args.case, args.noise, rng)
                prior = truth * rng.uniform(0.8, 1.2, truth.size)
                prior[0] = min(prior[0], 0.95 * vehicle.wheelbase)
                nu = Nuisance(offset="free") if args.free_offset else None
                r = identify(obj, prior, rng=seed, prior_sigma=0.12, noise_rms=std, nuisance=nu)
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
                fq = r.extra["fit"]
                off = (r.extra.get("nuisance") or {}).get("offset_m")
                offset = "" if off is None else f" offset {off['value']:+.3f} +- {1.96 * off['std']:.3f} m"
                print(
                    f"{vname:<12} {bname:<11} seed {seed}: f1 {ef:+.2%} {band} misfit {fq.ratio:5.2f} "
                    f"p {fq.p_value:.3f} {'flag' if flag else 'ok'} {r.wall_s:.2f} s{offset}",
                    flush=True,
                )
    print(
        f"case {args.case}{' (offset free)' * args.free_offset}, noise {args.noise:.1%}: "
        f"flagged {flagged}/{sessions} = {flagged / sessions:.3f}; "
        f"coverage {hits}/{total} = {hits / total:.3f} of (parameter, session) pairs; f1 "
        f"{f1_hits}/{sessions} = {f1_hits / sessions:.3f}; misses > 2 widths {far} ({far_flagged} flagged)"
    )


if __name__ == "__main__":
    main()
