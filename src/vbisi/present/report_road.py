"""The road sections of the identification report (:mod:`vbisi.present.report`).

The road estimated under both axles against the run's true road (when the run has one), its
PSD against the ISO 8608 classes (:func:`vbisi.model.road.iso8608_class`) and its IRI
(:func:`vbisi.model.road.iri`), each as HTML from a :class:`~vbisi.present.inputs.ReportInputs`;
and a campaign's shared road (``shared_road.csv`` of a joint fit with ``[joint] road =
"shared"``) with its 95 % band, ISO 8608 class and IRI per 100 m with the uncertainty its
standard error implies, against a profiler (:func:`shared_road_html`, used by the batch page
and by the joint estimate's own report).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.errors import InputError
from vbisi.inverse.signals import detrend_basis, trend_basis
from vbisi.model.road import (
    ISO8608_FIT_BAND,
    ISO8608_GD0,
    iri,
    iso8608_class,
    profile_psd,
    remove_trend,
)
from vbisi.present.html import escape, figure, note, table
from vbisi.present.inputs import ReportInputs

__all__ = [
    "COARSE_STEP_M",
    "ERROR_SLOPE",
    "IRI_SEGMENT_M",
    "ROAD_DRAWS",
    "SHARED_IRI_SEGMENT_M",
    "SharedRoad",
    "iri_section",
    "iso8608_bounds",
    "psd_nperseg",
    "psd_section",
    "read_shared_road",
    "road_errors",
    "road_section",
    "shared_road_html",
    "true_front_road",
]

#: IRI segment length (m). A crossing gives some 35 m of road, so a 100 m IRI segment is out
#: of reach; 10 m segments from the bridge entrance split a 30 m span into thirds.
IRI_SEGMENT_M = 10.0

#: IRI segment length of a campaign's shared road (m): the usual 100 m where the road is that
#: long, else :data:`IRI_SEGMENT_M` (and the page says so).
SHARED_IRI_SEGMENT_M = 100.0

#: Pairs of error draws (``r + e``, ``r - e``) behind the shared road's class and IRI intervals.
ROAD_DRAWS = 40

#: Exponent of the shared road's errors' PSD, ``n^-ERROR_SLOPE`` (:func:`road_errors`). Chosen on
#: the campaign of tests/data/joint_shared_road (three crossings over a measured profile): white
#: errors (0) of the standard error's size would raise the road's Gd(n0) some 20-fold, where the
#: estimate's Gd(n0) is within 6 % of the profiler's; errors integrated twice from white noise (4)
#: gave IRI intervals that held the profiler's IRI in 4 of 10 segments of 10 m; 2 held it in 9.
ERROR_SLOPE = 2.0

#: Grid (m) the shared road's class and IRI are computed on: the fit band ends at 2.83
#: cycles/m and the IRI's slope base is 250 mm, so 5 cm loses nothing either uses.
COARSE_STEP_M = 0.05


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
    out = figure(fig, "road under both axles", escape(caption))
    shared = inp.result_dir / "shared_road.csv"
    if shared.is_file():  # a joint fit's road under every crossing ([joint] road = "shared")
        lowpass = inp.config("method", "lowpass_per_m")
        out += "<h3>Shared road of the crossings</h3>" + shared_road_html(
            read_shared_road(shared),
            profiler=inp.profiler,
            bridge_length=inp.bridge_length(),
            lowpass_per_m=float(lowpass) if isinstance(lowpass, int | float) and lowpass > 0 else None,
            detrend_degree=deg,
        )
    return out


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


# --------------------------------------------------------------------------------------------
# a campaign's shared road (joint fit, [joint] road = "shared")
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SharedRoad:
    """A campaign's shared road as written to ``shared_road.csv`` by a joint fit.

    Attributes
    ----------
    x : ndarray, shape (m,)
        Positions (m), uniform and increasing, bridge entrance at 0 (the first run's positions
        corrected by its offset).
    r : ndarray, shape (m,)
        The road's elevation (m), its trend removed.
    std : ndarray, shape (m,)
        Its standard error (m), non-negative.
    """

    x: np.ndarray
    r: np.ndarray
    std: np.ndarray

    @property
    def step(self) -> float:
        """Grid spacing (m)."""
        return float(self.x[1] - self.x[0])

    @property
    def length(self) -> float:
        """Length covered (m)."""
        return float(self.x[-1] - self.x[0])


def read_shared_road(path: Path) -> SharedRoad:
    """Read ``shared_road.csv`` (columns ``x``, ``r``, ``std``, m) into a :class:`SharedRoad`.

    Raises
    ------
    InputError
        Naming the file: missing columns, fewer than two rows, values that are not finite, a
        grid that is not uniform and increasing, a negative standard error.
    """
    from vbisi.io.files import read_csv_columns

    cols = read_csv_columns(path, ("x", "r", "std"))
    x, r, std = (np.asarray(cols[k], dtype=float) for k in ("x", "r", "std"))
    src = str(path)
    if x.size < 2:
        raise InputError("needs at least two rows", source=src)
    for name, v in (("x", x), ("r", r), ("std", std)):
        if not np.all(np.isfinite(v)):
            raise InputError("has a value that is not a finite number", source=src, field=name)
    dx = np.diff(x)
    if np.any(dx <= 0) or np.ptp(dx) > 1e-6 * dx.mean():
        raise InputError("positions must be uniform and increasing", source=src, field="x")
    if np.any(std < 0):
        raise InputError("a standard error is negative", source=src, field="std")
    return SharedRoad(x, r, std)


def iso8608_bounds(letter: str) -> tuple[float, float]:
    """The range of ``Gd(n0)`` (m³) of an ISO 8608 class: its mean / 2 .. its mean × 2 (A from 0)."""
    mean = ISO8608_GD0[letter]
    return (0.0 if letter == "A" else mean / 2.0), (math.inf if letter == "H" else 2.0 * mean)


def road_errors(
    road: SharedRoad, cutoff_per_m: float, n: int, rng: np.random.Generator, *, slope: float = ERROR_SLOPE
) -> np.ndarray:
    """Errors of the shared road drawn within its standard error: ``std · e``.

    ``e`` is Gaussian with zero mean and unit variance at every point, its PSD falling as
    ``n^-slope`` from the road's longest wave (its length) to ``cutoff_per_m`` and nothing above
    (Fourier-domain shaping, circular): the estimate has no content beyond the identification's
    low-pass, so neither have its errors. ``shared_road.csv`` gives the errors' size at each
    point, not their correlation: :data:`ERROR_SLOPE` says how that was chosen.

    Parameters
    ----------
    road : SharedRoad
    cutoff_per_m : float
        Highest spatial frequency of the errors (cycles/m); at or above Nyquist, none is cut.
    n : int
        Number of draws.
    rng : numpy.random.Generator
    slope : float, default :data:`ERROR_SLOPE`
        Exponent of the errors' PSD, ``n^-slope`` (0: white).

    Returns
    -------
    ndarray, shape (n, m)
        The errors (m) on ``road.x``.
    """
    m = road.x.size
    freq = np.fft.rfftfreq(m, road.step)
    gain = np.zeros(freq.size)
    keep = (freq > 0) & (freq <= cutoff_per_m)
    gain[keep] = freq[keep] ** (-0.5 * slope)  # amplitude: the square root of the PSD's shape
    spec = np.fft.rfft(rng.standard_normal((n, m)), axis=1) * gain
    e = np.fft.irfft(spec, n=m, axis=1)
    # the variance a point keeps of unit white noise: that of the circular filter's impulse response
    var = float(np.sum(np.fft.irfft(gain, n=m) ** 2))
    return road.std * (e / math.sqrt(var) if var > 0 else np.zeros_like(e))


def _coarse(road: SharedRoad) -> SharedRoad:
    """The road on a grid of about :data:`COARSE_STEP_M` (every k-th point)."""
    k = max(1, round(COARSE_STEP_M / road.step))
    return SharedRoad(road.x[::k], road.r[::k], road.std[::k])


def _profiler_on(road: SharedRoad, profiler, degree: int) -> np.ndarray | None:
    """The profiler's road on the shared road's grid, trend of ``degree`` removed alike; None
    where the profiler does not cover the whole stretch."""
    xp, ep = np.asarray(profiler.x, dtype=float), np.asarray(profiler.elevation, dtype=float)
    if xp[0] > road.x[0] + 1e-9 or xp[-1] < road.x[-1] - 1e-9:
        return None
    e = np.interp(road.x, xp, ep)
    return remove_trend(e, detrend_basis(road.x.size, degree))


def _antithetic(f, r: np.ndarray, errors: np.ndarray, *, log: bool = False):
    """``f(r)``, the 95 % range of its first-order spread within the errors and the mean growth.

    Each error ``e`` gives ``f(r + e)`` and ``f(r - e)``: half their difference is ``f``'s
    linear response to ``e``, Gaussian as ``e`` is, so the range is ``f(r) ± 1.96`` times its
    sd over the draws; their mean less ``f(r)`` is the growth of ``f`` with added roughness (a
    road with its errors added is rougher than the road). ``log``: the same in ``log f`` (a PSD
    level), the growth then a factor.
    """
    g = (lambda v: np.log(f(v))) if log else f
    base = np.asarray(g(r), dtype=float)
    plus = np.array([g(r + e) for e in errors], dtype=float)
    minus = np.array([g(r - e) for e in errors], dtype=float)
    sd = np.std(0.5 * (plus - minus), axis=0, ddof=1)
    lo, hi = base - 1.96 * sd, base + 1.96 * sd
    growth = 0.5 * (plus + minus).mean(axis=0) - base
    if log:
        return np.exp(base), np.exp(lo), np.exp(hi), np.exp(growth)
    return base, lo, hi, growth


def _class_text(letter: str, gd0: float) -> str:
    lo, hi = iso8608_bounds(letter)
    top = "∞" if math.isinf(hi) else f"{hi:.3g}"
    return (
        f"<strong>{letter}</strong> (G<sub>d</sub>(n<sub>0</sub>) = {gd0:.3g} m³; class {letter} "
        f"spans {lo:.3g}–{top} m³)"
    )


def _classes_between(lo: float, hi: float) -> str:
    """The ISO 8608 classes a range of ``Gd(n0)`` touches, e.g. "B" or "B–C"."""
    letters = [c for c in ISO8608_GD0 if iso8608_bounds(c)[1] > lo and iso8608_bounds(c)[0] <= hi]
    return letters[0] if len(letters) == 1 else f"{letters[0]}–{letters[-1]}"


def _segment_start(x0: float) -> float:
    """The first IRI segment's start: the road's start rounded up to a multiple of 10 m from the
    bridge entrance, so that campaigns over one bridge share their segments."""
    return IRI_SEGMENT_M * math.ceil(x0 / IRI_SEGMENT_M - 1e-9)


def shared_road_html(
    road: SharedRoad,
    *,
    profiler=None,
    bridge_length: float | None = None,
    lowpass_per_m: float | None = None,
    detrend_degree: int = 1,
    n_draws: int = ROAD_DRAWS,
    seed: int = 0,
) -> str:
    """A campaign's shared road as HTML: figure with its 95 % band, PSD and ISO 8608 class,
    IRI per segment, each with the uncertainty the standard error implies, against a profiler.

    Parameters
    ----------
    road : SharedRoad
        ``shared_road.csv`` of the joint fit (:func:`read_shared_road`).
    profiler : RoadProfile, optional
        A measured profile (``x``, ``elevation``, m) on the runs' positions' axis (bridge
        entrance at 0): drawn with its trend removed as the estimate's, its class and IRI beside
        the estimate's over the same stretch, its PSD over its whole length.
    bridge_length : float, optional
        Span (m), shaded.
    lowpass_per_m : float, optional
        The identification's residual low-pass (cycles/m): the top of the class's fit band and
        of the errors' band (:func:`road_errors`); default the ISO 8608 fit band's top.
    detrend_degree : int, default 1
        The trend degree removed from the estimate (and so from the profiler).
    n_draws : int, default :data:`ROAD_DRAWS`
        Error draws, each used as ``r + e`` and ``r - e`` (:func:`road_errors`).
    seed : int, default 0
        Seed of the draws (the page is the same every time).

    Returns
    -------
    str
        HTML: two figures, notes and a table.

    Notes
    -----
    The class and the IRI are computed on a grid of :data:`COARSE_STEP_M`. Their interval is
    ``f(r) ± 1.96 sd`` of ``(f(r + e) - f(r - e)) / 2`` over the draws ``e``: the first-order
    response to the road's error (the class's ``Gd(n0)`` in logarithm). The second-order part,
    ``(f(r + e) + f(r - e)) / 2 - f(r)``, is how much rougher a road looks with its errors
    added; the estimate is the true road plus such errors, so the true road's level is lower
    by about that much, which the page states beside the interval.
    """
    from vbisi.present.plots import figure_road_psd, figure_shared_road

    hi = ISO8608_FIT_BAND[1] if lowpass_per_m is None else min(ISO8608_FIT_BAND[1], float(lowpass_per_m))
    cutoff = hi if lowpass_per_m is None else float(lowpass_per_m)
    band = (ISO8608_FIT_BAND[0], hi)
    trend = "mean" if detrend_degree == 0 else f"trend of degree {detrend_degree}"
    coarse = _coarse(road)
    errors = road_errors(coarse, cutoff, n_draws, np.random.default_rng(seed))
    prof = _profiler_on(coarse, profiler, detrend_degree) if profiler is not None else None

    parts = []
    k = max(1, road.x.size // 4000)  # the figure needs no more than some 4000 points
    kw: dict[str, Any] = {"bridge_length": bridge_length}
    if prof is not None:
        kw.update(x_measured=coarse.x, measured=prof)
    rms_se = float(np.sqrt(np.mean(road.std**2)))
    caption = (
        "The road under every crossing on one grid, each crossing read at its registered "
        "along-track offset (joint/shared_road.csv), with its 95 % band (± 1.96 standard "
        f"errors; RMS standard error {1e3 * rms_se:.2g} mm). Integration constants are unknown, "
        f"so the road has its {trend} removed."
    )
    if prof is not None:
        caption += f" Dashed: the profiler's road over the same stretch, its {trend} removed alike."
    elif profiler is not None:
        caption += " The profiler's file does not cover the whole stretch: it is left out here."
    fig = figure_shared_road(road.x[::k], road.r[::k], road.std[::k], **kw)
    parts.append(figure(fig, "shared road", escape(caption)))

    seg = psd_nperseg(coarse.x.size)
    measured = (np.asarray(profiler.x), np.asarray(profiler.elevation)) if profiler is not None else None
    fig = figure_road_psd(coarse.x, coarse.r, measured=measured, nperseg=seg, label="shared road, estimated")
    parts.append(
        figure(
            fig,
            "shared road PSD",
            "One-sided displacement PSD of the shared road (Welch, Hann window, 50 % overlap, "
            f"segments of {seg * coarse.step:.1f} m of the {road.length:.1f} m road) against the "
            "ISO 8608 class means G<sub>d</sub>(n<sub>0</sub>) (n/n<sub>0</sub>)<sup>−2</sup>, "
            "n<sub>0</sub> = 0.1 cycle/m"
            + ("; green: the profiler's whole profile." if measured is not None else "."),
        )
    )

    def gd0(v: np.ndarray) -> float:
        fit = iso8608_class(*profile_psd(coarse.x, v, nperseg=seg), band)
        return math.nan if fit is None else fit[1]

    fit = iso8608_class(*profile_psd(coarse.x, coarse.r, nperseg=seg), band)
    if fit is None:
        parts.append(note(f"No ISO 8608 class: the PSD has fewer than two values in {band[0]:g}–"
                          f"{band[1]:.3g} cycles/m."))  # fmt: skip
    else:
        _, lo, top, growth = _antithetic(gd0, coarse.r, errors, log=True)
        text = (
            f"ISO 8608 class of the shared road: {_class_text(*fit)}, fitted with waviness 2 over "
            f"{band[0]:g}–{band[1]:.3g} cycles/m. Within its standard error: G<sub>d</sub>(n<sub>0</sub>) "
            f"{lo:.3g}–{top:.3g} m³ (95 %), class {_classes_between(lo, top)}; the errors themselves "
            f"raise G<sub>d</sub>(n<sub>0</sub>) by a factor of about {growth:.3g}."
        )
        if prof is not None:
            fit_p = iso8608_class(*profile_psd(coarse.x, prof, nperseg=seg), band)
            if fit_p is not None:
                text += f" The profiler over the same stretch: class {_class_text(*fit_p)}."
        if profiler is not None:
            xp, ep = np.asarray(profiler.x, float), np.asarray(profiler.elevation, float)
            fit_w = iso8608_class(*profile_psd(xp, ep, nperseg=psd_nperseg(xp.size)), band)
            if fit_w is not None:
                text += f" The profiler's whole {xp[-1] - xp[0]:.0f} m: class {_class_text(*fit_w)}."
        parts.append(note(text))
    parts.append(_shared_iri(coarse, errors, prof))
    return "".join(parts)


def _shared_iri(road: SharedRoad, errors: np.ndarray, prof: np.ndarray | None) -> str:
    """The shared road's IRI per segment and over the whole road, with its interval."""
    init = 11.0
    if road.length < init:
        return note(f"IRI not computed: the shared road covers {road.length:.1f} m, less than the 11 m "
                    "the ASTM E1926 quarter car needs for its initialisation.")  # fmt: skip
    start = _segment_start(float(road.x[0]))
    seg_m = SHARED_IRI_SEGMENT_M if road.x[-1] - start >= SHARED_IRI_SEGMENT_M - 1e-9 else IRI_SEGMENT_M
    if road.x[-1] - start < max(seg_m, init):
        start = float(road.x[0])
    header = ["Stretch x (m)", "IRI estimated (m/km)", "95 % within the standard error"]
    header.append("growth with the errors")
    if prof is not None:
        header.append("IRI profiler, same stretch (m/km)")
    rows: list[list[Any]] = []
    for length, s0 in ((seg_m, start), (None, float(road.x[0]))):
        est = iri(road.x, road.r, length, start=s0)
        _, lo, hi, growth = _antithetic(
            lambda v, n=length, a=s0: iri(road.x, v, n, start=a).iri, road.r, errors
        )
        pro = iri(road.x, prof, length, start=s0) if prof is not None else None
        for k in range(est.iri.size):
            label = f"{est.start[k]:.1f} – {est.end[k]:.1f}" + (" (whole road)" if length is None else "")
            row = [(label, "num"), (f"{est.iri[k]:.2f}", "num"), (f"{lo[k]:.2f} … {hi[k]:.2f}", "num"),
                   (f"+{growth[k]:.2f}", "num")]  # fmt: skip
            if pro is not None:
                row.append((f"{pro.iri[k]:.2f}", "num"))
            rows.append(row)
    why = (
        f"per {seg_m:g} m from x = {start:.1f} m (segments start on multiples of 10 m from the "
        "bridge entrance, so that campaigns over one bridge share them)"
        if seg_m == SHARED_IRI_SEGMENT_M
        else (
            f"per {seg_m:g} m: the shared road ({road.x[0]:.1f} to {road.x[-1]:.1f} m) holds no "
            f"{SHARED_IRI_SEGMENT_M:g} m segment starting on a multiple of 10 m from the bridge entrance"
        )
    )
    return table(header, rows) + note(
        "International Roughness Index (ASTM E1926 Golden Car at 80 km/h, Sayers' algorithm) of "
        f"the shared road {why}; an incomplete last segment is dropped; and over the whole road. "
        "The interval is the IRI ± 1.96 sd of its first-order response to the road's error, "
        f"drawn within its standard error ({errors.shape[0]} pairs r ± e); growth: how much the "
        "errors themselves add to the IRI on average (the road's own IRI is lower than the "
        "estimate's by about as much)."
    )
