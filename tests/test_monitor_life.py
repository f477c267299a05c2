"""Named damage in [bridge], the bridge-life generator, and batch --store end to end."""

from __future__ import annotations

import json
import tomllib
from importlib import resources

import numpy as np
import pytest

from vbisi.app.life import LifeSpec, plan_life, simulate_life_crossing, write_life
from vbisi.cli.commands import main
from vbisi.errors import InputError
from vbisi.io.config import parse_scenario
from vbisi.model.bridge import natural_frequencies
from vbisi.model.damage import damage_factors


def paper(**bridge_extra):
    data = tomllib.loads(resources.files("vbisi").joinpath("presets", "paper.toml").read_text("utf-8"))
    data["bridge"].update(bridge_extra)
    return parse_scenario(data, "paper")


def test_element_damage_scales_that_element():
    sc = paper(damage=[{"element": 4, "factor": 0.9}, {"element": 4, "factor": 0.5}])
    assert sc.beam.EI == pytest.approx((5.5e10,) * 3 + (5.5e10 * 0.45,) + (5.5e10,) * 3)


def test_crack_model_closed_forms():
    le = 30.0 / 7
    # a zone covering exactly element 2: that element's EI is the ligament's, (1 - a)^3
    f = damage_factors([{"crack": 1.5 * le, "depth": 0.4, "zone": le}], 30.0, 7)
    np.testing.assert_allclose(f, [1, 0.6**3, 1, 1, 1, 1, 1])
    # half of element 1 at a 50 % crack: compliances in series, 1 / (0.5 + 0.5 / 0.125) = 2 / 9
    f = damage_factors([{"crack": le / 4, "depth": 0.5, "zone": le / 2}], 30.0, 7)
    np.testing.assert_allclose(f[0], 2 / 9)
    np.testing.assert_allclose(f[1:], 1)
    # a zero-depth crack changes nothing
    np.testing.assert_allclose(damage_factors([{"crack": 10.0, "depth": 0.0}], 30.0, 7), 1)


def test_damage_lowers_f1_by_the_modal_strain_energy_share():
    # first-order perturbation: d log f1 = 0.5 * (strain-energy share of element j) * d log EI_j,
    # the share from a 0.1 % loss; the 10 % loss must follow it to first order (5 %), and the
    # middle element holds more than an even share (1/7) of the first mode's strain energy
    base = paper().beam
    f0 = natural_frequencies(base, 1)[0]
    small = natural_frequencies(paper(damage=[{"element": 4, "factor": 0.999}]).beam, 1)[0]
    share = 2 * np.log(f0 / small) / -np.log(0.999)
    f10 = natural_frequencies(paper(damage=[{"element": 4, "factor": 0.9}]).beam, 1)[0]
    assert np.log(f10 / f0) == pytest.approx(0.5 * share * np.log(0.9), rel=0.05)
    assert 1 / 7 < share < 0.3


@pytest.mark.parametrize(
    "damage, field",
    [
        ([{"element": 8, "factor": 0.9}], "bridge.damage[0].element"),
        ([{"element": 2, "factor": 0.0}], "bridge.damage[0].factor"),
        ([{"crack": 40.0, "depth": 0.2}], "bridge.damage[0].crack"),
        ([{"crack": 4.0, "depth": 1.0}], "bridge.damage[0].depth"),
        ([{"element": 2, "factor": 0.9, "colour": 1}], "bridge.damage[0]"),
        ({"element": 2}, "bridge.damage"),
    ],
)
def test_bad_damage_names_the_field(damage, field):
    with pytest.raises(InputError) as exc:
        paper(damage=damage)
    assert exc.value.field == field and exc.value.source == "paper"


def test_life_plan_follows_its_spec():
    base = paper()
    loss = ({"element": 4, "factor": 0.9},)
    spec = LifeSpec(months_healthy=12, months_damaged=2, per_month=20, damage=loss, seasonal_f1=0.03, seed=3)
    plan = plan_life(base, spec)
    assert len(plan) == 14 * 20
    days = np.array([c.day for c in plan])
    assert np.all(np.diff(days) >= 0)
    assert [c.damaged for c in plan] == [i >= 240 for i in range(280)]
    ms = np.array([c.scenario.vehicle.ms for c in plan]) / base.vehicle.ms
    assert ms.min() >= 0.9 and ms.max() <= 1.1 and ms.std() > 0.04
    v = np.array([c.scenario.run.speed for c in plan])
    assert v.min() >= 7.0 and v.max() <= 10.0
    assert len({c.scenario.road.seed for c in plan}) == 280
    # the season: f1 of a uniformly scaled beam goes as sqrt(EI), so +-3 % at the extremes
    f0 = natural_frequencies(base.beam, 1)[0]
    f1 = np.array([natural_frequencies(c.scenario.beam, 1)[0] for c in plan[:240]]) / f0
    assert f1.max() == pytest.approx(1.03, abs=0.002) and f1.min() == pytest.approx(0.97, abs=0.002)
    # colder is stiffer, and the recorded temperature is the season's within its error
    T = np.array([c.temperature for c in plan[:240]])
    assert np.corrcoef(T, f1)[0, 1] < -0.99
    # damage: element 4 alone, by its factor, on top of the season
    c = plan[250]
    ratio = np.array(c.scenario.beam.EI) / (np.array(base.beam.EI) * c.temperature_factor)
    np.testing.assert_allclose(ratio, [1, 1, 1, 0.9, 1, 1, 1])


def test_life_crossing_noise_is_the_fraction_of_each_channels_rms():
    plan = plan_life(paper(), LifeSpec(months_healthy=1, months_damaged=0, per_month=1, noise_fraction=0.05))
    cr = simulate_life_crossing(plan[0])
    clean = cr.result.zdd
    ratio = (cr.acc - clean).std(axis=0) / np.sqrt(np.mean(clean**2, axis=0))
    np.testing.assert_allclose(ratio, 0.05, rtol=0.05)


def test_write_life_gives_what_monitor_add_reads(tmp_path):
    base = paper()
    plan = plan_life(base, LifeSpec(months_healthy=1, months_damaged=0, per_month=2, seed=1))
    runs = write_life(tmp_path / "life", base, plan, bridge="Test bridge")
    assert len(runs) == 2
    meta = json.loads((runs[0].parent / "crossing.json").read_text())
    assert meta["bridge"] == "Test bridge" and meta["time"].startswith("2024-01")
    ident = tomllib.loads((runs[0].parent / "identification.toml").read_text())
    assert ident["known"]["M"] == pytest.approx(plan[0].scenario.vehicle.total_mass, rel=1e-5)
    assert ident["prior"]["EI"] == pytest.approx(5.5e10)  # the blueprint, not the truth


@pytest.mark.slow
def test_batch_store_adds_each_result_as_it_lands(tmp_path, capsys):
    base = paper()
    plan = plan_life(base, LifeSpec(months_healthy=1, months_damaged=0, per_month=3, seed=2))
    runs = write_life(tmp_path / "life", base, plan, bridge="B")
    store = tmp_path / "s.sqlite"
    argv = ["batch", *map(str, runs), "--config", str(runs[0].parent / "identification.toml"),
            "--out", str(tmp_path / "out"), "--workers", "1", "--store", str(store), "--quiet"]  # fmt: skip
    assert main(argv) == 0
    assert main(["monitor", "list", str(store), "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["bridge"] == "B" and row["crossings"] == 3
    # again without --quiet: every run resumed, every crossing already in the store, and said so
    assert main(argv[:-1]) == 0
    assert f"store: 0 crossings added to {store} (3 already there)" in capsys.readouterr().out
