"""``vbisi batch --joint`` over crossings driven both ways (issue 25, "both directions of travel").

Two crossings of the paper's bridge by vbisi's own simulator, one driven from x = 0 and one from
the far end (simulated in its own frame: the bridge's ``EI_j`` mirrored, the road ``r(L - x)``),
element 2 stiffened so that the bridge is not its own mirror image. Each run's ``crossing.json``
says its direction. What is checked is the plumbing the fit's own tests
(tests/test_joint_scale_reverse.py) do not reach: the batch hands the directions to the joint
fit, result.json records the frame, the joint result is stale when a direction changes, and the
store takes the campaign in the first run's frame — and refuses it when the sidecars no longer
say what the fit was told.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib

import numpy as np
import pytest

import vbisi.cli.commands
from vbisi.app.batch import run_batch
from vbisi.app.workflows import build_road
from vbisi.errors import InputError
from vbisi.io.config import parse_scenario
from vbisi.io.files import write_csv
from vbisi.io.ingest import records_from_path
from vbisi.io.templates import identification_template
from vbisi.model.road import RoadProfile
from vbisi.model.simulation import add_noise, constant_speed_path, simulate
from vbisi.model.vehicle import half_car


@pytest.fixture(scope="module")
def both_ways(tmp_path_factory):
    root = tmp_path_factory.mktemp("both_ways")
    scenario = parse_scenario(tomllib.loads(vbisi.cli.commands._preset_text("paper")), "preset:paper")
    ei = np.array(scenario.beam.EI, dtype=float)
    ei[1] *= 1.5
    beam = dataclasses.replace(scenario.beam, EI=tuple(ei))
    mirrored = dataclasses.replace(beam, EI=tuple(ei[::-1]))
    road = build_road(scenario.road, -20.0, 50.0)
    x = np.linspace(road.x_min, road.x_max, 14001)
    e = road.elevation_at(x)
    roads = {1: RoadProfile(x, e, "linear"), -1: RoadProfile(beam.length - x[::-1], e[::-1], "linear")}
    paths = []
    for k, (d, v) in enumerate(((1, 8.5), (-1, 9.5))):
        path = constant_speed_path(v, scenario.run.dt, -8.0, 38.0, scenario.vehicle.wheelbase)
        res = simulate(half_car(scenario.vehicle), beam if d == 1 else mirrored, roads[d], path)
        acc = add_noise(res.zdd, np.full(4, 0.002), np.random.default_rng(k))
        folder = root / f"c{k}"
        folder.mkdir()
        cols = {"t": res.t, "x1": res.x_axles[:, 0], "x2": res.x_axles[:, 1]}
        cols.update({c: acc[:, j] for j, c in enumerate(("acc_s1", "acc_s2", "acc_u1", "acc_u2"))})
        write_csv(folder / "run.csv", cols)
        (folder / "crossing.json").write_text(
            json.dumps({"time": f"2026-05-0{k + 1}T10:00:00Z", "bridge": "B1", "direction": d})
        )
        paths.append(folder / "run.csv")
    text = identification_template(scenario.vehicle, beam)
    text = text.replace('optimizer = "robust"', 'optimizer = "least-squares"')
    cfg = root / "identification.toml"
    cfg.write_text(text + '\n[joint]\nroad = "own"\n')
    out = root / "out"
    summary = run_batch(paths, cfg, out, joint=True, n_workers=1)
    return root, paths, cfg, out, summary


def _joint_doc(out):
    (folder,) = [p.parent for p in out.glob("*/result.json") if "joint" in json.loads(p.read_text())]
    return folder, json.loads((folder / "result.json").read_text())


def test_the_batch_tells_the_joint_fit_each_runs_direction(both_ways):
    _, _, _, out, summary = both_ways
    assert summary.joint is not None and summary.joint.status != "failed", summary.joint
    _, doc = _joint_doc(out)
    assert [r["direction"] for r in doc["joint"]["runs"]] == [1, -1]


def test_the_store_takes_the_campaign_in_the_first_runs_frame(both_ways):
    _, _, _, out, _ = both_ways
    folder, _ = _joint_doc(out)
    (record,) = records_from_path(folder)
    assert record.direction == 1 and record.kind == "joint"


def test_the_store_refuses_a_campaign_whose_sidecars_changed_direction(both_ways, tmp_path):
    root, _, _, out, _ = both_ways
    folder, doc = _joint_doc(out)
    side = root / "c1" / "crossing.json"
    before = side.read_text()
    try:
        side.write_text(json.dumps({**json.loads(before), "direction": 1}))
        with pytest.raises(InputError, match="directions"):
            records_from_path(folder)
        # a joint result that was not told the directions keeps the old rule: one frame
        side.write_text(before)
        for r in doc["joint"]["runs"]:
            r.pop("direction")
        (folder / "result.json").write_text(json.dumps(doc))
        with pytest.raises(InputError, match="one frame"):
            records_from_path(folder)
    finally:
        side.write_text(before)


def test_a_changed_direction_makes_the_joint_result_stale(both_ways, tmp_path):
    import shutil

    root, paths, cfg, out, _ = both_ways
    copy = tmp_path / "out"
    shutil.copytree(out, copy)  # the module's batch stays as it was for the other tests
    side = root / "c1" / "crossing.json"
    before = side.read_text()
    try:
        side.write_text(json.dumps({**json.loads(before), "direction": 1}))
        again = run_batch(paths, cfg, copy, joint=True, n_workers=1)
        assert again.stale >= 1 and not again.joint.resumed
    finally:
        side.write_text(before)


def test_a_named_cluster_takes_the_joint_fits_per_crossing_work(both_ways, tmp_path):
    """With ``--scheduler`` the joint task spreads its per-crossing Jacobian work over the
    cluster (``RunMap`` of a ``worker_client``): the same estimate as the batch here."""
    from dask.distributed import LocalCluster

    _, paths, cfg, out, _ = both_ways
    _, here = _joint_doc(out)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        spread = run_batch(paths, cfg, tmp_path / "spread", joint=True, scheduler=cluster.scheduler_address)
    assert spread.joint.status != "failed", spread.joint
    _, there = _joint_doc(tmp_path / "spread")
    # the same fit; its last digits follow the processes' BLAS rounding, so within 1e-3 of each
    # parameter's posterior sd (the fit stops at xtol, not at a bit pattern)
    unc = here["uncertainty"]["parameters"]
    assert unc, "the joint result has intervals"
    for name, u in unc.items():
        p = here["parameters"][name]
        assert abs(np.log(there["parameters"][name] / p)) < 1e-3 * u["std_log"], name
