"""The session's quick reproduction's 10 µm thesis step through plant, controller and
trajectory in lockstep (conftest.py) = the offline loop, sample by sample.

The controller's samples.csv is compared with pea_stage.core.simulate.simulate_sampled
on the same plant, law and reference.
"""

import math

import numpy as np
import pytest

from nodes_support import PERIOD, load_samples, relative
from pea_stage.core.gains import THESIS
from pea_stage.core.metrics import step_metrics
from pea_stage.core.ntsmc import SampledNtsmc
from pea_stage.core.reference import StepReference
from pea_stage.core.simulate import simulate_sampled

STEP_DURATION = 6.0  # the step run: reproduce.sh --quick's


@pytest.fixture(scope="module")
def step_run(quick_step_10):
    """The quick reproduction's 10 µm thesis step (conftest.py; recorded, as it runs)."""
    return load_samples(quick_step_10 / "samples.csv")


def test_the_step_run_has_every_sample_on_the_clock_grid(step_run):
    n = int(round(STEP_DURATION / PERIOD))
    assert len(step_run["t"]) == n + 1
    assert np.all(np.diff(step_run["stamp_ns"]) == 100_000)  # one 100 µs period each
    assert step_run["stamp_ns"][0] == 1_000_000_000  # plant clock_start = 1 s
    assert not step_run["fault"].any()


def test_lockstep_step_metrics_equal_the_offline_simulator(step_run):
    offline = simulate_sampled(SampledNtsmc(THESIS, period=PERIOD),
                               StepReference(10.0, duration=STEP_DURATION), period=PERIOD)
    t = (step_run["stamp_ns"] - step_run["stamp_ns"][0]) * 1e-9
    ros = step_metrics(t, step_run["x"], initial=0.0, final=10.0)
    ref = step_metrics(offline.t, offline.x, initial=0.0, final=10.0)
    assert math.isfinite(ref.settling_time) and ref.rise_time == pytest.approx(2.5, abs=0.05)
    for field in ("rise_time", "settling_time", "overshoot_pct"):
        assert relative(getattr(ros, field), getattr(ref, field)) < 1e-6, field
    # sample by sample: equal up to the m <-> µm conversion on the wire (1 pm)
    assert np.max(np.abs(step_run["x"] - offline.x)) < 1e-6  # µm
    assert np.max(np.abs(step_run["u"] - offline.u)) < 1e-6  # V
