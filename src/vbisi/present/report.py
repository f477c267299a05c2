"""One self-contained HTML page summarising an identification (an edge module).

:func:`build_report` reads what ``vbisi identify`` wrote (``result.json``, ``road.csv``,
``bridge.csv``), the run it identified (when found), the simulation's ``truth.json`` (when
found) and optionally a profiler's road profile, and returns one HTML document: inline CSS,
figures embedded as base64 PNG, no scripts and no external resources, so that it can be mailed
or archived as a single file. :func:`write_report` writes it atomically.

Where the inputs are looked for
-------------------------------
* the run CSV: ``run_csv`` if given, else the ``run`` key of ``result.json`` (as written, i.e.
  relative to the folder ``vbisi identify`` was run from, then relative to the result folder);
  a run that cannot be found leaves the vehicle-acceleration section empty (with a note);
* ``truth.json``: ``truth_json`` if given, else the file of that name beside the run CSV;
* the profiler: only ``profiler`` (a CSV ``x, elevation`` read by
  :func:`vbisi.io.profiles.read_profile_csv`).

A file that is given but missing, or any input that cannot be parsed, raises
:class:`~vbisi.errors.InputError` naming the file (and the field).
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.errors import InputError
from vbisi.inverse.signals import detrend, trend_basis

__all__ = ["IRI_SEGMENT_M", "SECTIONS", "build_report", "write_report"]

#: The report's sections as ``(anchor, heading)``, in page order. Every section is always
#: present; one whose data is missing says so.
SECTIONS: tuple[tuple[str, str], ...] = (
    ("summary", "Identification summary"),
    ("vehicle", "Vehicle accelerations"),
    ("bridge", "Estimated bridge vibration"),
    ("road", "Road under both axles"),
    ("psd", "Road PSD against ISO 8608"),
    ("iri", "Road roughness (IRI)"),
    ("parameters", "Identified parameters"),
    ("frequencies", "Natural frequencies"),
)

#: IRI segment length (m). A crossing gives some 35 m of road, so a 100 m IRI segment is out
#: of reach; 10 m segments from the bridge entrance split a 30 m span into thirds.
IRI_SEGMENT_M = 10.0

#: Resolution (dots per inch) of the embedded figures.
_DPI = 100

_UNITS = {
    "d1": "m",
    "d2": "m",
    "ms": "kg",
    "cs1": "N s/m",
    "cs2": "N s/m",
    "ks1": "N/m",
    "ks2": "N/m",
    "mu1": "kg",
    "mu2": "kg",
    "ku1": "N/m",
    "ku2": "N/m",
    "rhoA": "kg/m",
    "alpha": "1/s",
    "beta": "s",
}
_HTML_NAMES = {
    "d1": "d<sub>1</sub>",
    "d2": "d<sub>2</sub>",
    "ms": "m<sub>s</sub>",
    "cs1": "c<sub>s1</sub>",
    "cs2": "c<sub>s2</sub>",
    "ks1": "k<sub>s1</sub>",
    "ks2": "k<sub>s2</sub>",
    "mu1": "m<sub>u1</sub>",
    "mu2": "m<sub>u2</sub>",
    "ku1": "k<sub>u1</sub>",
    "ku2": "k<sub>u2</sub>",
    "rhoA": "ρA",
    "alpha": "α",
    "beta": "β",
}
_DERIVED = ("ms", "d2")
_MEANING = {
    "d1": "front axle to centre of gravity",
    "d2": "rear axle to centre of gravity (D − d1)",
    "ms": "sprung mass (M − mu1 − mu2)",
    "cs1": "front suspension damping",
    "cs2": "rear suspension damping",
    "ks1": "front suspension stiffness",
    "ks2": "rear suspension stiffness",
    "mu1": "front unsprung mass",
    "mu2": "rear unsprung mass",
    "ku1": "front tyre stiffness",
    "ku2": "rear tyre stiffness",
    "rhoA": "bridge mass per length",
    "alpha": "Rayleigh mass coefficient",
    "beta": "Rayleigh stiffness coefficient",
}

_CSS = """
:root { --fg: #1d2330; --muted: #5b6473; --line: #d9dde4; --head: #f3f5f8; --accent: #1f5fa8; }
* { box-sizing: border-box; }
body { margin: 0; background: #fafbfc; color: var(--fg);
  font: 15px/1.5 -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial, sans-serif; }
main { max-width: 1080px; margin: 0 auto; padding: 24px 28px 48px; background: #fff;
  border-left: 1px solid var(--line); border-right: 1px solid var(--line); }
h1 { font-size: 26px; margin: 8px 0 4px; }
h2 { font-size: 20px; margin: 36px 0 10px; padding-bottom: 4px;
  border-bottom: 2px solid var(--accent); }
h3 { font-size: 16px; margin: 20px 0 6px; }
p.sub { color: var(--muted); margin: 0 0 16px; }
nav { background: var(--head); border: 1px solid var(--line); border-radius: 6px;
  padding: 8px 14px; margin: 12px 0 8px; }
nav ol { margin: 4px 0; padding-left: 22px; columns: 2; }
a { color: var(--accent); text-decoration: none; }
a:hover { text-decoration: underline; }
table { border-collapse: collapse; margin: 8px 0 14px; font-size: 14px; }
th, td { border: 1px solid var(--line); padding: 4px 10px; text-align: left;
  vertical-align: top; }
th { background: var(--head); font-weight: 600; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
table.kv th { width: 230px; }
tr.derived td { color: var(--muted); font-style: italic; }
td.ok { background: #e7f5ea; }
td.off { background: #fdecea; }
figure { margin: 10px 0 18px; }
figure img { display: block; max-width: 100%; height: auto; border: 1px solid var(--line); }
figcaption { color: var(--muted); font-size: 13.5px; margin-top: 6px; }
.note { color: var(--muted); font-size: 14px; background: var(--head);
  border-left: 3px solid var(--line); padding: 6px 10px; margin: 8px 0; }
.badge { display: inline-block; padding: 1px 8px; border-radius: 10px; font-size: 13px;
  font-weight: 600; }
.badge.yes { background: #e7f5ea; color: #1e6b34; }
.badge.no { background: #fdecea; color: #9b1c1c; }
footer { color: var(--muted); font-size: 12.5px; margin-top: 40px;
  border-top: 1px solid var(--line); padding-top: 8px; }
"""


# --------------------------------------------------------------------------------------------
# loading
# --------------------------------------------------------------------------------------------
@dataclass
class _Inputs:
    result_dir: Path
    result_path: Path
    doc: dict[str, Any]
    road: dict[str, np.ndarray]
    bridge: dict[str, np.ndarray]
    run_path: Path | None
    run: dict[str, np.ndarray] | None
    run_note: str
    truth_path: Path | None
    truth: dict[str, Any] | None
    profiler_path: Path | None
    profiler: Any


#: The paper whose method vbisi implements (also in README.md and CITATION.cff).
_CITATION = (
    "Shin, Okada and Yamamoto, &ldquo;Discussion on a Vehicle&ndash;Bridge Interaction System "
    "Identification in a Field Test&rdquo;, <i>Sensors</i> 23(1), 539 (2023), "
    "doi:10.3390/s23010539"
)


def _number(value: Any, source: Path, field: str, *, allow_null: bool = True) -> float:
    """A JSON number as float (``null`` -> NaN when allowed); anything else is an InputError."""
    if value is None and allow_null:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"expected a number, got {value!r}", source=str(source), field=field)
    return float(value)


def _numbers(value: Any, source: Path, field: str) -> list[float]:
    if not isinstance(value, list):
        raise InputError("expected a list of numbers", source=str(source), field=field)
    return [_number(v, source, f"{field}[{i}]") for i, v in enumerate(value)]


def _mapping(value: Any, source: Path, field: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise InputError("expected a JSON object", source=str(source), field=field)
    return value


def _check_result(doc: dict[str, Any], path: Path) -> None:
    if "parameters" not in doc:
        raise InputError("missing key", source=str(path), field="parameters")
    params = _mapping(doc["parameters"], path, "parameters")
    if not params:
        raise InputError("no parameters", source=str(path), field="parameters")
    for name, value in params.items():
        _number(value, path, f"parameters.{name}")
    for key in ("objective", "wall_s"):
        if key in doc:
            _number(doc[key], path, key)
    if "evaluations" in doc:
        _number(doc["evaluations"], path, "evaluations", allow_null=False)
    for key in ("bridge_frequencies_hz", "vehicle_frequencies_hz"):
        if key in doc:
            _numbers(doc[key], path, key)
    for key in ("start", "config"):
        if key in doc:
            _mapping(doc[key], path, key)
    for name, value in _mapping(doc.get("start", {}), path, "start").items():
        _number(value, path, f"start.{name}")
    if "uncertainty" in doc and doc["uncertainty"] is not None:
        unc = _mapping(doc["uncertainty"], path, "uncertainty")
        unc = _mapping(unc.get("parameters", {}), path, "uncertainty.parameters")
        for name, entry in unc.items():
            entry = _mapping(entry, path, f"uncertainty.parameters.{name}")
            if "rel_std" in entry:
                _number(entry["rel_std"], path, f"uncertainty.parameters.{name}.rel_std")
            if "ci95" in entry and entry["ci95"] is not None:
                ci = _numbers(entry["ci95"], path, f"uncertainty.parameters.{name}.ci95")
                if len(ci) != 2:
                    raise InputError(
                        "expected [low, high]", source=str(path), field=f"uncertainty.parameters.{name}.ci95"
                    )
    run = doc.get("run")
    joint = isinstance(run, list) and run and all(isinstance(r, str) for r in run)
    if run is not None and not isinstance(run, str) and not joint:
        raise InputError(
            "expected a path (string), or a list of paths (a joint estimate)", source=str(path), field="run"
        )


def _check_truth(doc: dict[str, Any], path: Path) -> None:
    scenario = _mapping(doc.get("scenario"), path, "scenario")
    for part in ("vehicle", "bridge"):
        values = _mapping(scenario.get(part), path, f"scenario.{part}")
        for name, value in values.items():
            if name == "EI" and isinstance(value, list):
                _numbers(value, path, "scenario.bridge.EI")
            elif isinstance(value, int | float) or value is None:
                _number(value, path, f"scenario.{part}.{name}")
    for key in ("bridge_frequencies_hz", "vehicle_frequencies_hz"):
        if key in doc:
            _numbers(doc[key], path, key)


def _existing_file(path: Path, what: str) -> Path:
    if not path.is_file():
        reason = "file not found" if not path.exists() else "not a file"
        raise InputError(f"{reason} ({what})", source=str(path))
    return path


def _find_run(result_dir: Path, doc: dict[str, Any], run_csv: Path | None):
    if run_csv is not None:
        return _existing_file(Path(run_csv), "run CSV"), ""
    ref = doc.get("run")
    if not ref:
        return None, "result.json names no run CSV (pass one with --run)."
    if isinstance(ref, list):  # a joint estimate: the first run that is found stands for all
        for item in ref:
            found, _ = _find_run(result_dir, {"run": item}, None)
            if found is not None:
                return found, ""
        return None, f"none of the {len(ref)} runs named in result.json was found; pass --run."
    given = Path(str(ref))
    # relative: to where vbisi identify ran, which is often a folder above the result's (the
    # report may be written from anywhere); a wrong match is caught by the row count below
    above = [] if given.is_absolute() else [p / given for p in Path(result_dir).absolute().parents]
    candidates = [given] if given.is_absolute() else [given, result_dir / given, *above]
    for cand in candidates:
        if cand.is_file():
            return cand, ""
    looked = ", ".join(str(c) for c in candidates[:2]) + (" and the folders above" if above else "")
    return None, f"the run CSV named in result.json was not found (looked at {looked}); pass --run."


def _load(result_dir, run_csv, truth_json, profiler) -> _Inputs:
    from vbisi.io.files import RUN_REQUIRED, read_csv_columns, read_json

    result_dir = Path(result_dir)
    if not result_dir.is_dir():
        raise InputError("not a folder (expected the output of `vbisi identify`)", source=str(result_dir))
    result_path = result_dir / "result.json"
    doc = read_json(result_path)
    _check_result(doc, result_path)
    road = read_csv_columns(result_dir / "road.csv", ("x", "R1", "R2"))
    if np.any(np.diff(road["x"]) <= 0):
        raise InputError("must increase strictly", source=str(result_dir / "road.csv"), field="x")
    bridge = read_csv_columns(result_dir / "bridge.csv", ("t", "y_mid"))
    if "acc_mid" in bridge and not np.all(np.isfinite(bridge["acc_mid"])):
        raise InputError("NaN or infinite value", source=str(result_dir / "bridge.csv"), field="acc_mid")
    if np.any(np.diff(bridge["t"]) <= 0):
        raise InputError("must increase strictly", source=str(result_dir / "bridge.csv"), field="t")

    run_path, run_note = _find_run(result_dir, doc, run_csv)
    run = read_csv_columns(run_path, RUN_REQUIRED) if run_path is not None else None
    if run is not None:
        # the road grid spans the road both axles covered (vbisi.inverse.objective.uniform_grid)
        lo = max(run["x1"][0], run["x2"][0])
        hi = min(run["x1"][-1], run["x2"][-1])
        step = float(np.median(np.diff(run["x1"]))) if run["x1"].size > 1 else 0.0
        if road["x"][0] > lo + 2 * step + 1e-9 or road["x"][-1] < hi - 2 * step - 1e-9:
            raise InputError(
                f"covers {road['x'][0]:.6g}..{road['x'][-1]:.6g} m but the run {run_path} covers "
                f"{lo:.6g}..{hi:.6g} m under both axles: cut short or from another run (rerun "
                "`vbisi identify`)",
                source=str(result_dir / "road.csv"),
                field="x",
            )
    if run is not None and bridge["t"].size != run["t"].size:
        # `vbisi identify` writes one bridge.csv row per run row: a cut or foreign file
        raise InputError(
            f"has {bridge['t'].size} rows but the run {run_path} has {run['t'].size}: cut short "
            "or from another run (rerun `vbisi identify`)",
            source=str(result_dir / "bridge.csv"),
            field="t",
        )

    truth = None
    truth_path = None
    if truth_json is not None:
        truth_path = _existing_file(Path(truth_json), "truth.json")
    elif run_path is not None and (run_path.parent / "truth.json").is_file():
        truth_path = run_path.parent / "truth.json"
    if truth_path is not None:
        truth = read_json(truth_path)
        _check_truth(truth, truth_path)

    prof = None
    profiler_path = None
    if profiler is not None:
        from vbisi.io.profiles import read_profile_csv

        profiler_path = _existing_file(Path(profiler), "profiler CSV")
        prof = read_profile_csv(profiler_path)
    return _Inputs(
        result_dir,
        result_path,
        doc,
        road,
        bridge,
        run_path,
        run,
        run_note,
        truth_path,
        truth,
        profiler_path,
        prof,
    )


# --------------------------------------------------------------------------------------------
# formatting
# --------------------------------------------------------------------------------------------
def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _fmt(value: Any, digits: int = 4) -> str:
    """A number as HTML: ``5.5e+10`` -> ``5.5 × 10<sup>10</sup>``; NaN/None -> an en dash."""
    if value is None:
        return "–"
    v = float(value)
    if not math.isfinite(v):
        return "–"
    if v == 0:
        return "0"
    mant, exp = f"{v:.{digits - 1}e}".split("e")
    e = int(exp)
    if -3 <= e < digits:
        return _e(f"{v:.{digits}g}").replace("-", "−")
    mant = mant.rstrip("0").rstrip(".") if "." in mant else mant
    return f"{_e(mant)} × 10<sup>{e}</sup>".replace("-", "−")


def _param_html(name: str) -> str:
    if name in _HTML_NAMES:
        return _HTML_NAMES[name]
    if name.startswith("EI_") and name[3:].isdigit():
        return f"EI<sub>{_e(name[3:])}</sub>"
    return _e(name)


def _unit(name: str) -> str:
    if name.startswith("EI_"):
        return "N m²"
    return _UNITS.get(name, "")


def _meaning(name: str) -> str:
    if name.startswith("EI_") and name[3:].isdigit():
        return f"bending stiffness of element {int(name[3:])}"
    return _MEANING.get(name, "")


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], *, row_classes=None, cls="") -> str:
    """An HTML table from already-escaped cells; a cell ``(html, css_class)`` sets its class."""
    out = [f'<table class="{cls}">' if cls else "<table>", "<thead><tr>"]
    out += [f"<th>{h}</th>" for h in header]
    out.append("</tr></thead><tbody>")
    for i, row in enumerate(rows):
        rc = row_classes[i] if row_classes else ""
        out.append(f'<tr class="{rc}">' if rc else "<tr>")
        for cell in row:
            if isinstance(cell, tuple):
                out.append(f'<td class="{cell[1]}">{cell[0]}</td>')
            else:
                out.append(f"<td>{cell}</td>")
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _kv(rows: Sequence[tuple[str, str]]) -> str:
    body = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows)
    return f'<table class="kv"><tbody>{body}</tbody></table>'


def _note(text: str) -> str:
    return f'<p class="note">{text}</p>'


def _figure(fig, alt: str, caption: str) -> str:
    from vbisi.present.plots import figure_png_base64

    data = figure_png_base64(fig, dpi=_DPI)
    return (
        f'<figure><img src="data:image/png;base64,{data}" alt="{_e(alt)}">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


# --------------------------------------------------------------------------------------------
# derived quantities
# --------------------------------------------------------------------------------------------
def _config(inp: _Inputs, *keys: str, default: Any = None) -> Any:
    node: Any = inp.doc.get("config")
    for key in keys:
        if not isinstance(node, dict) or key not in node:
            return default
        node = node[key]
    return node


def _bridge_length(inp: _Inputs) -> float | None:
    length = _config(inp, "known", "length")
    if isinstance(length, int | float) and length > 0:
        return float(length)
    if inp.truth is not None:
        length = inp.truth["scenario"]["bridge"].get("length")
        if isinstance(length, int | float) and length > 0:
            return float(length)
    return None


def _detrend_degree(inp: _Inputs) -> int:
    """The trend degree removed from the estimated roads (``objective.Objective.road``)."""
    deg = _config(inp, "method", "detrend_degree", default=1)
    return int(deg) if isinstance(deg, int) and deg > 0 else 0


def _true_front_road(inp: _Inputs) -> tuple[np.ndarray, np.ndarray] | None:
    """The run's true road under the front axle on the estimate's grid, trend removed alike."""
    run = inp.run
    if run is None or "r1" not in run or not np.all(np.isfinite(run["r1"])):
        return None
    x = inp.road["x"]
    x1, r1 = run["x1"], run["r1"]
    on = (x >= x1.min()) & (x <= x1.max())
    if on.sum() < 2:
        return None
    order = np.argsort(x1)
    xs = x[on]
    rt = np.interp(xs, x1[order], r1[order])
    deg = min(_detrend_degree(inp), xs.size - 1)
    if deg == 0 or "t" not in run:
        return xs, detrend(rt, deg)  # the estimate's grid is uniform
    # The estimate loses polynomials in x and in the axle's own time t1(x) (they differ at
    # variable speed, Objective.road_trend_basis): remove the same span from the truth.
    t = run["t"]
    tau = (t - 0.5 * (t[0] + t[-1])) / (0.5 * (t[-1] - t[0]))
    tau_x = np.interp(xs, x1[order], tau[order])
    Q = trend_basis(xs.size, deg, np.column_stack([tau_x**k for k in range(1, deg + 1)]))
    return xs, rt - Q @ (Q.T @ rt)


def _true_value(name: str, truth: Mapping[str, Any] | None) -> float:
    if truth is None:
        return math.nan
    vehicle = truth["scenario"]["vehicle"]
    bridge = truth["scenario"]["bridge"]
    if name in vehicle and isinstance(vehicle[name], int | float):
        return float(vehicle[name])
    if name.startswith("EI_") and name[3:].isdigit() and "EI" in bridge:
        ei = bridge["EI"]
        i = int(name[3:]) - 1
        if isinstance(ei, list):
            return float(ei[i]) if 0 <= i < len(ei) and ei[i] is not None else math.nan
        return float(ei) if isinstance(ei, int | float) else math.nan
    if name in bridge and isinstance(bridge[name], int | float):
        return float(bridge[name])
    if name == "ms" and "ms" in vehicle:
        return float(vehicle["ms"])
    return math.nan


def _unknown_names(inp: _Inputs) -> list[str]:
    start = inp.doc.get("start")
    if isinstance(start, dict) and start:
        return [n for n in start if n in inp.doc["parameters"]]
    return [n for n in inp.doc["parameters"] if n not in _DERIVED]


# --------------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------------
def _section(anchor: str, body: str) -> str:
    heading = dict(SECTIONS)[anchor]
    return f'<section id="{anchor}"><h2>{_e(heading)}</h2>{body}</section>'


def _fit_text(d: Mapping[str, Any]) -> str:
    """The fit check of result.json (``fit_quality``) in words."""
    fit = d.get("fit_quality")
    if fit is None:
        return "not checked (no noise level)"
    if fit == "consistent":
        return '<span class="badge yes">consistent</span> the residual is what the noise explains'
    modes = fit.get("modes") if isinstance(fit, Mapping) else None
    if isinstance(modes, list) and modes:
        other = ", ".join(
            f"{m['f1_hz']:.4g} Hz (MAP cost +{m['map_cost_above_best']:.2g})"
            for m in modes
            if isinstance(m, Mapping) and isinstance(m.get("f1_hz"), int | float)
        )
        amb = (
            f'<span class="badge no">ambiguous</span> another optimum, as probable, at f1 {_e(other)}: '
            "the intervals span both"
        )
        rest = {k: v for k, v in fit.items() if k != "modes"}
        if rest.get("status") == "ambiguous":
            return amb
        return _fit_text({"fit_quality": rest}) + "; " + amb
    if isinstance(fit, Mapping) and isinstance(fit.get("ratio"), int | float):
        band = fit.get("band")
        where = (
            f", worst in {band[0]:.3g}–{band[1]:.3g} cycles/m"
            if isinstance(band, list) and len(band) == 2 and all(isinstance(b, int | float) for b in band)
            else ""
        )
        widened = fit.get("intervals_widened_by")
        wtext = f"; intervals widened by {widened:.3g}" if isinstance(widened, int | float) else ""
        return (
            f'<span class="badge no">misfit</span> {fit["ratio"]:.3g}× what the noise explains'
            f"{_e(where)}{_e(wtext)}: the model does not fully fit these data"
        )
    return _e(str(fit))


def _summary(inp: _Inputs) -> str:
    d = inp.doc
    converged = d.get("converged")
    if converged is None:
        badge = "–"
    else:
        badge = (
            '<span class="badge yes">converged</span>'
            if converged
            else '<span class="badge no">not converged</span>'
        )
    msg = d.get("message")
    runs = d.get("run")
    joint = isinstance(runs, list)
    rows = [
        ("Result folder", f"<code>{_e(inp.result_dir)}</code>"),
    ]
    if joint:
        listed = "<br>".join(f"<code>{_e(r)}</code>" for r in runs)
        rows.append(
            (
                "Estimate",
                f"<strong>joint estimate</strong> of the shared vehicle and bridge from "
                f"{len(runs)} runs (the time histories below are those of "
                f"<code>{_e(inp.run_path)}</code>):<br>{listed}",
            )
        )
    else:
        rows.append(
            (
                "Run identified",
                f"<code>{_e(inp.run_path)}</code>" if inp.run_path else _e(inp.run_note),
            )
        )
    rows += [
        (
            "Truth",
            f"<code>{_e(inp.truth_path)}</code>"
            if inp.truth_path
            else "none found (a measured run; for a simulated one pass --truth)",
        ),
        ("Input profile method", _e(d.get("input", "–"))),
        ("Optimizer", _e(d.get("optimizer", "–"))),
        ("Objective J (Eq. 46)", _fmt(d.get("objective"))),
        ("Objective evaluations", _e(d.get("evaluations", "–"))),
        ("Optimizer iterations", _e(d.get("iterations", "–"))),
        ("Wall time", _wall_text(d)),
        ("Outcome", badge + (f" &nbsp;{_e(msg)}" if msg else "")),
        ("Fit check", _fit_text(d)),
    ]
    nuis = d.get("nuisance") if isinstance(d.get("nuisance"), dict) else {}
    for key, label, fmt, what in _NUISANCE_ROWS:
        entry = nuis.get(key)
        if isinstance(entry, dict) and isinstance(entry.get("value"), int | float):
            std = entry.get("std")
            free = isinstance(std, int | float) and std > 0
            width = f" &plusmn; {fmt(1.96 * std).lstrip('+')}" if free else " (fixed)"
            rows.append((label, f"{fmt(entry['value'])}{width} ({what})"))
    method = _config(inp, "method")
    if isinstance(method, dict):
        keys = (
            "prior_sigma",
            "noise_rms",
            "highpass_hz",
            "lowpass_per_m",
            "detrend_degree",
            "max_evaluations",
            "start_spread",
            "seed",
            "starts",
        )
        found = (d.get("noise_model") or {}).get("noise_rms")
        parts = []
        for k in keys:
            if k not in method:
                continue
            value = method[k]
            if k == "noise_rms" and value == "auto" and found:
                value = "auto (found " + ", ".join(f"{v:.3g}" for v in found) + " m/s²)"
            parts.append(f"{k} = {value}")
        rows.append(("Method settings", _e(", ".join(parts))))
    known = _config(inp, "known")
    if isinstance(known, dict):
        parts = []
        for key, unit in (("M", "kg"), ("D", "m"), ("length", "m"), ("elements", "")):
            if key in known:
                parts.append(f"{key} = {known[key]:g}{' ' + unit if unit else ''}")
        rows.append(("Known (given)", _e(", ".join(parts))))
    if inp.profiler_path is not None:
        rows.append(("Road profiler", f"<code>{_e(inp.profiler_path)}</code>"))
    return _kv(rows)


_NUISANCE_ROWS = (
    ("offset_m", "Position offset", lambda v: f"{v:+.3f} m", "both axles, along the track"),
    (
        "latency_s",
        "GPS latency",
        lambda v: f"{v:+.3f} s",
        "left in the GPS positions",
    ),
    ("speed_scale", "Speed scale", lambda v: f"{v:.5f}", "distance travelled, about mid-span"),
)
"""result.json's nuisance entries the report lists: key, label, value format, what it means."""


def _wall_text(d: Mapping[str, Any]) -> str:
    if not isinstance(d.get("wall_s"), int | float):
        return "–"
    text = f"{float(d['wall_s']):.2f} s (the optimization and the intervals)"
    warm = d.get("warmup_s")
    if isinstance(warm, int | float) and warm > 0.05:
        text += f"; before it {float(warm):.1f} s of one-time set-up (numba compilation or cache loading)"
    return _e(text)


def _prior_note(inp: _Inputs) -> str | None:
    """How far the prior was from the truth (a prior at the truth overstates the accuracy)."""
    prior = _config(inp, "prior", default={}) or {}
    if inp.truth is None or not prior:
        return None
    ratios = []
    for name, value in prior.items():
        tv = _true_value(name, inp.truth)
        if value is not None and math.isfinite(tv) and tv != 0:
            ratios.append(float(value) / tv)
    if not ratios:
        return None
    worst = max(abs(r - 1.0) for r in ratios)
    if worst < 1e-9:
        return (
            "The prior is the truth itself (the paper's Table 4 setting): ratios near 1 overstate "
            "what a real prior (a blueprint, an inspection certificate) gives."
        )
    return (
        f"The prior was within ±{100 * worst:.0f} % of the truth (largest deviation over the "
        "unknowns): the estimate started from, and was pulled towards, that guess."
    )


def _vehicle(inp: _Inputs) -> str:
    from vbisi.present.plots import CHANNELS, figure_vehicle_acc

    if inp.run is None:
        return _note("Not shown: " + _e(inp.run_note))
    run = inp.run
    acc = np.column_stack([run[c] for c in CHANNELS])
    freqs = inp.doc.get("vehicle_frequencies_hz")
    fig = figure_vehicle_acc(run["t"], acc, frequencies_hz=freqs)
    caption = (
        "Measured vertical accelerations of the body (sprung mass) and axles (unsprung masses) "
        "at the front and rear, in time and as one-sided amplitude spectra (Hann window); cf. "
        "the paper's Fig. 8. Dotted lines: natural frequencies of the identified vehicle."
    )
    return _figure(fig, "vehicle accelerations", _e(caption))


def _bridge(inp: _Inputs) -> str:
    from vbisi.present.plots import figure_bridge

    b = inp.bridge
    if "acc_mid" in b:
        acc = b["acc_mid"]
        acc_note = ""
    else:
        acc = np.gradient(np.gradient(b["y_mid"], b["t"]), b["t"])
        acc_note = " bridge.csv has no acc_mid column: the acceleration is y_mid differentiated twice."
    y_true = None
    if inp.run is not None and "y_mid" in inp.run and inp.run["y_mid"].size == b["t"].size:
        y_true = inp.run["y_mid"]
    freqs = inp.doc.get("bridge_frequencies_hz")
    fig = figure_bridge(b["t"], b["y_mid"], acc, frequencies_hz=freqs, y_true=y_true)
    caption = (
        "Bridge mid-span response under the axle forces estimated from the vehicle (Eq. 25), "
        "with the identified bridge; cf. the paper's Fig. 9a. Dotted lines: natural "
        "frequencies of the identified bridge."
        + (" Dashed: the simulation's true deflection." if y_true is not None else "")
        + acc_note
    )
    return _figure(fig, "estimated bridge vibration", _e(caption))


def _road(inp: _Inputs) -> str:
    from vbisi.present.plots import figure_roads

    r = inp.road
    truth = _true_front_road(inp)
    deg = _detrend_degree(inp)
    trend = "mean" if deg == 0 else f"trend of degree {deg}"
    kw: dict[str, Any] = {"bridge_length": _bridge_length(inp)}
    if truth is not None:
        kw.update(x_true=truth[0], R_true=truth[1], true_label="true road, front axle")
    fig = figure_roads(r["x"], r["R1"], r["R2"], **kw)
    caption = (
        "Road elevation estimated under the front (R1) and rear (R2) axle, r = u − N(x)·y, on "
        f"the stretch both axles covered; cf. the paper's Figs. 3–4. Integration constants are "
        f"unknown, so each estimate has its {trend} removed."
    )
    if truth is not None:
        caption += (
            f" Dashed: the run's true road under the front axle (r1 against x1) with its {trend} "
            "removed over the same stretch."
        )
    elif inp.run is not None:
        caption += " The run has no true road (r1 column)."
    return _figure(fig, "road under both axles", _e(caption))


def _psd_nperseg(n: int) -> int:
    """Welch segment for a crossing's road: about a quarter of it (a power of two, >= 256)."""
    return max(min(n, 256), 1 << max(0, math.floor(math.log2(max(n / 4.0, 1.0)))))


#: ISO 8608 fit band (cycles/m) for assigning a class: the standard's lower range, capped at
#: the road estimate's low-pass.
ISO_FIT_BAND = (0.05, 2.83)


def iso8608_class(n: np.ndarray, g: np.ndarray, band: tuple[float, float] = ISO_FIT_BAND):
    """The ISO 8608 class of a displacement PSD: ``Gd(n0)`` fitted with waviness 2.

    ``Gd(n0) = geometric mean of g(n) (n / n0)^2`` over ``band`` (n0 = 0.1 cycle/m); the class
    is the one whose range (its mean / 2 .. its mean x 2; A from 0) contains it.

    Returns
    -------
    (str, float) or None
        The class letter and the fitted ``Gd(n0)`` (m^3); None without PSD values in the band.
    """
    from vbisi.model.road import ISO8608_GD0

    n, g = np.asarray(n, dtype=float), np.asarray(g, dtype=float)
    keep = (n >= band[0]) & (n <= band[1]) & (g > 0) & np.isfinite(g)
    if keep.sum() < 2:
        return None
    gd0 = float(np.exp(np.mean(np.log(g[keep] * (n[keep] / 0.1) ** 2))))
    for letter, mean in ISO8608_GD0.items():
        if gd0 < 2.0 * mean:
            return letter, gd0
    return "H", gd0


def _band_edge(inp: _Inputs) -> float | None:
    """The upper band edge of a generated (ISO 8608) road, from the truth's scenario."""
    road = ((inp.truth or {}).get("scenario") or {}).get("road") or {}
    if road.get("kind") != "iso8608":
        return None
    band = road.get("band") or (0.01, 4.0)
    try:
        return float(band[1])
    except (TypeError, ValueError, IndexError):
        return None


def _psd(inp: _Inputs) -> str:
    from vbisi.model.road import profile_psd
    from vbisi.present.plots import figure_road_psd

    r = inp.road
    extra = {}
    truth = _true_front_road(inp)
    if truth is not None:
        extra["true road (front axle)"] = truth
    measured = None
    if inp.profiler is not None:
        measured = (inp.profiler.x, inp.profiler.elevation)
    seg = _psd_nperseg(r["x"].size)
    edge = _band_edge(inp)
    fig = figure_road_psd(r["x"], r["R1"], measured=measured, extra=extra, nperseg=seg, band_edge=edge)
    length = float(r["x"][-1] - r["x"][0])
    seg_m = seg * length / max(r["x"].size - 1, 1)
    caption = (
        "One-sided displacement PSD of the road estimated under the front axle (as in the "
        "paper's Fig. 10) by Welch's method (Hann window, 50 % overlap, segments of "
        f"{seg_m:.1f} m of the {length:.1f} m estimate), against the ISO 8608 class means "
        "G<sub>d</sub>(n) = G<sub>d</sub>(n<sub>0</sub>) (n/n<sub>0</sub>)<sup>−2</sup>, "
        "n<sub>0</sub> = 0.1 cycle/m."
    )
    if measured is not None:
        caption += " Green: the profiler's measured profile (its whole length)."
    if truth is not None:
        caption += " The true road is dashed, drawn over the estimate."
    lowpass = _config(inp, "method", "lowpass_per_m")
    hi = ISO_FIT_BAND[1]
    if isinstance(lowpass, int | float):
        hi = min(hi, float(lowpass))
    if edge is not None:
        hi = min(hi, edge)
    lines = []
    n, g = profile_psd(r["x"], r["R1"], nperseg=seg)
    fit = iso8608_class(n, g, (ISO_FIT_BAND[0], hi))
    if fit is not None:
        lines.append(
            f"ISO 8608 class of the estimated road: <strong>{fit[0]}</strong> "
            f"(G<sub>d</sub>(n<sub>0</sub>) = {fit[1]:.3g} m³ fitted with waviness 2 over "
            f"{ISO_FIT_BAND[0]:g}–{hi:.3g} cycles/m)."
        )
        if truth is not None:
            nt, gt = profile_psd(*truth, nperseg=min(seg, truth[0].size))
            fit_t = iso8608_class(nt, gt, (ISO_FIT_BAND[0], hi))
            if fit_t is not None:
                lines[-1] = lines[-1][:-1] + f"; the true road: class {fit_t[0]} ({fit_t[1]:.3g} m³)."
    if edge is not None:
        lines.append(
            f"The simulated road was generated with no content above {edge:g} cycles/m (dotted "
            "line): the drop of both curves there is the generator's band edge, not a failure "
            "of the estimate."
        )
    if isinstance(lowpass, int | float):
        lines.append(
            f"The identification's residual low-pass is {float(lowpass):g} cycles/m: above it "
            "the road estimate is not constrained by the fit."
        )
    return _figure(fig, "road PSD", caption) + "".join(_note(x) for x in lines)


def _iri_rows(x, profiles: Mapping[str, np.ndarray], start: float, seg: float | None):
    from vbisi.model.road import iri

    results = {name: iri(x, e, seg, start=start) for name, e in profiles.items()}
    first = next(iter(results.values()))
    rows = []
    for k in range(first.iri.size):
        cells = [(f"{first.start[k]:.1f} – {first.end[k]:.1f}", "num")]
        cells += [(f"{res.iri[k]:.2f}", "num") for res in results.values()]
        rows.append(cells)
    return rows, first


def _iri(inp: _Inputs) -> str:
    r = inp.road
    x = r["x"]
    length = float(x[-1] - x[0])
    init = 11.0
    if length < init:
        return _note(
            f"Not computed: the estimated road covers {length:.1f} m, less than the 11 m the "
            "ASTM E1926 quarter car needs for its initialisation."
        )
    profiles = {"estimated, front axle R1": r["R1"], "estimated, rear axle R2": r["R2"]}
    truth = _true_front_road(inp)
    if truth is not None and truth[0].size == x.size:
        profiles["true road (front axle)"] = truth[1]
    header = ["Stretch x (m)"] + [f"IRI {_e(n)} (m/km)" for n in profiles]
    parts = []
    # 10 m segments from the bridge entrance when the road reaches 11 m beyond it, else from
    # the start of the estimate; an incomplete last segment is dropped.
    start = 0.0 if x[0] <= 0.0 and x[-1] - 0.0 >= init else float(x[0])
    if x[-1] - start >= max(init, IRI_SEGMENT_M):
        rows, _ = _iri_rows(x, profiles, start, IRI_SEGMENT_M)
        parts.append(f"<h3>Per {IRI_SEGMENT_M:g} m segment</h3>")
        parts.append(_table(header, rows))
    rows, whole = _iri_rows(x, profiles, float(x[0]), None)
    parts.append("<h3>Whole estimated road</h3>")
    parts.append(_table(header, rows))
    where = "the bridge entrance (x = 0)" if start == 0.0 else f"x = {start:.1f} m"
    parts.append(
        _note(
            "International Roughness Index (ASTM E1926 Golden Car at 80 km/h, Sayers' "
            f"algorithm) of the estimated road. A crossing yields only {length:.1f} m of road, "
            f"far short of the usual 100 m segment: the table gives {IRI_SEGMENT_M:g} m segments "
            f"from {where} (an incomplete last segment is dropped) and one value over the whole "
            "estimate. The quarter car starts at rest on the mean slope of the first 11 m of "
            "each run; over such short stretches its start-up transient weighs on the values, "
            "so compare them with each other (front/rear, estimate/truth), not with network "
            f"thresholds. Profile resampled to {1000 * whole.dx:.1f} mm "
            f"(slope base {1000 * whole.base_length:.0f} mm)."
        )
    )
    return "".join(parts)


def _parameters(inp: _Inputs) -> str:
    from vbisi.present.plots import figure_parameter_ratios

    d = inp.doc
    params: dict[str, Any] = d["parameters"]
    start = d.get("start") or {}
    unc = (d.get("uncertainty") or {}).get("parameters") or {}
    prior = _config(inp, "prior", default={}) or {}
    has_truth = inp.truth is not None
    has_unc = bool(unc)
    header = ["Parameter", "Meaning", "Unit", "Identified"]
    if has_unc:
        header += ["Rel. std", "95 % interval"]
    header += ["Start"]
    if prior:
        header += ["Prior"]
    if has_truth:
        header += ["True", "Identified / true"]
    rows, classes = [], []
    for name, value in params.items():
        v = float("nan") if value is None else float(value)
        row: list[Any] = [
            _param_html(name),
            _e(_meaning(name)),
            _e(_unit(name)),
            (_fmt(v), "num"),
        ]
        if has_unc:
            entry = unc.get(name) or {}
            ci = entry.get("ci95")
            rel = entry.get("rel_std")
            row.append(((f"{100 * rel:.2g} %" if rel is not None else "–"), "num"))
            row.append(((f"{_fmt(ci[0])} … {_fmt(ci[1])}" if ci else "–"), "num"))
        row.append((_fmt(start.get(name)), "num"))
        if prior:
            row.append((_fmt(prior.get(name)), "num"))
        if has_truth:
            tv = _true_value(name, inp.truth)
            ratio = v / tv if math.isfinite(tv) and tv != 0 else math.nan
            cls = "num"
            ci = (unc.get(name) or {}).get("ci95") if has_unc else None
            if math.isfinite(ratio) and ci and None not in ci:
                cls += " ok" if float(ci[0]) <= tv <= float(ci[1]) else " off"
            row.append((_fmt(tv), "num"))
            row.append((f"{ratio:.3f}" if math.isfinite(ratio) else "–", cls))
        rows.append(row)
        classes.append("derived" if name in _DERIVED else "")
    parts = [_table(header, rows, row_classes=classes)]
    notes = ["Italic rows are derived from the knowns (M, D), not identified."]
    if has_truth and has_unc:
        notes.append(
            "Identified / true is shaded green where the 95 % interval contains the truth, red "
            "where it does not."
        )
    prior_note = _prior_note(inp)
    if prior_note:
        notes.append(prior_note)
    if has_unc:
        notes.append(
            "Relative standard error and 95 % interval from the Laplace approximation of the "
            "posterior (result.json key `uncertainty`): a wide interval means this crossing does "
            "not determine that parameter, and the estimate there rests on the prior."
        )
    else:
        notes.append("result.json gives no uncertainties.")
    parts.append(_note(_e(" ".join(notes))))
    if has_truth:
        names = _unknown_names(inp)
        true = np.array([_true_value(n, inp.truth) for n in names])
        ident = np.array([np.nan if params[n] is None else float(params[n]) for n in names])
        cases = {}
        if all(n in start for n in names):
            st = np.array([np.nan if start[n] is None else float(start[n]) for n in names])
            cases["start"] = st / true
        cases["identified"] = ident / true
        intervals = None
        if has_unc:
            iv = []
            for n, tv in zip(names, true, strict=True):
                ci = (unc.get(n) or {}).get("ci95")
                iv.append([np.nan, np.nan] if not ci or None in ci else [ci[0] / tv, ci[1] / tv])
            intervals = {"identified": np.array(iv, dtype=float)}
        fig = figure_parameter_ratios(names, cases, intervals=intervals)
        parts.append(
            _figure(
                fig,
                "identified over true parameters",
                _e(
                    "Identified / true value of each unknown (the paper's Table 4 as a picture), "
                    "with the optimizer's start for comparison; bars: the 95 % interval over the "
                    "truth (where result.json gives one); grey band ±5 %."
                ),
            )
        )
    return "".join(parts)


def _freq_table(
    label: str,
    ident: Sequence[float] | None,
    true: Sequence[float] | None,
    names: Sequence[str] | None = None,
) -> str:
    if not ident:
        return _note(_e(f"result.json gives no {label} frequencies."))
    header = ["Mode", "Identified (Hz)"]
    if true:
        header += ["True (Hz)", "Identified / true"]
    rows = []
    for k, f in enumerate(ident):
        mode = str(k + 1)
        if names is not None and k < len(names):
            mode += f" ({names[k]})"
        row: list[Any] = [_e(mode), (_fmt(f), "num")]
        if true:
            t = true[k] if k < len(true) else None
            ok = t is not None and f is not None and t > 0
            ratio = f / t if ok else math.nan
            row += [(_fmt(t), "num"), (f"{ratio:.4f}" if ok else "–", "num")]
        rows.append(row)
    return _table(header, rows)


def vehicle_mode_labels(params: Mapping[str, Any]) -> list[str] | None:
    """Names of the half-car's modes, ascending frequency, from its mode shapes.

    A mode whose kinetic energy is mostly in the body is "body bounce" (both ends in phase) or
    "body pitch" (in opposition); one mostly in an axle is "front / rear axle hop".
    """
    import scipy.linalg

    from vbisi.model.params import HalfCar
    from vbisi.model.vehicle import half_car

    try:
        keys = ("ms", "d1", "d2", "mu1", "mu2", "cs1", "cs2", "ks1", "ks2", "ku1", "ku2")
        vm = half_car(HalfCar(**{k: float(params[k]) for k in keys}))
        w2, vecs = scipy.linalg.eig(vm.K, vm.M)
    except (KeyError, TypeError, ValueError, InputError, np.linalg.LinAlgError):
        return None
    order = np.argsort(np.abs(w2.real))
    labels = []
    for j in order:
        v = vecs[:, j].real
        energy = v * (vm.M @ v)
        body = abs(energy[0]) + abs(energy[1])
        if body >= abs(energy[2]) + abs(energy[3]):
            labels.append("body bounce" if v[0] * v[1] > 0 else "body pitch")
        else:
            labels.append("front axle hop" if abs(energy[2]) >= abs(energy[3]) else "rear axle hop")
    return labels


def _frequencies(inp: _Inputs) -> str:
    d = inp.doc
    t = inp.truth or {}
    labels = vehicle_mode_labels(d.get("parameters") or {})
    return "".join(
        [
            "<h3>Bridge (from the identified EI, ρA)</h3>",
            _freq_table("bridge", d.get("bridge_frequencies_hz"), t.get("bridge_frequencies_hz")),
            _bridge_measurement(d),
            "<h3>Vehicle (from the identified half-car)</h3>",
            _freq_table("vehicle", d.get("vehicle_frequencies_hz"), t.get("vehicle_frequencies_hz"), labels),
            _note(
                "Undamped natural frequencies of the identified models (Hermite beam FE with "
                "the identified stiffness and mass; half-car with the identified suspension)."
            ),
            _derived(d),
        ]
    )


def _bridge_measurement(d: Mapping[str, Any]) -> str:
    """Measured (on the bridge, ``[bridge_measurement]``) and identified f1 side by side."""
    bm = d.get("bridge_measurement")
    if not isinstance(bm, Mapping):
        return ""
    ci = bm.get("identified_ci95_hz") or [math.nan, math.nan]
    rows = [
        [
            "first bridge frequency (Hz)",
            (f"{_fmt(bm.get('measured_f1_hz'))} ± {_fmt(bm.get('measured_std_hz'))}", "num"),
            (_fmt(bm.get("identified_f1_hz")), "num"),
            (f"{_fmt(ci[0])} … {_fmt(ci[1])}", "num"),
            (_fmt(bm.get("difference_sigma")), "num"),
        ]
    ]
    return _table(
        ["", "Measured on the bridge", "Identified", "Identified 95 %", "Difference / std"], rows
    ) + _note(
        "The measured frequency (vbisi bridge-frequency) entered the identification as one more "
        "residual, (log f1 − log f_meas) / (std / f_meas)."
    )


_DERIVED_LABELS = {
    "f1_hz": ("first bridge frequency", "Hz"),
    "zeta1": ("damping ratio of the first bridge mode", "–"),
    "cs1/ku1": ("front suspension damping / tyre stiffness", "s"),
    "cs2/ku2": ("rear suspension damping / tyre stiffness", "s"),
    "mu1/ku1": ("front axle mass / tyre stiffness", "s²"),
    "mu2/ku2": ("rear axle mass / tyre stiffness", "s²"),
}


def _derived(d: Mapping[str, Any]) -> str:
    """What the data determine best, with intervals (result.json ``uncertainty.derived``)."""
    derived = (d.get("uncertainty") or {}).get("derived") or {}
    if not derived:
        return ""
    rows = []
    for name, entry in derived.items():
        if not isinstance(entry, Mapping):
            continue
        label, unit = _DERIVED_LABELS.get(name, (name, ""))
        ci = entry.get("ci95") or [math.nan, math.nan]
        rel = entry.get("rel_std")
        rows.append([
            _e(name), _e(label), _e(unit), (_fmt(entry.get("value")), "num"),
            ((f"{100 * rel:.2g} %" if rel is not None else "–"), "num"),
            (f"{_fmt(ci[0])} … {_fmt(ci[1])}", "num"),
        ])  # fmt: skip
    return "".join([
        "<h3>Quantities the data determine best</h3>",
        _table(["Quantity", "Meaning", "Unit", "Identified", "Rel. std", "95 % interval"], rows),
        _note("Combinations that one crossing determines better than the individual parameters "
              "(docs/method.md): their intervals are the honest summary of what was identified."),
    ])  # fmt: skip


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------
def build_report(
    result_dir: Path,
    *,
    run_csv: Path | None = None,
    truth_json: Path | None = None,
    profiler: Path | None = None,
) -> str:
    """Build one self-contained HTML page summarising an identification.

    Parameters
    ----------
    result_dir : Path
        The output folder of ``vbisi identify`` (``result.json``, ``road.csv``, ``bridge.csv``).
    run_csv : Path, optional
        The run CSV that was identified. Default: the ``run`` key of ``result.json`` (as
        written, then relative to ``result_dir``); if it cannot be found the vehicle section
        says so.
    truth_json : Path, optional
        A simulation's ``truth.json`` (its ``scenario.vehicle``, ``scenario.bridge`` and
        frequencies). Default: ``truth.json`` beside the run CSV, if there.
    profiler : Path, optional
        A measured road profile (CSV ``x, elevation``, m) whose PSD is added.

    Returns
    -------
    str
        The HTML document: the sections of :data:`SECTIONS`, inline CSS, figures as base64
        PNG ``data:`` URIs, no scripts and no external resources.

    Raises
    ------
    InputError
        Naming the file (and field): a result folder or file that is missing, unreadable or
        malformed; a ``run_csv``, ``truth_json`` or ``profiler`` that is given but missing or
        malformed; a run CSV found through ``result.json`` that is malformed.

    Notes
    -----
    With a truth (a simulated run), the parameter table gives identified / true ratios
    (shaded within / outside ±5 %) and a ratio figure; the road figure and PSD add the run's
    true road under the front axle (``r1`` against ``x1``) with the same trend removed as from
    the estimates (``config.method.detrend_degree`` of ``result.json``, default 1). The IRI is
    computed with :func:`vbisi.model.road.iri` on 10 m segments from the bridge entrance and over the
    whole estimated road (see :data:`IRI_SEGMENT_M`).
    """
    from vbisi import __version__

    inp = _load(result_dir, run_csv, truth_json, profiler)
    body = {
        "summary": _summary(inp),
        "vehicle": _vehicle(inp),
        "bridge": _bridge(inp),
        "road": _road(inp),
        "psd": _psd(inp),
        "iri": _iri(inp),
        "parameters": _parameters(inp),
        "frequencies": _frequencies(inp),
    }
    toc = "".join(f'<li><a href="#{a}">{_e(h)}</a></li>' for a, h in SECTIONS)
    name = inp.result_dir.resolve().name or str(inp.result_dir)
    kind = "simulated run (truth available)" if inp.truth is not None else "no truth available"
    if isinstance(inp.doc.get("run"), list):
        kind = f"joint estimate of {len(inp.doc['run'])} runs · " + kind
    sections = "\n".join(_section(a, body[a]) for a, _ in SECTIONS)
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<meta name="generator" content="vbisi {_e(__version__)}">'
        f"<title>vbisi identification report: {_e(name)}</title>"
        f"<style>{_CSS}</style></head>\n<body><main>"
        f"<h1>VBISI identification report</h1>"
        f'<p class="sub">{_e(name)} · {_e(kind)} · generated by vbisi {_e(__version__)}</p>'
        f"<nav><strong>Contents</strong><ol>{toc}</ol></nav>\n"
        f"{sections}\n"
        "<footer>Vehicle–bridge interaction system identification (VBISI): vehicle, bridge and "
        "road identified from the vehicle's accelerations alone. SI units throughout; "
        "displacements positive up; x along the path with the bridge entrance at 0. "
        f"Method: {_CITATION} (model and corrections: docs/method.md of vbisi).</footer>"
        "</main></body></html>\n"
    )


# --------------------------------------------------------------------------------------------
# batch report
# --------------------------------------------------------------------------------------------
#: Quantities of the batch table: (key in result.json, label, unit); derived ones from
#: ``uncertainty.derived``, parameters from ``uncertainty.parameters``.
BATCH_QUANTITIES: tuple[tuple[str, str, str], ...] = (
    ("f1_hz", "f1", "Hz"),
    ("d1", "d1", "m"),
    ("rhoA", "ρA", "kg/m"),
    ("cs1/ku1", "c_s1/k_u1", "s"),
    ("mu1/ku1", "m_u1/k_u1", "s²"),
)


def is_batch_dir(path: Path) -> bool:
    """Whether ``path`` is a ``vbisi batch`` output folder (summary.json with runs, no result.json)."""
    path = Path(path)
    return (path / "summary.json").is_file() and not (path / "result.json").is_file()


def _estimate(doc: Mapping[str, Any] | None, key: str) -> tuple[float, list[float] | None]:
    """A quantity's value and 95 % interval from a result.json document."""
    if not doc:
        return math.nan, None
    unc = doc.get("uncertainty") or {}
    entry = (unc.get("derived") or {}).get(key) or (unc.get("parameters") or {}).get(key)
    value = math.nan
    if entry and isinstance(entry.get("value"), int | float):
        value = float(entry["value"])
    elif key == "f1_hz" and doc.get("bridge_frequencies_hz"):
        value = float(doc["bridge_frequencies_hz"][0])
    elif isinstance((doc.get("parameters") or {}).get(key), int | float):
        value = float(doc["parameters"][key])
    ci = entry.get("ci95") if entry else None
    return value, (list(ci) if ci and None not in ci else None)


def _cell(value: float, ci: list[float] | None) -> str:
    if not math.isfinite(value):
        return "–"
    text = _fmt(value)
    if ci:
        text += f' <span class="ci">[{_fmt(ci[0])} … {_fmt(ci[1])}]</span>'
    return text


def build_batch_report(batch_dir: Path) -> str:
    """One self-contained HTML page for a ``vbisi batch`` folder.

    Every run's status, first bridge frequency and key parameters (:data:`BATCH_QUANTITIES`)
    with their 95 % intervals (from each ``DIR/<stem>/result.json``), the joint estimate
    (``DIR/joint/``) when there is one, the statistics across runs (``summary.json``) and the
    failures with their reasons; a figure of f1 per run.

    Raises
    ------
    InputError
        A missing or malformed ``summary.json``.
    """
    from vbisi import __version__
    from vbisi.io.files import read_json
    from vbisi.present.plots import figure_run_estimates

    batch_dir = Path(batch_dir)
    summary_path = batch_dir / "summary.json"
    summary = read_json(summary_path)
    runs = summary.get("runs") if isinstance(summary, dict) else None
    if not isinstance(runs, list):
        raise InputError("expected a list of runs", source=str(summary_path), field="runs")
    docs: dict[str, dict[str, Any] | None] = {}
    for r in runs:
        stem = str(r.get("stem", ""))
        path = batch_dir / stem / "result.json"
        docs[stem] = read_json(path) if stem and path.is_file() else None
    joint_doc = (
        read_json(batch_dir / "joint" / "result.json")
        if (batch_dir / "joint" / "result.json").is_file()
        else None
    )

    header = [
        "Run",
        "Status",
        *[f"{label} ({unit})" for _, label, unit in BATCH_QUANTITIES],
        "J",
        "Evaluations",
    ]
    rows, classes = [], []
    f1, f1_ci, labels = [], [], []
    for r in runs:
        stem = str(r.get("stem", ""))
        doc = docs.get(stem)
        status = str(r.get("status", "–"))
        row: list[Any] = [f"<code>{_e(stem)}</code>", _e(status.replace("_", " "))]
        for key, _, _ in BATCH_QUANTITIES:
            value, ci = _estimate(doc, key)
            row.append((_cell(value, ci), "num"))
            if key == "f1_hz" and math.isfinite(value):
                labels.append(stem)
                f1.append(value)
                f1_ci.append(ci or [math.nan, math.nan])
        row += [(_fmt(r.get("objective")), "num"), (_e(r.get("evaluations", "–")), "num")]
        rows.append(row)
        classes.append("failed" if status == "failed" else "")
    joint_value, joint_ci = math.nan, None
    if joint_doc is not None:
        n = len(joint_doc.get("run") or []) if isinstance(joint_doc.get("run"), list) else "?"
        row = [
            f"<strong>joint estimate</strong> ({n} runs)",
            _e("converged" if joint_doc.get("converged") else "not converged"),
        ]
        for key, _, _ in BATCH_QUANTITIES:
            value, ci = _estimate(joint_doc, key)
            row.append((_cell(value, ci), "num"))
            if key == "f1_hz":
                joint_value, joint_ci = value, ci
        row += [(_fmt(joint_doc.get("objective")), "num"), (_e(joint_doc.get("evaluations", "–")), "num")]
        rows.append(row)
        classes.append("joint")
    parts = [_table(header, rows, row_classes=classes)]
    parts.append(
        _note(
            "Each cell: the estimate and, in brackets, its 95 % interval (Laplace approximation, "
            "result.json key <code>uncertainty</code>); – where a run gives none. The joint estimate "
            "identifies the shared vehicle and bridge from all runs together."
        )
    )
    if f1:
        fig = figure_run_estimates(
            labels,
            np.array(f1),
            np.array(f1_ci, dtype=float),
            joint=(joint_value, joint_ci),
            ylabel="first bridge frequency f1 (Hz)",
        )
        parts.append(
            _figure(
                fig,
                "f1 per run",
                _e(
                    "First bridge frequency of each run with its 95 % interval; the joint estimate and "
                    "its interval as a line and band."
                ),
            )
        )
    stats = summary.get("statistics") or {}
    if stats:
        srows = []
        for key, label, unit in BATCH_QUANTITIES:
            s = stats.get(key)
            if not s:
                continue
            ci = s.get("mean_ci95") or [s.get("ci_low"), s.get("ci_high")]
            srows.append([
                _e(f"{label} ({unit})"), (_e(s.get("n_runs", s.get("n", "–"))), "num"),
                (_fmt(s.get("mean")), "num"), (_fmt(s.get("median")), "num"),
                (_fmt(s.get("std_between_runs", s.get("std"))), "num"),
                (f"{_fmt(ci[0])} … {_fmt(ci[1])}", "num"),
            ])  # fmt: skip
        if srows:
            parts.append("<h3>Across runs (each identified alone)</h3>")
            parts.append(_table(["Quantity", "Runs", "Mean", "Median", "Std between runs",
                                 "95 % interval of the mean"], srows))  # fmt: skip
            note = summary.get("statistics_note")
            if note:
                parts.append(_note(_e(note)))
    failed = [r for r in runs if r.get("status") == "failed"]
    parts.append("<h3>Failures</h3>")
    if failed:
        frows = [
            [f"<code>{_e(r.get('stem'))}</code>", f"<code>{_e(r.get('path'))}</code>", _e(r.get("reason"))]
            for r in failed
        ]
        parts.append(_table(["Run", "File", "Reason"], frows))
    else:
        parts.append(_note("No run failed."))
    counts = summary.get("counts") or {}
    sub = ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in counts.items())
    body = "".join(parts)
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<meta name="generator" content="vbisi {_e(__version__)}">'
        f"<title>vbisi batch report: {_e(batch_dir.resolve().name)}</title>"
        f"<style>{_CSS} .ci {{ color: #666; font-size: 90%; }} tr.joint td {{ background: #eef4fb; }}"
        " tr.failed td { color: #a33; }</style></head>\n<body><main>"
        "<h1>VBISI batch report</h1>"
        f'<p class="sub">{_e(batch_dir.resolve().name)} · {_e(sub)} · generated by vbisi '
        f"{_e(__version__)}</p>"
        f'<section id="runs"><h2>Runs</h2>{body}</section>'
        "<footer>Each run identified with the same identification file; per-run reports: "
        "<code>vbisi report DIR/&lt;run&gt;</code>, the joint one: <code>vbisi report DIR/joint</code>. "
        f"Method: {_CITATION}.</footer>"
        "</main></body></html>\n"
    )


def write_report(result_dir: Path, out_html: Path, **kw: Any) -> Path:
    """Build the report (:func:`build_report`) and write it atomically.

    Parameters
    ----------
    result_dir : Path
        The output folder of ``vbisi identify``.
    out_html : Path
        The HTML file to write (its folder must exist); whole or absent, never half-written.
    **kw
        ``run_csv``, ``truth_json``, ``profiler``: see :func:`build_report`.

    Returns
    -------
    Path
        ``out_html``.

    Raises
    ------
    InputError
        As :func:`build_report`; also when the folder of ``out_html`` does not exist or
        ``out_html`` is a folder.
    """
    from vbisi.io.files import atomic_write_text

    result_dir = Path(result_dir)
    if not result_dir.is_dir():  # before --out, which defaults to a file inside it
        raise InputError("not a folder (expected the output of `vbisi identify`)", source=str(result_dir))
    out = Path(out_html)
    if out.is_dir():
        raise InputError("is a folder (expected an .html file)", source=str(out), field="--out")
    if not out.parent.is_dir():
        raise InputError("the folder does not exist", source=str(out.parent), field="--out")
    if is_batch_dir(result_dir):
        text = build_batch_report(result_dir)
    else:
        text = build_report(result_dir, **kw)
    atomic_write_text(out, text)
    return out
