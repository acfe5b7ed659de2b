"""The E-727's analog control input as an axis's control source, set through pipython.

For the fast path (docs/hardware.md): a DAQ's analog output drives the controller's
analog input, which becomes the axis's control value with the servo off, so the
loop's voltage no longer travels over GCS. Parameter ``0x06000500`` (ADC Channel for
Target, one per logical axis) names the input signal channel of that analog input; 0
disables it. The controller lets it be written at command level 1 (``CCL 1
advanced``); :func:`set_analog_control` raises the level for the SPA and puts it back.
The setting is volatile (SPA): the power-on value (SEP?) is left as it is.
"""

from __future__ import annotations

from typing import NamedTuple

ANALOG_CONTROL_SOURCE = 0x06000500
ADVANCED_PASSWORD = "advanced"   # PI's password of command level 1


class AnalogControl(NamedTuple):
    """The axis's control source as the controller reports it after the change."""

    axis: str
    channel: int      # SPA? axis 0x06000500: the analog input in use (0: none)
    power_on: int     # SEP? axis 0x06000500: the value at the next power-on
    servo: bool       # SVO? axis


def set_analog_control(commands, axis: str, channel: int) -> AnalogControl:
    """Servo off on ``axis``, then its control source set to analog input ``channel``
    (0: none) with pipython's GCSCommands (errors raised as pipython's GCSError, the
    command level restored), then read back."""
    commands.SVO(axis, False)
    level = commands.qCCL()
    if level < 1:
        commands.CCL(1, ADVANCED_PASSWORD)
    try:
        commands.SPA(axis, ANALOG_CONTROL_SOURCE, int(channel))
    finally:
        if level < 1:
            commands.CCL(level)
    return AnalogControl(
        axis=axis,
        channel=int(commands.qSPA(axis, ANALOG_CONTROL_SOURCE)[axis][ANALOG_CONTROL_SOURCE]),
        power_on=int(commands.qSEP(axis, ANALOG_CONTROL_SOURCE)[axis][ANALOG_CONTROL_SOURCE]),
        servo=bool(commands.qSVO(axis)[axis]))


__all__ = ["ADVANCED_PASSWORD", "ANALOG_CONTROL_SOURCE", "AnalogControl",
           "set_analog_control"]
