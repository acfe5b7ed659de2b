import math

import numpy as np
import pytest

from pea_stage.core.errors import ParameterError
from pea_stage.core.model import (
    NO_DISTURBANCE,
    SimulatedStage,
    StageModel,
    TrigDisturbance,
    ZohModel,
    expm,
)


def _rk4_fine(model, disturbance, x, v, u, duration, steps):
    h = duration / steps
    f = lambda x, v: (v, model.acceleration(x, v, u, disturbance(x, v)))  # noqa: E731
    for _ in range(steps):
        k1 = f(x, v)
        k2 = f(x + h / 2 * k1[0], v + h / 2 * k1[1])
        k3 = f(x + h / 2 * k2[0], v + h / 2 * k2[1])
        k4 = f(x + h * k3[0], v + h * k3[1])
        x += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return x, v


def test_published_model_facts():
    m = StageModel()
    assert m.natural_frequency_hz == pytest.approx(522.07, abs=0.01)
    assert m.damping_ratio == pytest.approx(0.028, abs=1e-4)
    assert m.static_gain == pytest.approx(5.461, abs=1e-3)


def test_expm_matches_eigendecomposition():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(3, 3)) * 4.0
    w, vecs = np.linalg.eig(a)
    expected = (vecs @ np.diag(np.exp(w)) @ np.linalg.inv(vecs)).real
    np.testing.assert_allclose(expm(a), expected, rtol=1e-10, atol=1e-12)


def test_zoh_static_gain_and_limit():
    zoh = ZohModel.of(StageModel(), 1.0)  # 1 s: the mode has died out
    # steady state under held u: x = b0/a0 u, v = 0
    assert zoh.gamma[0] / (1 - zoh.phi[0, 0]) == pytest.approx(StageModel().static_gain, rel=1e-6)


@pytest.mark.parametrize(("disturbance", "rel"), [(NO_DISTURBANCE, (1e-10, 1e-9)), (TrigDisturbance().scaled(100), (1e-7, 1e-4))])
def test_exact_plant_step_agrees_with_fine_integration(disturbance, rel):
    model = StageModel()
    period = 1e-4
    stage = SimulatedStage(model, period=period, substeps=8, disturbance=disturbance,
                           x0=3.0, v0=-50.0)
    x, v = 3.0, -50.0
    for u in (0.55, 0.56, 0.54, 0.6):  # near equilibrium at x = 3 µm
        xs, vs = stage.advance(u)
        x, v = _rk4_fine(model, disturbance, x, v, u, period, 2000)
        assert xs == pytest.approx(x, rel=rel[0], abs=1e-12)
        assert vs == pytest.approx(v, rel=rel[1], abs=1e-9)


def test_more_substeps_track_a_large_disturbance_more_closely():
    model, disturbance = StageModel(), TrigDisturbance().scaled(1e4)
    reference = _rk4_fine(model, disturbance, 3.0, -50.0, 0.55, 1e-4, 4000)
    errors = []
    for substeps in (1, 4, 16):
        stage = SimulatedStage(model, period=1e-4, substeps=substeps, disturbance=disturbance,
                               x0=3.0, v0=-50.0)
        errors.append(abs(stage.advance(0.55)[1] - reference[1]))
    assert errors[0] > errors[1] > errors[2]


def test_exact_step_long_horizon_without_disturbance_is_exact():
    model = StageModel()
    stage = SimulatedStage(model, period=1e-3, substeps=1, disturbance=NO_DISTURBANCE)
    for _ in range(2000):  # 2 s at 1 V: settles to the static gain
        x, v = stage.advance(1.0)
    assert x == pytest.approx(model.static_gain, rel=1e-9)
    assert abs(v) < 1e-6


def test_invalid_model_and_period_are_rejected():
    with pytest.raises(ParameterError, match=r"a0 = -1.0 is invalid: allowed a finite number > 0"):
        StageModel(a0=-1.0)
    with pytest.raises(ParameterError, match="period"):
        ZohModel.of(StageModel(), 0.0)
    with pytest.raises(ParameterError, match="substeps"):
        SimulatedStage(period=1e-4, substeps=0)


def test_disturbance_is_the_published_one():
    p = TrigDisturbance()
    assert p(0.0, 0.0) == pytest.approx(0.2)
    assert p(math.pi, math.pi / 2) == pytest.approx(-0.2 + 0.1)
    assert p.scaled(100)(0.0, math.pi / 2) == pytest.approx(20 + 10)
