"""The batch's interval of f1: the Student-t interval of the runs' mean against the runs combined
under their one shared prior (issue 24; :func:`vbisi.app.batch_summary.combined_estimate`).

For each bridge (the stiff truck of :mod:`vbisi.experiments.robustness`), ``--crossings``
crossings made by the independent generator (:mod:`vbisi.synth.independent`: a monolithic
full-FE model, not the identification's) over one road at speeds 7-11 m/s, each with its own
white noise (``robustness.NOISE``); ``--priors`` priors, the truth x U(0.75, 1.25) per parameter
(seeded), each shared by all crossings of its batch. Every crossing is identified alone with the
identification file's defaults (:func:`vbisi.inverse.identify.identify`); then the two intervals
of the batch's f1 are compared with the generator's true f1.

    nice -n 5 python benchmarks/batch_combined.py [--crossings 6] [--priors 4] [--bridges L30.9-18.6Hz ...]

Prints a Markdown table: per batch the prior's f1 error, the t interval (covers? width), the
combined interval (covers? width, prior share, determined) and the runs' own coverage.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vbisi.experiments import robustness as R


def _crossings(bridge: str, n: int, seed: int):
    from vbisi.inverse.objective import Measurement, Objective
    from vbisi.model.params import Known
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import exact_run

    veh, beam = R.VEHICLES["stiff"], R.BRIDGES[bridge]
    rng = np.random.default_rng(seed)
    road = iso8608_profile("A", -40.0, beam.length + 60.0, rng)
    known = Known.from_truth(veh, beam)
    objs, f1 = [], None
    for k, v in enumerate(np.linspace(7.0, 11.0, n)):
        res = simulate_crossing(veh, beam, road, float(v), x_start=-20.0, x_after=12.0)
        f1 = float(res.truth["bridge_frequencies_hz"][0])
        cols = exact_run(
            res, beam.length, lead=8.0, noise_rms=np.array(R.NOISE), rng=np.random.default_rng(seed + k)
        )
        x = np.column_stack([cols["x1"], cols["x2"]])
        acc = np.column_stack([cols[c] for c in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")])
        objs.append(Objective(Measurement(cols["t"], x, acc, source=f"c{k}"), known))
    return veh, beam, known, objs, f1


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--crossings", type=int, default=6)
    p.add_argument("--priors", type=int, default=4)
    p.add_argument("--bridges", nargs="+", default=["L20-6.0Hz", "L30.9-18.6Hz"])
    args = p.parse_args(argv)

    from vbisi.app.batch_summary import combined_estimate
    from vbisi.app.workflows import result_document
    from vbisi.inverse.identify import identify
    from vbisi.inverse.statistics import run_statistics
    from vbisi.model.bridge import natural_frequencies
    from vbisi.model.params import pack, unpack

    cols = ["bridge", "prior", "prior f1 err", "runs covering", "t interval", "covers", "combined", "covers"]
    print("| " + " | ".join([*cols, "prior share", "determined"]) + " |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    tally = {"t": 0, "c": 0, "n": 0}
    t0 = time.perf_counter()
    for b, bridge in enumerate(args.bridges):
        veh, beam, known, objs, f1 = _crossings(bridge, args.crossings, 9_100_000 + 1000 * b)
        truth = pack(veh, beam)
        for q in range(args.priors):
            prior = truth * np.random.default_rng(9_200_000 + 100 * b + q).uniform(0.75, 1.25, truth.size)
            f_prior = natural_frequencies(unpack(prior, known)[1], 1)[0]
            docs = [result_document(identify(o, prior, rng=q)) for o in objs]
            cover = sum(
                d["uncertainty"]["f1_hz"]["ci95"][0] <= f1 <= d["uncertainty"]["f1_hz"]["ci95"][1]
                for d in docs
            )
            s = run_statistics([{"f1_hz": d["uncertainty"]["f1_hz"]["value"]} for d in docs])["f1_hz"]
            c = combined_estimate(docs, prior, known)["derived"]["f1_hz"]
            t_ok = s["ci_low"] <= f1 <= s["ci_high"]
            c_ok = c["ci95"] is not None and c["ci95"][0] <= f1 <= c["ci95"][1]
            tally["t"] += t_ok
            tally["c"] += c_ok
            tally["n"] += 1
            cw = "–" if c["ci95"] is None else f"{c['ci95'][0]:.3f}..{c['ci95'][1]:.3f}"
            print(
                f"| {bridge} (f1 {f1:.3f}) | {q} | {f_prior / f1 - 1:+.1%} | {cover}/{len(docs)} | "
                f"{s['ci_low']:.3f}..{s['ci_high']:.3f} | {'yes' if t_ok else 'NO'} | {cw} | "
                f"{'yes' if c_ok else 'NO'} | {c['prior_share']:.2f} | {c['determined']} |",
                flush=True,
            )
    n = tally["n"]
    wall = time.perf_counter() - t0
    print(f"\nt interval covers {tally['t']}/{n}; combined covers {tally['c']}/{n}; {wall:.0f} s")


if __name__ == "__main__":
    main()
