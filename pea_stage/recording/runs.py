"""Turn a recorded bag into a :class:`~pea_stage.core.recorded_run.RecordedRun`.

Topics (names relative to the stage's namespace, see docs/ros_interface.md):
``command`` (required: one sample per computed control period, effort[0] = V),
``measured_state`` (required: position m, velocity m/s, and in effort the voltage the
stage held when it was measured, V; bags recorded before the plant published it have
no effort: NaN), ``controller_state`` (optional: the reference the law used, position
m / velocity m/s, and the sliding variable in effort, m/s²). Samples are aligned on
the command stamps: the state with the same stamp (lockstep) or the latest one before
it (real time). :func:`load_run` gives the commanded voltage ``u`` and the applied one
``u_applied`` side by side; :func:`measured_states` and
:func:`commands` give the two topics on their own stamps (the plant's measurements go
on after the last command, e.g. the watchdog's ramp to the safe voltage when the
controller died).

Every run read from a bag carries its :class:`~pea_stage.core.recorded_run.Completeness`:
whether the file was closed, how many messages it held against what metadata.yaml
counts, and where the run ends against its expected end (``experiment_done``, else
the experiment's duration in the recorded trajectory parameters, else the last
recorded reference point).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from ..core.recorded_run import Completeness, RecordedRun
from .errors import BagError, MissingTopicError
from .cdr import deserialize
from .samples import fast_samples, has_samples
from .reader import Bag, open_bag

UM_PER_M = 1e6


@dataclass(frozen=True)
class MeasuredStates:
    """Every measured_state of a bag on its own header stamps (sorted, re-sends dropped).

    stamp_ns: int64 ns; x: µm; v: µm/s (NaN: a position-only plant); u_applied: V, the
    voltage the stage held when measured (NaN: a bag recorded before the plant
    published it).
    """

    stamp_ns: np.ndarray
    x: np.ndarray
    v: np.ndarray
    u_applied: np.ndarray

    @property
    def has_applied_voltage(self) -> bool:
        return bool(np.isfinite(self.u_applied).any())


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


def _stamped(bag: Bag, topic: str, fields: tuple[str, ...], *,
             optional: tuple[str, ...] = ()) -> tuple[np.ndarray, list[np.ndarray]]:
    """Unique header stamps (ns, sorted) and the first element of each field there;
    a field in ``optional`` that the messages leave empty reads as NaN (the velocity
    of a position-only plant's measured_state)."""
    columns = bag.columns(topic)
    if not columns:
        raise BagError(f"{bag.path}: topic {topic} has no messages")
    stamps = columns["header.stamp.sec"].astype(np.int64) * 1_000_000_000 + \
        columns["header.stamp.nanosec"].astype(np.int64)
    values = []
    for name in fields:
        column = columns.get(name)
        if column is None or column.ndim != 2 or column.shape[1] < 1:
            if name in optional:
                values.append(np.full(stamps.size, np.nan))
                continue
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


EXPERIMENT_PREFIXES = ("step.", "step_series.", "complex.", "sine.", "triangle.")


def _recorded(bag: Bag, key: str) -> dict:
    try:
        return {k: json.loads(v) for k, v in json.loads(bag.custom_data[key]).items()}
    except (json.JSONDecodeError, AttributeError):
        raise BagError(f"{bag.path}: unreadable experiment description {key}") from None


def experiment_of(bag: Bag) -> dict:
    """The trajectory node's parameters as recorded (the experiment description); a
    fast-loop run's own experiment (the stage node's experiment parameters, with its
    reference_source parameters) when no trajectory node was recorded."""
    keys = [k for k in bag.custom_data if k.startswith("parameters:")]
    for key in keys:
        if key.endswith("/trajectory"):
            return _recorded(bag, key)
    for key in keys:
        if key.endswith(("/stage", ":stage")):
            stage = _recorded(bag, key)
            if stage.get("reference_source") == "parameters":
                return {k: v for k, v in stage.items()
                        if k == "experiment" or k.startswith(EXPERIMENT_PREFIXES)}
    return {}


def _stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _optional_topic(bag: Bag, name: str, namespace: str | None) -> str | None:
    try:
        topic = _find_topic(bag, name, namespace)
    except MissingTopicError:
        return None
    return topic if bag.message_count(topic) else None


def experiment_duration(experiment: dict) -> tuple[float, str] | None:
    """(duration s, the parameter it comes from) of a recorded experiment description."""
    kind = experiment.get("experiment")
    try:
        if kind == "step_series":
            levels, dwell = experiment["step_series.levels_um"], experiment["step_series.dwell"]
            return (float(dwell) * len(levels),
                    f"{len(levels)} step_series levels × dwell {float(dwell):g} s")
        duration = float(experiment[f"{kind}.duration"])
    except (KeyError, TypeError, ValueError):
        return None
    return duration, f"{kind}.duration = {duration:g} s"


def completeness(bag: Bag, t_ns: np.ndarray, namespace: str | None = None) -> Completeness:
    """Whether ``bag`` holds the whole run whose command stamps are ``t_ns`` (sorted)."""
    end_s = float(t_ns[-1] - t_ns[0]) / 1e9
    period_s = float(np.median(np.diff(t_ns))) / 1e9 if t_ns.size > 1 else 0.0
    expected, source = None, "the bag has no experiment_done, trajectory parameters or reference"
    done_topic = _optional_topic(bag, "experiment_done", namespace)
    reference_topic = _optional_topic(bag, "reference", namespace)
    described = experiment_duration(experiment_of(bag))
    if done_topic is not None:
        done_ns = _stamp_ns(bag.messages(done_topic)[0].stamp)
        expected, source = (done_ns - t_ns[0]) / 1e9, "the recorded experiment_done"
    elif described is not None:
        # t = 0 of the experiment: its first reference point when recorded (real time
        # starts later than the loop), else the first sample
        start_ns = int(t_ns[0])
        if reference_topic is not None:
            first = deserialize(bag.topics[reference_topic], bag.raw(reference_topic)[0])
            start_ns = max(start_ns, _stamp_ns(first.header.stamp))
        duration, parameter = described
        expected = (start_ns - t_ns[0]) / 1e9 + duration
        source = f"the experiment's duration in the recorded trajectory parameters, {parameter}"
    elif reference_topic is not None:
        last = deserialize(bag.topics[reference_topic], bag.raw(reference_topic)[-1])
        last_ns = _stamp_ns(last.header.stamp)
        if last.points:
            last_ns += _stamp_ns(last.points[-1].time_from_start)
        expected = (last_ns - t_ns[0]) / 1e9
        source = "the last recorded reference point, a lower bound"
    return Completeness(messages=bag.message_total, metadata_messages=bag.metadata_message_total,
                        footer=bag.complete, end_s=end_s, expected_end_s=expected,
                        expected_end_from=source, period_s=period_s)


def _bag(bag_or_path) -> Bag:
    return bag_or_path if isinstance(bag_or_path, Bag) else open_bag(bag_or_path)


def _states(bag: Bag, namespace: str | None) -> tuple[np.ndarray, list[np.ndarray]]:
    """measured_state: stamps and [position, velocity, effort] (the last two optional)."""
    return _stamped(bag, _find_topic(bag, "measured_state", namespace),
                    ("position", "velocity", "effort"), optional=("velocity", "effort"))


def measured_states(bag, *, namespace: str | None = None) -> MeasuredStates:
    """The plant's measurements of bag ``bag`` (a path or an open :class:`Bag`), with
    the applied voltage, on their own stamps (BagError/MissingTopicError if unusable)."""
    bag = _bag(bag)
    stamps, (x, v, u) = _states(bag, namespace)
    return MeasuredStates(stamps, x * UM_PER_M, v * UM_PER_M, u)


def commands(bag, *, namespace: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The controller's commands of bag ``bag``: header stamps (int64 ns, sorted,
    duplicates dropped) and the commanded voltage (V)."""
    bag = _bag(bag)
    stamps, (u,) = _stamped(bag, _find_topic(bag, "command", namespace), ("effort",))
    return stamps, u


def load_run(path, *, namespace: str | None = None, progress=None) -> RecordedRun:
    """Read the run recorded in bag ``path`` (BagError/MissingTopicError if unusable);
    ``progress(bytes read, bytes in the file)`` follows the reading of the file."""
    bag = open_bag(path, progress=progress)
    if has_samples(bag):
        return _fast_run(bag)
    command_topic = _find_topic(bag, "command", namespace)
    t_ns, (u,) = _stamped(bag, command_topic, ("effort",))
    state_ns, (*state, effort) = _states(bag, namespace)
    s = None
    try:
        law_topic = _find_topic(bag, "controller_state", namespace)
    except MissingTopicError:
        law_topic = None
    law_ns = None
    if law_topic is not None:
        law_ns, law = _stamped(bag, law_topic, ("position", "velocity", "effort"))
    # real time: the controller may command (its safe output) before the first
    # measurement or law state is recorded; those commands belong to no sample
    first = max(state_ns[0], law_ns[0] if law_ns is not None else state_ns[0])
    if t_ns[0] < first:
        keep = t_ns >= first
        if not np.any(keep):
            raise BagError(f"{bag.path}: every command precedes the first measurement")
        t_ns, u = t_ns[keep], u[keep]
    x, v = (value * UM_PER_M for value in _align(t_ns, state_ns, state))
    if law_ns is not None:
        xd, xd_dot, s = _align(t_ns, law_ns, law)
        xd, xd_dot, s = xd * UM_PER_M, xd_dot * UM_PER_M, s * UM_PER_M
    else:
        xd, xd_dot = _reference_from_chunks(bag, t_ns, namespace)
    # the applied voltage of sample k: the effort of the first measurement after t_k
    after = np.searchsorted(state_ns, t_ns, side="right")
    u_applied = np.full(t_ns.size, np.nan)
    follows = after < state_ns.size
    u_applied[follows] = effort[after[follows]]
    t = (t_ns - t_ns[0]) / 1e9
    return RecordedRun(t, x, v, xd, xd_dot, u, s, experiment=experiment_of(bag),
                       timing=_timing(bag), source=str(bag.path),
                       completeness=completeness(bag, t_ns, namespace), u_applied=u_applied)


def _fast_run(bag: Bag) -> RecordedRun:
    """The run of a fast-loop bag (the stage node's samples topic): every sample, x the
    measured position, x_true the simulated stage's true position (None on a DAQ: NaN
    there), u the voltage written (after the in-loop safety layer, so also u_applied),
    v NaN (position only)."""
    records = fast_samples(bag)
    if "xd_dot_m_s" not in records:
        raise BagError(f"{bag.path}: the samples topic has no xd_dot_m_s field "
                       f"(fields: {sorted(records)})")
    t_ns = np.round(records["t_s"] * 1e9).astype(np.int64)
    u = records["u_v"]
    x_true = records.get("x_m")
    x_true = x_true * UM_PER_M if x_true is not None and np.all(np.isfinite(x_true)) else None
    return RecordedRun(records["t_s"] - records["t_s"][0], records["y_m"] * UM_PER_M,
                       np.full(u.size, np.nan), records["xd_m"] * UM_PER_M,
                       records["xd_dot_m_s"] * UM_PER_M, u, records["s"] * UM_PER_M,
                       experiment=experiment_of(bag), timing=_timing(bag), source=str(bag.path),
                       completeness=_fast_completeness(bag, records, t_ns), u_applied=u,
                       x_true=x_true, learning_pass=records.get("pass"))


def _fast_completeness(bag: Bag, records: dict, t_ns: np.ndarray) -> Completeness:
    """As :func:`completeness`; the expected end is the recorded experiment_done's stamp
    less that of sample 0's measured_state (both ROS time; the samples' t_s is from
    sample 0's deadline)."""
    period_s = float(np.median(np.diff(t_ns))) / 1e9 if t_ns.size > 1 else 0.0
    expected, source = None, "the bag has no experiment_done and measured_state of sample 0"
    done_topic = _optional_topic(bag, "experiment_done", None)
    state_topic = _optional_topic(bag, "measured_state", None)
    if done_topic is not None and state_topic is not None and bag.message_count(state_topic) \
            and records["k"][0] == 0:
        first = deserialize(bag.topics[state_topic], bag.raw(state_topic)[0])
        done_ns = _stamp_ns(bag.messages(done_topic)[0].stamp)
        expected = (done_ns - _stamp_ns(first.header.stamp)) / 1e9
        source = "the recorded experiment_done"
    return Completeness(messages=bag.message_total, metadata_messages=bag.metadata_message_total,
                        footer=bag.complete, end_s=float(t_ns[-1] - t_ns[0]) / 1e9,
                        expected_end_s=expected, expected_end_from=source, period_s=period_s)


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
