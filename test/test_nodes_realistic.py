"""The realistic-stage targets through the ROS graph: the realistic stage (position only) in the plant, the
robust NTSMC in the controller, lockstep, recorded; the bag's figures equal the offline
position-only loop (pea_stage.core.closed_loop) on the same stage, law and reference."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from nodes_support import COMPLEX_INITIAL, PERIOD, ROOT, node_env, relative, run_experiment
from pea_stage.core.closed_loop import simulate_position_feedback
from pea_stage.core.metrics import tracking_metrics
from pea_stage.core.reference import published_complex
from pea_stage.recording.runs import load_run
from pea_stage.tools import simulate

DURATION = 0.5  # s of the complex signal (5001 samples)


def preset(tmp_path):
    """thesis.yaml's plant and trajectory on `realistic`, the controller of
    config/controller/robust_ntsmc_10khz.yaml (lockstep)."""
    thesis = yaml.safe_load((ROOT / "config" / "thesis.yaml").read_text())
    robust = yaml.safe_load((ROOT / "config" / "controller" / "robust_ntsmc_10khz.yaml")
                            .read_text())["/**/controller"]
    thesis["plant"]["ros__parameters"].update(stage="realistic", u_min=-4.0, u_max=20.0)
    robust["ros__parameters"]["timing"] = "lockstep"
    document = {"plant": thesis["plant"], "trajectory": thesis["trajectory"],
                "controller": robust}
    path = tmp_path / "realistic_robust.yaml"
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("realistic")
    result = run_experiment(out, str(preset(out)), f"trajectory:complex.duration:={DURATION}",
                            *COMPLEX_INITIAL, experiment="complex", bag=out / "bag")
    assert result.returncode == 0, result.stdout + result.stderr
    return out


def offline():
    config = simulate.law_config("robust_ntsmc", 1.0 / PERIOD, None)
    return simulate_position_feedback(simulate.build_law(config), published_complex(DURATION),
                                      simulate.make_stage("realistic", 1.0 / PERIOD),
                                      period=PERIOD, x0=5.0, v0=-2.0)


def test_the_plant_publishes_position_only_and_the_bag_equals_the_offline_loop(recorded):
    run = load_run(recorded / "bag")
    assert run.completeness.complete
    assert np.all(np.isnan(run.v))  # measured_state carried no velocity
    reference = offline()
    assert run.t.size == reference.t.size
    # the true position is not on the wire: compare what is, the command, and the
    # tracking figures of the measured position against the reference
    np.testing.assert_allclose(run.u, reference.u, rtol=0, atol=1e-6)  # V
    assert np.all(run.u >= -4.0) and np.all(run.u <= 20.0)
    for t_start in (0.0, 0.2):
        ros = tracking_metrics(run.t, run.x, run.xd, t_start=t_start, peak_to_peak=38.0)
        ref = tracking_metrics(reference.t, reference.y, reference.xd, t_start=t_start,
                               peak_to_peak=38.0)
        for field in ("max_error", "rmse", "mae"):
            value = getattr(ref, field)
            assert math.isfinite(value) and relative(getattr(ros, field), value) < 1e-6, \
                (t_start, field)


def test_metrics_on_the_bag_prints_the_offline_figures(recorded):
    done = subprocess.run([sys.executable, "-m", "pea_stage.tools.metrics",
                           str(recorded / "bag"), "--format", "json", "--strict"],
                          cwd=ROOT, env=node_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["complete"] and report["kind"] == "tracking"
    reference = offline()
    whole = report["tracking"]["whole"]
    ref = tracking_metrics(reference.t, reference.y, reference.xd, t_start=0.0,
                           peak_to_peak=whole["peak_to_peak_um"])
    assert relative(whole["rmse_um"], ref.rmse) < 1e-6
    assert relative(whole["max_error_um"], ref.max_error) < 1e-6
