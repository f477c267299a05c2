"""Crossings of the paper's bridge over one road by vbisi's own simulator (a campaign for the
joint-fit tests: their mechanics, not their accuracy on data vbisi did not make)."""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np

import vbisi.cli.commands
from vbisi.app.workflows import build_road, make_objective
from vbisi.inverse.objective import Measurement
from vbisi.io.config import parse_identification, parse_scenario
from vbisi.io.templates import identification_template
from vbisi.model.params import Known, pack
from vbisi.model.simulation import add_noise, constant_speed_path, simulate
from vbisi.model.vehicle import half_car


def identification_config(known: Known | None = None):
    """The identification file the paper preset's template writes, with ``known`` (default: the
    preset's truth) as its knowns."""
    scenario = parse_scenario(tomllib.loads(vbisi.cli.commands._preset_text("paper")), "preset:paper")
    config = parse_identification(tomllib.loads(identification_template(scenario.vehicle, scenario.beam)))
    return dataclasses.replace(config, known=known or Known.from_truth(scenario.vehicle, scenario.beam))


def simulated_runs(biases, speeds, cut_measured: bool = False):
    """Crossings of the paper's bridge over one road at ``speeds`` (m/s), positions shifted by
    ``biases`` (m): their objectives (noise 0.002 m/s^2, seeded per crossing), the truth and the
    identification config (the knowns the truth's). Each run covers true positions -8..38 m,
    or with ``cut_measured`` measured ones (as field runs, cut where their GPS says)."""
    scenario = parse_scenario(tomllib.loads(vbisi.cli.commands._preset_text("paper")), "preset:paper")
    config = identification_config()
    road = build_road(scenario.road, -20.0, 50.0)
    objs = []
    for k, (b, v) in enumerate(zip(biases, speeds, strict=True)):
        lead = float(b) if cut_measured else 0.0
        path = constant_speed_path(v, scenario.run.dt, -8.0 - lead, 38.0 - lead, scenario.vehicle.wheelbase)
        res = simulate(half_car(scenario.vehicle), scenario.beam, road, path)
        acc = add_noise(res.zdd, np.full(4, 0.002), np.random.default_rng(k))
        objs.append(make_objective(Measurement(res.t, res.x_axles + b, acc, source=f"c{k}"), config))
    return objs, pack(scenario.vehicle, scenario.beam), config


def joint_fits(objs, prior, monkeypatch, variants: dict[str, dict[str, object]]) -> dict:
    """One shared-road joint fit of ``objs`` per variant (offsets free under N(0, 0.5^2), the
    known noise 0.002 m/s^2), each with the :mod:`vbisi.inverse.joint` attributes it names set:
    two paths of one fit compared on the same campaign."""
    import vbisi.inverse.joint as joint_module
    from vbisi.inverse.identify import identify
    from vbisi.inverse.nuisance import Nuisance

    fits = {}
    for label, settings in variants.items():
        for name, value in settings.items():
            monkeypatch.setattr(joint_module, name, value)
        fits[label] = identify(
            joint_module.JointObjective(objs, road="shared"),
            prior,
            rng=0,
            noise_rms=np.full(4, 0.002),
            nuisance=Nuisance(offset="free", offset_sigma=0.5),
        )
    return fits
