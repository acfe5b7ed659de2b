"""The fake NI-DAQmx device for the tests: build the fake C library, set its stage,
read its AO and its stage back. **A fake: no NI driver or hardware is involved.**

The library (test/fake_daqmx/*.c) answers the NI-DAQmx C calls of pea_stage's compiled
loop (:mod:`pea_stage.backends.daqmx_c`) and of nidaqmx-python 1.7 (the ``nidaqmx``
backend's :class:`~pea_stage.backends.nidaqmx_port.NidaqmxPort`), and simulates a
linear stage between the AO it is given and the AI it returns, one sample per sample
clock with the AO held (fake_stage.c says what exactly). Everything the test sets or
reads goes through one memory-mapped state file, shared with the process running the
loop (a subprocess too) and with the watchdog's forked process.

Use::

    from fake_daq import FakeDaq, FakeStage, build_library
    library = build_library()                 # compiled once per source hash, cached
    fake = FakeDaq(tmp_path / "daq.state", library)   # the file, with its defaults
    fake.set_stage(FakeStage.from_preset("realistic", delay_samples=1,
                                         noise_rms_nm=2.0, bits=16))
    env = os.environ | fake.env()             # for a subprocess, e.g.
    #   ros2 run pea_stage stage --ros-args -p backend:=nidaqmx ...
    # in this process: monkeypatch.setenv for each item of fake.env()
    ...
    fake.ao            # the voltage the device outputs now (V)
    fake.x_trace(n)    # the stage's true position at the first n sample clocks (µm)

The environment a process needs (:meth:`FakeDaq.env`):

* ``FAKE_DAQMX_STATE``: the state file (the library maps it at its first task);
* ``PEA_STAGE_DAQMX_LIBRARY``: the library, for the compiled loop (``daqmx_c``);
* ``LD_LIBRARY_PATH`` and ``LIBRARY_PATH`` with the library's directory first: the
  file is named ``libnidaqmx.so`` there (SONAME libnidaqmx.so), which is how
  nidaqmx-python's ``ctypes.util.find_library("nidaqmx")`` finds it on Linux (``gcc``
  or ``ld`` searching those paths, then the SONAME loaded through LD_LIBRARY_PATH;
  NI's driver is not installed here, so nothing else answers). Set them before the
  process starts: the dynamic loader reads LD_LIBRARY_PATH once, at exec.

The stage (:class:`FakeStage`): one or two modes x'' + a1 x' + a0 x = b0 u (position
x1 + x2), the sensor's delay (whole samples, or fractional through a Thiran all-pass),
Gaussian noise (RMS, seed), ADC and DAC quantisation (bits over a range), the
amplifier's input limits, AI = (position − sensor_offset_um) / sensor_um_per_v.
:meth:`FakeStage.from_preset` takes a pea_stage stage preset's linear part (its
model error, parallel second mode, sensor and drive; hysteresis, creep, slew and the
disturbance p(x, x') are not simulated by the fake) and :meth:`FakeStage.offline`
gives the package's own :class:`~pea_stage.core.stage.RealisticStage` that simulates
the same thing offline (the noise aside: another generator, same RMS).

Sample clock: ``fake.period_s = 0`` (the default) runs free: each wait (or read
without a wait) is the next sample at once, so a loop runs as fast as it can and the
stage still sees exactly one sample per clock; ``fake.period_s = 1e-4`` paces the
clock on CLOCK_MONOTONIC at 10 kHz (a late caller finds the stage the missed samples
on; ``fake.lockstep = True``: one stage sample per wait all the same, the clock then
only paces). The stage's dt is 1 / the rate the AI task asked for, unless
``FakeStage.dt``.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import math
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SOURCE_DIR = ROOT / "test" / "fake_daqmx"
LIBRARY_NAME = "libnidaqmx.so"  # the name nidaqmx-python looks for on Linux
MAGIC = 0x46414B45
BUILD_FLAGS_VERSION = b"2"  # in the cache key with the sources: bump it when the flags change
AO_RING = 4096

# int64 words 0..15 (fake_daqmx.h, struct fake_state)
(W_MAGIC, W_PERIOD_NS, W_SAMPLE, W_LATE_AT, W_LATE_CODE_AT, W_ERROR_AT, W_ERROR_CALL,
 W_ERROR_CODE, W_AO_WRITES, W_AI_ECHO, W_WD_ARMED, W_WD_EXPIRED, W_WD_RESETS, W_WD_PID,
 W_LATE_SEEN) = range(15)
# float64 words 16..31, indexed from 16
F_AO_VALUE, F_AI_VALUE, F_ECHO_GAIN, F_ECHO_OFFSET, F_WD_EXPIR_STATE, F_WD_TIMEOUT = range(6)
AI_CONSTANT, AI_ECHO, AI_STAGE = range(3)
CALL = {"wait": 1, "read": 2, "write": 3, "watchdog": 4}
# the stage's int64 words (SI_*) and float64 words (SF_*)
(SI_MODES, SI_DELAY, SI_ALLPASS, SI_ADC_BITS, SI_DAC_BITS, SI_SEED, SI_CLAMP, SI_CLOCKS,
 SI_REMOVED_AT, SI_REMOVED_CODE, SI_READS, SI_IMPLIED_WAITS, SI_LOCKSTEP) = range(13)
(SF_M1_A0, SF_M1_A1, SF_M1_B0, SF_M2_A0, SF_M2_A1, SF_M2_B0, SF_DT, SF_ETA, SF_NOISE_UM,
 SF_ADC_LO, SF_ADC_HI, SF_DAC_LO, SF_DAC_HI, SF_AMP_LO, SF_AMP_HI, SF_OFFSET_UM,
 SF_UM_PER_V, SF_X0, SF_V0, SF_X, SF_V, SF_U_APPLIED, SF_Y_UM, SF_AI_LO, SF_AI_HI,
 SF_AO_LO, SF_AO_HI, SF_RATE_HZ, SF_PHI1) = range(29)
SF_PHI2 = SF_PHI1 + 6
SF_MAX_RATE_HZ = SF_PHI2 + 6
# device-gone status codes (nidaqmx's error_codes): DEVICE_NOT_AVAILABLE... as NI-DAQmx
# reports a board that disappeared (PCIe link lost, USB unplugged)
DEVICE_CANNOT_BE_ACCESSED = -201003
DEVICE_NOT_PRESENT = -88705


class FakeDaqBuildError(RuntimeError):
    """The fake library could not be built (no C compiler, or it failed)."""


def compiler_command(which=shutil.which) -> list[str]:
    """The C compiler the fake library is built with: ``$CC``, else ``cc``, ``gcc`` or
    ``clang`` found on PATH (``which``), else Zig's C compiler from the Python package
    ``ziglang`` that requirements.txt pins (``python -m ziglang cc``), so a machine set up
    by the README's commands always has one. None of them: FakeDaqBuildError."""
    wanted = shlex.split(os.environ.get("CC", ""))
    if wanted and which(wanted[0]):
        return wanted
    for name in ("cc", "gcc", "clang"):
        if which(name):
            return [name]
    if importlib.util.find_spec("ziglang") is not None:
        return [sys.executable, "-m", "ziglang", "cc"]
    raise FakeDaqBuildError("no C compiler (CC, cc, gcc or clang on PATH, or the Python "
                            "package ziglang of requirements.txt): the fake DAQmx library "
                            "(test/fake_daqmx) cannot be built, and these tests need it; "
                            "`make test` installs requirements.txt")


def compile_library(directory: Path, compiler: list[str] | None = None) -> Path:
    """Compile every C file of test/fake_daqmx with ``compiler`` (default
    :func:`compiler_command`) into ``directory``/libnidaqmx.so and check its layout."""
    sources = sorted(SOURCE_DIR.glob("*.c"))
    directory.mkdir(parents=True, exist_ok=True)
    library = directory / LIBRARY_NAME
    partial = directory / f".{LIBRARY_NAME}.{os.getpid()}"
    # the SONAME: Python 3.11's find_library returns a library's SONAME (None without
    # one), which nidaqmx-python then loads by that name through LD_LIBRARY_PATH
    command = [*(compiler or compiler_command()), "-shared", "-fPIC", "-O2", "-Wall",
               f"-Wl,-soname,{LIBRARY_NAME}", "-o", str(partial), *map(str, sources), "-lm"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    if done.returncode != 0:
        raise FakeDaqBuildError(f"{' '.join(command)} failed:\n{done.stderr}")
    os.replace(partial, library)  # atomic: a concurrent build finds a whole file
    _check_layout(library)
    return library


@lru_cache(maxsize=None)
def build_library() -> Path:
    """The fake library, compiled once per content of test/fake_daqmx (cached in the
    temporary directory under that hash: a session, or the next one, reuses it). Its
    directory holds nothing else, so it can go first on LD_LIBRARY_PATH."""
    digest = hashlib.sha256(BUILD_FLAGS_VERSION)
    for path in sorted(SOURCE_DIR.glob("*.[ch]")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    directory = Path(tempfile.gettempdir()) / f"pea_stage_fake_daqmx_{digest.hexdigest()[:16]}"
    library = directory / LIBRARY_NAME
    if not library.exists():
        return compile_library(directory)
    _check_layout(library)
    return library


def _check_layout(library: Path) -> None:
    out = (ctypes.c_int64 * 7)()
    ctypes.CDLL(str(library)).FakeDaqmxLayout(out)
    expected = [LAYOUT.total, LAYOUT.stage_i, LAYOUT.stage_f, LAYOUT.x_ring, LAYOUT.x_ring_size,
                LAYOUT.si_words, LAYOUT.sf_words]
    if list(out) != expected:
        raise FakeDaqBuildError(f"test/fake_daq.py's copy of the state layout {expected} is not "
                                f"fake_daqmx.h's {list(out)}: update one to the other")


@dataclass(frozen=True)
class _Layout:
    stage_i: int = 32 + AO_RING
    si_words: int = 32
    sf_words: int = 64
    x_ring_size: int = 65536

    @property
    def stage_f(self) -> int:
        return self.stage_i + self.si_words

    @property
    def x_ring(self) -> int:
        return self.stage_f + self.sf_words

    @property
    def total(self) -> int:
        return self.x_ring + self.x_ring_size


LAYOUT = _Layout()


@dataclass(frozen=True)
class Mode:
    """x'' + a1 x' + a0 x = b0 u (1/s², 1/s, µm/(V·s²))."""

    a0: float
    a1: float
    b0: float


@dataclass(frozen=True)
class FakeStage:
    """What the fake simulates between the AO and the AI (module text); None: off."""

    mode1: Mode
    mode2: Mode | None = None
    delay_samples: float = 0.0
    noise_rms_nm: float = 0.0
    seed: int = 1
    adc_bits: int | None = None
    adc_range_v: tuple[float, float] = (-10.0, 10.0)
    dac_bits: int | None = None
    dac_range_v: tuple[float, float] = (-10.0, 10.0)
    amplifier_limits_v: tuple[float, float] | None = None
    sensor_um_per_v: float = 10.0
    sensor_offset_um: float = 0.0
    x0_um: float = 0.0
    v0_um_s: float = 0.0
    dt: float | None = None
    source: tuple | None = None  # (StageModel, SecondMode | None) when from a preset

    @classmethod
    def from_preset(cls, preset="realistic", model=None, *, second_mode: bool = True,
                    delay_samples: float | None = None, noise_rms_nm: float | None = None,
                    bits: int | None | str = "preset", sensor_um_per_v: float = 10.0,
                    sensor_offset_um: float = 0.0, **changes) -> "FakeStage":
        """The linear part of a pea_stage stage preset (a name, a YAML path or a
        StageConfig) on the nominal ``model`` (default StageModel()): its plant (the
        model error applied), its second mode if ``second_mode`` (parallel only), its
        sensor (noise, ADC bits, range converted to AI volts through the calibration,
        delay, seed) and drive (DAC bits and range, amplifier limits). ``delay_samples``,
        ``noise_rms_nm`` and ``bits`` (ADC and DAC both; None: no quantisation)
        override the preset's; ``changes``, any other field. E.g. "the realistic
        stage's first mode with 1 sample delay, 2 nm noise, 16-bit":
        ``FakeStage.from_preset("realistic", second_mode=False, delay_samples=1,
        noise_rms_nm=2.0, bits=16)``."""
        from pea_stage.core.model import StageModel
        from pea_stage.core.stage import StageConfig
        from pea_stage.stages import load_stage

        config = preset if isinstance(preset, StageConfig) else load_stage(preset)
        model = model or StageModel()
        plant = config.model_error.apply(model)
        second = config.second_mode if second_mode else None
        if second is not None and second.topology != "parallel":
            raise ValueError(f"the fake simulates a second mode in parallel only, not "
                             f"{second.topology!r}: pass second_mode=False")
        r = second.gain_fraction if second is not None else 0.0
        mode1 = Mode(plant.a0, plant.a1, (1.0 - r) * plant.b0)
        mode2 = None
        if second is not None:
            w2 = 2.0 * math.pi * second.frequency_hz
            mode2 = Mode(w2 * w2, 2.0 * second.damping * w2, r * plant.static_gain * w2 * w2)
        sensor, drive = config.sensor, config.drive
        adc_bits = sensor.adc_bits if bits == "preset" else bits
        dac_bits = drive.dac_bits if bits == "preset" else bits
        low, high = ((v - sensor_offset_um) / sensor_um_per_v for v in sensor.range_um)
        values = dict(
            mode1=mode1, mode2=mode2,
            delay_samples=sensor.delay_samples if delay_samples is None else delay_samples,
            noise_rms_nm=sensor.noise_rms_nm if noise_rms_nm is None else noise_rms_nm,
            seed=sensor.seed, adc_bits=adc_bits, adc_range_v=(min(low, high), max(low, high)),
            dac_bits=dac_bits, dac_range_v=drive.dac_range_v,
            amplifier_limits_v=drive.amplifier_limits_v, sensor_um_per_v=sensor_um_per_v,
            sensor_offset_um=sensor_offset_um, source=(model, second))
        return cls(**(values | changes))

    def offline_config(self):
        """(StageConfig, StageModel): the package's stage simulating what the fake does
        (build it with ``disturbance=NO_DISTURBANCE``: :meth:`offline`)."""
        from pea_stage.core.model import StageModel
        from pea_stage.core.stage import Drive, ModelError, SecondMode, Sensor, StageConfig

        if self.mode2 is not None and self.source is None:
            raise ValueError("offline: a second mode given as (a0, a1, b0) has no "
                             "pea_stage equivalent here; make the stage with from_preset")
        if self.source is not None:
            model, second = self.source
            plant_b0 = self.mode1.b0 / (1.0 - (second.gain_fraction if second else 0.0))
            error = ModelError(self.mode1.a0 / model.a0, self.mode1.a1 / model.a1,
                               plant_b0 / model.b0)
        else:
            model, second = StageModel(self.mode1.a1, self.mode1.a0, self.mode1.b0), None
            error = ModelError()
        g, offset = self.sensor_um_per_v, self.sensor_offset_um
        ends = sorted(offset + g * v for v in self.adc_range_v)
        sensor = Sensor(noise_rms_nm=self.noise_rms_nm, adc_bits=self.adc_bits,
                        range_um=tuple(ends), delay_samples=self.delay_samples, seed=self.seed)
        drive = Drive(dac_bits=self.dac_bits, dac_range_v=self.dac_range_v,
                      amplifier_limits_v=self.amplifier_limits_v)
        config = StageConfig(second_mode=second, sensor=sensor, drive=drive, model_error=error)
        return config, model

    def offline(self, period: float):
        """The package's RealisticStage simulating what the fake does, at ``period``."""
        from pea_stage.core.model import NO_DISTURBANCE

        config, model = self.offline_config()
        return config.build(model, period=period, disturbance=NO_DISTURBANCE,
                            x0=self.x0_um, v0=self.v0_um_s)


class FakeDaq:
    """The fake device's state file at ``path`` (written with the defaults: AI echoes
    the AO, no faults, free-running clock; ``fresh=False``: as it is, :meth:`attach`),
    mapped here; ``library``: build_library()."""

    def __init__(self, path: Path, library: Path | None = None, *, fresh: bool = True) -> None:
        self.path = Path(path)
        self.library = Path(library) if library is not None else build_library()
        if fresh:
            words = np.zeros(LAYOUT.total, dtype=np.int64)
            words[W_MAGIC] = MAGIC
            words[[W_LATE_AT, W_LATE_CODE_AT, W_ERROR_AT]] = -1
            words[W_AI_ECHO] = AI_ECHO
            words[16:32].view(np.float64)[F_ECHO_GAIN] = 1.0
            words.tofile(self.path)
        elif self.path.stat().st_size < 8 * LAYOUT.total:
            raise ValueError(f"{self.path} is not a fake DAQmx state file of this layout")
        self.words = np.memmap(self.path, dtype=np.int64, mode="r+", shape=(LAYOUT.total,))
        self.floats = self.words[16:32].view(np.float64)
        self.ao_ring = self.words[32:32 + AO_RING].view(np.float64)
        self.stage_i = self.words[LAYOUT.stage_i:LAYOUT.stage_f]
        self.stage_f = self.words[LAYOUT.stage_f:LAYOUT.x_ring].view(np.float64)
        self.x_ring = self.words[LAYOUT.x_ring:LAYOUT.total].view(np.float64)

    @classmethod
    def attach(cls, path: Path | None = None, library: Path | None = None) -> "FakeDaq":
        """The state file another process made (default: $FAKE_DAQMX_STATE), as it is."""
        path = path or Path(os.environ["FAKE_DAQMX_STATE"])
        return cls(path, library or os.environ.get("PEA_STAGE_DAQMX_LIBRARY"), fresh=False)

    def env(self) -> dict[str, str]:
        """The environment variables a process needs to use this fake (module text)."""
        directory = str(self.library.parent)
        env = {"FAKE_DAQMX_STATE": str(self.path), "PEA_STAGE_DAQMX_LIBRARY": str(self.library)}
        for name in ("LD_LIBRARY_PATH", "LIBRARY_PATH"):
            rest = os.environ.get(name)
            env[name] = directory + (os.pathsep + rest if rest else "")
        return env

    # -- set up ------------------------------------------------------------------------
    def set_stage(self, stage: FakeStage) -> None:
        """The AI from now on is ``stage``'s (reset when the AI task starts)."""
        i, f = self.stage_i, self.stage_f
        from pea_stage.core.stage.parts import thiran_split

        whole, eta = thiran_split(stage.delay_samples)
        if whole > 64:
            raise ValueError(f"delay_samples {stage.delay_samples}: at most 64 in the fake")
        i[SI_MODES] = 2 if stage.mode2 is not None else 1
        i[SI_DELAY], i[SI_ALLPASS] = whole, int(eta is not None)
        f[SF_ETA] = 0.0 if eta is None else eta
        i[SI_ADC_BITS] = stage.adc_bits or 0
        i[SI_DAC_BITS] = stage.dac_bits or 0
        i[SI_SEED] = stage.seed
        f[[SF_M1_A0, SF_M1_A1, SF_M1_B0]] = (stage.mode1.a0, stage.mode1.a1, stage.mode1.b0)
        m2 = stage.mode2 or Mode(0.0, 0.0, 0.0)
        f[[SF_M2_A0, SF_M2_A1, SF_M2_B0]] = (m2.a0, m2.a1, m2.b0)
        f[SF_DT] = stage.dt or 0.0
        f[SF_NOISE_UM] = 1e-3 * stage.noise_rms_nm
        f[[SF_ADC_LO, SF_ADC_HI]] = stage.adc_range_v
        f[[SF_DAC_LO, SF_DAC_HI]] = stage.dac_range_v
        i[SI_CLAMP] = int(stage.amplifier_limits_v is not None)
        f[[SF_AMP_LO, SF_AMP_HI]] = stage.amplifier_limits_v or (0.0, 0.0)
        f[[SF_OFFSET_UM, SF_UM_PER_V]] = (stage.sensor_offset_um, stage.sensor_um_per_v)
        f[[SF_X0, SF_V0]] = (stage.x0_um, stage.v0_um_s)
        self.words[W_AI_ECHO] = AI_STAGE
        self.stage = stage

    @property
    def period_s(self) -> float:
        return self.words[W_PERIOD_NS] * 1e-9

    @period_s.setter
    def period_s(self, value: float) -> None:
        """0: the clock runs free; else paced on CLOCK_MONOTONIC (set before start)."""
        self.words[W_PERIOD_NS] = int(round(value * 1e9))

    @property
    def lockstep(self) -> bool:
        return bool(self.stage_i[SI_LOCKSTEP])

    @lockstep.setter
    def lockstep(self, value: bool) -> None:
        """True: one stage sample per wait even when the caller missed paced clocks."""
        self.stage_i[SI_LOCKSTEP] = int(value)

    @property
    def clocks(self) -> int:
        """Stage samples advanced since the AI task started (> samples - 1 when a paced
        caller missed clocks)."""
        return int(self.stage_i[SI_CLOCKS])

    def inject_error(self, call: str, code: int, at: int) -> None:
        """``call`` (wait, read, write, watchdog) returns ``code`` once, at sample ``at``."""
        self.words[W_ERROR_CALL], self.words[W_ERROR_CODE] = CALL[call], code
        self.words[W_ERROR_AT] = at

    def late_at(self, flag_at: int = -1, code_at: int = -1) -> None:
        """The wait for clock ``flag_at`` sets isLate; the one for ``code_at`` returns
        −209802 (a missed sample clock)."""
        self.words[W_LATE_AT], self.words[W_LATE_CODE_AT] = flag_at, code_at

    def remove_device(self, at: int, code: int = DEVICE_CANNOT_BE_ACCESSED) -> None:
        """Every call fails with ``code`` from the clock ``at`` on (the device is gone;
        its own watchdog, if armed, still runs and expires)."""
        self.stage_i[SI_REMOVED_AT], self.stage_i[SI_REMOVED_CODE] = at, code

    # -- read back ---------------------------------------------------------------------
    @property
    def ao(self) -> float:
        """The voltage the device outputs now (the last write or the expiration state)."""
        return float(self.floats[F_AO_VALUE])

    @property
    def ao_writes(self) -> int:
        return int(self.words[W_AO_WRITES])

    @property
    def samples(self) -> int:
        """Sample clocks waited for (each Wait, or read without a Wait)."""
        return int(self.words[W_SAMPLE])

    @property
    def u_applied(self) -> float:
        """The input the stage holds (after the DAC and the amplifier limits), V."""
        return float(self.stage_f[SF_U_APPLIED])

    @property
    def watchdog(self) -> dict:
        w = self.words
        return {"armed": bool(w[W_WD_ARMED]), "expired": bool(w[W_WD_EXPIRED]),
                "resets": int(w[W_WD_RESETS]),
                "expiration_state_v": float(self.floats[F_WD_EXPIR_STATE])}

    def x_trace(self, n: int | None = None) -> np.ndarray:
        """The true position (µm) at the clock of each of the first ``n`` waits (default
        all; at most the ring's 65536)."""
        n = self.samples if n is None else n
        if n > LAYOUT.x_ring_size:
            raise ValueError(f"x_trace({n}): the ring holds the last {LAYOUT.x_ring_size}")
        return np.array(self.x_ring[:n])

    def phi_gamma(self, mode: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """(Φ, Γ) the fake computed for ``mode`` (1, 2) when the AI task started."""
        at = SF_PHI1 if mode == 1 else SF_PHI2
        words = np.array(self.stage_f[at:at + 6])
        return words[:4].reshape(2, 2), words[4:]
