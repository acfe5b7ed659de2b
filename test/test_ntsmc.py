import pytest

from pea_stage.core.experiments import LoopSpec, run_loop
from pea_stage.core.gains import THESIS
from pea_stage.core.metrics import step_metrics
from pea_stage.core.model import StageModel, TrigDisturbance, ZohModel
from pea_stage.core.ntsmc import ContinuousNtsmc, SampledNtsmc
from pea_stage.core.reference import ReferenceSample, StepReference
from pea_stage.core.simulate import simulate_sampled


def test_continuous_sliding_variable_is_u_r_plus_p():
    model, p = StageModel(), TrigDisturbance()
    law = ContinuousNtsmc(THESIS, model)
    reference = ReferenceSample(3.0, 20.0, -100.0)
    for x, v, u_r in [(0.0, 0.0, 0.0), (2.5, 30.0, -0.4), (10.0, -5.0, 1.3)]:
        u = law.control(x, v, u_r, reference)
        a = model.acceleration(x, v, u, p(x, v))
        assert law.sliding_variable(x, v, a, reference) == pytest.approx(u_r + p(x, v), abs=1e-6)


def test_sampled_sliding_variable_is_the_last_u_r_plus_p_on_the_exact_model():
    period = 1e-4
    disturbance = TrigDisturbance()
    history = []  # (u_r applied since the last sample, p at the sample, s at the sample)

    class Recording(SampledNtsmc):
        def update(self, x, v, reference):
            u_r = self.u_r
            u = super().update(x, v, reference)
            history.append((u_r, disturbance(x, v), self.sliding_variable))
            return u

    controller = Recording(THESIS, period=period)
    simulate_sampled(controller, StepReference(10.0, duration=8.0),
                     period=period, disturbance=disturbance, substeps=1)
    # s_{k+1} measures what u_r_k + p did over the period from k to k+1; the stage
    # (p held over the period: substeps=1) turns a held p into a mean acceleration (on the mean velocity) of gain·p
    gain = controller.velocity_scale * ZohModel.of(StageModel(), period).gamma[1] / (
        StageModel().b0 * period)
    assert gain == pytest.approx(0.982, abs=1e-3)
    for (_, p, _), (u_r, _, s) in zip(history, history[1:]):
        assert s == pytest.approx(u_r + gain * p, abs=1e-6)
    # and the reaching law drives u_r towards -p (p ≈ 0.2 cos x + 0.1 sin x')
    assert history[-1][0] == pytest.approx(-gain * history[-1][1], abs=0.01)
    assert abs(history[-1][0]) > 0.1


def test_sampled_10khz_matches_the_continuous_law_on_a_step():
    continuous = run_loop(THESIS, StepReference(10.0, duration=6.0), LoopSpec("continuous"))
    sampled = run_loop(THESIS, StepReference(10.0, duration=6.0), LoopSpec("sampled", 10_000))
    a = step_metrics(continuous.t, continuous.x, initial=0, final=10)
    b = step_metrics(sampled.t, sampled.x, initial=0, final=10)
    assert b.rise_time == pytest.approx(a.rise_time, abs=2e-3)
    assert b.settling_time == pytest.approx(a.settling_time, abs=5e-3)
    assert b.overshoot_pct == pytest.approx(a.overshoot_pct, abs=5e-3)


def test_sampled_law_is_deterministic_and_resettable():
    controller = SampledNtsmc(THESIS, period=1e-4)
    runs = [simulate_sampled(controller, StepReference(5.0, duration=0.2), period=1e-4)
            for _ in range(2)]
    assert (runs[0].x == runs[1].x).all() and (runs[0].u == runs[1].u).all()
