"""What a batch's results say together and one by one (``summary.json``, the CLI lines, the page).

- :func:`combined_estimate`: the runs of a batch share one identification file, hence one prior;
  their estimates combined honestly in the linearised log space
  (:func:`vbisi.inverse.statistics.combine_posteriors`: the runs' data precisions add, the prior
  counts once), with every quantity's ``prior_share``, ``determined`` and the runs that taught
  it anything. Not the Student-t interval of the runs' mean, which assumes independent runs and
  so counts the shared prior once per run.
- :func:`verdict`: one result's fit check, other optimum and undetermined f1 as a word and
  phrases, so that no line or page calls a misfit or an ambiguous result "ok".
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from vbisi.inverse.noise import p_text
from vbisi.inverse.result import DETERMINED_SHARE

__all__ = ["COMBINED_NOTE", "combined_estimate", "verdict"]

#: What summary.json's ``combined`` holds (written beside it).
COMBINED_NOTE = (
    "the runs identified separately under one shared prior, combined in the linearised log space: "
    "precision P = P0 + sum_i (P_i - P0) (each run's data precision is its posterior precision "
    "minus the prior's), mean = P^-1 (P0 m0 + sum_i (P_i m_i - P0 m0)); per quantity value, "
    "std_log, ci95 (95 %, log-normal), prior_std_log, prior_share (combined posterior over prior "
    f"variance), determined (prior_share <= {DETERMINED_SHARE:g}), runs_informative (runs whose "
    "own posterior of "
    "the quantity is narrower than the prior's); where no run taught anything about a quantity "
    "its ci95 is null and note says so (the value is the prior's); verdicts: how many of the runs "
    "combined are ok, misfit, ambiguous, not converged (the combination is no better than its runs); "
    "consistency: the runs' data-only estimates of the quantity against their weighted mean (chi2, "
    "dof, p_value); where p_value < 0.01 the runs disagree and the interval is widened (widened_by) "
    "by the Birge ratio chi2 / dof, as a single run's fit check widens its intervals for a misfit"
)

NOTHING_LEARNT = "no run's data taught anything about it: the value is the prior's"


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _run_posterior(doc: Mapping[str, Any], names: Sequence[str]) -> tuple[np.ndarray, np.ndarray] | None:
    """A run's posterior of log(theta) from its result.json, or None when it has none.

    The Laplace covariance (``uncertainty.covariance_log``) rescaled to the parameters' reported
    log-sds (``std_log``, which a misfit's inflation, another optimum or a weighted fit's hull
    may have widened beyond it): the correlations of the one, the widths of the other.
    """
    unc = doc.get("uncertainty")
    if not isinstance(unc, Mapping):
        return None
    params, cov = unc.get("parameters") or {}, unc.get("covariance_log")
    entries = [params.get(n) for n in names]
    if cov is None or any(not isinstance(e, Mapping) for e in entries):
        return None
    values = [e.get("value") for e in entries]
    stds = [e.get("std_log") for e in entries]
    if not all(_finite(v) and v > 0 for v in values) or not all(_finite(s) and s >= 0 for s in stds):
        return None
    C = np.asarray(cov, dtype=float)
    if C.shape != (len(names), len(names)) or not np.all(np.isfinite(C)):
        return None
    sd = np.sqrt(np.clip(np.diag(C), 0.0, None))
    scale = np.where(sd > 0, np.asarray(stds, float) / np.where(sd > 0, sd, 1.0), 0.0)
    return np.log(np.asarray(values, float)), C * np.outer(scale, scale)


def _prior_precision(docs: Sequence[Mapping[str, Any]], names: Sequence[str]) -> np.ndarray:
    """The shared prior's precision in log(theta): each parameter's ``prior_std_log`` as the
    runs report it (no prior or a flat one: 0)."""
    lam = np.zeros(len(names))
    params = (docs[0].get("uncertainty") or {}).get("parameters") or {}
    for j, n in enumerate(names):
        s = (params.get(n) or {}).get("prior_std_log")
        if _finite(s) and s > 0:
            lam[j] = 1.0 / s**2
    return np.diag(lam)


def _entry(value: float, q: dict[str, Any]) -> dict[str, Any]:
    s = q["std_log"]
    entry: dict[str, Any] = {"value": float(value), **q}
    if q["runs_informative"] > 0:
        entry["ci95"] = [float(value * math.exp(-1.96 * s)), float(value * math.exp(1.96 * s))]
    else:
        entry["ci95"] = None
        entry["note"] = NOTHING_LEARNT
    return entry


def combined_estimate(docs: Sequence[Mapping[str, Any]], prior: np.ndarray, known) -> dict[str, Any] | None:
    """The runs' results combined under their one shared prior (summary.json ``combined``).

    Parameters
    ----------
    docs : sequence of dict
        The runs' ``result.json`` documents (those without an ``uncertainty``, e.g. identified
        with ``noise_rms = "none"``, are left out and counted).
    prior : ndarray, shape (12 + Ne,)
        The identification file's ``[prior]`` (theta, :func:`vbisi.model.params.parameter_names`).
    known : Known
        ``[known]`` (for the derived quantities: f1, zeta1, the axle ratios).

    Returns
    -------
    dict or None
        ``{"n_runs", "left_out", "verdicts", "parameters": {name: entry}, "derived": {name:
        entry}}`` (``verdicts``: how many of the runs combined have each :func:`verdict`: a
        combination of misfits is no better than they are) with
        each entry ``value``, ``std_log``, ``ci95`` (or None and a ``note`` where no run taught
        anything about it), ``prior_std_log``, ``prior_share``, ``determined`` and
        ``runs_informative`` (:meth:`vbisi.inverse.statistics.CombinedPosterior.quantity`);
        None when no run has an uncertainty.
    """
    from vbisi.inverse.identifiability import derived_log_gradients
    from vbisi.inverse.statistics import combine_posteriors

    names = known.names  # the 19 unknowns (+ cu1, cu2 where identified)
    posts = [(d, _run_posterior(d, names)) for d in docs]
    used = [(d, p) for d, p in posts if p is not None]
    if not used:
        return None
    means = np.array([p[0] for _, p in used])
    covs = np.array([p[1] for _, p in used])
    P0 = _prior_precision([d for d, _ in used], names)
    c = combine_posteriors(means, covs, np.log(np.asarray(prior, dtype=float)), P0)
    theta = np.exp(c.mean)
    eye = np.eye(len(names))
    verdicts: dict[str, int] = {}
    for d, _ in used:
        word = verdict(d)[0]
        verdicts[word] = verdicts.get(word, 0) + 1
    out: dict[str, Any] = {"n_runs": len(used), "left_out": len(docs) - len(used), "verdicts": verdicts}
    out["parameters"] = {n: _entry(theta[j], c.quantity(eye[j])) for j, n in enumerate(names)}
    try:
        derived = derived_log_gradients(theta, known)
    except ValueError:  # an infeasible combined vector (d1 > D, ...): no derived quantities
        derived = {}
    out["derived"] = {n: _entry(v, c.quantity(g)) for n, (v, g) in derived.items()}
    return out


def verdict(doc: Mapping[str, Any] | None) -> tuple[str, list[str]]:
    """One result's verdict word and the phrases that explain it.

    Parameters
    ----------
    doc : dict or None
        A ``result.json`` document.

    Returns
    -------
    (str, list of str)
        ``"ok"``, or ``"misfit"``, ``"ambiguous"`` or ``"misfit, ambiguous"`` when the fit
        check says the residual is not noise or another optimum is as probable (the optimizer's
        convergence is not the answer's quality); ``"not converged"`` when the optimizer
        stopped early. The phrases: ``"misfit 3.1x the noise"`` (with ``" (worst 0.1-0.2 cycles/m,
        5.5x, p 3e-06)"`` where the document names its worst band, the p-value where it states
        one), ``"another optimum at f1 2.943 Hz"``, ``"fit consistent with the noise"``, ``"the
        prior's element widths disagree with the data"`` (a misfit's ``prior_conflict``), ``"f1
        not determined by the data (prior share 0.91)"``.
    """
    if not doc:
        return "–", []
    fq = doc.get("fit_quality")
    words, parts = [], []
    if isinstance(fq, Mapping):
        if fq.get("status") == "misfit":
            words.append("misfit")
            ratio, band, band_ratio = fq.get("ratio"), fq.get("band"), fq.get("band_ratio")
            phrase = f"misfit {ratio:.3g}x the noise" if _finite(ratio) else "misfit"
            if (
                _finite(band_ratio)
                and isinstance(band, Sequence)
                and len(band) == 2
                and all(map(_finite, band))
            ):
                # A band can fail where the whole does not (a ratio near 1): name the worst one,
                # with its significance where the document states it (band_p_value).
                bp = fq.get("band_p_value")
                sig = f", {p_text(bp)}" if _finite(bp) else ""
                phrase += f" (worst {band[0]:.3g}-{band[1]:.3g} cycles/m, {band_ratio:.3g}x{sig})"
            parts.append(phrase)
            groups = [c.get("group") for c in fq.get("prior_conflict") or [] if isinstance(c, Mapping)]
            if groups and all(isinstance(g, str) for g in groups):
                parts.append(f"the prior's {' or '.join(groups)} widths disagree with the data")
        else:  # "ambiguous": consistent with the noise, with another optimum
            parts.append("fit consistent with the noise")
        modes = [m for m in fq.get("modes") or [] if isinstance(m, Mapping)]
        if modes:
            words.append("ambiguous")
        for m in modes:
            f = m.get("f1_hz")
            parts.append(f"another optimum at f1 {f:.4g} Hz" if _finite(f) else "another optimum")
    elif fq == "consistent":
        parts.append("fit consistent with the noise")
    f1 = ((doc.get("uncertainty") or {}).get("derived") or {}).get("f1_hz") or {}
    if f1.get("determined") is False:
        share = f1.get("prior_share")
        parts.append(
            "f1 not determined by the data" + (f" (prior share {share:.2f})" if _finite(share) else "")
        )
    if not doc.get("converged", True):
        words.insert(0, "not converged")
    return (", ".join(words) if words else "ok"), parts
