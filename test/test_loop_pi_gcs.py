"""Faults through the real pipython client against the GCS emulator, with the plant's
hardware loop (pea_stage/backends/loop.py) driving the pi_gcs backend in real time.

For each fault (connection dropped mid-run, replies delayed past the time-out, garbage,
a GCS error code, a stuck sensor) the loop survives, reaches the safe voltage within 3
periods of detecting the fault (the slew limit is set to |u - safe| / 3 periods or
more, here 3 V per period for a command of 8 V), reports the fault's text, and resumes
control when the fault clears. A dropped connection cannot take any voltage: the 3
periods then count from the reconnection, when the loop reads back VOL? and ramps
from there. The emulator logs every voltage it received: none is outside the limits
or more than one slew step from the previous one. No wall-clock speed is asserted:
periods are counted by the loop, waits are on conditions with generous limits.
"""

from __future__ import annotations

import time

import pytest
from polling import wait_for

from pea_stage.backends.gcs_emulator import GcsEmulator, voltage_violations
from pea_stage.backends.loop import HardwareLoop, LoopConfig
from pea_stage.backends.pi_gcs import DeviceFault, PiGcsBackend, PiGcsOptions
from pea_stage.backends.safety_config import SafetyConfig, State

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

RATE = 500.0
PERIOD = 1.0 / RATE
U_CMD = 8.0
STEP_V = 3.0                   # slew limit per period: ceil(8 / 3) = 3 periods to 0 V
SLEW = STEP_V * RATE           # 1500 V/s >= 8 V / (3 × 2 ms) = 1333 V/s
LIMITS = (-4.0, 20.0)
MAX_PERIODS = 20_000           # a generous bound on every wait (≈ 40 s at 500 Hz)


class Rig:
    """The loop in real time on the test's thread, one tick a period."""

    def __init__(self, emulator: GcsEmulator, **options) -> None:
        host, port = emulator.address
        self.backend = PiGcsBackend(PiGcsOptions(**{
            "host": host, "port": port, "timeout_s": 0.1, "connect_timeout_s": 0.5,
            "reconnect_tries": 2, "reconnect_backoff_s": 0.02, "reconnect_backoff_max_s": 0.05,
            "stall_timeout_s": 0.05, "stall_reads": 60, "recovery_voltage": "hold",
            **options}))
        self.lines: list[tuple[str, str]] = []
        self.loop = HardwareLoop(
            self.backend,
            SafetyConfig(period=PERIOD, u_min=LIMITS[0], u_max=LIMITS[1], slew_rate=SLEW,
                         watchdog_periods=100_000, resume_periods=3),
            LoopConfig(rate_hz=RATE, recovery_backoff_s=0.05, recovery_backoff_max_s=0.2),
            name="pi_gcs", log=lambda level, text: self.lines.append((level, text)))
        self.t = 0.0
        self.k = 0
        self.measured = 0

    def start(self) -> None:
        self.loop.configure()
        self.loop.activate(self.t)

    def tick(self) -> None:
        self.t += PERIOD
        self.k += 1
        # a command that moves a little every period (each sent without waiting)
        u = U_CMD + (0.01 if self.k % 2 else 0.0)
        self.loop.command(u, self.t)
        if self.loop.tick(self.t, PERIOD) is not None:
            self.measured += 1
        time.sleep(PERIOD)

    def run_until(self, condition, what: str) -> int:
        for n in range(MAX_PERIODS):
            if condition():
                return n
            self.tick()
        raise AssertionError(f"no {what} within {MAX_PERIODS} periods; log: "
                             f"{self.lines[-8:]}")

    def close(self) -> None:
        self.loop.stop(self.t)


@pytest.mark.parametrize("fault, text", [
    (dict(drop=True), "connection"),
    (dict(delay_ms=300.0), "timeout"),
    (dict(garbage=True), "pi_gcs:"),
    (dict(error=302), "controller error 302: Voltage out of limits"),
    (dict(stall=True), "sensor stalled"),
])
def test_the_loop_survives_reaches_safe_and_resumes(fault, text):
    with GcsEmulator("realistic", port=0, rate_hz=10_000.0, servo_on=True,
                     limits=LIMITS) as emulator:
        rig = Rig(emulator)
        try:
            rig.start()
            loop = rig.loop
            rig.run_until(lambda: abs(loop.u - U_CMD) <= 0.011 and rig.measured > 100,
                          "control at 8 V")
            emulator.set_faults(**fault)
            rig.run_until(lambda: loop.broken is not None, "fault detected")
            assert loop.safety.state is State.FAULT
            assert text.lower() in loop.last_fault.lower(), loop.last_fault
            if "drop" in fault:
                # nothing reaches the controller while it drops every connection
                rig.run_until(lambda: any("could not be sent" in t for _, t in rig.lines),
                              "the emergency ramp refused")
            else:
                rig.run_until(lambda: loop.safe_after_periods is not None,
                              "the emergency ramp")
                assert loop.safe_after_periods <= 3
                # the device took it: the emulator's server thread applies the last
                # command of the ramp when it reads it, a moment after the loop sent it
                wait_for(lambda: emulator.controller.u_command == 0.0, timeout=2.0,
                         what="the emulated controller at the safe voltage")
            rig.run_until(lambda: sum("next on_error" in t for _, t in rig.lines) >= 2,
                          "on_error retries while the fault lasts")
            emulator.clear_faults()
            rig.run_until(lambda: loop.recoveries == 1 and not loop.ramping_in,
                          "the recovery")
            if "drop" in fault:
                assert loop.ramp_in_periods is not None and loop.ramp_in_periods <= 3
                assert any("after reconnecting" in t for _, t in rig.lines)
            rig.run_until(lambda: loop.safety.state is State.ACTIVE
                          and abs(loop.u - U_CMD) <= 0.011, "control resumed")
            rig.run_until(lambda: abs(emulator.controller.u_command - U_CMD) <= 0.011,
                          "8 V on the controller again")
        finally:
            rig.close()
        records = emulator.voltage_log()
    assert records[-1].value == 0.0  # stopped at the safe voltage
    assert voltage_violations(records, low=LIMITS[0], high=LIMITS[1],
                              max_step=STEP_V * (1 + 1e-9)) == []


class CountingGateway:
    """pipython's gateway with every write recorded: a write with a query in it is a
    round trip (the client waits for its replies); SVA alone has no reply."""

    def __init__(self, gateway) -> None:
        self._gateway = gateway
        self.sent: list[str] = []

    def send(self, text):
        self.sent.append(text)
        return self._gateway.send(text)

    def __getattr__(self, name):
        return getattr(self._gateway, name)


def counted(backend: PiGcsBackend) -> CountingGateway:
    link = backend._link
    link.gateway = link.messages._interface = CountingGateway(link.gateway)
    return link.gateway


@pytest.mark.parametrize("every", [1, 4])
def test_one_round_trip_per_period(every):
    with GcsEmulator("realistic", port=0, rate_hz=10_000.0, servo_on=True,
                     limits=LIMITS) as emulator:
        rig = Rig(emulator, error_check_periods=every)
        try:
            rig.start()
            rig.run_until(lambda: rig.measured > 20, "start-up")
            gateway = counted(rig.backend)
            periods = []
            for _ in range(200):
                before = len(gateway.sent)
                rig.tick()
                periods.append(gateway.sent[before:])
        finally:
            rig.close()
    for sent in periods:
        queries = [text for text in sent if "?" in text]
        assert len(queries) == 1, sent   # one round trip: the position query
        assert queries[0].startswith("TSP? 1\n"), sent
        assert all(text.startswith("SVA 1 ") and "ERR?" not in text
                   for text in sent if "?" not in text), sent
    checks = [i for i, sent in enumerate(periods) if any("ERR?" in t for t in sent)]
    assert checks == list(range(checks[0], 200, every)) and checks[0] < every


@pytest.mark.parametrize("every", [1, 4])
@pytest.mark.parametrize("how", ["injected", "refused"])
def test_a_device_error_is_reported_within_error_check_periods(every, how):
    with GcsEmulator("realistic", port=0, rate_hz=10_000.0, servo_on=True,
                     limits=LIMITS) as emulator:
        rig = Rig(emulator, error_check_periods=every)
        try:
            rig.start()
            loop = rig.loop
            rig.run_until(lambda: abs(loop.u - U_CMD) <= 0.011 and rig.measured > 20,
                          "control at 8 V")
            if how == "injected":
                emulator.inject_error(555)  # the next ERR? answers it, once
                code = 555
            else:  # the servo switched on behind the loop's back: every SVA refused
                with emulator.controller.lock:
                    emulator.controller.servo = True
                code = 79
            periods = rig.run_until(lambda: loop.broken is not None, "the device error")
            assert 1 <= periods <= every
            assert f"controller error {code}" in loop.last_fault, loop.last_fault
            with emulator.controller.lock:
                emulator.controller.servo = False
            rig.run_until(lambda: loop.recoveries == 1 and loop.safety.state is State.ACTIVE,
                          "the recovery")
        finally:
            rig.close()


@pytest.mark.parametrize("every", [1, 3])
def test_voltages_wait_for_err_only_in_a_ramp_without_reads(every):
    with GcsEmulator("nominal", port=0, rate_hz=2000, limits=LIMITS) as emulator:
        host, port = emulator.address
        backend = PiGcsBackend(host=host, port=port, timeout_s=2.0, stall_timeout_s=None,
                               error_check_periods=every)
        try:
            backend.configure()
            backend.activate()
            gateway = counted(backend)
            for _ in range(3 * every):  # periods: a read, the command's and the ramp's voltage
                backend.read()
                backend.write(1.0)
                backend.write(1.1)
            assert [t for t in gateway.sent if t.startswith("SVA")] == \
                ["SVA 1 1\n", "SVA 1 1.1\n"] * 3 * every   # none with an ERR?
            emulator.inject_error(555)  # then a ramp with no reads: the writes check it
            for n in range(1, every + 3):
                try:
                    backend.write(1.0 + n / 100)
                except DeviceFault as fault:
                    assert "controller error 555" in str(fault)
                    break
            else:
                raise AssertionError(f"no DeviceFault within {every + 2} writes")
        finally:
            backend.shutdown()
