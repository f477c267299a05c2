"""Within-crossing position error of preprocessing against the generator's truth (issue 11).

Each raw session folder given (one of benchmarks/joint_robustness.py's ``OUT/sessions/*`` or
benchmarks/robustness.py's, with its ``truth.json``) is copied to ``OUT/<name>/`` and put
through :func:`vbisi.field.preprocess` with this checkout (cached: a rerun only scores). Its
first crossing's front-axle position ``x1`` is compared with the truth on the run's clock
(the generator's speed profile, :class:`vbisi.synth.independent.SpeedProfile`, from the crossing's
``truth.json``; times as benchmarks/pipeline_accuracy.py puts them):

- ``mean``: the constant offset, mm;
- ``rms`` / ``max``: the error less its straight-line fit over position (a constant offset and
  a speed scale), RMS and largest, mm;
- ``misreg rms`` / ``max``: the two axles' misregistration ``e(t) - e(t')``, ``t'`` when the
  front axle was a wheelbase behind (the rear axle's road against the front's), mm.

    nice -n 10 python benchmarks/position_error.py --out DIR JDIR/sessions/van-L20-6.0Hz-c*

One line per session, a mean per group; ``OUT/position_error.json``. The folders it writes are
sessions joint_attribution.py can fit (``--sessions OUT``). docs/robustness.md quotes a run.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np


def preprocessed(src: Path, dst: Path) -> Path:
    """``src`` copied to ``dst`` and preprocessed there (cached)."""
    from vbisi.field import preprocess
    from vbisi.io.sessions import read_session, write_preprocess

    if not (dst / "pre" / "crossing_01" / "run.csv").exists():
        dst.mkdir(parents=True, exist_ok=True)
        for f in src.iterdir():
            if f.is_file():
                shutil.copy(f, dst / f.name)
        session = read_session(dst / "session.toml")
        write_preprocess(dst / "pre", preprocess(session), session)
    return dst


def score(folder: Path) -> dict:
    """Position error of the first crossing of a preprocessed session folder, mm."""
    from vbisi.io.files import read_csv_columns
    from vbisi.synth.independent import SpeedProfile

    truth = json.loads((folder / "truth.json").read_text())
    path = truth["path"]
    changes = tuple(tuple(c) for c in path["changes"])
    profile = SpeedProfile(path["x0"], path["v0"], changes, x_end=path["x0"] + 500.0)
    summary = json.loads((folder / "pre" / "summary.json").read_text())
    run = read_csv_columns(folder / "pre" / "crossing_01" / "run.csv", ("t", "x1"), {})
    ts = summary["crossings"][0]["t_start"] + run["t"] - truth["timeline"]["t_move"]
    x, _, _ = profile.kinematics(ts)
    e = run["x1"] - x
    line = np.polyfit(x, e, 1)
    detrended = e - np.polyval(line, x)
    wheelbase = float(truth["vehicle"]["d1"] + truth["vehicle"]["d2"])
    t_back = np.interp(x - wheelbase, x, run["t"], left=np.nan)
    mis = e - np.interp(t_back, run["t"], e)
    mis = mis[np.isfinite(mis)]
    return {
        "mean": 1000 * float(e.mean()),
        "rms": 1000 * float(detrended.std()),
        "max": 1000 * float(np.abs(detrended).max()),
        "slope_mm_per_m": 1000 * float(line[0]),
        "misreg_rms": 1000 * float(np.sqrt(np.mean(mis**2))),
        "misreg_max": 1000 * float(np.abs(mis).max()),
        "axle_delays": summary.get("gps", {}).get("axle_delays"),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("sessions", nargs="+", type=Path, help="raw session folders with truth.json")
    args = p.parse_args(argv)
    rows = {}
    for src in args.sessions:
        t0 = time.perf_counter()
        r = rows[src.name] = score(preprocessed(src, args.out / src.name))
        print(
            f"{src.name:24s} mean {r['mean']:+6.0f}  rms {r['rms']:5.1f} max {r['max']:5.1f}  "
            f"misreg rms {r['misreg_rms']:5.1f} max {r['misreg_max']:5.1f} mm "
            f"({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    groups: dict[str, list[str]] = {}
    for name in rows:
        groups.setdefault(name.rsplit("-c", 1)[0] if "-c" in name[-4:] else "other", []).append(name)
    for g, names in groups.items():
        mean = {
            q: round(float(np.mean([rows[n][q] for n in names])), 1)
            for q in ("rms", "max", "misreg_rms", "misreg_max")
        }
        print(f"{g}: mean over {len(names)} sessions {mean}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "position_error.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
