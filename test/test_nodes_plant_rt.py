"""The plant's real-time options (rt.*): applied in the loop's thread at start, each
outcome logged (a refused one as a warning, never fatal) and shown in /diagnostics; a
malformed value refuses to start (exit 2, expected vs found)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from nodes_support import ROOT, node_env, stop, wait_for_line
from test_nodes_plant_backends import REALTIME, WAIT_S, Rig, plant, wait_until

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)


def test_each_rt_option_is_applied_or_refused_and_reported(tmp_path):
    ns = "/pb_rt"
    rig = Rig(ns)
    log = tmp_path / "plant.log"
    # CPU 4095 does not exist: refused, and the node runs on (quoted: a string, not 4095)
    node = plant(ns, log, *REALTIME, "-p", "rt.cpu_affinity:='4095'", "-p", "rt.gc:=freeze",
                 "-p", "rt.lock_memory:=true", "-p", "rt.sched_fifo_priority:=1")
    try:
        assert wait_for_line(log, "started", 60), log.read_text()
        text = log.read_text()
        assert "rt option cpu_affinity = 4095: REFUSED (CPU 4095 not available" in text
        assert "rt option gc = freeze: applied" in text
        for option in ("sched_fifo_priority = 1", "lock_memory = true"):
            line = next(l for l in text.splitlines() if f"rt option {option}:" in l)
            # applied (a privileged host) or refused as a warning (no privilege)
            assert ("[INFO]" in line and "applied" in line) or \
                ("[WARN]" in line and "REFUSED" in line), line
        assert text.index("rt option") < text.index("started")  # before the loop runs
        # the first backend status can go out before the options are applied (a safety
        # transition during configure publishes one at once): wait for one that has them
        values = wait_until(lambda: (s := rig.backend_status()) and "rt.gc" in s[2] and s[2],
                            what="diagnostics with the rt options")
        assert values["rt.cpu_affinity"].startswith("REFUSED: 4095 (CPU 4095 not available")
        assert values["rt.gc"].startswith("applied: freeze")
        assert {"rt.sched_fifo_priority", "rt.lock_memory"} <= set(values)
        assert rig.listener.wait(lambda: len(rig.states) > 10, WAIT_S)  # the loop runs
    finally:
        rig.close()
        assert stop(node) == 0, log.read_text()


def test_without_rt_options_nothing_is_applied_or_reported(tmp_path):
    ns = "/pb_rt_none"
    rig = Rig(ns)
    log = tmp_path / "plant.log"
    node = plant(ns, log, *REALTIME)
    try:
        assert wait_for_line(log, "started", 60), log.read_text()
        assert "rt option" not in log.read_text()
        values = wait_until(lambda: (s := rig.backend_status()) and s[2], what="diagnostics")
        assert not [key for key in values if key.startswith("rt.")]
    finally:
        rig.close()
        assert stop(node) == 0, log.read_text()


def test_a_malformed_cpu_list_refuses_to_start():
    result = subprocess.run(
        [sys.executable, "-m", "pea_stage.nodes.plant", "--ros-args", "-p", "timing:=realtime",
         "-p", "rate_hz:=200.0", "-p", "rt.cpu_affinity:=one"],
        cwd=ROOT, env=node_env(), capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "parameter rt.cpu_affinity = 'one' is invalid: allowed CPU numbers such as '1' or " \
           "'0,2-3' (empty: off)" in result.stderr
