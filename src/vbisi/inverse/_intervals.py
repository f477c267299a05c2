"""Intervals of an identification: the Laplace approximation at the estimate, other optima
as probable as it (their intervals joined), and the hull of two fits' intervals.

Shared by one crossing's fit and a joint fit (:func:`vbisi.inverse.identify.identify`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import scipy.linalg

from vbisi.inverse._optimizers import Counter, least_squares, map_cost
from vbisi.inverse.identifiability import derived_log_gradients, log_jacobian
from vbisi.inverse.noise import fit_check, projected_noise
from vbisi.inverse.objective import Objective
from vbisi.inverse.prior import RELAX_FACTOR, common_update, spread_common_variance
from vbisi.inverse.result import DETERMINED_SHARE, DETERMINED_STD_LOG, MODE_COST

FIT_SAMPLES = 32
"""Noise realisations propagated at the estimate for the fit check (~0.1 s on one core)."""


def laplace_uncertainty(
    objective: Objective,
    theta,
    prior,
    log_prior,
    noise,
    freq=None,
    fit_seed=0,
    nuisance_cols=(),
    nuisance_jac=None,
    conflicts=True,
):
    """Laplace approximation of the posterior of log(theta) at the estimate, and the fit check.

    Covariance ``(J'J / s2 + Sigma^-1)^-1`` with ``J`` the residual's Jacobian in
    log-parameters (:func:`vbisi.inverse.identifiability.log_jacobian`) and ``Sigma`` the
    :class:`~vbisi.inverse.prior.LogPrior`'s covariance; without a prior the pseudo-inverse
    of the data term (directions the data do not determine get huge intervals, honestly).
    Every parameter's and derived quantity's ``prior_std_log`` is ``sqrt(g' Sigma g)`` of its
    log-gradient ``g`` under the full prior (correlations included), the denominator of its
    ``prior_share``; the prior is also written (``uncertainty["prior"]``).

    The free nuisances' columns come either as vectors (``nuisance_cols``' third entries) or,
    for a joint fit of many crossings, by blocks: ``nuisance_jac`` (e.g.
    :meth:`vbisi.inverse.joint.JointProblem.column_blocks`' :class:`~vbisi.inverse.joint.JointJacobian`,
    its ``gram``, ``rmatvec`` and ``matvec`` over the columns ``[theta, nuisances]``, theta's
    zero), the third entries then None. The same algebra (:class:`_StackedJacobian`): ``J'J``
    from the blocks and the fit check's projection of the noise samples from products with
    ``J`` and ``J'`` (:func:`vbisi.inverse.noise.projected_noise`), without the dense (rows,
    p + k) matrix: its memory is O(N^2 m) with N crossings of m samples, the blocks' O(N m).

    The residual at the estimate is then tested against the null distribution of the fit
    (:func:`vbisi.inverse.noise.fit_check`: :data:`FIT_SAMPLES` noise realisations propagated at the
    estimate and projected by the MAP fit's hat matrix). ``p_eff = tr(J'J / s2 Cov)`` is
    reported (the degrees of freedom the fit absorbed). When the test rejects, the misfit is
    not noise: the data term's weight ``1 / s2`` was too large by the Birge ratio (``J`` over
    its null mean), and the posterior is
    recomputed with ``s2`` scaled by it (the prior's weight unchanged); the intervals widen
    where the data determined the parameters, not where the prior did. A rejected fit with a
    prior is also asked which prior group it is the doing of (:func:`prior_conflicts`; its
    ``FitQuality.conflicts``) unless ``conflicts`` is false (a fit whose verdict is not reported).

    Returns
    -------
    (dict or None, FitQuality or None)
    """
    known = objective.known
    res = objective.residual(theta)
    if not np.all(np.isfinite(res)):
        return None, None
    jac = log_jacobian(objective, theta)
    jac = np.where(np.isfinite(jac), jac, 0.0)  # a column with no finite difference: no information
    n = theta.size
    prior_info = np.zeros((n, n)) if log_prior is None else np.array(log_prior.precision)
    derived = derived_log_gradients(theta, known)
    # Free nuisance parameters (a position offset, ...): their columns beside theta's, their
    # Gaussian priors beside theta's, so that theta's intervals carry their uncertainty.
    if nuisance_cols:
        if nuisance_jac is not None:
            jac = _StackedJacobian(jac, nuisance_jac, len(nuisance_cols))
        else:
            jac = np.column_stack([jac, *[c[2] for c in nuisance_cols]])
        lam_n = [1.0 / c[3] ** 2 for c in nuisance_cols]
        prior_info = scipy.linalg.block_diag(prior_info, np.diag(lam_n))
    data_info = jac.gram() if isinstance(jac, _StackedJacobian) else jac.T @ jac
    freq_info = np.zeros_like(prior_info)
    # The nuisances' priors are measurements (the GPS's offset and speed), not the user's
    # [prior]: prior_part counts them with the data.
    measured_info = prior_info.copy()
    measured_info[:n, :] = 0.0
    measured_info[:, :n] = 0.0
    if freq is not None:  # the measured frequency's row: gradient of log f1 over its log-std
        g = np.zeros(prior_info.shape[0])
        g[:n] = derived["f1_hz"][1] / (freq[1] / freq[0])
        freq_info = np.outer(g, g)  # (a measurement: the data's part, not the prior's)
        prior_info = prior_info + freq_info
    cov = np.linalg.pinv(data_info / noise.s2 + prior_info, rcond=1e-14, hermitian=True)
    p_eff = float(np.trace(data_info @ cov) / noise.s2)
    fit = None
    E = fit_noise_samples(objective, theta, noise, fit_seed)
    if E is not None:
        # The null distribution of the residual at the optimum: noise samples propagated at
        # the estimate and projected by the fit's hat matrix (noise.fit_check).
        step = float(objective.grid[1] - objective.grid[0])
        info = prior_info if np.any(prior_info != 0) else None
        fit = checked_fit(res, jac, data_info, E, step, noise.s2, info, fit_seed)
        if conflicts and not fit.consistent and log_prior is not None:
            found = prior_conflicts(
                res, jac, data_info, E, step, noise.s2, prior_info, log_prior, theta, prior, fit,
                fit_seed, objective=objective, freq=freq,
            )  # fmt: skip
            fit = dataclasses.replace(fit, conflicts=found)
        if fit.inflation > 1.0:
            cov = np.linalg.pinv(
                data_info / (noise.s2 * fit.inflation) + prior_info, rcond=1e-14, hermitian=True
            )
    cov = _common_scales(cov, n, nuisance_cols)
    inflation = fit.inflation if fit is not None and fit.inflation > 1.0 else 1.0
    # the data's information in cov: the residual's, a measured frequency's, the nuisances' priors
    data_eff = data_info / (noise.s2 * inflation) + freq_info + measured_info
    # A direction the data and the prior leave free has a huge variance: cap the log-sd at 10
    # (a factor e^10 either way), which reads as "not determined" without overflowing.
    sd_all = np.sqrt(np.clip(np.diag(cov), 0, None))
    nuis = {}
    gf = derived["f1_hz"][1]
    sd_f1 = float(np.sqrt(max(gf @ cov[:n, :n] @ gf, 0.0)))
    for i, (name, value, _, _) in enumerate(nuisance_cols):
        sd_n = float(sd_all[n + i])
        entry: dict[str, Any] = {
            "value": float(value),
            "std": sd_n,
            "ci95": [value - 1.96 * sd_n, value + 1.96 * sd_n],
        }
        corr = {}  # with the other free nuisances and with (log) f1
        for j, other in enumerate(nuisance_cols):
            if j != i and sd_n > 0 and sd_all[n + j] > 0:
                corr[other[0]] = float(cov[n + i, n + j] / (sd_n * sd_all[n + j]))
        if sd_n > 0 and sd_f1 > 0:
            corr["f1_hz"] = float(cov[n + i, :n] @ gf / (sd_n * sd_f1))
        if corr:
            entry["correlation"] = corr
        nuis[name] = entry
    cov_full = cov

    def part(g: np.ndarray) -> float:  # the prior's part of a log-quantity's variance (theta's g)
        return prior_part(cov_full, data_eff, np.concatenate([g, np.zeros(cov_full.shape[0] - n)]))

    cov = cov[:n, :n]
    sd = np.minimum(sd_all[:n], 10.0)
    out: dict[str, Any] = {"method": "laplace", "n_eff": noise.n_eff, "s2": noise.s2, "p_eff": p_eff}
    if nuis:
        out["nuisance"] = nuis
    if fit is not None:
        out["fit_quality"] = fit.to_json()
        out["inflation"] = fit.inflation
    # The prior's own log-sd of each quantity (None without a prior), correlations included:
    # what the data are measured against in prior_share (mark_determined).
    params = {}
    for i, (name, value, s) in enumerate(zip(objective.names, theta, sd, strict=True)):
        params[name] = {
            "value": float(value),
            "std_log": float(s),
            "rel_std": float(np.expm1(s)),
            "ci95": [float(value * np.exp(-1.96 * s)), float(value * np.exp(1.96 * s))],
            "prior_std_log": _prior_std(log_prior, np.eye(n)[i]),
            "prior_part": part(np.eye(n)[i]),
        }
    out["parameters"] = params
    # Derived quantities the data determine best (docs/method.md), by the delta method in log space.
    out["derived"] = {}
    for name, (value, g) in derived.items():
        s_q = float(min(np.sqrt(max(g @ cov @ g, 0.0)), 10.0))
        out["derived"][name] = {
            "value": value,
            "std_log": s_q,
            "rel_std": float(np.expm1(s_q)),
            "ci95": [value * float(np.exp(-1.96 * s_q)), value * float(np.exp(1.96 * s_q))],
            "prior_std_log": _prior_std(log_prior, g),
            "prior_part": part(g),
        }
    out["f1_hz"] = out["derived"]["f1_hz"]
    out["covariance_log"] = cov.tolist()
    if log_prior is not None:
        out["prior"] = log_prior.to_json()
    mark_determined(out)
    return out, fit


def checked_fit(res, jac, data_info, E, step, s2, info, seed):
    """:func:`vbisi.inverse.noise.fit_check` of ``res`` against the noise samples ``E`` projected
    by the MAP fit of Jacobian ``jac`` (``data_info = J'J``) and prior information ``info``
    (None: no prior): by products for a :class:`_StackedJacobian`
    (:func:`vbisi.inverse.noise.projected_noise`), inside ``fit_check`` for an array."""
    if isinstance(jac, _StackedJacobian):
        P = projected_noise(jac, data_info, E, s2, info, seed)
        return fit_check(res, P, step, None, s2, None, rng=seed)
    return fit_check(res, E, step, jac, s2, info, rng=seed)


CONFLICT_REFITS = 2
"""Prior groups refitted at most when a fit is rejected (:func:`prior_conflicts`): those whose
linearised relaxing gains the data term the most."""
CONFLICT_MIN_GAIN = 0.25
"""Chi-square units: the least linearised gain of the data term for a group to be refitted."""
CONFLICT_JACOBIANS = 4
"""Jacobians of each refit with a group's prior relaxed."""
CONFLICT_EXPLAINED = 0.5
"""The most of the rejecting test's excess (its ratio - 1) a group's relaxing may leave for the
misfit to count as the prior's: consistent alone is not enough where a misfit at the threshold
is nudged under it (on the robustness grid a 1.8x misfit the vehicle's relaxing took 5 % of)."""


def prior_conflicts(
    res, jac, data_info, E, step, s2, prior_info, log_prior, theta, prior, fit, seed,
    objective=None, freq=None,
) -> tuple:  # fmt: skip
    """The prior groups a misfit is the prior's doing: those whose relaxing makes the fit consistent.

    At the MAP estimate (log-parameters ``p``, ``d = log(theta / prior)``) the data term's
    gradient balances the prior's, ``J'r / s2 = -Lambda d``. With one group's widths
    :data:`~vbisi.inverse.prior.RELAX_FACTOR` times wider (``Lambda'``,
    :meth:`~vbisi.inverse.prior.LogPrior.relaxed_groups`) the Gauss-Newton step of the new MAP
    cost is ``delta = -(J'J / s2 + Lambda')^-1 (Lambda' - Lambda) d``, the residual
    ``r + J delta``, and the data term's gain ``(|r|^2 - |r + J delta|^2) / s2``. That screens
    the groups. With ``objective`` the :data:`CONFLICT_REFITS` that gain the most (at least
    :data:`CONFLICT_MIN_GAIN`) are then refitted from there (:data:`CONFLICT_JACOBIANS`
    Jacobians of the relaxed MAP least squares over theta, the nuisances held), since one step
    falls short where the residual bends (on the 13.7 t truck's field-like joint it predicts a
    third of the gain the refit finds: docs/robustness.md); without, the step is the answer
    (exact for a linear residual). :func:`vbisi.inverse.noise.fit_check` of the new residual
    against the same noise samples, projected with ``Lambda'``, says whether the fit is then
    consistent, and whether the test that rejected (the worst band's, or the whole's when it
    rejected first) has lost at least half its excess (:data:`CONFLICT_EXPLAINED`). A prior that
    holds the estimate where the data see a misfit (a stiffness
    pattern off by more than its stated width) shows as a group that makes it fit; a model
    error as none.

    Parameters
    ----------
    res : ndarray, shape (m,)
        The residual at the estimate.
    jac : ndarray or _StackedJacobian
        Its Jacobian over ``[log theta, nuisances]`` (``d res / d log theta``).
    data_info : ndarray, shape (P, P)
        ``J'J``.
    E : ndarray, shape (K, m)
        Noise samples propagated at the estimate (unprojected).
    step : float
        The residual's grid step, m.
    s2 : float
        The data scale.
    prior_info : ndarray, shape (P, P)
        The fit's prior information (theta's prior first, then the nuisances', a measured
        frequency's row included).
    log_prior : LogPrior
        Theta's prior (``n`` names).
    theta, prior : ndarray, shape (n,)
        The estimate and the prior's centre.
    fit : FitQuality
        The misfit.
    seed : int
        For the prior-error draws of the projection (the fit check's).
    objective : optional
        The residual's objective over theta (``residual``, ``known``): refit the screened groups.
    freq : tuple, optional
        A measured bridge frequency (:func:`vbisi.inverse._optimizers.frequency_row`).

    Returns
    -------
    tuple of dict
        :attr:`vbisi.inverse.noise.FitQuality.conflicts`: the groups after whose relaxing the fit
        is consistent and the rejecting test has lost at least :data:`CONFLICT_EXPLAINED` of its
        excess, the least ratio in the rejected band first.
    """
    theta, prior = np.asarray(theta, dtype=float), np.asarray(prior, dtype=float)
    n = log_prior.n
    dd = np.zeros(prior_info.shape[0])
    dd[:n] = np.log(theta / prior)
    matvec = jac.matvec if isinstance(jac, _StackedJacobian) else jac.__matmul__
    base_j = float(res @ res) / s2
    # the excess of the test that rejected first (the worst band's, or the whole's)
    by_band = fit.band_p_value <= fit.p_value
    before = (fit.band_ratio if by_band else fit.ratio) - 1.0
    screened = []
    for group, relaxed in log_prior.relaxed_groups().items():
        info = np.array(prior_info, dtype=float)
        info[:n, :n] += relaxed.precision - log_prior.precision
        A = data_info / s2 + info
        try:
            delta = -np.linalg.pinv(A, rcond=1e-12, hermitian=True) @ ((info - prior_info) @ dd)
        except np.linalg.LinAlgError:  # a diagnostic: that group stays unknown
            continue
        r = res + matvec(delta)
        screened.append((base_j - float(r @ r) / s2, group, relaxed, info, r, delta[:n]))
    if objective is not None:
        screened = sorted([c for c in screened if c[0] >= CONFLICT_MIN_GAIN], key=lambda c: -c[0])[
            :CONFLICT_REFITS
        ]
    out = []
    for gain, group, relaxed, info, r, delta in screened:
        refit = objective is not None
        if refit:
            start = theta * np.exp(delta)
            budget = CONFLICT_JACOBIANS * (n + 1)
            try:
                th = least_squares(Counter(objective), prior, start, objective.known, budget,
                                   log_prior=relaxed, s2=s2, freq=freq)[0]  # fmt: skip
            except (ValueError, np.linalg.LinAlgError):  # a diagnostic: that group stays unknown
                continue
            r = np.asarray(objective.residual(th), dtype=float)
            if not np.all(np.isfinite(r)):
                continue
            gain = base_j - float(r @ r) / s2
        try:
            check = checked_fit(r, jac, data_info, E, step, s2, info, seed)
        except (ValueError, np.linalg.LinAlgError):
            continue
        same = [b for b in check.bands if tuple(b["band"]) == fit.band]  # the band rejected before
        ratio, p = (same[0]["ratio"], same[0]["p_value"]) if same else (check.band_ratio, check.band_p_value)
        after = (ratio if by_band else check.ratio) - 1.0
        if not check.consistent or after > CONFLICT_EXPLAINED * before:
            continue  # (a misfit nudged under the threshold is not explained by the prior)
        out.append({
            "group": group,
            "factor": RELAX_FACTOR,
            "band": list(fit.band),
            "band_ratio": float(ratio),
            "band_p_value": float(p),
            "data_gain": float(gain),
            "refit": refit,
        })  # fmt: skip
    return tuple(sorted(out, key=lambda c: c["band_ratio"]))


def _common_scales(cov: np.ndarray, n: int, nuisance_cols) -> np.ndarray:
    """The covariance with the runs' speed scales' common component that their spread implies.

    A shared road sees the runs' scales' differences but not their mean, which the scales'
    independent priors alone then fix at ``sqrt(sum sigma_i^2) / N`` however far the runs spread
    (docs/robustness.md). With three or more free scales, their prior is taken as ``D + c 11'``,
    ``c`` from their spread (:func:`vbisi.inverse.prior.spread_common_variance`), and the
    posterior covariance recomputed exactly for it (:func:`vbisi.inverse.prior.common_update`);
    ``c = 0`` (a spread within the prior's) returns ``cov`` itself. The estimate is the fit's.
    """
    idx = [i for i, col in enumerate(nuisance_cols) if col[0].startswith("speed_scale[")]
    if len(idx) < 3:
        return cov
    values = [nuisance_cols[i][1] for i in idx]
    sigma = [nuisance_cols[i][3] for i in idx]
    _, cov = common_update(None, cov, [n + i for i in idx], sigma, spread_common_variance(values, sigma))
    return cov


class _StackedJacobian:
    """``[J_theta, J_nuisance]`` with theta's columns dense and the nuisances' by blocks.

    ``blocks`` has ``gram``, ``rmatvec`` and ``matvec`` over all ``p + k`` columns (theta's
    zero in it, e.g. a :class:`vbisi.inverse.joint.JointJacobian`); its rows are ``dense``'s.
    """

    def __init__(self, dense: np.ndarray, blocks, k: int):
        self.dense, self.blocks = dense, blocks
        self.p = dense.shape[1]
        self.shape = (dense.shape[0], self.p + int(k))

    def gram(self) -> np.ndarray:
        """``J'J``, shape (p + k, p + k)."""
        p, D = self.p, self.dense
        G = np.array(self.blocks.gram(), dtype=float)
        G[:p, :p] += D.T @ D
        cross = np.array([self.blocks.rmatvec(D[:, c])[p:] for c in range(p)]).reshape(p, -1)
        G[:p, p:] += cross
        G[p:, :p] += cross.T
        return G

    def rmatvec(self, F: np.ndarray) -> np.ndarray:
        """``J' F`` for F of shape (rows,) or (rows, K)."""
        F = np.asarray(F, dtype=float)
        if F.ndim == 1:
            out = self.blocks.rmatvec(F)
            out[: self.p] += self.dense.T @ F
            return out
        return np.column_stack([self.rmatvec(F[:, i]) for i in range(F.shape[1])])

    def matvec(self, V: np.ndarray) -> np.ndarray:
        """``J V`` for V of shape (p + k,) or (p + k, K)."""
        V = np.asarray(V, dtype=float)
        if V.ndim == 1:
            return self.dense @ V[: self.p] + self.blocks.matvec(V)
        return np.column_stack([self.matvec(V[:, i]) for i in range(V.shape[1])])


def _prior_std(log_prior, g) -> float | None:
    """``sqrt(g' Sigma g)`` under the prior, or None without a prior or where it is not finite."""
    if log_prior is None:
        return None
    with np.errstate(invalid="ignore", over="ignore"):
        v = log_prior.variance(g)
    return float(np.sqrt(v)) if np.isfinite(v) and v >= 0 else None


def prior_part(cov: np.ndarray, data_info: np.ndarray, g: np.ndarray) -> float:
    """The prior's part of the posterior variance of the log-quantity ``g'p``, in [0, 1].

    With ``cov = (F + P)^-1`` (``F`` the data's information, measurements that enter as priors
    included: a measured frequency, the nuisances' GPS priors; ``P`` the ``[prior]``'s),
    ``cov = cov F cov + cov P cov``: ``g' cov F cov g`` is the variance the data's noise gives
    the estimate, ``g' cov P cov g`` the variance its prior
    mean gives it (how far the estimate follows the prior's guess). This returns the second's
    share, ``1 - g' cov F cov g / g' cov g``. Where a quantity's own prior is wide but it is
    tied to parameters whose priors are narrow (a tyre's damping to its axle's mass, spring and
    stiffness along the scale the data do not see: docs/robustness.md), this is near 1 while
    its posterior over its own prior variance is small; for a quantity whose prior is
    independent of every other's it equals that ratio. 0 without a prior or for ``g = 0``.

    Parameters
    ----------
    cov : ndarray, shape (m, m)
        The posterior covariance of the log-parameters (and nuisances).
    data_info : ndarray, shape (m, m)
        The data's information in it (``J'J / s2``, as weighted where ``cov`` was formed).
    g : ndarray, shape (m,)
        The quantity's log-gradient.
    """
    cg = cov @ g
    var = float(g @ cg)
    if not var > 0 or not np.isfinite(var):
        return 0.0
    return float(np.clip(1.0 - float(cg @ data_info @ cg) / var, 0.0, 1.0))


def prior_share(std_log: float, prior_std_log: float | None) -> float:
    """How much of a quantity's uncertainty is the prior's: posterior over prior variance, in [0, 1].

    1 means the data taught nothing (the estimate is the prior's), 0 that the prior played no part
    (no prior, or a prior infinitely wider than what the data allow). The posterior is the
    Laplace approximation's (widened by the fit check, the other modes and the weighted fit's
    hull, where those apply), so a widened interval counts as less learnt.
    """
    if prior_std_log is None or prior_std_log <= 0:
        return 0.0
    return float(min(1.0, (std_log / prior_std_log) ** 2))


def mark_determined(unc: dict) -> None:
    """Give every parameter and derived quantity of ``unc`` its ``prior_share`` and ``determined``.

    In place; called again after anything widens an interval (:func:`join_modes`,
    :func:`hull_intervals`). ``prior_share`` is the larger of the posterior over the prior
    variance (:func:`prior_share`: a widened interval counts as less learnt) and the prior's part
    of the Laplace posterior's variance (:func:`prior_part`, ``entry["prior_part"]`` where the
    Laplace approximation wrote it: a narrow interval that is the other parameters' priors
    counts as not learnt). ``determined``: ``prior_share <= DETERMINED_SHARE`` and ``std_log <
    DETERMINED_STD_LOG``.
    """
    for group in ("parameters", "derived"):
        for entry in unc.get(group, {}).values():
            share = prior_share(float(entry["std_log"]), entry.get("prior_std_log"))
            share = max(share, float(entry.get("prior_part", 0.0)))
            entry["prior_share"] = share
            entry["determined"] = within_shares(share, float(entry["std_log"]))


def within_shares(share: float, std_log: float) -> bool:
    """``share <= DETERMINED_SHARE`` and ``std_log < DETERMINED_STD_LOG``: the test of
    :func:`mark_determined` (with its ``prior_share``) and of the profile check's trigger
    (:func:`vbisi.inverse.profile.narrow`, with the variance ratio alone)."""
    return bool(share <= DETERMINED_SHARE and std_log < DETERMINED_STD_LOG)


def rescored_runs(runs, objective, theta, prior, log_prior, s2, freq, known):
    """The strategy's runs (``extra["runs"]``) rescored on the weighted ``objective``, for the
    modes check (:func:`join_modes`): the weighted estimate ``theta`` first, then every other
    mode the unweighted strategy found (runs whose f1 differs from its best run's by more than
    0.1 %; the best's own mode is the one refined) at its MAP cost under this weighting (an upper
    bound of that mode's cost there: it was not refitted)."""
    runs = [r for r in (runs or []) if "theta" in r and np.isfinite(r.get("map_cost", np.inf))]
    if not runs:
        return runs

    def f1(th):
        return float(derived_log_gradients(np.asarray(th, float), known)["f1_hz"][0])

    f1_best = f1(min(runs, key=lambda r: r["map_cost"])["theta"])
    c = Counter(objective)
    out = [{"start": "residual-weighted", "theta": np.array(theta, float),
            "map_cost": map_cost({}, c, theta, prior, log_prior, s2, freq, known)}]  # fmt: skip
    for r in runs:
        if abs(f1(r["theta"]) / f1_best - 1.0) >= 1e-3:
            cost = map_cost({}, c, np.asarray(r["theta"], float), prior, log_prior, s2, freq, known)
            out.append({**r, "map_cost": cost})
    return out


def other_optima(runs, split=None) -> list[tuple[str, float, np.ndarray]]:
    """``(start, MAP cost above the best, theta)`` of the strategy's other runs (``extra["runs"]``)."""
    runs = [r for r in (runs or []) if "theta" in r and np.isfinite(r.get("map_cost", np.inf))]
    if len(runs) < 2:
        return []
    best = min(r["map_cost"] for r in runs)
    out = []
    for r in runs:
        d = float(r["map_cost"] - best)
        if d > 0:
            out.append((str(r["start"]), d, r["theta"] if split is None else split(r["theta"])))
    return out


def join_modes(unc: dict, fit, optima, known) -> tuple[dict, Any]:
    """Join the 95 % intervals over the other optima as probable as the estimate (:data:`MODE_COST`).

    Each other mode's interval is its value with the estimate's log-sd (the Laplace width at the
    best mode); every parameter's and derived quantity's ``ci95`` becomes the span of both, its
    ``std_log`` at least the span's half-width in log / 1.96. Returns ``(unc, fit)`` with
    ``fit.modes`` set (unchanged when no mode qualifies).
    """
    if fit is None or not optima:
        return unc, fit
    modes = []
    for label, dcost, th in optima:
        if dcost / fit.inflation > MODE_COST:
            continue
        derived = derived_log_gradients(np.asarray(th, float), known)
        f1_alt = float(derived["f1_hz"][0])
        lo, hi = unc["f1_hz"]["ci95"]
        if lo <= f1_alt <= hi or any(abs(m["f1_hz"] / f1_alt - 1) < 1e-3 for m in modes):
            continue  # the interval spans it already, or the same mode from another start
        modes.append({"start": label, "map_cost_above_best": dcost, "f1_hz": f1_alt})
        for name, value in zip(unc["parameters"], th, strict=True):
            _span(unc["parameters"][name], float(value))
        for name, (value, _) in derived.items():
            _span(unc["derived"][name], float(value))
    if not modes:
        return unc, fit
    unc["modes"] = modes
    mark_determined(unc)
    return unc, dataclasses.replace(fit, modes=tuple(modes))


def hull_intervals(unc: dict, other: dict) -> None:
    """Widen every parameter's and derived quantity's ``ci95`` in ``unc`` to the hull of it and
    ``other``'s (another fit's intervals of the same quantities), in place; ``std_log`` at least
    the hull's half-width in log / 1.96; ``unc["intervals"]`` says so."""
    for group in ("parameters", "derived"):
        for name, entry in unc[group].items():
            o = other.get(group, {}).get(name)
            if o is None:
                continue
            widen_entry(entry, o["ci95"][0], o["ci95"][1])
    unc["f1_hz"] = unc["derived"]["f1_hz"]
    unc["intervals"] = "hull of the residual-weighted and the unweighted fit's"
    mark_determined(unc)


def _span(entry: dict, value: float) -> None:
    """Widen ``entry``'s ci95 to hold ``value`` with the entry's own log-width (in place)."""
    s = float(entry["std_log"])
    widen_entry(entry, value * float(np.exp(-1.96 * s)), value * float(np.exp(1.96 * s)))


def widen_entry(entry: dict, lo: float, hi: float) -> None:
    """Widen an interval entry's ``ci95`` to hold ``[lo, hi]``, its ``std_log`` (and ``rel_std``)
    at least the new half-width in log / 1.96 (in place; a positive quantity's entry)."""
    lo, hi = min(entry["ci95"][0], lo), max(entry["ci95"][1], hi)
    entry["ci95"] = [float(lo), float(hi)]
    if lo > 0:
        entry["std_log"] = max(float(entry["std_log"]), float(np.log(hi / lo)) / (2 * 1.96))
        entry["rel_std"] = float(np.expm1(entry["std_log"]))


def fit_noise_samples(objective, theta, noise, seed) -> np.ndarray | None:
    """:data:`FIT_SAMPLES` propagated noise residuals at ``theta`` for the fit check (None: none).

    A joint problem propagates each crossing's own noise (its ``noise_samples``).
    """
    if noise.samples <= 0:
        return None
    if hasattr(objective, "noise_samples"):
        return objective.noise_samples(theta, FIT_SAMPLES, seed)
    if not (hasattr(objective, "noise_residuals") and np.all(np.isfinite(noise.noise_rms))):
        return None
    draws = np.random.default_rng(seed).standard_normal((FIT_SAMPLES, *objective.measurement.acc.shape))
    return objective.noise_residuals(theta, draws * noise.noise_rms)
