"""Real-time options: applied when asked, refused with a reason, never fatal.

Each case runs in its own interpreter: the options change the process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pea_stage.core.errors import ParameterError
from pea_stage.nodes.rt_options import apply_options, check_options

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import gc, json, os, sys
from pea_stage.nodes.rt_options import apply_options
before = {"policy": os.sched_getscheduler(0), "cpus": sorted(os.sched_getaffinity(0))}
outcomes = apply_options(**json.loads(sys.argv[1]))
after = {"policy": os.sched_getscheduler(0), "cpus": sorted(os.sched_getaffinity(0)),
         "gc_enabled": gc.isenabled(), "frozen": gc.get_freeze_count(),
         "locked_kb": int([l.split()[1] for l in open("/proc/self/status")
                           if l.startswith("VmLck:")][0])}
print(json.dumps({"before": before, "after": after,
                  "outcomes": [o._asdict() for o in outcomes],
                  "lines": [o.line() for o in outcomes]}))
"""


def probe(**options) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-c", PROBE, json.dumps(options)], env=env,
                          capture_output=True, text=True, timeout=60, check=True)
    return json.loads(done.stdout)


def test_nothing_asked_nothing_done():
    result = probe()
    assert result["outcomes"] == []
    assert result["after"]["policy"] == result["before"]["policy"]
    assert result["after"]["cpus"] == result["before"]["cpus"]
    assert result["after"]["gc_enabled"] is True


def test_affinity_to_one_allowed_cpu():
    cpu = min(os.sched_getaffinity(0))
    result = probe(cpu_affinity=[cpu])
    (outcome,) = result["outcomes"]
    assert outcome["applied"], outcome
    assert result["after"]["cpus"] == [cpu]


def test_affinity_to_a_missing_cpu_is_refused_and_changes_nothing():
    result = probe(cpu_affinity=[4095])
    (outcome,) = result["outcomes"]
    assert not outcome["applied"]
    assert "CPU 4095 not available" in outcome["detail"]
    assert "REFUSED" in result["lines"][0]
    assert result["after"]["cpus"] == result["before"]["cpus"]


def test_sched_fifo_is_applied_or_refused_for_want_of_privilege():
    result = probe(sched_fifo_priority=10)
    (outcome,) = result["outcomes"]
    if outcome["applied"]:
        assert result["after"]["policy"] == os.SCHED_FIFO
    else:
        assert "no privilege" in outcome["detail"], outcome
        assert result["after"]["policy"] == result["before"]["policy"]


def test_lock_memory_is_applied_or_refused_with_the_reason():
    result = probe(lock_memory=True)
    (outcome,) = result["outcomes"]
    assert outcome["applied"] or "memlock" in outcome["detail"] \
        or "CAP_IPC_LOCK" in outcome["detail"], outcome
    if outcome["applied"]:  # the kernel says the pages are locked
        assert result["after"]["locked_kb"] > 0
    else:
        assert result["after"]["locked_kb"] == 0


def test_gc_freeze_and_disable():
    frozen = probe(gc_mode="freeze")
    assert frozen["outcomes"][0]["applied"] and frozen["after"]["frozen"] > 1000
    assert frozen["after"]["gc_enabled"] is True
    disabled = probe(gc_mode="disable")
    assert disabled["after"]["gc_enabled"] is False


@pytest.mark.parametrize("options, match", [
    ({"sched_fifo_priority": 100}, r"rt.sched_fifo_priority.*\[0, 99\]"),
    ({"sched_fifo_priority": True}, r"rt.sched_fifo_priority"),
    ({"cpu_affinity": [-1]}, r"rt.cpu_affinity.*>= 0"),
    ({"lock_memory": "yes"}, r"rt.lock_memory.*true or false"),
    ({"gc_mode": "off"}, r"rt.gc.*default, freeze, disable"),
])
def test_malformed_requests_are_refused_before_anything_is_applied(options, match):
    with pytest.raises(ParameterError, match=match):
        check_options(**options)
    with pytest.raises(ParameterError, match=match):
        apply_options(**options)
