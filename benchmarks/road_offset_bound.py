"""The shared road's error that the absolute offset alone allows (issue 25's road target).

A shared road is placed along the track by the crossings' common (absolute) offset, which on
field-like data is known to the GPS biases' mean and what the bridge adds: its posterior sd ``s``
is 0.08-0.16 m on :mod:`joint_acceptance`'s campaigns. A road whose shape were exact but whose
position is off by ``d ~ N(0, s^2)`` has the expected relative error

    e(s)^2 = E_d || B r(x + d) - B r(x) ||^2 / || B r(x) ||^2
           = 2 sum_n S_B(n) (1 - exp(-2 pi^2 n^2 s^2)) / sum_n S_B(n)

(``B`` the 0.15-2 cycles/m band of the target, ``S_B`` the road's band-passed spectrum). This is
a floor for any estimator of these data: the road's position is no better known than ``s``.
Here it is evaluated on each campaign's own true road (its band-passed profile shifted by the
Gauss-Hermite nodes of ``N(0, s^2)``, the same :func:`joint_shared_road.road_error` as the
acceptance), with ``s`` the campaign's reported absolute-offset sd, beside:

- ``at |d|``: the error of the true road shifted by the campaign's actual absolute-offset error;
- the measured road error and its shape part (the estimate at the true absolute position);
- ``s*``: the offset sd at which the floor reaches the target's 0.3.

    python benchmarks/road_offset_bound.py --out /tmp/jacc

reads OUT/fits/*-n12-joint-shared.json (written by ``joint_acceptance.py``) and prints a table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import scipy.optimize

sys.path.insert(0, str(Path(__file__).resolve().parent))

import joint_acceptance as A
import joint_shared_road as S
from vbisi.experiments import robustness as R

TARGET = 0.3
"""The issue's road target: RMS error over the true road's RMS in 0.15-2 cycles/m."""
NODES = 24
"""Gauss-Hermite nodes of the expectation over the offset error."""


def shifted_error(x: np.ndarray, road, d: float) -> float:
    """The acceptance's road error of the true road itself, displaced by ``d`` (m)."""
    return S.road_error(x, road.elevation_at(x + d), road)


def floor(x: np.ndarray, road, s: float) -> float:
    """``sqrt(E_d e(d)^2)``, ``d ~ N(0, s^2)``: the error an exact shape placed with sd ``s`` has."""
    z, w = np.polynomial.hermite_e.hermegauss(NODES)
    e2 = [shifted_error(x, road, s * zi) ** 2 for zi in z]
    return float(np.sqrt(np.dot(w, e2) / w.sum()))


def campaign_row(doc: dict, bridge: str, road_kind: str, c: int) -> dict:
    """One campaign's floor, its actual shift's error, and the measured errors."""
    beam = R.BRIDGES[bridge]
    road = A.road_profile(bridge, road_kind, c)
    x = np.arange(-9.0, beam.length + 9.0, 0.01)  # the shared road's span in these fits
    s, d = float(doc["abs_std_m"]), float(doc["abs_err_m"])
    f = floor(x, road, s)
    star = scipy.optimize.brentq(lambda v: floor(x, road, v) - TARGET, 1e-3, 1.0, xtol=1e-3)
    return {
        "campaign": f"{bridge} {road_kind} c{c}",
        "s": s,
        "d": d,
        "floor": f,
        "at_d": shifted_error(x, road, d),
        "measured": float(doc["road_err"]),
        "shape": float(doc["road_err_shape"]),
        "s_star": star,
    }


def table(rows: list[dict]) -> str:
    head = (
        "| campaign | offset sd s (m) | offset error d (m) | floor e(s) | true road shifted by d "
        "| measured (shape) | s at floor 0.3 (m) |\n|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"| {r['campaign']} | {r['s']:.3f} | {r['d']:+.3f} | {r['floor']:.2f} | {r['at_d']:.2f} "
        f"| {r['measured']:.2f} ({r['shape']:.2f}) | {r['s_star']:.3f} |\n"
        for r in rows
    )
    n = len(rows)
    allowed = [r for r in rows if r["floor"] <= TARGET]
    met = sum(r["measured"] <= TARGET for r in rows)
    met_allowed = sum(r["measured"] <= TARGET for r in allowed)
    return (
        head + body + f"\n{n} campaigns: floor <= {TARGET} in {len(allowed)}; measured <= {TARGET} in {met} "
        f"({met_allowed} of the {len(allowed)} the floor allows).\n"
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--out", type=Path, required=True, help="joint_acceptance.py's --out folder")
    p.add_argument("--crossings", type=int, default=12)
    a = p.parse_args(argv)
    rows = []
    for bridge in A.BRIDGES:
        for kind in A.ROADS:
            for path in sorted((a.out / "fits").glob(f"{bridge}-{kind}-c*-n{a.crossings}-joint-shared.json")):
                c = int(path.name[len(f"{bridge}-{kind}-c") :].split("-", 1)[0])
                rows.append(campaign_row(json.loads(path.read_text()), bridge, kind, c))
    if not rows:
        print(f"no joint fits under {a.out / 'fits'}", file=sys.stderr)
        return 2
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
