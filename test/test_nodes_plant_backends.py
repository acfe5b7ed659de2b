"""The plant node on its backends, behind the safety layer: position-only measurements,
backend names, e-stop and reset services, the command watchdog, the safe voltage on
SIGINT/SIGTERM, and recovery from a backend fault with back-off.

A backend loaded from a test entry point (``recording``: the nominal simulated stage,
every voltage it is given written to a file with the monotonic time) shows what the
stage got: the tests read that file, not the plant's own account. The entry point is
a distribution installed in a temporary directory on PYTHONPATH, as a lab's own
backend package would be. No wall-clock speed is asserted; waits are on conditions
with generous time-outs.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from nodes_support import (Listener, ROOT, node_env, short_lease_env, start_node, stop,
                           wait_for_line)

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

WAIT_S = 30.0

PLUGIN = '''
"""A test backend: the nominal simulated stage, every write logged to a file."""
import os
import time

from pea_stage.backends.errors import BackendFault
from pea_stage.backends.sim import SimBackend


class RecordingBackend(SimBackend):
    name = "recording"
    simulated = True

    def __init__(self, *, rate_hz, safe_voltage, **_):
        super().__init__(rate_hz=rate_hz, safe_voltage=safe_voltage)
        self._log = open(os.environ["PEA_TEST_BACKEND_LOG"], "a", buffering=1)
        self._fault = os.environ.get("PEA_TEST_BACKEND_FAULT", "")

    def _note(self, text):
        self._log.write(f"{time.monotonic():.9f} {text}\\n")

    def write(self, u):
        super().write(u)
        self._note(f"write {u!r}")

    def read(self):
        if self._fault and os.path.exists(self._fault):
            raise BackendFault("injected: sensor cable unplugged", code=42)
        return super().read()

    def on_error(self, error):
        self._note(f"on_error {error}")
        if self._fault and os.path.exists(self._fault):
            return False
        return super().on_error(error)

    def activate(self):
        super().activate()
        self._note("activate")

    def deactivate(self):
        super().deactivate()
        self._note("deactivate")

    def shutdown(self):
        super().shutdown()
        self._note("shutdown")
'''


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """Install the ``recording`` backend as an entry point; return (log, fault flag)."""
    site = tmp_path / "site"
    dist = site / "pea_test_backend-1.0.dist-info"
    dist.mkdir(parents=True)
    (site / "pea_test_backend.py").write_text(PLUGIN)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: pea-test-backend\n"
                                   "Version: 1.0\n")
    (dist / "entry_points.txt").write_text(
        "[pea_stage.backends]\nrecording = pea_test_backend:RecordingBackend\n")
    log, fault = tmp_path / "backend.log", tmp_path / "fault.flag"
    monkeypatch.setenv("PYTHONPATH", f"{site}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    monkeypatch.setenv("PEA_TEST_BACKEND_LOG", str(log))
    monkeypatch.setenv("PEA_TEST_BACKEND_FAULT", str(fault))
    return log, fault


def writes(log: Path) -> list[tuple[float, float]]:
    """(monotonic time, voltage) of every write the backend got."""
    if not log.exists():
        return []
    out = []
    for line in log.read_text().splitlines():
        t, what, *rest = line.split(" ", 2)
        if what == "write":
            out.append((float(t), float(rest[0])))
    return out


def level_of(status) -> int:
    """diagnostic_msgs level as an int (rclpy gives the byte field as bytes)."""
    level = status.level
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def events(log: Path) -> list[str]:
    return [line.split(" ", 1)[1] for line in log.read_text().splitlines()]


def wait_until(condition, timeout=WAIT_S, what="a condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def check_slew(samples, slew, period, tolerance=1e-6):
    """Every step between two writes is within the slew limit."""
    for (t0, u0), (t1, u1) in zip(samples, samples[1:]):
        assert abs(u1 - u0) <= slew * period * (1 + tolerance) + 1e-12, \
            f"step {u0} -> {u1} V at {t1:.6f}: more than {slew * period:g} V per period"


class Rig:
    """A listener node that publishes commands, calls services and keeps diagnostics."""

    def __init__(self, ns: str) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState

        self.ns = ns
        self.listener = Listener(f"rig_{ns.strip('/')}")
        node = self.listener.node
        self.states = self.listener.collect(JointState, f"{ns}/measured_state")
        self.diagnostics = self.listener.collect(DiagnosticArray, "/diagnostics")
        self._command_pub = None  # made when first used: the plant takes one publisher
        self.JointState = JointState
        self.voltage = None  # realtime: published every period_s while not None
        self._timer = None

    @property
    def command_pub(self):
        if self._command_pub is None:
            self._command_pub = self.listener.node.create_publisher(
                self.JointState, f"{self.ns}/command", 10)
        return self._command_pub

    def stream(self, voltage: float | None, period_s: float = 0.005) -> None:
        self.voltage = voltage
        if self._timer is None:
            self._timer = self.listener.node.create_timer(period_s, self._send)

    def _send(self) -> None:
        if self.voltage is None:
            return
        msg = self.JointState(name=["stage_x"], effort=[float(self.voltage)])
        msg.header.stamp = self.listener.node.get_clock().now().to_msg()
        self.command_pub.publish(msg)

    def call(self, service: str):
        from std_srvs.srv import Trigger
        # sent once: a second e-stop or reset would answer differently
        return self.listener.call(Trigger, f"{self.ns}/plant/{service}", Trigger.Request(),
                                  idempotent=False, timeout=WAIT_S)

    def safety(self, key: str | None = None):
        """The newest safety status of this plant: (level, message, {key: value})."""
        name = f"{self.ns}/plant: safety"
        with self.listener.lock:
            for array in reversed(self.diagnostics):
                for status in array.status:
                    if status.name == name:
                        return (level_of(status), status.message,
                                {kv.key: kv.value for kv in status.values})
        return None

    def backend_status(self):
        name = f"{self.ns}/plant: backend"
        with self.listener.lock:
            for array in reversed(self.diagnostics):
                for status in array.status:
                    if status.name == name:
                        return (level_of(status), status.message,
                                {kv.key: kv.value for kv in status.values})
        return None

    def close(self) -> None:
        self.listener.close()


def plant(ns: str, log: Path, *args: str) -> subprocess.Popen:
    return start_node("plant", "-r", f"__ns:={ns}", "-p", "diagnostics_period:=0.1",
                      *args, log=log)


REALTIME = ("-p", "timing:=realtime", "-p", "rate_hz:=200.0")


def test_a_realistic_stage_publishes_position_only_and_stays_in_its_amplifier_limits(tmp_path):
    """stage:=realistic (lockstep): measured_state has position and an EMPTY velocity;
    commands of 30 V and -10 V reach the stage as its amplifier limits, 20 and -4 V."""
    ns = "/pb_realistic"
    rig = Rig(ns)
    node = plant(ns, tmp_path / "plant.log", "-p", "stage:=realistic")
    node_ = rig.listener.node
    sent = []
    volts = [30.0]

    def answer(msg):  # lockstep: the command for each sample, stamped like it
        if sent and sent[-1] == msg.header.stamp:
            return  # a re-send
        command = rig.JointState(name=["stage_x"], effort=[volts[0]])
        command.header.stamp = msg.header.stamp
        sent.append(msg.header.stamp)
        rig.command_pub.publish(command)
    from sensor_msgs.msg import JointState
    node_.create_subscription(JointState, f"{ns}/measured_state", answer, 10)
    try:
        assert wait_for_line(tmp_path / "plant.log", "started", 60), \
            (tmp_path / "plant.log").read_text()
        text = (tmp_path / "plant.log").read_text()
        assert "voltage limits [-4, 20] V = configured [-5, 20] V ∩ device [-4, 20] V" in text
        assert "position only" in text
        assert rig.listener.wait(lambda: len(rig.states) > 0, WAIT_S)
        wait_until(lambda: (s := rig.safety()) and float(s[2]["u_V"]) == 20.0,
                   what="the voltage at the upper limit")
        level, message, values = rig.safety()
        assert values["u_max_V"] == "20" and values["u_min_V"] == "-4"
        assert int(values["clamped"]) > 0
        volts[0] = -10.0
        wait_until(lambda: float(rig.safety()[2]["u_V"]) == -4.0,
                   what="the voltage at the lower limit")
        with rig.listener.lock:
            states = list(rig.states)
        assert all(len(m.position) == 1 and len(m.velocity) == 0 for m in states)
        positions = [m.position[0] for m in states]
        assert max(positions) > 50e-6  # 20 V drives it far up (≈ 109 µm nominal gain)
        backend = rig.backend_status()
        assert backend[2]["measures_velocity"] == "false"
        assert float(backend[2]["device_u_min_V"]) == -4.0
    finally:
        rig.close()
        assert stop(node) == 0, (tmp_path / "plant.log").read_text()


def test_the_nominal_stage_still_publishes_position_and_velocity(tmp_path):
    ns = "/pb_nominal"
    rig = Rig(ns)
    node = plant(ns, tmp_path / "plant.log")
    try:
        assert rig.listener.wait(lambda: len(rig.states) > 0, 60), \
            (tmp_path / "plant.log").read_text()
        with rig.listener.lock:
            m = rig.states[0]
        assert len(m.position) == 1 and len(m.velocity) == 1
    finally:
        rig.close()
        assert stop(node) == 0


def test_an_unknown_backend_exits_2_naming_the_available_ones(plugin, tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "pea_stage.nodes.plant", "--ros-args", "-p", "backend:=nope"],
        cwd=ROOT, env=node_env(), capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stdout + result.stderr
    assert ("parameter backend = 'nope' is invalid: allowed one of sim, pi_gcs, nidaqmx, "
            "recording") in result.stderr  # the test's entry point is listed too


@pytest.mark.parametrize("args, text", [
    (("-p", "backend:=pi_gcs"), "parameter timing = 'lockstep' is invalid: allowed "
     "realtime with backend 'pi_gcs'"),
    (("-p", "backend:=pi_gcs", "-p", "timing:=realtime", "-p", "pi_gcs.port:=1"),
     "parameter backend = 'pi_gcs' cannot start: pi_gcs: cannot configure the "
     "controller at TCP 127.0.0.1:1"),
    (("-p", "backend:=nidaqmx", "-p", "timing:=realtime", "-p", "rate_hz:=1000.0"),
     "parameter backend = 'nidaqmx' cannot start: nidaqmx:"),
    (("-p", "stage:=no_such_stage"), "parameter backend = 'sim' cannot start: sim:"),
    (("-p", "backend:=sim", "-p", "safe_voltage:=30.0"), "safe_voltage = 30.0 is invalid"),
])
def test_a_backend_that_cannot_start_exits_2_with_the_reason(args, text):
    result = subprocess.run(
        [sys.executable, "-m", "pea_stage.nodes.plant", "--ros-args", *args],
        cwd=ROOT, env=node_env(), capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stdout + result.stderr
    assert text in result.stderr


def test_estop_ramps_to_safe_and_ignores_commands_until_reset(plugin, tmp_path):
    log, _ = plugin
    ns = "/pb_estop"
    slew, period = 100.0, 1 / 200.0
    rig = Rig(ns)
    node = plant(ns, tmp_path / "plant.log", "-p", "backend:=recording", *REALTIME,
                 "-p", f"safety.slew_rate:={slew}", "-p", "safety.watchdog_periods:=100000")
    try:
        assert wait_for_line(tmp_path / "plant.log", "started", 60)
        rig.stream(10.0)
        wait_until(lambda: writes(log) and writes(log)[-1][1] == 10.0, what="10 V applied")
        t_estop = time.monotonic()
        reply = rig.call("estop")
        assert reply.success, reply.message
        assert "e-stop latched" in reply.message
        wait_until(lambda: writes(log)[-1][1] == 0.0, what="the ramp to 0 V")
        time.sleep(0.3)  # commands of 10 V keep coming: all ignored
        during = [w for w in writes(log) if w[0] > t_estop]
        assert during[-1][1] == 0.0 and all(u <= 10.0 for _, u in during)
        ramp = [u for _, u in during]
        assert ramp[0] < 10.0
        assert ramp == sorted(ramp, reverse=True)  # down only, never back up
        check_slew(writes(log), slew, period)
        assert len(ramp) >= 10 / (slew * period) - 1  # a ramp, not a jump
        level, message, values = wait_until(
            lambda: (s := rig.safety()) and s[2]["state"] == "estop" and s, what="estop")
        assert level == 2 and values["estop_latched"] == "true"
        assert int(values["ignored"]) > 0
        reply = rig.call("reset")
        assert reply.success, reply.message
        wait_until(lambda: writes(log)[-1][1] == 10.0, what="control back at 10 V")
        check_slew(writes(log), slew, period)
        assert rig.safety()[2]["state"] == "active" or \
            wait_until(lambda: rig.safety()[2]["state"] == "active", what="active")
        reply = rig.call("reset")
        assert not reply.success and "nothing to reset" in reply.message
    finally:
        rig.close()
        assert stop(node) == 0, (tmp_path / "plant.log").read_text()


def test_the_watchdog_ramps_to_safe_when_the_commands_stop(plugin, tmp_path):
    """A command source killed with SIGKILL: the plant ramps to the safe voltage after
    watchdog_periods periods, then control resumes with the next command."""
    log, _ = plugin
    ns = "/pb_watchdog"
    slew, period, watchdog = 1000.0, 1 / 200.0, 20
    rig = Rig(ns)
    node = plant(ns, tmp_path / "plant.log", "-p", "backend:=recording", *REALTIME,
                 "-p", f"safety.slew_rate:={slew}",
                 "-p", f"safety.watchdog_periods:={watchdog}")
    source = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import rclpy
        from sensor_msgs.msg import JointState
        rclpy.init()
        node = rclpy.create_node("dead_controller")
        pub = node.create_publisher(JointState, "{ns}/command", 10)
        def send():
            msg = JointState(name=["stage_x"], effort=[8.0])
            msg.header.stamp = node.get_clock().now().to_msg()
            pub.publish(msg)
        node.create_timer(0.005, send)
        rclpy.spin(node)
        """)], cwd=ROOT, env=short_lease_env(tmp_path), stdout=subprocess.DEVNULL,
        stderr=subprocess.STDOUT)
    try:
        wait_until(lambda: writes(log) and writes(log)[-1][1] == 8.0, timeout=60,
                   what="8 V from the command source")
        source.send_signal(signal.SIGKILL)
        source.wait(10)
        killed = time.monotonic()
        wait_until(lambda: writes(log)[-1][1] == 0.0, what="the safe voltage")
        text = (tmp_path / "plant.log").read_text()
        assert f"watchdog: no fresh command" in text
        assert f"(limit {watchdog} periods = {watchdog * period * 1e3:g} ms)" in text
        after = [w for w in writes(log) if w[0] > killed - 1.0]
        check_slew(after, slew, period)
        assert len([u for _, u in after if 0 < u < 8]) >= 8 / (slew * period) - 2  # ramped
        level, message, values = wait_until(
            lambda: (s := rig.safety()) and s[2]["state"] == "safe" and s,
            what="state safe in diagnostics")
        # (the watchdog may also have fired once before the source's first command)
        assert level == 1 and int(values["watchdog"]) >= 1
        assert "since the last command" in message
        assert values["watchdog_periods"] == str(watchdog)
        # a new controller once the killed one has left the graph (its 1 s lease expired;
        # before that the plant would see two publishers), resumes from the present output
        wait_until(lambda: rig.safety()[2]["command_publishers"] == "",
                   what="the killed source gone from the graph")
        rig.stream(3.0)
        wait_until(lambda: writes(log)[-1][1] == 3.0, what="control resumed")
        check_slew(writes(log), slew, period)
    finally:
        if source.poll() is None:
            source.kill()
        rig.close()
        assert stop(node) == 0, (tmp_path / "plant.log").read_text()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("timing", ["realtime", "lockstep"])
def test_a_signal_ramps_to_the_safe_voltage_before_the_process_ends(plugin, tmp_path, sig,
                                                                   timing):
    log, _ = plugin
    ns = f"/pb_signal_{timing}"
    slew = 200.0
    rig = Rig(ns)
    args = REALTIME if timing == "realtime" else ("-p", "rate_hz:=200.0")
    node = plant(ns, tmp_path / "plant.log", "-p", "backend:=recording", *args,
                 "-p", f"safety.slew_rate:={slew}", "-p", "safety.watchdog_periods:=100000")
    try:
        assert wait_for_line(tmp_path / "plant.log", "started", 60)
        if timing == "realtime":
            rig.stream(6.0)
        else:
            from sensor_msgs.msg import JointState

            def answer(msg):
                command = JointState(name=["stage_x"], effort=[6.0])
                command.header.stamp = msg.header.stamp
                rig.command_pub.publish(command)
            rig.listener.node.create_subscription(JointState, f"{ns}/measured_state",
                                                  answer, 10)
        wait_until(lambda: writes(log) and writes(log)[-1][1] == 6.0, what="6 V applied")
        rig.voltage = None
        node.send_signal(sig)
        assert node.wait(30) == 0, (tmp_path / "plant.log").read_text()
    finally:
        rig.close()
        stop(node)
    seen = events(log)
    assert seen[-2:] == ["deactivate", "shutdown"], seen[-5:]
    ramp = [u for _, u in writes(log)]
    assert ramp[-1] == 0.0
    down = ramp[ramp.index(6.0):]
    down = down[len(down) - 1 - down[::-1].index(6.0):]  # from the last 6 V on
    assert len(down) >= 6.0 / (slew / 200.0)  # 6 V at 1 V per period: a ramp
    check_slew(writes(log), slew, 1 / 200.0)
    assert "stopping at" in (tmp_path / "plant.log").read_text()


def test_a_backend_fault_gives_the_safe_state_then_recovers_with_back_off(plugin, tmp_path):
    """read() fails while a flag file exists: fault (ERROR in diagnostics with the
    backend's text), on_error retried with doubling back-off, reset refused while the
    fault persists; the flag removed, the backend recovers and control resumes."""
    log, fault = plugin
    ns = "/pb_fault"
    rig = Rig(ns)
    node = plant(ns, tmp_path / "plant.log", "-p", "backend:=recording", *REALTIME,
                 "-p", "recovery_backoff_s:=0.05", "-p", "recovery_backoff_max_s:=0.4",
                 "-p", "safety.watchdog_periods:=100000")
    try:
        assert wait_for_line(tmp_path / "plant.log", "started", 60)
        rig.stream(5.0)
        wait_until(lambda: writes(log) and writes(log)[-1][1] == 5.0, what="5 V applied")
        fault.write_text("")
        level, message, values = wait_until(
            lambda: (s := rig.backend_status()) and s[0] == 2 and s, what="backend ERROR")
        assert "injected: sensor cable unplugged" in message
        wait_until(lambda: sum(e.startswith("on_error") for e in events(log)) >= 4,
                   what="on_error retries")
        safety = wait_until(lambda: (s := rig.safety()) and s[2]["state"] == "fault" and s,
                            what="safety fault")
        assert "sensor cable unplugged" in safety[2]["last_fault"]
        reply = rig.call("reset")
        assert not reply.success and "persists" in reply.message
        retries = [float(line.split()[0]) for line in log.read_text().splitlines()
                   if " on_error " in line]
        gaps = [b - a for a, b in zip(retries, retries[1:])]
        assert gaps[-1] >= gaps[0]  # backing off, not hammering
        fault.unlink()
        wait_until(lambda: "backend recovered" in (tmp_path / "plant.log").read_text(),
                   what="the recovery")
        assert events(log).count("activate") >= 2  # re-activated after on_error
        wait_until(lambda: writes(log)[-1][1] == 5.0, what="control resumed at 5 V")
        wait_until(lambda: (s := rig.backend_status()) and s[0] == 0, what="backend OK")
        assert int(rig.backend_status()[2]["recoveries"]) == 1
    finally:
        rig.close()
        assert stop(node) == 0, (tmp_path / "plant.log").read_text()


# -- the hardware path: plant (backend pi_gcs) ↔ GCS emulator, with the controller ----
EMU_RATE_HZ = 500.0  # the loop rate this path holds here (two GCS round trips a period)
RECOVERED = "backend recovered (recovery"  # the plant's line once control may resume
# 8 V per period at 500 Hz: the whole range [-4, 20] V (and any |u - safe| <= 20 V) in
# at most 3 periods, so the safe voltage is reached within 3 periods of a fault
EMU_SLEW = 4000.0
EMU_STEP = EMU_SLEW / EMU_RATE_HZ


def controller_args(ns, out):
    params = ROOT / "config" / "controller" / "pid_ff_1khz.yaml"  # /**/controller: any ns
    return ("--params-file", str(params), "-r", f"__ns:={ns}", "-p", "timing:=realtime",
            "-p", f"rate_hz:={EMU_RATE_HZ}", "-p", f"sample_log:={out / 'samples.csv'}")


def test_a_closed_loop_through_pi_gcs_settles_and_survives_emulator_faults(tmp_path):
    """gcs_emulator (realistic stage) + plant backend:=pi_gcs + controller (pid_ff,
    position only) + trajectory in real time: a 10 µm step settles; an injected GCS
    error and a dropped connection each put the plant in its safe state with the
    fault's text in /diagnostics, the plant reconnects with back-off and the loop
    settles again; every voltage the emulator received was within its limits, and on
    SIGINT the last one is the safe voltage."""
    from pea_stage.backends.gcs_emulator import GcsEmulator, voltage_violations

    ns = "/pb_gcs"
    out = tmp_path
    with GcsEmulator("realistic", port=0, rate_hz=10_000.0, servo_on=True) as emulator:
        host, port = emulator.address
        rig = Rig(ns)
        nodes = {}
        try:
            nodes["plant"] = plant(
                ns, out / "plant.log", "-p", "backend:=pi_gcs", "-p", "timing:=realtime",
                "-p", f"rate_hz:={EMU_RATE_HZ}", "-p", f"pi_gcs.port:={port}",
                "-p", "u_min:=-4.0", "-p", "u_max:=20.0", "-p", f"safety.slew_rate:={EMU_SLEW}",
                "-p", "recovery_backoff_s:=0.1", "-p", "recovery_backoff_max_s:=0.8",
                "-p", "pi_gcs.timeout_s:=0.5")
            assert wait_for_line(out / "plant.log", "started", 60), \
                (out / "plant.log").read_text()
            nodes["controller"] = start_node("controller", *controller_args(ns, out),
                                             log=out / "controller.log")
            nodes["trajectory"] = start_node(
                "trajectory", "-r", f"__ns:={ns}", "-p", "timing:=realtime",
                "-p", f"sample_rate_hz:={EMU_RATE_HZ}", "-p", "chunk_duration:=0.02",
                "-p", "experiment:=step", "-p", "step.amplitude_um:=10.0",
                "-p", "step.duration:=600.0", log=out / "trajectory.log")

            def position():
                with rig.listener.lock:
                    return rig.states[-1].position[0] * 1e6 if rig.states else None

            def settled():
                x = position()
                return x is not None and abs(x - 10.0) < 0.2

            wait_until(lambda: wait_for_line(out / "trajectory.log", "starts at t =", 0.1),
                       timeout=60, what="the experiment's start")
            wait_until(settled, timeout=60, what="the step settled at 10 µm")
            with rig.listener.lock:
                assert all(len(m.velocity) == 0 for m in rig.states[-50:])  # position only

            # a GCS error code: fault with its text, recovery, settled again
            emulator.set_faults(error=302)
            level, message, _ = wait_until(
                lambda: (s := rig.backend_status()) and s[0] == 2 and s,
                what="the backend fault in diagnostics")
            assert "controller error 302" in message and "Voltage out of limits" in message
            wait_until(lambda: rig.safety()[2]["state"] == "fault", what="safety fault")
            # the emergency ramp (SVA without waiting for the ERR? that reports 302)
            safe_after = wait_until(lambda: rig.backend_status()[2]["safe_after_periods"],
                                    what="the safe voltage reached")
            assert int(safe_after) <= 3
            emulator.clear_faults()
            wait_until(lambda: RECOVERED in (out / "plant.log").read_text(),
                       what="the recovery from the GCS error")
            wait_until(settled, timeout=60, what="settled again after the GCS error")

            # a dropped connection: fault, reconnection with back-off, settled again
            recovered = (out / "plant.log").read_text().count(RECOVERED)
            emulator.set_faults(drop=True)
            level, message, _ = wait_until(
                lambda: (s := rig.backend_status()) and s[0] == 2 and "fault" in s[1] and s,
                what="the dropped connection in diagnostics")
            time.sleep(1.0)  # reconnection attempts fail meanwhile
            emulator.clear_faults()
            wait_until(lambda: (out / "plant.log").read_text().count(RECOVERED)
                       > recovered, what="the reconnection")
            wait_until(settled, timeout=60, what="settled again after the reconnection")
            text = (out / "plant.log").read_text()
            assert "next on_error in" in text  # backed off between attempts
            wait_until(lambda: int(rig.backend_status()[2]["recoveries"]) >= 2,
                       what="2 recoveries in diagnostics")
            for name in ("trajectory", "controller"):
                assert stop(nodes.pop(name)) == 0, (out / f"{name}.log").read_text()
            assert stop(nodes.pop("plant"), signal.SIGINT) == 0, (out / "plant.log").read_text()
        finally:
            rig.close()
            for name, process in nodes.items():
                stop(process)
        records = emulator.voltage_log()
    assert records, "the emulator received no voltage"
    assert voltage_violations(records, low=-4.0, high=20.0,
                              max_step=EMU_STEP * (1 + 1e-9)) == []
    assert records[-1].value == 0.0  # the safe voltage, last (after the SIGINT)
    timing = (out / "samples.csv.timing.json")
    if timing.exists():
        print("controller timing:", timing.read_text())
