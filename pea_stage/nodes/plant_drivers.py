"""How the plant node is clocked: :class:`LockstepDriver` (simulated time, one period
per command, /clock published) or :class:`RealtimeDriver` (a wall-clock timer ticks
the hardware loop). The node picks one by ``timing``; the driver owns the time of the
safety layer, what a command does and when a measurement is published (see the
node's module text)."""

from __future__ import annotations

import time

from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg

from .common import SAMPLE_QOS, ns_stamp

WALL = Clock(clock_type=ClockType.STEADY_TIME)
START_SETTLE_S = 0.5  # wall time between the subscribers showing up and the first sample
RESEND_MAX_S = 2.0  # lockstep: the longest wait between two re-sends without progress
STALL_PERIODS = 10  # realtime: a tick later than this many periods is logged as a stall


class LockstepDriver:
    """The plant owns simulated time: the state stamped t_k is published, and exactly
    one period is simulated when the command stamped t_k arrives; re-sent while no
    command comes (after resend_period, doubling up to RESEND_MAX_S); /clock every
    clock_period of simulated time, with every re-send and within 50 ms wall when the
    loop pauses. The first sample waits for start_subscribers."""

    REALTIME = False  # the hardware loop's LoopConfig.realtime
    USE_SIM_TIME = None  # the plant's own t_k stamps everything

    def __init__(self, node, c: dict) -> None:
        self._node = node
        self.t_ns = int(round(c["clock_start"] * 1e9))
        self._clock_pub = node.create_publisher(ClockMsg, "/clock", SAMPLE_QOS)
        # /clock every clock_period of simulated time (whole samples), not per sample:
        # nothing in the loop waits for it (the controller uses the measurement's stamp)
        self._clock_start_ns = self.t_ns
        self._clock_every_ns = max(1, round(c["clock_period"] * c["rate_hz"])) * node.period_ns
        self._clock_ns: int | None = None  # the last /clock published
        self._last_progress = time.monotonic()
        self._resent_ns: int | None = None  # t_k of the last re-send
        self._resend_period = c["resend_period"]
        self._resend_wait = self._resend_period
        self._start_subscribers = c["start_subscribers"]
        self._started = False
        self._gate_since: float | None = None
        self._m = None  # the last measurement (the one of t_k, re-sent as is)
        self._m_u = 0.0  # the voltage the stage held when it was read (V)

    def start(self) -> None:
        """Activate one period before t_0 (the first command, for t_0, may move the
        output), read t_0, start the re-send timer."""
        node, loop = self._node, self._node.loop
        node.activate(self.t_ns * 1e-9 - node.period)
        self._m = loop.read(self.t_ns * 1e-9)
        self._m_u = loop.u
        node.create_timer(min(self._resend_period, 0.05), self._resend, clock=WALL)
        self._resend()

    def now(self) -> float:
        """The safety layer's time: t_k (s)."""
        return self.t_ns * 1e-9

    def on_command(self, u: float, stamp: int) -> None:
        """The command for t_k applies, one period simulated, t_{k+1} published."""
        if stamp != self.t_ns:
            return  # a duplicate or stale command: lockstep waits for the one for t_k
        node = self._node
        loop = node.loop
        m = loop.step_lockstep(self.t_ns * 1e-9, u, node.period)
        self.t_ns += node.period_ns
        self._last_progress = time.monotonic()
        if m is not None:
            self._m, self._m_u = m, loop.u  # the voltage written for t_k, then read
        self._publish_sample()

    @staticmethod
    def latency() -> dict:
        """No latency figures: lockstep has no wall-clock deadline."""
        return {}

    def _publish_sample(self, clock: bool = False) -> None:
        # The state first: it is what the controller waits for.
        if self._m is not None:
            self._node.publish_state(self.t_ns, self._m, self._m_u)
        if clock or (self.t_ns - self._clock_start_ns) % self._clock_every_ns == 0:
            self._publish_clock(ns_stamp(self.t_ns))

    def _publish_clock(self, stamp) -> None:
        self._clock_pub.publish(ClockMsg(clock=stamp))
        self._clock_ns = self.t_ns

    def _resend(self) -> None:
        if not self._started:  # the first sample waits for its subscribers (e.g. a recorder)
            now = time.monotonic()
            if self._node.state_pub.get_subscription_count() < self._start_subscribers:
                self._gate_since = None
                return
            if self._gate_since is None:
                self._gate_since = now
            if self._start_subscribers and now - self._gate_since < START_SETTLE_S:
                return  # let the other endpoints of those nodes match too
            self._started = True
            self._last_progress = now
            self._publish_sample(clock=True)
            return
        # Re-send after resend_period without progress, then at doubling intervals (up
        # to RESEND_MAX_S): a finished run goes quiet, so a recorder can close its bag.
        if self.t_ns != self._resent_ns:  # progress since the last re-send
            self._resend_wait = self._node.config["resend_period"]
        if time.monotonic() - self._last_progress >= self._resend_wait:
            self._last_progress = time.monotonic()
            self._resent_ns = self.t_ns
            self._resend_wait = max(self._resend_wait, min(2 * self._resend_wait, RESEND_MAX_S))
            self._publish_sample(clock=True)
        elif self._clock_ns != self.t_ns:  # between clock_period steps (e.g. the loop
            self._publish_clock(ns_stamp(self.t_ns))  # paused): /clock up to date


class RealtimeDriver:
    """A wall-clock timer at rate_hz ticks the hardware loop (read, safety layer,
    write) and publishes the measurement stamped with the wall clock; a command is
    written when it arrives. The safety layer runs on the loop's own time, in which a
    stall of this process counts as STALL_PERIODS periods at most."""

    REALTIME = True
    USE_SIM_TIME = False  # measurements are stamped with the wall clock

    def __init__(self, node, c: dict) -> None:  # noqa: ARG002
        self._node = node
        self._loop_t = 0.0  # s, the safety layer's time
        self._last_wall = time.monotonic()

    def start(self) -> None:
        node = self._node
        node.activate(0.0)
        node.create_timer(node.period, self._tick, clock=WALL)

    def now(self) -> float:
        """The safety layer's time now: the loop's, a stall counted up to STALL_PERIODS."""
        return self._loop_t + min(time.monotonic() - self._last_wall,
                                  STALL_PERIODS * self._node.period)

    def on_command(self, u: float, stamp: int) -> None:
        """Written at once (after the safety layer); its latency recorded."""
        loop = self._node.loop
        arrival = time.time_ns()
        loop.command(u, self.now())
        loop.note_command(stamp, arrival, time.time_ns())

    def latency(self) -> dict:
        """The latency figures since the last look (:class:`~pea_stage.backends.
        loop_latency.LatencyStats`)."""
        return self._node.loop.take_latency()

    def _tick(self) -> None:
        node = self._node
        loop, period = node.loop, node.period
        wall = time.monotonic()
        elapsed = wall - self._last_wall
        self._last_wall = wall
        self._loop_t += min(elapsed, STALL_PERIODS * period)
        # After a stall of this process the stage has gone on under the held voltage:
        # a simulation integrates all of it (hardware has nothing to do); say so (one
        # line per stall, not throttled: a stall is rare, and each one is news).
        if elapsed > STALL_PERIODS * period:
            node.get_logger().warning(
                f"plant loop stalled for {elapsed * 1e3:.0f} ms (the stage held "
                f"{loop.u:.6g} V)")
        held = loop.u  # what the stage holds while tick() reads it (then writes)
        m = loop.tick(self._loop_t, elapsed)
        if m is not None:
            t_ns = node.get_clock().now().nanoseconds
            node.publish_state(t_ns, m, held)
            loop.note_published(t_ns)


def driver_for(timing: str):
    """The driver class of ``timing`` ("lockstep" or "realtime")."""
    return LockstepDriver if timing == "lockstep" else RealtimeDriver


__all__ = ["LockstepDriver", "RealtimeDriver", "STALL_PERIODS", "driver_for"]
