"""What a bag says about its run beyond the samples: the nodes' parameters and the
recorded versions, the loop's timing and the safety events (for the HTML report).

:func:`run_details` reads them: the fast loop's per-sample lateness and fault code
(the ``samples`` topic), when the per-sample messages arrived (wall clock: a
lockstep run's pace), every /diagnostics status (its level, message and numeric
values, on the bag's log clock from its first message), and the recorder's custom
data (``parameters:<node>``, ``pea_stage.*``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from .reader import Bag, open_bag
from .samples import fast_samples, has_samples


@dataclass
class StatusSeries:
    """One /diagnostics status name over time: t (s), level, message, numeric values."""

    t: list[float] = field(default_factory=list)
    level: list[int] = field(default_factory=list)
    message: list[str] = field(default_factory=list)
    values: dict[str, list[float]] = field(default_factory=dict)

    def add(self, t: float, status) -> None:
        self.t.append(t)
        level = status.level
        self.level.append(int.from_bytes(level, "little") if isinstance(level, bytes)
                          else int(level))
        self.message.append(status.message)
        for kv in status.values:
            try:
                value = float(kv.value)
            except ValueError:
                continue
            self.values.setdefault(kv.key, [np.nan] * (len(self.t) - 1)).append(value)
        for series in self.values.values():  # a key this status lacked: NaN
            series.extend([np.nan] * (len(self.t) - len(series)))


@dataclass
class RunDetails:
    parameters: dict[str, dict[str, object]]  # node → name → value
    recorded: dict[str, str]  # the recorder's pea_stage.* entries (version, description, …)
    lateness: tuple[np.ndarray, np.ndarray] | None = None  # fast loop: t s, lateness µs
    fault: tuple[np.ndarray, np.ndarray] | None = None  # fast loop: t s, fault code
    statuses: dict[str, StatusSeries] = field(default_factory=dict)
    # the per-sample topic's receive times (ns, sorted; samples on a fast-loop bag,
    # command otherwise) and how many samples those messages carried
    arrivals_ns: np.ndarray | None = None
    arrival_topic: str = ""

    def limits(self) -> tuple[float, float] | None:
        """u_min, u_max of the first node that has both."""
        for values in self.parameters.values():
            low, high = values.get("u_min"), values.get("u_max")
            if isinstance(low, (int, float)) and isinstance(high, (int, float)):
                return float(low), float(high)
        return None


def _parameters(bag: Bag) -> dict[str, dict[str, object]]:
    out = {}
    for key, value in sorted(bag.custom_data.items()):
        if not key.startswith("parameters:"):
            continue
        try:
            out[key.split(":", 1)[1]] = {k: json.loads(v) for k, v in json.loads(value).items()}
        except (json.JSONDecodeError, AttributeError, TypeError):
            out[key.split(":", 1)[1]] = {"(unreadable)": value}
    return out


def _statuses(bag: Bag) -> dict[str, StatusSeries]:
    topics = [t for t in bag.topics if t == "/diagnostics" or t.endswith("/diagnostics")]
    if not topics:
        return {}
    starts = [bag.log_times(t)[0] for t in bag.topics if bag.message_count(t)]
    start = min(starts) if starts else 0
    out: dict[str, StatusSeries] = {}
    for log_ns, message in zip(bag.log_times(topics[0]), bag.messages(topics[0])):
        for status in message.status:
            out.setdefault(status.name, StatusSeries()).add((int(log_ns) - start) / 1e9, status)
    return out


def run_details(path) -> RunDetails:
    bag = open_bag(path)
    details = RunDetails(_parameters(bag), {k: v for k, v in sorted(bag.custom_data.items())
                                            if k.startswith("pea_stage.")},
                         statuses=_statuses(bag))
    per_sample = [t for t in bag.topics if t.endswith(("/samples", "/command"))
                  and bag.message_count(t)]
    if per_sample:
        details.arrival_topic = sorted(per_sample, key=lambda t: not t.endswith("/samples"))[0]
        details.arrivals_ns = np.sort(bag.log_times(details.arrival_topic))
    if has_samples(bag):
        records = fast_samples(bag)
        t = records["t_s"] - records["t_s"][0]
        if "lateness_s" in records:
            details.lateness = (t, records["lateness_s"] * 1e6)
        if "fault" in records:
            details.fault = (t, records["fault"])
    return details


__all__ = ["RunDetails", "StatusSeries", "run_details"]
