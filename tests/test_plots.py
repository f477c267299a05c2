"""Tests of the optional plotting layer (vbisi.present.plots) and of the headless core."""

from __future__ import annotations

import base64
import json
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest
from matplotlib.figure import Figure

from vbisi.errors import InputError
from vbisi.model.road import iso8608_profile, iso8608_psd, profile_psd
from vbisi.present import plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
CORE = (
    "vbisi",
    "vbisi.model.simulation",
    "vbisi.inverse.objective",
    "vbisi.inverse.identify",
    "vbisi.model.bridge",
    "vbisi.model.road",
    "vbisi.model.vehicle",
    "vbisi.inverse.kalman",
)


def _modules_after(code: str) -> set[str]:
    """Names in sys.modules after running ``code`` in a fresh interpreter."""
    script = textwrap.dedent(code) + "\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))\n"
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=True
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


# --------------------------------------------------------------------------------------------
# headless imports (STYLE.md habit 1)
# --------------------------------------------------------------------------------------------
def test_core_imports_no_matplotlib_and_no_cli():
    mods = _modules_after("\n".join(f"import {m}" for m in CORE))
    assert set(CORE) <= mods
    assert not {m for m in mods if m == "matplotlib" or m.startswith("matplotlib.")}
    assert "vbisi.cli" not in mods
    assert "vbisi.cli.report" not in mods
    assert "vbisi.present.plots" not in mods
    assert "vbisi.present.report" not in mods


def test_plots_never_touch_pyplot():
    mods = _modules_after(
        """
        import numpy as np
        from vbisi.present import plots
        t = np.linspace(0.0, 1.0, 101)
        fig = plots.figure_bridge(t, np.sin(t), np.cos(t))
        plots.figure_png_base64(fig)
        """
    )
    assert "vbisi.present.plots" in mods
    assert "matplotlib.pyplot" not in mods


# --------------------------------------------------------------------------------------------
# data
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def road():
    p = iso8608_profile("B", -3.0, 33.0, np.random.default_rng(3), dx=0.02)
    x = p.x
    return x, p.elevation, p.elevation + 1e-5 * np.sin(x)


@pytest.fixture(scope="module")
def accel():
    fs = 200.0
    t = np.arange(1000) / fs
    rng = np.random.default_rng(7)
    f = np.array([1.5, 1.8, 11.0, 12.0])
    acc = np.sin(2 * np.pi * t[:, None] * f) * np.array([0.1, 0.1, 1.0, 1.0])
    return t, acc + 0.01 * rng.standard_normal(acc.shape), fs


def _png(fig: Figure) -> bytes:
    data = base64.b64decode(plots.figure_png_base64(fig, dpi=40))
    assert data.startswith(PNG_MAGIC)
    return data


def _labels(fig: Figure) -> list[str]:
    return [ax.get_xlabel() + "|" + ax.get_ylabel() for ax in fig.axes]


# --------------------------------------------------------------------------------------------
# kernels
# --------------------------------------------------------------------------------------------
def test_amplitude_spectrum_recovers_sinusoid_amplitudes():
    fs, n = 100.0, 2000  # 0.05 Hz bins: 5 Hz and 12.5 Hz fall on bins
    t = np.arange(n) / fs
    x = 0.3 + 2.0 * np.sin(2 * np.pi * 5.0 * t) + 0.5 * np.cos(2 * np.pi * 12.5 * t)
    f, a = plots.amplitude_spectrum(x, fs)
    assert f.shape == a.shape == (n // 2 + 1,)
    assert np.isclose(f[1], fs / n)
    for freq, amp in ((5.0, 2.0), (12.5, 0.5)):
        k = round(freq * n / fs)
        assert a[k] == pytest.approx(amp, rel=1e-9)
    assert a[0] == pytest.approx(0.0, abs=1e-12)  # mean removed


def test_parameter_label():
    assert plots.parameter_label("cs2") == "cₛ₂"
    assert plots.parameter_label("EI_12") == "EI₁₂"
    assert plots.parameter_label("other") == "other"


@pytest.mark.parametrize(
    ("limits", "expected"),
    [((1e-4, 1e13), {"10⁻³", "10⁰", "10¹²"}), ((0.15, 0.9), {"2×10⁻¹"})],
)
def test_log_tick_labels_are_plain_text(limits, expected):
    # matplotlib chooses which ticks get a label; vbisi only spells them without mathtext
    fig = plots.new_figure(4, 3)
    ax = fig.add_subplot()
    ax.set_yscale("log")
    plots._log_axis(ax.yaxis)
    ax.set_ylim(*limits)
    fig.canvas.draw()
    texts = {t.get_text() for t in ax.get_yticklabels() + ax.get_yticklabels(minor=True)}
    assert expected <= texts
    assert not any("$" in t for t in texts)


def test_figures_use_no_mathtext(road, accel, monkeypatch):
    # Unicode labels throughout: the mathtext parser was a quarter of the report's drawing time
    import matplotlib.mathtext

    calls = []
    original = matplotlib.mathtext.MathTextParser.parse

    def counting(self, *a, **k):
        calls.append(a)
        return original(self, *a, **k)

    monkeypatch.setattr(matplotlib.mathtext.MathTextParser, "parse", counting)
    x, r1, r2 = road
    t, acc, _ = accel
    figs = [
        plots.figure_roads(x, r1, r2, x_true=x, R_true=r1, bridge_length=30.0),
        plots.figure_road_psd(x, r1, extra={"true": (x, r1)}),
        plots.figure_vehicle_acc(t, acc, frequencies_hz=[1.5]),
        plots.figure_bridge(t, acc[:, 0] * 1e-3, acc[:, 1], y_true=acc[:, 0] * 1e-3),
        plots.figure_parameter_ratios(["d1", "rhoA", "EI_1"], {"a": [1.0, 8.0, 0.1]}),
        plots.figure_error_vs_noise([0.01, 0.1], {"a": [0.02, 0.3]}),
    ]
    for fig in figs:
        _png(fig)
    assert calls == []


# --------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------
def test_figure_roads(road):
    x, r1, r2 = road
    fig = plots.figure_roads(x, r1, r2, x_true=x, R_true=r1, bridge_length=30.0, title="T")
    assert isinstance(fig, Figure)
    top, bottom = fig.axes
    assert "mm" in top.get_ylabel()
    assert "(m)" in bottom.get_xlabel()
    labels = [ln.get_label() for ln in top.get_lines()]
    assert "true road" in labels
    assert sum("estimated" in s for s in labels) == 2
    # elevations are drawn in mm
    front = next(ln for ln in top.get_lines() if "front" in ln.get_label())
    np.testing.assert_allclose(front.get_ydata(), 1e3 * r1)
    # the difference panel switches to micrometres for tiny differences
    assert "µm" in bottom.get_ylabel()
    assert fig.get_suptitle() == "T"
    _png(fig)


def test_figure_roads_rejects_bad_input(road):
    x, r1, r2 = road
    with pytest.raises(InputError, match="R2"):
        plots.figure_roads(x, r1, r2[:-1])
    with pytest.raises(InputError, match="R_true"):
        plots.figure_roads(x, r1, r2, x_true=x)


def test_figure_road_psd_matches_profile_psd_and_iso_lines(road):
    x, r1, _ = road
    fig = plots.figure_road_psd(
        x, r1, measured=(x, 2 * r1), extra={"true": (x, r1)}, nperseg=512, iso_classes="ABC"
    )
    (ax,) = fig.axes
    assert ax.get_xscale() == ax.get_yscale() == "log"
    assert "cycles/m" in ax.get_xlabel()
    assert "m³" in ax.get_ylabel()
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    n, g = profile_psd(x, r1, nperseg=512)
    est = lines["estimated (front axle)"]
    k = est.get_xdata().size
    np.testing.assert_allclose(est.get_xdata(), n[1 : 1 + k])
    np.testing.assert_allclose(est.get_ydata(), g[1 : 1 + k])
    assert k > 10
    # the profiler's PSD: twice the elevation is four times the PSD
    np.testing.assert_allclose(lines["measured (profiler)"].get_ydata(), 4 * est.get_ydata())
    iso = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--" and ln.get_label() != "true"]
    iso = [ln for ln in iso if ln.get_xdata().size > 2]
    assert len(iso) == 3
    for ln, c in zip(iso, "ABC", strict=True):
        np.testing.assert_allclose(ln.get_ydata(), iso8608_psd(c, ln.get_xdata()))
    _png(fig)


def test_figure_road_psd_rejects_unknown_class(road):
    x, r1, _ = road
    with pytest.raises(InputError, match="class"):
        plots.figure_road_psd(x, r1, iso_classes="AZ")


def test_figure_vehicle_acc(accel):
    t, acc, fs = accel
    fig = plots.figure_vehicle_acc(t, acc, frequencies_hz=[1.5, 11.0], f_max=40.0)
    assert len(fig.axes) == 4
    labels = _labels(fig)
    assert any("m/s²" in s for s in labels)
    assert any("Hz" in s for s in labels)
    spectra = [ax for ax in fig.axes if ax.get_yscale() == "log"]
    assert len(spectra) == 2
    for ax in spectra:
        assert ax.get_xlim()[1] == pytest.approx(40.0)
        names = [ln.get_label() for ln in ax.get_lines()]
        assert "vehicle natural frequencies" in names
    # the axle spectrum peaks at its sinusoid's frequency
    front_axle = next(ln for ln in spectra[0].get_lines() if "acc_u1" in ln.get_label())
    f, a = front_axle.get_xdata(), front_axle.get_ydata()
    assert f[np.argmax(a)] == pytest.approx(11.0, abs=fs / t.size)
    _png(fig)
    with pytest.raises(InputError, match="acc"):
        plots.figure_vehicle_acc(t, acc[:, :3])


def test_figure_bridge(accel):
    t, acc, _ = accel
    y = -1e-3 * np.sin(np.pi * t / t[-1])
    fig = plots.figure_bridge(t, y, acc[:, 0], frequencies_hz=[3.05, 12.2], y_true=y)
    assert len(fig.axes) == 4
    defl = fig.axes[0]
    assert "mm" in defl.get_ylabel()
    est = next(ln for ln in defl.get_lines() if ln.get_label() == "estimated")
    np.testing.assert_allclose(est.get_ydata(), 1e3 * y)
    _png(fig)
    with pytest.raises(InputError, match="acc_mid"):
        plots.figure_bridge(t, y, acc[:-1, 0])


def test_figure_parameter_ratios():
    names = ["d1", "cs1", "EI_1"]
    fig = plots.figure_parameter_ratios(
        names, {"a": [1.0, 1.02, 0.97], "b": [0.5, np.nan, 1.5]}, title="cases"
    )
    (ax,) = fig.axes
    assert ax.get_yscale() == "linear"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["d₁", "cₛ₁", "EI₁"]
    markers = {ln.get_label(): ln for ln in ax.get_lines() if ln.get_marker() not in ("None", "")}
    assert set(markers) == {"a", "b"}
    assert markers["b"].get_ydata().size == 2  # NaN left out
    assert "-" in ax.get_ylabel()
    # a wide spread of positive ratios goes logarithmic
    fig = plots.figure_parameter_ratios(names, {"a": [0.1, 1.0, 8.0]})
    assert fig.axes[0].get_yscale() == "log"
    _png(fig)
    with pytest.raises(InputError, match="3 names"):
        plots.figure_parameter_ratios(names, {"a": [1.0, 1.0]})


def test_figure_error_vs_noise_drops_unplottable_points():
    fig = plots.figure_error_vs_noise(
        [0.0, 0.01, 0.1, 0.05], {"direct": [1e-6, 1e-3, 1e-1, 1e-2], "kalman": [0, 2e-3, 2e-2, 1e-2]}
    )
    (ax,) = fig.axes
    assert ax.get_xscale() == ax.get_yscale() == "log"
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    np.testing.assert_allclose(lines["direct"].get_xdata(), [0.01, 0.05, 0.1])  # sorted
    np.testing.assert_allclose(lines["direct"].get_ydata(), [1e-3, 1e-2, 1e-1])
    assert lines["kalman"].get_xdata().size == 3
    _png(fig)
    with pytest.raises(InputError, match="noise levels"):
        plots.figure_error_vs_noise([0.1, 0.2], {"x": [1.0]})


# --------------------------------------------------------------------------------------------
# output
# --------------------------------------------------------------------------------------------
def test_save_figure_is_atomic_and_follows_the_suffix(tmp_path):
    fig = plots.figure_error_vs_noise([0.1, 0.2], {"a": [1.0, 2.0]})
    png = plots.save_figure(fig, tmp_path / "f.png", dpi=50)
    assert png.read_bytes().startswith(PNG_MAGIC)
    svg = plots.save_figure(fig, tmp_path / "f.svg")
    assert b"<svg" in svg.read_bytes()[:1000]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png", "f.svg"]  # no temp files
    with pytest.raises(InputError, match="does not exist"):
        plots.save_figure(fig, tmp_path / "missing" / "f.png")
    with pytest.raises(InputError, match="format"):
        plots.save_figure(fig, tmp_path / "f.bmp")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png", "f.svg"]


def test_figures_from_threads_equal_serial():
    """No shared state: figures built concurrently render exactly as one built alone."""

    def build(i: int) -> bytes:
        fig = plots.figure_error_vs_noise(
            [0.01, 0.1, 1.0], {"a": [1e-3, 1e-2, 1e-1 * (1 + i)]}, title=f"run {i}"
        )
        return base64.b64decode(plots.figure_png_base64(fig, dpi=60))

    serial = [build(i) for i in range(4)]
    results: dict[int, bytes] = {}
    threads = [threading.Thread(target=lambda i=i: results.__setitem__(i, build(i))) for i in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert [results[i] for i in range(4)] == serial
    assert len(set(serial)) == 4
