"""Bad inputs for the fault campaign (scripts/fault_campaign.py), on a running
:class:`fault_ros.Rig`: floods of malformed messages on the loop's input topics, and
parameter fuzzing through the nodes' parameter services (rcl_interfaces SetParameters,
what ``ros2 param set`` calls) with hypothesis strategies."""

from __future__ import annotations

import math
import time

import fault_ros
from fault_ros import FLOOD_TAG, NS, Rig

FLOOD_S = 0.5
FLOOD_RATE = 10_000.0  # messages/s asked for
PAYLOADS = ("empty", "nan", "+inf", "-inf", "1e300", "wrong_name", "past_stamp",
            "future_stamp", "valid_10k_per_s")
TOPICS = ("command", "measured_state", "reference")


def _value(payload: str) -> float:
    return {"nan": math.nan, "+inf": math.inf, "-inf": -math.inf, "1e300": 1e300}.get(
        payload, 2e-5)


def flood_message(topic: str, payload: str, now_ns: int):
    """One message of ``payload`` for ``topic`` (JointState or JointTrajectory)."""
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    stamp_ns = {"past_stamp": 10**9, "future_stamp": now_ns + 3600 * 10**9}.get(payload, now_ns)
    stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    name = ["bogus_joint"] if payload == "wrong_name" else ["stage_x"]
    value = _value(payload)
    if topic == "reference":
        msg = JointTrajectory(joint_names=[] if payload == "empty" else name)
        msg.header.stamp, msg.header.frame_id = stamp, FLOOD_TAG
        if payload != "empty":
            msg.points = [JointTrajectoryPoint(positions=[value], velocities=[0.0],
                                               accelerations=[0.0])]
        return msg
    msg = JointState(name=[] if payload == "empty" else name)
    msg.header.stamp, msg.header.frame_id = stamp, FLOOD_TAG
    if payload != "empty":
        if topic == "command":  # a valid command would be a voltage: 10 V
            msg.effort = [value if payload in ("nan", "+inf", "-inf", "1e300") else 10.0]
        else:
            msg.position, msg.velocity, msg.effort = [value], [0.0], [value]
    return msg


def flood(rig: Rig, topic: str, payload: str) -> dict:
    """FLOOD_S s of ``payload`` on ``topic`` at up to FLOOD_RATE messages/s, then the
    publisher goes; a second publisher on command latches the plant's e-stop, so the
    case then calls the plant's ~/reset (said in the result)."""
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from pea_stage.nodes.common import LATCHED_QOS, SAMPLE_QOS

    node = rig.flood_node()  # not spun: its publishers can go while the listener spins
    kind = JointTrajectory if topic == "reference" else JointState
    publisher = node.create_publisher(kind, f"/{NS}/{topic}",
                                      LATCHED_QOS if topic == "reference" else SAMPLE_QOS)
    time.sleep(0.3)  # matched
    t_fault = time.time_ns()
    sent, start = 0, time.monotonic()
    while (elapsed := time.monotonic() - start) < FLOOD_S:
        for _ in range(50):
            publisher.publish(flood_message(topic, payload, time.time_ns()))
        sent += 50
        ahead = sent / FLOOD_RATE - (time.monotonic() - start)
        if ahead > 0:
            time.sleep(ahead)
    rate = sent / max(elapsed, 1e-9)
    node.destroy_publisher(publisher)
    t_end = time.time_ns()
    how = "yes"
    if topic == "command":
        time.sleep(0.3)  # the plant's ownership poll sees one publisher again
        answer = rig.reset_plant()
        how = f"yes, after ~/reset ({answer[:60]})"
    ok = rig.wait_settled(time.time_ns())
    result = rig.measure(f"flood {topic} {payload}", t_fault, time.time_ns(),
                         how if ok else "no: not settled 20 s after",
                         notes=f"{sent} messages in {(t_end - t_fault) / 1e9:.2f} s "
                               f"({rate:.0f}/s)")
    return result


# -- parameters ----------------------------------------------------------------------
def _parameter_value(value):
    from rcl_interfaces.msg import ParameterType, ParameterValue

    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                              integer_value=max(-2**63, min(2**63 - 1, value)))
    if isinstance(value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    if isinstance(value, str):
        return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                          double_array_value=[float(v) for v in value])


def _call(client, request, timeout: float = 10.0):
    future = client.call_async(request)
    deadline = time.monotonic() + timeout
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.005)
    if not future.done():
        client.remove_pending_request(future)
        return None
    return future.result()


class ParameterClient:
    def __init__(self, rig: Rig, node: str) -> None:
        from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters

        n = rig.listener.node
        self.set_client = n.create_client(SetParameters, f"/{NS}/{node}/set_parameters")
        self.get_client = n.create_client(GetParameters, f"/{NS}/{node}/get_parameters")
        lister = n.create_client(ListParameters, f"/{NS}/{node}/list_parameters")
        for client in (self.set_client, self.get_client, lister):
            client.wait_for_service(timeout_sec=20)
        # a response can be lost when the call goes out before the service has matched
        # the client's reader (rclpy logs "failed to send response"): ask again
        listed = None
        for _ in range(3):
            listed = _call(lister, ListParameters.Request(), timeout=3.0)
            if listed is not None and listed.result.names:
                break
        self.names = sorted(listed.result.names) if listed else []

    def get(self, name: str):
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        answer = _call(self.get_client, GetParameters.Request(names=[name]))
        return parameter_value_to_python(answer.values[0]) if answer else None

    def set(self, name: str, value):
        from rcl_interfaces.msg import Parameter
        from rcl_interfaces.srv import SetParameters

        answer = _call(self.set_client, SetParameters.Request(
            parameters=[Parameter(name=name, value=_parameter_value(value))]))
        return answer.results[0] if answer else None


def _strategies(names: list[str]):
    from hypothesis import strategies as st

    wrong = st.one_of(st.text(max_size=6), st.booleans(), st.integers(),
                      st.lists(st.floats(), max_size=3))
    extreme = st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, -1.0, 0.0, 1e-300])
    law = st.sampled_from(["pid", "pid_ff", "no_such_law", "", "NTSMC_1KHZ", "ntsmc"])
    return st.sampled_from(names), st.one_of(wrong, extreme, st.floats()), law


def fuzz_parameters(rig: Rig, node: str, examples: int = 40) -> dict:
    """``examples`` SetParameters calls drawn by hypothesis (wrong types, out of range
    and non-finite values on the node's own parameter names, and law changes mid-run
    on the controller); a rejected change must give a reason and leave the value;
    an accepted one is put back. Then the loop must still be settled."""
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis import strategies as st

    client = ParameterClient(rig, node)
    names = [n for n in client.names if not n.startswith(("qos_overrides", "use_sim_time"))]
    if not names:
        raise RuntimeError(f"no parameters listed by /{NS}/{node}")
    name_st, value_st, law_st = _strategies(names)
    tally = {"calls": 0, "accepted": 0, "rejected": 0, "no_reason": 0, "changed_anyway": 0,
             "no_answer": 0, "law_changes": 0}
    reasons: list[str] = []
    t_fault = time.time_ns()

    @settings(max_examples=examples, deadline=None, database=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))
    @given(st.data())
    def one_call(data) -> None:
        if node == "controller" and data.draw(st.booleans()) and "law" in names:
            name, value = "law", data.draw(law_st)
            tally["law_changes"] += 1
        else:
            name, value = data.draw(name_st), data.draw(value_st)
        before = client.get(name)
        result = client.set(name, value)
        tally["calls"] += 1
        if result is None:
            tally["no_answer"] += 1
        elif result.successful:
            tally["accepted"] += 1
            if before is not None:
                client.set(name, before)  # the campaign's configuration back
        else:
            tally["rejected"] += 1
            tally["no_reason"] += not result.reason
            reasons.append(result.reason)
            after = client.get(name)
            same = after == before or (isinstance(after, float) and isinstance(before, float)
                                       and math.isnan(after) and math.isnan(before))
            tally["changed_anyway"] += not same

    one_call()
    ok = rig.wait_settled(time.time_ns())
    good = tally["no_reason"] == 0 and tally["changed_anyway"] == 0 and tally["no_answer"] == 0
    result = rig.measure(f"param fuzz {node}", t_fault, time.time_ns(),
                         "yes" if ok else "no: not settled 20 s after",
                         notes=", ".join(f"{k} {v}" for k, v in tally.items())
                         + ("" if good else " (FOUND: see reasons)"))
    result["tally"] = tally
    result["reasons_sample"] = sorted(set(reasons))[:8]
    return result


__all__ = ["PAYLOADS", "TOPICS", "flood", "fuzz_parameters", "fault_ros"]
