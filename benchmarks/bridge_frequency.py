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

Then records whose free vibration is dominated by a higher mode (issue 24), from a second
closed-form generator here (:func:`beam_record`): a simply supported beam's damped modal
responses at 0.37 of the span, ``f_n = n^2 f1``, one high mode nearly undamped
(``zeta = 1e-4``) with 20 to 40 times the first mode's amplitude, the others damped 1-2 %, a
forced part while the vehicle is on the bridge (every mode 1 % lower), 0.002 m/s^2 white noise.
Printed: the reported f1's error (mean, RMS, worst, %) and the share of seeds within 0.3 %,
with the crossing times and without (segments detected); and for a campaign of those records
with some that do not ring after the crossing, how many were combined, left out with a reason,
or dropped silently (must be 0).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from vbisi.field import modal
from vbisi.synth.independent import bridge_record


def beam_record(fs, f1, zeta1, *, loud_mode=5, loud_amp=1.0, amp1=0.05, free_s=3.0, seed=0, ring=True):
    """A simply supported beam's record, its free vibration dominated by mode ``loud_mode``.

    Returns ``t, az`` (s, m/s^2 with gravity); the vehicle is on the bridge in [2, 6) s.
    ``ring=False``: nothing but noise after the exit (a record without a free vibration).
    """
    rng = np.random.default_rng(seed)
    t_enter, t_exit = 2.0, 6.0
    t = np.arange(round((t_exit - t_enter + 1.0 + free_s) * fs)) / fs + (t_enter - 1.0)
    modes = []
    for n in range(1, 9):
        f = n * n * f1
        if f >= 0.4 * fs:
            break
        if n == 1:
            a, z = amp1, zeta1
        elif n == loud_mode:
            a, z = loud_amp, 1e-4
        else:
            a, z = 0.2 * amp1 * abs(math.sin(n * math.pi * 0.37)), 0.01 + 0.002 * n
        modes.append((f, z, a, 0.7 * n))
    x = np.zeros_like(t)
    on = (t >= t_enter) & (t < t_exit)
    env = np.sin(np.pi * (t[on] - t_enter) / (t_exit - t_enter))
    x[on] = 0.6 * amp1 * env
    for f, _z, a, ph in modes:
        x[on] += a * (0.5 + env) * np.sin(2 * np.pi * 0.99 * f * t[on] + ph) * (1.5 if f == f1 else 1.0)
    tau = t - t_exit
    free = tau >= 0
    if ring:
        for f, z, a, ph in modes:
            wn = 2 * np.pi * f
            x[free] += a * np.exp(-z * wn * tau[free]) * np.cos(wn * math.sqrt(1 - z * z) * tau[free] + ph)
    return t, 9.81 + x + 0.002 * rng.standard_normal(t.size)


def _high_mode_rows(seeds):
    out = []
    cases = [(300.0, 3.05, z, 5, 1.0) for z in (0.0, 0.005, 0.02, 0.05)] + [
        (300.0, 3.05, 0.02, 3, 2.0),
        (500.0, 4.2, 0.01, 5, 1.0),
        (1000.0, 18.6, 0.015, 2, 1.0),
    ]
    for fs, f1, z1, loud, amp in cases:
        for times in (True, False):
            err = []
            for seed in range(seeds):
                t, az = beam_record(fs, f1, z1, loud_mode=loud, loud_amp=amp, seed=30_000 + seed)
                kw = {"t_enter": 2.0, "t_exit": 6.0} if times else {}
                rec = modal.analyse_bridge_record(t, az, **kw)
                f = rec.fit.frequency_hz if rec.fit is not None else float("nan")
                err.append(100 * (f / f1 - 1))
            e = np.asarray(err)
            ok = np.isfinite(e)
            m, r = _stats(e[ok]) if ok.any() else (float("nan"), float("nan"))
            worst = float(np.max(np.abs(e[ok]))) if ok.any() else float("nan")
            within = 100 * float(np.mean(ok & (np.abs(np.nan_to_num(e, nan=1e9)) <= 0.3)))
            out.append(
                f"{_label(f1, fs):<16} {z1:>6.3f} {loud:>5d} {amp / 0.05:>6.0f} "
                f"{'given' if times else 'detected':<9} {m:>+12.3f} {r:>11.3f} {worst:>9.3f} {within:>9.0f} %"
            )
    return out


def _campaign_row(n=12, dead=(4,)):
    recs, labels = [], []
    for k in range(n):
        t, az = beam_record(300.0, 3.05, 0.02, seed=40_000 + k, ring=k not in dead)
        recs.append(modal.analyse_bridge_record(t, az, t_enter=2.0, t_exit=6.0))
        labels.append(f"rec{k:02d}.csv")
    s = modal.combine_records(recs, labels)
    silent = len(recs) - s.frequency.n - len(s.left_out)
    left = "; ".join(f"{lab} ({why})" for lab, why in s.left_out)
    return (
        f"{n} records, {s.frequency.n} combined (f1 = {s.frequency.mean:.4f} Hz), "
        f"{len(s.left_out)} left out: {left}; dropped silently: {silent}"
    )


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
    print()
    print(
        f"{'bridge':<16} {'zeta1':>6} {'loud':>5} {'x amp':>6} {'times':<9} {'f1 err mean %':>12} "
        f"{'f1 err rms %':>11} {'worst %':>9} {'<= 0.3 %':>11}"
    )
    print("\n".join(_high_mode_rows(args.seeds)))
    print()
    print(_campaign_row())
    print(f"\n{time.perf_counter() - t_start:.1f} s")


if __name__ == "__main__":
    main()
