"""One self-contained HTML page summarising an identification (an edge module).

:func:`build_report` reads what ``vbisi identify`` wrote (``result.json``, ``road.csv``,
``bridge.csv``), the run it identified (when found), the simulation's ``truth.json`` (when
found) and optionally a profiler's road profile (:func:`vbisi.present.inputs.load_inputs`, which
also says where each is looked for), and returns one HTML document: inline CSS, figures embedded
as base64 PNG, no scripts and no external resources, so that it can be mailed or archived as a
single file. :func:`write_report` writes it atomically (a ``vbisi batch`` folder's page is
:func:`vbisi.present.batch_page.build_batch_report`).

A run that cannot be found leaves the vehicle-acceleration section empty (with a note). A file
that is given but missing, or any input that cannot be parsed, raises
:class:`~vbisi.errors.InputError` naming the file (and the field).

Module layout: the HTML building blocks are :mod:`vbisi.present.html`, the road, PSD and IRI
sections :mod:`vbisi.present.report_road`, the ISO 8608 maths :mod:`vbisi.model.road`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.errors import InputError
from vbisi.inverse.messages import SCIPY_REASONS, in_words
from vbisi.inverse.noise import p_text
from vbisi.inverse.result import DETERMINED_SHARE
from vbisi.model.vehicle import match_vehicle_modes, vehicle_mode_labels
from vbisi.present.batch_page import build_batch_report, is_batch_dir
from vbisi.present.html import CITATION, CSS, escape, figure, fmt, interval, kv, note, prior_share_cell, table
from vbisi.present.inputs import ReportInputs, load_inputs
from vbisi.present.report_road import IRI_SEGMENT_M, iri_section, psd_section, road_section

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
    "cu1": "N s/m",
    "cu2": "N s/m",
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
    "cu1": "c<sub>u1</sub>",
    "cu2": "c<sub>u2</sub>",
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
    "cu1": "front tyre damping",
    "cu2": "rear tyre damping",
    "rhoA": "bridge mass per length",
    "alpha": "Rayleigh mass coefficient",
    "beta": "Rayleigh stiffness coefficient",
}


def _param_html(name: str) -> str:
    if name in _HTML_NAMES:
        return _HTML_NAMES[name]
    if name.startswith("EI_") and name[3:].isdigit():
        return f"EI<sub>{escape(name[3:])}</sub>"
    return escape(name)


def _unit(name: str) -> str:
    if name.startswith("EI_"):
        return "N m²"
    return _UNITS.get(name, "")


def _meaning(name: str) -> str:
    if name.startswith("EI_") and name[3:].isdigit():
        return f"bending stiffness of element {int(name[3:])}"
    return _MEANING.get(name, "")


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


def _unknown_names(inp: ReportInputs) -> list[str]:
    start = inp.doc.get("start")
    if isinstance(start, dict) and start:
        return [n for n in start if n in inp.doc["parameters"]]
    return [n for n in inp.doc["parameters"] if n not in _DERIVED]


# --------------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------------
def _section(anchor: str, body: str) -> str:
    heading = dict(SECTIONS)[anchor]
    return f'<section id="{anchor}"><h2>{escape(heading)}</h2>{body}</section>'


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
            f'<span class="badge no">ambiguous</span> another optimum, as probable, at f1 {escape(other)}: '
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
        bp = fit.get("band_p_value")
        if where and isinstance(bp, int | float) and math.isfinite(bp):
            where += f" ({p_text(bp)})"
        widened = fit.get("intervals_widened_by")
        wtext = f"; intervals widened by {widened:.3g}" if isinstance(widened, int | float) else ""
        head = (
            f'<span class="badge no">misfit</span> {fit["ratio"]:.3g}× what the noise explains'
            f"{escape(where)}{escape(wtext)}"
        )
        conflicts = [c for c in fit.get("prior_conflict") or [] if isinstance(c, Mapping)]
        if conflicts and all(isinstance(c.get("group"), str) for c in conflicts):
            c = conflicts[0]
            names = " or ".join(f"<code>{escape(x['group'])}</code>" for x in conflicts)
            ratio, factor = c.get("band_ratio"), c.get("factor")
            rtext = f" ({ratio:.3g}× there)" if isinstance(ratio, int | float) else ""
            ftext = f"{factor:g}× as wide" if isinstance(factor, int | float) else "wider"
            how = "refitted" if c.get("refit") else "by a linearised step"
            return (
                f"{head}: the prior disagrees with these data; {how} with the [method] prior_sigma"
                f" {names} widths {escape(ftext)}, the fit is consistent{escape(rtext)}"
            )
        return f"{head}: the model does not fully fit these data"
    return escape(str(fit))


def _summary(inp: ReportInputs) -> str:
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
    runs = d.get("run")
    joint = isinstance(runs, list)
    rows = [
        ("Result folder", f"<code>{escape(inp.result_dir)}</code>"),
    ]
    if joint:
        listed = "<br>".join(f"<code>{escape(r)}</code>" for r in runs)
        rows.append(
            (
                "Estimate",
                f"<strong>joint estimate</strong> of the shared vehicle and bridge from "
                f"{len(runs)} runs (the time histories below are those of "
                f"<code>{escape(inp.run_path)}</code>):<br>{listed}",
            )
        )
    else:
        rows.append(
            (
                "Run identified",
                f"<code>{escape(inp.run_path)}</code>" if inp.run_path else escape(inp.run_note),
            )
        )
    rows += [
        (
            "Truth",
            f"<code>{escape(inp.truth_path)}</code>"
            if inp.truth_path
            else "none found (a measured run; for a simulated one pass --truth)",
        ),
        ("Input profile method", escape(d.get("input", "–"))),
        ("Optimizer", escape(d.get("optimizer", "–"))),
        ("Objective J (Eq. 46)", fmt(d.get("objective"))),
        ("Objective evaluations", escape(d.get("evaluations", "–"))),
        ("Optimizer iterations", escape(d.get("iterations", "–"))),
        ("Wall time", _wall_text(d)),
        ("Outcome", badge + _message_html(d)),
        ("Fit check", _fit_text(d)),
    ]
    determined = _determined_text(d)
    if determined is not None:
        rows.append(("From the data", determined))
    nuis = d.get("nuisance") if isinstance(d.get("nuisance"), dict) else {}
    for key, label, form, what in _NUISANCE_ROWS:
        entry = nuis.get(key)
        if isinstance(entry, dict) and isinstance(entry.get("value"), int | float):
            std = entry.get("std")
            free = isinstance(std, int | float) and std > 0
            width = f" &plusmn; {form(1.96 * std).lstrip('+')}" if free else " (fixed)"
            rows.append((label, f"{form(entry['value'])}{width} ({what})"))
    method = inp.config("method")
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
        rows.append(("Method settings", escape(", ".join(parts))))
    known = inp.config("known")
    if isinstance(known, dict):
        parts = []
        for key, unit in (("M", "kg"), ("D", "m"), ("length", "m"), ("elements", ""), ("cu1", "N s/m"),
                          ("cu2", "N s/m")):  # fmt: skip
            if key in known:
                parts.append(f"{key} = {known[key]:g}{' ' + unit if unit else ''}")
        for key, unit in (("supports", "m"), ("support_stiffness", "N/m")):  # where not the default
            if isinstance(known.get(key), list):
                vals = ", ".join("rigid" if v is None or v == float("inf") else f"{v:g}" for v in known[key])
                parts.append(f"{key} = [{vals}] {unit}")
        rows.append(("Known (given)", escape(", ".join(parts))))
    if inp.profiler_path is not None:
        rows.append(("Road profiler", f"<code>{escape(inp.profiler_path)}</code>"))
    return kv(rows)


def _message_html(d: Mapping[str, Any]) -> str:
    """The optimizer's message in words, SciPy's own after it (result.json ``message_raw``)."""
    msg = d.get("message")
    if not msg:
        return ""
    words = in_words(str(msg))
    raw = str(d.get("message_raw") or msg)
    scipy_text = next((k for k in SCIPY_REASONS if k in raw), None)
    text = f" &nbsp;{escape(words)}"
    if scipy_text is not None:
        text += f' <span class="raw">(SciPy: <code>{escape(scipy_text)}</code>)</span>'
    return text


def _determined_text(d: Mapping[str, Any]) -> str | None:
    """How many quantities the data determined (result.json ``uncertainty``), for the summary."""
    unc = d.get("uncertainty") or {}
    params = [
        e for e in (unc.get("parameters") or {}).values() if isinstance(e, Mapping) and "determined" in e
    ]
    if not params:
        return None
    n_det = sum(bool(e["determined"]) for e in params)
    text = (
        f"{n_det} of {len(params)} parameters determined by the data (prior share ≤ {DETERMINED_SHARE:g}); "
        f"{len(params) - n_det} not (grey rows below)"
    )
    f1 = (unc.get("derived") or {}).get("f1_hz")
    if isinstance(f1, Mapping) and "determined" in f1:
        if f1["determined"]:
            text += "; f1 determined"
        else:
            share = f1.get("prior_share")
            share_text = f" (prior share {share:.2f})" if isinstance(share, int | float) else ""
            text += f"; f1 not determined by this crossing{share_text}: measure the bridge or add crossings"
    return escape(text)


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
    return escape(text)


def _prior_note(inp: ReportInputs) -> str | None:
    """How far the prior was from the truth (a prior at the truth overstates the accuracy)."""
    prior = inp.config("prior", default={}) or {}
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


def _vehicle(inp: ReportInputs) -> str:
    from vbisi.present.plots import CHANNELS, figure_vehicle_acc

    if inp.run is None:
        return note("Not shown: " + escape(inp.run_note))
    run = inp.run
    acc = np.column_stack([run[c] for c in CHANNELS])
    freqs = inp.doc.get("vehicle_frequencies_hz")
    fig = figure_vehicle_acc(run["t"], acc, frequencies_hz=freqs)
    caption = (
        "Measured vertical accelerations of the body (sprung mass) and axles (unsprung masses) "
        "at the front and rear, in time and as one-sided amplitude spectra (Hann window); cf. "
        "the paper's Fig. 8. Dotted lines: natural frequencies of the identified vehicle."
    )
    return figure(fig, "vehicle accelerations", escape(caption))


def _bridge(inp: ReportInputs) -> str:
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
    return figure(fig, "estimated bridge vibration", escape(caption))


def _covers(ci: Any, true_value: float) -> bool | None:
    """Whether the interval ``ci`` holds ``true_value``; None where either is missing."""
    if not ci or len(ci) != 2 or not all(isinstance(c, int | float) for c in ci):
        return None
    if not math.isfinite(true_value):
        return None
    return float(ci[0]) <= true_value <= float(ci[1])


def _covered_cell(covered: bool | None) -> tuple[str, str]:
    if covered is None:
        return ("–", "")
    return ("yes", "ok") if covered else ("no", "off")


def _parameters(inp: ReportInputs) -> str:
    from vbisi.present.plots import figure_parameter_ratios

    d = inp.doc
    params: dict[str, Any] = d["parameters"]
    start = d.get("start") or {}
    unc = (d.get("uncertainty") or {}).get("parameters") or {}
    prior = inp.config("prior", default={}) or {}
    has_truth = inp.truth is not None
    has_unc = bool(unc)
    header = ["Parameter", "Unit", "Identified"]
    if has_unc:
        header += ["Rel. std", "95 % interval", "Prior share"]
    if prior:
        header += ["Prior"]
    if has_truth:
        header += ["True", "Identified / true"]
        if has_unc:
            header += ["Covered"]
    rows, classes = [], []
    for name, value in params.items():
        v = float("nan") if value is None else float(value)
        meaning = _meaning(name)
        row: list[Any] = [
            _param_html(name) + (f'<span class="meaning">{escape(meaning)}</span>' if meaning else ""),
            (escape(_unit(name)), "unit"),
            (fmt(v), "num"),
        ]
        if has_unc:
            entry = unc.get(name) or {}
            ci = entry.get("ci95")
            rel = entry.get("rel_std")
            row.append(((f"{100 * rel:.2g} %" if rel is not None else "–"), "num"))
            row.append((interval(ci), "num"))
            row.append(prior_share_cell(entry))
        if prior:
            row.append((fmt(prior.get(name)), "num"))
        if has_truth:
            tv = _true_value(name, inp.truth)
            ratio = v / tv if math.isfinite(tv) and tv != 0 else math.nan
            ci = (unc.get(name) or {}).get("ci95") if has_unc else None
            covered = _covers(ci, tv)
            cls = "num" + ("" if covered is None else (" ok" if covered else " off"))
            row.append((fmt(tv), "num"))
            row.append((f"{ratio:.3f}" if math.isfinite(ratio) else "–", cls))
            if has_unc:
                row.append(_covered_cell(covered))
        rows.append(row)
        undetermined = has_unc and (unc.get(name) or {}).get("determined") is False
        classes.append("derived" if name in _DERIVED else ("prior" if undetermined else ""))
    parts = [table(header, rows, row_classes=classes)]
    notes = [
        "Italic rows are derived from the knowns (M, D), not identified; the optimizer's start "
        "is in result.json (`start`) and in the figure below."
    ]
    if has_truth and has_unc:
        notes.append(
            "Covered: whether the 95 % interval contains the truth (Identified / true is shaded "
            "green where it does, red where it does not)."
        )
    prior_note = _prior_note(inp)
    if prior_note:
        notes.append(prior_note)
    if has_unc:
        notes.append(
            "Relative standard error and 95 % interval from the Laplace approximation of the "
            "posterior (result.json key `uncertainty`). Prior share: the posterior's variance over "
            "the prior's (1: the data taught nothing, the estimate is the prior's); a parameter "
            "whose prior share exceeds 0.5 is not determined by this crossing (grey rows)."
        )
    else:
        notes.append("result.json gives no uncertainties.")
    parts.append(note(escape(" ".join(notes))))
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
            figure(
                fig,
                "identified over true parameters",
                escape(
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
    pairing: Sequence[int] | None = None,
    true_names: Sequence[str] | None = None,
) -> str:
    """Identified against true frequencies; ``pairing[k]``: the true mode of identified mode ``k``
    (by shape; default: by order), named ``true_names`` where given."""
    if not ident:
        return note(escape(f"result.json gives no {label} frequencies."))
    header = ["Mode", "Identified (Hz)"]
    if true:
        header += (["True mode (same shape)"] if pairing is not None else []) + [
            "True (Hz)",
            "Identified / true",
        ]
    rows = []
    for k, f in enumerate(ident):
        mode = str(k + 1)
        if names is not None and k < len(names):
            mode += f" ({names[k]})"
        row: list[Any] = [escape(mode), (fmt(f), "num")]
        if true:
            j = pairing[k] if pairing is not None and k < len(pairing) else k
            t = true[j] if j < len(true) else None
            tmode = str(j + 1) + (
                f" ({true_names[j]})" if true_names is not None and j < len(true_names) else ""
            )
            ok = t is not None and f is not None and t > 0
            ratio = f / t if ok else math.nan
            row += [escape(tmode)] if pairing is not None else []
            row += [(fmt(t), "num"), (f"{ratio:.4f}" if ok else "–", "num")]
        rows.append(row)
    return table(header, rows)


def _frequencies(inp: ReportInputs) -> str:
    d = inp.doc
    t = inp.truth or {}
    params = d.get("parameters") or {}
    labels = vehicle_mode_labels(params)
    true_vehicle = (
        (t.get("scenario") or {}).get("vehicle") if isinstance(t.get("scenario"), Mapping) else None
    )
    pairing = true_labels = None
    if isinstance(true_vehicle, Mapping):
        pairing = match_vehicle_modes(params, true_vehicle)
        true_labels = vehicle_mode_labels(true_vehicle)
    vehicle_note = (
        "Vehicle modes are named by the motion that holds most of their kinetic energy (body "
        "bounce, body pitch, front or rear axle hop; one name per mode)"
        + (", and each is compared with the true mode of the same shape (largest modal "
           "assurance criterion), not the one of the same order" if pairing is not None else "")
        + "."
    )  # fmt: skip
    return "".join(
        [
            "<h3>Bridge (from the identified EI, ρA)</h3>",
            _freq_table("bridge", d.get("bridge_frequencies_hz"), t.get("bridge_frequencies_hz")),
            _bridge_measurement(d),
            "<h3>Vehicle (from the identified half-car)</h3>",
            _freq_table(
                "vehicle",
                d.get("vehicle_frequencies_hz"),
                t.get("vehicle_frequencies_hz"),
                labels,
                pairing,
                true_labels,
            ),
            note(
                escape(
                    "Undamped natural frequencies of the identified models (Hermite beam FE with "
                    "the identified stiffness and mass; half-car with the identified suspension). "
                    + vehicle_note
                )
            ),
            _derived(d, inp.truth),
        ]
    )


def _bridge_measurement(d: Mapping[str, Any]) -> str:
    """Measured (on the bridge, ``[bridge_measurement]``) and identified f1 side by side."""
    bm = d.get("bridge_measurement")
    if not isinstance(bm, Mapping):
        return ""
    rows = [
        [
            "first bridge frequency (Hz)",
            (f"{fmt(bm.get('measured_f1_hz'))} ± {fmt(bm.get('measured_std_hz'))}", "num"),
            (fmt(bm.get("identified_f1_hz")), "num"),
            (interval(bm.get("identified_ci95_hz")), "num"),
            (fmt(bm.get("difference_sigma")), "num"),
        ]
    ]
    return table(
        ["", "Measured on the bridge", "Identified", "Identified 95 %", "Difference / std"], rows
    ) + note(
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


def _true_derived(name: str, truth: Mapping[str, Any] | None) -> float:
    """The true value of a derived quantity (result.json ``uncertainty.derived``) from truth.json."""
    if truth is None:
        return math.nan
    freqs = truth.get("bridge_frequencies_hz")
    f1 = (
        float(freqs[0])
        if isinstance(freqs, list) and freqs and isinstance(freqs[0], int | float)
        else math.nan
    )
    if name == "f1_hz":
        return f1
    if name == "zeta1":  # Rayleigh damping C = alpha M + beta K at the first mode
        alpha, beta = _true_value("alpha", truth), _true_value("beta", truth)
        w = 2 * math.pi * f1
        return alpha / (2 * w) + beta * w / 2 if w > 0 else math.nan
    num, _, den = name.partition("/")
    if den:
        a, b = _true_value(num, truth), _true_value(den, truth)
        return a / b if math.isfinite(a) and math.isfinite(b) and b != 0 else math.nan
    return math.nan


def _derived(d: Mapping[str, Any], truth: Mapping[str, Any] | None = None) -> str:
    """Derived quantities with intervals (result.json ``uncertainty.derived``), against the truth."""
    derived = (d.get("uncertainty") or {}).get("derived") or {}
    if not derived:
        return ""
    rows, classes = [], []
    for name, entry in derived.items():
        if not isinstance(entry, Mapping):
            continue
        label, unit = _DERIVED_LABELS.get(name, (name, ""))
        rel = entry.get("rel_std")
        row: list[Any] = [
            escape(name) + f'<span class="meaning">{escape(label)}</span>', (escape(unit), "unit"),
            (fmt(entry.get("value")), "num"),
            ((f"{100 * rel:.2g} %" if rel is not None else "–"), "num"),
            (interval(entry.get("ci95")), "num"), prior_share_cell(entry),
        ]  # fmt: skip
        if truth is not None:
            tv = _true_derived(name, truth)
            row += [(fmt(tv), "num"), _covered_cell(_covers(entry.get("ci95"), tv))]
        rows.append(row)
        classes.append("prior" if entry.get("determined") is False else "")
    header = ["Quantity", "Unit", "Identified", "Rel. std", "95 % interval", "Prior share"]
    if truth is not None:
        header += ["True", "Covered"]
    return "".join([
        "<h3>Derived quantities</h3>",
        table(header, rows, row_classes=classes),
        note("Combinations that a crossing can determine better than the individual parameters "
             "(docs/method.md); grey rows are not determined by the data (their prior share "
             f"exceeds {DETERMINED_SHARE:g}: the data did not halve the prior's sd)."),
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

    inp = load_inputs(result_dir, run_csv, truth_json, profiler)
    body = {
        "summary": _summary(inp),
        "vehicle": _vehicle(inp),
        "bridge": _bridge(inp),
        "road": road_section(inp),
        "psd": psd_section(inp),
        "iri": iri_section(inp),
        "parameters": _parameters(inp),
        "frequencies": _frequencies(inp),
    }
    toc = "".join(f'<li><a href="#{a}">{escape(h)}</a></li>' for a, h in SECTIONS)
    name = inp.result_dir.resolve().name or str(inp.result_dir)
    kind = "simulated run (truth available)" if inp.truth is not None else "no truth available"
    if isinstance(inp.doc.get("run"), list):
        kind = f"joint estimate of {len(inp.doc['run'])} runs · " + kind
    sections = "\n".join(_section(a, body[a]) for a, _ in SECTIONS)
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<meta name="generator" content="vbisi {escape(__version__)}">'
        f"<title>vbisi identification report: {escape(name)}</title>"
        f"<style>{CSS}</style></head>\n<body><main>"
        f"<h1>VBISI identification report</h1>"
        f'<p class="sub">{escape(name)} · {escape(kind)} · generated by vbisi {escape(__version__)}</p>'
        f"<nav><strong>Contents</strong><ol>{toc}</ol></nav>\n"
        f"{sections}\n"
        "<footer>Vehicle–bridge interaction system identification (VBISI): vehicle, bridge and "
        "road identified from the vehicle's accelerations alone. SI units throughout; "
        "displacements positive up; x along the path with the bridge entrance at 0. "
        f"Method: {CITATION} (model and corrections: docs/method.md of vbisi).</footer>"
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
    from vbisi.io.files import atomic_write_text, refuse_overwriting_inputs

    result_dir = Path(result_dir)
    if not result_dir.is_dir():  # before --out, which defaults to a file inside it
        raise InputError("not a folder (expected the output of `vbisi identify`)", source=str(result_dir))
    out = Path(out_html)
    if out.is_dir():
        raise InputError("is a folder (expected an .html file)", source=str(out), field="--out")
    if not out.parent.is_dir():
        raise InputError("the folder does not exist", source=str(out.parent), field="--out")
    refuse_overwriting_inputs([out], _report_inputs(result_dir, kw))
    if is_batch_dir(result_dir):
        text = build_batch_report(result_dir, profiler=kw.get("profiler"))
    else:
        text = build_report(result_dir, **kw)
    atomic_write_text(out, text)
    return out


def _report_inputs(result_dir: Path, kw: dict[str, Any]) -> list[tuple[Path | None, str]]:
    """The files a report may read: every file of the result folder but a page (``.html``),
    the files named by ``--run``, ``--truth``, ``--profiler``, and the run that ``result.json``
    names with the ``truth.json`` beside it (an output must replace none of them)."""
    from vbisi.io.files import read_json

    inputs: list[tuple[Path | None, str]] = [
        (f, "a file of RESULT_DIR")
        for f in result_dir.iterdir()
        if f.is_file() and f.suffix.lower() != ".html"
    ]
    inputs += [(kw.get(k), f"--{k.split('_')[0]}") for k in ("run_csv", "truth_json", "profiler")]
    try:
        named = read_json(result_dir / "result.json").get("run")
    except InputError:
        named = None
    for run in named if isinstance(named, list) else [named]:
        if isinstance(run, str) and run:
            for cand in (Path(run), result_dir / run):
                if cand.is_file():
                    inputs += [(cand, "the run in result.json"), (cand.parent / "truth.json", "truth.json")]
    return [(p, what) for p, what in inputs if p is None or Path(p).exists()]
