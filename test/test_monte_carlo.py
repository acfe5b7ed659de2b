"""Monte Carlo robustness (pea_stage.analysis.monte_carlo, benchmark monte-carlo): the
draws (seeded, prefix-stable, within the ranges), the distributions on known rows, a
chunk equal to the suite's single run, and the same results whatever runs the chunks
(this process, local processes, a 2-worker distributed.LocalCluster), bad arguments."""

import json
import math
import shutil
import socket
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import pytest

from pea_stage.analysis import benchmark as bm
from pea_stage.analysis import monte_carlo as mc
from pea_stage.core.errors import ParameterError
from pea_stage.stages import load_stage
from pea_stage.tools import benchmark as tool
from pea_stage.tools import benchmark_monte_carlo as mc_tool
from pea_stage.tools import law_presets

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

ROOT = Path(__file__).resolve().parents[1]
SHORT = bm.Settings(complex_duration_s=1.2, step_duration_s=0.1)
SHORT_ARGS = ["--complex-duration", "1.2", "--step-duration", "0.1"]


@pytest.fixture
def presets(tmp_path, monkeypatch):
    """The law presets as they are now, so a preset retuned meanwhile cannot change
    one run of a comparison and not the other."""
    config = tmp_path / "config"
    shutil.copytree(ROOT / "config" / "controller", config / "controller")
    monkeypatch.setenv("PEA_STAGE_CONFIG_PATH", str(config))  # first in the search
    return config


@pytest.fixture
def laws(presets):
    return [law_presets.law_spec(law, 10_000.0) for law in bm.LAWS]


def _results(path: Path) -> dict:
    document = json.loads(path.read_text())
    document.pop("header")
    return document


# -- the draws ---------------------------------------------------------------------------

def test_plants_are_reproducible_and_plant_i_does_not_depend_on_n():
    base = load_stage("realistic")
    first = mc.draw_plants(base, 6, seed=11)
    again = mc.draw_plants(base, 6, seed=11)
    fewer = mc.draw_plants(base, 3, seed=11)
    other = mc.draw_plants(base, 6, seed=12)
    assert first == again
    assert first[:3] == fewer
    assert [p.sensor_seed for p in first] != [p.sensor_seed for p in other]
    assert len({p.sensor_seed for p in first}) == 6


def test_plants_are_the_preset_times_factors_within_the_ranges():
    base = load_stage("realistic")
    plants = mc.draw_plants(base, 40, seed=3)
    ranges = {u.label: (u.low, u.high) for u in mc.UNCERTAINTY}
    # realistic has no second mode: its factors are drawn (the streams stay aligned), not used
    assert set(plants[0].factors) == {"model_error.a0", "model_error.a1", "model_error.b0",
                                      "hysteresis.A", "hysteresis.beta = hysteresis.gamma",
                                      "creep.per_decade", "sensor.noise_rms_nm"}
    for plant in plants:
        f, c = plant.factors, plant.config
        for label, factor in f.items():
            low, high = ranges[label]
            assert low <= factor <= high
        assert c.model_error.a0 == base.model_error.a0 * f["model_error.a0"]
        assert c.model_error.b0 == base.model_error.b0 * f["model_error.b0"]
        assert c.hysteresis.A == base.hysteresis.A * f["hysteresis.A"]
        assert c.hysteresis.beta == c.hysteresis.gamma == \
            base.hysteresis.beta * f["hysteresis.beta = hysteresis.gamma"]
        assert c.creep.per_decade == base.creep.per_decade * f["creep.per_decade"]
        assert c.sensor.noise_rms_nm == base.sensor.noise_rms_nm * f["sensor.noise_rms_nm"]
        assert c.sensor.seed == plant.sensor_seed
        assert (c.drive, c.sensor.adc_bits, c.second_mode) == (base.drive, base.sensor.adc_bits,
                                                               None)
    a0 = [p.factors["model_error.a0"] for p in plants]
    assert min(a0) < 0.95 and max(a0) > 1.05  # spread over the range, not a constant
    nominal = mc.draw_plants(load_stage("nominal"), 2, seed=3)
    assert "hysteresis.A" not in nominal[0].factors and nominal[0].config.hysteresis is None
    # the same streams: the factors a preset has are the same numbers
    assert nominal[0].factors["model_error.a0"] == plants[0].factors["model_error.a0"]
    mode2 = mc.draw_plants(load_stage("realistic_mode2"), 1, seed=3)[0]
    assert mode2.config.second_mode.frequency_hz == pytest.approx(
        load_stage("realistic_mode2").second_mode.frequency_hz *
        mode2.factors["second_mode.frequency_hz"])


def test_bad_draw_arguments_are_refused():
    base = load_stage("realistic")
    with pytest.raises(ParameterError, match="n = 0 is invalid: allowed an integer >= 1"):
        mc.draw_plants(base, 0, seed=1)
    with pytest.raises(ParameterError, match="seed = -1 is invalid"):
        mc.draw_plants(base, 2, seed=-1)
    with pytest.raises(ParameterError, match="factors 0 < low <= high"):
        mc.Uncertainty(("model_error.a0",), 1.2, 0.8)
    with pytest.raises(ParameterError, match="'part.name' with part one of"):
        mc.Uncertainty(("gain",), 0.9, 1.1)
    with pytest.raises(ParameterError, match="a field of hysteresis"):
        mc.draw_plants(base, 2, 1, [mc.Uncertainty(("hysteresis.alpha",), 0.9, 1.1)])
    with pytest.raises(ParameterError, match="plant 0: model_error.a0.*narrow the uncertainty"):
        mc.draw_plants(base, 2, 1, [mc.Uncertainty(("model_error.a0",), 20.0, 30.0)])


# -- the distributions ----------------------------------------------------------------------

@pytest.mark.parametrize("n", [1, 2, 5, 8, 101])
def test_percentile_is_numpys_linear_on_finite_values(n):
    values = np.random.default_rng(n).normal(size=n)
    for q in (0, 1, 25, 50, 90, 95, 99, 100):
        assert mc.percentile(values, q) == pytest.approx(np.percentile(values, q), rel=1e-12,
                                                         abs=1e-15)


def test_percentile_ranks_missing_values_above_every_number():
    values = [1.0, 2.0, 3.0, None, 5.0]  # ranked 1, 2, 3, 5, missing
    assert mc.percentile(values, 50) == 3.0
    assert mc.percentile(values, 75) == 5.0  # exactly the 4th order statistic
    assert mc.percentile(values, 80) is None  # between 5 and the missing one
    assert mc.percentile([float("nan"), 1.0], 0) == 1.0
    with pytest.raises(ParameterError, match="a percentile in"):
        mc.percentile(values, 101)


def _row(plant, value, stable=True, settling=None, family="complex", reference="complex",
         law="pid_ff"):
    return dict(plant=plant, law=law, reference=reference, family=family, stable=stable,
                rmse_pct=value if stable else None, max_pct=2 * value if stable else None,
                settling_s=settling, overshoot_pct=value if family == "step" else None,
                tv_u_per_s=10.0 * value if stable else None)


def test_distributions_on_known_rows():
    rows = [_row(i, float(v)) for i, v in enumerate([4, 1, 3, 2, 5])]  # 1..5
    rows += [_row(i, 1.0 + i, stable=i != 2, settling=None if i == 3 else 0.01 * (i + 1),
                  family="step", reference="step_10um") for i in range(4)]
    out = mc.distributions(rows)
    complex_ = out["pid_ff"]["complex"]
    assert complex_["n"] == 5 and complex_["unstable_fraction"] == 0.0
    assert complex_["rmse_pct"] == {"p50": 3.0, "p90": 4.6, "p95": pytest.approx(4.8),
                                    "p99": pytest.approx(4.96), "worst": 5.0, "worst_plant": 4,
                                    "missing": 0}
    assert complex_["max_pct"]["worst"] == 10.0 and complex_["tv_u_per_s"]["p50"] == 30.0
    assert "settling_s" not in complex_
    step = out["pid_ff"]["step_10um"]
    assert step["unstable_fraction"] == 0.25 and step["unstable_plants"] == [2]
    # rmse: 1, 2, 4 and plant 2 unstable; p50 interpolates 2 and 4
    assert step["rmse_pct"]["p50"] == 3.0 and step["rmse_pct"]["p90"] is None
    assert step["rmse_pct"]["worst"] is None and step["rmse_pct"]["worst_plant"] == 2
    # settling: 0.01, 0.02 and plant 2 unstable, plant 3 never settled
    assert step["settling_s"]["missing"] == 2
    assert step["settling_s"]["p50"] is None
    assert step["settling_s"]["worst"] is None and step["settling_s"]["worst_plant"] == 2


# -- the runs ------------------------------------------------------------------------------

def test_a_chunk_equals_the_suites_single_run_case(laws):
    plants = mc.draw_plants(load_stage("realistic"), 3, seed=5)
    for spec in laws:
        for reference in mc.DEFAULT_REFERENCES:
            task = mc.ChunkTask(spec, reference, SHORT, tuple((p.index, p.config) for p in plants))
            rows = mc.run_chunk(task)
            assert [r["plant"] for r in rows] == [0, 1, 2]
            single = bm.run_reference(spec, plants[1].config,
                                      bm.reference_spec(reference, SHORT)).row
            assert rows[1]["in_reach"] is True
            for key in mc.ROW_KEYS[1:-1]:  # all but in_reach, which the suite has not
                expected, found = single[key], rows[1][key]
                if isinstance(expected, float):
                    assert found == pytest.approx(expected, rel=1e-9, abs=1e-12), (spec.law, key)
                else:
                    assert found == expected, (spec.law, reference, key)
            assert rows[1]["stable"] and rows[1]["samples"] == single["samples"]
            assert rows[0]["rmse_pct"] != rows[1]["rmse_pct"]  # the plants differ


def test_chunking_and_local_processes_do_not_change_the_results(laws):
    base = load_stage("realistic")
    one = mc.monte_carlo(base, laws[:2], 5, seed=2, settings=SHORT, chunk=5)
    small = mc.monte_carlo(base, laws[:2], 5, seed=2, settings=SHORT, chunk=2)
    with ProcessPoolExecutor(2, mp_context=get_context("fork")) as pool:
        seen = []
        pooled = mc.monte_carlo(base, laws[:2], 5, seed=2, settings=SHORT, chunk=1,
                                executor=pool, on_chunk=seen.append)
    assert len(seen) == 2 * 2 * 5  # laws x references x chunks of one plant
    text = json.dumps(one.document())
    assert json.dumps(small.document()) == text
    assert json.dumps(pooled.document()) == text
    other = mc.monte_carlo(base, laws[:2], 5, seed=3, settings=SHORT)
    assert json.dumps(other.document()) != text
    rows = one.rows
    assert [(r["law"], r["reference"], r["plant"]) for r in rows] == [
        (law.law, ref, i) for law in laws[:2] for ref in mc.DEFAULT_REFERENCES for i in range(5)]


def test_the_batch_loop_refuses_what_it_cannot_run(presets):
    mc.check_law(law_presets.law_spec("robust_ntsmc", 1_000.0))  # the quasi-static preset runs
    with pytest.raises(ParameterError, match="published ntsmc is state feedback"):
        mc.check_law(law_presets.law_spec("ntsmc", 10_000.0))


def test_monte_carlo_covers_the_robust_law_at_1_khz(tmp_path, presets):
    out = tmp_path / "qs"
    assert tool.main(["monte-carlo", "2", "--stage", "realistic", *SHORT_ARGS, "--out-dir",
                      str(out), "--seed", "3", "--no-plots", "--laws", "robust_ntsmc",
                      "--rates", "1000"]) == 0
    document = json.loads((out / "monte_carlo.json").read_text())
    assert "robust_ntsmc" in json.dumps(document) and "1000" in json.dumps(document)


# -- the command -----------------------------------------------------------------------------

def _mc(tmp_path, name, *extra, n=4):
    return tool.main(["monte-carlo", str(n), "--stage", "realistic", *SHORT_ARGS,
                      "--out-dir", str(tmp_path / name), *extra])


def test_the_command_writes_json_markdown_and_plots_reproducibly(tmp_path, presets, capsys):
    assert _mc(tmp_path, "a", "--seed", "7") == 0
    out = tmp_path / "a"
    document = json.loads((out / "monte_carlo.json").read_text())
    header = document["header"]
    assert header["plants"] == 4 and header["seed"] == 7 and header["stage"] == "realistic"
    assert header["laws"] == list(bm.LAWS) and header["rate_hz"] == 10_000.0
    assert header["executor"] == "one process" and header["wall_time_s"] >= 0
    assert header["command"].startswith("benchmark monte-carlo 4 --stage realistic")
    assert len(document["plants"]) == 4 and len(document["rows"]) == 4 * 4 * 2
    assert set(document["distributions"]) == set(bm.LAWS)
    assert document["distributions"]["robust_ntsmc"]["step_10um"]["settling_s"]["p50"] > 0
    markdown = (out / "monte_carlo.md").read_text()
    assert "## Monte Carlo robustness" in markdown and "`model_error.a0`: × 0.9 … 1.1" in markdown
    names = sorted(p.name for p in out.glob("*.png"))
    assert names == sorted(["monte_carlo_box.png", *(f"monte_carlo_{law}.png" for law in bm.LAWS)])
    for name in names:
        assert f"]({name})" in markdown
    printed = capsys.readouterr().out
    assert "4 plants around realistic" in printed and "wrote" in printed
    assert _mc(tmp_path, "b", "--seed", "7", "--no-plots", "--workers", "2", "--chunk", "3") == 0
    assert _results(tmp_path / "b" / "monte_carlo.json") == _results(out / "monte_carlo.json")
    assert json.loads((tmp_path / "b" / "monte_carlo.json").read_text())["header"]["executor"] \
        == "2 local processes"
    assert not list((tmp_path / "b").glob("*.png"))
    assert _mc(tmp_path, "c", "--seed", "8", "--no-plots", "--laws", "pid_ff") == 0
    other = _results(tmp_path / "c" / "monte_carlo.json")
    assert other["plants"] != _results(out / "monte_carlo.json")["plants"]


def test_an_existing_monte_carlo_json_needs_force(tmp_path, presets, capsys):
    assert _mc(tmp_path, "a", "--no-plots", "--laws", "irc_pi", n=2) == 0
    first = (tmp_path / "a" / "monte_carlo.json").read_text()
    with pytest.raises(SystemExit) as stop:
        _mc(tmp_path, "a", "--no-plots", "--laws", "irc_pi", "--seed", "4", n=2)
    assert stop.value.code == 2
    assert "monte_carlo.json exists: pass --force" in capsys.readouterr().err
    assert (tmp_path / "a" / "monte_carlo.json").read_text() == first
    assert _mc(tmp_path, "a", "--no-plots", "--laws", "irc_pi", "--seed", "4", "--force", n=2) == 0


@pytest.mark.parametrize("args, message", [
    (["monte-carlo", "0"], "argument N: expected an integer >= 1, found '0'"),
    (["--monte-carlo", "0"], "argument N: expected an integer >= 1, found '0'"),  # the old form
    (["monte-carlo", "4", "--chunk", "0"], "--chunk: expected an integer >= 1"),
    (["monte-carlo", "4", "--stages", "realistic"], "--stages: a Monte Carlo run draws its "
                                                    "plants around one preset: expected --stage NAME"),
    (["monte-carlo", "4", "--stage", "no_such"], "--stage: unknown stage 'no_such'"),
    (["monte-carlo", "4", "--laws", "ntsmc"], "found ntsmc (the published law"),
    (["monte-carlo", "4", "--rates", "10000", "1000"], "expected one of 10000, 1000, found 2"),
    (["monte-carlo", "4", "--references", "ramp"], "--references: 'ramp': expected complex"),
    (["monte-carlo", "4", "--dask", "tcp://127.0.0.1:1", "--workers", "2"],
     "expected one of --workers N or --dask ADDRESS"),
    (["suite", "--chunk", "3"], "--chunk belongs to a Monte Carlo run"),
    (["--dask", "tcp://127.0.0.1:1"], "--dask belongs to a Monte Carlo run"),
    (["--stage", "realistic"], "--stage belongs to a Monte Carlo run"),
    (["--chunk", "3"], "--chunk belongs to a Monte Carlo run"),
])
def test_bad_arguments_exit_2_with_a_message(tmp_path, presets, capsys, args, message):
    with pytest.raises(SystemExit) as stop:
        tool.main([*args, "--out-dir", str(tmp_path / "bad"), "--no-plots"])
    assert stop.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_dask_missing_or_unreachable_is_a_clear_error(tmp_path, presets, capsys, monkeypatch):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(law_presets.BenchmarkError, match=f"--dask tcp://127.0.0.1:{port}: cannot reach"):
        mc_tool.dask_client(f"tcp://127.0.0.1:{port}", timeout_s=1.0)
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    with pytest.raises(SystemExit) as stop:
        _mc(tmp_path, "d", "--dask", f"tcp://127.0.0.1:{port}", "--no-plots")
    assert stop.value.code == 2
    assert "--dask needs the optional dependency distributed" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


def test_a_two_worker_local_cluster_gives_the_local_results(tmp_path, presets):
    import distributed  # the optional extra: part of the test environment (requirements)

    assert _mc(tmp_path, "local", "--no-plots", "--workers", "2", "--seed", "9", n=6) == 0
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        assert _mc(tmp_path, "dask", "--no-plots", "--seed", "9", "--chunk", "4",
                   "--dask", cluster.scheduler_address, n=6) == 0
    local = _results(tmp_path / "local" / "monte_carlo.json")
    on_dask = _results(tmp_path / "dask" / "monte_carlo.json")
    assert on_dask == local
    header = json.loads((tmp_path / "dask" / "monte_carlo.json").read_text())["header"]
    assert header["executor"].endswith("(2 worker(s))") and header["chunks"] == 4 * 2 * 2
    assert all(math.isfinite(r["rmse_pct"]) for r in local["rows"] if r["stable"])
