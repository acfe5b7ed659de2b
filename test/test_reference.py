import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pea_stage.core.errors import ParameterError
from pea_stage.core.reference import (
    SineSumReference,
    StepReference,
    StepSeriesReference,
    TriangleReference,
    published_complex,
)


@given(st.floats(min_value=0.01, max_value=15.0))
def test_complex_derivatives_match_finite_differences(t):
    ref = published_complex()
    h = 1e-5
    before, now, after = ref.sample(t - h), ref.sample(t), ref.sample(t + h)
    assert now.velocity == pytest.approx((after.position - before.position) / (2 * h), rel=1e-5, abs=1e-4)
    assert now.acceleration == pytest.approx((after.velocity - before.velocity) / (2 * h), rel=1e-5, abs=1e-2)


def test_complex_is_the_published_signal():
    ref = published_complex()
    t = 0.37
    expected = 12 * math.sin(2 * math.pi * 0.5 * t) + 6 * math.sin(10 * math.pi * 0.5 * t) + math.sin(9 * math.pi * t)
    assert ref.sample(t).position == pytest.approx(expected, rel=1e-12)
    assert ref.sample(0.0).velocity == pytest.approx(51 * math.pi)
    values = [ref.sample(k * 1e-3).position for k in range(16000)]
    assert max(values) - min(values) == pytest.approx(38.0, abs=0.01)


def test_step_and_series():
    step = StepReference(10.0, t_step=1.0)
    assert step.sample(0.999).position == 0.0 and step.sample(1.0).position == 10.0
    assert step.sample(5.0).velocity == 0.0
    series = StepSeriesReference((1.0, 5.0, 2.0), dwell=2.0)
    assert [series.sample(t).position for t in (0.0, 1.99, 2.0, 5.9, 100.0)] == [1, 1, 5, 2, 2]
    assert series.duration == 6.0 and series.step_times == (0.0, 2.0, 4.0)


def test_triangle():
    tri = TriangleReference(0.0, 10.0, 1.0)
    assert tri.sample(0.25) == (5.0, 20.0, 0.0)
    assert tri.sample(0.5).position == pytest.approx(10.0)
    assert tri.sample(0.75) == pytest.approx((5.0, -20.0, 0.0))


def test_invalid_references_are_rejected():
    with pytest.raises(ParameterError, match="levels"):
        StepSeriesReference(())
    with pytest.raises(ParameterError, match="frequencies_hz"):
        SineSumReference((1.0, 2.0), (1.0,))
    with pytest.raises(ParameterError, match="high"):
        TriangleReference(5.0, 1.0, 1.0)
    with pytest.raises(ParameterError, match="amplitude = nan"):
        StepReference(float("nan"))
