"""A shared road in joint identification: registration, offsets, road and f1 (issue 25).

Campaigns from the independent generator (:mod:`vbisi.synth.independent`, a monolithic full-FE
model that is not vbisi's simulator): on each bridge of :mod:`vbisi.experiments.robustness`
(default the 30 m / 3.05 Hz and the 20 m / 6 Hz ones), ``--crossings`` crossings (default 12) by the
stiff truck over one ISO 8608 class A road, at speeds 7-10 m/s, each with white acceleration noise
(the robustness grid's levels times ``--noise``, default 1) and its own GPS bias: the positions
handed to identification are the true ones shifted by ``b_i``, ``|b_i|`` uniform in 0.2-0.6 m
with a random sign (so the true offset is ``-b_i``). The prior is the truth x U(0.8, 1.2) per
parameter (seeded).

Each campaign is identified jointly twice from the same prior, with every crossing's offset free
under N(0, 0.5^2): ``[joint] road = "own"`` (today's) and ``road = "shared"`` (registration, then one
road under every crossing with the offsets inside the fit). Per campaign it reports:

- the registration's relative offsets against the truth (RMS, m) and the joint fit's;
- whether the absolute offset's 95 % interval (the mean of the crossings' offsets) holds the truth;
- the shared road's RMS error over the true road's RMS in 0.15-2 cycles/m (the true road on the
  same grid, both band-passed alike), where the estimated offsets put it and at the true absolute
  position (its shape), and the first run's own road (the ``own`` fit) alike;
- f1's error (%) and whether its 95 % interval holds the truth; wall time per crossing.

    nice -n 5 python benchmarks/joint_shared_road.py --campaigns 2 --out /tmp/jsr

Crossings are cached under OUT/cache (a rerun only re-identifies). Prints a Markdown table and
writes OUT/joint_shared_road.json.
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time
from pathlib import Path

import numpy as np

from vbisi.experiments import robustness as R
from vbisi.inverse.identify import Nuisance, identify
from vbisi.inverse.joint import JointObjective
from vbisi.inverse.objective import Measurement, Objective
from vbisi.model.params import Known, pack

NOISE = np.array(R.NOISE)
SIGMA = 0.5
BAND = (0.15, 2.0)


def _road(bridge: str, campaign: int):
    from vbisi.model.road import iso8608_profile

    beam = R.BRIDGES[bridge]
    return iso8608_profile("A", -60.0, beam.length + 60.0, np.random.default_rng(1000 + 10 * campaign))


def crossings(bridge: str, campaign: int, n: int, cache: Path, noise: float = 1.0):
    """The campaign's runs (Measurement), true offsets, true f1, the road."""
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import exact_run

    veh, beam = R.VEHICLES["stiff"], R.BRIDGES[bridge]
    road = _road(bridge, campaign)
    rng = np.random.default_rng(50_000 + 97 * campaign + list(R.BRIDGES).index(bridge))
    bias = rng.choice([-1.0, 1.0], n) * rng.uniform(0.2, 0.6, n)
    speeds = rng.uniform(7.0, 10.0, n)
    runs, f1 = [], None
    for k in range(n):
        # (keyed by n too: the speeds are drawn after the n biases, so crossing k depends on n)
        path = cache / f"{bridge}-c{campaign}-N{n}-{k}-n{noise:g}.pkl"
        if path.exists():
            cols, f1 = pickle.loads(path.read_bytes())
        else:
            res = simulate_crossing(veh, beam, road, float(speeds[k]), x_start=-20.0, x_after=12.0)
            f1 = float(res.truth["bridge_frequencies_hz"][0])
            cols = exact_run(
                res, beam.length, lead=8.0, noise_rms=noise * NOISE, rng=np.random.default_rng(k + 7)
            )
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(pickle.dumps((cols, f1)))
        x = np.column_stack([cols["x1"], cols["x2"]]) + bias[k]
        acc = np.column_stack([cols[c] for c in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")])
        runs.append(Measurement(cols["t"], x, acc, source=f"{bridge}-c{campaign}-{k}"))
    return runs, -bias, f1, road, Known.from_truth(veh, beam), pack(veh, beam)


def _band(y: np.ndarray, step: float) -> np.ndarray:
    from vbisi.inverse.registration import bandpass

    return bandpass(y, step, *BAND)


def road_error(x: np.ndarray, r: np.ndarray, road) -> float:
    """RMS of the band-passed difference over the band-passed true road's RMS."""
    step = float(x[1] - x[0])
    t, e = _band(road.elevation_at(x), step), _band(r, step)
    cut = slice(int(2.0 / step), x.size - int(2.0 / step))  # the filters' edges
    return float(np.sqrt(np.mean((e - t)[cut] ** 2)) / np.sqrt(np.mean(t[cut] ** 2)))


def one(bridge: str, campaign: int, n: int, cache: Path, modes=("own", "shared"), noise=1.0) -> list[dict]:
    runs, offsets, f1, road, known, truth = crossings(bridge, campaign, n, cache, noise)
    prior = truth * np.random.default_rng(5 + campaign).uniform(0.8, 1.2, truth.size)
    objs = [Objective(m, known) for m in runs]
    nu = Nuisance(offset="free", offset_sigma=SIGMA)
    rows = []
    for mode in modes:
        t0 = time.perf_counter()
        res = identify(JointObjective(objs, road=mode), prior, rng=0, noise_rms=noise * NOISE, nuisance=nu)
        wall = time.perf_counter() - t0
        est = np.array([res.extra["nuisance"][f"offset_m[{i}]"]["value"] for i in range(n)])
        std = np.array([res.extra["nuisance"][f"offset_m[{i}]"]["std"] or np.nan for i in range(n)])
        row = {
            "bridge": bridge,
            "campaign": campaign,
            "mode": mode,
            "n": n,
            "f1_err_pct": 100 * (res.frequencies_hz[0] / f1 - 1),
            "f1_covered": bool(
                res.uncertainty
                and res.uncertainty["f1_hz"]["ci95"][0] < f1 < res.uncertainty["f1_hz"]["ci95"][1]
            ),
            "rel_rms_m": float(np.sqrt(np.mean(((est - est.mean()) - (offsets - offsets.mean())) ** 2))),
            "abs_err_m": float(est.mean() - offsets.mean()),
            "offset_std_m": float(np.nanmedian(std)),
            # the runs' mean offset against its std (the common part dominates each run's std
            # once the runs are registered: the median run's std stands for it)
            "abs_z": float((est.mean() - offsets.mean()) / np.nanmedian(std)),
            "wall_s_per_crossing": wall / n,
        }
        co = res.extra.get("common_offset")
        if co is not None:  # identify's common-offset profile: its costs, f1 and shifts
            row["common_offset"] = co
            row["f1_err_pct_before_profile"] = 100 * (co["f1_hz"][0] / f1 - 1)
        reg = res.extra.get("registration")
        if reg is not None:
            rel = np.array([np.nan if v is None else v for v in reg["relative_m"]])
            row["reg_rel_rms_m"] = float(np.sqrt(np.nanmean((rel - (offsets - offsets.mean())) ** 2)))
            row["reg_registered"] = int(sum(reg["registered"]))
            a = reg["absolute_m"]
            row["reg_abs_covered"] = bool(a["ci95"][0] < offsets.mean() < a["ci95"][1])
            row["reg_abs_std_m"] = a["std"]
            sr = res.extra["shared_road"]
            row["road_err"] = road_error(sr.x, sr.r, road)
            # the road's shape: at the true absolute position (sr.x is where the runs' mean
            # estimated offset puts it; its error is the absolute offset's)
            row["road_err_true_abs"] = road_error(sr.x - row["abs_err_m"], sr.r, road)
        else:
            rd = res.road  # the first run's own road, at the true offset and at none
            row["road_err_own_positions"] = road_error(rd.x, 0.5 * (rd.R1 + rd.R2), road)
            x_true = rd.x + offsets[0]
            grid = rd.x
            row["road_err_true_offset"] = road_error(
                grid, np.interp(grid, x_true, 0.5 * (rd.R1 + rd.R2)), road
            )
        rows.append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/joint-shared-road"))
    ap.add_argument("--bridges", nargs="+", default=["L30-3.05Hz", "L20-6.0Hz"])
    ap.add_argument("--campaigns", type=int, default=2)
    ap.add_argument("--first", type=int, default=0, help="the first campaign's number")
    ap.add_argument("--crossings", type=int, default=12)
    ap.add_argument("--modes", nargs="+", default=["own", "shared"])
    ap.add_argument("--noise", type=float, default=1.0, help="x the robustness grid's noise levels")
    a = ap.parse_args(argv)
    rows = []
    for b in a.bridges:
        for c in range(a.first, a.first + a.campaigns):
            rows += one(b, c, a.crossings, a.out / "cache", tuple(a.modes), a.noise)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "joint_shared_road.json").write_text(json.dumps(rows, indent=1))
    keys = ["bridge", "campaign", "mode", "f1_err_pct", "f1_covered", "rel_rms_m", "reg_rel_rms_m",
            "abs_err_m", "abs_z", "reg_abs_covered", "road_err", "road_err_true_abs",
            "road_err_own_positions", "wall_s_per_crossing"]  # fmt: skip
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        cells = []
        for k in keys:
            v = r.get(k, "")
            cells.append(f"{v:.3g}" if isinstance(v, float) else str(v))
        print("| " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
