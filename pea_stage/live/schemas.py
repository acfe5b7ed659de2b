"""JSON schemas of the live channels, and the messages built on them (plain dicts).

Two mirrors keep the field paths of the recorded ROS messages, so that one Foxglove
layout reads a live server and a bag alike: ``/measured_state`` and
``/controller_state`` are shaped as sensor_msgs/JointState, ``/diagnostics`` as
diagnostic_msgs/DiagnosticArray (schema names as in a bag, so Foxglove's
Diagnostics panel takes them). The ``/live/*`` channels exist only live. Times are
Foxglove's ``{sec, nsec}``; values SI (m, m/s, V, s).
"""

from __future__ import annotations

import json

TIME = {"type": "object", "properties": {"sec": {"type": "integer"},
                                         "nsec": {"type": "integer"}}}
_NUMBERS = {"type": "array", "items": {"type": "number"}}
HEADER = {"type": "object", "properties": {"stamp": TIME, "frame_id": {"type": "string"}}}


def _object(title: str, properties: dict) -> dict:
    return {"title": title, "type": "object", "properties": properties}


def _numbers(*names: str, kind: str = "number") -> dict:
    return {name: {"type": kind} for name in names}


JOINT_STATE = _object("sensor_msgs/msg/JointState", {
    "header": HEADER, "name": {"type": "array", "items": {"type": "string"}},
    "position": _NUMBERS, "velocity": _NUMBERS, "effort": _NUMBERS})
DIAGNOSTIC_ARRAY = _object("diagnostic_msgs/msg/DiagnosticArray", {
    "header": HEADER,
    "status": {"type": "array", "items": _object("diagnostic_msgs/msg/DiagnosticStatus", {
        "level": {"type": "integer"}, "name": {"type": "string"},
        "message": {"type": "string"}, "hardware_id": {"type": "string"},
        "values": {"type": "array", "items": _object("diagnostic_msgs/msg/KeyValue", {
            "key": {"type": "string"}, "value": {"type": "string"}})}})}})
ERROR = _object("pea_stage.live.Error", {
    "timestamp": TIME, "k": {"type": "integer"}, "fault": {"type": "integer"},
    **_numbers("t_s", "position_m", "reference_m", "error_m", "voltage_v", "sliding")})
TIMING_FIELDS = ("target_rate_hz", "achieved_rate_hz", "lateness_us_p50", "lateness_us_p99",
                 "lateness_us_max", "latency_us_p99", "law_us_p99", "samples_total",
                 "late_samples_total", "lost_total")
TIMING = _object("pea_stage.live.LoopTiming", {"timestamp": TIME, "name": {"type": "string"},
                                               **_numbers(*TIMING_FIELDS)})
SAFETY = _object("pea_stage.live.Safety", {
    "timestamp": TIME, "level": {"type": "integer"}, "state": {"type": "string"},
    "name": {"type": "string"}, "message": {"type": "string"},
    **_numbers("u_min_v", "u_max_v")})
LEARNING_NUMBERS = ("passes", "last_rmse_um", "best_rmse_um", "first_rmse_um",
                    "last_rmse_pct", "best_rmse_pct", "range_samples", "slew_samples", "resumed")
LEARNING = _object("pea_stage.live.Learning", {
    "timestamp": TIME, "name": {"type": "string"}, "state": {"type": "string"},
    "detail": {"type": "string"}, "frozen": {"type": "boolean"},
    "freeze_reason": {"type": "string"}, **_numbers(*LEARNING_NUMBERS)})
PARAMETERS = _object("pea_stage.live.Parameters", {
    "timestamp": TIME, "node": {"type": "string"}, "parameters": {"type": "object"}})

# topic → (schema, what it carries); docs/ros_interface.md, "Live view", lists them
CHANNELS = {
    "/measured_state": (JOINT_STATE, "position = [y] m, effort = [u] V, ≈ 1 kHz"),
    "/controller_state": (JOINT_STATE, "position = [xd] m, velocity = [xd'] m/s, "
                                       "effort = [s], ≈ 1 kHz"),
    "/live/error": (ERROR, "k, t_s, y, xd, e = y − xd (m), u (V), s, fault, ≈ 1 kHz"),
    "/diagnostics": (DIAGNOSTIC_ARRAY, "the stage's /diagnostics, as published"),
    "/live/timing": (TIMING, "the loop's rate and lateness, from /diagnostics"),
    "/live/safety": (SAFETY, "level 0 ok / 1 warn / 2 error (safe voltage) and the "
                             "voltage limits, from /diagnostics"),
    "/live/parameters": (PARAMETERS, "the stage's parameters (read-only), on change"),
    "/live/learning": (LEARNING, "the learning's state, passes and pass RMS error, from "
                                 "/diagnostics (a stage node with learning.file)"),
}
LEVELS = {0: "ok", 1: "warn", 2: "error", 3: "stale"}


def schema_bytes(schema: dict) -> bytes:
    return json.dumps(schema).encode()


def stamp(ns: int) -> dict:
    return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}


def joint_state(ns: int, joint: str, position: list, velocity: list, effort: list) -> dict:
    return {"header": {"stamp": stamp(ns), "frame_id": ""}, "name": [joint],
            "position": position, "velocity": velocity, "effort": effort}


def timing_of(status: dict, ns: int) -> dict | None:
    """The loop-timing message of a diagnostics status (fast loop or loop timing)."""
    if not status["name"].endswith(("fast loop", "loop timing")):
        return None
    values = {kv["key"]: kv["value"] for kv in status["values"]}
    return {"timestamp": stamp(ns), "name": status["name"], **_floats(values, TIMING_FIELDS)}


def _floats(values: dict, names) -> dict:
    """name → float(values[name]) for the names present as numbers."""
    out = {}
    for name in names:
        try:
            out[name] = float(values[name])
        except (KeyError, ValueError):
            pass
    return out


def learning_of(status: dict, ns: int) -> dict | None:
    """The learning message of a diagnostics status (the stage node's "…: learning")."""
    if not status["name"].endswith(": learning"):
        return None
    values = {kv["key"].removeprefix("learning."): kv["value"] for kv in status["values"]}
    return {"timestamp": stamp(ns), "name": status["name"], "state": values.get("state", ""),
            "detail": values.get("detail", ""), "frozen": values.get("frozen") == "True",
            "freeze_reason": values.get("freeze_reason", ""),
            **_floats(values, LEARNING_NUMBERS)}


def safety_of(statuses: list[dict], ns: int, limits: tuple[float, float] | None) -> dict | None:
    """The worst state of the statuses that tell the safety state (safety, fast loop,
    measurement), or None when the array holds none of them."""
    relevant = [s for s in statuses if s["name"].endswith(("safety", "fast loop", "measurement"))]
    if not relevant:
        return None
    worst = max(relevant, key=lambda s: s["level"])
    out = {"timestamp": stamp(ns), "level": int(worst["level"]),
           "state": LEVELS.get(int(worst["level"]), "unknown"), "name": worst["name"],
           "message": worst["message"]}
    if limits is not None:
        out["u_min_v"], out["u_max_v"] = limits
    return out
