"""Measurement noise: its level, and how it propagates into the road residual R1 - R2.

The residual is linear in the measured accelerations for fixed parameters, so the part of it
caused by white acceleration noise ``n`` is exactly ``residual(theta)`` of an objective built
on ``n`` alone with gravity off (:func:`propagated_noise`). That part is far from white: it is
dominated by the double-integrated axle noise, whose spectrum falls like k^-4, so a sum of
squares of ~4,000 grid values carries only a few dozen effective degrees of freedom. Treating it
as white overweights the data by two to three orders of magnitude (docs/method.md, "What is known
about noise"); :class:`NoiseModel` carries the scale that makes ``J / s2`` behave like a
chi-square with ``n_eff`` degrees of freedom.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass, field

import numpy as np
import scipy.signal

from vbisi.base.blas import single_threaded
from vbisi.base.spectra import white_noise_rms
from vbisi.errors import InputError
from vbisi.model.params import CHANNELS

BAND_EDGE_DROP = 1e3
"""PSD drop (30 dB) across an edge that marks a channel as band-limited (resampled)."""

MIN_SENSOR_NOISE = 1e-4
"""m/s^2: the least equivalent white-noise level that counts as a sensor's floor when looking
for a band edge (MEMS accelerometers of drive-by campaigns have ~1e-3 - 1e-2). A lower floor
below an apparent edge is the rounding of a simulation, not a resampled sensor."""

MIN_NOISE_BAND_HZ = 60.0
"""Lowest band edge looked for: below it a vehicle's own response to a band-limited road (which
ends at the road's top wavenumber times the speed, ~30 Hz at 8 m/s) looks like an edge too."""

UNITS_HINT_RATIO = 1e4
"""Misfit ratio above which the fit check's line asks about units. Valid runs reach far more than
a few times the noise where the model is wrong (10x on the independent generator's exact
sessions, ~420x for a tyre-damped truck fitted without tyre damping), so a lower threshold asked
about units on valid runs; the slips it asked about are refused up front now (a run in g with
gravity, masses in tonnes, positions in mm: docs/interface.md, "Plausibility bounds"), and a run
divided by g without its offset gives ~1e6x on clean data (the paper's case: 1.4e6x)."""


def p_text(p: float) -> str:
    """A p-value as the lines print it: ``"p 2.4e-06"``, ``"p < 1e-300"`` where it underflowed."""
    return f"p {p:.2g}" if p > 0 else "p < 1e-300"


def band_edge(f: np.ndarray, P: np.ndarray, fs: float) -> float | None:
    """The frequency above which a channel's PSD falls by more than :data:`BAND_EDGE_DROP`.

    A channel recorded at a lower rate and resampled has no content above its own Nyquist
    frequency (or its anti-aliasing filter): its PSD drops there by orders of magnitude.
    Returns the highest candidate edge (a log grid from :data:`MIN_NOISE_BAND_HZ` to 0.95
    Nyquist) where the median PSD over [0.6, 0.9] x edge exceeds the median over everything
    above 1.05 x edge by the drop while the band below is a floor (its median over
    [0.3, 0.45] x edge within 3x of that over [0.6, 0.9] x edge; a vehicle response falling
    into a white floor is no edge); None when the channel has content up to the Nyquist
    frequency.
    """
    nyq = fs / 2
    best = None
    if 0.95 * nyq <= MIN_NOISE_BAND_HZ:
        return None
    for fe in np.geomspace(MIN_NOISE_BAND_HZ, 0.95 * nyq, 200):
        below = P[(f >= 0.6 * fe) & (f <= 0.9 * fe)]
        lower = P[(f >= 0.3 * fe) & (f <= 0.45 * fe)]
        above = P[(f >= 1.05 * fe) & (f <= 0.98 * nyq)]
        if below.size < 2 or above.size < 2 or lower.size < 1:
            continue
        level = np.median(below)
        if level > BAND_EDGE_DROP * max(np.median(above), 1e-300) and np.median(lower) < 3 * level:
            best = float(fe)
    return best


def estimate_noise_rms(acc: np.ndarray, dt: float, band_hz: tuple[float, float] | None = None) -> np.ndarray:
    """White-noise standard deviation of each channel from its high-frequency spectrum.

    A vehicle's response has almost no energy far above its axle-hop and the road's
    wavenumbers times speed, so the Welch PSD level there is the sensor noise floor; white
    noise of standard deviation sigma has a one-sided PSD of ``2 sigma^2 dt``.

    A channel resampled from a lower sensor rate (e.g. 200 Hz body sensors on a 1 kHz record)
    has no floor near the record's Nyquist frequency: its PSD falls off at the sensor's own
    band edge (:func:`band_edge`). The floor is then read at 30-60 % of that edge, and the value
    returned is the *equivalent* white noise at the record's rate, ``sqrt(PSD fs / 2)``: the same
    PSD in the band the objective uses (far below the edge), which is what the propagation of
    :func:`propagated_noise` needs. (For white noise sigma0 at a sensor rate fs0 that is
    ``sigma0 sqrt(fs / fs0)``.) A band edge below :data:`MIN_NOISE_BAND_HZ` stops with an
    :class:`~vbisi.errors.InputError`: the floor can not be told from the vehicle's response
    there, so the noise level must be given. An edge whose floor is below
    :data:`MIN_SENSOR_NOISE` is ignored (a simulation's rounding, no sensor).

    Parameters
    ----------
    acc : ndarray, shape (n_steps, n_channels)
        Accelerations, m/s^2.
    dt : float
        Sample interval, s.
    band_hz : (float, float), optional
        Frequency band of the estimate; default 30-90 % of the Nyquist frequency, or of the
        channel's band edge.

    Returns
    -------
    ndarray, shape (n_channels,)
        Equivalent white-noise standard deviation at the record's rate, m/s^2 (an upper bound
        where the band holds real signal).
    """
    acc = np.asarray(acc, dtype=float)
    fs = 1.0 / dt
    f, P = scipy.signal.welch(acc, fs=fs, nperseg=min(1024, acc.shape[0]), axis=0)
    if P.ndim == 1:
        P = P[:, None]
    out = np.empty(P.shape[1])
    for j in range(P.shape[1]):
        if band_hz is None:
            edge = band_edge(f, P[:, j], fs)
            if edge is not None:
                sel = (f >= 0.3 * edge) & (f <= 0.6 * edge)
                if white_noise_rms(P[sel, j], fs) < MIN_SENSOR_NOISE:
                    edge = None
            top = fs / 2 if edge is None else edge
            if top < MIN_NOISE_BAND_HZ:  # pragma: no cover - a record sampled below 120 Hz
                name = CHANNELS[j] if j < 4 else f"channel {j}"
                raise InputError(
                    f"{name} holds no content above {top:.3g} Hz (resampled from a lower rate?): its "
                    "noise floor can not be read from the record; give [method] noise_rms",
                    field="method.noise_rms",
                )
            # Below a band edge the interpolation that resampled the channel droops towards
            # the edge (a cubic spline by ~2 dB at 80 % of it): read the floor at 30-60 % there.
            lo, hi = (0.3 * top, 0.9 * top) if edge is None else (0.3 * top, 0.6 * top)
        else:
            lo, hi = band_hz
        if not 0 < lo < hi <= fs / 2:
            raise InputError(
                f"noise band must lie in (0, {fs / 2:g}] Hz, got {lo:g}-{hi:g}", field="noise_band"
            )
        sel = (f >= lo) & (f <= hi)
        if sel.sum() < 2:
            raise InputError("too few spectral lines in the noise band", field="noise_band")
        out[j] = white_noise_rms(P[sel, j], fs)
    return out


@dataclass(frozen=True)
class NoiseModel:
    """The propagated noise in the filtered residual.

    Attributes
    ----------
    noise_rms : ndarray, shape (4,)
        Acceleration noise standard deviations used, m/s^2.
    expected_J : float
        Expected sum of squares of the noise part of the residual, E[e'e] = tr(Sigma).
    n_eff : float
        Effective degrees of freedom, tr(Sigma)^2 / tr(Sigma^2) (from the averaged
        periodogram of the samples: a stationary approximation).
    samples : int
        Monte-Carlo samples used.
    spectrum : ndarray, shape (m // 2 + 1,), optional
        Averaged periodogram ``E|rfft(e)|^2`` of the noise part of the residual (for
        :func:`fit_check`).
    samples_E : ndarray, shape (samples, m), optional
        The propagated residuals themselves (kept on request, for :func:`whitening_filter`).
    """

    noise_rms: np.ndarray
    expected_J: float
    n_eff: float
    samples: int
    spectrum: np.ndarray | None = None
    samples_E: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def s2(self) -> float:
        """Variance scale: ``J / s2`` has expectation ``n_eff`` at the truth."""
        return self.expected_J / self.n_eff if self.n_eff > 0 else 0.0


@single_threaded
def propagated_noise(
    objective,
    theta: np.ndarray,
    noise_rms: np.ndarray,
    rng: np.random.Generator,
    samples: int = 16,
    keep_samples: bool = False,
) -> NoiseModel:
    """Monte-Carlo propagation of white acceleration noise into ``objective``'s residual.

    Parameters
    ----------
    objective : Objective
        The objective of the measured crossing.
    theta : ndarray
        Parameters at which to propagate (the prior, or the current estimate).
    noise_rms : ndarray, shape (4,)
        Acceleration noise standard deviations, m/s^2.
    rng : numpy.random.Generator
    samples : int
        Number of noise realisations.
    keep_samples : bool
        Keep the propagated residuals in the model (``samples_E``).
    """
    noise_rms = np.broadcast_to(np.asarray(noise_rms, dtype=float), (4,)).copy()
    if np.all(noise_rms == 0):
        return NoiseModel(noise_rms, 0.0, 0.0, 0)
    m = objective.measurement
    # One draw of all realisations: the same numbers as one draw per realisation.
    E = objective.noise_residuals(theta, rng.standard_normal((samples, *m.acc.shape)) * noise_rms)
    model = noise_model(E, noise_rms)
    return dataclasses.replace(model, samples_E=E) if keep_samples else model


def noise_model(E: np.ndarray, noise_rms: np.ndarray) -> NoiseModel:
    """The :class:`NoiseModel` of propagated noise residuals ``E`` (K, m) at levels ``noise_rms``."""
    E = np.asarray(E, dtype=float)
    expected = float(np.mean(np.sum(E**2, axis=1)))
    S = np.mean(np.abs(np.fft.rfft(E, axis=1)) ** 2, axis=0)
    n_eff = float(S.sum() ** 2 / np.sum(S**2)) if np.sum(S**2) > 0 else 0.0
    return NoiseModel(np.asarray(noise_rms, dtype=float), expected, n_eff, E.shape[0], S)


WHITEN_ORDER = 16
"""Order of the AR prewhitening filter (:func:`whitening_filter`)."""
WHITEN_FLOOR = 1e-6
"""Relative white floor added to the noise autocovariance before the AR fit: it bounds the
whitening's gain (about ``1 / sqrt(floor)``) where the band filter leaves almost no noise."""


def whitening_filter(
    E: np.ndarray, order: int = WHITEN_ORDER, floor: float = WHITEN_FLOOR, power: float = 1.0
) -> np.ndarray:
    """AR(p) coefficients that whiten the propagated noise residuals ``E`` (Yule-Walker).

    The noise part of the filtered residual is strongly coloured (double-integrated axle
    noise, ``~ k^-4``, inside the residual band): an unweighted sum of squares lets its few
    large low-wavenumber components dominate. ``y[t] = e[t] - sum_j a_j e[t - j]``
    (:func:`vbisi.inverse.signals.ar_whiten`) with ``a`` solving the Yule-Walker equations of the
    autocovariance of ``E`` (averaged over realisations and positions; lag 0 raised by
    ``floor``) is the one-step prediction error of an AR(p) model of that noise: nearly white,
    so that ``J = |y|^2`` is a generalised least squares and ``J / s2`` a chi-square with
    ``n_eff`` close to the number of whitened samples the band passes.

    Parameters
    ----------
    E : ndarray, shape (K, m)
        Propagated noise residuals (:meth:`vbisi.inverse.objective.Objective.noise_residuals`).
    order : int
        ``p`` (>= 1).
    floor : float
        Relative white floor (>= 0).
    power : float
        Fit the filter to the noise spectrum raised to ``power`` (1: full whitening, weights
        ``1 / S``; 0.5: weights ``1 / sqrt(S)``, half way to the unweighted sum of squares).

    Returns
    -------
    ndarray, shape (p,)
    """
    import scipy.linalg

    E = np.asarray(E, dtype=float)
    if E.ndim != 2 or E.shape[1] <= 2 * order or order < 1:
        raise InputError(f"needs noise samples of more than {2 * order} points to whiten", field="noise")
    m = E.shape[1]
    f = np.fft.rfft(E, n=2 * m, axis=1)
    S = np.mean(np.abs(f) ** 2, axis=0)
    if power != 1.0:
        S = S ** float(power)
    acov = np.fft.irfft(S)[: order + 1] / m
    if not acov[0] > 0:
        return np.zeros(order)
    acov[0] *= 1.0 + floor
    return np.asarray(scipy.linalg.solve_toeplitz(acov[:order], acov[1 : order + 1]), dtype=float)


def residual_whitening_filter(
    residual: np.ndarray, order: int = WHITEN_ORDER, floor: float = WHITEN_FLOOR
) -> np.ndarray:
    """AR(p) coefficients that whiten a residual itself (Yule-Walker on its own autocovariance).

    The feasible-GLS counterpart of :func:`whitening_filter`: fitted to the filtered residual
    at an (unweighted) optimum, i.e. to the noise *and* whatever the model does not explain
    (engine lines, position errors, a coarse mesh), so that a band where the residual is large
    is down-weighted rather than trusted at the noise's level (``[method] weighting =
    "residual"``). The same estimator as :func:`whitening_filter` on one realisation (the
    biased autocovariance, lag 0 raised by ``floor``).

    Parameters
    ----------
    residual : ndarray, shape (m,) or (K, m)
        Filtered residual(s) (rows averaged as realisations of one process).
    order, floor
        As :func:`whitening_filter`.

    Returns
    -------
    ndarray, shape (p,)
    """
    r = np.asarray(residual, dtype=float)
    r = r[None, :] if r.ndim == 1 else r
    if not np.all(np.isfinite(r)):
        raise InputError("the residual to whiten is not finite", field="noise")
    return whitening_filter(r, order, floor)


FIT_LEVEL = 0.01
"""Significance level of :func:`fit_check`'s chi-square tests (overall and per band, Bonferroni)."""


@dataclass(frozen=True)
class FitQuality:
    """Whether the residual at the optimum is what the propagated noise explains.

    Attributes
    ----------
    consistent : bool
        Neither the overall test nor any band's test rejects at :data:`FIT_LEVEL`.
    ratio : float
        Birge ratio: the misfit ``J`` over its expectation under the null (the projected noise
        samples' mean, :func:`fit_check`; about 1 when the noise explains the misfit).
    band : tuple of float
        Wavenumber band (cycles/m, one octave) whose misfit is the most significant: the least
        p-value of the bands' tests (the largest ratio among equal ones). Not the largest
        ratio: a band of two degrees of freedom reaches 2x by chance (p 0.14), so it would name
        a band the test did not reject and hide the one it did.
    band_ratio : float
        Residual energy over the noise's expectation in that band.
    band_p_value : float
        That band's upper-tail probability (compare with :data:`FIT_LEVEL` over the number of
        tests, the Bonferroni threshold).
    conflicts : tuple of dict
        A misfit's prior groups that the data disagree with
        (:func:`vbisi.inverse._intervals.prior_conflicts`): each group whose widths, taken
        :data:`~vbisi.inverse.prior.RELAX_FACTOR` times wider, made the refitted fit consistent
        and took at least half the rejecting test's excess: ``{"group", "factor", "band",
        "band_ratio", "band_p_value", "data_gain", "refit"}`` (the rejected band's ratio and
        p-value then; ``data_gain``: how much the data term falls, chi-square units; ``refit``:
        found by a refit, not by one linearised step).
        Empty: none does, or not looked at.
    dof : float
        ``nu``, the Satterthwaite degrees of freedom of the null distribution of ``J``.
    p_value : float
        Upper-tail probability of ``J`` under that scaled chi-square.
    bands : list of dict
        Every band: ``{"band": [lo, hi], "ratio": r, "dof": nu_b, "p_value": p}``.
    modes : tuple of dict
        Other optima as probable as the estimate's, within a few units of its MAP cost
        (:data:`vbisi.inverse.identify.MODE_COST`): ``{"start", "map_cost_above_best", "f1_hz"}``;
        the intervals have been joined over them (empty: one optimum).
    """

    consistent: bool
    ratio: float
    band: tuple[float, float]
    band_ratio: float
    dof: float
    p_value: float
    bands: list
    modes: tuple = ()
    band_p_value: float = float("nan")
    conflicts: tuple = ()

    @property
    def inflation(self) -> float:
        """Factor on the posterior covariance: the Birge ratio when the fit is rejected, else 1."""
        return 1.0 if self.consistent else max(1.0, self.ratio)

    def to_json(self):
        """``"consistent"``, or ``{status, ratio, band, ...}`` (docs/interface.md, result.json)."""
        if self.consistent:
            return {"status": "ambiguous", "modes": list(self.modes)} if self.modes else "consistent"
        doc = {
            "status": "misfit",
            "ratio": self.ratio,
            "band": list(self.band),
            "band_ratio": self.band_ratio,
            "band_p_value": self.band_p_value,
            "dof": self.dof,
            "p_value": self.p_value,
            "level": FIT_LEVEL,
            "intervals_widened_by": float(np.sqrt(self.inflation)),
        }
        if self.modes:
            doc["modes"] = list(self.modes)
        if self.conflicts:
            doc["prior_conflict"] = list(self.conflicts)
        return doc

    def summary(self) -> str:
        """One line for the CLI and the report."""
        if self.consistent:
            line = "fit consistent with the noise"
        else:
            line = (
                f"misfit {self.ratio:.3g}x the noise (worst {self.band[0]:.3g}-{self.band[1]:.3g} cycles/m,"
                f" {self.band_ratio:.3g}x, {p_text(self.band_p_value)}): intervals widened by"
                f" {np.sqrt(self.inflation):.3g}"
            )
            if self.ratio > UNITS_HINT_RATIO:
                # Field-like data reach a few times the noise; far more is often a units slip.
                line += " (if unexpected: accelerations in m/s^2, not g? positions in m? [known] M in kg?)"
            if self.conflicts:
                c = self.conflicts[0]
                names = " or ".join(f"'{x['group']}'" for x in self.conflicts)
                line += (
                    f"; the prior disagrees with the data: with [method] prior_sigma {names}"
                    f" {c['factor']:g}x wider the fit would be consistent"
                    f" ({c['band'][0]:.3g}-{c['band'][1]:.3g} cycles/m {c['band_ratio']:.3g}x)"
                )
        if self.modes:
            other = ", ".join(
                f"{m['f1_hz']:.4g} Hz (MAP cost +{m['map_cost_above_best']:.2g})" for m in self.modes
            )
            line += f"; AMBIGUOUS: another optimum at f1 {other}, the intervals span both"
        return line


def _scaled_chi2(samples: np.ndarray, weights: np.ndarray | None = None) -> tuple[float, float]:
    """Mean and Satterthwaite degrees of freedom of ``|p|^2`` from Gaussian samples of ``p``.

    ``|p|^2`` for ``p ~ N(0, C)`` is ``sum lambda_i chi2_1`` (``lambda`` the eigenvalues of
    ``C``): mean ``tr C``, variance ``2 tr C^2``. Both are read from the ``K`` samples' Gram
    matrix ``G = P P' / K`` (the nonzero spectrum of the sample covariance), with the Wishart
    bias of ``tr G^2`` removed (``E tr G^2 = (1 + 1/K) tr C^2 + (tr C)^2 / K``). Returns
    ``(tr C, nu)`` with ``nu = (tr C)^2 / tr C^2``: ``|p|^2 ~ (tr C / nu) chi2(nu)``.

    ``samples`` are rows in the time domain, or (with ``weights``) complex rfft rows whose
    squared moduli are summed with those weights.
    """
    k = samples.shape[0]
    if weights is None:
        g = samples @ samples.T / k
    else:
        g = np.real((samples * weights) @ np.conj(samples).T) / k
    t1 = float(np.trace(g))
    a = float(np.sum(g * g))
    t2, _ = np.linalg.solve(np.array([[1 + 1 / k, 1 / k], [2 / k, 1.0]]), [a, t1**2])
    t2 = max(float(t2), a / (4 * k), 1e-300)  # a noisy estimate never goes to nu -> inf
    return t1, max(t1**2 / t2, 1.0) if t1 > 0 else 1.0


def projected_noise(jac, data_info, E, s2, prior_info, seed) -> np.ndarray:
    """:func:`fit_check`'s null samples of the residual at a MAP optimum.

    ``P = E - (J A^-1 J' E') / s2 - J A^-1 Lambda^(1/2) z`` with ``A = J'J / s2 + Lambda``: the
    fit absorbs the part of the noise samples ``E`` (rows) its Jacobian can follow, and the prior
    pulls by its own error, ``Lambda (theta_0 - prior) ~ N(0, Lambda)``, drawn as ``V sqrt(w) z``
    (``Lambda = V w V'``, ``z`` from ``numpy.random.default_rng(seed)``). ``jac`` is the
    Jacobian as an array, or given by products (``jac.matvec``, ``jac.rmatvec``: a joint fit's
    blocks, :mod:`vbisi.inverse._intervals`), with ``data_info = J'J`` either way; the two give
    the same samples.
    """
    E = np.asarray(E, dtype=float)
    if isinstance(jac, np.ndarray):
        matvec, rmatvec = jac.__matmul__, jac.T.__matmul__
    else:
        matvec, rmatvec = jac.matvec, jac.rmatvec
    p = data_info.shape[0]
    lam = np.zeros((p, p)) if prior_info is None else np.asarray(prior_info, dtype=float)
    lam = np.diag(lam) if lam.ndim == 1 else lam
    Ainv = np.linalg.pinv(data_info / s2 + lam, rcond=1e-12, hermitian=True)
    P = E - matvec(Ainv @ rmatvec(E.T)).T / s2
    if prior_info is not None:
        rng = np.random.default_rng(seed)
        w, V = np.linalg.eigh(lam)
        z = rng.standard_normal((p, E.shape[0]))
        P = P - matvec(Ainv @ ((V * np.sqrt(np.clip(w, 0, None))) @ z)).T
    return P


def fit_check(
    residual: np.ndarray,
    noise_samples: np.ndarray,
    step: float,
    jac: np.ndarray | None = None,
    s2: float = 1.0,
    prior_info: np.ndarray | None = None,
    level: float = FIT_LEVEL,
    rng: np.random.Generator | int | None = 0,
) -> FitQuality:
    """Tests of the residual at the optimum against the exact null distribution of the fit.

    Under the null (model right, noise as propagated) the residual at a (linearised) MAP
    optimum is ``(I - H) e - J A^-1 Lambda (theta_0 - prior)`` with ``A = J'J / s2 + Lambda``
    and the hat matrix ``H = J A^-1 J' / s2``: the fit absorbs the part of the noise its
    Jacobian can follow, and the prior pulls by its own error. Each noise sample ``E_k``
    (:meth:`vbisi.inverse.objective.Objective.noise_residuals` at the optimum) is projected so, with a
    prior error drawn from the prior (``N(0, Lambda^-1)``); the statistic ``J = |r|^2`` is
    compared with the projected samples' ``|p|^2``, a scaled chi-square with its mean and
    Satterthwaite degrees of freedom (:func:`_scaled_chi2`), overall and in each octave band of
    wavenumber, each at ``level`` divided by the number of tests (Bonferroni).

    Parameters
    ----------
    residual : ndarray, shape (m,)
        The filtered residual at the estimate, m.
    noise_samples : ndarray, shape (K, m)
        Propagated noise residuals at the estimate (K >= 8), m.
    step : float
        Grid step of the residual, m.
    jac : ndarray, shape (m, p), optional
        The residual's Jacobian at the estimate (in the parameters of ``prior_info``); None:
        nothing fitted (the samples are the null as they are).
    s2 : float
        Data weight ``1 / s2`` of the MAP objective (any positive scale without a prior).
    prior_info : ndarray, shape (p,) or (p, p), optional
        The prior's information ``Lambda`` (``1 / prior_sigma^2``); None: no prior.
    level : float
        Significance level.
    rng : numpy.random.Generator or int, optional
        For the prior-error draws.

    Returns
    -------
    FitQuality
    """
    import scipy.stats

    r = np.asarray(residual, dtype=float)
    E = np.asarray(noise_samples, dtype=float)
    if E.ndim != 2 or E.shape[1] != r.size or E.shape[0] < 8:
        raise InputError("the noise samples do not match this residual (K >= 8 rows)", field="noise")
    if jac is not None:
        jac = np.asarray(jac, dtype=float)
        P = projected_noise(jac, jac.T @ jac, E, s2, prior_info, rng)
    else:
        P = E
    m = r.size
    R = np.fft.rfft(r)
    Q = np.fft.rfft(P, axis=1)
    wts = np.full(R.size, 2.0 / m)
    wts[0] = 1.0 / m
    if m % 2 == 0:
        wts[-1] = 1.0 / m
    J = float(r @ r)
    t1, nu = _scaled_chi2(P)
    p_all = float(scipy.stats.chi2.sf(J / t1 * nu, nu)) if t1 > 0 else 0.0
    S = np.mean(np.abs(Q) ** 2, axis=0) * wts
    k = np.fft.rfftfreq(m, step)
    live = S > 1e-6 * S.max()
    hi = float(k[live].max()) if live.any() else float(k[-1])
    lo_live = float(k[live & (k > 0)].min()) if (live & (k > 0)).any() else float(k[1])
    edges = [hi]
    while edges[-1] / 2 > lo_live:
        edges.append(edges[-1] / 2)
    edges.append(0.0)
    edges = edges[::-1]
    bands = []
    for a, b in itertools.pairwise(edges):
        sel = (k > a) & (k <= b) & live
        if sel.sum() < 1:
            continue
        tb, nu_b = _scaled_chi2(Q[:, sel], wts[sel])
        rb = float(np.sum(np.abs(R[sel]) ** 2 * wts[sel]))
        ratio = rb / tb
        bands.append({"band": [a, b], "ratio": ratio, "dof": nu_b,
                      "p_value": float(scipy.stats.chi2.sf(ratio * nu_b, nu_b))})  # fmt: skip
    n_tests = 1 + len(bands)
    rejected = p_all < level / n_tests or any(bd["p_value"] < level / n_tests for bd in bands)
    # the band the tests reject first (a large ratio on few degrees of freedom is chance)
    worst = (
        min(bands, key=lambda bd: (bd["p_value"], -bd["ratio"]))
        if bands
        else {"band": [0.0, hi], "ratio": J / t1, "p_value": p_all}
    )
    return FitQuality(
        consistent=not rejected,
        ratio=float(J / t1),
        band=(float(worst["band"][0]), float(worst["band"][1])),
        band_ratio=float(worst["ratio"]),
        dof=float(nu),
        p_value=p_all,
        bands=bands,
        band_p_value=float(worst["p_value"]),
    )
