"""GPS latency as a nuisance on the robustness grid's GPS sessions (issue 11).

For a few ``gps`` / ``all`` sessions of :mod:`vbisi.experiments.robustness` (the independent generator's raw
sessions, preprocessed here), f1 error and interval coverage with

- ``fixed``: ``[nuisance] latency = 0`` (the offset free, as before the latency nuisance);
- ``free``: ``latency = "auto"`` (free under the run.json prior ``latency_sigma_s``);
- ``raw-fixed`` / ``raw-free``: preprocessing's latency removal off (``gps_latency = 0``), the
  latency fixed at 0 / free under a 0.2 s prior.

Usage: ``nice -n 10 python benchmarks/nuisance.py --root DIR [--sessions a,b,...]``. The raw
sessions are generated (cached) under ``DIR/raw`` (or taken from ``--raw``, e.g. a robustness
run's ``sessions/``); one process.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import time
from pathlib import Path

import numpy as np

from vbisi.experiments import robustness

DEFAULT = (
    "stiff-L20-6.0Hz-all",
    "paper-L30-3.05Hz-all",
    "van-L30.9-18.6Hz-all",
    "heavy-L30-3.05Hz-all",
    "paper-L30.9-18.6Hz-gps",
    "van-L20-6.0Hz-gps",
)
VARIANTS = {
    "fixed": (None, {"latency": 0.0}),
    "free": (None, {"latency": "auto"}),
    "raw-fixed": (0.0, {"latency": 0.0}),
    "raw-free": (0.0, {"latency": "free", "latency_sigma": 0.2}),
}


def _prepare(s, raw: Path, root: Path, gps_latency) -> None:
    """``root/<name>`` with the raw session of ``raw`` preprocessed with ``gps_latency``."""
    from vbisi.field import preprocess
    from vbisi.io.sessions import read_session, write_preprocess

    robustness.generate(s, raw)
    src, dst = raw / s.name, root / s.name
    if (dst / "pre" / "summary.json").exists():
        return
    shutil.rmtree(dst, ignore_errors=True)
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("pre"))
    session = read_session(dst / "session.toml")
    if gps_latency is not None:
        session = dataclasses.replace(
            session, options=dataclasses.replace(session.options, gps_latency=gps_latency)
        )
    write_preprocess(dst / "pre", preprocess(session), session)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, required=True)
    ap.add_argument("--sessions", default=",".join(DEFAULT))
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--raw", type=Path, help="generated sessions to reuse (default ROOT/raw)")
    args = ap.parse_args(argv)
    grid = {s.name: s for s in robustness.sessions()}
    chosen = [grid[n] for n in args.sessions.split(",")]
    base_config = robustness._config
    rows = []
    for variant in args.variants.split(","):
        gps_latency, nu = VARIANTS[variant]
        root = args.root / ("raw-latency" if gps_latency is not None else "removed")

        def config(*a, _nu=nu, **k):
            cfg = base_config(*a, **k)
            cfg.nuisance.update(_nu)
            return cfg

        robustness._config = config
        try:
            for s in chosen:
                _prepare(s, args.raw or args.root / "raw", root, gps_latency)
                t0 = time.perf_counter()
                row = robustness.identify_session(s, root)
                row["variant"], row["wall"] = variant, time.perf_counter() - t0
                truth = json.loads((root / s.name / "truth.json").read_text())
                lat = json.loads((root / s.name / "pre" / "summary.json").read_text())["gps"]["latency"]
                row["latency_true"] = truth.get("gps", {}).get("latency_s")
                row["latency_removed"] = lat.get("s")
                rows.append(row)
                print(
                    f"{variant:9s} {s.name:26s} f1 {100 * row.get('f1_err', np.nan):+6.2f} % "
                    f"covered {row.get('f1_covered')} params {100 * row.get('coverage', np.nan):3.0f} % "
                    f"[{row.get('f1_ci_lo', np.nan):.3f}, {row.get('f1_ci_hi', np.nan):.3f}] "
                    f"{row.get('identify_s', 0):.1f} s {row.get('error', '')}",
                    flush=True,
                )
        finally:
            robustness._config = base_config
    (args.root / "nuisance_rows.json").write_text(json.dumps(rows, indent=1, default=str))
    for variant in args.variants.split(","):
        g = [r for r in rows if r["variant"] == variant and "f1_err" in r]
        if g:
            e = np.abs([r["f1_err"] for r in g]) * 100
            cov = np.mean([r.get("f1_covered", False) for r in g]) * 100
            pc = np.mean([r.get("coverage", np.nan) for r in g]) * 100
            print(
                f"{variant:9s} n={len(g)} median |f1 err| {np.median(e):.2f} % max {np.max(e):.2f} % "
                f"f1 coverage {cov:.0f} % param coverage {pc:.0f} % "
                f"median identify {np.median([r['identify_s'] for r in g]):.1f} s"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
