"""The benchmark console script (pea_stage.tools.benchmark) on a tiny grid: results.json
and report.md written, the header, refusal to overwrite without --force, bad arguments
(exit 2 with a message), the same numbers with one or two worker processes, plots; the
subcommands (suite by default)."""

import json
import math

import pytest

from pea_stage import presets
from pea_stage.analysis import benchmark as bm
from pea_stage.tools import benchmark as tool
from pea_stage.tools import law_presets


TINY = ["--laws", "robust_ntsmc", "pid_ff", "--stages", "realistic", "--references", "complex",
        "step_10um", "--rates", "1000", "--complex-duration", "1.5", "--step-duration", "0.3"]


def _run(tmp_path, *extra, name="out"):
    return tool.main([*TINY, "--out-dir", str(tmp_path / name), *extra])


def _numbers(document):
    return [{k: v for k, v in row.items() if k != "seconds"} for row in document["rows"]]


def test_results_and_report_are_written(tmp_path, capsys):
    assert _run(tmp_path, "--no-plots") == 0
    out = tmp_path / "out"
    document = json.loads((out / "results.json").read_text())
    header = document["header"]
    assert header["command"].startswith("benchmark --laws robust_ntsmc pid_ff")
    assert header["seed"] == 1 and header["cases"] == 4 and header["wall_time_s"] > 0
    assert {"python", "numpy"} <= set(header["versions"])
    assert header["law_sources"]["pid_ff@1000Hz"] == "config/controller/pid_ff_1khz.yaml"
    rows = document["rows"]
    assert [(r["law"], r["reference"]) for r in rows] == [
        ("robust_ntsmc", "complex"), ("robust_ntsmc", "step_10um"),
        ("pid_ff", "complex"), ("pid_ff", "step_10um")]
    for row in rows:
        assert set(bm.ROW_KEYS) <= set(row)
        assert row["stable"] is True and math.isfinite(row["tv_u_per_s"])
    assert document["claims"]["finite_time"] == []  # 10 kHz not selected
    report = (out / "report.md").read_text()
    for heading in ("## Where the robust NTSMC wins and where it loses", "## Targets on the realistic stage",
                    "### Chattering-free", "### Non-singular", "complex signal, 1 kHz",
                    "steps from rest, 1 kHz", "against pid_ff"):
        assert heading in report
    assert not list(out.glob("*.png"))
    printed = capsys.readouterr().out
    assert "robust_ntsmc" in printed and "wrote" in printed


def test_an_existing_results_json_is_not_overwritten_without_force(tmp_path, capsys):
    assert _run(tmp_path, "--no-plots") == 0
    first = (tmp_path / "out" / "results.json").read_text()
    with pytest.raises(SystemExit) as stop:
        _run(tmp_path, "--no-plots", "--seed", "5")
    assert stop.value.code == 2
    assert "results.json exists: pass --force" in capsys.readouterr().err
    assert (tmp_path / "out" / "results.json").read_text() == first
    assert _run(tmp_path, "--no-plots", "--seed", "5", "--force") == 0
    assert json.loads((tmp_path / "out" / "results.json").read_text())["header"]["seed"] == 5


@pytest.mark.parametrize("args, message", [
    (["--rates", "500"], "expected one of 10000, 1000, 20000 Hz, found '500'"),
    (["--stages", "no_such_stage"], "unknown stage 'no_such_stage'"),
    (["--references", "ramp_3hz"], "--references: 'ramp_3hz': expected complex"),
    (["--laws", "pid"], "invalid choice: 'pid'"),
    (["--workers", "0"], "expected an integer >= 1, found '0'"),
    (["--seed", "-1"], "expected an integer >= 0"),
    (["--complex-duration", "0.5"], "complex_duration_s = 0.5 is invalid"),
    (["--laws", "ntsmc", "--stages", "realistic"], "runs on nominal only"),
])
def test_bad_arguments_exit_2_with_a_message(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as stop:
        tool.main(["--out-dir", str(tmp_path / "bad"), "--no-plots", *args])
    assert stop.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "bad" / "results.json").exists()


@pytest.mark.wall_clock  # two busy worker processes of its own (conftest.py)
def test_two_workers_give_the_numbers_of_one(tmp_path):
    assert _run(tmp_path, "--no-plots", name="one") == 0
    assert _run(tmp_path, "--no-plots", "--workers", "2", name="two") == 0
    one = json.loads((tmp_path / "one" / "results.json").read_text())
    two = json.loads((tmp_path / "two" / "results.json").read_text())
    assert _numbers(one) == _numbers(two)
    assert two["header"]["workers"] == 2


def test_plots_are_written_and_linked(tmp_path):
    assert tool.main(["--laws", "robust_ntsmc", "sign_smc", "--stages", "realistic",
                      "--references", "complex", "step_10um", "triangle_10hz", "--rates", "1000",
                      "--complex-duration", "1.5", "--step-duration", "0.3",
                      "--out-dir", str(tmp_path / "p")]) == 0
    out = tmp_path / "p"
    names = sorted(p.name for p in out.glob("*.png"))
    assert names == ["complex_1khz.png", "hysteresis.png", "hysteresis_error.png", "step_1khz.png"]
    report = (out / "report.md").read_text()
    for name in names:
        assert f"]({name})" in report
    loop = json.loads((out / "results.json").read_text())["claims"]["open_loop"]
    assert 10.0 <= loop["full_width_pct"] <= 15.0  # the target loop width of realistic
    assert 0.0 < loop["width_pct"] < loop["full_width_pct"]
    assert "TV ratio sign/robust" in report  # the chattering claim against sign_smc


def test_quick_selection_is_realistic_two_corners_three_references_10_khz():
    cases, configs, settings = tool._selection(*tool.parse(["--quick"]))
    assert set(configs) == {"realistic", "realistic_b0_minus10", "realistic_delay"}
    assert {c.reference for c in cases} == {"complex", "step_10um", "triangle_10hz"}
    assert {c.rate_hz for c in cases} == {10_000.0} and len(cases) == 4 * 3 * 3
    assert settings.complex_duration_s == 3.0


def test_suite_is_the_subcommand_by_default_and_monte_carlo_n_its_old_option(capsys):
    assert tool.with_subcommand(["--quick"]) == ["suite", "--quick"]
    assert tool.with_subcommand([]) == ["suite"]
    assert tool.with_subcommand(["suite", "--quick"]) == ["suite", "--quick"]
    assert tool.with_subcommand(["--seed", "3", "--monte-carlo", "4", "--no-plots"]) == \
        ["monte-carlo", "4", "--seed", "3", "--no-plots"]
    assert tool.with_subcommand(["--monte-carlo=4"]) == ["monte-carlo", "4"]
    bare, bare_parser = tool.parse(["--quick", "--seed", "3"])
    explicit, explicit_parser = tool.parse(["suite", "--quick", "--seed", "3"])
    def options(args):
        return {k: v for k, v in vars(args).items() if k != "command_parser"}

    assert options(bare) == options(explicit) and bare_parser.prog == "benchmark suite"
    assert bare.run is tool.run_suite and bare.quick and bare.seed == 3
    monte_carlo, mc_parser = tool.parse(["monte-carlo", "5", "--chunk", "2"])
    # no --stage and no --family: the draw is around "realistic" (resolved when it runs)
    assert (monte_carlo.plants, monte_carlo.chunk, monte_carlo.stage, monte_carlo.family) == \
        (5, 2, None, None)
    assert mc_parser.prog == "benchmark monte-carlo"
    with pytest.raises(SystemExit) as stop:
        tool.main(["--help"])
    assert stop.value.code == 0
    assert "Without a subcommand the arguments are those of ``suite``" in capsys.readouterr().out


def test_law_presets_come_from_the_config_files():
    spec = law_presets.law_spec("pid_ff", 10_000.0)
    assert spec.source == "config/controller/pid_ff_10khz.yaml"
    assert spec.gains["ki"] > 0
    published = law_presets.law_spec("ntsmc", 10_000.0)
    assert published.gains["alpha1"] == pytest.approx(7 / 6)
    robust = law_presets.law_spec("robust_ntsmc", 1_000.0)
    assert robust.gains["discretisation"] == "quasi_static"


def test_a_malformed_law_file_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(presets, "_search_dirs", lambda: [tmp_path])
    with pytest.raises(law_presets.BenchmarkError, match="robust_ntsmc_10khz.yaml not found"):
        law_presets.law_spec("robust_ntsmc", 10_000.0)
    (tmp_path / "controller").mkdir()
    path = tmp_path / "controller" / "robust_ntsmc_10khz.yaml"
    path.write_text("/**/controller: {ros__parameters: {law: robust_ntsmc, rate_hz: 10000.0, "
                    "robust: 3}}\n")
    with pytest.raises(law_presets.BenchmarkError, match="no robust.[*] gains"):
        law_presets.law_spec("robust_ntsmc", 10_000.0)
    path.write_text(path.read_text().replace("robust: 3", "robust: {damping: 0.7}"))
    spec = law_presets.law_spec("robust_ntsmc", 10_000.0)
    assert spec.source == "config/controller/robust_ntsmc_10khz.yaml"
    assert spec.gains == {"damping": 0.7}  # the others: the RobustDesign defaults
    (tmp_path / "controller" / "robust_ntsmc_1khz.yaml").write_text(path.read_text())
    with pytest.raises(law_presets.BenchmarkError, match="expected law robust_ntsmc at 1000 Hz, "
                                                  "found law 'robust_ntsmc' at 10000.0 Hz"):
        law_presets.law_spec("robust_ntsmc", 1_000.0)
    with pytest.raises(law_presets.BenchmarkError, match="pid_ff_10khz.yaml not found"):
        law_presets.law_spec("pid_ff", 10_000.0)
