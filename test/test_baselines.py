"""make_baseline: the baselines by name from a mapping of gains (the params files of
config/controller)."""

import math
from pathlib import Path

import pytest

from pea_stage.core.baselines import BASELINE_LAWS, make_baseline
from pea_stage.core.damping import IrcPi
from pea_stage.core.errors import ParameterError
from pea_stage.core.reference import ReferenceSample
from pea_stage.core.sign_smc import SignSmc
from pea_stage.presets import law_gains

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", sorted(BASELINE_LAWS))
def test_every_baseline_runs_from_the_position_alone(name):
    law = make_baseline(name, period=1e-4)
    for k in range(20):
        u = law.update(0.01 * k, math.nan, ReferenceSample(1.0, 0.0, 0.0))
        assert math.isfinite(u) and -4.0 <= u <= 20.0


def test_gains_from_a_mapping_and_errors():
    law = make_baseline("irc_pi", {"ki": 50, "kp": 0.1}, period=1e-4)
    assert isinstance(law, IrcPi) and law.gains.ki == 50.0 and law.gains.kp == 0.1
    with pytest.raises(ParameterError, match="one of pid_ff, irc_pi, sign_smc"):
        make_baseline("lqr", period=1e-4)
    with pytest.raises(ParameterError, match="a gain of SignSmcGains"):
        make_baseline("sign_smc", {"K": 1.0}, period=1e-4)


def test_the_slew_limit_goes_to_the_sign_smc_only():
    smc = make_baseline("sign_smc", {"k_switch": 3.0}, period=1e-4, slew_rate=1e4)
    assert isinstance(smc, SignSmc) and smc.max_step == pytest.approx(1.0)
    first = smc.update(0.0, math.nan, ReferenceSample(10.0, 0.0, 0.0))
    assert first == pytest.approx(1.0)  # from 0 V, at most 1 V in one period
    assert make_baseline("pid_ff", period=1e-4, slew_rate=1e4).update(
        0.0, math.nan, ReferenceSample(10.0, 0.0, 0.0)) > 1.0


@pytest.mark.parametrize("law", sorted(BASELINE_LAWS))
@pytest.mark.parametrize("rate_hz", [10_000.0, 1_000.0])
def test_the_tuned_gains_build(law, rate_hz):
    gains, path = law_gains(law, rate_hz)
    assert path.name == f"{law}_{int(rate_hz) // 1000}khz.yaml"
    built = make_baseline(law, gains, period=1.0 / rate_hz)
    assert built.period == pytest.approx(1.0 / rate_hz)
    assert {name: getattr(built.gains, name) for name in gains} == gains
