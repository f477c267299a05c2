"""vbisi.base.blas: BLAS limited to one thread, and no library scan where the environment does it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from vbisi.base.blas import THREAD_VARIABLES, blas_family, pinned_by_environment

SRC = str(Path(__file__).resolve().parents[1] / "src")
ALL_VARIABLES = sorted({v for names in THREAD_VARIABLES.values() for v in names})


def _build_families() -> list[str | None]:
    """The BLAS families NumPy and SciPy were built against (their ``show_config``)."""
    import numpy
    import scipy

    return [
        blas_family(str(m.show_config(mode="dicts")["Build Dependencies"]["blas"]["name"]))
        for m in (numpy, scipy)
    ]


def _run(code: str, **env_vars: str) -> dict:
    """``code``'s last printed JSON line, run in a fresh interpreter with only ``env_vars`` set
    of the BLAS thread variables."""
    env = {k: v for k, v in os.environ.items() if k not in ALL_VARIABLES}
    env.update(env_vars)
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True, timeout=300
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(
    ("name", "family"),
    [
        ("scipy-openblas", "openblas"),
        ("openblas64", "openblas"),
        ("OpenBLAS", "openblas"),
        ("mkl-sdl", "mkl"),
        ("blis", "blis"),
        ("accelerate", "accelerate"),
        ("flexiblas", None),
        ("unknown-blas", None),
    ],
)
def test_blas_family_of_build_names(name, family):
    assert blas_family(name) == family


def test_environment_pins_only_when_every_variable_read_says_one():
    openblas = ["openblas", "openblas"]  # numpy's and scipy's
    assert pinned_by_environment(openblas, {"OPENBLAS_NUM_THREADS": "1"})
    assert pinned_by_environment(openblas, {"OMP_NUM_THREADS": "1"})
    assert pinned_by_environment(openblas, {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": " 1 "})
    assert not pinned_by_environment(openblas, {})
    assert not pinned_by_environment(openblas, {"OPENBLAS_NUM_THREADS": "2"})
    # a variable set to more than one thread anywhere in the family's list: not pinned
    assert not pinned_by_environment(openblas, {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "4"})
    # a variable of another family does not count
    assert not pinned_by_environment(openblas, {"MKL_NUM_THREADS": "1"})
    assert not pinned_by_environment(["openblas", "mkl"], {"OPENBLAS_NUM_THREADS": "1"})
    assert pinned_by_environment(["openblas", "mkl"], {"OMP_NUM_THREADS": "1"})
    assert not pinned_by_environment(["openblas", None], {"OMP_NUM_THREADS": "1"})
    assert not pinned_by_environment([], {"OMP_NUM_THREADS": "1"})


_LIMITED = """
import json, sys
import numpy
from threadpoolctl import threadpool_info
from vbisi.base.blas import limiting_needed, single_threaded

@single_threaded
def inside():
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]

print(json.dumps({"needed": limiting_needed(), "inside": inside(),
                  "outside": [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]}))
"""


def test_single_threaded_limits_blas_when_the_environment_does_not():
    out = _run(_LIMITED)
    assert out["needed"] is True
    assert out["inside"] and all(n == 1 for n in out["inside"])
    assert len(out["outside"]) == len(out["inside"])
    assert all(n >= 1 for n in out["outside"])  # restored on exit (the default, >= 1)


_SIMULATE = """
import json, sys
from dataclasses import replace
import numpy as np
from vbisi.base.blas import limiting_needed
from vbisi.model.params import PAPER_BEAM, PAPER_VEHICLE
from vbisi.model.road import iso8608_profile
from vbisi.model.simulation import constant_speed_path, simulate
from vbisi.model.vehicle import half_car

path = constant_speed_path(8.1, 2e-3, -3.0, 33.0, PAPER_VEHICLE.wheelbase)
road = iso8608_profile("A", -10.0, float(path.x[-1]) + 1.0, np.random.default_rng(1))
res = simulate(half_car(PAPER_VEHICLE), PAPER_BEAM, road, path)
print(json.dumps({"needed": limiting_needed(), "iterations": res.iterations,
                  "threadpoolctl": "threadpoolctl" in sys.modules}))
"""


@pytest.mark.parametrize("variable", ["OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"])
def test_simulate_skips_the_library_scan_where_the_environment_pins_blas(variable):
    """threadpoolctl's controller scans every loaded library (~15-20 ms, a whole simulation):
    with the BLAS pinned to one thread by the environment, simulate never imports it."""
    families = _build_families()
    if not pinned_by_environment(families, {variable: "1"}):
        pytest.skip(f"{variable} does not pin this build's BLAS ({families})")
    out = _run(_SIMULATE, **{variable: "1"})
    assert out["iterations"] >= 2
    assert out["needed"] is False
    assert out["threadpoolctl"] is False
    # and without the variable the same run does limit (so builds the controller)
    out = _run(_SIMULATE)
    assert out["needed"] is True
    assert out["threadpoolctl"] is True


def test_simulate_command_skips_the_library_scan_where_the_environment_pins_blas(tmp_path):
    """The whole `vbisi simulate --preset paper` with ``OMP_NUM_THREADS=1``: no threadpoolctl."""
    families = _build_families()
    if not pinned_by_environment(families, {"OMP_NUM_THREADS": "1"}):
        pytest.skip(f"OMP_NUM_THREADS does not pin this build's BLAS ({families})")
    code = (
        "import contextlib, io, json, runpy, sys\n"
        f"sys.argv = ['vbisi', 'simulate', '--preset', 'paper', '--out', {str(tmp_path / 's')!r}]\n"
        "with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
        "    runpy.run_module('vbisi', run_name='__main__')\n"
        "print(json.dumps({'threadpoolctl': 'threadpoolctl' in sys.modules}))"
    )
    assert _run(code, OMP_NUM_THREADS="1") == {"threadpoolctl": False}
    assert (tmp_path / "s" / "run.csv").is_file()


def _command_code(out_dir) -> str:
    return (
        "import contextlib, io, json, os, runpy, sys\n"
        f"sys.argv = ['vbisi', 'simulate', '--preset', 'paper', '--out', {str(out_dir)!r}]\n"
        "with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
        "    runpy.run_module('vbisi', run_name='__main__')\n"
        "print(json.dumps({'threadpoolctl': 'threadpoolctl' in sys.modules,\n"
        "                  'openblas': os.environ.get('OPENBLAS_NUM_THREADS')}))"
    )


def test_the_command_pins_blas_itself_unless_the_user_set_a_thread_count(tmp_path):
    """A fresh `vbisi` process with no thread variable set runs its BLAS on one thread from the
    start (so no library scan); a user's own setting is left as it is (and then limited at run time)."""
    families = _build_families()
    if not pinned_by_environment(families, {"OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}):
        pytest.skip(f"the command's pin does not cover this build's BLAS ({families})")
    assert _run(_command_code(tmp_path / "a")) == {"threadpoolctl": False, "openblas": "1"}
    assert _run(_command_code(tmp_path / "b"), OPENBLAS_NUM_THREADS="2") == {
        "threadpoolctl": True,
        "openblas": "2",
    }
    assert (tmp_path / "a" / "run.csv").is_file() and (tmp_path / "b" / "run.csv").is_file()


def test_the_pin_covers_every_blas_family_and_keeps_a_users_setting():
    from vbisi.base.blas import pin_one_thread

    env: dict[str, str] = {}
    assert not pin_one_thread(env) and env == {}  # NumPy is loaded here: too late to pin
    assert pin_one_thread(env, modules={})  # as in a fresh process, before NumPy loads
    assert pinned_by_environment(list(THREAD_VARIABLES), env)
    assert set(env) <= set(ALL_VARIABLES)
    mine = {"OMP_NUM_THREADS": "4"}
    assert not pin_one_thread(mine, modules={}) and mine == {"OMP_NUM_THREADS": "4"}
