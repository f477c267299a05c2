"""Robustness benchmark: identification on sessions from the independent generator.

4 vehicle classes x 3 bridges x 4 perturbation sets (exact; noise; noise + GPS bias/latency
through preprocess; everything incl. engine lines and variable speed), prior within +-20 %
(``--prior-draw off20-30``: 20-30 % off, the stiffnesses by a common factor).
The grid and the scoring live in :mod:`vbisi.experiments.robustness` (also ``vbisi validate --robustness``).

    nice -n 5 python benchmarks/robustness.py --out /tmp/robustness [--quick] [--workers 2] [--weighting W]
        [--prior-draw within20|off20-30] [--prior-sigma 0.12]
        [--bridges 2x20m L30-bearings] [--vehicles stiff van heavy] [--seed 1]

``--pool DIR [DIR ...]`` runs nothing: it prints the per-bridge calibration table
(``calibration_table``) of earlier runs' ``robustness.json`` pooled (e.g. of three seeds, ``--seed``).
``--bridges`` / ``--vehicles`` replace the grid's (every set for each pair): any of the grid's
bridges or of ``SUPPORT_BRIDGES`` (two continuous 20 m spans ``2x20m``; the 30 m span on 1e10 N/m
end bearings ``L30-bearings``, on 1e9 N/m ``L30-bearings1e9``), not in the default grid.

Prints the Markdown summary table and writes OUT/robustness.csv, .json, .md; sessions are cached
in OUT/sessions (a rerun only re-identifies). docs/robustness.md quotes a full run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vbisi.experiments import robustness as R


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("robustness-out"))
    p.add_argument("--quick", action="store_true", help="3 sessions (< 1 minute)")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--max-evaluations", type=int, default=None, help="override the method's budget")
    p.add_argument(
        "--weighting", default=None, help="[method] weighting for every session (none, prewhiten, residual)"
    )
    p.add_argument("--prior-draw", choices=R.PRIOR_DRAWS, default="within20", help="how each prior is drawn")
    p.add_argument(
        "--prior-sigma", type=float, default=None, help="[method] prior_sigma (independent widths)"
    )
    bridges = [*R.BRIDGES, *R.SUPPORT_BRIDGES]
    p.add_argument("--bridges", nargs="+", choices=bridges, default=None, help="the grid's bridges instead")
    p.add_argument("--vehicles", nargs="+", choices=list(R.VEHICLES), default=None, help="… vehicles instead")
    p.add_argument("--seed", type=int, default=0, help="another draw of the sessions' roads, noise, priors")
    p.add_argument("--pool", nargs="+", type=Path, default=None, help="earlier OUT folders: pool, print")
    args = p.parse_args(argv)
    if args.pool:
        import json

        rows = [r for d in args.pool for r in json.loads((d / "robustness.json").read_text())["rows"]]
        print(R.calibration_table(rows))
        return 0

    def progress(row):
        f1 = row.get("f1_err")
        text = "failed: " + row.get("error", "") if f1 is None else f"f1 {100 * f1:+.2f} %"
        print(f"{row['session']:>28}: {text}, {row.get('identify_s', 0):.1f} s", file=sys.stderr, flush=True)

    doc = R.run(args.out, quick=args.quick, workers=args.workers, max_evaluations=args.max_evaluations,
                callback=progress, weighting=args.weighting, prior_draw=args.prior_draw,
                prior_sigma=args.prior_sigma, bridges=args.bridges, vehicles=args.vehicles,
                seed=args.seed)  # fmt: skip
    print(doc["markdown"])
    print(R.calibration_table(doc["rows"]))
    print(f"{doc['sessions']} sessions, {doc['wall_s']:.0f} s, commit {doc['commit']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
