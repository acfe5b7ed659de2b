"""The backend interface: a life cycle around read() and write().

Modelled on ros2_control's hardware components: ``configure`` (connect, read the
device's limits), ``activate`` (ready to take voltages; the command starts at the safe
voltage), ``read`` / ``write`` in the loop, ``deactivate`` (safe voltage, stop taking
commands), ``on_error`` (try to recover after a :class:`~.errors.BackendFault`) and
``shutdown`` (release everything; safe to call in any state, more than once).

Optional capabilities, each a runtime-checkable Protocol the loop and the plant node
test with ``isinstance``: :class:`RecoverableBackend` (``emergency_write``),
:class:`ResumableBackend` (``activate_from_present``), :class:`SimulatedBackend` (the
``simulated`` flag that allows lockstep timing) and :class:`TrueStateBackend`
(``true_state`` and ``u``). Units: µm, µm/s, V, s. Pure Python (no rclpy).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol, runtime_checkable


class BackendInfo(NamedTuple):
    """What a configured backend reports about itself."""

    name: str                  # e.g. "sim", "pi_gcs", "nidaqmx"
    u_min: float               # V, the device's own lowest allowed voltage
    u_max: float               # V, the device's own highest allowed voltage
    position_min: float        # µm, the sensor's range
    position_max: float        # µm
    max_rate_hz: float         # the fastest read/write loop the backend supports
    measures_velocity: bool    # False for a capacitive sensor: position only
    description: str = ""      # free text (device identification, port, ...)


class Measurement(NamedTuple):
    """One reading: position µm, velocity µm/s (NaN when not measured), and the
    backend's time of the reading in s (monotonic; simulation: simulated time)."""

    position: float
    velocity: float = math.nan
    stamp: float = math.nan


class StageBackend(Protocol):
    def configure(self) -> BackendInfo:
        """Connect and read the device's limits; raise BackendUnavailable if impossible."""

    def activate(self) -> None:
        """Get ready to take voltages (e.g. servo off for open-loop voltage control)."""

    def read(self) -> Measurement:
        """The latest measurement; raise BackendFault on failure."""

    def write(self, u: float) -> None:
        """Apply ``u`` volts (already passed by the safety layer); raise BackendFault."""

    def advance(self, dt: float) -> None:
        """Let ``dt`` s pass: a simulation integrates; hardware has nothing to do."""

    def deactivate(self) -> None:
        """Apply the safe voltage and stop taking commands."""

    def on_error(self, error: Exception) -> bool:
        """Try to recover from ``error`` (reconnect, clear the device error); True if
        the backend can be activated again."""

    def shutdown(self) -> None:
        """Release the device; safe in any state, idempotent."""


@runtime_checkable
class RecoverableBackend(Protocol):
    """A backend that takes voltages after a fault, before on_error has recovered."""

    def emergency_write(self, u: float) -> bool:
        """Send ``u`` volts without waiting for any reply; False if nothing was sent
        (e.g. the connection is gone)."""


@runtime_checkable
class ResumableBackend(Protocol):
    """A backend that activates without sending a voltage, so the caller can ramp from
    the voltage the device holds."""

    def activate_from_present(self) -> float:
        """Like ``activate`` but sending nothing; the device's present voltage, V."""


@runtime_checkable
class SimulatedBackend(Protocol):
    """A plugin backend that says whether it simulates (``simulated is True``: it runs
    on the plant's simulated time, so lockstep timing is allowed)."""

    simulated: bool


@runtime_checkable
class TrueStateBackend(Protocol):
    """A simulation that reports the stage's true state and the voltage it holds."""

    @property
    def u(self) -> float:
        """The voltage held now (V)."""

    def true_state(self) -> tuple[float, float]:
        """The true (position µm, velocity µm/s)."""
