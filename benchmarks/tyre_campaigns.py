"""Tyre-damped trucks over campaigns of field-like crossings: the joint fit's cu and f1 (issue 27).

The campaigns are :mod:`joint_acceptance`'s (its functions, not copies): on a bridge of
:mod:`vbisi.experiments.robustness`, crossings of one ISO 8608 class A road (``short-wave`` or
``smooth``), each a raw field-like session of the independent generator
(:mod:`vbisi.synth.independent`, tilted tri-axial sensors, engine lines, 10 Hz GPS with its own
bias, walk and latency, its own speed U(7, 10) m/s, speeding up before the bridge and braking on
it) through :func:`vbisi.field.preprocess` (``axle_delay`` on). The truck is one of
:mod:`bench_tyre`'s tyre-damped trucks (``truck``: 13.7 t; ``vbi2d``: VBI-2D's; ``cu = 1e4 N
s/m`` per axle); a crossing's road, speed and GPS are those the stiff truck meets in
:mod:`joint_acceptance` (they depend on bridge, road kind, campaign and index only).

Each campaign's first ``N`` crossings (``--n``, default 4 8 12) are identified jointly as ``vbisi
batch --joint`` does with ``[joint] road = "shared"`` (``speed_scale = "auto"``, the default
``[method]``, ``[nuisance]``), the vehicle shared, in two modes: ``identified`` (``[prior] cu1,
cu2``, the default prior width ``tyre_damping = 0.7``) and ``before`` (the tyres taken as pure
springs: ``cu`` not stated, the model's error). Beside it each of those crossings is identified
alone (``identified``). One prior per campaign: the truth (19 unknowns and ``cu1, cu2``) x
U(0.8, 1.2) per value, seeded as :func:`joint_acceptance._prior` (its first 19 values are that
prior), so the singles and the joint start from the same knowledge.

    nice -n 5 python benchmarks/tyre_campaigns.py --out OUT --vehicles truck vbi2d \\
        --bridges L30-3.05Hz L20-6.0Hz --roads short-wave --campaigns 2 --n 4 8 12
    python benchmarks/tyre_campaigns.py --out OUT ... --report

The ``identified`` joint needs the shared road's compiled path to take each row's identified
``cu`` (:func:`vbisi.inverse.joint.road_rows`; before that fix every such fit stopped at its
first evaluation, ``InputError: theta: infeasible parameter vector``, and the table says so).

Sessions are cached under ``OUT/VEHICLE/sessions`` (:func:`joint_acceptance.session`), fits under
``OUT/VEHICLE/fits`` by bridge, road, campaign, N and mode; a rerun computes only what is missing
(``--report``: nothing, the tables of what is there). Prints a Markdown table per N: per campaign
the joint fit's ``fit_quality``, f1 error and whether its interval covers, ``cu1`` and ``cu2``
(error, interval half width ``rel_std``, covered, determined), the pure-spring joint's
``fit_quality`` and f1, and the single crossings' verdicts, f1 errors and ``cu`` (how many
determined, covered, within 10 %).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_tyre as T
import joint_acceptance as J
from vbisi.experiments import robustness as R
from vbisi.model.params import pack

DAMPED = ("truck", "vbi2d")
"""The tyre-damped trucks of :data:`bench_tyre.VEHICLES`."""
JOINT_MODES = ("identified", "before")
"""The joint fit's modes (:data:`bench_tyre.MODES`): cu identified, or the tyres as pure springs."""


def use_vehicle(name: str) -> None:
    """Drive :mod:`joint_acceptance`'s campaigns with :data:`bench_tyre.VEHICLES` ``[name]``."""
    J.VEHICLES[name] = T.VEHICLES[name]
    J.VEHICLE = name


def prior(name: str, bridge: str, road: str, campaign: int) -> np.ndarray:
    """The campaign's prior: the truth's 21 values (``cu1, cu2`` last) x U(0.8, 1.2), seeded as
    :func:`joint_acceptance._prior` (whose 19 values are its first 19)."""
    truth = pack(T.VEHICLES[name], R.BRIDGES[bridge], tyre_damping=True)
    rng = np.random.default_rng([*J._seed(bridge, road, campaign), 99])
    return truth * rng.uniform(0.8, 1.2, truth.size)


PRIOR_SIGMA: dict[str, float] = {}
"""``--prior-sigma``: the ``[method] prior_sigma`` groups set otherwise than the default."""


def _joint_config(name: str, bridge: str, prior_: np.ndarray, mode: str):
    import dataclasses

    cfg = T._config(T.VEHICLES[name], R.BRIDGES[bridge], prior_, mode)
    cfg = dataclasses.replace(cfg, joint={**cfg.joint, "road": "shared", "speed_scale": J.SCALE})
    if PRIOR_SIGMA:
        cfg = dataclasses.replace(
            cfg, method={**cfg.method, "prior_sigma": {**cfg.method["prior_sigma"], **PRIOR_SIGMA}}
        )
    return cfg


def _widths_tag() -> str:
    """The fits' file-name tag of ``--prior-sigma`` (empty for the default widths)."""
    return "".join(f"-{k}{v:g}" for k, v in sorted(PRIOR_SIGMA.items()))


def joint(
    root: Path, name: str, bridge: str, road: str, c: int, n: int, mode: str, sessions: list[dict]
) -> dict[str, Any]:
    """The first ``n`` crossings of a campaign identified jointly (cached), scored by
    :func:`bench_tyre.scores`; a failed fit is a row with its ``error``."""
    from vbisi.app.workflows import identify_runs, read_measurement, result_document

    vehicle, beam = T.VEHICLES[name], R.BRIDGES[bridge]
    p = prior(name, bridge, road, c)

    def make() -> dict[str, Any]:
        cfg = _joint_config(name, bridge, p, mode)
        runs = [s["run_on"] for s in sessions[:n]]
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            res = identify_runs([read_measurement(r) for r in runs], cfg)
        except Exception as e:  # a failed fit is a result (the table says why)
            return {"error": f"{type(e).__name__}: {e}"}
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        doc = result_document(res, cfg, source=runs)
        return {**T.scores(doc, vehicle, beam, sessions[0]["f1_true"], p, mode), "wall_s": wall, "cpu_s": cpu}

    return J._cached(root / "fits" / f"{bridge}-{road}-c{c}-n{n}-joint-{mode}{_widths_tag()}.json", make)


def single(root: Path, name: str, bridge: str, road: str, c: int, k: int, s: dict) -> dict[str, Any]:
    """Crossing ``k`` identified alone, cu identified, from the campaign's prior (cached)."""
    p = prior(name, bridge, road, c)

    def make() -> dict[str, Any]:
        vehicle, beam = T.VEHICLES[name], R.BRIDGES[bridge]
        try:
            return T._identify(Path(s["run_on"]), vehicle, beam, s["f1_true"], 0, "identified", prior=p)
        except Exception as e:
            return {"error": f"{type(e).__name__}: {e}"}

    return J._cached(root / "fits" / f"{bridge}-{road}-c{c}-k{k}-single.json", make)


def _cu(r: dict, key: str) -> str:
    c = r["cu"][key]
    return (
        f"{100 * c['err']:+.1f} % ±{100 * c['rel_std']:.0f} % {'covers' if c['covered'] else 'misses'}"
        f"{', det.' if c['determined'] else ''}"
    )


def _singles(rows: list[dict]) -> str:
    ok = [r for r in rows if "error" not in r]
    verdicts: dict[str, int] = {}
    for r in ok:
        verdicts[r["status"]] = verdicts.get(r["status"], 0) + 1
    v = ", ".join(f"{k} {c}" for k, c in sorted(verdicts.items()))
    f1 = np.abs([100 * r["f1_err"] for r in ok])
    cus = [c for r in ok for c in r["cu"].values()]
    det = [c for c in cus if c["determined"]]
    failed = len(rows) - len(ok)
    return (
        f"{v}{f', failed {failed}' if failed else ''} | {np.median(f1):.2f} / {np.max(f1):.2f} % "
        f"| {sum(r['f1_covered'] for r in ok)}/{len(ok)} | {len(det)}/{len(cus)} det., "
        f"{sum(abs(c['err']) <= 0.1 for c in det)} within 10 %, "
        f"{sum(c['covered'] for c in cus)}/{len(cus)} cover"
    )


def table(rows: list[dict], n: int) -> str:
    """The Markdown table of the campaigns' N = ``n`` fits."""
    head = (
        f"N = {n} crossings\n\n| truck | campaign | joint fit | f1 error (covers) | cu1 | cu2 "
        "| pure springs: fit | f1 error (covers) | singles: fits | median / largest abs f1 err "
        "| f1 covers | cu |\n" + "|---" * 12 + "|\n"
    )
    lines = [head]
    for r in rows:
        if r["n"] != n:
            continue
        cells = [r["vehicle"], f"{r['bridge']} {r['road']} c{r['campaign']}"]
        for mode in JOINT_MODES:
            j = r["joint"].get(mode)
            if j is None:
                cells += ["–", "–"] + (["–", "–"] if mode == "identified" else [])
            elif "error" in j:
                cells += [f"failed: {j['error'][:60]}", "–"] + (["–", "–"] if mode == "identified" else [])
            else:
                cells += [j["fit"], f"{100 * j['f1_err']:+.2f} % ({'yes' if j['f1_covered'] else 'no'})"]
                if mode == "identified":
                    cells += [_cu(j, "cu1"), _cu(j, "cu2")]
        cells.append(_singles(r["singles"]) if r["singles"] else "– | – | – | –")
        lines.append("| " + " | ".join(cells) + " |\n")
    return "".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/tyre-campaigns"))
    ap.add_argument("--vehicles", nargs="+", choices=DAMPED, default=list(DAMPED))
    ap.add_argument("--bridges", nargs="+", choices=list(J.F1_BRIDGES), default=list(J.F1_BRIDGES))
    ap.add_argument("--roads", nargs="+", choices=list(J.ROADS), default=["short-wave"])
    ap.add_argument("--campaigns", type=int, default=2, help="campaigns per truck, bridge and road")
    ap.add_argument("--first", type=int, default=0, help="the first campaign's number")
    ap.add_argument("--n", type=int, nargs="+", default=[4, 8, 12], help="crossings per joint fit")
    ap.add_argument("--modes", nargs="+", choices=JOINT_MODES, default=list(JOINT_MODES))
    ap.add_argument("--no-singles", action="store_true", help="no single-crossing fits")
    ap.add_argument("--report", action="store_true", help="only tabulate what is cached")
    ap.add_argument(
        "--prior-sigma",
        nargs="+",
        default=[],
        metavar="GROUP=WIDTH",
        help="joint fits with these [method] prior_sigma groups instead (e.g. element=0.2; cached apart)",
    )
    a = ap.parse_args(argv)
    from vbisi.inverse.prior import PRIOR_GROUPS

    for item in a.prior_sigma:
        group, _, width = item.partition("=")
        try:
            value = float(width)
        except ValueError:
            value = float("nan")
        if group not in PRIOR_GROUPS or not value > 0:
            groups = ", ".join(PRIOR_GROUPS)
            ap.error(f"--prior-sigma {item!r}: needs GROUP=WIDTH, GROUP one of {groups}, WIDTH > 0")
        PRIOR_SIGMA[group] = value
    rows = []
    for n in a.n:
        for name in a.vehicles:
            use_vehicle(name)
            root = a.out / name
            for c in range(a.first, a.first + a.campaigns):
                for b in a.bridges:
                    for road in a.roads:
                        tag = _widths_tag()
                        fits = [root / "fits" / f"{b}-{road}-c{c}-n{n}-joint-{m}{tag}.json" for m in a.modes]
                        if a.report and not any(f.exists() for f in fits):
                            continue  # (a row only where a joint fit of these N crossings is done)
                        ss = [J.session(root, b, road, c, k) for k in range(n)]
                        row: dict[str, Any] = {"vehicle": name, "bridge": b, "road": road, "campaign": c}
                        row.update(n=n, joint={}, singles=[])
                        for mode in a.modes:
                            f = root / "fits" / f"{b}-{road}-c{c}-n{n}-joint-{mode}{tag}.json"
                            if not a.report or f.exists():
                                row["joint"][mode] = joint(root, name, b, road, c, n, mode, ss)
                        if not a.no_singles:
                            for k in range(n):
                                f = root / "fits" / f"{b}-{road}-c{c}-k{k}-single.json"
                                if not a.report or f.exists():
                                    row["singles"].append(single(root, name, b, road, c, k, ss[k]))
                        rows.append(row)
                        if not a.report:
                            print(table([row], n), file=sys.stderr, flush=True)
    text = "\n".join(table(rows, n) for n in a.n)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "tyre_campaigns.json").write_text(json.dumps({"rows": rows, "markdown": text}, indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
