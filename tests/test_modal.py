"""Bridge modal analysis (vbisi.field.modal) on records of an independent, closed-form generator.

The generator (:func:`vbisi.synth.independent.bridge_record`) is not vbisi's simulator: a bridge
record is a forced part while the vehicle is on the bridge (a quasi-static bump, the bridge
mode shifted by the vehicle's mass and a vehicle-bounce line) and, from the exit time on, the
exact free decay of a multi-mode damped system,
``sum_k A_k exp(-zeta_k w_k tau) cos(w_k sqrt(1 - zeta_k^2) tau + phi_k)``, plus gravity and
white noise. The truth (f, zeta of every mode, the exit time) is known exactly.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from vbisi.errors import InputError
from vbisi.field import estimators, modal
from vbisi.model import coupled_modes
from vbisi.model.params import Beam, SprungMass
from vbisi.synth.independent import bridge_record

NOISE = 0.002  # m/s^2, white


CASES = [(300.0, 3.05), (500.0, 18.6)]


@pytest.mark.parametrize(("fs", "f1"), CASES)
@pytest.mark.parametrize("zeta", [0.0, 0.005, 0.02, 0.05])
@pytest.mark.parametrize("free_s", [1.0, 3.0])
def test_free_decay_frequency_and_damping(fs, f1, zeta, free_s):
    t, az, _ = bridge_record(fs, f1, zeta, free_s=free_s, seed=int(100 * zeta) + int(free_s))
    rec = modal.analyse_bridge_record(t, az, t_enter=2.0, t_exit=6.0)
    assert rec.segment_source == "crossing times"
    assert rec.free_segment[0] >= 6.0 and rec.forced_segment[1] < 6.0
    # the reported estimate (the free-decay fit): the acceptance of issue 13; SSI (its start and
    # the stabilisation diagram) the same, but its damping from three periods of a 0.5 % decay
    # is within 30 % only
    for est, zeta_tol in ((rec.fit, 0.2), (rec.ssi.estimate, 0.2 if free_s * f1 > 9 else 0.3)):
        assert est.frequency_hz == pytest.approx(f1, rel=0.003), est
        if zeta >= 0.005:
            assert est.damping_ratio == pytest.approx(zeta, rel=zeta_tol), est
        else:
            assert abs(est.damping_ratio) < 0.002, est
    # the fit's standard error is honest: the error is within 4 of them
    assert abs(rec.fit.frequency_hz - f1) < 4 * rec.fit.frequency_std_hz + 1e-9
    assert abs(rec.fit.damping_ratio - zeta) < 4 * rec.fit.damping_std + 1e-9
    # the forced peak shows the vehicle's shift (0.985 f1), the free one does not
    assert rec.forced_frequency_hz is not None and rec.forced_frequency_hz < f1


@pytest.mark.parametrize(("fs", "f1"), CASES)
def test_five_records_combined(fs, f1):
    zeta = 0.02
    recs = []
    for seed in range(5):
        t, az, _ = bridge_record(fs, f1, zeta, free_s=2.0, seed=1000 + seed)
        recs.append(modal.analyse_bridge_record(t, az, t_enter=2.0, t_exit=6.0))
    summary = modal.combine_records(recs)
    lo, hi = summary.frequency.interval
    assert lo <= f1 <= hi
    lo, hi = summary.damping.interval
    assert lo <= zeta <= hi
    single = np.mean([r.fit.frequency_std_hz for r in recs])
    assert summary.frequency.std == pytest.approx(single / math.sqrt(5), rel=0.25)
    assert summary.frequency.n == 5


def test_standard_errors_are_calibrated():
    """Over 40 independent noise draws the z-scores of the fit have unit spread."""
    f1, zeta, fs = 3.05, 0.01, 300.0
    zf, zz = [], []
    for seed in range(40):
        t, az, modes = bridge_record(fs, f1, zeta, free_s=2.0, seed=5000 + seed)
        sel = t >= 6.0
        fit = estimators.free_decay_fit(t[sel], az[sel], [(m[0], m[1]) for m in modes])
        zf.append((fit.frequency_hz - f1) / fit.frequency_std_hz)
        zz.append((fit.damping_ratio - zeta) / fit.damping_std)
    assert 0.7 < np.std(zf) < 1.4 and abs(np.mean(zf)) < 0.5
    assert 0.7 < np.std(zz) < 1.4 and abs(np.mean(zz)) < 0.5


def test_segments_never_include_the_vehicle():
    """Two crossings in one record: each free segment lies between its exit and the next entry."""
    fs, f1 = 300.0, 3.05
    t1, a1, _ = bridge_record(fs, f1, 0.02, free_s=4.0, seed=1)
    t2, a2, _ = bridge_record(fs, f1, 0.02, free_s=3.0, seed=2, t0=t1[-1] + 1 / fs - t1[0])
    t, az = np.concatenate([t1, t2]), np.concatenate([a1, a2])
    crossings = [(2.0, 6.0), (2.0 + t2[0] - t1[0], 6.0 + t2[0] - t1[0])]
    for k, (te, tx) in enumerate(crossings):
        t_end = crossings[k + 1][0] if k + 1 < len(crossings) else None
        rec = modal.analyse_bridge_record(t, az, t_enter=te, t_exit=tx, t_end=t_end)
        assert rec.free_segment[0] >= tx
        assert t_end is None or rec.free_segment[1] < t_end
        assert te <= rec.forced_segment[0] and rec.forced_segment[1] < tx
        assert rec.fit.frequency_hz == pytest.approx(f1, rel=0.003)


def test_without_times_detection_and_a_note():
    t, az, _ = bridge_record(300.0, 3.05, 0.02, free_s=4.0, seed=3)
    rec = modal.analyse_bridge_record(t, az)
    assert rec.segment_source in ("detected", "assumed")
    assert any("no crossing times" in n for n in rec.notes)
    assert rec.fit.frequency_hz == pytest.approx(3.05, rel=0.003)


def test_undamped_record_without_times_gives_a_frequency():
    for fs, f1 in CASES:
        t, az, _ = bridge_record(fs, f1, 0.0, free_s=3.0, seed=4)
        rec = modal.analyse_bridge_record(t, az)
        assert rec.fit.frequency_hz == pytest.approx(f1, rel=0.003)
    # a single undamped sinusoid after a larger forced part: no decay to detect, still a frequency
    t = np.arange(0, 12, 1 / 300)
    az = np.where(t < 6, 0.3 * np.sin(2 * np.pi * 2.9 * t), 0.1 * np.sin(2 * np.pi * 3.05 * t))
    az = az + NOISE * np.random.default_rng(8).standard_normal(t.size)
    with pytest.raises(InputError, match="does not decay"):
        modal.free_vibration_segment(az, 300.0)
    rec = modal.analyse_bridge_record(t, az)
    assert rec.segment_source == "assumed" and rec.fit.frequency_hz == pytest.approx(3.05, rel=0.003)


def test_bad_times_are_input_errors():
    t, az, _ = bridge_record(300.0, 3.05, 0.02, free_s=2.0, seed=5)
    with pytest.raises(InputError, match="outside the record") as e:
        modal.analyse_bridge_record(t, az, t_exit=100.0)
    assert e.value.field == "exit_time"
    with pytest.raises(InputError, match="not before"):
        modal.analyse_bridge_record(t, az, t_enter=6.5, t_exit=6.0)
    with pytest.raises(InputError, match=r"at least 0\.5 s"):
        modal.analyse_bridge_record(t, az, t_exit=t[-20])


def test_ssi_equals_pyoma2():
    """vbisi's covariance-driven SSI against pyOMA2's (an independent implementation)."""
    pytest.importorskip("pyoma2")
    from pyoma2.functions.ssi import SSI_fast, SSI_poles, build_hank

    fs, f1 = 500.0, 18.6
    t, az, modes = bridge_record(fs, f1, 0.02, free_s=3.0, seed=6)
    y = az[t >= 6.0]
    y = y - y.mean()
    br, order = 40, 20
    H, _ = build_hank(y[None, :], y[None, :], br, "cov")
    obs, A, C, _ = SSI_fast(H, br, order)
    fn_p, xi_p = SSI_poles(obs, A, C, order, 1 / fs, HC=False)[:2]
    fn_p, xi_p = fn_p[:, -1], xi_p[:, -1]
    fn_v, xi_v = estimators._ssi_poles(estimators.ssi_hankel(y, br), order, fs)
    assert fn_v.size >= 5
    for kv in range(fn_v.size):  # every pole (upper half plane) has its twin in pyOMA2's
        kp = np.nanargmin(np.abs(fn_p - fn_v[kv]) + 1e3 * (np.imag(np.log(0j + xi_p)) != 0))
        assert fn_v[kv] == pytest.approx(fn_p[kp], rel=1e-3)
        assert xi_v[kv] == pytest.approx(xi_p[kp], rel=1e-2, abs=1e-5)
    for f_true, *_ in modes[:2]:  # and the two larger modes are the truth
        assert fn_v[np.argmin(np.abs(fn_v - f_true))] == pytest.approx(f_true, rel=3e-3)


def test_stabilisation_diagram():
    t, az, _ = bridge_record(500.0, 18.6, 0.02, free_s=2.0, seed=7)
    res = estimators.ssi_cov(az[t >= 6.0], 500.0, fmin=5.0)
    d = res.diagram
    assert d.order.size == d.frequency_hz.size == d.stable.size and d.order.min() == 2
    near = np.abs(d.frequency_hz - 18.6) < 0.05
    assert d.stable[near].sum() >= 10  # the mode is stable over most orders
    assert any(abs(f - 18.6 * 3.9) < 0.5 for f, _ in res.modes)


def test_combine_estimates_closed_forms():
    c = modal.combine_estimates([1.0, 1.0, 1.0, 1.0], [0.2, 0.2, 0.2, 0.2])
    assert c.mean == pytest.approx(1.0) and c.std == pytest.approx(0.1) and c.tau == 0.0
    # inverse-variance weights when the records agree: (1/1 * 0 + 1/4 * 1) / (1 + 1/4)
    c = modal.combine_estimates([0.0, 1.0], [1.0, 2.0])
    assert c.tau == 0.0 and c.mean == pytest.approx(0.2) and c.std == pytest.approx(1 / math.sqrt(1.25))
    # two records far apart: DerSimonian-Laird tau^2 = (Q - 1) / (sum w - sum w^2 / sum w)
    c = modal.combine_estimates([0.0, 10.0], [1.0, 1.0])
    assert c.tau == pytest.approx(math.sqrt((50 - 1) / (2 - 1)))
    assert c.mean == pytest.approx(5.0) and c.std == pytest.approx(math.sqrt((1 + 49) / 2))
    with pytest.raises(InputError):
        modal.combine_estimates([1.0], [0.0])


def test_coupled_frequency_of_a_small_rigid_mass():
    """A small rigid mass at mid-span: Rayleigh, f = f1 sqrt(M1 / (M1 + m)), M1 = rhoA L / 2."""
    beam = Beam(length=30.0, n_elements=20, EI=3.0e10, rhoA=18000.0)
    m = 0.002 * beam.rhoA * beam.length
    coupled, alone = coupled_modes.coupled_frequencies(beam, SprungMass(m=m, k=1e13), 15.0, n=2)
    f1 = math.pi / 2 / beam.length**2 * math.sqrt(3.0e10 / 18000.0)
    assert alone[0] == pytest.approx(f1, rel=1e-6)
    m1 = beam.rhoA * beam.length / 2
    assert coupled[0] == pytest.approx(f1 * math.sqrt(m1 / (m1 + m)), rel=2e-5)
    # mode 2 has a node at mid-span: a mass there leaves it alone
    assert coupled[1] == pytest.approx(alone[1], rel=1e-6)
    # a soft spring isolates the mass: the bridge mode is (almost) unchanged
    soft, _ = coupled_modes.coupled_frequencies(beam, SprungMass(m=m, k=1.0), 15.0, n=1)
    assert soft[0] == pytest.approx(f1, rel=1e-6)
    # off the bridge: nothing changes
    off, _ = coupled_modes.coupled_frequencies(beam, SprungMass(m=m, k=1e13), -1.0, n=1)
    assert off[0] == pytest.approx(alone[0], rel=1e-9)


def test_vehicle_shift_lowers_the_frequency_of_a_heavy_rigid_vehicle():
    beam = Beam(length=30.0, n_elements=20, EI=3.0e10, rhoA=18000.0)
    shift = coupled_modes.vehicle_frequency_shift(beam, SprungMass(m=20000.0, k=1e12))
    assert shift["coupled_midspan_hz"] < shift["coupled_crossing_mean_hz"] < shift["bridge_alone_hz"]
    assert json.dumps(shift)


# ---------------------------------------------------------------------------------------------
# vbisi bridge-frequency
# ---------------------------------------------------------------------------------------------


def _write(path, t, az):
    from vbisi.io.files import write_csv

    write_csv(path, {"t": t, "az": az})
    return str(path)


def _run(argv, capsys):
    from vbisi.cli.commands import main

    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_exit_times_and_combination(tmp_path, capsys):
    files = []
    for k in range(5):
        t, az, _ = bridge_record(500.0, 18.6, 0.01, free_s=2.0, seed=300 + k, t0=1000.0 * k)
        files.append(_write(tmp_path / f"b{k}.csv", t, az))
    exits = [str(6.0 + 1000.0 * k) for k in range(5)]
    enters = [str(2.0 + 1000.0 * k) for k in range(5)]
    code, out, err = _run(
        ["bridge-frequency", *files, "--exit-time", *exits, "--enter-time", *enters, "--json"], capsys
    )
    assert code == 0, err
    doc = json.loads(out)
    assert doc["f1_hz"] == pytest.approx(18.6, rel=0.003)
    lo, hi = doc["combined_frequency"]["interval_95"]
    assert lo <= 18.6 <= hi
    assert len(doc["records"]) == 5
    for k, rec in enumerate(doc["records"]):
        assert rec["segment_source"] == "crossing times"
        assert rec["free_segment_s"][0] >= 6.0 + 1000.0 * k
        assert rec["forced_segment_s"][1] < 6.0 + 1000.0 * k
        assert rec["ssi"]["stabilisation_diagram"]["order"]
    single = doc["records"][0]["free_decay_fit"]["frequency_std_hz"]
    assert doc["std_hz"] == pytest.approx(single / math.sqrt(5), rel=0.3)
    assert "no crossing times" not in err
    # the table, and the files
    out_dir = tmp_path / "bf"
    code, out, _ = _run(["bridge-frequency", files[0], "--exit-time", "6", "--out", str(out_dir)], capsys)
    assert code == 0 and "free-decay-fit" in out and "ssi-cov" in out and "half-power" in out
    assert json.loads((out_dir / "bridge_frequency.json").read_text())["f1_hz"] == pytest.approx(
        18.6, rel=0.003
    )
    assert (out_dir / "bridge_spectrum.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_session_crossings(tmp_path, capsys):
    fs = 300.0
    t1, a1, _ = bridge_record(fs, 3.05, 0.02, free_s=4.0, seed=11, t0=500.0)
    t2, a2, _ = bridge_record(fs, 3.05, 0.02, free_s=3.0, seed=12, t0=t1[-1] + 1 / fs - 1.0)
    f = _write(tmp_path / "bridge_acc.csv", np.concatenate([t1, t2]), np.concatenate([a1, a2]))
    off2 = t2[0] - t1[0] + 500.0
    session = tmp_path / "pre"
    session.mkdir()
    crossings = [{"t_enter": 502.0, "t_exit": 506.0}, {"t_enter": off2 + 2.0, "t_exit": off2 + 6.0}]
    (session / "summary.json").write_text(json.dumps({"crossings": crossings}))
    code, out, err = _run(["bridge-frequency", f, "--session", str(session), "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert [r["record"].endswith(f"#{k}") for k, r in enumerate(doc["records"], 1)] == [True, True]
    first = doc["records"][0]
    assert first["free_segment_s"][0] >= 506.0 and first["free_segment_s"][1] < off2 + 2.0
    assert doc["f1_hz"] == pytest.approx(3.05, rel=0.003)
    assert doc["damping"] == pytest.approx(0.02, rel=0.2)


def test_cli_without_times_says_so(tmp_path, capsys):
    t, az, _ = bridge_record(300.0, 3.05, 0.0, free_s=4.0, seed=13)
    f = _write(tmp_path / "b.csv", t, az)
    code, out, err = _run(["bridge-frequency", f, "--json"], capsys)
    assert code == 0, err  # an undamped record is not an error
    assert "no crossing times" in err
    assert json.loads(out)["f1_hz"] == pytest.approx(3.05, rel=0.003)


def test_cli_vehicle_shift(tmp_path, capsys):
    t, az, _ = bridge_record(300.0, 3.05, 0.02, free_s=2.0, seed=14)
    f = _write(tmp_path / "b.csv", t, az)
    from vbisi.cli.commands import _preset_text

    sc = tmp_path / "paper.toml"
    sc.write_text(_preset_text("paper"))
    code, out, err = _run(
        ["bridge-frequency", f, "--exit-time", "6", "--scenario", str(sc), "--json"], capsys
    )
    assert code == 0, err
    shift = json.loads(out)["vehicle_shift"]
    assert shift["coupled_midspan_hz"] < shift["bridge_alone_hz"]
    assert shift["predicted_forced_hz"] == pytest.approx(
        json.loads(out)["f1_hz"] * shift["ratio_crossing_mean"]
    )


@pytest.mark.parametrize(
    ("extra", "fragments"),
    [
        (["--exit-time", "100"], ["--exit-time", "outside the record"]),
        (["--exit-time", "6", "7"], ["--enter-time", "entry times"]),
        (["--exit-time", "6", "7", "--enter-time", "2", "6.3"], ["--exit-time", "0.5 s"]),
        (["--enter-time", "2"], ["--enter-time", "needs --exit-time"]),
        (["--session", "NOPE"], ["summary.json", "not found"]),
        (["--free-duration", "-1", "--exit-time", "6"], ["--free-duration"]),
    ],
)
def test_cli_bad_times(tmp_path, capsys, extra, fragments):
    t, az, _ = bridge_record(300.0, 3.05, 0.02, free_s=2.0, seed=15)
    f = _write(tmp_path / "b.csv", t, az)
    extra = [str(tmp_path / e) if e == "NOPE" else e for e in extra]
    out_dir = tmp_path / "never"
    code, _, err = _run(["bridge-frequency", f, *extra, "--out", str(out_dir)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for frag in fragments:
        assert frag in lines[0], lines[0]
    assert not out_dir.exists()
