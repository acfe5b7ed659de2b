"""The devices the fast loop (the ``stage`` node) reads and writes itself, by backend name.

``sim``: the simulated stage of a preset or stage YAML (the loop integrates it per
sample). ``nidaqmx``: an NI-DAQmx analog chain, hardware-timed single point through
NI's C library (:mod:`.daqmx_c`), with the options of the plant's ``nidaqmx`` backend
(:class:`~.nidaqmx_options.DaqOptions`, the node's ``nidaqmx.*`` parameters: one
declaration) and the hardware watchdog armed. The same analog path serves a PI E-727
driven on its analog control input, the position read back on a DAQ input
(docs/hardware.md). Any other backend (``pi_gcs``, an installed entry point) has no
compiled read/write: :func:`check_backend` refuses it and names the plant node, whose
Python loop drives any backend.

What the loop adds to the law, from the same configuration: :func:`hysteresis_feedforward`
(the Bouc–Wen part whose inverse runs on the output) and :func:`open_learning` (the
learned file of ``learning.file``, checked against the rate, the stage and that part).

ROS-free: the node passes its configuration (the parameter dict).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..core.errors import ParameterError
from ..core.model import StageModel
from ..stages import StageError, load_stage
from . import registry
from .device_claim import DeviceClaim
from .errors import BackendError, BackendRefused
from .streamed_learning import StreamedLearning

FAST_BACKENDS = ("sim", "nidaqmx")
# DAQmx terminal configurations (NIDAQmx.h) by DaqOptions.ai_terminal
TERMINAL_VALUES = {"default": -1, "rse": 10083, "nrse": 10078, "diff": 10106,
                   "pseudo_diff": 12529}


def check_backend(name: str) -> None:
    """Refuse a backend the fast loop cannot drive: unknown (listing the known ones) or
    without a compiled read/write (naming the plant node as its path)."""
    if name in FAST_BACKENDS:
        return
    try:
        registry.load(name)
    except registry.UnknownBackend:
        raise ParameterError("backend", name, "sim or nidaqmx (the fast loop's devices); "
                             "known backends: " + ", ".join(registry.names())) from None
    except BackendError as error:
        raise BackendRefused(name, str(error)) from None
    raise BackendRefused(name, (
        f"it has no compiled read/write for the fast loop (only {' and '.join(FAST_BACKENDS)} "
        "have); run it with the plant node and the controller: `ros2 run pea_stage plant "
        f"--ros-args -p backend:={name} -p timing:=realtime` beside `ros2 run pea_stage "
        "controller --ros-args -p timing:=realtime` (docs/hardware.md)"))


@dataclass
class FastDevice:
    """What the loop runs on: a simulated ``stage`` or an open DAQ ``chain``, and the
    output range it may use (V: the configured limits ∩ the device's)."""

    stage: object | None
    chain: object | None
    u_limits: tuple[float, float]
    description: str
    claim: DeviceClaim | None = None

    def close(self) -> list:
        """The DAQ chain's safe voltage and tasks cleared (its errors, in order), then the
        device's claim released."""
        if self.chain is None:
            return []
        errors, self.chain = self.chain.close(), None
        if self.claim is not None:
            self.claim.release()
        return errors


def daq_options(c: dict):
    """The DaqOptions of the node's ``nidaqmx.*`` parameters (rate and safe voltage the
    node's own)."""
    from .nidaqmx_options import DaqOptions
    options = {name[len("nidaqmx."):]: value for name, value in c.items()
               if name.startswith("nidaqmx.") and name != "nidaqmx.watchdog_s"}
    return DaqOptions.from_mapping(options | {"rate_hz": c["rate_hz"],
                                              "safe_voltage": c["safe_voltage"]})


def open_device(c: dict, period: float) -> FastDevice:
    """The device of ``c["backend"]`` (checked), open. ParameterError / BackendRefused
    name what is wrong; nothing is left open on an error."""
    name = c["backend"]
    check_backend(name)
    if name == "sim":
        config = _stage_file("stage", c["stage"])
        return FastDevice(config.build(StageModel(), period=period), None,
                          (c["u_min"], c["u_max"]), f"stage {c['stage']} (simulated)")
    from . import daqmx_c
    options = daq_options(c)
    lo, hi = options.u_limits
    u_limits = (max(c["u_min"], lo), min(c["u_max"], hi))
    if not u_limits[0] < u_limits[1]:
        raise ParameterError("u_max", c["u_max"], f"a range overlapping the chain's "
                             f"[{lo:g}, {hi:g}] V (AO range ∩ piezo limits / gain)")
    watchdog = (options.device, c["nidaqmx.watchdog_s"]) if c["nidaqmx.watchdog_s"] > 0 \
        else None
    claim = None
    try:
        daqmx = daqmx_c.Daqmx()
        claim = DeviceClaim(name, options.device, daqmx.path)  # before the device is touched
        chain = daqmx_c.HwTimedChain.open(
            daqmx, ai_channel=options.ai_channel, ao_channel=options.ao_channel,
            rate_hz=c["rate_hz"], ai_range_v=options.ai_range_v, ao_range_v=options.ao_range_v,
            ai_terminal=TERMINAL_VALUES[options.ai_terminal],
            sensor_um_per_v=options.sensor_um_per_v, sensor_offset_um=options.sensor_offset_um,
            safe_voltage=c["safe_voltage"], timeout_s=options.timeout_s,
            ao_clock_source=options.ao_clock_source, watchdog=watchdog)
    except BaseException as error:
        if claim is not None:
            claim.release()
        if isinstance(error, BackendError):
            raise BackendRefused(name, str(error)) from None
        raise
    return FastDevice(None, chain, u_limits,
                      f"NI-DAQmx {options.ao_channel} → {options.ai_channel} "
                      f"({daqmx.path}), watchdog "
                      + (f"{watchdog[1]:g} s" if watchdog else "off"), claim)


def _stage_file(name: str, value: str):
    try:
        return load_stage(value)
    except StageError as error:
        raise ParameterError(name, value, f"a stage preset or YAML ({error})") from None


def hysteresis_feedforward(c: dict):
    """The hysteresis part whose inverse the loop adds (None: none)."""
    source = c["hysteresis_feedforward"]
    if not source:
        return None
    config = _stage_file("hysteresis_feedforward", c["stage"] if source == "stage" else source)
    if config.hysteresis is None:
        raise ParameterError("hysteresis_feedforward", source,
                             "a stage file with a hysteresis part (identify's fit)")
    return config.hysteresis


def open_learning(c: dict, hysteresis) -> "StreamedLearning | None":
    """The learned file of ``learning.file`` for this rate, stage and hysteresis
    feedforward (None: off)."""
    if not c["learning.file"]:
        return None
    return StreamedLearning.open(Path(c["learning.file"]), rate_hz=c["rate_hz"],
                                 stage_config=_stage_file("stage", c["stage"]),
                                 save=c["learning.save"], hysteresis=hysteresis)


__all__ = ["FAST_BACKENDS", "FastDevice", "check_backend", "daq_options",
           "hysteresis_feedforward", "open_device", "open_learning"]
