"""The ``vbisi`` command: a thin layer that loads, calls the library and writes.

Exit status: 0 success; 2 bad input (one line on stderr naming the file and field, nothing
written); 1 internal error.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

from vbisi.errors import ConvergenceError, InputError

PRESETS = ("paper", "truck")


def _preset_text(name: str) -> str:
    return resources.files("vbisi").joinpath("presets", f"{name}.toml").read_text("utf-8")


def _progress(args, total: int | None, desc: str, unit: str = "it"):
    """A tqdm bar on an interactive stderr (never with --quiet); None otherwise."""
    if getattr(args, "quiet", False) or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, leave=False, file=sys.stderr)


def _info(args, message: str) -> None:
    if not getattr(args, "quiet", False):
        print(message, file=sys.stderr)


# ---------------------------------------------------------------------------------------------
# commands
# ---------------------------------------------------------------------------------------------


def cmd_scenario(args) -> int:
    sys.stdout.write(_preset_text(args.preset))
    return 0


def _load_scenario(args):
    from vbisi.config import load_scenario, parse_scenario

    if (args.scenario is None) == (args.preset is None):
        raise InputError("give exactly one of SCENARIO.toml or --preset NAME", field="scenario")
    if args.scenario is not None:
        return load_scenario(args.scenario)
    import tomllib

    return parse_scenario(tomllib.loads(_preset_text(args.preset)), f"preset:{args.preset}")


def cmd_simulate(args) -> int:
    from vbisi.io import prepare_out_dir
    from vbisi.workflows import simulate_scenario, write_crossing

    scenario = _load_scenario(args)
    bar = _progress(args, None, "coupling iterations")

    def callback(it, eps):
        if bar is not None:
            bar.update(1)
            bar.set_postfix(change=f"{eps:.1e}")

    try:
        crossing = simulate_scenario(scenario, callback=callback)
    finally:
        if bar is not None:
            bar.close()
    out = prepare_out_dir(args.out)
    files = write_crossing(out, crossing)
    res = crossing.result
    _info(
        args,
        f"simulated {res.t.size} steps ({res.t[-1]:.2f} s) in {res.wall_s * 1e3:.1f} ms, "
        f"{res.iterations} coupling iterations; wrote {', '.join(str(f) for f in files)}",
    )
    return 0


# ---------------------------------------------------------------------------------------------
# parser
# ---------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``vbisi`` command."""
    from vbisi import __version__

    parser = argparse.ArgumentParser(
        prog="vbisi",
        description="Drive-by bridge monitoring: simulate and identify the vehicle-bridge system "
        "(VBISI) from a vehicle's accelerations.",
    )
    parser.add_argument("--version", action="version", version=f"vbisi {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser(
        "simulate",
        help="simulate a vehicle crossing a bridge",
        description="Simulate a scenario (TOML, see `vbisi scenario`) and write "
        "DIR/run.csv (time histories) and DIR/truth.json (resolved parameters, "
        "bridge frequencies, coupling iterations, wall time).",
    )
    p.add_argument("scenario", nargs="?", type=Path, help="scenario TOML file")
    p.add_argument("--preset", choices=PRESETS, help="use a built-in scenario instead of a file")
    p.add_argument("--out", required=True, type=Path, help="output folder (created if needed)")
    p.add_argument("--quiet", action="store_true", help="no progress or summary on stderr")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser(
        "scenario",
        help="print a commented scenario template",
        description="Print a commented scenario TOML to edit and pass to `vbisi simulate`.",
    )
    p.add_argument(
        "--preset",
        choices=PRESETS,
        default="paper",
        help="paper: the paper's Table 2 case; truck: a realistic two-axle truck",
    )
    p.set_defaults(func=cmd_scenario)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``vbisi`` command; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: 2 on a usage error, 0 for --help
        return int(exc.code or 0)
    start = time.perf_counter()
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"vbisi: error: {exc}", file=sys.stderr)
        return 2
    except ConvergenceError as exc:
        print(f"vbisi: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"vbisi: interrupted after {time.perf_counter() - start:.1f} s", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal error: say so, with the traceback for a bug report
        import traceback

        traceback.print_exc()
        print(f"vbisi: internal error: {exc.__class__.__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
