"""``vbisi bench``: objective evaluation rates and workflow wall times (an edge module; prints).

Measured on the machine it runs on, on the paper's case (``vbisi.experiments.validate.paper_scenario``:
Table 2
vehicle, 7 elements, 8.1 m/s, ~5 s at 1 kHz, 5,045 steps) with the identification defaults'
residual filter (:data:`vbisi.io.config.METHOD_DEFAULTS`: 2 Hz high-pass, 3 cycles/m low-pass):

1. the direct-input objective: the plain :class:`~vbisi.inverse.objective.Objective`, the compiled
   :class:`~vbisi.inverse.compiled.FastResidual` one theta per call on one numba thread, several theta per
   call on all numba threads (distinct theta, and a forward-difference Jacobian's p + 1 rows),
   and the slow per-step reference :class:`vbisi.inverse.reference.ReferenceObjective`;
2. the Kalman-input objective: the default exact time-varying filter (adaptive, smoothed), the
   steady-state gain (``estimate_input(gain="steady", adaptive=False)``) in the plain objective,
   and the steady gain with FastResidual's compiled bridge and filter parts;
2b. where one evaluation's time goes: each stage of the compiled direct residual and of the
   steady Kalman input timed alone;
3. FastResidual's cost over element count (7, 14, 28, 56) and record length (5, 10, 20 s, by
   speed);
4. forward simulation (:func:`vbisi.model.simulation.simulate`), paper case and 40 elements;
5. :func:`vbisi.inverse.identify.identify` on the noise-free paper case with the identification
   defaults, plain and with FastResidual's residual swapped in, and with the paper's
   Nelder-Mead at a budget of 10,000 evaluations;
6. peak traced memory (tracemalloc: NumPy and Python allocations; numba's own allocations are
   not traced).

Every time is the median over repeats after a warm-up call (so numba's compilation is
excluded; ``--cold`` adds the compile time in a fresh process); beside the wall time the process
CPU time is given (all threads), which shows when other jobs shared the cores. Rates are
evaluations (residual vectors) per second of wall time.
"""

from __future__ import annotations

import dataclasses
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numba
import numpy as np

from vbisi.inverse.objective import Measurement, Objective
from vbisi.io.config import METHOD_DEFAULTS
from vbisi.model.params import Known, pack

TARGETS = {
    "direct_one": 5000.0,  # evals/s, one theta per call, one core
    "direct_speedup": 500.0,  # x the plain per-step reference
    "direct_many": 20000.0,  # evals/s, several theta per call, both cores
    "kalman_one": 500.0,  # evals/s, one core
    "simulate_paper_ms": 20.0,
    "simulate_40_ms": 100.0,
    "identify_s": 1.0,  # wall, paper case noise-free, default method
}


# ------------------------------------------------------------------------------------- cases


@dataclasses.dataclass(frozen=True)
class _Case:
    scenario: Any
    crossing: Any
    measurement: Measurement
    known: Known
    truth: np.ndarray


def paper_case(n_elements: int | None = None, duration_s: float | None = None, noise: bool = False) -> _Case:
    """The paper's crossing, optionally with another element count or record length.

    Parameters
    ----------
    n_elements : int, optional
        Beam elements (uniform EI as in the paper).
    duration_s : float, optional
        Record length, s: the speed is changed so that the run (front axle from ``x_start`` to
        the rear axle at ``x_end``) lasts this long at the paper's 1 kHz.
    noise : bool
        The paper's sensor noise on the accelerations.
    """
    from vbisi.app.workflows import simulate_scenario
    from vbisi.experiments.validate import paper_scenario

    sc = paper_scenario(noise)
    if n_elements is not None:
        sc = dataclasses.replace(
            sc, beam=dataclasses.replace(sc.beam, n_elements=n_elements, EI=sc.beam.EI[0])
        )
    if duration_s is not None:
        run = sc.run
        distance = run.x_end + sc.vehicle.wheelbase - run.x_start
        sc = dataclasses.replace(sc, run=dataclasses.replace(run, speed=distance / duration_s))
    crossing = simulate_scenario(sc)
    res = crossing.result
    meas = Measurement(res.t, res.x_axles, crossing.acc)
    return _Case(sc, crossing, meas, Known.from_truth(sc.vehicle, sc.beam), pack(sc.vehicle, sc.beam))


def _objective(case: _Case, **kw) -> Objective:
    md = METHOD_DEFAULTS
    kw.setdefault("highpass_hz", md["highpass_hz"])
    kw.setdefault("lowpass_per_m", md["lowpass_per_m"])
    kw.setdefault("detrend_degree", md["detrend_degree"])
    kw.setdefault("backend", "numpy")  # the plain path; the compiled one is timed separately
    return Objective(case.measurement, case.known, **kw)


def _steady_kalman_objective(case: _Case, kal: Objective) -> Objective:
    """``Objective(input="kalman")`` without adaptation, which selects the steady-state gain."""
    return dataclasses.replace(kal, kalman=dataclasses.replace(kal.kalman, adaptive=False))


# ------------------------------------------------------------------------------------ timing


@dataclasses.dataclass(frozen=True)
class Timing:
    """Per-call times: median and minimum wall time, median process CPU time (s)."""

    wall: float
    wall_min: float
    cpu: float


def time_call(fn: Callable[[], Any], repeats: int, number: int = 1) -> Timing:
    """Time ``number`` calls of ``fn`` per repeat, ``repeats`` times, after one warm-up call."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(number):
            fn()
        wall.append((time.perf_counter() - t0) / number)
        cpu.append((time.process_time() - c0) / number)
    return Timing(statistics.median(wall), min(wall), statistics.median(cpu))


def peak_memory_mib(fn: Callable[[], Any]) -> float:
    """Peak traced memory of one call, MiB (tracemalloc)."""
    tracemalloc.start()
    tracemalloc.reset_peak()
    try:
        fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20


class _Threads:
    """Context: numba's thread count for the block."""

    def __init__(self, n: int):
        self.n = max(1, min(n, numba.config.NUMBA_NUM_THREADS))

    def __enter__(self):
        self.old = numba.get_num_threads()
        numba.set_num_threads(self.n)
        return self

    def __exit__(self, *exc):
        numba.set_num_threads(self.old)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


_COLD_SNIPPET = """
import time
t0 = time.perf_counter()
from vbisi.experiments.bench import paper_case, _objective
from vbisi.inverse.compiled import FastResidual
case = paper_case()
fast = FastResidual(_objective(case))
t1 = time.perf_counter()
fast.residual(case.truth)
t2 = time.perf_counter()
fast.residuals(case.truth[None, :])
t3 = time.perf_counter()
print(f"{t2 - t1:.2f} {t3 - t2:.2f}")
"""


def cold_compile_seconds() -> tuple[float, float] | None:
    """FastResidual's first ``residual`` and ``residuals`` calls in a fresh process, empty cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        try:
            out = subprocess.run(
                [sys.executable, "-c", _COLD_SNIPPET], capture_output=True, text=True, env=env,
                timeout=900, check=True,
            )  # fmt: skip
        except (subprocess.SubprocessError, OSError):
            return None
    a, b = out.stdout.split()[-2:]
    return float(a), float(b)


# ------------------------------------------------------------------------- whole commands


def _vbisi_command() -> list[str]:
    """How to start the ``vbisi`` command in a fresh process (the installed script if found)."""
    import shutil

    script = Path(sys.executable).with_name("vbisi")
    if script.is_file():
        return [str(script)]
    found = shutil.which("vbisi")
    return [found] if found else [sys.executable, "-m", "vbisi"]


def time_command(argv: Sequence[str], repeats: int, env: dict[str, str] | None = None) -> Timing:
    """Wall time of ``vbisi ARGV`` in fresh processes (median of ``repeats``); cpu: children's."""
    walls, cpus = [], []
    for _ in range(repeats):
        before = os.times()
        t0 = time.perf_counter()
        subprocess.run([*_vbisi_command(), *argv], capture_output=True, env=env, timeout=900, check=False)
        walls.append(time.perf_counter() - t0)
        after = os.times()
        cpus.append(
            after.children_user + after.children_system - before.children_user - before.children_system
        )
    return Timing(statistics.median(walls), min(walls), statistics.median(cpus))


def command_times(table: _Table, repeats: int, cold: bool = True) -> None:
    """Add the whole-command section: each command in a fresh process, as a user starts it.

    ``vbisi --help``, ``vbisi scenario``, an error exit (a missing file), ``vbisi simulate
    --preset paper``, ``vbisi demo`` (warm cache) and, with ``cold``, the first ``vbisi demo``
    with an empty compilation cache (``NUMBA_CACHE_DIR`` pointed at a new folder: what a fresh
    install meets).
    """
    table.section("whole commands (fresh process each, wall; the issue-14 targets)")
    with tempfile.TemporaryDirectory() as tmp:
        rows = [
            ("vbisi --help", ["--help"], 0.3, repeats),
            ("vbisi scenario", ["scenario"], 0.3, repeats),
            (
                "error exit (vbisi identify missing.csv)",
                ["identify", f"{tmp}/missing.csv", "--config", f"{tmp}/missing.toml", "--out", f"{tmp}/x"],
                0.5,
                repeats,
            ),
            (
                "vbisi simulate --preset paper",
                ["simulate", "--preset", "paper", "--out", f"{tmp}/sim"],
                1.5,
                repeats,
            ),
            (
                "vbisi demo (later runs)",
                ["demo", "--out", f"{tmp}/demo", "--quiet"],
                5.0,
                max(1, repeats // 2),
            ),
        ]
        time_command(["demo", "--out", f"{tmp}/demo", "--quiet"], 1)  # warm the cache first
        for label, argv, target, n in rows:
            t = time_command(argv, n)
            table.add(label, f"{t.wall:.2f} s", f"min {t.wall_min:.2f} s, cpu {t.cpu:.2f} s",
                      _verdict(t.wall <= target, f"<= {target:g} s"))  # fmt: skip
        if cold:
            cache = Path(tmp) / "numba-cache"
            cache.mkdir()
            env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
            t = time_command(["demo", "--out", f"{tmp}/demo-cold", "--quiet"], 1, env=env)
            table.add("vbisi demo (first run, empty cache)", f"{t.wall:.2f} s", f"cpu {t.cpu:.2f} s",
                      _verdict(t.wall <= 20.0, "<= 20 s"))  # fmt: skip


# ------------------------------------------------------------------------------------ report


class _Table:
    def __init__(self):
        self.rows: list[tuple[str, str, str, str]] = []

    def section(self, title: str):
        self.rows.append((title, "", "", ""))

    def add(self, label: str, value: str, detail: str = "", target: str = ""):
        self.rows.append(("  " + label, value, detail, target))

    def print(self, file=None):
        w0 = max(len(r[0]) for r in self.rows)
        w1 = max(len(r[1]) for r in self.rows)
        w2 = max(len(r[2]) for r in self.rows)
        for label, value, detail, target in self.rows:
            if not value and not detail:
                print(label, file=file)
            else:
                print(f"{label:<{w0}}  {value:>{w1}}  {detail:<{w2}}  {target}".rstrip(), file=file)


def _rate(t: Timing, per_call: int = 1) -> float:
    return per_call / t.wall


def _fmt_rate(t: Timing, per_call: int = 1) -> tuple[str, str]:
    return (
        f"{_rate(t, per_call):,.0f} /s",
        f"{t.wall / per_call * 1e6:,.0f} us wall (min {t.wall_min / per_call * 1e6:,.0f}), "
        f"{t.cpu / per_call * 1e6:,.0f} us cpu",
    )


def _verdict(ok: bool, text: str) -> str:
    return f"target {text}: {'met' if ok else 'NOT met'}"


# -------------------------------------------------------------------------------------- main


def run(
    *,
    repeats: int = 7,
    quick: bool = False,
    cold: bool = False,
    batch: int = 20,
    commands: bool = False,
    file=None,
) -> int:
    """Run the benchmark and print the table; returns 0.

    Parameters
    ----------
    repeats : int
        Timed repeats per measurement (at least 3 are taken).
    quick : bool
        Skip identify, the scaling and the Kalman exact path.
    cold : bool
        Also time numba's compilation in a fresh process.
    batch : int
        Theta per call for the several-theta rate.
    commands : bool
        Only time whole commands in fresh processes (:func:`command_times`).
    file : text stream, optional
        Where to print (default stdout).

    The options of ``vbisi bench`` are :func:`vbisi.cli.commands.add_bench_arguments`.
    """
    repeats = max(3, int(repeats))
    table = _Table()
    if commands:
        command_times(table, repeats, cold=not quick)
        table.print(file=file)
        return 0
    n_threads = numba.config.NUMBA_NUM_THREADS
    _print_header(repeats, n_threads, file)
    case = paper_case()
    theta = case.truth * 1.01
    rng = np.random.default_rng(0)
    many = case.truth * rng.uniform(0.8, 1.2, (max(1, batch), case.truth.size))
    print(
        f"paper case: {case.measurement.n_steps} steps, {case.known.n_elements} elements, "
        f"filter {METHOD_DEFAULTS['highpass_hz']} Hz high-pass / {METHOD_DEFAULTS['lowpass_per_m']} "
        "cycles/m low-pass",
        file=file,
    )
    obj, fast = _direct_section(table, case, theta, many, repeats, n_threads)
    steady = _kalman_section(table, case, theta, repeats, quick)
    if not quick:
        _parts_section(table, fast, steady, theta, repeats)
        _scaling_section(table, case, repeats)
    _simulation_section(table, repeats)
    if not quick:
        _identify_section(table, case, repeats)
    _memory_section(table, case, obj, fast, theta, many)
    if cold:
        _cold_section(table)
    command_times(table, repeats, cold=not quick)
    table.print(file=file)
    return 0


def _print_header(repeats: int, n_threads: int, file) -> None:
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(
        f"vbisi bench: {os.cpu_count()} CPUs, numba {numba.__version__} ({n_threads} threads, "
        f"layer {numba.config.THREADING_LAYER}), numpy {np.__version__}; "
        f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; median of {repeats} repeats",
        file=file,
    )


def _direct_section(table: _Table, case: _Case, theta, many, repeats: int, n_threads: int):
    """1. direct input; returns the plain objective and its FastResidual (for the memory rows)."""
    from vbisi.inverse.compiled import FastResidual
    from vbisi.inverse.reference import ReferenceObjective

    table.section("direct-input objective (evaluations per second, wall)")
    obj = _objective(case)
    t_plain = time_call(lambda: obj.residual(theta), repeats, 10)
    table.add("plain Objective.residual", *_fmt_rate(t_plain))
    fast = FastResidual(obj)
    diff = _rel(fast.residual(theta), obj.residual(theta))
    with _Threads(1):
        t_one = time_call(lambda: fast.residual(theta), repeats, 100)
        t_many1 = time_call(lambda: fast.residuals(many), repeats, 3)
    reference = ReferenceObjective(case.measurement, case.known)
    t_ref = time_call(lambda: reference.residual(theta), max(3, repeats // 2))
    speedup = t_ref.wall / t_one.wall
    table.add(
        "FastResidual.residual, 1 per call, 1 thread",
        *_fmt_rate(t_one),
        _verdict(
            _rate(t_one) >= TARGETS["direct_one"] and speedup >= TARGETS["direct_speedup"], ">= 5,000/s"
        ),
    )
    with _Threads(n_threads):
        t_many = time_call(lambda: fast.residuals(many), repeats, 3)
        t_jac = time_call(lambda: fast.jacobian(theta), repeats, 3)
    k = many.shape[0]
    p1 = case.truth.size + 1
    table.add(f"FastResidual.residuals, {k} distinct per call, 1 thread", *_fmt_rate(t_many1, k))
    table.add(
        f"FastResidual.residuals, {k} distinct per call, {n_threads} threads",
        *_fmt_rate(t_many, k),
        _verdict(_rate(t_many, k) >= TARGETS["direct_many"], ">= 20,000/s"),
    )
    table.add(f"FastResidual.jacobian ({p1} rows per call), {n_threads} threads", *_fmt_rate(t_jac, p1))
    table.add("slow per-step reference (vbisi.inverse.reference)", *_fmt_rate(t_ref))
    table.add(
        "speed-up: reference / FastResidual (1 thread)",
        f"{speedup:,.0f} x",
        f"plain Objective / FastResidual: {t_plain.wall / t_one.wall:,.1f} x",
        _verdict(speedup >= TARGETS["direct_speedup"], ">= 500 x"),
    )
    ref6 = ReferenceObjective(case.measurement, case.known, interpolation="lagrange6")
    table.add(
        "agreement, max|diff| / max|plain| at 1.01 truth",
        f"{diff:.1e}",
        f"fast vs plain; reference (6-point interpolation) vs plain "
        f"{_rel(ref6.residual(theta), obj.residual(theta)):.1e}",
    )
    return obj, fast


def _kalman_section(table: _Table, case: _Case, theta, repeats: int, quick: bool) -> Objective:
    """2. Kalman input; returns the steady-gain objective (for the parts' rows)."""
    from vbisi.base.blas import single_threaded
    from vbisi.inverse.compiled import FastResidual

    table.section("Kalman-input objective (evaluations per second, wall, one core)")
    kal = _objective(case, input="kalman")
    steady = _steady_kalman_objective(case, kal)
    fast_k = FastResidual(_objective(case))

    @single_threaded
    def hybrid(theta=theta):
        from vbisi.model.params import unpack

        vehicle, _ = unpack(theta, case.known)
        return fast_k.input_part(steady._input(vehicle)) - fast_k.bridge_part(theta)

    with _Threads(1):
        t_steady = time_call(lambda: steady.residual(theta), repeats, 5)
        t_hybrid = time_call(hybrid, repeats, 5)
        table.add("Objective(kalman), steady gain, fixed Q/R", *_fmt_rate(t_steady))
        table.add(
            "steady gain + FastResidual input_part/bridge_part",
            *_fmt_rate(t_hybrid),
            _verdict(_rate(t_hybrid) >= TARGETS["kalman_one"], ">= 500/s"),
        )
        p1 = case.truth.size + 1

        @single_threaded
        def hybrid_jacobian_rows(theta=theta, h=1e-5):
            """The p + 1 rows of a forward difference; the 10 bridge columns reuse the input."""
            from vbisi.model.params import unpack

            base = fast_k.input_part(steady._input(unpack(theta, case.known)[0]))
            rows = [base - fast_k.bridge_part(theta)]
            for j in range(theta.size):
                t = theta.copy()
                t[j] *= np.exp(h)
                part = base if j >= 9 else fast_k.input_part(steady._input(unpack(t, case.known)[0]))
                rows.append(part - fast_k.bridge_part(t))
            return np.array(rows)

        t_hjac = time_call(hybrid_jacobian_rows, max(3, repeats // 2))
        table.add(
            f"same, a Jacobian's {p1} rows (bridge columns reuse the input)",
            *_fmt_rate(t_hjac, p1),
        )
        table.add(
            "agreement, hybrid vs Objective(kalman, steady)",
            f"{_rel(hybrid(), steady.residual(theta)):.1e}",
            "max|diff| / max|plain|",
        )
        if not quick:
            t_exact = time_call(lambda: kal.residual(theta), max(3, repeats // 2))
            table.add("Objective(kalman), default (exact, adaptive, RTS)", *_fmt_rate(t_exact))
    return steady


def _parts_section(table: _Table, fast, steady: Objective, theta, repeats: int) -> None:
    """2b. where one evaluation's time goes."""
    table.section("where one evaluation's time goes (wall per part, one core)")
    with _Threads(1):
        for label, t in _part_times(fast, steady, theta, repeats):
            table.add(label, f"{t.wall * 1e6:,.0f} us", f"min {t.wall_min * 1e6:,.0f} us")


def _scaling_section(table: _Table, case: _Case, repeats: int) -> None:
    """3. FastResidual's cost over element count and record length."""
    table.section("FastResidual.residual cost, 1 thread (wall per evaluation)")
    base = None
    for ne in (7, 14, 28, 56):
        c = case if ne == case.known.n_elements else paper_case(ne)
        t, o, th = _time_fast_residual(c, repeats)
        tp = time_call(lambda o=o, th=th: o.residual(th), max(3, repeats // 2), 3)
        # Ratios from the fastest repeat: on a shared machine the median can catch a
        # neighbour's burst, the minimum is the cost of the work itself.
        base = base or (t.wall_min, ne)
        ratio = (t.wall_min / base[0]) / (ne / base[1])
        table.add(
            f"{ne:>2} elements ({2 * ne} modes)",
            f"{t.wall * 1e6:,.0f} us",
            f"min {t.wall_min * 1e6:,.0f} us; min time ratio / element ratio {ratio:.2f}; "
            f"plain Objective {tp.wall * 1e3:.1f} ms",
        )
    base = None
    for dur in (5.0, 10.0, 20.0):
        c = paper_case(duration_s=dur)
        t, _, _ = _time_fast_residual(c, repeats)
        n = c.measurement.n_steps
        base = base or (t.wall_min, n)
        ratio = (t.wall_min / base[0]) / (n / base[1])
        table.add(
            f"{dur:>4.0f} s record ({n} steps)",
            f"{t.wall * 1e6:,.0f} us",
            f"min {t.wall_min * 1e6:,.0f} us, {t.wall_min / n * 1e9:.0f} ns/step; "
            f"min time ratio / length ratio {ratio:.2f}",
        )


def _simulation_section(table: _Table, repeats: int) -> None:
    """4. forward simulation."""
    table.section("forward simulation, vbisi.model.simulation.simulate (wall per run)")
    for ne, key in ((None, "simulate_paper_ms"), (40, "simulate_40_ms")):
        t, iters = _time_simulation(ne, repeats)
        label = f"{ne} elements" if ne else "paper case (7 elements)"
        table.add(
            label,
            f"{t.wall * 1e3:.1f} ms",
            f"cpu {t.cpu * 1e3:.1f} ms, {iters} coupling iterations (tol 1e-10)",
            _verdict(t.wall * 1e3 <= TARGETS[key], f"<= {TARGETS[key]:.0f} ms"),
        )


def _identify_section(table: _Table, case: _Case, repeats: int) -> None:
    """5. identify."""
    table.section("identify, paper case noise-free, identification defaults (wall per run)")
    n_id = max(1, min(3, repeats // 2))
    for label, backend, optimizer, budget in (
        ("plain Objective (backend numpy)", "numpy", None, None),
        ("compiled FastResidual (backend numba, the default)", "numba", None, None),
        ("Nelder-Mead, 10,000 evaluations (compiled)", "numba", "nelder-mead", 10000),
    ):
        t, res = _time_identify(case, backend, n_id, optimizer=optimizer, max_evaluations=budget)
        ratio = np.abs(res.x / case.truth - 1).max()
        verdict = ""
        if optimizer is None and backend == "numba":
            verdict = _verdict(t.wall <= TARGETS["identify_s"], f"<= {TARGETS['identify_s']:.0f} s")
        table.add(
            label,
            f"{t.wall:.2f} s",
            f"cpu {t.cpu:.2f} s, {res.nfev} evaluations, max |theta/true - 1| {ratio:.1e}",
            verdict,
        )


def _memory_section(table: _Table, case: _Case, obj: Objective, fast, theta, many) -> None:
    """6. peak traced memory."""
    from vbisi.inverse.compiled import FastResidual
    from vbisi.inverse.reference import ReferenceObjective

    table.section("peak traced memory (tracemalloc), paper case")
    table.add(
        "Objective: construction + one residual",
        f"{peak_memory_mib(lambda: _objective(case).residual(theta)):.1f} MiB",
    )
    table.add(
        "FastResidual: construction + one residual",
        f"{peak_memory_mib(lambda: FastResidual(obj).residual(theta)):.1f} MiB",
        "(+ numba's untraced work arrays, ~0.2 MiB per thread)",
    )
    table.add(
        f"FastResidual.residuals ({many.shape[0]} per call)",
        f"{peak_memory_mib(lambda: fast.residuals(many)):.1f} MiB",
    )
    reference = ReferenceObjective(case.measurement, case.known)
    table.add("slow reference: one residual", f"{peak_memory_mib(lambda: reference.residual(theta)):.1f} MiB")


def _cold_section(table: _Table) -> None:
    """numba's compilation in a fresh process."""
    cold = cold_compile_seconds()
    table.section("numba compilation (fresh process, empty cache)")
    if cold is None:
        table.add("FastResidual first calls", "unavailable")
    else:
        table.add("FastResidual.residual, first call", f"{cold[0]:.1f} s")
        table.add("FastResidual.residuals, first call", f"{cold[1]:.1f} s")


def _part_times(fast, steady: Objective, theta: np.ndarray, repeats: int) -> list[tuple[str, Timing]]:
    """Times of the compiled residual's stages (:mod:`vbisi.inverse.compiled`) and of the steady Kalman
    input's (:class:`vbisi.inverse.kalman.SteadyInput`), each alone on the arrays of one evaluation."""
    from vbisi.base.blas import single_threaded
    from vbisi.inverse import compiled as F
    from vbisi.inverse import kalman as K
    from vbisi.model.params import unpack
    from vbisi.model.vehicle import half_car

    c = fast._consts
    mass, wheelbase, inertia, gravity, dt, ne, n_pad, dof_map, l3, ml, ke, me = c[:12]
    acc, e0, N0, e1, N1, dofs, k0, k1, s0, W0, s1, W1 = c[12:24]
    QT, sos, gain, edge = c[26:30]
    width = {16: F._W16, 32: F._W32}.get(n_pad, ())
    w2, cm, phi, _ = F._modes(theta, ne, n_pad, dof_map, l3, ml, ke, me, c[31])
    veh = F._contact(theta, mass, wheelbase, inertia, gravity)
    coef = F.modal_coefficients(w2, cm, dt, c[30])
    geometry = (phi, coef, acc, veh, e0, N0, e1, N1, dofs, k0, k1)

    def profile():
        return F._bridge_profile(*geometry, width) if width else F._bridge_profile_any(*geometry)

    p0, p1 = profile()
    out, scratch = np.empty(fast.size), np.empty(fast.size)
    F._interp_diff(s0, W0, p0, s1, W1, p1, out)
    vehicle = unpack(theta, steady.known)[0]
    vm = half_car(vehicle, steady.gravity)
    steady._input(vehicle)  # builds the objective's SteadyInput
    si = steady._steady[1]
    model = K._extended_model(vm.M, vm.C, vm.K, vm.Ku, si.dt)
    Fk = model.F.copy()
    G, _, J = K._steady_gains(Fk, model.H, si.Q, si.R)
    u = si(vm.M, vm.C, vm.K, vm.Ku)
    parts = [
        ("direct: eigenproblem (dsygvd)", lambda: F._modes(theta, ne, n_pad, dof_map, l3, ml, ke, me, c[31])),
        ("direct: modal time loop", profile),
        ("direct: interpolation onto the grid", lambda: F._interp_diff(s0, W0, p0, s1, W1, p1, out)),
        ("direct: trend removal", lambda: F._detrend_inplace(QT, out)),
        (
            "direct: residual filter (forward + backward)",
            lambda: F._sosfiltfilt(sos, gain, edge, out, scratch),
        ),
        ("direct: vehicle part", lambda: F._vehicle_into(theta, c, out, scratch)),
        ("Kalman: extended model", lambda: K._extended_model(vm.M, vm.C, vm.K, vm.Ku, si.dt)),
        ("Kalman: steady gains (Riccati, smoother gain)", lambda: K._steady_gains(Fk, model.H, si.Q, si.R)),
        (
            "Kalman: filter + smoother (closed loop)",
            lambda: K._steady_closed_loop(Fk, model.H, G, J, si.s, si.x0, si.smoother, False),
        ),
        ("Kalman: bridge part (compiled)", lambda: fast.bridge_part(theta)),
        ("Kalman: filtered input part (compiled)", lambda: fast.input_part(u)),
    ]
    # One BLAS limit around all timings (entering it costs ~10 us, more than some parts).
    return single_threaded(lambda: [(label, time_call(fn, repeats, 20)) for label, fn in parts])()


def _time_fast_residual(case: _Case, repeats: int) -> tuple[Timing, Objective, np.ndarray]:
    """One-thread time of ``FastResidual.residual`` at 1.01 x the truth of ``case``; also the
    plain objective and the theta used."""
    from vbisi.inverse.compiled import FastResidual

    objective = _objective(case)
    fast = FastResidual(objective)
    theta = case.truth * 1.01
    with _Threads(1):
        t = time_call(lambda: fast.residual(theta), repeats, 20)
    return t, objective, theta


def _time_simulation(n_elements: int | None, repeats: int) -> tuple[Timing, int]:
    from vbisi.app.workflows import build_road
    from vbisi.experiments.validate import paper_scenario
    from vbisi.model.simulation import constant_speed_path, simulate
    from vbisi.model.vehicle import half_car

    sc = paper_scenario(False)
    beam = (
        sc.beam
        if n_elements is None
        else dataclasses.replace(sc.beam, n_elements=n_elements, EI=sc.beam.EI[0])
    )
    run, vehicle = sc.run, sc.vehicle
    D = vehicle.wheelbase
    path = constant_speed_path(run.speed, run.dt, run.x_start, run.x_end, D)
    road = build_road(sc.road, run.x_start - D, float(path.x[-1]))
    vm = half_car(vehicle, run.gravity)
    out = {}

    def once():
        out["res"] = simulate(vm, beam, road, path, tol=run.coupling_tol, max_iter=run.max_iterations)

    return time_call(once, repeats), out["res"].iterations


def _time_identify(
    case: _Case,
    backend: str,
    repeats: int,
    *,
    optimizer: str | None = None,
    max_evaluations: int | None = None,
):
    """Wall time of :func:`vbisi.inverse.identify.identify` with the identification defaults (objective
    construction included), optionally another optimizer or budget."""
    from vbisi.inverse.identify import identify

    md = METHOD_DEFAULTS
    out = {}

    def once():
        obj = Objective(case.measurement, case.known, input=md["input"], highpass_hz=md["highpass_hz"],
                        lowpass_per_m=md["lowpass_per_m"], detrend_degree=md["detrend_degree"],
                        backend=backend)  # fmt: skip
        out["res"] = identify(
            obj, case.truth, optimizer=optimizer or md["optimizer"], start_spread=md["start_spread"],
            rng=np.random.default_rng(md["seed"]),
            max_evaluations=max_evaluations or md["max_evaluations"],
            prior_sigma=md["prior_sigma"], noise_rms=md["noise_rms"],
        )  # fmt: skip

    return time_call(once, repeats), out["res"]
