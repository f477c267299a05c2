"""The store's reads: an SQLite file through sqlite3 and through the engine give the same answers."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from test_monitor_store import make_store_url, write_result
from vbisi.io.ingest import records_from_path
from vbisi.monitor import store as store_mod
from vbisi.monitor.store import Store


@pytest.fixture(scope="module")
def mixed_store(tmp_path_factory):
    """Two bridges whose crossings interleave in time and id, one crossing lacking EI_7, one not
    converged, temperatures on some; an SQLite file at the current schema version."""
    root = tmp_path_factory.mktemp("reads")
    recs = []
    for i in range(12):
        bridge = "B1" if i % 3 else "B2"
        f = write_result(
            root / f"c{i:02d}",
            f1=3.0 + 0.01 * i,
            ei=[5e10 + 1e8 * (i + j) for j in range(7)],
            time=f"2024-05-{1 + (7 * i) % 28:02d}T{i:02d}:30:00.25+00:00",
            temperature=None if i % 4 == 0 else 10.0 + i,
            bridge=bridge,
            seed=i,
        )
        doc = json.loads((f / "result.json").read_text())
        if i == 5:
            del doc["parameters"]["EI_7"], doc["uncertainty"]["parameters"]["EI_7"]
        if i == 7:
            doc["converged"] = False
        (f / "result.json").write_text(json.dumps(doc))
        recs += records_from_path(f)
    path = root / "store.sqlite"
    with Store(path) as st:
        assert st.add(recs) == (12, 0)
    return path


def _same(a, b, where=""):
    """Equal values and types, arrays by dtype, shape and bits (NaN equal to NaN)."""
    assert type(a) is type(b), where
    if isinstance(a, dict):
        assert list(a) == list(b), where
        for k in a:
            _same(a[k], b[k], f"{where}/{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), where
    else:
        assert a == b, where


def _reads(st: Store) -> dict:
    names = [*st.quantities("B1"), "nope"]
    return {
        "bridges": st.bridges(),
        "quantities": st.quantities("B1"),
        "columns": st.columns("B1", names, covariance=True),
        "unconverged": st.columns("B1", ["f1_hz", "EI_7"], converged_only=False, fields=("value", "hi")),
        "empty": st.columns("nowhere", ["f1_hz"], covariance=True),
        "series": st.series("B2", ["f1_hz", "EI_1"]),
    }


def test_sqlite_file_reads_equal_the_engines(mixed_store):
    # a file path at the current schema version is read by the standard library's sqlite3, its
    # sqlite:/// URL by SQLAlchemy's engine: the same rows, order, types and NaNs
    with Store(mixed_store, create=False) as fast, Store(f"sqlite:///{mixed_store}", create=False) as eng:
        assert fast._engine is None and eng._engine is not None  # the two paths are taken
        a, b = _reads(fast), _reads(eng)
        assert fast._engine is None  # reading made no engine
    _same(a, b)
    cols = a["columns"]
    assert len(cols["time"]) == 7  # B1's converged crossings
    assert cols["EI_7"]["have"].sum() == 6 and not cols["nope"]["have"].any()
    assert cols["time64"].tolist() == cols["time"]
    assert cols["time"][0].microsecond == 250000
    assert len(a["unconverged"]["time"]) == 8
    assert np.isnan(a["unconverged"]["f1_hz"]["lo"]).all()  # a field not read is NaN


def test_many_quantities_are_read_in_chunks(mixed_store, monkeypatch):
    # Store.columns joins COLUMNS_CHUNK quantities a query: smaller chunks, the same columns
    with Store(mixed_store, create=False) as st:
        names = st.quantities("B1")
        whole = st.columns("B1", names, covariance=True)
        monkeypatch.setattr(store_mod, "COLUMNS_CHUNK", 2)
        _same(st.columns("B1", names, covariance=True), whole)


def test_an_old_store_is_migrated_and_a_current_one_written_through_a_lazy_engine(tmp_path):
    a = write_result(tmp_path / "a", bridge="B")
    b = write_result(tmp_path / "b", bridge="B", time="2024-05-02T08:00:00Z", seed=1)
    path = tmp_path / "s.sqlite"
    with Store(path, target_version=1) as old:
        old.add(records_from_path(a))
    with Store(path) as st:  # version 1: opened (and migrated) by the engine
        assert st._engine is not None and st.version == store_mod.SCHEMA_VERSION
    with Store(path) as st:  # now current: read by sqlite3, written by an engine made for it
        assert st._engine is None
        assert st.add(records_from_path(b)) == (1, 0) and st._engine is not None
        assert st.bridge("B")["crossings"] == 2


@pytest.mark.parametrize("kind", ["sqlite", "postgresql"])
def test_reads_on_any_store(mixed_store, tmp_path, kind):
    # the same SQL text through SQLAlchemy on PostgreSQL (skipped unless VBISI_TEST_POSTGRES_URL)
    gen = make_store_url(kind, tmp_path)
    url = next(gen)
    try:
        with Store(mixed_store, create=False) as src, Store(url) as st:
            recs = []
            for folder in sorted(mixed_store.parent.glob("c*")):
                recs += records_from_path(folder)
            st.add(recs)
            a, b = _reads(src), _reads(st)
        for key in ("bridges", "quantities"):
            assert a[key] == b[key]
        for key in ("columns", "unconverged", "series"):
            for q in ("f1_hz", "EI_7", "EI_1"):
                if q in a[key]:
                    for f in ("value", "std_log", "hi"):
                        np.testing.assert_array_equal(a[key][q][f], b[key][q][f])
            assert a[key]["time"] == b[key]["time"]
            np.testing.assert_array_equal(a[key]["temperature"], b[key]["temperature"])
    finally:
        gen.close()


def test_trend_and_check_import_neither_sqlalchemy_nor_the_numerical_stack(mixed_store):
    # the monitor's read commands on an SQLite file load NumPy and vbisi's monitor modules only:
    # SQLAlchemy (~0.3-0.6 s of import), SciPy (scipy.stats alone 1-2.5 s), matplotlib, numba,
    # Dask and the identification stack stay out
    heavy = ("sqlalchemy", "scipy", "matplotlib", "numba", "dask", "tqdm")
    ours = (
        "vbisi.inverse.identify",
        "vbisi.model.simulation",
        "vbisi.inverse.objective",
        "vbisi.inverse.kalman",
        "vbisi.present.plots",
    )
    code = (
        "import sys; from vbisi.cli.commands import main; rc = main(sys.argv[1:]); "
        f"bad = sorted({{m.split('.')[0] for m in sys.modules if m.split('.')[0] in {heavy!r}}} | "
        f"{{m for m in sys.modules if m in {ours!r}}}); "
        "print('IMPORTED', bad, file=sys.stderr); sys.exit(rc or (3 if bad else 0))"
    )
    store = str(mixed_store)
    for argv in (
        ["monitor", "check", store, "--bridge", "B1", "--baseline", "2024-05-01..2024-05-15", "--json"],
        ["monitor", "trend", store, "--bridge", "B1", "--json"],
        ["monitor", "list", store],
    ):
        out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True)
        assert out.returncode == 0, (argv[1], out.stderr[-2000:])
