"""The package-level API (vbisi.api) against the command line, and quick-command imports.

Issue 14: one public API with the CLI's defaults (the same result from both on the same noisy
run), everything the package docstring names exported, ``vbisi.simulate`` and
``vbisi.identify`` plain functions of :mod:`vbisi.api`, and a parser that imports no
numerical module (``vbisi --help`` must not load SciPy, numba or matplotlib).
"""

from __future__ import annotations

import inspect
import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import OptimizeResult

import vbisi
from vbisi.cli.commands import main
from vbisi.io.config import METHOD_DEFAULTS

HEAVY = ("scipy", "numba", "matplotlib")
HEAVY_VBISI = (
    "vbisi.experiments.bench",
    "vbisi.model.bridge",
    "vbisi.inverse.compiled",
    "vbisi.inverse.identify",
    "vbisi.inverse.kalman",
    "vbisi.model.integration",
    "vbisi.inverse.objective",
    "vbisi.model.road",
    "vbisi.inverse.signals",
    "vbisi.model.simulation",
)


def _modules_after(code: str) -> set[str]:
    """sys.modules after running ``code`` in a fresh interpreter."""
    snippet = f"import contextlib, io, json, sys\n{code}\nprint('@@' + json.dumps(sorted(sys.modules)))\n"
    out = subprocess.run([sys.executable, "-c", snippet], capture_output=True, text=True, check=True)
    line = next(x for x in out.stdout.splitlines() if x.startswith("@@"))
    return set(json.loads(line[2:]))


def _heavy(mods: set[str]) -> list[str]:
    return sorted(m for m in mods if m.split(".")[0] in HEAVY or m in HEAVY_VBISI)


@pytest.mark.parametrize(
    "argv",
    [["--help"], ["scenario"], ["simulate", "--help"], ["identify", "--help"], ["bench", "--help"]],
)
def test_parser_imports_no_numerical_module(argv):
    code = (
        "from vbisi.cli.commands import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    rc = main({argv!r})\n"
        "assert rc == 0, rc\n"
    )
    assert _heavy(_modules_after(code)) == []


def test_import_vbisi_is_light_and_names_load_on_use():
    assert _heavy(_modules_after("import vbisi")) == []
    mods = _modules_after("import vbisi\nvbisi.HalfCar\n")
    assert "vbisi.model.params" in mods and "numba" not in mods


def test_docstring_names_are_exported():
    names = set(re.findall(r":(?:func|class):`~?(?:vbisi\.)?([A-Za-z_][A-Za-z_0-9]*)`", vbisi.__doc__))
    assert {"simulate", "identify", "iso8608_profile", "RoadProfile", "smooth_road"} <= names
    missing = [n for n in sorted(names) if not hasattr(vbisi, n)]
    assert missing == []
    for name in vbisi.__all__:
        assert getattr(vbisi, name) is not None


def test_simulate_and_identify_are_plain_functions_of_the_api():
    from vbisi import api
    from vbisi.inverse.identify import identify as core_identify
    from vbisi.model.simulation import simulate as core_simulate

    assert vbisi.simulate is api.simulate and inspect.isfunction(vbisi.simulate)
    assert vbisi.identify is api.identify and inspect.isfunction(vbisi.identify)
    assert inspect.isfunction(core_simulate) and inspect.isfunction(core_identify)
    crossing = vbisi.simulate(preset="paper")
    assert crossing.result.t.size == 5045
    assert crossing.measurement().acc.shape == (5045, 4)


def test_core_defaults_are_the_command_lines():
    from vbisi.inverse.identify import identify
    from vbisi.inverse.objective import Objective

    fields = Objective.__dataclass_fields__
    assert fields["highpass_hz"].default == METHOD_DEFAULTS["highpass_hz"] == 2.0
    assert fields["lowpass_per_m"].default == METHOD_DEFAULTS["lowpass_per_m"] == 3.0
    assert fields["detrend_degree"].default == METHOD_DEFAULTS["detrend_degree"]
    sig = inspect.signature(identify).parameters
    assert sig["prior_sigma"].default.to_dict() == METHOD_DEFAULTS["prior_sigma"]
    assert METHOD_DEFAULTS["prior_sigma"] == {
        "vehicle": 0.25, "mass": 0.2, "damping": 0.7, "stiffness": 0.3, "element": 0.1,
        "tyre_damping": 0.7,
    }  # fmt: skip
    assert sig["noise_rms"].default == METHOD_DEFAULTS["noise_rms"]
    assert sig["optimizer"].default == METHOD_DEFAULTS["optimizer"]
    assert sig["max_evaluations"].default == METHOD_DEFAULTS["max_evaluations"]


def _noisy_scenario() -> dict:
    sc = tomllib.loads((Path(vbisi.__file__).parent / "presets" / "paper.toml").read_text("utf-8"))
    # the paper's noise: sqrt of Table 3's R for the acceleration channels
    sc["run"]["noise_rms"] = [float(np.sqrt(r)) for r in (4.5e-3, 5.2e-3, 3.34e-3, 3.34e-3)]
    sc["run"]["noise_seed"] = 3
    return sc


@pytest.fixture(scope="module")
def noisy_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("noisy")
    crossing = vbisi.simulate(_noisy_scenario(), out=out, prior_seed=4)
    assert crossing.acc.std(axis=0)[2] > 0
    return out


def test_api_and_cli_give_the_same_result_on_a_noisy_run(noisy_run, tmp_path):
    run, config = noisy_run / "run.csv", noisy_run / "identification.toml"
    assert (
        main(["identify", str(run), "--config", str(config), "--out", str(tmp_path / "cli"), "--quiet"]) == 0
    )
    cli = json.loads((tmp_path / "cli" / "result.json").read_text())
    api = vbisi.identify(run, config)
    assert isinstance(api, OptimizeResult)
    assert api.success == cli["converged"] and api.nfev == cli["evaluations"]
    np.testing.assert_allclose([api.params[k] for k in cli["parameters"]], list(cli["parameters"].values()),
                               rtol=1e-12)  # fmt: skip
    np.testing.assert_allclose(api.frequencies_hz, cli["bridge_frequencies_hz"], rtol=1e-12)
    # the same from a dict config and an in-memory measurement read from the same file
    doc = tomllib.loads(config.read_text())
    again = vbisi.identify(vbisi.read_measurement(run), doc)
    np.testing.assert_allclose(again.x, api.x, rtol=1e-12)
    # the prior was drawn, not the truth: the estimate is honest about its intervals
    truth = json.loads((noisy_run / "truth.json").read_text())
    f_true = truth["bridge_frequencies_hz"][0]
    f1 = api.uncertainty["derived"]["f1_hz"]
    lo, hi = f1["ci95"]
    assert lo <= f_true <= hi
    # (the 5 % bound on the error this test held was the old 12 % prior's pull towards a prior
    # drawn near the truth; under the default prior the promise is the interval)
    assert abs(np.log(api.frequencies_hz[0] / f_true)) <= 1.96 * f1["std_log"]


def test_simulate_writes_a_matching_identification_file(noisy_run):
    from vbisi.io.config import load_identification
    from vbisi.model.params import pack

    cfg = load_identification(noisy_run / "identification.toml")
    truth = json.loads((noisy_run / "truth.json").read_text())
    assert cfg.known.D == pytest.approx(truth["known"]["D"], rel=1e-5)
    assert cfg.known.length == truth["known"]["length"]
    sc = vbisi.load_scenario(_noisy_scenario())
    ratio = cfg.prior / pack(sc.vehicle, sc.beam)
    assert np.all(np.abs(ratio - 1) <= 0.2 + 1e-5) and np.max(np.abs(ratio - 1)) > 0.05
    assert "+-20 %" in (noisy_run / "identification.toml").read_text()


def _with_known(src: Path, dst: Path, **known) -> Path:
    text = src.read_text()
    for key, value in known.items():
        text = re.sub(rf"(?m)^{key} = [^ ]+", f"{key} = {value}", text)
    dst.write_text(text)
    return dst


@pytest.mark.parametrize(("key", "value"), [("D", "4.5"), ("length", "40.0")])
def test_identify_stops_when_the_run_does_not_fit_known(noisy_run, tmp_path, capsys, key, value):
    config = _with_known(noisy_run / "identification.toml", tmp_path / "id.toml", **{key: value})
    rc = main(["identify", str(noisy_run / "run.csv"), "--config", str(config), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and f"known.{key}" in err[0] and "id.toml" in err[0]
    assert not (tmp_path / "o").exists()
    with pytest.raises(vbisi.InputError, match=f"known.{key}"):
        vbisi.identify(noisy_run / "run.csv", config)


def test_scenario_identification_from_any_scenario_file(tmp_path, capsys):
    sc = tmp_path / "bridge40.toml"
    text = (Path(vbisi.__file__).parent / "presets" / "paper.toml").read_text("utf-8")
    sc.write_text(re.sub(r"(?m)^length = 30\.0", "length = 40.0", text))
    assert main(["scenario", "--identification", str(sc)]) == 0
    drawn = tomllib.loads(capsys.readouterr().out)
    assert drawn["known"]["length"] == 40.0
    assert main(["scenario", "--identification", str(sc), "--prior-at-truth"]) == 0
    exact = tomllib.loads(capsys.readouterr().out)
    assert exact["prior"]["ku1"] == 4.0e5 and drawn["prior"]["ku1"] != 4.0e5
    assert abs(drawn["prior"]["ku1"] / 4.0e5 - 1) <= 0.2
    assert main(["scenario", "--identification", str(sc), "--prior-seed", "1"]) == 0
    assert tomllib.loads(capsys.readouterr().out)["prior"] != drawn["prior"]


def test_json_outputs_and_python_m(noisy_run, tmp_path, capsys):
    assert main(["simulate", "--preset", "paper", "--out", str(tmp_path / "s"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["n_steps"] == 5045 and any(f.endswith("identification.toml") for f in doc["files"])
    out = subprocess.run([sys.executable, "-m", "vbisi", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.startswith("vbisi ")


def test_identify_json_and_summary_on_stdout(noisy_run, tmp_path, capsys):
    args = ["identify", str(noisy_run / "run.csv"), "--config", str(noisy_run / "identification.toml")]
    assert main([*args, "--out", str(tmp_path / "a"), "--json", "--max-evaluations", "40"]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert set(doc) >= {"parameters", "objective", "evaluations", "converged"}
    assert "first bridge frequency" in cap.err
    assert main([*args, "--out", str(tmp_path / "b"), "--max-evaluations", "40"]) == 0
    assert "first bridge frequency" in capsys.readouterr().out


def test_rng_takes_an_int_or_a_generator():
    from vbisi.model.simulation import add_noise

    a = vbisi.iso8608_profile("B", 0.0, 20.0, 5)
    b = vbisi.iso8608_profile("B", 0.0, 20.0, np.random.default_rng(5))
    np.testing.assert_array_equal(a.elevation, b.elevation)
    acc = np.zeros((10, 4))
    np.testing.assert_array_equal(add_noise(acc, 1.0, 2), add_noise(acc, 1.0, np.random.default_rng(2)))
    with pytest.raises(vbisi.InputError, match="rng"):
        vbisi.iso8608_profile("B", 0.0, 20.0, "five")


@pytest.mark.slow
def test_compiling_line_only_when_the_cache_is_cold(tmp_path):
    # An empty NUMBA_CACHE_DIR is what a fresh installation meets: the first identification
    # says it compiles, the second loads the kernels from that cache and says nothing of it;
    # the simulator compiles nothing, so never says it.
    import os

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    vbisi = [sys.executable, "-m", "vbisi"]
    sim = [*vbisi, "simulate", "--preset", "paper", "--out", str(tmp_path / "s")]
    simulated = subprocess.run(sim, capture_output=True, text=True, env=env, check=True)
    assert "compiling" not in simulated.stderr
    run, config = tmp_path / "s" / "run.csv", tmp_path / "s" / "identification.toml"
    ident = [*vbisi, "identify", str(run), "--config", str(config), "--max-evaluations", "20"]
    first = subprocess.run([*ident, "--out", str(tmp_path / "a")], capture_output=True, text=True, env=env)
    second = subprocess.run([*ident, "--out", str(tmp_path / "b")], capture_output=True, text=True, env=env)
    assert "compiling numba" in first.stderr and "first run only" in first.stderr
    assert "compiling numba" not in second.stderr
    assert any((tmp_path / "cache").rglob("*.nbi"))


def test_the_module_paths_of_release_0_1_forward_with_a_warning():
    import importlib
    import sys

    for old, new in vbisi.MOVED_MODULES.items():
        sys.modules.pop(old, None)
        with pytest.warns(DeprecationWarning, match=f"{old} is now {new}"):
            module = importlib.import_module(old)
        assert module is importlib.import_module(new)
        assert module.__spec__.name == new  # the real module keeps its own spec
    with pytest.warns(DeprecationWarning, match="vbisi.Path is now vbisi.Trajectory"):
        assert vbisi.Path is vbisi.Trajectory
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("vbisi.no_such_module")
