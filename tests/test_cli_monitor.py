"""``vbisi monitor``: add, list, trend, check, page at the main(argv) level, bad input exits 2."""

from __future__ import annotations

import datetime as dt
import json

import numpy as np
import pytest

from test_monitor_store import make_store_url, write_result
from vbisi.cli.commands import main


@pytest.fixture(scope="module")
def history(tmp_path_factory):
    """240 healthy crossings over 2024, then 20 in January 2025 with f1 -3 % and EI_4 -4 %."""
    root = tmp_path_factory.mktemp("hist")
    rng = np.random.default_rng(11)
    batch = root / "batch"
    t0 = dt.datetime(2024, 1, 1)
    for i in range(260):
        damaged = i >= 240
        day = i * 365 / 240 if not damaged else 366 + (i - 240) * 1.4
        f1 = 3.05 * np.exp(rng.normal(0, 0.02)) * (0.97 if damaged else 1.0)
        ei = 5.5e10 * np.exp(rng.normal(0, 0.003, 7))
        if damaged:
            ei[3] *= 0.96
        when = (t0 + dt.timedelta(days=day)).isoformat() + "Z"
        write_result(batch / f"c{i:03d}", f1=f1, ei=list(ei), time=when, seed=i, bridge="Matsumi")
    return root, batch


def test_add_list_trend_check_page(history, tmp_path, capsys):
    _, batch = history
    store = str(tmp_path / "m.sqlite")
    assert main(["monitor", "add", store, str(batch)]) == 0
    assert "260 crossings added" in capsys.readouterr().out  # the summary: stdout
    assert main(["monitor", "add", store, str(batch / "c000")]) == 0
    assert "0 crossings added, 1 already stored" in capsys.readouterr().out

    assert main(["monitor", "list", store, "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["bridge"] == "Matsumi" and row["crossings"] == 260

    out = tmp_path / "trend"
    assert main(["monitor", "trend", store, "--bridge", "Matsumi", "--json", "--out", str(out)]) == 0
    doc = json.loads(capsys.readouterr().out)
    times = [r["time"] for r in doc["crossings"]]
    assert len(times) == 260 and times == sorted(times)
    assert (out / "trend.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["monitor", "trend", store, "--bridge", "Matsumi", "--quantity", "EI_4"]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 261

    base = "2024-01-01..2024-12-31"
    assert main(["monitor", "check", store, "--bridge", "Matsumi", "--baseline", base, "--json"]) in (0, 4)
    chk = json.loads(capsys.readouterr().out)
    assert chk["changed"] and chk["p_value"] < 0.01 and chk["n_baseline"] == 240
    assert chk["ratio_ci95"][0] < 0.97 < chk["ratio_ci95"][1]
    assert chk["likely_elements"][0] == 4
    assert main(["monitor", "check", store, "--bridge", "Matsumi", "--baseline", base]) in (0, 4)
    text = capsys.readouterr().out
    assert "CHANGE" in text and "element 4" in text
    # the healthy second half of 2024 against its first half: no change
    args = ["--baseline", "2024-01-01..2024-06-30", "--recent", "2024-07-01..2024-12-31"]
    assert main(["monitor", "check", store, "--bridge", "Matsumi", *args]) in (0, 4)
    assert "no change" in capsys.readouterr().out

    page = tmp_path / "matsumi.html"
    argv = ["monitor", "page", store, "--bridge", "Matsumi", "--out", str(page), "--baseline", base]
    assert main(argv) == 0
    html = page.read_text()
    assert "Bridge monitoring: Matsumi" in html and html.count("data:image/png;base64,") == 3
    assert "change</span>" in html


CHECK = ["monitor", "check", "{store}", "--bridge"]
YEAR = "2024-01-01..2024-12-31"


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["monitor", "list", "{tmp}/none.sqlite"], "no such store"),
        (["monitor", "list", "{tmp}/not-a-db.sqlite"], "cannot open the store"),
        (["monitor", "list", "postgresql://nobody@127.0.0.1:1/none"], "cannot open the store"),
        (["monitor", "add", "{tmp}/s.sqlite", "{tmp}/missing"], "no such folder"),
        ([*CHECK, "Matsumi", "--baseline", "2024"], "--baseline"),
        ([*CHECK, "Nowhere", "--baseline", YEAR], "--bridge"),
        ([*CHECK, "Matsumi", "--baseline", "2030-01-01..2030-02-01"], "--baseline"),
        (["monitor", "trend", "{store}", "--bridge", "Matsumi", "--quantity", "nope"], "--quantity"),
        ([*CHECK, "Matsumi", "--baseline", YEAR, "--quantity", "f1"], "(stored: "),
        ([*CHECK, "Matsumi", "--baseline", YEAR, "--alpha", "2"], "--alpha"),
    ],
)
def test_bad_input_exits_2_with_one_line(history, tmp_path, capsys, argv, needle):
    _, batch = history
    store = str(tmp_path / "b.sqlite")
    assert main(["monitor", "add", store, str(batch / "c000"), str(batch / "c001"), "--quiet"]) == 0
    (tmp_path / "not-a-db.sqlite").write_text("this is not a database\n" * 100)
    argv = [a.replace("{tmp}", str(tmp_path)).replace("{store}", store) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "none.sqlite").exists()


@pytest.fixture(params=["sqlite", "postgresql"])
def store_url(request, tmp_path):
    yield from make_store_url(request.param, tmp_path)


def test_add_and_check_on_any_store(history, store_url, capsys):
    # the same commands on a PostgreSQL server (skipped unless VBISI_TEST_POSTGRES_URL is set)
    _, batch = history
    assert main(["monitor", "add", store_url, str(batch), "--quiet"]) == 0
    assert main(["monitor", "add", store_url, str(batch)]) == 0
    assert "0 crossings added, 260 already stored" in capsys.readouterr().out
    assert main(["monitor", "check", store_url, "--bridge", "Matsumi", "--baseline", YEAR, "--json"]) in (
        0,
        4,
    )
    chk = json.loads(capsys.readouterr().out)
    assert chk["changed"] and chk["n_baseline"] == 240 and chk["likely_elements"][0] == 4


def test_a_season_without_temperature_is_called_confounded(tmp_path, capsys):
    # f1 swings +-3 % over the year and no temperature is recorded: the check and the page say
    # that a change cannot be told apart from the season; with temperatures it is regressed out
    rng = np.random.default_rng(5)
    for with_t in (False, True):
        batch = tmp_path / f"season{with_t}"
        for i in range(300):
            day = i * 1.3
            T = 10 - 12 * np.cos(2 * np.pi * day / 365.25)
            f1 = 3.05 * (1 - 0.03 * (T - 10) / 12) * np.exp(rng.normal(0, 0.01))
            when = (dt.datetime(2024, 1, 1) + dt.timedelta(days=day)).isoformat()
            write_result(batch / f"c{i:03d}", f1=f1, time=when, seed=i, bridge="S",
                         temperature=round(T + rng.normal(0, 0.5), 2) if with_t else None)  # fmt: skip
        store = str(tmp_path / f"s{with_t}.sqlite")
        assert main(["monitor", "add", store, str(batch), "--quiet"]) == 0
        rc = main(["monitor", "check", store, "--bridge", "S", "--baseline", "2024-01-01..2024-12-31"])
        text = capsys.readouterr().out
        assert ("CONFOUNDED" in text) is not with_t
        assert ("regressed on temperature" in text) is with_t
        if with_t:
            assert "no change" in text
        assert rc == (0 if with_t else 5)  # the exit status a scheduled job acts on
        page = tmp_path / f"s{with_t}.html"
        argv = ["monitor", "page", store, "--bridge", "S", "--out", str(page), "--baseline", YEAR, "--quiet"]
        assert main(argv) == 0
        assert ("<strong>confounded</strong>" in page.read_text()) is not with_t


def test_check_runs_without_importing_scipy_stats(history, tmp_path):
    # importing scipy.stats costs 1-2.5 s, more than the check over 10,000 crossings: the
    # command's p-values come from the standard library and vbisi.monitor.change's own adjustment
    import subprocess
    import sys

    _, batch = history
    store = str(tmp_path / "m.sqlite")
    assert main(["monitor", "add", store, str(batch), "--quiet"]) == 0
    code = (
        "import sys; from vbisi.cli.commands import main; "
        "rc = main(['monitor', 'check', sys.argv[1], '--bridge', 'Matsumi', '--baseline', "
        "'2024-01-01..2024-12-31', '--json']); "
        "bad = [m for m in sys.modules if m == 'scipy.stats' or m.startswith('scipy.stats.')]; "
        "print('IMPORTED', bad, file=sys.stderr); sys.exit(3 if bad else (0 if rc == 4 else rc or 0))"
    )
    out = subprocess.run([sys.executable, "-c", code, store], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout)["changed"]


def test_trend_json_is_the_standard_librarys_layout(history, tmp_path, capsys):
    # `trend --json` writes its rows itself (json.dumps with an indent is slow): the same text
    from vbisi.cli.monitor import _trend_json

    rows = [
        {"time": "2024-01-01T00:00:00Z", "value": 3.0, "lo": None, "hi": 1e-05, "temperature": -0.0},
        {"time": "2024-01-02T00:00:00.5Z", "value": 2.9999999999999996, "lo": 1e300, "hi": 12, "x": True},
    ]
    for name in ("B", 'Br\u00fccke "7"'):
        for r in (rows, rows[:1], []):
            assert _trend_json(name, "f1_hz", r) == json.dumps(
                {"bridge": name, "quantity": "f1_hz", "crossings": r}, indent=1
            )
    _, batch = history
    store = str(tmp_path / "t.sqlite")
    assert main(["monitor", "add", store, str(batch), "--quiet"]) == 0
    assert main(["monitor", "trend", store, "--bridge", "Matsumi", "--quantity", "EI_4", "--json"]) == 0
    out = capsys.readouterr().out
    assert out == json.dumps(json.loads(out), indent=1) + "\n"
