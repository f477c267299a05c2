"""Change sizes and detectable changes on simulated bridge lives (docs/monitoring.md, "Sizes").

``python benchmarks/monitor_sizes.py [--cache DIR] [--lives 200] [--no-identify]`` identifies the
pools that are not cached yet and then builds lives from them, printing two tables:

- **coverage**: for each damaged state and window size, how often the 95 % interval of the
  reported change size (:func:`vbisi.monitor.change.change_size`: every crossing's prior removed
  before the windows are compared) covers the true change of f1 (from the true beams' modal
  analysis) and of the damaged element's EI, where the size is determined; "before": how often
  the interval of the shift of the estimates as stored (the previous report) covered it;
- **detectable change**: lives whose true change lies below, near and above the detectable
  change the check states (:func:`vbisi.monitor.change.detectable_change`, 90 % power at the
  check's false-alarm rate), and the fraction of them the f1 test detects.

Pools are crossings of the paper's 30 m, 7-element bridge simulated and identified for real
(vbisi's default MAP estimator, its prior the blueprint with a fixed error: vehicle x U(0.8, 1.2),
bridge x U(0.9, 1.1), as in ``benchmarks/monitor_lives.py``) by vbisi's simulator (``fast``) and
by the independent generator (:mod:`vbisi.synth.independent`, keys starting with ``i``).
Each row keeps, per quantity, the posterior value and log-sd, the prior's value and log-sd.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from _pools import build_pools as _build_pools
from _pools import identified_crossings
from vbisi.app.life import LifeSpec

N_EL = 7
QUANTITIES = ("f1_hz", *(f"EI_{j + 1}" for j in range(N_EL)))


def true_f1(beam) -> float:
    from vbisi.model.bridge import modal_basis

    return float(modal_basis(beam).frequencies_hz[0])


def identify_pool(base, damage, n, seed, generator="fast", noise=0.05):
    from vbisi.inverse.identifiability import log_modal
    from vbisi.model.params import parameter_names

    spec = LifeSpec(months_healthy=0, months_damaged=1, per_month=n, damage=damage, noise_fraction=noise,
                    seed=seed)  # fmt: skip
    rows = []
    for c, cfg, res in identified_crossings(base, spec, generator):
        u = res.uncertainty or {}
        prior = dict(zip(parameter_names(cfg.known.n_elements), cfg.prior.tolist(), strict=True))
        prior["f1_hz"] = float(np.exp(log_modal(cfg.prior, cfg.known)[0]))
        row = {"converged": bool(res.success), "true_f1": true_f1(c.scenario.beam),
               "true_EI": [float(v) for v in np.asarray(c.scenario.beam.EI, float)]}  # fmt: skip
        for q in QUANTITIES:
            e = (u.get("derived") if q == "f1_hz" else u.get("parameters"))[q]
            row[q] = {
                "value": float(e["value"]),
                "std_log": float(e["std_log"]),
                "prior_value": float(prior[q]),
                "prior_std_log": float(e["prior_std_log"]),
            }
        rows.append(row)
    return rows


def pool_specs():
    el = lambda e, f: ({"element": e, "factor": f},)  # noqa: E731
    return [
        ("h5", dict(damage=(), n=80, seed=1)),
        ("e4-20-5", dict(damage=el(4, 0.8), n=40, seed=24)),
        ("e4-10-5", dict(damage=el(4, 0.9), n=40, seed=14)),
        ("e3-20-5", dict(damage=el(3, 0.8), n=40, seed=23)),
        ("ih5", dict(damage=(), n=30, seed=401, generator="independent")),
        ("ie4-20-5", dict(damage=el(4, 0.8), n=30, seed=424, generator="independent")),
        # second chunks (read with the first): lives that share fewer crossings
        ("h5b", dict(damage=(), n=120, seed=2)),
        ("e4-20-5b", dict(damage=el(4, 0.8), n=120, seed=124)),
        ("e4-10-5b", dict(damage=el(4, 0.9), n=120, seed=114)),
        ("ih5b", dict(damage=(), n=50, seed=402, generator="independent")),
        ("ie4-20-5b", dict(damage=el(4, 0.8), n=50, seed=425, generator="independent")),
    ]


def build_pools(cache: Path, only=None) -> None:
    """Identify and cache the pools of :func:`pool_specs` not cached yet (``_pools.build_pools``)."""
    _build_pools(cache, pool_specs(), identify_pool, only)


def load(cache: Path, key: str):
    """A pool's converged crossings (its chunks ``key`` and ``key``b together)."""
    rows = []
    for path in (cache / f"{key}.json", cache / f"{key}b.json"):
        if path.is_file():
            rows += [r for r in json.loads(path.read_text()) if r["converged"]]
    if not rows:
        return None
    out = {q: {f: np.array([r[q][f] for r in rows]) for f in rows[0][q]} for q in QUANTITIES}
    out["true_f1"] = np.array([r["true_f1"] for r in rows])
    out["true_EI"] = np.array([r["true_EI"] for r in rows])
    return out


def estimates(P, q, idx, t):
    from vbisi.monitor.change import Estimates, data_only

    e = P[q]
    y, s, excluded = data_only(
        np.log(e["value"][idx]), e["std_log"][idx], np.log(e["prior_value"][idx]), e["prior_std_log"][idx]
    )
    post = Estimates(t, np.log(e["value"][idx]), e["std_log"][idx])
    return post, Estimates(t[~excluded], y[~excluded], s[~excluded])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, default=Path("benchmarks/.monitor_cache/sizes"))
    ap.add_argument("--lives", type=int, default=200)
    ap.add_argument("--no-identify", action="store_true")
    ap.add_argument("--alpha", type=float, default=0.01)
    args = ap.parse_args()
    from statistics import NormalDist

    from vbisi.monitor.change import POWER, change_size, detect_change, detectable_change

    if not args.no_identify:
        build_pools(args.cache)
    rng = np.random.default_rng(7)
    nd = NormalDist()
    z_sum = nd.inv_cdf(1 - args.alpha / 2) + nd.inv_cdf(POWER)
    for prefix in ("", "i"):
        H = load(args.cache, f"{prefix}h5")
        if H is None:
            continue
        gen = "independent generator" if prefix else "vbisi's simulator"
        n_h = H["true_f1"].size
        print(f"\n### {gen}: healthy pool {n_h} crossings, {args.lives} lives per row, alpha {args.alpha:g}")
        print("| state | N base | N window | f1 truth | f1 size determined | f1 covered | f1 width (log) |"
              " f1 covered before |"
              " EI truth | EI size determined | EI covered | EI covered before |"
              " stated detectable f1 (median) |"
              " truth / detectable | detection rate the statement implies | measured |")  # fmt: skip
        print("|" + "---|" * 16)
        f1_h = float(np.median(H["true_f1"]))
        for key, el in (("e4-20-5", 4), ("e4-10-5", 4), ("e3-20-5", 3), ("h5", 4)):
            D = load(args.cache, prefix + key)
            if D is None:
                continue
            truth_f1 = float(np.log(np.median(D["true_f1"]) / f1_h))
            truth_ei = float(np.log(np.median(D["true_EI"][:, el - 1]) / np.median(H["true_EI"][:, el - 1])))
            nb = min(40, n_h // 2)
            for nw in (3, 5, 10, 20, 40):
                if 2 * nw > D["true_f1"].size or (key == "h5" and nb + 2 * nw > n_h):
                    continue
                cnt = dict(fd=0, fc=0, ed=0, ec=0, det=0, old=0, eold=0, w=[], mds=[], implied=[])
                for _ in range(args.lives):
                    ib = rng.choice(n_h, nb, replace=False)
                    if key == "h5":
                        R, ir = H, rng.choice(np.setdiff1d(np.arange(n_h), ib), nw, replace=False)
                    else:
                        R, ir = D, rng.choice(D["true_f1"].size, nw, replace=False)
                    tb, tr = np.sort(rng.uniform(0, 300, nb)), np.sort(rng.uniform(300, 330, nw))
                    pb, db = estimates(H, "f1_hz", ib, tb)
                    pr, dr = estimates(R, "f1_hz", ir, tr)
                    sz = change_size(db, dr, n_excluded=(nb - db.y.size, nw - dr.y.size))
                    if sz.determined:
                        cnt["fd"] += 1
                        cnt["fc"] += sz.lo <= np.exp(truth_f1) <= sz.hi
                        cnt["w"].append(np.log(sz.hi / sz.lo))
                    r = detect_change(pb, pr, alpha=args.alpha, windows_days=())
                    cnt["det"] += r.changed
                    cnt["old"] += r.lo <= np.exp(truth_f1) <= r.hi  # before: the shrunk shift's interval
                    d = detectable_change(db, dr, alpha=args.alpha, windows_days=())
                    cnt["mds"].append(d)
                    # the detection rate a true change of |truth| has if the stated change is right
                    cnt["implied"].append(
                        nd.cdf(abs(truth_f1) / (d / z_sum) - nd.inv_cdf(1 - args.alpha / 2))
                    )
                    ebp, ebd = estimates(H, f"EI_{el}", ib, tb)
                    erp, erd = estimates(R, f"EI_{el}", ir, tr)
                    re = detect_change(ebp, erp, alpha=args.alpha, windows_days=())
                    cnt["eold"] += re.lo <= np.exp(truth_ei) <= re.hi
                    se = change_size(ebd, erd, n_excluded=(nb - ebd.y.size, nw - erd.y.size))
                    if se.determined:
                        cnt["ed"] += 1
                        cnt["ec"] += se.lo <= np.exp(truth_ei) <= se.hi
                n = args.lives
                cov_f = f"{cnt['fc'] / cnt['fd']:.2f}" if cnt["fd"] else "-"
                cov_e = f"{cnt['ec'] / cnt['ed']:.2f}" if cnt["ed"] else "-"
                width = f"{np.median(cnt['w']):.3f}" if cnt["w"] else "-"
                mds = float(np.median(cnt["mds"]))
                cells = [
                    f"{prefix}{key}", nb, nw, f"{100 * np.expm1(truth_f1):+.2f} %", f"{cnt['fd'] / n:.2f}",
                    cov_f, width, f"{cnt['old'] / n:.2f}", f"{100 * np.expm1(truth_ei):+.1f} %",
                    f"{cnt['ed'] / n:.2f}", cov_e, f"{cnt['eold'] / n:.2f}",
                    f"{100 * np.expm1(mds):.2f} %", f"{abs(truth_f1) / mds:.2f}",
                    f"{np.mean(cnt['implied']):.2f}", f"{cnt['det'] / n:.2f}",
                ]  # fmt: skip
                print("| " + " | ".join(str(c) for c in cells) + " |")

        windows_table(args, H, prefix, rng, z_sum)


def windows_table(args, H, prefix, rng, z_sum) -> None:
    """The check's own windows (30, 60, 90 days and all): recent crossings over 90 days, the
    stated change Bonferroni over the windows, the test's exact adjustment."""
    from statistics import NormalDist

    from vbisi.monitor.change import detect_change, detectable_change

    nd = NormalDist()
    D = load(args.cache, prefix + "e4-20-5")
    if D is None:
        return
    n_h = H["true_f1"].size
    truth = float(np.log(np.median(D["true_f1"]) / np.median(H["true_f1"])))
    print(f"\n{prefix or 'fast'} e4-20-5, windows 30/60/90 days and all (recent crossings over 90 days):")
    print(
        "| N window | stated detectable f1 (median) | truth / detectable | implied (Bonferroni) | measured |"
    )
    print("|---|---|---|---|---|")
    for nw in (5, 10, 20, 40):
        if 2 * nw > D["true_f1"].size:
            continue
        det, mds, implied = 0, [], []
        for _ in range(args.lives):
            ib = rng.choice(n_h, 40, replace=False)
            ir = rng.choice(D["true_f1"].size, nw, replace=False)
            tb, tr = np.sort(rng.uniform(0, 300, 40)), np.sort(rng.uniform(300, 390, nw))
            pb, db = estimates(H, "f1_hz", ib, tb)
            pr, dr = estimates(D, "f1_hz", ir, tr)
            det += detect_change(pb, pr, alpha=args.alpha).changed
            d = detectable_change(db, dr, alpha=args.alpha)
            mds.append(d)
            k = len({(tr > tr.max() - w).sum() for w in (30.0, 60.0, 90.0)} | {nw})  # distinct windows
            zc = nd.inv_cdf(1 - args.alpha / (2 * k))
            implied.append(nd.cdf(abs(truth) / (d / (zc + nd.inv_cdf(0.9))) - zc))
        m = float(np.median(mds))
        print(f"| {nw} | {100 * np.expm1(m):.2f} % | {abs(truth) / m:.2f} | {np.mean(implied):.2f} | "
              f"{det / args.lives:.2f} |")  # fmt: skip


if __name__ == "__main__":
    main()
