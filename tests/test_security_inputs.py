"""Issue 26, input files: where they may be, what an error echoes, what they may be.

- Files named by a ``session.toml``, a scenario or an identification file resolve inside that
  file's folder (no absolute path, no ``..`` or symbolic link out of it) unless
  ``VBISI_ALLOW_OUTSIDE=1`` (docs/interface.md, "Input files").
- Error messages quote at most a short, sanitised excerpt of file content.
- Only regular files are read (a device or FIFO is refused at once).
- Sampling rates that cannot resolve the vehicle/bridge band, and clocks in ms or µs, are refused
  before any work.
- Run and log files have a stated row limit (tested with a small configured limit; the big case
  is in the slow stage), and a UTF-8 BOM is accepted in every TOML file.

Every bad case goes through the real command and checks: exit 2, one line on stderr, nothing
of the outside file's content echoed, and the file tree outside ``--out`` unchanged.
"""

from __future__ import annotations

import csv
import io
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from vbisi.app.workflows import simulate_scenario
from vbisi.cli.commands import _preset_text, main
from vbisi.cli.field import write_raw
from vbisi.io.config import parse_scenario
from vbisi.io.files import RUN_REQUIRED, write_csv

SECRET = "TOPSECRET-root:*:19000:0:99999:7:::"
ROLE_FILES = {
    "body_front": "acc_body_front.csv",
    "body_rear": "acc_body_rear.csv",
    "axle_front": "acc_axle_front.csv",
    "axle_rear": "acc_axle_rear.csv",
}


# ---------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``root`` with its size and modification time (what must not change)."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_symlink() or not p.is_file():
            continue
        st = p.stat()
        out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


def _fails(capsys, argv: list[str], *fragments: str, root: Path | None = None) -> str:
    """Run ``vbisi argv``: exit 2, one line naming ``fragments``, no secret, tree unchanged."""
    before = _tree(root) if root is not None else None
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    line = lines[0]
    assert "Traceback" not in err
    assert SECRET not in line and "TOPSECRET" not in line, line
    assert "\x1b" not in line
    for frag in fragments:
        assert frag in line, line
    if root is not None:
        assert _tree(root) == before
    return line


def _rows(path: Path) -> list[list[str]]:
    with path.open() as fh:
        return list(csv.reader(fh))


def _write_rows(path: Path, rows: list[list[str]]) -> None:
    with path.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)


def _set_sensor(session: Path, key: str, value: str) -> None:
    """Name ``value`` as ``[sensors] key`` of the session file (added when absent)."""
    p = session / "session.toml"
    lines = p.read_text().splitlines()
    quoted = '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    i0 = lines.index(next(line for line in lines if line.startswith("[sensors]")))
    for i, line in enumerate(lines):
        if line.split("=")[0].strip() == key:
            lines[i] = f"{key} = {quoted}"
            break
    else:
        lines.insert(i0 + 1, f"{key} = {quoted}")
    p.write_text("\n".join(lines) + "\n")


def _preprocess(session: Path, tmp: Path) -> list[str]:
    return ["preprocess", str(session / "session.toml"), "--out", str(tmp / "out")]


@pytest.fixture(scope="module")
def raw_dir(tmp_path_factory):
    crossing = simulate_scenario(parse_scenario(tomllib.loads(_preset_text("paper"))))
    out = tmp_path_factory.mktemp("raw")
    write_raw(out, crossing, seed=7)
    return out


@pytest.fixture
def work(raw_dir, tmp_path):
    """``tmp_path/session`` (a fresh copy of the synthesised session) and a secret file beside it."""
    import shutil

    shutil.copytree(raw_dir, tmp_path / "session")
    (tmp_path / "secret.csv").write_text(SECRET + "\n1,2\n3,4\n")
    return tmp_path


# ---------------------------------------------------------------------------------------------
# Item 5: files named by a session, a scenario or a configuration stay inside its folder
# ---------------------------------------------------------------------------------------------

OUTSIDE = ["absolute", "dotdot", "deep_dotdot", "symlink", "symlinked_folder", "proc"]


def _outside_name(kind: str, work: Path) -> str:
    session = work / "session"
    if kind == "absolute":
        return str(work / "secret.csv")
    if kind == "dotdot":
        return "../secret.csv"
    if kind == "deep_dotdot":
        (session / "sub").mkdir(exist_ok=True)
        return "sub/../../secret.csv"
    if kind == "symlink":
        (session / "link.csv").symlink_to(work / "secret.csv")
        return "link.csv"
    if kind == "symlinked_folder":
        (work / "elsewhere").mkdir()
        (work / "elsewhere" / "acc.csv").write_text(SECRET + "\n")
        (session / "logs").symlink_to(work / "elsewhere")
        return "logs/acc.csv"
    assert kind == "proc"
    return "/proc/self/status"


@pytest.mark.parametrize("key", ["body_front", "gps", "bridge", "profiler"])
@pytest.mark.parametrize("kind", OUTSIDE)
def test_session_files_outside_its_folder_are_refused(work, capsys, key, kind):
    _set_sensor(work / "session", key, _outside_name(kind, work))
    line = _fails(capsys, _preprocess(work / "session", work), f"sensors.{key}", root=work)
    assert ("outside this file's folder" in line) or ("an absolute path" in line), line
    assert "VBISI_ALLOW_OUTSIDE=1" in line
    assert not (work / "out").exists()


def test_a_default_bridge_file_that_links_outside_is_refused(work, capsys):
    session = work / "session"
    (session / "bridge_acc.csv").unlink()
    (session / "bridge_acc.csv").symlink_to(work / "secret.csv")
    _fails(capsys, _preprocess(session, work), "sensors.bridge", "outside this file's folder", root=work)


def test_a_name_inside_the_folder_through_dotdot_is_fine(work, monkeypatch):
    from vbisi.io.sessions import load_session_spec

    session = work / "session"
    (session / "sub").mkdir()
    _set_sensor(session, "gps", "sub/../gps.csv")
    spec = load_session_spec(session / "session.toml")
    assert spec.files["gps"].resolve() == (session / "gps.csv").resolve()


def test_an_absolute_path_into_the_folder_is_fine(work):
    from vbisi.io.sessions import load_session_spec

    session = work / "session"
    _set_sensor(session, "gps", str(session / "gps.csv"))
    assert load_session_spec(session / "session.toml").files["gps"] == session / "gps.csv"


def test_outside_files_with_the_users_permission(work, monkeypatch):
    """``VBISI_ALLOW_OUTSIDE=1``: the user's explicit choice; the file is then read."""
    from vbisi.io.sessions import load_session_spec

    session = work / "session"
    other = work / "elsewhere.csv"
    other.write_bytes((session / "gps.csv").read_bytes())
    _set_sensor(session, "gps", str(other))
    monkeypatch.setenv("VBISI_ALLOW_OUTSIDE", "1")
    assert load_session_spec(session / "session.toml").files["gps"] == other


def _scenario(tmp: Path, road_path: str) -> Path:
    data = _preset_text("paper").replace('kind = "iso8608"', 'kind = "file"')
    lines = [ln for ln in data.splitlines() if ln.split("=")[0].strip() not in ("class", "seed", "dx")]
    i = lines.index(next(ln for ln in lines if ln.startswith("[road]")))
    lines.insert(i + 1, f'path = "{road_path}"')
    folder = tmp / "scen"
    folder.mkdir(exist_ok=True)
    p = folder / "scenario.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


@pytest.mark.parametrize("kind", ["absolute", "dotdot", "symlink", "proc"])
def test_scenario_road_path_outside_its_folder_is_refused(tmp_path, capsys, kind):
    (tmp_path / "secret.csv").write_text(SECRET + "\n")
    name = {"absolute": str(tmp_path / "secret.csv"), "dotdot": "../secret.csv", "proc": "/proc/self/status"}
    if kind == "symlink":
        (tmp_path / "scen").mkdir()
        (tmp_path / "scen" / "road.csv").symlink_to(tmp_path / "secret.csv")
    p = _scenario(tmp_path, name.get(kind, "road.csv"))
    assert "road" in tomllib.loads(p.read_text())
    _fails(capsys, ["simulate", str(p), "--out", str(tmp_path / "out")], "road.path", root=tmp_path)
    assert not (tmp_path / "out").exists()


def _identification(tmp: Path, capsys, table: str) -> tuple[Path, Path]:
    """A valid-looking run (7 columns) and an identification file with ``table`` appended."""
    assert main(["scenario", "--preset", "paper", "--identification"]) == 0
    text = capsys.readouterr().out
    folder = tmp / "cfg"
    folder.mkdir()
    cfg = folder / "id.toml"
    cfg.write_text(text + "\n" + table + "\n")
    run = folder / "run.csv"
    t = np.arange(50) * 1e-3
    write_csv(
        run, {"t": t, "x1": -3 + 8.1 * t, "x2": -7.85 + 8.1 * t, **{c: 0 * t for c in RUN_REQUIRED[3:]}}
    )
    return run, cfg


@pytest.mark.parametrize("kind", ["absolute", "dotdot", "symlink"])
def test_bridge_measurement_file_outside_the_config_folder_is_refused(tmp_path, capsys, kind):
    (tmp_path / "f.json").write_text(f'{{"f1_hz": 3.0, "std_hz": 0.01, "note": "{SECRET}"}}')
    name = {"absolute": str(tmp_path / "f.json"), "dotdot": "../f.json", "symlink": "f.json"}[kind]
    run, cfg = _identification(tmp_path, capsys, f'[bridge_measurement]\nfile = "{name}"')
    if kind == "symlink":
        (cfg.parent / "f.json").symlink_to(tmp_path / "f.json")
    argv = ["identify", str(run), "--config", str(cfg), "--out", str(tmp_path / "out")]
    _fails(capsys, argv, "bridge_measurement.file", root=tmp_path)
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------------------------
# Item 5: what an error message quotes of a file
# ---------------------------------------------------------------------------------------------

HEADERS = {
    "wide": ",".join(f"column_{i}" for i in range(200_000)),
    "long_names": ",".join("n" * 500 + str(i) for i in range(300)),
    "escape": "t,\x1b[31mred\x1b[0m,\x07bell",
    "quoted_newline": 't,"a\nb\x1b",' + "z" * 100,
}


@pytest.mark.parametrize("header", list(HEADERS))
@pytest.mark.parametrize("command", ["bridge-frequency", "identify", "sensor"])
def test_echoed_headers_are_short_and_sanitised(tmp_path, work, capsys, header, command):
    text = HEADERS[header] + "\n" + "\n".join(",".join(["1"] * 3) for _ in range(3)) + "\n"
    if command == "sensor":
        p = work / "session" / ROLE_FILES["body_front"]
        p.write_text(text)
        argv = _preprocess(work / "session", work)
    else:
        p = tmp_path / "in.csv"
        p.write_text(text)
        if command == "bridge-frequency":
            argv = ["bridge-frequency", str(p)]
        else:
            cfg = tmp_path / "id.toml"
            cfg.write_text("")
            argv = ["identify", str(p), "--config", str(cfg), "--out", str(tmp_path / "out")]
    line = _fails(capsys, argv, p.name, root=tmp_path)
    assert len(line) < 400 + len(str(p)), len(line)
    if header in ("escape", "quoted_newline"):
        assert "\\x1b" in line
    if header in ("long_names", "quoted_newline"):
        assert "…" in line


@pytest.mark.parametrize(
    "value", ["\x1b]0;pwned\x07", "x" * 5000, "1.0\x00", "\u202e123", "abc\r\ndef"], ids=str.__len__
)
def test_echoed_values_are_short_and_sanitised(tmp_path, capsys, value):
    p = tmp_path / "b.csv"
    p.write_text("t,az\n0," + value.replace("\n", " ") + "\n0.01,1\n", newline="")
    line = _fails(capsys, ["bridge-frequency", str(p)], "b.csv", root=tmp_path)
    assert len(line) < 200 + len(str(p))
    assert all(c.isprintable() for c in line)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("length", '"' + "9" * 5000 + '"'),
        ("length", "[" + ", ".join(["1.0"] * 3000) + "]"),
        ("name", "[" + ", ".join(['"x"'] * 3000) + "]"),
        ("start", '"' + "x" * 5000 + '"'),
    ],
)
def test_echoed_toml_values_are_short(work, capsys, key, value):
    p = work / "session" / "session.toml"
    text = p.read_text()
    bridge = text.index("[bridge]")
    lines = text[bridge:].splitlines()
    lines = [ln for ln in lines if not ln.startswith(f"{key} ")]
    lines.insert(1, f"{key} = {value}")
    p.write_text(text[:bridge] + "\n".join(lines) + "\n")
    line = _fails(capsys, _preprocess(work / "session", work), f"bridge.{key}", root=work)
    assert len(line) < 300 + len(str(p)), len(line)


def test_profiler_header_echo_is_short(work, capsys):
    (work / "session" / "profiler.csv").write_text(",".join(["\x1b[2J" + "h" * 200] * 50) + "\n1,2\n3,4\n")
    line = _fails(capsys, _preprocess(work / "session", work), "profiler.csv", root=work)
    assert len(line) < 400 + len(str(work))


@settings(max_examples=150, deadline=None)
@given(st.text(max_size=300), st.integers(1, 120))
@example("…", 1)  # a text that ends in the mark itself
def test_excerpt_is_short_and_printable(text, limit):
    from vbisi.io.files import excerpt

    out = excerpt(text, limit)
    assert all(c.isprintable() for c in out)
    assert len(out) <= 10 * limit + 1  # an escaped character is at most 10 characters
    if len(text) <= limit and text.isprintable():
        assert out == text
    if len(text) > limit:  # cut: said so
        assert out.endswith("…")
    elif not text.endswith("…"):  # not cut: no mark added (a text of its own ending in … keeps it)
        assert not out.endswith("…")


@settings(max_examples=100, deadline=None)
@given(
    header=st.lists(st.text(min_size=1, max_size=200), min_size=1, max_size=40),
    cell=st.text(max_size=300),
)
def test_garbage_csv_messages_are_short_and_printable(header, cell):
    """Any header and any bad cell: an InputError whose message is short and printable."""
    import tempfile

    from vbisi.errors import InputError
    from vbisi.io.files import read_csv_columns

    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    w.writerow([cell] * len(header))
    w.writerow(["1"] * len(header))
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "g.csv"
        p.write_text(buf.getvalue(), encoding="utf-8", errors="surrogatepass")
        try:
            read_csv_columns(p, ("t", "az"))
        except InputError as exc:
            msg = str(exc).replace(str(p), "")
            assert len(msg) < 400, msg
            assert all(c.isprintable() for c in msg), msg
        except UnicodeEncodeError:  # a lone surrogate cannot be written: no file to read
            pass


# ---------------------------------------------------------------------------------------------
# Item 17 (files): only regular files are read
# ---------------------------------------------------------------------------------------------


def _vbisi(argv: list[str], timeout: float = 60.0) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    src = str(Path(__file__).resolve().parents[1] / "src")
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run(
        [sys.executable, "-m", "vbisi", *argv], capture_output=True, text=True, timeout=timeout, env=env
    )


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/null", "/dev/urandom"])
@pytest.mark.parametrize("command", ["bridge-frequency", "identify", "simulate"])
def test_devices_are_refused(tmp_path, capsys, device, command):
    if not Path(device).exists():
        pytest.skip(f"no {device}")
    argv = {
        "bridge-frequency": ["bridge-frequency", device],
        "identify": ["identify", device, "--config", device, "--out", str(tmp_path / "o")],
        "simulate": ["simulate", device, "--out", str(tmp_path / "o")],
    }[command]
    _fails(capsys, argv, device, "not a regular file", root=tmp_path)


def test_a_device_as_session_sensor_is_refused(work, capsys, monkeypatch):
    monkeypatch.setenv("VBISI_ALLOW_OUTSIDE", "1")  # past the folder check: the device check
    session = work / "session"
    (session / ROLE_FILES["axle_rear"]).unlink()
    (session / ROLE_FILES["axle_rear"]).symlink_to("/dev/zero")  # inside, but a device
    _fails(capsys, _preprocess(session, work), "not a regular file", root=work)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs")
@pytest.mark.parametrize("where", ["bridge-frequency", "identify", "sensor", "session.toml"])
def test_a_fifo_is_refused_at_once(work, where):
    session = work / "session"
    if where == "sensor":
        fifo = session / ROLE_FILES["body_rear"]
        fifo.unlink()
    elif where == "session.toml":
        fifo = session / "session.toml"
        fifo.unlink()
    else:
        fifo = work / "fifo.csv"
    os.mkfifo(fifo)
    argv = {
        "bridge-frequency": ["bridge-frequency", str(fifo)],
        "identify": ["identify", str(fifo), "--config", str(fifo), "--out", str(work / "o")],
    }.get(where, _preprocess(session, work))
    start = time.monotonic()
    proc = _vbisi(argv)
    assert time.monotonic() - start < 60
    assert proc.returncode == 2, proc.stderr
    assert "not a regular file" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


# ---------------------------------------------------------------------------------------------
# Items 14 and 16: sampling rates and time units
# ---------------------------------------------------------------------------------------------


def _decimate(path: Path, keep_every: int) -> None:
    rows = _rows(path)
    _write_rows(path, [rows[0], *rows[1::keep_every]])


@pytest.mark.parametrize("role", list(ROLE_FILES))
@pytest.mark.parametrize("rate", [1, 10, 50])
def test_a_slow_accelerometer_is_refused(work, capsys, role, rate):
    p = work / "session" / ROLE_FILES[role]
    native = {"body_front": 200, "body_rear": 250, "axle_front": 500, "axle_rear": 500}[role]
    _decimate(p, native // rate)
    line = _fails(capsys, _preprocess(work / "session", work), ROLE_FILES[role], "t:", root=work)
    assert f"{rate:g} Hz" in line and "100 Hz" in line, line


def test_a_slow_gps_is_refused(work, capsys):
    _decimate(work / "session" / "gps.csv", 50)  # 10 Hz -> 0.2 Hz
    line = _fails(capsys, _preprocess(work / "session", work), "gps.csv", "t:", root=work)
    assert "0.2 Hz" in line and "0.5..100 Hz" in line


def test_a_slow_bridge_accelerometer_is_refused(work, capsys):
    _decimate(work / "session" / "bridge_acc.csv", 15)  # 300 Hz -> 20 Hz
    line = _fails(capsys, _preprocess(work / "session", work), "bridge_acc.csv", root=work)
    assert "20 Hz" in line and "50 Hz" in line
    line = _fails(capsys, ["bridge-frequency", str(work / "session" / "bridge_acc.csv")], "bridge_acc.csv")
    assert "20 Hz" in line


def _scale_times(session: Path, factor: float, names) -> None:
    for name in names:
        p = session / name
        rows = _rows(p)
        _write_rows(p, [rows[0], *([repr(float(r[0]) * factor), *r[1:]] for r in rows[1:])])


ALL_LOGS = [*ROLE_FILES.values(), "gps.csv", "bridge_acc.csv"]


@pytest.mark.parametrize(
    ("factor", "unit", "names"),
    [
        (1e3, "milliseconds", ALL_LOGS),
        (1e6, "microseconds", ALL_LOGS),
        (1e3, "milliseconds", list(ROLE_FILES.values())[:1]),
        (1e3, "milliseconds", ["bridge_acc.csv"]),
    ],
)
def test_clocks_in_ms_or_us_are_named_at_once(work, capsys, factor, unit, names):
    _scale_times(work / "session", factor, names)
    start = time.monotonic()
    line = _fails(capsys, _preprocess(work / "session", work), f"t looks like {unit}", root=work)
    assert time.monotonic() - start < 20, "refused before any work"
    assert f"divide by {factor:g}" in line


# ---------------------------------------------------------------------------------------------
# Item 19: row limits (a small configured limit; the big file is in the slow stage)
# ---------------------------------------------------------------------------------------------


def _run_csv(path: Path, n: int) -> None:
    t = np.arange(n) * 1e-3
    write_csv(
        path, {"t": t, "x1": -3 + 8.1 * t, "x2": -7.85 + 8.1 * t, **{c: 0 * t for c in RUN_REQUIRED[3:]}}
    )


@pytest.mark.parametrize("command", ["identify"])
def test_a_run_beyond_the_row_limit_is_refused(tmp_path, capsys, monkeypatch, command):
    import vbisi.io.files as files

    monkeypatch.setattr(files, "MAX_RUN_ROWS", 100)
    run, cfg = _identification(tmp_path, capsys, "")
    _run_csv(run, 101)
    argv = [command, str(run), "--config", str(cfg), "--out", str(tmp_path / "out")]
    _fails(capsys, argv, "run.csv", "more than 100 data rows", root=tmp_path / "cfg")
    _run_csv(run, 100)  # at the limit: read (what follows is another matter)
    assert files.read_csv_columns(run, RUN_REQUIRED)["t"].size == 100


def test_a_log_beyond_the_row_limit_is_refused(work, capsys, monkeypatch):
    import vbisi.io.files as files

    monkeypatch.setattr(files, "MAX_LOG_ROWS", 1000)
    _fails(capsys, _preprocess(work / "session", work), "more than 1000 data rows", root=work)


def test_a_common_record_beyond_its_limit_is_refused(work, capsys, monkeypatch):
    import vbisi.field.clock as clock

    monkeypatch.setattr(clock, "MAX_RECORD_SAMPLES", 5000)
    line = _fails(capsys, _preprocess(work / "session", work), "sensors", "more than 5e+03", root=work)
    assert "lower [preprocess] rate" in line


@pytest.mark.parametrize(
    ("limit", "content", "fragment"),
    [
        ("MAX_COLUMNS", "t,az," + ",".join(f"c{i}" for i in range(2000)), "columns, more than"),
        ("MAX_LINE_BYTES", "t,az\n" + "1," * 600_000 + "1", "longer than"),
        ("MAX_INPUT_BYTES", None, "more than the"),
    ],
)
def test_other_limits_are_refused(tmp_path, capsys, monkeypatch, limit, content, fragment):
    import vbisi.io.files as files

    p = tmp_path / "b.csv"
    if content is None:
        monkeypatch.setattr(files, "MAX_INPUT_BYTES", 1000)
        content = "t,az\n" + "\n".join(f"{i * 0.01},1" for i in range(200))
    p.write_text(content + "\n")
    _fails(capsys, ["bridge-frequency", str(p)], "b.csv", fragment, root=tmp_path)


def test_a_scenario_longer_than_the_row_limit_is_refused(tmp_path, capsys, monkeypatch):
    import vbisi.io.config as config

    monkeypatch.setattr(config, "MAX_RUN_ROWS", 1000)
    p = tmp_path / "s.toml"
    p.write_text(_preset_text("paper"))
    _fails(capsys, ["simulate", str(p), "--out", str(tmp_path / "out")], "run", "more than the 1000 rows")
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc (Linux)")
def test_a_big_run_is_refused_fast_and_small(tmp_path):
    """2.4 million rows (~200 MB, issue 26's file): refused at the limit, memory bounded."""
    p = tmp_path / "run.csv"
    t = np.arange(2_400_000) * 1e-3
    write_csv(p, {"t": t, "x1": t, "x2": t - 5, **{c: 0 * t + 0.1 for c in RUN_REQUIRED[3:]}})
    del t
    cfg = tmp_path / "id.toml"
    cfg.write_text("")
    script = (
        "import sys\n"
        "from vbisi.cli.commands import main\n"
        f"rc = main(['identify', {str(p)!r}, '--config', {str(cfg)!r}, '--out', {str(tmp_path / 'o')!r}])\n"
        # VmHWM: this process's peak (ru_maxrss would carry the forking parent's over exec)
        "hwm = [ln for ln in open('/proc/self/status') if ln.startswith('VmHWM')][0].split()[1]\n"
        "print(rc, hwm)\n"
    )
    env = dict(os.environ)
    env["PYTHONPATH"] = (
        str(Path(__file__).resolve().parents[1] / "src") + os.pathsep + env.get("PYTHONPATH", "")
    )
    start = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300
    )
    rc, maxrss_kb = proc.stdout.split()
    assert rc == "2" and "more than 500000 data rows" in proc.stderr
    assert int(maxrss_kb) < 600_000  # kB
    assert time.monotonic() - start < 120


# ---------------------------------------------------------------------------------------------
# Usability: a UTF-8 BOM in any TOML file
# ---------------------------------------------------------------------------------------------


def test_a_bom_in_session_toml_is_accepted(work, capsys):
    p = work / "session" / "session.toml"
    p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes())
    # parsed (the error is the decimated sensor's, not the TOML's)
    _decimate(work / "session" / ROLE_FILES["body_front"], 10)
    _fails(capsys, _preprocess(work / "session", work), "acc_body_front.csv", "20 Hz")


@pytest.mark.parametrize("which", ["scenario", "identification"])
def test_a_bom_in_other_toml_files_is_accepted(tmp_path, capsys, which):
    from vbisi.io.config import load_identification, load_scenario, read_toml

    if which == "scenario":
        p = tmp_path / "s.toml"
        p.write_bytes(b"\xef\xbb\xbf" + _preset_text("paper").encode())
        assert load_scenario(p).beam.length == 30.0
        assert main(["simulate", str(p), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    else:
        _, cfg = _identification(tmp_path, capsys, "")
        cfg.write_bytes(b"\xef\xbb\xbf" + cfg.read_bytes())
        assert load_identification(cfg).known is not None
    assert read_toml(p if which == "scenario" else cfg)
