"""How the controller node is clocked: :class:`LockstepDriver` (each sample computed
when its measurement and reference point are both there) or :class:`RealtimeDriver`
(a wall-clock timer, the latest measurement held). The node picks one by ``timing``
and hands it every input; the driver decides when a sample is computed, how the law
is called, and what the loop-timing diagnostics add (see the node's module text)."""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticStatus

OK, WARN = DiagnosticStatus.OK, DiagnosticStatus.WARN


class LockstepDriver:
    """No timer and no ROS clock: the measurement's stamp t_k is the sample time, and
    the sample is computed as soon as the measurement stamped t_k and the reference
    point for t_k are both there (whichever arrives last triggers it)."""

    USE_SIM_TIME = None  # either works: the measurement's stamp is the sample time

    def __init__(self, node) -> None:
        self._node = node
        self._last_ns = -1  # the stamp of the last sample computed
        self._wall_start = time.monotonic()

    def on_input(self, measurement: bool = False) -> None:
        """A measurement (``measurement``) or reference points arrived: compute sample
        t_k = the measurement's stamp once its reference point is there.

        The plant sends t_{k+1} only after the command for t_k, so the newest
        measurement is the pending sample. A re-sent one (the plant had no command
        for it within its resend_period) is not computed twice: the command already
        computed for it goes again, since the first can be lost (volatile, published
        before the plant's subscription had matched it, the loop would wait forever)."""
        node = self._node
        m = node.measurement
        if m is None or m[0] < self._last_ns:
            return
        if m[0] == self._last_ns:
            if measurement:
                node.resend_command(m[0])
            return
        due, last = m[0], self._last_ns
        if last < 0 and not self._subscribers_ready():
            return  # the first sample waits for its recorder (the plant re-sends it)
        reference = node.references.exact(due)
        if reference is None:
            return  # the trajectory's point for this sample has not arrived yet: wait
        fault = m[3]
        period_ns = node.period_ns
        if last >= 0 and due - last != period_ns and not fault:
            fault = (f"samples {(due - last) / 1e9:g} s apart, the control period is "
                     f"{period_ns / 1e9:g} s (the plant's rate_hz must equal the "
                     "controller's)")
        self._last_ns = due
        start = time.monotonic()
        node.compute(due, m, reference, fault)
        node.timing.record(start, time.monotonic() - start)
        if due % (1000 * period_ns) == 0:
            node.references.prune(due)

    def _subscribers_ready(self) -> bool:
        """start_subscribers matched on command (and, less the plant, controller_state)."""
        node = self._node
        wanted = node.config["start_subscribers"]
        if node.command_pub.get_subscription_count() < wanted:
            return False
        return node.state_pub is None or node.state_pub.get_subscription_count() >= wanted - 1

    @staticmethod
    def update(law, x: float, v: float, reference, t_ns: int) -> float:  # noqa: ARG004
        """The law's output for this sample (exactly one period after the last)."""
        return law.update(x, v, reference)

    def on_done(self) -> None:
        """The experiment is over: the sample log written now."""
        self._node.write_log()

    def loop_level(self, stats: dict) -> bytes:
        """The loop-timing diagnostics' level; adds the lockstep pace to ``stats``."""
        elapsed = time.monotonic() - self._wall_start
        stats["lockstep_samples_per_wall_s"] = \
            self._node.timing.total_samples / max(elapsed, 1e-9)
        return OK


class RealtimeDriver:
    """A timer on the wall clock at rate_hz; each tick uses the latest measurement
    (zero-order hold) and the reference interpolated at now. A measurement older than
    measurement_timeout_periods is a fault."""

    USE_SIM_TIME = False  # the wall clock

    def __init__(self, node) -> None:
        self._node = node
        self._law = None  # the law _last_ns belongs to (a new law starts afresh)
        self._last_ns: int | None = None  # the time of its last update
        timer = node.create_timer(node.period_ns / 1e9, self._on_timer)
        timer.timer_period_ns = node.period_ns  # exactly the period, no rounding

    def on_input(self, measurement: bool = False) -> None:  # noqa: ARG002
        """Inputs are only stored: the timer computes."""

    def _on_timer(self) -> None:
        node = self._node
        now = node.get_clock().now().nanoseconds
        start = time.monotonic()
        m = node.measurement
        if m is None:
            fault = "no measurement yet"
        else:
            age = now - m[0]
            if node.controlling:  # measurement gaps from the first controlled sample on
                node.timing.record_measurement_age(age / 1e9)
            fault = m[3] if age <= node.timeout_ns else (
                f"measurement missing for more than {node.timeout_ns // node.period_ns} "
                "periods")
        reference = node.references.at(now)
        if reference is None and not fault:
            fault = "no reference yet"
        node.compute(now, m, reference, fault)
        if node.controlling:  # loop timing from the first controlled sample on
            node.timing.record(start, time.monotonic() - start)
        node.references.prune(now)

    def update(self, law, x: float, v: float, reference, t_ns: int) -> float:
        """The law's output: a law that takes the elapsed time gets the actual one,
        uncapped (what a gap means is the law's business: ntsmc_1khz re-synchronises
        its command with the reference, pid integrates at most 2 periods)."""
        if law is not self._law:
            self._law, self._last_ns = law, None
        if self._last_ns is None or not self._node.elapsed_aware:
            u = law.update(x, v, reference)
        else:
            u = law.update(x, v, reference, dt=max(t_ns - self._last_ns, 0) / 1e9)
        self._last_ns = t_ns
        return u

    def on_done(self) -> None:
        """Nothing: writing the log here would stall the loop (it is written at exit)."""

    @staticmethod
    def loop_level(stats: dict) -> bytes:
        """The loop-timing diagnostics' level: WARN once a tick overran."""
        return WARN if stats["overruns_total"] > 0 else OK


def driver_for(timing: str):
    """The driver class of ``timing`` ("lockstep" or "realtime")."""
    return LockstepDriver if timing == "lockstep" else RealtimeDriver


__all__ = ["LockstepDriver", "RealtimeDriver", "driver_for"]
