"""The plant's safety layer (pea_stage/backends/safety.py): limits, slew, watchdog,
e-stop, faults, life cycle; and hypothesis properties over arbitrary streams."""

import math
from dataclasses import replace

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pea_stage.backends.base import BackendInfo, Measurement
from pea_stage.backends.safety import SafetyLayer
from pea_stage.backends.safety_config import (DIAGNOSTIC_LEVEL, SafetyConfig, SafetyStateError,
                                              State, effective_limits)
from pea_stage.core.errors import ParameterError

T = 1e-4  # 10 kHz
SLEW = 1e4  # V/s: 1 V per period


def device(u=(-math.inf, math.inf), p=(-math.inf, math.inf), name="dev") -> BackendInfo:
    return BackendInfo(name, u[0], u[1], p[0], p[1], 1e4, False)


def layer(**kw) -> SafetyLayer:
    dev = kw.pop("device", None)
    config = SafetyConfig(**{"period": T, "slew_rate": SLEW, **kw})
    return SafetyLayer(config, dev)


def run(s: SafetyLayer, t0: float, periods: int, command=None, position=None):
    """``periods`` loop periods from t0: measurement, command, output. Returns (t, us)."""
    us = []
    t = t0
    for _ in range(periods):
        t += T
        if position is not None:
            s.measurement(Measurement(position, math.nan, t), t)
        if command is not None:
            s.command(command, t)
        us.append(s.output(t))
    return t, us


# -- configuration ------------------------------------------------------------------------
@pytest.mark.parametrize("kw, match", [
    ({"period": 0.0}, "period = 0.0 is invalid: allowed a finite period > 0 s"),
    ({"period": T, "u_min": 5.0, "u_max": 5.0}, r"u_max = 5.0 is invalid: allowed > u_min = 5 V"),
    ({"period": T, "safe_voltage": 30.0}, r"safe_voltage = 30.0 .* within \[u_min, u_max\]"),
    ({"period": T, "slew_rate": 0.0}, "slew_rate = 0.0 is invalid: allowed a finite rate > 0"),
    ({"period": T, "slew_rate": math.inf}, "slew_rate = inf is invalid"),
    ({"period": T, "watchdog_periods": 0},
     "watchdog_periods = 0 is invalid: allowed an integer >= 1"),
    ({"period": T, "stuck_periods": 1}, r"stuck_periods = 1 is invalid: allowed 0 \(off\)"),
    ({"period": T, "max_speed": -1.0}, "max_speed = -1.0 is invalid"),
    ({"period": T, "u_min": math.nan}, "u_min = nan is invalid"),
    ({"period": T, "position_min": 10.0, "position_max": 0.0}, "position_max = 0.0 is invalid"),
])
def test_config_errors_say_expected_and_found(kw, match):
    with pytest.raises(ParameterError, match=match):
        SafetyConfig(**kw)


def test_limits_are_the_intersection_with_the_device():
    config = SafetyConfig(period=T, u_min=-5.0, u_max=20.0, position_min=-30.0)
    limits = effective_limits(config, device(u=(-2.0, 12.0), p=(0.0, 100.0)))
    assert (limits.u_min, limits.u_max, limits.position_min, limits.position_max) == \
        (-2.0, 12.0, 0.0, 100.0)
    with pytest.raises(ParameterError, match=r"overlapping the device 'amp'.s \[30, 40\] V"):
        effective_limits(config, device(u=(30.0, 40.0), name="amp"))
    with pytest.raises(ParameterError, match=r"safe_voltage = 0.0 .* effective limits \[2, 12\]"):
        effective_limits(config, device(u=(2.0, 12.0)))
    with pytest.raises(ParameterError, match="sensor range"):
        effective_limits(SafetyConfig(period=T, position_min=-30.0, position_max=150.0),
                         device(p=(200.0, 300.0)))


# -- commands: clamp, reject, slew ----------------------------------------------------------
def test_a_huge_command_is_clamped_and_slewed():
    s = layer(device=device(u=(-2.0, 12.0)))
    s.activate(0.0)
    _, us = run(s, 0.0, 20, command=1e300)
    assert max(us) == 12.0
    assert us[:3] == [1.0, 2.0, 3.0]  # 1 V per period
    assert all(b - a <= 1.0 + 1e-12 for a, b in zip([0.0] + us, us))
    assert s.counters["clamped"] == 20


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "5", [4.0], True])
def test_non_finite_commands_are_rejected_and_do_not_feed_the_watchdog(bad):
    s = layer(watchdog_periods=5)
    s.activate(0.0)
    t, us = run(s, 0.0, 3, command=4.0)
    assert us[-1] == 3.0
    t, us = run(s, t, 3, command=bad)
    assert s.counters["rejected"] == 3
    assert "not a finite voltage" in s.status().last_rejected
    assert us == [4.0, 4.0, 4.0]  # the last good command stays the target
    t, us = run(s, t, 3, command=bad)
    assert s.state is State.SAFE and "watchdog" in s.reason
    assert us[-1] < 4.0  # ramping to the safe voltage


def test_a_late_period_does_not_buy_a_bigger_step():
    s = layer(watchdog_periods=100)
    s.activate(0.0)
    s.command(20.0, 0.0)
    assert s.output(50 * T) == 1.0  # 50 periods late: still one period's step
    assert s.output(50 * T) == 1.0  # no time passed: no step
    assert s.output(50.5 * T) == pytest.approx(1.5)  # half a period: half a step


def test_a_burst_of_commands_keeps_the_last():
    s = layer()
    s.activate(0.0)
    for u in (10.0, -3.0, 0.5):
        s.command(u, 0.5 * T)
    assert s.output(T) == 0.5


# -- watchdog ----------------------------------------------------------------------------
def test_watchdog_ramps_to_safe_and_a_fresh_command_resumes_from_there():
    s = layer(watchdog_periods=10, safe_voltage=0.0)
    s.activate(0.0)
    t, us = run(s, 0.0, 15, command=15.0)
    assert us[-1] == 15.0
    t, us = run(s, t, 10)  # the controller stops
    assert s.state is State.ACTIVE and us[-1] == 15.0
    t, us = run(s, t, 1)
    assert s.state is State.SAFE
    assert "no fresh command" in s.reason and "limit 10 periods = 1 ms" in s.reason
    assert us == [14.0]
    t, us = run(s, t, 5)
    assert us == [13.0, 12.0, 11.0, 10.0, 9.0]
    t, us = run(s, t, 2, command=12.0)
    assert s.state is State.ACTIVE and "fresh command" in s.reason
    assert us == [10.0, 11.0]  # from the present output, not a jump
    assert s.counters["watchdog"] == 1


def test_watchdog_counts_from_activation_when_no_command_ever_came():
    s = layer(watchdog_periods=3)
    s.activate(1.0)
    run(s, 1.0, 3)
    assert s.state is State.ACTIVE
    run(s, 1.0 + 3 * T, 1)
    assert s.state is State.SAFE and "since activation" in s.reason


# -- e-stop and reset --------------------------------------------------------------------
def test_estop_latches_within_one_period_and_only_reset_resumes():
    s = layer(watchdog_periods=1000)
    s.activate(0.0)
    t, us = run(s, 0.0, 12, command=12.0)
    ok, message = s.estop(t, "operator")
    assert ok and "e-stop latched" in message and "reset to resume" in message
    assert s.state is State.ESTOP and s.reason == "operator"
    assert s.ramp_periods() == 12
    t, us = run(s, t, 12, command=12.0)  # the controller keeps commanding
    assert us[0] == 11.0 and us[-1] == 0.0 and s.at_safe
    assert s.state is State.ESTOP
    assert s.counters["ignored"] == 12
    assert s.estop(t) == (True, "already in e-stop (operator)")
    ok, message = s.reset(t)
    assert ok and "holding 0 V" in message
    assert s.state is State.ACTIVE and "reset (was estop: operator)" in s.reason
    t, us = run(s, t, 3)
    assert us == [0.0, 0.0, 0.0]  # the commands before the reset are not applied
    t, us = run(s, t, 2, command=12.0)
    assert us == [1.0, 2.0]
    assert s.reset(t) == (False, "nothing to reset: active (reset (was estop: operator); "
                                 "holding the present output until a new command)")


def test_reset_mid_ramp_holds_the_present_output():
    s = layer(watchdog_periods=1000)
    s.activate(0.0)
    t, _ = run(s, 0.0, 10, command=10.0)
    s.estop(t)
    t, us = run(s, t, 4, command=10.0)
    assert us[-1] == 6.0
    s.reset(t)
    t, us = run(s, t, 3)
    assert us == [6.0, 6.0, 6.0]


def test_the_estop_latch_survives_deactivation():
    s = layer()
    s.activate(0.0)
    s.estop(0.0)
    s.deactivate(T)
    assert s.state is State.INACTIVE and s.estop_latched
    assert s.activate(2 * T) is State.ESTOP and "reset() to resume" in s.reason
    assert s.reset(3 * T)[0] and s.state is State.ACTIVE
    s.deactivate(4 * T)
    assert s.reset(5 * T) == (False, "nothing to reset: inactive")
    s.estop(5 * T)
    assert s.state is State.INACTIVE and s.estop_latched
    assert s.reset(6 * T) == (True, "e-stop latch cleared (still inactive)")
    assert s.activate(7 * T) is State.ACTIVE


# -- life cycle ----------------------------------------------------------------------------
def test_deactivation_clears_the_pending_command_so_nothing_jumps_on_reactivation():
    s = layer(watchdog_periods=1000)
    with pytest.raises(SafetyStateError, match="activate\\(\\) needs the inactive state"):
        s.activate(0.0) and s.activate(0.0)
    t, us = run(s, 0.0, 8, command=8.0)
    assert us[-1] == 8.0
    s.deactivate(t, "controller gone")
    assert s.state is State.INACTIVE and s.reason == "controller gone"
    t, us = run(s, t, 3, command=8.0)  # commands while inactive are ignored
    assert us == [7.0, 6.0, 5.0]  # ramping to the safe voltage
    s.activate(t)
    assert s.u == 0.0  # the backend's activate applied the safe voltage
    t, us = run(s, t, 3)
    assert us == [0.0, 0.0, 0.0]  # 8 V was pending before: not applied
    t, us = run(s, t, 1, command=3.0)
    assert us == [1.0]


# -- measurements and faults -----------------------------------------------------------------
def test_bad_measurements_fault_and_good_ones_clear_it():
    s = layer(device=device(p=(0.0, 100.0)), watchdog_periods=1000, resume_periods=3,
              max_speed=1e5, jump_tolerance=0.01)
    s.activate(0.0)
    t, us = run(s, 0.0, 5, command=5.0, position=50.0)
    assert us[-1] == 5.0
    assert not s.measurement(Measurement(math.nan), t)
    assert s.state is State.FAULT and "not finite" in s.reason
    t, us = run(s, t, 2, command=5.0, position=50.0)
    assert s.state is State.FAULT and us == [4.0, 3.0]
    t, us = run(s, t, 2, position=50.0)  # the 3rd good one clears it
    assert s.state is State.ACTIVE and "fault cleared after 3 good measurements" in s.reason
    assert us == [3.0, 3.0]  # holds the present output: the commands during the fault are stale
    t, us = run(s, t, 1, command=5.0, position=50.0)  # a command after the clearance
    assert us == [4.0]
    s.measurement(Measurement(150.0, math.nan, t), t)
    assert "position 150 µm outside the sensor range [0, 100] µm" in s.reason
    assert s.counters["faults"] == 2


def test_an_implausible_jump_is_a_fault():
    s = layer(max_speed=1e5, jump_tolerance=0.01, watchdog_periods=1000)
    s.activate(0.0)
    assert s.measurement(Measurement(10.0, math.nan, T), T)
    assert s.measurement(Measurement(20.0, math.nan, 2 * T), 2 * T)  # 1e5 µm/s × 0.1 ms
    assert not s.measurement(Measurement(40.0, math.nan, 3 * T), 3 * T)
    assert s.state is State.FAULT and "implausible jump: +20 µm in 0.1 ms" in s.reason


def test_a_stuck_sensor_is_a_fault_and_latches_without_auto_resume():
    s = layer(stuck_periods=4, auto_resume=False, resume_periods=1, watchdog_periods=1000)
    s.activate(0.0)
    for k, x in enumerate([1.0, 1.1, 1.2, 1.2, 1.2]):
        assert s.measurement(Measurement(x, math.nan, k * T), k * T)
    assert not s.measurement(Measurement(1.2, math.nan, 5 * T), 5 * T)
    assert s.state is State.FAULT and "sensor stuck" in s.reason and "4 readings" in s.reason
    s.measurement(Measurement(1.3, math.nan, 6 * T), 6 * T)
    assert s.state is State.FAULT  # auto_resume off: needs a reset
    assert s.reset(7 * T)[0] and s.state is State.ACTIVE


def test_a_backend_fault_and_a_measurement_timeout():
    s = layer(measurement_timeout_periods=5, watchdog_periods=1000, resume_periods=2)
    s.activate(0.0)
    t, _ = run(s, 0.0, 4, command=4.0, position=1.0)
    s.fault("backend: connection lost (code 7)", t)
    assert s.state is State.FAULT and s.status().last_fault.endswith("(code 7)")
    assert s.status().level == 2 and DIAGNOSTIC_LEVEL[State.SAFE] == 1
    t, _ = run(s, t, 2, command=4.0, position=1.0)
    assert s.state is State.ACTIVE
    t, us = run(s, t, 6, command=4.0)  # no measurements any more
    assert s.state is State.FAULT and "no measurement for 0.6 ms (limit 5 periods" in s.reason


# -- reporting ------------------------------------------------------------------------------
def test_every_transition_has_a_reason_and_status_has_what_diagnostics_needs():
    seen = []
    s = SafetyLayer(SafetyConfig(period=T, slew_rate=SLEW, watchdog_periods=2),
                    on_transition=seen.append)
    s.activate(0.0)
    run(s, 0.0, 4)
    s.estop(5 * T)
    s.reset(6 * T)
    s.deactivate(7 * T)
    states = [(tr.old, tr.new) for tr in s.take_transitions()]
    assert states == [(State.INACTIVE, State.ACTIVE), (State.ACTIVE, State.SAFE),
                      (State.SAFE, State.ESTOP), (State.ESTOP, State.ACTIVE),
                      (State.ACTIVE, State.INACTIVE)]
    assert all(tr.reason for tr in seen) and len(seen) == 5
    assert s.take_transitions() == []
    pairs = dict(s.status().key_values())
    assert pairs["state"] == "inactive" and pairs["estops"] == "1"
    assert pairs["u_max_V"] == "20" and pairs["slew_rate_V_per_s"] == "10000"


def test_step_and_time_checks():
    s = layer()
    s.activate(0.0)
    decision = s.step(T, command=3.0, measurement=Measurement(0.0))
    assert decision == (1.0, State.ACTIVE, "activated")
    with pytest.raises(ParameterError, match="now = nan is invalid"):
        s.output(math.nan)


# -- properties ----------------------------------------------------------------------------
finite_or_not = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                          st.floats(-1e3, 1e3), st.sampled_from([1e308, -1e308, 0.0]))
event = st.one_of(
    st.tuples(st.just("command"), finite_or_not),
    st.tuples(st.just("burst"), st.lists(finite_or_not, min_size=2, max_size=20)),
    st.tuples(st.just("gap"), st.one_of(st.integers(1, 4), st.integers(1, 60))),
    st.tuples(st.just("late"), st.floats(0.0, 3.0)),  # the next output Δt periods late
    st.tuples(st.just("measure"), st.one_of(st.floats(allow_nan=True), st.floats(-50, 150))),
    st.tuples(st.just("estop"), st.none()),
    st.tuples(st.just("reset"), st.none()),
    st.tuples(st.just("fault"), st.none()),
    st.tuples(st.just("cycle"), st.none()),  # deactivate then activate
)


@st.composite
def setups(draw):
    lo = draw(st.floats(-100, 50))
    hi = draw(st.floats(lo + 0.1, lo + 200))
    d_lo = draw(st.one_of(st.just(-math.inf), st.floats(lo - 50, hi - 0.05)))
    d_hi = draw(st.one_of(st.just(math.inf), st.floats(max(d_lo, lo) + 0.05, hi + 50)))
    e_lo, e_hi = max(lo, d_lo), min(hi, d_hi)
    safe = draw(st.floats(e_lo, e_hi))
    period = draw(st.sampled_from([1e-4, 1e-3, 2.5e-4]))
    # slew: the full range in 1..500 periods, or any rate
    slew = draw(st.one_of(st.integers(1, 500).map(lambda n: (hi - lo) / (n * period)),
                          st.floats(1.0, 1e6)))
    config = SafetyConfig(period=period, u_min=lo, u_max=hi, safe_voltage=safe,
                          slew_rate=slew,
                          watchdog_periods=draw(st.integers(1, 20)),
                          position_min=-25.0, position_max=125.0,
                          max_speed=draw(st.one_of(st.none(), st.floats(1.0, 1e6))),
                          resume_periods=draw(st.integers(1, 5)))
    return config, device(u=(d_lo, d_hi))


def drive(s: SafetyLayer, events, t: float, outputs: list) -> float:
    period = s.config.period
    for kind, value in events:
        if kind == "command":
            s.command(value, t)
        elif kind == "burst":
            for i, u in enumerate(value):
                s.command(u, t + i * period / len(value))
        elif kind == "gap":
            t += value * period
        elif kind == "late":
            t += value * period
            outputs.append((t, s.output(t)))
            continue
        elif kind == "measure":
            s.measurement(Measurement(value, math.nan, t), t)
        elif kind == "estop":
            s.estop(t)
        elif kind == "reset":
            s.reset(t)
        elif kind == "fault":
            s.fault("injected", t)
        elif kind == "cycle":  # the node's deactivation: ramp down, then re-activate
            s.deactivate(t)
            for _ in range(s.ramp_periods() + 1):
                t += period
                outputs.append((t, s.output(t)))
            assert s.at_safe
            s.activate(t)
        t += period
        outputs.append((t, s.output(t)))
    return t


def assert_limits_and_slew(s: SafetyLayer, outputs):
    limits, slew, period = s.limits, s.config.slew_rate, s.config.period
    previous = None
    for t, u in outputs:
        assert limits.u_min <= u <= limits.u_max
        if previous is not None:
            allowed = slew * min(t - previous[0], period)
            assert abs(u - previous[1]) <= allowed * (1 + 1e-9) + 1e-12 * max(1.0, abs(u))
        previous = (t, u)


PROPERTY = settings(max_examples=100, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
WIDE = settings(PROPERTY, max_examples=250)


@WIDE
@given(setups(), st.lists(event, max_size=80))
def test_property_never_outside_the_limits_nor_faster_than_the_slew(setup, events):
    config, dev = setup
    s = SafetyLayer(config, dev)
    outputs = [(0.0, s.output(0.0))]
    s.activate(0.0)
    drive(s, events, 0.0, outputs)
    assert_limits_and_slew(s, outputs)


@PROPERTY
@given(setups(), st.lists(event, max_size=40), st.lists(finite_or_not, max_size=30))
def test_property_estop_reaches_the_safe_voltage_within_the_ramp_time(setup, events, later):
    config, dev = setup
    s = SafetyLayer(config, dev)
    s.activate(0.0)
    outputs = [(0.0, s.output(0.0))]
    t = drive(s, [e for e in events if e[0] not in ("reset", "cycle")], 0.0, outputs)
    s.estop(t)
    ramp = s.ramp_periods()
    assert ramp <= math.ceil(abs(s.u - s.limits.safe_voltage) / (config.slew_rate *
                                                                 config.period)) + 1
    for k in range(ramp + len(later) + 1):
        if k < len(later):
            s.command(later[k], t + 0.5 * config.period)  # the controller goes on
        t += config.period
        outputs.append((t, s.output(t)))
        assert s.state is State.ESTOP
        if k + 1 >= ramp:
            assert s.u == s.limits.safe_voltage, (k, ramp)
    assert_limits_and_slew(s, outputs)


@PROPERTY
@given(setups(), st.lists(event, max_size=40), st.integers(0, 30), finite_or_not,
       st.floats(-1e3, 1e3))
def test_property_after_reset_the_output_starts_from_the_present_output(
        setup, events, periods, stale, fresh):
    config, dev = setup
    config = replace(config, watchdog_periods=max(config.watchdog_periods, 5))
    s = SafetyLayer(config, dev)
    s.activate(0.0)
    outputs = [(0.0, s.output(0.0))]
    t = drive(s, [e for e in events if e[0] != "cycle"], 0.0, outputs)
    s.estop(t)
    for _ in range(periods):
        t += config.period
        s.command(stale, t)
        outputs.append((t, s.output(t)))
    held = s.u
    t += config.period
    s.command(stale, t)
    assert s.reset(t)[0]
    for _ in range(3):  # no new command: the stale one is not applied (watchdog >= 5)
        t += config.period
        outputs.append((t, s.output(t)))
        assert s.u == held
    t += config.period
    s.command(fresh, t)
    outputs.append((t, s.output(t)))
    target = min(max(fresh, s.limits.u_min), s.limits.u_max)
    step = config.slew_rate * config.period
    assert abs(s.u - held) <= step * (1 + 1e-9) + 1e-12
    assert abs(s.u - target) <= abs(held - target) + 1e-12
    assert_limits_and_slew(s, outputs)
