"""f1, EI and road error against the number of crossings N, beside the bound for the same N (issue 25).

One campaign of the independent generator (:mod:`vbisi.synth.independent`, not vbisi's
simulator) on one bridge of :mod:`vbisi.experiments.robustness` (default the 30 m / 3.05 Hz one),
made as benchmarks/joint_shared_road.py makes its campaigns (the stiff truck over one ISO 8608
class A road, 7-10 m/s, white acceleration noise at the robustness grid's levels, each crossing's
positions shifted by its own GPS bias ``|b| ~ U(0.2, 0.6)`` m with a random sign), with
``max(32, --ns)`` crossings (the same draw whatever ``--ns``). For each N its first N crossings are

- **identified** jointly (``road = "shared"``: registration, one road under every crossing, every
  offset free under N(registered, 0.5^2); N = 1: the crossing's own road, its offset under
  N(0, 0.5^2)) from the prior truth x U(0.8, 1.2) (seeded): f1's error and whether its 95 %
  interval holds the truth, the RMS of the element EIs' log errors, the absolute offset's
  error, the road's RMS error over the true road's RMS in 0.15-2 cycles/m where the estimated
  offsets put it (joint_shared_road.road_error);
- **bounded** (:func:`crb_joint.campaign_linearisation`, :func:`crb_joint.linear_bound`): the
  same stacked residual linearised at the truth and the TRUE offsets, the shared road profiled
  out (its least-squares estimate, so the road's unknowns are in the Jacobian through the
  projection) and every offset an unknown; the default structured prior (``PriorWidths()``)
  on log theta, N(., 0.5^2) on each offset. The prior's centre is drawn as the benchmark
  draws it: log U(0.8, 1.2) per parameter, and the offsets' common error the mean of N GPS
  biases (variance E b^2 / N, E b^2 = 0.173 m^2; the registration fixes the rest to mm). Two
  sds: ``sandwich`` the linearised MAP estimator's (noise from ``--samples`` realisations
  through the same residual, the prior's draw included) and ``Laplace`` ``sqrt(g' A^-1 g)``
  (the Fisher bound if the residual's noise were white at the fit's scale). Road: the noise's
  own road (the runs' roads from noise accelerations alone, their mean on the shared grid,
  band-passed) and the absolute offset's shift (its sd times the band-passed road slope's
  RMS), in quadrature, over the band-passed true road's RMS; the bridge parameters' effect on
  the road is left out (the axles' input is mostly the road).

    nice -n 5 python benchmarks/joint_n_curve.py --out /tmp/ncurve [--ns 1 2 4 8 16 32] \\
        [--measure 1 2 4 8] [--figure docs/figures/joint_n_curve.png]

Each identification is cached in OUT/fits.json and each bound in OUT/bounds.json (a rerun only
adds what is missing). Prints a
Markdown table; writes OUT/joint_n_curve.json and the figure (matplotlib's Figure API).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import crb_joint
import joint_shared_road as S
from vbisi.inverse.identifiability import derived_log_gradients
from vbisi.inverse.objective import Objective
from vbisi.inverse.prior import LogPrior
from vbisi.model.params import parameter_names

SIGMA = S.SIGMA
NMAX = 32
"""The campaign is always drawn for at least this many crossings (its speeds and GPS biases
depend on how many are drawn): the first N of the same draw for every N."""
E_B2 = (0.2**2 + 0.2 * 0.6 + 0.6**2) / 3
"""E b^2 of a GPS bias with |b| ~ U(0.2, 0.6) m, m^2."""
LOGU_VAR = float(
    np.var(np.log(np.random.default_rng(0).uniform(0.8, 1.2, 1_000_000)))
)  # var log U(0.8, 1.2), the benchmark's prior draw


def _band_rms(y: np.ndarray, step: float) -> float:
    b = S._band(y, step)
    cut = slice(int(2.0 / step), y.size - int(2.0 / step))
    return float(np.sqrt(np.mean(b[cut] ** 2)))


def bound(objs, truth, offsets, known, road, samples: int, seed: int = 0, exact=None, prior=None) -> dict:
    """The sandwich and Laplace sds of f1, the EIs, the offsets and the road for these crossings.

    With ``exact`` (the same crossings without sensor noise) and ``prior`` (the fit's prior
    centre), also the linearised error of the fit on these data, ``A^-1 [-X'e / s2 + L (mu - x*)]``
    (``e`` the residual at the truth), split into the prior's centre, the data's model misfit
    (``e`` of the noise-free crossings) and the rest (the noise realisation).
    """
    n = len(objs)
    lin = crb_joint.campaign_linearisation(objs, truth, offsets, S.NOISE, samples, seed)
    names = parameter_names(known.n_elements)
    p = truth.size
    L = np.zeros((p + n, p + n))
    L[:p, :p] = LogPrior.structured(names).precision
    L[p:, p:] = np.eye(n) / SIGMA**2
    D = np.zeros_like(L)
    D[:p, :p] = np.eye(p) * LOGU_VAR
    D[p:, p:] = E_B2 / n  # the offsets' common error: the mean of N GPS biases
    ei = [i for i, nm in enumerate(names) if nm.startswith("EI_")]
    g = np.zeros((p + n, 2 + len(ei)))
    g[:p, 0] = derived_log_gradients(truth, known)["f1_hz"][1]
    g[p:, 1] = 1.0 / n  # the absolute offset
    for c, i in enumerate(ei):
        g[i, 2 + c] = 1.0
    out = crb_joint.linear_bound(lin["X"], lin["E"], lin["s2"], L, g, prior_draw=D)
    lin_err = {}
    if exact is not None and prior is not None:
        Ai = out["laplace_cov"]
        pe = np.concatenate([np.log(prior / truth), -np.full(n, offsets.mean()) if n > 1 else -offsets])
        e_data = lin["joint"].residual(truth)
        ex = crb_joint.campaign_linearisation(exact, truth, offsets, S.NOISE, 2, seed)
        e_model = ex["joint"].residual(truth) * np.sqrt(lin["s2"] / ex["s2"])  # on this fit's weights
        parts = {
            "prior": Ai @ (L @ pe),
            "model_misfit": -Ai @ (lin["X"].T @ e_model) / lin["s2"],
            "noise": -Ai @ (lin["X"].T @ (e_data - e_model)) / lin["s2"],
        }
        for k, v in parts.items():
            lin_err[f"f1_pct_{k}"] = 100 * float(g[:, 0] @ v)
            lin_err[f"abs_offset_m_{k}"] = float(g[:, 1] @ v)
    V = out["cov"]
    f1_per_abs = float((g[:, 0] @ V @ g[:, 1]) / (g[:, 1] @ V @ g[:, 1]))
    rel = None
    if n > 1:  # each offset about the mean (the registration's relative offsets)
        C = np.eye(n) - 1.0 / n
        Vd = C @ out["cov"][p:, p:] @ C
        rel = float(np.sqrt(np.mean(np.diag(Vd))))
    # the road: the noise's own road on the shared grid, and the absolute offset's shift
    ja = lin["joint"]
    rng = np.random.default_rng([seed, 2])
    sr = ja.shared_road(truth)
    if sr is None:
        est = ja.objectives[0].road(truth)
        x = est.x + offsets[0]
    else:
        x = sr.x
    step = float(x[1] - x[0])
    noise_road = []
    for _ in range(4):
        cols = []
        for o, d in zip(ja.objectives, offsets, strict=True):
            draw = rng.standard_normal(o.measurement.acc.shape) * S.NOISE
            est = o.with_accelerations(draw, gravity=0.0).road(truth)
            cols.append(np.interp(x, est.x + d, 0.5 * (est.R1 + est.R2)))
        noise_road.append(_band_rms(np.mean(cols, axis=0), step))
    true_rms = _band_rms(road.elevation_at(x), step)
    slope_rms = _band_rms(np.gradient(road.elevation_at(x), x), step)
    noise_part = float(np.sqrt(np.mean(np.square(noise_road)))) / true_rms
    shift_part = float(out["white"][1]) * slope_rms / true_rms
    return {
        "n": n,
        "f1_sd_pct": 100 * float(out["white"][0]),
        "f1_laplace_pct": 100 * float(out["laplace"][0]),
        "f1_noise_only_pct": 100 * float(out["noise_only"][0]),
        "ei_rms_sd_pct": 100 * float(np.sqrt(np.mean(out["white"][2:] ** 2))),
        "ei_rms_laplace_pct": 100 * float(np.sqrt(np.mean(out["laplace"][2:] ** 2))),
        "abs_offset_sd_m": float(out["white"][1]),
        "rel_offset_sd_m": rel,
        "road_noise": noise_part,
        "road_shift": shift_part,
        "road_err": float(np.hypot(noise_part, shift_part)),
        "p_within_1pct": crb_joint.p_within(float(out["white"][0])),
        "f1_pct_per_abs_offset_m": 100 * f1_per_abs,
        "linearised_error": lin_err,
    }


def _verdict(doc) -> str | None:
    """The fit check's word (``consistent``, ``misfit xR``, ``ambiguous``) from result.json's."""
    if doc is None or isinstance(doc, str):
        return doc
    if doc.get("status") == "misfit":
        return f"misfit x{doc['ratio']:.2g}"
    return doc.get("status")


def fit(objs, truth, offsets, known, road, prior) -> dict:
    """The joint identification of these crossings and its errors against the truth."""
    from vbisi.inverse.identify import Nuisance, identify
    from vbisi.inverse.joint import JointObjective

    n = len(objs)
    names = parameter_names(known.n_elements)
    f1 = float(derived_log_gradients(truth, known)["f1_hz"][0])
    t0 = time.perf_counter()
    joint = JointObjective(objs, road="shared" if n > 1 else "own")
    nu = Nuisance(offset="free", offset_sigma=SIGMA)
    res = identify(joint, prior, rng=0, noise_rms=S.NOISE, nuisance=nu)
    wall = time.perf_counter() - t0
    est = np.array([res.extra["nuisance"][f"offset_m[{i}]"]["value"] for i in range(n)])
    ei = [i for i, nm in enumerate(names) if nm.startswith("EI_")]
    ci = res.uncertainty["f1_hz"]["ci95"] if res.uncertainty else None
    sr = res.extra.get("shared_road")
    if sr is not None:
        road_err = S.road_error(sr.x, sr.r, road)
    else:
        rd = res.road
        road_err = S.road_error(rd.x + est[0], 0.5 * (rd.R1 + rd.R2), road)
    rel = None
    if n > 1:
        rel = float(np.sqrt(np.mean(((est - est.mean()) - (offsets - offsets.mean())) ** 2)))
    return {
        "n": n,
        "f1_err_pct": 100 * (float(res.frequencies_hz[0]) / f1 - 1),
        "f1_ci95_hz": ci,
        "f1_covered": bool(ci is not None and ci[0] < f1 < ci[1]),
        "f1_std_log_pct": None if not res.uncertainty else 100 * res.uncertainty["f1_hz"]["std_log"],
        "ei_rms_err_pct": 100 * float(np.sqrt(np.mean(np.log(res.x[ei] / truth[ei]) ** 2))),
        "abs_offset_err_m": float(est.mean() - offsets.mean()),
        "rel_offset_rms_m": rel,
        "road_err": road_err,
        "offsets_true_m": offsets.tolist(),
        "fit": _verdict(res.extra.get("fit_quality")),
        "offsets_est_m": est.tolist(),
        "x": res.x.tolist(),
        "fun": float(res.fun),
        "wall_s": wall,
    }


def figure(rows: list[dict], path: Path, title: str) -> None:
    """Three panels against N: |f1 error|, EI RMS error, road error; measured beside the bound."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import ScalarFormatter

    fig = Figure(figsize=(10.5, 3.6), layout="constrained")
    axes = fig.subplots(1, 3)
    ns = np.array([r["n"] for r in rows])
    panels = (
        ("f1_sd_pct", "f1_laplace_pct", "f1_err_pct", "|f1 error| (%)", True),
        ("ei_rms_sd_pct", "ei_rms_laplace_pct", "ei_rms_err_pct", "element EI: RMS log error (%)", False),
        ("road_err", None, "road_err", "road RMS error / true road RMS\n(0.15-2 cycles/m)", False),
    )
    for ax, (sd, lap, meas, label, absolute) in zip(axes, panels, strict=True):
        b = np.array([r["bound"][sd] for r in rows])
        ax.plot(ns, b, "k-", label="bound: sandwich sd" if sd != "road_err" else "bound: noise and offset")
        if sd == "f1_sd_pct":
            ax.fill_between(ns, 0.05 * b.min(), 1.96 * b, color="0.85", label="95 % of the bound")
        if lap is not None:
            ax.plot(ns, [r["bound"][lap] for r in rows], "k:", label="bound: Laplace sd")
        m = [(r["n"], r["measured"][meas]) for r in rows if r.get("measured")]
        if m:
            x, y = np.array(m).T
            ax.plot(x, np.abs(y) if absolute else y, "o", color="C3", label="measured (one campaign)")
        if sd == "f1_sd_pct":
            ax.axhline(1.0, color="C0", lw=0.8, ls="--", label="1 % target")
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xticks(ns, [str(v) for v in ns])
        ax.set_xlabel("crossings N (-)")
        ax.set_ylabel(label)
        ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.grid(True, which="both", lw=0.3)
    axes[0].legend(fontsize=7)
    axes[2].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/joint-n-curve"))
    ap.add_argument("--bridge", default="L30-3.05Hz")
    ap.add_argument("--campaign", type=int, default=20, help="the campaign's number (road and biases)")
    ap.add_argument("--ns", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32])
    ap.add_argument("--measure", type=int, nargs="*", default=None, help="the N to identify (default all)")
    ap.add_argument("--samples", type=int, default=32, help="noise realisations for the bound")
    ap.add_argument("--figure", type=Path, default=None)
    ap.add_argument("--fits-only", action="store_true", help="identify only (no bound, no table)")
    ap.add_argument(
        "--split", action="store_true",
        help="also the linearised error on these data, split (needs the crossings without noise)",
    )  # fmt: skip
    a = ap.parse_args(argv)
    measure = set(a.ns if a.measure is None else a.measure)
    nmax = max(NMAX, *a.ns)
    runs, offsets, f1, road, known, truth = S.crossings(a.bridge, a.campaign, nmax, a.out / "cache")
    prior = truth * np.random.default_rng(5 + a.campaign).uniform(0.8, 1.2, truth.size)
    objs = [Objective(m, known) for m in runs]
    exact = None
    if a.split:
        ex_runs = S.crossings(a.bridge, a.campaign, nmax, a.out / "cache", noise=0.0)[0]
        exact = [Objective(m, known) for m in ex_runs]
    fits_path = a.out / "fits.json"
    fits = json.loads(fits_path.read_text()) if fits_path.exists() else {}
    bounds_path = a.out / "bounds.json"
    bounds = json.loads(bounds_path.read_text()) if bounds_path.exists() else {}
    rows = []
    for n in a.ns:
        t0 = time.perf_counter()
        key = f"{a.bridge}-c{a.campaign}-N{n}"
        if f"{key}-K{a.samples}" not in bounds and not a.fits_only:
            bounds[f"{key}-K{a.samples}"] = bound(
                objs[:n], truth, offsets[:n], known, road, a.samples,
                exact=None if exact is None else exact[:n], prior=prior,
            )  # fmt: skip
            a.out.mkdir(parents=True, exist_ok=True)
            bounds_path.write_text(json.dumps(bounds, indent=1))
            print(f"N={n}: bound {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
        row = {"n": n, "bound": bounds.get(f"{key}-K{a.samples}")}
        if n in measure and key not in fits:
            fits[key] = fit(objs[:n], truth, offsets[:n], known, road, prior)
            a.out.mkdir(parents=True, exist_ok=True)
            fits_path.write_text(json.dumps(fits, indent=1))
            print(json.dumps(fits[key]), file=sys.stderr, flush=True)
        row["measured"] = fits.get(key)
        rows.append(row)
    if a.fits_only:
        return 0
    a.out.mkdir(parents=True, exist_ok=True)
    doc = {
        "bridge": a.bridge,
        "campaign": a.campaign,
        "f1_hz": f1,
        "offsets_m": offsets.tolist(),
        "rows": rows,
    }
    (a.out / "joint_n_curve.json").write_text(json.dumps(doc, indent=1))
    print(
        f"\n{a.bridge}, campaign {a.campaign} (true offsets {offsets.min():+.2f}..{offsets.max():+.2f} m)\n"
        "| N | f1 error % (in 95 %) | f1 sd % sandwich / Laplace | P(<1 %) | EI RMS error % | EI sd % "
        "| abs. offset error m | abs. offset sd m | rel. offsets RMS mm | rel. sd mm | road error "
        "| road bound (noise, shift) | s / crossing |"
    )
    print("|" + "---|" * 13)
    for r in rows:
        b, m = r["bound"], r.get("measured") or {}

        def f(k, fmt, scale=1.0, m=m):
            v = m.get(k)
            return "–" if v is None else format(scale * v, fmt)

        cov = "" if not m else (" (yes)" if m["f1_covered"] else " (no)")
        rel_b = "–" if b["rel_offset_sd_m"] is None else f"{1e3 * b['rel_offset_sd_m']:.2f}"
        wall = "–" if not m else f"{m['wall_s'] / r['n']:.0f}"
        print(
            f"| {r['n']} | {f('f1_err_pct', '+.2f')}{cov} | {b['f1_sd_pct']:.2f} / {b['f1_laplace_pct']:.2f} "
            f"| {b['p_within_1pct']:.2f} | {f('ei_rms_err_pct', '.2f')} | {b['ei_rms_sd_pct']:.2f} "
            f"| {f('abs_offset_err_m', '+.3f')} | {b['abs_offset_sd_m']:.3f} "
            f"| {f('rel_offset_rms_m', '.2f', 1e3)} "
            f"| {rel_b} | {f('road_err', '.3f')} | {b['road_err']:.3f} ({b['road_noise']:.3f}, "
            f"{b['road_shift']:.3f}) | {wall} |"
        )
    if a.figure is not None:
        figure(rows, a.figure, f"{a.bridge} (independent generator, campaign {a.campaign}): error against N")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
