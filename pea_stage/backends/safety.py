"""The plant's safety layer: every voltage passes through it before any backend.

Independent of the controller and of the backend, pure Python, no clock of its own:
every method takes the time ``now`` (s, monotonic; the plant's loop time), so the
same object runs in real time, in lockstep simulation and in tests.

The plant node calls it every period::

    safety.measurement(backend.read(), now)   # range, plausibility, stuck sensor
    safety.command(u_from_controller, now)    # on each command received (any time)
    backend.write(safety.output(now))         # the only voltage the backend sees

What it guarantees, for any sequence of calls:

* the output lies in the **intersection of the configured limits and the device's**
  (:class:`~.base.BackendInfo` ``u_min`` / ``u_max``); a command outside is clamped,
  a NaN / inf / non-number is rejected (counted, never applied);
* the output never changes by more than ``slew_rate × min(Δt, period)`` between two
  ``output()`` calls (a late loop does not buy a bigger step); the slew and the range
  are :func:`~pea_stage.core.kernels.safety.limit`, the fast loop's rule too;
* **watchdog**: no fresh command for ``watchdog_periods`` periods → state ``safe``,
  ramp to ``safe_voltage`` at the slew limit; the next fresh command resumes control,
  from the present output;
* **e-stop** (:meth:`SafetyLayer.estop`): state ``estop`` from the next ``output()``
  on (within one period), ramp to the safe voltage, commands ignored; only
  :meth:`SafetyLayer.reset` resumes, and it resumes from the present output, never
  from a command that arrived before the reset. The latch survives deactivation;
* **faults** (a bad measurement, or the node's :meth:`SafetyLayer.fault` for a
  backend error): state ``fault``, ramp to the safe voltage; with ``auto_resume`` the
  fault clears after ``resume_periods`` consecutive good measurements without a new
  fault, else it needs a reset; either way the pending command is cleared;
* **deactivation**: state ``inactive``, the pending command cleared, the output
  ramps to the safe voltage; :meth:`SafetyLayer.activate` starts from the safe
  voltage and holds it until a command arrives *after* the activation, so nothing
  jumps on reactivation (the complaint of ros2_control #2318 and #674). To stop
  without a step (SIGINT, SIGTERM, an exception, a lifecycle deactivate), the node
  calls ``deactivate(now)``, writes ``output(now)`` once a period for
  ``ramp_periods()`` periods (until ``at_safe``), then ``backend.deactivate()``;
  where it cannot wait (the backend failed), the backend's own deactivate/shutdown
  applies the safe voltage at once.

States: ``inactive``, ``active``, ``safe``, ``estop``, ``fault``; every change has a
reason string (:attr:`SafetyLayer.reason`, :meth:`SafetyLayer.take_transitions`) and
:meth:`SafetyLayer.status` gives what /diagnostics needs. The configuration and the
value types are in :mod:`.safety_config`.
Units: V, V/s, µm, µm/s, s.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Callable

from ..core.errors import ParameterError
from ..core.kernels.safety import limit
from .base import BackendInfo, Measurement
from .safety_config import (Decision, Limits, SafetyConfig, SafetyStateError, SafetyStatus,
                            State, Transition, effective_limits)

TIME_EPS = 1e-9  # relative slack on time and step comparisons (floating-point sums)
COUNTERS = ("commands", "rejected", "clamped", "ignored", "watchdog", "faults",
            "estops", "resets")


class SafetyLayer:
    """The safety layer of one plant (see the module docstring for the guarantees).

    ``device``: the configured backend's :class:`~.base.BackendInfo` (its limits are
    intersected with the configured ones); :meth:`bind` sets it later (while inactive).
    ``on_transition``: called with every :class:`Transition` (e.g. to log it).
    """

    def __init__(self, config: SafetyConfig, device: BackendInfo | None = None, *,
                 on_transition: Callable[[Transition], None] | None = None) -> None:
        if not isinstance(config, SafetyConfig):
            raise ParameterError("config", config, "a SafetyConfig")
        self.config = config
        self.limits = effective_limits(config, device)
        self.device = device
        self._on_transition = on_transition
        self._period = config.period
        self._max_step = config.slew_rate * config.period
        self._state = State.INACTIVE
        self._reason = "not activated yet"
        self._since = 0.0
        self._u = self.limits.safe_voltage
        self._t_out: float | None = None
        self._pending: float | None = None
        self._t_cmd: float | None = None      # last accepted (fresh) command
        self._t_watch = 0.0                   # watchdog origin when no command since
        self._watch_origin = "the start"
        self._t_meas: float | None = None     # last measurement (good or bad)
        self._good: tuple[float, float] | None = None  # last good (position, time)
        self._last_x: float | None = None
        self._same = 0                        # identical positions in a row
        self._good_run = 0                    # good measurements since the last fault
        self._estop_latched = False
        self._last_rejected = ""
        self._last_fault = ""
        self.counters = dict.fromkeys(COUNTERS, 0)
        self._history: deque[Transition] = deque(maxlen=256)
        self._new: list[Transition] = []

    # -- state -----------------------------------------------------------------------
    @property
    def state(self) -> State:
        return self._state

    @property
    def reason(self) -> str:
        return self._reason

    @property
    def u(self) -> float:
        """The last output (V)."""
        return self._u

    @property
    def at_safe(self) -> bool:
        """True once the output equals the safe voltage."""
        return self._u == self.limits.safe_voltage

    @property
    def estop_latched(self) -> bool:
        return self._estop_latched

    @property
    def history(self) -> list[Transition]:
        """The last 256 transitions, oldest first."""
        return list(self._history)

    def take_transitions(self) -> list[Transition]:
        """The transitions since the last call (for the node to log)."""
        new, self._new = self._new, []
        return new

    def ramp_periods(self, u: float | None = None) -> int:
        """Periods the slew limit needs to bring ``u`` (default: the output) to the
        safe voltage."""
        distance = abs((self._u if u is None else u) - self.limits.safe_voltage)
        # output() reaches the target from within step·(1 + TIME_EPS): half that margin
        return max(1, math.ceil(distance / self._max_step - TIME_EPS / 2)) if distance else 0

    def status(self) -> SafetyStatus:
        return SafetyStatus(self._state, self._reason, self._since, self._u, self._target(),
                            self.limits, self.config.slew_rate, self._estop_latched,
                            dict(self.counters), self._last_rejected, self._last_fault)

    def _go(self, state: State, reason: str, now: float) -> None:
        transition = Transition(now, self._state, state, reason)
        self._state, self._reason, self._since = state, reason, now
        self._history.append(transition)
        self._new.append(transition)
        if self._on_transition is not None:
            self._on_transition(transition)

    @staticmethod
    def _time(now) -> float:
        if type(now) is float and now - now == 0.0:  # the fast path: a finite float
            return now
        if isinstance(now, bool) or not isinstance(now, (int, float)) or not math.isfinite(now):
            raise ParameterError("now", now, "a finite time in s")
        return float(now)

    # -- life cycle ------------------------------------------------------------------
    def bind(self, device: BackendInfo) -> Limits:
        """Use ``device``'s limits (intersected with the configured ones); inactive only."""
        if self._state is not State.INACTIVE:
            raise SafetyStateError(f"bind() needs the inactive state, found {self._state}")
        self.limits = effective_limits(self.config, device)
        self.device = device
        self._u = limit(self._u, self._u, self.limits.u_min, self.limits.u_max, math.inf)[0]
        return self.limits

    def activate(self, now: float) -> State:
        """inactive → active (or → estop while the e-stop latch is set). The output
        starts at the safe voltage (the backend's activate() applies it) and holds it
        until a command arrives after this call."""
        now = self._time(now)
        if self._state is not State.INACTIVE:
            raise SafetyStateError(f"activate() needs the inactive state, found {self._state}")
        self._u = self.limits.safe_voltage
        self._t_out = now
        self._clear_command(now, "activation")
        self._t_meas = now
        self._good = None
        self._last_x = None
        self._same = 0
        if self._estop_latched:
            self._go(State.ESTOP, "activated with the e-stop latched: reset() to resume", now)
        else:
            self._go(State.ACTIVE, "activated", now)
        return self._state

    def deactivate(self, now: float, reason: str = "deactivated") -> None:
        """Any state → inactive: the pending command cleared, the output ramps to the
        safe voltage on the next output() calls (the e-stop latch stays)."""
        now = self._time(now)
        self._clear_command(now, "deactivation")
        if self._state is not State.INACTIVE:
            self._go(State.INACTIVE, reason, now)

    def _clear_command(self, now: float, origin: str) -> None:
        self._pending = None
        self._t_cmd = None
        self._t_watch = now
        self._watch_origin = origin

    # -- inputs ----------------------------------------------------------------------
    def command(self, u, now: float) -> bool:
        """A command from the controller; True if it is now the target.

        Non-finite or non-numeric: rejected (and not fresh: the watchdog goes on).
        Outside the limits: clamped. In inactive / e-stop: ignored. In fault: fresh
        (the watchdog is fed) but not applied; after the fault clears, only a later
        command is. In safe: resumes control, from the present output.
        """
        now = self._time(now)
        self.counters["commands"] += 1
        if not (type(u) is float and u - u == 0.0) and (
                isinstance(u, bool) or not isinstance(u, (int, float)) or not math.isfinite(u)):
            self.counters["rejected"] += 1
            self._last_rejected = f"command {u!r} at t = {now:.6f} s is not a finite voltage"
            return False
        if self._state in (State.INACTIVE, State.ESTOP):
            self.counters["ignored"] += 1
            return False
        value = float(u)  # the range alone here (the slew is output()'s)
        value, clamped = limit(value, value, self.limits.u_min, self.limits.u_max, math.inf)
        if clamped:
            self.counters["clamped"] += 1
        self._t_cmd = now
        if self._state is State.FAULT:
            self.counters["ignored"] += 1
            return False
        self._pending = value
        if self._state is State.SAFE:
            self._go(State.ACTIVE, "fresh command: control resumed from the present output",
                     now)
        return True

    def measurement(self, m: Measurement, now: float) -> bool:
        """Check one reading; a bad one puts the layer in fault. True if good."""
        now = self._time(now)
        if self._state is State.INACTIVE:
            return True
        self._t_meas = now
        if isinstance(m, Measurement):
            x, stamp = m.position, m.stamp
            if not (type(stamp) is float and stamp - stamp == 0.0):
                stamp = now  # no (finite) stamp of its own: the arrival time
        else:
            x, stamp = m, now
        problem = self._check(x, stamp)
        if problem:
            self._fault(problem, now)
            return False
        self._good = (float(x), stamp)
        if self._state is State.FAULT:
            self._good_run += 1
            if self.config.auto_resume and self._good_run >= self.config.resume_periods:
                was = self._reason
                self._clear_command(now, "the fault cleared")
                self._go(State.ACTIVE, f"fault cleared after {self._good_run} good "
                         f"measurements (was: {was}); holding the present output until "
                         f"a new command", now)
        return True

    def _check(self, x, stamp: float) -> str:
        config, limits = self.config, self.limits
        if not (type(x) is float and x - x == 0.0) and (
                isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x)):
            self._last_x = None
            self._same = 0
            return f"measurement not finite: position = {x!r} µm"
        if not limits.position_min <= x <= limits.position_max:
            return (f"position {x:.6g} µm outside the sensor range "
                    f"[{limits.position_min:g}, {limits.position_max:g}] µm")
        if config.stuck_periods:
            self._same = self._same + 1 if x == self._last_x else 0
            self._last_x = x
            if self._same + 1 >= config.stuck_periods:
                return (f"sensor stuck: position {x:.9g} µm identical in "
                        f"{self._same + 1} readings in a row")
        if config.max_speed is not None and self._good is not None:
            x_good, t_good = self._good
            dt = max(stamp - t_good, self._period)
            bound = config.max_speed * dt + config.jump_tolerance
            if abs(x - x_good) > bound:
                return (f"implausible jump: {x - x_good:+.6g} µm in {dt * 1e3:.6g} ms "
                        f"(bound {config.max_speed:g} µm/s × Δt + "
                        f"{config.jump_tolerance:g} µm = {bound:.6g} µm)")
        return ""

    def fault(self, reason: str, now: float) -> None:
        """Report a fault (e.g. a backend error): fault state, ramp to the safe voltage."""
        self._fault(str(reason), self._time(now))

    def _fault(self, reason: str, now: float) -> None:
        self.counters["faults"] += 1
        self._last_fault = reason
        self._good_run = 0
        if self._state in (State.ACTIVE, State.SAFE):
            self._pending = None
            self._go(State.FAULT, reason, now)
        elif self._state is State.FAULT and reason != self._reason:
            self._go(State.FAULT, reason, now)

    def estop(self, now: float, reason: str = "e-stop requested") -> tuple[bool, str]:
        """Latch the e-stop: from the next output() on, ramp to the safe voltage and
        ignore commands until reset(). Returns (success, message) for a Trigger reply."""
        now = self._time(now)
        self.counters["estops"] += 1
        safe = self.limits.safe_voltage
        if self._state is State.ESTOP:
            return True, f"already in e-stop ({self._reason})"
        self._estop_latched = True
        self._pending = None
        if self._state is State.INACTIVE:
            return True, "e-stop latched while inactive: activation will stay in e-stop"
        self._go(State.ESTOP, reason, now)
        return True, (f"e-stop latched: ramping to the safe voltage {safe:g} V "
                      f"(reset to resume)")

    def reset(self, now: float) -> tuple[bool, str]:
        """Leave e-stop or a latched fault; control resumes from the present output
        with the next command received after this call. Returns (success, message)."""
        now = self._time(now)
        state = self._state
        if state is State.INACTIVE:
            if self._estop_latched:
                self._estop_latched = False
                self.counters["resets"] += 1
                return True, "e-stop latch cleared (still inactive)"
            return False, "nothing to reset: inactive"
        if state not in (State.ESTOP, State.FAULT):
            return False, f"nothing to reset: {state} ({self._reason})"
        self.counters["resets"] += 1
        self._estop_latched = False
        was = self._reason
        self._clear_command(now, "the reset")
        self._same = 0
        self._good_run = 0
        self._go(State.ACTIVE, f"reset (was {state}: {was}); holding the present output "
                 f"until a new command", now)
        return True, (f"reset from {state}: holding {self._u:g} V until the next command")

    # -- output ----------------------------------------------------------------------
    def _target(self) -> float:
        if self._state is State.ACTIVE:
            return self._u if self._pending is None else self._pending
        return self.limits.safe_voltage

    def _check_timers(self, now: float) -> None:
        config, period = self.config, self._period
        if self._state is State.ACTIVE:
            last = self._t_cmd if self._t_cmd is not None else self._t_watch
            bound = config.watchdog_periods * period
            if now - last > bound * (1 + TIME_EPS):
                self.counters["watchdog"] += 1
                self._pending = None
                since = "the last command" if self._t_cmd is not None else self._watch_origin
                self._go(State.SAFE, f"watchdog: no fresh command for "
                         f"{(now - last) * 1e3:.6g} ms since {since} (limit "
                         f"{config.watchdog_periods} periods = {bound * 1e3:.6g} ms)", now)
        if config.measurement_timeout_periods and self._t_meas is not None and \
                self._state in (State.ACTIVE, State.SAFE):
            bound = config.measurement_timeout_periods * period
            if now - self._t_meas > bound * (1 + TIME_EPS):
                self._fault(f"no measurement for {(now - self._t_meas) * 1e3:.6g} ms "
                            f"(limit {config.measurement_timeout_periods} periods = "
                            f"{bound * 1e3:.6g} ms)", now)

    def output(self, now: float) -> float:
        """The voltage to hand to the backend now: towards the target, at most
        ``slew_rate × min(Δt, period)`` from the last output, within the limits."""
        now = self._time(now)
        self._check_timers(now)
        target = self._target()
        if self._t_out is None:
            dt = self._period
        else:
            dt = now - self._t_out
            dt = 0.0 if dt <= 0 else (self._period if dt >= self._period * (1 - TIME_EPS)
                                      else dt)
        # a step within step·(1 + TIME_EPS) is taken whole (1 ulp short of the target is
        # not a step)
        self._u, _ = limit(target, self._u, self.limits.u_min, self.limits.u_max,
                           self.config.slew_rate * dt, TIME_EPS)
        self._t_out = now if self._t_out is None else max(self._t_out, now)
        return self._u

    def step(self, now: float, command=None, measurement: Measurement | None = None) -> Decision:
        """One period in one call: the measurement (if any), the command (if any),
        then the output."""
        if measurement is not None:
            self.measurement(measurement, now)
        if command is not None:
            self.command(command, now)
        u = self.output(now)
        return Decision(u, self._state, self._reason)
