"""The controller killed with SIGKILL mid-run: the plant ramps to the safe voltage
within the watchdog time and the ramp's, counted in the plant's periods, and the bag
shows it.

Plant (backend sim, nominal stage, timing realtime at 1 kHz, safety.watchdog_periods
20, a slew limit that makes the ramp last about 15 periods), the real controller node
(law ntsmc_1khz, config/realtime_1khz.yaml), the trajectory (a 20 µm step that holds
the stage at ≈ 3.7 V, far from the 0 V safe voltage) and the recorder, all real time,
recording to an MCAP bag. Once the stage has settled on the step (a condition on the
live measurements, not a sleep), the controller is killed with SIGKILL; once the plant
reports state safe in /diagnostics and its measurements show the safe voltage, and the
bag holds the last of those, the recorder is stopped with SIGINT and the bag is read
with the package's reader.

Asserted from the BAG (the plant's measured_state carries the voltage it applied in
effort; stamps, not wall clocks; the upper bound also from the test's SIGKILL time):
t_kill is the stamp of the last recorded command; the applied voltage stays at that
command's value until t_kill + the watchdog time (the watchdog counts periods of the
plant's loop time, which runs no faster than the wall clock, so the ramp may start later
on a loaded machine, never earlier); from the last measurement at that level it falls
monotonically by at most slew × period per measurement, in at least the periods the slew
limit needs and at most RAMP_ALLOWANCE_TICKS more, to the safe voltage, and stays there;
the safe voltage comes within WATCHDOG + the ramp's periods + ALLOWANCE_PERIODS periods
of the plant's loop after the SIGKILL (below); it never leaves [u_min, u_max]; the bag's
/diagnostics holds the plant's safety status "safe" with the watchdog's reason; while
the loop ran, load_run gives the applied voltage equal to the commanded one.
SLACK_PERIODS: the command stamps and the plant's stamps are both the system clock, but
a last command the recorder got and the plant lost would start the watchdog a period
earlier. The other way round, a recorder lagging on
a loaded machine can lose the controller's last commands (they die unacknowledged with
it): t_kill is then earlier than the real one, which only lengthens the hold.

The upper bound is in periods of the plant's loop, as its watchdog counts them (each
tick adds the wall time since the one before, a stall STALL_PERIODS at most: a plant
stalled for a second is not late), computed from the bag's measurement stamps, from the
test's SIGKILL (read after the signal is sent: never before the real one; the same
system clock as the stamps): the loop time to the tick before the watchdog's (which had
not fired: less than the watchdog's periods after the last command arrived, at most the
command's latency after the kill), plus the ticks from there to the first at the safe
voltage (one slew step each, or less after a short tick). Before stopping the recorder
the test waits until the bag holds the last measurement it saw (a recorder behind the
stream on a loaded machine would otherwise end the bag before the kill).
"""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest

from nodes_support import Listener, namespaced_params, start_node, stop, wait_for_line
from pea_stage.nodes.plant_drivers import STALL_PERIODS
from pea_stage.recording.errors import BagError
from pea_stage.recording.reader import open_bag
from pea_stage.recording.runs import commands, load_run, measured_states

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

NS = "wd_bag"
RATE_HZ = 1000.0
PERIOD = 1.0 / RATE_HZ
WATCHDOG = 20  # periods
SLEW = 250.0  # V/s: 0.25 V a period, ≈ 15 periods from ≈ 3.7 V to 0 V
SAFE = 0.0
U_MIN, U_MAX = -5.0, 20.0
STEP_UM = 20.0
TOLERANCE_V = 0.02  # the commands of a settled loop change by far less
SLACK_PERIODS = 2
# From the SIGKILL to the safe voltage, in periods of the plant's loop (module text): at
# most WATCHDOG + the ramp's periods + ALLOWANCE_PERIODS. Measured here, in 26 runs (the
# nodes at nice 0 and −10, quiet and beside a CPU hog, the machine's load average 4–10
# from its other users): at most 5.9 periods over WATCHDOG + the ramp's periods (the
# watchdog's own tick, a last command arriving after the kill, short ticks of the ramp;
# the hold alone at most 23.2 periods to the tick before the watchdog's), so 2.5× that;
# the ramp alone took at most 4 ticks more than its periods (19 for 15), so 2.5× that.
ALLOWANCE_PERIODS = 15
RAMP_ALLOWANCE_TICKS = 10
BAG_WAIT_S = 30.0
WAIT_S = 120.0
# The real-time nodes ahead of the machine's other work, as a real loop is run (README):
# the test is of the watchdog, not of a 1 kHz loop starved by whatever else runs.
# Without root the raise is refused and they run at nice 0 (the bounds above hold there too).
NICE = -10


def level_of(status) -> int:
    level = status.level
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def safety_states(arrays, name):
    """(state, message) of every safety status of plant ``name`` in these arrays."""
    return [({kv.key: kv.value for kv in s.values}.get("state"), s.message, level_of(s))
            for a in arrays for s in a.status if s.name == name]


def wait_bag_has(bag, stamp_ns: int, timeout: float) -> bool:
    """Until the bag the recorder is writing (read as it is, flushed every flush_period)
    holds a measurement stamped ``stamp_ns`` or later."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if measured_states(open_bag(bag), namespace=f"/{NS}").stamp_ns.max() >= stamp_ns:
                return True
        except (BagError, KeyError, ValueError):  # not written yet, or mid-flush
            pass
        time.sleep(0.2)
    return False


def test_a_killed_controller_leaves_a_bag_that_shows_the_ramp_to_the_safe_voltage(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    params = namespaced_params(tmp_path / "params.yaml", NS)
    common = ("--params-file", str(params), "-r", f"__ns:=/{NS}")
    bag = tmp_path / "bag"
    logs = {name: tmp_path / f"{name}.log"
            for name in ("recorder", "plant", "controller", "trajectory")}
    listener = Listener("watchdog_bag_test")
    states = listener.collect(JointState, f"/{NS}/measured_state")
    diagnostics = listener.collect(DiagnosticArray, "/diagnostics")
    safety_name = f"/{NS}/plant: safety"
    nodes = {"recorder": start_node("recorder", "-r", f"__ns:=/{NS}", "-p", f"output:={bag}",
                                    "-p", "stop_on_done:=false", log=logs["recorder"],
                                    nice=NICE)}
    codes = {}
    try:
        assert wait_for_line(logs["recorder"], "recording to", timeout=WAIT_S)
        nodes["plant"] = start_node(
            "plant", *common, "-p", f"safety.watchdog_periods:={WATCHDOG}",
            "-p", f"safety.slew_rate:={SLEW}", "-p", f"safe_voltage:={SAFE}",
            "-p", "diagnostics_period:=0.1", log=logs["plant"], nice=NICE)
        nodes["controller"] = start_node("controller", *common, log=logs["controller"],
                                         nice=NICE)
        nodes["trajectory"] = start_node(
            "trajectory", *common, "-p", f"step.amplitude_um:={STEP_UM}",
            "-p", "step.duration:=120.0", log=logs["trajectory"], nice=NICE)

        def settled():  # the last 200 measurements on the step, at a steady voltage
            last = states[-200:]
            return len(last) == 200 and all(
                abs(m.position[0] * 1e6 - STEP_UM) < 0.5 and len(m.effort) == 1
                and abs(m.effort[0] - last[-1].effort[0]) < TOLERANCE_V for m in last)
        assert listener.wait(settled, timeout=WAIT_S), \
            {name: log.read_text()[-2000:] for name, log in logs.items() if log.exists()}
        assert nodes["controller"].poll() is None
        killed = time.time_ns()
        nodes["controller"].send_signal(signal.SIGKILL)
        killed_after = time.time_ns()  # the kill was no later (module text)
        codes["controller"] = nodes["controller"].wait(10)

        def safe_and_held():  # state safe, and 100 measurements at the safe voltage
            with_state = safety_states(diagnostics, safety_name)
            last = [m for m in states[-100:]
                    if m.header.stamp.sec * 10**9 + m.header.stamp.nanosec > killed]
            return with_state and with_state[-1][0] == "safe" and len(last) == 100 and \
                all(m.effort[0] == SAFE for m in last)
        assert listener.wait(safe_and_held, timeout=WAIT_S), \
            (safety_states(diagnostics, safety_name)[-3:], logs["plant"].read_text()[-2000:])
        with listener.lock:
            last_seen = max(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                            for m in states[-100:])
        assert wait_bag_has(bag, last_seen, BAG_WAIT_S), \
            f"the bag holds no measurement stamped {last_seen} after {BAG_WAIT_S:g} s"
        codes["recorder"] = stop(nodes["recorder"], signal.SIGINT, timeout=30)
    finally:
        for name, process in nodes.items():
            if name not in codes:
                codes[name] = stop(process, signal.SIGINT, timeout=30)
        listener.close()
    assert codes == {"recorder": 0, "plant": 0, "controller": -signal.SIGKILL,
                     "trajectory": 0}, {n: log.read_text()[-2000:] for n, log in logs.items()}
    assert "watchdog: no fresh command" in logs["plant"].read_text()

    # -- from the bag alone --------------------------------------------------------
    recorded = open_bag(bag)
    assert recorded.complete
    command_ns, command_u = commands(recorded, namespace=f"/{NS}")
    t_kill, u_last = int(command_ns[-1]), float(command_u[-1])
    assert u_last - SAFE > 3.0, u_last  # the loop held the stage far from the safe voltage
    measured = measured_states(recorded, namespace=f"/{NS}")
    stamp, u = measured.stamp_ns, measured.u_applied
    assert measured.has_applied_voltage and np.all(np.isfinite(u))
    assert np.all((u >= U_MIN) & (u <= U_MAX)), (u.min(), u.max())

    watchdog_ns = WATCHDOG * PERIOD * 1e9
    slack_ns = SLACK_PERIODS * PERIOD * 1e9
    index = np.arange(stamp.size)
    after = stamp > t_kill
    assert after.any()
    # held at the controlled level until the watchdog time (later on a loaded machine,
    # never earlier): any departure is a watchdog period of loop time after a command
    early = after & (stamp <= t_kill + watchdog_ns - slack_ns)
    np.testing.assert_allclose(u[early], u_last, atol=TOLERANCE_V)
    # the final ramp: from the last measurement at the controlled level (the one of
    # the tick the watchdog fired in: it reports the voltage held before that tick's
    # write) down to the safe voltage, where the bag ends
    level = after & (np.abs(u - u_last) <= TOLERANCE_V)
    assert level.any(), "no measurement at the controlled level after the last command"
    start = int(index[level][-1])
    assert stamp[start] >= t_kill + watchdog_ns - slack_ns, (stamp[start] - t_kill) / 1e6
    # (between the two, only if the recorder lost the controller's last commands: it
    # was SIGKILLed with them unacknowledged; never above the controlled level)
    assert np.all(u[after & (index <= start)] <= u_last + TOLERANCE_V)
    ramp = u[start:]
    steps = np.diff(ramp)
    assert np.all(steps <= 0.0), steps[steps > 0]  # monotonic
    assert np.all(-steps <= SLEW * PERIOD * (1 + 1e-9)), steps.min()  # the slew limit
    at_safe = np.flatnonzero(ramp == SAFE)
    assert at_safe.size, ramp[-5:]
    reached = start + int(at_safe[0])
    assert np.all(u[reached:] == SAFE)  # and stays there
    assert stamp.size - reached >= 100  # (the test waited for 100 measurements there)
    ramp_periods = int(np.ceil((u[start] - SAFE) / (SLEW * PERIOD) - 1e-9))
    assert reached - start >= ramp_periods  # ramped (at most a slew step a period), no jump
    # the bound, in periods of the plant's loop from the SIGKILL (module text)
    loop_s = np.concatenate([[0.0], np.cumsum(np.minimum(np.diff(stamp) / 1e9,
                                                         STALL_PERIODS * PERIOD))])
    before = int(np.flatnonzero(stamp <= killed_after)[-1])
    at_kill = loop_s[before] + min((killed_after - stamp[before]) / 1e9, STALL_PERIODS * PERIOD)
    hold_periods = (loop_s[start - 1] - at_kill) / PERIOD
    periods = hold_periods + (reached - (start - 1))
    assert reached - start <= ramp_periods + RAMP_ALLOWANCE_TICKS, (reached - start, ramp_periods)
    assert periods <= WATCHDOG + ramp_periods + ALLOWANCE_PERIODS, \
        (periods, hold_periods, reached - start, ramp_periods)
    print(f"\nlast command {u_last:.4f} V (recorded {(killed - t_kill) / 1e6:.1f} ms before "
          f"the test's SIGKILL); held {(stamp[start] - t_kill) / 1e6:.1f} ms (watchdog "
          f"{watchdog_ns / 1e6:g} ms); safe voltage {(stamp[reached] - t_kill) / 1e6:.1f} ms "
          f"after the last command ({reached - start} measurements of ramp, "
          f"{ramp_periods} periods at the slew limit); from the kill "
          f"{periods:.1f} periods of the plant's loop ({hold_periods:.1f} to the tick before "
          f"the watchdog's): {periods - WATCHDOG - ramp_periods:+.1f} over watchdog + ramp")

    # the bag's diagnostics say why
    topic = next(t for t in recorded.topics if t.endswith("/diagnostics"))
    recorded_states = safety_states(recorded.messages(topic), safety_name)
    assert any(state == "safe" and "watchdog: no fresh command" in message and level == 1
               for state, message, level in recorded_states), recorded_states[-3:]

    # commanded and applied side by side while the loop ran: the same voltage, but for
    # the samples where the plant's watchdog fired (a controller stall longer than the
    # 20 ms watchdog, on a loaded machine) and the output came back at the slew limit
    run = load_run(bag, namespace=f"/{NS}")
    last_second = run.t >= run.t[-1] - 1.0
    same = np.abs(run.u_applied[last_second] - run.u[last_second]) <= TOLERANCE_V
    assert same.mean() >= 0.5, same.mean()
    print(f"commanded = applied (±{TOLERANCE_V} V) in {same.mean():.1%} of the last second's "
          "samples")
