import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pea_stage.core.errors import ShapeError
from pea_stage.core.metrics import step_metrics, tracking_metrics


@given(st.floats(min_value=0.01, max_value=2.0), st.floats(min_value=-50, max_value=50).filter(lambda a: abs(a) > 0.1))
def test_first_order_step(tau, amplitude):
    t = np.linspace(0.0, 12 * tau, 60001)
    y = amplitude * (1 - np.exp(-t / tau))
    m = step_metrics(t, y, initial=0.0, final=amplitude)
    dt = t[1] - t[0]
    assert m.rise_time == pytest.approx(tau * math.log(9), abs=2 * dt)
    assert m.settling_time == pytest.approx(tau * math.log(50), abs=2 * dt)
    assert m.overshoot_pct == 0.0


def test_underdamped_second_order_overshoot_and_settling_band():
    zeta, wn = 0.3, 10.0
    t = np.linspace(0, 10, 200001)
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    m = step_metrics(t, y, initial=0.0, final=1.0)
    assert m.overshoot_pct == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), rel=1e-4)
    wider = step_metrics(t, y, initial=0.0, final=1.0, band=0.05)
    assert wider.settling_time < m.settling_time
    # after the settling time the response stays in the band
    assert np.all(np.abs(y[t > m.settling_time + 1e-4] - 1) <= 0.02)


def test_step_at_a_later_time_and_downward_step():
    t = np.linspace(0, 10, 10001)
    y = np.where(t < 2, 5.0, 5.0 - 3.0 * (1 - np.exp(-(t - 2))))
    m = step_metrics(t, y, initial=5.0, final=2.0, t_step=2.0)
    assert m.rise_time == pytest.approx(math.log(9), abs=2e-3)
    assert m.settling_time == pytest.approx(math.log(50), abs=2e-3)


def test_never_settled_is_nan():
    t = np.linspace(0, 1, 101)
    m = step_metrics(t, t * 0.5, initial=0.0, final=1.0)
    assert math.isnan(m.settling_time) and math.isnan(m.rise_time)


def test_tracking_metrics_of_a_known_error():
    t = np.linspace(0, 2, 200001)
    reference = 19 * np.sin(2 * np.pi * t)  # 38 peak to peak
    y = reference + 0.5 * np.sin(2 * np.pi * 5 * t)
    m = tracking_metrics(t, y, reference)
    assert m.peak_to_peak == pytest.approx(38.0, rel=1e-6)
    assert m.max_error == pytest.approx(0.5, rel=1e-6)
    assert m.rmse == pytest.approx(0.5 / math.sqrt(2), rel=1e-4)
    assert m.mae == pytest.approx(0.5 * 2 / math.pi, rel=1e-4)
    assert m.rmse_pct == pytest.approx(100 * m.rmse / 38.0, rel=1e-4)
    windowed = tracking_metrics(t, y, reference, t_start=0.5, t_end=1.5)
    assert windowed.t_start == pytest.approx(0.5, abs=1e-4)
    assert windowed.t_end == pytest.approx(1.5, abs=1e-4)


def test_shape_errors_say_expected_and_found():
    with pytest.raises(ShapeError, match=r"expected a signal of shape \(3,\) like t, found \(2,\)"):
        tracking_metrics([0, 1, 2], [0, 1], [0, 1, 2])
    with pytest.raises(ShapeError, match="strictly increasing"):
        step_metrics([0, 2, 1], [0, 1, 1], initial=0, final=1)
    with pytest.raises(ShapeError, match="no samples in the window"):
        tracking_metrics([0, 1, 2], [0, 1, 2], [0, 2, 4], t_start=5)
    with pytest.raises(ShapeError, match="final != initial"):
        step_metrics([0, 1], [0, 1], initial=1, final=1)
