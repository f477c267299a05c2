"""``vbisi preprocess`` and ``vbisi bridge-frequency``: field-data commands (a thin edge).

Wire into the main parser with ``add_commands(sub)`` where ``sub`` is the object returned by
``parser.add_subparsers(...)``. Each command loads, validates everything, computes, and only
then writes (each file atomically); bad input raises :class:`~vbisi.errors.InputError`, which
the CLI maps to exit status 2.

:func:`write_raw` is the hook of ``vbisi simulate --raw``: it turns a simulated crossing into a
raw session folder (see :func:`vbisi.synth.synthesize_raw`).
"""

from __future__ import annotations

import dataclasses
import io as _io
import json
import math
import sys
import textwrap
from pathlib import Path
from typing import Any

from vbisi.base.text import interval_text
from vbisi.errors import InputError

__all__ = ["add_commands", "cmd_bridge_frequency", "cmd_preprocess", "write_raw"]


def _info(args, message: str) -> None:
    if not getattr(args, "quiet", False):
        print(message, file=sys.stderr)


def write_raw(out: Path, crossing, seed: int) -> list[Path]:
    """Write a raw field session synthesised from a simulated crossing.

    Parameters
    ----------
    out : Path
        Folder (created if needed).
    crossing : vbisi.app.workflows.Crossing
    seed : int
        Seed of every random choice of the synthesis (tilts, noise, clocks, GPS error).

    Returns
    -------
    list of Path
        ``acc_body_front.csv``, ``acc_body_rear.csv``, ``acc_axle_front.csv``,
        ``acc_axle_rear.csv``, ``gps.csv``, ``bridge_acc.csv``, ``profiler.csv``,
        ``synthesis.json`` and ``session.toml`` (last), all in ``out``.
    """
    import numpy as np

    from vbisi.io.sessions import write_session
    from vbisi.synth import synthesize_raw

    session = synthesize_raw(crossing, np.random.default_rng(seed))
    return write_session(Path(out), session)


# ---------------------------------------------------------------------------------------------
# preprocess
# ---------------------------------------------------------------------------------------------


def _bridge_summary(session, result=None) -> dict[str, Any]:
    """summary.json's ``bridge_frequency``: every crossing's free vibration, combined.

    With the preprocessed crossings the segments come from their entry and exit times (the
    free one never holds an axle); the top-level keys of the first record's half-power estimate
    are kept, ``f1_hz``/``std_hz`` are the combined free-decay fit.
    """
    from vbisi.field.modal import analyse_bridge_record, combine_records

    if session.bridge_acc is None:
        return {}
    log = session.bridge_acc
    crossings = sorted((r.t_enter, r.t_exit) for r in result.runs) if result is not None else []
    crossings = [c for c in crossings if log.t[0] <= c[1] < log.t[-1]]
    recs = []
    try:
        if crossings:
            for i, (te, tx) in enumerate(crossings):
                t_end = crossings[i + 1][0] if i + 1 < len(crossings) else None
                recs.append(analyse_bridge_record(log.t, log.az, t_enter=te, t_exit=tx, t_end=t_end))
        else:
            recs.append(analyse_bridge_record(log.t, log.az))
    except InputError as exc:
        return {"bridge_frequency": {"file": log.source, "error": exc.reason}}
    summary = combine_records(recs, [f"crossing {i + 1}" for i in range(len(recs))])
    first = recs[0]
    doc = {
        "file": log.source,
        **first.peak.to_dict(),
        "free_segment_s": list(first.free_segment),
        "forced_segment_s": None if first.forced_segment is None else list(first.forced_segment),
        "forced_frequency_hz": first.forced_frequency_hz,
        **summary.to_dict(diagram=False),
    }
    return {"bridge_frequency": doc}


def _positions_text(run) -> str:
    """What a crossing's positions come from, for its line of ``vbisi preprocess``."""
    test = run.checks.get("axle_delay_test") if run.checks else None
    if not test or "kept" not in test:
        return ""
    level = f"{100 * test['false_alarm']:g} % false alarm"
    source = run.checks.get("positions_from", "GPS")
    if test["kept"]:
        return (
            f"; positions from {source} ({test['delays']} of {test['windows']} windows "
            f"significant at {level})"
        )
    return (
        f"; positions from {source}: axle delays dropped, not significant at {level} "
        f"({test['reason']}; {test['significant']} of {test['windows']} windows)"
    )


def cmd_preprocess(args) -> int:
    """``vbisi preprocess SESSION.toml --out DIR``."""
    import numpy as np

    from vbisi.field import preprocess
    from vbisi.io.files import prepare_out_dir
    from vbisi.io.sessions import load_session_spec, read_session, write_preprocess

    spec = load_session_spec(args.session)
    session = read_session(spec)
    result = preprocess(session)
    meta = spec.meta
    times = [meta.time_at(run.t_enter) for run in result.runs]  # an epoch out of range fails here
    extra = _bridge_summary(session, result)
    if session.profiler is not None:
        x = session.profiler[0]
        extra["profiler"] = {"x_range": [float(x[0]), float(x[-1])], "samples": int(x.size)}
    out = prepare_out_dir(args.out)
    files = write_preprocess(out, result, session, extra, meta)
    lines = [
        f"{len(result.runs)} crossing(s) in {args.session}; stationary "
        f"{result.stationary[0]:.2f}..{result.stationary[1]:.2f} s "
        f"({'detected' if result.stationary_detected else 'given'}); GPS fit residual "
        f"{result.gps['fit_residual_rms_m']:.2f} m"
    ]
    for i, (run, when) in enumerate(zip(result.runs, times, strict=True), start=1):
        way = "entrance->exit (direction 1)" if run.direction > 0 else "exit->entrance (direction -1)"
        lines.append(
            f"  crossing {i}: t = {run.t_start:.2f} s, {run.t[-1]:.2f} s, "
            f"{np.mean(run.speed):.2f} m/s, x1 {run.x[0, 0]:.1f}..{run.x[-1, 0]:.1f} m, {way}"
            + (f", entered {when}" if when is not None else "")
            + _positions_text(run)
        )
    if meta.clock_epoch is None and result.runs:
        lines.append(
            "  no crossing times: crossing.json has none without [session] clock_epoch (the UTC "
            f"date-time of the GPS clock's t = 0) in {args.session}; `vbisi monitor add --time` "
            "gives one instead"
        )
    lines.append(f"wrote {', '.join(str(f) for f in files)}")
    if not args.quiet:  # the command's summary: stdout (docs/interface.md)
        print("\n".join(lines))
    return 0


# ---------------------------------------------------------------------------------------------
# bridge-frequency
# ---------------------------------------------------------------------------------------------


def _spectrum_png(res, source: str, ssi=None, *, title: str, f1: float | None = None) -> bytes:
    """The first record's spectra (and SSI diagram) titled with the printed answer, f1 marked."""
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 6.5 if ssi is not None else 4.0), dpi=110)
    ax = fig.add_subplot(2 if ssi is not None else 1, 1, 1)
    fmax = min(float(res.f[-1]), 3.0 * max(res.frequency_hz, f1 or 0.0) + 5.0)
    keep = (res.f > 0) & (res.f <= fmax)
    ax.semilogy(res.f[keep], res.psd[keep], label="free vibration")
    if res.f_forced is not None:
        kf = (res.f_forced > 0) & (res.f_forced <= fmax)
        ax.semilogy(res.f_forced[kf], res.psd_forced[kf], alpha=0.6, label="forced")
    if f1 is not None:
        ax.axvline(f1, color="k", lw=0.8, ls="--", label="f1")
    top = float(np.max(res.psd[keep]))
    if res.f_forced is not None:
        top = max(top, float(np.max(res.psd_forced[kf])))
    ax.set_ylim(top * 1e-6, top * 10)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("PSD [(m/s$^2$)$^2$/Hz]")
    ax.set_title(textwrap.fill(f"{Path(source).name}: {title}", 100), fontsize=8)
    ax.legend(fontsize=8)
    if ssi is not None:
        d = ssi.diagram
        ax2 = fig.add_subplot(2, 1, 2, sharex=ax)
        inb = d.frequency_hz <= fmax
        ax2.plot(
            d.frequency_hz[inb & ~d.stable], d.order[inb & ~d.stable], "x", ms=3, color="0.6", label="pole"
        )
        ax2.plot(
            d.frequency_hz[inb & d.stable], d.order[inb & d.stable], "o", ms=3, color="C3", label="stable"
        )
        if f1 is not None:
            ax2.axvline(f1, color="k", lw=0.8, ls="--")
        ax2.set_xlabel("frequency [Hz]")
        ax2.set_ylabel("model order")
        ax2.set_title(f"SSI-cov stabilisation diagram ({ssi.block_rows} block rows)", fontsize=9)
        ax2.legend(fontsize=8)
    fig.tight_layout()
    buf = _io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _fmt(v, spec: str) -> str:
    return "-" if v is None or not math.isfinite(v) else format(v, spec)


def _answer(summary) -> str:
    """The one answer of ``bridge-frequency``: printed, the figure's title and JSON ``answer``."""
    n, total = len(summary.records) - len(summary.left_out), len(summary.records)
    head = f"{n} of {total} record{'s' if total != 1 else ''} combined"
    if summary.left_out:
        head += "; left out: " + ", ".join(f"{lab} ({why})" for lab, why in summary.left_out)
    fr = summary.frequency
    if fr is None:
        return f"{head}: no f1"
    lo, hi = fr.interval
    text = f"{head}: f1 = {fr.mean:.4f} +- {fr.std:.4f} Hz (95 % {interval_text(lo, hi, 4)}"
    text += f", between-record sd {fr.tau:.4f})" if fr.n > 1 else ")"
    if summary.damping is not None:
        text += f", damping {summary.damping.mean:.4f} +- {summary.damping.std:.4f}"
    return text


def _table(summary, shift: dict | None) -> str:
    rows = [
        f"{'record':<28} {'segment':<15} {'t0 [s]':>9} {'t1 [s]':>9} {'f [Hz]':>9} {'+- [Hz]':>8} "
        f"{'zeta':>8} {'+-':>7} {'method':<15}"
    ]
    for lab, rec in zip(summary.labels, summary.records, strict=True):
        for est in (rec.fit, None if rec.ssi is None else rec.ssi.estimate):
            if est is None:
                continue
            std = est.frequency_std_hz if est.method == "free-decay-fit" else None
            zstd = est.damping_std if est.method == "free-decay-fit" else None
            rows.append(
                f"{lab[-28:]:<28} {'free (' + rec.segment_source.split()[0] + ')':<15} "
                f"{rec.free_segment[0]:>9.3f} {rec.free_segment[1]:>9.3f} {est.frequency_hz:>9.4f} "
                f"{_fmt(std, '8.4f'):>8} {est.damping_ratio:>8.4f} {_fmt(zstd, '7.4f'):>7} {est.method:<15}"
            )
        pk = rec.peak
        rows.append(
            f"{lab[-28:]:<28} {'free':<15} {rec.free_segment[0]:>9.3f} {rec.free_segment[1]:>9.3f} "
            f"{pk.natural_frequency_hz:>9.4f} {'-':>8} {pk.damping_ratio:>8.4f} {'-':>7} {'half-power':<15}"
        )
        if rec.forced_frequency_hz is not None:
            rows.append(
                f"{lab[-28:]:<28} {'forced':<15} {rec.forced_segment[0]:>9.3f} {rec.forced_segment[1]:>9.3f} "
                f"{rec.forced_frequency_hz:>9.4f} {'-':>8} {'-':>8} {'-':>7} {'spectral peak':<15}"
            )
        for note in rec.notes:
            rows.append(f"  note: {note}")
    rows.append(f"free vibration, {_answer(summary)}")
    if summary.forced_frequency_hz is not None:
        rows.append(
            f"forced (vehicle on the bridge): {summary.forced_frequency_hz:.4f} Hz"
            + (
                ""
                if summary.forced_frequency_std_hz is None
                else f" +- {summary.forced_frequency_std_hz:.4f}"
            )
        )
    if shift is not None:
        rows.append(
            f"vehicle's mass and springs (model): bridge alone {shift['bridge_alone_hz']:.4f} Hz, with the "
            f"vehicle at mid-span {shift['coupled_midspan_hz']:.4f} Hz (x {shift['ratio_midspan']:.4f}), "
            f"averaged over the crossing {shift['coupled_crossing_mean_hz']:.4f} Hz"
        )
        if "predicted_forced_hz" in shift:
            rows.append(
                f"  measured free x model ratio = {shift['predicted_forced_hz']:.4f} Hz expected while forced"
            )
    return "\n".join(rows)


def cmd_bridge_frequency(args) -> int:
    """``vbisi bridge-frequency BRIDGE_ACC.csv ... [--session DIR | --exit-time T ...] [--json]``."""
    from vbisi.field.modal import combine_records
    from vbisi.io.files import atomic_write_bytes, prepare_out_dir, write_json
    from vbisi.model.coupled_modes import vehicle_frequency_shift

    _check_bridge_frequency_options(args)
    files = list(args.bridge_acc)
    scenario = None
    if args.scenario is not None:
        from vbisi.io.config import load_scenario

        scenario = load_scenario(args.scenario)
    f_expected = None  # the stated bridge's f1: the first-mode rule keeps to it (docs/modal.md)
    if scenario is not None:
        from vbisi.model.bridge import natural_frequencies

        f_expected = float(natural_frequencies(scenario.beam, 1)[0])
    analyses, labels = _analyse_bridge_records(args, files, _crossing_times(args, files), f_expected)
    summary = combine_records(analyses, labels)
    shift = None
    if scenario is not None:
        shift = vehicle_frequency_shift(scenario.beam, scenario.vehicle)
        if summary.frequency is not None:
            shift["predicted_forced_hz"] = summary.frequency.mean * shift["ratio_crossing_mean"]
    first = analyses[0]
    answer = _answer(summary)
    doc = {
        "file": str(files[0]),
        **summary.to_dict(),
        "answer": answer,
        # the first record's spectral peak and half-power width: not f1 (docs/interface.md)
        "spectral_peak_hz": first.peak.frequency_hz,
        **_older_keys(first.peak),
        "free_segment_s": list(first.free_segment),
        "forced_segment_s": None if first.forced_segment is None else list(first.forced_segment),
        "vehicle_shift": shift,
    }
    if args.out is not None:
        png = _spectrum_png(first.peak, str(files[0]), first.ssi, title=answer, f1=doc["f1_hz"])
        out = prepare_out_dir(args.out)
        write_json(out / "bridge_frequency.json", doc)
        atomic_write_bytes(out / "bridge_spectrum.png", png)
    for note in sorted({n for r in analyses for n in r.notes if n.startswith("no crossing times")}):
        _info(args, f"bridge-frequency: {note}")
    for lab, why in summary.left_out:  # never silently: the record, and why
        _info(args, f"bridge-frequency: note: {lab} left out of the combination: {why}")
    if args.json:
        from vbisi.io.files import jsonable

        print(json.dumps(jsonable(doc), indent=2))
    else:
        print(_table(summary, shift))
    return 0


def _check_bridge_frequency_options(args) -> None:
    """The options of ``bridge-frequency`` against each other, before any file is read."""
    import numpy as np

    if not (np.isfinite(args.window) and args.window > 0):
        raise InputError(f"must be > 0, got {args.window!r}", field="--window")
    if args.segment is not None and not args.segment[0] < args.segment[1]:
        raise InputError(
            f"start must be before end, got {args.segment[0]:g} and {args.segment[1]:g} s", field="--segment"
        )
    if args.free_duration is not None and not (np.isfinite(args.free_duration) and args.free_duration > 0):
        raise InputError(f"must be > 0, got {args.free_duration!r}", field="--free-duration")
    if args.session is not None and (args.exit_time or args.enter_time):
        raise InputError("give either --session or --exit-time/--enter-time", field="--session")
    if args.segment is not None and (args.session is not None or args.exit_time):
        raise InputError("--segment cannot be combined with crossing times", field="--segment")
    if args.enter_time and not args.exit_time:
        raise InputError("--enter-time needs --exit-time", field="--enter-time")


def _crossing_times(args, files: list) -> list[list[tuple[float | None, float | None, float | None]]]:
    """Per file, its crossings as ``(t_enter or None, t_exit or None, t_end or None)``."""
    import numpy as np

    if args.session is not None:
        from vbisi.io.sidecars import session_crossing_times

        cr = session_crossing_times(args.session)
        per = [(te, tx, cr[i + 1][0] if i + 1 < len(cr) else None) for i, (te, tx) in enumerate(cr)]
        return [per for _ in files]
    if not args.exit_time:
        return [[(None, None, None)] for _ in files]
    ex = list(args.exit_time)
    en = list(args.enter_time) if args.enter_time else [None] * len(ex)
    if len(en) != len(ex):
        raise InputError(f"{len(en)} entry times for {len(ex)} exit times", field="--enter-time")
    if len(files) == 1:
        if len(ex) > 1 and not args.enter_time:
            raise InputError(
                "several crossings of one record need their entry times too (each free segment ends "
                "when the next vehicle enters)",
                field="--enter-time",
            )
        order = np.argsort(ex)
        ex, en = [ex[i] for i in order], [en[i] for i in order]
        return [
            [
                (en[i], ex[i], en[i + 1] if i + 1 < len(ex) and en[i + 1] is not None else None)
                for i in range(len(ex))
            ]
        ]
    if len(ex) == len(files):
        return [[(en[i], ex[i], None)] for i in range(len(files))]
    raise InputError(
        f"{len(ex)} exit times for {len(files)} files: give one per file, or several for one file",
        field="--exit-time",
    )


def _analyse_bridge_records(args, files: list, times: list, f_expected: float | None) -> tuple[list, list]:
    """Each record's crossings analysed (``analyse_bridge_record``), with their labels."""
    from vbisi.field.logs import MIN_BRIDGE_RATE_HZ, check_rate
    from vbisi.field.modal import analyse_bridge_record
    from vbisi.io.sessions import read_bridge_acc

    analyses, labels = [], []
    for path, crossings in zip(files, times, strict=True):
        log = read_bridge_acc(path)
        src = str(path)
        check_rate(log.t, MIN_BRIDGE_RATE_HZ, what="bridge accelerometer", source=src)
        for k, (te, tx, tend) in enumerate(crossings):
            if tx is not None and not (log.t[0] <= tx < log.t[-1]):
                if len(crossings) > 1:
                    continue  # a crossing of the session outside this record
            if tx is not None and args.free_duration is not None:
                tend = min(tend, tx + args.free_duration) if tend is not None else tx + args.free_duration
            common = {"fmin": args.fmin, "fmax": args.fmax, "window_s": args.window, "f_expected": f_expected}
            try:
                if args.segment is not None:
                    a, b = args.segment
                    rec = analyse_bridge_record(log.t, log.az, t_exit=a, t_end=b, **common)
                    rec = dataclasses.replace(rec, segment_source="given")
                else:
                    rec = analyse_bridge_record(log.t, log.az, t_enter=te, t_exit=tx, t_end=tend, **common)
            except InputError as exc:
                if exc.source:
                    raise
                field = {
                    "fmin": "--fmin",
                    "segment": "--segment",
                    "exit_time": "--segment"
                    if args.segment is not None
                    else ("--session" if args.session is not None else "--exit-time"),
                    "enter_time": "--enter-time",
                }.get(exc.field or "", exc.field)
                raise InputError(exc.reason, source=src, field=field) from None
            analyses.append(rec)
            labels.append(src if len(crossings) == 1 else f"{src}#{k + 1}")
    if not analyses:
        raise InputError(
            "no crossing of the session lies inside the bridge record", source=files[0], field="t"
        )
    return analyses, labels


def _older_keys(peak) -> dict[str, Any]:
    """The 0.x top-level keys, kept for readers of older files: the first record's half-power
    estimate (``frequency_hz`` its spectral peak, ``natural_frequency_hz`` and ``damping_ratio``
    from the half-power width), not f1 (docs/interface.md)."""
    d = peak.to_dict()
    keys = ("frequency_hz", "natural_frequency_hz", "half_power_width_hz", "damping_ratio", "rate_hz")
    return {k: d[k] for k in keys}


# ---------------------------------------------------------------------------------------------
# parser
# ---------------------------------------------------------------------------------------------


def add_commands(subparsers) -> None:
    """Register ``preprocess`` and ``bridge-frequency`` on ``parser.add_subparsers()``."""
    p = subparsers.add_parser(
        "preprocess",
        help="turn a raw field session into runs for `vbisi identify`",
        description="Read a field session (SESSION.toml: [sensors] naming one tri-axial "
        "accelerometer CSV per role, body_front, body_rear, axle_front, axle_rear, with t, ax, ay, "
        "az in s and m/s^2, gravity included, and gps, t, lat, lon[, alt, speed] in s, degrees, "
        "m, m/s, every file on one clock; [vehicle] M (kg), D (m), gps_offset (m); [bridge] start "
        "and end as [lat, lon], length (m); optional [preprocess]; `vbisi simulate --preset paper "
        "--raw --out DIR` writes an example), rotate every sensor "
        "to vertical with the rotation estimated from a stationary segment, resample onto one "
        "clock, turn GPS into axle positions along the bridge, and cut each crossing. Writes "
        "DIR/crossing_NN/run.csv (t, x1, x2, acc_s1, acc_s2, acc_u1, acc_u2, speed) with its "
        "run.json (noise levels, GPS errors, what the positions come from and the axle delays' "
        "significance: a delay whose correlation peak is not significant at 1 % false alarm is "
        "dropped; the engine lines subtracted) and crossing.json (direction: 1 driven from "
        "[bridge] start, -1 from end; time with [session] clock_epoch, the UTC date-time of "
        "the GPS clock's t = 0; names from [bridge] name, [vehicle] name, [session] name: what "
        "`vbisi monitor add` and `vbisi batch --store` read), and DIR/summary.json (crossings, "
        "directions, times, speeds, stationary segment, tilt of every sensor, GPS fit residual).",
    )
    p.add_argument("session", type=Path, help="session TOML file")
    p.add_argument("--out", required=True, type=Path, help="output folder (created if needed)")
    p.add_argument("--quiet", action="store_true", help="print no summary")
    p.set_defaults(func=cmd_preprocess)

    p = subparsers.add_parser(
        "bridge-frequency",
        help="first natural frequency and damping from accelerations measured on a bridge",
        description="Estimate the bridge's first natural frequency and damping from the free "
        "vibration after each crossing in BRIDGE_ACC.csv (t, az): covariance-driven SSI "
        "(stabilisation diagram), a damped-sinusoid least-squares fit of the free decay "
        "(frequency and damping with standard errors) and the spectral peak with its half-power "
        "width; the forced segment's peak while the vehicle is on the bridge. f1 is the lowest "
        "physical mode (stable over the SSI orders, strong in the free vibration, seen in the "
        "forced segment, near the scenario's f1 with --scenario), not the loudest. The free segment "
        "starts when the rear axle has left (--session DIR reads the crossing times of a "
        "preprocessed session's summary.json; --exit-time gives them); without times the "
        "segments are detected from the signal, and a note says so. Several files or crossings "
        "are combined into one estimate with its interval (random-effects mean); a record whose "
        "fit fails is named with the reason. --scenario "
        "adds the frequency the vehicle's mass and springs give with it on the bridge. Prints "
        "a table (or JSON); --out DIR writes DIR/bridge_frequency.json and "
        "DIR/bridge_spectrum.png.",
    )
    p.add_argument("bridge_acc", type=Path, nargs="+", help="CSV file(s) with columns t (s), az (m/s^2)")
    p.add_argument("--out", type=Path, help="write bridge_frequency.json and bridge_spectrum.png")
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.add_argument("--fmin", type=float, default=1.0, help="lowest frequency searched, Hz (1)")
    p.add_argument("--fmax", type=float, help="highest frequency searched, Hz (0.45 fs)")
    p.add_argument(
        "--session", type=Path, help="preprocessed session folder: crossing times from summary.json"
    )
    p.add_argument(
        "--exit-time",
        type=float,
        nargs="+",
        metavar="T",
        help="time(s) the rear axle left the bridge, s (one per file, or several crossings of one file)",
    )
    p.add_argument(
        "--enter-time", type=float, nargs="+", metavar="T", help="time(s) the front axle entered, s"
    )
    p.add_argument("--free-duration", type=float, help="use at most this many seconds of free vibration")
    p.add_argument(
        "--scenario",
        type=Path,
        help="scenario TOML: the vehicle-on-bridge frequency shift; f1 is kept near its beam's f1",
    )
    p.add_argument(
        "--segment",
        type=float,
        nargs=2,
        metavar=("T0", "T1"),
        help="use this free-vibration segment (s) instead of crossing times or detection",
    )
    p.add_argument("--window", type=float, default=0.5, help="envelope window of the tail detection, s (0.5)")
    p.set_defaults(func=cmd_bridge_frequency)
