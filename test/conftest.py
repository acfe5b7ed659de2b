"""Fixtures shared by several test files, each made once per test session.

``colcon_workspace``: the package built with colcon into a temporary workspace
(test_colcon_build.py, test_nodes_defaults.py).
``simulate_check``: one ``simulate --check`` of the published tables, with progress
lines on its piped stderr (test_reproduction.py, test_progress.py).
``quick_reproduction``: one ``scripts/reproduce.sh --quick`` through the ROS graph
(test_recorder_replay.py); ``quick_step_10``, its recorded 6 s, 10 µm thesis step, is
also the lockstep step run of test_nodes_lockstep_step.py and the recorded step of
test_recorder_replay.py.

The marker ``wall_clock``: wall time matters to the test (a bound on it, a real-time
loop, a provoked stall, a kill, or several busy processes of its own). `make test`
(scripts/run_tests.sh) runs the marked tests one after the other in one pytest process
and every other test in a second one beside it, so a wall-clock test never shares the
machine with another: beside it runs one test that keeps about one core busy, the
condition the suite is soaked in beside a CPU hog. A plain ``pytest test`` runs them all
one after the other.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_FILES = ("package.xml", "setup.py", "setup.cfg", "resource", "pea_stage", "config")


def pytest_configure(config):
    config.addinivalue_line("markers", "wall_clock: wall time matters to the test; it never "
                                       "runs beside another such test (scripts/run_tests.sh)")


@pytest.fixture(scope="session")
def colcon_workspace(tmp_path_factory) -> Path:
    """A workspace with ``src/pea_stage`` (a copy of the package) built by colcon."""
    colcon = Path(sys.executable).with_name("colcon")
    assert colcon.exists(), "colcon-common-extensions is part of the venv"
    ws = tmp_path_factory.mktemp("ws")
    source = ws / "src" / "pea_stage"
    source.mkdir(parents=True)
    for name in PACKAGE_FILES:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, source / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(src, source / name)
    env = dict(os.environ, PATH=f"{colcon.parent}{os.pathsep}{os.environ['PATH']}")
    result = subprocess.run([str(colcon), "build", "--base-paths", "src"], cwd=ws, env=env,
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    return ws


@pytest.fixture(scope="session")
def simulate_check(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """The output directory and the completed ``python -m pea_stage.tools.simulate --check``
    (progress on a pipe: a plain line every 0.5 s however fast the machine)."""
    out = tmp_path_factory.mktemp("simulate")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               PEA_STAGE_PROGRESS_INTERVAL="0.5")
    env.pop("PEA_STAGE_PROGRESS", None)
    completed = subprocess.run(
        [sys.executable, "-m", "pea_stage.tools.simulate", "--check", "--out-dir", str(out)],
        capture_output=True, text=True, timeout=600, cwd=ROOT, env=env)
    return out, completed


@pytest.fixture(scope="session")
def quick_reproduction(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """The output directory and the completed ``scripts/reproduce.sh --quick``."""
    from nodes_support import SCRIPT_HANG_S, node_env

    out = tmp_path_factory.mktemp("quick") / "reproduce"
    completed = subprocess.run([str(ROOT / "scripts" / "reproduce.sh"), "--quick", "-o", str(out)],
                               capture_output=True, text=True, timeout=SCRIPT_HANG_S, cwd=ROOT,
                               env=dict(node_env(), PYTHON=sys.executable))  # its runs time
    # out by themselves when they stop making progress (run_experiment.sh -t)
    return out, completed


@pytest.fixture(scope="session")
def quick_step_10(quick_reproduction) -> Path:
    """The quick reproduction's 10 µm step: samples.csv, bag/ and logs (6 s, thesis)."""
    out, completed = quick_reproduction
    assert completed.returncode == 0, completed.stdout[-3000:] + completed.stderr[-3000:]
    return out / "step_10"


@pytest.fixture(scope="session")
def quick_complex(quick_reproduction) -> Path:
    """The quick reproduction's complex signal: samples.csv, bag/ and logs (1.5 s, thesis,
    from x(0) = 5 µm, x'(0) = -2 µm/s)."""
    out, completed = quick_reproduction
    assert completed.returncode == 0, completed.stdout[-3000:] + completed.stderr[-3000:]
    return out / "complex"
