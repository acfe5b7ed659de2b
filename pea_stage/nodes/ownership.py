"""One owner per stage: who publishes on the plant's command topic.

A command message does not say who sent it, so with two publishers on ``command``
the plant cannot obey one and ignore the other: it refuses all of them (the safety
layer's e-stop latch, with this reason) until one is left and ``~/reset`` is called.
:class:`Ownership` keeps what the plant last saw in the ROS graph and the timing it
reports; :func:`publishers_of` reads the graph. The plant polls it on a wall timer
(0.1 s): a graph query costs about 30 µs here, too much for every command at 10 kHz.
"""

from __future__ import annotations

import time

UNKNOWN = "(a node not named yet)"  # its endpoint is discovered before its node's name


def node_name(namespace: str, name: str) -> str:
    if "_UNKNOWN_" in name or "_UNKNOWN_" in namespace:
        return UNKNOWN
    return namespace.rstrip("/") + "/" + name


def publishers_of(node, topic: str) -> tuple[str, ...]:
    """The fully qualified node name of every publisher on ``topic`` (one entry per
    publisher, so a node with two publishers appears twice), sorted."""
    return tuple(sorted(node_name(info.node_namespace, info.node_name)
                        for info in node.get_publishers_info_by_topic(topic)))


def listing(names) -> str:
    """"/a", "/a and /b", "/a, /b and /c"."""
    names = list(names)
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


class Ownership:
    """The publishers on one command topic as the plant last saw them."""

    def __init__(self, topic: str, clock=time.time) -> None:
        self.topic = topic
        self._clock = clock
        self.publishers: tuple[str, ...] = ()
        self.contested = False       # two or more publishers now
        self.latched = False         # commands refused since a contention, until a reset
        self.contentions = 0
        self.detected_at: float | None = None  # wall time (s since the epoch) of the last
        self.safe_after_s: float | None = None  # contention's detection; s to the safe
        self.reason = ""                        # voltage after it (an upper bound)

    def update(self, publishers) -> str:
        """The publishers now; returns "contested" when a contention starts,
        "changed" when the contenders change (or their names become known), "resolved"
        when it ends, else ""."""
        self.publishers = tuple(publishers)
        contested = len(self.publishers) > 1
        event = ""
        if contested and not self.contested:
            self.contentions += 1
            self.detected_at = self._clock()
            self.safe_after_s = None
            self.latched = True
            self.reason = self.text()
            event = "contested"
        elif contested and self.text() != self.reason:
            self.reason = self.text()
            event = "changed"
        elif not contested and self.contested:
            event = "resolved"
        self.contested = contested
        return event

    def reached_safe(self) -> None:
        """The output is at the safe voltage: note how long after the detection."""
        if self.latched and self.safe_after_s is None and self.detected_at is not None:
            self.safe_after_s = self._clock() - self.detected_at

    def text(self) -> str:
        """"/controller and /rogue publish on /command"."""
        if not self.publishers:
            return f"no publisher on {self.topic}"
        verb = "publishes" if len(self.publishers) == 1 else "publish"
        return f"{listing(self.publishers)} {verb} on {self.topic}"

    def key_values(self) -> list[tuple[str, str]]:
        return [("command_publishers", ", ".join(self.publishers)),
                ("command_contested", str(self.contested).lower()),
                ("command_contentions", str(self.contentions)),
                ("command_contested_at", "" if self.detected_at is None
                 else f"{self.detected_at:.6f}"),
                ("command_safe_after_s", "" if self.safe_after_s is None
                 else f"{self.safe_after_s:.6g}")]
