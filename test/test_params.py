"""The parameter table (pea_stage.params): types, ranges, presets and docs in sync."""

import math
from pathlib import Path

import pytest
import yaml

from pea_stage.core.errors import ParameterError
from pea_stage.core.laws import build_law
from pea_stage.core.laws import LAW_NAMES as CONTROLLER_LAWS
from pea_stage.params import (NODES, check, check_all, defaults,
                              markdown_table, specs)

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("node", sorted(NODES))
def test_every_default_passes_its_own_check(node):
    for spec in NODES[node]:
        assert check(spec, spec.default) == spec.default or spec.type == "double_array"
        assert spec.description and spec.unit


def test_names_are_unique_per_node():
    for node, table in NODES.items():
        names = [spec.name for spec in table]
        assert len(names) == len(set(names)), node


def test_an_integer_is_accepted_for_a_double_and_coerced():
    spec = specs("controller")["u_max"]
    value = check(spec, 19)
    assert value == 19.0 and isinstance(value, float)


@pytest.mark.parametrize("value", [True, "1.0", math.nan, math.inf, None, 1e9])
def test_a_double_refuses_non_numbers_non_finite_and_out_of_range(value):
    with pytest.raises(ParameterError) as error:
        check(specs("controller")["u_max"], value)
    assert error.value.name == "u_max"


def test_an_integer_refuses_a_double_and_a_bound():
    spec = specs("controller")["measurement_timeout_periods"]
    assert check(spec, 3) == 3
    for bad in (3.0, 0, True):
        with pytest.raises(ParameterError):
            check(spec, bad)


def test_choices_and_arrays():
    assert check(specs("controller")["law"], "pid") == "pid"
    with pytest.raises(ParameterError, match="ntsmc_1khz"):
        check(specs("controller")["law"], "lqr")
    levels = specs("trajectory")["step_series.levels_um"]
    assert check(levels, [1, 2.5]) == (1.0, 2.5)
    for bad in ([], [1.0, math.nan], "1,2"):
        with pytest.raises(ParameterError):
            check(levels, bad)


def test_unknown_names_are_refused_with_the_name():
    with pytest.raises(ParameterError) as error:
        check_all("controller", {"ntsmc.c3": 1.0})
    assert error.value.name == "ntsmc.c3"


def test_build_law_accepts_the_defaults_for_every_law():
    for law in CONTROLLER_LAWS:
        config = defaults("controller") | {"law": law}
        controller = build_law(config)
        assert hasattr(controller, "update") and hasattr(controller, "sliding_variable")


@pytest.mark.parametrize("change, name", [
    ({"ntsmc.alpha2": 2.0}, "ntsmc.alpha2"),      # breaks alpha2 = alpha1/(2 - alpha1)
    ({"ntsmc.c1": 0.0}, "ntsmc.c1"),
    ({"ntsmc.beta2": 1.5}, "ntsmc.beta2"),
    ({"u_min": 5.0, "u_max": 1.0}, "u_max"),
    ({"safe_voltage": 30.0}, "safe_voltage"),
    ({"law": "ntsmc_1khz", "quasi_static.kp": 0.06}, "quasi_static.kp"),
    ({"law": "pid", "pid.ki": -1.0}, "pid.ki"),
    ({"model.a0": 0.0}, "model.a0"),
])
def test_build_law_names_the_offending_parameter(change, name):
    config = defaults("controller") | change
    with pytest.raises(ParameterError) as error:
        build_law(config)
    assert error.value.name == name


def _flatten(tree, prefix=""):
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


@pytest.mark.parametrize("preset", sorted(p.name for p in (ROOT / "config").glob("*.yaml")))
def test_every_preset_parameter_is_declared_and_valid(preset):
    document = yaml.safe_load((ROOT / "config" / preset).read_text())
    for node, section in document.items():
        values = _flatten(section["ros__parameters"])
        values.pop("use_sim_time", None)
        checked = check_all(node, values)  # raises on a typo or a bad value
        if node == "controller":
            build_law(defaults("controller") | checked)


def test_lockstep_presets_agree_between_nodes():
    for preset in ("thesis.yaml", "finite_time.yaml", "pid.yaml", "realtime_1khz.yaml"):
        doc = yaml.safe_load((ROOT / "config" / preset).read_text())
        c, p, t = (doc[n]["ros__parameters"] for n in ("controller", "plant", "trajectory"))
        assert c["rate_hz"] == p["rate_hz"] == t["sample_rate_hz"], preset
        assert c["timing"] == p["timing"] == t["timing"], preset
        # the nodes settle use_sim_time from their timing: a preset that set it would
        # only pin what the defaults already do (or contradict them)
        assert not any("use_sim_time" in section for section in (c, p, t)), preset
        if c["timing"] == "lockstep":
            assert p["clock_start"] == t["start_time"], preset


def test_the_defaults_form_one_lockstep_system():
    """What three bare `ros2 run` commands start: the same timing, rate and epoch."""
    c, p, t = (defaults(node) for node in ("controller", "plant", "trajectory"))
    assert c["timing"] == p["timing"] == t["timing"] == "lockstep"
    assert c["rate_hz"] == p["rate_hz"] == t["sample_rate_hz"]
    assert p["clock_start"] == t["start_time"]
    assert t["experiment"] == "step" and t["step.amplitude_um"] == 10.0


def test_the_interface_document_lists_every_parameter():
    text = (ROOT / "docs" / "ros_interface.md").read_text()
    for node in NODES:
        for line in markdown_table(node).splitlines()[2:]:
            assert line in text, f"docs/ros_interface.md is out of date: {line[:60]}"


@pytest.mark.parametrize("law", ["pid_ff", "irc_pi", "sign_smc"])
def test_the_baseline_defaults_are_the_tuned_10khz_presets(law):
    """params.py repeats config/baselines/<law>_10000hz.yaml: no drift between them."""
    preset = yaml.safe_load((ROOT / "config" / "baselines" / f"{law}_10000hz.yaml").read_text())
    declared = {name[len(law) + 1:]: value for name, value in defaults("controller").items()
                if name.startswith(law + ".")}
    assert declared == {name: float(value) for name, value in preset["gains"].items()}


@pytest.mark.parametrize("path", sorted((ROOT / "config" / "controller").glob("*.yaml")),
                         ids=lambda p: p.name)
def test_every_controller_params_file_is_declared_valid_and_builds_its_law(path):
    document = yaml.safe_load(path.read_text())
    assert list(document) == ["/**/controller"]  # the controller in any namespace
    checked = check_all("controller", _flatten(document["/**/controller"]["ros__parameters"]))
    law, rate = path.stem.rsplit("_", 1)
    assert checked["law"] == law and checked["rate_hz"] == {"10khz": 1e4, "1khz": 1e3}[rate]
    controller = build_law(defaults("controller") | checked)
    assert controller.period == pytest.approx(1.0 / checked["rate_hz"])


def test_the_controller_params_files_cover_every_position_only_law_and_rate():
    names = {p.name for p in (ROOT / "config" / "controller").glob("*.yaml")}
    assert names == {f"{law}_{rate}.yaml" for law in ("robust_ntsmc", "pid_ff", "irc_pi",
                                                      "sign_smc") for rate in ("10khz", "1khz")}
