"""``vbisi validate``: the paper's numerical validation (Sec. 5, Table 4) end to end.

Four cases, Kalman filter yes/no x noise yes/no, at the paper's settings (Table 2 parameters,
8.1 m/s, ~5 s, 1 kHz). The prior is the truth and every start is drawn in truth x U(0.8, 1.2),
as in the paper. Noise is white on each acceleration channel with the standard deviation
sqrt(R_ii) of Table 3's acceleration entries (the paper set its noise from a stationary
vehicle's sensors, which is what R's acceleration entries describe): 0.0671, 0.0721, 0.0578,
0.0578 m/s^2 for acc_s1, acc_s2, acc_u1, acc_u2. For the noise-free Kalman case the first eight
diagonal entries of Q and R are 1e-9, as in the paper.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from vbisi.inverse.objective import KALMAN_Q, KALMAN_R, KalmanOptions, Objective
from vbisi.io.config import Scenario
from vbisi.io.presets import preset_scenario
from vbisi.model.params import Known, pack, parameter_names
from vbisi.model.road import remove_trend

PAPER_NOISE = tuple(float(np.sqrt(v)) for v in KALMAN_R[:4])
"""Per-channel acceleration noise (m/s^2): sqrt of Table 3's R_11..R_44."""

NOISE_FREE_KALMAN = KalmanOptions(q=(1e-9,) * 8 + KALMAN_Q[8:], r=(1e-9,) * 8)
"""Paper Sec. 5.2: Q and R elements 1-8 at 1e-9 without noise."""

# Paper Table 4 (identified / true), columns d1, cs1, cs2, ks1, ks2, mu1, mu2, ku1, ku2, rhoA,
# alpha, beta, EI1, EI4, EI7.
PAPER_TABLE4_COLUMNS = ("d1", "cs1", "cs2", "ks1", "ks2", "mu1", "mu2", "ku1", "ku2", "rhoA",
                        "alpha", "beta", "EI_1", "EI_4", "EI_7")  # fmt: skip
PAPER_TABLE4 = {
    (False, False): (1.00, 1.01, 1.01, 1.05, 1.04, 1.02, 1.02, 1.01, 1.02, 1.00, 0.99, 1.06,
                     1.00, 0.94, 0.96),
    (False, True): (0.00, 0.20, 0.13, 0.07, 3.02, 2.32, 0.37, 2.69, 1.19, 0.33, 1.73, 2.01,
                    0.62, 0.36, 0.02),
    (True, False): (0.96, 1.22, 1.05, 0.93, 0.94, 0.92, 1.02, 1.05, 1.07, 1.09, 1.06, 0.94,
                    1.05, 0.89, 0.94),
    (True, True): (1.13, 1.82, 2.11, 0.70, 1.41, 1.05, 0.93, 0.68, 0.85, 1.60, 1.86, 0.84,
                   1.07, 1.08, 0.38),
}  # fmt: skip
CASES = ((False, False), (False, True), (True, False), (True, True))


def paper_scenario(noise: bool, noise_seed: int = 0) -> Scenario:
    """The paper's numerical case, with or without Table 3's sensor noise."""
    sc = preset_scenario("paper")
    run = dataclasses.replace(
        sc.run,
        noise_rms=PAPER_NOISE if noise else (0.0,) * 4,
        noise_seed=noise_seed,
        coupling_tol=1e-10,
    )
    return dataclasses.replace(sc, run=run)


@dataclass(frozen=True)
class CaseResult:
    """One validation case: identified / true ratios and the road error."""

    kalman: bool
    noise: bool
    seed: int
    ratios: np.ndarray
    f1_ratio: float
    road_error: float
    fun: float
    nfev: int
    wall_s: float
    result: Any
    true_road: np.ndarray


def true_road_on_grid(objective: Objective, x1: np.ndarray, r1: np.ndarray) -> np.ndarray:
    """The true road under the front axle on the objective's grid, trend removed alike."""
    from vbisi.inverse.signals import interpolation_matrix

    r = interpolation_matrix(x1, objective.grid) @ r1
    return remove_trend(r, objective.road_trend_basis(0))


def run_case(
    kalman: bool,
    noise: bool,
    seed: int = 0,
    *,
    optimizer: str = "least-squares",
    max_evaluations: int = 20000,
    crossing=None,
    callback=None,
) -> CaseResult:
    """Simulate (unless given) and identify one Table 4 case."""
    from vbisi.app.workflows import simulate_scenario
    from vbisi.inverse.identify import identify
    from vbisi.inverse.objective import Measurement
    from vbisi.model.bridge import natural_frequencies

    if crossing is None:
        crossing = simulate_scenario(paper_scenario(noise, noise_seed=seed))
    sc = crossing.scenario
    res = crossing.result
    meas = Measurement(res.t, res.x_axles, crossing.acc)
    known = Known.from_truth(sc.vehicle, sc.beam)
    truth = pack(sc.vehicle, sc.beam)
    options = None
    if kalman:
        options = KalmanOptions() if noise else NOISE_FREE_KALMAN
    # The paper's estimator: its 0.1 Hz high-pass, no low-pass, no prior.
    objective = Objective(meas, known, input="kalman" if kalman else "direct", kalman=options,
                          highpass_hz=0.1, lowpass_per_m=None)  # fmt: skip
    result = identify(objective, truth, optimizer=optimizer, rng=np.random.default_rng(seed),
                      max_evaluations=max_evaluations, callback=callback, prior_sigma=None)  # fmt: skip
    r_true = true_road_on_grid(objective, res.x_axles[:, 0], res.r[:, 0])
    road_error = float(np.sqrt(np.mean((result.road.R1 - r_true) ** 2)) / np.sqrt(np.mean(r_true**2)))
    f1 = natural_frequencies(sc.beam, 1)[0]
    return CaseResult(kalman, noise, seed, result.x / truth, float(result.frequencies_hz[0] / f1),
                      road_error, result.fun, result.nfev, result.wall_s, result, r_true)  # fmt: skip


def table_rows(cases: list[CaseResult], n_elements: int = 7) -> list[dict[str, Any]]:
    """Rows of table4.csv: each vbisi case (and seed), then the paper's own row for that case."""
    names = parameter_names(n_elements)
    rows = []
    for kf, noise in CASES:
        mine = [c for c in cases if c.kalman == kf and c.noise == noise]

        for c in mine:
            r = _row(kf, noise, "vbisi", c.seed)
            r.update(dict(zip(names, c.ratios.tolist(), strict=True)))
            r.update({"f1": c.f1_ratio, "road_rms_error": c.road_error, "objective": c.fun,
                      "evaluations": c.nfev, "wall_s": c.wall_s})  # fmt: skip
            rows.append(r)
        if len(mine) > 1:
            r = _row(kf, noise, "vbisi-median", -1)
            med = np.median([c.ratios for c in mine], axis=0)
            r.update(dict(zip(names, med.tolist(), strict=True)))
            r.update({"f1": float(np.median([c.f1_ratio for c in mine])),
                      "road_rms_error": float(np.median([c.road_error for c in mine])),
                      "objective": float(np.median([c.fun for c in mine])),
                      "evaluations": int(np.median([c.nfev for c in mine])),
                      "wall_s": float(np.median([c.wall_s for c in mine]))})  # fmt: skip
            rows.append(r)
        if mine:
            r = _row(kf, noise, "paper", -1)
            r.update({n: np.nan for n in names})
            r.update(dict(zip(PAPER_TABLE4_COLUMNS, PAPER_TABLE4[(kf, noise)], strict=True)))
            r.update({"f1": np.nan, "road_rms_error": np.nan, "objective": np.nan,
                      "evaluations": 1000, "wall_s": np.nan})  # fmt: skip
            rows.append(r)
    return rows


def _row(kf: bool, noise: bool, source: str, seed: int) -> dict[str, Any]:
    return {
        "case": case_name(kf, noise),
        "kalman": int(kf),
        "noise": int(noise),
        "source": source,
        "seed": seed,
    }


def case_name(kf: bool, noise: bool) -> str:
    """``direct-noise-free``, ``kalman-noise`` ..."""
    return f"{'kalman' if kf else 'direct'}-{'noise' if noise else 'noise-free'}"
