"""Benchmark of the coupled forward simulation (``vbisi.model.simulation.simulate``).

Run ``python benchmarks/bench_simulate.py`` (``--repeats N``, ``--fresh N``, ``--no-fresh``,
``--blas-threads N``, ``--baseline SRC``). For each case it prints the median wall time of
``simulate`` over the repeats (after one warm-up call, timed on its own), the coupling
iterations, the peak traced memory (tracemalloc, one extra call) and the same for a plain
reference written here: the same vehicle <-> bridge iteration with ``newmark_reference`` for the
vehicle and for the *full* FE bridge (no modal decoupling). The speed-up is reference / vbisi;
simulate's Newmark bridge option and the reference must agree to 1e-9 (the default, the exact
modal recurrence, has no period error, so differs from both by Newmark's ~1e-5). Then, from
``--fresh`` fresh processes (median and minimum): the import, the first call (wall and CPU
time, its system time and minor page faults; the paper case) and the whole ``vbisi simulate
--preset paper`` command (wall and CPU time; targets: 20 ms and 1 s), with the load average, and
whether the first call built threadpoolctl's controller (its scan of every loaded
library costs ~15-20 ms; :mod:`vbisi.base.blas` skips it where the environment pins BLAS to one
thread).

``--baseline SRC`` (e.g. another checkout's ``src``) times that tree too, in the same run:
its warm calls in a child process and its fresh processes interleaved with this tree's, so that
both see the same load (on a shared machine compare only numbers of one run).

BLAS threads: on a small or busy machine, OpenBLAS's threads make the eigen-decomposition of a
few-dozen-DOF beam (a millisecond of work) take 100+ ms, so the table is printed twice: with the
environment as it is, and from a child process with ``OPENBLAS_NUM_THREADS`` /
``OMP_NUM_THREADS`` / ``MKL_NUM_THREADS`` = 1 (``--blas-threads N`` runs only that setting).

Cases: (a) the paper's case (preset ``paper``: Table 2 vehicle, 7 elements, 8.1 m/s, ~5 s at
1 kHz, ISO 8608 class A road, seed 1) and (b) the same with 40 elements.
Targets (issue 27): (a) <= 20 ms warm and for the first call of a fresh process, (b) <= 100 ms;
the whole command <= 1 s.
"""

from __future__ import annotations

import argparse
import os
import resource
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


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Run in a fresh interpreter with the tree under test first on the path. It defines the case
# itself (the same as make_case(7)) so that a baseline tree needs no copy of this script.
_CASE_SNIPPET = """
import sys, time
t0 = time.perf_counter()
import numpy as np
from vbisi.model.params import PAPER_BEAM, PAPER_VEHICLE
from vbisi.model.road import iso8608_profile
from vbisi.model.simulation import constant_speed_path, simulate
from vbisi.model.vehicle import half_car
def make_case(n_elements):
    from dataclasses import replace
    D = PAPER_VEHICLE.wheelbase
    path = constant_speed_path(8.1, 1e-3, -3.0, 33.0, D)
    road = iso8608_profile("A", -3.0 - D - 1.0, float(path.x[-1]) + 1.0, np.random.default_rng(1))
    beam = replace(PAPER_BEAM, n_elements=n_elements, EI=PAPER_BEAM.EI[0])
    return half_car(PAPER_VEHICLE), beam, road, path
"""

_FRESH_SNIPPET = (
    _CASE_SNIPPET
    + """
import resource
case = make_case(7)
r1 = resource.getrusage(resource.RUSAGE_SELF)
t1, c1 = time.perf_counter(), time.process_time()
simulate(*case)
t2, c2 = time.perf_counter(), time.process_time()
r2 = resource.getrusage(resource.RUSAGE_SELF)
print(f"{t1 - t0:.5f} {t2 - t1:.5f} {c2 - c1:.5f} {r2.ru_stime - r1.ru_stime:.5f} "
      f"{r2.ru_minflt - r1.ru_minflt} {int('threadpoolctl' in sys.modules)}")
"""
)

_WARM_SNIPPET = (
    _CASE_SNIPPET
    + """
import statistics
out = []
for ne in (7, 40):
    case = make_case(ne)
    simulate(*case)
    w = []
    for _ in range(int(sys.argv[1])):
        t0 = time.perf_counter()
        simulate(*case)
        w.append(time.perf_counter() - t0)
    out += [statistics.median(w), min(w)]
print(" ".join(f"{v:.6f}" for v in out))
"""
)


def _env_for(src: str) -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=src + os.pathsep + os.environ.get("PYTHONPATH", ""))


def warm_seconds(src: str, repeats: int) -> tuple[float, float, float, float] | None:
    """Median and minimum warm ``simulate`` call of the paper case and of 40 elements, for ``src``."""
    try:
        out = subprocess.run(
            [sys.executable, "-c", _WARM_SNIPPET, str(repeats)],
            capture_output=True, text=True, env=_env_for(src), cwd=ROOT, timeout=600, check=True,
        )  # fmt: skip
        return tuple(float(v) for v in out.stdout.split()[-4:])  # type: ignore[return-value]
    except (subprocess.SubprocessError, OSError, ValueError):
        return None


def _fresh_once(src: str) -> tuple[float, ...]:
    out = subprocess.run(
        [sys.executable, "-c", _FRESH_SNIPPET],
        capture_output=True, text=True, env=_env_for(src), cwd=ROOT, timeout=600, check=True,
    )  # fmt: skip
    imp, first, first_cpu, first_sys, faults, scanned = (float(v) for v in out.stdout.split()[-6:])
    with tempfile.TemporaryDirectory() as tmp:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "vbisi", "simulate", "--preset", "paper", "--out", tmp],
            capture_output=True, env=_env_for(src), cwd=ROOT, timeout=600, check=True,
        )  # fmt: skip
        command = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    command_cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return imp, first, first_cpu, first_sys, faults, command, command_cpu, scanned


def fresh_process_seconds(srcs: list[str], repeats: int = 5) -> dict[str, list[tuple]] | None:
    """Fresh processes for each tree of ``srcs``, interleaved: per tree one tuple a repeat of the
    import, the first ``simulate`` call (wall, CPU, system time, s; minor page faults), the
    whole command (wall, CPU, s) and whether the first call loaded threadpoolctl (1/0).

    The command is the whole ``vbisi simulate --preset paper`` (``python -m vbisi``) into a
    temporary folder: interpreter start, imports, the simulation and its files.
    """
    rows: dict[str, list[tuple]] = {src: [] for src in srcs}
    try:
        for _ in range(repeats):
            for src in srcs:
                rows[src].append(_fresh_once(src))
    except (subprocess.SubprocessError, OSError, ValueError):
        return None
    return rows


def _print_fresh(rows: dict[str, list[tuple]], labels: dict[str, str], load: tuple) -> None:
    n = len(next(iter(rows.values())))
    target = TARGETS_MS["paper (7 elements)"]
    print(
        f"fresh processes (median / min of {n}, interleaved), paper case; load average "
        f"{load[0]:.2f} before, {load[1]:.2f} after (1 min, {os.cpu_count()} CPUs):"
    )
    head = (
        f"{'tree':<10}{'import ms':>11}{'1st call ms':>13}{'min':>7}{'cpu ms':>8}{'sys ms':>8}"
        f"{'faults':>8}{'target':>8}{'command s':>11}{'min':>7}{'cpu s':>7}{'target':>8}  threadpoolctl"
    )
    print(head)
    print("-" * len(head))
    for src, r in rows.items():
        imp, first, cpu, sys_s, faults, cmd, cmd_cpu, scanned = (list(c) for c in zip(*r, strict=True))
        med = statistics.median(first)
        ok = "ok" if med * 1e3 <= target else "MISS"
        ok_cmd = "ok" if statistics.median(cmd) <= COMMAND_TARGET_S else "MISS"
        print(
            f"{labels[src]:<10}{statistics.median(imp) * 1e3:>11.0f}{med * 1e3:>13.1f}"
            f"{min(first) * 1e3:>7.1f}{statistics.median(cpu) * 1e3:>8.1f}"
            f"{statistics.median(sys_s) * 1e3:>8.1f}{statistics.median(faults):>8.0f}"
            f"{target:>6.0f} {ok:<2}{statistics.median(cmd):>11.2f}{min(cmd):>7.2f}"
            f"{statistics.median(cmd_cpu):>7.2f}{COMMAND_TARGET_S:>6.0f} {ok_cmd:<2}  "
            f"{'loaded' if max(scanned) else 'not loaded'}"
        )
    print(
        "(cpu: the process's CPU time, user + system; sys and faults: the kernel's share and the "
        "minor page faults, its first touch of fresh pages; on a shared machine the wall times "
        "rise with the load, the CPU times and faults much less)"
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats after a warm-up (>= 5)")
    parser.add_argument("--no-fresh", action="store_true", help="skip the fresh-process timings")
    parser.add_argument("--fresh", type=int, default=5, help="fresh processes per tree (default 5)")
    parser.add_argument("--baseline", help="another tree's src folder, timed alongside (e.g. main's)")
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
    src = os.path.join(ROOT, "src")
    labels = {src: "this"}
    if args.baseline:
        base = os.path.abspath(args.baseline)
        labels[base] = "baseline"
        warm = warm_seconds(base, repeats)
        if warm is None:
            print(f"baseline {base}: unavailable")
        else:
            print(
                f"baseline {base} (child process): paper case {warm[0] * 1e3:.1f} ms median "
                f"({warm[1] * 1e3:.1f} min), 40 elements {warm[2] * 1e3:.1f} ms ({warm[3] * 1e3:.1f} min)"
            )
    if not args.no_fresh:
        load0 = os.getloadavg()[0]
        fresh = fresh_process_seconds(list(labels), max(1, args.fresh))
        if fresh is None:
            print("fresh process: unavailable")
        else:
            _print_fresh(fresh, labels, (load0, os.getloadavg()[0]))
    if args.blas_threads is None:
        print()
        sys.stdout.flush()
        cmd = [sys.executable, os.path.abspath(__file__), *(sys.argv[1:] if argv is None else argv)]
        subprocess.run([*cmd, "--blas-threads", "1"], check=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
