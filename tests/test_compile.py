"""numba's cache folder: vbisi gives numba a writable one when neither of numba's own is."""

import os
import tempfile

import pytest
from numba.core import config

from vbisi.base.numba_cache import ensure_writable_cache


@pytest.fixture
def restore_cache_dir():
    old = config.CACHE_DIR
    yield
    config.CACHE_DIR = old


def test_unwritable_package_and_user_folders_get_a_temporary_cache(tmp_path, monkeypatch, restore_cache_dir):
    monkeypatch.setattr(config, "CACHE_DIR", "")
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    # A folder below a regular file cannot be created, not even by root.
    found = ensure_writable_cache(str(blocker / "pkg" / "__pycache__"), str(blocker / "user"))
    assert found is not None
    assert os.path.dirname(found) == tempfile.gettempdir()
    assert config.CACHE_DIR == found
    assert os.path.isdir(found)


@pytest.mark.parametrize("writable", ["package", "user"])
def test_a_writable_folder_of_numba_own_is_kept(tmp_path, monkeypatch, restore_cache_dir, writable):
    monkeypatch.setattr(config, "CACHE_DIR", "")
    blocked = str((tmp_path / "a-file") / "x")
    (tmp_path / "a-file").write_text("")
    ok = str(tmp_path / "ok")
    pkg, user = (ok, blocked) if writable == "package" else (blocked, ok)
    assert ensure_writable_cache(pkg, user) is None
    assert config.CACHE_DIR == ""


def test_numba_cache_dir_set_by_the_user_is_kept(tmp_path, monkeypatch, restore_cache_dir):
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "mine"))
    blocked = str(tmp_path / "f" / "x")
    (tmp_path / "f").write_text("")
    assert ensure_writable_cache(blocked, blocked) is None
    assert config.CACHE_DIR == str(tmp_path / "mine")


def test_cold_check_names_single_kernels(tmp_path):
    # After a simulation in an empty cache the compiled residual (never called) reads cold, and
    # so does the Kalman module: what lets `vbisi demo` say "compiling" only when it will.
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    sim = [sys.executable, "-m", "vbisi", "simulate", "--preset", "paper", "--out", str(tmp_path / "s")]
    subprocess.run(sim, capture_output=True, env=env, check=True)
    code = (
        "from vbisi.base.numba_cache import cache_is_cold; "
        "from vbisi.cli.commands import _IDENTIFY_KERNELS as S; "
        "print(cache_is_cold(S), cache_is_cold(['vbisi.inverse.kalman']))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.split() == ["True", "True"]


def test_simulate_command_loads_no_compiler(tmp_path):
    """`vbisi simulate` runs without numba: a fresh process would pay its ~0.2 s start-up."""
    import subprocess
    import sys

    code = (
        "import runpy, sys; "
        f"sys.argv = ['vbisi', 'simulate', '--preset', 'paper', '--out', {str(tmp_path / 's')!r}]\n"
        "try:\n    runpy.run_module('vbisi', run_name='__main__')\nexcept SystemExit:\n    pass\n"
        "print('numba' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split()[-1] == "False", out.stdout + out.stderr
    assert (tmp_path / "s" / "run.csv").is_file()


def test_cached_kernels_are_dropped_when_a_module_they_call_changes(tmp_path):
    """numba keys a cache on the kernel's own file: an edit to a module it calls must drop it."""
    from vbisi.base.numba_cache import drop_stale_kernels

    mod, dep, cache = tmp_path / "fast.py", tmp_path / "newmark.py", tmp_path / "__pycache__"
    mod.write_text("x = 1\n")
    dep.write_text("def f(): return 1\n")
    cache.mkdir()
    kernels = [cache / "fast.kernel-10.py311.nbi", cache / "fast.kernel-10.py311.1.nbc"]
    other = cache / "newmark.f-1.py311.nbi"
    for p in [*kernels, other]:
        p.write_bytes(b"cached")
    # no stamp yet: whatever is cached may predate it, so it goes
    assert drop_stale_kernels(str(mod), [str(dep)]) is True
    assert not any(p.exists() for p in kernels) and other.exists()
    for p in kernels:
        p.write_bytes(b"recompiled")
    assert drop_stale_kernels(str(mod), [str(dep)]) is False  # unchanged: kept
    assert all(p.exists() for p in kernels)
    dep.write_text("def f(): return 2\n")  # edited alone
    assert drop_stale_kernels(str(mod), [str(dep)]) is True
    assert not any(p.exists() for p in kernels) and other.exists()
