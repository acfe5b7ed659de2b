"""simulate --law / --stage: the position-only laws offline, built as the node builds
them, and the refusals (expected vs found)."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from nodes_support import set_gain
from pea_stage.core.closed_loop import MeasuredStage, simulate_position_feedback
from pea_stage.core.model import SimulatedStage, StageModel
from pea_stage.core.reference import StepReference
from pea_stage.core.robust_ntsmc import ROBUST_10KHZ, RobustNtsmc
from pea_stage.presets import law_gains
from pea_stage.core.tuning import step_case
from pea_stage.tools import simulate

ROOT = Path(__file__).resolve().parents[1]


def test_the_law_comes_from_its_params_file_and_equals_the_core_law():
    config = simulate.law_config("robust_ntsmc", 10_000.0, None)
    assert (config["u_min"], config["u_max"], config["slew_rate"]) == (-4.0, 20.0, 1e4)
    reference = StepReference(10.0, duration=0.02)

    def run(law):
        return simulate_position_feedback(law, reference, simulate.make_stage("nominal", 1e4),
                                          period=1e-4)
    ours = run(simulate.build_law(config))
    tuned, _ = law_gains("robust_ntsmc", 10_000.0)
    design = dataclasses.replace(ROBUST_10KHZ, **tuned)  # what the params file holds
    core = run(RobustNtsmc(design, StageModel(), period=1e-4, u_min=-4.0, u_max=20.0,
                           slew_rate=1e4))
    np.testing.assert_array_equal(ours.u, core.u)


def test_nominal_is_the_published_model_with_an_exact_position_measurement():
    stage = simulate.make_stage("nominal", 1e4)
    assert isinstance(stage, MeasuredStage) and isinstance(stage.stage, SimulatedStage)
    realistic = simulate.make_stage("realistic", 1e4)
    realistic.reset(0.0, 0.0)
    realistic.advance(1.0)
    assert realistic.measure() != realistic.x  # noise and ADC: not the true position


def test_a_step_row_is_the_tuning_procedures_step_case():
    config = simulate.law_config("pid_ff", 10_000.0, None)
    row = simulate._law_job((config, "realistic", "step_10um"))
    case = step_case(simulate.build_law(config), simulate.make_stage("realistic", 1e4),
                     amplitude=10.0, period=1e-4, duration=0.3)
    assert row["settling_s"] == case.settling_s and row["overshoot_pct"] == case.overshoot_pct
    assert row["stable"] is case.stable is True
    assert math.isnan(row["rmse_pct"])


def test_law_mode_prints_the_table_and_writes_results(tmp_path, capsys):
    code = simulate.main(["--law", "irc_pi", "--rate-hz", "1000", "--stage", "realistic",
                          "--duration", "1.0", "--jobs", "1", "--out-dir", str(tmp_path),
                          "--check"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "irc_pi at 1000 Hz on stage realistic, position only" in out
    document = json.loads((tmp_path / "results.json").read_text())
    rows = document["rows"]
    assert [r["reference"] for r in rows] == ["complex", "step_1um", "step_10um", "step_100um"]
    for row in rows:
        assert {"law", "stage", "reference", "rate_hz", "rmse_pct", "max_pct", "settling_s",
                "overshoot_pct", "tv_u_per_s", "stable"} <= set(row)
        assert row["law"] == "irc_pi" and row["rate_hz"] == 1000.0 and row["stable"]
    assert 0.0 < rows[0]["rmse_pct"] < 1.0 and rows[0]["max_pct"] >= rows[0]["rmse_pct"]
    committed = yaml.safe_load((ROOT / "config" / "controller" / "irc_pi_1khz.yaml").read_text())
    assert document["controller"]["irc_pi.ki"] == pytest.approx(
        committed["/**/controller"]["ros__parameters"]["irc_pi"]["ki"])  # the params file's


@pytest.mark.parametrize("argv, text", [
    (["--stage", "realistic"], "needs a measured velocity; stage realistic measures position "
                               "only: give --law robust_ntsmc, pid_ff, irc_pi or sign_smc"),
    (["--law", "pid_ff", "--rate-hz", "2000"], "no committed params file for pid_ff at "
                                                "2000 Hz"),
    (["--law", "pid_ff", "--stage", "no_such_stage"], "unknown stage 'no_such_stage'"),
    (["--law", "pid_ff", "--duration", "0.1", "--transient", "0.2"],
     "--duration 0.1 must exceed --transient 0.2"),
])
def test_bad_law_mode_arguments_are_refused_with_exit_2(argv, text, capsys):
    assert simulate.main(argv) == 2
    assert text in capsys.readouterr().err


def test_a_params_file_of_another_law_or_rate_is_refused(tmp_path, capsys):
    source = simulate.controller_params_path("sign_smc", 10_000.0)
    path = tmp_path / "mine.yaml"
    path.write_text(source.read_text())
    assert simulate.main(["--law", "pid_ff", "--params", str(path)]) == 2
    assert "law = 'sign_smc', expected 'pid_ff' (--law)" in capsys.readouterr().err
    assert simulate.main(["--law", "sign_smc", "--rate-hz", "1000", "--params",
                          str(path)]) == 2
    assert "rate_hz = 10000.0, expected 1000.0 (--rate-hz)" in capsys.readouterr().err
    path.write_text(set_gain(source.read_text(), "lam", "-1.0"))
    assert simulate.main(["--law", "sign_smc", "--params", str(path)]) == 2
    assert "sign_smc.lam = -1.0 is invalid" in capsys.readouterr().err
