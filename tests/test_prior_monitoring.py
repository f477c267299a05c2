"""The structured prior reaches monitoring: a result whose prior is not one width stores the
prior's covariance of the bridge block, and the stiffness index's shrinkage is ``I - C Sigma^-1``.
"""

from __future__ import annotations

import json

import numpy as np

from vbisi.inverse.prior import DEFAULT_PRIOR, LogPrior
from vbisi.model.params import parameter_names

N_EL = 4
NAMES = parameter_names(N_EL)
BLOCK = ("rhoA", "alpha", "beta", *[f"EI_{j + 1}" for j in range(N_EL)])


def _result(folder, direction: int):
    folder.mkdir(parents=True)
    lp = LogPrior.structured(NAMES, DEFAULT_PRIOR)
    rng = np.random.default_rng(1)
    B = rng.normal(size=(len(NAMES), len(NAMES)))
    C = np.linalg.inv(B.T @ B * 50.0 + lp.precision)
    values = np.array([2.18, 400, 400, 4000, 4000, 550, 550, 3e5, 3e5, 1.8e4, 0.7, 0.005, *([5.5e10] * N_EL)])
    doc = {
        "parameters": dict(zip(NAMES, values.tolist(), strict=True)),
        "converged": True,
        "bridge_frequencies_hz": [3.0],
        "config": {
            "known": {"M": 13700.0, "D": 4.85, "length": 30.0, "elements": N_EL},
            "method": {"prior_sigma": DEFAULT_PRIOR.to_dict()},
        },
        "uncertainty": {
            "parameters": {
                n: {"value": v, "std_log": 0.1, "ci95": [v * 0.8, v * 1.2]}
                for n, v in zip(NAMES, values, strict=True)
            },
            "covariance_log": C.tolist(),
            "prior": lp.to_json(),
        },
    }
    (folder / "result.json").write_text(json.dumps(doc))
    meta = {"time": "2024-01-01T00:00:00Z", "bridge": "B", "direction": direction}
    (folder / "crossing.json").write_text(json.dumps(meta))
    return lp, C


def test_a_structured_prior_is_stored_as_its_bridge_block_in_the_bridges_frame(tmp_path):
    from vbisi.app.monitoring import _covariance_arrays
    from vbisi.io.ingest import records_from_path

    lp, C = _result(tmp_path / "fwd", 1)
    doc = json.loads(records_from_path(tmp_path / "fwd")[0].covariance)
    assert "prior_sigma" not in doc
    idx = [NAMES.index(q) for q in BLOCK]
    np.testing.assert_allclose(doc["prior_cov"], lp.covariance[np.ix_(idx, idx)], rtol=1e-5)
    np.testing.assert_allclose(doc["cov"], C[np.ix_(idx, idx)], rtol=1e-5, atol=1e-12)
    _result(tmp_path / "rev", -1)
    rev = json.loads(records_from_path(tmp_path / "rev")[0].covariance)
    ridx = [NAMES.index(q) for q in (*BLOCK[:3], *BLOCK[3:][::-1])]
    np.testing.assert_allclose(rev["cov"], C[np.ix_(ridx, ridx)], rtol=1e-5, atol=1e-12)
    # the store's arrays: the prior covariance per crossing; a single width becomes sigma^2 I
    single = json.dumps(
        {"names": doc["names"], "cov": doc["cov"], "prior_sigma": 0.12}, separators=(",", ":")
    )
    _, prior = _covariance_arrays([json.dumps(doc, separators=(",", ":")), single], len(BLOCK))
    assert prior.shape == (2, len(BLOCK), len(BLOCK))
    np.testing.assert_allclose(prior[0], doc["prior_cov"])
    np.testing.assert_allclose(prior[1], 0.0144 * np.eye(len(BLOCK)))


def test_the_stiffness_projection_with_prior_covariances_is_the_one_with_widths_where_they_agree():
    from vbisi.monitor.change import stiffness_projection

    rng = np.random.default_rng(4)
    k, n = len(BLOCK), 60
    z = rng.normal(0.0, 0.05, (n, k))
    covs = np.array([np.diag(rng.uniform(1e-4, 1e-2, k)) for _ in range(n)])
    widths = stiffness_projection(z, covs, 0.12, BLOCK)
    matrices = stiffness_projection(z, covs, np.broadcast_to(0.0144 * np.eye(k), (n, k, k)), BLOCK)
    np.testing.assert_allclose(matrices.gain, widths.gain, rtol=1e-12)
    np.testing.assert_allclose(matrices.stiffness, widths.stiffness, rtol=1e-10)
    # a correlated prior: the shrinkage is I - mean(C_i Sigma^-1), by a solve here
    S = LogPrior.structured(("rhoA", "alpha", "beta", *BLOCK[3:])).covariance
    proj = stiffness_projection(z, covs, np.broadcast_to(S, (n, k, k)), BLOCK)
    A = np.eye(k) - np.mean([np.linalg.solve(S.T, c.T).T for c in covs], axis=0)
    np.testing.assert_allclose(proj.gain, A, rtol=1e-8, atol=1e-12)
