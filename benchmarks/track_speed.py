"""Preprocessing's track speed, with and without short-wave road content (issue 25).

Sessions from the independent generator (:mod:`vbisi.synth.independent`, raw logs by
:mod:`vbisi.synth.independent_raw`): vehicle classes, bridges, speeds and seeds below, each on
two ISO 8608 class A roads of one seed: ``short-wave`` (0.01-4 cycles/m, content in the axle
delays' band 20-45 Hz at these speeds) and ``smooth`` (the same road low-passed at 1 cycle/m:
at 6-12 m/s nothing above 6-12 Hz, as a smooth surface or tyre enveloping leaves). Each session
is put through :func:`vbisi.field.preprocess` with ``axle_delay`` on (the default) and off;
its first crossing's ``speed`` column is compared with the generator's speed on the run's clock
(RMS and largest error over the cut, m/s), and the front axle's position error less its mean
(the GPS bias) is given as its standard deviation (mm). ``delays`` is the number of axle-delay
observations kept, and whether the crossing's test kept them.

With ``--identify`` every session's crossing is also identified the way a user would
(``vbisi preprocess`` + ``vbisi identify``, default ``[method]``, the prior the truth times
``U(0.8, 1.2)`` per parameter, seeded) with ``axle_delay`` on and off: the f1 error of each,
marked ``(prior)`` where result.json says f1 is not determined by the crossing (its estimate is
the prior's).

    nice -n 5 python benchmarks/track_speed.py --out /tmp/track_speed [--identify]

Sessions are cached under ``OUT/sessions``; ``OUT/track_speed.json`` holds the rows. Prints a
Markdown table (docs/robustness.md, "Trustworthy delays", quotes a run).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

# (vehicle, bridge, speed m/s, variable speed, seed)
CASES = (
    ("stiff", "L30-3.05Hz", 8.1, False, 1),
    ("van", "L20-6.0Hz", 12.0, True, 2),
    ("heavy", "L20-6.0Hz", 8.1, True, 3),
    ("paper", "L30-3.05Hz", 8.1, False, 4),
    ("stiff", "L30.9-18.6Hz", 10.0, False, 5),
    ("van", "L30-3.05Hz", 6.0, False, 6),
)
ROADS = {"short-wave": 4.0, "smooth": 1.0}
"""Road's top wavenumber, cycles/m."""


def make_session(folder: Path, case, road: str) -> Path:
    """The raw session folder of one case on one road (cached), with ``truth.json``."""
    from vbisi.experiments.robustness import BRIDGES, VEHICLES
    from vbisi.io.files import write_json
    from vbisi.io.sessions import write_session
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import synthesize_session

    if (folder / "truth.json").exists():
        return folder
    veh, br, speed, variable, seed = case
    vehicle, beam = VEHICLES[veh], BRIDGES[br]
    profile = iso8608_profile(
        "A",
        -60.0,
        beam.length + vehicle.wheelbase + 60.0,
        np.random.default_rng(seed),
        band=(0.01, ROADS[road]),
    )
    changes = ((-35.0, -15.0, 0.1), (0.0, beam.length, -0.2)) if variable else ()
    res = simulate_crossing(vehicle, beam, profile, speed, changes=changes, x_start=-40.0, x_after=25.0)
    session, truth = synthesize_session(res, vehicle, beam, np.random.default_rng(seed + 1000))
    folder.mkdir(parents=True, exist_ok=True)
    write_session(folder, session)
    truth["session"] = {"case": list(case), "road": road, "road_top_cycles_per_m": ROADS[road]}
    write_json(folder / "truth.json", truth)  # last: marks a complete session
    return folder


def track_errors(folder: Path, axle_delay: bool) -> dict:
    """Speed and position errors of the first crossing preprocessed with ``axle_delay``."""
    from vbisi.field import preprocess
    from vbisi.io.sessions import read_session
    from vbisi.synth.independent import SpeedProfile

    truth = json.loads((folder / "truth.json").read_text())
    path = truth["path"]
    prof = SpeedProfile(
        path["x0"], path["v0"], tuple(tuple(c) for c in path["changes"]), x_end=path["x0"] + 500
    )
    session = read_session(folder / "session.toml")
    result = preprocess(session, replace(session.options, axle_delay=axle_delay))
    run = result.runs[0]
    ts = run.t_start + run.t - truth["timeline"]["t_move"]
    x, v, _ = prof.kinematics(ts)
    ev, ex = run.speed - v, run.x[:, 0] - x
    test = (getattr(run, "checks", None) or {}).get("axle_delay_test") or {}
    return {
        "speed_rms": float(np.sqrt(np.mean(ev**2))),
        "speed_max": float(np.max(np.abs(ev))),
        "position_sd_mm": 1000 * float(np.std(ex)),
        "delays": int(result.gps.get("axle_delays", 0)),
        "kept": test.get("kept"),
    }


def identify_f1(folder: Path, axle_delay: bool, out: Path) -> tuple[float, bool | None]:
    """f1 error of the first crossing, ``vbisi preprocess`` + ``vbisi identify`` (cached), and
    whether result.json calls f1 determined by the data (None where it does not say)."""
    from vbisi.experiments.robustness import BRIDGES, VEHICLES
    from vbisi.model.params import pack, parameter_names

    truth = json.loads((folder / "truth.json").read_text())
    veh, br, *_, seed = truth["session"]["case"]
    res_path = out / "id" / "result.json"
    if not res_path.exists():
        raw = out / "raw"
        if raw.exists():
            shutil.rmtree(raw)
        shutil.copytree(folder, raw)
        toml = (raw / "session.toml").read_text()
        toml = re.sub(r"axle_delay = \w+", f"axle_delay = {'true' if axle_delay else 'false'}", toml)
        (raw / "session.toml").write_text(toml)
        cmd = [sys.executable, "-m", "vbisi"]
        subprocess.run(
            [*cmd, "preprocess", str(raw / "session.toml"), "--out", str(out / "pre"), "--quiet"], check=True
        )
        vehicle, beam = VEHICLES[veh], BRIDGES[br]
        theta = pack(vehicle, beam)
        prior = theta * np.random.default_rng(seed + 900_000).uniform(0.8, 1.2, theta.size)
        p = dict(zip(parameter_names(beam.n_elements), prior.tolist(), strict=True))
        factor = vehicle.pitch_inertia / (vehicle.ms * vehicle.d1 * vehicle.d2)
        lines = ["[known]", f"M = {vehicle.total_mass!r}", f"D = {vehicle.wheelbase!r}"]
        lines += [f"length = {beam.length!r}", f"elements = {beam.n_elements}"]
        if abs(factor - 1.0) > 1e-12:
            lines.append(f"inertia_factor = {factor!r}")
        lines.append("[prior]")
        lines += [f"{k} = {v!r}" for k, v in p.items() if not k.startswith("EI_")]
        lines.append(f"EI = {[p[f'EI_{j + 1}'] for j in range(beam.n_elements)]!r}")
        (out / "identification.toml").write_text("\n".join(lines) + "\n")
        subprocess.run(
            [*cmd, "identify", str(out / "pre" / "crossing_01" / "run.csv"), "--config",
             str(out / "identification.toml"), "--out", str(out / "id"), "--quiet"],
            check=True,
        )  # fmt: skip
    doc = json.loads(res_path.read_text())
    f1 = doc["bridge_frequencies_hz"][0]
    f1_true = float(truth["bridge_frequencies_hz"][0])
    determined = ((doc.get("uncertainty") or {}).get("f1_hz") or {}).get("determined")
    return (float(f1) - f1_true) / f1_true, determined


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--identify", action="store_true", help="also identify each crossing (slow)")
    args = p.parse_args(argv)
    rows = []
    head = (
        "| session | road | delays kept (on) | speed RMS / max, on | speed RMS / max, off "
        "| position sd on / off, mm |"
    )
    if args.identify:
        head += " f1 error on | f1 error off |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for case in CASES:
        veh, br, speed, variable, seed = case
        name = f"{veh}-{br}-{speed:g}mps{'-var' if variable else ''}-s{seed}"
        for road in ROADS:
            t0 = time.perf_counter()
            folder = make_session(args.out / "sessions" / f"{name}-{road}", case, road)
            on, off = track_errors(folder, True), track_errors(folder, False)
            row = {"session": name, "road": road, "on": on, "off": off}
            line = (
                f"| {name} | {road} | {on['delays']} ({'kept' if on['kept'] else 'dropped'}) | "
                f"{on['speed_rms']:.3f} / {on['speed_max']:.3f} | "
                f"{off['speed_rms']:.3f} / {off['speed_max']:.3f} | "
                f"{on['position_sd_mm']:.0f} / {off['position_sd_mm']:.0f} |"
            )
            if args.identify:
                for key, flag in (("f1_on", True), ("f1_off", False)):
                    err, det = identify_f1(folder, flag, args.out / "identify" / f"{name}-{road}-{key}")
                    row[key], row[f"{key}_determined"] = err, det
                    line += f" {100 * err:+.2f} %{' (prior)' if det is False else ''} |"
            row["wall_s"] = time.perf_counter() - t0
            rows.append(row)
            print(line, flush=True)
    worst = max(max(r["on"]["speed_rms"], r["off"]["speed_rms"]) for r in rows)
    print(f"\nlargest speed RMS error over {len(rows)} sessions (axle_delay on and off): {worst:.3f} m/s")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "track_speed.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
