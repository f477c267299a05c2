"""The road sections of the identification report (:mod:`vbisi.present.report`).

The road estimated under both axles against the run's true road (when the run has one), its
PSD against the ISO 8608 classes (:func:`vbisi.model.road.iso8608_class`) and its IRI
(:func:`vbisi.model.road.iri`), each as HTML from a :class:`~vbisi.present.inputs.ReportInputs`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from vbisi.inverse.signals import detrend_basis, trend_basis
from vbisi.model.road import ISO8608_FIT_BAND, iri, iso8608_class, profile_psd, remove_trend
from vbisi.present.html import escape, figure, note, table
from vbisi.present.inputs import ReportInputs

__all__ = ["IRI_SEGMENT_M", "iri_section", "psd_nperseg", "psd_section", "road_section", "true_front_road"]

#: IRI segment length (m). A crossing gives some 35 m of road, so a 100 m IRI segment is out
#: of reach; 10 m segments from the bridge entrance split a 30 m span into thirds.
IRI_SEGMENT_M = 10.0


def true_front_road(inp: ReportInputs) -> tuple[np.ndarray, np.ndarray] | None:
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
    deg = min(inp.detrend_degree(), xs.size - 1)
    if deg == 0 or "t" not in run:
        return xs, remove_trend(rt, detrend_basis(xs.size, deg))  # the estimate's grid is uniform
    # The estimate loses polynomials in x and in the axle's own time t1(x) (they differ at
    # variable speed, Objective.road_trend_basis): remove the same span from the truth.
    t = run["t"]
    tau = (t - 0.5 * (t[0] + t[-1])) / (0.5 * (t[-1] - t[0]))
    tau_x = np.interp(xs, x1[order], tau[order])
    Q = trend_basis(xs.size, deg, np.column_stack([tau_x**k for k in range(1, deg + 1)]))
    return xs, remove_trend(rt, Q)


def road_section(inp: ReportInputs) -> str:
    """The report's road section: both estimated roads, and the true one when the run has it."""
    from vbisi.present.plots import figure_roads

    r = inp.road
    truth = true_front_road(inp)
    deg = inp.detrend_degree()
    trend = "mean" if deg == 0 else f"trend of degree {deg}"
    kw: dict[str, Any] = {"bridge_length": inp.bridge_length()}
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
    return figure(fig, "road under both axles", escape(caption))


def psd_nperseg(n: int) -> int:
    """Welch segment for a crossing's road: about a quarter of it (a power of two, >= 256)."""
    return max(min(n, 256), 1 << max(0, math.floor(math.log2(max(n / 4.0, 1.0)))))


def _band_edge(inp: ReportInputs) -> float | None:
    """The upper band edge of a generated (ISO 8608) road, from the truth's scenario."""
    road = ((inp.truth or {}).get("scenario") or {}).get("road") or {}
    if road.get("kind") != "iso8608":
        return None
    band = road.get("band") or (0.01, 4.0)
    try:
        return float(band[1])
    except (TypeError, ValueError, IndexError):
        return None


def psd_section(inp: ReportInputs) -> str:
    """The report's PSD section: the road's PSD against ISO 8608, with its class."""
    from vbisi.present.plots import figure_road_psd

    r = inp.road
    extra = {}
    truth = true_front_road(inp)
    if truth is not None:
        extra["true road (front axle)"] = truth
    measured = None
    if inp.profiler is not None:
        measured = (inp.profiler.x, inp.profiler.elevation)
    seg = psd_nperseg(r["x"].size)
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
    lowpass = inp.config("method", "lowpass_per_m")
    hi = ISO8608_FIT_BAND[1]
    if isinstance(lowpass, int | float):
        hi = min(hi, float(lowpass))
    if edge is not None:
        hi = min(hi, edge)
    lines = []
    n, g = profile_psd(r["x"], r["R1"], nperseg=seg)
    fit = iso8608_class(n, g, (ISO8608_FIT_BAND[0], hi))
    if fit is not None:
        lines.append(
            f"ISO 8608 class of the estimated road: <strong>{fit[0]}</strong> "
            f"(G<sub>d</sub>(n<sub>0</sub>) = {fit[1]:.3g} m³ fitted with waviness 2 over "
            f"{ISO8608_FIT_BAND[0]:g}–{hi:.3g} cycles/m)."
        )
        if truth is not None:
            nt, gt = profile_psd(*truth, nperseg=min(seg, truth[0].size))
            fit_t = iso8608_class(nt, gt, (ISO8608_FIT_BAND[0], hi))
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
    return figure(fig, "road PSD", caption) + "".join(note(x) for x in lines)


def _iri_rows(x, profiles: Mapping[str, np.ndarray], start: float, seg: float | None):

    results = {name: iri(x, e, seg, start=start) for name, e in profiles.items()}
    first = next(iter(results.values()))
    rows = []
    for k in range(first.iri.size):
        cells = [(f"{first.start[k]:.1f} – {first.end[k]:.1f}", "num")]
        cells += [(f"{res.iri[k]:.2f}", "num") for res in results.values()]
        rows.append(cells)
    return rows, first


def iri_section(inp: ReportInputs) -> str:
    """The report's IRI section: per segment of :data:`IRI_SEGMENT_M` and over the whole road."""
    r = inp.road
    x = r["x"]
    length = float(x[-1] - x[0])
    init = 11.0
    if length < init:
        return note(
            f"Not computed: the estimated road covers {length:.1f} m, less than the 11 m the "
            "ASTM E1926 quarter car needs for its initialisation."
        )
    profiles = {"estimated, front axle R1": r["R1"], "estimated, rear axle R2": r["R2"]}
    truth = true_front_road(inp)
    if truth is not None and truth[0].size == x.size:
        profiles["true road (front axle)"] = truth[1]
    header = ["Stretch x (m)"] + [f"IRI {escape(n)} (m/km)" for n in profiles]
    parts = []
    # 10 m segments from the bridge entrance when the road reaches 11 m beyond it, else from
    # the start of the estimate; an incomplete last segment is dropped.
    start = 0.0 if x[0] <= 0.0 and x[-1] - 0.0 >= init else float(x[0])
    if x[-1] - start >= max(init, IRI_SEGMENT_M):
        rows, _ = _iri_rows(x, profiles, start, IRI_SEGMENT_M)
        parts.append(f"<h3>Per {IRI_SEGMENT_M:g} m segment</h3>")
        parts.append(table(header, rows))
    rows, whole = _iri_rows(x, profiles, float(x[0]), None)
    parts.append("<h3>Whole estimated road</h3>")
    parts.append(table(header, rows))
    where = "the bridge entrance (x = 0)" if start == 0.0 else f"x = {start:.1f} m"
    parts.append(
        note(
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
