"""Benchmark of batches (:mod:`vbisi.app.batch`) and of the joint estimate (:mod:`vbisi.inverse.joint`).

Run ``python benchmarks/bench_batch.py`` (``--runs M``, ``--max-n N``, ``--repeats R``,
``--noise F``, ``--skip-throughput``, ``--skip-joint``).

1. Throughput: ``M`` simulated crossings of the paper's case (default 8) identified by
   :func:`vbisi.app.batch.run_batch` on a local cluster of 1 and of 2 worker processes, with the
   identification file's defaults and the prior 10 % above the truth. Printed: crossings per
   minute over the whole batch (cluster start included) and without the cluster's start
   (measured separately, an empty cluster started and closed), the mean wall and CPU time
   of a task, the share of the workers' cores the tasks got, and the 2 : 1 ratio. Target
   (issue): ratio >= 1.7 on 2 cores. A serial in-process loop over the same runs is the
   reference for the per-crossing time.
2. Joint estimate vs number of crossings: for N = 1, 4, 16, 64 (up to ``--max-n``) crossings
   with independent white noise of ``--noise`` (default 5 %) of each channel's RMS, the joint
   MAP estimate (:func:`vbisi.inverse.identify.identify` of a joint objective, shared vehicle,
   the prior +- 12 % of the identification defaults) and its errors |rhoA / true - 1|,
   |mean_j EI_j / true - 1| and |f1 / true - 1|, the median over ``--repeats`` disjoint sets of
   crossings; beside it the median single-run error over the first crossings (``vbisi identify`` on each).

Timings depend on the machine's load: the script prints the load average before each part.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

from vbisi.app.batch import default_workers, local_cluster, run_batch
from vbisi.app.workflows import identify_runs, make_objective, simulate_scenario, write_crossing
from vbisi.inverse.identify import identify
from vbisi.inverse.joint import JointObjective
from vbisi.inverse.objective import Measurement
from vbisi.io.config import parse_identification
from vbisi.io.presets import preset_scenario
from vbisi.io.templates import identification_template
from vbisi.model.bridge import natural_frequencies
from vbisi.model.params import pack

PRIOR_FACTOR = 1.1
TARGET_RATIO = 1.7


def _case():
    scenario = preset_scenario("paper")
    text = identification_template(scenario.vehicle, scenario.beam, prior_factor=PRIOR_FACTOR)
    clean = simulate_scenario(scenario)
    rms = np.sqrt(np.mean(clean.result.zdd**2, axis=0))
    return scenario, text, rms


def _crossing(scenario, rms, fraction, seed):
    run = dataclasses.replace(scenario.run, noise_rms=tuple(fraction * rms), noise_seed=seed)
    return simulate_scenario(dataclasses.replace(scenario, run=run))


def _load() -> str:
    try:
        a, b, c = os.getloadavg()
        return f"load average {a:.2f} {b:.2f} {c:.2f}"
    except OSError:  # pragma: no cover
        return "load average unknown"


def _cluster_start_s(n_workers: int) -> float:
    from dask.distributed import Client

    t0 = time.perf_counter()
    with local_cluster(n_workers) as cluster, Client(cluster) as client:
        client.submit(sum, [1, 2]).result()
        client.run(lambda: __import__("vbisi.app.workflows"))
        return time.perf_counter() - t0


def throughput(n_runs: int, fraction: float) -> None:
    """Crossings per minute on 1 and 2 workers."""
    print(f"\n== throughput: {n_runs} crossings, {fraction:.0%} noise ({_load()}) ==")
    scenario, text, rms = _case()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        paths = []
        for i in range(n_runs):
            folder = root / f"c{i}"
            folder.mkdir()
            write_crossing(folder, _crossing(scenario, rms, fraction, 100 + i))
            path = root / f"crossing{i:03d}.csv"
            (folder / "run.csv").rename(path)
            paths.append(path)
        config_path = root / "id.toml"
        config_path.write_text(text)
        config = parse_identification(tomllib.loads(text))
        from vbisi.app.workflows import read_measurement

        t0, c0 = time.perf_counter(), time.thread_time()
        for p in paths:
            identify_runs(read_measurement(p), config)
        serial, serial_cpu = time.perf_counter() - t0, time.thread_time() - c0
        print(f"serial in-process: {serial / n_runs:.2f} s per crossing ({serial_cpu / n_runs:.2f} CPU s)")
        rows = {}
        for workers in (1, 2):
            start = _cluster_start_s(workers)
            t0 = time.perf_counter()
            summary = run_batch(paths, config_path, root / f"out{workers}", n_workers=workers)
            wall = time.perf_counter() - t0
            failed = summary.count("failed")
            task_wall = sum(r.wall_s for r in summary.runs if r.has_estimate)
            task_cpu = sum(r.cpu_s for r in summary.runs if r.has_estimate)
            rows[workers] = (wall, start, failed, task_wall / n_runs, task_cpu / n_runs)
        print(
            f"{'workers':>7} {'wall s':>8} {'start s':>8} {'per min':>8} {'per min*':>9} "
            f"{'task s':>7} {'task CPU s':>10} {'core use':>8} failed"
        )
        for w, (wall, start, failed, tw, tc) in rows.items():
            use = n_runs * tc / (max(wall - start, 1e-9) * w)
            print(
                f"{w:>7} {wall:8.1f} {start:8.1f} {60 * n_runs / wall:8.1f} "
                f"{60 * n_runs / max(wall - start, 1e-9):9.1f} {tw:7.2f} {tc:10.2f} {use:8.0%} "
                f"{failed:>6}"
            )
        r_all = rows[1][0] / rows[2][0]
        r_net = (rows[1][0] - rows[1][1]) / max(rows[2][0] - rows[2][1], 1e-9)
        print(
            "(* without the cluster's start; task s / task CPU s: mean wall / CPU time per task; "
            "core use: task CPU time / (workers x wall without start), below 100 % when the "
            "workers did not get their cores, e.g. on a shared machine)"
        )
        print(
            f"ratio 2 : 1 workers: {r_all:.2f} (whole batch), {r_net:.2f} (without start); "
            f"target >= {TARGET_RATIO} on {default_workers()} cores available"
        )


def joint_table(max_n: int, repeats: int, fraction: float) -> None:
    """Errors of the joint estimate for N = 1, 4, 16, 64 crossings."""
    print(f"\n== joint estimate vs N, {fraction:.0%} noise, prior +10 % ({_load()}) ==")
    scenario, text, rms = _case()
    config = parse_identification(tomllib.loads(text))
    m = config.method
    truth = pack(scenario.vehicle, scenario.beam)
    f1_true = natural_frequencies(scenario.beam, 1)[0]
    sizes = [n for n in (1, 4, 16, 64) if n <= max_n]
    need = max(sizes) * repeats
    objectives = []
    for i in range(need):
        c = _crossing(scenario, rms, fraction, 1000 + i)
        meas = Measurement(c.result.t, c.result.x_axles, c.acc, source=f"seed{1000 + i}")
        objectives.append(make_objective(meas, config))

    def errors(x, f1):
        ei = np.mean(x[12:] / truth[12:])
        return abs(x[9] / truth[9] - 1), abs(ei - 1), abs(f1 / f1_true - 1)

    n_single = min(16, need)
    singles = []
    for o in objectives[:n_single]:
        meas = o.measurement
        r = identify_runs(meas, config)
        singles.append(errors(r.x, r.frequencies_hz[0]))
    med = np.median(singles, axis=0)
    print(
        f"median single-run error over {n_single} crossings: rhoA {med[0]:.4f}, "
        f"EI {med[1]:.4f}, f1 {med[2]:.4f}"
    )
    print(f"{'N':>4} {'rhoA err':>9} {'EI err':>9} {'f1 err':>9} {'evals':>6} {'wall s':>7}")
    for n in sizes:
        errs, evals, walls = [], [], []
        for rep in range(repeats):
            joint = JointObjective(objectives[rep * n : (rep + 1) * n])
            res = identify(
                joint,
                config.prior,
                start_spread=m["start_spread"],
                rng=np.random.default_rng(m["seed"]),
                max_evaluations=m["max_evaluations"],
                prior_sigma=m["prior_sigma"],
                noise_rms=m["noise_rms"],
                uncertainty=False,
            )
            errs.append(errors(res.x, res.frequencies_hz[0]))
            evals.append(res.nfev)
            walls.append(res.wall_s)
        e = np.median(errs, axis=0)
        print(
            f"{n:>4} {e[0]:9.4f} {e[1]:9.4f} {e[2]:9.4f} {int(np.median(evals)):>6} {np.median(walls):7.1f}",
            flush=True,
        )


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8, help="crossings for the throughput part")
    ap.add_argument("--max-n", type=int, default=64, help="largest N of the joint table")
    ap.add_argument("--repeats", type=int, default=2, help="disjoint crossing sets per N")
    ap.add_argument("--noise", type=float, default=0.05, help="noise, fraction of channel RMS")
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--skip-joint", action="store_true")
    args = ap.parse_args(argv)
    if not args.skip_throughput:
        throughput(args.runs, args.noise)
    if not args.skip_joint:
        joint_table(args.max_n, args.repeats, args.noise)
    return 0


if __name__ == "__main__":  # the guard matters: Dask's worker processes are spawned
    sys.exit(main())
