"""Registration of crossings on their road (vbisi.inverse.registration).

The truth is the shift applied: every crossing sees one random road (an ISO 8608 profile) at its own
offset, with its own noise of the level the identified roads carry (white, 0.7 of the road's RMS,
plus a double-integrated random walk), so a recovered offset is checked against the offset that
made the data, and an interval against how often it holds the truth.
"""

from __future__ import annotations

import numpy as np
import pytest

from vbisi.errors import InputError
from vbisi.inverse.registration import register, register_pair
from vbisi.model.road import iso8608_profile

X = np.arange(-5.0, 35.0, 0.008)
"""m: a crossing's measured road grid (a 30 m bridge and its approaches)."""


@pytest.fixture(scope="module")
def road():
    return iso8608_profile("A", -40.0, 80.0, 3, dx=0.01)


def _crossing(road, d, rng, noise=0.7):
    true = road.elevation_at(X + d)  # the axles were d further along than X says
    walk = np.cumsum(np.cumsum(rng.standard_normal(X.size))) * 1e-7
    walk -= np.polyval(np.polyfit(X, walk, 3), X)
    return true + walk + noise * np.std(true) * rng.standard_normal(X.size)


def _campaign(road, n, seed):
    rng = np.random.default_rng(seed)
    d = rng.choice([-1.0, 1.0], n) * rng.uniform(0.2, 0.6, n)
    return d, [_crossing(road, v, rng) for v in d]


def test_a_pair_recovers_the_shift_that_made_it(road):
    rng = np.random.default_rng(11)
    for da, db in ((0.0, 0.37), (0.25, -0.41), (-0.5, 0.55)):
        p = register_pair(X, _crossing(road, da, rng), X, _crossing(road, db, rng))
        assert p.significant, p
        assert abs(p.offset - (db - da)) < max(4 * p.std, 0.005), p
        assert abs(p.offset - (db - da)) < 0.06
        assert 0 < p.std < 0.06
        assert p.z > p.threshold


def test_unrelated_roads_and_noise_are_refused(road):
    rng = np.random.default_rng(5)
    a = road.elevation_at(X)
    passed = 0
    for s in range(15):
        other = iso8608_profile("A", -40.0, 80.0, 100 + s, dx=0.01).elevation_at(X)
        passed += register_pair(X, a, X, other).significant
    noise = register_pair(X, a, X, rng.standard_normal(X.size) * np.std(a))
    assert passed <= 1  # alpha = 1e-3 over the lag range: 15 tries pass about 0.015 times
    assert not noise.significant and "below" in noise.reason
    short = register_pair(X[:500], a[:500], X[:500], a[:500])
    assert not short.significant and "share" in short.reason


def test_register_recovers_relative_offsets_with_calibrated_errors(road):
    d, roads = _campaign(road, 10, 21)
    reg = register([X] * d.size, roads, prior_sigma=0.4)
    assert reg.registered.all()
    err = reg.relative - (d - d.mean())
    assert np.sqrt(np.mean(err**2)) < 0.03
    z = err / reg.relative_std
    assert 0.3 < np.sqrt(np.mean(z**2)) < 2.0, z
    assert abs(np.mean(reg.relative)) < 1e-12
    # the absolute level: the prior's (mean 0) to sigma / sqrt(n), sigma the larger of the prior
    # width and the registered offsets' own scatter (which is the biases' scatter)
    assert abs(reg.scatter - np.std(d, ddof=1)) < 0.05
    assert reg.sigma == max(0.4, reg.scatter)
    assert reg.absolute_std == pytest.approx(reg.sigma / np.sqrt(d.size))
    np.testing.assert_allclose(reg.offsets, reg.relative + reg.absolute)
    np.testing.assert_allclose(reg.std, np.sqrt(np.diag(reg.covariance)))
    lo, hi = reg.absolute_ci95
    assert lo < d.mean() < hi
    doc = reg.to_json()
    assert len(doc["pairs"]) == d.size * (d.size - 1) // 2
    assert doc["absolute_m"]["std"] == pytest.approx(reg.absolute_std)


def test_the_absolute_uncertainty_falls_as_one_over_root_n(road):
    _, roads = _campaign(road, 8, 4)
    stds = [register([X] * k, roads[:k], prior_sigma=0.5).absolute_std for k in (2, 8)]
    assert stds[0] / stds[1] == pytest.approx(2.0, rel=1e-9)  # sigma = 0.5 > their scatter


def test_a_crossing_the_other_way_is_registered_in_its_own_direction(road):
    rng = np.random.default_rng(8)
    length = 30.0
    d = np.array([0.3, -0.2, 0.45])
    roads = [_crossing(road, v, rng) for v in d[:2]]
    # crossing 2 drove from the far end: its position x' runs from x = length, and its axles were
    # d[2] further along its own way, i.e. at x = length - (x' + d[2])
    xr = length - X[::-1]
    rr = road.elevation_at(length - (xr + d[2]))
    rr = rr + 0.5 * np.std(rr) * rng.standard_normal(rr.size)
    reg = register([X, X, xr], [*roads, rr], reverse=[False, False, True], length=length, prior_sigma=0.5)
    assert reg.registered.all()
    f = d * [1, 1, -1]  # in the forward direction
    np.testing.assert_allclose(reg.relative, f - f.mean(), atol=0.03)
    np.testing.assert_allclose(reg.offsets, [1, 1, -1] * (reg.relative + reg.absolute))
    with pytest.raises(InputError):
        register([X, X, xr], [*roads, rr], reverse=[False, False, True])


def test_an_unrelated_crossing_is_left_unregistered_at_its_prior(road):
    d, roads = _campaign(road, 4, 9)
    other = iso8608_profile("A", -40.0, 80.0, 77, dx=0.01).elevation_at(X)
    reg = register([X] * 5, [*roads, other], prior_sigma=0.3, prior_mean=[0, 0, 0, 0, 0.1])
    assert reg.registered.tolist() == [True] * 4 + [False]
    assert reg.offsets[4] == 0.1 and reg.std[4] == 0.3
    assert np.isnan(reg.relative[4])
    np.testing.assert_allclose(reg.relative[:4], d - d.mean(), atol=0.03)
    nothing = register([X], [roads[0]], prior_sigma=0.3)
    assert not nothing.registered.any() and nothing.offsets[0] == 0.0


def test_both_axles_roads_are_averaged(road):
    rng = np.random.default_rng(2)
    d = np.array([0.1, -0.3, 0.2])
    roads = [np.column_stack([_crossing(road, v, rng, 1.0), _crossing(road, v, rng, 1.0)]) for v in d]
    reg = register([X] * 3, roads, prior_sigma=0.4)
    np.testing.assert_allclose(reg.relative, d - d.mean(), atol=0.03)
    with pytest.raises(InputError):
        register([X, X], [roads[0], roads[1][:-1]])


def test_a_template_whose_span_rounds_below_its_steps_is_registered(road):
    # The refinement (register's second stage) compares each crossing with the others' mean road
    # on a grid lo + 0.005 k: a span of 7199 steps that rounds to 7198.99.., with the crossing's
    # grid reaching past the template's end less the lag range. The fine grid then lost the
    # template's last point and the core's last lag read past its end (IndexError in
    # blocks_peak: benchmarks/monitor_campaigns.py, 20 crossings a campaign).
    step = 0.005
    xa = -2.9979085057038346 + step * np.arange(7200)
    assert int(np.floor((xa[-1] - xa[0]) / step)) + 1 == xa.size - 1  # the rounding that bit
    xb = -2.9976518797764244 + 0.00891398974236468 * np.arange(4039)  # a crossing's grid
    assert xb[0] > xa[0] and xb[-1] > xa[-1] - 0.15
    for d in (0.0, 0.04, 0.09, -0.06):
        p = register_pair(
            xa, road.elevation_at(xa), xb, road.elevation_at(xb + d), step=step, max_offset=0.15
        )
        assert p.significant, p
        assert abs(p.offset - d) < 4 * p.std, p
