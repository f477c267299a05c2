"""What 8 field-like crossings can determine jointly: the f1 information bound and the offsets' bias.

The joint analogue of benchmarks/crb.py for the crossings benchmarks/joint_robustness.py caches
(``--sessions``, its ``OUT/sessions``: ``<vehicle>-<bridge>-c<k>`` with ``truth.json`` and the
preprocessed ``pre/crossing_01/run.csv``). Per bridge-vehicle pair, at the TRUE parameters, as
``vbisi batch --joint`` (:func:`vbisi.app.workflows.identify_runs`) poses the problem:

- each crossing's objective with the default ``[method]`` band, its residual Jacobian w.r.t. the
  shared log(theta) (bridge and vehicle) and w.r.t. its own along-track offset (one column per
  crossing), taken at the crossing's TRUE offset ``delta_k`` (the mean of truth minus
  preprocessed front-axle position, from the generator's motion re-simulated as
  benchmarks/joint_attribution.py does; cached as ``.npz`` under ``--cache``);
- ``--samples`` noise realisations of each crossing's residual at its sidecar noise levels
  (:meth:`vbisi.inverse.objective.Objective.noise_residuals`, crb.py's method); each crossing weighted
  by ``1 / s2_k`` (``s2_k = tr C_k / n_eff_k``), as the joint fit's noise weighting does;
- prior rows: log-normal sigma 0.12 on theta, ``N(0, sigma_est^2)`` on each offset.

The linearised MAP estimator's f1 standard deviation (log f1, i.e. relative) is the sandwich
``A^-1 (sum_k Jk' Ck Jk / s2_k^2 + L_B) A^-1`` with ``A = sum_k Jk'Jk / s2_k + L_A`` (``white``,
today's estimator) and the stationary GLS bound ``(sum_k Fk^H Sk^-1 Fk + L)^-1`` (``gls``, crb.py's
circular approximation per crossing; crossings independent), for the offsets

- ``a``: under the sidecar's prior (``position_sigma_m``, 0.25 m), which is also their spread;
- ``b``: under their actual RMS over the pair's crossings (prior = spread);
- ``b'``: today's estimator (prior 0.25 m) while the offsets spread at their actual RMS;
- ``c``: known exactly (no offset columns).

``P<1%`` is the probability that an unbiased estimator with that sd has |f1 error| < 1 %.
``noise only``: the white sd without the prior's and the offsets' draws (given this prior
centre and these offsets: ``A^-1 B A^-1``); ``Laplace``: what the estimator reports before its
fit check widens it, ``sqrt(g' A^-1 g)``.

Then, conditional on these data (not averaged over draws), the linearised error of the MAP
estimator ``A^-1 [-sum_k Jk' ek / s2_k + L_A (mu - x*)]`` (white; the GLS one with ``G``), split
into: ``offsets`` (the prior's centre 0 against the actual offsets: ``sum_k (d f1 / d delta_k)
delta_k`` through the joint normal equations; ``secant``: the same from the offsets' effect on the
data, ``-A^-1 sum_k Xk' (r_k(0) - r_k(delta_k)) / s2_k``, equal for a linear response), ``prior``
(the benchmark's prior draw, truth x U(0.8, 1.2)), and the residual ``ek`` at the truth on the
preprocessed data, split with the runs' exact positions and accelerations substituted (each such
run linearised on its own grid) into ``model misfit`` (both exact), ``acc error`` (exact
positions, preprocessed accelerations, less the model misfit: sensor noise, engine lines,
preprocessing) and ``jitter`` (the rest: the within-crossing position error); their sum against
the measured joint f1 error (``joint_robustness.json`` beside ``--sessions``, or ``--measured``).
``exact positions`` is the linearised error of the fit with the exact positions substituted
(offsets 0). A linearisation at the truth: quantitative while the fit stays near it, indicative
where a misfit moves it far.

    nice -n 10 python benchmarks/crb_joint.py --sessions /tmp/jrb/sessions [--samples 48] \\
        [--pairs stiff:L30-3.05Hz van:L20-6.0Hz ...] [--cache DIR] [--json FILE]

Prints one table per pair and a summary table; ``--json`` writes all numbers.
docs/robustness.md quotes a run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy.stats

sys.path.insert(0, str(Path(__file__).resolve().parent))

import crb
import joint_robustness as JR
from vbisi.app.workflows import crossing_settings, make_objective, read_measurement
from vbisi.experiments import robustness as R
from vbisi.inverse.identifiability import derived_log_gradients, log_jacobian
from vbisi.model.params import pack

PAIRS = ("stiff:L30-3.05Hz", "van:L30-3.05Hz", "stiff:L20-6.0Hz", "van:L20-6.0Hz")
CROSSINGS = 8
MISFITS = ("misfit_pre", "misfit_exact_x", "misfit_model")
TOLERANCE = 0.01
"""The issue's joint target: |f1 error| < 1 %."""


def truth_positions(
    sessions: Path, cache: Path, vehicle: str, bridge: str, k: int
) -> tuple[float, np.ndarray]:
    """Crossing ``k``'s offset ``delta`` (m), exact axle positions and accelerations on the run's clock.

    ``delta`` is the mean of (truth - preprocessed) front-axle position:
    ``Objective.with_offset(delta)`` puts the bridge where the truth had it (up to the
    within-crossing error). The truth is the generator's motion on the run's clock, as
    benchmarks/joint_attribution.py's ``diag`` computes it (``x_err_mean`` there is ``-delta``).
    """
    from scipy.interpolate import make_interp_spline

    from joint_attribution import truth_motion

    folder = sessions / f"{vehicle}-{bridge}-c{k}"
    run = read_measurement(folder / "pre" / "crossing_01" / "run.csv")
    truth = json.loads((folder / "truth.json").read_text())
    res = truth_motion(sessions, cache, vehicle, bridge, k)
    t_start = float(json.loads((folder / "pre" / "summary.json").read_text())["crossings"][0]["t_start"])
    ts = t_start + run.t - truth["timeline"]["t_move"]
    x = np.column_stack([np.interp(ts, res["t"], res["x_axles"][:, i]) for i in range(2)])
    acc = make_interp_spline(res["t"], res["zdd"], k=3, axis=0)(ts)
    return float(np.mean(x[:, 0] - run.x[:, 0])), x, acc


def crossing_block(
    run_csv: Path, config, theta, delta: float, samples: int, seed, h: float = 1e-3, exact=None
):
    """One crossing's linearisation at (theta, its true offset ``delta``).

    Returns a dict: ``J`` (m, p) d residual / d log(theta); ``col`` (m,) d residual / d offset
    (per m); ``E`` (K, m) noise realisations; ``e`` (m,) the residual of the data at the truth;
    ``s2`` (crb.py's ``tr C / n_eff``); ``sigma`` the sidecar's offset prior sd. With ``exact``
    (the exact axle positions and accelerations) also ``exact``: the same (``J``, ``col``, ``e``;
    ``s2`` shared) for the run with its positions substituted (its own grid), and ``e_model``
    the residual with both substituted (the model's misfit alone).
    """
    meas = read_measurement(run_csv)
    base = make_objective(meas, config)
    noise, nuisance = crossing_settings(meas, config)
    obj = base.with_offset(delta)
    J = log_jacobian(obj, theta)
    col = (base.with_offset(delta + h).residual(theta) - base.with_offset(delta - h).residual(theta)) / (
        2 * h
    )
    rng = np.random.default_rng(seed)
    draws = rng.standard_normal((samples, *meas.acc.shape)) * np.asarray(noise)
    E = obj.noise_residuals(theta, draws)
    S = np.mean(np.abs(np.fft.rfft(E, axis=1)) ** 2, axis=0)
    n_eff = float(S.sum() ** 2 / np.sum(S**2))
    tr = float(np.mean(np.sum(E**2, axis=1)))
    s2 = tr / n_eff
    sigma = None if nuisance is None else float(nuisance.offset_sigma)
    out = {"J": J, "col": col, "E": E, "e": obj.residual(theta), "s2": s2, "n_eff": n_eff, "sigma": sigma}
    out["misfit_pre"] = float(out["e"] @ out["e"] / tr)  # J(truth) / E J(noise)
    out["s"] = base.residual(theta) - out["e"]  # what the offset does to the data: r(0) - r(delta)
    if exact is not None:
        mx = dataclasses.replace(meas, x=np.asarray(exact[0], dtype=float))
        ox = make_objective(mx, config)
        cx = (ox.with_offset(h).residual(theta) - ox.with_offset(-h).residual(theta)) / (2 * h)
        e_model = make_objective(dataclasses.replace(mx, acc=np.asarray(exact[1], dtype=float)), config)
        out["exact"] = {
            "J": log_jacobian(ox, theta),
            "col": cx,
            "e": ox.residual(theta),
            "s2": s2,
            "e_model": e_model.residual(theta),
            "E": ox.noise_residuals(theta, draws),
        }
        out["misfit_exact_x"] = float(out["exact"]["e"] @ out["exact"]["e"] / tr)
        out["misfit_model"] = float(out["exact"]["e_model"] @ out["exact"]["e_model"] / tr)
    return out


def stacked(blocks: list[dict]) -> dict[str, np.ndarray]:
    """The joint problem's data terms over (log theta (p), offsets (N)), prior not included.

    ``A``: sum_k Xk'Xk / s2_k (the white estimator's normal matrix); ``B``: sum_k Xk' Ck Xk /
    s2_k^2 (its score covariance, from the realisations); ``G``: the stationary GLS information
    sum_k Fk^H Sk^-1 Fk; ``b``: sum_k Xk' ek / s2_k and ``bg`` the GLS one, with ``Xk = [Jk, ck
    in column p + k]``. ``b_s``: sum_k Xk' sk / s2_k with ``sk = r_k(0) - r_k(delta_k)``
    (the offsets' effect on the data). ``b_model``/``bg_model``: the same
    scores of the blocks' ``e_model`` where they have one. A block without ``E`` gives ``A`` and
    ``b`` only.
    """
    p, n = blocks[0]["J"].shape[1], len(blocks)
    A, B, G = (np.zeros((p + n, p + n)) for _ in range(3))
    b, bg, bm, bgm, bs = (np.zeros(p + n) for _ in range(5))
    for k, blk in enumerate(blocks):
        X = np.zeros((blk["J"].shape[0], p + n))
        X[:, :p], X[:, p + k] = blk["J"], blk["col"]
        s2, E = blk["s2"], blk.get("E")
        A += X.T @ X / s2
        b += X.T @ blk["e"] / s2
        if "e_model" in blk:
            bm += X.T @ blk["e_model"] / s2
        if "s" in blk:
            bs += X.T @ blk["s"] / s2
        if E is None:
            continue
        XE = E @ X
        B += XE.T @ XE / E.shape[0] / s2**2
        em = blk.get("e_model")
        info, score = crb.gls_information(X, E, blk["e"] if em is None else np.column_stack([blk["e"], em]))
        G += info
        if em is None:
            bg += score
        else:
            bg += score[:, 0]
            bgm += score[:, 1]
    return {"A": A, "B": B, "G": G, "b": b, "bg": bg, "b_model": bm, "bg_model": bgm, "b_s": bs}


def analyse_pair(
    vehicle, bridge, sessions: Path, cache: Path, samples: int, seed: int = 0, split: bool = True
) -> dict:
    """The bound and the bias decomposition of one pair's ``CROSSINGS`` crossings (a dict).

    ``split``: also linearise the runs with their exact positions substituted, to split the
    ``data`` term into ``exact positions`` (noise and model misfit) and ``jitter`` (the rest:
    the within-crossing position error).
    """
    veh, beam = R.VEHICLES[vehicle], R.BRIDGES[bridge]
    theta = pack(veh, beam)
    prior = theta * np.random.default_rng(JR._group_seed(vehicle, bridge) + 900_000).uniform(
        0.8, 1.2, theta.size
    )  # the benchmark's prior
    config = R._config(veh, beam, prior, None)
    p = theta.size
    g = derived_log_gradients(theta, config.known)["f1_hz"][1]
    blocks, deltas = [], []
    for k in range(CROSSINGS):
        run = sessions / f"{vehicle}-{bridge}-c{k}" / "pre" / "crossing_01" / "run.csv"
        delta, x_exact, acc_exact = truth_positions(sessions, cache, vehicle, bridge, k)
        deltas.append(delta)
        blocks.append(
            crossing_block(
                run, config, theta, delta, samples, [seed, k], exact=(x_exact, acc_exact) if split else None
            )
        )
    n = len(blocks)
    d = stacked(blocks)
    dx = stacked([blk["exact"] for blk in blocks]) if split else None
    deltas = np.array(deltas)
    sig_side = float(np.mean([blk["sigma"] for blk in blocks]))
    rms = float(np.sqrt(np.mean(deltas**2)))
    lam_t = np.full(p, 1 / config.method["prior_sigma"] ** 2)
    gx = np.concatenate([g, np.zeros(n)])
    prior_err = np.concatenate([np.log(prior / theta), -deltas])  # mu - x*: offsets' prior mean 0

    def case(sig_est, sig_true):
        """(idx, L_A, L_B) for offsets with prior sd sig_est spread at sig_true (None: known)."""
        if sig_est is None:
            return np.arange(p), lam_t, lam_t
        la = np.concatenate([lam_t, np.full(n, 1 / sig_est**2)])
        lb = np.concatenate([lam_t, np.full(n, sig_true**2 / sig_est**4)])
        return np.arange(p + n), la, lb

    cases = {"a": (sig_side, sig_side), "b": (rms, rms), "b'": (sig_side, rms), "c": (None, None)}
    out: dict = {"vehicle": vehicle, "bridge": bridge, "n": n, "offsets_m": deltas.tolist(),
                 "offset_rms_m": rms, "offset_mean_m": float(deltas.mean()), "sidecar_sigma_m": sig_side,
                 "s2": [blk["s2"] for blk in blocks], "n_eff": [blk["n_eff"] for blk in blocks],
                 "samples": samples, "cases": {},
                 "misfit": {k: [blk.get(k) for blk in blocks] for k in MISFITS}}  # fmt: skip
    for name, (se, st) in cases.items():
        idx, la, lb = case(se, st)
        ix = np.ix_(idx, idx)
        Ai = np.linalg.pinv(d["A"][ix] + np.diag(la), hermitian=True)
        gi = gx[idx]
        V = Ai @ (d["B"][ix] + np.diag(lb)) @ Ai
        row = {
            "white": float(np.sqrt(gi @ V @ gi)),
            "white_noise_only": float(np.sqrt(gi @ Ai @ d["B"][ix] @ Ai @ gi)),
            "white_laplace": float(np.sqrt(gi @ Ai @ gi)),
        }
        if name != "b'":
            Gi = np.linalg.pinv(d["G"][ix] + np.diag(la), hermitian=True)
            row["gls"] = float(np.sqrt(gi @ Gi @ gi))
        # the linearised error on these data: A^-1 [-b + L_A (mu - x*)], split by source
        pe = prior_err[idx]
        off = np.where(idx >= p, la * pe, 0.0)
        pri = np.where(idx < p, la * pe, 0.0)
        row["bias_offsets"] = float(gi @ Ai @ off)
        if se is not None:  # the same with the offsets' effect on the data itself (secant)
            row["bias_offsets_secant"] = float(-gi @ Ai @ d["b_s"][idx])
        row["bias_prior"] = float(gi @ Ai @ pri)
        row["bias_data"] = float(-gi @ Ai @ d["b"][idx])
        row["dlogf1_ddelta"] = (-(gi @ Ai)[p:] * la[p:]).tolist() if se is not None else None
        if dx is not None:  # the same estimator on the runs with exact positions (offsets 0)
            Axi = np.linalg.pinv(dx["A"][ix] + np.diag(la), hermitian=True)
            row["exact_bias_prior"] = float(gi @ Axi @ pri)
            row["exact_bias_data"] = float(-gi @ Axi @ dx["b"][idx])
            row["model_bias_data"] = float(-gi @ Axi @ dx["b_model"][idx])
        if name != "b'":
            row["gls_bias_offsets"] = float(gi @ Gi @ off)
            row["gls_bias_prior"] = float(gi @ Gi @ pri)
            row["gls_bias_data"] = float(-gi @ Gi @ d["bg"][idx])
            if dx is not None:
                Gxi = np.linalg.pinv(dx["G"][ix] + np.diag(la), hermitian=True)
                row["gls_exact_bias_prior"] = float(gi @ Gxi @ pri)
                row["gls_exact_bias_data"] = float(-gi @ Gxi @ dx["bg"][idx])
                row["gls_model_bias_data"] = float(-gi @ Gxi @ dx["bg_model"][idx])
        if se is not None:  # how much each offset is determined: posterior sd / prior sd
            row["offset_sd_ratio"] = (np.sqrt(np.diag(Ai)[p:]) / se).tolist()
        out["cases"][name] = row
    return out


def linear_bound(
    X: np.ndarray,
    E: np.ndarray,
    s2: float,
    prior_precision: np.ndarray,
    g: np.ndarray,
    *,
    prior_draw: np.ndarray | None = None,
    road: np.ndarray | None = None,
) -> dict:
    """The linearised MAP estimator's sd of ``g' z`` for ``min |r - X z|^2 / s2 + z' L z``.

    Parameters
    ----------
    X : ndarray, shape (m, q)
        The stacked residual's Jacobian in the unknowns ``z`` (log theta, offsets, ...).
    E : ndarray, shape (K, m)
        Noise realisations of the residual (its covariance is ``E'E / K``).
    s2 : float
        The estimator's noise scale (the residual is divided by ``sqrt(s2)``).
    prior_precision : ndarray, shape (q, q)
        ``L``; zero rows for unknowns without a prior.
    g : ndarray, shape (q,) or (q, k)
        Gradient(s) of the reported quantities in ``z``.
    prior_draw : ndarray, shape (q, q), optional
        Covariance of the prior's centre about the truth (default ``L^-1``: a prior that keeps
        its promise; only where ``L`` is invertible).
    road : ndarray, shape (m, n_r), optional
        Columns of further unknowns without a prior (a shared road on a grid): profiled out by
        projection, which is exact for a linear model (variable projection).

    Returns
    -------
    dict
        ``white`` the sandwich sd ``sqrt(g' A^-1 (B + L D L) A^-1 g)`` with ``A = X'X / s2 + L``,
        ``B = X' C X / s2^2``, ``D`` = ``prior_draw``; ``noise_only`` without the prior's draw;
        ``laplace`` ``sqrt(g' A^-1 g)`` (the Fisher bound where the noise is white at ``s2``);
        ``cov`` the sandwich covariance (q, q). Arrays where ``g`` has several columns.
    """
    X = np.asarray(X, dtype=float)
    E = np.asarray(E, dtype=float)
    L = np.asarray(prior_precision, dtype=float)
    if road is not None:  # profile the road: project X and the noise onto its complement
        R = np.asarray(road, dtype=float)
        X = X - R @ np.linalg.lstsq(R, X, rcond=None)[0]
        E = E - (R @ np.linalg.lstsq(R, E.T, rcond=None)[0]).T
    A = X.T @ X / s2 + L
    XE = E @ X
    B = XE.T @ XE / E.shape[0] / s2**2
    D = np.linalg.pinv(L, hermitian=True) if prior_draw is None else np.asarray(prior_draw, dtype=float)
    Ai = np.linalg.pinv(A, hermitian=True)
    V = Ai @ (B + L @ D @ L) @ Ai
    Vn = Ai @ B @ Ai
    g = np.asarray(g, dtype=float)
    G = g[:, None] if g.ndim == 1 else g

    def sd(M):
        v = np.sqrt(np.maximum(np.einsum("ik,ij,jk->k", G, M, G), 0.0))
        return float(v[0]) if g.ndim == 1 else v

    return {"white": sd(V), "noise_only": sd(Vn), "laplace": sd(Ai), "cov": V, "laplace_cov": Ai}


def campaign_linearisation(objectives, theta, offsets, noise_rms, samples: int = 32, seed=0, h: float = 1e-3):
    """A shared-road campaign's residual linearised at the truth, as ``vbisi batch --joint`` poses it.

    The crossings' :class:`~vbisi.inverse.joint.JointObjective` with ``road="shared"`` (one road
    under every crossing, profiled out: the runs' mean road is its least-squares estimate, so
    the road's unknowns are in the Jacobian through the projection) re-weighted by each run's
    propagated noise (:func:`vbisi.inverse.joint.noise_weighted`, at the truth), every run at
    its TRUE offset. One crossing: its own road (no shared block).

    Parameters
    ----------
    objectives : sequence of Objective
        The crossings at their measured positions.
    theta : ndarray, shape (p,)
        The true parameters.
    offsets : ndarray, shape (N,)
        The true offsets, m (``Objective.with_offset``: the truth is the measured positions
        plus the offset).
    noise_rms : ndarray, shape (4,)
        Each run's white acceleration noise, m/s^2.
    samples : int
        Noise realisations of the stacked residual.
    seed
        The realisations' seed.
    h : float
        Central-difference step of the offsets, m.

    Returns
    -------
    dict
        ``X`` (m, p + N) the Jacobian in (log theta, offsets); ``E`` (samples, m); ``s2``; ``joint``
        the weighted joint at the true offsets.
    """
    from vbisi.inverse.joint import JointObjective, noise_weighted

    n = len(objectives)
    joint = JointObjective(objectives, road="shared" if n > 1 else "own")
    jw, s2, _ = noise_weighted(
        joint, theta, np.asarray(noise_rms, dtype=float), np.random.default_rng(seed), samples
    )
    d = np.asarray(offsets, dtype=float)
    ja = jw.with_offsets(d)
    J = log_jacobian(ja, theta)
    cols = []
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        cols.append(
            (jw.with_offsets(d + e).residual(theta) - jw.with_offsets(d - e).residual(theta)) / (2 * h)
        )
    E = ja.noise_samples(theta, samples, [seed, 1])
    return {"X": np.column_stack([J, *cols]), "E": E, "s2": float(s2), "joint": ja}


def p_within(sd: float, bias: float = 0.0, tol: float = TOLERANCE) -> float:
    """P(|f1 error| < tol) for log f1 ~ N(bias, sd^2)."""
    lo, hi = np.log1p(-tol), np.log1p(tol)
    return float(scipy.stats.norm.cdf((hi - bias) / sd) - scipy.stats.norm.cdf((lo - bias) / sd))


def _pct(v: float) -> str:
    return f"{100 * v:+.2f}"


def pair_table(doc: dict, measured: float | None) -> str:
    c = doc["cases"]
    lines = [
        f"\n{doc['vehicle']}-{doc['bridge']} ({doc['n']} crossings, {doc['samples']} noise samples): "
        f"offsets (truth - preprocessed) m {np.round(doc['offsets_m'], 2).tolist()}, mean "
        f"{doc['offset_mean_m']:+.2f}, RMS {doc['offset_rms_m']:.2f} "
        f"(sidecar sigma {doc['sidecar_sigma_m']:.2f})",
        "| offsets | white sd % | P<1% | white sd, noise only % | white Laplace sd % | GLS sd % | P<1% "
        "| offsets' posterior sd / prior sd |",
        "|---|---|---|---|---|---|---|---|",
    ]
    label = {
        "a": f"a: prior = spread = {doc['sidecar_sigma_m']:.2f} m",
        "b": f"b: prior = spread = {doc['offset_rms_m']:.2f} m",
        "b'": f"b': prior {doc['sidecar_sigma_m']:.2f} m, spread {doc['offset_rms_m']:.2f} m",
        "c": "c: known",
    }
    for k, r in c.items():
        gls = f"{100 * r['gls']:.2f} | {p_within(r['gls']):.2f}" if "gls" in r else "– | –"
        ratio = r.get("offset_sd_ratio")
        rr = "–" if ratio is None else f"{min(ratio):.2f}–{max(ratio):.2f}"
        lines.append(
            f"| {label[k]} | {100 * r['white']:.2f} | {p_within(r['white']):.2f} "
            f"| {100 * r['white_noise_only']:.2f} | {100 * r['white_laplace']:.2f} | {gls} | {rr} |"
        )
    lines += [
        "",
        "linearised f1 error on these data, %: offsets + prior + data (model misfit + acceleration "
        "error + within-crossing position error) = sum; measured "
        + ("–" if measured is None else _pct(measured)),
        "| offsets treated as | offsets | prior | data: model misfit | data: acc error | data: jitter | sum "
        "| P<1% given offsets and prior | exact positions: prior + data |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for k in ("a", "b", "c"):
        r = c[k]
        for w, pre in (("white", ""), ("GLS", "gls_")):
            bo, bp, bd = r[pre + "bias_offsets"], r[pre + "bias_prior"], r[pre + "bias_data"]
            split = pre + "exact_bias_data" in r
            mm = _pct(r[pre + "model_bias_data"]) if split else "–"
            nm = _pct(r[pre + "exact_bias_data"] - r[pre + "model_bias_data"]) if split else "–"
            jit = _pct(bd - r[pre + "exact_bias_data"]) if split else "–"
            ex = _pct(r[pre + "exact_bias_prior"] + r[pre + "exact_bias_data"]) if split else "–"
            pw = f"{p_within(r['white_noise_only'], bo + bp):.2f}" if w == "white" else "–"
            cells = (label[k] + f" ({w})", _pct(bo), _pct(bp), mm, nm, jit, _pct(bo + bp + bd), pw, ex)
            lines.append("| " + " | ".join(cells) + " |")
    mf = doc["misfit"]
    text = "J(truth) / E J(noise) per crossing: preprocessed " + ", ".join(
        f"{v:.2f}" for v in mf["misfit_pre"]
    )
    if mf["misfit_exact_x"][0] is not None:
        text += "; exact positions " + ", ".join(f"{v:.2f}" for v in mf["misfit_exact_x"])
        text += "; exact positions and accelerations " + ", ".join(f"{v:.3f}" for v in mf["misfit_model"])
    lines.append(text)
    lines.append(
        "offsets' shift from their effect on the data itself (the secant r(0) - r(delta), not the "
        f"tangent at the truth), %: a {_pct(c['a']['bias_offsets_secant'])}, "
        f"b {_pct(c['b']['bias_offsets_secant'])}"
    )
    dd = c["a"]["dlogf1_ddelta"]
    lines.append("d f1 / d offset_k (white, a), % per m: " + ", ".join(f"{100 * v:+.2f}" for v in dd))
    return "\n".join(lines)


def summary(docs: list[dict]) -> str:
    """One row per pair: the bound's sd and P<1 %, and the white (a) estimator's linearised error."""
    lines = [
        "\n| pair | offset RMS m | white sd % a / b / b' / c | GLS sd % a / b / c | P<1% white a / b' / c "
        "| P<1% GLS a / b / c | offsets' bias % (secant) | prior bias % | model misfit % | acc error % "
        "| jitter % | sum % | measured % | exact positions: sum % |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for doc in docs:
        c, key = doc["cases"], f"{doc['vehicle']}-{doc['bridge']}"
        a = c["a"]
        m = doc.get("measured_f1_err")
        tot = a["bias_offsets"] + a["bias_prior"] + a["bias_data"]
        sds = " / ".join(f"{100 * c[k]['white']:.2f}" for k in ("a", "b", "b'", "c"))
        gls = " / ".join(f"{100 * c[k]['gls']:.2f}" for k in ("a", "b", "c"))
        pw = " / ".join(f"{p_within(c[k]['white']):.2f}" for k in ("a", "b'", "c"))
        pg = " / ".join(f"{p_within(c[k]['gls']):.2f}" for k in ("a", "b", "c"))
        if "exact_bias_data" in a:
            mm, nm = _pct(a["model_bias_data"]), _pct(a["exact_bias_data"] - a["model_bias_data"])
            jit = _pct(a["bias_data"] - a["exact_bias_data"])
            ex = _pct(a["exact_bias_prior"] + a["exact_bias_data"])
        else:
            mm, nm, jit, ex = "–", _pct(a["bias_data"]), "–", "–"
        lines.append(
            f"| {key} | {doc['offset_rms_m']:.2f} | {sds} | {gls} | {pw} | {pg} "
            f"| {_pct(a['bias_offsets'])} ({_pct(a['bias_offsets_secant'])}) | {_pct(a['bias_prior'])} "
            f"| {mm} | {nm} | {jit} | {_pct(tot)} "
            f"| {'–' if m is None else _pct(m)} | {ex} |"
        )
    if len(docs) > 1:
        parts = []
        for w, keys in (("white", ("a", "b'", "c")), ("gls", ("a", "b", "c"))):
            for k in keys:
                ps = [p_within(doc["cases"][k][w]) for doc in docs]
                parts.append(f"{w} {k}: {sum(ps):.2f} expected, P(all) {np.prod(ps):.2f}")
        lines.append(f"\nUnbiased, pairs with |f1 error| < 1 % of {len(docs)}: " + "; ".join(parts))
    return "\n".join(lines)


def _measured(sessions: Path, extra: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    f = sessions.parent / "joint_robustness.json"
    if f.exists():
        for r in json.loads(f.read_text())["rows"]:
            out[f"{r['vehicle']}-{r['bridge']}"] = float(r["joint"]["f1_err"])
    for item in extra:
        k, v = item.split("=")
        out[k] = float(v) / 100
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], epilog=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )  # fmt: skip
    p.add_argument("--sessions", type=Path, required=True, help="joint_robustness.py's OUT/sessions")
    p.add_argument("--pairs", nargs="+", default=list(PAIRS), help="vehicle:bridge (default: the 4 pairs)")
    p.add_argument("--samples", type=int, default=48, help="noise realisations per crossing (48)")
    p.add_argument("--cache", type=Path, default=Path("crb-joint-cache"), help="truth motions (.npz)")
    p.add_argument(
        "--measured", nargs="*", default=[], metavar="PAIR=PCT",
        help="measured joint f1 error %% of a pair, e.g. stiff-L30-3.05Hz=-1.45 (overrides the json)",
    )  # fmt: skip
    p.add_argument(
        "--no-split", action="store_true",
        help="skip the exact-position linearisation (the data term's noise/jitter split; ~1.5x faster)",
    )  # fmt: skip
    p.add_argument("--json", type=Path, default=None, help="write all numbers here")
    args = p.parse_args(argv)
    measured = _measured(args.sessions, args.measured)
    docs = []
    for pair in args.pairs:
        vehicle, bridge = pair.split(":")
        t0 = time.perf_counter()
        doc = analyse_pair(vehicle, bridge, args.sessions, args.cache, args.samples, split=not args.no_split)
        doc["measured_f1_err"] = measured.get(f"{vehicle}-{bridge}")
        docs.append(doc)
        print(pair_table(doc, doc["measured_f1_err"]), flush=True)
        print(f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    print(summary(docs))
    if args.json is not None:
        args.json.write_text(json.dumps(docs, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
