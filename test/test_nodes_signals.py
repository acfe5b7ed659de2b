"""Every node exits with code 0 within 2 s of SIGINT or SIGTERM.

The nodes are started with SIGINT ignored, as a node started with & from a
non-interactive script is, so the test shows the explicit handlers work.
"""

import signal
import time

import pytest

from nodes_support import start_node, wait_for_line

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

NODES = {
    "plant": ("-p", "timing:=realtime", "-p", "rate_hz:=200.0"),
    "controller": ("-p", "timing:=realtime", "-p", "rate_hz:=200.0", "-p", "law:=pid"),
    "trajectory": (),
}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_every_node_exits_0_within_2s_of_the_signal(tmp_path, sig):
    processes = {}
    for name, args in NODES.items():
        log = tmp_path / f"{name}.log"
        processes[name] = (start_node(name, "-r", f"__ns:=/signals_{sig.name.lower()}", *args,
                                      ignore_sigint=True, log=log), log)
    try:
        for name, (process, log) in processes.items():
            assert wait_for_line(log, "started", timeout=30), log.read_text()
        time.sleep(0.5)  # spinning
        for name, (process, log) in processes.items():
            assert process.poll() is None, log.read_text()
            start = time.monotonic()
            process.send_signal(sig)
            code = process.wait(timeout=10)
            elapsed = time.monotonic() - start
            assert code == 0, f"{name}: exit {code}\n{log.read_text()}"
            assert elapsed < 2.0, f"{name} took {elapsed:.2f} s"
    finally:
        for process, _ in processes.values():
            if process.poll() is None:
                process.kill()
                process.wait()


SIGNAL_DURING_TEARDOWN = """
import os, signal, sys, time
from rclpy.node import Node
from pea_stage.nodes.common import run_node

class Finishes(Node):  # a node that ends by itself, like a replay at the end of its bag
    def __init__(self):
        super().__init__("finishes")
        self.finished = True

code = run_node(Finishes, ["finishes"])
# ignored, not a Python handler: the interpreter's finalization resets those to the
# default action (death by SIGTERM, exit 143) while it tears DDS down
assert signal.getsignal(signal.SIGTERM) == signal.SIG_IGN, signal.getsignal(signal.SIGTERM)
assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN, signal.getsignal(signal.SIGINT)
os.kill(os.getpid(), signal.SIGTERM)  # a script's SIGTERM while the process is closing
time.sleep(0.5)
sys.exit(code)
"""


def _python(source: str, timeout: float):
    import subprocess
    import sys

    from nodes_support import ROOT, node_env

    return subprocess.run([sys.executable, "-c", source], cwd=ROOT, env=node_env(),
                          capture_output=True, text=True, timeout=timeout)


def test_a_signal_while_a_finished_node_closes_does_not_kill_it():
    result = _python(SIGNAL_DURING_TEARDOWN, timeout=60)
    assert result.returncode == 0, (result.returncode, result.stderr)


TEARDOWN_ORDER = """
import sys
from rclpy.node import Node
from pea_stage.nodes.common import run_node

class Closes(Node):
    def __init__(self):
        super().__init__("closes")
        self.ticks = 0
        self.create_timer(0.001, self._tick)

    def _tick(self):
        self.ticks += 1
        self.finished = self.ticks >= 5

    def close(self):  # the executor has let go of this node's entities already
        print("held by the executor at close:", len(self.executor.get_nodes()))

sys.exit(run_node(Closes, ["closes"]))
"""

HANGING_TEARDOWN = """
import sys, time
from rclpy.node import Node
from pea_stage.nodes.common import run_node

class HangsInTeardown(Node):
    def __init__(self):
        super().__init__("hangs_in_teardown")
        self.finished = True

    def destroy_node(self):
        time.sleep(120)  # a teardown that never ends

sys.exit(run_node(HangsInTeardown, ["hangs"], exit_bound_s=1.0))
"""


def test_the_executor_lets_go_of_the_node_before_it_closes():
    result = _python(TEARDOWN_ORDER, timeout=60)
    assert result.returncode == 0, (result.returncode, result.stderr)
    assert "held by the executor at close: 0" in result.stdout, result.stdout


def test_a_teardown_that_hangs_prints_where_and_exits_1_within_the_bound():
    start = time.monotonic()
    result = _python(HANGING_TEARDOWN, timeout=60)
    elapsed = time.monotonic() - start
    assert result.returncode == 1, (result.returncode, result.stderr)
    assert "Timeout (0:00:01)!" in result.stderr, result.stderr
    assert "in destroy_node" in result.stderr, result.stderr  # the stack names the hang
    assert elapsed < 30, f"{elapsed:.1f} s: the watchdog did not end the process"
