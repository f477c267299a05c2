"""Monitoring by campaign: a joint result stored as one estimate over its crossings' time span,
and ``vbisi monitor check --by`` deciding on campaigns or crossings, never both (issue 25).

The check's data are drawn here from known distributions (a data-only log f1 with a stated
sd, shrunk towards a Gaussian log prior by the closed form of precision addition), so the
change each check must find, and its size, are known without vbisi's identification.
"""

from __future__ import annotations

import datetime as dt
import json
import math

import numpy as np
import pytest

from vbisi.cli.commands import main
from vbisi.monitor.store import CrossingRecord, Quantity, Store

F1 = 3.0
PRIOR_F1, PRIOR_SD = 3.1, 0.3
STEP = 0.97  # the campaigns' data-only f1 after the change


def _posterior(y_data: float, s_data: float) -> tuple[float, float]:
    """The log estimate and sd a Gaussian log prior makes of a data-only one (precisions add)."""
    p_d, p_p = 1 / s_data**2, 1 / PRIOR_SD**2
    y = (y_data * p_d + math.log(PRIOR_F1) * p_p) / (p_d + p_p)
    return y, (p_d + p_p) ** -0.5


def _record(key, time, y_data, s_data, *, kind="single", start=None, members=1, bridge="B"):
    y, s = _posterior(y_data, s_data)
    q = Quantity(
        "f1_hz",
        "derived",
        math.exp(y),
        math.exp(y - 1.96 * s),
        math.exp(y + 1.96 * s),
        s,
        PRIOR_F1,
        PRIOR_SD,
        True,
    )
    return CrossingRecord(
        bridge=bridge, time=time, run_hash=key, config_hash="cfg", quantities=(q,), vehicle="truck",
        session="s", kind=kind, time_start=start, members=members,
    )  # fmt: skip


def _store(path, *, campaigns_in_baseline=12, seed=3):
    """A year of healthy crossings and campaigns, then three months where only the campaigns
    change (their data-only f1 x STEP): the singles there are healthy, so the two kinds disagree.
    One campaign straddles the baseline's end with an absurd f1: it belongs to neither period."""
    rng = np.random.default_rng(seed)
    recs = []
    for m in range(15):
        first = dt.datetime(2024 + m // 12, m % 12 + 1, 1)
        for k in range(20):
            t = first + dt.timedelta(days=1 + k, hours=8)
            recs.append(_record(f"s{m}-{k}", t, math.log(F1) + rng.normal(0, 0.02), 0.02))
        if m < 12 - campaigns_in_baseline:
            continue
        f = F1 * (STEP if m >= 12 else 1.0)
        start, end = first + dt.timedelta(days=1, hours=8), first + dt.timedelta(days=20, hours=8)
        s_c = 0.02 / math.sqrt(20)
        recs.append(
            _record(
                f"c{m}", end, math.log(f) + rng.normal(0, s_c), s_c, kind="joint", start=start, members=20
            )
        )
    recs.append(
        _record("straddle", dt.datetime(2025, 1, 5), math.log(F1 * 0.5), 0.004, kind="joint",
                start=dt.datetime(2024, 12, 28), members=20)
    )  # fmt: skip
    with Store(path) as st:
        st.add(recs)
    return path


def _check(capsys, path, *extra):
    rc = main(
        ["monitor", "check", str(path), "--bridge", "B", "--baseline", "2024-01-01..2025-01-01", *extra]
    )
    return rc, capsys.readouterr()


def test_check_by_campaign_finds_the_campaigns_change_and_its_size(tmp_path, capsys):
    path = _store(tmp_path / "m.db")
    rc, out = _check(capsys, path, "--json")
    doc = json.loads(out.out)
    assert rc == 4 and doc["changed"] and doc["by"] == "campaign"  # auto: the campaigns decide
    # the straddling campaign is in neither period; the singles are not mixed in
    assert doc["n_baseline"] == 12 and doc["n_recent_total"] == 3
    assert doc["members"] == {"baseline": 240, "recent": 60}
    z = doc["size"]
    assert z["determined"] and z["ci"][0] < STEP < z["ci"][1]  # the data-only step, prior removed
    assert doc["ratio_ci95"][1] < 1.0  # the stored (shrunk) estimates moved down too
    rc, out = _check(capsys, path)
    assert rc == 4
    assert "by campaign" in out.out and "(12 campaigns of 240 crossings)" in out.out
    assert "(3 campaigns of 60 crossings)" in out.out


def test_check_by_crossing_ignores_the_campaigns(tmp_path, capsys):
    path = _store(tmp_path / "m.db")
    rc, out = _check(capsys, path, "--by", "crossing", "--json")
    doc = json.loads(out.out)
    assert rc == 0 and doc["by"] == "crossing" and not doc["changed"]
    assert doc["n_baseline"] == 240 and doc["n_recent_total"] == 60 and "members" not in doc


def test_auto_falls_back_to_crossings_without_enough_campaigns(tmp_path, capsys):
    path = _store(tmp_path / "m.db", campaigns_in_baseline=3)
    rc, out = _check(capsys, path, "--json")
    assert json.loads(out.out)["by"] == "crossing" and rc == 0
    rc, out = _check(capsys, path, "--by", "campaign")
    assert rc == 2 and "holds 3 campaign estimates" in out.err and "--baseline" in out.err


def test_by_campaign_on_a_store_without_campaigns_is_bad_input(tmp_path, capsys):
    with Store(tmp_path / "m.db") as st:
        st.add(
            [
                _record(f"s{k}", dt.datetime(2024, 1 + k // 5, 1 + k % 5), math.log(F1), 0.02)
                for k in range(20)
            ]
        )
    rc, out = _check(capsys, tmp_path / "m.db", "--by", "campaign")
    assert rc == 2 and "no converged campaign estimates" in out.err


# -- ingest -------------------------------------------------------------------------------------


def _write(path, doc):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc), encoding="utf-8")


def _campaign_folder(root, metas):
    """A joint result folder (as ``vbisi batch --joint`` writes it) and its crossings' runs,
    each with the crossing.json given."""
    runs = []
    for i, meta in enumerate(metas):
        run = root / "data" / f"r{i}" / "run.csv"
        run.parent.mkdir(parents=True)
        run.write_text("t,x1,x2\n0,0,0\n", encoding="utf-8")
        if meta is not None:
            _write(run.parent / "crossing.json", meta)
        runs.append(str(run))
    joint = root / "batch" / "joint"
    _write(joint / "joint.json", {"runs": [{"stem": f"r{i}", "run": r} for i, r in enumerate(runs)]})
    _write(
        joint / "result.json",
        {
            "parameters": {"EI_1": 2.0e10, "EI_2": 2.1e10},
            "bridge_frequencies_hz": [3.0],
            "converged": True,
            "objective": 1.0,
            "run": runs,
            "config": {"known": {"M": 20000.0, "D": 4.0, "length": 30.0, "elements": 2}},
        },
    )
    return joint


def test_a_joint_result_is_stored_as_one_estimate_over_its_crossings_span(tmp_path, capsys):
    times = ["2024-03-09T10:00:00Z", "2024-03-01T08:00:00Z", "2024-03-05T09:30:00Z"]
    metas = [
        {"time": t, "bridge": "B", "direction": 1, "temperature": c}
        for t, c in zip(times, (4.0, 6.0, 11.0), strict=True)
    ]
    joint = _campaign_folder(tmp_path, metas)
    assert main(["monitor", "add", str(tmp_path / "m.db"), str(joint)]) == 0
    assert "1 crossing" in capsys.readouterr().out
    with Store(tmp_path / "m.db") as st:
        cols = st.columns("B", ["f1_hz"], kind="joint")
        assert cols["time"] == [dt.datetime(2024, 3, 9, 10)]  # the last crossing's: when it exists
        assert cols["time_start64"][0] == np.datetime64("2024-03-01T08:00:00")
        assert cols["members"].tolist() == [3] and cols["temperature"][0] == pytest.approx(7.0)
        assert st.columns("B", ["f1_hz"], kind="single")["time"] == []


def test_a_campaign_of_two_bridges_or_without_times_is_refused(tmp_path, capsys):
    metas = [{"time": "2024-03-01T08:00:00Z", "bridge": "A"}, {"time": "2024-03-02T08:00:00Z", "bridge": "B"}]
    joint = _campaign_folder(tmp_path / "a", metas)
    assert main(["monitor", "add", str(tmp_path / "m.db"), str(joint)]) == 2
    err = capsys.readouterr().err
    assert "bridge" in err and "A, B" in err
    joint = _campaign_folder(tmp_path / "b", [{"time": "2024-03-01T08:00:00Z", "bridge": "B"}, None])
    assert main(["monitor", "add", str(tmp_path / "m.db"), str(joint)]) == 2
    assert "no crossing.json beside" in capsys.readouterr().err
    # one time for the whole campaign, given: accepted, its span that one time
    assert (
        main(["monitor", "add", str(tmp_path / "m.db"), str(joint), "--time", "2024-04-01", "--bridge", "B"])
        == 0
    )


@pytest.mark.slow
def test_a_joint_batch_with_store_files_its_crossings_and_one_campaign(tmp_path, capsys):
    """End to end: simulated crossings, ``vbisi batch --joint --store``; the campaign's span is
    the first and last of the times its crossings' crossing.json files state."""
    life = tmp_path / "life"
    argv = ["monitor", "simulate-life", str(life), "--preset", "paper", "--months", "1", "--per-month", "3",
            "--seed", "2", "--bridge", "B", "--quiet"]  # fmt: skip
    assert main(argv) == 0
    runs = sorted(str(p) for p in life.glob("crossing_*/run.csv"))
    times = sorted(
        json.loads((life / p / "crossing.json").read_text())["time"]
        for p in ("crossing_0000", "crossing_0001", "crossing_0002")
    )
    store = tmp_path / "m.db"
    argv = ["batch", *runs, "--config", str(life / "identification.toml"), "--out", str(tmp_path / "b"),
            "--joint", "--store", str(store), "--workers", "1"]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    capsys.readouterr()
    with Store(store) as st:
        joint = st.columns("B", ["f1_hz"], kind="joint")
        single = st.columns("B", ["f1_hz"], kind="single")
    assert len(single["time"]) == 3 and joint["members"].tolist() == [3]
    first, last = (np.datetime64(t.rstrip("Z")) for t in (times[0], times[-1]))
    assert joint["time64"][0] == last and joint["time_start64"][0] == first


def test_trend_marks_the_campaigns(tmp_path, capsys):
    path = _store(tmp_path / "m.db")
    assert main(["monitor", "trend", str(path), "--bridge", "B", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    rows = rows["crossings"]
    camp = [r for r in rows if r["estimate"] == "campaign"]
    assert len(camp) == 16 and {r["members"] for r in camp} == {20}
    assert sum(r["estimate"] == "crossing" for r in rows) == 300
    straddle = [r for r in camp if r["time_start"].startswith("2024-12-28")]
    assert len(straddle) == 1 and straddle[0]["time"].startswith("2025-01-05")
    assert main(["monitor", "trend", str(path), "--bridge", "B"]) == 0
    assert capsys.readouterr().out.count("campaign of 20 from ") == 16


def test_page_draws_the_campaign_check(tmp_path, capsys):
    path = _store(tmp_path / "m.db")
    out = tmp_path / "page.html"
    argv = [
        "monitor",
        "page",
        str(path),
        "--bridge",
        "B",
        "--baseline",
        "2024-01-01..2025-01-01",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    html = out.read_text(encoding="utf-8")
    assert "by campaign" in html and "12 campaigns of 240 crossings" in html
