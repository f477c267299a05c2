"""Statistics across separately identified runs (``vbisi batch``'s summary).

Not an identification: a summary of finished ones, kept beside them in the inverse layer so that
the batch and the reports read it from one place: the runs' mean, spread and a t-based interval
of every parameter (:func:`run_statistics`; :func:`vbisi.inverse.joint.run_statistics` forwards
here), and the honest combination of runs that share one prior (:func:`combine_posteriors`: their
data precisions add, the prior counts once).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.stats

from vbisi.errors import InputError
from vbisi.inverse._intervals import prior_share
from vbisi.inverse.result import DETERMINED_SHARE, DETERMINED_STD_LOG, IdentificationResult

__all__ = ["CONSISTENCY_LEVEL", "CombinedPosterior", "combine_posteriors", "run_statistics"]


def run_statistics(
    results: Sequence[IdentificationResult | Mapping[str, float]], confidence: float = 0.95
) -> dict[str, dict[str, Any]]:
    """Mean, spread and a t-based interval of every parameter across separately identified runs.

    Parameters
    ----------
    results : sequence of IdentificationResult or mapping
        Per-run results, or per-run ``{name: value}`` mappings (e.g. ``result.json``'s
        ``parameters``). A result contributes :attr:`~IdentificationResult.params` and
        ``f1_hz``, its first bridge frequency (Hz).
    confidence : float
        Coverage of the interval, in (0, 1).

    Returns
    -------
    dict
        ``{name: {"n", "mean", "median", "std", "ci_low", "ci_high"}}`` for every name (in
        first-seen order), over the runs with a finite value. ``std`` has ``n - 1`` degrees of
        freedom; ``[ci_low, ci_high]`` is the interval for the mean,
        ``mean -+ t_{(1 + confidence) / 2, n - 1} std / sqrt(n)``. With ``n < 2``, ``std`` and
        the interval are NaN.

    Notes
    -----
    The interval assumes independent, roughly normal per-run estimates. Single-run estimates of
    what one crossing does not determine (the end elements' EI, the per-axle scale, docs/method.md)
    scatter by orders of magnitude; compare ``median`` with ``mean`` before trusting either.

    Examples
    --------
    >>> s = run_statistics([{"EI_1": 1.0}, {"EI_1": 3.0}])
    >>> s["EI_1"]["mean"], s["EI_1"]["n"]
    (2.0, 2)
    """
    if not 0 < confidence < 1:
        raise InputError(f"must be in (0, 1), got {confidence!r}", field="confidence")
    rows: list[Mapping[str, float]] = []
    for r in results:
        if isinstance(r, IdentificationResult):
            row = dict(r.params)
            row["f1_hz"] = float(np.asarray(r.frequencies_hz)[0])
            rows.append(row)
        else:
            rows.append(r)
    names: dict[str, None] = {}
    for row in rows:
        names.update(dict.fromkeys(row))
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        v = np.array([row[name] for row in rows if name in row], dtype=float)
        v = v[np.isfinite(v)]
        n = int(v.size)
        stats: dict[str, Any] = {"n": n, "mean": math.nan, "median": math.nan, "std": math.nan}
        stats |= {"ci_low": math.nan, "ci_high": math.nan}
        if n >= 1:
            stats["mean"] = float(v.mean())
            stats["median"] = float(np.median(v))
        if n >= 2:
            std = float(v.std(ddof=1))
            half = float(scipy.stats.t.ppf(0.5 + confidence / 2, n - 1)) * std / math.sqrt(n)
            stats |= {"std": std, "ci_low": stats["mean"] - half, "ci_high": stats["mean"] + half}
        out[name] = stats
    return out


@dataclass(frozen=True)
class CombinedPosterior:
    """Runs that share one prior, combined in the linearised log space (:func:`combine_posteriors`).

    Attributes
    ----------
    mean : ndarray, shape (n,)
        Combined posterior mean of log(theta).
    covariance : ndarray, shape (n, n)
        Its covariance, ``precision``'s (pseudo-)inverse.
    precision : ndarray, shape (n, n)
        ``P0 + sum_i D_i``: the prior's precision plus every run's data precision.
    prior_mean : ndarray, shape (n,)
    prior_precision : ndarray, shape (n, n)
    data_precision : ndarray, shape (n_runs, n, n)
        Each run's data precision ``D_i = P_i - P0`` (its posterior precision minus the prior's),
        its negative part dropped: a direction in which a run's posterior is wider than the
        prior (an interval widened for a misfit or another optimum) teaches nothing there.
    run_means : ndarray, shape (n_runs, n)
    run_covariances : ndarray, shape (n_runs, n, n)
        The runs' posteriors as given.
    """

    mean: np.ndarray
    covariance: np.ndarray
    precision: np.ndarray
    prior_mean: np.ndarray
    prior_precision: np.ndarray
    data_precision: np.ndarray
    run_means: np.ndarray
    run_covariances: np.ndarray

    @property
    def n_runs(self) -> int:
        """Runs combined."""
        return int(self.data_precision.shape[0])

    def quantity(self, gradient: np.ndarray) -> dict[str, Any]:
        """A linearised quantity ``q = g' log(theta)`` of the combination.

        Parameters
        ----------
        gradient : ndarray, shape (n,)
            ``d log q / d log theta`` (a unit vector for a parameter itself).

        Returns
        -------
        dict
            ``std_log`` (combined posterior log-sd), ``prior_std_log`` (the prior's, None without
            one or where it is flat), ``prior_share`` (their variance ratio in [0, 1], as a single
            run's, :func:`vbisi.inverse._intervals.prior_share`), ``determined`` (as a single
            run's: ``prior_share <= DETERMINED_SHARE`` and ``std_log < DETERMINED_STD_LOG``) and
            ``runs_informative`` (the runs whose data precision along ``q`` is positive: whose
            own posterior of ``q`` is narrower than the prior's), and ``consistency``: whether
            the runs agree on ``q`` (:meth:`consistency`); where they do not (``p_value`` below
            :data:`CONSISTENCY_LEVEL`) the data's precision of ``q`` is divided by the Birge
            ratio ``chi2 / dof`` and ``std_log`` widened accordingly (``widened_by``), as a single
            run's fit check widens its intervals for a misfit.
        """
        g = np.asarray(gradient, dtype=float)
        var = float(max(g @ self.covariance @ g, 0.0))
        std = float(min(np.sqrt(var), _STD_LOG_CAP))
        prior_cov = _pinv(self.prior_precision)
        prior_var = float(g @ prior_cov @ g)
        no_prior = not np.any(self.prior_precision) or not np.isfinite(prior_var) or prior_var <= 0
        prior_std = None if no_prior else float(np.sqrt(prior_var))
        share = prior_share(std, prior_std)
        # a run taught something about q when its data precision reaches q's direction: with a
        # prior, the prior's covariance maps g into the parameters it moves (C0 g); without one,
        # g itself
        u = g if no_prior else prior_cov @ g
        scale = float(u @ (self.prior_precision if not no_prior else np.eye(g.size)) @ u) or 1.0
        informative = sum(float(u @ d @ u) > _RTOL * scale for d in self.data_precision)
        consistency = self.consistency(g)
        widen = consistency["widened_by"]
        if widen > 1.0:
            r = widen**2  # the Birge ratio: the data's precision of q divided by it
            data = max(1.0 / max(var, 1e-300) - (0.0 if no_prior else 1.0 / prior_var), 0.0)
            var_w = 1.0 / ((0.0 if no_prior else 1.0 / prior_var) + data / r) if data > 0 else var
            std = float(min(np.sqrt(var_w), _STD_LOG_CAP))
            consistency["widened_by"] = float(np.sqrt(var_w / var)) if var > 0 else 1.0
            share = prior_share(std, prior_std)
        return {
            "std_log": std,
            "prior_std_log": prior_std,
            "prior_share": share,
            "determined": bool(informative > 0 and share <= DETERMINED_SHARE and std < DETERMINED_STD_LOG),
            "runs_informative": int(informative),
            "consistency": consistency,
        }

    def consistency(self, gradient: np.ndarray) -> dict[str, Any]:
        """Whether the runs agree on a linearised quantity ``q = g' log(theta)``.

        Each run's data-only estimate of ``q`` (its posterior with the prior divided out, along
        ``q``: precision ``d_i = 1/s_i^2 - 1/s0^2``, mean ``(q_i / s_i^2 - q0 / s0^2) / d_i``)
        against their precision-weighted mean: ``chi2 = sum_i d_i (q_i^d - q^d)^2`` on
        ``k - 1`` degrees of freedom over the ``k`` runs that taught ``q`` anything. A run in
        another optimum than the others (a wrong mode with a narrow interval) shows here.

        Returns
        -------
        dict
            ``chi2``, ``dof``, ``p_value`` (None with fewer than two informative runs) and
            ``widened_by`` (``sqrt(chi2 / dof)`` when ``p_value < CONSISTENCY_LEVEL``, else 1).
        """
        g = np.asarray(gradient, dtype=float)
        prior_cov = _pinv(self.prior_precision)
        pv = float(g @ prior_cov @ g) if np.any(self.prior_precision) else math.inf
        lam0 = 0.0 if not (math.isfinite(pv) and pv > 0) else 1.0 / pv
        q0 = float(g @ self.prior_mean)
        d, mu = [], []
        for m, C in zip(self.run_means, self.run_covariances, strict=True):
            v = float(g @ C @ g)
            if not v > 0:
                continue
            di = 1.0 / v - lam0
            if di > _RTOL * max(lam0, 1.0 / v):
                d.append(di)
                mu.append((float(g @ m) / v - q0 * lam0) / di)
        out: dict[str, Any] = {"chi2": None, "dof": len(d) - 1, "p_value": None, "widened_by": 1.0}
        if len(d) < 2:
            out["dof"] = 0
            return out
        w, x = np.array(d), np.array(mu)
        chi2 = float(np.sum(w * (x - np.sum(w * x) / np.sum(w)) ** 2))
        dof = len(d) - 1
        p = float(scipy.stats.chi2.sf(chi2, dof))
        out.update(chi2=chi2, p_value=p)
        if p < CONSISTENCY_LEVEL and chi2 > dof:
            out["widened_by"] = float(np.sqrt(chi2 / dof))
        return out


CONSISTENCY_LEVEL = 0.01
"""The runs disagree on a quantity when their chi-square (:meth:`CombinedPosterior.consistency`)
exceeds its 99 % point (the level of a single run's fit check, :data:`vbisi.inverse.noise.FIT_LEVEL`)."""


_RTOL = 1e-9
"""Eigenvalues of a run's data precision below this fraction of its largest (or of the prior's)
count as zero: the data taught nothing in that direction."""
_STD_LOG_CAP = 10.0
"""Log-sd cap of a direction nothing determines, as a single run's intervals
(:func:`vbisi.inverse._intervals.laplace_uncertainty`)."""


def _pinv(a: np.ndarray) -> np.ndarray:
    return np.linalg.pinv(a, rcond=1e-14, hermitian=True)


def combine_posteriors(
    means: np.ndarray, covariances: np.ndarray, prior_mean: np.ndarray, prior_precision: np.ndarray
) -> CombinedPosterior:
    """Combine runs identified separately under one shared prior (Gaussian, in log(theta)).

    Each run's posterior ``N(m_i, C_i)`` holds the shared prior ``N(m0, P0^-1)`` once; the runs'
    data are independent. So their data precisions add and the prior counts once::

        P = P0 + sum_i (P_i - P0),      P_i = C_i^-1
        m = P^-1 (P0 m0 + sum_i (P_i m_i - P0 m0))  =  m0 + P^-1 sum_i P_i (m_i - m0)

    (exact for a linear-Gaussian model; the Laplace approximation of each run makes it the
    linearised combination). Treating the runs as independent estimates instead (the Student-t
    interval of their mean) counts the prior N times, and its interval shrinks as 1/sqrt(N)
    around whatever the prior supplied to every run alike.

    Parameters
    ----------
    means : ndarray, shape (n_runs, n)
        Each run's posterior mean of log(theta).
    covariances : ndarray, shape (n_runs, n, n)
        Each run's posterior covariance of log(theta).
    prior_mean : ndarray, shape (n,)
        The shared prior's mean of log(theta).
    prior_precision : ndarray, shape (n, n)
        The shared prior's precision (zeros: no prior; the runs then simply add).

    Returns
    -------
    CombinedPosterior

    Notes
    -----
    A run's data precision ``P_i - P0`` can have negative eigenvalues where its posterior was
    widened beyond the prior (a misfit's inflation, the hull of another optimum): they are set
    to 0 (that run teaches nothing there) and its term ``P_i (m_i - m0)`` is projected onto the
    directions it does teach, which leaves the exact linear-Gaussian case unchanged (there that
    term lies in the range of ``P_i - P0``).

    Examples
    --------
    One quantity, a prior N(0, 1) and two runs that each saw one datum of unit noise (y = 1,
    y = 3: posteriors N(0.5, 0.5) and N(1.5, 0.5)); together they saw both: N(4/3, 1/3).

    >>> c = combine_posteriors(np.array([[0.5], [1.5]]), np.array([[[0.5]], [[0.5]]]),
    ...                        np.array([0.0]), np.array([[1.0]]))
    >>> round(float(c.mean[0]), 12), round(float(c.covariance[0, 0]), 12)
    (1.333333333333, 0.333333333333)
    """
    m = np.atleast_2d(np.asarray(means, dtype=float))
    C = np.asarray(covariances, dtype=float).reshape(m.shape[0], m.shape[1], m.shape[1])
    m0 = np.asarray(prior_mean, dtype=float)
    P0 = np.asarray(prior_precision, dtype=float)
    if m0.shape != (m.shape[1],) or P0.shape != (m.shape[1], m.shape[1]):
        raise InputError(
            f"needs a prior of {m.shape[1]} values and a {m.shape[1]} x {m.shape[1]} precision, got "
            f"{m0.shape} and {P0.shape}",
            field="prior",
        )
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(C))):
        raise InputError("every run's mean and covariance must be finite", field="uncertainty")
    P0 = 0.5 * (P0 + P0.T)
    p0_top = float(np.max(np.linalg.eigvalsh(P0))) if P0.size else 0.0
    total = P0.copy()
    score = np.zeros(m.shape[1])
    data = []
    for mi, Ci in zip(m, C, strict=True):
        Pi = _pinv(0.5 * (Ci + Ci.T))
        lam, V = np.linalg.eigh(0.5 * ((Pi - P0) + (Pi - P0).T))
        keep = lam > _RTOL * max(float(np.max(np.abs(lam))) if lam.size else 0.0, p0_top)
        Vk = V[:, keep]
        Di = (Vk * lam[keep]) @ Vk.T
        data.append(Di)
        total += Di
        score += Vk @ (Vk.T @ (Pi @ (mi - m0)))
    cov = _pinv(total)
    return CombinedPosterior(
        mean=m0 + cov @ score,
        covariance=cov,
        precision=total,
        prior_mean=m0,
        prior_precision=P0,
        data_precision=np.array(data).reshape(len(data), m.shape[1], m.shape[1]),
        run_means=m,
        run_covariances=C,
    )
