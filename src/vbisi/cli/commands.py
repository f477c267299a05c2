"""The ``vbisi`` command: a thin layer that loads, calls the library and writes.

Exit status: 0 success; 2 bad input (one line on stderr naming the file and field, nothing
written); 1 internal error.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from vbisi.base.text import interval_text, printable  # interval_text: also importable from here
from vbisi.errors import ConvergenceError, InputError
from vbisi.io.presets import PRESETS, preset_text

_preset_text = preset_text  # the old private name (tests of other layers still use it)


def _progress(args, total: int | None, desc: str, unit: str = "it"):
    """A tqdm bar on an interactive stderr (never with --quiet); None otherwise."""
    if getattr(args, "quiet", False) or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, leave=False, file=sys.stderr)


def _info(args, message: str) -> None:
    if not getattr(args, "quiet", False):
        print(message, file=sys.stderr)


def _summary(args, message: str) -> None:
    """A command's result summary: stdout, or stderr when stdout carries --json."""
    if not getattr(args, "quiet", False):
        print(message, file=sys.stderr if getattr(args, "json", False) else sys.stdout)


def _json_out(args, doc) -> None:
    """With --json: one JSON document on stdout."""
    if getattr(args, "json", False):
        import json

        from vbisi.io.files import jsonable

        sys.stdout.write(json.dumps(jsonable(doc), indent=2, allow_nan=False) + "\n")


#: The compiled kernels each command calls first (for the first-run message). Named one by one:
#: a direct-input run never compiles the Kalman kernels, nor the bridge part for other mode
#: counts, so whole modules would read "cold" on every run.
_IDENTIFY_KERNELS = ("vbisi.inverse.compiled:_residual_one", "vbisi.inverse.compiled:_bridge_rows")


_said_compiling: list[bool] = []


def _say_if_compiling(args, modules) -> None:
    from vbisi.base.numba_cache import cache_is_cold

    if not _said_compiling and cache_is_cold(modules):
        _said_compiling.append(True)
        _info(args, "vbisi: compiling numba kernels (first run only; later runs load them from the cache)")


# ---------------------------------------------------------------------------------------------
# commands
# ---------------------------------------------------------------------------------------------


def cmd_scenario(args) -> int:
    if args.identification is not None:
        from vbisi.api import identification_text, load_scenario

        if args.identification is True:
            sc = load_scenario(None, preset=args.preset)
        else:
            sc = load_scenario(Path(args.identification))
        sys.stdout.write(
            identification_text(sc, prior_seed=args.prior_seed, prior_at_truth=args.prior_at_truth)
        )
        return 0
    sys.stdout.write(preset_text(args.preset))
    return 0


def _load_scenario(args):
    from vbisi.io.config import load_scenario
    from vbisi.io.presets import preset_scenario

    if (args.scenario is None) == (args.preset is None):
        raise InputError("give exactly one of SCENARIO.toml or --preset NAME", field="scenario")
    if args.scenario is not None:
        return load_scenario(args.scenario)
    return preset_scenario(args.preset)


def cmd_simulate(args) -> int:
    from vbisi.app.simulated import write_simulation
    from vbisi.app.workflows import simulate_scenario

    scenario = _load_scenario(args)

    from vbisi.app.workflows import scenario_gaps

    gaps = scenario_gaps(scenario)
    if gaps:  # a warning, not an error: a partial run is still a valid simulation
        print(f"vbisi: warning: this run will not cross the whole bridge: {'; '.join(gaps)}", file=sys.stderr)
    from vbisi.model.plausibility import vehicle_warnings

    v = scenario.vehicle
    for line in vehicle_warnings(v.ms, v.mu1, v.mu2):  # possible to simulate; identify refuses M < 100 kg
        print(f"vbisi: warning: {line}", file=sys.stderr)
    bar = _progress(args, None, "coupling iterations")

    def callback(it, eps):
        if bar is not None:
            bar.update(1)
            bar.set_postfix(change=f"{eps:.1e}")

    try:
        crossing = simulate_scenario(scenario, callback=callback)
    finally:
        if bar is not None:
            bar.close()
    files = write_simulation(
        args.out, crossing, prior_seed=args.prior_seed, prior_at_truth=args.prior_at_truth
    )
    out = files[0].parent
    if args.raw:
        from vbisi.cli.field import write_raw

        files += write_raw(out, crossing, args.raw_seed)
    res = crossing.result
    prior = (
        "the prior at the truth (--prior-at-truth)"
        if args.prior_at_truth
        else f"the prior drawn within +-20 % of the truth, seed {args.prior_seed}"
    )
    _summary(
        args,
        f"simulated {res.t.size} steps ({res.t[-1]:.2f} s) in {res.wall_s * 1e3:.1f} ms, "
        f"{res.iterations} coupling iterations; wrote {', '.join(str(f) for f in files)} "
        f"(identification.toml: [known] exact, {prior})",
    )
    _json_out(
        args,
        {
            "files": [str(f) for f in files],
            "n_steps": int(res.t.size),
            "duration_s": float(res.t[-1]),
            "coupling_iterations": res.iterations,
            "wall_s": res.wall_s,
            "bridge_frequencies_hz": crossing.truth()["bridge_frequencies_hz"],
        },
    )
    return 0


def _identify_with_progress(args, measurement, config):
    """Run one identification, with a progress counter (evaluations, best J) on a terminal.

    The optimizers stop on their own tolerances long before ``max_evaluations`` (the budget),
    so the counter has no total: it shows the evaluations done, their rate and the best J.
    """
    from vbisi.app.workflows import identify_runs

    _say_if_compiling(args, _IDENTIFY_KERNELS)
    bar = _progress(args, None, "identify", "eval")

    def callback(nfev, best):
        if bar is not None:
            bar.n = nfev
            bar.set_postfix_str(f"best J {best:.3e}", refresh=False)
            bar.refresh()

    try:
        return identify_runs(measurement, config, callback=callback)
    finally:
        if bar is not None:
            bar.close()


def cmd_identify(args) -> int:
    from vbisi.app.checks import check_run
    from vbisi.app.workflows import read_measurement, result_document, write_identification
    from vbisi.io.config import load_identification
    from vbisi.io.files import RUN_REQUIRED, prepare_out_dir, read_csv_columns

    read_csv_columns(args.run, RUN_REQUIRED)  # a bad run fails before the numerical modules load
    config = load_identification(args.config)
    if args.optimizer is not None:
        config.method["optimizer"] = args.optimizer
    if args.input is not None:
        config.method["input"] = args.input
    if args.max_evaluations is not None:
        if args.max_evaluations < 1:
            raise InputError("must be >= 1", field="--max-evaluations")
        config.method["max_evaluations"] = args.max_evaluations
    from vbisi.inverse.messages import in_words

    measurement = read_measurement(args.run)
    check_run(measurement, config, args.run)  # the run against [known] and [method], before any work
    result = _identify_with_progress(args, measurement, config)
    out = prepare_out_dir(args.out)
    write_identification(out, result, config, str(args.run))
    _summary(
        args,
        f"identified in {result.wall_s:.2f} s ({result.nfev} evaluations, J = {result.fun:.3e}, "
        f"{'converged' if result.success else 'NOT converged'}, {in_words(result.message)}); "
        f"{_f1_text(result)}"
        + (
            ""
            if config.bridge_measurement is None
            else f" (measured on the bridge {config.bridge_measurement['f1_hz']:.3f} "
            f"+- {config.bridge_measurement['std_hz']:.3f} Hz)"
        )
        + f"; {_fit_line(result)}; wrote {out}/result.json, road.csv, bridge.csv",
    )
    _warn_f1_far_from_prior(config, result.frequencies_hz[0])
    if args.diagnose:
        from vbisi.app.workflows import make_objective
        from vbisi.inverse.identifiability import diagnose_text

        print(diagnose_text(make_objective(measurement, config), result.x), file=_text_stream(args))
    _json_out(args, result_document(result, config, str(args.run)))
    return 0


def _f1_text(result) -> str:
    """The summary line's f1: the value, its 95 % interval, and whether the data determined it."""
    f1 = result.frequencies_hz[0]
    entry = (result.uncertainty or {}).get("derived", {}).get("f1_hz")
    if entry is None:
        return f"first bridge frequency {f1:.3f} Hz"
    text = f"first bridge frequency {f1:.3f} Hz (95 % interval {interval_text(*entry['ci95'])})"
    if entry.get("determined") is False:
        why = _undetermined_why(entry)
        text += f"; f1 not determined by this crossing: {why}; measure the bridge or add crossings"
    return text


def _undetermined_why(entry) -> str:
    """Why a quantity is not determined: the estimate is the prior's, or the data leave it wide."""
    from vbisi.inverse.result import DETERMINED_SHARE

    share = float(entry.get("prior_share", 1.0))
    why = "the estimate is mostly the prior's" if share > 0.5 else "the data leave it uncertain"
    return f"{why} (prior share {share:.2f}; determined needs <= {DETERMINED_SHARE:g})"


def _warn_f1_far_from_prior(config, f1: float) -> None:
    """One stderr line when the identified f1 is far off the prior's (a unit slip, most often)."""
    import itertools

    from vbisi.model.plausibility import beam_f1_hz, f1_prior_warning

    p = dict(zip(config.known.names, config.prior, strict=True))  # (with cu1, cu2 where identified)
    ei = [v for k, v in p.items() if k.startswith("EI")]
    # On several supports the first mode is about the longest span's (exact for equal spans).
    known = config.known
    span = (
        known.length
        if known.simply_supported
        else max(b - a for a, b in itertools.pairwise(known.support_positions))
    )
    line = f1_prior_warning(beam_f1_hz(span, ei, p["rhoA"]), float(f1))
    if line is not None:
        print(f"vbisi: warning: {line}", file=sys.stderr)


def _fit_line(result) -> str:
    """The fit check's verdict for the summary line (docs/interface.md ``fit_quality``)."""
    fit = result.extra.get("fit")
    line = "fit not checked (no noise level)" if fit is None else fit.summary()
    nuis = result.extra.get("nuisance") or {}
    labels = {"offset_m": ("position offset", "m", 3), "latency_s": ("GPS latency", "s", 3),
              "speed_scale": ("speed scale", "", 4)}  # fmt: skip
    for key, (label, unit, digits) in labels.items():
        e = nuis.get(key)
        if e is not None and e.get("std"):
            u = f" {unit}" if unit else ""
            line += f"; {label} {e['value']:+.{digits}f}{u} (+- {1.96 * e['std']:.{digits}f})"
    return line


def _text_stream(args):
    return sys.stderr if getattr(args, "json", False) else sys.stdout


def cmd_validate(args) -> int:
    import numpy as np

    from vbisi.experiments import validate as V
    from vbisi.io.files import prepare_out_dir, write_rows

    if args.seeds < 1:
        raise InputError("must be >= 1", field="--seeds")
    if args.robustness:
        return _robustness(args)
    if args.noise_sweep:
        return _noise_sweep(args)
    cases = [c for c in V.CASES if (args.kalman or not c[0])] if not args.only else []
    if args.only:
        for name in args.only:
            match = [c for c in V.CASES if V.case_name(*c) == name]
            if not match:
                raise InputError(
                    f"unknown case {name!r} (cases: {', '.join(V.case_name(*c) for c in V.CASES)})",
                    field="--only",
                )
            cases += match
    out = prepare_out_dir(args.out)
    results = []
    total = len(cases) * args.seeds
    bar = _progress(args, total, "validate", "case")
    crossings = {}
    for kf, noise in cases:
        for seed in range(args.seeds):
            key = (noise, seed)
            if key not in crossings:
                from vbisi.app.workflows import simulate_scenario

                crossings[key] = simulate_scenario(V.paper_scenario(noise, noise_seed=seed))
            c = V.run_case(
                kf,
                noise,
                seed,
                optimizer=args.optimizer,
                max_evaluations=args.max_evaluations,
                crossing=crossings[key],
            )
            results.append(c)
            if bar is not None:
                bar.update(1)
            _info(
                args,
                f"{V.case_name(kf, noise):>18} seed {seed}: max|ratio-1| "
                f"{np.max(np.abs(c.ratios - 1)):.3g}, median {np.median(np.abs(c.ratios - 1)):.3g}, "
                f"f1 ratio {c.f1_ratio:.4f}, road error {100 * c.road_error:.2f} %, "
                f"{c.nfev} evaluations, {c.wall_s:.1f} s",
            )
    if bar is not None:
        bar.close()
    write_rows(out / "table4.csv", V.table_rows(results))
    _validate_figures(out, results)
    _info(args, f"wrote {out}/table4.csv and figures")
    return 0


def _robustness(args) -> int:
    from vbisi.experiments import robustness as R
    from vbisi.io.files import prepare_out_dir

    if args.workers < 1:
        raise InputError("must be >= 1", field="--workers")
    if args.grid_seed < 0:
        raise InputError("must be >= 0", field="--grid-seed")
    try:  # names checked before the output folder is made
        grid = R.sessions(args.quick, args.grid_seed, args.bridges)
    except ValueError as exc:
        raise InputError(str(exc), field="--bridges") from None
    out = prepare_out_dir(args.out)
    bar = _progress(args, len(grid), "robustness", "session")

    def callback(row):
        if bar is not None:
            bar.update(1)

    budget = None if args.max_evaluations == 20000 else args.max_evaluations
    doc = R.run(
        out, quick=args.quick, workers=args.workers, max_evaluations=budget, callback=callback,
        prior_draw=args.prior_draw, seed=args.grid_seed, bridges=args.bridges,
    )  # fmt: skip
    if bar is not None:
        bar.close()
    if not args.quiet:
        print(doc["markdown"])
    _info(
        args, f"{doc['sessions']} sessions in {doc['wall_s']:.0f} s; wrote {out}/robustness.csv, .json, .md"
    )
    return 0


def _noise_sweep(args) -> int:
    from vbisi.experiments import sweep as S
    from vbisi.io.files import atomic_write_text, prepare_out_dir, write_rows

    estimators = args.estimators or list(S.ESTIMATORS)
    for name in estimators:
        if name not in S.ESTIMATORS:
            raise InputError(
                f"unknown estimator {name!r} (estimators: {', '.join(S.ESTIMATORS)})", field="--estimators"
            )
    levels = S.LEVELS
    if args.levels:
        levels = tuple("paper" if v == "paper" else _fraction(v) for v in args.levels)
    out = prepare_out_dir(args.out)
    total = len(levels) * args.seeds * len(estimators)
    bar = _progress(args, total, "noise sweep", "fit")

    def callback(row):
        if bar is not None:
            bar.update(1)
        else:
            _info(
                args,
                f"{row['estimator']:>13} {row['level']:>14} seed {row['seed']}: median |ratio-1| "
                f"{row['median_abs_error']:.3f}, f1 error {100 * row['f1_error']:+.2f} %",
            )

    try:
        rows = S.run_sweep(
            estimators, levels, args.seeds, max_evaluations=args.max_evaluations, callback=callback
        )
    finally:
        if bar is not None:
            bar.close()
    summary = S.summarise(rows)
    write_rows(out / "noise_sweep.csv", rows)
    write_rows(out / "noise_sweep_summary.csv", summary)
    table = S.format_table(summary)
    atomic_write_text(out / "noise_sweep.md", table + "\n")
    from vbisi.present import plots

    numeric = [lv for lv in levels if lv != "paper" and float(lv) > 0]
    for key, ylabel, fname in (
        ("median_abs_error", "median |identified/true - 1|", "noise_sweep_params.png"),
        ("f1_abs_error_median", "|f1 error| (median over seeds)", "noise_sweep_f1.png"),
    ):
        series = {}
        for est in estimators:
            series[est] = [
                next(e[key] for e in summary if e["estimator"] == est and e["level"] == S.level_label(lv))
                for lv in numeric
            ]
        if numeric:
            fig = plots.figure_error_vs_noise(
                [100 * float(v) for v in numeric],
                series,
                ylabel=ylabel,
                xlabel="acceleration noise, % of each channel's RMS",
                title="Paper case, one crossing, prior at truth x U(0.8, 1.2)",
            )
            plots.save_figure(fig, out / fname)
    if not args.quiet:
        print(table)
    _info(args, f"wrote {out}/noise_sweep.csv, noise_sweep_summary.csv, noise_sweep.md and figures")
    return 0


def _fraction(text: str) -> float:
    try:
        value = float(text.rstrip("%")) / (100.0 if text.endswith("%") else 1.0)
    except ValueError:
        raise InputError(
            f"not a noise level: {text!r} (a fraction like 0.05, '5%' or 'paper')", field="--levels"
        ) from None
    if not 0 <= value < 10:
        raise InputError(f"must be in [0, 10), got {value}", field="--levels")
    return value


def _validate_figures(out: Path, results) -> None:
    from vbisi.experiments import validate as V
    from vbisi.present import plots

    first = [c for c in results if c.seed == 0]
    for c in first:
        r = c.result.road
        fig = plots.figure_roads(
            r.x,
            r.R1,
            r.R2,
            x_true=r.x,
            R_true=c.true_road,
            title=f"Road under front and rear axle: {V.case_name(c.kalman, c.noise)}",
            bridge_length=c.result.beam.length,
        )
        plots.save_figure(fig, out / f"road_{V.case_name(c.kalman, c.noise)}.png")
    by_case = {V.case_name(c.kalman, c.noise): c.ratios for c in first}
    fig = plots.figure_parameter_ratios(
        list(first[0].result.names), by_case, title="Identified / true (paper Table 4 cases)"
    )
    plots.save_figure(fig, out / "table4.png")


def cmd_bench(args) -> int:
    from vbisi.experiments import bench

    return bench.run(
        repeats=args.repeats, quick=args.quick, cold=args.cold, batch=args.batch, commands=args.commands
    )


def cmd_demo(args) -> int:
    import tomllib

    from vbisi.api import identification_text
    from vbisi.app.workflows import (
        read_measurement,
        simulate_scenario,
        write_crossing,
        write_identification,
    )
    from vbisi.experiments.validate import paper_scenario
    from vbisi.inverse.result import DETERMINED_SHARE
    from vbisi.io.config import parse_identification
    from vbisi.io.files import atomic_write_text, prepare_out_dir
    from vbisi.model.params import pack, unpack

    if args.exact and args.noise:
        raise InputError("--exact is noise-free data: give --exact or --noise, not both", field="--noise")
    noise = not args.exact
    at_truth = args.exact or args.prior_at_truth
    t0 = time.perf_counter()
    out = prepare_out_dir(args.out)
    _say_if_compiling(args, _IDENTIFY_KERNELS)
    scenario = paper_scenario(noise, noise_seed=args.seed)
    crossing = simulate_scenario(scenario)
    write_crossing(out, crossing)
    _info(
        args,
        f"[1/3] simulated the paper's case ({crossing.result.t.size} steps, "
        f"{crossing.result.wall_s * 1e3:.0f} ms), "
        f"{'with the paper sensor noise' if noise else 'noise-free (--exact)'}: {out}/run.csv, truth.json",
    )
    id_text = identification_text(
        scenario, prior_seed=args.seed, prior_at_truth=at_truth, demo_prior=not at_truth
    )
    id_text = id_text.replace("seed = 0", f"seed = {args.seed}")
    atomic_write_text(out / "identification.toml", id_text)
    config = parse_identification(tomllib.loads(id_text), str(out / "identification.toml"))
    measurement = read_measurement(out / "run.csv")
    result = _identify_with_progress(args, measurement, config)
    write_identification(out, result, config, str(out / "run.csv"))
    prior_note = _demo_prior_note(args, at_truth)
    _info(
        args,
        f"[2/3] identified 19 parameters with {result.optimizer} in {result.wall_s:.2f} s "
        f"({result.nfev} evaluations) from {prior_note}: {out}/result.json, road.csv, bridge.csv",
    )
    from vbisi.present.report import write_report

    t_report = time.perf_counter()
    write_report(out, out / "report.html", run_csv=out / "run.csv", truth_json=out / "truth.json")
    _info(args, f"[3/3] report ({time.perf_counter() - t_report:.1f} s): {out}/report.html")
    from vbisi.model.bridge import natural_frequencies

    truth = dict(zip(result.names, pack(scenario.vehicle, scenario.beam), strict=True))
    truth["f1_hz"] = float(natural_frequencies(scenario.beam, 1)[0])
    prior = dict(zip(result.names, config.prior, strict=True))
    prior["f1_hz"] = float(natural_frequencies(unpack(config.prior, config.known)[1], 1)[0])
    table, determined, covered = _demo_table(result, truth, prior)
    if not args.quiet:
        print(table)
        n = len(result.names)
        print(
            f"{determined} of {n} parameters determined by the data (prior share <= {DETERMINED_SHARE:g}); "
            f"the 95 % intervals of {covered} of {n} cover the truth" + _demo_f1_words(result, truth["f1_hz"])
        )
        print(f"(identified from {prior_note})")
        print(f"demo finished in {time.perf_counter() - t0:.1f} s; open {out}/report.html")
    return 0


def _demo_prior_note(args, at_truth: bool) -> str:
    from vbisi.app.simulated import DEMO_BRIDGE_OFFSET, PRIOR_SPREAD

    if args.exact:
        return "the prior at the truth (--exact: the paper's Table 4 noise-free setting, optimistic)"
    if at_truth:
        return "the prior at the truth (--prior-at-truth, the paper's Table 4 setting: optimistic)"
    lo, hi = DEMO_BRIDGE_OFFSET
    return (
        f"a prior with the truck within +-{100 * PRIOR_SPREAD:.0f} % of the truth and the bridge "
        f"{100 * lo:.0f}-{100 * hi:.0f} % off (seed {args.seed}; --exact for the paper's noise-free setting "
        "with the prior at the truth)"
    )


def _demo_entry(result, name: str) -> dict:
    unc = result.uncertainty or {}
    group = "derived" if name == "f1_hz" else "parameters"
    return (unc.get(group) or {}).get(name) or {}


def _demo_table(result, truth: dict, prior: dict) -> tuple[str, int, int]:
    """The demo's table (truth, prior, estimate, interval, covered, prior share) and its counts."""
    from vbisi.base.text import interval_ends

    head = ("parameter", "true", "prior", "identified", "ratio", "95 % interval", "covered", "prior share")
    widths = (10, 11, 11, 11, 7, 25, 7, 15)
    lines = [" ".join(f"{h:>{w}}" for h, w in zip(head, widths, strict=True))]
    determined = covered = 0
    values = dict(zip(result.names, result.x, strict=True))
    values["f1_hz"] = float(result.frequencies_hz[0])
    for name in [*result.names, "f1_hz"]:
        t, x = truth[name], values[name]
        e = _demo_entry(result, name)
        ci = e.get("ci95")
        if ci and None not in ci:
            lo, hi = interval_ends(float(ci[0]), float(ci[1]), 4)
            iv, inside = f"{lo} .. {hi}", float(ci[0]) <= t <= float(ci[1])
        else:
            iv, inside = "-", None
        share = e.get("prior_share")
        share_text = (
            "-" if share is None else f"{share:.2f}" + ("" if e.get("determined", True) else " (prior's)")
        )
        if name != "f1_hz":
            determined += bool(e.get("determined"))
            covered += bool(inside)
        p = prior.get(name)
        cells = (
            "f1 [Hz]" if name == "f1_hz" else name,
            f"{t:.5g}",
            "" if p is None else f"{p:.5g}",
            f"{x:.5g}",
            f"{x / t:.4f}",
            iv,
            "-" if inside is None else ("yes" if inside else "NO"),
            share_text,
        )
        lines.append(" ".join(f"{c:>{w}}" for c, w in zip(cells, widths, strict=True)))
    return "\n".join(lines), determined, covered


def _demo_f1_words(result, f1_true: float) -> str:
    e = _demo_entry(result, "f1_hz")
    ci = e.get("ci95")
    if not ci or None in ci:
        return ""
    inside = float(ci[0]) <= f1_true <= float(ci[1])
    how = "determined" if e.get("determined") else f"not determined: {_undetermined_why(e)}"
    return f"; f1 {how}, its interval {'covers' if inside else 'MISSES'} the truth"


# ---------------------------------------------------------------------------------------------
# parser
# ---------------------------------------------------------------------------------------------


class UsageError(Exception):
    """A command line argparse rejects (unknown option, bad value): exit status 2, one line."""


class Parser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose errors are one line, not a usage block.

    :meth:`error` raises :class:`UsageError` (mapped to exit status 2 by :func:`main`) instead
    of printing the usage and exiting; subcommand parsers inherit it (``add_subparsers``
    makes them of the parser's own class).
    """

    def error(self, message: str):
        raise UsageError(f"{self.prog}: {message} (see `{self.prog} --help`)")


def _prior_arguments(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--prior-seed", type=int, default=0, help=f"seed of the prior drawn for {what} (default 0)"
    )
    p.add_argument(
        "--prior-at-truth",
        action="store_true",
        help=f"put the truth itself as the prior of {what} (the paper's Table 4 setting; optimistic)",
    )


def add_bench_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``vbisi bench`` (here, not in :mod:`vbisi.experiments.bench`, which imports numba)."""
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats per measurement (>= 3)")
    parser.add_argument(
        "--quick", action="store_true", help="skip identify, scaling and the Kalman exact path"
    )
    parser.add_argument(
        "--cold", action="store_true", help="also time numba's compilation in a fresh process"
    )
    parser.add_argument("--batch", type=int, default=20, help="theta per call for the several-theta rate")
    parser.add_argument(
        "--commands",
        action="store_true",
        help="only time whole commands (vbisi --help, scenario, an error exit, simulate, demo: "
        "first run with an empty compilation cache and later runs) in fresh processes",
    )
    return parser


def bench_parser() -> argparse.ArgumentParser:
    """The stand-alone parser of the benchmark (``python benchmarks/bench_objective.py``)."""
    from vbisi.experiments import bench

    return add_bench_arguments(
        argparse.ArgumentParser(prog="vbisi bench", description=bench.__doc__.splitlines()[0])
    )


def bench_main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` with :func:`bench_parser` and run the benchmark; returns the exit status."""
    return cmd_bench(bench_parser().parse_args(argv))


def _add_simulate(sub) -> None:
    """``vbisi simulate``'s parser."""
    p = sub.add_parser(
        "simulate",
        help="simulate a vehicle crossing a bridge",
        description="Simulate a scenario (TOML, see `vbisi scenario`) and write "
        "DIR/run.csv (time histories) and DIR/truth.json (resolved parameters, "
        "bridge frequencies, coupling iterations, wall time).",
    )
    p.add_argument("scenario", nargs="?", type=Path, help="scenario TOML file")
    p.add_argument("--preset", choices=PRESETS, help="use a built-in scenario instead of a file")
    p.add_argument("--out", required=True, type=Path, help="output folder (created if needed)")
    p.add_argument(
        "--raw",
        action="store_true",
        help="also write the raw field-logger layout (tilted tri-axial sensors at their own "
        "rates, engine harmonic, GPS, bridge accelerometer, profiler, session.toml) for "
        "`vbisi preprocess`",
    )
    p.add_argument("--raw-seed", type=int, default=0, help="seed of the raw-log synthesis (default 0)")
    _prior_arguments(p, "DIR/identification.toml")
    p.add_argument(
        "--json", action="store_true", help="print one JSON document on stdout (files, steps, time)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress or summary")
    p.set_defaults(func=cmd_simulate)


def _add_scenario(sub) -> None:
    """``vbisi scenario``'s parser."""
    p = sub.add_parser(
        "scenario",
        help="print a commented scenario template",
        description="Print a commented scenario TOML to edit and pass to `vbisi simulate`.",
    )
    p.add_argument(
        "--preset",
        choices=PRESETS,
        default="paper",
        help="paper: the paper's Table 2 case; truck: a realistic two-axle truck",
    )
    p.add_argument(
        "--identification",
        nargs="?",
        const=True,
        default=None,
        metavar="SCENARIO.toml",
        help="print an identification TOML for `vbisi identify` instead, for the preset or for "
        "SCENARIO.toml: [known] exact, the prior drawn within +-20 %% of the scenario's values",
    )
    _prior_arguments(p, "the identification TOML")
    p.set_defaults(func=cmd_scenario)


def _add_identify(sub) -> None:
    """``vbisi identify``'s parser."""
    p = sub.add_parser(
        "identify",
        help="identify vehicle, bridge and road from one crossing",
        description="Identify the 19 vehicle and bridge parameters and the road under both axles "
        "from a run CSV (t, x1, x2, acc_s1, acc_s2, acc_u1, acc_u2) and an identification TOML "
        "([known], [prior]; optional [method], [nuisance], [kalman], [physics], "
        "[bridge_measurement]; `vbisi scenario --identification` prints one to edit). Units: s, m, "
        "m/s^2. A run.json beside the run (from `vbisi preprocess`) gives its noise levels, GPS "
        "uncertainty and the engine lines whose residue is fitted out ([method] engine_lines). "
        "Writes DIR/result.json, DIR/road.csv and DIR/bridge.csv.",
    )
    p.add_argument("run", type=Path, help="run CSV (as written by `vbisi simulate` or `vbisi preprocess`)")
    p.add_argument("--config", required=True, type=Path, help="identification TOML file (units: SI)")
    p.add_argument("--out", required=True, type=Path, help="output folder (created if needed)")
    p.add_argument(
        "--optimizer",
        choices=("robust", "least-squares", "nelder-mead", "multistart", "differential-evolution"),
        help="override [method] optimizer",
    )
    p.add_argument("--input", choices=("direct", "kalman"), help="override [method] input")
    p.add_argument("--max-evaluations", type=int, help="override [method] max_evaluations")
    p.add_argument(
        "--diagnose",
        action="store_true",
        help="print the identifiability report (Jacobian singular values, weakest combinations)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print result.json's document on stdout (the summary then goes to stderr)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=cmd_identify)


def _add_validate(sub) -> None:
    """``vbisi validate``'s parser."""
    p = sub.add_parser(
        "validate",
        help="rerun the paper's numerical validation (Table 4)",
        description="Rerun the paper's Sec. 5 validation end to end: the Table 2 case at 8.1 m/s, "
        "~5 s, identified without and with the Kalman filter, without and with noise "
        "(sqrt of Table 3's R for the acceleration channels). Starts at truth x U(0.8, 1.2). "
        "Writes DIR/table4.csv (identified / true per parameter and case, with the paper's own "
        "row beside each) and PNG figures of the road under both axles.",
    )
    p.add_argument("--out", required=True, type=Path, help="output folder (created if needed)")
    p.add_argument("--seeds", type=int, default=1, help="noise and start seeds per case (default 1)")
    p.add_argument(
        "--optimizer",
        default="least-squares",
        choices=("robust", "least-squares", "nelder-mead", "multistart", "differential-evolution"),
        help="optimizer (default: vbisi's least-squares; the paper used nelder-mead with 1000 updates)",
    )
    p.add_argument("--max-evaluations", type=int, default=20000, help="evaluation budget per case")
    p.add_argument(
        "--no-kalman",
        dest="kalman",
        action="store_false",
        help="skip the two (slower) Kalman-filter cases",
    )
    p.add_argument(
        "--only",
        nargs="+",
        metavar="CASE",
        help="run only these cases: direct-noise-free, direct-noise, kalman-noise-free, kalman-noise",
    )
    p.add_argument(
        "--noise-sweep",
        action="store_true",
        help="instead of Table 4: every estimator at noise levels 0, 0.1, 1, 5, 20 %% of each "
        "channel's RMS and the paper's absolute level; writes noise_sweep.csv/.md and figures",
    )
    p.add_argument(
        "--estimators",
        nargs="+",
        metavar="NAME",
        help="with --noise-sweep: paper-direct, paper-kalman, map-direct, map-kalman, prior",
    )
    p.add_argument(
        "--levels",
        nargs="+",
        metavar="LEVEL",
        help="with --noise-sweep: noise levels (fractions, 'N%%' or 'paper')",
    )
    p.add_argument(
        "--robustness",
        action="store_true",
        help="instead of Table 4: the robustness benchmark on data from the independent generator "
        "(4 vehicles x 3 bridges x 4 perturbation sets, prior within +-20 %%; docs/robustness.md); "
        "writes robustness.csv/.json/.md and caches the sessions in DIR/sessions",
    )
    p.add_argument(
        "--prior-draw",
        choices=("within20", "off20-30"),
        default="within20",
        help="with --robustness: each session's prior within +-20 %% of the truth (default), or 20-30 %% "
        "off it (every parameter but the stiffnesses by 1 +- U(0.2, 0.3), the EIs by a common such "
        "factor times U(0.95, 1.05))",
    )
    p.add_argument(
        "--bridges",
        nargs="+",
        metavar="NAME",
        help="with --robustness: these bridges instead of the grid's three (L30-3.05Hz, L20-6.0Hz, "
        "L30.9-18.6Hz), or bridges on other supports: 2x20m (two continuous 20 m spans), "
        "L30-bearings (1e10 N/m end bearings), L30-bearings1e9 (docs/robustness.md)",
    )
    p.add_argument(
        "--grid-seed",
        type=int,
        default=0,
        metavar="N",
        help="with --robustness: another draw of the grid's sessions (roads, noise, priors; default 0)",
    )
    p.add_argument("--quick", action="store_true", help="with --robustness: 3 sessions (< 1 minute)")
    p.add_argument("--workers", type=int, default=1, help="with --robustness: processes (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=cmd_validate)


def _add_demo(sub) -> None:
    """``vbisi demo``'s parser."""
    p = sub.add_parser(
        "demo",
        help="simulate the paper's case with sensor noise, identify it, write a report",
        description="The main job in one command, as a user would see it: simulate the paper's "
        "numerical case with its sensor noise, identify its 19 parameters and the road with "
        "vbisi's default method from a prior off the truth (the truck within +-20 %, the bridge "
        "20-30 % off, seeded), and write a report (DIR/report.html with the parameter table "
        "against the truth, intervals and whether they cover it, road profiles and bridge "
        "frequency; plus run.csv, truth.json, identification.toml, result.json, road.csv, "
        "bridge.csv). The table printed says, for every parameter, its 95 % interval, whether it "
        "covers the truth and how much of it is the prior's.",
    )
    p.add_argument("--out", type=Path, default=Path("vbisi-demo"), help="output folder (default vbisi-demo)")
    p.add_argument(
        "--exact",
        action="store_true",
        help="the paper's exact setting: noise-free accelerations and the prior at the truth "
        "(Table 4's noise-free row; optimistic)",
    )
    p.add_argument(
        "--noise",
        action="store_true",
        help="the paper's sensor noise (sqrt of Table 3's R) on the accelerations: the default "
        "now, accepted for older scripts",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the prior draw, the start and the noise")
    p.add_argument(
        "--prior-at-truth",
        action="store_true",
        help="use the truth as the prior (the paper's Table 4 setting; optimistic) instead of the "
        "demo's prior off the truth",
    )
    p.add_argument("--quiet", action="store_true", help="print nothing")
    p.set_defaults(func=cmd_demo)


def _add_bench(sub) -> None:
    """``vbisi bench``'s parser."""
    p = sub.add_parser(
        "bench",
        help="benchmark the objective, the simulator and identify",
        description="Print a table on this machine: objective evaluations/s (plain NumPy, compiled, "
        "several theta per call; direct and Kalman input) against a plain per-step reference loop, "
        "scaling over element count and record length, simulation and identify wall times, peak "
        "memory. Medians of several repeats.",
    )
    add_bench_arguments(p)
    p.set_defaults(func=cmd_bench)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``vbisi`` command (light: no numerical module is imported)."""
    from vbisi import __version__

    parser = Parser(
        prog="vbisi",
        description="Drive-by bridge monitoring: simulate and identify the vehicle-bridge system "
        "(VBISI) from a vehicle's accelerations.",
    )
    parser.add_argument("--version", action="version", version=f"vbisi {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    from vbisi.cli.batch import add_commands as add_batch_commands
    from vbisi.cli.field import add_commands as add_field_commands
    from vbisi.cli.monitor import add_commands as add_monitor_commands
    from vbisi.cli.report import add_commands as add_report_commands

    # the order of `vbisi --help`
    _add_simulate(sub)
    _add_scenario(sub)
    _add_identify(sub)
    add_report_commands(sub)
    add_field_commands(sub)  # preprocess, bridge-frequency
    add_batch_commands(sub)
    add_monitor_commands(sub)
    _add_validate(sub)
    _add_demo(sub)
    _add_bench(sub)
    return parser


_OUT_IS_FILE = {"report"}
"""Commands whose ``--out`` names a file (the others name a folder)."""


def _check_output(args) -> None:
    """Fail before any work when the command's ``--out`` cannot be written (nothing created)."""
    from vbisi.io.files import check_writable

    out = getattr(args, "out", None)
    command = getattr(args, "command", None)
    if command == "report" and out is None and getattr(args, "result_dir", None) is not None:
        out = Path(args.result_dir) / "report.html"
        if not Path(args.result_dir).is_dir():
            return  # the report names the missing folder itself
    if out is not None:
        # simulate-life's OUT is positional: name it as its usage line does
        field = "OUT" if getattr(args, "monitor_command", None) == "simulate-life" else "--out"
        is_file = command in _OUT_IS_FILE or getattr(args, "out_is_file", False)
        check_writable(out, is_file=is_file, field=field)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``vbisi`` command; returns the exit status.

    0 success; 2 bad input (a bad command line, file or value, or an output that cannot be
    written: one line on stderr, nothing written); 3 a batch in which some runs failed;
    1 an internal error; 130 interrupted. See docs/guarantees.md.
    """
    import warnings

    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # named by the subcommand's parser, not the top one
            prog = f"{parser.prog} {args.command}" if getattr(args, "command", None) else parser.prog
            raise UsageError(f"{prog}: unrecognized arguments: {' '.join(extra)} (see `{prog} --help`)")
    except UsageError as exc:
        print(f"vbisi: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help and --version: 0
        return int(exc.code or 0)
    from vbisi.base.blas import pin_one_thread  # (stdlib only: the command stays light)

    # vbisi's parallelism is across runs and starts: a fresh command's BLAS gets one thread
    # unless the user set a count (docs/speed.md), so no run-time limit need scan libraries
    pin_one_thread(os.environ)
    start = time.perf_counter()
    try:
        # No RuntimeWarning (overflow, invalid value) reaches the terminal: bad data are
        # rejected before the numerical work, and what is left is reported by result.
        with warnings.catch_warnings():  # (numpy's floating-point warnings are RuntimeWarnings)
            warnings.simplefilter("ignore", RuntimeWarning)
            _check_output(args)
            return int(args.func(args) or 0)
    except InputError as exc:
        print(f"vbisi: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (`vbisi ... | head`): nothing to report
        try:  # keep Python's exit flush from raising it again
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 141
    except OSError as exc:  # an output that could not be written (or an input read)
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"vbisi: error: {_one_line(f'{where}{exc.strerror or exc}')}", file=sys.stderr)
        return 2
    except ConvergenceError as exc:
        print(f"vbisi: error: {_one_line(str(exc))}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"vbisi: interrupted after {time.perf_counter() - start:.1f} s", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal error: say so, with the traceback for a bug report
        import traceback

        traceback.print_exc()
        print(f"vbisi: internal error: {exc.__class__.__name__}: {exc}", file=sys.stderr)
        return 1


def _one_line(text: str) -> str:
    """A message as one line with nothing that acts on a terminal (names in it come from inputs)."""
    return printable(" ".join(str(text).split()))
