"""Lockstep simulated time through plant, controller and trajectory = the offline loop.

The nodes run from the orchestration script (scripts/run_experiment.sh) with the
thesis preset (10 kHz, sampled NTSMC); the controller's samples.csv is compared with
pea_stage.core.simulate.simulate_sampled on the same plant, law and reference.
Runs are shortened (1.5 s complex) to keep the suite quick; the 6 s step and one of the
two complex runs are the session's quick reproduction (test_nodes_lockstep_step.py).
"""

import numpy as np
import pytest

from nodes_support import COMPLEX_INITIAL, PERIOD, load_samples, relative, run_experiment
from pea_stage.core.gains import THESIS
from pea_stage.core.metrics import tracking_metrics
from pea_stage.core.ntsmc import SampledNtsmc
from pea_stage.core.pid import Pid
from pea_stage.core.reference import StepReference, published_complex
from pea_stage.core.simulate import simulate_sampled

COMPLEX_DURATION = 1.5  # scripts/reproduce.sh --quick: its complex run


def ros_run(tmp_path_factory, name, preset, *params, experiment=None):
    out = tmp_path_factory.mktemp(name)
    result = run_experiment(out, preset, *params, experiment=experiment)
    assert result.returncode == 0, result.stdout + result.stderr
    return load_samples(out / "samples.csv")


@pytest.fixture(scope="module")
def complex_runs(tmp_path_factory, quick_complex):
    """The quick reproduction's complex run (recorded, its nodes at nice 10), and the same
    run again, not recorded."""
    params = (f"trajectory:complex.duration:={COMPLEX_DURATION}", *COMPLEX_INITIAL)
    return [load_samples(quick_complex / "samples.csv"),
            ros_run(tmp_path_factory, "complex", "thesis", *params, experiment="complex")]


def test_lockstep_complex_metrics_equal_the_offline_simulator(complex_runs):
    run = complex_runs[0]
    offline = simulate_sampled(SampledNtsmc(THESIS, period=PERIOD),
                               published_complex(COMPLEX_DURATION), period=PERIOD,
                               x0=5.0, v0=-2.0)
    assert len(run["x"]) == len(offline.x)
    t = (run["stamp_ns"] - run["stamp_ns"][0]) * 1e-9
    for t_start in (0.0, 1.0):
        ros = tracking_metrics(t, run["x"], run["xd"], t_start=t_start, peak_to_peak=38.0)
        ref = tracking_metrics(offline.t, offline.x, offline.xd, t_start=t_start,
                               peak_to_peak=38.0)
        for field in ("max_error", "rmse", "mae"):
            assert relative(getattr(ros, field), getattr(ref, field)) < 1e-6, (t_start, field)
    assert np.max(np.abs(run["x"] - offline.x)) < 1e-6


def test_two_identical_lockstep_runs_give_identical_samples(complex_runs):
    first, second = complex_runs
    for column in ("stamp_ns", "x", "v", "u", "xd", "xd_dot", "s"):
        assert np.array_equal(first[column], second[column]), column


def test_the_pid_law_runs_in_lockstep_like_offline(tmp_path_factory):
    run = ros_run(tmp_path_factory, "pid", "pid", "trajectory:step.duration:=0.3")
    offline = simulate_sampled(Pid(period=PERIOD), StepReference(10.0, duration=0.3),
                               period=PERIOD)
    assert np.max(np.abs(run["x"] - offline.x)) < 1e-6
    assert run["x"][-1] == pytest.approx(10.0, abs=0.05)


def test_a_plant_at_another_rate_gives_the_safe_output_with_the_reason(tmp_path):
    """The controller takes its sample time from the measurement's stamp: samples that are
    not one control period apart (plant rate_hz 5 kHz, controller 10 kHz) are refused."""
    result = run_experiment(tmp_path, "thesis", "plant:rate_hz:=5000.0",
                            "trajectory:sample_rate_hz:=5000.0",
                            "trajectory:step.duration:=0.02", timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    run = load_samples(tmp_path / "samples.csv")
    assert np.all(np.diff(run["stamp_ns"]) == 200_000)  # the plant's grid
    assert run["fault"][0] == 0 and run["fault"][1:].all()  # every later one: safe output
    assert "samples 0.0002 s apart, the control period is 0.0001 s" in \
        (tmp_path / "controller.log").read_text()
