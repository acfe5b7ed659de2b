"""The NI-DAQmx layer of the ``nidaqmx`` backend: the port interface the backend drives
(:class:`DaqPort`, one AO and one AI channel) and the real port over the ``nidaqmx``
package (:class:`NidaqmxPort`), which maps driver errors to :class:`DaqPortError`
with their DAQmx code and records DAQmx warnings.

**Not run against NI hardware** (none here): the backend's tests drive a fake port.
``nidaqmx`` is optional: it is imported by :meth:`NidaqmxPort.open`; without it, or
without NI's driver, the port raises :class:`DaqDriverMissing`.
"""

from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING, NamedTuple, Protocol

if TYPE_CHECKING:
    from .nidaqmx_options import DaqOptions

PIP_PIN = "nidaqmx==1.7.0"


class DaqPortError(Exception):
    """A driver error: ``code`` is the DAQmx status code (None if it has none)."""

    def __init__(self, message: str, code: int | None = None) -> None:
        super().__init__(message)
        self.code = code


class DaqDriverMissing(DaqPortError):
    """The nidaqmx package or NI's driver is missing."""


class DeviceInfo(NamedTuple):
    description: str                            # e.g. "NI PCIe-6361 (Dev1)"
    ao_ranges: tuple[tuple[float, float], ...]  # V, the AO ranges the device supports
    ai_ranges: tuple[tuple[float, float], ...]  # V, idem AI (empty: unknown)
    max_rate_hz: float                          # the tasks' highest sample clock (inf: unknown)


class DaqPort(Protocol):
    """The few driver calls the backend makes (one AO and one AI channel)."""

    def open(self, options: DaqOptions) -> DeviceInfo:
        """Create both tasks with their channels and the hardware-timed single-point
        timing at ``options.rate_hz`` (not started)."""

    def start(self, u0: float) -> None:
        """Start both tasks (AO first: it waits for the AI sample clock) and write u0."""

    def read(self, timeout: float) -> float:
        """The next AI sample in V (waits for the sample clock)."""

    def write(self, volts: float, timeout: float) -> None:
        """One AO sample in V."""

    def take_warnings(self) -> list[int]:
        """The DAQmx warning codes seen since the last call."""

    def stop(self) -> None:
        """Stop both tasks (they stay configured)."""

    def close(self) -> None:
        """Release both tasks; idempotent."""


def _pairs(flat) -> tuple[tuple[float, float], ...]:
    """[lo1, hi1, lo2, hi2, ...] → ((lo1, hi1), (lo2, hi2), ...)."""
    flat = [float(v) for v in flat]
    return tuple(zip(flat[0::2], flat[1::2]))


class NidaqmxPort:
    """The real port, over the ``nidaqmx`` package (imported in :meth:`open`).

    Not run against NI hardware (none here); the calls are those of nidaqmx 1.7's
    documented API: ``Task``, ``ai_channels.add_ai_voltage_chan``,
    ``ao_channels.add_ao_voltage_chan``, ``timing.cfg_samp_clk_timing(...,
    sample_mode=AcquisitionType.HW_TIMED_SINGLE_POINT)``, the stream reader's and
    writer's ``read_one_sample`` / ``write_one_sample``.
    """

    def __init__(self) -> None:
        self._ai = self._ao = None
        self._reader = self._writer = None
        self._warnings: list[int] = []
        self._nidaqmx = None

    def _import(self):
        try:
            import nidaqmx  # noqa: F401  (optional dependency)
            import nidaqmx.errors
            import nidaqmx.stream_readers
            import nidaqmx.stream_writers
            import nidaqmx.system
        except ImportError as error:
            raise DaqDriverMissing(
                f"the Python package nidaqmx is not installed ({error}); install it with "
                f"pip install {PIP_PIN}, and NI-DAQmx (NI's driver) for the device") from None
        self._nidaqmx = nidaqmx
        return nidaqmx

    def _call(self, function, *args, **kwargs):
        """Run a driver call; DaqError → DaqPortError(code), DaqWarning → recorded."""
        nidaqmx = self._nidaqmx
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", nidaqmx.errors.DaqWarning)
            try:
                result = function(*args, **kwargs)
            except nidaqmx.errors.DaqNotFoundError as error:
                raise DaqDriverMissing(
                    f"NI-DAQmx (NI's driver) is not installed: the nidaqmx package imports, "
                    f"but its first Task() raised DaqNotFoundError ({error})") from None
            except nidaqmx.errors.DaqNotSupportedError as error:
                raise DaqDriverMissing(f"NI-DAQmx does not support this platform: {error}") \
                    from None
            except nidaqmx.errors.DaqError as error:
                raise DaqPortError(str(error).strip(), error.error_code) from None
        for item in caught:
            code = getattr(item.message, "error_code", None)
            if code is not None:
                self._warnings.append(int(code))
        return result

    def open(self, options: DaqOptions) -> DeviceInfo:
        nidaqmx = self._import()
        from nidaqmx.constants import AcquisitionType, TerminalConfiguration

        self.close()
        terminal = {"default": TerminalConfiguration.DEFAULT, "rse": TerminalConfiguration.RSE,
                    "nrse": TerminalConfiguration.NRSE, "diff": TerminalConfiguration.DIFF,
                    "pseudo_diff": TerminalConfiguration.PSEUDO_DIFF}[options.ai_terminal]
        hwtsp = AcquisitionType.HW_TIMED_SINGLE_POINT
        try:
            self._ai = self._call(nidaqmx.Task, "pea_stage_ai")
            self._ao = self._call(nidaqmx.Task, "pea_stage_ao")
            self._call(self._ai.ai_channels.add_ai_voltage_chan, options.ai_channel,
                       terminal_config=terminal, min_val=options.ai_range_v[0],
                       max_val=options.ai_range_v[1])
            self._call(self._ao.ao_channels.add_ao_voltage_chan, options.ao_channel,
                       min_val=options.ao_range_v[0], max_val=options.ao_range_v[1])
            self._call(self._ai.timing.cfg_samp_clk_timing, options.rate_hz, sample_mode=hwtsp)
            self._call(self._ao.timing.cfg_samp_clk_timing, options.rate_hz,
                       source=options.clock_source, sample_mode=hwtsp)
            self._reader = nidaqmx.stream_readers.AnalogSingleChannelReader(self._ai.in_stream)
            self._writer = nidaqmx.stream_writers.AnalogSingleChannelWriter(
                self._ao.out_stream, auto_start=False)
            # what the device says about itself, where it says it (unknown: not checked)
            device = nidaqmx.system.Device(options.device)
            product = self._optional(lambda: device.product_type, "device")
            ao_ranges = _pairs(self._optional(lambda: device.ao_voltage_rngs, []))
            ai_ranges = _pairs(self._optional(lambda: device.ai_voltage_rngs, []))
            max_rate = min(self._optional(lambda: self._ai.timing.samp_clk_max_rate, math.inf),
                           self._optional(lambda: self._ao.timing.samp_clk_max_rate, math.inf))
        except BaseException:
            self.close()
            raise
        return DeviceInfo(f"NI {product} ({options.device})", ao_ranges, ai_ranges,
                          float(max_rate))

    def _optional(self, query, default):
        try:
            return self._call(query)
        except DaqDriverMissing:
            raise
        except DaqPortError:
            return default

    def start(self, u0: float) -> None:
        self._call(self._ao.start)
        self._call(self._ai.start)
        self._call(self._writer.write_one_sample, u0)

    def read(self, timeout: float) -> float:
        return float(self._call(self._reader.read_one_sample, timeout=timeout))

    def write(self, volts: float, timeout: float) -> None:
        self._call(self._writer.write_one_sample, volts, timeout=timeout)

    def take_warnings(self) -> list[int]:
        codes, self._warnings = self._warnings, []
        return codes

    def stop(self) -> None:
        for task in (self._ai, self._ao):
            if task is not None:
                self._call(task.stop)

    def close(self) -> None:
        for task in (self._ai, self._ao):
            if task is not None:
                try:
                    task.close()
                except Exception:  # noqa: BLE001 - releasing: nothing more to do
                    pass
        self._ai = self._ao = None
        self._reader = self._writer = None


__all__ = ["PIP_PIN", "DaqDriverMissing", "DaqPort", "DaqPortError", "DeviceInfo",
           "NidaqmxPort"]
