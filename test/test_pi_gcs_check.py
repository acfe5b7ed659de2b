"""pi_gcs_check, the first open-loop check, against the GCS emulator."""

import re

import pytest

from pea_stage.backends.gcs_emulator import GcsEmulator
from pea_stage.core.model import StageModel
from pea_stage.tools.pi_gcs_check import main

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)


@pytest.fixture
def emulator():
    with GcsEmulator("nominal", port=0, rate_hz=2000, limits=(-1.0, 10.0)) as emu:
        yield emu


def test_identify_only_writes_nothing(emulator, capsys):
    assert main(["--port", str(emulator.address[1])]) == 0
    out = capsys.readouterr().out
    assert "controller: pea_stage,GCS2 emulator" in out
    assert "voltage limits (VMI?/VMA?): -1 .. 10 V" in out and "sensor at rest:" in out
    assert emulator.voltage_log() == [] and emulator.controller.servo is True


def test_step_measures_the_static_gain(emulator, capsys):
    assert main(["--port", str(emulator.address[1]), "--step-v", "2", "--hold-s", "0.3"]) == 0
    out = capsys.readouterr().out
    gain = float(re.search(r"apparent gain: ([\d.]+) µm/V", out).group(1))
    assert gain == pytest.approx(StageModel().static_gain, rel=0.01)
    assert [r.value for r in emulator.voltage_log()] == [0.0, 2.0, 0.0]


def test_refusals_exit_2(emulator, capsys):
    port = str(emulator.address[1])
    assert main(["--port", port, "--step-v", "11"]) == 2
    assert "--step-v 11.0 V is outside the controller's limits [-1, 10] V" in \
        capsys.readouterr().err
    assert main(["--port", port, "--timeout-s", "0"]) == 2
    assert "pi_gcs.timeout_s = 0.0 is invalid" in capsys.readouterr().err
    emulator.close()
    assert main(["--port", port]) == 2
    assert "cannot connect to TCP 127.0.0.1:" in capsys.readouterr().err
    assert emulator.voltage_log() == []


def test_a_fault_exits_1_and_an_error_at_connect_2(emulator, capsys, monkeypatch):
    from pea_stage.backends.pi_gcs import PiGcsBackend

    write = PiGcsBackend.write

    def failing_write(self, u):
        emulator.inject_error(302)  # the ERR? sent with the next position query answers it
        write(self, u)

    monkeypatch.setattr(PiGcsBackend, "write", failing_write)
    assert main(["--port", str(emulator.address[1]), "--step-v", "1"]) == 1
    assert "fault: pi_gcs: TSP?: controller error 302: Voltage out of limits" in \
        capsys.readouterr().err
    assert [r.value for r in emulator.voltage_log()] == [0.0, 1.0, 0.0]  # back to safe
    emulator.set_faults(error=302)  # every ERR? answers 302, from the handshake on
    assert main(["--port", str(emulator.address[1])]) == 2
    assert "cannot configure the controller" in capsys.readouterr().err


def test_analog_control_sets_the_control_source(emulator, capsys):
    port = str(emulator.address[1])
    assert main(["--port", port, "--analog-control", "2"]) == 0
    out = capsys.readouterr().out
    assert "axis 1: control source analog input 2 (SPA? 0x06000500 = 2; power-on value " \
           "SEP? = 0); servo off" in out
    device = emulator.controller
    assert device.analog_control == 2 and device.servo is False
    assert device.command_level == 0   # put back after the SPA
    assert emulator.voltage_log() == []  # no voltage sent
    assert main(["--port", port, "--analog-control", "3"]) == 1  # no such analog input
    assert "controller error 17: Parameter out of range" in capsys.readouterr().err
    assert device.analog_control == 2 and device.command_level == 0
    assert main(["--port", port, "--analog-control", "0"]) == 0
    assert "control source none (SVA)" in capsys.readouterr().out
    assert device.analog_control == 0
    with pytest.raises(SystemExit) as exited:
        main(["--port", port, "--analog-control", "2", "--step-v", "1"])
    assert exited.value.code == 2
