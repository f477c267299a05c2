"""Preprocessing accuracy on sessions from the independent generator, and f1 attribution.

For sessions of the robustness grid (``vbisi.experiments.robustness``, same seeds), the raw session goes
through ``vbisi.field.preprocess`` and the run is compared with the generator's truth on the
same clock: axle position error (mean = bias, slope = latency-like drift, scatter), speed
error, and the acceleration error per channel by frequency band. Then the run is identified
four ways: as preprocessed, with the exact axle positions substituted, with the exact
accelerations substituted, and with both (the f1 attribution).

    nice -n 5 python benchmarks/pipeline_accuracy.py [--sessions stiff-L30-3.05Hz-all ...]
        [--no-identify] [--option engine_lines=false ...]

Prints Markdown tables.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from vbisi.experiments import robustness as R

BANDS = ((0.0, 2.0), (2.0, 11.0), (11.0, 15.0), (15.0, 25.0), (25.0, 80.0), (80.0, 500.0))
"""Hz; the identification's residual band is about 2-24 Hz at 8.1 m/s (2 Hz, 3 cycles/m)."""

DEFAULT = (
    "stiff-L30-3.05Hz-gps",
    "stiff-L30-3.05Hz-all",
    "paper-L20-6.0Hz-all",
    "van-L30-3.05Hz-all",
    "heavy-L20-6.0Hz-all",
    "paper-L30.9-18.6Hz-all",
)


def make(name: str, options: dict | None = None):
    """(session, truth, result, preprocessed) of a grid cell, in memory."""
    from vbisi.field import preprocess
    from vbisi.synth.independent_raw import synthesize_session

    cell = next(s for s in R.sessions() if s.name == name)
    vehicle, beam = R.VEHICLES[cell.vehicle], R.BRIDGES[cell.bridge]
    res = R._crossing(vehicle, beam, cell.seed, variable=cell.set == "all")
    rng = np.random.default_rng(cell.seed + 500_000 + R.SETS.index(cell.set))
    session, truth = synthesize_session(res, vehicle, beam, rng, engine=cell.set == "all")
    opts = session.options
    if options:
        opts = dataclasses.replace(opts, **options)
    pre = preprocess(session, opts)
    return cell, session, truth, res, pre


def truth_of_run(run, truth, res):
    """Exact x (n, 2), acc (n, 4), speed (n,) on the run's clock."""
    from scipy.interpolate import make_interp_spline

    ts = run.t_start + run.t - truth["timeline"]["t_move"]
    x = np.column_stack([np.interp(ts, res.t, res.x_axles[:, i]) for i in range(2)])
    acc = make_interp_spline(res.t, res.zdd, k=3, axis=0)(ts)
    v = np.interp(ts, res.t, res.v_axles[:, 0])
    return x, acc, v


def band_rms(err: np.ndarray, fs: float) -> np.ndarray:
    """RMS of ``err`` (n, k) in each of :data:`BANDS`, shape (len(BANDS), k)."""
    n = err.shape[0]
    spec = np.fft.rfft(err - err.mean(axis=0), axis=0)
    f = np.fft.rfftfreq(n, 1 / fs)
    out = []
    for lo, hi in BANDS:
        m = (f >= lo) & (f < hi)
        p = 2 * np.sum(np.abs(spec[m]) ** 2, axis=0) / n**2
        out.append(np.sqrt(p))
    return np.array(out)


def timing_offset(err: np.ndarray, acc_true: np.ndarray, fs: float) -> np.ndarray:
    """Least-squares delay per channel (s): ``err ~ -tau d(acc)/dt`` (positive: run late)."""
    d = np.gradient(acc_true, 1 / fs, axis=0)
    return -np.sum(err * d, axis=0) / np.sum(d * d, axis=0)


def identify(cell, cols: dict, tmp: Path, tag: str) -> float:
    """f1 (Hz) of the default identification of ``cols`` from the grid's prior."""
    from vbisi.app.workflows import identify_runs, read_measurement
    from vbisi.io.files import write_csv
    from vbisi.model.params import pack

    vehicle, beam = R.VEHICLES[cell.vehicle], R.BRIDGES[cell.bridge]
    truth_theta = pack(vehicle, beam)
    prior = truth_theta * np.random.default_rng(cell.seed + 900_000 + R.SETS.index(cell.set)).uniform(
        0.8, 1.2, truth_theta.size
    )
    config = R._config(vehicle, beam, prior, None)
    path = tmp / f"{cell.name}-{tag}.csv"
    write_csv(path, cols)
    result = identify_runs(read_measurement(path), config)
    return float(result.frequencies_hz[0])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sessions", nargs="*", default=list(DEFAULT))
    p.add_argument("--no-identify", action="store_true")
    p.add_argument("--preprocessed-only", action="store_true", help="identify only the run as preprocessed")
    p.add_argument("--option", action="append", default=[], help="PreprocessOptions field=value")
    args = p.parse_args(argv)
    options = {}
    for kv in args.option:
        k, v = kv.split("=", 1)
        options[k] = {"true": True, "false": False}.get(v.lower(), v)
        if isinstance(options[k], str):
            try:
                options[k] = float(v)
            except ValueError:
                pass
    acc_rows, pos_rows, id_rows = [], [], []
    tmp = Path(tempfile.mkdtemp(prefix="pipeacc-"))
    for name in args.sessions:
        t0 = time.perf_counter()
        cell, _session, truth, res, pre = make(name, options)
        run = pre.runs[0]
        fs = pre.rate
        x, acc, v = truth_of_run(run, truth, res)
        ex = run.x - x
        on = (x[:, 0] >= 0) & (x[:, 1] <= float(truth["beam"]["length"]))
        slope = np.polyfit(run.t, ex[:, 0], 1)[0]
        pos_rows.append(
            f"| {name} | {truth['gps']['bias']:+.2f} | {truth['gps']['latency_s']:.3f} "
            f"| {ex[:, 0].mean():+.3f} | {ex[on, 0].mean():+.3f} | {np.std(ex[:, 0]):.3f} "
            f"| {1000 * slope:+.1f} | {1000 * np.sqrt(np.mean((ex[:, 1] - ex[:, 0]) ** 2)):.1f} "
            f"| {np.sqrt(np.mean((run.speed - v) ** 2)):.3f} | {np.max(np.abs(run.speed - v)):.3f} |"
        )
        ea = run.acc - acc
        br = band_rms(ea, fs)
        sig = band_rms(acc, fs)
        tau = timing_offset(ea, acc, fs)
        for j, ch in enumerate(("s1", "s2", "u1", "u2")):
            cells = " | ".join(f"{br[k, j]:.4f} ({sig[k, j]:.3f})" for k in range(len(BANDS)))
            acc_rows.append(f"| {name} | {ch} | {cells} | {1e3 * tau[j]:+.2f} |")
        if not args.no_identify:
            base = run.columns()
            f1_true = float(truth["bridge_frequencies_hz"][0])
            exact_acc = {f"acc_{c}": acc[:, j] for j, c in enumerate(("s1", "s2", "u1", "u2"))}
            exact_x = {"x1": x[:, 0], "x2": x[:, 1]}
            variants = {
                "preprocessed": base,
                "exact x": {**base, **exact_x},
                "exact acc": {**base, **exact_acc},
                "exact both": {**base, **exact_x, **exact_acc},
            }
            if args.preprocessed_only:
                variants = {"preprocessed": base}
            errs = []
            for tag, cols in variants.items():
                try:
                    f1 = identify(cell, cols, tmp, tag.replace(" ", "_"))
                    errs.append(f"{100 * (f1 - f1_true) / f1_true:+.2f}")
                except Exception as exc:
                    errs.append(f"failed ({type(exc).__name__})")
            id_rows.append(f"| {name} | " + " | ".join(errs) + " |")
        print(f"{name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)

    print("\nAxle positions and speed (m, m/s; error = preprocessed - truth)\n")
    print(
        "| session | GPS bias | latency s | x1 err mean | on bridge | x1 err std | drift mm/s "
        "| x2-x1 err rms mm | speed err rms | speed err max |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(pos_rows))
    print("\nAcceleration error RMS by band, m/s^2 (signal RMS in that band), and timing offset\n")
    head = " | ".join(f"{lo:g}-{hi:g} Hz" for lo, hi in BANDS)
    print(f"| session | ch | {head} | delay ms |")
    print("|---" * (len(BANDS) + 3) + "|")
    print("\n".join(acc_rows))
    if id_rows:
        print("\nf1 error % of the default identification\n")
        print("| session | preprocessed | exact x | exact acc | exact both |")
        print("|---|---|---|---|---|")
        print("\n".join(id_rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
