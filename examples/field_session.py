"""A field session: raw logger files -> preprocess -> identify.

    python examples/field_session.py [OUT_DIR [SESSION.toml ID.toml]]

Without SESSION.toml, ``vbisi simulate --raw`` first writes what a data logger gives (tilted
tri-axial accelerometers at their own rates, an engine line, GPS at 10 Hz, a bridge
accelerometer, session.toml) and the identification file of that vehicle and bridge. With
your own logger folder, give its session file (``[sensors]``, ``[vehicle]``, ``[bridge]``:
docs/interface.md) and an identification file (``vbisi scenario --identification`` prints
one to edit: ``[known]`` your vehicle's mass and wheelbase, the span; ``[prior]`` your best
guesses). ``vbisi preprocess`` turns the session into one run.csv per crossing, which
``vbisi.identify`` takes. A bad file stops the script with vbisi's one-line message
(status 2).
"""

import json
import sys
from pathlib import Path

import vbisi
from vbisi.cli.commands import main as vbisi_command


def _run(argv: list[str]) -> None:
    status = vbisi_command(argv)
    if status != 0:  # vbisi has printed one line saying what is wrong
        raise SystemExit(status)


def main(out: Path, session: Path | None = None, config: Path | None = None) -> dict:
    if session is None:
        # 1. a simulated field session (the paper's vehicle and bridge, field-like logs)
        raw = out / "raw"
        _run(["simulate", "--preset", "paper", "--raw", "--out", str(raw), "--quiet"])
        session, config = raw / "session.toml", raw / "identification.toml"
    config = vbisi.load_identification(config)  # a bad identification file stops here, before the work
    # 2. raw logs -> DIR/crossing_NN/run.csv (+ summary.json: rotations, GPS fit, bridge frequency)
    _run(["preprocess", str(session), "--out", str(out / "runs"), "--quiet"])
    summary = json.loads((out / "runs" / "summary.json").read_text())
    gps = summary["gps"]["fit_residual_rms_m"]
    print(f"{len(summary['crossings'])} crossing(s); GPS fit residual {gps:.2f} m")
    # 3. identify the first crossing; [known] must fit the run (wheelbase, span): vbisi checks
    result = vbisi.identify(out / "runs" / "crossing_01" / "run.csv", config, out=out / "id")
    f1 = result.uncertainty["derived"]["f1_hz"] if result.uncertainty else {"value": result.frequencies_hz[0]}
    state = "converged" if result.success else "NOT converged"
    print(f"f1 = {f1['value']:.3f} Hz from the vehicle alone ({state}); {out / 'id' / 'result.json'}")
    return {"f1_hz": f1["value"], "success": bool(result.success), "crossings": len(summary["crossings"])}


if __name__ == "__main__":
    args = sys.argv[1:]
    if len(args) not in (0, 1, 3):
        print("usage:" + __doc__.split("\n\n")[1].strip().removeprefix("python"), file=sys.stderr)
        raise SystemExit(2)
    try:
        main(
            Path(args[0]) if args else Path("example-field-session"),
            *(Path(a) for a in args[1:]),
        )
    except vbisi.InputError as err:  # the same one line as vbisi's commands, status 2
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
