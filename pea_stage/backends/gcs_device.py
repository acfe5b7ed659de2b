"""The emulated PI digital piezo controller's device model (:class:`EmulatedController`).

One axis (``"1"``) with one sensor channel and one piezo channel (``1``), one analog
control input (input signal channel ``2``), the realistic stage of the core behind it integrated in real time (whole periods of
``1/rate_hz`` s of the monotonic clock, on every command and every 10 ms in the
server's thread), a servo switch, voltage soft limits and an error register.
Not a model of any particular PI controller: closed-loop servo (MOV) is not emulated;
with the servo on the voltage holds. Parameters: ``0x06000500`` (E-727's ADC Channel
for Target: the analog input that is the axis's control source, 0: none) in volatile
memory (SPA, SPA?) and in non-volatile memory (SEP?, the power-on value), written at
command level 1 (``CCL 1 advanced``); the analog input itself is not emulated (no
signal arrives on it: SVA still sets the voltage). Units: µm, V, s.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Callable

from ..core.errors import ParameterError
from ..stages import load_stage

AXIS = "1"
CHANNEL = 1
ANALOG_INPUT = 2          # the input signal channel of the analog control input
ANALOG_CONTROL_SOURCE = 0x06000500   # parameter: ADC channel for target (0: none)
CCL_PASSWORDS = {1: "ADVANCED"}      # command level -> password (case-insensitive)
CATCH_UP_LIMIT_S = 0.25   # a longer stall of the emulator skips time instead of integrating it

# GCS 2 error codes the emulator sets (texts: pipython's table, pipython.pidevice.gcserror)
ERR_PARAM_SYNTAX = 1
ERR_UNKNOWN_COMMAND = 2
ERR_STOPPED = 10
ERR_INVALID_AXIS = 15
ERR_PARAM_OUT_OF_RANGE = 17
ERR_ILLEGAL_CHANNEL = 23
ERR_UNKNOWN_PARAMETER = 54
ERR_INVALID_PASSWORD = 56
ERR_PARAM_PROTECTED = 60
ERR_OPEN_LOOP_SERVO_ON = 79
ERR_VOLTAGE_OUT_OF_LIMITS = 302
ERR_COMMAND_TOO_LONG = 304


class GcsCommandError(Exception):
    """A command failed: the GCS error code to set (no reply is sent)."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


class EmulatedController:
    """The emulated device: one axis over a stage preset integrated in real time.

    ``substeps``: the stage's disturbance sub-steps per period (1: the cheapest, about
    7 µs per period for ``realistic``, so 10 kHz takes under a tenth of a core);
    ``limits`` (V): the voltage soft limits VMI?/VMA? (default: the preset's amplifier
    limits, else its DAC range); ``servo_on``: the servo state at power-up (closed
    loop is not emulated: with the servo on the voltage holds); ``clock``: monotonic s.
    """

    def __init__(self, stage: str = "realistic", *, rate_hz: float = 10_000.0,
                 substeps: int = 1, limits: tuple[float, float] | None = None,
                 servo_on: bool = True, clock: Callable[[], float] = time.monotonic) -> None:
        if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or \
                not (math.isfinite(rate_hz) and 100 <= rate_hz <= 100_000):
            raise ParameterError("rate_hz", rate_hz, "a rate in 100..100000 Hz")
        config = load_stage(stage)
        self.stage_name = str(stage)
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz
        self._stage = config.build(period=self.period, substeps=substeps)
        drive = config.drive
        default = drive.amplifier_limits_v if drive.amplifier_limits_v else drive.dac_range_v
        try:
            low, high = (float(v) for v in (default if limits is None else limits))
            good = math.isfinite(low) and math.isfinite(high) and low < high
        except (TypeError, ValueError):
            good = False
        if not good:
            raise ParameterError("limits", limits, "(low, high) volts with low < high, finite")
        self.vmin, self.vmax = low, high
        self.travel = tuple(float(v) for v in config.sensor.range_um)
        self.servo = bool(servo_on)
        self.u_command = 0.0          # the last SVA value applied (V)
        self.error = 0                # the error register
        self.stalled_value: float | None = None
        self.stops: list[tuple[float, str]] = []   # (t, command) of STP / HLT / chr(24)
        self.command_level = 0
        self.parameters = {(AXIS, ANALOG_CONTROL_SOURCE): 0}      # volatile (SPA)
        self.saved_parameters = dict(self.parameters)            # non-volatile (SEP?)
        self.skipped_s = 0.0          # time skipped because the emulator fell behind
        self.lock = threading.RLock()
        self._clock = clock
        self.t0 = clock()
        self._steps = 0

    # real time
    def start_clock(self) -> None:
        """Count time (and integrate the stage) from now on."""
        with self.lock:
            self.t0 = self._clock()
            self._steps = 0

    def now(self) -> float:
        """Seconds since the emulator started."""
        return self._clock() - self.t0

    def sync(self) -> None:
        """Advance the stage by the whole periods elapsed since the last call."""
        with self.lock:
            target = int(self.now() * self.rate_hz)
            n = target - self._steps
            limit = int(CATCH_UP_LIMIT_S * self.rate_hz)
            if n > limit:
                self.skipped_s += (n - limit) * self.period
                n = limit
            advance, u = self._stage.advance, self.u_command
            for _ in range(n):
                advance(u)
            self._steps = target

    @property
    def position(self) -> float:
        """The sensor's output now (µm), or the frozen value of a stalled sensor."""
        with self.lock:
            self.sync()
            return self.stalled_value if self.stalled_value is not None else self._stage.measure()

    @property
    def true_position(self) -> float:
        with self.lock:
            self.sync()
            return self._stage.x

    @property
    def voltage(self) -> float:
        """The amplifier's output now (V): VOL?."""
        with self.lock:
            self.sync()
            return self._stage.u_applied

    def set_stall(self, on: bool) -> None:
        with self.lock:
            if on and self.stalled_value is None:
                self.sync()
                self.stalled_value = self._stage.measure()
            elif not on:
                self.stalled_value = None

    # commands
    def set_voltage(self, axis: str, value: float) -> None:
        with self.lock:
            self.sync()
            if self.servo:
                raise GcsCommandError(ERR_OPEN_LOOP_SERVO_ON)
            if not self.vmin <= value <= self.vmax:
                raise GcsCommandError(ERR_VOLTAGE_OUT_OF_LIMITS)
            self.u_command = value   # held from the next period on

    def set_command_level(self, level: int, password: str) -> None:
        with self.lock:
            if level == 0:
                self.command_level = 0
                return
            if level not in CCL_PASSWORDS:
                raise GcsCommandError(ERR_PARAM_OUT_OF_RANGE)
            if password.upper() != CCL_PASSWORDS[level]:
                raise GcsCommandError(ERR_INVALID_PASSWORD)
            self.command_level = level

    def set_parameter(self, item: str, parameter: int, value: int) -> None:
        """SPA: ``0x06000500`` takes 0 or the analog input's channel, at level 1."""
        with self.lock:
            if item != AXIS:
                raise GcsCommandError(ERR_INVALID_AXIS)
            if (item, parameter) not in self.parameters:
                raise GcsCommandError(ERR_UNKNOWN_PARAMETER)
            if self.command_level < 1:
                raise GcsCommandError(ERR_PARAM_PROTECTED)
            if value not in (0, ANALOG_INPUT):
                raise GcsCommandError(ERR_PARAM_OUT_OF_RANGE)
            self.parameters[(item, parameter)] = value

    @property
    def analog_control(self) -> int:
        """The analog input that is the axis's control source (0: none)."""
        with self.lock:
            return self.parameters[(AXIS, ANALOG_CONTROL_SOURCE)]

    def stop(self, command: str) -> None:
        with self.lock:
            self.sync()
            self.stops.append((self.now(), command))
            self.error = ERR_STOPPED

    def take_error(self) -> int:
        with self.lock:
            code, self.error = self.error, 0
            return code


__all__ = ["ANALOG_CONTROL_SOURCE", "ANALOG_INPUT", "AXIS", "CHANNEL", "EmulatedController",
           "GcsCommandError"]
