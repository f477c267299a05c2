"""Benchmark of the coupled forward simulation (``vbisi.model.simulation.simulate``).

Run ``python benchmarks/bench_simulate.py`` (``--repeats N``, ``--no-fresh``). For each case it
prints the median wall time of ``simulate`` over the repeats (after one warm-up call, timed on
its own), the coupling iterations, the peak traced memory (tracemalloc, one extra call) and the
same for a plain reference written here: the same vehicle <-> bridge iteration with
``newmark_reference`` for the vehicle and for the *full* FE bridge (no modal decoupling). The
speed-up is reference / vbisi; simulate's Newmark bridge option and the reference must agree
to 1e-9 (the default, the exact modal recurrence, has no period error, so differs from both by
Newmark's ~1e-5). Then, from fresh processes: the import, the first call, and the whole
``vbisi simulate --preset paper`` command (targets: 20 ms and 1 s).

BLAS threads: on a small or busy machine, OpenBLAS's threads make the eigen-decomposition of a
few-dozen-DOF beam (a millisecond of work) take 100+ ms, so the table is printed twice: with the
environment as it is, and from a child process with ``OPENBLAS_NUM_THREADS`` /
``OMP_NUM_THREADS`` / ``MKL_NUM_THREADS`` = 1 (``--blas-threads N`` runs only that setting).

Cases: (a) the paper's case (preset ``paper``: Table 2 vehicle, 7 elements, 8.1 m/s, ~5 s at
1 kHz, ISO 8608 class A road, seed 1) and (b) the same with 40 elements.
Targets (issue): (a) <= 20 ms, (b) <= 100 ms.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from dataclasses import replace

import numpy as np

from vbisi.model.bridge import beam_matrices, shape_matrix
from vbisi.model.integration import newmark_reference
from vbisi.model.params import PAPER_BEAM, PAPER_VEHICLE
from vbisi.model.road import iso8608_profile
from vbisi.model.simulation import constant_speed_path, simulate
from vbisi.model.vehicle import half_car

TARGETS_MS = {"paper (7 elements)": 20.0, "40 elements": 100.0}
COMMAND_TARGET_S = 1.0


def make_case(n_elements: int):
    """Vehicle matrices, beam, road and path of the paper's scenario with ``n_elements``."""
    vehicle = half_car(PAPER_VEHICLE)
    beam = replace(PAPER_BEAM, n_elements=n_elements, EI=PAPER_BEAM.EI[0])
    D = PAPER_VEHICLE.wheelbase
    path = constant_speed_path(8.1, 1e-3, -3.0, 33.0, D)
    road = iso8608_profile("A", -3.0 - D - 1.0, float(path.x[-1]) + 1.0, np.random.default_rng(1))
    return vehicle, beam, road, path


def reference_simulate(vehicle, beam, road, path, tol=1e-6, max_iter=100):
    """The plain coupled iteration: full-FE bridge and vehicle, both by ``newmark_reference``.

    Same algorithm as :func:`vbisi.model.simulation.simulate` (Sec. 4.4, Eq. 54) for a vehicle without
    a damper to the road, written without modal decoupling or compiled kernels.

    Returns
    -------
    z : ndarray, shape (n_steps, n_dof)
    y : ndarray, shape (n_steps, 2 Ne)
    iterations : int
    """
    dt = path.dt
    mats = beam_matrices(beam)
    x_axles = path.x[:, None] - vehicle.axle_offsets[None, :]
    r = road.elevation_at(x_axles)
    N = np.stack(
        [shape_matrix(x_axles[:, i], beam.length, beam.n_elements) for i in range(vehicle.n_axles)],
        axis=1,
    )  # (n_steps, n_axles, 2 Ne)

    def vehicle_pass(u):
        z0 = np.linalg.solve(vehicle.K, vehicle.Ku @ u[0])
        return newmark_reference(vehicle.M, vehicle.C, vehicle.K, u @ vehicle.Ku.T, dt, z0)

    resp = vehicle_pass(r)
    iterations = 0
    for _ in range(max_iter):
        iterations += 1
        V = -(vehicle.static + resp.a @ vehicle.W.T)
        F = np.einsum("kid,ki->kd", N, V)
        bridge = newmark_reference(mats.M, mats.C, mats.K, F, dt)
        u = r + np.einsum("kid,kd->ki", N, bridge.x)
        new = vehicle_pass(u)
        eps = np.linalg.norm(new.x - resp.x) / np.linalg.norm(new.x)
        resp = new
        if eps <= tol:
            break
    else:
        raise RuntimeError("reference iteration did not converge")
    V = -(vehicle.static + resp.a @ vehicle.W.T)
    bridge = newmark_reference(mats.M, mats.C, mats.K, np.einsum("kid,ki->kd", N, V), dt)
    return resp.x, bridge.x, iterations


def _median_time(fn, repeats: int):
    """Timings of ``repeats`` calls after one warm-up call (timed on its own).

    Returns the median and minimum wall time, the median process CPU time (all threads; close to
    the wall time on an idle machine, and much less than it when other processes compete for
    the cores), the warm-up call's wall time, and the last result.
    """
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), min(wall), statistics.median(cpu), first, out


def _peak_memory(fn) -> float:
    tracemalloc.start()
    tracemalloc.reset_peak()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


BLAS_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _blas_threads() -> str:
    values = {os.environ.get(k) for k in BLAS_ENV}
    return "default" if values == {None} else ",".join(sorted(v or "-" for v in values))


_FRESH_SNIPPET = """
import time
t0 = time.perf_counter()
from benchmarks.bench_simulate import make_case
from vbisi.model.simulation import simulate
case = make_case(7)
t1 = time.perf_counter()
simulate(*case)
t2 = time.perf_counter()
print(f"{t1 - t0:.4f} {t2 - t1:.4f}")
"""


def fresh_process_seconds(repeats: int = 3) -> tuple[float, float, float] | None:
    """Median over fresh processes: import, first ``simulate`` call (the paper case), command.

    The command is the whole ``vbisi simulate --preset paper`` (``python -m vbisi``) into a
    temporary folder: interpreter start, imports, the simulation and its files.
    """
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=os.path.join(root, "src") + os.pathsep + root)
    imports, firsts, commands = [], [], []
    try:
        for _ in range(repeats):
            out = subprocess.run(
                [sys.executable, "-c", _FRESH_SNIPPET],
                capture_output=True, text=True, env=env, cwd=root, timeout=600, check=True,
            )  # fmt: skip
            a, b = (float(v) for v in out.stdout.split()[-2:])
            imports.append(a)
            firsts.append(b)
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                subprocess.run(
                    [sys.executable, "-m", "vbisi", "simulate", "--preset", "paper", "--out", tmp],
                    capture_output=True, env=env, cwd=root, timeout=600, check=True,
                )  # fmt: skip
                commands.append(time.perf_counter() - t0)
    except (subprocess.SubprocessError, OSError, ValueError):
        return None
    return statistics.median(imports), statistics.median(firsts), statistics.median(commands)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats after a warm-up (>= 5)")
    parser.add_argument("--no-fresh", action="store_true", help="skip the fresh-process timings")
    parser.add_argument(
        "--blas-threads",
        type=int,
        help="only run with this many BLAS threads (default: as the environment says, then 1)",
    )
    args = parser.parse_args(argv)
    repeats = max(5, args.repeats)
    if args.blas_threads is not None and _blas_threads() != str(args.blas_threads):
        env = dict(os.environ, **{k: str(args.blas_threads) for k in BLAS_ENV})
        cmd = [sys.executable, os.path.abspath(__file__), *(sys.argv[1:] if argv is None else argv)]
        return subprocess.run(cmd, env=env, check=False).returncode

    rows = []
    for label, ne in (("paper (7 elements)", 7), ("40 elements", 40)):
        case = make_case(ne)
        t_fast, min_fast, cpu_fast, first_fast, res = _median_time(lambda case=case: simulate(*case), repeats)
        t_ref, _, _, _, (z_ref, y_ref, it_ref) = _median_time(
            lambda case=case: reference_simulate(*case), repeats
        )
        mem_fast = _peak_memory(lambda case=case: simulate(*case))
        mem_ref = _peak_memory(lambda case=case: reference_simulate(*case))
        # the reference integrates the bridge by Newmark: compare simulate's Newmark option
        same = simulate(*case, bridge_integration="newmark")
        dz = np.max(np.abs(same.z - z_ref)) / np.max(np.abs(z_ref))
        dy = np.max(np.abs(same.nodal_displacements() - y_ref)) / np.max(np.abs(y_ref))
        if max(dz, dy) > 1e-9:
            raise SystemExit(f"{label}: vbisi and the reference differ by {max(dz, dy):.2e}")
        rows.append(
            (
                label,
                res.t.size,
                res.iterations,
                it_ref,
                t_fast,
                min_fast,
                cpu_fast,
                first_fast,
                mem_fast,
                t_ref,
                mem_ref,
                max(dz, dy),
            )
        )

    print(
        f"vbisi.simulate benchmark: median of {repeats} after one warm-up; numpy {np.__version__}, "
        f"{os.cpu_count()} CPUs, BLAS threads: {_blas_threads()}"
    )
    head = (
        f"{'case':<20}{'steps':>7}{'iter':>6}{'vbisi ms':>10}{'min ms':>8}{'cpu ms':>8}{'target':>8}"
        f"{'1st call ms':>13}{'peak MiB':>10}{'ref ms':>10}{'ref MiB':>9}{'speed-up':>10}{'max diff':>10}"
    )
    print(head)
    print("-" * len(head))
    for label, n, it, it_ref, t, tmin, tcpu, first, mem, tr, memr, diff in rows:
        ok = "ok" if t * 1e3 <= TARGETS_MS[label] else "MISS"
        print(
            f"{label:<20}{n:>7}{it:>6}{t * 1e3:>10.1f}{tmin * 1e3:>8.1f}{tcpu * 1e3:>8.1f}"
            f"{TARGETS_MS[label]:>6.0f} {ok:<2}{first * 1e3:>12.1f}{mem:>10.1f}{tr * 1e3:>10.1f}"
            f"{memr:>9.1f}{tr / t:>9.1f}x{diff:>10.1e}"
        )
        if it != it_ref:
            print(f"  note: reference took {it_ref} iterations")
    if not args.no_fresh:
        fresh = fresh_process_seconds()
        if fresh is None:
            print("fresh process: unavailable")
        else:
            print(
                f"fresh process (median of 3), paper case: import {fresh[0] * 1e3:.0f} ms, first simulate "
                f"call {fresh[1] * 1e3:.1f} ms (target {TARGETS_MS['paper (7 elements)']:.0f}); whole "
                f"`vbisi simulate --preset paper` {fresh[2]:.2f} s (target {COMMAND_TARGET_S:.0f} s)"
            )
    if args.blas_threads is None:
        print()
        sys.stdout.flush()
        cmd = [sys.executable, os.path.abspath(__file__), "--repeats", str(repeats), "--no-fresh"]
        subprocess.run([*cmd, "--blas-threads", "1"], check=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
