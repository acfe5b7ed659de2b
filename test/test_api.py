"""The package's public API (pea_stage.__all__): every name resolves to the attribute of
the module pea_stage.API names, and ``import pea_stage`` stays cheap (it imports none
of them, nor numpy, rclpy or numba: the nodes import the package too)."""

import importlib
import subprocess
import sys
from pathlib import Path

import pytest

import pea_stage

ROOT = Path(__file__).resolve().parents[1]


def test_all_is_the_table():
    assert pea_stage.__all__ == ["__version__", *pea_stage.API]
    assert len(set(pea_stage.__all__)) == len(pea_stage.__all__)


@pytest.mark.parametrize("name", sorted(pea_stage.API))
def test_each_name_is_its_modules_attribute(name):
    module, attribute = pea_stage.API[name]
    assert getattr(pea_stage, name) is getattr(importlib.import_module(module), attribute)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        pea_stage.no_such_name  # noqa: B018
    assert "load_stage" in dir(pea_stage)


def test_importing_the_package_loads_nothing_heavy():
    probe = ("import sys, pea_stage\n"
             "print(sorted(m for m in sys.modules if m.startswith('pea_stage.')"
             " or m.split('.')[0] in ('numpy', 'rclpy', 'numba', 'yaml')))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
