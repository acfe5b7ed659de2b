"""Stability margins of the linearised loop (pea_stage.core.margins): the margins of
a loop known in closed form, the identified C(z) against the linear laws' own
matrices, P(z) against the ZOH model, and the delay margin against simulation on
both sides of it."""

import math

import control
import numpy as np
import pytest

from pea_stage.analysis import benchmark as bm
from pea_stage.analysis import margins_report
from pea_stage.core import margins as mg
from pea_stage.core.closed_loop import simulate_position_feedback
from pea_stage.core.damping import compensator_matrices
from pea_stage.core.model import StageModel, ZohModel
from pea_stage.core.reference import StepReference
from pea_stage.stages import load_stage
from pea_stage.tools.law_presets import law_spec

PERIOD = 1e-4
# a PID that damps the mode with its filtered derivative (pid_ff tuned on the nine
# first stages): a delay margin of 1.79 samples, so 3 samples of delay are outside it.
# The shipped pid_ff, tuned on the real-loop presets too, is an integral loop with a
# far larger one; these tests check the margins, not a shipped design.
DAMPING_PID = bm.LawSpec("pid_ff", 10_000.0, {"kp": 0.00138042, "ki": 52.0871,
                                             "kd": 6.34323e-05,
                                             "derivative_cutoff_hz": 3070.93}, "test")


def _spec(law: str) -> bm.LawSpec:
    return DAMPING_PID if law == "pid_ff" else law_spec(law, 10_000.0)


def test_loop_margins_of_a_loop_known_in_closed_form():
    # L = k / (z (z − 1)): |L| = k / (2 sin(ω/2)), arg L = −3ω/2 − π/2
    k = 0.2
    omega = mg.frequency_grid()
    z = np.exp(1j * omega)
    found = mg.loop_margins(k / (z * (z - 1.0)), omega, PERIOD)
    wc = 2.0 * math.asin(k / 2.0)
    lag = math.pi / 2.0 - 1.5 * wc
    assert found.phase_margin_deg == pytest.approx(math.degrees(lag), abs=0.01)
    assert found.delay_margin_samples == pytest.approx(lag / wc, rel=1e-3)
    assert found.crossover_hz == pytest.approx(wc / (2 * math.pi * PERIOD), rel=1e-3)
    # the phase is −π at ω = π/3, where |L| = k
    assert found.gain_margin_db == pytest.approx(-20.0 * math.log10(k), abs=0.01)
    assert found.phase_crossover_hz == pytest.approx(1.0 / (6.0 * PERIOD), rel=1e-3)
    # that much more delay puts the loop on −1 at the crossover
    delayed = k / (z * (z - 1.0)) * np.exp(-1j * omega * found.delay_margin_samples)
    i = np.argmin(np.abs(omega - wc))
    assert abs(delayed[i] + 1.0) < 1e-3


@pytest.mark.parametrize("k", [0.05, 0.2, 0.6])
@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # control's search for |1 + L|'s minimum
def test_loop_margins_agree_with_python_control(k):
    """The hand-written margins (kept for speed: scripts/bench_margins_libraries.py)
    against control.stability_margins of the same loop as a transfer function (its
    polynomial method, exact): within the linear interpolation between grid points."""
    omega = mg.frequency_grid()
    z = np.exp(1j * omega)
    found = mg.loop_margins(0.5 * k * (z + 1.0) / (z * (z - 1.0) ** 2) * (z - 0.9),
                            omega, PERIOD)
    loop = control.tf([0.5 * k, 0.5 * k * (1.0 - 0.9), -0.5 * k * 0.9], [1.0, -2.0, 1.0, 0.0],
                      dt=PERIOD)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(loop)
    assert found.gain_margin_db == pytest.approx(20.0 * math.log10(gm), rel=1e-6)
    assert found.phase_margin_deg == pytest.approx(pm % 360.0, rel=1e-6)
    assert found.crossover_hz == pytest.approx(wgc / (2.0 * math.pi), rel=1e-6)
    assert found.phase_crossover_hz == pytest.approx(wpc / (2.0 * math.pi), rel=1e-6)
    lag = math.radians(pm % 360.0) / (wgc * PERIOD)
    assert found.delay_margin_samples == pytest.approx(lag, rel=1e-6)


@pytest.mark.parametrize("law", ["pid_ff", "irc_pi"])
def test_identified_controller_equals_the_linear_laws_matrices(law):
    controller, _ = bm.build_law(_spec(law))
    identified = mg.identify_controller(controller, period=PERIOD)
    a, b, c, d = compensator_matrices(controller)
    omega = mg.frequency_grid()
    response = identified.response()
    for i in (40, 400, 4000, 20000):  # 6 Hz … 3 kHz
        z = np.exp(1j * omega[i])
        exact = d[0] + c @ np.linalg.solve(z * np.eye(a.shape[0]) - a, b[:, 0])
        assert abs(response[i] - exact) <= 1e-6 * abs(exact), (law, i)


def test_plant_response_is_the_zoh_model_and_the_delay():
    omega = mg.frequency_grid(1 << 12)
    zoh = ZohModel.of(StageModel(), PERIOD)
    z = np.exp(1j * omega)
    exact = control.ss(zoh.phi, zoh.gamma[:, None], [[1.0, 0.0]], 0.0, dt=PERIOD)(z)
    nominal = mg.plant_response(load_stage("nominal"), StageModel(), PERIOD, omega)
    assert np.max(np.abs(nominal - exact) / np.abs(exact)) < 1e-9
    delayed = mg.plant_response(load_stage("realistic_delay"), StageModel(), PERIOD, omega)
    realistic = mg.plant_response(load_stage("realistic"), StageModel(), PERIOD, omega)
    assert np.max(np.abs(delayed - realistic / z)) < 1e-12 * np.max(np.abs(realistic))


def test_sign_smc_and_the_published_law_have_no_margins():
    rows = margins_report.margin_rows(
        {(law, 10_000.0): law_spec(law, 10_000.0) for law in ("sign_smc", "ntsmc")},
        {"realistic": load_stage("realistic")})
    assert [r["delay_margin_samples"] for r in rows] == [None, None]
    assert "relay" in rows[0]["reason"] and "state feedback" in rows[1]["reason"]


def _step_run(law: str, delay: float):
    controller, _ = bm.build_law(_spec(law))
    stage = mg.with_delay(load_stage("realistic"), delay).build(period=PERIOD)
    run = simulate_position_feedback(controller, StepReference(1.0, duration=0.2), stage,
                                     period=PERIOD, limit_um=1e3)
    error = (run.x - run.xd)[run.t >= 0.1]
    return run.diverged, float(np.sqrt(np.mean(error**2)))


# the robust design is tuned with a bound of 3 samples (scripts/tune_baselines.py)
@pytest.mark.parametrize("law, low, high", [("robust_ntsmc", 3.0, 3.3), ("pid_ff", 1.5, 2.1)])
def test_delay_margin_against_simulation_on_both_sides(law, low, high):
    rows = margins_report.law_margins(_spec(law),
                                      {"realistic": load_stage("realistic")})
    margin = rows[0]["delay_margin_samples"]
    assert rows[0]["stable"] and low < margin < high
    # the realistic stage (hysteresis, creep, noise, ADC/DAC, slew), a 1 µm step and
    # its fractional delay: inside the margin it settles to nm, outside it oscillates
    diverged, rmse = _step_run(law, margin - 0.2)
    assert not diverged and rmse < 0.01
    diverged, rmse = _step_run(law, margin + 0.3)
    assert diverged or rmse > 1.0


def test_margins_section_renders():
    rows = margins_report.margin_rows(
        {(law, 10_000.0): _spec(law) for law in ("pid_ff", "sign_smc")},
        {name: load_stage(name) for name in ("realistic", "realistic_delay_3")})
    text = margins_report.margins_section(rows)
    assert "## Stability margins" in text and "| realistic | 14.2 / 56° / 1.79 | n/a |" in text
    assert "| realistic_delay_3 | **unstable**" in text  # 3 samples > pid_ff's 1.79
