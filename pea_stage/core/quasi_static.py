"""A 1 kHz NTSMC design that is stable below the stage's 522 Hz resonance.

Why a different design (SPEC section 4): the exact-ZOH law of
:class:`~pea_stage.core.ntsmc.SampledNtsmc` cancels the stiff spring a0·x over one
period; at 1 kHz the resonance (522 Hz) is above Nyquist and that cancellation
diverges. Here the fast mode is never inverted. Instead:

1. An internal *command trajectory* (x_cmd, v_cmd) — a double integrator — is driven
   by the NTSMC error dynamics against the reference,
   ``a_cmd = xd'' − c1 sig^α1(x_cmd − xd) − c2 sig^α2(v_cmd − xd')``. The command is
   an exact double integrator, so its sliding variable s = u_r is identically zero
   and the reaching term drops out. It starts at the measured state, so the published error dynamics e'' = −c1 sig(e) − c2 sig(e')
   govern the real tracking error from the first sample.
2. The voltage is the *quasi-static inversion* of the nominal model along that
   command, evaluated at the middle of the coming hold interval (which removes the
   half-period lag of the zero-order hold):
   ``u_ff = (a0 x_cmd + a1 v_cmd + a_cmd) / b0``.
3. A slow correction on the *measured* deviation d = x − x_cmd (µm) absorbs the
   disturbance and model errors: ``w' = −ki·d``, ``u = u_ff + a0 (w − kp·d) / b0``.
   Its bandwidth (≈ ki) stays far below 2ζ·fn ≈ 29 Hz, the stability limit of
   integral action on this lightly damped stage (SPEC section 5).

``sliding_variable`` is the measured deviation d (µm), the quantity the slow loop
drives to zero. Units: µm, µm/s, µm/s², V, s.
"""

from __future__ import annotations

import math

from .errors import ParameterError
from .gains import NtsmcGains
from .model import StageModel
from .ntsmc import error_feedback
from .reference import ReferenceSample


KI_LIMIT = 40.0  # 1/s: ≈ 6 Hz, a fifth of the 29 Hz limit of integral action
KP_LIMIT = 0.05  # below 2ζ = 0.056


class QuasiStaticNtsmc:
    """NTSMC command generator + quasi-static inversion + slow measured correction.

    ki: integral gain of the correction, 1/s (default 20, ≈ 3 Hz).
    kp: proportional gain of the correction, dimensionless (default 0; it must stay
    below 2ζ ≈ 0.056, or the resonance, with a peak gain of 1/(2ζ) ≈ 18, is excited).
    """

    def __init__(
        self,
        gains: NtsmcGains,
        model: StageModel = StageModel(),
        *,
        period: float,
        ki: float = 20.0,
        kp: float = 0.0,
    ) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ParameterError("period", period, "a finite time > 0 s")
        if not (math.isfinite(ki) and 0.0 <= ki <= KI_LIMIT):
            raise ParameterError("ki", ki, f"0 <= ki <= {KI_LIMIT} 1/s")
        if not (math.isfinite(kp) and 0.0 <= kp < KP_LIMIT):
            raise ParameterError("kp", kp, f"0 <= kp < {KP_LIMIT}")
        self.gains = gains
        self.model = model
        self.period = float(period)
        self.ki = float(ki)
        self.kp = float(kp)
        self.reset()

    def reset(self) -> None:
        self.sliding_variable = 0.0
        self.correction = 0.0  # w, µm (position equivalent of the correction voltage)
        self._command: tuple[float, float] | None = None  # x_cmd, v_cmd

    def update(self, x: float, v: float, reference: ReferenceSample) -> float:
        gains, model, period = self.gains, self.model, self.period
        if self._command is None:
            self._command = (float(x), float(v))
        x_cmd, v_cmd = self._command
        feedback = error_feedback(gains, x_cmd - reference.position, v_cmd - reference.velocity)
        a_cmd = reference.acceleration - feedback
        # Command at the middle of the hold interval.
        half = 0.5 * period
        x_mid = x_cmd + half * v_cmd + 0.125 * period * period * a_cmd
        v_mid = v_cmd + half * a_cmd
        # Slow correction on the measured deviation from the command.
        deviation = float(x) - x_cmd
        self.sliding_variable = deviation
        self.correction -= period * self.ki * deviation
        u = (model.a0 * (x_mid + self.correction - self.kp * deviation)
             + model.a1 * v_mid + a_cmd) / model.b0
        # Advance the command one period (exact for constant a_cmd).
        self._command = (x_cmd + period * v_cmd + 0.5 * period * period * a_cmd,
                         v_cmd + period * a_cmd)
        return u
