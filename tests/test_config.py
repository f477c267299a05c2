"""Scenario files (vbisi.io.config): strict loading, errors that name the file and ``section.key``."""

from __future__ import annotations

import copy
import json
import math
import tomllib
from importlib import resources
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vbisi.errors import InputError
from vbisi.io.config import Scenario, load_scenario, parse_scenario, read_toml
from vbisi.model.params import GRAVITY, PAPER_BEAM, PAPER_VEHICLE, TRUCK_VEHICLE


def preset(name: str) -> dict:
    return tomllib.loads(resources.files("vbisi").joinpath("presets", f"{name}.toml").read_text("utf-8"))


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)  # 'nan', 'inf', '-inf', '1e-05' are all TOML floats
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(data: dict) -> str:
    """A minimal TOML writer for the test scenarios (tables of scalars and lists)."""
    lines = []
    for section, table in data.items():
        if not isinstance(table, dict):
            lines.insert(0, f"{section} = {_toml_value(table)}")
            continue
        lines.append(f"[{section}]")
        lines += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def write(tmp_path: Path, data: dict | str, name: str = "scenario.toml") -> Path:
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else to_toml(data), encoding="utf-8")
    return p


def test_presets_resolve_to_the_parameter_presets():
    paper = parse_scenario(preset("paper"), "paper")
    assert paper.vehicle == PAPER_VEHICLE and paper.beam == PAPER_BEAM
    assert paper.run.speed == 8.1 and paper.run.dt == 1e-3 and paper.run.gravity == GRAVITY
    assert paper.road.kind == "iso8608" and paper.road.road_class == "A"
    truck = parse_scenario(preset("truck"), "truck")
    assert truck.vehicle == TRUCK_VEHICLE


def test_minimal_file_gets_every_default(tmp_path):
    data = preset("paper")
    for key in ("noise_rms", "noise_seed", "gravity"):
        data["run"].pop(key)
    s = load_scenario(write(tmp_path, data))
    assert s.run.noise_rms == (0.0,) * 4 and s.run.noise_seed == 0 and s.run.gravity == GRAVITY
    assert s.run.coupling_tol == 1e-6 and s.run.max_iterations == 100
    assert s.vehicle.inertia is None
    assert s.source == str(tmp_path / "scenario.toml")


def test_scalar_noise_broadcasts_and_four_values_kept(tmp_path):
    data = preset("paper")
    data["run"]["noise_rms"] = 0.02
    assert load_scenario(write(tmp_path, data)).run.noise_rms == (0.02,) * 4
    data["run"]["noise_rms"] = [0.01, 0.02, 0.03, 0.04]
    assert load_scenario(write(tmp_path, data)).run.noise_rms == (0.01, 0.02, 0.03, 0.04)
    data["bridge"]["EI"] = [5e10, 5.1e10, 5.2e10, 5.3e10, 5.4e10, 5.5e10, 5.6e10]
    assert load_scenario(write(tmp_path, data)).beam.EI[6] == 5.6e10


def test_to_dict_round_trips(tmp_path):
    s = parse_scenario(preset("truck"), "truck")
    again = load_scenario(write(tmp_path, s.to_dict()))
    assert again.to_dict() == s.to_dict()
    assert isinstance(again, Scenario)
    assert again.vehicle.pitch_inertia == pytest.approx(s.vehicle.pitch_inertia)


def _mutate(section: str, key: str, value):
    data = preset("paper")
    if value is _DELETE:
        del data[section][key]
    else:
        data[section][key] = value
    return data


class _Delete:
    """Marks a key to delete; its repr is stable, so test ids agree across xdist workers."""

    def __repr__(self) -> str:
        return "<delete>"


_DELETE = _Delete()

BAD_CASES = [
    # (section, key, value, words expected in the message)
    ("vehicle", "mass", 1.0, "unknown key"),
    ("run", "sped", 8.1, "unknown key"),
    ("vehicle", "ms", _DELETE, "missing"),
    ("bridge", "EI", _DELETE, "missing"),
    ("run", "x_end", _DELETE, "missing"),
    ("vehicle", "ku1", -4e5, "> 0"),
    ("bridge", "rhoA", -1.0, "> 0"),
    ("bridge", "alpha", -0.1, ">= 0"),
    ("run", "noise_rms", -0.1, ">= 0"),
    ("vehicle", "ks1", math.nan, "finite"),
    ("bridge", "beta", math.inf, "finite"),
    ("run", "speed", math.nan, "finite"),
    ("run", "speed", "fast", "number"),
    ("vehicle", "d1", True, "number"),
    ("vehicle", "d2", [2.67], "number"),
    ("bridge", "elements", 7.5, "whole number"),
    ("bridge", "elements", 0, ">= 1"),
    ("bridge", "EI", [5.5e10, 5.5e10, 5.5e10], "7 values"),
    ("bridge", "EI", [5.5e10, "x", 5.5e10, 5.5e10, 5.5e10, 5.5e10, 5.5e10], "number"),
    ("bridge", "EI", [], "list"),
    ("run", "noise_rms", [0.1, 0.1, 0.1], "4 values"),
    ("run", "dt", 0.5, "0.05"),
    ("run", "x_end", -20.0, "ahead"),
    ("run", "max_iterations", 0, ">= 1"),
    ("run", "noise_seed", -1, ">= 0"),
    ("road", "kind", "gravel", "one of"),
    ("road", "class", "Z", "one of"),
    ("road", "seed", "one", "whole number"),
    ("road", "path", "road.csv", "unknown key"),
]


@pytest.mark.parametrize(
    ("section", "key", "value", "words"), BAD_CASES, ids=[f"{s}.{k}={v!r}"[:40] for s, k, v, _ in BAD_CASES]
)
def test_bad_value_is_an_input_error_naming_file_and_field(tmp_path, section, key, value, words):
    path = write(tmp_path, _mutate(section, key, value))
    with pytest.raises(InputError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert info.value.source == str(path)
    assert msg.startswith(f"{path}: ")
    assert info.value.field == f"{section}.{key}", msg
    assert f"{section}.{key}" in msg
    assert words in msg, msg
    assert "\n" not in msg


def test_file_kind_requires_path_and_resolves_it_against_the_scenario_folder(tmp_path):
    data = preset("paper")
    data["road"] = {"kind": "file", "path": "profiles/road.csv"}
    (tmp_path / "sub").mkdir()
    s = load_scenario(write(tmp_path / "sub", data))
    assert s.road.path == tmp_path / "sub" / "profiles" / "road.csv"
    data["road"] = {"kind": "file", "path": str(tmp_path / "abs.csv")}
    assert load_scenario(write(tmp_path, data)).road.path == tmp_path / "abs.csv"
    data["road"] = {"kind": "file"}
    with pytest.raises(InputError, match=r"road\.path: missing"):
        load_scenario(write(tmp_path, data))


def test_sections_checked(tmp_path):
    data = preset("paper")
    data["extra"] = {"a": 1}
    with pytest.raises(InputError, match=r"unknown section \[extra\]") as info:
        load_scenario(write(tmp_path, data))
    assert str(tmp_path) in str(info.value)
    data = preset("paper")
    del data["run"]
    with pytest.raises(InputError, match=r"missing section \[run\]"):
        load_scenario(write(tmp_path, data))
    data = preset("paper")
    data["vehicle"] = 3
    with pytest.raises(InputError, match="must be a table"):
        load_scenario(write(tmp_path, data))


def test_unreadable_and_invalid_files(tmp_path):
    with pytest.raises(InputError, match="file not found") as info:
        load_scenario(tmp_path / "nope.toml")
    assert info.value.source == str(tmp_path / "nope.toml")
    with pytest.raises(InputError, match="not valid TOML"):
        load_scenario(write(tmp_path, "[vehicle\nms = 1"))
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(InputError, match="cannot read"):
        read_toml(tmp_path / "bin.toml")
    with pytest.raises(InputError):
        load_scenario(tmp_path)  # a folder, not a file


def test_too_many_steps_rejected(tmp_path):
    data = preset("paper")
    data["run"]["dt"] = 1e-9
    with pytest.raises(InputError, match="time steps"):
        load_scenario(write(tmp_path, data))


def test_absurd_element_count_rejected_at_load(tmp_path):
    data = preset("paper")
    data["bridge"]["elements"] = 10**6
    with pytest.raises(InputError, match=r"bridge\.elements"):
        load_scenario(write(tmp_path, data))


# ---------------------------------------------------------------------------------------------
# hypothesis: nothing but InputError, whatever the values
# ---------------------------------------------------------------------------------------------

_PAPER = preset("paper")
_KEYS = [(s, k) for s, table in _PAPER.items() for k in table] + [
    ("vehicle", "inertia"),
    ("run", "coupling_tol"),
    ("run", "max_iterations"),
    ("road", "dx"),
    ("road", "band"),
    ("road", "waviness"),
]

_scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**4), 10**4),  # above MAX_ELEMENTS (2000) is rejected
    st.booleans(),
    st.text(max_size=8),
)
_values = st.one_of(
    _scalars, st.lists(_scalars, max_size=9), st.dictionaries(st.text(max_size=3), _scalars, max_size=2)
)


@given(key=st.sampled_from(_KEYS), value=_values)
@settings(max_examples=300, deadline=None)
def test_any_value_gives_a_scenario_or_an_input_error(key, value):
    data = copy.deepcopy(_PAPER)
    data[key[0]][key[1]] = value
    try:
        s = parse_scenario(data, "h.toml")
    except InputError as exc:
        assert str(exc).startswith("h.toml: ")
        assert "\n" not in str(exc)
    else:
        assert isinstance(s, Scenario)


@given(section=st.sampled_from(list(_PAPER)), key=st.text(min_size=1, max_size=10), value=_scalars)
@settings(max_examples=100, deadline=None)
def test_any_unknown_key_is_rejected_by_name(section, key, value):
    known = {k for s, k in _KEYS if s == section}
    if key in known:
        return
    data = copy.deepcopy(_PAPER)
    data[section][key] = value
    with pytest.raises(InputError) as info:
        parse_scenario(data, "h.toml")
    assert info.value.field == f"{section}.{key}"


@given(text=st.text(max_size=200))
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_any_text_file_is_rejected_with_an_input_error(tmp_path, text):
    path = tmp_path / "random.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputError):  # random text never holds the four required sections
        load_scenario(path)


def test_the_preset_names_are_the_preset_files():
    """vbisi.io.presets.PRESETS (the --preset choices) lists exactly the package's presets/*.toml."""
    from vbisi.io.presets import PRESETS, is_preset, preset_scenario

    folder = resources.files("vbisi").joinpath("presets")
    files = sorted(f.name[: -len(".toml")] for f in folder.iterdir() if f.name.endswith(".toml"))
    assert sorted(PRESETS) == files
    assert all(is_preset(n) for n in PRESETS) and not is_preset("nosuch")
    assert preset_scenario("paper").source == "preset:paper"
