"""Speed of one field-like crossing's identification, one at a time on one core.

Identifies cached sessions of the robustness grid (:mod:`vbisi.experiments.robustness`, the folder that
``benchmarks/robustness.py --out DIR`` keeps in ``DIR/sessions``) the way that benchmark does
(same identification file, same prior, :func:`vbisi.app.workflows.identify_runs`), with every
thread pool at one thread (numba, BLAS/OpenMP) and one process, and prints per session: wall
seconds (best of ``--repeats``), evaluations (residual vectors), Jacobians, seconds per
evaluation, and the time by phase (exclusive: a phase's own time, nested phases apart):

- ``noise``: the noise propagation at the prior (:func:`vbisi.inverse.noise.propagated_noise`);
- ``screen``: the bridge screen of the robust strategy (:func:`vbisi.inverse.varpro.screen_bridge`);
- ``lsq``: the least-squares fits of the strategy (given start and screen start);
- ``nuis``: the nuisances' Gauss-Newton (its own work; its inner fits in ``nuis-lsq``);
- ``fit``: the fit check (its noise samples and :func:`vbisi.inverse.noise.fit_check`);
- ``unc``: the Laplace intervals (their Jacobian, the covariance) and the modes check;
- ``other``: the rest (setup, the MAP costs, the result's road and bridge estimates).

Also the compiled residual's rates: single residuals, rows of several-theta calls (Jacobians)
and the noise-only bridge parts, with the seconds inside each.

    NUMBA_NUM_THREADS=1 nice -n 10 python benchmarks/identify_speed.py [--sessions DIR]
        [--names a,b,...] [--repeats 3] [--save FILE] [--compare FILE] [--profile FILE]

``--save`` writes each session's estimate, J, evaluations and every 95 % interval (JSON);
``--compare`` prints the largest relative difference of those against a saved file (a speed
change must leave them equal to round-off). The default sessions are the 16 field-like ones
on the 30 m and 20 m bridges (``gps`` and ``all`` sets).
"""

from __future__ import annotations

import os

for _k in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_k] = "1"  # before numpy / numba are imported

import argparse  # noqa: E402
import contextlib  # noqa: E402
import functools  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

FIELD_LIKE = [
    f"{v}-{b}-{s}"
    for s in ("gps", "all")
    for b in ("L30-3.05Hz", "L20-6.0Hz")
    for v in ("paper", "stiff", "van", "heavy")
]

PHASES = ("noise", "screen", "lsq", "nuis", "nuis-lsq", "fit", "unc", "other")


class _Phases:
    """Exclusive wall time per phase of wrapped functions (a stack: the innermost phase wins)."""

    def __init__(self):
        self.stack: list[list] = []  # [name, start, child time]
        self.total: dict[str, float] = {}

    def wrap(self, name, func, inner_name=None):
        @functools.wraps(func)
        def wrapper(*a, **k):
            label = name
            if inner_name is not None and any(s[0] in ("nuis", "nuis-lsq") for s in self.stack):
                label = inner_name
            self.stack.append([label, time.perf_counter(), 0.0])
            try:
                return func(*a, **k)
            finally:
                lab, t0, child = self.stack.pop()
                dt = time.perf_counter() - t0
                self.total[lab] = self.total.get(lab, 0.0) + dt - child
                if self.stack:
                    self.stack[-1][2] += dt

        return wrapper


class _Rates:
    """Calls, rows and seconds inside the compiled residual's entries."""

    def __init__(self):
        self.n = {"residual": 0, "rows": 0, "jac_calls": 0, "noise_parts": 0}
        self.s = {"residual": 0.0, "rows": 0.0, "noise_parts": 0.0}

    def wrap(self, key, func, rows=False):
        @functools.wraps(func)
        def wrapper(obj, *a, **k):
            t0 = time.perf_counter()
            out = func(obj, *a, **k)
            self.s[key] += time.perf_counter() - t0
            if rows:
                self.n["rows"] += int(np.shape(a[0])[0])
                self.n["jac_calls"] += 1
            else:
                self.n[key] += 1
            return out

        return wrapper


@contextlib.contextmanager
def instrumented():
    """Wrap the phases' functions and the compiled residual's entries for one identification."""
    import vbisi.inverse._intervals as U
    import vbisi.inverse._optimizers as O
    import vbisi.inverse.compiled as F
    import vbisi.inverse.identify as I
    import vbisi.inverse.noise as N
    import vbisi.inverse.nuisance as NU
    import vbisi.inverse.varpro as P

    ph, rt = _Phases(), _Rates()
    saved = []

    def patch(mod, attr, new):
        saved.append((mod, attr, getattr(mod, attr)))
        setattr(mod, attr, new)

    def patch_all(mods, attr, new):  # a function imported by name into several modules
        for mod in mods:
            patch(mod, attr, new)

    patch_all((N, I), "propagated_noise", ph.wrap("noise", N.propagated_noise))
    patch(P, "screen_bridge", ph.wrap("screen", P.screen_bridge))
    patch_all((O, NU, I), "least_squares", ph.wrap("lsq", O.least_squares, inner_name="nuis-lsq"))
    for name in NU.NUISANCE_METHODS:
        NU.NUISANCE_METHODS[name] = ph.wrap("nuis", NU.NUISANCE_METHODS[name])
    patch_all((U, I), "laplace_uncertainty", ph.wrap("unc", U.laplace_uncertainty))
    patch_all((U, I), "join_modes", ph.wrap("unc", U.join_modes))
    patch(U, "fit_noise_samples", ph.wrap("fit", U.fit_noise_samples))
    patch_all((N, U), "fit_check", ph.wrap("fit", N.fit_check))
    FR = F.FastResidual
    patch(FR, "residual", rt.wrap("residual", FR.residual))
    patch(FR, "residuals", rt.wrap("rows", FR.residuals, rows=True))
    patch(FR, "bridge_part_on", rt.wrap("noise_parts", FR.bridge_part_on))
    try:
        yield ph, rt
    finally:
        for mod, attr, old in reversed(saved):
            setattr(mod, attr, old)
        for name in NU.NUISANCE_METHODS:
            NU.NUISANCE_METHODS[name] = NU.NUISANCE_METHODS[name].__wrapped__


def _case(name: str, root: Path):
    """(measurement, config) of a cached session as :func:`vbisi.experiments.robustness.identify_session`
    makes them."""
    from vbisi.app.workflows import read_measurement
    from vbisi.experiments import robustness as R
    from vbisi.model.params import pack

    s = next((x for x in R.sessions() if x.name == name), None)
    if s is None:
        raise SystemExit(f"{name}: not a session of the robustness grid")
    folder = root / s.name
    run = folder / ("run.csv" if s.set in ("exact", "noise") else "pre/crossing_01/run.csv")
    if not run.is_file():
        raise SystemExit(f"{run}: no cached session (run benchmarks/robustness.py --out DIR first)")
    vehicle, beam = R.VEHICLES[s.vehicle], R.BRIDGES[s.bridge]
    truth = pack(vehicle, beam)
    rng = np.random.default_rng(s.seed + 900_000 + R.SETS.index(s.set))
    prior = truth * rng.uniform(0.8, 1.2, truth.size)
    return read_measurement(run), R._config(vehicle, beam, prior, None), run


def _summary(result, doc) -> dict:
    unc = doc.get("uncertainty") or {}
    ci = {k: v["ci95"] for k, v in (unc.get("parameters") or {}).items()}
    ci.update({"derived:" + k: v["ci95"] for k, v in (unc.get("derived") or {}).items()})
    for k, v in (doc.get("nuisance") or {}).items():
        if isinstance(v, dict) and v.get("value") is not None:
            ci["nuisance:" + k] = [v["value"], *(v.get("ci95") or [])]
    return {
        "x": np.asarray(result.x, float).tolist(),
        "fun": float(result.fun),
        "nfev": int(result.nfev),
        "f1": float(result.frequencies_hz[0]),
        "ci95": ci,
        "fit_quality": doc.get("fit_quality"),
    }


def _rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300))) if a.size else 0.0


def compare(new: dict, old: dict) -> list[str]:
    """Lines: the largest relative difference per session of estimate, J and intervals."""
    lines = []
    for name, n in new.items():
        o = old.get(name)
        if o is None:
            continue
        keys = sorted(set(n["ci95"]) & set(o["ci95"]))
        ci = max((_rel(n["ci95"][k], o["ci95"][k]) for k in keys), default=0.0)
        worst = max(keys, key=lambda k: _rel(n["ci95"][k], o["ci95"][k])) if keys else "-"
        lines.append(
            f"{name:>22}: theta {_rel(n['x'], o['x']):.1e}  J {_rel([n['fun']], [o['fun']]):.1e}  "
            f"intervals {ci:.1e} ({worst})  nfev {o['nfev']} -> {n['nfev']}  "
            f"fit {'same' if n['fit_quality'] == o['fit_quality'] else 'DIFFERENT'}"
        )
    return lines


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sessions", type=Path, default=Path("/tmp/speed/sessions"))
    p.add_argument("--names", default=",".join(FIELD_LIKE), help="comma-separated session names")
    p.add_argument("--repeats", type=int, default=1, help="identifications per session (best wall time)")
    p.add_argument("--save", type=Path, help="write the results (estimates, intervals) as JSON")
    p.add_argument("--compare", type=Path, help="compare the results with a --save file")
    p.add_argument("--profile", type=Path, help="cProfile the (last repeat of the) identifications")
    p.add_argument("--no-phases", action="store_true", help="time without the phase wrappers")
    args = p.parse_args(argv)

    import numba

    from vbisi.app.workflows import identify_runs, result_document

    numba.set_num_threads(1)
    names = [n for n in args.names.split(",") if n]
    cases = {n: _case(n, args.sessions) for n in names}
    # Warm-up (kernels compiled or loaded from the cache) on the first session's objective.
    meas, config, _ = cases[names[0]]
    identify_runs(meas, config)
    prof = None
    if args.profile is not None:
        import cProfile

        prof = cProfile.Profile(time.process_time)  # CPU time: less moved by other jobs
    load = os.getloadavg()
    print(f"load average before: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}", file=sys.stderr)
    head = (
        "| session | wall s | CPU s | evaluations | Jacobians (rows) | ms / evaluation "
        + " ".join(f"| {ph}" for ph in PHASES)
        + " | residual /s | rows /s |"
    )
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    results, walls, cpus = {}, [], []
    totals = {"residual": [0, 0.0], "rows": [0, 0.0], "noise_parts": [0, 0.0]}
    for name in names:
        meas, config, run = cases[name]
        best = None
        for rep in range(args.repeats):
            ctx = contextlib.nullcontext((None, None)) if args.no_phases else instrumented()
            with ctx as (ph, rt):
                if prof is not None and rep == args.repeats - 1:
                    prof.enable()
                t0, c0 = time.perf_counter(), time.process_time()
                result = identify_runs(meas, config)
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
                if prof is not None and rep == args.repeats - 1:
                    prof.disable()
            if best is None or wall < best[0]:
                best = (wall, result, ph, rt, cpu)
        wall, result, ph, rt, cpu = best
        walls.append(wall)
        cpus.append(cpu)
        doc = result_document(result, config, str(run))
        results[name] = _summary(result, doc)
        nfev = int(result.nfev)
        if ph is None:
            phase = " ".join("| –" for _ in PHASES)
            rates = "| – | – |"
            jac = "–"
        else:
            known = sum(ph.total.values())
            ph.total["other"] = ph.total.get("other", 0.0) + max(wall - known, 0.0)
            phase = " ".join(f"| {ph.total.get(k, 0.0):.2f}" for k in PHASES)
            n_res, s_res = rt.n["residual"], rt.s["residual"]
            n_rows, s_rows = rt.n["rows"], rt.s["rows"]
            rate_res = n_res / s_res if s_res else 0.0
            rate_rows = n_rows / s_rows if s_rows else 0.0
            rates = f"| {rate_res:.0f} ({n_res}) | {rate_rows:.0f} ({n_rows}) |"
            jac = f"{rt.n['jac_calls']} ({n_rows})"
            for k in totals:
                totals[k][0] += rt.n[k]
                totals[k][1] += rt.s[k]
        ms_eval = 1e3 * wall / max(nfev, 1)
        print(f"| {name} | {wall:.2f} | {cpu:.2f} | {nfev} | {jac} | {ms_eval:.3f} {phase} {rates}")
    load = os.getloadavg()
    w, cp = np.array(walls), np.array(cpus)
    print(
        f"\n{len(w)} sessions: wall median {np.median(w):.2f} s, max {w.max():.2f} s, total {w.sum():.1f} s; "
        f"CPU median {np.median(cp):.2f} s, max {cp.max():.2f} s (best wall of {args.repeats}); "
        f"load average after: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"
    )
    if not args.no_phases:
        for k, (n, s) in totals.items():
            if n:
                print(f"compiled {k}: {n} in {s:.2f} s, {n / s:.0f} /s, {1e6 * s / n:.0f} µs each")
    if prof is not None:
        prof.dump_stats(args.profile)
        print(f"profile: {args.profile}", file=sys.stderr)
    if args.save is not None:
        args.save.write_text(json.dumps(results, indent=1))
    if args.compare is not None:
        old = json.loads(args.compare.read_text())
        print("\nagainst " + str(args.compare) + ":")
        print("\n".join(compare(results, old)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
