"""The options of the NI-DAQmx analog chain (``nidaqmx.*`` parameters): channels, rate,
calibration, limits, validated on construction (:class:`DaqOptions`). The fields
declared with :func:`~.field_options.option` are the plant's ``nidaqmx.*`` parameters
(unit, description, range written there, once)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ..core.errors import ParameterError
from .field_options import option

TERMINALS = ("default", "rse", "nrse", "diff", "pseudo_diff")


def _number(name: str, value, allowed: str, ok=lambda v: True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value) or not ok(float(value)):
        raise ParameterError(name, value, allowed)
    return float(value)


def _span(name: str, value, unit: str, bound: float) -> tuple[float, float]:
    allowed = f"[low, high] in {unit} with low < high, both within ±{bound:g} {unit}"
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ParameterError(name, value, allowed)
    low = _number(name, value[0], allowed, lambda v: abs(v) <= bound)
    high = _number(name, value[1], allowed, lambda v: abs(v) <= bound)
    if not low < high:
        raise ParameterError(name, value, allowed)
    return (low, high)


def _channel(name: str, value) -> str:
    allowed = "a physical channel such as 'Dev1/ao0' (device/channel)"
    if not isinstance(value, str) or "/" not in value.strip("/") or value != value.strip():
        raise ParameterError(name, value, allowed)
    return value


@dataclass(frozen=True)
class DaqOptions:
    """Channels, rate and calibration of the analog chain (validated on construction).

    ao_channel, ai_channel: physical channels ('Dev1/ao0', 'Dev1/ai0').
    rate_hz: Hz, the hardware sample clock = the loop rate, in (0, 1e6].
    ao_range_v: V, the AO channel's range (amplifier input), within ±10.5 V.
    ai_range_v: V, the AI channel's range, within ±10.5 V.
    ai_terminal: AI terminal configuration, one of TERMINALS.
    amplifier_gain: V/V, piezo volts per amplifier-input volt, in (0, 1000].
    piezo_limits_v: V at the piezo (e.g. −20…120 V), or None (only the AO range).
    sensor_um_per_v: µm/V, position per sensor-module volt, nonzero, |.| <= 10000.
    sensor_offset_um: µm, the position at 0 V from the sensor, within ±10000 µm.
    sensor_output_v: V, the sensor module's output span (e.g. 0…10 V), or None.
    safe_voltage: V (amplifier input), written on activate, deactivate and shutdown.
    timeout_s: s, per read / write, in [0.001, 10].
    ao_clock_source: terminal of the AO task's sample clock; "" = the AI task's
    ('/<device of ai_channel>/ai/SampleClock').
    """

    ao_channel: str = option("Dev1/ao0", description="AO channel to the amplifier input")
    ai_channel: str = option("Dev1/ai0", description="AI channel from the sensor module")
    rate_hz: float = 1000.0
    ao_range_v: tuple[float, float] = option((-10.0, 10.0), "V", "AO range [low, high]",
                                             -10.5, 10.5)
    ai_range_v: tuple[float, float] = option((-10.0, 10.0), "V", "AI range [low, high]",
                                             -10.5, 10.5)
    ai_terminal: str = option("default", description="AI terminal configuration",
                              choices=TERMINALS)
    amplifier_gain: float = option(10.0, "V/V", "piezo volts per amplifier-input volt",
                                   0.0, 1000.0, gt=True)
    piezo_limits_v: tuple[float, float] | None = option(
        (-20.0, 120.0), "V", "[low, high] at the piezo (divided by the gain, intersected "
        "with the AO range)", -10000, 10000)
    sensor_um_per_v: float = option(10.0, "µm/V", "position per sensor-module volt",
                                    -10000, 10000)
    sensor_offset_um: float = option(0.0, "µm", "position at 0 V from the sensor", -10000,
                                     10000)
    sensor_output_v: tuple[float, float] | None = option(
        None, "V", "the sensor module's output span [low, high] (intersected with the AI "
        "range)", -10.5, 10.5, parameter_default=(-10.5, 10.5))
    safe_voltage: float = 0.0
    timeout_s: float = option(0.1, "s", "per read / write", 0.001, 10.0)
    ao_clock_source: str = option("", description="AO sample clock terminal (empty: the "
                                  "AI task's)")

    def __post_init__(self) -> None:
        def put(name, value):
            object.__setattr__(self, name, value)

        put("ao_channel", _channel("ao_channel", self.ao_channel))
        put("ai_channel", _channel("ai_channel", self.ai_channel))
        put("rate_hz", _number("rate_hz", self.rate_hz, "a finite rate in (0, 1e6] Hz",
                               lambda v: 0 < v <= 1e6))
        put("ao_range_v", _span("ao_range_v", self.ao_range_v, "V", 10.5))
        put("ai_range_v", _span("ai_range_v", self.ai_range_v, "V", 10.5))
        if self.ai_terminal not in TERMINALS:
            raise ParameterError("ai_terminal", self.ai_terminal,
                                 "one of " + ", ".join(TERMINALS))
        put("amplifier_gain", _number("amplifier_gain", self.amplifier_gain,
                                      "a finite gain in (0, 1000] V/V", lambda v: 0 < v <= 1000))
        if self.piezo_limits_v is not None:
            put("piezo_limits_v", _span("piezo_limits_v", self.piezo_limits_v, "V", 10000))
        put("sensor_um_per_v", _number(
            "sensor_um_per_v", self.sensor_um_per_v,
            "a finite, nonzero sensitivity within ±10000 µm/V",
            lambda v: v != 0 and abs(v) <= 10000))
        put("sensor_offset_um", _number("sensor_offset_um", self.sensor_offset_um,
                                        "a finite offset within ±10000 µm",
                                        lambda v: abs(v) <= 10000))
        if self.sensor_output_v is not None:
            put("sensor_output_v", _span("sensor_output_v", self.sensor_output_v, "V", 10.5))
        put("timeout_s", _number("timeout_s", self.timeout_s, "a finite time in [0.001, 10] s",
                                 lambda v: 0.001 <= v <= 10))
        if not isinstance(self.ao_clock_source, str):
            raise ParameterError("ao_clock_source", self.ao_clock_source,
                                 "a terminal name, or '' for the AI sample clock")
        put("safe_voltage", _number("safe_voltage", self.safe_voltage, "a finite voltage (V)"))
        lo, hi = self.u_limits
        if not lo < hi:
            raise ParameterError(
                "piezo_limits_v", self.piezo_limits_v,
                f"a range that overlaps ao_range_v {self.ao_range_v} V once divided by "
                f"amplifier_gain = {self.amplifier_gain:g}")
        if not lo <= self.safe_voltage <= hi:
            raise ParameterError("safe_voltage", self.safe_voltage,
                                 f"within the chain's limits [{lo:g}, {hi:g}] V")
        if self.sensor_output_v is not None:
            a_lo, a_hi = self.ai_range_v
            s_lo, s_hi = self.sensor_output_v
            if not (max(a_lo, s_lo) < min(a_hi, s_hi)):
                raise ParameterError("sensor_output_v", self.sensor_output_v,
                                     f"a span overlapping ai_range_v {self.ai_range_v} V")

    @classmethod
    def from_mapping(cls, options) -> "DaqOptions":
        """From a mapping (YAML / parameters); unknown keys are an error."""
        known = [f.name for f in fields(cls)]
        for key in options:
            if key not in known:
                raise ParameterError(key, options[key], "a known option: " + ", ".join(known))
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in options.items()})

    @property
    def u_limits(self) -> tuple[float, float]:
        """V: the AO range intersected with piezo_limits_v / amplifier_gain."""
        lo, hi = self.ao_range_v
        if self.piezo_limits_v is not None:
            lo = max(lo, self.piezo_limits_v[0] / self.amplifier_gain)
            hi = min(hi, self.piezo_limits_v[1] / self.amplifier_gain)
        return (lo, hi)

    @property
    def sensor_span_v(self) -> tuple[float, float]:
        """V: the AI range intersected with the sensor's output span."""
        lo, hi = self.ai_range_v
        if self.sensor_output_v is not None:
            lo, hi = max(lo, self.sensor_output_v[0]), min(hi, self.sensor_output_v[1])
        return (lo, hi)

    @property
    def position_range_um(self) -> tuple[float, float]:
        a, b = (self.position_um(v) for v in self.sensor_span_v)
        return (min(a, b), max(a, b))

    def position_um(self, volts: float) -> float:
        """µm from a sensor-module voltage."""
        return self.sensor_offset_um + self.sensor_um_per_v * volts

    def sensor_volts(self, position_um: float) -> float:
        """The inverse of :meth:`position_um`."""
        return (position_um - self.sensor_offset_um) / self.sensor_um_per_v

    def piezo_volts(self, u: float) -> float:
        """V at the piezo for an amplifier-input voltage u."""
        return self.amplifier_gain * u

    @property
    def device(self) -> str:
        """The device name of the AI channel ('Dev1' of 'Dev1/ai0')."""
        return self.ai_channel.strip("/").split("/")[0]

    @property
    def clock_source(self) -> str:
        return self.ao_clock_source or f"/{self.device}/ai/SampleClock"
