"""How efficient is the single-crossing estimator? f1 scatter at the truth, by band and weighting.

For a few sessions of the robustness grid (:mod:`vbisi.experiments.robustness`, made by the independent
generator), at the TRUE parameters:

(a) the Jacobian ``J`` of the filtered residual w.r.t. log(theta) (and, on GPS sessions, the
    along-track offset, whose prior is the sidecar's ``position_sigma_m``);
(b) noise realisations of the residual (:meth:`vbisi.inverse.objective.Objective.noise_residuals`) at
    the noise levels the session was made with (truth.json / the preprocess sidecar);
(c) the linearised f1 standard deviation of the MAP estimator with the log-normal prior
    (sigma 0.12) as extra rows, ``A^-1 (J'CJ / s2^2 + Lambda) A^-1`` with
    ``A = J'J / s2 + Lambda`` and ``J'CJ`` read from the realisations (the sandwich: exact for a
    linearised estimator whatever the weighting), for

    - ``white``: today's unweighted sum of squares (``s2 = tr C / n_eff``, as vbisi does);
    - ``ar<p>``: the residual prewhitened by an AR(p) filter fitted by Yule-Walker to the
      realisations (``e[t] - sum a_j e[t-j]``, with a relative white floor ``floor`` added to
      the autocovariance), the same sandwich on the whitened residual and Jacobian;
    - ``gls``: the stationary GLS bound ``(sum_k |J(k)|^2 / S(k) + Lambda)^-1`` from the
      averaged periodogram ``S`` (a circular approximation, for orientation);

    and several bands (high-pass 2, 1, 0.5 Hz, none x low-pass 3 cycles/m, none).

    nice -n 10 python benchmarks/crb.py [--samples 96] [--sessions NAME ...] [--root DIR]

Sessions are generated (and cached) under ``--root`` as the robustness benchmark makes them.
Prints one table per session; ``--json`` writes all numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg
import scipy.signal

from vbisi.app.workflows import read_measurement, read_sidecar, sidecar_noise
from vbisi.experiments import robustness as R
from vbisi.inverse.identifiability import derived_log_gradients, log_jacobian
from vbisi.inverse.objective import Objective
from vbisi.model.params import pack

DEFAULT_SESSIONS = (
    "stiff-L30-3.05Hz-noise",
    "paper-L20-6.0Hz-noise",
    "heavy-L30-3.05Hz-noise",
    "stiff-L30-3.05Hz-gps",
)
BANDS = ((2.0, 3.0), (1.0, 3.0), (0.5, 3.0), (None, 3.0), (2.0, None), (0.5, None), (None, None))
PRIOR_SIGMA = 0.12


def yule_walker(E: np.ndarray, p: int, floor: float = 0.0) -> np.ndarray:
    """AR(p) coefficients ``a`` of rows ``E`` (K, m): ``e[t] ~ sum_j a_j e[t-j]``."""
    m = E.shape[1]
    f = np.fft.rfft(E, n=2 * m, axis=1)
    acov = np.fft.irfft(np.mean(np.abs(f) ** 2, axis=0))[: p + 1] / m
    acov = acov.copy()
    acov[0] *= 1.0 + floor
    return scipy.linalg.solve_toeplitz(acov[:p], acov[1 : p + 1])


def ar_whiten(x: np.ndarray, a: np.ndarray) -> np.ndarray:
    """``x[t] - sum_j a_j x[t-j]`` along axis 0 (the first p values are dropped)."""
    y = scipy.signal.lfilter(np.concatenate([[1.0], -a]), [1.0], x, axis=0)
    return y[a.size :]


def sandwich_sd(J, E, lam, g) -> tuple[float, float]:
    """f1 sd (log) of the MAP estimator on residual Jacobian J (m, p), noise rows E (K, m)."""
    tr = float(np.mean(np.sum(E**2, axis=1)))
    S = np.mean(np.abs(np.fft.rfft(E, axis=1)) ** 2, axis=0)
    n_eff = float(S.sum() ** 2 / np.sum(S**2))
    s2 = tr / n_eff
    JE = E @ J  # (K, p): J'e per sample
    JCJ = JE.T @ JE / E.shape[0]
    A = J.T @ J / s2 + np.diag(lam)
    Ai = np.linalg.pinv(A, hermitian=True)
    V = Ai @ (JCJ / s2**2 + np.diag(lam)) @ Ai
    laplace = Ai  # what the estimator reports (before the fit check)
    return float(np.sqrt(g @ V @ g)), float(np.sqrt(g @ laplace @ g)), n_eff


def gls_information(J, E, e=None):
    """Stationary GLS information ``sum_k |J(k)|^2 / S(k)`` of residual Jacobian J (m, p).

    ``S`` is the averaged periodogram of the noise rows ``E`` (K, m) (a circular approximation,
    for orientation). With ``e`` (m,) or (m, q), also the GLS score ``Re sum_k J(k)^H e(k) / S(k)``.
    Returns ``(info, score)`` (``score`` None without ``e``).
    """
    S = np.mean(np.abs(np.fft.rfft(E, axis=1)) ** 2, axis=0)
    F = np.fft.rfft(J, axis=0)
    w = np.full(S.size, 2.0)
    w[0] = 1.0
    if J.shape[0] % 2 == 0:
        w[-1] = 1.0
    ok = S > 1e-12 * S.max()
    wF = (np.conj(F[ok]) * (w[ok] / S[ok])[:, None]).T
    info = np.real(wF @ F[ok])
    score = None if e is None else np.real(wF @ np.fft.rfft(e, axis=0)[ok])
    return info, score


def gls_sd(J, E, lam, g) -> float:
    info, _ = gls_information(J, E)
    V = np.linalg.pinv(info + np.diag(lam), hermitian=True)
    return float(np.sqrt(g @ V @ g))


def session_inputs(name: str, root: Path):
    v, b, s = name.split("-", 1)[0], "-".join(name.split("-")[1:3]), name.split("-")[-1]
    sess = next(x for x in R.sessions() if x.name == name)
    run = R.generate(sess, root)
    meas = read_measurement(run)
    vehicle, beam = R.VEHICLES[v], R.BRIDGES[b]
    truth = json.loads((root / name / "truth.json").read_text())
    side = read_sidecar(meas)
    if side is not None:
        noise = sidecar_noise(side)
        offset_sigma = float(side.get("position_sigma_m", 0.5))
    else:
        noise = np.asarray(truth["noise_rms"], dtype=float)
        offset_sigma = None
    config = R._config(vehicle, beam, pack(vehicle, beam), None)
    return meas, config, pack(vehicle, beam), noise, offset_sigma, s


def analyse(name, root, samples, ar_orders, floors, rng_seed=0, offset=True):
    meas, config, theta, noise, offset_sigma, set_ = session_inputs(name, root)
    if not offset:
        offset_sigma = None
    known = config.known
    g = derived_log_gradients(theta, known)["f1_hz"][1]
    rows = []
    for hp, lp in BANDS:
        obj = Objective(meas, known, highpass_hz=hp, lowpass_per_m=lp, detrend_degree=1)
        J = log_jacobian(obj, theta)
        lam = np.full(theta.size, 1 / PRIOR_SIGMA**2)
        gg = g
        if offset_sigma is not None:
            h = 1e-3
            col = (obj.with_offset(h).residual(theta) - obj.with_offset(-h).residual(theta)) / (2 * h)
            J = np.column_stack([J, col])
            lam = np.concatenate([lam, [1 / offset_sigma**2]])
            gg = np.concatenate([g, [0.0]])
        rng = np.random.default_rng(rng_seed)
        E = obj.noise_residuals(theta, rng.standard_normal((samples, *meas.acc.shape)) * noise)
        # Independent realisations for fitting the whitening filter (no overfitting of J'CJ).
        E_fit = obj.noise_residuals(theta, rng.standard_normal((samples, *meas.acc.shape)) * noise)
        sd, lap, n_eff = sandwich_sd(J, E, lam, gg)
        row = {"hp_hz": hp, "lp_per_m": lp, "m": J.shape[0], "white": sd, "white_laplace": lap,
               "n_eff": n_eff, "gls": gls_sd(J, E, lam, gg)}  # fmt: skip
        for p in ar_orders:
            for fl in floors:
                a = yule_walker(E_fit, p, fl)
                Jw, Ew = ar_whiten(J, a), ar_whiten(E.T, a).T
                sdw, lapw, neffw = sandwich_sd(Jw, Ew, lam, gg)
                row[f"ar{p}/{fl:g}"] = sdw
                row[f"ar{p}/{fl:g}_laplace"] = lapw
                row[f"ar{p}/{fl:g}_neff"] = neffw
        rows.append(row)
    return {"session": name, "set": set_, "noise_rms": noise.tolist(), "offset_sigma": offset_sigma,
            "rows": rows}  # fmt: skip


def table(doc, ar_orders, floors) -> str:
    keys = [f"ar{p}/{fl:g}" for p in ar_orders for fl in floors]
    head = "| hp Hz | lp c/m | m | n_eff | white sd % | white laplace % | gls % | " + " | ".join(
        f"{k} sd % (n_eff)" for k in keys
    )
    lines = [
        f"\n{doc['session']} ({doc['set']}): noise rms {np.round(doc['noise_rms'], 4).tolist()} m/s^2"
        + ("" if doc["offset_sigma"] is None else f", offset prior sd {doc['offset_sigma']} m"),
        head + " |",
        "|" + "---|" * (7 + len(keys)),
    ]
    for r in doc["rows"]:
        cells = [
            str(r["hp_hz"]),
            str(r["lp_per_m"]),
            str(r["m"]),
            f"{r['n_eff']:.0f}",
            f"{100 * r['white']:.2f}",
            f"{100 * r['white_laplace']:.2f}",
            f"{100 * r['gls']:.2f}",
        ]
        cells += [f"{100 * r[k]:.2f} ({r[k + '_neff']:.0f})" for k in keys]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sessions", nargs="*", default=list(DEFAULT_SESSIONS))
    p.add_argument("--root", type=Path, default=Path("crb-sessions"))
    p.add_argument("--samples", type=int, default=96)
    p.add_argument("--ar", type=int, nargs="*", default=[4, 16])
    p.add_argument("--floor", type=float, nargs="*", default=[1e-6, 1e-3])
    p.add_argument("--no-offset", action="store_true", help="leave the along-track offset out")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    docs = []
    for name in args.sessions:
        t0 = time.perf_counter()
        doc = analyse(name, args.root, args.samples, args.ar, args.floor, offset=not args.no_offset)
        docs.append(doc)
        print(table(doc, args.ar, args.floor), flush=True)
        print(f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(docs, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
