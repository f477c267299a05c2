"""Simulate a crossing, identify it, write the report: the main workflow from Python.

    python examples/simulate_identify_report.py [OUT_DIR]

The same as ``vbisi simulate`` + ``vbisi identify`` + ``vbisi report`` (and as ``vbisi demo
--noise``), with the same defaults. The prior in ``identification.toml`` is drawn within
+-20 % of the truth, so the ratios printed are what a user with a fair prior gets.
"""

import sys
from pathlib import Path

import vbisi


def main(out: Path) -> dict:
    # 1. the paper's case (Table 2) with the paper's sensor noise; any scenario TOML works too
    scenario = vbisi.load_scenario(None, preset="paper")
    doc = scenario.to_dict()  # every value resolved; edit any of them
    doc["run"]["noise_rms"] = [0.067, 0.072, 0.058, 0.058]  # m/s^2, the paper's sensor noise
    doc["run"]["noise_seed"] = 1
    crossing = vbisi.simulate(doc, out=out / "run")  # run.csv, truth.json, identification.toml
    f_true = crossing.truth()["bridge_frequencies_hz"][0]
    print(f"simulated {crossing.result.t.size} steps; true bridge f1 = {f_true:.3f} Hz")

    # 2. identify from the files, as a user with measured data would
    result = vbisi.identify(out / "run" / "run.csv", out / "run" / "identification.toml", out=out / "id")
    f1 = result.uncertainty["derived"]["f1_hz"]
    lo, hi = f1["ci95"]
    state = "converged" if result.success else "NOT converged"
    print(
        f"identified ({state}, {result.nfev} evaluations): f1 = {f1['value']:.3f} Hz, 95 % {lo:.3f}..{hi:.3f}"
    )

    # 3. the HTML report (true values from truth.json beside run.csv)
    page = vbisi.write_report(out / "id")
    print(f"report: {page}")
    return {"f1_hz": f1["value"], "f1_ci95": [lo, hi], "f1_true": f_true, "success": bool(result.success)}


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("example-simulate-identify"))
