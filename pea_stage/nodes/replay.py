"""replay node: publishes topics of a recorded bag again.

``timing = original``: each message at its recorded receive time, scaled by 1/rate
(rate 2 plays twice as fast), optionally driving /clock with the bag's time
(``publish_clock``). ``timing = clock``: each message is released when the live
/clock (e.g. a lockstep plant's) reaches its header stamp (``reference`` chunks
``lead`` seconds earlier, as the trajectory node sends them; anything else once the
clock has passed its stamp) —
the way to feed a recorded reference to a live lockstep plant and controller, which
then run at their own pace. Topics are chosen with ``topics`` (empty: all but
/clock) and renamed with ``remap`` entries ``from:=to`` (``from=to`` on a command line). Messages are published as
recorded (serialized CDR), with the QoS of the package's topics (reference and
experiment_done latched). It exits 0 when everything is published.
"""

from __future__ import annotations

import heapq
import struct
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from ..core.errors import ParameterError
from ..recording.errors import BagError
from ..recording.reader import open_bag
from ..recording.writer import TYPESTORE
from .common import ParameterGuard, ns_stamp, reliable_qos, run_node
from .recorder import LATCHED, message_class

WALL = Clock(clock_type=ClockType.STEADY_TIME)


def header_stamp_ns(msgtype: str, cdr: bytes) -> int | None:
    """The header stamp of a message whose first field is a std_msgs/Header (or a Time)."""
    if msgtype in ("std_msgs/msg/Header", "rosgraph_msgs/msg/Clock"):
        offset = 4
    else:
        _, fields = TYPESTORE.fielddefs[msgtype]
        if not fields or fields[0][1][1] != "std_msgs/msg/Header":
            return None
        offset = 4
    sec, nanosec = struct.unpack_from("<iI", cdr, offset)
    return sec * 1_000_000_000 + nanosec


def parse_remaps(entries) -> dict[str, str]:
    remaps = {}
    for entry in entries:
        source, sep, target = entry.partition(":=" if ":=" in entry else "=")
        if not sep or not source or not target:
            raise ParameterError("remap", entry, "entries of the form from:=to (or from=to, "
                                 "which a command line -p accepts)")
        remaps[source] = target
    return remaps


class ReplayNode(Node):
    def __init__(self) -> None:
        super().__init__("replay")
        self._guard = ParameterGuard(self, "replay", lambda c: None)
        c = self._guard.config
        try:
            self.bag = open_bag(c["bag"])
        except BagError as error:
            raise ParameterError("bag", c["bag"], f"a readable bag ({error})")
        remaps = parse_remaps(c["remap"])
        chosen = [t for t in c["topics"] if t] or [t for t in self.bag.topics if t != "/clock"]
        missing = [t for t in chosen if t not in self.bag.topics]
        if missing:
            raise ParameterError("topics", missing, f"topics of the bag: {sorted(self.bag.topics)}")
        self.by_clock = c["timing"] == "clock"
        if self.by_clock and not self.get_parameter("use_sim_time").value:
            raise ParameterError("use_sim_time", False, "true when timing = clock")
        self.rate = c["rate"]
        self.lead_ns = int(c["lead"] * 1e9)
        self.queue: list[tuple[int, int, object, bytes]] = []
        self.publishers_ = {}
        sequence = 0
        for topic in chosen:
            msgtype = self.bag.topics[topic]
            latched = topic.rsplit("/", 1)[-1] in LATCHED
            qos = reliable_qos(100 if latched else 1000, latched=latched)
            publisher = self.create_publisher(message_class(msgtype), remaps.get(topic, topic), qos)
            for log_time, cdr in zip(self.bag.log_times(topic).tolist(), self.bag.raw(topic)):
                key = log_time
                if self.by_clock:
                    key = header_stamp_ns(msgtype, cdr)
                    if key is None:
                        raise ParameterError("timing", "clock", f"messages with a header ({topic} "
                                             f"is {msgtype})")
                    # a reference goes out `lead` ahead, as the trajectory node sends it;
                    # anything else (experiment_done) once the clock has passed its stamp
                    key += -self.lead_ns if topic.endswith("/reference") else 1
                self.queue.append((key, sequence, publisher, cdr))
                sequence += 1
        heapq.heapify(self.queue)
        self.first_ns = self.queue[0][0] if self.queue else 0
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", 10) \
            if c["publish_clock"] and not self.by_clock else None
        self.finished = not self.queue
        self._finished_at = None
        self.published = 0
        self._start = None
        self._wait_subscribers = c["wait_for_subscribers"]
        self.create_timer(0.001, self._tick, clock=WALL)
        self.get_logger().info(f"replaying {len(self.queue)} messages of {chosen} "
                               f"({'by /clock' if self.by_clock else f'at rate {self.rate:g}'})")

    def _ready(self) -> bool:
        if self._wait_subscribers <= 0:
            return True
        return all(p.get_subscription_count() >= self._wait_subscribers
                   for p in {entry[2] for entry in self.queue})

    def _tick(self) -> None:
        if self._finished_at is not None:
            # let reliable readers take the last messages before the process goes
            self.finished = time.monotonic() - self._finished_at >= 1.0
            return
        if self.by_clock:
            now = self.get_clock().now().nanoseconds
        else:
            if self._start is None:
                if not self._ready():
                    return
                self._start = time.monotonic_ns()
            now = self.first_ns + int((time.monotonic_ns() - self._start) * self.rate)
            if self.clock_pub is not None:
                self.clock_pub.publish(ClockMsg(clock=ns_stamp(now)))
        queue = self.queue
        while queue and queue[0][0] <= now:
            _, _, publisher, cdr = heapq.heappop(queue)
            publisher.publish(cdr)
            self.published += 1
        if not queue:
            self.get_logger().info(f"replay finished: {self.published} messages")
            self._finished_at = time.monotonic()


def main(args=None) -> None:
    raise SystemExit(run_node(ReplayNode, args))


if __name__ == "__main__":
    main()
