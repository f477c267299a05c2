"""``vbisi preprocess`` and ``vbisi bridge-frequency``: field-data commands (a thin edge).

Wire into the main parser with ``add_commands(sub)`` where ``sub`` is the object returned by
``parser.add_subparsers(...)``. Each command loads, validates everything, computes, and only
then writes (each file atomically); bad input raises :class:`~vbisi.errors.InputError`, which
the CLI maps to exit status 2.

:func:`write_raw` is the hook of ``vbisi simulate --raw``: it turns a simulated crossing into a
raw session folder (see :func:`vbisi.field.synthesize_raw`).
"""

from __future__ import annotations

import io as _io
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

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
    crossing : vbisi.workflows.Crossing
    seed : int
        Seed of every random choice of the synthesis (tilts, noise, clocks, GPS error).

    Returns
    -------
    list of Path
        ``acc_body_front.csv``, ``acc_body_rear.csv``, ``acc_axle_front.csv``,
        ``acc_axle_rear.csv``, ``gps.csv``, ``bridge_acc.csv``, ``profiler.csv``,
        ``synthesis.json`` and ``session.toml`` (last), all in ``out``.
    """
    from vbisi.field import synthesize_raw
    from vbisi.field_io import write_session

    session = synthesize_raw(crossing, np.random.default_rng(seed))
    return write_session(Path(out), session)


# ---------------------------------------------------------------------------------------------
# preprocess
# ---------------------------------------------------------------------------------------------


def _bridge_summary(session) -> dict[str, Any]:
    from vbisi.field import bridge_frequency

    if session.bridge_acc is None:
        return {}
    log = session.bridge_acc
    try:
        res = bridge_frequency(log.t, log.az)
    except InputError as exc:
        return {"bridge_frequency": {"file": log.source, "error": exc.reason}}
    return {"bridge_frequency": {"file": log.source, **res.to_dict()}}


def cmd_preprocess(args) -> int:
    """``vbisi preprocess SESSION.toml --out DIR``."""
    from vbisi.field import preprocess
    from vbisi.field_io import read_session, write_preprocess
    from vbisi.io import prepare_out_dir

    session = read_session(args.session)
    result = preprocess(session)
    extra = _bridge_summary(session)
    if session.profiler is not None:
        x = session.profiler[0]
        extra["profiler"] = {"x_range": [float(x[0]), float(x[-1])], "samples": int(x.size)}
    out = prepare_out_dir(args.out)
    files = write_preprocess(out, result, session, extra)
    lines = [
        f"{len(result.runs)} crossing(s) in {args.session}; stationary "
        f"{result.stationary[0]:.2f}..{result.stationary[1]:.2f} s "
        f"({'detected' if result.stationary_detected else 'given'}); GPS fit residual "
        f"{result.gps['fit_residual_rms_m']:.2f} m"
    ]
    for i, run in enumerate(result.runs, start=1):
        lines.append(
            f"  crossing {i}: t = {run.t_start:.2f} s, {run.t[-1]:.2f} s, "
            f"{np.mean(run.speed):.2f} m/s, x1 {run.x[0, 0]:.1f}..{run.x[-1, 0]:.1f} m"
        )
    lines.append(f"wrote {', '.join(str(f) for f in files)}")
    _info(args, "\n".join(lines))
    return 0


# ---------------------------------------------------------------------------------------------
# bridge-frequency
# ---------------------------------------------------------------------------------------------


def _spectrum_png(res, source: str) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.0), dpi=110)
    ax = fig.add_subplot(1, 1, 1)
    fmax = min(float(res.f[-1]), 3.0 * res.frequency_hz + 5.0)
    keep = (res.f > 0) & (res.f <= fmax)
    ax.semilogy(res.f[keep], res.psd[keep], label="free vibration")
    if res.f_forced is not None:
        kf = (res.f_forced > 0) & (res.f_forced <= fmax)
        ax.semilogy(res.f_forced[kf], res.psd_forced[kf], alpha=0.6, label="forced")
    ax.axvline(res.frequency_hz, color="k", lw=0.8, ls="--")
    top = float(np.max(res.psd[keep]))
    if res.f_forced is not None:
        top = max(top, float(np.max(res.psd_forced[kf])))
    ax.set_ylim(top * 1e-6, top * 10)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("PSD [(m/s$^2$)$^2$/Hz]")
    ax.set_title(
        f"{Path(source).name}: f = {res.frequency_hz:.3f} Hz, zeta = {100 * res.damping_ratio:.2f} %",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = _io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _table(res, source: str) -> str:
    rows = [
        f"bridge-frequency: {source} ({res.rate:g} Hz)",
        f"{'segment':<15} {'t0 [s]':>10} {'t1 [s]':>10} {'f [Hz]':>9} {'f_n [Hz]':>9} "
        f"{'width [Hz]':>11} {'damping':>8}",
        f"{'free vibration':<15} {res.segment[0]:>10.3f} {res.segment[1]:>10.3f} "
        f"{res.frequency_hz:>9.4f} {res.natural_frequency_hz:>9.4f} "
        f"{res.half_power_width_hz:>11.4f} {res.damping_ratio:>8.4f}",
    ]
    if res.forced_frequency_hz is not None:
        rows.append(
            f"{'forced':<15} {res.forced_segment[0]:>10.3f} {res.forced_segment[1]:>10.3f} "
            f"{res.forced_frequency_hz:>9.4f} {'':>9} {'':>11} {'':>8}"
        )
    return "\n".join(rows)


def cmd_bridge_frequency(args) -> int:
    """``vbisi bridge-frequency BRIDGE_ACC.csv [--out DIR] [--json]``."""
    from vbisi.field import bridge_frequency
    from vbisi.field_io import read_bridge_acc
    from vbisi.io import atomic_write_bytes, prepare_out_dir, write_json

    if not (np.isfinite(args.window) and args.window > 0):
        raise InputError(f"must be > 0, got {args.window!r}", field="--window")
    if args.segment is not None and not args.segment[0] < args.segment[1]:
        raise InputError(
            f"start must be before end, got {args.segment[0]:g} and {args.segment[1]:g} s", field="--segment"
        )
    log = read_bridge_acc(args.bridge_acc)
    src = str(args.bridge_acc)
    try:
        res = bridge_frequency(
            log.t,
            log.az,
            fmin=args.fmin,
            fmax=args.fmax,
            segment=None if args.segment is None else tuple(args.segment),
            window_s=args.window,
        )
    except InputError as exc:
        if exc.source:
            raise
        field = {"fmin": "--fmin", "segment": "--segment"}.get(exc.field or "", exc.field)
        raise InputError(exc.reason, source=src, field=field) from None
    doc = {"file": src, **res.to_dict()}
    if args.out is not None:
        png = _spectrum_png(res, src)
        out = prepare_out_dir(args.out)
        write_json(out / "bridge_frequency.json", doc)
        atomic_write_bytes(out / "bridge_spectrum.png", png)
    if args.json:
        from vbisi.io import _jsonable

        print(json.dumps(_jsonable(doc), indent=2))
    else:
        print(_table(res, src))
    return 0


# ---------------------------------------------------------------------------------------------
# parser
# ---------------------------------------------------------------------------------------------


def add_commands(subparsers) -> None:
    """Register ``preprocess`` and ``bridge-frequency`` on ``parser.add_subparsers()``."""
    p = subparsers.add_parser(
        "preprocess",
        help="turn a raw field session into runs for `vbisi identify`",
        description="Read a field session (SESSION.toml naming one tri-axial accelerometer CSV "
        "per role, t, ax, ay, az, and gps.csv, t, lat, lon[, alt, speed]), rotate every sensor "
        "to vertical with the rotation estimated from a stationary segment, resample onto one "
        "clock, turn GPS into axle positions along the bridge, and cut each crossing. Writes "
        "DIR/crossing_NN/run.csv (t, x1, x2, acc_s1, acc_s2, acc_u1, acc_u2, speed) and "
        "DIR/summary.json (crossings, times, speeds, stationary segment, tilt of every sensor, "
        "GPS fit residual).",
    )
    p.add_argument("session", type=Path, help="session TOML file")
    p.add_argument("--out", required=True, type=Path, help="output folder (created if needed)")
    p.add_argument("--quiet", action="store_true", help="no summary on stderr")
    p.set_defaults(func=cmd_preprocess)

    p = subparsers.add_parser(
        "bridge-frequency",
        help="first natural frequency and damping from accelerations measured on a bridge",
        description="Find the free-vibration tail after a crossing in BRIDGE_ACC.csv (t, az) "
        "and report the first natural frequency (spectral peak), its half-power width and the "
        "damping ratio; also the peak of the forced part. Prints a table (or JSON); --out DIR "
        "writes DIR/bridge_frequency.json and DIR/bridge_spectrum.png.",
    )
    p.add_argument("bridge_acc", type=Path, help="CSV with columns t (s), az (m/s^2)")
    p.add_argument("--out", type=Path, help="write bridge_frequency.json and bridge_spectrum.png")
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.add_argument("--fmin", type=float, default=1.0, help="lowest frequency searched, Hz (1)")
    p.add_argument("--fmax", type=float, help="highest frequency searched, Hz (0.45 fs)")
    p.add_argument(
        "--segment",
        type=float,
        nargs=2,
        metavar=("T0", "T1"),
        help="use this free-vibration segment (s) instead of detecting it",
    )
    p.add_argument("--window", type=float, default=0.5, help="envelope window of the tail detection, s (0.5)")
    p.set_defaults(func=cmd_bridge_frequency)
