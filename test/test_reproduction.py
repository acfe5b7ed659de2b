"""The offline reproduction of the published tables, through the CLI."""

import json

import pytest

from pea_stage.published import published_complex_metrics, published_steps


@pytest.fixture(scope="module")
def results(simulate_check):
    out, completed = simulate_check  # the session's run (conftest.py)
    assert completed.returncode == 0, completed.stderr + completed.stdout
    document = json.loads((out / "results.json").read_text())
    document["stdout"] = completed.stdout
    return document


@pytest.mark.parametrize("form", ["continuous", "sampled"])
def test_step_table_reproduces_within_tolerance(results, form):
    published = published_steps()
    rows = results["steps"][form]
    assert [r["amplitude_um"] for r in rows] == sorted(published)
    for row in rows:
        pub = published[row["amplitude_um"]]
        assert abs(row["rise_time"] - pub.rise_time) <= 0.05, row
        if row["amplitude_um"] >= 2:
            assert abs(row["settling_time"] - pub.settling_time) <= 0.2, row
            assert abs(row["overshoot_pct"] - pub.overshoot_pct) <= 0.15, row


def test_one_micron_row_is_marked_as_a_published_outlier(results):
    row = results["steps"]["continuous"][0]
    assert row["amplitude_um"] == 1.0
    assert abs(row["settling_time"] - 3.75) > 0.2  # a faithful re-simulation does not give 3.75 s
    assert "published outlier, not reproduced" in results["stdout"]


@pytest.mark.parametrize("form", ["continuous", "sampled"])
def test_complex_rmse_and_mae_within_15_percent(results, form):
    pub = published_complex_metrics()
    whole = results["complex"][form]["whole"]
    assert (whole["t_start"], whole["t_end"]) == (0.0, pytest.approx(15.5))
    assert whole["rmse"] == pytest.approx(pub["rmse_um"], rel=0.15)
    assert whole["mae"] == pytest.approx(pub["mae_um"], rel=0.15)
    assert whole["peak_to_peak"] == pytest.approx(38.0, abs=0.01)


def test_disturbance_100x_leaves_rmse_essentially_unchanged(results):
    nominal = results["complex"]["sampled"]["whole"]["rmse"]
    loud = results["complex_100x_disturbance"]["whole"]["rmse"]
    assert loud == pytest.approx(nominal, rel=0.15)
    assert loud != nominal  # the disturbance was really applied


def test_finite_time_preset_changes_the_response(results):
    thesis = {r["amplitude_um"]: r for r in results["steps"]["sampled"]}
    finite = {r["amplitude_um"]: r for r in results["steps"]["compare"]}
    # N < 1: stronger action near zero, weaker far away: no overshoot on small steps,
    # faster settling of the 10 µm step, large overshoot on the 100 µm step
    assert finite[2.0]["overshoot_pct"] < thesis[2.0]["overshoot_pct"]
    assert finite[10.0]["settling_time"] < thesis[10.0]["settling_time"]
    assert finite[100.0]["overshoot_pct"] > thesis[100.0]["overshoot_pct"]
    assert "Effect of N: thesis vs finite_time" in results["stdout"]
    assert results["tolerance_failures"] == []
