"""Real-time start sequencing: the trajectory fixes the experiment's start only once the
controller has subscribed AND the plant's first measured_state has arrived, so a plant
that comes up late does not miss the start of a step.

The controller and the trajectory (config/realtime_1khz.yaml, a 10 µm step at
t = STEP_AT_S) start first; once the trajectory logs that it waits for the plant, the
test holds the plant back for PLANT_LATE_S more (the provoked late start), then starts
it. Asserted from what the plant and the trajectory published (reference chunks,
measurements), with their stamps: the experiment's t = 0 is at least start_delay after
the plant was launched (before this change it was start_delay after the controller
subscribed, seconds before the plant existed); the controller's samples (its sample
log: the measurements it controlled with) before the step show the stage at rest at
0 µm, and it makes the whole step. (The step is not at
t = 0: before the first reference point the controller holds that point's position,
so a step at t = 0 would begin when the first chunk arrives, start_delay before t = 0.)
With wait_for_measurement false the start is fixed without any plant (the escape
hatch). No wall-clock speed is asserted.
"""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from nodes_support import (Listener, load_samples, namespaced_params, start_node, stop,
                           wait_for_line)

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

NS = "late_plant"
# the lead between the connection and t = 0 must cover DDS discovery between the late
# plant and the controller: the trajectory sees the plant's first measurement, the
# controller may find the plant's participant up to one announcement period (≈ 3 s)
# later (a soak run saw the first controlled sample 3.4 s after the trajectory's start
# was fixed with a 1 s lead)
START_DELAY_S = 4.0
PLANT_LATE_S = 3.0
STEP_AT_S = 0.5
DURATION_S = 5.0  # the step settles (±2 %) 3.91 s after STEP_AT_S with ntsmc_1khz
STEP_UM = 10.0
WAIT_S = 120.0


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_a_plant_that_starts_late_still_gets_the_whole_step(tmp_path):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header
    from trajectory_msgs.msg import JointTrajectory

    from pea_stage.nodes.common import DONE_QOS, LATCHED_QOS, SAMPLE_QOS

    common = ("--params-file", str(namespaced_params(tmp_path / "params.yaml", NS)),
              "-r", f"__ns:=/{NS}")
    logs = {name: tmp_path / f"{name}.log" for name in ("controller", "trajectory", "plant")}
    listener = Listener("start_sequencing_test")
    references = listener.collect(JointTrajectory, f"/{NS}/reference", LATCHED_QOS)
    states = listener.collect(JointState, f"/{NS}/measured_state", SAMPLE_QOS)
    done = listener.collect(Header, f"/{NS}/experiment_done", DONE_QOS)
    nodes = {
        # its sample log: every sample it computed, with the measurement it used (the
        # test's own subscriber may match the plant seconds late: DDS discovery)
        "controller": start_node("controller", *common, "-p",
                                 f"sample_log:={tmp_path / 'samples.csv'}",
                                 log=logs["controller"]),
        "trajectory": start_node("trajectory", *common, "-p", f"start_delay:={START_DELAY_S}",
                                 "-p", f"step.amplitude_um:={STEP_UM}",
                                 "-p", f"step.t_step:={STEP_AT_S}",
                                 "-p", f"step.duration:={DURATION_S}", log=logs["trajectory"]),
    }
    codes = {}
    try:
        assert wait_for_line(logs["trajectory"], "waiting for the plant's measured_state on "
                             f"/{NS}/measured_state", timeout=WAIT_S), \
            logs["trajectory"].read_text()
        time.sleep(PLANT_LATE_S)  # the provoked late start of the plant
        assert "starts at t =" not in logs["trajectory"].read_text()  # still waiting
        assert not references  # and nothing published yet
        launched_ns = time.time_ns()
        nodes["plant"] = start_node("plant", *common, log=logs["plant"])
        assert listener.wait(lambda: len(done) > 0, timeout=WAIT_S + DURATION_S), \
            {name: log.read_text()[-2000:] for name, log in logs.items()}
    finally:
        for name, process in nodes.items():
            codes[name] = stop(process)
        listener.close()
    assert codes == {"controller": 0, "trajectory": 0, "plant": 0}, \
        {name: log.read_text()[-2000:] for name, log in logs.items()}

    text = logs["trajectory"].read_text()
    sec, fraction = re.search(r"starts at t = ([0-9]+)\.([0-9]{9}) s", text).groups()
    start_ns = min(stamp_ns(r.header.stamp) for r in references)  # the step's t = 0
    assert start_ns == int(sec) * 1_000_000_000 + int(fraction)  # what the node said
    assert start_ns >= launched_ns + START_DELAY_S * 1e9, \
        f"the step started {(launched_ns - start_ns) / 1e9:.3f} s before the plant was launched"
    assert stamp_ns(done[0].stamp) == start_ns + round(DURATION_S * 1e9)

    samples = load_samples(tmp_path / "samples.csv")
    closed = samples["fault"] == 0  # computed from a fresh measurement, with a reference
    stamps, x = samples["stamp_ns"][closed], samples["x"][closed]
    assert stamps.size and stamps.min() >= launched_ns  # (all from the late plant)
    step_ns = start_ns + round(STEP_AT_S * 1e9)
    before = stamps < step_ns
    assert before.any(), ("the loop was not closed before the step: the plant missed its "
                          f"start (first controlled sample {(stamps.min() - start_ns) / 1e9:.3f}"
                          " s after t = 0)")
    assert np.all(np.abs(x[before]) < 0.05), np.abs(x[before]).max()  # at rest at 0 µm
    # the whole step: from rest to the 10 µm level (±2 % from 3.91 s after it on)
    end = (stamps > start_ns + (DURATION_S - 0.08) * 1e9) & \
        (stamps <= start_ns + DURATION_S * 1e9)
    assert end.any()
    assert np.all(np.abs(x[end] - STEP_UM) < 0.02 * STEP_UM), x[end]
    with listener.lock:
        assert states  # the plant published to the namespace's measured_state
    print(f"\nplant launched {PLANT_LATE_S:g} s late: t = 0 "
          f"{(start_ns - launched_ns) / 1e9:.3f} s after its launch ({before.sum()} "
          f"measurements at rest before it), x at the end {x[end][-1]:.3f} µm")


def test_without_wait_for_measurement_the_start_needs_the_controller_only(tmp_path):
    common = ("--params-file", str(namespaced_params(tmp_path / "params.yaml", NS)),
              "-r", f"__ns:=/{NS}_hatch")
    logs = {name: tmp_path / f"{name}.log" for name in ("controller", "trajectory")}
    nodes = {"controller": start_node("controller", *common, log=logs["controller"]),
             "trajectory": start_node("trajectory", *common, "-p", "wait_for_measurement:=false",
                                      log=logs["trajectory"])}
    try:
        assert wait_for_line(logs["trajectory"], "starts at t =", timeout=WAIT_S), \
            logs["trajectory"].read_text()
        assert "waiting for the plant" not in logs["trajectory"].read_text()
    finally:
        codes = {name: stop(process) for name, process in nodes.items()}
    assert codes == {"controller": 0, "trajectory": 0}
