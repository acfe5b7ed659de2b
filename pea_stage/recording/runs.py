"""Turn a recorded bag into a :class:`~pea_stage.analysis.run.RecordedRun`.

Topics (names relative to the stage's namespace, see docs/ros_interface.md):
``command`` (required: one sample per computed control period, effort[0] = V),
``measured_state`` (required: position m, velocity m/s), ``controller_state``
(optional: the reference the law used, position m / velocity m/s, and the sliding
variable in effort, m/s²). Samples are aligned on the command stamps: the state with
the same stamp (lockstep) or the latest one before it (real time).
"""

from __future__ import annotations

import json

import numpy as np

from ..analysis.run import RecordedRun
from .errors import BagError, MissingTopicError
from .reader import Bag, open_bag

UM_PER_M = 1e6


def _find_topic(bag: Bag, name: str, namespace: str | None) -> str:
    if namespace is not None:
        topic = f"{namespace.rstrip('/')}/{name}"
        if topic in bag.topics:
            return topic
        raise MissingTopicError(f"{bag.path}: no topic {topic} (topics: {sorted(bag.topics)})")
    matches = [t for t in bag.topics if t == f"/{name}" or t.endswith(f"/{name}")]
    if not matches:
        raise MissingTopicError(f"{bag.path}: required topic '{name}' is missing "
                                f"(topics: {sorted(bag.topics)})")
    if len(matches) > 1:
        raise BagError(f"{bag.path}: several stages record '{name}' ({sorted(matches)}); "
                       "choose one with --namespace")
    return matches[0]


def _stamped(bag: Bag, topic: str, fields: tuple[str, ...]) -> tuple[np.ndarray, list[np.ndarray]]:
    """Unique header stamps (ns, sorted) and the first element of each field there."""
    columns = bag.columns(topic)
    if not columns:
        raise BagError(f"{bag.path}: topic {topic} has no messages")
    stamps = columns["header.stamp.sec"].astype(np.int64) * 1_000_000_000 + \
        columns["header.stamp.nanosec"].astype(np.int64)
    values = []
    for name in fields:
        column = columns.get(name)
        if column is None or column.ndim != 2 or column.shape[1] < 1:
            raise BagError(f"{bag.path}: {topic} messages have no {name}[0]")
        values.append(column[:, 0].astype(float))
    order = np.argsort(stamps, kind="stable")
    stamps = stamps[order]
    keep = np.concatenate(([True], np.diff(stamps) != 0))  # drop re-sent duplicates
    return stamps[keep], [v[order][keep] for v in values]


def _align(target: np.ndarray, stamps: np.ndarray, values: list[np.ndarray]) -> list[np.ndarray]:
    index = np.searchsorted(stamps, target, side="right") - 1
    if np.any(index < 0):
        first = int(np.argmax(index >= 0)) if np.any(index >= 0) else target.size
        raise BagError(f"{first} command(s) precede the first measurement")
    return [v[index] for v in values]


def _timing(bag: Bag) -> dict[str, str]:
    topics = [t for t in bag.topics if t.endswith("/diagnostics")]
    if not topics:
        return {}
    for message in reversed(bag.messages(topics[0])):
        for status in message.status:
            if status.name.endswith("loop timing"):
                return {kv.key: kv.value for kv in status.values}
    return {}


def experiment_of(bag: Bag) -> dict:
    """The trajectory node's parameters as recorded (the experiment description)."""
    for key, value in bag.custom_data.items():
        if key.startswith("parameters:") and key.endswith("/trajectory"):
            try:
                return {k: json.loads(v) for k, v in json.loads(value).items()}
            except (json.JSONDecodeError, AttributeError):
                raise BagError(f"{bag.path}: unreadable experiment description {key}") from None
    return {}


def load_run(path, *, namespace: str | None = None) -> RecordedRun:
    """Read the run recorded in bag ``path`` (BagError/MissingTopicError if unusable)."""
    bag = open_bag(path)
    command_topic = _find_topic(bag, "command", namespace)
    state_topic = _find_topic(bag, "measured_state", namespace)
    t_ns, (u,) = _stamped(bag, command_topic, ("effort",))
    state_ns, state = _stamped(bag, state_topic, ("position", "velocity"))
    x, v = (value * UM_PER_M for value in _align(t_ns, state_ns, state))
    s = None
    try:
        law_topic = _find_topic(bag, "controller_state", namespace)
    except MissingTopicError:
        law_topic = None
    if law_topic is not None:
        law_ns, law = _stamped(bag, law_topic, ("position", "velocity", "effort"))
        xd, xd_dot, s = _align(t_ns, law_ns, law)
        xd, xd_dot, s = xd * UM_PER_M, xd_dot * UM_PER_M, s * UM_PER_M
    else:
        xd, xd_dot = _reference_from_chunks(bag, t_ns, namespace)
    t = (t_ns - t_ns[0]) / 1e9
    return RecordedRun(t, x, v, xd, xd_dot, u, s, experiment=experiment_of(bag),
                       timing=_timing(bag), source=str(bag.path))


def _reference_from_chunks(bag: Bag, t_ns: np.ndarray, namespace) -> tuple[np.ndarray, np.ndarray]:
    topic = _find_topic(bag, "reference", namespace)
    times, positions, velocities = [], [], []
    for message in bag.messages(topic):
        start = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
        for point in message.points:
            offset = point.time_from_start.sec * 1_000_000_000 + point.time_from_start.nanosec
            times.append(start + offset)
            positions.append(point.positions[0] if len(point.positions) else np.nan)
            velocities.append(point.velocities[0] if len(point.velocities) else 0.0)
    if not times:
        raise BagError(f"{bag.path}: {topic} holds no reference points")
    order = np.argsort(times, kind="stable")
    stamps = np.asarray(times, dtype=np.int64)[order]
    xd, xd_dot = _align(t_ns, stamps, [np.asarray(positions)[order], np.asarray(velocities)[order]])
    return xd * UM_PER_M, xd_dot * UM_PER_M
