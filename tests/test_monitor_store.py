"""The monitoring store: round trip, idempotent adds, transactions, migrations; SQLite and PostgreSQL."""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import os
import uuid
from pathlib import Path

import numpy as np
import pytest

from vbisi.errors import InputError
from vbisi.io.ingest import records_from_path
from vbisi.monitor.location import store_url as _url
from vbisi.monitor.store import SCHEMA_VERSION, Store, complete_rows


def write_result(
    folder: Path,
    *,
    f1=3.05,
    ei=None,
    time="2024-05-01T08:00:00Z",
    temperature=None,
    bridge=None,
    direction=None,
    seed=0,
    hashes=None,
    with_run=True,
) -> Path:
    """A result folder as vbisi identify writes it (result.json, the run file, crossing.json)."""
    folder.mkdir(parents=True, exist_ok=True)
    ei = [5.5e10] * 7 if ei is None else ei
    params = {"d1": 2.18, "rhoA": 1.8e4, **{f"EI_{j + 1}": v for j, v in enumerate(ei)}}
    unc_p = {
        k: {"value": v, "std_log": 0.1, "rel_std": 0.1, "ci95": [v * 0.8, v * 1.2]} for k, v in params.items()
    }
    doc = {
        "parameters": params,
        "objective": 1e-6,
        "evaluations": 300,
        "converged": True,
        "bridge_frequencies_hz": [f1, 4 * f1],
        "config": {"known": {"M": 13700.0, "D": 4.85, "length": 30.0, "elements": 7}, "seed": seed},
        "uncertainty": {
            "parameters": unc_p,
            "derived": {
                "f1_hz": {"value": f1, "std_log": 0.02, "rel_std": 0.02, "ci95": [f1 * 0.96, f1 * 1.04]}
            },
        },
    }
    if with_run:
        (folder / "run.csv").write_text(f"t,x1\n0,{seed}\n")
        doc["run"] = str(folder / "run.csv")
    if hashes is not None:
        doc["hashes"] = hashes
    (folder / "result.json").write_text(json.dumps(doc))
    meta = {"time": time}
    if temperature is not None:
        meta["temperature"] = temperature
    if bridge is not None:
        meta["bridge"] = bridge
    if direction is not None:
        meta["direction"] = direction
    (folder / "crossing.json").write_text(json.dumps(meta))
    return folder


def make_store_url(kind: str, tmp_path: Path):
    """Yield a fresh store location: an SQLite file, or a new schema on the CI's PostgreSQL."""
    if kind == "sqlite":
        yield str(tmp_path / "store.sqlite")
        return
    url = os.environ.get("VBISI_TEST_POSTGRES_URL")
    if not url:
        pytest.skip("VBISI_TEST_POSTGRES_URL is not set (.ci/run starts a PostgreSQL server and sets it)")
    # a fresh schema per test: a database named per test would need CREATE DATABASE rights
    from sqlalchemy import create_engine, text

    schema = "t" + uuid.uuid4().hex[:12]
    eng = create_engine(url.replace("postgresql://", "postgresql+psycopg://", 1))
    with eng.begin() as conn:
        conn.execute(text(f"CREATE SCHEMA {schema}"))
    eng.dispose()
    sep = "&" if "?" in url else "?"
    yield f"{url}{sep}options=-csearch_path%3D{schema}"
    eng = create_engine(url.replace("postgresql://", "postgresql+psycopg://", 1))
    with eng.begin() as conn:
        conn.execute(text(f"DROP SCHEMA {schema} CASCADE"))
    eng.dispose()


@pytest.fixture(params=["sqlite", "postgresql"])
def store_url(request, tmp_path):
    yield from make_store_url(request.param, tmp_path)


def test_round_trip_and_idempotent_add(tmp_path, store_url):
    a = write_result(tmp_path / "a", f1=3.0, ei=[5e10 + j for j in range(7)], temperature=12.5, bridge="B1")
    b = write_result(tmp_path / "b", f1=3.1, time="2024-05-02T10:00:00+02:00", bridge="B1", seed=1)
    with Store(store_url) as st:
        assert st.version == SCHEMA_VERSION
        assert st.add(records_from_path(a) + records_from_path(b)) == (2, 0)
        assert st.add(records_from_path(a)) == (0, 1)  # the same crossing again: a no-op
        s = st.series("B1", ["f1_hz", "EI_1", "EI_7"])
        assert s["time"] == [dt.datetime(2024, 5, 1, 8), dt.datetime(2024, 5, 2, 8)]  # UTC
        np.testing.assert_allclose(s["f1_hz"]["value"], [3.0, 3.1])
        np.testing.assert_allclose(s["f1_hz"]["lo"], [3.0 * 0.96, 3.1 * 0.96])
        np.testing.assert_allclose(s["f1_hz"]["std_log"], [0.02, 0.02])
        np.testing.assert_allclose(s["EI_7"]["value"], [5e10 + 6, 5.5e10])
        assert s["temperature"][0] == 12.5 and np.isnan(s["temperature"][1])
        (row,) = st.bridges()
        assert row["crossings"] == 2 and row["elements"] == 7 and row["with_temperature"] == 1


def test_columns_keep_every_crossing_and_say_which_quantities_it_has(tmp_path, store_url):
    # the columnar read behind series() and the change check: a crossing lacking a quantity
    # stays, marked absent; complete_rows drops it, as series() always did
    a = write_result(tmp_path / "a", f1=3.0, bridge="B1")
    b = write_result(tmp_path / "b", f1=3.1, time="2024-05-02T08:00:00Z", bridge="B1", seed=1)
    doc = json.loads((b / "result.json").read_text())
    del doc["parameters"]["EI_7"], doc["uncertainty"]["parameters"]["EI_7"]
    (b / "result.json").write_text(json.dumps(doc))
    c = write_result(tmp_path / "c", f1=2.9, time="2024-04-30T08:00:00Z", bridge="B1", seed=2)
    other = write_result(tmp_path / "o", f1=9.0, bridge="B2", seed=3)
    with Store(store_url) as st:
        st.add(records_from_path(a) + records_from_path(b) + records_from_path(c) + records_from_path(other))
        cols = st.columns("B1", ["f1_hz", "EI_7"])
        np.testing.assert_allclose(cols["f1_hz"]["value"], [2.9, 3.0, 3.1])  # by time, B2 not mixed in
        assert cols["f1_hz"]["have"].tolist() == [True, True, True]
        assert cols["EI_7"]["have"].tolist() == [True, True, False]
        assert np.isnan(cols["EI_7"]["value"][2])
        assert cols["time64"].tolist() == cols["time"]
        s = st.series("B1", ["f1_hz", "EI_7"])
        kept = complete_rows(cols, ["f1_hz", "EI_7"])
        assert s["time"] == kept["time"] == [dt.datetime(2024, 4, 30, 8), dt.datetime(2024, 5, 1, 8)]
        for q in ("f1_hz", "EI_7"):
            for k in ("value", "lo", "hi", "std_log"):
                np.testing.assert_array_equal(s[q][k], kept[q][k])


def test_hashes_are_the_files_sha256_or_the_results_own(tmp_path):
    a = write_result(tmp_path / "a", bridge="B")
    (rec,) = records_from_path(a)
    assert rec.run_hash == hashlib.sha256((a / "run.csv").read_bytes()).hexdigest()
    cfg = json.loads((a / "result.json").read_text())["config"]
    assert (
        rec.config_hash
        == hashlib.sha256(json.dumps(cfg, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    )
    b = write_result(tmp_path / "b", bridge="B", hashes={"run": "r" * 64, "config": "c" * 64})
    (rec,) = records_from_path(b)
    assert (rec.run_hash, rec.config_hash) == ("r" * 64, "c" * 64)


def test_reverse_crossings_are_stored_in_the_bridges_frame(tmp_path):
    ei = [1e10 * (j + 1) for j in range(7)]
    (rec,) = records_from_path(write_result(tmp_path / "r", ei=ei, direction=-1, bridge="B"))
    q = {x.name: x.value for x in rec.quantities}
    assert [q[f"EI_{j + 1}"] for j in range(7)] == ei[::-1]


@pytest.mark.parametrize("bad", [True, 0, 2, "1"])
def test_a_direction_that_is_not_1_or_minus_1_is_refused(tmp_path, bad):
    """JSON ``true`` equals 1 in Python, but a crossing.json saying ``"direction": true`` is bad
    input, as ``vbisi batch --joint`` already says (app.batch)."""
    with pytest.raises(InputError, match="direction"):
        records_from_path(write_result(tmp_path / "r", direction=bad, bridge="B"))


def test_a_failed_write_leaves_nothing(tmp_path, store_url):
    good = records_from_path(write_result(tmp_path / "a", bridge="B"))
    bad = records_from_path(write_result(tmp_path / "b", bridge="B", seed=1))
    import dataclasses

    from vbisi.monitor.store import Quantity

    # two rows for one (crossing, quantity) violate the results' unique key mid-transaction
    dup = dataclasses.replace(bad[0], quantities=(*bad[0].quantities, Quantity("d1", "parameter", 1.0)))
    with Store(store_url) as st:
        with pytest.raises(Exception):  # noqa: B017 - the driver's IntegrityError
            st.add([*good, dup])
        assert st.bridges() == []  # the whole batch rolled back, bridges included
        assert st.add(good) == (1, 0)


def test_batch_folder_and_upgrade_from_version_1(tmp_path, store_url):
    batch = tmp_path / "batch"
    for i in range(3):
        write_result(batch / f"run{i}", time=f"2024-06-0{i + 1}", seed=i)
    path = store_url
    with Store(path, target_version=1) as old:
        assert old.version == 1
        assert old.add(records_from_path(batch, bridge="B")) == (3, 0)
    from sqlalchemy import create_engine, inspect

    eng = create_engine(_url(path))
    assert "direction" not in {c["name"] for c in inspect(eng).get_columns("crossings")}
    eng.dispose()
    with Store(path) as st:  # opening migrates to the current version, keeping the rows
        assert st.version == SCHEMA_VERSION
        (row,) = st.bridges()
        assert row["crossings"] == 3 and row["sessions"] == 1
        s = st.series("B", ["f1_hz"])
        assert len(s["time"]) == 3
        assert st.add(records_from_path(batch, bridge="B")) == (0, 3)


def test_bad_input_names_the_problem(tmp_path):
    with pytest.raises(InputError, match=r"no result\.json"):
        records_from_path(tmp_path)
    f = write_result(tmp_path / "a")
    with pytest.raises(InputError, match="bridge"):
        records_from_path(f)
    (f / "crossing.json").write_text(json.dumps({"time": "yesterday"}))
    with pytest.raises(InputError, match="ISO 8601"):
        records_from_path(f, bridge="B")
    (f / "crossing.json").write_text(json.dumps({"time": "2024-01-01", "colour": 1}))
    with pytest.raises(InputError, match="colour"):
        records_from_path(f, bridge="B")
    with pytest.raises(InputError, match="no such store"):
        Store(tmp_path / "missing.sqlite", create=False)
