"""The plant's hardware loop, without ROS: a backend's life cycle around read()/write(),
the safety layer in between, fault recovery with back-off, the ramp to the safe
voltage on stop, and latency statistics (:mod:`.loop_latency`).

ros2_control's pattern: the loop owns the backend (:mod:`.base`) and drives it through
``configure`` → ``activate`` → ``read``/``write`` every period → ``deactivate`` →
``shutdown``, with ``on_error`` after a fault. Every voltage the backend gets has
passed the :class:`~.safety.SafetyLayer`, or is a step of the loop's own ramp from the
device's present voltage to the safe voltage (after a reconnection), which keeps to
the same slew limit and voltage limits. The plant node only wires topics, services,
diagnostics and timers onto it; tests drive it directly with any backend.

Real time (``LoopConfig.realtime``): :meth:`HardwareLoop.tick` once a period reads the
backend, runs the safety layer and writes the voltage (ros2_control's loop);
:meth:`HardwareLoop.command` applies a command when it arrives. Lockstep (a
simulation): :meth:`HardwareLoop.step_lockstep` applies the command for ``t_k``,
advances one period and reads the measurement of ``t_{k+1}``.

States: :class:`~.loop_config.LoopState`, each change through
:meth:`HardwareLoop._enter`, which refuses one :data:`~.loop_config.TRANSITIONS` (the
diagram) does not list. After a backend fault (a :class:`~.errors.BackendError` from
read, write or activate) the safety layer goes to ``fault`` and its output ramps to the
safe voltage. ``emergency_ramp``: a :class:`~.base.RecoverableBackend`
(``emergency_write(u) -> bool``; pi_gcs: ``SVA`` sent without waiting for any reply,
which works while replies are late or garbled, or the device reports an error code)
gets that ramp at once, one step a period, so the stage reaches the safe voltage
within ``ramp_periods`` periods of the loop after the detection
(:attr:`~HardwareLoop.safe_after_periods` counts the loop's ticks, which the loop
guarantees; :attr:`~HardwareLoop.safe_after_s` is the loop time it took, which a stall
of the process lengthens). ``recovering``: ``on_error`` is tried, the first time at
once (after the ramp), then after ``recovery_backoff_s`` doubling up to
``recovery_backoff_max_s``; in real time in a worker thread (``threaded_recovery``):
the node's thread keeps answering its services and publishing diagnostics while a
reconnection blocks (seconds against an unreachable host); the loop leaves the backend
alone meanwhile. On success the backend is activated again; a
:class:`~.base.ResumableBackend` (``activate_from_present() -> float``; pi_gcs: servo
off, then ``SVA?``) reports the voltage the device holds, and ``ramp_in`` goes from
there to the safe voltage at the slew limit before the safety layer takes over (a
dropped link could not take the emergency ramp: nothing jumps when it comes back);
others start at the safe voltage (their ``activate``).

Pure Python (no rclpy). Times: ``now`` in s on the caller's clock (the safety layer's
time); back-off and worker waits on ``clock`` (monotonic wall time). Units: V, µm, s.
"""

from __future__ import annotations

import math
import time
from typing import Callable

from ..core.errors import ParameterError
from .base import BackendInfo, Measurement, RecoverableBackend, ResumableBackend
from .errors import BackendError, BackendFault
from .loop_config import TRANSITIONS, LoopConfig, LoopState, LoopStateError
from .loop_latency import LatencyStats
from .loop_recovery import Backoff, RecoveryWorker, fault_text
from .safety import SafetyLayer
from .safety_config import SafetyConfig, State, Transition

Log = Callable[[str, str], None]  # (level: "info" | "warning" | "error", text)
FAULTED = (LoopState.EMERGENCY_RAMP, LoopState.RECOVERING)  # a backend fault not recovered


class HardwareLoop(LatencyStats):
    """One backend behind one safety layer (see the module's text).

    ``backend``: a configured-to-be :class:`~.base.StageBackend`; ``safety_config``:
    the configured limits (intersected with the device's at :meth:`configure`);
    ``log(level, text)``: where the loop reports (e.g. a ROS logger);
    ``on_transition``: every safety state change (after it is logged).
    """

    def __init__(self, backend, safety_config: SafetyConfig, config: LoopConfig, *,
                 name: str = "backend", log: Log | None = None,
                 on_transition: Callable[[Transition], None] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not isinstance(config, LoopConfig):
            raise ParameterError("config", config, "a LoopConfig")
        if not isinstance(safety_config, SafetyConfig):
            raise ParameterError("safety_config", safety_config, "a SafetyConfig")
        self.backend = backend
        self.name = name
        self.config = config
        self.period = config.period
        self._safety_config = safety_config
        self._log = log or (lambda level, text: None)
        self._on_transition = on_transition
        self._clock = clock
        self._state = LoopState.INACTIVE
        self.info: BackendInfo | None = None
        self.safety: SafetyLayer | None = None
        self.u: float | None = None         # the last voltage the backend took (V)
        self.measurement: Measurement | None = None  # the last reading
        self.measurement_ok = True
        self.last_fault = ""
        self.recoveries = 0
        self.safe_after_periods: int | None = None  # the last fault's ramp, loop periods
        self.safe_after_s: float | None = None      # ... and in s of the loop's time
        self.ramp_in_periods: int | None = None     # the last ramp from the device, periods
        self._error: Exception | None = None  # faulted: what on_error gets
        self._backoff = Backoff(config.recovery_backoff_s, config.recovery_backoff_max_s,
                                clock)
        self._worker: RecoveryWorker | None = None  # recovering: on_error under way
        # the last voltage handed to the backend (V; taken or not: a failed write may
        self._sent: float | None = None  # have reached the device), and its time
        self._sent_t: float | None = None
        self._blind_periods = 0  # emergency_ramp: loop periods since the detection
        self._fault_t = self._blind_t = 0.0
        self._ramp_in_count, self._ramp_in_reason = 0, ""  # ramp_in: steps so far, why
        self._recovered_from = ""  # the fault the backend recovered from, until resumed
        self._writers = {LoopState.ACTIVE: self._write, LoopState.EMERGENCY_RAMP: self._write,
                         LoopState.RECOVERING: lambda u, now: self._recover(now),
                         LoopState.RAMP_IN: lambda u, now: self._ramp_in_step(now)}
        super().__init__()

    # -- state -----------------------------------------------------------------------
    @property
    def state(self) -> LoopState:
        return self._state

    def _enter(self, state: LoopState) -> None:
        """The one place the state changes: refuses what TRANSITIONS does not allow."""
        if state not in TRANSITIONS[self._state]:
            allowed = ", ".join(sorted(map(str, TRANSITIONS[self._state]))) or "none"
            raise LoopStateError(f"{self.name}: the loop cannot go from {self._state} to "
                                 f"{state} (allowed: {allowed})")
        self._state = state

    @property
    def broken(self) -> Exception | None:
        """The backend fault not recovered yet (emergency_ramp, recovering), else None."""
        return self._error if self._state in FAULTED else None

    @property
    def ramping_in(self) -> bool:
        return self._state is LoopState.RAMP_IN

    @property
    def recovering(self) -> bool:
        """True while on_error runs in its worker thread."""
        return self._worker is not None

    # -- life cycle ----------------------------------------------------------------
    def configure(self) -> BackendInfo:
        """``backend.configure()`` and the safety layer on its limits. Raises the
        backend's BackendError, or ParameterError (a rate above the backend's, limits
        that do not overlap the device's); the backend is shut down then."""
        try:
            info = self.backend.configure()
            if self.config.realtime and self.config.rate_hz > info.max_rate_hz * (1 + 1e-9):
                raise ParameterError("rate_hz", self.config.rate_hz,
                                     f"<= {info.max_rate_hz:g} Hz, the fastest loop of "
                                     f"backend {self.name!r} (its max_rate_hz)")
            self.safety = SafetyLayer(self._safety_config, info, on_transition=self._transition)
        except BaseException:
            self.backend.shutdown()
            raise
        self.info = info
        self.u = self.safety.limits.safe_voltage
        return info

    def activate(self, now: float) -> None:
        """Activate the backend; the safety layer takes over at the safe voltage. A
        backend that reports its present voltage (``activate_from_present``) is first
        ramped from there to the safe voltage by :meth:`tick` (commands are ignored
        meanwhile). Raises BackendError (the caller shuts down), LoopStateError if
        not inactive."""
        if self.safety is None:
            raise BackendError(f"{self.name}: activate before configure")
        if self._state is not LoopState.INACTIVE:
            raise LoopStateError(f"{self.name}: activate() needs the inactive state, found "
                                 f"{self._state}")
        present = self._activate_backend()
        if present is not None and present != self.safety.limits.safe_voltage:
            self._start_ramp_in(present, "activation")
            return
        self.u = self._sent = self.safety.limits.safe_voltage
        self._sent_t = now
        self._resume(now)

    def _activate_backend(self) -> float | None:
        """activate(), or activate_from_present() (the device's voltage, V)."""
        if not isinstance(self.backend, ResumableBackend):
            self.backend.activate()
            return None
        present = float(self.backend.activate_from_present())
        return present if math.isfinite(present) else None

    def stop(self, now: float, *, sleep: bool | None = None) -> int:
        """Ramp to the safe voltage at the slew limit (at most close_ramp_max_s; real
        time: a step a period of wall time), deactivate, shut the backend down: any
        state (finalized: nothing). Returns the ramp's length in periods. A running
        on_error is waited for (at most join_timeout_s: the backend is not
        thread-safe); an emergency_ramp or ramp_in is finished first. Where no ramp can
        be sent (link down) the backend's deactivate/shutdown applies the safe voltage
        if it can (at once)."""
        if self._state is LoopState.FINALIZED:
            return 0
        backend, safety = self.backend, self.safety
        sleep = self.config.realtime if sleep is None else sleep
        ramp = 0
        worker = self._worker
        if worker is not None:
            worker.join(self.config.join_timeout_s)
            if worker.is_alive():
                wait = self.config.join_timeout_s
                self._log("error", f"{self.name}: on_error still running after {wait:g} s; "
                          "shutting down without deactivate")
                self._enter(LoopState.FINALIZED)
                return 0
            self._recovered(now)  # recovered: activated, maybe a ramp from its voltage
        try:
            limit = max(1, int(self.config.close_ramp_max_s / self.period))
            # a fault's emergency ramp, then a ramp from the device's voltage: finish them
            for state, step in ((LoopState.EMERGENCY_RAMP, self._blind_step),
                                (LoopState.RAMP_IN, self._ramp_in_step)):
                now, ramp = self._ramp(now, ramp, limit, sleep, step,
                                       lambda state=state: self._state is state)
            if self._state is LoopState.ACTIVE:
                safety.deactivate(now, "node stopping")

                def step(now: float) -> None:
                    self._write(safety.output(now), now)
                    backend.advance(self.period)

                now, ramp = self._ramp(now, ramp, limit, sleep, step, lambda: (
                    not safety.at_safe and self._state is LoopState.ACTIVE))
            if safety is not None:
                backend.deactivate()
                self.u = safety.limits.safe_voltage
        except Exception as error:  # noqa: BLE001 - the shutdown below must still run
            self._log("error", f"deactivating the backend: {type(error).__name__}: {error}")
        finally:
            self._enter(LoopState.FINALIZED)
            try:
                backend.shutdown()
            except Exception as error:  # noqa: BLE001
                self._log("error", f"backend shutdown: {type(error).__name__}: {error}")
        return ramp

    def _ramp(self, now: float, ramp: int, limit: int, sleep: bool,
              step: Callable[[float], None], going: Callable[[], bool]) -> tuple[float, int]:
        """``step(now)`` a period (``sleep``: a period of wall time) while ``going()``, at
        most ``limit`` periods in all; the time and the ramp's length after it."""
        while going() and ramp < limit:
            now += self.period
            if sleep:
                time.sleep(self.period)
            step(now)
            ramp += 1
        return now, ramp

    # -- the loop --------------------------------------------------------------------
    def command(self, u, now: float) -> bool:
        """A command from the controller; real time: written at once when accepted."""
        accepted = self.safety.command(u, now)
        if accepted and self.config.realtime:
            self._write(self.safety.output(now), now)
        return accepted

    def tick(self, now: float, dt: float) -> Measurement | None:
        """One real-time period: ``dt`` s (wall) since the last one, ``now`` the safety
        layer's time. Read, the safety layer, write (ros2_control's loop); returns the
        measurement to publish, or None (a fault, a recovery or a ramp in progress)."""
        state, m = self._read_period(now, dt)
        u = self.safety.output(now)  # the layer's timers and ramp go on in every state
        self._writers.get(state, lambda u, now: None)(u, now)
        return m

    def _read_period(self, now: float, dt: float) -> tuple[LoopState, Measurement | None]:
        """A finished on_error's outcome; active: the backend advances ``dt``, is read.
        The state the period runs in (before the read: a fault it detects is left to
        the write) and the measurement (None unless active and read)."""
        worker = self._worker
        if worker is not None and not worker.is_alive():
            self._recovered(now)
        state = self._state
        if state is not LoopState.ACTIVE:
            return state, None
        self.backend.advance(dt)
        return state, self._measure(now)

    def step_lockstep(self, now: float, u: float, period: float) -> Measurement | None:
        """Lockstep: the command ``u`` for time ``now`` applied, one period simulated,
        the measurement at ``now + period`` read (None if the backend failed). A
        simulation recovers at once (on_error inline, no back-off)."""
        if self._state is LoopState.RECOVERING:
            self._backoff.restart()
            self._recover(now)
        self.safety.command(u, now)
        self._write(self.safety.output(now), now)
        self.backend.advance(period)
        return self._measure(now + period)

    def read(self, now: float) -> Measurement | None:
        """Read the backend and check the reading; None if the backend failed."""
        return self._measure(now)

    def _measure(self, now: float) -> Measurement | None:
        if self._state in FAULTED or self._state is LoopState.FINALIZED:
            return None
        try:
            m = self.backend.read()
        except BackendError as error:
            self._failed(error, now)
            return None
        self.measurement_ok = self.safety.measurement(m, now)
        self.measurement = m
        return m

    def _write(self, u: float, now: float) -> None:
        """Active: ``u`` to the backend; emergency_ramp (a fault this period, or
        since): the ramp's next step instead; otherwise nothing (the backend is
        on_error's or the ramp's)."""
        if self._state is LoopState.EMERGENCY_RAMP:
            self._blind_step(now)
            return
        if self._state is LoopState.ACTIVE and u != self.u:
            self._send(u, now)

    def _send(self, u: float, now: float) -> bool:
        """``backend.write(u)``; False after a fault (the loop's state changed)."""
        self._sent, self._sent_t = u, now
        try:
            self.backend.write(u)
        except BackendError as error:
            self._failed(error, now)
            return False
        self.u = u
        return True

    def _toward_safe(self, now: float) -> float:
        """The next voltage of a ramp from the last one sent to the safe voltage: at
        most slew_rate × min(Δt, period) from it, within the limits."""
        limits = self.safety.limits
        safe, u = limits.safe_voltage, self._sent
        dt = self.period if self._sent_t is None else min(max(now - self._sent_t, 0.0),
                                                          self.period)
        step = self.safety.config.slew_rate * dt
        u = safe if abs(safe - u) <= step * (1 + 1e-12) else (u + step if safe > u
                                                                else u - step)
        return min(max(u, limits.u_min), limits.u_max)

    # -- faults ----------------------------------------------------------------------
    def _failed(self, error: Exception, now: float) -> None:
        text = str(error) or type(error).__name__
        if not isinstance(error, BackendFault):  # a life-cycle error: a bug somewhere
            text = f"{type(error).__name__}: {text}"
        self._error, self.last_fault = error, text
        self._backoff.restart()  # the first try at once (after the ramp)
        self._log("error", f"backend fault: {text}; recovering (on_error, back-off from "
                  f"{self._backoff.delay:g} s)")
        blind = self._state in (LoopState.ACTIVE, LoopState.RAMP_IN) and \
            isinstance(self.backend, RecoverableBackend) and \
            self._sent is not None and self._sent != self.safety.limits.safe_voltage
        self._enter(LoopState.EMERGENCY_RAMP if blind else LoopState.RECOVERING)
        self.safety.fault(f"backend fault: {text}", now)
        self._fault_t = self._blind_t = now
        self._blind_periods = 0
        self.safe_after_periods = None if blind else 0
        self.safe_after_s = None if blind else 0.0

    def _blind_step(self, now: float) -> None:
        """After a fault: one step of the ramp to the safe voltage from the last
        voltage sent, at the slew limit, sent without waiting for a reply (the
        backend's emergency_write)."""
        if self._state is not LoopState.EMERGENCY_RAMP:
            return
        u = self._toward_safe(now)
        if u == self._sent and u != self.safety.limits.safe_voltage:
            return  # no step due (e.g. a second call at the same time)
        if now != self._blind_t:  # a period of the loop after the detection's
            self._blind_periods += 1
            self._blind_t = now
        try:
            sent = bool(self.backend.emergency_write(u))
        except Exception:  # noqa: BLE001 - the link is gone: recovery will ramp
            sent = False
        if not sent:
            self._enter(LoopState.RECOVERING)
            self._log("warning", f"{self.name}: the safe-voltage ramp could not be sent "
                      f"(the device holds about {self._sent:.6g} V); ramping from the "
                      "device's voltage after the recovery")
            return
        self.u, self._sent, self._sent_t = u, u, now
        if u == self.safety.limits.safe_voltage:
            self._enter(LoopState.RECOVERING)
            # in periods of the loop (its ticks: one ramp step each) since the detection,
            # which the loop guarantees; in seconds of the loop's time, which a stall of
            # this process lengthens
            self.safe_after_periods = self._blind_periods
            self.safe_after_s = now - self._fault_t
            self._log("warning", f"{self.name}: safe voltage {u:g} V reached "
                      f"{self._blind_periods} period(s) ({1e3 * self.safe_after_s:.3g} ms) "
                      "after detecting the fault (emergency ramp)")

    def _recover(self, now: float) -> None:
        """One on_error attempt if due and none under way (threaded in real time, else
        inline)."""
        if self._worker is not None or not self._backoff.due():
            return
        self._worker = RecoveryWorker(self.backend, self._error)
        if self.config.realtime and self.config.threaded_recovery:
            self._worker.start()
            return
        self._worker.run()
        self._recovered(now)

    def _recovered(self, now: float) -> None:
        """The worker's outcome: re-activate (and ramp), or back off."""
        worker, self._worker = self._worker, None
        error, ok = self._error, worker.ok
        present = None
        if worker.failure is not None:
            ok, error = False, worker.failure
            self.last_fault = fault_text(error)
        if ok:
            try:
                present = self._activate_backend()
            except Exception as failure:  # noqa: BLE001 - a plugin's bug must not kill it
                ok, error = False, failure
                self.last_fault = fault_text(failure)
        if not ok:
            self._error = error
            wait = self._backoff.failed()
            self._log("warning", f"backend still failing ({self.last_fault}); next "
                      f"on_error in {wait:g} s")
            return
        self.recoveries += 1  # counted first: the transitions below publish the status
        self._recovered_from = self.last_fault
        # the loop's state first: the safety layer's transitions publish it
        if present is not None and present != self.safety.limits.safe_voltage:
            self._start_ramp_in(present, "reconnecting")
            self.safety.deactivate(now, f"backend recovered from: {self.last_fault}")
            return
        self.u = self._sent = self.safety.limits.safe_voltage  # what activate applied
        self._enter(LoopState.ACTIVE)
        self.safety.deactivate(now, f"backend recovered from: {self.last_fault}")
        self._resume(now)

    def _resume(self, now: float) -> None:
        """Active: the safety layer takes over (after a recovery: said, and held in
        fault without auto_resume)."""
        if self._state is not LoopState.ACTIVE:
            self._enter(LoopState.ACTIVE)
        was = self._recovered_from
        self.safety.activate(now)
        if not was:
            return
        self._recovered_from = ""
        if not self.safety.config.auto_resume:
            self.safety.fault(f"backend recovered from: {was}; ~/reset to resume", now)
        self._log("info", f"backend recovered (recovery {self.recoveries}) from: {was}")

    # -- the ramp from the device's voltage ------------------------------------------
    def _start_ramp_in(self, present: float, reason: str) -> None:
        self._enter(LoopState.RAMP_IN)
        self._ramp_in_count, self._ramp_in_reason = 0, reason
        self.u = self._sent = present
        self._log("warning", f"{self.name}: the device holds {present:.6g} V after {reason}: "
                  f"ramping to the safe voltage {self.safety.limits.safe_voltage:g} V at "
                  f"{self.safety.config.slew_rate:g} V/s")

    def _ramp_in_step(self, now: float) -> None:
        safe = self.safety.limits.safe_voltage
        u = self._toward_safe(now)
        self._ramp_in_count += 1
        if self._send(u, now) and u == safe:
            self.ramp_in_periods = self._ramp_in_count
            self._log("info", f"{self.name}: safe voltage {safe:g} V reached "
                      f"{self._ramp_in_count} period(s) after {self._ramp_in_reason}")
            self._resume(now)

    # -- services --------------------------------------------------------------------
    def estop(self, now: float, reason: str = "e-stop requested") -> tuple[bool, str]:
        return self.safety.estop(now, reason)

    def reset(self, now: float) -> tuple[bool, str]:
        """The safety layer's reset, refused while the backend fault or a bad
        measurement persists."""
        if self._state in FAULTED or self._state is LoopState.RAMP_IN:
            return False, f"refused: the backend fault persists: {self.last_fault}"
        if self.safety.state is State.FAULT and not self.measurement_ok:
            return False, f"refused: the fault persists: {self.safety.status().last_fault}"
        return self.safety.reset(now)

    def _transition(self, transition: Transition) -> None:
        new = transition.new
        level = "error" if new in (State.ESTOP, State.FAULT) else \
            "warning" if new is State.SAFE else "info"
        self._log(level, f"safety: {transition.old} → {new}: {transition.reason}")
        if self._on_transition is not None:
            self._on_transition(transition)


__all__ = ["HardwareLoop", "LoopConfig", "LoopState", "LoopStateError"]
