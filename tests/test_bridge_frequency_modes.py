"""`vbisi bridge-frequency` reports the bridge's f1, not the loudest mode (issue 24, item 5).

Records come from an independent closed-form generator, not vbisi's simulator: a simply
supported beam's damped modal responses at a sensor (``f_n = n^2 f1``), one high mode nearly
undamped and far louder than the first (an undamped bridge under heavy axles), a forced part
while the vehicle is on the bridge (each mode 1 % lower), gravity and white noise. The truth
is known exactly. Every test goes through the real command.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from vbisi.cli.commands import main
from vbisi.io.files import write_csv

F1 = 3.05


def beam_record(
    fs: float,
    f1: float,
    zeta1: float,
    *,
    loud_mode: int = 5,
    loud_amp: float = 1.0,
    loud_zeta: float = 1e-4,
    amp1: float = 0.05,
    free_s: float = 3.0,
    t_enter: float = 2.0,
    t_exit: float = 6.0,
    noise: float = 0.002,
    x_rel: float = 0.37,
    seed: int = 0,
    t0: float = 0.0,
    line_hz: float | None = None,
):
    """Sensor ``x_rel`` of the span: the sum of damped modal responses, mode ``loud_mode`` loud."""
    rng = np.random.default_rng(seed)
    t = np.arange(round((t_exit - t_enter + 1.0 + free_s) * fs)) / fs + (t_enter - 1.0)
    modes = []
    for n in range(1, 9):
        f = n * n * f1
        if f >= 0.4 * fs:
            break
        if n == 1:
            a, z = amp1, zeta1
        elif n == loud_mode:
            a, z = loud_amp, loud_zeta
        else:
            a, z = 0.2 * amp1 * abs(math.sin(n * math.pi * x_rel)), 0.01 + 0.002 * n
        modes.append((f, z, a, 0.7 * n))
    x = np.zeros_like(t)
    on = (t >= t_enter) & (t < t_exit)
    env = np.sin(np.pi * (t[on] - t_enter) / (t_exit - t_enter))
    x[on] = 0.6 * amp1 * env  # quasi-static
    for f, _z, a, ph in modes:
        x[on] += a * (0.5 + env) * np.sin(2 * np.pi * 0.99 * f * t[on] + ph) * (1.5 if f == f1 else 1.0)
    tau = t - t_exit
    free = tau >= 0
    for f, z, a, ph in modes:
        wn = 2 * np.pi * f
        x[free] += a * np.exp(-z * wn * tau[free]) * np.cos(wn * math.sqrt(1 - z * z) * tau[free] + ph)
    if line_hz is not None:  # a steady line through the whole record (another structure, a machine)
        x += 0.2 * np.sin(2 * np.pi * line_hz * t)
    return t + t0, 9.81 + x + noise * rng.standard_normal(t.size)


def _write(path: Path, t, az) -> str:
    write_csv(path, {"t": t, "az": az})
    return str(path)


def _run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _tree(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_size for p in root.rglob("*") if p.is_file()}


HIGH_MODE_CASES = [
    # fs, f1, zeta1, loud mode, loud amplitude, seed
    (300.0, 3.05, 0.02, 5, 1.0, 0),
    (300.0, 3.05, 0.005, 5, 1.0, 1),
    (300.0, 3.05, 0.0, 5, 1.0, 2),
    (300.0, 3.05, 0.05, 5, 1.0, 3),
    (300.0, 3.05, 0.02, 3, 2.0, 4),
    (300.0, 3.05, 0.02, 4, 1.0, 5),
    (300.0, 3.05, 0.02, 6, 0.5, 6),
    (500.0, 4.2, 0.01, 5, 1.0, 7),
    (1000.0, 7.5, 0.015, 5, 1.0, 8),
    (1000.0, 18.6, 0.015, 2, 1.0, 9),
]


@pytest.mark.parametrize(("fs", "f1", "zeta1", "loud", "amp", "seed"), HIGH_MODE_CASES)
def test_f1_is_the_lowest_mode_not_the_loudest(tmp_path, capsys, fs, f1, zeta1, loud, amp, seed):
    t, az = beam_record(fs, f1, zeta1, loud_mode=loud, loud_amp=amp, seed=seed)
    f = _write(tmp_path / "b.csv", t, az)
    code, out, err = _run(["bridge-frequency", f, "--exit-time", "6", "--enter-time", "2", "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["f1_hz"] == pytest.approx(f1, rel=0.003), doc["records"][0]["mode_candidates"]
    if zeta1 >= 0.005:
        assert doc["damping"] == pytest.approx(zeta1, rel=0.2)
    else:
        assert abs(doc["damping"]) < 0.002
    assert doc["records_combined"] == doc["records_total"] == 1 and doc["left_out"] == []
    # the forced frequency is the first mode's too (with the vehicle: 1 % lower), not the loudest
    assert doc["forced_frequency_hz"] == pytest.approx(0.99 * f1, rel=0.05)


def test_f1_without_crossing_times(tmp_path, capsys):
    t, az = beam_record(300.0, F1, 0.02, seed=11)
    code, out, err = _run(["bridge-frequency", _write(tmp_path / "b.csv", t, az), "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["f1_hz"] == pytest.approx(F1, rel=0.003)
    assert "no crossing times" in err


def _paper_scenario(tmp_path) -> tuple[str, float]:
    from vbisi.cli.commands import _preset_text
    from vbisi.io.config import load_scenario
    from vbisi.model.bridge import natural_frequencies

    sc = tmp_path / "paper.toml"
    sc.write_text(_preset_text("paper"))
    return str(sc), float(natural_frequencies(load_scenario(sc).beam, 1)[0])


def test_scenario_keeps_f1_to_the_stated_bridge(tmp_path, capsys):
    # a steady 1.2 Hz line (another structure) is stable and below f1: the scenario's beam
    # (its EI and rhoA give f1) says it is not the bridge's first mode
    sc, f_beam = _paper_scenario(tmp_path)
    t, az = beam_record(300.0, f_beam, 0.02, seed=12, line_hz=1.2)
    f = _write(tmp_path / "b.csv", t, az)
    argv = ["bridge-frequency", f, "--exit-time", "6", "--enter-time", "2", "--json"]
    code, out, err = _run([*argv, "--scenario", sc], capsys)
    assert code == 0, err
    assert json.loads(out)["f1_hz"] == pytest.approx(f_beam, rel=0.003)
    # without it the lowest physical mode is the line (the documented rule, docs/modal.md)
    code, out, err = _run(argv, capsys)
    assert code == 0 and json.loads(out)["f1_hz"] == pytest.approx(1.2, rel=0.01)


def test_a_scenario_far_from_every_mode_is_noted(tmp_path, capsys):
    sc, f_beam = _paper_scenario(tmp_path)
    t, az = beam_record(300.0, 2.0 * f_beam, 0.02, loud_mode=3, seed=13)  # a bridge twice as stiff
    f = _write(tmp_path / "b.csv", t, az)
    code, out, err = _run(
        ["bridge-frequency", f, "--exit-time", "6", "--enter-time", "2", "--scenario", sc, "--json"], capsys
    )
    assert code == 0, err
    doc = json.loads(out)
    assert doc["f1_hz"] == pytest.approx(2.0 * f_beam, rel=0.003)
    assert any("scenario's f1" in n for n in doc["records"][0]["notes"])


def _campaign(tmp_path, n: int, dead: set[int]):
    files, exits, enters = [], [], []
    for k in range(n):
        t, az = beam_record(300.0, F1, 0.02, seed=40 + k, t0=1000.0 * k)
        if k in dead:  # the bridge did not ring after this crossing: noise only once the truck left
            rng = np.random.default_rng(k)
            az = np.where(t >= 6.0 + 1000.0 * k, 9.81 + 0.002 * rng.standard_normal(t.size), az)
        files.append(_write(tmp_path / f"rec{k:02d}.csv", t, az))
        exits.append(str(6.0 + 1000.0 * k))
        enters.append(str(2.0 + 1000.0 * k))
    return files, ["--exit-time", *exits, "--enter-time", *enters]


def test_a_record_left_out_is_named_with_its_reason(tmp_path, capsys):
    files, times = _campaign(tmp_path, 4, dead={2})
    code, out, err = _run(["bridge-frequency", *files, *times], capsys)
    assert code == 0, err
    assert f"3 of 4 records combined; left out: {files[2]} (" in out
    assert f"bridge-frequency: note: {files[2]} left out of the combination: " in err
    code, out, err = _run(["bridge-frequency", *files, *times, "--json"], capsys)
    doc = json.loads(out)
    assert doc["records_total"] == 4 and doc["records_combined"] == 3
    assert doc["combined_frequency"]["records"] == 3
    assert [d["record"] for d in doc["left_out"]] == [files[2]]
    assert doc["left_out"][0]["reason"] and doc["records"][2]["left_out"] == doc["left_out"][0]["reason"]
    assert doc["records"][2]["f1_hz"] is None and doc["records"][0]["left_out"] is None
    assert doc["f1_hz"] == pytest.approx(F1, rel=0.003)
    assert doc["answer"].startswith("3 of 4 records combined; left out: ")


def test_no_record_combined_says_so(tmp_path, capsys):
    files, times = _campaign(tmp_path, 2, dead={0, 1})
    code, out, err = _run(["bridge-frequency", *files, *times], capsys)
    assert code == 0, err
    assert "0 of 2 records combined; left out: " in out and "no f1" in out
    assert err.count("left out of the combination") == 2


def test_one_f1_and_one_damping_and_the_figure_title_is_the_answer(tmp_path, capsys, monkeypatch):
    import vbisi.cli.field as cli_field

    seen = {}
    real = cli_field._spectrum_png

    def spy(*a, **kw):
        seen.update(kw)
        return real(*a, **kw)

    monkeypatch.setattr(cli_field, "_spectrum_png", spy)
    files, times = _campaign(tmp_path, 3, dead=set())
    before = _tree(tmp_path)
    out_dir = tmp_path / "bf"
    code, out, err = _run(["bridge-frequency", *files, *times, "--out", str(out_dir)], capsys)
    assert code == 0, err
    after = {k: v for k, v in _tree(tmp_path).items() if not k.startswith("bf")}
    assert after == before  # nothing written outside --out
    doc = json.loads((out_dir / "bridge_frequency.json").read_text())
    printed = [line for line in out.splitlines() if line.startswith("free vibration, ")]
    assert printed == [f"free vibration, {doc['answer']}"]
    assert seen["title"] == doc["answer"] and seen["f1"] == doc["f1_hz"]
    assert f"f1 = {doc['f1_hz']:.4f}" in doc["answer"] and f"damping {doc['damping']:.4f}" in doc["answer"]
    assert doc["f1_hz"] == pytest.approx(F1, rel=0.003)
    # the spectral peak (the loud mode here) is named as what it is; the older keys are it
    assert doc["spectral_peak_hz"] == pytest.approx(25 * F1, rel=0.003)
    assert doc["frequency_hz"] == doc["spectral_peak_hz"]
    assert (out_dir / "bridge_spectrum.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _free_part(t, kind: str):
    """What a record holds after the exit when the bridge does not ring (or not as a mode)."""
    tau = t - 6.0
    return {
        "constant": np.zeros_like(t),
        "spike": 5.0 * (np.abs(t - 7.0) < 1e-3),
        "step": 0.3 * (t > 7.5),
        "chirp": 0.1 * np.sin(2 * np.pi * (3.0 + 3.0 * tau) * tau),
        "noise": 0.002 * np.random.default_rng(3).standard_normal(t.size),
        "ramp": 0.05 * tau,
    }[kind]


@pytest.mark.parametrize("kind", ["constant", "spike", "step", "chirp", "noise", "ramp"])
def test_a_free_part_without_a_mode_is_left_out_not_fitted(tmp_path, capsys, kind):
    t, az = beam_record(300.0, F1, 0.02, seed=21)
    az = np.where(t >= 6.0, 9.81 + _free_part(t, kind), az)
    f = _write(tmp_path / f"{kind}.csv", t, az)
    code, out, err = _run(["bridge-frequency", f, "--exit-time", "6", "--enter-time", "2"], capsys)
    assert code == 0, err
    assert f"0 of 1 record combined; left out: {f} (" in out and "): no f1" in out
    assert f"{f} left out of the combination" in err and "Traceback" not in err
