"""Property-based bad input (issue 12): malformed scenario, identification, run, session and
result files, and unwritable outputs, through every command.

Each strategy family below turns one valid file (a small simulated crossing: the paper's
vehicle on a 10 m, 3-element bridge, ~1,400 rows) into a bad one: a value of the wrong type,
NaN, an infinity or a huge number, a missing or an extra key or column, a truncated or a binary
file. Every example runs the real command (``vbisi.cli.commands.main``) and must give exit status 2,
exactly one line on stderr naming the bad file, no traceback, and nothing new in ``--out``.
The valid inputs are never identified for long: every family makes its file bad, and the
identification budget of the base file is 5 evaluations.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import shutil
import string
import tempfile
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import small_scenario_text
from vbisi.cli.commands import main
from vbisi.errors import InputError
from vbisi.io.config import load_identification, load_scenario
from vbisi.io.sessions import load_session_spec
from vbisi.io.templates import identification_template

SETTINGS = settings(
    max_examples=6, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True, database=None
)

# words that are valid values of some string key: never used as "wrong" text
VALID_WORDS = {
    "auto",
    "none",
    "direct",
    "kalman",
    "least-squares",
    "nelder-mead",
    "multistart",
    "differential-evolution",
    "iso8608",
    "smooth",
    "file",
    *string.ascii_uppercase[:8],
}
NONFINITE_OR_HUGE = [math.nan, math.inf, -math.inf, 1e300, -1e300, 1e160, 1e21, -1e21]


# --------------------------------------------------------------------------------------------
# the valid base files
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad_input")
    text = small_scenario_text()
    (root / "scenario.toml").write_text(text)
    sim = root / "sim"
    argv = ["simulate", str(root / "scenario.toml"), "--out", str(sim), "--raw", "--quiet"]
    assert main(argv) == 0
    sc = load_scenario(root / "scenario.toml")
    id_text = identification_template(sc.vehicle, sc.beam).replace(
        "max_evaluations = 20000", "max_evaluations = 5"
    )
    (root / "id.toml").write_text(id_text)
    res = root / "result"
    argv = ["identify", str(sim / "run.csv"), "--config", str(root / "id.toml"), "--out", str(res), "--quiet"]
    assert main(argv) == 0
    return {
        "root": root,
        "scenario": tomllib.loads(text),
        "identification": tomllib.loads(id_text),
        "run": sim / "run.csv",
        "sim": sim,
        "id": root / "id.toml",
        "result": res,
        "required": {
            "scenario": _required(tomllib.loads(text), load_scenario, root),
            "identification": _required(tomllib.loads(id_text), load_identification, root),
            "session": _required(tomllib.loads((sim / "session.toml").read_text()), load_session_spec, sim),
        },
    }


def _required(data: dict, loader, folder: Path) -> list[tuple[str, str]]:
    """The (section, key) pairs whose deletion the loader rejects."""
    out = []
    for section, table in data.items():
        if not isinstance(table, dict):
            continue
        for key in table:
            trial = {s: dict(t) if isinstance(t, dict) else t for s, t in data.items()}
            del trial[section][key]
            path = folder / ".required-probe.toml"
            path.write_text(dump_toml(trial))
            try:
                loader(path)
            except InputError:
                out.append((section, key))
            finally:
                path.unlink()
    assert out
    return out


# --------------------------------------------------------------------------------------------
# TOML
# --------------------------------------------------------------------------------------------


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def dump_toml(data: dict) -> str:
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for section, table in data.items():
        if isinstance(table, dict):
            lines.append(f"[{section}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


_text = st.text(alphabet=string.ascii_letters + " -_.", min_size=0, max_size=6).filter(
    lambda s: s.strip().lower() not in {w.lower() for w in VALID_WORDS}
)


def _wrong_type(value):
    """Values of another type than ``value``'s."""
    if isinstance(value, bool):
        return st.one_of(
            _text, st.integers(-3, 3), st.floats(allow_nan=False), st.lists(st.integers(), max_size=2)
        )
    # (an int may stand for a float, and some number keys take false for "none": neither here)
    if isinstance(value, int):
        return st.one_of(_text, st.just(True), st.lists(_text, min_size=1, max_size=3), st.just({"v": 1}))
    if isinstance(value, float):
        return st.one_of(_text, st.just(True), st.lists(_text, min_size=1, max_size=3), st.just({"v": 1.0}))
    if isinstance(value, str):  # (some string keys take numbers too: no number here)
        return st.one_of(st.booleans(), st.just({"v": 1}), st.lists(st.booleans(), min_size=1, max_size=2))
    if isinstance(value, list):
        return st.one_of(_text, st.booleans(), st.lists(_text, min_size=1, max_size=3), st.just([]))
    raise TypeError(value)


TOML_FAMILIES = [
    "wrong-type",
    "non-finite-or-huge",
    "negative",
    "missing-key",
    "missing-section",
    "extra-key",
    "extra-section",
    "section-not-a-table",
    "truncated",
    "binary",
    "invalid-toml",
]
CSV_FAMILIES = [
    "not-a-number",
    "non-finite-or-huge",
    "missing-column",
    "duplicate-column",
    "ragged-row",
    "truncated",
    "binary",
    "header-only",
    "empty",
    "time-not-increasing",
]
JSON_FAMILIES = ["json-missing-key", "json-wrong-type", "json-truncated", "json-binary", "json-not-object"]


@st.composite
def bad_toml(draw, data: dict, required: list[tuple[str, str]], family: str):
    """(family, description, file bytes) of a malformed TOML file."""
    data = {s: dict(t) for s, t in data.items()}
    keys = [(s, k) for s, t in data.items() for k in t]
    if family == "wrong-type":
        s, k = draw(st.sampled_from(keys))
        data[s][k] = draw(_wrong_type(data[s][k]))
        return family, f"{s}.{k}", dump_toml(data).encode()
    if family in ("non-finite-or-huge", "negative"):
        numeric = [
            (s, k)
            for s, k in keys
            if isinstance(data[s][k], int | float) and not isinstance(data[s][k], bool)
        ]
        if family == "negative":  # physical quantities that must be > 0 (or >= 0)
            numeric = [(s, k) for s, k in numeric if (s, k) in required and data[s][k] > 0]
        s, k = draw(st.sampled_from(numeric))
        if family == "negative":
            value = -float(data[s][k])
        elif isinstance(data[s][k], int):
            value = draw(st.sampled_from([*NONFINITE_OR_HUGE, 10**21, -(10**21)]))
        else:
            value = draw(st.sampled_from(NONFINITE_OR_HUGE))
        data[s][k] = value
        return family, f"{s}.{k}={value!r}", dump_toml(data).encode()
    if family == "missing-key":
        s, k = draw(st.sampled_from(required))
        del data[s][k]
        return family, f"{s}.{k}", dump_toml(data).encode()
    if family == "missing-section":
        s = draw(st.sampled_from(sorted({s for s, _ in required})))
        del data[s]
        return family, s, dump_toml(data).encode()
    if family == "extra-key":
        s = draw(st.sampled_from(list(data)))
        k = "zz" + draw(st.text(alphabet=string.ascii_lowercase, min_size=1, max_size=5))
        data[s][k] = draw(st.one_of(st.integers(), _text))
        return family, f"{s}.{k}", dump_toml(data).encode()
    if family == "extra-section":
        s = "zz" + draw(st.text(alphabet=string.ascii_lowercase, min_size=1, max_size=5))
        data[s] = {"a": 1}
        return family, f"[{s}]", dump_toml(data).encode()
    if family == "section-not-a-table":
        s = draw(st.sampled_from(sorted({s for s, _ in required})))
        data[s] = draw(st.one_of(st.integers(), _text, st.lists(st.integers(), max_size=2)))
        return family, f"[{s}]", dump_toml(data).encode()
    text = dump_toml(data)
    if family == "truncated":  # cut before the last required key's line: that key is lost
        last = max(text.index(f"\n{k} = ", text.index(f"[{s}]")) for s, k in required)
        cut = draw(st.integers(0, last))
        return family, f"cut at {cut}/{len(text)}", text[:cut].encode()
    if family == "binary":
        blob = draw(st.binary(min_size=1, max_size=200))
        return family, f"{len(blob)} bytes", b"\x00\xff" + blob
    # invalid TOML: a line that is not key = value
    junk = draw(st.sampled_from(["= 1", "[", "a = ", "a = [1,", 'a = "x', "[[", "ms == 1", "k = 1 2"]))
    at = draw(st.integers(0, text.count("\n")))
    lines = text.splitlines()
    lines.insert(at, junk)
    return family, f"{junk!r} at line {at + 1}", ("\n".join(lines) + "\n").encode()


# --------------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------------

_not_number = st.text(alphabet=string.ascii_letters + "_:;", min_size=1, max_size=6).filter(
    lambda s: s.lower() not in ("nan", "inf", "infinity", "e")
)


@st.composite
def bad_csv(draw, text: str, required: tuple[str, ...], huge: dict[str, list[str]], family: str):
    """(family, description, file bytes) of a malformed numeric CSV file."""
    lines = text.splitlines()
    header = lines[0].split(",")
    n = len(lines) - 1
    if family in ("not-a-number", "non-finite-or-huge"):
        col = draw(st.sampled_from(sorted(huge) if family == "non-finite-or-huge" else list(required)))
        row = draw(st.integers(1, n))
        value = draw(_not_number) if family == "not-a-number" else draw(st.sampled_from(huge[col]))
        cells = lines[row].split(",")
        cells[header.index(col)] = value
        lines[row] = ",".join(cells)
        return family, f"{col} row {row} = {value!r}", ("\n".join(lines) + "\n").encode()
    if family == "missing-column":
        col = draw(st.sampled_from(list(required)))
        i = header.index(col)
        out = [",".join(c for j, c in enumerate(line.split(",")) if j != i) for line in lines]
        return family, col, ("\n".join(out) + "\n").encode()
    if family == "duplicate-column":
        col = draw(st.sampled_from(list(required)))
        other = draw(st.sampled_from([h for h in header if h != col]))
        lines[0] = ",".join(col if h == other else h for h in header)
        return family, f"{other} -> {col}", ("\n".join(lines) + "\n").encode()
    if family == "ragged-row":
        row = draw(st.integers(1, n))
        extra = draw(st.booleans())
        lines[row] = lines[row] + ",0" if extra else lines[row].rsplit(",", 1)[0]
        return family, f"row {row} {'+1' if extra else '-1'}", ("\n".join(lines) + "\n").encode()
    if family == "truncated":  # inside the crossing: the run does not reach the far end
        cut = draw(st.integers(len(lines[0]) + 1, int(0.8 * len(text))))
        return family, f"cut at {cut}/{len(text)}", text[:cut].encode()
    if family == "binary":
        blob = draw(st.binary(min_size=0, max_size=200))
        return family, f"{len(blob)} bytes", lines[0].encode() + b"\n\x00\xfe" + blob
    if family == "header-only":
        return family, "", (lines[0] + "\n").encode()
    if family == "empty":
        return family, "", b""
    row = draw(st.integers(2, n))  # time-not-increasing: two rows swapped
    lines[row - 1], lines[row] = lines[row], lines[row - 1]
    return family, f"rows {row - 1} and {row} swapped", ("\n".join(lines) + "\n").encode()


# --------------------------------------------------------------------------------------------
# the check
# --------------------------------------------------------------------------------------------

SEEN: dict[str, set[str]] = {}


def _tree(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")) if folder.exists() else []


def check_rejected(argv: list, bad: Path | tuple[Path, ...], out: Path, label: str) -> None:
    """Exit 2, one stderr line naming ``bad`` (or one of them), no traceback, nothing new in ``out``."""
    before = _tree(out)
    err, std = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        code = main([str(a) for a in argv])
    lines = err.getvalue().splitlines()
    assert code == 2, (label, code, err.getvalue()[-2000:])
    assert len(lines) == 1, (label, lines)
    assert lines[0].startswith("vbisi: error: ") and "Traceback" not in lines[0], (label, lines)
    assert any(str(b) in lines[0] for b in (bad if isinstance(bad, tuple) else (bad,))), (label, lines[0])
    assert _tree(out) == before, (label, _tree(out))
    family = label.split(":", 1)[0]
    SEEN.setdefault(family, set()).add(label)


@contextlib.contextmanager
def workdir(base):
    d = Path(tempfile.mkdtemp(dir=base["root"]))
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


def _out(d: Path, existing: bool) -> Path:
    out = d / "out"
    if existing:
        out.mkdir()
        (out / "keep.txt").write_text("keep")
    return out


# --------------------------------------------------------------------------------------------
# the properties
# --------------------------------------------------------------------------------------------


@SETTINGS
@pytest.mark.parametrize("family", TOML_FAMILIES)
@given(data=st.data(), existing=st.booleans())
def test_bad_scenario_files(base, family, data, existing):
    family, what, blob = data.draw(bad_toml(base["scenario"], base["required"]["scenario"], family))
    with workdir(base) as d:
        bad = d / "scenario.toml"
        bad.write_bytes(blob)
        check_rejected(
            ["simulate", bad, "--out", _out(d, existing)], bad, d / "out", f"scenario {family}: {what}"
        )


@SETTINGS
@pytest.mark.parametrize("family", TOML_FAMILIES)
@given(data=st.data(), command=st.sampled_from(["identify", "batch"]), existing=st.booleans())
def test_bad_identification_files(base, family, data, command, existing):
    family, what, blob = data.draw(
        bad_toml(base["identification"], base["required"]["identification"], family)
    )
    with workdir(base) as d:
        bad = d / "id.toml"
        bad.write_bytes(blob)
        argv = [command, base["run"], "--config", bad, "--out", _out(d, existing), "--quiet"]
        check_rejected(argv, bad, d / "out", f"identification {family}: {command} {what}")


RUN_REQUIRED = ("t", "x1", "x2", "acc_s1", "acc_s2", "acc_u1", "acc_u2")
RUN_HUGE = {
    **{c: ["nan", "inf", "-inf", "1e300", "-1e160", "1e20", "600", "-491"] for c in RUN_REQUIRED[3:]},
    "x1": ["nan", "inf", "1e300", "-1e7"],
    "x2": ["nan", "-inf", "1e300", "1e7"],
    "t": ["nan", "inf", "1e300", "-1e300"],
}


@SETTINGS
@pytest.mark.parametrize("family", CSV_FAMILIES)
@given(data=st.data(), existing=st.booleans())
def test_bad_run_files(base, family, data, existing):
    family, what, blob = data.draw(bad_csv(base["run"].read_text(), RUN_REQUIRED, RUN_HUGE, family))
    with workdir(base) as d:
        bad = d / "run.csv"
        bad.write_bytes(blob)
        argv = ["identify", bad, "--config", base["id"], "--out", _out(d, existing), "--quiet"]
        check_rejected(argv, bad, d / "out", f"run {family}: {what}")


ACC_HUGE = ["nan", "inf", "-inf", "1e300", "1e160", "-600", "1e20"]
SESSION_CASES = [("session.toml", f) for f in TOML_FAMILIES] + [
    (name, f) for name in ("acc_body_front.csv", "acc_axle_rear.csv") for f in CSV_FAMILIES
]


@settings(SETTINGS, max_examples=4)
@pytest.mark.parametrize(("which", "family"), SESSION_CASES)
@given(data=st.data(), existing=st.booleans())
def test_bad_session_files(base, which, family, data, existing):
    sim = base["sim"]
    if which == "session.toml":
        spec = tomllib.loads((sim / "session.toml").read_text())
        family, what, blob = data.draw(bad_toml(spec, base["required"]["session"], family))
    else:
        text = (sim / which).read_text()
        huge = {c: ACC_HUGE for c in ("ax", "ay", "az")} | {"t": ["nan", "inf"]}
        family, what, blob = data.draw(bad_csv(text, ("t", "ax", "ay", "az"), huge, family))
        if family == "truncated":  # a cut log: keep under half of it, so that no crossing is in it
            blob = blob[: max(len(text.splitlines()[0]) + 1, len(blob) // 3)]
    with workdir(base) as d:
        session = d / "session"
        shutil.copytree(sim, session, ignore=shutil.ignore_patterns("run.csv", "truth.json"))
        bad = session / which
        bad.write_bytes(blob)
        argv = ["preprocess", session / "session.toml", "--out", _out(d, existing), "--quiet"]
        # a log cut short may instead leave the session without what it needs (a stationary
        # segment, a crossing): that message names the session file
        names = (bad, session / "session.toml") if family == "truncated" else bad
        check_rejected(argv, names, d / "out", f"session {family}: {which} {what}")


def _bad_json(draw, doc: dict, family: str):
    if family == "json-missing-key":
        # the report needs the parameters (the other keys are optional to it, and null is NaN):
        # remove them, or replace one by text
        k = draw(
            st.sampled_from(["parameters", "parameters.*", *(f"parameters.{p}" for p in doc["parameters"])])
        )
        if k == "parameters":
            doc = {key: v for key, v in doc.items() if key != k}
        elif k == "parameters.*":
            doc = {**doc, "parameters": {}}
        else:
            doc = {**doc, "parameters": {**doc["parameters"], k.split(".")[1]: "missing"}}
        return family, k, json.dumps(doc).encode()
    if family == "json-wrong-type":
        k = draw(
            st.sampled_from(["parameters", "bridge_frequencies_hz", "objective", "start", "evaluations"])
        )
        doc = {**doc, k: draw(st.one_of(_text, st.lists(_text, min_size=1, max_size=2), st.just({"a": "b"})))}
        if k == "parameters" and isinstance(doc[k], dict):
            doc[k] = {"d1": "x"}
        return family, k, json.dumps(doc).encode()
    text = json.dumps(doc)
    if family == "json-truncated":
        cut = draw(st.integers(0, len(text) - 2))
        return family, f"cut at {cut}", text[:cut].encode()
    if family == "json-binary":
        return family, "", b"\xff\x00" + draw(st.binary(max_size=100))
    return (
        family,
        "",
        json.dumps(draw(st.one_of(st.lists(st.integers(), max_size=3), st.integers(), _text))).encode(),
    )


RESULT_CASES = [("result.json", f) for f in JSON_FAMILIES] + [
    (name, f) for name in ("road.csv", "bridge.csv") for f in CSV_FAMILIES
]


@settings(SETTINGS, max_examples=4)
@pytest.mark.parametrize(("which", "family"), RESULT_CASES)
@given(data=st.data())
def test_bad_result_files(base, which, family, data):
    res = base["result"]
    if which == "result.json":
        family, what, blob = _bad_json(data.draw, json.loads((res / "result.json").read_text()), family)
    else:
        required = ("x", "R1", "R2") if which == "road.csv" else ("t", "y_mid")
        huge = {c: ["nan", "inf", "-inf"] for c in required}
        family, what, blob = data.draw(bad_csv((res / which).read_text(), required, huge, family))
    with workdir(base) as d:
        folder = d / "result"
        shutil.copytree(res, folder)
        bad = folder / which
        bad.write_bytes(blob)
        out = d / "report.html"
        check_rejected(["report", folder, "--out", out], bad, d, f"result {family}: {which} {what}")
        assert not out.exists()


COMMANDS = {
    "simulate": lambda b, out: ["simulate", b["root"] / "scenario.toml", "--out", out],
    "identify": lambda b, out: ["identify", b["run"], "--config", b["id"], "--out", out],
    "batch": lambda b, out: ["batch", b["run"], "--config", b["id"], "--out", out],
    "validate": lambda b, out: ["validate", "--only", "direct-noise-free", "--out", out],
    "demo": lambda b, out: ["demo", "--out", out],
    "preprocess": lambda b, out: ["preprocess", b["sim"] / "session.toml", "--out", out],
    "bridge-frequency": lambda b, out: ["bridge-frequency", b["sim"] / "bridge_acc.csv", "--out", out],
    "report": lambda b, out: ["report", b["result"], "--out", out],
}


@settings(SETTINGS, max_examples=20)
@given(command=st.sampled_from(sorted(COMMANDS)), below=st.booleans())
def test_unwritable_outputs(base, command, below):
    """--out below a file, or a file where a folder is needed (for report: a folder)."""
    with workdir(base) as d:
        blocker = d / "blocker"
        blocker.write_text("x")
        if below:
            out = blocker / "sub" / ("report.html" if command == "report" else "out")
        else:
            out = d if command == "report" else blocker
        label = f"out {'below-a-file' if below else 'wrong-kind'}: {command}"
        check_rejected(COMMANDS[command](base, out), blocker if below else out, d, label)
        assert blocker.read_text() == "x"


def test_zz_count_the_distinct_bad_inputs():
    """The distinct bad inputs the properties above exercised (printed; >= 150 in a full run)."""
    if not SEEN:
        pytest.skip("run with the properties above")
    if os.environ.get("PYTEST_XDIST_WORKER"):
        # xdist spreads the properties over workers: this process saw only some of them.
        pytest.skip("count in one process: python -m pytest tests/test_bad_input.py -n 0 -s")
    total = sum(len(v) for v in SEEN.values())
    print(f"\n{total} distinct bad inputs in {len(SEEN)} families:")
    for family, labels in sorted(SEEN.items()):
        print(f"  {family}: {len(labels)}")
    if len(SEEN) >= 6:  # all the properties ran in this process
        assert total >= 150
