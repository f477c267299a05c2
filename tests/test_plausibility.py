"""Physically impossible input is refused, not "converged" (issue 26, items 12, 13, 15, 17).

Dead, saturated and g-scaled runs, a residual band the run's sampling cannot carry, and
scenario / identification values orders of magnitude off (kN/m, tonnes, a 1e18 Hz bridge, a
noise beyond the run limit): exit 2 with one line naming the key or channel, nothing written.
The checks raise no false alarm on the simulator's runs nor on the independent generator's.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import vbisi
from conftest import small_scenario_text
from vbisi.cli.commands import main
from vbisi.errors import InputError
from vbisi.io.config import load_scenario, parse_identification, parse_scenario
from vbisi.io.files import write_csv
from vbisi.io.templates import identification_template

CHANNELS = ("acc_s1", "acc_s2", "acc_u1", "acc_u2")


def check_run_content(*args, **kw):
    from vbisi.model.plausibility import check_run_content as check

    check(*args, **kw)


def check_filter_band(*args, **kw):
    from vbisi.model.plausibility import check_filter_band as check

    check(*args, **kw)


def _tree(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")) if folder.exists() else []


def _run(argv) -> tuple[int, list[str]]:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main([str(a) for a in argv])
    return code, err.getvalue().splitlines()


def _refused(argv, root: Path, *needles: str) -> str:
    """Exit 2, one ``vbisi: error:`` line holding every needle, the tree under ``root`` unchanged."""
    before = _tree(root)
    code, lines = _run(argv)
    assert code == 2, (code, lines)
    assert len(lines) == 1 and lines[0].startswith("vbisi: error: "), lines
    assert "Traceback" not in lines[0]
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert _tree(root) == before
    return lines[0]


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    root = tmp_path_factory.mktemp("plausibility")
    text = small_scenario_text()
    (root / "scenario.toml").write_text(text)
    sim = root / "sim"
    assert main(["simulate", str(root / "scenario.toml"), "--out", str(sim), "--quiet"]) == 0
    sc = load_scenario(root / "scenario.toml")
    id_text = identification_template(sc.vehicle, sc.beam).replace(
        "max_evaluations = 20000", "max_evaluations = 5"
    )
    (root / "id.toml").write_text(id_text)
    cols = np.genfromtxt(sim / "run.csv", delimiter=",", names=True)
    run = {name: np.asarray(cols[name], dtype=float) for name in cols.dtype.names}
    return {"root": root, "run": run, "scenario": text, "id": id_text, "run_csv": sim / "run.csv"}


def _write_run(base, tmp_path: Path, change, name="run.csv") -> Path:
    cols = {k: v.copy() for k, v in base["run"].items()}
    change(cols)
    path = tmp_path / name
    write_csv(path, cols)
    return path


def _identify(base, tmp_path, run: Path, config: str | None = None):
    cfg = tmp_path / "id.toml"
    cfg.write_text(base["id"] if config is None else config)
    return ["identify", run, "--config", cfg, "--out", tmp_path / "out", "--quiet"]


# --------------------------------------------------------------------------------------------
# item 12: a run whose content cannot be a crossing
# --------------------------------------------------------------------------------------------


def _zero(name):
    def change(c):
        c[name][:] = 0.0

    return change


def _constant(name, value):
    def change(c):
        c[name][:] = value

    return change


def _clip(name, top: bool):
    def change(c):
        a = c[name]
        if top:
            c[name] = np.minimum(a, 0.5 * a.max())
        else:
            c[name] = np.maximum(a, 0.5 * a.min())

    return change


def _all(fn):
    def change(c):
        for ch in CHANNELS:
            c[ch] = fn(c[ch])

    return change


CONTENT = {
    **{f"dead {ch}": (_zero(ch), ch, "dead channel: all zero") for ch in CHANNELS},
    "dead logger (all four zero)": (_all(np.zeros_like), "acc_s1", "all zero"),
    "constant acc_u1": (_constant("acc_u1", 0.3), "acc_u1", "constant at 0.3"),
    "constant acc_s2 at -9.81": (_constant("acc_s2", -9.81), "acc_s2", "constant"),
    "saturated top acc_u1": (_clip("acc_u1", True), "acc_u1", "saturated"),
    "saturated bottom acc_u2": (_clip("acc_u2", False), "acc_u2", "saturated"),
    "saturated top acc_s1": (_clip("acc_s1", True), "acc_s1", "saturated"),
    "in g, up +1": (_all(lambda a: a / 9.80665 + 1.0), "acc_s1", "in g?"),
    "in g, down -1": (_all(lambda a: a / 9.80665 - 1.0), "acc_s1", "in g?"),
    "gravity included": (_all(lambda a: a + 9.80665), "acc_s1", "gravity included?"),
    "gravity included, down": (_all(lambda a: a - 9.80665), "acc_s1", "gravity included?"),
}


@pytest.mark.parametrize("label", list(CONTENT))
def test_identify_refuses_a_run_that_cannot_be_a_crossing(base, tmp_path, label):
    change, channel, needle = CONTENT[label]
    run = _write_run(base, tmp_path, change)
    _refused(_identify(base, tmp_path, run), tmp_path, str(run), f"{channel}: ", needle)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("label", ["dead acc_u1", "in g, up +1", "saturated top acc_u1"])
def test_the_python_api_refuses_it_too(base, tmp_path, label):
    change, channel, needle = CONTENT[label]
    run = _write_run(base, tmp_path, change)
    cfg = tmp_path / "id.toml"
    cfg.write_text(base["id"])
    with pytest.raises(InputError, match=needle) as err:
        vbisi.identify(run, cfg)
    assert err.value.field == channel
    # ... and an in-memory measurement (no file: the same check in make_objective)
    m = vbisi.read_measurement(run)
    with pytest.raises(InputError, match=needle):
        vbisi.identify(m, cfg, check_known=False)


def test_a_nonfinite_channel_in_memory_is_refused_naming_it():
    t = np.arange(200) * 1e-3
    x = np.column_stack([8.0 * t, 8.0 * t - 4.85])
    acc = np.random.default_rng(0).normal(0, 0.1, (200, 4))
    acc[17, 2] = np.nan
    with pytest.raises(InputError, match="row 18") as err:
        check_run_content(t, x, acc)
    assert err.value.field == "acc_u1"


# -- no false alarms --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "preset,changes",
    [
        ("paper", {}),
        ("truck", {}),
        ("paper", {"road": {"kind": "smooth"}}),
        ("paper", {"noise_rms": 0.05}),
        ("paper", {"speed": 20.0}),
    ],
)
def test_the_simulators_runs_pass_the_content_checks(preset, changes):
    from vbisi.app.workflows import simulate_scenario
    from vbisi.cli.commands import _preset_text

    data = tomllib.loads(_preset_text(preset))
    for key, value in changes.items():
        if key == "road":
            data["road"] = value
        else:
            data["run"][key] = value
    crossing = simulate_scenario(parse_scenario(data))
    m = crossing.measurement()
    check_run_content(m.t, m.x, m.acc)
    # a 16-bit logger over +-2 g quantizes the signal: its peaks repeat, yet it is no flat top
    q = 2 * 2 * 9.80665 / 2**16
    check_run_content(m.t, m.x, np.round(m.acc / q) * q)


def test_the_valid_run_is_identified(base, tmp_path):
    code, lines = _run(_identify(base, tmp_path, base["run_csv"]))
    assert code == 0, lines
    assert not any("error" in ln for ln in lines)


@pytest.mark.slow
def test_the_independent_generators_runs_pass_the_content_checks(tmp_path):
    from vbisi.app.workflows import read_measurement
    from vbisi.io.sessions import write_session
    from vbisi.model.params import Beam, HalfCar
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import synthesize_session

    truck = HalfCar(13060.0, 2.18, 2.67, 320.0, 320.0, 3e4, 3e4, 4e5, 4e5, 1.75e6, 1.75e6)
    beam = Beam(30.0, 7, 5.5e10, 1.8e4, 0.6, 2e-4)
    rng = np.random.default_rng(5)
    res = simulate_crossing(truck, beam, iso8608_profile("A", -60.0, 100.0, rng), 8.1)
    check_run_content(res.t, res.x_axles, res.zdd)
    session, _ = synthesize_session(res, truck, beam, rng)
    write_session(tmp_path / "raw", session)
    assert main(["preprocess", str(tmp_path / "raw" / "session.toml"), "--out", str(tmp_path / "pre")]) == 0
    runs = sorted((tmp_path / "pre").glob("*/run.csv"))
    assert runs
    for path in runs:
        m = read_measurement(path)
        check_run_content(m.t, m.x, m.acc)


# --------------------------------------------------------------------------------------------
# item 17: the residual band against the run's sampling
# --------------------------------------------------------------------------------------------


def _decimate(step):
    def change(c):
        for k in list(c):
            c[k] = c[k][::step]

    return change


BAND = {
    # the small scenario runs at 8.1 m/s, 500 Hz
    "highpass 200 Hz": ("highpass_hz = 2.0", "highpass_hz = 200.0", "method.highpass_hz", "<= 50 Hz"),
    "highpass 40 Hz, above lowpass*speed": (
        "highpass_hz = 2.0",
        "highpass_hz = 40.0",
        "method.highpass_hz",
        "band is empty",
    ),
    "lowpass 1e-9 /m": ("lowpass_per_m = 3.0", "lowpass_per_m = 1e-9", "method.lowpass_per_m", ">= 0.01"),
    "lowpass 0.05 /m, below the high-pass": (
        "lowpass_per_m = 3.0",
        "lowpass_per_m = 0.05",
        "method.highpass_hz",
        "band is empty",
    ),
    "lowpass 500 /m, above the Nyquist": ("lowpass_per_m = 3.0", "lowpass_per_m = 500.0", "t: ", "Nyquist"),
}


@pytest.mark.parametrize("label", list(BAND))
def test_a_band_the_run_cannot_carry_is_one_line(base, tmp_path, label):
    old, new, field, needle = BAND[label]
    assert old in base["id"]
    config = base["id"].replace(old, new)
    _refused(_identify(base, tmp_path, base["run_csv"], config), tmp_path, field, needle)


@pytest.mark.parametrize("step", [50, 25, 100])
def test_a_slowly_sampled_run_is_refused_naming_its_rate(base, tmp_path, step):
    run = _write_run(base, tmp_path, _decimate(step))  # 10, 20, 5 Hz
    line = _refused(_identify(base, tmp_path, run), tmp_path, str(run), "t: ", "Nyquist", "Hz")
    assert f"{500 / step:.4g} Hz" in line


def test_check_filter_band_names_the_needed_rate():
    check_filter_band(1e-3, 8.1, 2.0, 3.0)  # the defaults on a 1 kHz run
    check_filter_band(1e-3, 8.1, None, None)
    with pytest.raises(InputError, match=r"at least 48\.6 Hz"):
        check_filter_band(0.1, 8.1, 2.0, 3.0)


@pytest.mark.slow
@pytest.mark.parametrize("joint", [False, True])
def test_batch_fails_only_the_bad_runs_and_goes_on(base, tmp_path, joint):
    good = tmp_path / "good.csv"
    good.write_bytes(base["run_csv"].read_bytes())
    slow = _write_run(base, tmp_path, _decimate(50), "slow.csv")
    dead = _write_run(base, tmp_path, _zero("acc_u2"), "dead.csv")
    cfg = tmp_path / "id.toml"
    cfg.write_text(base["id"])
    out = tmp_path / "out"
    argv = ["batch", good, slow, dead, "--config", cfg, "--out", out, "--workers", "1", "--quiet"]
    code, lines = _run([*argv, "--joint"] if joint else argv)
    summary = json.loads((out / "summary.json").read_text())
    runs = {r["stem"]: r for r in summary["runs"]}
    assert (out / "good" / "result.json").is_file()
    assert "Nyquist" in runs["slow"]["reason"] and "dead channel" in runs["dead"]["reason"]
    assert not (out / "slow" / "result.json").exists() and not (out / "dead" / "result.json").exists()
    if joint:
        doc = json.loads((out / "joint" / "result.json").read_text())
        assert doc["joint"]["n_runs"] == 1 and doc["run"] == [str(good)]
    assert code == 3, lines  # docs/interface.md: 3 when some runs failed


# --------------------------------------------------------------------------------------------
# item 13 and 15: identification values orders of magnitude off
# --------------------------------------------------------------------------------------------


def _ident(text: str, **prior) -> dict:
    doc = tomllib.loads(text)
    for key, value in prior.items():
        section, name = key.split("__")
        doc[section][name] = value
    return doc


IDENT = {
    "ku1 in kN/m": ({"prior__ku1": 400.0}, "prior.ku1", "kN/m?"),
    "ku2 in kN/m": ({"prior__ku2": 400.0}, "prior.ku2", "kN/m?"),
    "ks1 in kN/m": ({"prior__ks1": 4.0}, "prior.ks1", "kN/m?"),
    "mu2 in tonnes": ({"prior__mu2": 0.032}, "prior.mu2", "tonnes?"),
    "rhoA 1e-30": ({"prior__rhoA": 1e-30}, "prior.rhoA", "10..1e+06 kg/m"),
    "rhoA in t/m": ({"prior__rhoA": 1.8}, "prior.rhoA", "t/m?"),
    "EI in MN m^2": ({"prior__EI": 55.0}, "prior.EI", "kN m^2 or MN m^2?"),
    "EI in kN m^2: a 0.1 Hz bridge": ({"prior__EI": 5.5e5}, "prior.EI", "first frequency"),
    "a 1e4 Hz bridge": ({"prior__EI": 1e14, "prior__rhoA": 10.0}, "prior.EI", "first frequency"),
    "span in mm": ({"known__length": 10000.0}, "known.length", "in mm?"),
    "wheelbase in mm": ({"known__D": 4850.0, "prior__d1": 2180.0}, "known.D", "in mm?"),
    "prior_sigma 0": ({"method__prior_sigma": 0}, "method.prior_sigma", 'prior_sigma = "none"'),
    "prior_sigma 0.0": ({"method__prior_sigma": 0.0}, "method.prior_sigma", 'prior_sigma = "none"'),
    "prior_sigma -0.1": ({"method__prior_sigma": -0.1}, "method.prior_sigma", "> 0"),
    "highpass 200 Hz": ({"method__highpass_hz": 200.0}, "method.highpass_hz", "<= 50"),
    "lowpass 1e-9": ({"method__lowpass_per_m": 1e-9}, "method.lowpass_per_m", ">= 0.01"),
}


@pytest.mark.parametrize("label", list(IDENT))
def test_identification_values_off_by_a_unit_are_refused(base, label):
    changes, field, needle = IDENT[label]
    doc = _ident(base["id"], **changes)
    with pytest.raises(InputError) as err:
        parse_identification(doc, "id.toml")
    assert f"id.toml: {field}: " in str(err.value) and needle in str(err.value), str(err.value)


@pytest.mark.parametrize("label", ["ku1 in kN/m", "prior_sigma 0", "rhoA 1e-30"])
def test_identify_says_so_in_one_line(base, tmp_path, label):
    changes, field, needle = IDENT[label]
    doc = _ident(base["id"], **changes)
    lines = []
    for section, table in doc.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {_toml(v)}" for k, v in table.items()]
    config = "\n".join(lines) + "\n"
    _refused(_identify(base, tmp_path, base["run_csv"], config), tmp_path, f"{field}: ", needle)


def _toml(value) -> str:
    """A TOML value: JSON's spelling, an inline table for a table (the template's prior_sigma)."""
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"
    return json.dumps(value)


def test_no_prior_is_still_spelled_none(base):
    for value in ("none", False):
        cfg = parse_identification(_ident(base["id"], method__prior_sigma=value), "id.toml")
        assert cfg.method["prior_sigma"] is None
    assert (
        parse_identification(_ident(base["id"], method__prior_sigma=0.5), "id.toml").method["prior_sigma"]
        == 0.5
    )


def test_an_identification_config_built_in_python_is_checked(base, tmp_path):
    cfg = parse_identification(tomllib.loads(base["id"]), "id.toml")
    prior = cfg.prior.copy()
    prior[7] = 400.0  # ku1 in kN/m
    bad = dataclasses.replace(cfg, prior=prior)
    with pytest.raises(InputError, match="kN/m"):
        vbisi.identify(base["run_csv"], bad)


# --------------------------------------------------------------------------------------------
# items 13 and 15: scenario values (vbisi simulate and vbisi.simulate)
# --------------------------------------------------------------------------------------------

SCENARIO = {
    "ku1 in kN/m": ("ku1 = 4.0e5", "ku1 = 400.0", "vehicle.ku1", "kN/m?"),
    "ku2 in kN/m": ("ku2 = 4.0e5", "ku2 = 400.0", "vehicle.ku2", "kN/m?"),
    "ks2 in kN/m": ("ks2 = 4.0e3", "ks2 = 4.0", "vehicle.ks2", "kN/m?"),
    "ms 0.5 kg": ("ms = 13060.0", "ms = 0.5", "vehicle.ms", "tonnes?"),
    "d1 in mm": ("d1 = 2.18", "d1 = 2180.0", "vehicle.d1", "in mm?"),
    "rhoA 1e-30": ("rhoA = 1.8e4", "rhoA = 1e-30", "bridge.rhoA", "kg/m"),
    "EI 1e-3": ("EI = 5.5e10", "EI = 1e-3", "bridge.EI", "N m^2"),
    "a 2000 Hz bridge": ("rhoA = 1.8e4", "rhoA = 20.0", "bridge.EI", "first frequency"),
    "speed in km/h": ("speed = 8.1", "speed = 150.0", "run.speed", "km/h?"),
    "noise 1e6": ("noise_rms = 0.0", "noise_rms = 1e6", "run.noise_rms", "50 g run limit"),
    "noise 60 on one channel": (
        "noise_rms = 0.0",
        "noise_rms = [0.0, 0.0, 60.0, 0.0]",
        "run.noise_rms",
        "<= 50",
    ),
}


@pytest.mark.parametrize("label", list(SCENARIO))
def test_simulate_refuses_impossible_scenario_values(base, tmp_path, label):
    old, new, field, needle = SCENARIO[label]
    text = small_scenario_text()
    assert old in text
    scenario = tmp_path / "s.toml"
    scenario.write_text(text.replace(old, new))
    _refused(["simulate", scenario, "--out", tmp_path / "sim", "--quiet"], tmp_path, f"{field}: ", needle)


def test_a_body_mass_in_tonnes_is_warned_about(tmp_path):
    # ms = 13.06 t with axles in kg: a 653 kg vehicle, possible, but most likely a unit slip
    scenario = tmp_path / "s.toml"
    scenario.write_text(small_scenario_text(**{"ms = 13060.0": "ms = 13.06"}))
    code, lines = _run(["simulate", scenario, "--out", tmp_path / "sim", "--quiet"])
    assert code == 0
    assert len(lines) == 1 and lines[0].startswith("vbisi: warning: vehicle.ms") and "tonnes" in lines[0]


def test_valid_scenarios_simulate_without_a_warning(tmp_path):
    for i, text in enumerate(
        [small_scenario_text(), small_scenario_text(**{"noise_rms = 0.0": "noise_rms = 0.5"})]
    ):
        scenario = tmp_path / f"s{i}.toml"
        scenario.write_text(text)
        code, lines = _run(["simulate", scenario, "--out", tmp_path / f"sim{i}", "--quiet"])
        assert code == 0 and lines == []


def test_the_python_simulate_checks_a_scenario_object(base):
    sc = parse_scenario(tomllib.loads(base["scenario"]))
    bad = dataclasses.replace(sc, beam=dataclasses.replace(sc.beam, rhoA=1e-30))
    with pytest.raises(InputError, match="rhoA"):
        vbisi.simulate(bad)


def test_a_simulated_run_beyond_the_run_limit_is_refused_before_writing(tmp_path, monkeypatch):
    import vbisi.io.files

    monkeypatch.setattr(vbisi.io.files, "ACC_LIMIT", 0.01)  # every real run exceeds 1 cm/s^2
    scenario = tmp_path / "s.toml"
    scenario.write_text(small_scenario_text(**{"noise_rms = 0.0": "noise_rms = 0.001"}))
    _refused(
        ["simulate", scenario, "--out", tmp_path / "sim", "--quiet"], tmp_path, "run.noise_rms: ", "run limit"
    )


# -- properties of the content checks ----------------------------------------------------------

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

PROPS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _signals(seed: int, n: int, scale: float, mean: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 2e-3
    x = np.column_stack([8.0 * t - 6.0, 8.0 * t - 10.85])
    # coloured (a random walk smoothed) plus white: a vehicle's accelerations at any level
    acc = np.cumsum(rng.normal(0, 1, (n, 4)), axis=0)
    acc -= np.linspace(acc[0], acc[-1], n)
    acc -= acc.mean(axis=0)  # about static equilibrium, as run.csv holds them
    acc = acc / acc.std(axis=0) * scale + rng.normal(0, 0.1 * scale, (n, 4)) + mean
    return t, x, acc


@PROPS
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(200, 4000),
    scale=st.floats(1e-4, 30.0),
    mean=st.floats(-0.5, 0.5),
    bits=st.sampled_from([None, 12, 16, 24]),
)
def test_live_signals_raise_no_alarm(seed, n, scale, mean, bits):
    t, x, acc = _signals(seed, n, scale, mean * min(scale, 1.0))
    if bits is not None:  # a logger's quantization over +-2 g, when it resolves the signal
        q = 4 * 9.80665 / 2**bits
        if q < 0.05 * scale:
            acc = np.round(acc / q) * q
    check_run_content(t, x, acc)


@PROPS
@given(seed=st.integers(0, 2**31), channel=st.integers(0, 3), value=st.floats(-100.0, 100.0))
def test_a_constant_channel_is_always_dead(seed, channel, value):
    t, x, acc = _signals(seed, 500, 0.3, 0.0)
    acc[:, channel] = value
    with pytest.raises(InputError, match="dead channel") as err:
        check_run_content(t, x, acc)
    assert err.value.field == CHANNELS[channel]


@PROPS
@given(
    seed=st.integers(0, 2**31),
    channel=st.integers(0, 3),
    fraction=st.floats(0.02, 0.3),
    top=st.booleans(),
)
def test_a_clipped_channel_is_saturated(seed, channel, fraction, top):
    t, x, acc = _signals(seed, 2000, 0.5, 0.0)
    a = acc[:, channel]
    # a sensor whose range the crossing exceeded for a fraction of its samples
    level = np.quantile(a, 1 - fraction if top else fraction)
    acc[:, channel] = np.minimum(a, level) if top else np.maximum(a, level)
    with pytest.raises(InputError, match="saturated") as err:
        check_run_content(t, x, acc)
    assert err.value.field == CHANNELS[channel]


@PROPS
@given(seed=st.integers(0, 2**31), scale=st.floats(1e-3, 2.0), sign=st.sampled_from([1.0, -1.0]))
def test_a_run_in_g_is_named(seed, scale, sign):
    t, x, acc = _signals(seed, 1000, scale, 0.0)
    with pytest.raises(InputError, match=r"in g\?"):
        check_run_content(t, x, acc / 9.80665 + sign)


def test_an_identified_f1_far_off_the_prior_is_warned_about(base, tmp_path):
    # a prior EI 20 times too low (f1 4.5 times too low) and no prior weight: the data win
    doc = tomllib.loads(base["id"])
    ei = doc["prior"]["EI"]
    doc["prior"]["EI"] = [v / 20.0 for v in ei] if isinstance(ei, list) else ei / 20.0
    doc["method"].update(prior_sigma="none", max_evaluations=2000)
    lines = []
    for section, table in doc.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in table.items()]
    code, err = _run(_identify(base, tmp_path, base["run_csv"], "\n".join(lines) + "\n"))
    assert code == 0, err
    assert len(err) == 1 and err[0].startswith("vbisi: warning: f1: ") and "not g?" in err[0], err


@pytest.mark.parametrize(
    "prior,f1,warned", [(3.0, 3.3, False), (3.0, 9.5, True), (3.0, 0.9, True), (3.0, 2.0, False)]
)
def test_f1_prior_warning_ratio(prior, f1, warned):
    from vbisi.model.plausibility import f1_prior_warning

    assert (f1_prior_warning(prior, f1) is not None) == warned
