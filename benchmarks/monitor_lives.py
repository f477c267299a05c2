"""Change detection on simulated bridge lives: detection delay, false alarms, location (docs/monitoring.md).

``python benchmarks/monitor_lives.py`` (about 8 CPU-minutes on first use; the identified
crossings are cached in ``--cache`` and a rerun only rebuilds the lives).

Design (within a budget of minutes, not days): crossings of the paper's 30 m, 7-element bridge
are simulated and identified **for real**, one pool per bridge state (healthy; 10 % and 20 %
loss of each element) and noise level (5 % and 1 % of each channel's RMS), with the variation
of a life (vbisi.monitor.life: speed U(7, 10) m/s, body mass +-10 %, road seed, noise seed).
The identification's prior is the blueprint with a fixed error (vehicle x U(0.8, 1.2), bridge
x U(0.9, 1.1), drawn once: a fleet's one prior) and the loaded total mass as known. Lives are
then built by drawing crossings from the pools, 20 a month: 12 baseline months from one half
of the healthy pool, then monitored months from the other half (healthy lives) or from a
damaged pool. Lives share their pools' crossings, so rates are over lives *given these pools*;
the pool sizes are printed. A check is made at the end of every monitored month with
``detect_change`` (baseline = the 12 months; recent windows 30/60/90 days; alpha = 1 %).

Seasonal lives: a +-3 % f1 swing is applied to the identified estimates (f1 x g, EI x g^2,
g from the temperature of the crossing's day) -- valid because the identification follows a
uniform EI scale; this is checked on a real pool identified at EI x 1.03^2 (printed).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np

from vbisi.config import parse_identification, parse_scenario
from vbisi.monitor.change import Estimates, detect_change
from vbisi.monitor.life import (
    MONTH_DAYS,
    LifeSpec,
    identification_text,
    plan_life,
    season,
    simulate_life_crossing,
)

N_EL = 7
DAY0 = 0.0


def base_scenario():
    text = resources.files("vbisi").joinpath("presets", "paper.toml").read_text("utf-8")
    return parse_scenario(tomllib.loads(text), "preset:paper")


def prior_error(n: int) -> np.ndarray:
    rng = np.random.default_rng(2024)
    f = np.ones(n)
    f[:9] = rng.uniform(0.8, 1.2, 9)  # vehicle
    f[9:] = rng.uniform(0.9, 1.1, n - 9)  # bridge: rhoA, alpha, beta, EI_j
    return f


def identify_pool(base, state, noise, n, seed, ei_scale=1.0):
    """Identify ``n`` crossings of one bridge state; per crossing log f1, log EI_j and their std."""
    from vbisi.objective import Measurement
    from vbisi.workflows import run_identification

    damage = () if state is None else ({"element": state[0], "factor": state[1]},)
    b = base
    if ei_scale != 1.0:
        b = dataclasses.replace(
            base, beam=dataclasses.replace(base.beam, EI=tuple(v * ei_scale for v in base.beam.EI))
        )
    spec = LifeSpec(
        months_healthy=0, months_damaged=1, per_month=n, damage=damage, noise_fraction=noise, seed=seed
    )
    rows = []
    err = None
    for c in plan_life(b, spec):
        cr = simulate_life_crossing(c)
        cfg = parse_identification(tomllib.loads(identification_text(base, c)))
        if err is None:
            err = prior_error(cfg.prior.size)
        cfg = dataclasses.replace(cfg, prior=cfg.prior * err)
        res = run_identification(Measurement(cr.result.t, cr.result.x_axles, cr.acc), cfg)
        u = res.uncertainty or {}
        up, ud = u.get("parameters", {}), u.get("derived", {})
        rows.append(
            {
                "f1": float(res.frequencies_hz[0]),
                "f1_s": float(ud.get("f1_hz", {}).get("std_log", np.nan)),
                "ei": [float(res.params[f"EI_{j + 1}"]) for j in range(N_EL)],
                "ei_s": [float(up.get(f"EI_{j + 1}", {}).get("std_log", np.nan)) for j in range(N_EL)],
                "converged": bool(res.success),
                "nfev": int(res.nfev),
            }
        )
    return rows


def pools(base, cache: Path, sizes: dict):
    """Identify (or read from the cache) every pool; a pool is made of chunks (n, seed)."""
    cache.mkdir(parents=True, exist_ok=True)
    out, cpu = {}, 0.0
    for key, (state, noise, chunks, scale) in sizes.items():
        out[key] = []
        for n, seed in chunks:
            path = cache / f"{key}-n{n}-s{seed}.json"
            if path.is_file():
                out[key] += json.loads(path.read_text())
                continue
            t0 = time.process_time()
            rows = identify_pool(base, state, noise, n, seed, scale)
            dt = time.process_time() - t0
            cpu += dt
            path.write_text(json.dumps(rows))
            out[key] += rows
            print(f"  pool {key}: {n} crossings (seed {seed}) identified in {dt:.1f} CPU s", flush=True)
    return out, cpu


def arrays(rows):
    y = np.log([r["f1"] for r in rows])
    s = np.array([r["f1_s"] for r in rows])
    ye = np.log(np.array([r["ei"] for r in rows]))
    se = np.array([r["ei_s"] for r in rows])
    return y, s, ye, se


class Life:
    """Draw a life's crossings from pools and run the monthly checks."""

    def __init__(self, rng, base_pool, spec_season=None, use_temperature=True):
        self.rng = rng
        self.base_pool = base_pool
        self.season = spec_season
        self.use_temperature = use_temperature

    def draw(self, pool, idx, m0):
        """The crossings ``idx`` of a pool at 20 a month from month ``m0``."""
        y, s, ye, se = pool
        months = idx.size // 20
        t = np.concatenate([m0 * MONTH_DAYS + np.sort(self.rng.uniform(0, MONTH_DAYS, 20)) + m * MONTH_DAYS
                            for m in range(months)])  # fmt: skip
        y, ye = y[idx].copy(), ye[idx].copy()
        T = None
        if self.season is not None:
            Ttrue, factor = season(t, self.season)
            y += 0.5 * np.log(factor)
            ye += np.log(factor)[:, None]
            T = Ttrue + self.rng.normal(0, self.season.temperature_error, t.size)
        return t, y, s[idx], ye, se[idx], T

    def run(self, damaged_pool, months):
        """Monthly checks of one life; ``damaged_pool`` None: the healthy pool goes on.

        Every crossing of a life is a different identified crossing (drawn without
        replacement), the baseline's apart from the monitored months'.
        """
        nb, nr = 12 * 20, months * 20
        if damaged_pool is None:
            perm = self.rng.permutation(self.base_pool[0].size)
            ib, ir, damaged_pool = perm[:nb], perm[nb : nb + nr], self.base_pool
        else:
            ib = self.rng.choice(self.base_pool[0].size, nb, replace=False)
            ir = self.rng.choice(damaged_pool[0].size, nr, replace=False)
        tb, yb, sb, yeb, seb, Tb = self.draw(self.base_pool, ib, 0)
        tr, yr, sr, yer, ser, Tr = self.draw(damaged_pool, ir, 12)
        if not self.use_temperature:
            Tb = Tr = None
        base = Estimates(tb, yb, sb, Tb)
        eb = [Estimates(tb, yeb[:, j], seb[:, j], Tb) for j in range(N_EL)]
        results = []
        for m in range(1, months + 1):
            k = tr < (12 + m) * MONTH_DAYS
            rec = Estimates(tr[k], yr[k], sr[k], None if Tr is None else Tr[k])
            er = [Estimates(tr[k], yer[k, j], ser[k, j], None if Tr is None else Tr[k]) for j in range(N_EL)]
            results.append(detect_change(base, rec, alpha=0.01, elements_baseline=eb, elements_recent=er))
        return results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, default=Path("benchmarks/.monitor_cache"))
    ap.add_argument("--lives", type=int, default=100, help="lives per bridge state")
    ap.add_argument("--quick", action="store_true", help="tiny pools (a smoke test of the script)")
    args = ap.parse_args()
    q = args.quick
    base = base_scenario()
    n = (lambda k: max(3, k // 25)) if q else (lambda k: k)

    def chunks(*pairs):  # (n, seed) chunks: a pool grown later keeps its cached first chunk
        return [(n(k), seed) for k, seed in pairs]

    sizes = {
        "healthy-5": (None, 0.05, chunks((300, 1), (300, 101)), 1.0),
        "healthy-1": (None, 0.01, chunks((80, 2), (160, 102)), 1.0),
        "warm-5": (None, 0.05, chunks((30, 3), (70, 103)), 1.03**2),
    }
    for e in range(1, N_EL + 1):
        if e in (3, 4, 5):
            c10, c20 = ((60, 10 + e), (140, 110 + e)), ((30, 20 + e), (70, 120 + e))
        elif e in (2, 6):
            c10, c20 = ((30, 10 + e), (70, 110 + e)), ((30, 20 + e), (70, 120 + e))
        else:
            c10, c20 = ((20, 10 + e), (40, 110 + e)), ((20, 20 + e), (40, 120 + e))
        sizes[f"e{e}-10-5"] = ((e, 0.9), 0.05, chunks(*c10), 1.0)
        sizes[f"e{e}-20-5"] = ((e, 0.8), 0.05, chunks(*c20), 1.0)
        sizes[f"e{e}-20-1"] = ((e, 0.8), 0.01, chunks((20, 30 + e), (40, 130 + e)), 1.0)
        sizes[f"e{e}-10-1"] = ((e, 0.9), 0.01, chunks((15, 40 + e), (45, 140 + e)), 1.0)
    print(f"pools: {', '.join(f'{k} ({sum(c[0] for c in v[2])})' for k, v in sizes.items())}", flush=True)
    P, cpu = pools(base, args.cache, sizes)
    print(f"identification: {cpu:.0f} CPU s this run (cached pools cost nothing)")
    A = {k: arrays(v) for k, v in P.items()}
    conv = {k: np.mean([r["converged"] for r in v]) for k, v in P.items()}
    print(f"converged fraction: min {min(conv.values()):.2f}")
    rng = np.random.default_rng(0)
    L = args.lives
    y_h, y_w = A["healthy-5"][0], A["warm-5"][0]
    print("\n## Seasonal shortcut check (identified, real): EI x 1.03^2 should move log f1 by "
          f"{np.log(1.03):.4f}: measured {y_w.mean() - y_h.mean():+.4f} +- "
          f"{np.sqrt(y_w.var(ddof=1) / y_w.size + y_h.var(ddof=1) / y_h.size):.4f} "
          f"(n = {y_w.size} vs {y_h.size})")  # fmt: skip
    per = {k: float(np.std(v[0], ddof=1)) for k, v in A.items() if k.startswith("healthy")}
    print(f"per-crossing sd of log f1: 5 % noise {per['healthy-5']:.4f}, 1 % noise {per['healthy-1']:.4f}")

    def rates(noise, basep, season_spec=None, use_t=True, months=3, lives=L, healthy=True):
        rows = []
        for e in range(1, N_EL + 1):
            for loss in (10, 20):
                key = f"e{e}-{loss}-{noise}"
                delays, top2, pair, top1 = [], 0, 0, 0
                for _ in range(lives):
                    res = Life(rng, basep, season_spec, use_t).run(A[key], months)
                    d = next((m + 1 for m, r in enumerate(res) if r.changed), None)
                    delays.append(d)
                    r = res[(d or months) - 1]
                    ranked = [x.element for x in r.elements]
                    top2 += e in ranked[:2]
                    top1 += ranked[0] == e
                    pair += ranked[0] in (e, N_EL + 1 - e)
                within = {m: np.mean([d is not None and d <= m for d in delays]) for m in (1, 2, 3)}
                rows.append((e, loss, within, top1 / lives, top2 / lives, pair / lives, A[key][0].size))
        fa_checks = fa = 0
        confounded = 0
        for _ in range(lives if healthy else 0):
            res = Life(rng, basep, season_spec, use_t).run(None, 12)
            fa += sum(r.changed for r in res)
            fa_checks += len(res)
            confounded += res[-1].confounded
        return rows, fa / max(fa_checks, 1), fa_checks, confounded / lives

    def table(title, out):
        rows, fa, nchk, conf = out
        print(f"\n## {title}")
        print("| element | loss | pool | detected <= 1 month | <= 2 | <= 3 | top-1 | top-2 | top-1 in pair |")
        print("|---|---|---|---|---|---|---|---|---|")
        for e, loss, w, t1, t2, pr, npool in rows:
            cells = [f"{v:.2f}" for v in (w[1], w[2], w[3], t1, t2, pr)]
            print(f"| {e} | {loss} % | {npool} | " + " | ".join(cells) + " |")
        if nchk:
            print(f"false alarms over 12 healthy months: {fa:.4f} of {nchk} checks; "
                  f"'confounded' said in {conf:.2f} of the healthy lives")  # fmt: skip

    t0 = time.process_time()
    print(f"\nlives per state: {L}; 12 baseline months, checks monthly, alpha = 0.01")
    h5, h1 = A["healthy-5"], A["healthy-1"]
    table("5 % sensor noise, no season", rates(5, h5))
    table("1 % sensor noise, no season (location; no healthy lives: the pool holds one baseline)",
          rates(1, h1, healthy=False))  # fmt: skip
    sp = LifeSpec(seasonal_f1=0.03)
    table("5 % noise, +-3 % seasonal f1 swing, temperature recorded", rates(5, h5, sp, True))
    table("5 % noise, +-3 % seasonal f1 swing, no temperature", rates(5, h5, sp, False))
    print(f"\nlives: {time.process_time() - t0:.0f} CPU s")


if __name__ == "__main__":
    main()
