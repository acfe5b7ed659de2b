"""The fast loop on the DAQ path closed around a simulated stage: the real NI-DAQmx C
calls of the compiled loop (pea_stage.backends.daqmx_c) against the fake DAQmx
library (test/fake_daq.py; a fake, no NI driver or hardware), whose stage is the
realistic preset's linear part with a sensor delay, noise and 16-bit ADC/DAC.

* the fake's stage is the package's stage sample for sample (open loop, no noise);
* every compiled law tracks on it, free-running or paced at 10 kHz, within 10 % of
  the RMSE of the same stage simulated offline (simulate_batch);
* a DAQ fault in the middle of a tracking run ends with the device at the safe
  voltage: late samples (counted, the run goes on), an error from the wait, read or
  write, a removed device (the hardware watchdog takes the output), and the process
  running the loop SIGKILLed (the watchdog's expiration state).
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from pea_stage.analysis.benchmark import PEAK_TO_PEAK_UM, PERIODIC_WINDOW_S
from pea_stage.backends import daqmx_c
from pea_stage.backends.fastloop import C_SAFE_STATUS, F_FAULT, F_U, FAULT_DAQ, FastLoop
from pea_stage.backends.safety_config import SafetyConfig
from pea_stage.core.batch.loop import simulate_batch
from pea_stage.core.laws import build_law
from pea_stage.core.model import StageModel, ZohModel
from pea_stage.core.reference import published_complex
from pea_stage.params import defaults
from pea_stage.presets import flatten

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fake_daq import (DEVICE_CANNOT_BE_ACCESSED, DEVICE_NOT_PRESENT, SF_X,  # noqa: E402
                      FakeDaq, FakeStage, build_library)

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

ROOT = Path(__file__).resolve().parents[1]
RATE = 10_000.0
PERIOD = 1.0 / RATE
LAWS = ("robust_ntsmc", "pid_ff", "irc_pi", "sign_smc")
SAFE = 1.5  # V: the fault tests' safe voltage (the tracking comparisons use 0 V: the
#             offline loop starts with nothing applied)


def stage(**changes) -> FakeStage:
    """The realistic stage's first mode, 1 sample of delay, 2 nm RMS noise, 16-bit ADC
    and DAC, its amplifier limits."""
    values = dict(second_mode=False, delay_samples=1, noise_rms_nm=2.0, bits=16) | changes
    return FakeStage.from_preset("realistic", **values)


def law_config(name: str) -> dict:
    path = ROOT / "config" / "controller" / f"{name}_10khz.yaml"
    shipped = yaml.safe_load(path.read_text())["/**/controller"]["ros__parameters"]
    return defaults("controller") | flatten(shipped)


def limits(config: dict, safe: float) -> SafetyConfig:
    return SafetyConfig(PERIOD, u_min=config["u_min"], u_max=config["u_max"],
                        slew_rate=config["slew_rate"], safe_voltage=safe)


def rmse_pct(x: np.ndarray, xd: np.ndarray) -> float:
    """The true position's error over t >= 0.5 s, % of the complex signal's 38 µm p-p."""
    t = np.arange(x.size) * PERIOD
    window = t >= PERIODIC_WINDOW_S - 1e-12
    return float(100.0 * np.sqrt(np.mean((x[window] - xd[window]) ** 2)) / PEAK_TO_PEAK_UM)


@pytest.fixture(scope="module")
def library() -> Path:
    return build_library()  # no C compiler: FakeDaqBuildError, a failure (not a skip)


@pytest.fixture
def fake(library, tmp_path, monkeypatch) -> FakeDaq:
    device = FakeDaq(tmp_path / "fake_daqmx.state", library)
    for name, value in device.env().items():
        monkeypatch.setenv(name, value)
    return device


def chain(safe: float, **options) -> daqmx_c.HwTimedChain:
    return daqmx_c.HwTimedChain.open(daqmx_c.Daqmx(), ai_channel="Dev1/ai0",
                                     ao_channel="Dev1/ao0", rate_hz=RATE, safe_voltage=safe,
                                     **options)


# -- the fake's stage is the package's --------------------------------------------------
def test_the_fakes_stage_is_the_packages_sample_for_sample(fake):
    """Open loop through the C calls, the parallel second mode, 1.5 samples of delay
    (delay line + all-pass), 16 bits, no noise: the AI is RealisticStage's measurement."""
    fake_stage = FakeStage.from_preset("realistic_mode2", delay_samples=1.5, noise_rms_nm=0.0,
                                       bits=16)
    fake.set_stage(fake_stage)
    daq = chain(0.0)
    phi, gamma = fake.phi_gamma(1)
    zoh = ZohModel.of(StageModel(fake_stage.mode1.a1, fake_stage.mode1.a0, fake_stage.mode1.b0),
                      PERIOD)
    # the fake's C series is within 1.3e-12 of scipy.linalg.expm (the package's Φ, Γ)
    np.testing.assert_allclose(phi, zoh.phi, rtol=1e-11)
    np.testing.assert_allclose(gamma, zoh.gamma, rtol=1e-11)
    offline = fake_stage.offline(PERIOD)
    u = np.concatenate([np.zeros(20), np.full(400, 3.0), np.linspace(3.0, -6.0, 600),
                        np.full(200, 25.0)])  # the last beyond the amplifier's 20 V
    late, value = (ctypes.c_uint32 * 1)(), (ctypes.c_double * 1)()
    measured, expected, true = [], [], []
    for volts in u:
        daq.daqmx.call("DAQmxWaitForNextSampleClock", daq.ai_task, 1.0, late)
        daq.daqmx.call("DAQmxReadAnalogScalarF64", daq.ai_task, 1.0, value, None)
        measured.append(10.0 * value[0])
        expected.append(offline.measure())
        true.append(offline.x)
        daq.daqmx.call("DAQmxWriteAnalogScalarF64", daq.ao_task, 0, 1.0, float(volts), None)
        offline.advance(float(volts))
    daq.close()
    np.testing.assert_allclose(measured, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fake.x_trace(u.size), true, rtol=0, atol=1e-9)
    assert max(true) > 100.0  # the drive reached the clamp: 20 V × 5.46 µm/V
    assert fake.ao == 0.0 and fake.samples == u.size


def test_the_fakes_noise_has_its_rms_and_is_white(fake):
    fake.set_stage(stage(noise_rms_nm=5.0, bits=None, delay_samples=0))
    daq = chain(0.0)
    late, value = (ctypes.c_uint32 * 1)(), (ctypes.c_double * 1)()
    samples = []
    for _ in range(20000):
        daq.daqmx.call("DAQmxWaitForNextSampleClock", daq.ai_task, 1.0, late)
        daq.daqmx.call("DAQmxReadAnalogScalarF64", daq.ai_task, 1.0, value, None)
        samples.append(1e4 * value[0])  # nm
    daq.close()
    assert np.std(samples) == pytest.approx(5.0, rel=0.03)
    assert abs(np.mean(samples)) < 0.2
    assert abs(np.corrcoef(samples[:-1], samples[1:])[0, 1]) < 0.03  # white


def test_a_late_caller_finds_the_stage_the_missed_clocks_on(fake):
    """Paced at 100 Hz, a caller that comes back 35 ms after a clock: isLate, and the
    stage advanced the 3 clocks that passed (at 10, 20, 30 ms) with the AO held (the
    clock runs on its own); in lockstep, 1 sample."""
    for lockstep, advanced in ((False, 3), (True, 1)):
        fake.set_stage(stage(noise_rms_nm=0.0, bits=None, delay_samples=0))
        fake.period_s, fake.lockstep = 1e-2, lockstep
        daq = daqmx_c.HwTimedChain.open(daqmx_c.Daqmx(), ai_channel="Dev1/ai0",
                                        ao_channel="Dev1/ao0", rate_hz=100.0)
        late = (ctypes.c_uint32 * 1)()
        daq.daqmx.call("DAQmxWriteAnalogScalarF64", daq.ao_task, 0, 1.0, 2.0, None)
        for _ in range(3):
            daq.daqmx.call("DAQmxWaitForNextSampleClock", daq.ai_task, 1.0, late)
            assert late[0] == 0
        clocks = fake.clocks
        time.sleep(35e-3)
        daq.daqmx.call("DAQmxWaitForNextSampleClock", daq.ai_task, 1.0, late)
        assert late[0] == 1 and fake.clocks - clocks == advanced
        offline = fake.stage.offline(1e-2)
        for _ in range(fake.clocks):
            offline.advance(2.0)
        assert fake.stage_f[SF_X] == pytest.approx(offline.x, abs=1e-9)  # SF_X: the same x
        daq.close()


# -- closed loop: every compiled law tracks as offline -----------------------------------
def run_daq(fake: FakeDaq, config: dict, reference, *, safe: float = 0.0, **chain_options):
    law = build_law(config)
    daq = chain(safe, **chain_options)
    loop = FastLoop(law, None, reference, limits=limits(config, safe), daq=daq)
    return loop, daq


@pytest.mark.parametrize("paced", [False, True], ids=["free_run", "paced_10khz"])
@pytest.mark.parametrize("name", LAWS)
def test_every_law_tracks_through_the_daq_calls_as_offline(fake, name, paced):
    """Paced: the waits sleep to the fake's 10 kHz clock, in lockstep (a clock the loop
    misses on this shared machine is counted as late, and the stage still advances one
    sample per wait: test_a_late_caller_finds_the_stage_the_missed_clocks_on is the
    physical behaviour)."""
    config = law_config(name)
    fake_stage = stage()
    fake.set_stage(fake_stage)
    fake.period_s = PERIOD if paced else 0.0
    fake.lockstep = True  # a clock this shared machine misses is counted, not simulated
    reference = published_complex(1.0)
    loop, daq = run_daq(fake, config, reference)
    loop.start().join(timeout=120)
    assert loop.done and loop.error is None, loop.error
    assert daq.close() == []
    records = loop.drain()
    assert records.shape[0] == loop.count == fake.samples
    assert not np.any(records[:, F_FAULT])
    xd = np.array([reference.sample(k * PERIOD)[0] for k in range(loop.count)])
    daq_rmse = rmse_pct(fake.x_trace(loop.count), xd)
    offline = simulate_batch([build_law(config)], reference, [fake_stage.offline(PERIOD)],
                             period=PERIOD)
    offline_rmse = rmse_pct(offline.x[0], offline.xd[0])
    print(f"{name} {'paced' if paced else 'free run'}: RMSE {daq_rmse:.4f} % (DAQ) vs "
          f"{offline_rmse:.4f} % (offline); late {loop.late_samples}")
    assert offline_rmse < 5.0  # it tracks
    assert daq_rmse == pytest.approx(offline_rmse, rel=0.10)
    assert fake.ao == 0.0  # the chain's close wrote the safe voltage


def test_without_noise_the_daq_loop_is_the_offline_loop_to_rounding(fake):
    """pid_ff, free run, no noise: the same voltages as simulate_batch (the loop, the
    safety layer and the fake's stage all deterministic)."""
    config = law_config("pid_ff")
    fake_stage = stage(noise_rms_nm=0.0)
    fake.set_stage(fake_stage)
    reference = published_complex(0.5)
    loop, daq = run_daq(fake, config, reference)
    loop.run()
    daq.close()
    records = loop.drain()
    offline = simulate_batch([build_law(config)], reference, [fake_stage.offline(PERIOD)],
                             period=PERIOD)
    np.testing.assert_allclose(records[:, F_U], offline.u[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(fake.x_trace(loop.count), offline.x[0], rtol=0, atol=1e-9)


# -- faults in the middle of a tracking run ----------------------------------------------
def tracking_run(fake: FakeDaq, *, duration: float = 0.5, **chain_options):
    config = law_config("robust_ntsmc")
    fake.set_stage(stage())
    return run_daq(fake, config, published_complex(duration), safe=SAFE, **chain_options)


def test_late_samples_are_counted_and_the_run_goes_on_tracking(fake):
    fake.late_at(flag_at=1200, code_at=2500)                        # isLate; −209802
    fake.inject_error("read", daqmx_c.READ_NOT_COMPLETE_BEFORE_SAMP_CLK, 3700)  # −209800
    loop, daq = tracking_run(fake)
    loop.run()
    assert loop.done and loop.error is None
    assert loop.late_samples == 3
    records = loop.drain()
    assert records.shape[0] == loop.count and not np.any(records[:, F_FAULT])
    x = fake.x_trace(loop.count)
    xd = np.array([published_complex(0.5).sample(k * PERIOD)[0] for k in range(loop.count)])
    assert np.sqrt(np.mean((x[2000:] - xd[2000:]) ** 2)) < 0.05 * PEAK_TO_PEAK_UM  # tracks
    assert abs(fake.ao - SAFE) > 0.5  # the law's output until the end
    assert daq.close() == []
    assert fake.ao == SAFE and fake.u_applied != SAFE  # written; the stage gets it next clock


@pytest.mark.parametrize("call, code", [("wait", -200279), ("read", -200284),
                                        ("write", -200088)])
def test_an_error_mid_run_ends_it_at_the_safe_voltage(fake, call, code):
    fake.inject_error(call, code, 3000)
    loop, daq = tracking_run(fake)
    loop.run()
    assert isinstance(loop.error, daqmx_c.DaqmxError) and loop.error.code == code
    assert loop.error_at == 3000 and loop.ctrl[C_SAFE_STATUS] == 0
    records = loop.drain()
    assert records[-1, F_FAULT] == FAULT_DAQ and records[-1, F_U] == SAFE
    assert abs(records[-2, F_U] - SAFE) > 0.1  # it was tracking, not resting at SAFE
    assert fake.ao == SAFE  # at once, before the chain is closed
    daq.close()
    assert fake.ao == SAFE


@pytest.mark.parametrize("code", [DEVICE_CANNOT_BE_ACCESSED, DEVICE_NOT_PRESENT])
def test_a_removed_device_ends_at_the_watchdogs_safe_voltage(fake, code):
    """Every call fails from sample 3000 on, the loop's safe write too: the device's
    own watchdog (armed, 50 ms) puts the output at the safe voltage."""
    fake.remove_device(3000, code)
    loop, daq = tracking_run(fake, watchdog=("Dev1", 0.05))
    loop.run()
    assert isinstance(loop.error, daqmx_c.DaqmxError) and loop.error.code == code
    assert loop.error_at == 3000
    assert loop.ctrl[C_SAFE_STATUS] == code  # the loop's own safe write did not get through
    assert abs(fake.ao - SAFE) > 0.1  # the law's last output, for now
    errors = daq.close()
    assert errors and all(error.code == code for error in errors)
    deadline = time.monotonic() + 5.0
    while not fake.watchdog["expired"]:
        assert time.monotonic() < deadline, "the watchdog did not expire"
        time.sleep(0.01)
    assert fake.ao == SAFE


CHILD = """
import sys
sys.path.insert(0, {test!r})
from fake_daq import FakeDaq
from test_fastloop_daq_stage import tracking_run
loop, daq = tracking_run(FakeDaq.attach(), duration=30.0, watchdog=("Dev1", 0.05))
loop.run()
"""


def test_a_killed_loop_leaves_the_stage_at_the_watchdogs_safe_voltage(fake):
    fake.period_s = PERIOD  # paced at 10 kHz: the run lasts 30 s unless killed
    env = dict(os.environ, PYTHONPATH=str(ROOT))  # fake.env() is in os.environ (monkeypatch)
    child = subprocess.Popen([sys.executable, "-c", CHILD.format(test=str(ROOT / "test"))],
                             cwd=ROOT, env=env, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while fake.samples < 5000 and child.poll() is None:
            assert time.monotonic() < deadline, "the loop did not start"
            time.sleep(0.05)
        assert child.poll() is None, child.stderr.read().decode()
        assert fake.watchdog["armed"] and not fake.watchdog["expired"]
        assert abs(fake.ao - SAFE) > 0.1 and fake.watchdog["expiration_state_v"] == SAFE
        n = min(fake.samples, 60000)
        x = fake.x_trace(n)
        xd = np.array([published_complex(30.0).sample(k * PERIOD)[0] for k in range(n)])
        assert np.sqrt(np.mean((x[2000:] - xd[2000:]) ** 2)) < 0.05 * PEAK_TO_PEAK_UM
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    deadline = time.monotonic() + 5
    while not fake.watchdog["expired"]:
        assert time.monotonic() < deadline, "the watchdog did not expire"
        time.sleep(0.01)
    assert fake.ao == SAFE
