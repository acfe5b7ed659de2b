"""The fast loop on an NI-DAQmx device, against a fake DAQmx C library that this test
builds with the machine's C compiler, or without one with requirements.txt's ziglang
(test/fake_daqmx, through test/fake_daq.py; no compiler is a failure, not a skip): a
late sample is counted and the loop goes on; an error from a call ends the run with the
output at the safe voltage and the driver's text recorded; a process killed with SIGKILL
while the hardware watchdog is armed leaves the AO at the watchdog's expiration state;
the library built by ziglang runs the loop. No NI hardware or driver is used."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pea_stage.backends import daqmx_c
from pea_stage.backends.fastloop import (C_SAFE_STATUS, F_FAULT, F_K, F_LATE, F_U, F_Y,
                                         FAULT_DAQ, FastLoop)
from pea_stage.backends.safety_config import SafetyConfig
from pea_stage.core.position_pid import PositionPid

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fake_daq import build_library  # noqa: E402

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

ROOT = Path(__file__).resolve().parents[1]
PERIOD = 1e-4
SAFE = 1.5
LIMITS = SafetyConfig(PERIOD, u_min=-4.0, u_max=20.0, slew_rate=1e4, safe_voltage=SAFE)
# the state file's words (fake_daqmx.c, struct fake_state)
MAGIC, PERIOD_NS, SAMPLE, LATE_AT, LATE_CODE_AT, ERROR_AT, ERROR_CALL, ERROR_CODE, AO_WRITES, \
    AI_ECHO, WD_ARMED, WD_EXPIRED, WD_RESETS = range(13)
AO_VALUE, AI_VALUE, ECHO_GAIN, ECHO_OFFSET, WD_EXPIR_STATE = range(5)
CALL = {"wait": 1, "read": 2, "write": 3, "watchdog": 4}
WORDS = 32 + 4096


class Constant:
    """A reference at ``x`` µm for ``duration`` s."""

    def __init__(self, x: float, duration: float) -> None:
        self.x, self.duration = x, duration

    def sample(self, t: float):  # noqa: ARG002
        return (self.x, 0.0, 0.0)


class FakeState:
    """The fake device's memory-mapped state (created here with its defaults)."""

    def __init__(self, path: Path) -> None:
        words = np.zeros(WORDS, dtype=np.int64)
        words[MAGIC] = 0x46414B45
        words[[LATE_AT, LATE_CODE_AT, ERROR_AT]] = -1
        words[AI_ECHO] = 1
        words[16:32].view(np.float64)[ECHO_GAIN] = 1.0
        words.tofile(path)
        self.path = path
        self.words = np.memmap(path, dtype=np.int64, mode="r+", shape=(WORDS,))
        self.floats = self.words[16:32].view(np.float64)


@pytest.fixture(scope="module")
def fake_library() -> Path:
    return build_library()  # no C compiler: FakeDaqBuildError, a failure (not a skip)


@pytest.fixture
def fake(fake_library, tmp_path, monkeypatch):
    state = FakeState(tmp_path / "fake_daqmx.state")
    monkeypatch.setenv(daqmx_c.LIBRARY_ENV, str(fake_library))
    monkeypatch.setenv("FAKE_DAQMX_STATE", str(state.path))
    return state


def chain(**options):
    return daqmx_c.HwTimedChain.open(daqmx_c.Daqmx(), ai_channel="Dev1/ai0",
                                     ao_channel="Dev1/ao0", rate_hz=1.0 / PERIOD,
                                     safe_voltage=SAFE, **options)


def law():
    return PositionPid(period=PERIOD, u_min=-4.0, u_max=20.0)


def test_a_late_sample_is_counted_and_the_loop_goes_on(fake):
    fake.words[LATE_AT] = 300        # isLate set, status 0
    fake.words[LATE_CODE_AT] = 700   # the status -209802 (a missed sample clock)
    daq = chain(watchdog=("Dev1", 2.0))
    loop = FastLoop(law(), None, Constant(30.0, 0.1), limits=LIMITS, daq=daq)
    loop.start().join(timeout=60)
    assert fake.words[WD_ARMED] == 1 and fake.words[WD_RESETS] == loop.count
    assert daq.close() == []
    assert fake.words[WD_ARMED] == 0 and fake.words[WD_EXPIRED] == 0  # stopped, not expired
    assert loop.done and loop.error is None
    records = loop.drain()
    assert records.shape[0] == loop.count == fake.words[SAMPLE]
    np.testing.assert_array_equal(records[:, F_K], np.arange(loop.count))
    assert loop.late_samples == 2
    np.testing.assert_array_equal(np.flatnonzero(records[:, F_LATE] > 0), [300, 700])
    assert not np.any(records[:, F_FAULT])
    # the AI echoes the AO: y = 10 µm/V × the output written before the sample
    np.testing.assert_allclose(records[1:, F_Y], 10.0 * records[:-1, F_U])
    assert fake.words[AO_WRITES] == loop.count + 2  # the chain's safe writes, open and close


@pytest.mark.parametrize("call, code, text", [
    ("read", daqmx_c.SAMPLES_NOT_YET_AVAILABLE, "have not yet been acquired"),
    ("wait", -200279, "not able to keep up"),
    ("write", -200088, "Task specified is invalid"),
])
def test_an_error_ends_the_run_at_the_safe_voltage_with_its_text(fake, call, code, text):
    fake.words[ERROR_AT] = 500
    fake.words[ERROR_CALL] = CALL[call]
    fake.words[ERROR_CODE] = code
    daq = chain()
    loop = FastLoop(law(), None, Constant(30.0, 0.2), limits=LIMITS, daq=daq)
    loop.run()
    assert isinstance(loop.error, daqmx_c.DaqmxError)
    assert loop.error.code == code and loop.error.call == daqmx_c.CALLS[CALL[call]]
    assert text in loop.error.text and str(code) in str(loop.error)
    assert loop.error_at == 500 and loop.written == 501
    assert loop.ctrl[C_SAFE_STATUS] == 0  # the one write of the safe voltage went through
    assert fake.floats[AO_VALUE] == SAFE
    records = loop.drain()
    assert records[-1, F_FAULT] == FAULT_DAQ and records[-1, F_U] == SAFE
    assert not np.any(records[:-1, F_FAULT]) and records[499, F_U] != SAFE
    daq.close()


def test_the_open_refuses_a_library_that_is_not_there(monkeypatch, tmp_path):
    monkeypatch.setenv(daqmx_c.LIBRARY_ENV, str(tmp_path / "missing.so"))
    with pytest.raises(daqmx_c.BackendUnavailable, match="missing.so.*cannot be loaded"):
        daqmx_c.Daqmx()


CHILD = """
import sys
from pea_stage.backends import daqmx_c
from pea_stage.backends.fastloop import FastLoop
from pea_stage.core.position_pid import PositionPid
sys.path.insert(0, {test!r})
from test_fastloop_daq import LIMITS, PERIOD, Constant, chain
daq = chain(watchdog=("Dev1", 0.05))
FastLoop(PositionPid(period=PERIOD, u_min=-4.0, u_max=20.0), None, Constant(30.0, 30.0),
         limits=LIMITS, daq=daq).run()
"""


def test_a_killed_loop_leaves_the_output_at_the_watchdogs_safe_voltage(fake):
    fake.words[PERIOD_NS] = int(PERIOD * 1e9)  # paced by the fake's clock at 10 kHz
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    child = subprocess.Popen([sys.executable, "-c", CHILD.format(test=str(ROOT / "test"))],
                             cwd=ROOT, env=env, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while fake.words[AO_WRITES] < 3000 and child.poll() is None:
            assert time.monotonic() < deadline, "the loop did not start"
            time.sleep(0.05)
        assert child.poll() is None, child.stderr.read().decode()
        assert fake.words[WD_ARMED] == 1 and fake.words[WD_EXPIRED] == 0
        assert abs(fake.floats[AO_VALUE] - SAFE) > 0.5  # the law's output, not the safe one
        assert fake.floats[WD_EXPIR_STATE] == SAFE
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    deadline = time.monotonic() + 5
    while fake.words[WD_EXPIRED] == 0:
        assert time.monotonic() < deadline, "the watchdog did not expire"
        time.sleep(0.01)
    assert fake.floats[AO_VALUE] == SAFE


ZIG_CHILD = """
import sys
sys.path.insert(0, {test!r})
from test_fastloop_daq import LIMITS, Constant, chain, law
from pea_stage.backends.fastloop import FastLoop
daq = chain()
loop = FastLoop(law(), None, Constant(30.0, 0.05), limits=LIMITS, daq=daq)
loop.run()
assert loop.error is None and daq.close() == [], loop.error
print(loop.count)
"""


def test_without_a_c_compiler_on_path_the_fake_library_builds_with_ziglang(tmp_path):
    """A machine with no cc, gcc or clang: the compiler is requirements.txt's ziglang
    (``python -m ziglang cc``), and the library it builds runs the loop (in a child: this
    process has the library of build_library() loaded already)."""
    import fake_daq

    command = fake_daq.compiler_command(which=lambda name: None)
    assert command == [sys.executable, "-m", "ziglang", "cc"]
    library = fake_daq.compile_library(tmp_path / "zig", command)  # checks the layout too
    state = FakeState(tmp_path / "fake_daqmx.state")
    env = dict(os.environ, PYTHONPATH=str(ROOT), FAKE_DAQMX_STATE=str(state.path),
               **{daqmx_c.LIBRARY_ENV: str(library)})
    done = subprocess.run([sys.executable, "-c", ZIG_CHILD.format(test=str(ROOT / "test"))],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert int(done.stdout.split()[-1]) == 501 == state.words[SAMPLE]  # t = 0 … 0.05 s, 10 kHz
