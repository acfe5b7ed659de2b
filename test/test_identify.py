"""identify: the stage's own model from an open-loop experiment through a backend."""

import json
import math
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
import yaml

from pea_stage import params
from pea_stage.core.model import StageModel
from pea_stage.core.stage.openloop import calibrate_loop
from pea_stage.recording.reader import open_bag
from pea_stage.recording.samples import fast_samples
from pea_stage.stages import find_stage, load_stage
from pea_stage.tools import controller_params
from pea_stage.tools import identify as tool

ROOT = Path(__file__).resolve().parents[1]
QUICK = dict(creep_s=1.0, multisine_periods=4)
# one preset of each kind of part (scripts/identify_study.py runs every preset): none,
# hysteresis and creep, whole and fractional delay, a second mode in parallel and in
# series (the nearest), a drive too weak for the range
PRESETS = ["nominal", "realistic", "realistic_delay", "realistic_delay_0p5", "realistic_mode2",
           "realistic_mode2_series_1p5k", "realistic_drive_gain_minus30"]


@lru_cache(maxsize=None)
def characterized_loop_pct(stage: str, range_um: tuple[float, float]) -> float:
    """The loop width characterize measures over ``range_um`` (its --quick rate, 2 kHz), 0
    without a loop."""
    config = load_stage(stage)
    if config.hysteresis is None:
        return 0.0
    loop = calibrate_loop(config, range_um, voltage_limits=config.drive.amplifier_limits_v,
                          rate_hz=2000.0, cycles=3)
    return loop.width_pct


def truth(stage: str, range_um=(0.0, 100.0)) -> dict:
    """The preset's plant: StageModel defaults scaled by its model error; the loop width
    over ``range_um``."""
    config = load_stage(stage)
    plant = config.model_error.apply(StageModel())
    second = config.second_mode
    return {"a0": plant.a0, "a1": plant.a1, "b0": plant.b0,
            "delay_samples": float(config.sensor.delay_samples),
            "second_mode_hz": None if second is None else second.frequency_hz,
            "loop_pct": characterized_loop_pct(stage, tuple(range_um))}


@pytest.mark.parametrize("stage", PRESETS)
def test_identifies_the_preset_within_the_tolerances(stage, tmp_path):
    out = tmp_path / "id"
    if stage == "nominal":  # --force: a previous identification (its bag too) is replaced
        (out / tool.BAG_NAME).mkdir(parents=True)
        (out / tool.BAG_NAME / "metadata.yaml").write_text("stale")
    result = tool.identify(stage, out, opts=tool.Options(**QUICK), plots=stage == "realistic",
                           force=stage == "nominal")
    reached = tuple(result["loop_range_um"])
    if stage == "realistic_drive_gain_minus30":  # 100 µm needs 26 V of this drive
        assert 80.0 < reached[1] < 99.0 and any("reach only" in w for w in result["warnings"])
    else:
        assert reached == (0.0, 100.0)
    true = truth(stage, reached)
    assert result["a0"] == pytest.approx(true["a0"], rel=0.02)
    assert result["a1"] == pytest.approx(true["a1"], rel=0.15)
    assert result["b0"] == pytest.approx(true["b0"], rel=0.06)
    assert result["delay_samples"] == pytest.approx(true["delay_samples"], abs=0.3)
    if true["second_mode_hz"] is None:
        assert result["second_mode_hz"] is None
    else:
        assert result["second_mode_hz"] == pytest.approx(true["second_mode_hz"], rel=0.03)
    assert result["hysteresis_loop_pct"] == pytest.approx(true["loop_pct"], abs=1.5)
    config = load_stage(stage)
    if config.hysteresis is None:
        assert result["hysteresis"] is None
        assert result["b0_small_signal"] == pytest.approx(result["b0"], rel=0.01)
    else:  # hysteresis lowers the small-signal gain well below the chord's
        assert result["hysteresis"]["A"] == pytest.approx(config.hysteresis.A, rel=0.1)
        assert result["hysteresis"]["d"] == pytest.approx(config.hysteresis.d, rel=0.05)
        assert result["b0_small_signal"] < 0.9 * result["b0"]
        assert result["creep"]["per_decade"] == pytest.approx(config.creep.per_decade, rel=0.1)
    assert result["residuals"]["frf_relative_rms"] < 0.1
    _check_outputs(out, result, stage)


def _check_outputs(out: Path, result: dict, stage: str) -> None:
    written = json.loads((out / "identify.json").read_text())
    for key in ("a0", "a1", "b0", "b0_kind", "delay_samples", "second_mode_hz",
                "hysteresis_loop_pct", "residuals"):
        assert written[key] == result[key]
    # the stage preset loads, base-less, and is the identified model
    document = yaml.safe_load((out / "stage.yaml").read_text())
    assert "base" not in document
    identified = load_stage(out / "stage.yaml")
    plant = identified.model_error.apply(StageModel())
    assert plant.a0 == pytest.approx(result["a0"], rel=1e-5)
    assert plant.b0 == pytest.approx(result["b0"], rel=1e-5)
    assert identified.sensor.delay_samples == round(result["delay_samples"])
    assert (identified.hysteresis is None) == (result["hysteresis"] is None)
    assert (identified.second_mode is None) == (result["second_mode_hz"] is None)
    # the controller's params file passes the controller's parameter table
    controller = yaml.safe_load((out / "controller.yaml").read_text())
    values = controller["/**/controller"]["ros__parameters"]
    flat = {k: v for k, v in values.items() if not isinstance(v, dict)}
    for section in ("model", "robust"):
        flat.update({f"{section}.{k}": v for k, v in values[section].items()})
    checked = params.check_all("controller", flat)
    assert checked["law"] == "robust_ntsmc" and checked["rate_hz"] == 10000.0
    shipped = controller_params.parameters("robust_ntsmc", 10000.0)
    assert checked["robust.b0_scale"] == shipped["robust.b0_scale"]
    assert checked["model.a0"] == result["a0"] and checked["model.b0"] == result["b0"]
    # the observer predicts across the identified delay; a found second mode is notched
    assert checked["robust.delay_samples"] == pytest.approx(result["delay_samples"], abs=0.005)
    if result["second_mode_hz"] is None:
        assert checked["robust.notch_hz"] == 0.0
    else:
        assert checked["robust.notch_hz"] == pytest.approx(result["second_mode_hz"], abs=0.05)
    # the bag holds the experiment, every sample once, within the safety limits
    samples = fast_samples(open_bag(out / tool.BAG_NAME))
    assert len(samples["k"]) == result["samples"]
    low, high = result["safety_limits_v"]
    assert low <= samples["u_v"].min() and samples["u_v"].max() <= high
    slew = np.max(np.abs(np.diff(samples["u_v"]))) * result["rate_hz"]
    assert slew <= result["slew_rate_v_per_s"] * (1 + 1e-6)
    assert set(np.unique(samples["segment"]).astype(int)) == set(range(len(tool.SEGMENTS)))
    if stage == "realistic":
        for name in ("bode", "loop", "creep"):
            assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_input_exits_2_with_a_message(tmp_path, capsys):
    assert tool.main(["--stage", "no_such_stage", "--out-dir", str(tmp_path / "a")]) == 2
    assert "unknown stage 'no_such_stage'" in capsys.readouterr().err
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "identify.json").write_text("{}")
    assert tool.main(["--stage", "nominal", "--out-dir", str(taken)]) == 2
    assert "is not empty: refusing to overwrite" in capsys.readouterr().err
    assert (taken / "identify.json").read_text() == "{}"
    assert tool.main(["--backend", "no_such_backend", "--out-dir", str(tmp_path / "d")]) == 2
    assert "unknown backend 'no_such_backend'" in capsys.readouterr().err
    pytest.importorskip("pipython")
    assert tool.main(["--backend", "pi_gcs", "--out-dir", str(tmp_path / "e"), "--rate-hz",
                      "1000", "--option", "host=127.0.0.1", "--option", "port=1",
                      "--option", "connect_timeout_s=0.5"]) == 2
    assert "cannot connect to TCP 127.0.0.1:1" in capsys.readouterr().err
    assert not (tmp_path / "e").exists()
    with pytest.raises(tool.IdentifyError, match="--stage is required with --backend sim"):
        tool.identify(None, tmp_path / "b")
    with pytest.raises(tool.IdentifyError, match=r"--bias-v 30 V is outside the safety limits"):
        tool.identify("nominal", tmp_path / "c", opts=tool.Options(bias_v=30.0))


@pytest.mark.wall_clock
def test_pi_gcs_against_the_emulator_recovers_the_large_signal_model(tmp_path):
    """Through pi_gcs (the GCS emulator on loopback, realistic stage at 10 kHz) with
    the link's 1 kHz loop: the chord gain, the loop, Bouc–Wen and creep come back; the
    522 Hz mode is above that loop's Nyquist frequency, so a0/a1 do not (and it says so)."""
    pytest.importorskip("pipython")
    from pea_stage.backends.gcs_emulator import GcsEmulator

    with GcsEmulator("realistic", port=0, rate_hz=10_000) as emulator:
        host, port = emulator.address
        result = tool.identify(
            "realistic", tmp_path / "gcs", backend="pi_gcs", plots=False,
            opts=tool.Options(rate_hz=1000.0, creep_s=1.0, multisine_periods=3),
            backend_options=dict(host=host, port=port, max_rate_hz=1000.0, timeout_s=2.0,
                                 stall_timeout_s=None))
        log = emulator.voltage_log()
    assert result["backend"] == "pi_gcs" and "GCS2 emulator" in result["device"]
    config = load_stage("realistic")
    gain = StageModel().static_gain
    assert result["static_gain_chord_um_per_v"] == pytest.approx(gain, rel=0.03)
    assert result["hysteresis_loop_pct"] == pytest.approx(characterized_loop_pct("realistic", (0.0, 100.0)),
                                                          abs=1.5)
    assert result["hysteresis"]["A"] == pytest.approx(config.hysteresis.A, rel=0.15)
    assert result["creep"]["per_decade"] == pytest.approx(config.creep.per_decade, rel=0.2)
    assert 0.5 < result["noise_rms_nm"] < 2.0
    # the 522 Hz mode is above the 1 kHz loop's Nyquist frequency: seen aliased only
    assert not result["linear_fit_ok"]
    # (fitted in the top of the band, or missed: on a loaded machine the fit can land
    # elsewhere, and the other warning says it)
    said = [text for text in result["warnings"] if "not identified" in text and "Nyquist" in text]
    assert said, (result["warnings"], result["a0"], result["second_mode"], result["residuals"])
    assert f"# WARNING: {said[0]}\n" in (tmp_path / "gcs" / "stage.yaml").read_text()
    # every voltage the emulator got was accepted and inside the safety limits
    low, high = result["safety_limits_v"]
    assert log and all(r.accepted and low <= r.value <= high for r in log)


@pytest.mark.parametrize("mode_hz", [478.0, 350.0])
def test_a_mode_above_nyquist_is_said_whether_the_fit_lands_on_its_image_or_misses(mode_hz):
    """At a 1 kHz loop the 522 Hz mode comes back at its image (in the top fifth of the
    band) or not at all (a fit that misses): either way the warning names Nyquist."""
    a0 = (2 * math.pi * mode_hz) ** 2
    results = {"residuals": {"frf_relative_rms": 0.41}, "a0": a0,
               "excitation": {"multisine_hz": [20.0, 450.0]}}
    tool._add_warnings(results, np.arange(1001) / 1000.0, 1000.0)
    assert not results["linear_fit_ok"]
    assert any("not identified" in text and "Nyquist" in text for text in results["warnings"]), \
        results["warnings"]
