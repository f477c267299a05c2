"""A joint fit's intervals with the nuisances' columns by blocks: the dense Laplace step's numbers.

From :data:`vbisi.inverse.joint.STRUCTURED_RUNS` crossings the intervals of a joint fit take the
free offsets' columns by blocks (:meth:`vbisi.inverse.joint.JointProblem.column_blocks`, each
crossing's own rows and the shared-road block by runs) instead of one dense column of the whole
stacked residual per offset (:meth:`~vbisi.inverse.joint.JointProblem.columns`): the same
``J'J``, and the fit check's projection of its noise samples from products with ``J`` and ``J'``
(:func:`vbisi.inverse.noise.projected_noise`). The peer is the dense path itself, at the
same point of a simulated four-crossing campaign over one road with GPS-biased positions.
"""

from __future__ import annotations

import numpy as np
import pytest

from _paper_campaign import simulated_runs
from vbisi.inverse._intervals import laplace_uncertainty
from vbisi.inverse.joint import JointObjective, JointProblem, RunNuisance, noise_weighted, scaled
from vbisi.inverse.noise import NoiseModel, fit_check, projected_noise
from vbisi.inverse.nuisance import Nuisance
from vbisi.inverse.options import IdentifyOptions

BIASES = (0.35, -0.28, 0.5, -0.41)
"""m added to the true positions of each crossing (its GPS bias)."""
SPEEDS = (8.1, 10.0, 9.0, 7.4)


NUISANCES = {
    "offsets": Nuisance(offset="free", offset_sigma=0.5),
    # a speed scale and (with the shared road) a drift per crossing: their road columns too
    "scales": Nuisance(offset="free", offset_sigma=0.5, speed_scale="free", speed_scale_sigma=2e-3),
}


@pytest.fixture(scope="module", params=list(NUISANCES))
def setting(request):
    objs, truth, _ = simulated_runs(BIASES, SPEEDS)
    joint = JointObjective(objs, road="shared")
    runs = [scaled(RunNuisance(o, NUISANCES[request.param])) for o in joint.objectives]  # as register_runs
    joint, s2, info = noise_weighted(joint, truth, np.full(4, 0.002), np.random.default_rng(0), 16)
    n_eff = float(sum(r["n_eff"] for r in info))
    model = NoiseModel(np.full(4, np.nan), s2 * n_eff, n_eff, 16)
    problem = JointProblem(joint, runs)
    # Near the truth, the offsets near the biases' opposites (not at them: every column moves).
    u = []  # each run's free nuisances in turn: its offset, then its scale and drift off neutral
    for i, (r, d) in enumerate(zip(problem.runs, [0.01, -0.02, 0.015, 0.0], strict=True)):
        for k in r.free:
            u.append(-BIASES[i] + d if r.names[k] == "offset_m" else (i - 1.5) * 1e-3)
    x = np.concatenate([truth * 1.01, np.exp(u)])
    theta, values = problem.split(x)
    return problem, theta, values, truth, model, IdentifyOptions().log_prior(joint.names)


def test_the_blocks_are_the_dense_columns(setting):
    problem, theta, values, *_ = setting
    dense = problem.columns(theta, values)
    entries, blocks = problem.column_blocks(theta, values)
    n = theta.size
    assert [e[0] for e in entries] == [c[0] for c in dense]
    assert {f"offset_m[{i}]" for i in range(4)} <= {e[0] for e in entries}
    assert [e[1] for e in entries] == [c[1] for c in dense]
    assert all(e[2] is None for e in entries)
    D = blocks.dense()
    assert D.shape == (problem.size, n + len(entries))
    assert not np.any(D[:, :n])  # theta's columns are not the blocks'
    C = np.column_stack([c[2] for c in dense])
    np.testing.assert_allclose(D[:, n:], C, rtol=0, atol=1e-12 * np.abs(C).max())
    # The road block's rows of an offset's column hold every crossing's (the mean couples them).
    road = slice(problem.size - problem.joint._road.size, problem.size)
    assert np.count_nonzero(np.abs(C[road, 0]).reshape(4, -1).max(axis=1)) == 4


def test_the_intervals_by_blocks_are_the_dense_ones(setting):
    problem, theta, values, truth, model, log_prior = setting
    joint_d = problem.at(values)
    a, fa = laplace_uncertainty(
        joint_d, theta, truth, log_prior, model, None, 7, problem.columns(theta, values)
    )
    b, fb = laplace_uncertainty(
        joint_d, theta, truth, log_prior, model, None, 7, *problem.column_blocks(theta, values)
    )
    ca, cb = np.array(a["covariance_log"]), np.array(b["covariance_log"])
    assert np.abs(ca).max() > 0
    # (1e-8: with free scales the two algebras round apart at a few 1e-9 of the largest entry)
    np.testing.assert_allclose(cb, ca, rtol=0, atol=1e-8 * np.abs(ca).max())
    assert b["p_eff"] == pytest.approx(a["p_eff"], rel=1e-6)  # (the scales' tiny sds: rounding)
    for k in (f"offset_m[{i}]" for i in range(4)):
        assert b["nuisance"][k]["std"] == pytest.approx(a["nuisance"][k]["std"], rel=1e-6)
        for other, r in a["nuisance"][k]["correlation"].items():
            assert b["nuisance"][k]["correlation"][other] == pytest.approx(r, rel=1e-7, abs=1e-10)
    # The fit check: the same statistic against the same projected null (the prior draws too).
    assert fa is not None and fb is not None
    # (to 1e-6: with free scales, whose sds are tiny, the two algebras round apart at ~1e-8)
    assert fb.ratio == pytest.approx(fa.ratio, rel=1e-6)
    assert fb.p_value == pytest.approx(fa.p_value, rel=1e-7, abs=1e-12)
    assert fb.inflation == pytest.approx(fa.inflation, rel=1e-6)
    assert len(fb.bands) == len(fa.bands) > 1
    np.testing.assert_allclose([bd["band"] for bd in fb.bands], [bd["band"] for bd in fa.bands], rtol=1e-12)
    np.testing.assert_allclose([bd["ratio"] for bd in fb.bands], [bd["ratio"] for bd in fa.bands], rtol=1e-6)


def test_projected_noise_is_fit_checks_projection():
    # A small dense problem: fit_check's own projection (its jac, prior and draws) against
    # projected_noise's products with the same matrix, on the same noise samples.
    rng = np.random.default_rng(3)
    m, p = 512, 5
    J = rng.standard_normal((m, p)) * np.linspace(0.1, 3.0, p)
    E = rng.standard_normal((16, m))
    r = rng.standard_normal(m) * 1.3
    lam = np.diag(rng.uniform(0.5, 2.0, p))

    class Products:
        def matvec(self, V):
            return J @ V

        def rmatvec(self, F):
            return J.T @ F

    P = projected_noise(Products(), J.T @ J, E, 0.7, lam, 11)
    direct = fit_check(r, E, 0.1, J, 0.7, lam, rng=11)
    by_products = fit_check(r, P, 0.1, None, 0.7, None, rng=11)
    assert by_products.ratio == pytest.approx(direct.ratio, rel=1e-12)
    assert by_products.p_value == pytest.approx(direct.p_value, rel=1e-10)
    assert by_products.dof == pytest.approx(direct.dof, rel=1e-12)
    # and the projection is not the identity: a fit absorbs part of the noise
    assert np.sum(P**2) < np.sum(E**2)
