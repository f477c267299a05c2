"""Monitoring by campaign: what a month's joint estimate carries, and the lives' bound (issue 25).

``nice -n 5 python benchmarks/monitor_campaigns.py [--campaigns 2] [--per-month 20] [--singles 4]``

Crossings of the paper's 30 m, 7-element bridge, simulated with **vbisi's own simulator** (the
life plan of :func:`vbisi.app.life.plan_life`: speed U(7, 10) m/s, road and noise seeds, 5 %
noise; one road under every crossing, as on a real bridge, and one loading within a campaign:
``mass_spread = 0``, since one identification file gives a joint fit one known mass). Each
month's crossings are identified **jointly** (``[joint] road = "shared"``: registered on one
road), the prior the blueprint with the fixed error of ``benchmarks/monitor_lives.py``; a few
of the first month's crossings are also identified alone.

What it measures, per campaign: the joint estimate's f1 and its data-only standard deviation
(:func:`vbisi.monitor.change.data_only`: the prior removed), and the same of the crossings
identified alone. From these, the **bound** of the campaign check (``vbisi monitor check
--by campaign``): with a baseline of ``B`` monthly campaigns and ``R`` recent ones, the smallest
change of log f1 found with 90 % power at alpha = 0.01 by any test of these estimates,

    (z(alpha / (2 W)) + z(0.9)) * s_c * sqrt(1/B + 1/R)

(``W`` the distinct windows of the check, ``s_c`` the campaign's data-only sd: the information,
a lower bound on the campaigns' scatter), against each damage state's f1 change computed from
the damaged beam's modal analysis (:func:`vbisi.model.bridge.modal_basis`). A state whose f1
change is below the bound cannot be detected at 90 % by the campaign check; one above it may be.
Prints a table; ``--out FILE`` also writes the numbers as JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from monitor_lives import base_scenario, prior_error
from vbisi.app.life import LifeSpec, identification_text, plan_life, simulate_life_crossing
from vbisi.io.config import parse_identification
from vbisi.model.bridge import modal_basis
from vbisi.model.damage import damage_factors
from vbisi.monitor.change import data_only, norm_isf

STATES = [(e, 0.9, 3) for e in (3, 4, 5)] + [(e, 0.8, 1) for e in (2, 3, 4, 5, 6)]
"""(element, EI factor, months to detect within): the lives' acceptance (issue 25)."""
BASELINE_MONTHS = 12
ALPHA = 0.01
POWER = 0.9


def f1_data(res) -> tuple[float, float, float]:
    """f1 (Hz), its posterior sd of log and its data-only sd of log (the prior removed)."""
    u = (res.uncertainty or {}).get("derived", {}).get("f1_hz", {})
    f1 = float(res.frequencies_hz[0])
    s, p = float(u.get("std_log", np.nan)), float(u.get("prior_std_log", np.nan))
    prior_f1 = float(u.get("prior_value", np.nan)) if "prior_value" in u else f1
    _, sd, _ = data_only(
        np.array([math.log(f1)]), np.array([s]), np.array([math.log(prior_f1)]), np.array([p]), max_share=1.0
    )
    return f1, s, float(sd[0])


def damage_shift(base, element: int, factor: float) -> float:
    """log f1(damaged) - log f1(healthy) of the blueprint beam (modal analysis)."""
    beam = base.beam
    f = damage_factors([{"element": element, "factor": factor}], beam.length, beam.n_elements)
    damaged = dataclasses.replace(beam, EI=tuple(float(v) for v in np.asarray(beam.EI) * f))
    return math.log(modal_basis(damaged).frequencies_hz[0] / modal_basis(beam).frequencies_hz[0])


def bound(s_c: float, baseline: int, recent: int) -> float:
    """The smallest log change detected with ``POWER`` at ``ALPHA`` (two-sided, ``recent`` monthly
    windows Bonferroni-adjusted as :func:`vbisi.monitor.change.detectable_change` does)."""
    windows = min(recent, 3)
    return (
        (norm_isf(ALPHA / (2 * windows)) + norm_isf(1 - POWER)) * s_c * math.sqrt(1 / baseline + 1 / recent)
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--campaigns", type=int, default=2, help="healthy monthly campaigns (default 2)")
    ap.add_argument("--per-month", type=int, default=20, help="crossings a campaign (default 20)")
    ap.add_argument("--singles", type=int, default=4, help="first-month crossings identified alone")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument(
        "--road", choices=("shared", "own"), default="shared", help="[joint] road (default shared)"
    )
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    from vbisi.app.workflows import identify_runs
    from vbisi.inverse.objective import Measurement

    base = base_scenario()
    spec = LifeSpec(months_healthy=args.campaigns, months_damaged=0, per_month=args.per_month,
                    mass_spread=0.0, seed=args.seed)  # fmt: skip
    plan = plan_life(base, spec)
    road = plan[0].scenario.road  # one road under every crossing of the bridge
    plan = [dataclasses.replace(c, scenario=dataclasses.replace(c.scenario, road=road)) for c in plan]
    cfg = parse_identification(tomllib.loads(identification_text(base, plan[0])))
    cfg = dataclasses.replace(cfg, prior=cfg.prior * prior_error(cfg.prior.size), joint={"road": args.road})
    rows, singles = [], []
    for m in range(args.campaigns):
        month = plan[m * args.per_month : (m + 1) * args.per_month]
        runs = []
        for c in month:
            cr = simulate_life_crossing(c)
            runs.append(Measurement(cr.result.t, cr.result.x_axles, cr.acc))
        t0 = time.perf_counter()
        res = identify_runs(runs, cfg)
        wall = time.perf_counter() - t0
        f1, s, sd = f1_data(res)
        rows.append(
            {"month": m, "n": len(runs), "f1_hz": f1, "std_log": s, "data_std_log": sd, "wall_s": wall}
        )
        print(f"campaign {m}: {len(runs)} crossings, f1 {f1:.4f} Hz, sd(log) {s:.4f}, data-only {sd:.4f}, "
              f"{wall:.0f} s", flush=True)  # fmt: skip
        if m == 0:
            for run in runs[: args.singles]:
                r1 = identify_runs(run, dataclasses.replace(cfg, joint={"road": "own"}))
                f, s1, sd1 = f1_data(r1)
                singles.append({"f1_hz": f, "std_log": s1, "data_std_log": sd1})
                print(f"  alone: f1 {f:.4f} Hz, sd(log) {s1:.4f}, data-only {sd1:.4f}", flush=True)
    f1_true = float(modal_basis(base.beam).frequencies_hz[0])
    s_c = float(np.median([r["data_std_log"] for r in rows]))
    s_1 = float(np.nanmedian([r["data_std_log"] for r in singles])) if singles else math.nan
    n = args.per_month
    print(f"\ntrue f1 {f1_true:.4f} Hz; campaign data-only sd(log f1) {s_c:.4f} (median of {len(rows)}); "
          f"one crossing alone {s_1:.4f}, {n} alone combined {s_1 / math.sqrt(n):.4f}")  # fmt: skip
    print(f"\n| damage | within | f1 change | bound, by campaign (B={BASELINE_MONTHS}) | "
          f"bound, {n} crossings alone a month | forbidden by campaign? |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    table = []
    for e, fac, within in STATES:
        d = damage_shift(base, e, fac)
        bc = bound(s_c, BASELINE_MONTHS, within)
        b1 = bound(s_1 / math.sqrt(n), BASELINE_MONTHS, within) if singles else math.nan
        table.append({"element": e, "factor": fac, "within_months": within, "dlog_f1": d,
                      "bound_campaign": bc, "bound_singles": b1})  # fmt: skip
        pct = [f"{100 * math.expm1(v):+.2f} %" for v in (d, bc, b1)]
        cells = [
            f"{100 * (1 - fac):.0f} % of element {e}",
            f"{within} month(s)",
            *pct,
            "yes" if abs(d) < bc else "no",
        ]
        print("| " + " | ".join(cells) + " |")
    if args.out is not None:
        doc = {"campaigns": rows, "singles": singles, "f1_true_hz": f1_true, "states": table}
        args.out.write_text(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
