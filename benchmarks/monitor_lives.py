"""Change detection on simulated bridge lives: detection delay, false alarms, location (docs/monitoring.md).

``python benchmarks/monitor_lives.py [--lives 100] [--only KEY,KEY]`` identifies the pools that
are not cached yet (``--cache``; about 1.5 CPU s a crossing with vbisi's simulator, 2.8 with
the independent generator) and rebuilds the lives from the cached pools.

Design (a budget of CPU-minutes, not days). Crossings of the paper's 30 m, 7-element bridge are
simulated and identified **for real** (vbisi's default MAP estimator), one pool per bridge
state: healthy; 10 % and 20 % loss of an element; the season (EI(T) simulated in every
crossing: ``LifeSpec(seasonal_f1=0.03)``, the crossing's own day and recorded temperature); the
independent generator (:mod:`vbisi.independent`, another model and integrator) for a subset.
Every crossing has the variation of a life (speed U(7, 10) m/s, body mass +-10 %, road seed,
noise seed). The identification's prior is the blueprint with a fixed error (vehicle x
U(0.8, 1.2), bridge x U(0.9, 1.1), drawn once: a fleet's one prior), the loaded mass known.
Each row keeps every parameter, its interval and the posterior covariance of the bridge block.

Lives are drawn from the pools, 20 crossings a month: a baseline from the healthy pool, then
monitored months from a damaged pool (or from the healthy crossings not in the baseline),
without replacement where the pool allows, else with it (the tables say which). A check at
the end of every monitored month, three methods:

- ``old``: log f1, windows Bonferroni-adjusted, location by each element's log EI (the
  previous release's check);
- ``f1``: log f1 with the exact (joint normal) adjustment over the windows;
- ``index``: the stiffness index (:func:`vbisi.monitor.change.stiffness_projection`: the
  GLS combination of the 10 bridge estimates), exact windows, location by each element's
  log EI (what ``vbisi monitor check`` now does);
- ``index-loss``: the same, one-sided (``--direction loss``: only a stiffness loss counts).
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
from vbisi.monitor.change import Estimates, detect_change, stiffness_projection
from vbisi.monitor.life import MONTH_DAYS, LifeSpec, identification_text, plan_life, simulate_life_crossing

N_EL = 7
BLOCK = ("rhoA", "alpha", "beta", *(f"EI_{j + 1}" for j in range(N_EL)))
METHODS = ("old", "f1", "index", "index-loss")


def base_scenario():
    text = resources.files("vbisi").joinpath("presets", "paper.toml").read_text("utf-8")
    return parse_scenario(tomllib.loads(text), "preset:paper")


def prior_error(n: int) -> np.ndarray:
    rng = np.random.default_rng(2024)
    f = np.ones(n)
    f[:9] = rng.uniform(0.8, 1.2, 9)  # vehicle
    f[9:] = rng.uniform(0.9, 1.1, n - 9)  # bridge: rhoA, alpha, beta, EI_j
    return f


def identify_pool(base, damage, noise, n, seed, *, season=False, months=(0, 1), generator="fast"):
    """Identify the crossings of months ``months`` (per_month ``n``) of one life plan."""
    from vbisi.objective import Measurement
    from vbisi.workflows import run_identification

    m0, m1 = months
    spec = LifeSpec(months_healthy=m0, months_damaged=m1 - m0, per_month=n, damage=damage,
                    noise_fraction=noise, seed=seed, seasonal_f1=0.03 if season else 0.0)  # fmt: skip
    rows, err = [], None
    for c in (c for c in plan_life(base, spec) if c.day >= m0 * MONTH_DAYS):
        cr = simulate_life_crossing(c, generator)
        res_t = cr.result.t if generator == "fast" else cr.t
        res_x = cr.result.x_axles if generator == "fast" else cr.x_axles
        cfg = parse_identification(tomllib.loads(identification_text(base, c)))
        err = prior_error(cfg.prior.size) if err is None else err
        cfg = dataclasses.replace(cfg, prior=cfg.prior * err)
        res = run_identification(Measurement(res_t, res_x, cr.acc), cfg)
        u = res.uncertainty or {}
        up, ud = u.get("parameters", {}), u.get("derived", {})
        names = list(res.params)
        idx = [names.index(k) for k in BLOCK]
        cov = np.asarray(u["covariance_log"])[np.ix_(idx, idx)].tolist() if "covariance_log" in u else None
        rows.append({
            "f1": float(res.frequencies_hz[0]),
            "f1_s": float(ud.get("f1_hz", {}).get("std_log", np.nan)),
            "params": {k: float(v) for k, v in res.params.items()},
            "std": {k: float(up.get(k, {}).get("std_log", np.nan)) for k in names},
            "converged": bool(res.success), "nfev": int(res.nfev),
            "day": c.day, "T": c.temperature, "T_factor": c.temperature_factor,
            "speed": float(c.scenario.run.speed), "names": names,
            "prior": [float(v) for v in cfg.prior], "prior_sigma": cfg.method.get("prior_sigma"),
            "cov_bridge": cov,
        })  # fmt: skip
    return rows


def element(e, f):
    return ({"element": e, "factor": f},)


def pool_specs() -> list[tuple[str, dict]]:
    """Every pool, in the order they are identified (a budget cut keeps the first ones)."""
    J = [("h5a", dict(damage=(), noise=0.05, n=100, seed=1)),
         ("e4-20-5a", dict(damage=element(4, 0.8), noise=0.05, n=30, seed=24)),
         ("e4-10-5a", dict(damage=element(4, 0.9), noise=0.05, n=40, seed=14)),
         ("h5b", dict(damage=(), noise=0.05, n=100, seed=101)),
         ("e3-10-5a", dict(damage=element(3, 0.9), noise=0.05, n=40, seed=13)),
         ("e5-10-5a", dict(damage=element(5, 0.9), noise=0.05, n=40, seed=15))]  # fmt: skip
    J += [(f"e{e}-20-5a", dict(damage=element(e, 0.8), noise=0.05, n=30, seed=20 + e)) for e in (2, 6)]
    J += [("ih5a", dict(damage=(), noise=0.05, n=30, seed=401, generator="independent")),
          ("ie4-20-5a", dict(damage=element(4, 0.8), noise=0.05, n=20, seed=424,
                             generator="independent"))]  # fmt: skip
    J += [("hs5a", dict(damage=(), noise=0.05, n=4, seed=201, season=True, months=(0, 12))),
          ("es4-20-5a", dict(damage=element(4, 0.8), noise=0.05, n=20, seed=224, season=True,
                             months=(12, 13))),
          ("es4-10-5a", dict(damage=element(4, 0.9), noise=0.05, n=10, seed=214, season=True,
                             months=(12, 15)))]  # fmt: skip
    J += [(f"e{e}-20-5a", dict(damage=element(e, 0.8), noise=0.05, n=30, seed=20 + e)) for e in (3, 5)]
    J += [(f"e{e}-10-5a", dict(damage=element(e, 0.9), noise=0.05, n=30, seed=10 + e)) for e in (2, 6)]
    for e in (1, 7):
        J += [(f"e{e}-20-5a", dict(damage=element(e, 0.8), noise=0.05, n=20, seed=20 + e)),
              (f"e{e}-10-5a", dict(damage=element(e, 0.9), noise=0.05, n=20, seed=10 + e))]  # fmt: skip
    J += [("ie4-10-5a", dict(damage=element(4, 0.9), noise=0.05, n=30, seed=414, generator="independent")),
          ("ih5b", dict(damage=(), noise=0.05, n=30, seed=402, generator="independent")),
          ("h1a", dict(damage=(), noise=0.01, n=60, seed=2))]  # fmt: skip
    J += [
        (f"e{e}-20-1a", dict(damage=element(e, 0.8), noise=0.01, n=20, seed=30 + e)) for e in (3, 4, 5, 2, 6)
    ]
    J += [("h5c", dict(damage=(), noise=0.05, n=100, seed=301))]
    J += [(f"e{e}-10-5b", dict(damage=element(e, 0.9), noise=0.05, n=40, seed=110 + e)) for e in (3, 4, 5)]
    return J


def build_pools(cache: Path, only=None) -> None:
    base = base_scenario()
    cache.mkdir(parents=True, exist_ok=True)
    for key, kw in pool_specs():
        path = cache / f"{key}.json"
        if path.is_file() or (only is not None and key not in only):
            continue
        t0 = time.process_time()
        rows = identify_pool(base, **kw)
        path.write_text(json.dumps(rows))
        print(
            f"  pool {key}: {len(rows)} crossings identified in {time.process_time() - t0:.0f} CPU s",
            flush=True,
        )


def load(cache: Path, prefix: str):
    """Every cached chunk of a pool (``e4-20-5`` reads e4-20-5a, e4-20-5b, ...) as arrays."""
    rows = []
    for p in sorted(cache.glob(f"{prefix}?.json")):
        rows += json.loads(p.read_text())
    if not rows:
        return None
    return {
        "f1": np.log([r["f1"] for r in rows]),
        "Z": np.log([[r["params"][k] for k in BLOCK] for r in rows]),
        "C": np.array([r["cov_bridge"] for r in rows], float),
        "sigma": float(rows[0]["prior_sigma"]),
        "day": np.array([r["day"] for r in rows]),
        "T": np.array([r["T"] for r in rows]),
        "converged": float(np.mean([r["converged"] for r in rows])),
    }


def check(method, tb, B, tr, R, Tb=None, Tr=None):
    """One check: baseline arrays B (dict of selected rows), recent R, times in days."""
    nb, nr = np.full(tb.size, np.nan), np.full(tr.size, np.nan)
    if method in ("old", "f1"):
        base, rec = Estimates(tb, B["f1"], nb, Tb), Estimates(tr, R["f1"], nr, Tr)
        eb = [Estimates(tb, B["Z"][:, 3 + j], nb, Tb) for j in range(N_EL)]
        er = [Estimates(tr, R["Z"][:, 3 + j], nr, Tr) for j in range(N_EL)]
        adjust = "bonferroni" if method == "old" else "exact"
        return detect_change(base, rec, elements_baseline=eb, elements_recent=er, window_adjust=adjust)
    proj = stiffness_projection(B["Z"], B["C"], B["sigma"], BLOCK, temperature=Tb)
    base = Estimates(tb, B["Z"] @ proj.stiffness, nb, Tb)
    rec = Estimates(tr, R["Z"] @ proj.stiffness, nr, Tr)
    eb = [Estimates(tb, B["Z"][:, 3 + j], nb, Tb) for j in range(N_EL)]  # location: each log EI_j
    er = [Estimates(tr, R["Z"][:, 3 + j], nr, Tr) for j in range(N_EL)]
    direction = "loss" if method == "index-loss" else "any"
    return detect_change(
        base,
        rec,
        elements_baseline=eb,
        elements_recent=er,
        variance_factor=proj.variance_factor,
        direction=direction,
    )


def pick(P, idx):
    return {"f1": P["f1"][idx], "Z": P["Z"][idx], "C": P["C"][idx], "sigma": P["sigma"]}


def monthly_times(rng, months, m0):
    return np.concatenate(
        [(m0 + m) * MONTH_DAYS + np.sort(rng.uniform(0, MONTH_DAYS, 20)) for m in range(months)]
    )


def run_lives(H, D, e, *, lives, months, nb, rng, methods=METHODS):
    """Rates of one bridge state (D None: healthy lives, the false-alarm count).

    ``both`` (with ``f1`` and ``index``): an alarm when ``2 min(p_f1, p_index) < alpha``
    (Bonferroni over the two statistics), located by the index's check.
    """
    derived = ("both",) if {"f1", "index"} <= set(methods) else ()
    out = {
        m: {"first": [], "alarms": 0, "checks": 0, "top1": 0, "top2": 0, "pair": 0}
        for m in (*methods, *derived)
    }
    replace = False
    for _ in range(lives):
        ib = rng.choice(H["f1"].size, nb, replace=False)
        if D is None:
            rest = np.setdiff1d(np.arange(H["f1"].size), ib)
            replace = rest.size < 20 * months
            ir, src = rng.choice(rest, 20 * months, replace=replace), H
        else:
            replace = D["f1"].size < 20 * months
            ir, src = rng.choice(D["f1"].size, 20 * months, replace=replace), D
        tb, tr = monthly_times(rng, nb // 20, 0), monthly_times(rng, months, nb // 20)
        B, R = pick(H, ib), pick(src, ir)
        done = {}
        for m in (*methods, *derived):
            if m == "both":
                res = [
                    dataclasses.replace(b, changed=2 * min(a.p_value, b.p_value) < b.alpha)
                    for a, b in zip(done["f1"], done["index"], strict=True)
                ]
            else:
                res = []
                for k in range(1, months + 1):
                    sel = tr < (nb // 20 + k) * MONTH_DAYS
                    Rk = {q: (v[sel] if q != "sigma" else v) for q, v in R.items()}
                    res.append(check(m, tb, B, tr[sel], Rk))
            done[m] = res
            o = out[m]
            o["alarms"] += sum(r.changed for r in res)
            o["checks"] += len(res)
            d = next((k + 1 for k, r in enumerate(res) if r.changed), None)
            o["first"].append(d)
            if D is not None:
                ranked = [x.element for x in res[(d or months) - 1].elements]
                o["top1"] += ranked[0] == e
                o["top2"] += e in ranked[:2]
                o["pair"] += ranked[0] in (e, N_EL + 1 - e)
    return out, replace


def seasonal_lives(HS, DS, e, *, lives, months, rng, use_temperature):
    """Lives on the seasonal pools: each crossing keeps its own day and recorded temperature."""
    out = {m: {"first": [], "top2": 0} for m in METHODS}
    nb = HS["f1"].size
    for _ in range(lives):
        ib = rng.permutation(nb)  # the whole year (the pool is one baseline): resampled order only
        ir = rng.choice(DS["f1"].size, DS["f1"].size, replace=True)
        B, R = pick(HS, ib), pick(DS, ir)
        tb, tr = HS["day"][ib], DS["day"][ir]
        Tb, Tr = (HS["T"][ib], DS["T"][ir]) if use_temperature else (None, None)
        for m in METHODS:
            res = []
            for k in range(1, months + 1):
                sel = tr < (12 + k) * MONTH_DAYS
                Rk = {q: (v[sel] if q != "sigma" else v) for q, v in R.items()}
                res.append(check(m, tb, B, tr[sel], Rk, Tb, None if Tr is None else Tr[sel]))
            d = next((k + 1 for k, r in enumerate(res) if r.changed), None)
            out[m]["first"].append(d)
            out[m]["confounded"] = out[m].get("confounded", 0) + res[-1].confounded
            out[m]["top2"] += e in [x.element for x in res[(d or months) - 1].elements][:2]
    return out


def nc_table(cache: Path, H) -> None:
    """Per-crossing signal-to-noise of each pool's mean shift: what limits the rates.

    NC1 = (mean shift)^2 / per-crossing variance, of log f1 and of the stiffness index (the
    projection fitted on the healthy pool), less its small-sample bias (1/n_d + 1/n_h); a
    test over n crossings sees sqrt(n NC1) standard errors.
    """
    proj = stiffness_projection(H["Z"], H["C"], H["sigma"], BLOCK)
    yh = H["Z"] @ proj.stiffness
    print("\n| element | loss | pool | shift of log f1 (%) | NC1 f1 | shift of the index (%) | NC1 index |")
    print("|---|---|---|---|---|---|---|")
    for e in range(1, N_EL + 1):
        for loss in (10, 20):
            D = load(cache, f"e{e}-{loss}-5")
            if D is None:
                continue
            bias = 1 / D["f1"].size + 1 / H["f1"].size
            d1 = D["f1"].mean() - H["f1"].mean()
            di = (D["Z"] @ proj.stiffness).mean() - yh.mean()
            nc1 = d1**2 / H["f1"].var(ddof=1) - bias
            nci = di**2 / (yh.var(ddof=1) * proj.variance_factor) - bias
            cells = f"{100 * d1:+.2f} | {nc1:.3f} | {100 * di:+.2f} | {nci:.3f}"
            print(f"| {e} | {loss} % | {D['f1'].size} | {cells} |")


def within(first, k):
    return float(np.mean([d is not None and d <= k for d in first]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, default=Path("benchmarks/.monitor_cache"))
    ap.add_argument("--lives", type=int, default=100, help="lives per bridge state")
    ap.add_argument("--only", help="identify only these pools (comma-separated keys)")
    ap.add_argument("--no-identify", action="store_true", help="use the cached pools only")
    ap.add_argument("--sections", default="main,independent,season", help="which tables")
    args = ap.parse_args()
    sections = set(args.sections.split(","))
    if not args.no_identify:
        build_pools(args.cache, None if args.only is None else set(args.only.split(",")))
    rng = np.random.default_rng(0)
    L = args.lives
    H = load(args.cache, "h5")
    nb = min(240, (H["f1"].size - 60) // 20 * 20)
    print(f"healthy pool (5 % noise): {H['f1'].size} crossings; baseline {nb} crossings ({nb // 20} months); "
          f"per-crossing sd of log f1 {H['f1'].std(ddof=1):.4f}; lives per state {L}")  # fmt: skip
    nc_table(args.cache, H)
    if "main" in sections:
        main_tables(args.cache, H, L, nb, rng)
    if "independent" in sections:
        independent_tables(args.cache, L, rng)
    if "season" in sections:
        season_tables(args.cache, L, rng)


def main_tables(cache, H, L, nb, rng):
    print(
        "\n| element | loss | pool | method | detected <= 1 month | <= 2 | <= 3 "
        "| top-1 | top-2 | top-1 in pair |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for e in range(1, N_EL + 1):
        for loss in (10, 20):
            D = load(cache, f"e{e}-{loss}-5")
            if D is None:
                continue
            out, repl = run_lives(H, D, e, lives=L, months=3, nb=nb, rng=rng)
            for m in out:
                o = out[m]
                cells = [within(o["first"], k) for k in (1, 2, 3)] + [
                    o[x] / L for x in ("top1", "top2", "pair")
                ]
                pool = f"{D['f1'].size}{' (r)' if repl else ''}"
                print(
                    f"| {e} | {loss} % | {pool} | {m} | " + " | ".join(f"{v:.2f}" for v in cells) + " |",
                    flush=True,
                )
    out, repl = run_lives(H, None, 0, lives=L, months=3, nb=nb, rng=rng)
    print("\nfalse alarms (healthy monitored months, monthly checks): "
          + ", ".join(f"{m} {out[m]['alarms']}/{out[m]['checks']} = {out[m]['alarms'] / out[m]['checks']:.4f}"
                      for m in out)
          + (" (monitored crossings drawn with replacement)" if repl else ""))  # fmt: skip


def independent_tables(cache, L, rng):
    """The independent generator: healthy 30 (a baseline of 20) and a 20 % loss of element 4.

    Too few healthy crossings for the stiffness index (it needs 40): f1 only, one month.
    """
    IH, D = load(cache, "ih5"), load(cache, "ie4-20-5")
    if IH is None or D is None:
        return
    nbi = 20
    d1 = D["f1"].mean() - IH["f1"].mean()
    nc1 = d1**2 / IH["f1"].var(ddof=1) - 1 / D["f1"].size - 1 / IH["f1"].size
    print(f"\n## independent generator: healthy pool {IH['f1'].size} (sd of log f1 "
          f"{IH['f1'].std(ddof=1):.4f}), e4-20 pool {D['f1'].size}: shift of log f1 {100 * d1:+.2f} %, "
          f"NC1 {nc1:.3f}; baseline {nbi}, lives {L}")  # fmt: skip
    methods = ("old", "f1")
    out, repl = run_lives(IH, D, 4, lives=L, months=1, nb=nbi, rng=rng, methods=methods)
    for m in methods:
        o = out[m]
        print(f"ie4-20-5 {m}: detected <= 1 month {within(o['first'], 1):.2f}, top-2 {o['top2'] / L:.2f}")
    out, repl = run_lives(IH, None, 0, lives=L, months=1, nb=nbi, rng=rng, methods=methods)
    print("false alarms: " + ", ".join(f"{m} {out[m]['alarms']}/{out[m]['checks']}" for m in methods)
          + (" (with replacement)" if repl else ""))  # fmt: skip


def season_tables(cache, L, rng):
    HS = load(cache, "hs5")
    if HS is not None:
        print(
            f"\n## season simulated (EI(T), +-3 % in f1): baseline = the healthy year "
            f"({HS['f1'].size} crossings)"
        )
        for key in ("es4-20-5", "es4-10-5"):
            DS = load(cache, key)
            if DS is None:
                continue
            for use_t in (True, False):
                months = 1 if key == "es4-20-5" else 3
                out = seasonal_lives(HS, DS, 4, lives=L, months=months, rng=rng, use_temperature=use_t)
                for m in METHODS:
                    o = out[m]
                    w1, w3 = within(o["first"], 1), within(o["first"], 3)
                    print(f"{key} temperature {'given' if use_t else 'absent'} {m}: <=1 {w1:.2f} "
                          f"<=3 {w3:.2f} top-2 {o['top2'] / L:.2f} "
                          f"confounded {o['confounded'] / L:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
