"""Parameter refusal: live through the standard parameter services, and at start-up."""

import subprocess
import sys

import pytest

from nodes_support import ROOT, Listener, node_env, start_node, stop, wait_for_line

NS = "/param_stage"


def start_up(*args, timeout=30, node="controller"):
    """Run ``node`` (the controller: in real time) with ``args``; return (exit code or
    None if still up, output)."""
    timing = ("-p", "timing:=realtime") if node == "controller" else ()
    process = subprocess.Popen(
        [sys.executable, "-m", f"pea_stage.nodes.{node}", "--ros-args",
         "-r", f"__ns:={NS}_start", *timing, *args],
        cwd=ROOT, env=node_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        code = process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        code = None
    stop(process)
    return code, process.stdout.read()


@pytest.mark.parametrize("args, name", [
    (("-p", "ntsmc.alpha2:=2.0"), "ntsmc.alpha2"),
    (("-p", "u_max:=nan"), "u_max"),
    (("-p", "law:=lqr"), "law"),
    (("-p", "ntsmc.c3:=1.0"), "ntsmc.c3"),  # a typo: not a parameter of the controller
])
def test_a_bad_value_at_start_up_stops_the_node_naming_the_parameter(args, name):
    code, output = start_up(*args)
    assert code == 2, output
    assert f"parameter {name} = " in output


@pytest.mark.parametrize("node, args, allowed", [
    # the trajectory paces on the plant's /clock in lockstep
    ("trajectory", ("-p", "timing:=lockstep", "-p", "use_sim_time:=false"),
     "true when timing = lockstep"),
    ("trajectory", ("-p", "timing:=realtime", "-p", "use_sim_time:=true"),
     "false when timing = realtime"),
    ("controller", ("-p", "use_sim_time:=true"), "false when timing = realtime"),
    ("plant", ("-p", "timing:=realtime", "-p", "use_sim_time:=true"),
     "false when timing = realtime"),
])
def test_an_explicit_use_sim_time_that_contradicts_the_timing_is_refused(node, args, allowed):
    code, output = start_up(*args, node=node)
    assert code == 2, output
    assert "refusing to start: parameter use_sim_time = " in output
    assert f"allowed {allowed}" in output


@pytest.mark.parametrize("node, args", [
    ("controller", ("-p", "timing:=lockstep")),  # lockstep needs no ROS clock
    ("controller", ("-p", "timing:=lockstep", "-p", "use_sim_time:=true")),
    ("plant", ()),
    ("trajectory", ()),  # switches use_sim_time on by itself
])
def test_lockstep_nodes_start_whatever_use_sim_time_they_were_not_told(node, args, tmp_path):
    log = tmp_path / f"{node}.log"
    process = start_node(node, "-r", f"__ns:={NS}_lockstep", *args, log=log)
    try:
        # "started" is logged once the constructor accepted the configuration
        assert wait_for_line(log, "started", timeout=60), log.read_text()
        assert process.poll() is None, log.read_text()
    finally:
        assert stop(process) == 0, log.read_text()


def test_an_integer_for_a_double_is_accepted_at_start_up(tmp_path):
    params = tmp_path / "int.yaml"
    params.write_text(f"{NS}_start/controller:\n  ros__parameters:\n    rate_hz: 500\n"
                      "    u_max: 19\n    ntsmc:\n      c1: 6\n")
    code, output = start_up("--params-file", str(params), timeout=4)
    assert code is None, output  # still running: accepted


def test_live_changes_are_validated_and_a_refused_one_keeps_the_last_good_config(tmp_path):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    log = tmp_path / "controller.log"
    node = start_node("controller", "-r", f"__ns:={NS}", "-p", "timing:=realtime",
                      "-p", "rate_hz:=100.0", log=log)
    listener = Listener("param_client")
    try:
        assert wait_for_line(log, "started"), log.read_text()
        # each request here may be applied twice (Listener.call sends it again)

        def double(name, value):
            return Parameter(name=name, value=ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE, double_value=value))

        def integer(name, value):
            return Parameter(name=name, value=ParameterValue(
                type=ParameterType.PARAMETER_INTEGER, integer_value=value))

        def get(name):
            value = listener.call(GetParameters, f"{NS}/controller/get_parameters",
                                  GetParameters.Request(names=[name])).values[0]
            return value.double_value if value.type == ParameterType.PARAMETER_DOUBLE \
                else value.integer_value

        cases = [
            (double("ntsmc.alpha2", 2.0), False, "alpha2"),  # breaks the design rule
            (double("u_min", 25.0), False, "u_max"),          # u_min >= u_max
            (double("rate_hz", 500.0), False, "read-only"),   # fixed after start-up
            (double("ntsmc.c1", float("nan")), False, "ntsmc.c1"),
            (double("ntsmc.c1", 8.0), True, ""),
            (integer("u_max", 19), True, ""),                 # an integer for a double
        ]
        for parameter, ok, reason in cases:
            result = listener.call(SetParameters, f"{NS}/controller/set_parameters",
                                   SetParameters.Request(parameters=[parameter])).results[0]
            assert result.successful is ok, (parameter.name, result.reason)
            assert reason in result.reason
        assert get("ntsmc.alpha2") == pytest.approx(1.4)  # the last good value
        assert get("u_min") == pytest.approx(-5.0)
        assert get("rate_hz") == pytest.approx(100.0)
        assert get("ntsmc.c1") == pytest.approx(8.0)
        assert get("u_max") == 19
        assert node.poll() is None  # still running with its last good configuration
        assert "parameter change refused" in log.read_text()
    finally:
        listener.close()
        assert stop(node) == 0


def test_the_orchestration_script_fails_when_a_node_fails(tmp_path):
    from nodes_support import run_experiment

    result = run_experiment(tmp_path, "thesis", "controller:ntsmc.alpha2:=2.0",
                            "trajectory:step.duration:=0.1", timeout=60)
    assert result.returncode == 1
    assert "controller" in result.stderr
    assert "ntsmc.alpha2" in (tmp_path / "controller.log").read_text()
