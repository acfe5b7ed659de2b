"""The non-singular terminal sliding mode controller (SPEC section 2).

Two forms of one law:

* :class:`ContinuousNtsmc` — the published continuous-time law, as functions of the
  state (x, x', u_r) for an ODE integrator; s is computed from the plant's
  instantaneous acceleration, as the published simulation did.
* :class:`SampledNtsmc` — the law for a controller that samples x, x' every
  ``period`` s and holds u (zero-order hold). Its equivalent control comes from the
  exact ZOH model: u_k sets the velocity one period ahead to
  ``x'_k + T·a_des`` with a_des the law's commanded acceleration, so the stiff spring
  term a0·x is cancelled over the whole period, not only at its start (SPEC
  section 4 shows why cancelling it at the sample instant fails).

Units: µm, µm/s, µm/s², V.
"""

from __future__ import annotations

from .gains import NtsmcGains
from .model import StageModel, ZohModel
from .reference import ReferenceSample
from .signed_power import sgn, sig


def sliding_rate(gains: NtsmcGains, s: float) -> float:
    """u_r' = −k1 sig^β1(s) − k2 sig^β2(s) − η2 sgn(s), in µm/s³."""
    return -gains.k1 * sig(s, gains.beta1) - gains.k2 * sig(s, gains.beta2) - gains.eta2 * sgn(s)


def error_feedback(gains: NtsmcGains, e1: float, e2: float) -> float:
    """c1 sig^α1(e1) + c2 sig^α2(e2), µm/s²."""
    return gains.c1 * sig(e1, gains.alpha1) + gains.c2 * sig(e2, gains.alpha2)


def sampled_sliding_variable(e2: float, reference_acceleration: float, previous,
                             period: float) -> tuple[float, float]:
    """The sampled surface and the reference acceleration at the middle of the hold.

    ``previous``: ``(e2, feedback, xd'')`` of the last sample (None at the first).
    s_k = (e2_k − e2_{k−1})/T + feedback_{k−1} (µm/s²; 0 at the first sample) and
    xd''_{k+1/2} ≈ 1.5 xd''_k − 0.5 xd''_{k−1} (µm/s²)."""
    if previous is None:
        return 0.0, reference_acceleration
    e2_previous, feedback_previous, acceleration_previous = previous
    return ((e2 - e2_previous) / period + feedback_previous,
            1.5 * reference_acceleration - 0.5 * acceleration_previous)


class ContinuousNtsmc:
    """The published law in continuous time (for an ODE integrator)."""

    def __init__(self, gains: NtsmcGains, model: StageModel = StageModel()) -> None:
        self.gains = gains
        self.model = model

    def control(self, x: float, v: float, u_r: float, reference: ReferenceSample) -> float:
        """u = (u_r + u_eq) / b0 in V."""
        e1 = x - reference.position
        e2 = v - reference.velocity
        m = self.model
        u_eq = -error_feedback(self.gains, e1, e2) + reference.acceleration + m.a1 * v + m.a0 * x
        return (u_r + u_eq) / m.b0

    def sliding_variable(
        self, x: float, v: float, acceleration: float, reference: ReferenceSample
    ) -> float:
        """s = e2' + c1 sig^α1(e1) + c2 sig^α2(e2) from the true acceleration."""
        e2_dot = acceleration - reference.acceleration
        return e2_dot + error_feedback(
            self.gains, x - reference.position, v - reference.velocity
        )

    def u_r_rate(self, s: float) -> float:
        return sliding_rate(self.gains, s)


class SampledNtsmc:
    """The NTSMC as a sampled-data controller at a fixed ``period`` (s).

    Call :meth:`update` once per sample with the measured position and velocity
    and the reference at that sample; it returns the voltage to hold until the
    next sample. State between calls: the integrated reaching term u_r and what
    is needed to measure the last period's realised acceleration.

    The sliding variable at sample k compares the mean acceleration error realised
    over the last period, (e2_k − e2_{k−1})/T, with the error feedback that was
    commanded for it: s_k = (e2_k − e2_{k−1})/T + c1 sig(e1_{k−1}) + c2 sig(e2_{k−1}).
    With the model exact this equals u_r + p, the discrete image of the
    published s = u_r + p. The reference acceleration over the coming period is
    extrapolated to its mid-point from the last two samples of xd''.
    """

    def __init__(
        self, gains: NtsmcGains, model: StageModel = StageModel(), *, period: float
    ) -> None:
        self.gains = gains
        self.model = model
        self.period = float(period)
        zoh = ZohModel.of(model, self.period)
        (_, phi12), (self._phi21, self._phi22) = zoh.phi.tolist()
        gamma1, self._gamma2 = zoh.gamma.tolist()
        # With u chosen to set v_{k+1} = v*, the exact model gives
        # x_{k+1} - x_k = (phi12 - gamma1 phi22 / gamma2) v_k + (gamma1 / gamma2) v*
        # (the x_k term cancels). The mean velocity over a period is therefore
        # velocity_scale times the sampled one (≈ 1 + a0 T²/12): the law works on
        # that mean velocity so that position and velocity stay consistent.
        self.velocity_scale = (phi12 - gamma1 * self._phi22 / self._gamma2
                               + gamma1 / self._gamma2) / self.period
        self.reset()

    def reset(self, u_r: float = 0.0) -> None:
        self.u_r = float(u_r)
        self.sliding_variable = 0.0
        self._previous: tuple[float, float, float] | None = None  # e2, feedback, xd''

    def update(self, x: float, v: float, reference: ReferenceSample) -> float:
        gains = self.gains
        period = self.period
        e1 = x - reference.position
        mean_velocity = self.velocity_scale * v
        e2 = mean_velocity - reference.velocity
        feedback = gains.c1 * sig(e1, gains.alpha1) + gains.c2 * sig(e2, gains.alpha2)
        s, reference_acceleration = sampled_sliding_variable(
            e2, reference.acceleration, self._previous, period)
        self.sliding_variable = s
        self.u_r += period * (
            -gains.k1 * sig(s, gains.beta1) - gains.k2 * sig(s, gains.beta2) - gains.eta2 * sgn(s)
        )
        self._previous = (e2, feedback, reference.acceleration)
        commanded_acceleration = reference_acceleration - feedback + self.u_r
        target_velocity = (mean_velocity + period * commanded_acceleration) / self.velocity_scale
        return (target_velocity - self._phi21 * x - self._phi22 * v) / self._gamma2
