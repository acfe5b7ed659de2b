"""One owner per stage: the plant refuses commands while two publishers are on
``command`` and ramps to the safe voltage; ``~/reset`` resumes once one is left. A
plant on a hardware backend limits DDS discovery to this host before rclpy.init.

Timing: the 2 s bound (second publisher → safe voltage) is asserted on the plant's
own account in /diagnostics: the wall time at which it saw the contention
(``command_contested_at``, time.time() in the plant) minus the test's time.time()
taken just before it created the second publisher, plus the plant's
``command_safe_after_s`` (detection → safe voltage, from the plant's clock). A
starved test process can only make that sum larger (its clock is read before the
publisher exists), never hide a slow plant. Everything else waits on conditions
with generous time-outs.

The second publisher is created in a DDS participant that the plant's participant
has already discovered (the rogue's node sees the plant's endpoints, which the plant
sends only to participants it knows). Before that, no command of the rogue can reach
the plant: its graph and its subscription's matching come from the same discovery.
A new participant's discovery is DDS's time, not the plant's reaction: in one CI
run it took 3.2 s (a missed initial announcement, then Fast DDS's 3 s period).
"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from nodes_support import ROOT, Listener, node_env, start_node, stop, wait_for_line
from pea_stage.nodes import discovery

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

WAIT_S = 30.0
BOUND_S = 2.0
SAFE_V = 0.0


def level_of(status) -> int:
    level = status.level
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def wait_until(condition, timeout=WAIT_S, what="a condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


class Commander:
    """An rclpy node of its own (name ``name``) publishing a voltage on /command."""

    def __init__(self, name: str, voltage: float, period_s: float = 0.005, *,
                 publish: bool = True) -> None:
        from sensor_msgs.msg import JointState
        self.JointState = JointState
        self.listener = Listener(name)
        self.voltage = voltage
        self.period_s = period_s
        self.pub = None
        if publish:
            self.publish()

    def knows_the_plant(self) -> bool:
        """This participant sees the plant's endpoints: the plant's participant has
        discovered this one (it sends its endpoints only to participants it knows)."""
        node = self.listener.node
        return (node.count_publishers("/measured_state") > 0
                and node.count_subscribers("/command") > 0)

    def publish(self) -> None:
        """Create the publisher on /command and start sending."""
        self.pub = self.listener.node.create_publisher(self.JointState, "/command", 10)
        self.listener.node.create_timer(self.period_s, self._send)

    def _send(self) -> None:
        msg = self.JointState(name=["stage_x"], effort=[float(self.voltage)])
        msg.header.stamp = self.listener.node.get_clock().now().to_msg()
        self.pub.publish(msg)

    def close(self) -> None:
        self.listener.close()


class Watcher:
    """measured_state, /diagnostics and the plant's services."""

    def __init__(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        self.listener = Listener("watcher")
        self.states = self.listener.collect(JointState, "/measured_state")
        self.diagnostics = self.listener.collect(DiagnosticArray, "/diagnostics")

    def effort(self):
        with self.listener.lock:
            return self.states[-1].effort[0] if self.states else None

    def safety(self):
        """The newest ``/plant: safety`` status: (level, message, {key: value})."""
        with self.listener.lock:
            for array in reversed(self.diagnostics):
                for status in array.status:
                    if status.name == "/plant: safety":
                        return (level_of(status), status.message,
                                {kv.key: kv.value for kv in status.values})
        return None

    def call(self, service: str, *, idempotent: bool = False):
        from std_srvs.srv import Trigger
        return self.listener.call(Trigger, f"/plant/{service}", Trigger.Request(),
                                  idempotent=idempotent, timeout=WAIT_S)

    def close(self) -> None:
        self.listener.close()


def test_a_second_publisher_stops_the_stage_until_one_is_left_and_reset(tmp_path):
    log = tmp_path / "plant.log"
    watcher = Watcher()
    controller = Commander("controller", 5.0)
    rogue = None
    node = start_node("plant", "-p", "timing:=realtime", "-p", "rate_hz:=200.0",
                      "-p", "diagnostics_period:=0.1", "-p", "safety.slew_rate:=100.0",
                      "-p", "safety.watchdog_periods:=100000", log=log)
    try:
        assert wait_for_line(log, "started", 60), log.read_text()
        wait_until(lambda: watcher.effort() == 5.0, what="the controller's 5 V applied")
        level, message, values = wait_until(
            lambda: (s := watcher.safety()) and s[2]["command_publishers"] == "/controller"
            and s, what="the controller in /diagnostics")
        assert values["command_contested"] == "false" and level == 0, message

        rogue = Commander("rogue", 8.0, publish=False)
        wait_until(rogue.knows_the_plant, what="the plant's and the rogue's participants "
                   "discovering each other")
        t0 = time.time()  # before the second publisher exists (see the module's text)
        rogue.publish()
        level, message, values = wait_until(
            lambda: (s := watcher.safety()) and s[2]["command_contested"] == "true"
            and "/controller and /rogue publish on /command" in s[1] and s,
            what="the contention, naming both, in /diagnostics")
        assert level == 2, message
        assert values["state"] == "estop"
        # the voltage ramps (100 V/s: 50 ms from 5 V) to the safe voltage and stays there
        wait_until(lambda: watcher.effort() == SAFE_V, what="the safe voltage")
        values = wait_until(lambda: (s := watcher.safety()) and s[2]["command_safe_after_s"]
                            and s[2], what="the plant's time to the safe voltage")
        detected = float(values["command_contested_at"]) - t0
        safe_after = float(values["command_safe_after_s"])
        assert detected + safe_after <= BOUND_S, (detected, safe_after)
        time.sleep(0.3)
        assert watcher.effort() == SAFE_V  # both still publish (5 and 8 V): refused

        reply = watcher.call("reset", idempotent=True)  # refused: changes nothing
        assert not reply.success
        assert "refused" in reply.message and \
            "/controller and /rogue publish on /command" in reply.message, reply.message
        assert watcher.effort() == SAFE_V

        rogue.close()
        rogue = None
        wait_until(lambda: (s := watcher.safety())
                   and s[2]["command_publishers"] == "/controller"
                   and s[2]["command_contested"] == "false", what="one publisher left")
        assert watcher.effort() == SAFE_V  # still latched until the reset
        reply = watcher.call("reset")
        assert reply.success, reply.message
        wait_until(lambda: watcher.effort() == 5.0, what="the commands followed again")
        controller.voltage = 3.0
        wait_until(lambda: watcher.effort() == 3.0, what="a new command followed")
        level, message, values = watcher.safety()
        assert values["command_contentions"] == "1"
        text = log.read_text()
        assert "/controller and /rogue publish on /command" in text
        assert "ownership: /controller publishes on /command: ~/reset to resume" in text
    finally:
        if rogue is not None:
            rogue.close()
        controller.close()
        watcher.close()
        assert stop(node) == 0, log.read_text()


# -- DDS discovery on a hardware backend -------------------------------------------------
def test_the_discovery_range_is_read_from_the_command_line_before_init(tmp_path):
    def decide(*ros_args, environ=None, name="plant"):
        env = {} if environ is None else environ
        return discovery.limit_for_hardware(["plant", "--ros-args", *ros_args], name,
                                            environ=env), env

    decision, env = decide("-p", "backend:=pi_gcs")
    assert decision.set_here and env[discovery.RANGE_VAR] == "LOCALHOST"
    decision, env = decide("-p", "backend:=sim")
    assert not decision.hardware and env == {}
    decision, env = decide()  # the default: sim
    assert not decision.hardware and env == {}
    decision, env = decide("-p", "controller:backend:=pi_gcs")  # another node's
    assert not decision.hardware
    decision, env = decide("-p", "backend:=nidaqmx", environ={discovery.RANGE_VAR: "SUBNET"})
    assert not decision.set_here and env[discovery.RANGE_VAR] == "SUBNET"
    assert decision.line()[0] == "warning"
    params = tmp_path / "params.yaml"
    params.write_text("/**/plant:\n  ros__parameters:\n    backend: pi_gcs\n")
    decision, env = decide("--params-file", str(params), "-r", "__ns:=/lab")
    assert decision.node == "/lab/plant" and decision.set_here
    params.write_text("/lab/plant:\n  ros__parameters:\n    backend: pi_gcs\n")
    assert not decide("--params-file", str(params))[0].hardware  # /plant: not this one
    assert decide("--params-file", str(params), "-r", "plant:__ns:=/lab")[0].hardware
    decision, env = decide("--params-file", str(tmp_path / "missing.yaml"))
    assert decision.set_here and decision.problem  # unreadable: limited, to be safe
    # after init: a hardware backend with the range unset is refused, sim is not
    assert discovery.unlimited_hardware("pi_gcs", {})
    assert not discovery.unlimited_hardware("pi_gcs", {discovery.RANGE_VAR: "LOCALHOST"})
    assert not discovery.unlimited_hardware("sim", {})


def test_a_plant_on_pi_gcs_sets_localhost_discovery_and_still_talks_to_this_host(tmp_path):
    """The plant started without ROS_AUTOMATIC_DISCOVERY_RANGE, backend pi_gcs (on the
    GCS emulator): it logs that it set LOCALHOST before rclpy.init, and this host's
    nodes (the test's, LOCALHOST too) still get its measurements."""
    from pea_stage.backends.gcs_emulator import GcsEmulator

    log = tmp_path / "plant.log"
    env = node_env()
    env.pop(discovery.RANGE_VAR, None)
    with GcsEmulator("realistic", port=0, rate_hz=10_000.0, servo_on=True) as emulator:
        _, port = emulator.address
        watcher = Watcher()
        with open(log, "w") as out:
            node = subprocess.Popen(
                [sys.executable, "-m", "pea_stage.nodes.plant", "--ros-args",
                 "-p", "backend:=pi_gcs", "-p", "timing:=realtime", "-p", "rate_hz:=200.0",
                 "-p", f"pi_gcs.port:={port}", "-p", "u_min:=-4.0", "-p", "u_max:=20.0"],
                cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT, text=True)
        try:
            assert wait_for_line(log, "started", 60), log.read_text()
            assert ("DDS discovery limited to this host: ROS_AUTOMATIC_DISCOVERY_RANGE="
                    "LOCALHOST set before rclpy.init (backend pi_gcs") in log.read_text()
            wait_until(lambda: watcher.effort() is not None, what="a measurement")
        finally:
            watcher.close()
            assert stop(node) == 0, log.read_text()

