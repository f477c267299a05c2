"""Many crossings: a batch of identifications, a joint estimate, one batch report.

    python examples/batch_joint.py [OUT_DIR] [N_CROSSINGS]

Each crossing is simulated with its own sensor noise into session_1/crossing_NN/run.csv;
``vbisi batch --joint`` identifies every run (on a local Dask cluster) and then the shared
vehicle and bridge from all of them together, and prints its summary: the runs counted by their
fit's verdict (``ok`` only where the fit check found neither a misfit nor another optimum), the
runs combined under their one shared prior, and the joint fit's verdict; ``vbisi report
BATCH_DIR`` writes one page with every run's f1 and key parameters with their intervals (greyed
where the prior supplied them), the runs combined, the joint estimate and the failures.
"""

import json
import sys
from pathlib import Path

import vbisi
from vbisi.app.batch_summary import verdict
from vbisi.cli.commands import main as vbisi_command


def main(out: Path, n: int = 3) -> dict:
    scenario = vbisi.load_scenario(None, preset="paper")
    runs = []
    for i in range(1, n + 1):
        doc = scenario.to_dict()  # every value resolved; edit any of them
        doc["run"]["noise_rms"] = [0.067, 0.072, 0.058, 0.058]  # m/s^2, the paper's sensor noise
        doc["run"]["noise_seed"] = i  # each crossing its own noise
        folder = out / "session_1" / f"crossing_{i:02d}"
        vbisi.simulate(doc, out=folder)  # the same identification.toml in each (prior seed 0)
        runs.append(str(folder / "run.csv"))
    config = out / "session_1" / "crossing_01" / "identification.toml"
    batch = out / "batch"
    argv = [
        "batch",
        *runs,
        "--config",
        str(config),
        "--out",
        str(batch),
        "--joint",
        "--workers",
        "1",
    ]
    for command in (argv, ["report", str(batch), "--quiet"], ["report", str(batch / "joint"), "--quiet"]):
        status = vbisi_command(command)  # batch; the batch page; the joint estimate's page
        if status != 0:  # vbisi has printed what went wrong (3: some runs failed, see summary.csv)
            raise SystemExit(status)
    summary = json.loads((batch / "summary.json").read_text())
    joint = json.loads((batch / "joint" / "result.json").read_text())
    f1 = joint["uncertainty"]["f1_hz"]  # value, ci95, prior_share, determined
    word, why = verdict(joint)  # "ok", or "misfit", "ambiguous": what the fit check says
    print(
        f"joint f1 = {f1['value']:.3f} Hz (95 % {f1['ci95'][0]:.3f}..{f1['ci95'][1]:.3f}) from "
        f"{len(joint['run'])} runs: {word} ({'; '.join(why)})"
    )
    print(f"reports: {batch / 'report.html'}, {batch / 'joint' / 'report.html'}")
    return {"summary": summary, "joint": joint}


if __name__ == "__main__":
    args = sys.argv[1:]
    if len(args) > 2 or (len(args) == 2 and not (args[1].isdigit() and int(args[1]) >= 1)):
        print("usage:" + __doc__.split("\n\n")[1].strip().removeprefix("python"), file=sys.stderr)
        raise SystemExit(2)
    main(Path(args[0]) if args else Path("example-batch"), int(args[1]) if len(args) == 2 else 3)
