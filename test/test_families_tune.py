"""Design over a family: the gain search's objective on a family's draw, its worst-case
term and its delay-margin bound, and ``tune --family`` (in this process, no ROS)."""

from __future__ import annotations

import json

import pytest

from pea_stage.analysis import benchmark as bm
from pea_stage.analysis import families
from pea_stage.analysis import gain_search as gs
from pea_stage.core.errors import ParameterError
from pea_stage.core.tuning import CHATTER_FREE_RATIO, UNSTABLE_COST, UNSTABLE_SPAN
from pea_stage.stages import load_stage
from pea_stage.tools import law_presets
from pea_stage.tools import tune as tool

SMALL = bm.Settings(complex_duration_s=1.3, step_duration_s=0.1)
START = {"kp": 1e-3, "ki": 10.0, "kd": 1e-8, "derivative_cutoff_hz": 1000.0}
FAMILY = families.load_family("piezo_flexure_10khz")


def objective(**kwargs) -> gs.MonteCarloObjective:
    return gs.MonteCarloObjective("pid_ff", 10_000.0, START, FAMILY.base, plants=3, seed=3,
                                  settings=SMALL, family=FAMILY, **kwargs)


def test_the_objective_runs_on_the_familys_draw_drawn_once():
    o = objective()
    drawn = families.draw_family(FAMILY, 3, 3)
    assert [p.config for p in o.drawn] == [p.config for p in drawn]
    result = o.run({})
    assert [p.config for p in result.plants] == [p.config for p in drawn]
    value, figures = o({})
    assert figures.rmse_worst_pct == result.distributions["pid_ff"]["complex"]["rmse_pct"]["worst"]
    assert figures.delay_margin_samples is None and value == o.value(figures)


def test_the_worst_case_term_adds_its_weight_times_the_worst():
    o = objective(worst_weight=0.5)
    calm = gs.Figures(0.2, CHATTER_FREE_RATIO * o.tv_feedforward, 1.0, 0.01, 0.0, 0.6)
    assert o.value(calm) == pytest.approx(0.2 + 0.5 * 0.6)
    assert objective().value(calm) == pytest.approx(0.2)
    with pytest.raises(ParameterError, match="worst_weight"):
        objective(worst_weight=-1.0)
    with pytest.raises(ParameterError, match="given together with margin_stage"):
        objective(delay_margin_bound=4.0)


def test_a_delay_margin_under_the_bound_costs_as_unstable_without_running_the_plants(
        monkeypatch):
    spec = law_presets.law_spec("robust_ntsmc", 10_000.0)
    o = gs.MonteCarloObjective("robust_ntsmc", 10_000.0, spec.gains, FAMILY.base, plants=2,
                               seed=1, settings=SMALL, family=FAMILY,
                               margin_stage=load_stage("realistic"), delay_margin_bound=6.0)
    margin = o.delay_margin({})
    assert 2.5 < margin < 6.0  # the shipped file's 3.05 samples on realistic
    monkeypatch.setattr(o, "run", lambda params: pytest.fail("ran the plants"))
    value, figures = o({})
    assert figures.delay_margin_samples == margin and figures.unstable_fraction == 1.0
    assert value == pytest.approx(UNSTABLE_COST + UNSTABLE_SPAN * (1 + (6.0 - margin) / 6.0))
    assert value > UNSTABLE_COST + UNSTABLE_SPAN  # worse than unstable on every plant


def _tune(tmp_path, *args):
    return tool.main(["pid_ff", "--plants", "2", "--budget", "2", "--evaluate", "0",
                      "--out", str(tmp_path / "out" / "pid.yaml"), *args])


def test_tune_family_records_the_family_and_its_seed(tmp_path, capsys):
    assert _tune(tmp_path, "--family", "piezo_flexure_10khz", "--plant-seed", "5",
                 "--worst-weight", "0.2") == 0
    text = (tmp_path / "out" / "pid.yaml").read_text()
    assert "2 plants of the family piezo_flexure_10khz (seed 5; p95 + 0.2 x worst)" in text
    record = json.loads((tmp_path / "out" / "pid.json").read_text())
    assert record["family"] == "piezo_flexure_10khz" and record["plant_seed"] == 5
    assert record["worst_weight"] == 0.2 and record["stage"] == "realistic_mode2_series"


@pytest.mark.parametrize("args, message", [
    (("--family", "piezo_flexure_10khz", "--stage", "realistic"),
     "expected one of --stage NAME or --family NAME"),
    (("--family", "piezo_flexure_1khz",), "is seen at 1000 Hz: expected --rate 1000"),
    (("--family", "no_such"), "--family: family = 'no_such'"),
    (("--worst-weight", "-1"), "--worst-weight: expected a finite weight >= 0"),
    (("--delay-margin-bound", "0"), "--delay-margin-bound: expected samples > 0"),
    (("--delay-margin-bound", "3", "--margin-stage", "no_such"), "--margin-stage"),
])
def test_bad_family_arguments_exit_2(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as stop:
        _tune(tmp_path, *args)
    assert stop.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_blind_notch_adds_the_notchs_centre_and_width_to_the_robust_space():
    plain = gs.search_space("robust_ntsmc", 10_000.0)
    blind = gs.search_space("robust_ntsmc", 10_000.0, blind_notch=True)
    assert blind[:len(plain)] == plain
    notch, width = blind[len(plain):]
    assert (notch.name, notch.low, notch.high) == ("notch_hz", gs.BLIND_NOTCH_LOW_HZ, 4400.0)
    assert (width.name, width.low, width.high) == ("notch_damping", 0.3, 3.0)
    spec = law_presets.law_spec("robust_ntsmc", 10_000.0)
    bm.build_law(bm.LawSpec("robust_ntsmc", 1e4, {**spec.gains, "notch_hz": notch.high,
                                                  "notch_damping": width.high}, "edge"))
    for law, rate in (("pid_ff", 10_000.0), ("robust_ntsmc", 1000.0)):
        with pytest.raises(ParameterError, match="blind_notch"):
            gs.search_space(law, rate, blind_notch=True)


def test_start_set_overrides_the_first_trial(tmp_path):
    assert _tune(tmp_path, "--family", "piezo_flexure_10khz", "--start-set", "kp=0.002",
                 "ki=20") == 0
    record = json.loads((tmp_path / "out" / "pid.json").read_text())
    assert record["trials"][0]["params"]["kp"] == 0.002
    assert record["trials"][0]["params"]["ki"] == 20.0
    assert record["start_set"] == ["kp=0.002", "ki=20"]
    assert "with kp=0.002 ki=20" in record["start"]["source"]


@pytest.mark.parametrize("args, message", [
    (("--start-set", "kq=1"), "--start-set: expected NAME=VALUE with NAME one of kp"),
    (("--start-set", "kp=x"), "expected a number after kp="),
    (("--blind-notch",), "--blind-notch: blind_notch = True is invalid: allowed only for"),
])
def test_bad_start_sets_and_a_notch_for_another_law_exit_2(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as stop:
        _tune(tmp_path, *args)
    assert stop.value.code == 2
    assert message in capsys.readouterr().err
