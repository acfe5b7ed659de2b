"""Stage presets (pea_stage.stages): the shipped files and the loader's errors."""

import pytest

from pea_stage.core.stage import Creep, Hysteresis, ModelError, SecondMode, StageConfig
from pea_stage.stages import (StageError, find_stage, load_stage, stage_description,
                              stage_names)

CORNERS = {
    "realistic_a0_plus10": ModelError(a0=1.1), "realistic_a0_minus10": ModelError(a0=0.9),
    "realistic_a1_plus10": ModelError(a1=1.1), "realistic_a1_minus10": ModelError(a1=0.9),
    "realistic_b0_plus10": ModelError(b0=1.1), "realistic_b0_minus10": ModelError(b0=0.9),
}


def test_shipped_presets():
    assert {"nominal", "realistic", "realistic_delay", "realistic_mode2", *CORNERS} <= \
        set(stage_names())
    assert load_stage("nominal") == StageConfig()
    realistic = load_stage("realistic")
    assert realistic.hysteresis == Hysteresis(A=0.406, beta=0.045, gamma=0.045, d=1.43)
    assert realistic.creep == Creep(per_decade=0.015, tau_min_s=0.03, tau_max_s=3000.0)
    assert realistic.second_mode is None
    assert realistic.sensor.noise_rms_nm == 1.0 and realistic.sensor.adc_bits == 16
    assert realistic.sensor.delay_samples == 0
    assert realistic.drive.dac_bits == 16
    assert realistic.drive.amplifier_limits_v == (-4.0, 20.0)
    assert realistic.drive.slew_rate_v_per_s == 1e4
    assert realistic.model_error == ModelError()
    for name, error in CORNERS.items():  # each corner is realistic with one change
        assert load_stage(name) == realistic.with_parts(model_error=error), name
    delay = load_stage("realistic_delay")
    assert delay.sensor.delay_samples == 1
    assert delay.with_parts(sensor=realistic.sensor) == realistic
    mode2 = load_stage("realistic_mode2")
    assert mode2.second_mode == SecondMode(2000.0, 0.02, 0.05)
    assert mode2.with_parts(second_mode=None) == realistic
    assert "1 nm RMS" in stage_description("realistic")


def test_every_value_in_the_shipped_presets_has_a_comment():
    for name in stage_names():
        for line in find_stage(name).read_text().splitlines():
            stripped = line.strip()
            if not stripped or stripped.startswith("#") or stripped.startswith("description:"):
                continue
            key, _, value = stripped.partition(":")
            value = value.split("#")[0].strip()
            if value and key != "base":
                assert "#" in line, f"{name}: no source or reason for {stripped!r}"


def test_a_path_and_a_base_by_name(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("base: realistic\nsensor: {noise_rms_nm: 0.3}\nhysteresis: off\n")
    config = load_stage(path)
    realistic = load_stage("realistic")
    assert config.sensor.noise_rms_nm == 0.3
    assert config.sensor.adc_bits == 16  # merged key by key over the base's section
    assert config.hysteresis is None and config.creep == realistic.creep
    child = tmp_path / "child.yaml"
    child.write_text("base: mine.yaml\nmodel_error: {b0: 1.2}\n")  # relative to the file
    assert load_stage(str(child)) == config.with_parts(model_error=ModelError(b0=1.2))
    assert config.travel_um is None
    (tmp_path / "short.yaml").write_text("base: child.yaml\ntravel_um: [-5, 60]  # µm\n")
    (tmp_path / "grandchild.yaml").write_text("base: short.yaml\n")
    assert load_stage(tmp_path / "short.yaml").travel_um == (-5, 60)
    assert load_stage(tmp_path / "grandchild.yaml").travel_um == (-5, 60)  # inherited
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing: every part off\n")
    assert load_stage(empty) == StageConfig()


@pytest.mark.parametrize(("text", "pattern"), [
    ("hysterisis: {A: 0.4}\n",
     r"bad.yaml: unknown key 'hysterisis': expected one of base, description, hysteresis"),
    ("hysteresis: {A: 0.4, alpah: 1}\n",
     r"bad.yaml: unknown key 'hysteresis.alpah': expected one of A, beta, gamma, d"),
    ("hysteresis: {A: -0.4}\n",
     r"bad.yaml: hysteresis.A: expected a finite number > 0, found -0.4"),
    ("hysteresis: {A: forty}\n",
     r"bad.yaml: hysteresis.A: expected a finite number > 0, found 'forty'"),
    ("sensor: {adc_bits: 16.5}\n",
     r"sensor.adc_bits: expected an integer number of bits in 2..32, or null .*found 16.5"),
    ("sensor: {delay_samples: true}\n",
     r"sensor.delay_samples: expected a number of samples in 0..100 \(a fraction: a "
     r"first-order Thiran all-pass\), found True"),
    ("drive: {amplifier_limits_v: [20, -4]}\n",
     r"drive.amplifier_limits_v: expected \[low, high\] with low < high, finite, found \(20, -4\)"),
    ("drive: {slew_rate_v_per_s: 0}\n",
     r"drive.slew_rate_v_per_s: expected a finite rate > 0 V/s, or null, found 0.0"),
    ("creep: [0.015]\n", r"bad.yaml: creep: expected a mapping of parameters or off, found \[0.015\]"),
    ("model_error: {a0: 1.1, a2: 1}\n",
     r"unknown key 'model_error.a2': expected one of a0, a1, b0"),
    ("- a list\n", r"bad.yaml: expected a mapping of parts, found list"),
    ("sensor: {noise_rms_nm: [1\n", r"cannot read stage preset .*bad.yaml"),
    ("base: no_such_stage\n", r"unknown stage 'no_such_stage': expected a YAML path or one of"),
    ("base: 3\n", r"bad.yaml: base: expected a preset name or path, found 3"),
    ("travel_um: [70, -11]\n",
     r"bad.yaml: travel_um: expected \[low, high\] µm, finite, low < high, found \[70, -11\]"),
    ("travel_um: 70\n", r"bad.yaml: travel_um: expected \[low, high\] µm.*found 70"),
    ("travel_um: [0, .inf]\n", r"bad.yaml: travel_um: expected \[low, high\] µm, finite"),
])
def test_loader_errors_name_the_file_the_key_expected_and_found(tmp_path, text, pattern):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(StageError, match=pattern):
        load_stage(path)


def test_unknown_names_and_cycles(tmp_path):
    with pytest.raises(StageError, match=r"unknown stage 'realstic': expected a YAML path or "
                                         r"one of nominal, realistic, "):
        load_stage("realstic")
    with pytest.raises(StageError, match=r"stage preset file '.*missing.yaml' not found"):
        load_stage(tmp_path / "missing.yaml")
    (tmp_path / "a.yaml").write_text("base: b.yaml\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\n")
    with pytest.raises(StageError, match=r"base presets form a cycle"):
        load_stage(tmp_path / "a.yaml")
