"""The converged VBI-2D reference on the class A road and the simulator against it (issue 27).

Reads VBI-2D's runs of ``tests/data/vbi2d_runs`` (made by ``tyre30_road.m`` beside this file:
the tyre-damped truck on the 30 m beam, class A road, 20, 40 and 80 solver steps per 1 ms step),
puts each run's sampled road rate on the exact one, Richardson-extrapolates them
(``tests/test_vbi2d_road.py`` does the same and holds the functions), and prints Markdown
tables: the observed orders as VBI-2D wrote the runs and on the exact rate, the successive
runs' differences, the extrapolation's error estimate, the simulator at 1 ms (``road_rate``
``exact``, ``backward``) against the reference, and the independent generator
(:mod:`vbisi.synth.independent`, monolithic FE, HHT-alpha, exact rate) at ``--substeps``
internal steps per 1 ms step against the reference and against the simulator.

Run: ``PYTHONPATH=src python benchmarks/vbi2d/road_reference.py [--substeps 40 160 640]``.
To remake the runs: ``tyre30_road.m`` (how, in its header and the data folder's README).
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
import test_vbi2d_road as ref_road


def _row(label: str, err: dict[str, float]) -> str:
    return f"| {label} | " + " | ".join(f"{err[k]:.2e}" for k in ref_road.CHANNELS) + " |"


def _header(first: str) -> str:
    names = [k.replace("_m_s2", "").replace("_m", "").replace("_N", "") for k in ref_road.CHANNELS]
    return f"| {first} | " + " | ".join(names) + " |\n|" + " --- |" * (len(names) + 1)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--substeps", type=int, nargs="*", default=[40, 160, 640])
    args = ap.parse_args(argv)
    c0, w0 = time.process_time(), time.perf_counter()
    profile = ref_road.road()
    raw = {n: ref_road.load_run(name) for n, name in ref_road.RUNS.items()}
    exact = {n: ref_road.on_exact_rate(run, profile, n) for n, run in raw.items()}
    print("Observed order (log2 of successive RMS differences)\n")
    print(_header("runs"))
    ns = sorted(exact)
    for triple in (ns[i : i + 3] for i in range(len(ns) - 2)):
        tag = "-".join(f"{n}k" for n in triple)
        print(_row(f"{tag} as VBI-2D wrote them", ref_road.observed_orders({n: raw[n] for n in triple})))
        print(_row(f"{tag} on the exact rate", ref_road.observed_orders({n: exact[n] for n in triple})))
    print("\nSuccessive runs (max diff / peak, RMS diff / RMS; the second's measure)\n")
    print(_header("runs"))
    every = np.ones(raw[ns[0]]["t_s"].size, dtype=bool)
    for a, b in itertools.pairwise(ns):
        print(_row(f"{a} vs {b}, raw", ref_road.measure(raw[a], raw[b], every)))
        print(_row(f"{a} vs {b}, exact rate", ref_road.measure(exact[a], exact[b], every)))
    ref, estimate = ref_road.converged(profile)
    keep = ref_road.compared(ref, profile)
    left = keep.size - keep.sum()
    print(f"\nAgainst the converged reference ({left} samples left out: the start, axles on knots)\n")
    print(_header("run"))
    print(_row("extrapolation estimate", estimate))
    for n in ns:
        print(_row(f"VBI-2D {n} steps/ms, raw", ref_road.measure(raw[n], ref, keep)))
    for rate in ("exact", "backward"):
        c1 = time.process_time()
        sim = ref_road.simulator(ref, profile, rate)
        label = f"vbisi 1 ms {rate} ({time.process_time() - c1:.2f} s CPU)"
        print(_row(label, ref_road.measure(sim, ref, keep)))
    sim = ref_road.simulator(ref, profile)
    for s in args.substeps:
        c1 = time.process_time()
        ind = ref_road.independent(ref, profile, s)
        cpu = time.process_time() - c1
        print(_row(f"independent {s} substeps ({cpu:.1f} s CPU)", ref_road.measure(ind, ref, keep)))
        print(_row(f"vbisi 1 ms exact vs independent {s}", ref_road.measure(sim, ind, keep)))
    print(
        f"\nCPU {time.process_time() - c0:.1f} s, wall {time.perf_counter() - w0:.1f} s, "
        f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())}"
    )


if __name__ == "__main__":
    main()
