"""Intervals written with the digits that make their ends differ (vbisi.base.text, the report's
vbisi.present.html.interval and the command line's interval_text: one implementation)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from vbisi.base.text import interval_ends, significant
from vbisi.cli.commands import interval_text
from vbisi.present.html import interval


def _value(html_number: str) -> float:
    """A number of the report back as a float (``5.470 × 10<sup>10</sup>``, U+2212 minus)."""
    text = html_number.replace("−", "-")
    m = re.fullmatch(r"(-?[\d.]+)(?: × 10<sup>(-?\d+)</sup>)?", text)
    assert m, html_number
    return float(m[1]) * (10.0 ** int(m[2]) if m[2] else 1.0)


def test_interval_ends_differ_and_read_back_within_their_last_digit():
    """Random intervals over twenty decades, some only a few ulps wide: the two ends always
    differ, read back to within half a unit of their last written digit, and keep their order."""
    rng = np.random.default_rng(11)
    for _ in range(400):
        centre = 10.0 ** rng.uniform(-6, 14) * rng.choice((-1, 1))
        width = abs(centre) * 10.0 ** rng.uniform(-8, 0)
        lo, hi = centre - width / 2, centre + width / 2
        a, b = interval(np.array([lo, hi]).tolist()).split(" … ")
        assert a != b
        va, vb = _value(a), _value(b)
        assert va <= vb
        for text, v, exact in ((a, va, lo), (b, vb, hi)):
            mant = text.split(" × ")[0].replace("−", "-")
            decimals = len(mant.split(".")[1]) if "." in mant else 0
            scale = (
                10.0 ** int(text.split("<sup>")[1].split("<")[0].replace("−", "-"))
                if "<sup>" in text
                else 1.0
            )
            assert abs(v - exact) <= 0.5 * 10.0**-decimals * scale * (1 + 1e-9), (text, exact)


@pytest.mark.parametrize(
    ("lo", "hi", "ends"),
    [
        (3.05094, 3.05100, ("3.0509", "3.0510")),  # the report's old "3.051 … 3.051"
        (2.1797, 2.1803, ("2.1797", "2.1803")),  # and "2.18 … 2.18"
        (2553.2, 4104.9, ("2553", "4105")),
        (5.47e10, 5.531e10, ("5.470e+10", "5.531e+10")),
        (-0.0123, 0.0045, ("-0.01230", "0.00450")),
    ],
)
def test_interval_ends_of_known_cases(lo, hi, ends):
    assert interval_ends(lo, hi) == ends


def test_significant_keeps_trailing_zeros_at_a_shared_scale():
    assert significant(3.051, 5) == "3.0510"
    assert significant(0.0045, 4, scale=0.0123) == "0.00450"  # the decimals of 0.01230
    assert significant(1.0e-7, 3) == "1.00e-07"


def test_missing_or_broken_intervals_are_a_dash_and_the_cli_name_still_works():
    for ci in (None, [], [1.0], [None, 2.0], [math.nan, 1.0], ["a", "b"]):
        assert interval(ci) == "–"
    assert interval_text(3.0511, 3.0514) == "3.0511..3.0514"
