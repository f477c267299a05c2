"""The profile check of f1's interval (:mod:`vbisi.inverse.profile`).

Two closed-form cases on a residual that depends on theta only through the bridge's f1 (so the
profile of the MAP cost in f1 is the residual's square itself, computable exactly): one
non-linear in log f1, whose Laplace interval is too narrow on one side (the check must find
the exact end there, and leave the other alone), and one linear in log f1, whose Laplace
interval is exact (the check must change nothing). Then the independent generator's session of
the brief (VBI-2D's undamped truck, the 30 m bridge, noise; a wrong f1 called determined whose
interval missed the truth before the check).
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import pytest

from vbisi.inverse._intervals import laplace_uncertainty
from vbisi.inverse.identifiability import log_modal
from vbisi.inverse.noise import NoiseModel
from vbisi.inverse.profile import PROFILE_LEVEL, PROFILE_TOL, profile_f1
from vbisi.model.params import PAPER_BEAM, PAPER_VEHICLE, Known, pack

KNOWN = Known.from_truth(PAPER_VEHICLE, PAPER_BEAM)
THETA = pack(PAPER_VEHICLE, PAPER_BEAM)
LF0 = log_modal(THETA, KNOWN)[0]
SIGMA = 0.01
"""The residual's noise standard deviation (s2 = SIGMA^2)."""


class F1Residual:
    """A one-row residual ``A (exp(k u) - 1)`` (``k = 0``: ``A u``) of ``u = log f1(theta) - log f1*``.

    The MAP cost without a prior is ``r^2 / s2``: its profile in f1 is that function of u alone,
    minimal (zero) at ``u = 0``, where the estimate is.
    """

    def __init__(self, a: float, k: float):
        self.a, self.k = a, k
        self.known = KNOWN
        self.names = [f"p{i}" for i in range(THETA.size)]
        self.grid = np.arange(1.0)
        self.input = "direct"

    def residual(self, theta):
        u = log_modal(np.asarray(theta, dtype=float), KNOWN)[0] - LF0
        return np.array([self.a * np.expm1(self.k * u) if self.k else self.a * u])

    def __call__(self, theta) -> float:
        r = self.residual(theta)
        return float(r @ r)


def _intervals(objective):
    noise = NoiseModel(np.zeros(4), SIGMA**2, 1.0, 0)
    unc, _ = laplace_uncertainty(objective, THETA, THETA, None, noise)
    return unc


def test_a_valley_steeper_on_one_side_gets_its_exact_end():
    # c(u) = (A (e^(k u) - 1) / sigma)^2; the Laplace (Gauss-Newton, here exact at the optimum)
    # 95 % half-width in u is 1.96 sigma / (A k). With 1.96 sigma / A = 0.8 and k = 3 the exact
    # ends, where c = PROFILE_LEVEL, are log(1 -+ 0.8') / k (0.8' = sqrt(PROFILE_LEVEL) sigma / A):
    # the lower one farther than Laplace's (its rise there is below the level), the upper nearer.
    k = 3.0
    a = 1.96 * SIGMA / 0.8
    objective = F1Residual(a, k)
    unc = _intervals(objective)
    lo0, hi0 = unc["f1_hz"]["ci95"]
    assert np.log(lo0) - LF0 == pytest.approx(-0.8 / k, rel=1e-3)  # the Laplace width as derived
    upper_before = copy.deepcopy(unc["f1_hz"]["ci95"][1])
    profile_f1(unc, objective, THETA, THETA, None, SIGMA**2)
    q = np.sqrt(PROFILE_LEVEL) * SIGMA / a
    lo_exact = np.exp(LF0 + np.log1p(-q) / k)
    info = unc["profile"]
    assert info["widened"] and info["ends"]["lower"]["moved"] and not info["ends"]["upper"]["moved"]
    assert info["ends"]["lower"]["laplace_rise"] == pytest.approx((a * np.expm1(-0.8) / SIGMA) ** 2, rel=1e-2)
    lo = unc["f1_hz"]["ci95"][0]
    # within the check's accuracy: a rise within PROFILE_TOL of the level
    rise = (a * np.expm1(k * (np.log(lo) - LF0)) / SIGMA) ** 2
    assert abs(rise - PROFILE_LEVEL) <= PROFILE_TOL
    assert np.log(lo / lo_exact) == pytest.approx(0.0, abs=0.02 * abs(np.log(lo_exact) - LF0))
    assert unc["f1_hz"]["ci95"][1] == upper_before  # the upper end: its rise is above the level
    assert unc["f1_hz"]["std_log"] == pytest.approx(np.log(upper_before / lo) / (2 * 1.96))
    # the estimate's own value and the interval it widened from are inside the new one
    assert lo < lo0 < unc["f1_hz"]["value"] < hi0


def test_a_quadratic_valley_changes_nothing():
    # Linear in log f1: the MAP cost is exactly quadratic in u and the Laplace ends rise by the
    # level; nothing but the record changes, bit for bit.
    objective = F1Residual(1.96 * SIGMA / 0.1, 0.0)
    unc = _intervals(objective)
    before = copy.deepcopy(unc)
    profile_f1(unc, objective, THETA, THETA, None, SIGMA**2)
    info = unc.pop("profile")
    assert not info["widened"]
    for end in info["ends"].values():
        assert end["laplace_rise"] == pytest.approx(PROFILE_LEVEL, abs=PROFILE_TOL)
    assert unc == before


def _vbi2d0_case(folder: Path):
    """``benchmarks/bench_tyre.py --vehicles vbi2d0 --bridges L30-3.05Hz --sets noise``'s
    session k = 1 (seed 1010): VBI-2D's shipped truck without tyre damping, the independent
    generator's crossing, white noise 0.02 / 0.05 m/s^2; its prior truth x U(0.8, 1.2) (seed
    1017 + 900000, the 19 unknowns' draws of the 21)."""
    from _tyre_cases import VBI2D
    from vbisi.experiments.robustness import BRIDGES, LEAD, NOISE, SPEED
    from vbisi.io.config import parse_identification
    from vbisi.io.files import write_csv
    from vbisi.model.params import parameter_names
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import exact_run

    vehicle = dataclasses.replace(VBI2D, cu1=0.0, cu2=0.0)
    beam, seed = BRIDGES["L30-3.05Hz"], 1010
    road = iso8608_profile("A", -60.0, beam.length + vehicle.wheelbase + 60.0, np.random.default_rng(seed))
    res = simulate_crossing(vehicle, beam, road, SPEED, x_start=-40.0, x_after=LEAD + 15.0)
    run = folder / "run.csv"
    rng = np.random.default_rng(seed + 500_000)
    write_csv(run, exact_run(res, beam.length, lead=LEAD, noise_rms=NOISE, rng=rng))
    truth = pack(vehicle, beam, tyre_damping=True)
    prior = truth * np.random.default_rng(seed + 7 + 900_000).uniform(0.8, 1.2, truth.size)
    p = dict(zip(parameter_names(beam.n_elements, tyre_damping=True), prior.tolist(), strict=True))
    factor = vehicle.pitch_inertia / (vehicle.ms * vehicle.d1 * vehicle.d2)
    lines = ["[known]", f"M = {vehicle.total_mass!r}", f"D = {vehicle.wheelbase!r}",
             f"length = {beam.length!r}", f"elements = {beam.n_elements}", f"inertia_factor = {factor!r}",
             "[prior]"]  # fmt: skip
    lines += [f"{k} = {v!r}" for k, v in p.items() if not k.startswith(("EI_", "cu"))]
    lines.append("EI = [" + ", ".join(repr(p[f"EI_{j + 1}"]) for j in range(beam.n_elements)) + "]")
    config = parse_identification(tomllib.loads("\n".join(lines)), "<test_profile>")
    return run, config, float(res.truth["bridge_frequencies_hz"][0])


@pytest.mark.slow
def test_the_vbi2d0_session_is_covered_or_not_determined(tmp_path):
    # Before the check: f1 +11.7 % "determined" (Laplace log-sd 3.5 %), its interval missing the
    # truth; the MAP cost rose by less than 1.4 at the Laplace ends (bench_tyre, seed 1).
    from vbisi.app.workflows import identify_runs, read_measurement

    run, config, f1_true = _vbi2d0_case(tmp_path)
    result = identify_runs(read_measurement(run), config)
    f1 = result.uncertainty["f1_hz"]
    assert abs(f1["value"] / f1_true - 1) > 0.05  # still the wrong optimum: the case of the check
    info = result.uncertainty["profile"]
    assert info["widened"]
    assert min(e["laplace_rise"] for e in info["ends"].values()) < PROFILE_LEVEL - PROFILE_TOL
    lo, hi = f1["ci95"]
    assert (lo <= f1_true <= hi) or not f1["determined"]
