"""A robust sampled-data NTSMC that needs the measured position only.

The published structure is kept (SPEC section 2; derivation, margins and gains in
docs/robust_ntsmc.md):

    e1 = x̂ − xd,  e2 = x̂' − xd'
    s    = e2' + c1 sig^α1(e1) + c2 sig^α2(e2)
    u    = (u_r + u_eq) / b̂0
    u_eq = xd'' − c1 sig^α1(e1) − c2 sig^α2(e2) + a0 x̂ + a1 x̂' − f̂
    u_r' = −k1 sig^β1(s) − k2 sig^β2(s) − η2 sgn(s)

What changes, and why it is robust by design rather than by an exact model:

* x̂, x̂' and the lumped disturbance f̂ come from an extended state observer
  (:class:`~pea_stage.core.estimators.ExtendedStateObserver`) on the measured
  position: f is everything the nominal model a0, a1, b̂0 misses (hysteresis, creep,
  model error, the published p). The published law cancels the nominal model and
  leaves u_r to absorb the rest at 1 /s; here f̂ absorbs it at the observer's
  bandwidth (hundreds of Hz).
* The error dynamics are fast (hundreds of Hz: c1, c2 are ω_c², 2ζω_c at the error
  scale e_ref) with powers below 1 (N < 1): the effective gain falls for large
  errors (a step, a saturation) instead of rising as with the published N = 7/6.
  The feedback is evaluated implicitly, at the errors one period ahead
  (:func:`implicit_feedback`): explicitly, the unbounded secant gain of sig^α near
  0 ends the sampled loop in a period-2 limit cycle.
* The control is an acceleration command held over the period, not a one-step
  inversion of the sampled model (the exact-ZOH :class:`~pea_stage.core.ntsmc.
  SampledNtsmc` puts the model's velocity on target one period ahead): the model
  is used only inside the observer, whose error is measured every sample; with
  the model wrong by ±10 % (and much more) the loop stays stable
  (:func:`pea_stage.core.robust_linear.closed_loop_matrix`).
* The reaching law is discretised implicitly (backward Euler of the set-valued
  law, Acary–Brogliato, :func:`implicit_reaching_step`): |s| <= T·η2 gives s = 0
  exactly, and the increment of u_r is −κ·s_k with κ ∈ [0, 1] whatever k1, k2.
* The sliding variable is measured as in SampledNtsmc, from the last period,
  s_k = (e2_k − e2_{k−1})/T − a_fb,k−1 (a_fb the feedback commanded then): with
  the observer exact it is u_r plus the acceleration the observer had not yet
  explained, so u_r integrates the observer's residual.
* b̂0 = b0·b0_scale: the assumed input gain is set above the nominal one because
  the loop tolerates a true gain below the assumed one far better than above, and
  Bouc–Wen hysteresis makes the incremental gain vary (0.85 … 1.43 × b0 on the
  realistic stage).

The spring term, f̂ and xd'' are taken at the middle of the hold interval.
``discretisation="quasi_static"`` is the variant for a rate below twice the
resonance (1 kHz), see :class:`RobustNtsmc`. ``update(x, v, reference)`` follows the
protocol of the other laws but uses x only (v may be NaN): position-only feedback.
Units: µm, µm/s, µm/s², µm/s³, V, s.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from .errors import ParameterError
from .estimators import EsoEstimate, ExtendedStateObserver
from .gains import NtsmcGains
from .kernels import robust as kernel
from .kernels.law import KERNELS, KernelLaw
from .model import StageModel
from .reference import ReferenceSample


DISCRETISATIONS = ("dynamic", "quasi_static")
NOTCH_NYQUIST_FRACTION = 0.45  # a notch sits below this fraction of the rate (the
# bilinear map warps a notch nearer Nyquist)
QUASI_STATIC_BANDWIDTH_LIMIT_HZ = 29.0  # 2ζ·fn (SPEC section 5): integral action is unstable above
# with the Nyquist zero the observer is bounded by the integral loop's delay, not by the
# resonance: at 1 kHz observers up to 60 Hz hold the corners and 3 samples of delay,
# 80 Hz loses the loop with 3 samples (the shipped design runs at 32 Hz)
QUASI_STATIC_ZERO_LIMIT_FRACTION = 0.1



def notch_for(mode_hz: float | None, rate_hz: float, discretisation: str = "dynamic") -> float:
    """Where the measurement's notch goes for a second mode at ``mode_hz`` (None: none):
    on the mode, when the dynamic discretisation runs it below NOTCH_NYQUIST_FRACTION ×
    the rate; else 0 (no notch: a quasi-static law's rate is below the first mode)."""
    if mode_hz is None or discretisation != "dynamic" \
            or not mode_hz < NOTCH_NYQUIST_FRACTION * rate_hz:
        return 0.0
    return float(mode_hz)

@dataclass(frozen=True)
class RobustDesign:
    """The design parameters from which the robust law's gains follow.

    control_bandwidth_hz: ω_c/2π of the linearised error dynamics
        e'' + 2ζω_c e' + ω_c² e = 0 at the error scale.
    damping: ζ of those dynamics.
    exponent_n: N = α1 (α2 = N/(2 − N)); 0 < N < 1 for finite-time convergence.
    error_scale_um: e_ref, the error at which c1 |e1|^(α1−1) = ω_c² and
        c2 |e2|^(α2−1) = 2ζω_c (with |e2| = ω_c e_ref); below it the gains rise
        (finite time), above it they fall (large errors are met softly).
    observer_bandwidth_hz: ω_o/2π, all observer poles at exp(−ω_o T).
    extended_states: 1 (f) or 2 (f and f': a ramp of f without lag).
    k1, k2, rho3, eta2: the reaching law (β1 = 1 − 1/ρ3, β2 = 1 + 1/ρ3).
    b0_scale: the input gain the law assumes, as a factor of the nominal b0 (with
        gain_adaptation_s > 0: the gain it starts from).
    discretisation: "dynamic" (the fast loop, for ≈ 10 kHz: acceleration command,
        spring cancelled through the observer) or "quasi_static" (for a rate below
        twice the resonance, e.g. 1 kHz: an NTSMC command trajectory, the static
        inverse of the model along it, and a one-state static observer of the
        disturbance whose bandwidth, observer_bandwidth_hz, stays below
        QUASI_STATIC_BANDWIDTH_LIMIT_HZ; the reaching law is then inert, see
        :class:`RobustNtsmc`).
    delay_samples: the known loop delay the observer predicts across (docs/robust_ntsmc.md §9).
    notch_hz: the measurement's notch, placed on a second mode the sensor sees (its
        frequency from identify; 0: none; below 0.45 × the rate, docs/robust_ntsmc.md §10).
    notch_damping: ζ of the notch's poles, its width: −3 dB from f_n·(√(1 + ζ²) − ζ) to
        f_n·(√(1 + ζ²) + ζ); its phase lag below f_n is ≈ 2ζ·f/f_n rad.
    nyquist_zero: the measurement averaged over the last two samples, (y_k + y_{k−1})/2:
        a zero at Nyquist, for a first mode at or near it (1 kHz: the 522 Hz mode, 495 Hz
        with a0 − 10 %), which the loop then no longer answers; gain cos(πf/fs), exactly
        half a sample of delay, which the law predicts across with the loop's
        (:attr:`compensated_delay_samples`); no notch with it (docs/robust_ntsmc.md §3).
    gain_adaptation_s: τ (s) of the input-gain adaptation (0: off; dynamic only): the
        assumed gain b0·b0_scale·(1 + θ̂) follows the stage's, θ̂ fitted in ≈ τ to the
        observer's disturbance against the input while the input moves
        (:func:`pea_stage.core.gain_adaptation.adapt_input_gain`, docs/robust_ntsmc.md §11).
    """

    control_bandwidth_hz: float = 250.0
    damping: float = 2.0
    exponent_n: float = 0.9
    error_scale_um: float = 1.0
    observer_bandwidth_hz: float = 500.0
    extended_states: int = 2
    k1: float = 1000.0
    k2: float = 1000.0
    rho3: float = 8.0
    eta2: float = 0.2
    b0_scale: float = 1.4
    discretisation: str = "dynamic"
    delay_samples: float = 0.0
    notch_hz: float = 0.0
    notch_damping: float = 0.3
    nyquist_zero: bool = False
    gain_adaptation_s: float = 0.0

    def __post_init__(self) -> None:
        if self.discretisation not in DISCRETISATIONS:
            raise ParameterError("discretisation", self.discretisation,
                                 f"one of {', '.join(DISCRETISATIONS)}")
        for name in ("control_bandwidth_hz", "damping", "error_scale_um",
                     "observer_bandwidth_hz", "b0_scale", "notch_damping"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not (math.isfinite(value) and value > 0.0):
                raise ParameterError(name, value, "a finite number > 0")
        if not (isinstance(self.exponent_n, (int, float)) and 0.0 < self.exponent_n <= 1.0):
            raise ParameterError("exponent_n", self.exponent_n,
                                 "0 < N <= 1 (N < 1: finite time; N > 1 is unstable for "
                                 "errors of a few µm at these gains)")
        if not isinstance(self.nyquist_zero, bool):
            raise ParameterError("nyquist_zero", self.nyquist_zero, "true or false")
        if self.discretisation == "quasi_static" and not self.nyquist_zero and \
                self.observer_bandwidth_hz > QUASI_STATIC_BANDWIDTH_LIMIT_HZ:
            raise ParameterError("observer_bandwidth_hz", self.observer_bandwidth_hz,
                                 f"<= {QUASI_STATIC_BANDWIDTH_LIMIT_HZ} Hz with the quasi-static "
                                 "discretisation without nyquist_zero (integral action on this "
                                 "stage is stable only up to 2ζ·fn ≈ 29 Hz)")
        if self.extended_states not in (1, 2) or isinstance(self.extended_states, bool):
            raise ParameterError("extended_states", self.extended_states, "1 or 2")
        if not (isinstance(self.rho3, (int, float)) and self.rho3 > 1.0):
            raise ParameterError("rho3", self.rho3, "> 1")
        for name in ("k1", "k2", "eta2", "delay_samples", "notch_hz", "gain_adaptation_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not (math.isfinite(value) and value >= 0.0):
                raise ParameterError(name, value, "a finite number >= 0")
        if self.gain_adaptation_s > 0.0 and self.discretisation != "dynamic":
            raise ParameterError("gain_adaptation_s", self.gain_adaptation_s,
                                 "0 with discretisation quasi_static (the input-gain "
                                 "adaptation is the dynamic discretisation's)")
        if self.nyquist_zero and self.notch_hz > 0.0:
            raise ParameterError("nyquist_zero", True, "false with notch_hz > 0 (the "
                                 "measurement has one filter: a notch or the Nyquist zero)")
        if self.compensated_delay_samples > (most := kernel.MAX_DELAY_SAMPLES):  # the ring's
            raise ParameterError("delay_samples", self.delay_samples,
                                 f"<= {most - (self.compensated_delay_samples - self.delay_samples):g}"
                                 " samples")

    @property
    def compensated_delay_samples(self) -> float:
        """The delay the law predicts across (samples): the loop's, plus the Nyquist
        zero's half sample."""
        return self.delay_samples + (0.5 if self.nyquist_zero else 0.0)

    @property
    def omega_c(self) -> float:
        return 2.0 * math.pi * self.control_bandwidth_hz

    def gains(self) -> NtsmcGains:
        """The NTSMC gains (validated by :class:`NtsmcGains`' design rules).

        k1 = k2 = 0 are replaced by a negligible 1e-12 (NtsmcGains requires > 0)."""
        n = float(self.exponent_n)
        alpha2 = n / (2.0 - n)
        wc = self.omega_c
        e_ref = self.error_scale_um
        return NtsmcGains(
            c1=wc * wc * e_ref ** (1.0 - n),
            c2=2.0 * self.damping * wc * (wc * e_ref) ** (1.0 - alpha2),
            alpha1=n, alpha2=alpha2,
            k1=max(self.k1, 1e-12), k2=max(self.k2, 1e-12),
            beta1=1.0 - 1.0 / self.rho3, beta2=1.0 + 1.0 / self.rho3,
            eta2=self.eta2,
        )

    def as_dict(self) -> dict:
        return asdict(self)


def implicit_reaching_step(s: float, period: float, gains: NtsmcGains) -> float:
    """The solution z of z + T(k1|z|^β1 + k2|z|^β2 + η2)·sgn z ∋ s.

    Backward Euler of u_r' = −g(s) with s = u_r + p, p held over the step: the new
    sliding variable is z and u_r increases by z − s. Unique (the left side is
    maximal monotone); z = 0 when |s| <= T·η2; |z| <= |s| and sgn z = sgn s. Solved
    by bracketed Newton iterations (:func:`pea_stage.core.kernels.robust.
    implicit_reaching_step`, the law's one source).
    """
    return kernel.implicit_reaching_step(s, period, gains.k1, gains.beta1, gains.k2,
                                         gains.beta2, gains.eta2)


def implicit_feedback(e1: float, e2: float, period: float, gains: NtsmcGains) -> float:
    """The error feedback a = −c1 sig^α1(e1⁺) − c2 sig^α2(e2⁺) evaluated implicitly,
    at the errors it produces one period later under the held a:
    e1⁺ = e1 + T e2 + T² a/2, e2⁺ = e2 + T a.

    The explicit form (at e1, e2) has a secant gain c·|e|^(α−1) that grows without
    bound as e → 0 for α < 1, so sampled it ends in a period-2 limit cycle (measured
    on the exact model: x̂' ± 2.3 µm/s, u ± 0.55 mV at 5 kHz). The implicit form has
    no such cycle (backward Euler is stable for any gain) and keeps the finite-time
    rule. a + c1 sig^α1(e1⁺) + c2 sig^α2(e2⁺) is strictly increasing in a, so the
    root is unique; it lies between 0 and the explicit value, and is found by
    safeguarded Newton iterations to machine precision
    (:func:`pea_stage.core.kernels.robust.implicit_feedback`).
    """
    return kernel.implicit_feedback(e1, e2, period, gains.c1, gains.alpha1, gains.c2,
                                    gains.alpha2)


class RobustNtsmc(KernelLaw):
    """The robust NTSMC at a fixed ``period`` (s), from the measured position: the
    parameters and state of the compiled kernel :mod:`pea_stage.core.kernels.robust`.

    ``model``: the nominal model the law believes (its a0, a1 are cancelled through
    the observer's estimates, b0·b0_scale is the assumed input gain).
    ``design``: :class:`RobustDesign`. ``u_min``, ``u_max``: output limits (V); while
    the output saturates u_r and the disturbance integral are held, and the
    observer is told the applied value.

    ``discretisation="quasi_static"`` (1 kHz): the resonance is above Nyquist and
    must be neither inverted nor excited. An internal command (x_c, x_c') — an exact
    double integrator, started at the measured position — follows the NTSMC error
    dynamics against the reference, a_c = xd'' − c1 sig^α1(x_c − xd) −
    c2 sig^α2(x_c' − xd') + u_r; the voltage is the quasi-static inverse of the
    model along it at the middle of the hold, u = (a0 x_c + a1 x_c' + a_c − f̂)/b0;
    f̂ is a one-state observer of the disturbance on the static model,
    f̂ += ω_o T·a0·(y − x_c) (a0 (y − x_c) is f − f̂ once the stage is quasi-static).
    The command's sliding variable is identically u_r, so the reaching law is inert
    there (u_r stays 0) and ``sliding_variable`` reports the measured deviation
    y − x_c (µm). ``update`` refuses a non-finite ``x`` in the quasi-static form; the
    dynamic form lets it through (its output is then NaN, which the loops fault on).
    """

    KERNEL = KERNELS["robust_ntsmc"]
    FINITE_ONLY = False

    def __init__(self, design: RobustDesign = RobustDesign(), model: StageModel = StageModel(),
                 *, period: float, u_min: float = -math.inf, u_max: float = math.inf,
                 slew_rate: float = math.inf) -> None:
        if isinstance(period, bool) or not isinstance(period, (int, float)) \
                or not (math.isfinite(period) and period > 0.0):
            raise ParameterError("period", period, "a finite time > 0 s")
        if math.isnan(u_min) or math.isnan(u_max) or not u_min < u_max:
            raise ParameterError("u_max", u_max, f"a voltage > u_min = {u_min}")
        self.design = design
        self.gains = design.gains()
        self.model = model
        self.period = float(period)
        self.b0 = model.b0 * design.b0_scale
        self.u_min = float(u_min)
        self.u_max = float(u_max)
        if not (isinstance(slew_rate, (int, float)) and slew_rate > 0.0):
            raise ParameterError("slew_rate", slew_rate, "a rate > 0 V/s (inf: none)")
        self.max_step = float(slew_rate) * self.period  # V per period
        if design.discretisation == "quasi_static" and design.nyquist_zero and \
                design.observer_bandwidth_hz > QUASI_STATIC_ZERO_LIMIT_FRACTION / self.period:
            raise ParameterError("observer_bandwidth_hz", design.observer_bandwidth_hz,
                                 f"<= {QUASI_STATIC_ZERO_LIMIT_FRACTION:g} × the rate "
                                 f"({QUASI_STATIC_ZERO_LIMIT_FRACTION / self.period:g} Hz) with "
                                 "the quasi-static discretisation and nyquist_zero")
        if design.notch_hz >= (highest := NOTCH_NYQUIST_FRACTION / self.period):
            raise ParameterError("notch_hz", design.notch_hz,
                                 f"< {highest:g} Hz at {1.0 / self.period:g} Hz (0.45 × the "
                                 "rate: the bilinear map warps a notch nearer Nyquist)")
        self.quasi_static = design.discretisation == "quasi_static"
        # k1 = k2 = η2 = 0 switches the reaching law off (u_r stays at its value)
        self._reaching = design.k1 > 0.0 or design.k2 > 0.0 or design.eta2 > 0.0
        self.observer = ExtendedStateObserver(
            period=self.period, bandwidth_hz=design.observer_bandwidth_hz, b0=self.b0,
            a0=model.a0, a1=model.a1, extended_states=design.extended_states)
        self.disturbance_gain = 2.0 * math.pi * design.observer_bandwidth_hz * self.period
        self._load(kernel.parameter_column(self))  # compiles the step now, not at sample 1

    @property
    def reaching(self) -> bool:
        """k1 = k2 = η2 = 0 switches the reaching law off (u_r stays at its value)."""
        return self._reaching

    @property
    def _command(self) -> tuple[float, float, float] | None:
        """The quasi-static command (x_c, v_c, a_c) of the last sample (None before)."""
        if not self.started:
            return None
        return tuple(float(v) for v in self._z[:3, 0])

    @property
    def input_gain(self) -> float:
        """The input gain the law assumes now, µm/(V·s²): b0·b0_scale, times 1 + θ̂ with
        the adaptation on."""
        P = self._parameters[:kernel.P_ROWS].reshape(-1, 1)
        return self.b0 * float(kernel.gain_factor(0, P, self._state))

    @property
    def disturbance(self) -> float:
        """f̂ of the quasi-static observer, µm/s²."""
        return float(self._z[3, 0]) if self.quasi_static else 0.0

    # the law's state, one store for both discretisations (the kernel's state column)
    row = KernelLaw.state_row
    u_r = row(kernel.U_R, "u_r, the reaching law's integral (µm/s²)")
    sliding_variable = row(kernel.S_ROBUST, "the last sample's sliding variable")
    _last = row(kernel.LAST, "the last output, V (the drive starts at 0 V)")
    held_voltage = row(kernel.U_HELD, "the voltage the observer was told was applied, V")
    saturated = row(kernel.SATURATED, "whether the last output was at a limit (range or slew)",
                    flag=True)
    del row

    @property
    def _previous(self) -> tuple[float, float, float] | None:
        """e2, feedback and xd'' of the last sample (None before the first)."""
        if not self.started:
            return None
        column = self._state[:, 0]
        return (float(column[kernel.E2]), float(column[kernel.FEEDBACK]),
                float(column[kernel.ACCELERATION]))

    @property
    def estimate(self):
        """The observer's (x̂, x̂', f̂, f̂') (dynamic discretisation)."""
        if not self.started:
            return EsoEstimate(math.nan, math.nan, math.nan, math.nan)
        return EsoEstimate(*(float(v) for v in self._z[:, 0]))

    def update(self, x: float, v: float, reference: ReferenceSample, ff: float = 0.0) -> float:
        """u (V) for the measured position ``x`` (µm); ``v`` is not used; ``ff`` (V): a
        feedforward inside the voltage rule."""
        if self.quasi_static and not math.isfinite(float(x)):
            raise ParameterError("x", x, "a finite measured position (µm)")
        return super().update(x, v, reference, ff)


ROBUST_10KHZ = RobustDesign(gain_adaptation_s=0.25)
"""The hand design at 10 kHz (its reasons: docs/robust_ntsmc.md); the tuned gains are
config/controller/robust_ntsmc_10khz.yaml's."""

ROBUST_1KHZ = RobustDesign(discretisation="quasi_static", control_bandwidth_hz=50.0,
                           damping=1.0, observer_bandwidth_hz=8.0, k1=0.0, k2=0.0,
                           b0_scale=1.0, nyquist_zero=True)
"""The hand design at 1 kHz, where the 522 Hz mode is at Nyquist, with the Nyquist zero
on the measurement (tuned: config/controller/robust_ntsmc_1khz.yaml)."""

__all__ = ["ROBUST_10KHZ", "ROBUST_1KHZ", "RobustDesign", "RobustNtsmc", "implicit_feedback",
           "implicit_reaching_step"]
