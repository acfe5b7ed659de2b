"""The benchmark's robust law as identify configures it on each stage."""

import pytest

from pea_stage.analysis import benchmark as bm
from pea_stage.stages import load_stage
from pea_stage.tools.law_presets import law_spec


@pytest.mark.parametrize("stage, delay, notch", [
    ("realistic", None, None),
    ("realistic_delay_3", 3.0, None),
    ("realistic_delay_1p5", 1.5, None),
    ("realistic_mode2_series_1p5k", None, 1500.0),
    ("realistic_mode2", None, 2000.0),
])
def test_the_robust_law_gets_the_stages_delay_and_notch(stage, delay, notch):
    spec = law_spec("robust_ntsmc", 10_000.0)
    staged = bm.known_parts(spec, load_stage(stage))
    if delay is None and notch is None:
        assert staged is spec
        return
    assert staged.gains.get("delay_samples", 0.0) == (delay or 0.0)
    assert staged.gains.get("notch_hz", 0.0) == (notch or 0.0)
    assert "with" in staged.source  # the report names the change


def test_the_baselines_and_the_quasi_static_law_are_left_alone():
    series = load_stage("realistic_mode2_series")
    pid = law_spec("pid_ff", 10_000.0)
    assert bm.known_parts(pid, load_stage("realistic_delay_3")) is pid
    slow = bm.known_parts(law_spec("robust_ntsmc", 1_000.0), series)
    assert slow.gains.get("notch_hz", 0.0) == 0.0  # 1.8 kHz: above a 1 kHz loop's reach
    delayed = bm.known_parts(law_spec("robust_ntsmc", 1_000.0), load_stage("realistic_delay"))
    assert delayed.gains["delay_samples"] == 1.0


def test_a_delay_the_spec_already_sets_is_kept():
    spec = bm.robust_variant(law_spec("robust_ntsmc", 10_000.0), delay_samples=2.0)
    assert bm.known_parts(spec, load_stage("realistic_delay_3")).gains["delay_samples"] == 2.0
