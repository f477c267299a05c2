"""Accuracy of the bridge-frequency estimators on records of an independent, closed-form generator.

Run ``python benchmarks/bridge_frequency.py`` (``--seeds N``, default 10).

Each record is a crossing: a forced part while the vehicle is on the bridge (a quasi-static
bump, the first mode shifted 1.5 % down by the vehicle's mass, a 2.2 Hz vehicle-bounce line),
then from the exit time on the exact free decay of three damped modes (the first at ``f1``
with damping ``zeta``, amplitude 0.08 m/s^2; 3.9 f1 and 8.7 f1 smaller), plus gravity and
0.002 m/s^2 white noise. Two bridges: 3.05 Hz sampled at 300 Hz and 18.6 Hz at 500 Hz; free
vibration for 1, 2 and 3 s after the exit. Every estimator sees the segments that the crossing
times give (:func:`vbisi.field.modal.analyse_bridge_record`).

Printed per bridge, damping and free duration, and estimator (``fit``: damped-sinusoid least
squares, ``ssi``: covariance-driven SSI, ``half-power``: the spectral peak and its width): the
mean and RMS relative error of f over the seeds (%), the mean and RMS relative error of zeta
(%; absolute x 100 for zeta = 0), and for the fit the share of seeds whose 95 % interval covers
the true f. Then five records combined (random-effects mean) against one: the interval width
ratio (expected 1 / sqrt(5) = 0.447) and whether it covers the truth.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vbisi.field import modal
from vbisi.synth.independent import bridge_record


def _stats(err):
    err = np.asarray(err, dtype=float)
    return float(np.mean(err)), float(np.sqrt(np.mean(err**2)))


def _label(f1, fs):
    return f"{f1:g} Hz @ {fs:g} Hz"


def _accuracy_rows(fs, f1, zeta, free_s, seeds):
    rows: dict[str, dict[str, list]] = {
        k: {"f": [], "z": [], "cover": []} for k in ("fit", "ssi", "half-power")
    }
    failed = 0
    for seed in range(seeds):
        t, az, _ = bridge_record(fs, f1, zeta, free_s=free_s, seed=10_000 + seed)
        rec = modal.analyse_bridge_record(t, az, t_enter=2.0, t_exit=6.0)
        if rec.fit is None or rec.ssi is None:
            failed += 1
            continue
        ests = {
            "fit": (rec.fit.frequency_hz, rec.fit.damping_ratio),
            "ssi": (rec.ssi.estimate.frequency_hz, rec.ssi.estimate.damping_ratio),
            "half-power": (rec.peak.natural_frequency_hz, rec.peak.damping_ratio),
        }
        for k, (f, z) in ests.items():
            rows[k]["f"].append(100 * (f / f1 - 1))
            rows[k]["z"].append(100 * (z / zeta - 1) if zeta > 0 else 100 * z)
        rows["fit"]["cover"].append(abs(rec.fit.frequency_hz - f1) <= 1.96 * rec.fit.frequency_std_hz)
    out = []
    for k, r in rows.items():
        fm, fr = _stats(r["f"])
        zm, zr = _stats(r["z"])
        cover = f"{100 * np.mean(r['cover']):.0f} %" if r["cover"] else ""
        out.append(
            f"{_label(f1, fs):<16} {zeta:>6.3f} {free_s:>6.1f} {k:<11} {fm:>+12.3f} {fr:>11.3f} "
            f"{zm:>+15.1f} {zr:>14.1f} {cover:>12}" + (f"  {failed} failed" if failed else "")
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    t_start = time.perf_counter()
    print(
        f"{'bridge':<16} {'zeta':>6} {'free s':>6} {'estimator':<11} {'f err mean %':>12} "
        f"{'f err rms %':>11} {'zeta err mean %':>15} {'zeta err rms %':>14} {'f 95% covers':>12}"
    )
    for fs, f1 in ((300.0, 3.05), (500.0, 18.6)):
        for zeta in (0.0, 0.005, 0.02, 0.05):
            for free_s in (1.0, 2.0, 3.0):
                print("\n".join(_accuracy_rows(fs, f1, zeta, free_s, args.seeds)))
    print()
    print(
        f"{'bridge':<16} {'combined f [Hz]':>15} {'+-':>8} {'one record +-':>13} {'ratio':>6} {'covers':>6}"
    )
    for fs, f1 in ((300.0, 3.05), (500.0, 18.6)):
        recs = []
        for seed in range(5):
            t, az, _ = bridge_record(fs, f1, 0.02, free_s=2.0, seed=20_000 + seed)
            recs.append(modal.analyse_bridge_record(t, az, t_enter=2.0, t_exit=6.0))
        comb = modal.combine_records(recs).frequency
        one = float(np.mean([r.fit.frequency_std_hz for r in recs]))
        lo, hi = comb.interval
        covers = "yes" if lo <= f1 <= hi else "no"
        print(
            f"{_label(f1, fs):<16} {comb.mean:>15.5f} {comb.std:>8.5f} {one:>13.5f} "
            f"{comb.std / one:>6.3f} {covers:>6}"
        )
    print(f"\n{time.perf_counter() - t_start:.1f} s")


if __name__ == "__main__":
    main()
