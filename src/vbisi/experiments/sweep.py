"""The noise sweep: every estimator at increasing measurement noise (``vbisi validate --noise-sweep``).

The paper's case is simulated once; for each noise level and seed white noise is added to the
four accelerations (a fraction of each channel's RMS, or the paper's absolute level), a prior
is drawn at truth x U(0.8, 1.2) (so staying at the prior is not rewarded) and the start at
prior x U(0.8, 1.2); each estimator identifies the crossing. Reported per estimator and level:
the median over parameters of |identified/true - 1| (median over seeds), the first bridge
frequency's error, the road's RMS error relative to the road's RMS, and the 95 % intervals'
coverage where the estimator gives intervals.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from vbisi.experiments.validate import NOISE_FREE_KALMAN, PAPER_NOISE, paper_scenario, true_road_on_grid
from vbisi.inverse.identify import identify
from vbisi.inverse.objective import KalmanOptions, Measurement, Objective
from vbisi.model.bridge import natural_frequencies
from vbisi.model.params import Known, pack, unpack
from vbisi.model.simulation import add_noise

LEVELS: tuple[float | str, ...] = (0.0, 0.001, 0.01, 0.05, 0.2, "paper")
"""Noise levels: fractions of each channel's RMS, and the paper's absolute sqrt(R_ii)."""

PRIOR_HALF_WIDTH = 0.2
PRIOR_SIGMA = float(np.std(np.log(np.random.default_rng(0).uniform(0.8, 1.2, 200_000))))
"""Log-sd of a U(0.8, 1.2) prior error (0.117): the prior width that matches the sweep's priors."""


@dataclass(frozen=True)
class Estimator:
    """One way of identifying a crossing.

    Attributes
    ----------
    name : str
    input : {"direct", "kalman"}
    prior : bool
        MAP with a log-normal prior (else plain least squares).
    highpass_hz, lowpass_per_m : float or None
        Residual band.
    description : str
    """

    name: str
    input: str
    prior: bool
    highpass_hz: float | None
    lowpass_per_m: float | None
    description: str


ESTIMATORS = {
    "paper-direct": Estimator("paper-direct", "direct", False, 0.1, None,
                              "Eq. 46 as the paper states it (0.1 Hz high-pass), direct input, "
                              "least squares, no prior"),
    "paper-kalman": Estimator("paper-kalman", "kalman", False, 0.1, None,
                              "the same with the Kalman-filter input (Table 3 Q and R)"),
    "map-direct": Estimator("map-direct", "direct", True, 2.0, 3.0,
                            "vbisi's default: MAP with a log-normal prior, residual band "
                            "2 Hz..3 cycles/m, data weighted by the propagated noise's "
                            "effective degrees of freedom, direct input"),
    "map-kalman": Estimator("map-kalman", "kalman", True, 2.0, 3.0,
                            "the same MAP estimator with the Kalman-filter input"),
    "prior": Estimator("prior", "direct", True, 2.0, 3.0, "the prior itself (no data): the bar to beat"),
}  # fmt: skip


def _noise_std(level: float | str, channel_rms: np.ndarray) -> np.ndarray:
    if level == "paper":
        return np.asarray(PAPER_NOISE, dtype=float)
    return float(level) * channel_rms


def level_label(level: float | str) -> str:
    """``0.1 %``, ``paper`` ..."""
    return "paper (sqrt R)" if level == "paper" else f"{100 * float(level):g} %"


def run_one(
    crossing, estimator: Estimator, level, seed: int, *, max_evaluations: int = 4000
) -> dict[str, Any]:
    """Identify one noisy realisation of ``crossing`` with ``estimator``; a row of the sweep."""
    sc, res = crossing.scenario, crossing.result
    truth = pack(sc.vehicle, sc.beam)
    known = Known.from_truth(sc.vehicle, sc.beam)
    rng = np.random.default_rng([seed, 7919])
    std = _noise_std(level, res.zdd.std(axis=0))
    acc = add_noise(res.zdd, std, rng)
    prior = truth * rng.uniform(1 - PRIOR_HALF_WIDTH, 1 + PRIOR_HALF_WIDTH, truth.size)
    noisy = bool(np.any(std > 0))
    kalman = None
    if estimator.input == "kalman":
        kalman = dataclasses.replace(KalmanOptions() if noisy else NOISE_FREE_KALMAN, adaptive=False)
    objective = Objective(Measurement(res.t, res.x_axles, acc), known, input=estimator.input,
                          kalman=kalman, highpass_hz=estimator.highpass_hz,
                          lowpass_per_m=estimator.lowpass_per_m)  # fmt: skip
    f1_true = natural_frequencies(sc.beam, 1)[0]
    r_true = true_road_on_grid(objective, res.x_axles[:, 0], res.r[:, 0])
    row: dict[str, Any] = {"estimator": estimator.name, "level": level_label(level), "seed": seed}
    if estimator.name == "prior":
        theta, cover, road_err, nfev, wall = prior, np.nan, np.nan, 0, 0.0
        f1 = natural_frequencies(unpack(prior, known)[1], 1)[0]
    else:
        result = identify(objective, prior, rng=rng, max_evaluations=max_evaluations,
                          prior_sigma=PRIOR_SIGMA if estimator.prior else None,
                          noise_rms=std if noisy else None)  # fmt: skip
        theta, f1, nfev, wall = result.x, result.frequencies_hz[0], result.nfev, result.wall_s
        road_err = float(np.sqrt(np.mean((result.road.R1 - r_true) ** 2)) / np.sqrt(np.mean(r_true**2)))
        cover = np.nan
        if result.uncertainty is not None:
            inside = [
                result.uncertainty["parameters"][n]["ci95"][0]
                <= t
                <= result.uncertainty["parameters"][n]["ci95"][1]
                for n, t in zip(result.names, truth, strict=True)
            ]
            cover = float(np.mean(inside))
    ratio = theta / truth
    row.update({
        "median_abs_error": float(np.median(np.abs(ratio - 1))),
        "max_abs_error": float(np.max(np.abs(ratio - 1))),
        "f1_error": float(f1 / f1_true - 1),
        "road_rms_error": road_err,
        "coverage95": cover,
        "evaluations": nfev,
        "wall_s": wall,
    })  # fmt: skip
    row.update({f"ratio_{n}": float(r) for n, r in zip(objective.names, ratio, strict=True)})
    return row


def run_sweep(
    estimators: list[str],
    levels: tuple[float | str, ...] = LEVELS,
    seeds: int = 3,
    *,
    max_evaluations: int = 4000,
    callback: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Every estimator at every level and seed; returns the rows (see :func:`run_one`)."""
    crossing = _clean_crossing()
    rows = []
    for level in levels:
        for seed in range(seeds):
            for name in estimators:
                row = run_one(crossing, ESTIMATORS[name], level, seed, max_evaluations=max_evaluations)
                rows.append(row)
                if callback is not None:
                    callback(row)
    return rows


def _clean_crossing():
    from vbisi.app.workflows import simulate_scenario

    return simulate_scenario(paper_scenario(False))


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Median over seeds per estimator and level."""
    out = []
    keys = []
    for r in rows:
        k = (r["estimator"], r["level"])
        if k not in keys:
            keys.append(k)
    for est, level in keys:
        sel = [r for r in rows if r["estimator"] == est and r["level"] == level]
        entry = {"estimator": est, "level": level, "seeds": len(sel)}
        for key in (
            "median_abs_error",
            "max_abs_error",
            "road_rms_error",
            "coverage95",
            "evaluations",
            "wall_s",
        ):
            vals = np.array([r[key] for r in sel], dtype=float)
            entry[key] = float(np.nanmedian(vals)) if np.any(np.isfinite(vals)) else np.nan
        f1 = np.abs(np.array([r["f1_error"] for r in sel], dtype=float))
        entry["f1_abs_error_median"] = float(np.median(f1))
        entry["f1_abs_error_max"] = float(np.max(f1))
        out.append(entry)
    return out


def format_table(summary: list[dict[str, Any]]) -> str:
    """The summary as a fixed-width text table (also used for docs/identification.md)."""
    cols = ("estimator", "noise", "median abs err", "max abs err", "f1 abs err med", "f1 abs err max",
            "road RMS err", "95% coverage")  # fmt: skip
    head = "| " + " | ".join(cols) + " |"
    sep = "|" + "|".join("-" * (len(c) + 2) for c in cols) + "|"
    lines = [head, sep]
    for e in summary:
        cov = "" if not np.isfinite(e["coverage95"]) else f"{e['coverage95']:.2f}"
        road = "" if not np.isfinite(e["road_rms_error"]) else f"{100 * e['road_rms_error']:.2f} %"
        cells = (
            e["estimator"], e["level"], f"{e['median_abs_error']:.4f}", f"{e['max_abs_error']:.4f}",
            f"{100 * e['f1_abs_error_median']:.3f} %", f"{100 * e['f1_abs_error_max']:.3f} %", road, cov,
        )  # fmt: skip
        lines.append("| " + " | ".join(f"{c:>{len(h)}}" for c, h in zip(cells, cols, strict=True)) + " |")
    return "\n".join(lines)
