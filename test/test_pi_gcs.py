"""The pi_gcs backend through PI's real pipython client against the GCS emulator on
loopback: options, life cycle, an open-loop run, every fault (raised as BackendFault
within the time-out, recovered by on_error once the fault clears), RS-232 over a
pseudo-terminal, and pipython missing."""

import math
import sys
import time

import pytest
from polling import WAIT_S, wait_for

from pea_stage.backends import pi_gcs
from pea_stage.backends.base import BackendInfo
from pea_stage.backends.errors import BackendError, BackendFault, BackendUnavailable
from pea_stage.backends.gcs_emulator import GcsEmulator
from pea_stage.backends.pi_gcs import (ConnectionFault, DeviceFault, PiGcsBackend,
                                       PiGcsOptions, SensorStalled, gcs_error_text)
from pea_stage.core.errors import ParameterError
from pea_stage.core.model import StageModel

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

GAIN = StageModel().static_gain
# quick recovery for the tests: 3 tries, 0 / 10 / 20 ms apart
FAST = dict(reconnect_tries=3, reconnect_backoff_s=0.01, reconnect_backoff_max_s=0.02)


@pytest.fixture
def emulator():
    with GcsEmulator("nominal", port=0, rate_hz=2000, limits=(-2.0, 15.0)) as emu:
        yield emu


def backend_for(emu, **options) -> PiGcsBackend:
    host, port = emu.address
    return PiGcsBackend(host=host, port=port, **{"stall_timeout_s": None, "timeout_s": 2.0,
                                                 **FAST, **options})


@pytest.fixture
def active(emulator):
    backend = backend_for(emulator)
    backend.configure()
    backend.activate()
    yield backend
    backend.shutdown()


def assert_log_within(emu, low, high):
    log = emu.voltage_log()
    assert log, "the emulator received no voltage"
    assert all(r.accepted and low <= r.value <= high for r in log), \
        [r for r in log if not (r.accepted and low <= r.value <= high)]


# -- options -----------------------------------------------------------------------
def test_options_are_keyword_only_and_validated():
    with pytest.raises(TypeError):
        PiGcsOptions("127.0.0.1")  # noqa: the fields are keyword-only
    cases = [(dict(port=0), "pi_gcs.port = 0 is invalid: allowed an integer TCP port"),
             (dict(port=True), "pi_gcs.port"),
             (dict(host=""), "pi_gcs.host"),
             (dict(axis="1 2"), "pi_gcs.axis"),
             (dict(channel=0), "pi_gcs.channel"),
             (dict(sensor_query="VOL?"), "allowed one of TSP\\?, POS\\?"),
             (dict(timeout_s=0), "pi_gcs.timeout_s = 0 is invalid"),
             (dict(timeout_s=math.nan), "pi_gcs.timeout_s"),
             (dict(reconnect_tries=-1), "pi_gcs.reconnect_tries"),
             (dict(reconnect_backoff_s=0.5, reconnect_backoff_max_s=0.1),
              "reconnect_backoff_max_s = 0.1 is invalid: allowed a delay in "
              "reconnect_backoff_s = 0.5"),
             (dict(safe_voltage_v=math.inf), "pi_gcs.safe_voltage_v"),
             (dict(stall_timeout_s=0), "pi_gcs.stall_timeout_s"),
             (dict(baudrate=10), "pi_gcs.baudrate"),
             (dict(serial_port=""), "pi_gcs.serial_port"),
             (dict(io_wait="poll"), "pi_gcs.io_wait")]
    for kwargs, message in cases:
        with pytest.raises(ParameterError, match=message):
            PiGcsOptions(**kwargs)
    with pytest.raises(ParameterError, match="pi_gcs = 'hostname' is invalid"):
        PiGcsOptions.from_mapping({"hostname": "x"})
    assert PiGcsOptions.from_mapping({"port": 50001}).port == 50001
    with pytest.raises(ParameterError, match="pi_gcs = 'prot' is invalid: allowed one of host"):
        PiGcsBackend(prot=50001)  # the keyword form the backend registry uses
    assert PiGcsBackend(PiGcsOptions(port=50002), axis="A").options.port == 50002
    assert PiGcsOptions(reconnect_tries=6, reconnect_backoff_s=0.1,
                        reconnect_backoff_max_s=0.5).reconnect_delays() == \
        (0.0, 0.1, 0.2, 0.4, 0.5, 0.5)
    assert PiGcsOptions(serial_port="/dev/ttyUSB0").where == "serial /dev/ttyUSB0 at 115200 Bd"


def test_without_pipython_the_backend_is_unavailable(monkeypatch):
    monkeypatch.setattr(pi_gcs, "_PIPYTHON", None)
    for name in [m for m in sys.modules if m == "pipython" or m.startswith("pipython.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "pipython", None)  # import pipython fails
    backend = PiGcsBackend()
    with pytest.raises(BackendUnavailable, match="needs PI's pipython package.*pip install"):
        backend.configure()


def test_gcs_error_texts_come_from_pipython():
    from pipython.pidevice.gcserror import GCSError

    for code in (1, 2, 10, 302, -7, 555):
        assert gcs_error_text(code) == GCSError.translate_error(code).rsplit(" ", 1)[0]
    assert gcs_error_text(302) == "Voltage out of limits"
    assert gcs_error_text(987654) == "unknown error"


# -- life cycle ---------------------------------------------------------------------
def test_configure_reports_the_controller(emulator):
    backend = backend_for(emulator)
    info = backend.configure()
    assert isinstance(info, BackendInfo)
    assert (info.name, info.u_min, info.u_max) == ("pi_gcs", -2.0, 15.0)  # VMI?, VMA?
    assert (info.position_min, info.position_max) == (-25.0, 125.0)      # TMN?, TMX?
    assert info.measures_velocity is False
    assert "pea_stage,GCS2 emulator,0" in info.description and "TSP?" in info.description
    assert emulator.controller.servo is True  # configure changes nothing on the device
    with pytest.raises(BackendError, match="write before activate"):
        backend.write(1.0)
    backend.shutdown()
    backend.shutdown()  # idempotent
    with pytest.raises(BackendError, match="shut down"):
        backend.read()
    assert emulator.voltage_log() == []


def test_configure_refuses_what_it_cannot_drive(emulator):
    with pytest.raises(BackendUnavailable, match="axis 'A' not on the controller"):
        backend_for(emulator, axis="A").configure()
    with pytest.raises(BackendUnavailable,
                       match=r"safe_voltage_v = 16.0 V is outside the controller's limits "
                             r"\[-2.0, 15.0\]"):
        backend_for(emulator, safe_voltage_v=16.0).configure()
    # the controller does not answer a query it refuses: the time-out, then ERR? says why
    with pytest.raises(BackendUnavailable,
                       match=r"VMI\?: Timeout error .* then ERR\? = 23: Illegal axis or channel"):
        backend_for(emulator, channel=2, timeout_s=0.3).configure()
    host, port = emulator.address
    emulator.close()
    with pytest.raises(BackendUnavailable, match=f"cannot connect to TCP {host}:{port}"):
        PiGcsBackend(host=host, port=port, connect_timeout_s=2.0).configure()


def test_open_loop_run_follows_the_static_gain(emulator, active):
    device = emulator.controller
    assert device.servo is False  # activate: SVO 1 0
    assert emulator.voltage_log()[0].value == 0.0  # then the safe voltage
    for u in (1.0, 2.5, 0.5):
        active.write(u)
        # the nominal stage settles (522 Hz mode, damping 0.028) at u times its gain
        wait_for(lambda: abs(active.read().position - u * GAIN) < 1e-3 * u * GAIN,
                 what=f"the static response to {u} V")
        assert device.voltage == u  # VOL?: what the amplifier puts out
    reading = active.read()
    assert math.isnan(reading.velocity) and reading.stamp <= time.monotonic()
    active.deactivate()
    assert emulator.voltage_log()[-1].value == 0.0  # deactivate: the safe voltage
    with pytest.raises(BackendError, match="write before activate"):
        active.write(1.0)
    assert_log_within(emulator, -2.0, 15.0)


def test_pos_query_and_safe_voltage(emulator):
    backend = backend_for(emulator, sensor_query="POS?", safe_voltage_v=1.0)
    backend.configure()
    backend.activate()
    assert emulator.voltage_log()[-1].value == 1.0
    wait_for(lambda: abs(backend.read().position - GAIN) < 1e-2, what="POS? at 1 V")
    backend.write(3.0)
    backend.shutdown()  # active: the safe voltage first
    assert [r.value for r in emulator.voltage_log()] == [1.0, 3.0, 1.0]


def test_refused_voltages_are_never_sent(emulator, active):
    before = len(emulator.voltage_log())
    for bad in (15.5, -2.1, math.nan, math.inf, -math.inf, 1e9):
        with pytest.raises(BackendFault, match="refused u = .*nothing sent"):
            active.write(bad)
    assert len(emulator.voltage_log()) == before
    assert active.on_error(BackendFault("refused")) is True  # nothing to repair
    active.activate()
    active.write(15.0)  # the limits themselves are allowed
    active.write(-2.0)
    assert_log_within(emulator, -2.0, 15.0)


def test_spin_wait_pipython_read_loop(emulator):
    backend = backend_for(emulator, io_wait="spin")
    backend.configure()
    backend.activate()
    backend.write(2.0)
    wait_for(lambda: abs(backend.read().position - 2 * GAIN) < 1e-2, what="2 V (spin)")
    backend.shutdown()


def test_pipython_callbacks_do_not_pile_up(emulator):
    from pipython.pidevice.interfaces.pigateway import PIGateway

    callbacks = PIGateway._connection_status_changed_callbacks
    before = list(callbacks)
    backend = backend_for(emulator)
    backend.configure()
    emulator.set_faults(drop=True)  # handshakes fail half-way while it is set
    with pytest.raises(ConnectionFault):
        backend.read()
    assert backend.on_error(ConnectionFault("x")) is False
    emulator.set_faults(drop=False)
    assert backend.on_error(ConnectionFault("x")) is True
    assert callbacks == before  # pipython's class-wide list
    backend.shutdown()


# -- faults -------------------------------------------------------------------------
def test_dropped_connection_then_reconnect(emulator, active):
    active.write(2.0)
    emulator.set_faults(drop=True)
    with pytest.raises(ConnectionFault, match="connection (closed|lost)"):
        active.read()
    with pytest.raises(ConnectionFault):  # refuses until on_error rebuilt the link
        active.write(2.0)
    assert active.on_error(ConnectionFault("drop")) is False  # still dropping: 3 tries
    emulator.clear_faults()
    assert active.on_error(ConnectionFault("drop")) is True
    assert active.reconnects == 1
    # the loop was active: the reconnect left the safe voltage on the controller
    assert emulator.voltage_log()[-1].value == 0.0 and emulator.controller.u_command == 0.0
    active.activate()
    active.write(1.0)
    wait_for(lambda: abs(active.read().position - GAIN) < 1e-2, what="control again")
    assert_log_within(emulator, -2.0, 15.0)


def test_delayed_replies_time_out(emulator):
    backend = backend_for(emulator, timeout_s=0.2)
    backend.configure()
    backend.activate()
    emulator.set_faults(delay_ms=8000)
    start = time.monotonic()
    with pytest.raises(ConnectionFault, match="Timeout error") as raised:
        backend.read()
    elapsed = time.monotonic() - start
    assert raised.value.code == -7
    assert 0.2 <= elapsed < 8.0  # it gave up at the time-out, not at the late reply
    assert backend.on_error(raised.value) is False  # each try times out in the handshake
    emulator.set_faults(delay_ms=0)
    assert backend.on_error(raised.value) is True
    backend.activate()
    backend.write(1.5)
    wait_for(lambda: abs(backend.read().position - 1.5 * GAIN) < 1e-2, what="control again")
    backend.shutdown()


def test_garbage_replies(emulator, active):
    emulator.set_faults(garbage=True)
    with pytest.raises(ConnectionFault) as raised:
        active.read()
    assert raised.value.code == -1004
    assert "unexpected" in str(raised.value).lower()
    assert active.on_error(raised.value) is False
    emulator.set_faults(garbage=False)
    assert active.on_error(raised.value) is True
    active.activate()
    active.write(0.5)
    assert_log_within(emulator, -2.0, 15.0)


@pytest.mark.parametrize("code", [302, 10, 555, 1063])
def test_gcs_error_codes_become_faults_with_their_text(emulator, active, code):
    emulator.inject_error(code)  # the next ERR? answers it once
    active.write(1.0)  # sent without waiting: no ERR? of its own
    with pytest.raises(DeviceFault) as raised:
        active.read()  # the position query and ERR? in one packet
    assert raised.value.code == code
    assert str(raised.value).endswith(f"controller error {code}: {gcs_error_text(code)}")
    assert raised.value.recoverable
    assert active.on_error(raised.value) is True
    active.activate()
    active.write(1.0)


def test_a_persistent_error_code_blocks_recovery(emulator, active):
    emulator.set_faults(error=302)
    active.write(1.0)
    with pytest.raises(DeviceFault, match="controller error 302: Voltage out of limits"):
        active.read()
    assert active.on_error(DeviceFault("x", code=302)) is False
    emulator.clear_faults()
    assert active.on_error(DeviceFault("x", code=302)) is True
    active.activate()
    active.write(1.0)


def test_stalled_sensor():
    with GcsEmulator("realistic", port=0, rate_hz=2000) as emu:
        backend = backend_for(emu, stall_timeout_s=0.05, stall_reads=30)
        backend.configure()
        backend.activate()
        backend.write(2.0)
        for _ in range(60):  # the noisy sensor moves: no stall
            backend.read()
            time.sleep(0.002)
        emu.set_faults(stall=True)

        def stalled():
            try:
                backend.read()
            except SensorStalled as fault:
                return fault
            return None

        fault = wait_for(stalled, what="the stall to be detected")
        assert "sensor stalled" in str(fault) and fault.code is None
        backend.write(0.0)  # the link still works: the safe voltage goes through
        wait_for(lambda: emu.controller.u_command == 0.0, what="the safe voltage applied")
        assert backend.on_error(fault) is False  # still stuck
        emu.set_faults(stall=False)
        assert backend.on_error(fault) is True
        backend.activate()
        backend.read()
        backend.shutdown()
        assert_log_within(emu, -4.0, 20.0)


def test_reconnecting_to_another_controller_is_refused():
    with GcsEmulator("nominal", port=0, rate_hz=1000, serial="111") as first:
        host, port = first.address
        backend = PiGcsBackend(host=host, port=port, **FAST)
        backend.configure()
    with GcsEmulator("nominal", host=host, port=port, rate_hz=1000, serial="222"):
        with pytest.raises(ConnectionFault) as raised:
            backend.read()
        assert backend.on_error(raised.value) is False
        with pytest.raises(ConnectionFault, match="reconnected to a different controller") \
                as refused:
            backend.read()
        assert refused.value.recoverable is False
    backend.shutdown()


def test_rs232_through_a_pseudo_terminal():
    with GcsEmulator("nominal", port=0, rate_hz=2000) as emu:
        backend = PiGcsBackend(serial_port=emu.open_pty(), baudrate=115200, timeout_s=2.0,
                               stall_timeout_s=None)
        info = backend.configure()
        assert "serial /dev/" in info.description
        backend.activate()
        backend.write(2.0)
        wait_for(lambda: abs(backend.read().position - 2 * GAIN) < 1e-2, what="2 V (RS-232)")
        emu.inject_error(302)
        backend.write(1.0)
        with pytest.raises(DeviceFault, match="302"):
            backend.read()
        assert backend.on_error(DeviceFault("x", code=302)) is True
        backend.shutdown()
        assert [r.value for r in emu.voltage_log()] == [0.0, 2.0, 1.0, 0.0]
