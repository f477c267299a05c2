"""What a batch's results say together (:mod:`vbisi.app.batch_summary`) and its page.

The combination is checked on result.json documents of a linear-Gaussian toy in log(theta) whose
posterior of all the data has a closed form (as in tests/test_statistics_combined.py, here
through the documents a batch reads: ``uncertainty.parameters`` and ``covariance_log``), its f1
against the beam's own frequency and a finite-difference gradient of it; the page through
``vbisi report BATCH_DIR``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from vbisi.app.batch_summary import combined_estimate, verdict
from vbisi.cli.commands import main
from vbisi.model.bridge import natural_frequencies
from vbisi.model.params import Known, parameter_names, unpack

NE = 3
KNOWN = Known(M=13700.0, D=4.85, length=20.0, n_elements=NE)
PRIOR = np.array(
    [2.3, 3.0e4, 3.1e4, 3.6e5, 3.4e5, 300.0, 310.0, 1.5e6, 1.6e6, 1.4e4, 0.5, 1e-4, *[2e10] * NE]
)
SIGMA = 0.12
S = 0.05


def _docs(rng, n_runs=4):
    """Each run sees the bridge (rhoA, EI) and a few vehicle parameters through its own design.

    Returns the runs' documents, the closed-form mean and covariance of all the data, and each
    run's (mean, covariance) in log(theta).
    """
    n = PRIOR.size
    m0, P0 = np.log(PRIOR), np.eye(n) / SIGMA**2
    x = m0 + SIGMA * rng.normal(size=n)
    docs, posts, info, score = [], [], np.zeros((n, n)), np.zeros(n)
    for _ in range(n_runs):
        A = np.zeros((6, n))
        A[:, [0, 3, 5, 9, 12, 13, 14]] = rng.normal(size=(6, 7))
        y = A @ x + S * rng.normal(size=6)
        Pi = P0 + A.T @ A / S**2
        mi = np.linalg.solve(Pi, P0 @ m0 + A.T @ y / S**2)
        Ci = np.linalg.inv(Pi)
        info += A.T @ A / S**2
        score += A.T @ y / S**2
        params = {
            name: {"value": float(np.exp(mi[j])), "std_log": float(np.sqrt(Ci[j, j])), "prior_std_log": SIGMA}
            for j, name in enumerate(parameter_names(NE))
        }
        unc = {"parameters": params, "covariance_log": Ci.tolist()}
        docs.append({"uncertainty": unc, "fit_quality": "consistent"})
        posts.append((mi, Ci))
    P = P0 + info
    return docs, np.linalg.solve(P, P0 @ m0 + score), np.linalg.inv(P), posts


def test_the_combined_estimate_of_result_documents_is_the_closed_form():
    rng = np.random.default_rng(11)
    docs, m, C, _ = _docs(rng)
    out = combined_estimate(docs, PRIOR, KNOWN)
    assert out["n_runs"] == 4 and out["left_out"] == 0 and out["verdicts"] == {"ok": 4}
    for j, name in enumerate(parameter_names(NE)):
        e = out["parameters"][name]
        assert e["value"] == pytest.approx(np.exp(m[j]), rel=1e-9)
        assert e["std_log"] == pytest.approx(np.sqrt(C[j, j]), rel=1e-8)
        assert e["prior_share"] == pytest.approx(C[j, j] / SIGMA**2, rel=1e-8)
    # parameters no run saw keep the prior and say so
    for name in ("cs1", "ks2", "alpha"):
        e = out["parameters"][name]
        assert e["runs_informative"] == 0 and e["ci95"] is None and "prior's" in e["note"]
        assert e["value"] == pytest.approx(PRIOR[parameter_names(NE).index(name)])
    # f1 of the combined theta, its log-sd through a finite-difference gradient of the beam's f1
    theta = np.exp(m)
    f1 = natural_frequencies(unpack(theta, KNOWN)[1], 1)[0]
    g = np.zeros(theta.size)
    for j in range(theta.size):
        step = np.zeros(theta.size)
        step[j] = 1e-6
        g[j] = (np.log(natural_frequencies(unpack(theta * np.exp(step), KNOWN)[1], 1)[0]) - np.log(f1)) / 1e-6
    e = out["derived"]["f1_hz"]
    assert e["value"] == pytest.approx(f1, rel=1e-9)
    assert e["std_log"] == pytest.approx(np.sqrt(g @ C @ g), rel=1e-3)
    lo, hi = e["ci95"]
    assert lo < f1 < hi and e["runs_informative"] == 4


def test_a_widened_run_counts_with_its_reported_width():
    """A misfit's inflation widens ``std_log`` but not ``covariance_log``: the run counts with the
    covariance rescaled to its reported widths (correlations kept)."""
    from vbisi.inverse.statistics import combine_posteriors

    rng = np.random.default_rng(12)
    docs, _, _, posts = _docs(rng)
    for entry in docs[1]["uncertainty"]["parameters"].values():
        entry["std_log"] *= 1.5
    docs[1]["fit_quality"] = {"status": "misfit", "ratio": 2.25}
    out = combined_estimate(docs, PRIOR, KNOWN)
    assert out["verdicts"] == {"ok": 3, "misfit": 1}
    covs = [c * (2.25 if i == 1 else 1.0) for i, (_, c) in enumerate(posts)]
    P0 = np.eye(PRIOR.size) / SIGMA**2
    ref = combine_posteriors(np.array([m for m, _ in posts]), np.array(covs), np.log(PRIOR), P0)
    for j, name in enumerate(parameter_names(NE)):
        e = out["parameters"][name]
        assert e["std_log"] == pytest.approx(np.sqrt(ref.covariance[j, j]), rel=1e-9), name
        assert e["value"] == pytest.approx(np.exp(ref.mean[j]), rel=1e-9), name
    # and it taught less than it did before it was widened
    plain = combined_estimate(_docs(np.random.default_rng(12))[0], PRIOR, KNOWN)
    assert out["parameters"]["rhoA"]["std_log"] > plain["parameters"]["rhoA"]["std_log"]


def test_runs_without_an_uncertainty_are_left_out():
    rng = np.random.default_rng(13)
    docs, *_ = _docs(rng, n_runs=2)
    out = combined_estimate([*docs, {"uncertainty": None}], PRIOR, KNOWN)
    assert out["n_runs"] == 2 and out["left_out"] == 1
    assert combined_estimate([{"parameters": {}}], PRIOR, KNOWN) is None


def test_the_verdict_never_says_ok_for_a_misfit_or_another_optimum():
    assert verdict({"fit_quality": "consistent", "converged": True}) == (
        "ok",
        ["fit consistent with the noise"],
    )
    word, parts = verdict({"fit_quality": {"status": "misfit", "ratio": 3.1}, "converged": True})
    assert word == "misfit" and parts == ["misfit 3.1x the noise"]
    # a band can fail where the whole is near the noise: the phrase names the worst band
    doc = {"fit_quality": {"status": "misfit", "ratio": 0.94, "band": [2.1, 4.2], "band_ratio": 5.5}}
    assert verdict(doc) == ("misfit", ["misfit 0.94x the noise (worst 2.1-4.2 cycles/m, 5.5x)"])
    doc["fit_quality"]["band_p_value"] = 2.4e-6  # with its significance where the document has it
    assert verdict(doc) == ("misfit", ["misfit 0.94x the noise (worst 2.1-4.2 cycles/m, 5.5x, p 2.4e-06)"])
    doc["fit_quality"]["prior_conflict"] = [{"group": "element", "band_ratio": 1.2}]
    assert verdict(doc)[1][1] == "the prior's element widths disagree with the data"
    doc = {"fit_quality": {"status": "ambiguous", "modes": [{"f1_hz": 2.943}]}, "converged": True}
    assert verdict(doc) == ("ambiguous", ["fit consistent with the noise", "another optimum at f1 2.943 Hz"])
    doc = {"fit_quality": {"status": "misfit", "ratio": 2.0, "modes": [{"f1_hz": 3.0}]}, "converged": False}
    assert verdict(doc)[0] == "not converged, misfit, ambiguous"
    doc = {
        "fit_quality": "consistent",
        "uncertainty": {"derived": {"f1_hz": {"determined": False, "prior_share": 0.97}}},
    }
    assert verdict(doc)[1][-1] == "f1 not determined by the data (prior share 0.97)"


def _batch_folder(tmp_path):
    """A batch folder as `vbisi batch --joint` writes it (the documented keys), two runs: one
    ok, one misfit; the joint result misfit and ambiguous with f1 not determined."""
    rng = np.random.default_rng(14)
    docs, *_ = _docs(rng, n_runs=2)
    f1 = {"value": 3.0, "std_log": 0.05, "ci95": [2.7, 3.3], "prior_std_log": 0.066, "prior_share": 0.57,
          "determined": False}  # fmt: skip
    for d in docs:
        d["uncertainty"]["derived"] = {"f1_hz": f1}
        d.update(converged=True, objective=1e-5, evaluations=900, bridge_frequencies_hz=[3.0])
    docs[1]["fit_quality"] = {"status": "misfit", "ratio": 1.6, "band": [0.01, 0.03]}
    runs = []
    for stem, d in zip(("crossing_01-run", "crossing_02-run"), docs, strict=True):
        (tmp_path / stem).mkdir()
        (tmp_path / stem / "result.json").write_text(json.dumps(d))
        runs.append({"stem": stem, "path": f"{stem}.csv", "status": "ok", "objective": 1e-5,
                     "evaluations": 900, "reason": "", "verdict": verdict(d)[0]})  # fmt: skip
    joint = json.loads(json.dumps(docs[0]))
    joint.update(run=["a.csv", "b.csv"], joint={"n_runs": 2})
    joint["fit_quality"] = {
        "status": "misfit",
        "ratio": 1.65,
        "modes": [{"f1_hz": 2.943, "start": "EI x 1.5"}],
    }
    joint["uncertainty"]["derived"]["f1_hz"] = {**f1, "prior_share": 1.0}
    (tmp_path / "joint").mkdir()
    (tmp_path / "joint" / "result.json").write_text(json.dumps(joint))
    combined = combined_estimate(docs, PRIOR, KNOWN)
    summary = {
        "runs": runs,
        "counts": {"ok": 2, "not_converged": 0, "failed": 0, "resumed": 0, "stale": 0, "total": 2},
        "statistics": {
            "f1_hz": {
                "n_runs": 2,
                "mean": 3.0,
                "median": 3.0,
                "std_between_runs": 0.0,
                "mean_ci95": [3.0, 3.0],
            }
        },
        "combined": combined,
    }
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    return combined


def test_the_batch_page_says_what_the_fit_check_says(tmp_path):
    combined = _batch_folder(tmp_path)
    assert main(["report", str(tmp_path), "--quiet"]) == 0
    page = (tmp_path / "report.html").read_text()
    runs_table = page[
        page.index('<table class="runs">') : page.index("</table>", page.index('<table class="runs">'))
    ]
    rows = runs_table.split("<tr")[2:]  # after the header
    assert len(rows) == 4  # two runs, the runs combined, the joint estimate
    assert "<strong>misfit</strong>" in rows[1] and ">ok<" not in rows[1] and "converged" not in rows[1]
    assert "<strong>misfit, ambiguous</strong>" in rows[3] and "another optimum at f1 2.943 Hz" in rows[3]
    assert "converged" not in rows[3] and ">ok<" not in rows[3]
    assert ">ok<" in rows[0]  # the consistent run
    assert "runs combined" in rows[2] and "1 misfit" in rows[2]
    # f1 was not determined: greyed, with its prior share
    assert 'class="num prior"' in rows[0] and "not determined" in rows[0] and "0.57" in rows[0]
    # the combined f1 prior share as summary.json states it
    assert f"{combined['derived']['f1_hz']['prior_share']:.2f}" in rows[2]
    # J and evaluations are folded into the optimizer details, not in the runs table
    assert "Evaluations" not in runs_table and "<details><summary>Optimizer details" in page
    assert "1 ok, 1 misfit, 0 not converged, 0 failed" in page  # the subtitle
    # the statistics: the combination beside the runs' spread, not the t interval of the mean
    assert "Combined (one prior), 95 %" in page and "95 % interval of the mean" not in page
