"""The parameter table (pea_stage.params): types, ranges, presets and docs in sync."""

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from nodes_support import gain_line, set_gain
from pea_stage.core.errors import ParameterError
from pea_stage.core.laws import build_law
from pea_stage.core.laws import LAW_NAMES as CONTROLLER_LAWS
from pea_stage.params import (NODES, check, check_all, defaults,
                              markdown_table, specs)
from pea_stage.presets import PresetError, law_gains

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


LAW_FILE_CODE = ("import sys\nfrom pea_stage.params import defaults\n"
                 "print(repr(defaults('controller')[sys.argv[1]]))")


def _default_with(config_dir, name):
    """The default of controller parameter ``name`` in a fresh interpreter with
    ``config_dir`` first on the config search path."""
    env = dict(os.environ, PEA_STAGE_CONFIG_PATH=str(config_dir), PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-c", LAW_FILE_CODE, name], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=60)


def _law_file_copy(tmp_path, law):
    (tmp_path / "controller").mkdir(exist_ok=True)
    path = tmp_path / "controller" / f"{law}_10khz.yaml"
    path.write_text((ROOT / "config" / "controller" / path.name).read_text())
    return path


@pytest.mark.parametrize("law, prefix", [("robust_ntsmc", "robust"), ("pid_ff", "pid_ff"),
                                         ("irc_pi", "irc_pi"), ("sign_smc", "sign_smc")])
def test_the_law_defaults_are_the_gains_of_the_10khz_params_file(law, prefix):
    gains, path = law_gains(law, 10_000.0)
    assert path == ROOT / "config" / "controller" / f"{law}_10khz.yaml"
    declared = {name[len(prefix) + 1:]: value for name, value in defaults("controller").items()
                if name.startswith(prefix + ".")}
    assert declared == gains and len(declared) >= 3


def test_a_changed_law_file_changes_the_default(tmp_path):
    path = _law_file_copy(tmp_path, "pid_ff")
    committed = law_gains("pid_ff", 10_000.0)[0]["ki"]
    assert committed != 61.5
    path.write_text(set_gain(path.read_text(), "ki", "61.5"))
    changed = _default_with(tmp_path, "pid_ff.ki")
    assert changed.returncode == 0, changed.stderr
    assert float(changed.stdout) == 61.5
    assert float(_default_with(tmp_path / "none", "pid_ff.ki").stdout) == committed


@pytest.mark.parametrize("edit, message", [
    (lambda text: text.replace("ros__parameters:", "ros__parameters: ["),
     "cannot read preset .*pid_ff_10khz.yaml"),
    (lambda text: text.replace(gain_line(text, "kd") + "\n", ""),
     "pid_ff_10khz.yaml: no pid_ff.kd, the default of that parameter"),
    (lambda text: set_gain(text, "ki", "-3.0"),
     "pid_ff_10khz.yaml: pid_ff.ki = -3.0"),
    (lambda text: text.replace("rate_hz: 10000.0", "rate_hz: 1000.0"),
     "pid_ff_10khz.yaml: expected law pid_ff at 10000 Hz, found law 'pid_ff' at 1000.0 Hz"),
])
def test_a_broken_law_file_stops_the_import_naming_the_file(tmp_path, edit, message):
    path = _law_file_copy(tmp_path, "pid_ff")
    path.write_text(edit(path.read_text()))
    broken = _default_with(tmp_path, "pid_ff.ki")
    assert broken.returncode != 0
    assert "PresetError" in broken.stderr and re.search(message, broken.stderr), broken.stderr


def test_a_missing_law_file_is_a_clear_error(tmp_path):
    with pytest.raises(PresetError, match=r"controller params file sign_smc_10khz.yaml not "
                                          r"found in .*controller"):
        law_gains("sign_smc", 10_000.0, [tmp_path])
    with pytest.raises(PresetError, match="no params file for law 'pid' at 10000 Hz"):
        law_gains("pid", 10_000.0)


@pytest.mark.parametrize("path", sorted((ROOT / "config" / "controller").glob("*khz.yaml")),
                         ids=lambda p: p.name)
def test_every_controller_params_file_is_declared_valid_and_builds_its_law(path):
    document = yaml.safe_load(path.read_text())
    assert list(document) == ["/**/controller"]  # the controller in any namespace
    checked = check_all("controller", _flatten(document["/**/controller"]["ros__parameters"]))
    law, rate = path.stem.rsplit("_", 1)
    assert checked["law"] == law
    assert checked["rate_hz"] == {"20khz": 2e4, "10khz": 1e4, "1khz": 1e3}[rate]
    controller = build_law(defaults("controller") | checked)
    assert controller.period == pytest.approx(1.0 / checked["rate_hz"])


def test_the_controller_params_files_cover_every_position_only_law_and_rate():
    from pea_stage.presets import law_rates

    names = {p.name for p in (ROOT / "config" / "controller").glob("*.yaml")}
    laws = ("robust_ntsmc", "pid_ff", "irc_pi", "sign_smc")
    assert names == {f"{law}_{rate / 1000:g}khz{kind}.yaml" for law in laws
                     for rate in law_rates(law) for kind in ("", ".tuning")}
    assert "robust_ntsmc_20khz.yaml" in names  # the E-727's servo rate, the robust law alone


def test_the_backend_parameters_are_the_fields_of_the_options_dataclasses():
    from pea_stage.backends.field_options import parameter_fields
    from pea_stage.backends.nidaqmx_options import DaqOptions
    from pea_stage.backends.pi_gcs_options import PiGcsOptions
    from pea_stage.backends.safety_config import SafetyConfig

    plant = specs("plant")
    for prefix, cls in (("pi_gcs", PiGcsOptions), ("nidaqmx", DaqOptions),
                        ("safety", SafetyConfig)):
        declared = [name for name in plant if name.startswith(prefix + ".")]
        assert declared == [f"{prefix}.{name}" for name in parameter_fields(cls).values()]
        assert all(plant[name].read_only for name in declared)
    # the field's default unless the parameter names its own (None / ±inf have no parameter)
    assert plant["pi_gcs.port"].default == PiGcsOptions().port == 50000
    assert plant["pi_gcs.serial_port"].default == "" and PiGcsOptions().serial_port is None
    assert plant["nidaqmx.ao_range_v"].default == DaqOptions().ao_range_v
    assert plant["safety.position_min_um"].default == -1e6
    assert parameter_fields(SafetyConfig)["max_speed"] == "max_speed_um_s"
    assert check(plant["pi_gcs.sensor_query"], "POS?") == "POS?"
    with pytest.raises(ParameterError):
        check(plant["pi_gcs.port"], 70000)
