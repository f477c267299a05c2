"""A field session: raw logger files -> preprocess -> identify.

    python examples/field_session.py [OUT_DIR]

``vbisi simulate --raw`` writes what a data logger gives (tilted tri-axial accelerometers at
their own rates, an engine line, GPS at 10 Hz, a bridge accelerometer, session.toml);
``vbisi preprocess`` turns it into one run.csv per crossing, which ``vbisi.identify`` takes
with the identification file that ``vbisi simulate`` wrote beside it.
"""

import json
import sys
from pathlib import Path

import vbisi
from vbisi.cli import main as vbisi_command


def main(out: Path) -> dict:
    raw = out / "raw"
    # 1. a simulated field session (on real data: the logger's folder and your session.toml)
    assert vbisi_command(["simulate", "--preset", "paper", "--raw", "--out", str(raw), "--quiet"]) == 0
    # 2. raw logs -> DIR/crossing_NN/run.csv (+ summary.json: rotations, GPS fit, bridge frequency)
    assert (
        vbisi_command(["preprocess", str(raw / "session.toml"), "--out", str(out / "runs"), "--quiet"]) == 0
    )
    summary = json.loads((out / "runs" / "summary.json").read_text())
    gps = summary["gps"]["fit_residual_rms_m"]
    print(f"{len(summary['crossings'])} crossing(s); GPS fit residual {gps:.2f} m")
    # 3. identify the first crossing; [known] must fit the run (wheelbase, span): vbisi checks
    result = vbisi.identify(
        out / "runs" / "crossing_01" / "run.csv", raw / "identification.toml", out=out / "id"
    )
    f1 = result.uncertainty["derived"]["f1_hz"] if result.uncertainty else {"value": result.frequencies_hz[0]}
    state = "converged" if result.success else "NOT converged"
    print(f"f1 = {f1['value']:.3f} Hz from the vehicle alone ({state})")
    return {"f1_hz": f1["value"], "success": bool(result.success), "crossings": len(summary["crossings"])}


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("example-field-session"))
