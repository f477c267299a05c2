"""The cost of a registered shared-road campaign against its number of crossings (issue 25, scale).

Synthetic crossings (timing, not accuracy): vbisi's own simulator (:func:`vbisi.model.simulation.simulate`)
on the paper preset's 7-element bridge and truck, all over the preset's one road, each at its own
constant speed (uniform 7-10 m/s, seeded), white acceleration noise of 0.002 m/s^2 on every
channel, and positions shifted by a GPS bias ``|b| ~ U(0.2, 0.6) m`` with a random sign. The prior
is the truth x U(0.9, 1.1) (seeded), every crossing's offset free under N(0, 0.5^2): the joint fit
``[joint] road = "shared"`` (registration, then one road under every crossing with the offsets
in the fit: :func:`vbisi.inverse.identify.identify` of a ``JointObjective(road="shared")``) with
the noise weighting at the known levels and the default ``[method]``.

Each N runs in a fresh process (so that its peak RSS is its own; the kernels come from numba's
cache), with every thread pool at one thread (the machine's two cores are shared with other jobs:
the per-crossing work is serial here). Per N it prints the wall and CPU seconds of the whole
fit, per crossing, the evaluations, the process's peak RSS (the crossings' data included; not
traced: tracing every allocation slows the fit), the offsets' relative RMS error against the
truth, and at the end the exponent ``b`` of ``cost ~ N^b`` (least squares on log-log, CPU and
wall): ``b <= 1`` is "no worse than linear".

From :data:`vbisi.inverse.joint.STRUCTURED_RUNS` (8) crossings the fit's least squares takes the
Jacobian by blocks and scipy's TRF steps from ``J'J`` and ``J'f``
(:func:`vbisi.inverse._optimizers.trf_blocks`): no dense (N m, 19 + N) Jacobian, no SVD of it.
The evaluations (``nfev``) count each Jacobian as ``19 + N + 1`` of them, as the dense path does.

    nice -n 5 python benchmarks/joint_scale.py --n 12 25 50 100
    nice -n 5 python benchmarks/joint_scale.py --n 12 --scheduler local:2   # blocks on 2 workers

``--scheduler ADDRESS`` (or ``local:K``, a local cluster of K single-threaded worker processes,
as ``vbisi batch`` starts one) computes each Jacobian's per-crossing blocks on the cluster's
workers (:attr:`vbisi.inverse.joint.JointObjective.executor`, :class:`vbisi.app.cluster.RunMap`;
the crossings' work scattered once per fit); the rest of the fit stays in the process, whose CPU
is ``cpu_s``; ``workers_cpu_total_s`` is the workers' CPU clocks at the end (their start and
warm-up included).

State the load (``uptime``) beside the numbers: on a shared machine wall time follows it.

Measured 2026-12-24 on the 2-core shared machine, one thread, load average 3.6-5.4 (other
sessions' jobs; under a load of 9-13 the same fits took up to 2x the CPU seconds), "before" the
dense Jacobian and its SVD (the TRF's exact solver), "after" the blocks (N >= 8):

    | N   | CPU s before | after | wall s after | nfev before | after | RSS MB before | after |
    |-----|--------------|-------|--------------|-------------|-------|---------------|-------|
    | 12  | 41.0         | 31.6  | 79.7         | 2542        | 2479  | 688           | 538   |
    | 25  | 149          | 47.2  | 85.7         | 5200        | 3957  | 1261          | 921   |
    | 50  | 574 (load 7) | 154   | 273          | 6840        | 7543  | 3063          | 1766  |
    | 100 | (not run)    | 300   | 318          | -           | 14500 | -             | 4061  |

b (CPU) 1.76 before (N = 12, 25; 1.94 over 12-50 under load 7-9), 1.12 after over 12-100:
each Jacobian costs the same per crossing (33-43 ms) at every N, but the TRF takes more
iterations as the offsets grow in number (77, 88, 108, 121 Jacobians' worth of evaluations for
the four starts of ``"robust"``), and the intervals (the Laplace step) still stack one dense
column per offset (O(N^2 m) memory: most of the 4 GB at N = 100). The target of 3 min for 100
crossings is not met (300 s CPU).

Measured 2026-12-25 00:08 UTC on the same shared machine, one thread, load average 7.2-9.0
(8-11 other jobs on the two cores), commit d66f8e9 (branch h-S): above
:data:`vbisi.inverse.joint.START_SUBSET_ABOVE` (16) crossings the ``"robust"`` starts run on 12
of them (:meth:`vbisi.inverse.joint.JointProblem.start_subset`,
:func:`vbisi.inverse._optimizers.robust_by_subset`), then one full run from the subset's best;
a moved crossing's axle shapes in one call (and a run's road columns filtered in one call, since
reverted, f92bc1f: a few % of a Jacobian):

    | N   | CPU s | wall s (load) | CPU s per crossing | nfev  | RSS MB |
    |-----|-------|---------------|--------------------|-------|--------|
    | 12  | 41.1  | 211 (8.5)     | 3.42               | 2937  | 753    |
    | 25  | 58.8  | 272 (9.0)     | 2.35               | 3868  | 940    |
    | 50  | 83.2  | 326 (8.0)     | 1.66               | 5213  | 1550   |
    | 100 | 130   | 309 (7.2)     | 1.30               | 4976  | 2835   |

b (CPU) 0.54 over 12-100: the starts' cost is now that of 12 crossings at every N; the one full
run from the subset's best, the common-offset profile and the intervals grow with N. The serial
merged tree before (cc92b76) took 362 s CPU at N = 100 (load 1), 80.6 s at N = 25 (load 0.9).
On f92bc1f (the filter change reverted; later commits are docstrings; 00:19 UTC, load 5.4-7.3)
``--n 100``: 128 s CPU, 274 s wall, 5076 evaluations, 3021 MB. 100 crossings in 3 min: met in
CPU seconds (128-130 s on one thread), not in wall time under a load of 5-7 (274-309 s); to be
re-measured on a quiet machine. main (0321c12) on the same machine right after (00:30-00:40 UTC,
load 4.8-6.6) ``--n 100``: 403 s CPU, 567 s wall, 16191 evaluations, 2837 MB (the same offsets'
error, 1.11e-5 m). (The nfev count the subset's evaluations, each of a
12-crossing problem.)

Re-measured on a quiet machine, 2026-12-25 00:56-01:00 UTC, load average 1.0-1.5 (nothing else
running), the merged tree (73d111c), ``python benchmarks/joint_scale.py --n 12 25 50 100``:

    | N   | CPU s | wall s | CPU s per crossing | nfev  | RSS MB | load |
    |-----|-------|--------|--------------------|-------|--------|------|
    | 12  | 24.6  | 24.6   | 2.05               | 2971  | 535    | 1.35 |
    | 25  | 43.8  | 43.8   | 1.75               | 4231  | 911    | 1.17 |
    | 50  | 77.3  | 77.4   | 1.55               | 5571  | 1560   | 1.04 |
    | 100 | 117   | 117    | 1.17               | 5076  | 2836   | 1.03 |

b = 0.74 (CPU and wall) over 12-100. **100 crossings in 117 s on one of the two cores: the
target (<= 3 min, no worse than linear) is met.** ``--n 20 --scheduler local:2`` (the subset
path with the per-crossing work on two Dask workers): 58.8 s wall, 24.9 s CPU in the fit
process + 60 s in the workers, the same offsets' error class (1.4e-5 m).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np

ONE_THREAD = {
    "NUMBA_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}


@contextlib.contextmanager
def _env(values: dict):
    """``os.environ`` with ``values`` set (restored after)."""
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def campaign(n: int, seed: int = 0):
    """``n`` crossings of the paper's bridge over one road: objectives, truth, true offsets."""
    import dataclasses
    import tomllib

    import vbisi.cli.commands
    from vbisi.app.workflows import build_road, make_objective
    from vbisi.inverse.objective import Measurement
    from vbisi.io.config import parse_identification, parse_scenario
    from vbisi.io.templates import identification_template
    from vbisi.model.params import Known, pack
    from vbisi.model.simulation import add_noise, constant_speed_path, simulate
    from vbisi.model.vehicle import half_car

    scenario = parse_scenario(tomllib.loads(vbisi.cli.commands._preset_text("paper")), "preset:paper")
    config = parse_identification(tomllib.loads(identification_template(scenario.vehicle, scenario.beam)))
    config = dataclasses.replace(config, known=Known.from_truth(scenario.vehicle, scenario.beam))
    road = build_road(scenario.road, -20.0, 50.0)
    rng = np.random.default_rng(seed)
    bias = rng.choice([-1.0, 1.0], n) * rng.uniform(0.2, 0.6, n)
    speeds = rng.uniform(7.0, 10.0, n)
    objs = []
    for k in range(n):
        path = constant_speed_path(float(speeds[k]), scenario.run.dt, -8.0, 38.0, scenario.vehicle.wheelbase)
        res = simulate(half_car(scenario.vehicle), scenario.beam, road, path)
        acc = add_noise(res.zdd, np.full(4, 0.002), np.random.default_rng(1000 + k))
        m = Measurement(res.t, res.x_axles + bias[k], acc, source=f"c{k}")
        objs.append(make_objective(m, config))
    return objs, pack(scenario.vehicle, scenario.beam), -bias


def _warm(obj, truth) -> None:
    """The compiled kernels loaded (and compiled on a first run) in this process."""
    from vbisi.inverse.joint import road_rows

    obj.residual(truth)
    road_rows(obj, truth[None, :])


def one(n: int, road: str, scheduler: str | None = None) -> dict:
    """One joint fit of ``n`` crossings in this process; its costs."""
    from vbisi.inverse.identify import identify
    from vbisi.inverse.joint import JointObjective
    from vbisi.inverse.nuisance import Nuisance

    objs, truth, offsets = campaign(n)
    prior = truth * np.random.default_rng(5).uniform(0.9, 1.1, truth.size)
    for o in objs:  # the compiled kernels loaded (and compiled on a first run) before timing
        o.residual(truth)
    _warm(objs[0], truth)
    joint = JointObjective(objs, road=road)
    client = None
    if scheduler is not None:  # the per-crossing Jacobian blocks on the cluster's workers
        from dask.distributed import Client

        from vbisi.app.cluster import RunMap

        client = Client(scheduler)
        client.run(_warm, objs[0], truth)
        joint.executor = RunMap(client)
    t0, c0 = time.perf_counter(), time.process_time()
    res = identify(
        joint,
        prior,
        rng=0,
        noise_rms=np.full(4, 0.002),
        nuisance=Nuisance(offset="free", offset_sigma=0.5),
    )
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    workers_cpu = 0.0
    if client is not None:  # the workers' CPU during the fit (their processes' own clocks)
        workers_cpu = float(sum(client.run(time.process_time).values()))
        client.close()
    est = np.array([res.extra["nuisance"][f"offset_m[{i}]"]["value"] for i in range(n)])
    rel = (est - est.mean()) - (offsets - offsets.mean())
    return {
        "n": n,
        "road": road,
        "wall_s": wall,
        "cpu_s": cpu,
        "wall_per_crossing_s": wall / n,
        "cpu_per_crossing_s": cpu / n,
        "nfev": int(res.nfev),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "offset_rel_rms_m": float(np.sqrt(np.mean(rel**2))),
        "load": os.getloadavg()[0],
        "workers_cpu_total_s": workers_cpu,
    }


def exponent(ns, cost) -> float:
    """``b`` of the least-squares fit ``log cost = a + b log N``."""
    return float(np.polyfit(np.log(ns), np.log(cost), 1)[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[12, 25, 50, 100])
    ap.add_argument("--road", choices=("shared", "own"), default="shared")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)  # a child process: one N, JSON out
    ap.add_argument("--json", help="also write the rows to this file")
    ap.add_argument(
        "--scheduler",
        help="a Dask scheduler's address: each Jacobian's per-crossing blocks on its workers "
        "('local:K' starts a local cluster of K single-threaded worker processes)",
    )
    a = ap.parse_args(argv)
    if a.one is not None:
        print(json.dumps(one(a.one, a.road, a.scheduler)), flush=True)
        return 0
    env = {**os.environ, **ONE_THREAD}
    with contextlib.ExitStack() as stack:
        scheduler = a.scheduler
        if scheduler is not None and scheduler.startswith("local:"):
            from vbisi.app.cluster import local_cluster

            with _env(ONE_THREAD):  # the workers' thread pools at one thread too
                cluster = stack.enter_context(local_cluster(int(scheduler.split(":", 1)[1])))
            scheduler = cluster.scheduler_address
        rows = []
        print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}", flush=True)
        for n in a.n:
            cmd = [sys.executable, __file__, "--one", str(n), "--road", a.road]
            if scheduler is not None:
                cmd += ["--scheduler", scheduler]
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    keys = ["n", "wall_s", "cpu_s", "wall_per_crossing_s", "cpu_per_crossing_s", "nfev", "peak_rss_mb",
            "offset_rel_rms_m", "load"] + (["workers_cpu_total_s"] if a.scheduler else [])  # fmt: skip
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(f"{r[k]:.3g}" if isinstance(r[k], float) else str(r[k]) for k in keys) + " |")
    if len(rows) > 1:
        ns = np.array([r["n"] for r in rows], dtype=float)
        bw = exponent(ns, [r["wall_s"] for r in rows])
        bc = exponent(ns, [r["cpu_s"] for r in rows])
        verdict = "no worse than linear" if max(bw, bc) <= 1.05 else "worse than linear"
        print(f"cost ~ N^b: b = {bc:.2f} (CPU), {bw:.2f} (wall): {verdict}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
