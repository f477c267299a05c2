"""Tests of vbisi.io.profiles: CSV / two-column readers and the ERD reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vbisi.errors import InputError
from vbisi.io.profiles import read_erd, read_profile_csv
from vbisi.model.road import RoadProfile

DATA = Path(__file__).parent / "data" / "sorel_iri_profile"


# --------------------------------------------------------------------------------------------
# CSV and two-column text
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["profile_1.txt", "profile_2.txt"])
def test_reads_sorel_whitespace_files(name):
    profile = read_profile_csv(DATA / name)
    x, e = np.loadtxt(DATA / name, unpack=True)
    assert isinstance(profile, RoadProfile)
    assert profile.interpolation == "linear"
    assert profile.name == Path(name).stem
    np.testing.assert_array_equal(profile.x, x)
    np.testing.assert_array_equal(profile.elevation, e)
    assert profile.x.size == 2177 and profile.x_min == 478.0 and profile.x_max == 1022.0


def test_reads_csv_with_header_comments_and_extra_columns(tmp_path):
    path = tmp_path / "bridge.csv"
    path.write_bytes(
        b"\xef\xbb\xbf# measured 2023-05-01\r\n"
        b"Elevation, x, left\r\n"
        b"\r\n"
        b"0.001, -2.0, 9\r\n"
        b"# a comment in the middle\r\n"
        b"-0.002, 0.5, 9\r\n"
        b"3e-3, 1.25, 9\r\n"
    )
    profile = read_profile_csv(path)
    np.testing.assert_array_equal(profile.x, [-2.0, 0.5, 1.25])
    np.testing.assert_array_equal(profile.elevation, [0.001, -0.002, 0.003])
    assert profile.name == "bridge"


def test_reads_headerless_comma_file(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("0,0.0\n1,0.5\n2,-0.25\n")
    np.testing.assert_array_equal(read_profile_csv(str(path)).elevation, [0.0, 0.5, -0.25])


@pytest.mark.parametrize(
    ("text", "field", "needle"),
    [
        ("x,elevation\n0,0\n1,nan\n", "elevation", "row 2: non-finite value 'nan'"),
        ("0 0\nNaN 1\n", "x", "row 2: non-finite value 'NaN'"),
        ("x,elevation\n0,0\n1,inf\n", "elevation", "row 2"),
        ("x,elevation\n0,0\n1,1e999\n", "elevation", "overflows"),
        ("x,elevation\n0,0\n2,0\n1,0\n", "x", "row 3: x = 1.0 is not greater"),
        ("0 0\n1 0\n1 0\n", "x", "row 3"),
        ("x,height\n0,0\n1,0\n", "elevation", "no column 'elevation'"),
        ("position,elevation\n0,0\n1,0\n", "x", "no column 'x'"),
        ("x,elevation,x\n0,0,0\n1,0,1\n", "x", "twice"),
        ("x,elevation\n0,0\n1\n", "elevation", "row 2: expected 2 fields, found 1"),
        ("0 0 0\n1 0 0\n", None, "row 1: expected 2 fields, found 3"),
        ("x,elevation\n0,zero\n1,0\n", "elevation", "row 1: 'zero' is not a number"),
        ("x,elevation\n0,0x10\n1,0\n", "elevation", "not a number"),
        ("x,elevation\n0,1_000\n1,0\n", "elevation", "not a number"),
        ("x,elevation\n0,0\n", "x", "at least 2 data rows"),
        ("# only a comment\n\n", None, "no data rows"),
        ("", None, "no data rows"),
    ],
)
def test_bad_csv_is_input_error_naming_file_row_field(tmp_path, text, field, needle):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        read_profile_csv(path)
    assert info.value.source == str(path)
    assert info.value.field == field
    assert needle in str(info.value)
    assert str(path) in str(info.value)


def test_unreadable_files(tmp_path):
    missing = tmp_path / "missing.csv"
    with pytest.raises(InputError) as info:
        read_profile_csv(missing)
    assert info.value.source == str(missing)
    with pytest.raises(InputError):
        read_profile_csv(tmp_path)  # a directory
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"x,elevation\n0,\xff\n")
    with pytest.raises(InputError) as info:
        read_profile_csv(binary)
    assert "UTF-8" in str(info.value)
    nul = tmp_path / "nul.csv"
    nul.write_bytes(b"0 0\n1 \x00\n")
    with pytest.raises(InputError):
        read_profile_csv(nul)
    with pytest.raises(InputError):
        read_profile_csv(None)


# --- hypothesis ------------------------------------------------------------------------------
_finite = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, allow_infinity=False)


@st.composite
def profiles(draw):
    x0 = draw(st.floats(min_value=-1e5, max_value=1e5, allow_nan=False))
    steps = draw(st.lists(st.floats(min_value=1e-3, max_value=1e3), min_size=1, max_size=40))
    x = x0 + np.cumsum([0.0, *steps])
    e = draw(st.lists(_finite, min_size=x.size, max_size=x.size))
    return x, np.array(e)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    data=profiles(),
    layout=st.sampled_from(["csv", "csv_swapped", "whitespace", "comma", "tabs"]),
    newline=st.sampled_from(["\n", "\r\n"]),
)
def test_well_formed_files_round_trip(tmp_path_factory, data, layout, newline):
    x, e = data
    fx = [repr(float(v)) for v in x]
    fe = [repr(float(v)) for v in e]
    if layout == "csv":
        lines = ["x,elevation", *(f"{a},{b}" for a, b in zip(fx, fe, strict=True))]
    elif layout == "csv_swapped":
        lines = ["elevation , X", *(f"{b} , {a}" for a, b in zip(fx, fe, strict=True))]
    elif layout == "whitespace":
        lines = [f"  {a}   {b} " for a, b in zip(fx, fe, strict=True)]
    elif layout == "comma":
        lines = [f"{a},{b}" for a, b in zip(fx, fe, strict=True)]
    else:
        lines = ["# x elevation", *(f"{a}\t{b}" for a, b in zip(fx, fe, strict=True))]
    path = tmp_path_factory.mktemp("roundtrip") / "p.csv"
    path.write_bytes(newline.join(lines).encode())
    profile = read_profile_csv(path)
    np.testing.assert_array_equal(profile.x, x)
    np.testing.assert_array_equal(profile.elevation, e)


_tokens = st.sampled_from(
    [
        "x",
        "elevation",
        "X",
        "nan",
        "inf",
        "-inf",
        "1.0",
        "-2",
        "3e5",
        "1e999",
        "0",
        "0",
        "1",
        "abc",
        "",
        " ",
        ",",
        "#",
        "\t",
        "1,2",
        "0x1",
        "1_0",
        ".",
        "-",
        "e5",
        "\u00e9",
        '"x"',
    ]
)
_garbage_lines = st.lists(st.lists(_tokens, max_size=5).map(lambda t: " ".join(t)), max_size=8).map("\n".join)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    content=st.one_of(
        st.binary(max_size=200),
        st.text(max_size=200).map(str.encode),
        _garbage_lines.map(str.encode),
    )
)
def test_garbage_gives_input_error_or_a_profile(tmp_path_factory, content):
    path = tmp_path_factory.mktemp("garbage") / "g.csv"
    path.write_bytes(content)
    try:
        profile = read_profile_csv(path)
    except InputError as exc:
        assert exc.source == str(path)
    else:  # garbage that happens to be a valid file
        assert isinstance(profile, RoadProfile)
        assert np.all(np.diff(profile.x) > 0)


# --------------------------------------------------------------------------------------------
# ERD
# --------------------------------------------------------------------------------------------
def _write_erd(
    path: Path,
    channels,
    dx,
    *,
    second_line=None,
    units="in      in",
    xunits="ft",
    shortnames="Left    Right",
    data_per_line=None,
):
    """Write a text ERD file (the layout of an UMTRI/ProVAL export) with known values."""
    channels = np.asarray(channels)
    nchan, npts = channels.shape
    head = second_line or f"{nchan:7d},{npts:7d},      1,      1,     -4,{dx:13.7f},   0.0000000,"
    lines = ["ERDFILEV2.00", head, "TITLE   vbisi round trip"]
    if shortnames is not None:
        lines.append(f"SHORTNAM{shortnames}")
    if units is not None:
        lines.append(f"UNITSNAM{units}")
    if xunits is not None:
        lines.append(f"XUNITS  {xunits}")
    lines += ["DATE    01/Jan/2024", "", "END"]
    flat = channels.T.reshape(-1)
    if data_per_line is None:
        lines += [" ".join(repr(float(v)) for v in row) for row in channels.T]
    else:
        for i in range(0, flat.size, data_per_line):
            lines.append(", ".join(repr(float(v)) for v in flat[i : i + data_per_line]))
    path.write_text("\n".join(lines) + "\n")


def test_erd_round_trip_feet_and_inches(tmp_path):
    """A known profile in inches at a 0.5 ft interval comes back in metres."""
    npts, dx_ft = 41, 0.5
    x_m = 0.3048 * dx_ft * np.arange(npts)
    left_m = 0.004 * np.sin(2 * np.pi * x_m / 3.0)
    right_m = 0.002 * np.cos(2 * np.pi * x_m / 1.7) - 0.001
    path = tmp_path / "run1.erd"
    _write_erd(path, [left_m / 0.0254, right_m / 0.0254], dx_ft)
    left, right = read_erd(path)
    for profile, expected, name in ((left, left_m, "Left"), (right, right_m, "Right")):
        assert profile.name == name and profile.interpolation == "linear"
        np.testing.assert_allclose(profile.x, x_m, rtol=1e-15, atol=0)
        np.testing.assert_allclose(profile.elevation, expected, rtol=1e-14, atol=1e-18)
    assert left.x_max == pytest.approx(6.096)


def test_erd_ltpp_like_header_and_wrapped_data(tmp_path):
    """The LTPP layout: 8-character keywords, a trailing comma, mm on a 0.025 m interval;
    data wrapped 4 values a line, comma-separated."""
    e = np.array(
        [
            [0.0, 1.5, -2.0, 0.25, 3.0],
            [10.0, 11.0, 12.0, 13.0, 14.0],
            [-1.0, -1.0, -1.0, -1.0, -1.0],
        ]
    )
    path = tmp_path / "ltpp.erd"
    _write_erd(
        path,
        e,
        0.025,
        second_line="      3,      5,     -1,      1,      5,       0.0250,     -1,",
        units="mm      mm      mm",
        xunits="m",
        shortnames=None,
        data_per_line=4,
    )
    profiles = read_erd(path)
    assert [p.name for p in profiles] == ["ltpp[0]", "ltpp[1]", "ltpp[2]"]
    for p, row in zip(profiles, e, strict=True):
        np.testing.assert_allclose(p.x, 0.025 * np.arange(5), rtol=1e-15)
        np.testing.assert_allclose(p.elevation, row * 1e-3, rtol=1e-15)


def test_erd_units_override_and_missing_units(tmp_path):
    path = tmp_path / "nounits.erd"
    _write_erd(path, [[0.0, 1.0, 2.0]], 0.1, units=None, xunits=None, shortnames=None)
    with pytest.raises(InputError) as info:
        read_erd(path)
    assert info.value.field == "XUNITS"
    with pytest.raises(InputError) as info:
        read_erd(path, x_unit="m")
    assert info.value.field == "UNITSNAM"
    (p,) = read_erd(path, x_unit="m", elevation_unit="mm")
    np.testing.assert_allclose(p.elevation, [0.0, 0.001, 0.002])
    np.testing.assert_allclose(p.x, [0.0, 0.1, 0.2])


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda t: t.replace("ERDFILEV2.00", "PROFILE"), "ERDFILE"),
        (lambda t: t.replace("\nEND\n", "\n"), "END"),
        (lambda t: t.replace("UNITSNAMin      in", "UNITSNAMfurlong furlong"), "UNITSNAM"),
        (lambda t: t.replace("UNITSNAMin      in", "UNITSNAMin in in"), "UNITSNAM"),
        (lambda t: t.replace("XUNITS  ft", "XUNITS  parsec"), "XUNITS"),
        (lambda t: t.rstrip("\n").rsplit("\n", 1)[0] + "\n", "data"),  # one row missing
        (lambda t: t + "1.0 abc\n", "data"),
        (lambda t: t.replace("      2,", "      0,", 1), "NCHAN"),
        (lambda t: t.replace("      2,", "    2.5,", 1), "NCHAN"),
        (lambda t: t.replace("    0.5000000,", "    0.0000000,", 1), "DX"),
        (lambda t: t.replace("     -4,    0.5000000,   0.0000000,", ""), "header"),
    ],
)
def test_erd_bad_files(tmp_path, mutate, field):
    good = tmp_path / "good.erd"
    _write_erd(good, np.zeros((2, 3)), 0.5)
    assert len(read_erd(good)) == 2
    bad = tmp_path / "bad.erd"
    bad.write_text(mutate(good.read_text()))
    with pytest.raises(InputError) as info:
        read_erd(bad)
    assert info.value.source == str(bad)
    assert info.value.field == field


def test_erd_unreadable(tmp_path):
    with pytest.raises(InputError):
        read_erd(tmp_path / "missing.erd")
    empty = tmp_path / "empty.erd"
    empty.write_text("")
    with pytest.raises(InputError):
        read_erd(empty)
