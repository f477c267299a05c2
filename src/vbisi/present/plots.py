"""Figures of simulations and identifications (an optional edge layer; the core never imports it).

Every function builds and returns a :class:`matplotlib.figure.Figure` attached to an Agg canvas.
Nothing here touches :mod:`matplotlib.pyplot` or the process-wide ``rcParams``: figures are
headless, independent of the user's backend and safe to build from several threads at once.
Styling is applied per figure (:func:`new_figure`, :func:`style_axes`).

Conventions: SI inputs (m, s, m/s^2); figures show road and deflections in mm, positions in m,
time in s, frequencies in Hz and wavenumbers in cycles/m. Arrays have time (or position) on
axis 0.

Save with :func:`save_figure` (atomic file write) or embed with :func:`figure_png_base64`.
"""

from __future__ import annotations

import base64
import io
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib import ticker
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from vbisi.errors import InputError
from vbisi.model.params import CHANNELS

__all__ = [
    "CHANNELS",
    "amplitude_spectrum",
    "figure_bridge",
    "figure_error_vs_noise",
    "figure_parameter_ratios",
    "figure_png_base64",
    "figure_road_psd",
    "figure_roads",
    "figure_shared_road",
    "figure_vehicle_acc",
    "new_figure",
    "parameter_label",
    "save_figure",
    "style_axes",
]

#: The measured vehicle channels, in the column order of ``acc`` arrays.

#: Colours (matplotlib's "tab10", colour-blind tolerant), fixed so every figure matches.
_C = {
    "front": "#1f77b4",
    "rear": "#d62728",
    "true": "#222222",
    "body": "#1f77b4",
    "axle": "#ff7f0e",
    "measured": "#2ca02c",
    "extra": ("#9467bd", "#8c564b", "#e377c2", "#17becf"),
    "cases": ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2"),
    "band": "#dddddd",
    "bridge": "#f2e6c9",
}
_FONT = 9.0
_SPECTRUM = "vbisi-spectrum"  # gid of spectrum lines (not marker lines) for the y-limits
_MARKERS = ("o", "s", "^", "D", "v", "P", "X")

#: Plain-text (Unicode) labels of the parameters. Figures use no mathtext: parsing it was about
#: a quarter of the report's drawing time, and DejaVu Sans (matplotlib's default font) has
#: every sub- and superscript used here.
_LABELS = {
    "d1": "d₁",
    "d2": "d₂",
    "ms": "mₛ",
    "cs1": "cₛ₁",
    "cs2": "cₛ₂",
    "ks1": "kₛ₁",
    "ks2": "kₛ₂",
    "mu1": "mᵤ₁",
    "mu2": "mᵤ₂",
    "ku1": "kᵤ₁",
    "ku2": "kᵤ₂",
    "cu1": "cᵤ₁",
    "cu2": "cᵤ₂",
    "rhoA": "ρA",
    "alpha": "α",
    "beta": "β",
}
_SUB = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")
_SUP = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def parameter_label(name: str) -> str:
    """Plain-text label of a parameter name (``"cs1"`` -> ``"cₛ₁"``, ``"EI_3"`` -> ``"EI₃"``).

    Parameters
    ----------
    name : str
        A name of :func:`vbisi.model.params.parameter_names` or a derived one (``ms``, ``d2``).

    Returns
    -------
    str
        The label, with Unicode subscripts (no mathtext); unknown names are returned unchanged.

    Examples
    --------
    >>> parameter_label("EI_4"), parameter_label("rhoA"), parameter_label("ku1")
    ('EI₄', 'ρA', 'kᵤ₁')
    """
    if name in _LABELS:
        return _LABELS[name]
    if name.startswith("EI_") and name[3:].isdigit():
        return "EI" + name[3:].translate(_SUB)
    return name


class _LogFormatter(ticker.LogFormatterSciNotation):
    """Matplotlib's log-axis labels (same choice of labelled ticks) as plain text: ``10⁻³``,
    ``2×10⁻¹`` instead of mathtext, which is parsed anew for every label string."""

    def __call__(self, x, pos=None):
        text = super().__call__(x, pos)
        if not text.startswith("$"):
            return text
        body = text.strip("$").replace(r"\mathdefault{", "", 1)
        body = body[:-1] if body.endswith("}") else body
        body = body.replace(r"\times", "×").replace(r"\cdot", "·").replace("-", "−")
        return re.sub(r"\^\{([^}]*)\}", lambda m: m.group(1).replace("−", "-").translate(_SUP), body)


def _log_axis(axis) -> None:
    """Plain-text labels and a 1-2-5 minor grid on a log axis (a minor tick per 2 and 5 of each
    decade instead of 2..9: each tick is several artists, and the 8-per-decade ticks of six-decade
    spectra were a third of the report's drawing time)."""
    axis.set_major_formatter(_LogFormatter())
    axis.set_minor_formatter(_LogFormatter(labelOnlyBase=False))
    axis.set_minor_locator(ticker.LogLocator(subs=(2.0, 5.0)))


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def new_figure(
    width: float,
    height: float,
    *,
    grid: tuple[int, int] = (1, 1),
    left: float = 0.8,
    right: float = 0.25,
    bottom: float = 0.55,
    top: float = 0.35,
    wgap: float = 0.85,
    hgap: float = 0.75,
) -> Figure:
    """A figure with fixed margins on its own Agg canvas (no pyplot, no global state).

    Margins and the gaps between a ``grid = (rows, cols)`` of axes are in inches (room for
    tick labels, axis labels and axes titles at this module's font sizes). Fixed margins
    instead of a layout engine: constrained layout measured every text twice per figure and
    took ~40 % of the report's drawing time.
    """
    fig = Figure(figsize=(width, height), dpi=100, facecolor="white")
    FigureCanvasAgg(fig)
    rows, cols = grid
    axes_w = (width - left - right - (cols - 1) * wgap) / cols
    axes_h = (height - bottom - top - (rows - 1) * hgap) / rows
    fig.subplots_adjust(
        left=left / width,
        right=1.0 - right / width,
        bottom=bottom / height,
        top=1.0 - top / height,
        wspace=wgap / axes_w,
        hspace=hgap / axes_h,
    )
    return fig


def style_axes(ax, *, grid: str = "both") -> None:
    """This module's axes style: font sizes, outward ticks, a light ``grid`` ("both", "x", "y")
    of major and minor lines below the data, no top or right spine."""
    ax.tick_params(labelsize=_FONT - 0.5, direction="out", length=3)
    ax.xaxis.label.set_size(_FONT)
    ax.yaxis.label.set_size(_FONT)
    ax.title.set_size(_FONT + 0.5)
    ax.grid(True, which="major", axis=grid, color="#cccccc", linewidth=0.6)
    ax.grid(True, which="minor", axis=grid, color="#eeeeee", linewidth=0.4)
    ax.set_axisbelow(True)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)


def _legend(ax, **kw) -> None:
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        kw.setdefault("loc", "best")
        ax.legend(fontsize=_FONT - 1, frameon=True, framealpha=0.9, edgecolor="#cccccc", **kw)


def _title(fig: Figure, title: str) -> None:
    if title:
        fig.suptitle(title, fontsize=_FONT + 2, fontweight="bold", y=1.0 - 0.06 / fig.get_figheight())
        h = fig.get_figheight()
        fig.subplots_adjust(top=fig.subplotpars.top - 0.3 / h)


def _vector(a, field: str, min_size: int = 2) -> np.ndarray:
    try:
        v = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise InputError("must be an array of numbers", field=field) from None
    if v.ndim != 1 or v.size < min_size:
        raise InputError(f"must be 1-D with at least {min_size} values, got shape {v.shape}", field=field)
    return v


def _same_length(a: np.ndarray, b: np.ndarray, fa: str, fb: str) -> None:
    if a.size != b.size:
        raise InputError(f"length {b.size} differs from the length of {fa} ({a.size})", field=fb)


def _sample_rate(t: np.ndarray, fs: float | None) -> float:
    if fs is not None:
        fs = float(fs)
        if not (math.isfinite(fs) and fs > 0):
            raise InputError(f"must be a finite positive number, got {fs!r}", field="fs")
        return fs
    dt = np.diff(t)
    if not np.all(dt > 0):
        raise InputError("time must increase strictly", field="t")
    return 1.0 / float(np.median(dt))


def amplitude_spectrum(signal, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of a signal (periodic Hann window, mean removed).

    Parameters
    ----------
    signal : array_like, shape (n,)
        Samples, any unit U, uniformly spaced in time.
    fs : float
        Sample rate (Hz).

    Returns
    -------
    f : ndarray, shape (n // 2 + 1,)
        Frequencies (Hz).
    amplitude : ndarray, shape (n // 2 + 1,)
        Amplitude (U): a sinusoid of amplitude A at a bin frequency shows a peak of A.

    Examples
    --------
    >>> t = np.arange(1000) / 100.0
    >>> f, a = amplitude_spectrum(2.0 * np.sin(2 * np.pi * 5.0 * t), 100.0)
    >>> round(float(f[np.argmax(a)]), 3), round(float(a.max()), 3)
    (5.0, 2.0)
    """
    x = np.asarray(signal, dtype=float)
    x = x - x.mean()
    w = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(x.size) / x.size)  # periodic Hann
    spec = np.abs(np.fft.rfft(x * w)) * (2.0 / w.sum())
    spec[0] *= 0.5
    if x.size % 2 == 0:
        spec[-1] *= 0.5
    return np.fft.rfftfreq(x.size, d=1.0 / fs), spec


def _positive_part(f: np.ndarray, a: np.ndarray, f_max: float | None):
    keep = f > 0
    if f_max is not None:
        keep &= f <= f_max
    return f[keep], a[keep]


def _spectrum_axes(ax, f_max: float | None, fs: float) -> None:
    top = fs / 2.0 if f_max is None else min(f_max, fs / 2.0)
    ax.set_xlim(0.0, top)
    ax.set_yscale("log")
    _log_axis(ax.yaxis)
    ax.set_xlabel("frequency (Hz)")


def _mark_frequencies(ax, frequencies_hz, f_top: float, label: str) -> None:
    if frequencies_hz is None:
        return
    first = True
    for fk in np.atleast_1d(np.asarray(frequencies_hz, dtype=float)):
        if math.isfinite(fk) and 0 < fk <= f_top:
            ax.axvline(
                fk,
                color="#555555",
                linestyle=":",
                linewidth=1.0,
                label=label if first else None,
            )
            first = False


# --------------------------------------------------------------------------------------------
# road
# --------------------------------------------------------------------------------------------
def figure_roads(
    x,
    R1,
    R2,
    *,
    x_true=None,
    R_true=None,
    title: str = "",
    bridge_length: float | None = None,
    true_label: str = "true road",
) -> Figure:
    """Road estimated under the front and rear axle against the true road (paper Figs. 3-4).

    Parameters
    ----------
    x : array_like, shape (m,)
        Positions (m), bridge entrance at 0.
    R1, R2 : array_like, shape (m,)
        Road elevation estimated from the front / rear axle (m, up positive).
    x_true, R_true : array_like, shape (k,), optional
        The true road (m, m), e.g. the run's ``r1`` against ``x1``; give both or neither.
    title : str, optional
        Figure title.
    bridge_length : float, optional
        Bridge span (m): the bridge ``[0, bridge_length]`` is shaded.
    true_label : str, default "true road"
        Legend entry of the true road.

    Returns
    -------
    Figure
        Top: the roads (mm) against x (m). Bottom: ``R1 - R2`` and, with a truth,
        ``R1 - true`` (mm, or µm when below 0.01 mm), the agreement the identification works
        on.

    Raises
    ------
    InputError
        For arrays of bad shape or unequal length, or only one of ``x_true``/``R_true``.
    """
    xv = _vector(x, "x")
    r1 = _vector(R1, "R1")
    r2 = _vector(R2, "R2")
    _same_length(xv, r1, "x", "R1")
    _same_length(xv, r2, "x", "R2")
    if (x_true is None) != (R_true is None):
        raise InputError("give both x_true and R_true, or neither", field="R_true")
    fig = new_figure(10.0, 5.6, grid=(2, 1), hgap=0.15)
    gs = fig.add_gridspec(2, 1, height_ratios=(3.0, 1.3))
    ax = fig.add_subplot(gs[0])
    axd = fig.add_subplot(gs[1], sharex=ax)
    for a in (ax, axd):
        if bridge_length is not None and float(bridge_length) > 0:
            a.axvspan(0.0, float(bridge_length), color=_C["bridge"], zorder=0, lw=0)
    if bridge_length is not None and float(bridge_length) > 0:
        ax.axvspan(0.0, 0.0, color=_C["bridge"], label=f"bridge (0–{float(bridge_length):g} m)")
    if x_true is not None:
        xt = _vector(x_true, "x_true")
        rt = _vector(R_true, "R_true")
        _same_length(xt, rt, "x_true", "R_true")
        ax.plot(xt, 1e3 * rt, color=_C["true"], lw=1.6, ls="--", label=true_label, zorder=3)
    ax.plot(xv, 1e3 * r1, color=_C["front"], lw=1.1, label="estimated, front axle R₁", zorder=4)
    ax.plot(xv, 1e3 * r2, color=_C["rear"], lw=1.0, alpha=0.8, label="estimated, rear axle R₂", zorder=4)
    ax.set_ylabel("road elevation (mm)")
    ax.set_title("Road under the front and rear axle", y=1.0)
    ax.tick_params(labelbottom=False)
    style_axes(ax)
    _legend(ax, ncols=2)

    diffs = [("R₁ − R₂", xv, r1 - r2, _C["rear"], "-")]
    if x_true is not None:
        order = np.argsort(xt)
        on = (xv >= xt[order][0]) & (xv <= xt[order][-1])
        if on.any():
            d = r1[on] - np.interp(xv[on], xt[order], rt[order])
            diffs.append(("R₁ − true", xv[on], d, _C["true"], "--"))
    peak = max(float(np.max(np.abs(d))) for _, _, d, _, _ in diffs)
    scale, unit = (1e6, "µm") if peak < 1e-5 else (1e3, "mm")
    axd.axhline(0.0, color="#888888", lw=0.6)
    for name, xd, d, color, ls in diffs:
        axd.plot(xd, scale * d, color=color, lw=0.9, ls=ls, label=name)
    axd.set_xlabel("position x (m), bridge entrance at 0")
    axd.set_ylabel(f"difference ({unit})")
    style_axes(axd)
    _legend(axd, ncols=2, loc="upper right")
    ax.set_xlim(float(xv.min()), float(xv.max()))
    _title(fig, title)
    return fig


def figure_shared_road(
    x,
    r,
    std,
    *,
    x_measured=None,
    measured=None,
    bridge_length: float | None = None,
    measured_label: str = "profiler",
    title: str = "",
) -> Figure:
    """The road shared by a campaign's crossings with its 95 % band, against a profiler.

    Parameters
    ----------
    x : array_like, shape (m,)
        Positions (m), bridge entrance at 0.
    r : array_like, shape (m,)
        The shared road's elevation (m, up positive).
    std : array_like, shape (m,)
        Its standard error (m): the band is ``r ± 1.96 std``.
    x_measured, measured : array_like, shape (k,), optional
        A profiler's road on the same positions' axis (m, m), its trend removed as the
        estimate's; give both or neither.
    bridge_length : float, optional
        Bridge span (m): the bridge ``[0, bridge_length]`` is shaded.
    measured_label : str, default "profiler"
        Legend entry of the profiler's road.
    title : str, optional
        Figure title.

    Returns
    -------
    Figure
        Top: the road and its band (mm) against x (m), the profiler dashed. Bottom: the
        profiler's road less the estimate with the band about zero (mm), or the band's
        half-width alone without a profiler.

    Raises
    ------
    InputError
        For arrays of bad shape or unequal length, a negative ``std``, or only one of
        ``x_measured``/``measured``.
    """
    xv = _vector(x, "x")
    rv = _vector(r, "r")
    sv = _vector(std, "std")
    _same_length(xv, rv, "x", "r")
    _same_length(xv, sv, "x", "std")
    if np.any(sv < 0):
        raise InputError("a standard error must not be negative", field="std")
    if (x_measured is None) != (measured is None):
        raise InputError("give both x_measured and measured, or neither", field="measured")
    half = 1.96 * sv
    fig = new_figure(10.0, 5.6, grid=(2, 1), hgap=0.15)
    gs = fig.add_gridspec(2, 1, height_ratios=(3.0, 1.3))
    ax = fig.add_subplot(gs[0])
    axd = fig.add_subplot(gs[1], sharex=ax)
    if bridge_length is not None and float(bridge_length) > 0:
        for a in (ax, axd):
            a.axvspan(0.0, float(bridge_length), color=_C["bridge"], zorder=0, lw=0)
        ax.axvspan(0.0, 0.0, color=_C["bridge"], label=f"bridge (0–{float(bridge_length):g} m)")
    ax.fill_between(xv, 1e3 * (rv - half), 1e3 * (rv + half), color=_C["front"], alpha=0.25, lw=0,
                    label="95 % band (± 1.96 standard errors)", zorder=2)  # fmt: skip
    ax.plot(xv, 1e3 * rv, color=_C["front"], lw=1.1, label="shared road, estimated", zorder=4)
    scale, unit = (1e6, "µm") if float(np.max(np.abs(half), initial=0.0)) < 1e-5 else (1e3, "mm")
    axd.axhline(0.0, color="#888888", lw=0.6)
    axd.fill_between(xv, -scale * half, scale * half, color=_C["front"], alpha=0.25, lw=0,
                     label="95 % band about the estimate")  # fmt: skip
    if x_measured is not None:
        xm = _vector(x_measured, "x_measured")
        em = _vector(measured, "measured")
        _same_length(xm, em, "x_measured", "measured")
        ax.plot(xm, 1e3 * em, color=_C["measured"], lw=1.2, ls="--", label=measured_label, zorder=3)
        order = np.argsort(xm)
        on = (xv >= xm[order][0]) & (xv <= xm[order][-1])
        if on.any():
            d = np.interp(xv[on], xm[order], em[order]) - rv[on]
            axd.plot(xv[on], scale * d, color=_C["measured"], lw=0.9, ls="--",
                     label=f"{measured_label} − estimate")  # fmt: skip
    ax.set_ylabel("road elevation (mm)")
    ax.set_title("Road shared by the crossings", y=1.0)
    ax.tick_params(labelbottom=False)
    style_axes(ax)
    _legend(ax, ncols=2)
    axd.set_xlabel("position x (m), bridge entrance at 0")
    axd.set_ylabel(f"difference ({unit})")
    style_axes(axd)
    _legend(axd, ncols=2, loc="upper right")
    ax.set_xlim(float(xv.min()), float(xv.max()))
    _title(fig, title)
    return fig


def figure_road_psd(
    x,
    R,
    *,
    measured=None,
    iso_classes: str = "ABCDE",
    title: str = "",
    label: str = "estimated (front axle)",
    extra: Mapping[str, tuple] | None = None,
    nperseg: int | None = None,
    n_max: float | None = 10.0,
    band_edge: float | None = None,
) -> Figure:
    """One-sided road PSD against the ISO 8608 class lines (paper Fig. 10).

    Parameters
    ----------
    x : array_like, shape (m,)
        Positions (m), strictly increasing.
    R : array_like, shape (m,)
        Road elevation (m).
    measured : (array_like, array_like), optional
        ``(x, elevation)`` of a profiler measurement (m, m): its PSD is added.
    iso_classes : str, default "ABCDE"
        ISO 8608 classes whose reference lines ``Gd(n0) (n/n0)^-2`` are drawn (letters A-H;
        empty for none).
    title : str, optional
        Figure title.
    label : str, default "estimated (front axle)"
        Legend entry of ``R``.
    extra : mapping of str to (x, elevation), optional
        Further profiles (e.g. the true road) by legend entry.
    nperseg : int, optional
        Welch segment length in samples, for every profile (see
        :func:`vbisi.model.road.profile_psd`; default there).
    n_max : float or None, default 10.0
        Highest wavenumber shown (cycles/m); None for up to the Nyquist wavenumber.
    band_edge : float, optional
        Upper band edge of a generated road (cycles/m): marked with a vertical line (the
        profile has no content above it).

    Returns
    -------
    Figure
        Log-log ``Gd(n)`` (m^3) against ``n`` (cycles/m).

    Raises
    ------
    InputError
        For bad arrays, an unknown class or a bad ``nperseg``.
    """
    from vbisi.model.road import iso8608_psd, profile_psd

    series: list[tuple[str, np.ndarray, np.ndarray, str, float, str]] = []
    xv = _vector(x, "x")
    rv = _vector(R, "R")
    _same_length(xv, rv, "x", "R")

    def _psd(xa, ea):
        seg = None if nperseg is None else min(int(nperseg), np.asarray(xa).size)
        return profile_psd(xa, ea, nperseg=seg)

    n, g = _psd(xv, rv)
    series.append((label, n, g, _C["front"], 1.5, "-"))
    if measured is not None:
        try:
            mx, me = measured
        except (TypeError, ValueError):
            raise InputError("must be a pair (x, elevation)", field="measured") from None
        n_m, g_m = _psd(_vector(mx, "measured x"), _vector(me, "measured elevation"))
        series.append(("measured (profiler)", n_m, g_m, _C["measured"], 1.4, "-"))
    for i, (name, (ex, ee)) in enumerate((extra or {}).items()):
        n_e, g_e = _psd(_vector(ex, f"{name} x"), _vector(ee, f"{name} elevation"))
        color = _C["true"] if i == 0 else _C["extra"][(i - 1) % len(_C["extra"])]
        series.append((name, n_e, g_e, color, 2.2 if i == 0 else 1.3, "--"))

    fig = new_figure(8.0, 5.0)
    ax = fig.add_subplot()
    lo = min(float(s[1][1]) for s in series if s[1].size > 1)
    hi = max(float(s[1][-1]) for s in series)
    if n_max is not None:
        hi = min(hi, float(n_max))
    ng = np.geomspace(lo, hi, 64)
    y_all: list[np.ndarray] = []
    for name, nn, gg, color, lw, ls in series:
        keep = (nn > 0) & (nn <= hi) & (gg > 0)
        # the true road (first extra, dashed, thicker) on top of the estimate, so both show
        z = 3 if name == label else 5
        ax.loglog(nn[keep], gg[keep], color=color, lw=lw, ls=ls, label=name, zorder=z)
        y_all.append(gg[keep])
    classes = [c for c in iso_classes.upper() if not c.isspace()]
    for c in classes:
        gd = iso8608_psd(c, ng)
        ax.loglog(ng, gd, color="#888888", lw=0.8, ls="--", zorder=2)
        ax.annotate(
            c,
            xy=(ng[-1], gd[-1]),
            xytext=(3, 0),
            textcoords="offset points",
            va="center",
            fontsize=_FONT - 0.5,
            color="#555555",
        )
    if classes:
        ax.plot([], [], color="#888888", lw=0.8, ls="--", label="ISO 8608 class means")
    finite = np.concatenate(y_all) if y_all else np.array([1.0])
    finite = finite[finite > 0]
    if finite.size:
        # A band-limited profile falls off by decades past its band: keep the view near the
        # ISO lines (three decades under the lowest one) instead of following it down.
        floor = float(iso8608_psd(min(classes), hi)) * 1e-3 if classes else 0.0
        floor = max(floor, float(finite.max()) * 1e-9)
        ymin = max(float(finite.min()) / 2.0, floor)
        iso_top = float(iso8608_psd(max(classes), lo)) if classes else 0.0
        ax.set_ylim(ymin, max(float(finite.max()), iso_top) * 3.0)
    if band_edge is not None and lo < band_edge < hi * 1.15:
        ax.axvline(band_edge, color="#aa5500", lw=0.9, ls=":", zorder=2,
                   label=f"generator's band edge ({band_edge:g} cycles/m)")  # fmt: skip
    ax.set_xlim(lo, hi * 1.15)
    _log_axis(ax.xaxis)
    _log_axis(ax.yaxis)
    ax.set_xlabel("spatial frequency n (cycles/m)")
    ax.set_ylabel("displacement PSD Gd(n) (m³)")
    ax.set_title("Road PSD (Welch, one-sided) against ISO 8608", y=1.0)
    style_axes(ax)
    _legend(ax, loc="lower left")
    _title(fig, title)
    return fig


# --------------------------------------------------------------------------------------------
# vehicle and bridge
# --------------------------------------------------------------------------------------------
def figure_vehicle_acc(
    t,
    acc,
    *,
    fs: float | None = None,
    title: str = "",
    f_max: float | None = 30.0,
    frequencies_hz=None,
) -> Figure:
    """The four measured vehicle accelerations in time and frequency (paper Fig. 8).

    Parameters
    ----------
    t : array_like, shape (n_steps,)
        Time (s).
    acc : array_like, shape (n_steps, 4)
        Accelerations ``[acc_s1, acc_s2, acc_u1, acc_u2]`` (m/s^2): body front, body rear,
        axle front, axle rear.
    fs : float, optional
        Sample rate (Hz); default from the median step of ``t``.
    title : str, optional
        Figure title.
    f_max : float or None, default 30.0
        Highest frequency shown (Hz); None for up to Nyquist.
    frequencies_hz : array_like, optional
        Natural frequencies (Hz) to mark on the spectra (e.g. the identified vehicle's).

    Returns
    -------
    Figure
        Rows front / rear; columns time history and amplitude spectrum (Hann window, log
        scale); body and axle overlaid in each panel.

    Raises
    ------
    InputError
        For arrays of bad shape or a bad sample rate.
    """
    tv = _vector(t, "t")
    a = np.asarray(acc, dtype=float)
    if a.shape != (tv.size, 4):
        raise InputError(f"must have shape ({tv.size}, 4), got {a.shape}", field="acc")
    rate = _sample_rate(tv, fs)
    fig = new_figure(10.0, 6.0, grid=(2, 2))
    axes = fig.subplots(2, 2, gridspec_kw={"width_ratios": (1.35, 1.0)})
    top = rate / 2.0 if f_max is None else min(f_max, rate / 2.0)
    for row, (side, i_body, i_axle) in enumerate((("front", 0, 2), ("rear", 1, 3))):
        ax_t, ax_f = axes[row]
        for idx, part, color in ((i_axle, "axle", _C["axle"]), (i_body, "body", _C["body"])):
            name = CHANNELS[idx]
            ax_t.plot(tv, a[:, idx], color=color, lw=0.7, label=f"{part} ({name})")
            f, amp = _positive_part(*amplitude_spectrum(a[:, idx], rate), top)
            ax_f.plot(
                f, np.maximum(amp, 1e-300), color=color, lw=0.8, label=f"{part} ({name})", gid=_SPECTRUM
            )
        ax_t.set_ylabel("acceleration (m/s²)")
        ax_t.set_title(f"{side.capitalize()}: time history", y=1.0)
        ax_f.set_ylabel("amplitude (m/s²)")
        ax_f.set_title(f"{side.capitalize()}: amplitude spectrum", y=1.0)
        _spectrum_axes(ax_f, top, rate)
        _mark_frequencies(ax_f, frequencies_hz, top, "vehicle natural frequencies")
        _floor_log_axis(ax_f)
        ax_t.set_xlim(float(tv[0]), float(tv[-1]))
        for axx in (ax_t, ax_f):
            style_axes(axx)
        _legend(ax_t, loc="upper left", ncols=2)
        _legend(ax_f, loc="upper right")
    axes[1, 0].set_xlabel("time (s)")
    _title(fig, title)
    return fig


def _floor_log_axis(ax, decades: float = 6.0) -> None:
    """Limit a log y-axis to ``decades`` below its highest spectrum (hides leakage floors)."""
    ys = [np.asarray(ln.get_ydata(), dtype=float) for ln in ax.get_lines() if ln.get_gid() == _SPECTRUM]
    ys = [y[np.isfinite(y) & (y > 0)] for y in ys]
    ys = [y for y in ys if y.size]
    if not ys:
        return
    peak = max(float(y.max()) for y in ys)
    low = min(float(y.min()) for y in ys)
    ax.set_ylim(max(low, peak * 10.0**-decades) / 2.0, peak * 2.0)


def figure_bridge(
    t,
    y_mid,
    acc_mid,
    *,
    title: str = "",
    f_max: float | None = 40.0,
    frequencies_hz=None,
    y_true=None,
) -> Figure:
    """Estimated bridge vibration at mid-span and its spectrum (paper Fig. 9a).

    Parameters
    ----------
    t : array_like, shape (n_steps,)
        Time (s).
    y_mid : array_like, shape (n_steps,)
        Mid-span deflection (m, up positive).
    acc_mid : array_like, shape (n_steps,)
        Mid-span acceleration (m/s^2).
    title : str, optional
        Figure title.
    f_max : float or None, default 40.0
        Highest frequency shown (Hz); None for up to Nyquist.
    frequencies_hz : array_like, optional
        Bridge natural frequencies (Hz) to mark on the spectra (e.g. the identified ones).
    y_true : array_like, shape (n_steps,), optional
        True mid-span deflection (m), drawn dashed against the estimate.

    Returns
    -------
    Figure
        Rows deflection (mm) and acceleration (m/s^2); columns time history and amplitude
        spectrum.

    Raises
    ------
    InputError
        For arrays of bad shape.
    """
    tv = _vector(t, "t")
    y = _vector(y_mid, "y_mid")
    acc = _vector(acc_mid, "acc_mid")
    _same_length(tv, y, "t", "y_mid")
    _same_length(tv, acc, "t", "acc_mid")
    rate = _sample_rate(tv, None)
    top = rate / 2.0 if f_max is None else min(f_max, rate / 2.0)
    fig = new_figure(10.0, 5.6, grid=(2, 2))
    axes = fig.subplots(2, 2, gridspec_kw={"width_ratios": (1.35, 1.0)})
    yt = None
    if y_true is not None:
        yt = _vector(y_true, "y_true")
        _same_length(tv, yt, "t", "y_true")
    rows = (
        ("deflection", 1e3 * y, "mm", None if yt is None else 1e3 * yt),
        ("acceleration", acc, "m/s²", None),
    )
    for row, (what, sig, unit, truth) in enumerate(rows):
        ax_t, ax_f = axes[row]
        ax_t.axhline(0.0, color="#888888", lw=0.6)
        if truth is not None:
            ax_t.plot(tv, truth, color=_C["true"], lw=1.4, ls="--", label="true")
        ax_t.plot(tv, sig, color=_C["front"], lw=0.8, label="estimated")
        f, amp = _positive_part(*amplitude_spectrum(sig, rate), top)
        ax_f.plot(f, np.maximum(amp, 1e-300), color=_C["front"], lw=0.8, label="estimated", gid=_SPECTRUM)
        if truth is not None:
            f, amp = _positive_part(*amplitude_spectrum(truth, rate), top)
            ax_f.plot(
                f, np.maximum(amp, 1e-300), color=_C["true"], lw=0.8, ls="--", label="true", gid=_SPECTRUM
            )
        ax_t.set_ylabel(f"mid-span {what} ({unit})")
        ax_t.set_title(f"Mid-span {what}: time history", y=1.0)
        ax_f.set_ylabel(f"amplitude ({unit})")
        ax_f.set_title(f"Mid-span {what}: amplitude spectrum", y=1.0)
        _spectrum_axes(ax_f, top, rate)
        _mark_frequencies(ax_f, frequencies_hz, top, "bridge natural frequencies")
        _floor_log_axis(ax_f)
        ax_t.set_xlim(float(tv[0]), float(tv[-1]))
        for axx in (ax_t, ax_f):
            style_axes(axx)
        _legend(ax_t, loc="lower left" if row == 0 else "upper left")
        _legend(ax_f, loc="upper right")
    axes[1, 0].set_xlabel("time (s)")
    _title(fig, title)
    return fig


# --------------------------------------------------------------------------------------------
# identification summaries
# --------------------------------------------------------------------------------------------
def figure_parameter_ratios(
    names: Sequence[str],
    ratios_by_case: Mapping[str, np.ndarray],
    *,
    title: str = "",
    band: float = 0.05,
    intervals: Mapping[str, np.ndarray] | None = None,
) -> Figure:
    """Identified / true value of each parameter for several cases (paper Table 4 as a picture).

    Parameters
    ----------
    names : sequence of str, length p
        Parameter names (e.g. :func:`vbisi.model.params.parameter_names`); shown as symbols.
    ratios_by_case : mapping of str to array_like, shape (p,)
        Identified / true (-) per parameter, by case label (e.g. ``"KF, noise"``). Non-finite
        values are left out.
    title : str, optional
        Figure title.
    band : float, default 0.05
        Half-width of the shaded tolerance band around 1 (-), 5 %; 0 for none.
    intervals : mapping of str to array_like, shape (p, 2), optional
        Per case, the lower and upper end of each ratio's interval (e.g. the 95 % interval
        over the truth): drawn as error bars.

    Returns
    -------
    Figure
        A marker per case and parameter on a stem from 1.0, the 1.0 line and the ``1 ± band``
        band. When every ratio is positive and one exceeds 4 or falls below 0.25, the axis is
        logarithmic.

    Raises
    ------
    InputError
        If a case's ratios do not have one value per name, or there are no cases.
    """
    labels = [str(n) for n in names]
    p = len(labels)
    if p == 0:
        raise InputError("needs at least one parameter", field="names")
    if not ratios_by_case:
        raise InputError("needs at least one case", field="ratios_by_case")
    cases: list[tuple[str, np.ndarray]] = []
    for case, values in ratios_by_case.items():
        v = np.asarray(values, dtype=float).ravel()
        if v.size != p:
            raise InputError(f"has {v.size} values for {p} names", field=f"ratios_by_case[{case!r}]")
        cases.append((str(case), v))
    allv = np.concatenate([v for _, v in cases])
    allv = allv[np.isfinite(allv)]
    log = bool(allv.size) and bool((allv > 0).all()) and (allv.max() > 4.0 or allv.min() < 0.25)
    fig = new_figure(max(7.0, 0.45 * p + 2.5), 4.4, bottom=0.65)
    ax = fig.add_subplot()
    if band > 0:
        ax.axhspan(1.0 - band, 1.0 + band, color=_C["band"], lw=0, zorder=0, label=f"±{100 * band:g} %")
    ax.axhline(1.0, color="#444444", lw=0.9, zorder=1)
    k = len(cases)
    width = min(0.7, 0.18 * k)
    offsets = np.linspace(-width / 2, width / 2, k) if k > 1 else np.zeros(1)
    pos = np.arange(p, dtype=float)
    for i, (case, v) in enumerate(cases):
        color = _C["cases"][i % len(_C["cases"])]
        ok = np.isfinite(v) & ((v > 0) if log else True)
        xs = pos[ok] + offsets[i]
        ax.vlines(xs, 1.0, v[ok], color=color, lw=1.0, alpha=0.6, zorder=2)
        iv = None if intervals is None else intervals.get(case)
        if iv is not None:
            iv = np.asarray(iv, dtype=float).reshape(p, 2)[ok]
            good = np.all(np.isfinite(iv), axis=1) & ((iv[:, 0] > 0) if log else True)
            yerr = np.vstack([v[ok][good] - iv[good, 0], iv[good, 1] - v[ok][good]]).clip(min=0)
            ax.errorbar(xs[good], v[ok][good], yerr=yerr, ls="none", color=color, lw=1.1, capsize=3,
                        zorder=3, label=f"{case}: 95 % interval")  # fmt: skip
        allv = np.concatenate([allv, iv[np.isfinite(iv)].ravel()]) if iv is not None else allv
        ax.plot(
            xs,
            v[ok],
            ls="none",
            marker=_MARKERS[i % len(_MARKERS)],
            ms=5.5,
            color=color,
            markeredgecolor="white",
            markeredgewidth=0.5,
            label=case,
            zorder=3,
        )
    if log:
        ax.set_yscale("log")
        _log_axis(ax.yaxis)
    else:
        lo = min(0.9, float(allv.min()) - 0.05) if allv.size else 0.9
        hi = max(1.1, float(allv.max()) + 0.05) if allv.size else 1.1
        ax.set_ylim(lo, hi)
    ax.set_xticks(pos, [parameter_label(n) for n in labels])
    ax.set_xlim(-0.6, p - 0.4)
    ax.set_ylabel("identified / true (-)")
    ax.set_xlabel("parameter")
    ax.set_title("Identified parameters relative to the truth", y=1.0)
    style_axes(ax, grid="y")
    _legend(ax, loc="best", ncols=min(k + 1, 4))
    _title(fig, title)
    return fig


def figure_error_vs_noise(
    noise_levels,
    errors_by_estimator: Mapping[str, np.ndarray],
    *,
    ylabel: str = "relative error (-)",
    title: str = "",
    xlabel: str = "noise RMS (m/s²)",
) -> Figure:
    """Estimation error against measurement noise, log-log, one line per estimator.

    Parameters
    ----------
    noise_levels : array_like, shape (k,)
        Noise levels (default label: RMS in m/s^2).
    errors_by_estimator : mapping of str to array_like, shape (k,)
        Error at each noise level by estimator label (unit as ``ylabel``).
    ylabel : str, default "relative error (-)"
        Label of the error axis, with its unit.
    title : str, optional
        Figure title.
    xlabel : str, default "noise RMS (m/s²)"
        Label of the noise axis, with its unit.

    Returns
    -------
    Figure
        Markers joined by lines. Points with a zero or non-finite level or error cannot be
        shown on log axes and are left out (a noise-free case belongs in a table).

    Raises
    ------
    InputError
        If an estimator's errors do not have one value per noise level, or there are none.
    """
    lv = np.asarray(noise_levels, dtype=float).ravel()
    if lv.size == 0:
        raise InputError("needs at least one noise level", field="noise_levels")
    if not errors_by_estimator:
        raise InputError("needs at least one estimator", field="errors_by_estimator")
    fig = new_figure(7.0, 4.6)
    ax = fig.add_subplot()
    for i, (name, values) in enumerate(errors_by_estimator.items()):
        e = np.asarray(values, dtype=float).ravel()
        if e.size != lv.size:
            raise InputError(
                f"has {e.size} values for {lv.size} noise levels",
                field=f"errors_by_estimator[{name!r}]",
            )
        ok = np.isfinite(lv) & np.isfinite(e) & (lv > 0) & (e > 0)
        order = np.argsort(lv[ok])
        ax.loglog(
            lv[ok][order],
            e[ok][order],
            marker=_MARKERS[i % len(_MARKERS)],
            ms=5,
            lw=1.2,
            color=_C["cases"][i % len(_C["cases"])],
            label=str(name),
        )
    _log_axis(ax.xaxis)
    _log_axis(ax.yaxis)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    style_axes(ax)
    _legend(ax)
    _title(fig, title)
    return fig


def figure_run_estimates(
    labels: Sequence[str],
    values,
    intervals=None,
    *,
    joint: tuple[float, Sequence[float] | None] | None = None,
    ylabel: str = "",
    title: str = "",
) -> Figure:
    """One estimate per run with its interval, and a joint estimate as a line and band.

    Parameters
    ----------
    labels : sequence of str, length k
        Run names.
    values : array_like, shape (k,)
        Estimates.
    intervals : array_like, shape (k, 2), optional
        Lower and upper ends (NaN where none): error bars.
    joint : (float, (low, high) or None), optional
        The joint estimate and its interval.
    ylabel, title : str
    """
    v = _vector(values, "values", min_size=1)  # a batch of one run has one estimate
    k = v.size
    if len(labels) != k:
        raise InputError(f"has {len(labels)} labels for {k} values", field="labels")
    fig = new_figure(max(6.0, 0.5 * k + 2.5), 3.8)
    ax = fig.add_subplot()
    pos = np.arange(k, dtype=float)
    if joint is not None and np.isfinite(joint[0]):
        if joint[1] is not None:
            ax.axhspan(
                joint[1][0], joint[1][1], color=_C["band"], lw=0, zorder=0, label="joint: 95 % interval"
            )
        ax.axhline(joint[0], color="#444444", lw=1.0, zorder=1, label="joint estimate")
    if intervals is not None:
        iv = np.asarray(intervals, dtype=float).reshape(k, 2)
        good = np.all(np.isfinite(iv), axis=1)
        yerr = np.vstack([v[good] - iv[good, 0], iv[good, 1] - v[good]]).clip(min=0)
        ax.errorbar(pos[good], v[good], yerr=yerr, ls="none", color=_C["front"], lw=1.1, capsize=3, zorder=2)
    ax.plot(pos, v, ls="none", marker="o", ms=5.5, color=_C["front"], label="each run", zorder=3)
    ax.set_xticks(pos, list(labels), rotation=30 if k > 6 else 0, ha="right" if k > 6 else "center")
    ax.set_xlim(-0.6, k - 0.4)
    ax.set_ylabel(ylabel)
    ax.set_xlabel("run")
    style_axes(ax, grid="y")
    _legend(ax, loc="best")
    _title(fig, title)
    return fig


# --------------------------------------------------------------------------------------------
# output
# --------------------------------------------------------------------------------------------
def _render(fig: Figure, fmt: str, dpi: float) -> bytes:
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi, facecolor="white", metadata=_metadata(fmt))
    return buf.getvalue()


def _metadata(fmt: str) -> dict[str, str | None] | None:
    if fmt == "png":
        return {"Software": "vbisi (matplotlib)"}
    if fmt in ("svg", "pdf"):
        return {"Creator": "vbisi (matplotlib)"}
    return None


def save_figure(fig: Figure, path: str | Path, dpi: float = 120) -> Path:
    """Write a figure atomically (temporary file in the same folder, then ``os.replace``).

    Parameters
    ----------
    fig : Figure
        The figure.
    path : str or os.PathLike
        Destination; the format follows the suffix (``.png``, ``.svg``, ``.pdf``; PNG when
        there is none).
    dpi : float, default 120
        Resolution (dots per inch) of raster output.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    InputError
        If the folder does not exist or the suffix names an unsupported format.
    """
    from vbisi.io.files import atomic_write_bytes

    path = Path(path)
    fmt = path.suffix.lower().lstrip(".") or "png"
    if fmt not in ("png", "svg", "pdf"):
        raise InputError(f"unsupported figure format {fmt!r} (png, svg, pdf)", source=str(path))
    if not path.parent.is_dir():
        raise InputError("the folder does not exist", source=str(path.parent))
    atomic_write_bytes(path, _render(fig, fmt, dpi))
    return path


def figure_png_base64(fig: Figure, dpi: float = 100) -> str:
    """The figure as a base64-encoded PNG (ASCII), e.g. for a ``data:image/png;base64,`` URI.

    Parameters
    ----------
    fig : Figure
        The figure.
    dpi : float, default 100
        Resolution (dots per inch).

    Returns
    -------
    str
        Base64 text of the PNG bytes.
    """
    return base64.b64encode(_render(fig, "png", dpi)).decode("ascii")
