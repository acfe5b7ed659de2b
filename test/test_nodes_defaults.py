"""The defaults form a working system: the three executables of a colcon build,
started with no arguments at all and in any order, close the loop on the simulated stage
and run the default experiment (the 10 µm step, lockstep, 10 kHz); SIGINT ends each
with exit 0 within 2 s. One order runs the step until it has settled; the two others
run its first second, which must be the first order's sample by sample. An explicit configuration that contradicts itself is still
refused (exit 2, the message naming the parameter).

What ``ros2 run pea_stage NAME`` starts is ``install/pea_stage/lib/pea_stage/NAME`` of
the sourced workspace (no ros2cli needed). The test process's ROS_DOMAIN_ID (set by
nodes_support) isolates the nodes from other runs on the machine.
"""

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from nodes_support import Listener, stop, wait_for_line

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

TARGET_UM = 10.0  # the default experiment: step.amplitude_um
BAND_UM = 0.02 * TARGET_UM  # ±2 %
SETTLED_S = 4.5  # the step settles (±2 %) at 3.91 s of experiment time
EPOCH_NS = 1_000_000_000  # the default clock_start = start_time = 1 s


def start_bare(workspace: Path, name: str, log: Path, *ros_args: str) -> subprocess.Popen:
    """``name`` from the sourced workspace, with ``ros_args`` only (none: the defaults)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    env.update(PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0")
    executable = workspace / "install" / "pea_stage" / "lib" / "pea_stage" / name
    args = " ".join(("--ros-args", *ros_args)) if ros_args else ""
    script = f"source {workspace}/install/setup.bash && exec {executable} {args}"
    with open(log, "w") as out:
        return subprocess.Popen(["bash", "-c", script], cwd=log.parent, env=env, stdout=out,
                                stderr=subprocess.STDOUT)


ORDERS = [("plant", "controller", "trajectory"), ("trajectory", "controller", "plant"),
          ("controller", "plant", "trajectory")]
SHORT_NS = 1_000_000_000  # the other orders run the step's first second (10,000 samples)
PERIOD_NS = 100_000  # 10 kHz


def run_bare_nodes(workspace: Path, logs: Path, order, until_ns: int) -> list[tuple[int, float]]:
    """The three executables started bare in ``order`` (each up before the next), run
    until a measurement stamped ``until_ns``, then stopped with SIGINT mid-experiment: each
    must exit 0 within 2 s. The measurements (stamp ns, x µm) a listener received."""
    from sensor_msgs.msg import JointState

    from pea_stage.nodes.common import SAMPLE_PUBLISHER_QOS  # a deep queue: none dropped

    listener = Listener("defaults_listener")
    measured: list[tuple[int, float]] = []

    def keep(msg):
        if len(msg.position) == 1:
            with listener.lock:
                measured.append((msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                                 msg.position[0] * 1e6))
    listener.node.create_subscription(JointState, "/measured_state", keep,
                                     SAMPLE_PUBLISHER_QOS)
    processes: dict[str, tuple[subprocess.Popen, Path]] = {}
    try:
        for name in order:  # each one up before the next starts: the order is real
            log = logs / f"{name}.log"
            processes[name] = (start_bare(workspace, name, log), log)
            assert wait_for_line(log, "started", timeout=120), log.read_text()
        # wait on the loop's progress (simulated time), never on its speed
        reached = listener.wait(lambda: bool(measured) and measured[-1][0] >= until_ns,
                                timeout=900)
        texts = "\n".join(f"--- {n}\n{log.read_text()}" for n, (_, log) in processes.items())
        assert reached, f"last measurement {measured[-1:]} \n{texts}"
        for name, (process, log) in processes.items():
            assert process.poll() is None, f"{name} stopped early:\n{log.read_text()}"
        text = processes["controller"][1].read_text()
        assert "connected: plant and trajectory found" in text and "safe output" not in text
        for name, (process, log) in processes.items():  # Ctrl-C, mid-experiment
            start = time.monotonic()
            process.send_signal(signal.SIGINT)
            code = process.wait(timeout=30)
            elapsed = time.monotonic() - start
            assert code == 0, f"{name}: exit {code}\n{log.read_text()}"
            assert elapsed < 2.0, f"{name} took {elapsed:.2f} s to stop"
    finally:
        listener.close()
        for process, _ in processes.values():
            stop(process)
    with listener.lock:
        return list(measured)


@pytest.fixture(scope="module")
def first_order_run(colcon_workspace, tmp_path_factory) -> list[tuple[int, float]]:
    """The default step run to 0.5 s past its settling, the nodes started in ORDERS[0]."""
    settled_ns = EPOCH_NS + int(SETTLED_S * 1e9)
    return run_bare_nodes(colcon_workspace, tmp_path_factory.mktemp("defaults"), ORDERS[0],
                          settled_ns + 500_000_000)


def test_three_bare_nodes_run_the_default_step(first_order_run):
    settled_ns = EPOCH_NS + int(SETTLED_S * 1e9)
    late = [x for stamp, x in first_order_run if stamp >= settled_ns]
    assert late and all(abs(x - TARGET_UM) <= BAND_UM for x in late), (min(late), max(late))
    stamps = [stamp for stamp, _ in first_order_run]
    assert stamps == sorted(stamps)  # one loop, simulated time only moves forward


@pytest.mark.parametrize("order", ORDERS[1:], ids=lambda order: "-".join(order))
def test_in_any_other_order_the_bare_nodes_run_the_same_loop(first_order_run, colcon_workspace,
                                                             tmp_path, order):
    """Lockstep is deterministic: the step's first second, started in another order, is
    the first order's, sample by sample."""
    measured = run_bare_nodes(colcon_workspace, tmp_path, order, EPOCH_NS + SHORT_NS)
    stamps = [stamp for stamp, _ in measured]
    assert stamps == sorted(stamps)  # one loop (a sample sent again keeps its stamp)
    early = {stamp: x for stamp, x in measured if stamp <= EPOCH_NS + SHORT_NS}
    reference = dict(first_order_run)
    # the test's listener may match the plant a moment after the loop started (DDS
    # discovery on a loaded machine): compare the samples both listeners have
    common = [stamp for stamp in early if stamp in reference]
    assert len(common) >= 0.5 * SHORT_NS / PERIOD_NS, len(common)
    assert all(early[stamp] == reference[stamp] for stamp in common)
    assert max(early[stamp] for stamp in common) > 0.2 * TARGET_UM  # the step is under way


@pytest.mark.parametrize("name, args, message", [
    ("trajectory", ("-p", "use_sim_time:=false"),
     "parameter use_sim_time = False is invalid: allowed true when timing = lockstep"),
    ("controller", ("-p", "timing:=realtime", "-p", "use_sim_time:=true"),
     "parameter use_sim_time = True is invalid: allowed false when timing = realtime"),
])
def test_an_explicit_contradiction_is_still_refused(colcon_workspace, tmp_path, name, args,
                                                      message):
    log = tmp_path / f"{name}.log"
    process = start_bare(colcon_workspace, name, log, *args)
    try:
        code = process.wait(timeout=120)
    finally:
        stop(process)
    assert code == 2, log.read_text()
    assert f"refusing to start: {message}" in log.read_text()
