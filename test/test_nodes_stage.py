"""The stage node (the fast loop in one process) through the ROS graph, with the
recorder: every sample in the bag, a live gain change in effect whole from the
sample the node states (the bag equals the offline twin with the change scheduled
there), a refused change that keeps the running gains, a clean exit on SIGTERM.
No wall-clock speed is asserted (scripts/bench_fastloop.py measures it)."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from nodes_support import ROOT, Listener, script_module, start_node, stop, wait_for_line
from pea_stage.backends.fastloop import F_U, FastLoop
from pea_stage.backends.safety_config import SafetyConfig
from pea_stage.core.model import StageModel
from pea_stage.core.laws import build_law
from pea_stage.nodes.trajectory import build_reference
from pea_stage.params import defaults
from pea_stage.recording.reader import open_bag
from pea_stage.recording.runs import load_run
from pea_stage.recording.samples import fast_samples
from pea_stage.stages import load_stage

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

DURATION = 3.0


def bench():
    return script_module("bench_fastloop")


def params_file(path, duration, **changes):
    params = bench().stage_parameters(duration, 10_000.0, 0) | changes
    path.write_text(yaml.safe_dump({"stage": {"ros__parameters": params}}))
    return params


def _set(listener, name, value, *, idempotent):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    request = SetParameters.Request(parameters=[Parameter(
        name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                        double_value=value))])
    return listener.call(SetParameters, "/stage/set_parameters", request,
                         idempotent=idempotent, timeout=60).results[0]


def offline_twin(params, change_at, changes):
    """The same run offline, the change scheduled at ``change_at``: its voltages."""
    config = defaults("stage") | params
    period = 1.0 / config["rate_hz"]
    loop = FastLoop(build_law(config), load_stage("realistic").build(StageModel(), period=period),
                    build_reference(config), paced=False,
                    limits=SafetyConfig(period, config["u_min"], config["u_max"],
                                        slew_rate=config["slew_rate"]),
                    x0=config["initial_position_um"], v0=config["initial_velocity_um_s"])
    loop.set_law(build_law(config | changes), at_sample=change_at)
    return loop.run().drain()[:, F_U]


def test_a_recorded_run_with_a_live_gain_change(tmp_path):
    # the run starts once the recorder and this test's listener are matched on
    # samples, and the test's parameter client has found the service by then
    params = params_file(tmp_path / "params.yaml", DURATION, start_subscribers=2)
    recorder = start_node("recorder", "-p", f"output:={tmp_path / 'bag'}", "-p",
                          "topics:=[samples,/diagnostics,experiment_done]",
                          log=tmp_path / "recorder.log")
    listener = Listener()
    try:
        assert wait_for_line(tmp_path / "recorder.log", "recording to", 60)
        node = start_node("stage", "--params-file", str(tmp_path / "params.yaml"),
                          log=tmp_path / "stage.log")
        from std_msgs.msg import Float64MultiArray
        listener.collect(Float64MultiArray, "/samples")
        assert wait_for_line(tmp_path / "stage.log", "connected:", 120), \
            (tmp_path / "stage.log").read_text()
        time.sleep(0.2)
        # the refused set changes nothing and may go twice; once it has its response,
        # the client is matched and the change (a second one would move the sample it
        # takes effect from) goes once
        refused = _set(listener, "robust.exponent_n", 1.5, idempotent=True)
        assert not refused.successful and "robust.exponent_n" in refused.reason
        changed = _set(listener, "robust.control_bandwidth_hz", 300.0, idempotent=False)
        assert changed.successful, changed.reason
        assert node.wait(120) == 0, (tmp_path / "stage.log").read_text()
        assert recorder.wait(60) == 0
    finally:
        listener.close()
        for process in (locals().get("node"), recorder):
            if process is not None:
                stop(process)
    log = (tmp_path / "stage.log").read_text()
    found = re.search(r"gains changed: in effect from sample (\d+)", log)
    assert found, log
    at = int(found.group(1))
    records = fast_samples(open_bag(tmp_path / "bag"))
    count = int(round(DURATION * 1e4)) + 1
    np.testing.assert_array_equal(records["k"], np.arange(count))  # every sample, once
    u = records["u_v"]
    assert np.max(np.abs(np.diff(u))) <= params["slew_rate"] * 1e-4 * (1 + 1e-12)
    assert not np.any(records["fault"])
    twin = offline_twin(params, at, {"robust.control_bandwidth_hz": 300.0})
    np.testing.assert_array_equal(u, twin)
    # the package's run reader and metrics take the fast loop's bag as it is
    run = load_run(tmp_path / "bag")
    assert run.t.size == count and run.completeness.complete, run.completeness.problems
    np.testing.assert_array_equal(run.u, u)
    result = subprocess.run([sys.executable, "-m", "pea_stage.tools.metrics",
                             str(tmp_path / "bag")], cwd=ROOT, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0 and f"tracking run, {count} samples" in result.stdout, \
        result.stderr


def test_the_node_exits_cleanly_on_sigterm_mid_run(tmp_path):
    params_file(tmp_path / "params.yaml", 30.0, start_subscribers=0)
    node = start_node("stage", "--params-file", str(tmp_path / "params.yaml"),
                      log=tmp_path / "stage.log")
    try:
        assert wait_for_line(tmp_path / "stage.log", "connected:", 120)
        time.sleep(0.3)
        node.send_signal(signal.SIGTERM)
        assert node.wait(10) == 0, (tmp_path / "stage.log").read_text()
    finally:
        stop(node, signal.SIGKILL)


def test_a_bad_stage_preset_refuses_to_start_and_names_it(tmp_path):
    params_file(tmp_path / "params.yaml", 0.1, stage="no_such_stage")
    node = start_node("stage", "--params-file", str(tmp_path / "params.yaml"))
    out, _ = node.communicate(timeout=120)
    assert node.returncode == 2, out
    assert "parameter stage = 'no_such_stage'" in out or "no_such_stage" in out
