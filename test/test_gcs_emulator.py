"""The GCS 2 emulator: wire format, commands, real-time stage, faults, voltage log, admin
port, schedule and the console script. The client side is PI's pipython where it
matters (handshake) and a bare socket where the bytes on the wire are the point."""

import csv
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from polling import WAIT_S, wait_for

from pea_stage.backends.gcs_emulator import GcsEmulator, admin_command, voltage_violations
from pea_stage.backends.gcs_faults import (Faults, ScheduledFault, parse_fault_assignments,
                                           parse_fault_spec)
from pea_stage.backends.gcs_protocol import VoltageRecord
from pea_stage.core.errors import ParameterError
from pea_stage.core.model import StageModel

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

ROOT = Path(__file__).resolve().parents[1]


class Wire:
    """A bare GCS client: send lines, read one reply (up to the LF not after a space)."""

    def __init__(self, address, timeout=WAIT_S):
        self.sock = socket.create_connection(address, timeout=timeout)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def send(self, text: str) -> None:
        self.sock.sendall(text.encode("cp1252"))

    def reply(self) -> str:
        data = b""
        while not (data.endswith(b"\n") and not data.endswith(b" \n")):
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError(f"closed after {data!r}")
            data += chunk
        return data.decode("cp1252")

    def query(self, text: str) -> str:
        self.send(text + "\n")
        return self.reply()

    def error(self) -> int:
        return int(self.query("ERR?"))

    def close(self):
        self.sock.close()


@pytest.fixture
def emulator():
    with GcsEmulator("nominal", port=0, rate_hz=2000) as emu:
        yield emu


@pytest.fixture
def wire(emulator):
    client = Wire(emulator.address)
    yield client
    client.close()


def test_pipython_handshake_and_queries(emulator):
    from pipython.pidevice.gcscommands import GCSCommands
    from pipython.pidevice.gcsmessages import GCSMessages
    from pipython.pidevice.interfaces.pisocket import PISocket

    host, port = emulator.address
    gateway = PISocket(host=host, port=port)
    try:
        pidevice = GCSCommands(GCSMessages(gateway))  # sends CSV? and ERR?
        assert type(pidevice.gcscommands).__name__ == "GCS2Commands"
        assert pidevice.qIDN().strip() == "pea_stage,GCS2 emulator,0,0.1.0"
        assert pidevice.axes == ["1"]
        assert pidevice.qCSV() == 2.0
        # HLP? is a multi-line reply; pipython parses it into the function list
        assert {"qIDN", "SVA", "qSVA", "SVO", "qSVO", "qTSP", "qPOS", "qVOL", "qVMA", "qVMI",
                "STP", "HLT", "StopAll"} <= set(pidevice.funcs)
        assert pidevice.qSVO()["1"] is True  # servo on at power-up
        assert pidevice.qVMI(1)[1] == -5.0 and pidevice.qVMA(1)[1] == 20.0
        assert pidevice.qERR() == 0
        pidevice.SVO("1", False)
        pidevice.SVA("1", 1.25)
        assert pidevice.qSVA("1")["1"] == 1.25
        pidevice.StopAll(noraise=True)  # chr(24) with no LF, then ERR? answers 10
        assert pidevice.IsControllerReady() is True
        assert pidevice.IsMoving()["1"] is False
    finally:
        gateway.close()
    assert [command for _, command in emulator.controller.stops] == ["#24"]


def test_wire_format_and_error_codes(emulator, wire):
    help_text = wire.query("HLP?")
    lines = help_text.split("\n")[:-1]
    assert len(lines) > 10
    assert all(line.endswith(" ") for line in lines[:-1])  # every line but the last
    assert not lines[-1].endswith(" ") and help_text.endswith("\n")
    assert re.fullmatch(r"1=-?\d+(\.\d+)?(e-?\d+)?\n", wire.query("TSP? 1"))
    assert wire.query("SVO?") == "1=1\n"
    assert wire.query("TMN? 1") == "1=-25\n" and wire.query("TMX?") == "1=125\n"
    # a query for two items answers two lines, the first ending in " \n"
    assert wire.query("VMA? 1 1") == "1=20 \n1=20\n"
    cases = [("SVA 1 2.0", 79),      # open loop with the servo on
             ("FOO 1", 2),           # unknown command
             ("SVO 2 0", 15),        # invalid axis
             ("SVO 1 7", 1),         # syntax
             ("VOL? 3", 23)]         # illegal channel (and no reply)
    for command, code in cases:
        wire.send(command + "\n")
        assert wire.error() == code, command
        assert wire.error() == 0  # ERR? clears the register
    wire.send("SVO 1 0\nSVA 1 25\n")  # above VMA: refused
    assert wire.error() == 302
    wire.send("SVA 1 3.5\n")
    assert wire.error() == 0
    assert wire.query("SVA? 1") == "1=3.5\n"
    wire.send("STP\n")
    assert wire.error() == 10
    wire.send("HLT 1\n")
    assert wire.error() == 10
    wire.send("\x18")  # a control character is a command by itself
    assert wire.error() == 10
    log = emulator.voltage_log()
    assert [(r.value, r.accepted) for r in log] == [(2.0, False), (25.0, False), (3.5, True)]
    assert emulator.voltages_refused == 2


def test_stage_follows_the_voltage_in_real_time(emulator, wire):
    device = emulator.controller
    wire.send("SVO 1 0\nSVA 1 2.0\n")
    applied = device.now()
    gain = StageModel().static_gain
    # 0.3 s of stage time: the 522 Hz mode rings with a 11 ms time constant, so the stage
    # has settled (on a loaded machine two queries can be far apart in stage time)
    wait_for(lambda: device.now() > applied + 0.3, what="0.3 s of stage time after 2 V")
    position = float(wire.query("TSP? 1").split("=")[1])
    assert position == pytest.approx(2.0 * gain, abs=1e-3 * gain)  # the static response
    assert float(wire.query("POS? 1").split("=")[1]) == pytest.approx(position, abs=0.01)
    assert float(wire.query("VOL? 1").split("=")[1]) == 2.0
    t0, x0 = device.now(), device.true_position
    wire.send("SVA 1 0\n")
    wait_for(lambda: abs(device.true_position) < 1e-3 * gain, what="the return to 0 µm")
    assert device.now() > t0 and x0 > 10.0


def test_realistic_stage_behind_the_emulator():
    with GcsEmulator("realistic", port=0, rate_hz=2000) as emu:
        wire = Wire(emu.address)
        try:
            assert wire.query("VMI? 1") == "1=-4\n"  # the preset's amplifier limits
            wire.send("SVO 1 0\nSVA 1 5\n")
            gain = StageModel().static_gain
            assert wire.error() == 0
            applied = emu.voltage_log()[0].t
            wait_for(lambda: emu.controller.now() > applied + 0.2,
                     what="0.2 s of stage time after the step")
            values = []
            for _ in range(20):
                values.append(float(wire.query("TSP? 1")[2:]))
                time.sleep(0.002)  # a few periods of the stage (2 kHz) apart
            # hysteresis and creep: near, not at, the nominal static gain
            assert all(0.85 * 5 * gain < v < 1.1 * 5 * gain for v in values), values
            assert len(set(values)) > 5  # sensor noise: the reading moves
        finally:
            wire.close()


def test_delay_garbage_and_error_faults(emulator, wire):
    emulator.set_faults(delay_ms=300)
    start = time.monotonic()
    assert wire.query("SVO? 1") == "1=1\n"
    assert time.monotonic() - start >= 0.3
    emulator.set_faults(delay_ms=0, garbage=True)
    reply = wire.query("SVO? 1")
    assert reply.endswith("\n") and reply != "1=1\n" and "\n" not in reply[:-1]
    emulator.set_faults(garbage=False, error=555)
    assert wire.error() == 555 and wire.error() == 555  # sticky while set
    emulator.set_faults(error=0)
    assert wire.error() == 0
    emulator.inject_error(1063)
    assert wire.error() == 1063 and wire.error() == 0  # once
    assert emulator.faults == Faults()


def test_drop_closes_connections_until_cleared(emulator, wire):
    assert wire.query("SVO?") == "1=1\n"
    wait_for(lambda: emulator.connection_count == 1, what="the connection")
    emulator.set_faults(drop=True)
    with pytest.raises((ConnectionError, OSError)):
        wire.query("SVO?")
    refused = Wire(emulator.address)
    with pytest.raises((ConnectionError, OSError)):
        refused.query("SVO?")
    refused.close()
    emulator.clear_faults()
    again = Wire(emulator.address)
    assert again.query("SVO?") == "1=1\n"  # the device kept its state
    again.close()
    assert emulator.connections_total == 2


def test_stall_freezes_the_sensor():
    with GcsEmulator("realistic", port=0, rate_hz=2000) as emu:
        wire = Wire(emu.address)
        try:
            wire.send("SVO 1 0\nSVA 1 3\n")
            emu.set_faults(stall=True)
            frozen = set()
            for _ in range(20):
                frozen |= {wire.query("TSP? 1"), wire.query("POS? 1")}
                time.sleep(0.002)
            assert len({v.split("=")[1] for v in frozen}) == 1
            assert abs(emu.controller.true_position - float(frozen.pop().split("=")[1])) > 0.01
            emu.set_faults(stall=False)
            values = set()
            for _ in range(20):
                values.add(wire.query("TSP? 1"))
                time.sleep(0.002)
            assert len(values) > 5
        finally:
            wire.close()


def test_fault_values_are_validated(emulator):
    with pytest.raises(ParameterError, match="faults.delay_ms"):
        emulator.set_faults(delay_ms=-1)
    with pytest.raises(ParameterError, match="fault = 'slow'"):
        emulator.set_faults(slow=True)
    with pytest.raises(ParameterError, match="faults.error"):
        Faults(error=1.5)
    assert parse_fault_assignments("delay=20 garbage error=302") == {
        "delay_ms": 20.0, "garbage": True, "error": 302}
    with pytest.raises(ParameterError, match="a number of ms"):
        parse_fault_assignments("delay_ms=soon")
    assert parse_fault_spec("drop@5+1") == ScheduledFault("drop", True, 5.0, 1.0)
    assert parse_fault_spec("error=302@4") == ScheduledFault("error", 302, 4.0, None)
    for bad in ("drop", "drop@-1", "drop@1+0", "nothing@1", "delay_ms@1", "drop stall@1"):
        with pytest.raises(ParameterError, match="--fault|fault"):
            parse_fault_spec(bad)


def test_schedule_counts_from_the_first_connection():
    schedule = (parse_fault_spec("error=302@0.2+0.3"),)
    with GcsEmulator("nominal", port=0, rate_hz=1000, schedule=schedule) as emu:
        time.sleep(0.3)
        assert emu.faults.error == 0  # nothing before a client connects
        wire = Wire(emu.address)
        try:
            wait_for(lambda: wire.error() == 302, what="the scheduled error")
            wait_for(lambda: wire.error() == 0, what="the end of the scheduled error")
        finally:
            wire.close()


def test_voltage_log_in_memory_and_csv(tmp_path):
    path = tmp_path / "volts.csv"
    with GcsEmulator("nominal", port=0, rate_hz=1000, csv_path=path) as emu:
        wire = Wire(emu.address)
        wire.send("SVO 1 0\n" + "".join(f"SVA 1 {0.5 * k}\n" for k in range(10)) + "SVA 1 99\n")
        assert wire.error() == 302
        wire.close()
        log = emu.voltage_log()
    assert [r.value for r in log] == [0.5 * k for k in range(10)] + [99.0]
    assert [r.accepted for r in log] == [True] * 10 + [False]
    assert all(b.t >= a.t for a, b in zip(log, log[1:]))
    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    assert [float(r["voltage_v"]) for r in rows] == [r.value for r in log]
    assert [r["accepted"] for r in rows] == ["1"] * 10 + ["0"]
    assert voltage_violations(log[:10], low=0.0, high=4.5, max_step=0.5) == []
    problems = voltage_violations(log, low=0.0, high=4.0, max_step=0.4)
    assert len(problems) == 9 + 1 + 1 + 1 + 1  # 9 steps of 0.5, 4.5 and 99 too high, refused
    assert problems[-1].startswith("#10 at ") and "a step of 94.5 V > 0.4 V" in problems[-1]


def test_voltage_violations_names_each_problem():
    records = [VoltageRecord(0.0, "1", 1.0, True), VoltageRecord(0.1, "1", 1.2, True),
               VoltageRecord(0.2, "1", 9.0, False)]
    assert voltage_violations(records, low=0, high=10, max_step=0.5) == [
        "#2 at 0.200000 s: 9.0 V refused by the device",
        "#2 at 0.200000 s: 1.2 -> 9.0 V, a step of 7.8 V > 0.5 V"]
    assert voltage_violations(records[:2], low=0, high=1.1) == [
        "#1 at 0.100000 s: 1.2 V outside [0, 1.1] V"]


def test_admin_port():
    with GcsEmulator("nominal", port=0, rate_hz=1000, admin_port=0) as emu:
        admin = emu.admin_address
        assert admin_command(admin, "fault delay_ms=5 stall") == \
            'ok {"delay_ms": 5.0, "stall": true}'
        assert emu.faults.stall and emu.faults.delay_ms == 5.0
        assert admin_command(admin, "error_once 7").startswith("ok")
        wire = Wire(emu.address)
        assert wire.error() == 7
        wire.send("SVO 1 0\nSVA 1 1.5\n")
        assert wire.error() == 0
        wire.close()
        assert admin_command(admin, "clear") == "ok {}" and emu.faults == Faults()
        assert admin_command(admin, "voltages") == 'ok [[%r, "1", 1.5, true]]' % \
            emu.voltage_log()[0].t
        assert '"servo": false' in admin_command(admin, "status")
        assert admin_command(admin, "reboot").startswith("error admin command = 'reboot'")
        assert admin_command(admin, "fault speed=3").startswith("error fault = 'speed'")


def _start_cli(*args, tmp_path):
    process = subprocess.Popen(
        [sys.executable, "-m", "pea_stage.tools.gcs_emulator", "--port", "0", *args],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT)))
    return process


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_console_script_serves_and_exits_0_on_signals(tmp_path, sig):
    process = _start_cli("--admin-port", "0", "--log-csv", "v.csv", "--servo-off",
                         tmp_path=tmp_path)
    try:
        line = process.stdout.readline()
        match = re.search(r"listening on 127\.0\.0\.1:(\d+); admin on 127\.0\.0\.1:(\d+)", line)
        assert match, line
        assert "servo off" in line and "stage realistic" in line
        wire = Wire(("127.0.0.1", int(match.group(1))))
        wire.send("SVA 1 1.0\n")
        assert wire.error() == 0
        wire.close()
        assert '"voltages": 1' in admin_command(("127.0.0.1", int(match.group(2))), "status")
        process.send_signal(sig)
        out, err = process.communicate(timeout=WAIT_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 0, err
    assert "1 voltage(s) received (0 refused)" in out
    assert (tmp_path / "v.csv").read_text().splitlines()[1].endswith(",1,1.0,1")


def test_console_script_refuses_bad_arguments(tmp_path):
    for args, message in [(("--stage", "no_such_stage"), "unknown stage 'no_such_stage'"),
                          (("--fault", "drop@x"), "--fault = 'drop@x' is invalid"),
                          (("--delay-ms", "-3"), "faults.delay_ms"),
                          (("--voltage-limits", "5", "1"), "limits = (5.0, 1.0) is invalid")]:
        process = _start_cli(*args, tmp_path=tmp_path)
        out, err = process.communicate(timeout=WAIT_S)
        assert process.returncode == 2 and message in err, (args, err)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        process = subprocess.run(
            [sys.executable, "-m", "pea_stage.tools.gcs_emulator", "--port", str(port)],
            cwd=tmp_path, capture_output=True, text=True, timeout=WAIT_S,
            env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert process.returncode == 2 and f"cannot listen on 127.0.0.1:{port}" in process.stderr


# -- bind address --------------------------------------------------------------------
def _other_local_address() -> str | None:
    """An address of this machine that is not loopback (None if there is none)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect(("192.0.2.1", 9))  # TEST-NET-1: nothing is sent over UDP
            address = probe.getsockname()[0]
        except OSError:
            return None
    return None if address.startswith("127.") or address == "0.0.0.0" else address


def test_listens_on_loopback_only_unless_told():
    with GcsEmulator("nominal", port=0, rate_hz=1000, admin_port=0) as emu:
        assert emu.bind == "127.0.0.1"
        assert emu.address[0] == "127.0.0.1" and emu.admin_address[0] == "127.0.0.1"
        assert emu._server.socket.getsockname()[0] == "127.0.0.1"
        other = _other_local_address()
        if other is not None:  # the same port on another interface of this machine
            with pytest.raises(OSError):
                socket.create_connection((other, emu.address[1]), timeout=1.0).close()
        Wire(emu.address).close()
    with GcsEmulator("nominal", bind="0.0.0.0", port=0, rate_hz=1000) as emu:
        assert emu.address[0] == "0.0.0.0"
    with pytest.raises(ParameterError, match="bind"):
        GcsEmulator("nominal", bind="0.0.0.0", host="127.0.0.1", port=0)


def test_console_script_bind_option(tmp_path):
    process = _start_cli("--bind", "127.0.0.1", tmp_path=tmp_path)
    try:
        line = process.stdout.readline()
        assert re.search(r"listening on 127\.0\.0\.1:\d+", line), line
        process.send_signal(signal.SIGTERM)
        out, err = process.communicate(timeout=WAIT_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 0 and "note:" not in err, err
    assert "analog control input off" in out


# -- parameters: the analog control input (E-727 0x06000500) ---------------------------
def test_analog_control_parameter_through_pipython(emulator):
    from pipython.pidevice.gcscommands import GCSCommands
    from pipython.pidevice.gcserror import GCSError
    from pipython.pidevice.gcsmessages import GCSMessages
    from pipython.pidevice.interfaces.pisocket import PISocket

    from pea_stage.backends.pi_gcs_transport import socket_class

    source = 0x06000500
    host, port = emulator.address
    # pipython's PISocket, kept out of its class-wide connection callbacks (the one
    # another test left there would be called on this connection)
    gateway = socket_class(PISocket, GCSError, "cp1252")(host, port, connect_timeout=2.0,
                                                        wait=True)
    try:
        gcs = GCSCommands(GCSMessages(gateway))
        assert gcs.qSPA("1", source) == {"1": {source: 0}}
        assert gcs.qCCL() == 0
        with pytest.raises(GCSError) as refused:  # command level 0: protected
            gcs.SPA("1", source, 2)
        assert refused.value.val == 60
        with pytest.raises(GCSError) as refused:
            gcs.CCL(1, "wrong")
        assert refused.value.val == 56
        gcs.CCL(1, "advanced")
        assert gcs.qCCL() == 1
        for item, parameter, value, code in [("1", source, 7, 17), ("2", source, 2, 15),
                                             ("1", 0x06000501, 0, 54)]:
            with pytest.raises(GCSError) as refused:
                gcs.SPA(item, parameter, value)
            assert refused.value.val == code
        gcs.SPA("1", source, 2)
        assert gcs.qSPA("1", source)["1"][source] == 2   # volatile memory
        assert gcs.qSEP("1", source)["1"][source] == 0   # the power-on value: unchanged
        assert gcs.qSPA() == {"1": {source: 2}}          # every parameter
        gcs.CCL(0)
        assert gcs.qERR() == 0
    finally:
        gateway.close()
    assert emulator.controller.analog_control == 2
    assert emulator.status()["analog_control"] == 2
    wire = Wire(emulator.address)
    assert wire.query("SPA? 1 0x06000500") == "1 0x06000500=2\n"
    assert wire.query(f"SEP? 1 {source}") == "1 0x06000500=0\n"
    assert "0x06000500=\t1\t1\tINT\t" in wire.query("HPA?")
    wire.close()


def test_sched_fifo_is_validated_and_reported():
    with pytest.raises(ParameterError, match="sched_fifo_priority"):
        GcsEmulator("nominal", port=0, sched_fifo_priority=100)
    with GcsEmulator("nominal", port=0, rate_hz=1000) as emu:
        assert emu.status()["sched_fifo"] == "off"
    with GcsEmulator("nominal", port=0, rate_hz=1000, sched_fifo_priority=10) as emu:
        wire = Wire(emu.address)
        assert wire.error() == 0
        wire.close()
        assert emu.status()["sched_fifo"] in ("applied: priority 10",) or \
            emu.status()["sched_fifo"].startswith("refused:")
    cpu = min(os.sched_getaffinity(0))
    with GcsEmulator("nominal", port=0, rate_hz=1000, cpu_affinity=(cpu,)) as emu:
        wire = Wire(emu.address)
        assert wire.error() == 0
        wire.close()
        assert emu.status()["sched_fifo"] == f"off, CPU {cpu}"
