"""The learning kernel on errors it is fed directly (no loop). The growth freeze: the
revert applies the best pass's values, it stays frozen where they give the best pass's
error again, and it resumes learning from them, up to ``resumes`` times, where they do
not. The shaping: added to the reference and its velocity from the pass the first learned
values apply in, not before."""

from __future__ import annotations

import numpy as np

import pytest

from pea_stage.core.errors import ParameterError
from pea_stage.core.kernels.learning import (INPUT, LearningTables, correction, learn,
                                             parameter_column)

N, LEAD = 40, 4
SHAPE = np.sin(2 * np.pi * np.arange(N) / N)


def tables(resumes: int = 3, shaping=None) -> LearningTables:
    column = parameter_column(period=N, lead=LEAD, align=0, q_taps=[1.0], f_taps=[0.5],
                              f_low=0, growth=1.5, floor=0.0, settle=1, resumes=resumes,
                              shaping=shaping)
    return LearningTables([column])


def run(t: LearningTables, amplitudes) -> list[np.ndarray]:
    """One pass per amplitude: the error e(n) = amplitude · sin (reference 0, y = −e);
    returns the values the kernel applied in each pass (its Δxd)."""
    applied = []
    for a in amplitudes:
        values = np.empty(N)
        for n in range(N):
            values[n] = correction(0, 1e-4, t.LP, t.LS, t.LM)[1]
            learn(0, -a * SHAPE[n], 0.0, False, False, t.LP, t.LS, t.LM)
        applied.append(values)
    return applied


GROWS = [1.0, 0.5, 0.3, 0.2, 1.0, 1.0]  # best pass 4, then two passes over 1.5x: frozen at 6


def test_the_revert_applies_the_best_pass_and_stays_where_it_gives_that_error_again():
    t = tables()
    applied = run(t, GROWS + [0.2] * 4)
    s = t.status()
    assert s["frozen"] and s["freeze_reason"] == "error grew" and s["reverted"]
    assert s["frozen_at_pass"] == 6 and s["resumed"] == 0
    assert np.ptp(applied[3]) > 0.1  # the best pass applied a learned correction
    for values in applied[6:]:
        np.testing.assert_allclose(values, applied[3], atol=1e-12)
    np.testing.assert_allclose(t.learned_pass(), applied[3], atol=1e-12)


def test_a_revert_that_no_longer_gives_the_best_error_resumes_learning_from_it():
    t = tables()
    applied = run(t, GROWS + [1.0, 1.0])  # the reverted passes 7, 8 stay at 1.0
    s = t.status()
    assert not s["frozen"] and not s["reverted"] and s["resumed"] == 1
    assert s["best_rmse_um"] == s["last_rmse_um"]  # the revert's error, the new best
    after = run(t, [1.0])[0]
    # the pass after the resume starts from the best pass's values (the last LEAD
    # samples are the first learned again from them)
    np.testing.assert_allclose(after[:N - LEAD], applied[3][:N - LEAD], atol=1e-12)
    assert np.max(np.abs(after[N - LEAD:] - applied[3][N - LEAD:])) > 0.1


def test_the_resumes_are_bounded_and_then_the_revert_stays():
    t = tables(resumes=1)
    # resumed once at pass 8; grows again, frozen at 10; reverted passes that do not fit
    run(t, GROWS + [1.0, 1.0] + [5.0, 5.0] + [9.0] * 4)
    s = t.status()
    assert s["resumed"] == 1 and s["frozen"] and s["reverted"] and s["frozen_at_pass"] == 10


def test_without_resumes_the_revert_stays_whatever_it_gives():
    t = tables(resumes=0)
    run(t, GROWS + [1.0] * 4)
    s = t.status()
    assert s["frozen"] and s["reverted"] and s["resumed"] == 0 and s["frozen_at_pass"] == 6


def test_the_shaping_is_added_to_the_reference_and_its_velocity_with_the_first_learned_pass():
    shaping = np.vstack([0.01 * SHAPE, -3.0 * SHAPE])
    plain, shaped = tables(), tables(shaping=shaping)
    for t in (plain, shaped):  # the settling pass and the first learning one: no shaping
        assert not np.any(run(t, [0.0, 0.0]))
    rows = []
    for t in (plain, shaped):
        values = []
        for n in range(N):
            values.append(correction(0, 1e-4, t.LP, t.LS, t.LM))
            learn(0, -0.5 * SHAPE[n], 0.0, False, False, t.LP, t.LS, t.LM)
        rows.append(np.array(values))
    np.testing.assert_allclose(rows[1][:, 1] - rows[0][:, 1], shaping[0], atol=1e-15)
    np.testing.assert_allclose(rows[1][:, 2] - rows[0][:, 2], shaping[1], atol=1e-12)
    np.testing.assert_allclose(rows[1][:, 3], rows[0][:, 3])  # the acceleration as learned


def test_started_from_a_learned_pass_the_shaping_applies_from_the_start():
    shaping = np.vstack([0.01 * SHAPE, -3.0 * SHAPE])
    t = tables(shaping=shaping)
    t.load(np.zeros(N))
    np.testing.assert_allclose(run(t, [0.0])[0], shaping[0], atol=1e-15)


def test_a_shaping_of_another_length_or_for_the_input_channel_is_refused():
    with pytest.raises(ParameterError, match=f"\\(2, {N}\\)"):
        tables(shaping=np.zeros((2, N - 1)))
    with pytest.raises(ParameterError, match="REFERENCE"):
        parameter_column(period=N, lead=LEAD, align=0, q_taps=[1.0], f_taps=[0.5], f_low=0,
                         mode=INPUT, shaping=np.zeros((2, N)))
