"""pea_stage.core.laws: every controller law built from the parameter table, the
position-only laws beside the velocity ones, and the errors that name the parameter."""

import math

import pytest

from pea_stage.core.baselines import make_baseline
from pea_stage.core.damping import IrcPi
from pea_stage.core.errors import ParameterError
from pea_stage.core.model import StageModel
from pea_stage.core.position_pid import PositionPid
from pea_stage.core.reference import ReferenceSample
from pea_stage.core.robust_ntsmc import RobustDesign, RobustNtsmc
from pea_stage.core.sign_smc import SignSmc
from pea_stage.core.laws import (LAW_NAMES, POSITION_ONLY_LAWS, ROBUST_NAMES, build_law,
                                  elapsed_aware, needs_velocity, velocity_refusal)
from pea_stage.core.laws import LAW_NAMES as CONTROLLER_LAWS
from pea_stage.params import defaults, specs
from pea_stage.presets import law_gains

REFERENCE = ReferenceSample(2.0, 0.0, 0.0)


def config(**changes):
    return defaults("controller") | {k.replace("__", "."): v for k, v in changes.items()}


@pytest.mark.parametrize("law, kind", [("robust_ntsmc", RobustNtsmc), ("pid_ff", PositionPid),
                                       ("irc_pi", IrcPi), ("sign_smc", SignSmc)])
def test_each_position_only_law_is_built_from_the_defaults_and_runs_on_position_alone(law, kind):
    controller = build_law(config(law=law))
    assert type(controller) is kind
    assert not needs_velocity(config(law=law))
    outputs = [controller.update(1.0 + 1e-3 * k, math.nan, REFERENCE) for k in range(50)]
    assert all(math.isfinite(u) and -5.0 <= u <= 20.0 for u in outputs)
    assert math.isfinite(controller.sliding_variable)


def test_the_robust_defaults_are_the_committed_10khz_design():
    controller = build_law(config(law="robust_ntsmc"))
    assert controller.design == RobustDesign(**law_gains("robust_ntsmc", 10_000.0)[0])
    assert controller.period == pytest.approx(1e-4)
    assert (controller.u_min, controller.u_max) == (-5.0, 20.0)
    assert controller.max_step == math.inf  # slew_rate 0: no limit
    # every field of the design is a parameter, once
    robust = sorted(n for n in specs("controller") if n.startswith("robust."))
    assert robust == sorted(f"robust.{n}" for n in ROBUST_NAMES)


def test_the_law_gets_the_limits_and_slew_of_the_node_parameters():
    controller = build_law(config(law="robust_ntsmc", u_min=-4.0, slew_rate=1e4))
    assert (controller.u_min, controller.u_max) == (-4.0, 20.0)
    assert controller.max_step == pytest.approx(1.0)  # 1e4 V/s × 1e-4 s
    smc = build_law(config(law="sign_smc", slew_rate=1e4))
    assert smc.max_step == pytest.approx(1.0)
    # the same law as the core's own builder with the same gains
    reference = make_baseline("sign_smc", law_gains("sign_smc", 10_000.0)[0], period=1e-4,
                              model=StageModel(), u_min=-5.0, u_max=20.0, slew_rate=1e4)
    ys = [0.1 * math.sin(k / 7.0) for k in range(200)]
    assert [smc.update(y, math.nan, REFERENCE) for y in ys] == \
        [reference.update(y, math.nan, REFERENCE) for y in ys]


def test_the_robust_law_of_the_node_equals_the_core_law_it_names():
    design = RobustDesign(control_bandwidth_hz=200.0, damping=1.5, observer_bandwidth_hz=400.0,
                          extended_states=1, b0_scale=1.2)
    changes = {f"robust.{n}": getattr(design, n) for n in ROBUST_NAMES}
    node_law = build_law(defaults("controller") | {"law": "robust_ntsmc", **changes})
    core_law = RobustNtsmc(design, StageModel(), period=1e-4, u_min=-5.0, u_max=20.0)
    ys = [2.0 * (1.0 - math.exp(-k / 30.0)) for k in range(300)]
    assert [node_law.update(y, math.nan, REFERENCE) for y in ys] == \
        [core_law.update(y, math.nan, REFERENCE) for y in ys]


@pytest.mark.parametrize("changes, name, text", [
    ({"law": "robust_ntsmc", "robust.discretisation": "quasi_static"},
     "robust.observer_bandwidth_hz", "<= 29.0 Hz with the quasi-static"),
    ({"law": "robust_ntsmc", "rate_hz": 1000.0, "robust.observer_bandwidth_hz": 600.0},
     "robust.observer_bandwidth_hz", "below the Nyquist frequency 500 Hz"),
    ({"law": "robust_ntsmc", "robust.notch_hz": 4600.0}, "robust.notch_hz",
     "< 4500 Hz at 10000 Hz"),
    ({"law": "robust_ntsmc", "robust.exponent_n": 1.2}, "robust.exponent_n", "0 < N <= 1"),
    ({"law": "robust_ntsmc", "robust.extended_states": 3}, "robust.extended_states", "1 or 2"),
    ({"law": "pid_ff", "rate_hz": 1000.0, "pid_ff.derivative_cutoff_hz": 1459.0},
     "pid_ff.derivative_cutoff_hz",
     "below the Nyquist frequency 500 Hz"),
    ({"law": "pid_ff", "pid_ff.ki": -1.0}, "pid_ff.ki", ">= 0"),
    ({"law": "irc_pi", "irc_pi.feedthrough": 5.0}, "irc_pi.feedthrough",
     "> the static gain b0/a0 = 5.461"),
    ({"law": "sign_smc", "sign_smc.lam": 0.0}, "sign_smc.lam", "> 0"),
    ({"law": "sign_smc", "rate_hz": 400.0}, "sign_smc.observer_bandwidth_hz",
     "below the Nyquist frequency 200 Hz"),
    ({"law": "irc_pi", "u_min": 21.0}, "u_max", "> u_min = 21.0"),
])
def test_an_invalid_gain_names_its_parameter(changes, name, text):
    with pytest.raises(ParameterError, match=text) as error:
        build_law(defaults("controller") | changes)
    assert error.value.name == name
    assert str(error.value).startswith(f"{name} = ")


def test_which_laws_need_a_measured_velocity():
    assert set(CONTROLLER_LAWS) == {"ntsmc", "ntsmc_1khz", "pid", *POSITION_ONLY_LAWS}
    assert needs_velocity(config(law="ntsmc")) and needs_velocity(config(law="ntsmc_1khz"))
    # pid uses x' only through kd (its default kd = 0 ignores it)
    assert not needs_velocity(config(law="pid"))
    assert needs_velocity(config(law="pid", pid__kd=1e-4))
    for law in POSITION_ONLY_LAWS:
        assert not needs_velocity(config(law=law, pid__kd=1e-4))


def test_the_refusal_names_the_law_and_the_fix():
    text = velocity_refusal("ntsmc")
    assert text == ("law ntsmc needs a measured velocity; measured_state carries position "
                    "only (a position-only plant): use law robust_ntsmc, pid_ff, irc_pi or "
                    "sign_smc")
    assert "pid.kd" in velocity_refusal("pid") and "\n" not in velocity_refusal("pid")


def test_pid_with_kd_zero_ignores_the_velocity_it_is_given():
    """The node passes v = 0 to pid (kd = 0) on a position-only measurement: the same
    output as with any measured velocity (0 × NaN would be NaN, so it must not be NaN)."""
    a, b = build_law(config(law="pid")), build_law(config(law="pid"))
    ys = [0.01 * k for k in range(100)]
    assert [a.update(y, 0.0, REFERENCE) for y in ys] == \
        [b.update(y, 123.0, REFERENCE) for y in ys]


@pytest.mark.parametrize("law", LAW_NAMES)
def test_the_registry_says_which_laws_take_the_elapsed_time(law):
    """elapsed_aware in the registry is what the law's update accepts: a dt argument."""
    import inspect
    update = inspect.signature(build_law(config(law=law)).update)
    assert ("dt" in update.parameters) is elapsed_aware(law)
    assert elapsed_aware("pid") and elapsed_aware("ntsmc_1khz") and not elapsed_aware("ntsmc")
