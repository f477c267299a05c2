"""Change detection on simulated bridge lives: detection delay, false alarms, location (docs/monitoring.md).

``python benchmarks/monitor_lives.py [--lives 100] [--only KEY,KEY]`` identifies the pools that
are not cached yet (``--cache``; about 1.5 CPU s a crossing with vbisi's simulator, 2.8 with
the independent generator) and rebuilds the lives from the cached pools.

Design (a budget of CPU-minutes, not days). Crossings of the paper's 30 m, 7-element bridge are
simulated and identified **for real** (vbisi's default MAP estimator), one pool per bridge
state: healthy; 10 % and 20 % loss of an element; the season (EI(T) simulated in every
crossing: ``LifeSpec(seasonal_f1=0.03)``, the crossing's own day and recorded temperature); the
independent generator (:mod:`vbisi.synth.independent`, another model and integrator) for a subset.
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
- ``index-loss``: the same, one-sided (``--direction loss``: only a stiffness loss counts);
- ``f1-loss``: ``f1`` one-sided; ``index-cj``: ``index`` located by the element combinations c_j;
- derived (:data:`DERIVED`): ``both`` (the session-5 default check: f1 and the index, the smaller p doubled),
  ``both-cj`` and ``both-loss`` (the default check with ``--direction loss``);
- scans (:data:`SCANS`, session 6): ``fi`` (f1 and the index, adjusted jointly instead of
  doubled), ``elements`` (f1, the index and every element's combination c_j), ``elements-mid``
  (c_2..c_6 only), each also ``-loss`` (one-sided).

Healthy lives (``--sections healthy``) give the false alarms over 12 monitored months; the
location section works at 1 % noise; the seasonal sections use the healthy seasonal year
(``hy5``) as the baseline and, for the false alarms, a split of it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from _pools import base_scenario, identified_crossings, prior_error  # noqa: F401 (monitor_campaigns.py)
from _pools import build_pools as _build_pools
from vbisi.app.life import MONTH_DAYS, LifeSpec
from vbisi.monitor.change import Estimates, detect_change, element_series, scan_change, stiffness_projection

N_EL = 7
BLOCK = ("rhoA", "alpha", "beta", *(f"EI_{j + 1}" for j in range(N_EL)))
METHODS = ("old", "f1", "index", "index-loss")
DERIVED = {"both": ("f1", "index"), "both-cj": ("f1", "index-cj"), "both-loss": ("f1-loss", "index-loss")}
"""Checks made from two others (:func:`both`): the default, its location by c_j, and ``--direction loss``."""
SCANS = {
    "fi": ("f1,index", "any"),  # the default check since session 6 (page.py _joint_p)
    "fi-loss": ("f1,index", "loss"),
    "elements": ("f1,index,elements", "any"),
    "elements-loss": ("f1,index,elements", "loss"),
    "elements-mid": ("f1,index,mid", "any"),
    "elements-mid-loss": ("f1,index,mid", "loss"),
}
"""Scans (:func:`vbisi.monitor.change.scan_change`): the most extreme offset of several series over
the windows, adjusted for all of them by their joint normal distribution; ``elements``: f1, the
index and every element's combination c_j; ``mid``: c_2..c_6 only. Location as ``both`` (the
index's check)."""


def identify_pool(base, damage, noise, n, seed, *, season=False, months=(0, 1), generator="fast"):
    """Identify the crossings of months ``months`` (per_month ``n``) of one life plan."""
    m0, m1 = months
    spec = LifeSpec(months_healthy=m0, months_damaged=m1 - m0, per_month=n, damage=damage,
                    noise_fraction=noise, seed=seed, seasonal_f1=0.03 if season else 0.0)  # fmt: skip
    rows = []
    for c, cfg, res in identified_crossings(base, spec, generator, first_day=m0 * MONTH_DAYS):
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
                             months=(12, 13)))]  # fmt: skip
    # session 5: the states the acceptance lists that were missing, a larger healthy pool for the
    # false alarms, a healthy seasonal year of 20 a month, 1 % noise for location (every element)
    J += [(f"e{e}-20-5a", dict(damage=element(e, 0.8), noise=0.05, n=30, seed=20 + e)) for e in (3, 5)]
    for e in (1, 7):
        J += [(f"e{e}-20-5a", dict(damage=element(e, 0.8), noise=0.05, n=20, seed=20 + e)),
              (f"e{e}-10-5a", dict(damage=element(e, 0.9), noise=0.05, n=20, seed=10 + e))]  # fmt: skip
    J += [("h5c", dict(damage=(), noise=0.05, n=100, seed=301))]
    J += [("hy5a", dict(damage=(), noise=0.05, n=20, seed=501, season=True, months=(0, 12)))]
    J += [("h1a", dict(damage=(), noise=0.01, n=60, seed=2))]
    J += [
        (f"e{e}-20-1a", dict(damage=element(e, 0.8), noise=0.01, n=20, seed=30 + e))
        for e in range(1, N_EL + 1)
    ]
    J += [("es4-10-5a", dict(damage=element(4, 0.9), noise=0.05, n=10, seed=214, season=True,
                             months=(12, 15)))]  # fmt: skip
    J += [(f"es{e}-20-5a", dict(damage=element(e, 0.8), noise=0.05, n=20, seed=220 + e, season=True,
                                months=(12, 13))) for e in (3, 5)]  # fmt: skip
    J += [("h5d", dict(damage=(), noise=0.05, n=100, seed=601))]
    J += [(f"e{e}-10-5a", dict(damage=element(e, 0.9), noise=0.05, n=30, seed=10 + e)) for e in (2, 6)]
    J += [("ie4-10-5a", dict(damage=element(4, 0.9), noise=0.05, n=30, seed=414, generator="independent")),
          ("ih5b", dict(damage=(), noise=0.05, n=30, seed=402, generator="independent"))]  # fmt: skip
    J += [(f"e{e}-10-5b", dict(damage=element(e, 0.9), noise=0.05, n=40, seed=110 + e)) for e in (3, 4, 5)]
    return J


def build_pools(cache: Path, only=None) -> None:
    """Identify and cache the pools of :func:`pool_specs` not cached yet (``_pools.build_pools``)."""
    _build_pools(cache, pool_specs(), identify_pool, only)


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


def check(method, tb, B, tr, R, Tb=None, Tr=None, proj=None):
    """One check: baseline arrays B (dict of selected rows), recent R, times in days.

    ``proj``: the stiffness projection of this baseline (made here when not given).
    """
    nb, nr = np.full(tb.size, np.nan), np.full(tr.size, np.nan)
    eb = [Estimates(tb, B["Z"][:, 3 + j], nb, Tb) for j in range(N_EL)]  # location: each log EI_j
    er = [Estimates(tr, R["Z"][:, 3 + j], nr, Tr) for j in range(N_EL)]
    if method in ("old", "f1", "f1-loss"):
        base, rec = Estimates(tb, B["f1"], nb, Tb), Estimates(tr, R["f1"], nr, Tr)
        adjust = "bonferroni" if method == "old" else "exact"
        direction = "loss" if method == "f1-loss" else "any"
        return detect_change(
            base, rec, elements_baseline=eb, elements_recent=er, window_adjust=adjust, direction=direction
        )
    if proj is None:
        proj = stiffness_projection(B["Z"], B["C"], B["sigma"], BLOCK, temperature=Tb)
    base = Estimates(tb, B["Z"] @ proj.stiffness, nb, Tb)
    rec = Estimates(tr, R["Z"] @ proj.stiffness, nr, Tr)
    if method == "index-cj":  # location by each element's GLS combination c_j instead of log EI_j
        eb = [Estimates(tb, B["Z"] @ c, nb, Tb) for c in proj.elements]
        er = [Estimates(tr, R["Z"] @ c, nr, Tr) for c in proj.elements]
    direction = "loss" if method == "index-loss" else "any"
    return detect_change(
        base,
        rec,
        elements_baseline=eb,
        elements_recent=er,
        variance_factor=proj.variance_factor,
        direction=direction,
    )


def scan_check(method, tb, B, tr, R, Tb, Tr, proj, r_index):
    """A scan (:data:`SCANS`): its p-value, with the index check's window, ratio and location."""
    parts, direction = SCANS[method]
    parts = parts.split(",")
    nb, nr = np.full(tb.size, np.nan), np.full(tr.size, np.nan)
    ser_b, _ = element_series(B["Z"], proj)
    ser_r, _ = element_series(R["Z"], proj)
    cols = [0] if "index" in parts else []
    cols += list(range(1, N_EL + 1)) if "elements" in parts else []
    cols += list(range(2, N_EL)) if "mid" in parts else []
    yb = ([B["f1"]] if "f1" in parts else []) + [ser_b[:, c] for c in cols]
    yr = ([R["f1"]] if "f1" in parts else []) + [ser_r[:, c] for c in cols]
    f = [1.0] * ("f1" in parts) + [proj.variance_factor] * len(cols)
    sc = scan_change(
        [Estimates(tb, y, nb, Tb) for y in yb],
        [Estimates(tr, y, nr, Tr) for y in yr],
        direction=direction,
        variance_factors=tuple(f),
    )
    return dataclasses.replace(r_index, p_value=sc.p_value, changed=sc.changed)


def pick(P, idx):
    return {"f1": P["f1"][idx], "Z": P["Z"][idx], "C": P["C"][idx], "sigma": P["sigma"]}


def monthly_times(rng, months, m0, per_month=20):
    return np.concatenate(
        [(m0 + m) * MONTH_DAYS + np.sort(rng.uniform(0, MONTH_DAYS, per_month)) for m in range(months)]
    )


def both(r_f1, r_index):
    """The default check (``vbisi monitor check``, ``--quantity auto``) from its two tests.

    As the page does it: the smaller p-value doubled, the deciding test's result (its window,
    ratio and ``confounded``), the location from the index's check.
    """
    p = min(1.0, 2.0 * min(r_f1.p_value, r_index.p_value))
    r = r_f1 if r_f1.p_value <= r_index.p_value else r_index
    return dataclasses.replace(r, p_value=p, changed=p < r.alpha, elements=r_index.elements)


def checks_of(methods, tb, B, tr, R, ends, Tb=None, Tr=None):
    """Every method's checks at the days ``ends`` (each sees the recent crossings before it)."""
    need_proj = any(m.startswith("index") or m in SCANS for m in methods)
    proj = stiffness_projection(B["Z"], B["C"], B["sigma"], BLOCK, temperature=Tb) if need_proj else None
    done = {}
    if any(m in SCANS for m in methods) and "index" not in methods:
        methods = ("index", *methods)  # the scans' location (dropped from the tables below)
        hidden = True
    else:
        hidden = False
    for m in methods:
        if m in SCANS:
            res = []
            for end, r_index in zip(ends, done["index"], strict=True):
                sel = tr < end
                Rk = {q: (v[sel] if q != "sigma" else v) for q, v in R.items()}
                Tk = None if Tr is None else Tr[sel]
                res.append(scan_check(m, tb, B, tr[sel], Rk, Tb, Tk, proj, r_index))
            done[m] = res
            continue
        if m in DERIVED:
            f1, idx = DERIVED[m]
            done[m] = [both(a, b) for a, b in zip(done[f1], done[idx], strict=True)]
            continue
        res = []
        for end in ends:
            sel = tr < end
            Rk = {q: (v[sel] if q != "sigma" else v) for q, v in R.items()}
            Tk = None if Tr is None else Tr[sel]
            res.append(check(m, tb, B, tr[sel], Rk, Tb, Tk, proj=proj))
        done[m] = res
    if hidden:
        del done["index"]
    return done


def with_both(methods):
    """``methods`` with the checks :data:`DERIVED` from them."""
    out = list(methods)
    for derived, need in DERIVED.items():
        if set(need) <= set(out) and derived not in out:
            out.append(derived)
    return tuple(out)


def tally(out, done, e):
    """Add one life's checks to the rates (``e``: the damaged element, 0 for a healthy life)."""
    for m, res in done.items():
        o = out.setdefault(m, {"first": [], "alarms": 0, "checks": 0, "top1": 0, "top2": 0, "pair": 0,
                               "confounded": 0, "lives": 0})  # fmt: skip
        o["alarms"] += sum(r.changed for r in res)
        o["checks"] += len(res)
        o["confounded"] += sum(r.confounded for r in res)
        o["lives"] += 1
        d = next((k + 1 for k, r in enumerate(res) if r.changed), None)
        o["first"].append(d)
        if e:
            ranked = [x.element for x in res[(d or len(res)) - 1].elements]
            o["top1"] += ranked[0] == e
            o["top2"] += e in ranked[:2]
            o["pair"] += ranked[0] in (e, N_EL + 1 - e)


def run_lives(H, D, e, *, lives, months, nb, rng, methods=METHODS):
    """Rates of one damaged state: a baseline of ``nb`` healthy crossings, ``months`` of D.

    ``both`` (with ``f1`` and ``index``): the default check (:func:`both`).
    """
    methods = with_both(methods)
    out = {}
    replace = D["f1"].size < 20 * months
    for _ in range(lives):
        ib = rng.choice(H["f1"].size, nb, replace=False)
        ir = rng.choice(D["f1"].size, 20 * months, replace=replace)
        tb, tr = monthly_times(rng, nb // 20, 0), monthly_times(rng, months, nb // 20)
        ends = [(nb // 20 + k) * MONTH_DAYS for k in range(1, months + 1)]
        tally(out, checks_of(methods, tb, pick(H, ib), tr, pick(D, ir), ends), e)
    return out, replace


def healthy_lives(H, *, lives, nb, rng, months=12, methods=METHODS):
    """False alarms over ``months`` healthy monitored months, a check at the end of each.

    Each life: a baseline of ``nb`` crossings drawn from the healthy pool without replacement
    (``nb // 20`` months at 20 a month), then ``min(20 months, rest)`` of the other crossings,
    also without replacement, at uniformly random days of the monitored months (fewer than 20 a
    month when the pool holds fewer). Lives share the pool's crossings.
    """
    methods = with_both(methods)
    out = {}
    n_mon = min(20 * months, H["f1"].size - nb)
    for _ in range(lives):
        perm = rng.permutation(H["f1"].size)
        ib, ir = perm[:nb], perm[nb : nb + n_mon]
        tb = monthly_times(rng, nb // 20, 0)
        t0 = (nb // 20) * MONTH_DAYS
        tr = np.sort(t0 + rng.uniform(0, months * MONTH_DAYS, n_mon))
        ends = [t0 + k * MONTH_DAYS for k in range(1, months + 1)]
        tally(out, checks_of(methods, tb, pick(H, ib), tr, pick(H, ir), ends), 0)
    return out, n_mon


def seasonal_lives(HS, DS, e, *, lives, months, rng, use_temperature, methods=METHODS):
    """Lives on the seasonal pools: each crossing keeps its own day and recorded temperature.

    The baseline: the healthy year's pool resampled with replacement (a bootstrap: a baseline of
    the pool's size with its sampling spread); the monitored months: the damaged pool's
    crossings, resampled with replacement, checked at the end of each month after the year.
    """
    methods = with_both(methods)
    out = {}
    nb = HS["f1"].size
    for _ in range(lives):
        ib = rng.choice(nb, nb, replace=True)
        ir = rng.choice(DS["f1"].size, DS["f1"].size, replace=True)
        tb, tr = HS["day"][ib], DS["day"][ir]
        Tb, Tr = (HS["T"][ib], DS["T"][ir]) if use_temperature else (None, None)
        ends = [(12 + k) * MONTH_DAYS for k in range(1, months + 1)]
        tally(out, checks_of(methods, tb, pick(HS, ib), tr, pick(DS, ir), ends, Tb, Tr), e)
    return out


def seasonal_healthy_lives(HS, *, lives, rng, use_temperature, n_held=60, methods=METHODS):
    """False alarms with the season: the healthy year split at random, ``n_held`` crossings held out.

    The held-out crossings keep their day of the year and temperature and are moved one year
    on (the season is periodic), checked at the end of each month of the second year; the
    baseline is the rest of the year.
    """
    methods = with_both(methods)
    out = {}
    n = HS["f1"].size
    for _ in range(lives):
        perm = rng.permutation(n)
        ib, ir = np.sort(perm[n_held:]), np.sort(perm[:n_held])
        tb, tr = HS["day"][ib], HS["day"][ir] + 12 * MONTH_DAYS
        Tb, Tr = (HS["T"][ib], HS["T"][ir]) if use_temperature else (None, None)
        ends = [(12 + k) * MONTH_DAYS for k in range(1, 13)]
        tally(out, checks_of(methods, tb, pick(HS, ib), tr, pick(HS, ir), ends, Tb, Tr), 0)
    return out


def nc_table(cache: Path, H) -> None:
    """Per-crossing signal-to-noise of each pool's mean shift: what limits the rates.

    NC1 = (mean shift)^2 / per-crossing variance, of log f1 and of the stiffness index (the
    projection fitted on the healthy pool), less its small-sample bias (1/n_d + 1/n_h); a
    test over n crossings sees sqrt(n NC1) standard errors. ``best linear``: the same for the
    best linear combination of all k = 10 bridge estimates for this pool's own shift d (the
    Mahalanobis distance d' S^-1 d, less k (1/n_d + 1/n_h)): no linear statistic of these
    estimates does better, whatever its signature.
    """
    proj = stiffness_projection(H["Z"], H["C"], H["sigma"], BLOCK)
    yh = H["Z"] @ proj.stiffness
    S = np.cov(H["Z"].T)
    print(
        "\n| element | loss | pool | shift of log f1 (%) | NC1 f1 | shift of the index (%) | NC1 index "
        "| NC1 best linear |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for e in range(1, N_EL + 1):
        for loss in (10, 20):
            D = load(cache, f"e{e}-{loss}-5")
            if D is None:
                continue
            bias = 1 / D["f1"].size + 1 / H["f1"].size
            d1 = D["f1"].mean() - H["f1"].mean()
            di = (D["Z"] @ proj.stiffness).mean() - yh.mean()
            dz = D["Z"].mean(axis=0) - H["Z"].mean(axis=0)
            nc1 = d1**2 / H["f1"].var(ddof=1) - bias
            nci = di**2 / (yh.var(ddof=1) * proj.variance_factor) - bias
            ncb = float(dz @ np.linalg.solve(S, dz)) - dz.size * bias
            cells = f"{100 * d1:+.2f} | {nc1:.3f} | {100 * di:+.2f} | {nci:.3f} | {ncb:.3f}"
            print(f"| {e} | {loss} % | {D['f1'].size} | {cells} |")


def within(first, k):
    return float(np.mean([d is not None and d <= k for d in first]))


def rate_row(label, o, months=3):
    cells = [within(o["first"], k) for k in range(1, months + 1)]
    cells += [o[x] / o["lives"] for x in ("top1", "top2", "pair")]
    return f"| {label} | " + " | ".join(f"{v:.2f}" for v in cells) + " |"


def alarm_cells(out):
    return ", ".join(
        f"{m} {o['alarms']}/{o['checks']} = {o['alarms'] / o['checks']:.4f}"
        + (f" (confounded said in {o['confounded'] / o['checks']:.2f} of checks)" if o["confounded"] else "")
        for m, o in out.items()
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, default=Path("benchmarks/.monitor_cache"))
    ap.add_argument("--lives", type=int, default=100, help="lives per bridge state")
    ap.add_argument("--only", help="identify only these pools (comma-separated keys)")
    ap.add_argument("--no-identify", action="store_true", help="use the cached pools only")
    ap.add_argument(
        "--sections", default="main,healthy,location,independent,season,season-fa", help="which tables"
    )
    ap.add_argument("--methods", default=",".join(METHODS), help="methods compared (both: with f1 and index)")
    ap.add_argument("--baseline", type=int, default=140, help="healthy baseline crossings (20 a month)")
    ap.add_argument("--states", help="only these damaged states of the main table (e.g. e3-20,e5-20)")
    args = ap.parse_args()
    sections = set(args.sections.split(","))
    methods = tuple(args.methods.split(","))
    states = None if args.states is None else set(args.states.split(","))
    if not args.no_identify:
        build_pools(args.cache, None if args.only is None else set(args.only.split(",")))
    rng = np.random.default_rng(0)
    L = args.lives
    H = load(args.cache, "h5")
    nb = min(args.baseline, (H["f1"].size - 60) // 20 * 20)
    print(f"healthy pool (5 % noise): {H['f1'].size} crossings; baseline {nb} crossings ({nb // 20} months); "
          f"per-crossing sd of log f1 {H['f1'].std(ddof=1):.4f}; lives per state {L}; "
          f"methods {','.join(methods)}")  # fmt: skip
    t0 = time.process_time()
    if "nc" in sections or "main" in sections:
        nc_table(args.cache, H)
    if "main" in sections:
        main_tables(args.cache, H, L, nb, rng, methods, states)
    if "healthy" in sections:
        healthy_tables(H, L, rng, methods)
    if "location" in sections:
        location_tables(args.cache, L, rng, methods)
    if "independent" in sections:
        independent_tables(args.cache, L, rng)
    if "season" in sections or "season-fa" in sections:
        season_tables(args.cache, L, rng, methods, states, false_alarms="season-fa" in sections)
    print(f"\nlives rebuilt in {time.process_time() - t0:.0f} CPU s")


def main_tables(cache, H, L, nb, rng, methods=METHODS, states=None):
    print(
        "\n| element | loss | pool | method | detected <= 1 month | <= 2 | <= 3 "
        "| top-1 | top-2 | top-1 in pair |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for e in range(1, N_EL + 1):
        for loss in (10, 20):
            if states is not None and f"e{e}-{loss}" not in states:
                continue
            D = load(cache, f"e{e}-{loss}-5")
            if D is None:
                continue
            out, repl = run_lives(H, D, e, lives=L, months=3, nb=nb, rng=rng, methods=methods)
            pool = f"{D['f1'].size}{' (r)' if repl else ''}"
            for m, o in out.items():
                print(rate_row(f"{e} | {loss} % | {pool} | {m}", o), flush=True)


def healthy_tables(H, L, rng, methods=METHODS):
    """False alarms over 12 healthy months, for baselines of 7 and 12 months where the pool allows."""
    for nb in (140, 240):
        if H["f1"].size - nb < 60:
            continue
        out, n_mon = healthy_lives(H, lives=L, nb=nb, rng=rng, months=12, methods=methods)
        print(f"\nfalse alarms, baseline {nb}, 12 healthy monitored months ({n_mon} crossings, "
              f"{n_mon / 12:.1f} a month), {L} lives: " + alarm_cells(out), flush=True)  # fmt: skip


def location_tables(cache, L, rng, methods=METHODS):
    """1 % noise: the damaged element's rank at the first alarm (or the last check), one month.

    Baseline: 40 of the healthy 1 % pool (without replacement, differing between lives); the
    month: the damaged pool's crossings resampled with replacement.
    """
    H1 = load(cache, "h1")
    if H1 is None:
        return
    nb = 40
    print(f"\n## 1 % noise: healthy pool {H1['f1'].size} (sd of log f1 {H1['f1'].std(ddof=1):.4f}), "
          f"baseline {nb}, one month of 20, {L} lives")  # fmt: skip
    print("\n| element | loss | pool | method | detected <= 1 month | top-1 | top-2 | top-1 in pair |")
    print("|---|---|---|---|---|---|---|---|")
    for e in range(1, N_EL + 1):
        for loss in (10, 20):
            D = load(cache, f"e{e}-{loss}-1")
            if D is None:
                continue
            out, _ = run_lives(H1, D, e, lives=L, months=1, nb=nb, rng=rng, methods=methods)
            for m, o in out.items():
                print(rate_row(f"{e} | {loss} % | {D['f1'].size} (r) | {m}", o, months=1), flush=True)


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


def season_tables(cache, L, rng, methods=METHODS, states=None, false_alarms=True):
    """The season simulated in the crossings: a healthy year (``hy5``: 20 a month) as the baseline."""
    HS = load(cache, "hy5")
    if HS is None:
        return
    print(f"\n## season simulated (EI(T), +-3 % in f1): the healthy year's pool "
          f"({HS['f1'].size} crossings)")  # fmt: skip
    for use_t in (True, False) if false_alarms else ():
        tag = "given" if use_t else "absent"
        out = seasonal_healthy_lives(HS, lives=L, rng=rng, use_temperature=use_t, methods=methods)
        print(f"\nfalse alarms, temperature {tag} (baseline {HS['f1'].size - 60}, 60 held out over "
              f"the next year, 12 monthly checks, {L} lives): " + alarm_cells(out), flush=True)  # fmt: skip
    print("\n| state | temperature | method | detected <= 1 month | <= 2 | <= 3 | top-1 | top-2 "
          "| top-1 in pair | confounded (share of checks) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for key, e, months in (("es4-20-5", 4, 1), ("es3-20-5", 3, 1), ("es5-20-5", 5, 1), ("es4-10-5", 4, 3)):
        DS = load(cache, key)
        if DS is None or (states is not None and key[:-2] not in states):
            continue
        for use_t in (True, False):
            out = seasonal_lives(HS, DS, e, lives=L, months=months, rng=rng, use_temperature=use_t,
                                 methods=methods)  # fmt: skip
            for m, o in out.items():
                cells = [f"{within(o['first'], k):.2f}" if k <= months else "-" for k in (1, 2, 3)]
                cells += [f"{o[x] / o['lives']:.2f}" for x in ("top1", "top2", "pair")]
                cells.append(f"{o['confounded'] / o['checks']:.2f}")
                label = f"{key} ({DS['f1'].size}) | {'given' if use_t else 'absent'} | {m}"
                print(f"| {label} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
