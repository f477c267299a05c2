"""The ``vbisi monitor`` commands: a bridge's history, trends and change checks (docs/monitoring.md).

Registered on the ``vbisi`` parser by :func:`add_commands`; like every command they load, call
the library and write, and their errors reach :func:`vbisi.cli.commands.main`, which maps an
:class:`~vbisi.errors.InputError` to exit status 2.

- ``vbisi monitor add STORE RESULT_DIR... [--bridge NAME] [--vehicle NAME] [--session NAME]
  [--time ISO] [--temperature C]``
- ``vbisi monitor list STORE [--json]``
- ``vbisi monitor trend STORE --bridge NAME [--quantity f1_hz] [--json] [--out DIR]``
- ``vbisi monitor check STORE --bridge NAME --baseline DATE..DATE [--recent DATE..DATE]
  [--alpha 0.01] [--quantity auto] [--direction any|loss|gain] [--json]``
- ``vbisi monitor page STORE --bridge NAME --out FILE.html [--baseline DATE..DATE] [--alpha A]``
- ``vbisi monitor simulate-life OUT (--scenario S.toml | --preset NAME) [--damage SPEC]...
  [--months 24] [--per-month 20] [--healthy-months 12] [--noise 0.05] [--seasonal 0.03]
  [--temperature] [--generator fast|independent] [--seed 0] [--start DATE] [--bridge NAME]``
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from vbisi.errors import InputError

__all__ = ["add_commands", "store_callback"]


def _open(args, *, create: bool = False):
    from vbisi.monitor.store import Store

    return Store(args.store, create=create)


def _finite(value: float, field: str) -> float:
    if not math.isfinite(value):
        raise InputError(f"must be a finite number, got {value}", field=field)
    return value


def cmd_add(args: argparse.Namespace) -> int:
    """``vbisi monitor add``: store each result found (single, batch or joint folders)."""
    from vbisi.io.files import celsius
    from vbisi.io.ingest import records_from_path
    from vbisi.monitor.store import check_location, parse_time

    check_location(args.store)  # an in-memory or misplaced store before any result is read
    options = {
        "bridge": args.bridge,
        "vehicle": args.vehicle,
        "session": args.session,
        "time": None if args.time is None else parse_time(args.time, field="--time"),
        "temperature": (
            None
            if args.temperature is None
            else celsius(_finite(args.temperature, "--temperature"), field="--temperature")
        ),
    }
    records = []
    for path in args.results:  # everything is read (and checked) before the store is touched
        records += records_from_path(path, **options)
    if args.time is not None and len(records) > 1:
        raise InputError(f"one time for {len(records)} crossings: give each a crossing.json", field="--time")
    with _open(args, create=True) as store:
        added, skipped = store.add(records)
    if not args.quiet:
        print(f"vbisi monitor: {added} crossings added, {skipped} already stored ({args.store})")
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    """``vbisi monitor list``: the bridges in a store."""
    with _open(args) as store:
        rows = store.bridges()
    if args.json:
        print(json.dumps([{**r, "first": _iso(r["first"]), "last": _iso(r["last"])} for r in rows], indent=1))
        return 0
    from vbisi.base.text import printable

    print(f"{'bridge':<24} {'crossings':>9} {'sessions':>8} {'temp.':>6}  first .. last")
    for r in rows:
        span = f"{_iso(r['first'])} .. {_iso(r['last'])}" if r["crossings"] else "-"
        # a name stored by another tool (or an older vbisi) may hold terminal escapes: shown escaped
        name = printable(r["bridge"])
        print(f"{name:<24} {r['crossings']:>9} {r['sessions']:>8} {r['with_temperature']:>6}  {span}")
    return 0


def _iso(t) -> str | None:
    return None if t is None else t.isoformat() + "Z"


def cmd_trend(args: argparse.Namespace) -> int:
    """``vbisi monitor trend``: one quantity over time (table, JSON, PNG figure)."""
    from vbisi.app.monitoring import trend_rows
    from vbisi.present.monitor_page import figure_trend

    if args.out is not None:  # before any work: trend.json and trend.png must not replace the store
        _refuse_replacing_store(args, [Path(args.out) / "trend.json", Path(args.out) / "trend.png"])
    with _open(args) as store:
        rows = trend_rows(store, args.bridge, args.quantity)
    if args.out is not None:
        from vbisi.io.files import prepare_out_dir, write_json
        from vbisi.present.plots import save_figure

        out = prepare_out_dir(args.out)
        write_json(out / "trend.json", {"bridge": args.bridge, "quantity": args.quantity, "crossings": rows})
        save_figure(figure_trend(rows, args.quantity, bridge=args.bridge), out / "trend.png")
    if args.json:
        print(_trend_json(args.bridge, args.quantity, rows))
        return 0
    print(f"{'time (UTC)':<21} {args.quantity:>12} {'95 % interval':>27} {'temp.':>6}  by")
    for r in rows:
        ci = "-" if r["lo"] is None else f"{r['lo']:.6g} .. {r['hi']:.6g}"
        temp = "-" if r["temperature"] is None else f"{r['temperature']:.1f}"
        by = {True: "data", False: "prior", None: "-"}[r["determined"]]
        what = (
            f"  campaign of {r['members']} from {r['time_start'][:10]}"
            if r.get("estimate") == "campaign"
            else ""
        )
        print(f"{r['time'][:19]:<21} {r['value']:>12.6g} {ci:>27} {temp:>6}  {by}{what}")
    return 0


def _json_scalar(value) -> str:
    """``json.dumps(value)`` of a str, number, bool or None (a finite float is its repr, as there)."""
    if value is None:
        return "null"
    if type(value) is float and math.isfinite(value):
        return float.__repr__(value)
    return json.dumps(value)


def _trend_json(bridge: str, quantity: str, rows: list[dict]) -> str:
    """The text of ``json.dumps({"bridge": .., "quantity": .., "crossings": rows}, indent=1)``.

    With an indent the standard library encodes in Python (~0.3 s for 10,000 crossings); the
    rows of :func:`~vbisi.app.monitoring.trend_rows` are flat (str, float or None), so each is
    joined here from its values' encodings, in the same layout.
    """
    head = f'{{\n "bridge": {json.dumps(bridge)},\n "quantity": {json.dumps(quantity)},\n "crossings": '
    if not rows:
        return head + "[]\n}"
    keys: dict[str, str] = {}  # each key's encoding, once

    def key(k: str) -> str:
        return keys.get(k) or keys.setdefault(k, json.dumps(k))

    parts = [",\n".join(f"   {key(k)}: {_json_scalar(v)}" for k, v in r.items()) for r in rows]
    return head + "[\n  {\n" + "\n  },\n  {\n".join(parts) + "\n  }\n ]\n}"


def cmd_check(args: argparse.Namespace) -> int:
    """``vbisi monitor check``: has the bridge changed since its baseline period?"""
    from vbisi.app.monitoring import check_bridge, check_document, check_text, parse_period

    baseline = parse_period(args.baseline, "--baseline")
    recent = None if args.recent is None else parse_period(args.recent, "--recent")
    with _open(args) as store:
        result, info = check_bridge(
            store,
            args.bridge,
            baseline,
            recent=recent,
            alpha=args.alpha,
            quantity=args.quantity,
            direction=args.direction,
            by=args.by,
        )
    if args.json:
        print(json.dumps(check_document(result, info), indent=1))
    else:
        print("\n".join(check_text(result, info)))
    if result.confounded:  # a verdict that cannot be told from the season: not to act on
        return CHECK_CONFOUNDED
    return CHECK_CHANGE if result.changed else 0


CHECK_CHANGE = 4
"""``vbisi monitor check``'s exit status when it finds a change (docs/guarantees.md)."""

CHECK_CONFOUNDED = 5
"""``vbisi monitor check``'s exit status when a change cannot be told apart from the season."""


def cmd_page(args: argparse.Namespace) -> int:
    """``vbisi monitor page``: the bridge's HTML page."""
    from vbisi.app.monitoring import parse_period
    from vbisi.io.files import atomic_write_text
    from vbisi.present.monitor_page import build_page

    baseline = None if args.baseline is None else parse_period(args.baseline, "--baseline")
    if not Path(args.out).parent.is_dir():
        raise InputError("the folder does not exist", source=str(Path(args.out).parent), field="--out")
    if Path(args.out).is_dir():  # up front, not after the work (the main's check sees a file too)
        raise InputError("is a folder (expected an .html file)", source=str(args.out), field="--out")
    _refuse_replacing_store(args, [Path(args.out)])
    with _open(args) as store:
        html = build_page(store, args.bridge, baseline=baseline, alpha=args.alpha, quantity=args.quantity)
    atomic_write_text(args.out, html)
    if not args.quiet:
        print(f"vbisi monitor: wrote {args.out}")
    return 0


def _store_file(location: str | Path) -> Path | None:
    """The SQLite file a store location names (a path, or a ``sqlite:///`` URL); None for
    another database or an in-memory one."""
    text = str(location)
    if "://" not in text:
        return Path(text)
    if text.startswith("sqlite:///") and len(text) > len("sqlite:///"):
        return Path(text[len("sqlite:///") :].split("?", 1)[0])
    return None


def _refuse_replacing_store(args: argparse.Namespace, outputs: list[Path]) -> None:
    """An output of ``trend`` or ``page`` that is the store itself is refused before any work."""
    from vbisi.io.files import refuse_overwriting_inputs

    refuse_overwriting_inputs(outputs, [(_store_file(args.store), "the store")])


def parse_damage(text: str, default_month: int) -> dict:
    """One ``--damage`` value: ``element=4,factor=0.9[,month=12]`` or
    ``crack=12.0,depth=0.3[,zone=1.0][,month=12]`` (a ``[bridge] damage`` entry with its onset)."""
    entry: dict = {}
    for part in text.split(","):
        key, sep, value = part.partition("=")
        key = key.strip()
        if not sep or not key or not value.strip():
            raise InputError(
                f"expected key=value pairs such as element=4,factor=0.9, got {text!r}", field="--damage"
            )
        if key in entry:
            raise InputError(f"{key} given twice in {text!r}", field="--damage")
        try:
            num = float(value)
        except ValueError:
            raise InputError(f"{key} must be a number, got {value.strip()!r}", field="--damage") from None
        if key in ("element", "month"):
            if not num.is_integer():
                raise InputError(f"{key} must be a whole number, got {value.strip()!r}", field="--damage")
            num = int(num)
        entry[key] = num
    entry.setdefault("month", default_month)
    if set(entry) - {"month"} not in ({"element", "factor"}, {"crack", "depth"}, {"crack", "depth", "zone"}):
        raise InputError(
            f"expected element=J,factor=F or crack=X,depth=A[,zone=L] (and month=M), got {text!r}",
            field="--damage",
        )
    return entry


def cmd_simulate_life(args: argparse.Namespace) -> int:
    """``vbisi monitor simulate-life``: a bridge's simulated life as run folders."""
    import datetime as dt

    from vbisi.app.life import LifeSpec, damage_onsets, plan_life, write_life
    from vbisi.io.config import load_scenario
    from vbisi.model.damage import damage_factors

    if (args.scenario is None) == (args.preset is None):
        raise InputError("give exactly one of --scenario S.toml or --preset NAME", field="--scenario")
    for name in ("months", "per_month"):
        if getattr(args, name) < 1:
            raise InputError(f"must be >= 1, got {getattr(args, name)}", field="--" + name.replace("_", "-"))
    healthy = args.healthy_months if args.healthy_months is not None else min(12, args.months)
    if not 0 <= healthy <= args.months:
        raise InputError(f"must be in 0..{args.months} (--months), got {healthy}", field="--healthy-months")
    if not 0 <= args.noise < 1 or not math.isfinite(args.noise):
        raise InputError(
            f"must be in [0, 1) (a fraction of each channel's RMS), got {args.noise}", field="--noise"
        )
    if not 0 <= args.seasonal < 0.5 or not math.isfinite(args.seasonal):
        raise InputError(
            f"must be in [0, 0.5) (the f1 swing, 0.03 = +-3 %), got {args.seasonal}", field="--seasonal"
        )
    try:
        dt.date.fromisoformat(args.start)
    except ValueError:
        raise InputError(
            f"must be an ISO date such as 2024-01-01, got {args.start!r}", field="--start"
        ) from None
    if args.scenario is not None:
        base = load_scenario(args.scenario)
    else:
        from vbisi.io.presets import PRESETS, is_preset, preset_scenario

        if not is_preset(args.preset):
            known = sorted(PRESETS)
            raise InputError(f"unknown preset {args.preset!r} (known: {', '.join(known)})", field="--preset")
        base = preset_scenario(args.preset)
    damage = tuple(parse_damage(d, healthy) for d in args.damage)
    for text, d in zip(args.damage, damage, strict=True):  # the onset inside the life, said in CLI terms
        if not 0 <= d["month"] < args.months:
            last = args.months - 1
            if "month=" in text.replace(" ", ""):
                why = (
                    f"month must be 0..{last} (a month of the --months {args.months} life), got {d['month']}"
                )
            else:
                given = " (default min(12, --months))" if args.healthy_months is None else ""
                why = (
                    f"its onset, --healthy-months {healthy}{given}, is past the life's last month {last}: "
                    "give --healthy-months below --months, or month=M"
                )
            raise InputError(f"{text!r}: {why}", field="--damage")
    spec = LifeSpec(
        months_healthy=healthy,
        months_damaged=args.months - healthy,
        per_month=args.per_month,
        damage=damage,
        noise_fraction=args.noise,
        seasonal_f1=args.seasonal,
        start=args.start,
        seed=args.seed,
    )
    for i, (_, d) in enumerate(damage_onsets(spec)):  # every entry checked before any work
        try:
            damage_factors([d], base.beam.length, base.beam.n_elements)
        except InputError as e:
            raise InputError(f"{args.damage[i]!r}: {e.reason}", field="--damage") from None
    crossings = plan_life(base, spec)
    bridge = args.bridge or (Path(args.scenario).stem if args.scenario else args.preset)

    def progress(k, n):
        if not args.quiet and (k == n or k % 20 == 0):
            print(f"vbisi monitor: {k}/{n} crossings simulated", file=sys.stderr)

    runs = write_life(
        args.out,
        base,
        crossings,
        bridge=bridge,
        temperature=args.temperature,
        generator=args.generator,
        callback=progress,
    )
    from vbisi.io.files import write_json

    write_json(
        Path(args.out) / "life.json",
        {
            "bridge": bridge,
            "generator": args.generator,
            "months": args.months,
            # the healthy period ends at the first damage's onset (its month, else --healthy-months)
            "months_healthy": min([healthy, *(int(d["month"]) for d in damage if "month" in d)]),
            "per_month": args.per_month,
            "noise_fraction": args.noise,
            "seasonal_f1": args.seasonal,
            "temperature_recorded": args.temperature,
            "damage": [dict(d) for d in damage],
            "seed": args.seed,
            "crossings": [
                {
                    "folder": r.parent.name,
                    "time": c.time.isoformat() + "Z",
                    "temperature": c.temperature,
                    "season_EI_factor": c.temperature_factor,
                    "damaged": c.damaged,
                    "EI": list(c.scenario.beam.EI),
                }
                for r, c in zip(runs, crossings, strict=True)
            ],
        },
    )
    if not args.quiet:
        print(f"vbisi monitor: wrote {len(runs)} crossings to {args.out}")
    return 0


def store_callback(store_location: str | Path, *, bridge: str | None = None):
    """A ``vbisi batch`` callback that adds each finished run's result to a store as it lands.

    Parameters
    ----------
    store_location : str or Path
        File path or SQLAlchemy URL.
    bridge : str, optional
        Bridge name (else each result's ``crossing.json``).

    Returns
    -------
    callable
        ``callback(record, out_dir)``: adds ``out_dir/<record.stem>`` (nothing for a failed run);
        ``callback.counts``: crossings added and already in the store so far.
    """
    from vbisi.io.ingest import records_from_path
    from vbisi.monitor.store import Store

    store = Store(store_location, create=True)

    counts = {"added": 0, "skipped": 0}

    def callback(record, folder: Path) -> None:
        if record.status == "failed" or not (folder / "result.json").is_file():
            return
        added, skipped = store.add(records_from_path(folder, bridge=bridge, session=folder.parent.name))
        counts["added"] += added
        counts["skipped"] += skipped

    callback.store = store  # type: ignore[attr-defined]
    callback.counts = counts  # type: ignore[attr-defined]
    return callback


def _add_alpha(p) -> None:
    p.add_argument("--alpha", type=float, default=0.01, help="false-alarm rate of the check (default 0.01)")


STORE_HELP = "an SQLite file (created by 'add') or an SQLAlchemy URL (postgresql://user@host/db)"
BRIDGE_HELP = "the bridge's name, as 'vbisi monitor list' shows it"
PERIOD_HELP = (
    "baseline period, UTC, ISO 8601 dates or times joined by '..', e.g. 2024-01-01..2024-12-31 "
    "(a date alone as the end includes that whole day)"
)


def _add_add(sub) -> None:
    """``vbisi monitor add``'s parser."""
    p = sub.add_parser(
        "add",
        help="add results to a store (a no-op for those already there)",
        description="Add identification results: a result folder (result.json), a batch folder "
        "(each */result.json, the joint one included) or a joint folder. Each crossing needs a "
        "time and a bridge: from the options or a crossing.json beside the result or its run "
        "file ({'time': ISO 8601, 'temperature': deg C, 'bridge': NAME, 'direction': 1 or -1}). "
        "All results are added in one transaction; a crossing already stored (same run and "
        "configuration hashes) is skipped.",
    )
    p.add_argument("store", metavar="STORE", help=STORE_HELP)
    p.add_argument(
        "results",
        nargs="+",
        type=Path,
        metavar="RESULT_DIR",
        help="folders of vbisi identify (result.json), vbisi batch (every run and joint/) or a joint result",
    )
    p.add_argument("--bridge", metavar="NAME", help="bridge name (default: crossing.json)")
    p.add_argument("--vehicle", metavar="NAME", help="vehicle name (default: crossing.json, else M and D)")
    p.add_argument("--session", metavar="NAME", help="session name (default: the batch folder's name)")
    p.add_argument("--time", metavar="ISO", help="crossing time, for a single result without crossing.json")
    p.add_argument("--temperature", type=float, metavar="C", help="temperature, deg C")
    p.add_argument("--quiet", action="store_true", help="no summary line")
    p.set_defaults(func=cmd_add)


def _add_list(sub) -> None:
    """``vbisi monitor list``'s parser."""
    p = sub.add_parser(
        "list", help="the bridges in a store", description="Bridges, crossings and time spans."
    )
    p.add_argument("store", metavar="STORE", help=STORE_HELP)
    p.add_argument("--json", action="store_true", help="JSON on stdout")
    p.set_defaults(func=cmd_list)


def _add_trend(sub) -> None:
    """``vbisi monitor trend``'s parser."""
    p = sub.add_parser(
        "trend",
        help="one quantity of a bridge over time",
        description="Every converged crossing's value and 95 % interval of one quantity, in time "
        "order: a table (default), JSON (--json), and with --out DIR the files trend.json and "
        "trend.png (the figure with intervals over time).",
    )
    p.add_argument("store", metavar="STORE", help=STORE_HELP)
    p.add_argument("--bridge", required=True, metavar="NAME", help=BRIDGE_HELP)
    p.add_argument("--quantity", default="f1_hz", help="parameter or derived quantity (default f1_hz)")
    p.add_argument("--json", action="store_true", help="JSON on stdout")
    p.add_argument("--out", type=Path, metavar="DIR", help="also write trend.json and trend.png here")
    p.set_defaults(func=cmd_trend)


def _add_check(sub) -> None:
    """``vbisi monitor check``'s parser."""
    p = sub.add_parser(
        "check",
        help="has the bridge changed since a baseline period?",
        description="Compare the crossings after a baseline period (or in --recent) with the "
        "baseline: a random-effects model over crossings (each estimate's interval and the "
        "crossing-to-crossing scatter), regressed on temperature when every crossing has one; "
        "windows of the last 30, 60, 90 days and the whole recent period are tested at a joint "
        "false-alarm rate --alpha. Prints the change's size from the crossings' data (each "
        "crossing's prior removed; 'size not determined' where they do not carry it), its "
        "p-value and the elements most likely changed; or 'no change' with the smallest change "
        "these crossings would show (90 % power at --alpha), and quantities the prior supplied. "
        "Where the store holds campaigns (joint results of several crossings, 'vbisi batch "
        "--joint'), --by decides which estimates are tested: each campaign's joint estimate "
        "over its time span, or each crossing's own; never both. "
        "Exit status 0: no change, 4: CHANGE, 5: CONFOUNDED (2: bad input).",
    )
    p.add_argument("store", metavar="STORE", help=STORE_HELP)
    p.add_argument("--bridge", required=True, metavar="NAME", help=BRIDGE_HELP)
    p.add_argument("--baseline", required=True, metavar="DATE..DATE", help=PERIOD_HELP)
    p.add_argument("--recent", metavar="DATE..DATE", help="period to test (default: after the baseline)")
    p.add_argument(
        "--quantity",
        default="auto",
        help="quantity tested: a stored one (f1_hz, ...), stiffness_index (every crossing's bridge "
        "estimates combined; needs their stored covariance), or auto (default: f1_hz and "
        "stiffness_index adjusted jointly, where possible; else f1_hz)",
    )
    p.add_argument(
        "--direction",
        choices=("any", "loss", "gain"),
        default="any",
        help="any (default: a two-sided test), or loss / gain: only a drop (rise) counts (one-sided)",
    )
    p.add_argument(
        "--by",
        choices=("auto", "crossing", "campaign"),
        default="auto",
        help="the estimates tested: campaign (each joint result, as one estimate covering its "
        "crossings' time span), crossing (each crossing's own result), or auto (default: "
        "campaign where the baseline holds at least 4 campaigns and the recent period one, "
        "else crossing)",
    )
    _add_alpha(p)
    p.add_argument("--json", action="store_true", help="JSON on stdout")
    p.set_defaults(func=cmd_check)


def _add_page(sub) -> None:
    """``vbisi monitor page``'s parser."""
    p = sub.add_parser(
        "page",
        help="a bridge's HTML page",
        description="One self-contained HTML page (the report's style): history, trend figure and, "
        "with --baseline, the change check with its EWMA chart and element ratios.",
    )
    p.add_argument("store", metavar="STORE", help=STORE_HELP)
    p.add_argument("--bridge", required=True, metavar="NAME", help=BRIDGE_HELP)
    p.add_argument(
        "--out", required=True, type=Path, metavar="FILE.html", help="the HTML file to write (or refresh)"
    )
    p.set_defaults(out_is_file=True)  # for the main's up-front check of --out
    p.add_argument(
        "--baseline", metavar="DATE..DATE", help="baseline period for the change check (as for check)"
    )
    p.add_argument(
        "--quantity",
        default="f1_hz",
        help="quantity shown (default f1_hz); the check tests auto (f1 and the stiffness index) when it is "
        "f1_hz, else this quantity",
    )
    _add_alpha(p)
    p.add_argument("--quiet", action="store_true", help="no summary line")
    p.set_defaults(func=cmd_page)


def _add_simulate_life(sub) -> None:
    """``vbisi monitor simulate-life``'s parser."""
    p = sub.add_parser(
        "simulate-life",
        help="simulate a bridge's life: run folders for identify / batch --store",
        description="A healthy period, then named damage, many crossings (speed U(7, 10) m/s, body "
        "mass +-10 %, road and noise seeds, a seasonal EI(T) swing): OUT/crossing_NNNN/ with run.csv "
        "(a temperature column with --temperature), truth.json, crossing.json (time, bridge, "
        "direction, temperature) and identification.toml (blueprint prior, loaded mass known); "
        "OUT/identification.toml (nominal mass) for 'vbisi batch', OUT/life.json (the plan).",
    )
    p.add_argument("out", type=Path, metavar="OUT", help="output folder (created if needed)")
    p.add_argument("--scenario", type=Path, metavar="S.toml", help="the bridge and vehicle as built")
    p.add_argument("--preset", metavar="NAME", help="a built-in scenario instead (e.g. paper)")
    p.add_argument(
        "--damage",
        action="append",
        default=[],
        metavar="SPEC",
        help="element=J,factor=F[,month=M] or crack=X,depth=A[,zone=L][,month=M]; repeatable; "
        "month: onset, months from the start (default --healthy-months)",
    )
    p.add_argument("--months", type=int, default=24, help="length of the life (default 24)")
    p.add_argument("--per-month", type=int, default=20, help="crossings a month (default 20)")
    p.add_argument("--healthy-months", type=int, help="default onset of damage (default min(12, --months))")
    p.add_argument(
        "--noise",
        type=float,
        default=0.05,
        help="sensor noise, fraction of each channel's RMS (default 0.05)",
    )
    p.add_argument(
        "--seasonal",
        type=float,
        default=0.03,
        help="seasonal f1 swing simulated through EI(T) (0.03 = +-3 %%; 0: none)",
    )
    p.add_argument(
        "--temperature", action="store_true", help="record the temperature (run.csv column, crossing.json)"
    )
    p.add_argument("--generator", choices=("fast", "independent"), default="fast",
                   help="vbisi's simulator or the independent full-FE generator (slower)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")
    p.add_argument("--start", default="2024-01-01", metavar="DATE", help="first day (default 2024-01-01)")
    p.add_argument("--bridge", metavar="NAME", help="bridge name (default: the scenario's file name)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_simulate_life)


def add_commands(subparsers) -> None:
    """Register ``vbisi monitor`` and its subcommands on the ``vbisi`` parser's subparsers."""
    mon = subparsers.add_parser(
        "monitor",
        help="a bridge's history: store crossings, trends, change checks",
        description="Long-term monitoring (docs/monitoring.md). STORE is an SQLite file (created by "
        "'add') or an SQLAlchemy URL such as postgresql://user@host/db.",
    )
    sub = mon.add_subparsers(dest="monitor_command", required=True, metavar="SUBCOMMAND")

    _add_add(sub)
    _add_list(sub)
    _add_trend(sub)
    _add_check(sub)
    _add_page(sub)
    _add_simulate_life(sub)
