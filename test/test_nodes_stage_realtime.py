"""A bare `stage` node (no rt.* parameters) asks for real time, as ros2_control's
controller manager does: SCHED_FIFO for the loop's thread and locked memory. Where it
is allowed (root, or CAP_SYS_NICE / CAP_IPC_LOCK) the loop's thread runs SCHED_FIFO
and the log says so; where it is refused (here: the capabilities dropped from the
bounding set and the rtprio and memlock limits at 0 before exec) the log says so too,
with what to set, and the node keeps running and exits 0 on SIGTERM."""

from __future__ import annotations

import ctypes
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from nodes_support import ROOT, node_env, wait_for_line

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

PR_CAPBSET_DROP = 24
CAP_IPC_LOCK, CAP_SYS_NICE = 14, 23


def bare_stage(log: Path, *, refuse: bool) -> subprocess.Popen:
    def unprivileged():
        libc = ctypes.CDLL(None, use_errno=True)
        for cap in (CAP_SYS_NICE, CAP_IPC_LOCK):
            if libc.prctl(PR_CAPBSET_DROP, cap, 0, 0, 0) != 0 and os.geteuid() == 0:
                raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")
        resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
        resource.setrlimit(resource.RLIMIT_MEMLOCK, (0, 0))

    return subprocess.Popen([sys.executable, "-m", "pea_stage.nodes.stage"], cwd=ROOT,
                            env=node_env(), stdout=open(log, "w"),  # noqa: SIM115
                            stderr=subprocess.STDOUT,
                            preexec_fn=unprivileged if refuse else None)


def fifo_threads(pid: int) -> list[int]:
    return [int(tid) for tid in os.listdir(f"/proc/{pid}/task")
            if os.sched_getscheduler(int(tid)) == os.SCHED_FIFO]


def privileged() -> bool:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except PermissionError:
        return False
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return True


def test_a_bare_stage_node_runs_sched_fifo_where_allowed_and_says_so(tmp_path):
    log = tmp_path / "stage.log"
    node = bare_stage(log, refuse=False)
    try:
        assert wait_for_line(log, "connected:", 90), log.read_text()
        assert wait_for_line(log, "rt option lock_memory", 10), log.read_text()
        text = log.read_text()
        if privileged():  # root here, and in CI
            assert "rt option sched_fifo_priority = 50: applied" in text, text
            assert "rt option lock_memory = true: applied" in text, text
            assert len(fifo_threads(node.pid)) == 1  # the loop's thread, not the executor's
        else:
            assert "sched_fifo_priority = 50: REFUSED" in text, text
    finally:
        node.send_signal(signal.SIGTERM)
        assert node.wait(30) == 0, log.read_text()


def test_where_real_time_is_refused_the_log_says_what_to_set_and_it_runs(tmp_path):
    log = tmp_path / "stage.log"
    node = bare_stage(log, refuse=True)
    try:
        assert wait_for_line(log, "real time refused", 90), log.read_text()
        text = log.read_text()
        assert "sched_fifo_priority = 50: REFUSED (no privilege: needs CAP_SYS_NICE" in text
        assert "lock_memory = true: REFUSED" in text, text
        assert "rt.sched_fifo_priority:=0" in text and "ulimit -r" in text, text
        assert fifo_threads(node.pid) == []
        assert node.poll() is None  # it keeps running
    finally:
        node.send_signal(signal.SIGTERM)
        assert node.wait(30) == 0, log.read_text()
