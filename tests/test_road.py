"""Tests of vbisi.model.road against independent truth.

* ISO 8608 profiles: Welch PSD vs Gd(n); RMS vs the closed-form integral of Gd over the band.
* IRI: the Šorel–Šroubek reference values (their own code, Sayers' algorithm and their
  semi-analytical method) for a measured profile; a pure sinusoid vs the quarter car's
  closed-form frequency response.
* RoadProfile: exact interpolation of a ramp (linear) and of a cubic (not-a-knot spline).
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vbisi.errors import InputError
from vbisi.model.road import (
    ISO8608_FIT_BAND,
    IRIResult,
    RoadProfile,
    iri,
    iso8608_class,
    iso8608_profile,
    iso8608_psd,
    profile_psd,
    remove_trend,
    smooth_road,
)

DATA = Path(__file__).parent / "data" / "sorel_iri_profile"

#: The authors' 0.5 s initialisation at 80 km/h (their code interpolates the profile at t0 = 0.5 s).
SOREL_INIT = 0.5 * 80.0 / 3.6

GD0 = {"A": 16e-6, "B": 64e-6, "C": 256e-6}  # ISO 8608:2016 Table 1, m^3 at n0 = 0.1 cycle/m


def band_variance(gd0: float, n1: float, n2: float) -> float:
    """Integral of gd0 (n / 0.1)^-2 over [n1, n2] (m^2), by hand: gd0 * 0.01 * (1/n1 - 1/n2)."""
    return gd0 * 0.1**2 * (1.0 / n1 - 1.0 / n2)


# --------------------------------------------------------------------------------------------
# ISO 8608
# --------------------------------------------------------------------------------------------
def test_iso8608_psd_class_values():
    n = np.array([0.05, 0.1, 1.0])
    for cls, gd0 in GD0.items():
        np.testing.assert_allclose(iso8608_psd(cls, n), gd0 * (n / 0.1) ** -2, rtol=1e-15)
    # each class is four times the previous one; H is the last
    assert iso8608_psd("H", 0.1) == pytest.approx(16e-6 * 4**7)
    assert iso8608_psd("d", 0.1) == pytest.approx(1024e-6)
    np.testing.assert_allclose(iso8608_psd("A", 0.2, waviness=3.0), 16e-6 / 8)


@pytest.mark.parametrize("bad", ["I", "", "AB", None, 3])
def test_iso8608_psd_unknown_class(bad):
    with pytest.raises(InputError) as info:
        iso8608_psd(bad, np.array([0.1]))
    assert info.value.field == "class"


def test_iso8608_psd_bad_frequency():
    with pytest.raises(InputError) as info:
        iso8608_psd("A", np.array([0.0, 0.1]))
    assert info.value.field == "n"


@pytest.mark.parametrize(("cls", "seed"), [("A", 11), ("B", 12), ("C", 13)])
def test_iso8608_profile_psd_and_rms(cls, seed):
    """A 10 km profile: Welch PSD within 20 % of Gd(n) in every inner log bin; exact RMS.

    Measured (these seeds): worst inner log-bin error 2.7 % (A), 4.4 % (B), 6.3 % (C); over 60
    seeds median 5 %, worst 10 %;
    the 20 % tolerance is about twice the worst case, well below what a factor-2 error in the
    PSD normalisation (one- vs two-sided) or a wrong class (factor 4) would give.
    """
    band = (0.01, 4.0)
    profile = iso8608_profile(cls, 0.0, 10_000.0, np.random.default_rng(seed))
    assert profile.interpolation == "cubic"
    assert profile.x_min == 0.0 and profile.x_max == 10_000.0
    assert np.max(np.abs(np.diff(profile.x) - 0.05)) < 1e-9

    n, g = profile_psd(profile, nperseg=2**14)
    edges = np.logspace(np.log10(band[0]), np.log10(band[1]), 22)  # ~8 bins per decade
    errors = []
    for lo, hi in itertools.pairwise(edges):
        sel = (n >= lo) & (n < hi)
        assert sel.sum() >= 1
        errors.append(np.mean(g[sel] / (GD0[cls] * (n[sel] / 0.1) ** -2)) - 1.0)
    inner = np.abs(errors[1:-1])
    assert inner.max() < 0.20, inner
    # outside the band the PSD is (numerically) zero
    assert np.all(g[n > 5.0] < 1e-6 * GD0[cls] * (5.0 / 0.1) ** -2)

    # The record is exactly one synthesis period: its RMS is the band integral of Gd, exactly.
    rms = np.sqrt(np.mean(profile.elevation**2))
    assert rms == pytest.approx(np.sqrt(band_variance(GD0[cls], *band)), rel=1e-9)
    assert abs(np.mean(profile.elevation)) < 1e-12


def test_iso8608_short_profile_rms_in_expectation():
    """A 30 m stretch is shorter than the longest wavelength (100 m): not periodic, so its
    mean square only matches the band integral on average. 400 seeds: standard error 2.5 %;
    measured deviation +2.6 %; tolerance 10 % (4 standard errors)."""
    target = band_variance(GD0["C"], 0.01, 4.0)
    ms = [
        np.mean(iso8608_profile("C", -10.0, 20.0, np.random.default_rng(s)).elevation ** 2)
        for s in range(400)
    ]
    assert np.mean(ms) == pytest.approx(target, rel=0.10)


def test_iso8608_profile_reproducible_and_band_limited():
    a = iso8608_profile("B", 0.0, 500.0, np.random.default_rng(5), dx=0.1, band=(0.05, 1.0))
    b = iso8608_profile("B", 0.0, 500.0, np.random.default_rng(5), dx=0.1, band=(0.05, 1.0))
    assert a == b
    # the N = 5001 samples are one synthesis period (N h = 500.1 m >= 1 / band[0])
    spectrum = np.abs(np.fft.rfft(a.elevation)) ** 2
    n = np.fft.rfftfreq(a.elevation.size, d=0.1)
    half_bin = 0.5 * n[1]  # a harmonic carries the band part of its bin [n - dn/2, n + dn/2]
    outside = (n < 0.05 - half_bin) | (n > 1.0 + half_bin)
    assert outside.sum() > 2000
    assert spectrum[outside].max() < 1e-20 * spectrum.max()
    rms = np.sqrt(np.mean(a.elevation**2))
    assert rms == pytest.approx(np.sqrt(band_variance(64e-6, 0.05, 1.0)), rel=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"band": (0.0, 4.0)}, "band"),
        ({"band": (1.0, 0.5)}, "band"),
        ({"dx": 0.2}, "band"),  # Nyquist 2.5 cycles/m < 4 cycles/m
        ({"dx": -1.0}, "dx"),
        ({"rng": "42"}, "rng"),  # an int is a seed (issue 14); a string is not
    ],
)
def test_iso8608_profile_bad_input(kwargs, field):
    args = {"rng": np.random.default_rng(0)} | kwargs
    with pytest.raises(InputError) as info:
        iso8608_profile("A", 0.0, 100.0, **args)
    assert info.value.field == field


def test_iso8608_profile_bad_stretch_and_class():
    with pytest.raises(InputError):
        iso8608_profile("A", 10.0, 10.0, np.random.default_rng(0))
    with pytest.raises(InputError) as info:
        iso8608_profile("Z", 0.0, 10.0, np.random.default_rng(0))
    assert info.value.field == "class"


def test_iso8608_class_of_the_class_means():
    n = np.linspace(0.01, 4.0, 400)
    for c, gd0 in GD0.items():
        letter, fitted = iso8608_class(n, iso8608_psd(c, n))
        assert letter == c
        assert fitted == pytest.approx(gd0, rel=1e-12)
    # the class boundaries are the geometric means of neighbouring class means (x 2 / 2)
    assert iso8608_class(n, 0.99 * 2.0 * iso8608_psd("A", n))[0] == "A"
    assert iso8608_class(n, 1.01 * 2.0 * iso8608_psd("A", n))[0] == "B"
    assert iso8608_class(n, 1e6 * iso8608_psd("A", n))[0] == "H"


def test_iso8608_class_uses_only_the_band_and_positive_values():
    n = np.linspace(0.01, 4.0, 400)
    g = iso8608_psd("B", n)
    outside = (n < ISO8608_FIT_BAND[0]) | (n > ISO8608_FIT_BAND[1])
    spoiled = np.where(outside, 1.0, g)
    spoiled[200] = 0.0  # a zero (and a NaN) inside the band are left out
    spoiled[150] = np.nan
    letter, fitted = iso8608_class(n, spoiled)
    assert letter == "B" and fitted == pytest.approx(GD0["B"], rel=1e-12)
    assert iso8608_class(n, g, (5.0, 6.0)) is None  # no value in the band
    assert iso8608_class(n[:3], g[:3]) is None


def test_remove_trend_removes_exactly_the_span():
    rng = np.random.default_rng(0)
    m = 200
    Q, _ = np.linalg.qr(np.vander(np.linspace(-1.0, 1.0, m), 3))
    r = rng.standard_normal(m)
    out = remove_trend(r, Q)
    np.testing.assert_allclose(Q.T @ out, 0.0, atol=1e-12)  # nothing of the trend is left
    np.testing.assert_allclose(remove_trend(out, Q), out, atol=1e-12)  # and the rest is kept
    np.testing.assert_allclose(remove_trend(Q @ [1.0, -2.0, 0.5], Q), 0.0, atol=1e-12)
    two = remove_trend(np.column_stack([r, 2 * r]), Q)
    np.testing.assert_allclose(two, np.column_stack([out, 2 * out]), atol=1e-12)


def test_profile_psd_white_noise_and_resampling():
    """White noise of variance s^2 sampled at h has the one-sided PSD 2 s^2 h (m^3)."""
    rng = np.random.default_rng(3)
    h, s = 0.1, 2e-3
    x = h * np.arange(2**16)
    e = rng.normal(0.0, s, x.size)
    n, g = profile_psd(x, e, nperseg=1024)
    assert n[1] == pytest.approx(1.0 / (1024 * h))
    assert np.mean(g[1:-1]) == pytest.approx(2 * s**2 * h, rel=0.02)
    # the same through a RoadProfile (uniform knots: samples used as they are)
    _, g2 = profile_psd(RoadProfile(x, e, "linear"), nperseg=1024)
    np.testing.assert_array_equal(g, g2)
    # non-uniform x: resampled at the median spacing; a sinusoid's peak stays where it is
    xn = np.sort(rng.uniform(0.0, 1000.0, 20_000))
    n3, g3 = profile_psd(xn, np.sin(2 * np.pi * 0.5 * xn), nperseg=4096)
    assert n3[np.argmax(g3)] == pytest.approx(0.5, abs=2 * (n3[1] - n3[0]))


def test_profile_psd_bad_input():
    x = np.arange(10.0)
    with pytest.raises(InputError):
        profile_psd(x)
    with pytest.raises(InputError):
        profile_psd(x, np.zeros(10), nperseg=20)
    with pytest.raises(InputError):
        profile_psd(RoadProfile(x, np.zeros(10)), np.zeros(10))


# --------------------------------------------------------------------------------------------
# RoadProfile
# --------------------------------------------------------------------------------------------
def test_linear_ramp_exact():
    x = np.array([-5.0, -1.0, 0.0, 2.5, 10.0])
    p = RoadProfile(x, 0.3 - 0.02 * x, interpolation="linear", name="ramp")
    q = np.linspace(-5.0, 10.0, 101)
    np.testing.assert_allclose(p.elevation_at(q), 0.3 - 0.02 * q, rtol=0, atol=1e-15)
    np.testing.assert_allclose(p.slope_at(q), -0.02, rtol=1e-13)
    assert p.elevation_at(q.reshape(1, -1, 1)).shape == (1, 101, 1)
    assert p.x_min == -5.0 and p.x_max == 10.0


def test_linear_slope_is_piecewise_constant():
    p = RoadProfile(np.array([0.0, 1.0, 3.0]), np.array([0.0, 1.0, 0.0]), interpolation="linear")
    np.testing.assert_array_equal(p.slope_at([0.0, 0.5, 1.0, 2.0, 3.0]), [1, 1, -0.5, -0.5, -0.5])


def test_cubic_spline_reproduces_a_cubic():
    """A not-a-knot spline through samples of a cubic is that cubic (up to round-off)."""

    def r(x):
        return 1e-3 * (2.0 - 0.5 * x + 0.3 * x**2 - 0.02 * x**3)

    def dr(x):
        return 1e-3 * (-0.5 + 0.6 * x - 0.06 * x**2)

    rng = np.random.default_rng(7)
    x = np.sort(np.concatenate([[0.0, 12.0], rng.uniform(0.0, 12.0, 15)]))
    p = RoadProfile(x, r(x))  # default: cubic
    q = np.linspace(0.0, 12.0, 1001)
    scale = np.max(np.abs(r(q)))
    np.testing.assert_allclose(p.elevation_at(q), r(q), rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(p.slope_at(q), dr(q), rtol=0, atol=1e-10 * np.max(np.abs(dr(q))))


def test_coverage_error_and_tolerance():
    p = RoadProfile(np.array([0.0, 10.0]), np.array([0.0, 1.0]), "linear")
    assert float(p.elevation_at(10.0 + 5e-10)) == pytest.approx(1.0)
    for method in (p.elevation_at, p.slope_at):
        with pytest.raises(InputError) as info:
            method(np.array([-1.0, 5.0, 12.5]))
        assert info.value.field == "road"
        assert "covers 0..10 m but the path needs -1..12.5 m" in str(info.value)
    with pytest.raises(InputError):
        p.elevation_at([1.0, np.nan])


@pytest.mark.parametrize(
    ("x", "e", "interp", "field"),
    [
        ([0.0, 1.0], [0.0, 0.0, 0.0], "cubic", "elevation"),  # lengths differ
        ([0.0], [0.0], "cubic", "x"),  # fewer than 2
        ([[0.0, 1.0]], [[0.0, 0.0]], "cubic", "x"),  # not 1-D
        ([0.0, np.nan], [0.0, 0.0], "cubic", "x"),
        ([0.0, 1.0], [0.0, np.inf], "cubic", "elevation"),
        ([0.0, 1.0, 1.0], [0.0, 0.0, 0.0], "linear", "x"),  # not strictly increasing
        ([0.0, 2.0, 1.0], [0.0, 0.0, 0.0], "linear", "x"),
        ([0.0, 1.0], [0.0, 0.0], "quadratic", "interpolation"),
        (["a", "b"], [0.0, 0.0], "linear", "x"),
    ],
)
def test_bad_construction(x, e, interp, field):
    with pytest.raises(InputError) as info:
        RoadProfile(x, e, interpolation=interp)
    assert info.value.field == field


def test_profile_is_frozen_and_copies_input():
    x = np.array([0.0, 1.0, 2.0])
    e = np.array([0.0, 1.0, 0.0])
    p = RoadProfile(x, e, "linear")
    x[1] = 0.5
    assert p.x[1] == 1.0
    with pytest.raises(ValueError):
        p.elevation[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.name = "other"
    assert p == RoadProfile([0.0, 1.0, 2.0], [0.0, 1.0, 0.0], "linear")
    assert p != RoadProfile([0.0, 1.0, 2.0], [0.0, 1.0, 0.0], "cubic")
    assert len({p, RoadProfile([0.0, 1.0, 2.0], [0.0, 1.0, 0.0], "linear")}) == 1
    q = pickle.loads(pickle.dumps(p))  # e.g. to worker processes
    assert q == p and not q.x.flags.writeable


def test_smooth_road():
    p = smooth_road(-20.0, 50.0)
    q = np.linspace(-20.0, 50.0, 7)
    np.testing.assert_array_equal(p.elevation_at(q), 0.0)
    np.testing.assert_array_equal(p.slope_at(q), 0.0)
    with pytest.raises(InputError):
        smooth_road(5.0, 5.0)


# --------------------------------------------------------------------------------------------
# IRI
# --------------------------------------------------------------------------------------------
def _sorel_profile(name: str):
    x, e = np.loadtxt(DATA / name, unpack=True)
    return x, e


@pytest.mark.parametrize(
    ("reference", "segment"),
    [
        ("reference_iri_profile1_sayers_100m.txt", 100.0),
        ("reference_iri_profile1_sayers_20m.txt", 20.0),
        ("reference_iri_profile1_sorel_20m.txt", 20.0),
    ],
)
def test_iri_matches_sorel_sroubek_reference(reference, segment):
    """Šorel & Šroubek's own code (Sayers' algorithm; their semi-analytical method), dx 0.25 m,
    start 478 m, 0.5 s initialisation, no 250 mm average (none applies at dx = 0.25 m).

    Measured: 1.6e-12 (100 m) and 8.8e-12 (20 m) relative vs their Sayers values, 1.7e-9 vs
    their semi-analytical values (which agree with their Sayers values to ~1e-9). Both sides
    are the same exact discretisation in double precision, so only round-off separates them;
    the tolerance 1e-8 is far below any modelling difference: the 11 m instead of 11.11 m
    initialisation alone changes the values by 1.1e-5 (100 m) / 4.6e-5 (20 m).
    """
    x, e = _sorel_profile("profile_1.txt")
    ref = np.loadtxt(DATA / reference)
    result = iri(x, e, segment, start=478.0, init_length=SOREL_INIT)
    assert isinstance(result, IRIResult)
    assert result.dx == 0.25 and result.base_length == 0.25
    assert result.iri.shape == (ref.shape[0],)
    np.testing.assert_array_equal(result.start, ref[:, 0])
    np.testing.assert_array_equal(result.end, ref[:, 1])
    np.testing.assert_allclose(result.iri, ref[:, 2], rtol=1e-8)
    assert result.overall == pytest.approx(np.mean(ref[:, 2]), rel=1e-8)

    # Sayers' 11 m initialisation (the default) differs measurably, in the first segments only.
    default = iri(x, e, segment, start=478.0)
    change = np.abs(default.iri / ref[:, 2] - 1.0)
    assert 1e-6 < change[:2].max() < 1e-3  # within the first 40 m
    assert change[-1] < 1e-8


def test_iri_irregular_profile_is_resampled():
    """profile_2 is profile_1 resampled irregularly (spacing 0.025-0.49 m). Their reference
    integrates the piecewise-linear profile exactly; vbisi resamples it linearly onto a 0.238 m
    grid (20 m / 84 steps), which loses detail between samples. Measured: overall -0.66 %,
    worst 20 m segment 6.7 %. Tolerances 2 % and 10 %."""
    x, e = _sorel_profile("profile_2.txt")
    ref = np.loadtxt(DATA / "reference_iri_profile2_sorel_20m.txt")
    result = iri(x, e, 20.0, start=478.0, init_length=SOREL_INIT)
    assert result.dx == pytest.approx(20.0 / 84)
    assert result.iri.size == ref.shape[0]
    np.testing.assert_allclose(result.iri, ref[:, 2], rtol=0.10)
    assert result.overall == pytest.approx(np.mean(ref[:, 2]), rel=0.02)
    # the same as running the linearly interpolated grid directly
    grid = 478.0 + result.dx * np.arange(int((x[-1] - 478.0) / result.dx + 1e-9) + 1)
    direct = iri(grid, np.interp(grid, x, e), 20.0, init_length=SOREL_INIT)
    np.testing.assert_allclose(direct.iri, result.iri, rtol=1e-10)


def quarter_car_sinusoid_iri(wavelength: float, amplitude: float, base: float) -> float:
    """Closed-form steady-state IRI (m/km) of R(x) = a sin(2 pi x / wavelength).

    The Golden Car (k1 = 653, k2 = 63.3, c = 6, mu = 0.15 per unit sprung mass) at 80 km/h
    sees y(t) = a sin(w t), w = 2 pi v / wavelength. From its two equations of motion,
        (-w^2 + i w c + k2) Zs - (i w c + k2) Zu = 0,
        -(i w c + k2) Zs + (-mu w^2 + i w c + k1 + k2) Zu = k1 Y,
    the suspension rate is (i w)(Zs - Zu) Y; the mean of |A sin| is 2 A / pi, so
    IRI = 2 w |Zs - Zu| a / (pi v). The 250 mm moving average of the slope multiplies the
    amplitude by |sinc(base / wavelength)|.
    """
    k1, k2, c, mu = 653.0, 63.3, 6.0, 0.15
    v = 80.0 / 3.6
    w = 2.0 * np.pi * v / wavelength
    s = 1j * w
    m = np.array([[s * s + c * s + k2, -(c * s + k2)], [-(c * s + k2), mu * s * s + c * s + k1 + k2]])
    zs, zu = np.linalg.solve(m, np.array([0.0, k1]))
    a_eff = amplitude * abs(np.sinc(base / wavelength))
    return 1000.0 * 2.0 * w * abs(zs - zu) * a_eff / (np.pi * v)


@pytest.mark.parametrize("wavelength", [1.0, 2.0, 5.0, 10.0, 20.0, 50.0])
def test_iri_sinusoid_matches_frequency_response(wavelength):
    """Third 100 m segment (transient decayed to < 1e-10) on a 0.01 m grid, 250 mm average.

    Measured relative errors: 2e-5 (1 m), 1.1e-4 (2 m, near the 1.5 Hz body resonance),
    < 3e-6 for the longer waves: O((pi h / wavelength)^2) from holding the slope over a step and
    sampling |Z1 - Z3| at step ends. Tolerance 5e-4. Without the moving-average factor the
    closed form would be off by 10 % at 1 m, and a wrong damping or mass ratio by much more.
    """
    h, a = 0.01, 1e-3
    x = h * np.arange(31_001)  # 0..310 m, so the third segment ends 10 m before the profile
    e = a * np.sin(2 * np.pi * x / wavelength)
    result = iri(x, e, 100.0)
    assert result.base_length == pytest.approx(0.25)
    expected = quarter_car_sinusoid_iri(wavelength, a, result.base_length)
    assert result.iri.size == 3
    assert result.iri[2] == pytest.approx(expected, rel=5e-4)
    # IRI is linear in the amplitude
    assert iri(x, 3 * e, 100.0).iri[2] == pytest.approx(3 * result.iri[2], rel=1e-12)


def test_iri_is_zero_on_a_ramp_and_independent_of_offset():
    x = 0.25 * np.arange(801)
    assert np.all(iri(x, 0.01 * x + 5.0, 50.0).iri < 1e-12)
    x, e = _sorel_profile("profile_1.txt")
    a = iri(x, e, 100.0)
    b = iri(x, e - 583.0, 100.0)
    np.testing.assert_allclose(a.iri, b.iri, rtol=1e-9)


def test_iri_defaults_one_segment():
    x, e = _sorel_profile("profile_1.txt")
    result = iri(x, e)
    assert result.start.tolist() == [478.0] and result.end.tolist() == [1022.0]
    assert result.overall == result.iri[0]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"segment_length": 1000.0}, "segment_length"),
        ({"segment_length": -20.0}, "segment_length"),
        ({"start": 10.0}, "start"),
        ({"start": 1022.0}, "start"),
        ({"speed_kmh": 0.0}, "speed_kmh"),
        ({"init_length": 0.0}, "init_length"),
        ({"start": 1015.0, "init_length": 11.0}, "init_length"),
    ],
)
def test_iri_bad_input(kwargs, field):
    x, e = _sorel_profile("profile_1.txt")
    with pytest.raises(InputError) as info:
        iri(x, e, **kwargs)
    assert info.value.field == field


def test_iri_bad_arrays():
    with pytest.raises(InputError):
        iri(np.array([0.0, 1.0, 1.0]), np.zeros(3))
    with pytest.raises(InputError):
        iri(np.arange(5.0), np.zeros(4))


def test_core_imports_no_plotting():
    """vbisi.model.road is core: importing it must not pull in matplotlib or file-reading edges."""
    code = (
        "import sys, vbisi.model.road; "
        "print(any(m in sys.modules for m in ('matplotlib', 'vbisi.io.profiles', 'vbisi.cli.commands')))"
    )
    src = str(Path(__file__).resolve().parents[1] / "src")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (src, env.get("PYTHONPATH", "")) if p)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.strip() == "False"
