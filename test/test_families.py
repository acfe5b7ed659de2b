"""Plant families (config/families/, pea_stage.analysis.families): the loader and its
refusals, the seeded draws, each plant's reach, and ``benchmark monte-carlo --family``."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from pea_stage.analysis import benchmark as bm
from pea_stage.analysis import families
from pea_stage.analysis import monte_carlo as mc
from pea_stage.core.errors import ParameterError
from pea_stage.tools import benchmark as tool
from pea_stage.tools import law_presets

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ("piezo_flexure_10khz", "piezo_flexure_1khz", "piezo_stack_payload")
SHORT = bm.Settings(complex_duration_s=1.2, step_duration_s=0.1)
SHORT_ARGS = ["--complex-duration", "1.2", "--step-duration", "0.1"]


def test_the_shipped_families_load_and_say_where_each_range_comes_from():
    assert set(SHIPPED) <= set(families.family_names())
    for name in SHIPPED:
        family = families.load_family(name)
        assert family.draws and family.reach_um is not None
        text = (ROOT / "config" / "families" / f"{name}.yaml").read_text()
        for draw in family.draws:  # every draw's line carries a comment
            line = next(l for l in text.splitlines() if f"name: {draw.name}" in l)
            assert "#" in line, (name, draw.name)
    assert families.load_family("piezo_flexure_1khz").rate_hz == 1000.0
    ten = families.load_family("piezo_flexure_10khz")
    delay = next(d for d in ten.draws if d.name == "delay_samples")
    assert (delay.low, delay.high) == (0.0, 4.0)


@pytest.mark.parametrize("name", SHIPPED)
def test_draws_are_seeded_prefix_stable_and_inside_their_ranges(name):
    family = families.load_family(name)
    plants = families.draw_family(family, 12, seed=4)
    again = families.draw_family(family, 5, seed=4)
    assert [p.factors for p in plants[:5]] == [p.factors for p in again]
    assert [p.config for p in plants[:5]] == [p.config for p in again]
    assert plants[0].factors != families.draw_family(family, 1, seed=5)[0].factors
    for plant in plants:
        for draw in family.draws:
            assert draw.low <= plant.factors[draw.name] <= draw.high
        me = plant.config.model_error
        assert plant.config.travel_um == pytest.approx(
            tuple(v * me.b0 / me.a0 for v in family.reach_um))
        assert plant.config.sensor.seed == plant.sensor_seed
        if family.below_first_db:
            low, high = family.below_first_db
            assert low <= families.resonance_gap_db(plant.config) <= high


def test_set_and_scale_draws_reach_the_stage_config():
    family = families.load_family("piezo_stack_payload")
    plant = families.draw_family(family, 1, seed=1)[0]
    f = plant.factors
    me = plant.config.model_error
    assert me.a0 == pytest.approx(f["payload"] * f["a0"])
    assert me.b0 == pytest.approx(f["payload"] * f["b0"])
    assert me.a1 == pytest.approx(f["a1"])
    assert plant.config.hysteresis.A == pytest.approx(0.406 * f["hysteresis_A"])
    c = (1 - 1 / 1.43) / 0.406  # keep_hysteresis_chord: d (1 - A c) stays realistic's 1
    assert plant.config.hysteresis.d * (1 - plant.config.hysteresis.A * c) == pytest.approx(1.0)
    assert plant.config.sensor.delay_samples == pytest.approx(f["delay_samples"])
    assert plant.config.second_mode.topology == "parallel"


def test_keeping_the_chord_keeps_the_loops_mean_gain_as_the_width_moves():
    from pea_stage.core.kernels.hysteresis import bouc_wen_increment as bw
    from pea_stage.stages import load_stage

    base = load_stage("realistic")

    def chord(h_part, low=-2.97, high=15.35):  # the 0-100 um loop of realistic's text
        h = bw(0.0, low, h_part.A, h_part.beta, h_part.gamma, h_part.d)
        for _ in range(4):
            h = bw(h, high - low, h_part.A, h_part.beta, h_part.gamma, h_part.d)
            top = h_part.d * high - h
            h = bw(h, low - high, h_part.A, h_part.beta, h_part.gamma, h_part.d)
            bottom = h_part.d * low - h
        return (top - bottom) / (high - low)

    nominal = chord(base.hysteresis)
    for factor in (0.379, 1.515):
        wide = base.with_parts(hysteresis=replace(base.hysteresis, A=0.406 * factor))
        kept = families.keep_chord(base, wide)
        assert abs(chord(kept.hysteresis) / nominal - 1) < 0.03
        assert abs(chord(wide.hysteresis) / nominal - 1) > 0.2  # what it corrects


def test_the_gap_of_the_series_preset_is_its_documented_12_6_db():
    from pea_stage.stages import load_stage

    assert families.resonance_gap_db(load_stage("realistic_mode2_series")) == \
        pytest.approx(12.6, abs=0.15)
    assert families.resonance_gap_db(load_stage("realistic")) is None


GOOD = {"base": "realistic_mode2_series", "rate_hz": 10000, "reach_um": [-20, 100],
        "draws": [{"name": "a0", "fields": ["model_error.a0"], "uniform": [0.8, 1.2]}]}


def _bad(tmp_path, **changes):
    document = {**GOOD, **changes}
    document = {k: v for k, v in document.items() if v is not ...}
    path = tmp_path / "bad_family.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def _draw(**entry):
    return [{"name": "x", "fields": ["model_error.a0"], "uniform": [0.8, 1.2], **entry}]


@pytest.mark.parametrize("changes, message", [
    (dict(extra=1), "extra = 1 is invalid: allowed keys description"),
    (dict(base="no_such"), "base = 'no_such' is invalid"),
    (dict(rate_hz=-1), "rate_hz = -1"),
    (dict(reach_um=[100, -20]), "reach_um = [100, -20]"),
    (dict(draws=[]), "draws = [] is invalid: allowed a list of draws"),
    (dict(draws=...), "draws = None"),
    (dict(draws=_draw(spread=2)), "draws[0].spread = 2 is invalid: allowed keys name"),
    (dict(draws=_draw(fields=["model_error.c0"])), "a number field of model_error (a0, a1, b0)"),
    (dict(draws=_draw(fields=["plant.a0"])), "'part.field' with part one of"),
    (dict(draws=_draw(uniform=[1.2, 0.8])), "draws[x].uniform = [1.2, 0.8] is invalid"),
    (dict(draws=_draw(log_uniform=[0.5, 2.0])), "exactly one of uniform, log_uniform"),
    (dict(draws=[{"name": "x", "fields": ["model_error.a0"], "log_uniform": [0.0, 2.0]}]),
     "low > 0"),
    (dict(draws=_draw(mode="add")), "draws[x].mode = 'add' is invalid: allowed one of set, scale"),
    (dict(draws=_draw(fields=["sensor.delay_samples"], uniform=[0, 200])),
     "ends the part accepts (sensor.delay_samples = 200"),
    (dict(draws=_draw() + _draw()), "a label used once"),
    (dict(base="realistic", draws=_draw(fields=["second_mode.damping"])),
     "second_mode is off in the base"),
    (dict(base="realistic", second_mode_below_first_db=[8, 25]),
     "only with a base that has a second mode"),
    (dict(keep_hysteresis_chord="yes"), "keep_hysteresis_chord = 'yes' is invalid"),
    (dict(base="nominal", keep_hysteresis_chord=True), "a base that has hysteresis"),
])
def test_bad_files_are_refused_with_the_file_the_key_and_what_is_allowed(tmp_path, changes,
                                                                         message):
    path = _bad(tmp_path, **changes)
    with pytest.raises(ParameterError) as error:
        families.load_family(path)
    assert str(error.value).startswith("bad_family.yaml: ")
    assert message in str(error.value)


def test_an_unknown_family_names_the_shipped_ones():
    with pytest.raises(ParameterError, match="piezo_flexure_10khz"):
        families.load_family("no_such_family")


def test_a_gap_the_draws_cannot_reach_is_refused(tmp_path):
    path = _bad(tmp_path, second_mode_below_first_db=[80, 90])
    with pytest.raises(ParameterError, match="a gap the draws reach"):
        families.draw_family(families.load_family(path), 1, seed=1)


# -- the runs: each plant's reference inside its reach ------------------------------------

def test_each_plants_reference_is_moved_into_its_own_reach():
    spec = bm.reference_spec("complex", SHORT)
    plants = families.draw_family(families.load_family("piezo_flexure_10khz"), 4, seed=2)
    low, high = mc.reference_range(spec)
    plants[1] = plants[1]._replace(config=plants[1].config.with_parts(
        travel_um=(low + 3.0, high + 50.0)))  # this one must move up by 3 um
    law = law_presets.law_spec("irc_pi", 10_000.0)
    rows = mc.run_chunk(mc.ChunkTask(law, "complex", SHORT,
                                     tuple((p.index, p.config) for p in plants)))
    for plant, row in zip(plants, rows):
        moved = bm.within_travel(spec, plant.config.travel_um)
        assert row["reference_offset_um"] == pytest.approx(moved.offset_um, abs=1e-12)
        assert row["in_reach"]
    assert rows[1]["reference_offset_um"] == pytest.approx(3.0)
    single = bm.run_reference(law, plants[1].config, spec).row  # the suite moves it alike
    assert rows[1]["rmse_pct"] == pytest.approx(single["rmse_pct"], rel=1e-9)


def test_a_plant_whose_reach_is_too_short_counts_against_the_law():
    assert mc.reach_offset((-19.0, 19.0), (-10.0, 20.0)) is None
    assert mc.reach_offset((-19.0, 19.0), (-10.0, 60.0)) == pytest.approx(9.0)
    assert mc.reach_offset((-19.0, 19.0), None) == 0.0
    rows = [dict(plant=i, stable=True, in_reach=i != 1, rmse_pct=0.1 * (i + 1),
                 reference_offset_um=None if i == 1 else 0.0) for i in range(3)]
    dist = mc.distribution(rows, "rmse_pct")
    assert dist["missing"] == 1 and dist["worst"] is None and dist["worst_plant"] == 1


# -- the command -----------------------------------------------------------------------------

def test_benchmark_monte_carlo_family_is_reproducible_and_reports_the_share_moved(tmp_path,
                                                                                  capsys):
    def run(name):
        out = tmp_path / name
        assert tool.main(["monte-carlo", "3", "--family", "piezo_flexure_10khz", "--seed", "2",
                          *SHORT_ARGS, "--laws", "irc_pi", "--no-plots", "--out-dir",
                          str(out)]) == 0
        return json.loads((out / "monte_carlo.json").read_text())

    a, b = run("a"), run("b")
    assert a.pop("header")["family"] == "piezo_flexure_10khz"
    b.pop("header")
    assert a == b
    assert a["family"]["name"] == "piezo_flexure_10khz"
    entry = a["distributions"]["irc_pi"]["complex"]
    assert 0.0 <= entry["moved_fraction"] <= 1.0 and entry["outside_reach_plants"] == []
    text = capsys.readouterr().out
    assert "family piezo_flexure_10khz" in text and "moved" in text
    markdown = (tmp_path / "a" / "monte_carlo.md").read_text()
    assert "## Plant family `piezo_flexure_10khz`" in markdown


@pytest.mark.parametrize("args, message", [
    (["--family", "piezo_flexure_10khz", "--stage", "realistic"],
     "expected one of --stage NAME or --family NAME"),
    (["--family", "piezo_flexure_1khz", "--rates", "10000"], "is seen at 1000 Hz"),
    (["--family", "no_such"], "--family: family = 'no_such' is invalid"),
])
def test_bad_family_arguments_exit_2(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as stop:
        tool.main(["monte-carlo", "2", *args, "--out-dir", str(tmp_path / "bad"),
                   "--no-plots"])
    assert stop.value.code == 2
    assert message in capsys.readouterr().err


def test_telling_the_robust_law_each_plants_delay_is_identifys_configuration():
    plants = families.draw_family(families.load_family("piezo_flexure_10khz"), 2, seed=2)
    spec = law_presets.law_spec("robust_ntsmc", 10_000.0)
    told = mc.told_spec(spec, plants[0].config, ("delay",))
    assert told.gains["delay_samples"] == pytest.approx(plants[0].config.sensor.delay_samples)
    assert mc.told_spec(spec, plants[0].config, ()) is spec
    pid = law_presets.law_spec("pid_ff", 10_000.0)
    assert mc.told_spec(pid, plants[0].config, ("delay",)) is pid
    rows = mc.run_chunk(mc.ChunkTask(spec, "step_10um", SHORT,
                                     tuple((p.index, p.config) for p in plants), told=("delay",)))
    for plant, row in zip(plants, rows):  # each plant's law its own, batched or alone
        alone = mc.run_chunk(mc.ChunkTask(spec, "step_10um", SHORT,
                                          ((plant.index, plant.config),), told=("delay",)))[0]
        untold = mc.run_chunk(mc.ChunkTask(spec, "step_10um", SHORT,
                                           ((plant.index, plant.config),)))[0]
        assert row["rmse_pct"] == pytest.approx(alone["rmse_pct"], rel=1e-9)
        assert row["rmse_pct"] != untold["rmse_pct"]
    both = mc.told_spec(spec, plants[0].config, ("delay", "notch"))
    assert both == bm.known_parts(spec, plants[0].config)  # identify's configuration
    with pytest.raises(ParameterError, match="told = 'mass' is invalid"):
        mc.chunk_tasks(plants, [spec], told=("mass",))


def test_the_family_design_file_is_a_robust_law_parameter_file_that_names_its_family():
    from pea_stage.presets import read_law_gains

    path = ROOT / "config" / "families" / "designs" / "robust_ntsmc_10khz_piezo_flexure_10khz.yaml"
    gains = read_law_gains(path, "robust_ntsmc", 10_000.0)
    assert gains["notch_hz"] > 0 and gains["delay_samples"] == 0.0
    assert "of the family piezo_flexure_10khz (seed 1;" in path.read_text()
    assert "robust_ntsmc_10khz_piezo_flexure_10khz" not in families.family_names()
    spec = bm.LawSpec("robust_ntsmc", 10_000.0, gains, "design")
    mc.check_law(spec)
