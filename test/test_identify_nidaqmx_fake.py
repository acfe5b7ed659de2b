"""``identify --backend nidaqmx`` end to end through nidaqmx-python 1.7 and the fake
DAQmx library (test/fake_daq.py; a fake, no NI driver or hardware): the package's
NidaqmxBackend → NidaqmxPort → nidaqmx → ``find_library("nidaqmx")`` finds the fake
(named libnidaqmx.so, first on LD_LIBRARY_PATH / LIBRARY_PATH) → the open-loop
experiment runs on the fake's stage (the realistic preset's linear part, 1 sample of
delay, 1 nm noise, 16-bit ADC/DAC) and identify recovers it within test_identify's
tolerances. The identify CLI runs in a subprocess (the loader reads LD_LIBRARY_PATH
at exec)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fake_daq import SI_IMPLIED_WAITS, FakeDaq, FakeStage, build_library  # noqa: E402

pytestmark = pytest.mark.wall_clock  # one period of wall time per sample (conftest.py)

ROOT = Path(__file__).resolve().parents[1]


def test_identify_through_nidaqmx_recovers_the_fakes_stage(tmp_path):
    fake = FakeDaq(tmp_path / "fake_daqmx.state", build_library())
    stage = FakeStage.from_preset("realistic", second_mode=False, delay_samples=1)
    fake.set_stage(stage)
    out = tmp_path / "id"
    env = os.environ | fake.env() | {"PYTHONPATH": str(ROOT)}
    command = [sys.executable, "-m", "pea_stage.tools.identify", "--stage", "fake",
               "--backend", "nidaqmx", "--out-dir", str(out), "--no-plots",
               "--range-um", "0", "50", "--creep-s", "1.0",  # the ±10 V AO reaches ~54 µm
               "--option", "rate_hz=10000", "--option", "ao_channel=Dev1/ao0",
               "--option", "ai_channel=Dev1/ai0"]
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    result = json.loads((out / "identify.json").read_text())
    assert result["backend"] == "nidaqmx" and "fake DAQmx library" in result["device"]
    # every sample went through the fake's AI reads (nidaqmx's read_one_sample, no Wait)
    assert fake.samples >= result["samples"] and fake.stage_i[SI_IMPLIED_WAITS] == fake.samples
    true = stage.mode1
    assert result["a0"] == pytest.approx(true.a0, rel=0.02)
    assert result["a1"] == pytest.approx(true.a1, rel=0.15)
    assert result["b0"] == pytest.approx(true.b0, rel=0.06)
    assert result["delay_samples"] == pytest.approx(1.0, abs=0.3)
    assert result["second_mode_hz"] is None and result["hysteresis"] is None
    assert result["b0_small_signal"] == pytest.approx(result["b0"], rel=0.01)
    assert result["hysteresis_loop_pct"] == pytest.approx(0.0, abs=1.5)
    assert result["residuals"]["frf_relative_rms"] < 0.1 and result["linear_fit_ok"]
    # 1 nm of noise and the 16-bit ADC's 2.3 nm step (its RMS 0.66 nm): about 1.2 nm
    assert 0.9 < result["noise_rms_nm"] < 1.6
    assert fake.ao == 0.0  # the backend's safe voltage at the end
