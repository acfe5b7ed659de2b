"""The simulated stage as a backend (pea_stage/backends/sim.py): life cycle, limits and
rate it reports, and the same numbers as the stages it wraps."""

import math

import pytest
from reference_stage import SimulatedBackend

from pea_stage.backends.errors import BackendError, BackendFault, BackendUnavailable
from pea_stage.backends.safety import SafetyLayer
from pea_stage.backends.safety_config import SafetyConfig
from pea_stage.backends.sim import SimBackend
from pea_stage.core.errors import ParameterError
from pea_stage.core.model import SimulatedStage, StageModel, TrigDisturbance
from pea_stage.stages import load_stage

RATE = 10000.0
T = 1.0 / RATE


def voltages(n):
    return [5.0 * math.sin(0.01 * k) + 3.0 for k in range(n)]


def test_nominal_reports_its_rate_and_no_limits_and_matches_simulated_stage():
    backend = SimBackend(rate_hz=RATE, x0=1.0, start_time=2.0)
    info = backend.configure()
    assert info.name == "sim" and info.max_rate_hz == RATE and info.measures_velocity
    assert (info.u_min, info.u_max) == (-math.inf, math.inf)
    assert "nominal" in info.description
    backend.activate()
    stage = SimulatedStage(StageModel(), period=T, substeps=2, disturbance=TrigDisturbance(),
                           x0=1.0)
    node_backend = SimulatedBackend(StageModel(), period=T, substeps=2,
                                    disturbance=TrigDisturbance(), x0=1.0)
    for k, u in enumerate(voltages(500)):
        backend.write(u)
        backend.advance(T)
        x, v = stage.advance(u)
        node_backend.apply(u)
        node_backend.advance(T)
        m = backend.read()
        assert (m.position, m.velocity) == (x, v) == node_backend.read()
        assert m.stamp == pytest.approx(2.0 + (k + 1) * T, abs=1e-12)


def test_a_preset_reports_the_drive_and_sensor_limits_and_only_the_position():
    backend = SimBackend(stage="realistic", rate_hz=RATE)
    info = backend.configure()
    assert (info.u_min, info.u_max) == (-4.0, 20.0)  # amplifier limits within the DAC range
    assert (info.position_min, info.position_max) == (-25.0, 125.0)
    assert not info.measures_velocity and "realistic" in info.description
    stage = load_stage("realistic").build(StageModel(), period=T, substeps=2)
    backend.activate()
    for u in voltages(300):
        backend.write(u)
        backend.advance(T)
        stage.advance(u)
        m = backend.read()
        assert m.position == stage.measure() and math.isnan(m.velocity)
    assert backend.true_state() == (stage.x, stage.v)
    assert backend.true_state()[0] != backend.read().position  # noise + ADC


def test_life_cycle_and_refusals():
    backend = SimBackend(rate_hz=RATE, safe_voltage=1.5)
    with pytest.raises(BackendError, match="read\\(\\) needs a configured backend, state is "
                                           "unconfigured"):
        backend.read()
    backend.configure()
    with pytest.raises(BackendError, match="write\\(\\) needs the active state, found inactive"):
        backend.write(1.0)
    backend.activate()
    assert backend.u == 1.5  # activation applies the safe voltage
    backend.write(7.0)
    with pytest.raises(BackendFault, match="refused u = nan: not a finite voltage"):
        backend.write(math.nan)
    assert backend.u == 7.0
    backend.deactivate()
    assert backend.u == 1.5 and backend.state == "inactive"
    backend.advance(3 * T)  # time goes on while inactive
    assert backend.read().stamp == pytest.approx(3 * T)
    assert backend.on_error(BackendFault("x")) and backend.state == "inactive"
    backend.shutdown()
    backend.shutdown()
    with pytest.raises(BackendError, match="shut down"):
        backend.read()
    with pytest.raises(BackendError, match="after shutdown"):
        backend.configure()


def test_a_preset_refuses_voltages_outside_its_drive():
    backend = SimBackend(stage="realistic", rate_hz=RATE)
    backend.configure()
    backend.activate()
    with pytest.raises(BackendFault, match=r"refused u = 25 V outside the stage's limits "
                                           r"\[-4, 20\] V"):
        backend.write(25.0)


def test_advance_carries_fractions_of_a_period():
    backend = SimBackend(rate_hz=RATE)
    backend.configure()
    backend.activate()
    backend.write(10.0)
    for _ in range(10):
        backend.advance(0.25 * T)
    assert backend.read().stamp == pytest.approx(2 * T)
    with pytest.raises(ParameterError, match="dt = -1.0 is invalid"):
        backend.advance(-1.0)


def test_bad_options_are_clear():
    with pytest.raises(ParameterError, match="rate_hz = 0 is invalid: allowed a finite rate > 0"):
        SimBackend(rate_hz=0)
    with pytest.raises(BackendUnavailable, match="sim: unknown stage 'nope': expected a YAML "
                                                 "path or one of .*realistic"):
        SimBackend(stage="nope").configure()
    with pytest.raises(ParameterError, match=r"safe_voltage = 30.0 .* \[-4, 20\] V"):
        SimBackend(stage="realistic", safe_voltage=30.0).configure()


def test_behind_the_safety_layer_a_step_settles_at_the_static_gain():
    backend = SimBackend(rate_hz=RATE)
    info = backend.configure()
    safety = SafetyLayer(SafetyConfig(period=T, u_min=-5.0, u_max=20.0, slew_rate=1e4), info)
    backend.activate()
    safety.activate(0.0)
    t = 0.0
    for _ in range(3000):  # 0.3 s
        t += T
        safety.measurement(backend.read(), t)
        safety.command(50.0, t)  # clamped to 20 V, slewed at 1 V per period
        backend.write(safety.output(t))
        backend.advance(T)
    assert backend.u == 20.0
    assert backend.read().position == pytest.approx(20.0 * StageModel().static_gain, rel=1e-3)
