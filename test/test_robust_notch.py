"""The robust NTSMC's measurement notch (RobustDesign.notch_hz, notch_damping)."""

import cmath
import dataclasses
import math

import numpy as np
import pytest
from scipy import signal

from pea_stage.core.batch import simulate_batch
from pea_stage.core.closed_loop import simulate_position_feedback
from pea_stage.core.errors import ParameterError
from pea_stage.core.laws import build_law
from pea_stage.core.model import StageModel
from pea_stage.core.reference import published_complex
from pea_stage.core.kernels.robust import notch_rows
from pea_stage.core.robust_ntsmc import RobustNtsmc
from pea_stage.stages import load_stage
from pea_stage.tools.simulate import law_config

RATE_HZ = 10_000.0
PEAK_TO_PEAK_UM = 38.0


def shipped(**changes):
    """The shipped 10 kHz design (its controller params file) with ``changes``."""
    return build_law(law_config("robust_ntsmc", RATE_HZ, None)
                     | {f"robust.{k}": v for k, v in changes.items()})


def response(rows, f_hz):
    b0, b1, b2, a1, a2 = rows
    z = cmath.exp(-2j * math.pi * f_hz / RATE_HZ)  # z^-1
    return (b0 + b1 * z + b2 * z * z) / (1.0 + a1 * z + a2 * z * z)


@pytest.mark.parametrize("notch_hz, zeta", [(1800.0, 0.5), (2500.0, 0.2), (900.0, 1.0)])
def test_the_notch_passes_0_hz_and_high_frequencies_and_removes_its_own(notch_hz, zeta):
    rows = notch_rows(shipped(notch_hz=notch_hz, notch_damping=zeta))
    assert abs(response(rows, 0.0) - 1.0) < 1e-12
    assert abs(response(rows, RATE_HZ / 2)) == pytest.approx(1.0, abs=1e-12)
    assert abs(response(rows, notch_hz)) < 1e-9
    # N(s) is −3 dB at f_n·(√(1 + ζ²) ± ζ); the bilinear map prewarped at f_n puts an
    # analogue ω at the discrete f = (rate/π)·atan(ω/K), K = ω_n / tan(ω_n T/2)
    w_n = 2 * math.pi * notch_hz
    k = w_n / math.tan(w_n / (2 * RATE_HZ))
    for x in (math.sqrt(1 + zeta**2) - zeta, math.sqrt(1 + zeta**2) + zeta):
        edge = RATE_HZ / math.pi * math.atan(x * w_n / k)
        assert abs(response(rows, edge)) == pytest.approx(1 / math.sqrt(2), abs=1e-9)


@pytest.mark.parametrize("notch_hz, zeta", [(1800.0, 0.5), (2500.0, 0.2), (900.0, 1.0)])
def test_the_notch_is_scipys_prewarped_bilinear_map(notch_hz, zeta):
    """notch_rows (a table the compiled loop reads) against scipy.signal.bilinear of
    N(s) with the sampling rate that prewarps at f_n: fs = ω_n / (2 tan(ω_n T/2))."""
    rows = notch_rows(shipped(notch_hz=notch_hz, notch_damping=zeta))
    w_n = 2 * math.pi * notch_hz
    b, a = signal.bilinear([1.0, 0.0, w_n**2], [1.0, 2.0 * zeta * w_n, w_n**2],
                           fs=w_n / (2.0 * math.tan(w_n / (2 * RATE_HZ))))
    np.testing.assert_allclose(rows, np.concatenate([b / a[0], a[1:] / a[0]]), rtol=1e-12,
                               atol=1e-12)


def test_no_notch_is_no_rows_and_leaves_the_law_as_it_was():
    law = shipped()
    assert law.design.notch_hz == 0.0
    assert not np.any(notch_rows(law))
    off = shipped(notch_hz=0.0, notch_damping=0.9)  # the width of no notch changes nothing
    runs = [simulate_position_feedback(candidate, published_complex(0.05),
                                       load_stage("realistic").build(StageModel(),
                                                                     period=1 / RATE_HZ),
                                       period=1 / RATE_HZ, x0=5.0, v0=-2.0)
            for candidate in (law, off)]
    np.testing.assert_array_equal(runs[0].u, runs[1].u)


@pytest.mark.parametrize("name, value, expected", [
    ("notch_hz", -1.0, "a finite number >= 0"),
    ("notch_hz", math.inf, "a finite number >= 0"),
    ("notch_damping", 0.0, "a finite number > 0"),
    ("notch_hz", 4500.0, "< 4500 Hz at 10000 Hz"),
])
def test_a_bad_notch_is_a_parameter_error(name, value, expected):
    design = law_config("robust_ntsmc", RATE_HZ, None)
    with pytest.raises(ParameterError, match=f"{name}.*{expected}"):
        build_law(design | {f"robust.{name}": value})


def test_the_notch_filters_the_measurement_before_the_observer():
    """A sine at the notch's frequency on a constant measurement leaves the law's
    estimate where the constant alone puts it (after the filter's transient)."""
    notched = shipped(notch_hz=1800.0, notch_damping=0.5)
    plain = shipped()
    from pea_stage.core.reference import ReferenceSample
    rest = ReferenceSample(2.0, 0.0, 0.0)
    k = np.arange(4000)
    sine = 2.0 + 0.5 * np.sin(2 * math.pi * 1800.0 * k / RATE_HZ)
    estimates = {}
    for name, law in (("notched", notched), ("plain", plain)):
        law.reset()
        for y in sine:
            law.update(float(y), math.nan, rest)
        estimates[name] = law.estimate
    constant = shipped(notch_hz=1800.0, notch_damping=0.5)
    for _ in k:
        constant.update(2.0, math.nan, rest)
    assert estimates["notched"].position == pytest.approx(constant.estimate.position, abs=2e-3)
    assert abs(estimates["plain"].position - constant.estimate.position) > 10 * 2e-3


def complex_rmse(laws, stage_name, duration=3.0, start=0.2):
    stages = [load_stage(stage_name).build(StageModel(), period=1 / RATE_HZ) for _ in laws]
    run = simulate_batch(laws, published_complex(duration), stages, period=1 / RATE_HZ,
                         x0=5.0, v0=-2.0, limit_um=100.0)
    window = run.t >= start
    out = []
    for i in range(len(laws)):
        error = (run.x[i] - run.xd[i])[window]
        out.append(100 * float(np.sqrt(np.mean(error**2))) / PEAK_TO_PEAK_UM
                   if np.all(np.isfinite(error)) else math.inf)
    return out


def test_a_notch_on_the_nearest_series_mode_keeps_the_shipped_law_on_track():
    """realistic_mode2_series_1p5k: a 1.5 kHz mode (ζ 0.014, 12.3 dB under the first)
    the sensor sees. The shipped design loses the complex signal there; a notch on the
    mode (where identify places it) tracks it within a few times what the shipped law
    does on `realistic` (docs/robust_ntsmc.md, "A second mode")."""
    plain, notched = complex_rmse([shipped(), shipped(notch_hz=1500.0)],
                                  "realistic_mode2_series_1p5k")
    (reference,) = complex_rmse([shipped()], "realistic")
    assert plain > 1.0, plain          # % of p-p: lost
    assert notched < 0.05 and notched < 4.0 * reference, (notched, reference)


def test_a_notched_law_runs_in_the_batch_loop_as_in_the_single_run_loop():
    single = simulate_position_feedback(shipped(notch_hz=1800.0), published_complex(0.05),
                                        load_stage("realistic").build(StageModel(),
                                                                      period=1 / RATE_HZ),
                                        period=1 / RATE_HZ, x0=5.0, v0=-2.0)
    batch = simulate_batch([shipped(notch_hz=1800.0)], published_complex(0.05),
                           [load_stage("realistic").build(StageModel(), period=1 / RATE_HZ)],
                           period=1 / RATE_HZ, x0=5.0, v0=-2.0)
    np.testing.assert_allclose(batch.u[0], single.u, rtol=0, atol=1e-9)


def test_the_design_fields_are_the_parameters():
    assert {f.name for f in dataclasses.fields(RobustNtsmc(period=1e-4).design)} >= \
        {"notch_hz", "notch_damping"}
