"""numba's disk cache keyed by the compiled sources (pea_stage.core.jit.keyed_cache_dir)."""

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pea_stage.core.jit import COMPILED_SOURCES, HAVE_NUMBA, keyed_cache_dir

PACKAGE = Path(__file__).resolve().parent.parent / "pea_stage"


def copy_of_jit(root: Path):
    """pea_stage's compiled sources copied under ``root``, and the copy's jit module."""
    for folder in COMPILED_SOURCES:
        shutil.copytree(PACKAGE / folder, root / folder,
                        ignore=shutil.ignore_patterns("__pycache__"))
    spec = importlib.util.spec_from_file_location("jit_copy", root / "core" / "jit.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_change_of_any_compiled_source_moves_the_cache(tmp_path):
    jit = copy_of_jit(tmp_path / "pea_stage")
    first = jit.keyed_cache_dir()
    assert first == jit.keyed_cache_dir()  # the same sources, the same folder
    assert first.parent == tmp_path / "pea_stage" / "__pycache__"
    assert first.name.startswith("numba-")
    kernel = tmp_path / "pea_stage" / "core" / "kernels" / "robust.py"
    kernel.write_text(kernel.read_text() + "\n# a changed kernel\n")
    changed = jit.keyed_cache_dir()
    assert changed != first  # a driver in an unchanged file no longer finds the old code
    driver = tmp_path / "pea_stage" / "backends" / "fastloop_kernels.py"
    driver.write_text(driver.read_text() + "\n")
    assert jit.keyed_cache_dir() not in (first, changed)


def test_an_unwritable_package_caches_in_the_users_cache(tmp_path, monkeypatch):
    jit = copy_of_jit(tmp_path / "pea_stage")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "user"))
    monkeypatch.setattr(os, "access", lambda path, mode: False)
    assert jit.keyed_cache_dir().parent == tmp_path / "user" / "pea_stage"


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed")
@pytest.mark.parametrize("preset", [None, "given"])
def test_numba_is_pointed_at_the_keyed_cache_unless_the_user_chose_one(tmp_path, preset):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    if preset:
        env["NUMBA_CACHE_DIR"] = str(tmp_path / preset)
    env["PYTHONPATH"] = str(PACKAGE.parent) + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run(
        [sys.executable, "-c", "from pea_stage.core.jit import numba_module\n"
         "print(numba_module().config.CACHE_DIR)"],
        env=env, capture_output=True, text=True, timeout=120, check=True).stdout.strip()
    assert out == (str(tmp_path / preset) if preset else str(keyed_cache_dir()))
