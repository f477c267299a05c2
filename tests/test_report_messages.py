"""The optimizer's stopping message in words: SciPy's own messages, the identify line, result.json
(``message`` in words, ``message_raw`` as SciPy gave it) and the report.

The messages translated are SciPy's as its optimizers print them here (not copied into the test),
so a SciPy that rewords one fails this test rather than leaking the raw text to users.
"""

from __future__ import annotations

import json
from html import escape as html_escape

import numpy as np
import pytest
import scipy.optimize

from vbisi.cli.commands import main
from vbisi.inverse.messages import in_words


def _least_squares_message(**tolerances) -> str:
    def f(x):
        return np.array([x[0] - 1.0, 10 * (x[1] - x[0] ** 2), 0.5])  # a misfit left at the optimum

    kw = {"ftol": None, "xtol": None, "gtol": None, "method": "trf"} | tolerances
    return scipy.optimize.least_squares(f, [-1.2, 1.0], **kw).message


@pytest.mark.parametrize(
    ("tolerances", "reason"),
    [
        ({"xtol": 1e-2}, "the step became smaller than the tolerance"),
        ({"ftol": 1e-2}, "the cost changed by less than the tolerance"),
        ({"gtol": 1e-2}, "the gradient became smaller than the tolerance"),
        ({"xtol": 1e-8, "max_nfev": 2}, "the evaluation budget was spent before the tolerances were met"),
    ],
)
def test_scipys_least_squares_messages_read_in_words(tolerances, reason):
    raw = _least_squares_message(**tolerances)
    assert in_words(raw) == f"stopped: {reason}"
    assert in_words(f"robust (2 runs): {raw}") == f"robust (2 runs) stopped: {reason}"
    assert in_words(in_words(raw)) == in_words(raw)  # already in words: unchanged
    note = "multistart is not available for a joint fit: least-squares ran"
    assert in_words(f"{raw}; {note}") == f"stopped: {reason}; {note}"


def test_scipys_nelder_mead_messages_read_in_words():
    rosen = scipy.optimize.rosen
    done = scipy.optimize.minimize(rosen, [1.0, 1.0], method="Nelder-Mead").message
    spent = scipy.optimize.minimize(rosen, [-1.2, 1.0], method="Nelder-Mead", options={"maxfev": 5}).message
    assert in_words(done) == "stopped: the tolerances were met"
    assert in_words(spent) == "stopped: the evaluation budget was spent before the tolerances were met"
    assert in_words("something vbisi does not know") == "something vbisi does not know"


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    sim = tmp_path_factory.mktemp("messages") / "sim"
    assert main(["simulate", "--preset", "paper", "--out", str(sim), "--quiet"]) == 0
    return sim


@pytest.mark.parametrize(("budget", "converged"), [(None, True), ("60", False)])
def test_identify_line_result_json_and_report_give_the_reason_in_words(
    simulated, tmp_path, capsys, budget, converged
):
    out = tmp_path / "id"
    argv = ["identify", str(simulated / "run.csv"), "--config", str(simulated / "identification.toml"),
            "--out", str(out)]  # fmt: skip
    if budget is not None:
        argv += ["--max-evaluations", budget]
    assert main(argv) == 0
    line = capsys.readouterr().out
    doc = json.loads((out / "result.json").read_text())
    raw = doc["message_raw"]
    scipy_part = raw.rsplit(": ", 1)[-1]
    assert "termination condition" in raw or "maximum number" in raw.lower()
    assert doc["message"] == in_words(raw) and "stopped: " in doc["message"]
    assert doc["converged"] is converged
    assert "termination condition" not in line and "`" not in line
    assert doc["message"] in line
    if not converged:
        assert f"NOT converged, {doc['message']}" in line and "evaluation budget was spent" in line
    else:
        assert f"converged, {doc['message']}" in line
    assert main(["report", str(out), "--quiet"]) == 0
    html = (out / "report.html").read_text()
    outcome = html[html.index("<th>Outcome</th>") : html.index("<th>Fit check</th>")]
    assert doc["message"] in outcome
    assert f"(SciPy: <code>{html_escape(scipy_part)}</code>)" in outcome
    # a result.json of an earlier release: the raw message only; the report still reads it out
    old = {k: v for k, v in doc.items() if k != "message_raw"} | {"message": raw}
    (out / "result.json").write_text(json.dumps(old))
    assert main(["report", str(out), "--quiet"]) == 0
    html = (out / "report.html").read_text()
    outcome = html[html.index("<th>Outcome</th>") : html.index("<th>Fit check</th>")]
    assert doc["message"] in outcome and f"(SciPy: <code>{html_escape(scipy_part)}</code>)" in outcome
