"""The robust NTSMC's input-gain adaptation: θ̂, the factor 1 + θ̂ on the law's assumed
input gain b̂ = b0·b0_scale, fitted to the observer's disturbance while the reference
moves (docs/robust_ntsmc.md §11; RobustDesign.gain_adaptation_s).

A kernel of the robust law's compiled step (:mod:`pea_stage.core.kernels.robust`), on
GAIN_STATE_ROWS rows of its state table from a base row. Units: µm/s² (accelerations,
the model's input b̂·u), s.
"""

from __future__ import annotations

import math

from .jit import kernel

GAIN_ERROR_RANGE = (-0.4, 1.0)
"""The bounds of θ̂: the adapted input gain stays within 0.6 … 2 × b0·b0_scale. Below is
the direction in which the loop loses margin: with the shipped gains on `realistic`
(whose gain is b0) the assumed gain at 0.8, 0.7, 0.6 × b0·b0_scale leaves 2.61, 2.33
samples of delay margin and an unstable linear loop (3.05 at 1); a drive 30 % under
the model's needs θ̂ ≈ −0.28."""
GAIN_ADAPTATION_BAND_HZ = 30.0
"""The fit's low-pass: more than a decade under the observer (400 Hz shipped), whose lag
would bias the fit at the corners of a triangle."""
GAIN_ADAPTATION_HIGH_PASS_S = 0.1
"""The fit's high-pass (s): it removes the slow part of the disturbance (creep and
drift, seconds) and the start (the filters start at the first sample, u at 0 V) within
0.1 s; a 10 Hz triangle passes (corner 1.6 Hz)."""
GAIN_ADAPTATION_FLOOR_V = 0.01
"""The reference motion (as the model's input, V) under which the fit slows down."""

GAIN_ADAPTATION_WARM_UP = 3.0
"""The fit starts GAIN_ADAPTATION_WARM_UP × the high-pass's time after a reset (0.3 s):
the filters start at the first sample, the input from 0 V, the observer from f̂ = 0,
and until the high-pass has forgotten that start, its decay correlates with any
reference motion (measured: a 1 Hz sine from its low point drove θ̂ to −0.59 in
0.125 s, and the loop at that gain was unstable)."""
GAIN_ADAPTATION_CLIP = 1.0
"""The fit's error g̃ − θ̂ r̃ is clipped to ± this × the band's RMS instrument
(√(ε + q̃² + Q)): an error larger than the whole model input the reference asks
for is a transient (a kick, a limit, a start), not a gain; it moves θ̂ by at most
T/τ per sample."""

GAIN_STATE_ROWS = ("gain_error", "band_input", "slow_input", "band_disturbance",
                   "slow_disturbance", "band_reference", "slow_reference", "reference_power",
                   "warm_up")
"""θ̂, then the band's low-passed and slow parts of r, g and q, the mean power of q̃,
and the samples left before the fit starts."""
(THETA, BAND_INPUT, SLOW_INPUT, BAND_DISTURBANCE, SLOW_DISTURBANCE, BAND_REFERENCE,
 SLOW_REFERENCE, REFERENCE_POWER, WARM_UP) = range(len(GAIN_STATE_ROWS))


def adaptation_rows(law) -> tuple[float, float, float, float]:
    """The parameter rows of a RobustNtsmc's adaptation: T/τ (0: off), the band's
    low-pass 1 − exp(−2π f_b T) and high-pass T/τ_hp, and the floor ε = (b̂·u_floor)²,
    (µm/s²)²."""
    tau = float(law.design.gain_adaptation_s)
    if tau == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    band = 1.0 - math.exp(-2.0 * math.pi * GAIN_ADAPTATION_BAND_HZ * law.period)
    floor = (law.b0 * GAIN_ADAPTATION_FLOOR_V) ** 2
    return law.period / tau, band, law.period / GAIN_ADAPTATION_HIGH_PASS_S, floor


@kernel
def adapt_input_gain(i, first, saturated, rate, band, high_pass, floor, r, f_hat, q, S, base):
    """One step of θ̂ for run i, after the sample's output is set: the change of θ̂ times
    r, by which the caller shifts f̂ (so that f̂ + θ̂·r, what the law cancels, does not
    jump).

    r: b̂·u, u the input over the observer's last period (the delayed one with a loop
    delay); f_hat: the observer's f̂ then; q: a0·xd + a1·xd' + xd'', what b̂·u is for the
    model along the reference; rate, band, high_pass, floor: :func:`adaptation_rows`;
    S[base + THETA … base + REFERENCE_POWER, i]: the state.

    With the input gain wrong by θ, f = θ·b̂·u + d, so the whole miss against b̂ alone,
    g = f̂ + θ̂·r, is fitted against r. The fit's instrument is q, not r: the part of u
    that the loop spends on d (creep, noise, drift) is correlated with d and would bias
    a least-squares fit (at rest, toward θ = −1); the reference is not. All three go
    through the same band: a low-pass at f_b (the observer lags f by ≈ 1/ω_o; well
    below ω_o that lag does not bias the fit) and a high-pass at τ_hp (the slow part
    of d). θ̂ += (T/τ)·q̃(g̃ − θ̂ r̃)/(ε + q̃² + Q), Q the mean of q̃² over τ: it converges
    in ≈ τ while the reference moves, does not move while it rests, and stops while the
    output is limited (f̂ then holds what the limit took) and for a warm-up after a reset
    (GAIN_ADAPTATION_WARM_UP); the error is clipped (GAIN_ADAPTATION_CLIP). θ̂ stays in
    GAIN_ERROR_RANGE.
    """
    theta = S[base + THETA, i]
    g = f_hat + theta * r
    if first:
        S[base + BAND_INPUT, i], S[base + SLOW_INPUT, i] = r, r
        S[base + BAND_DISTURBANCE, i], S[base + SLOW_DISTURBANCE, i] = g, g
        S[base + BAND_REFERENCE, i], S[base + SLOW_REFERENCE, i] = q, q
        S[base + WARM_UP, i] = math.ceil(GAIN_ADAPTATION_WARM_UP / high_pass)
        return 0.0
    r_band = _band(i, r, band, high_pass, S, base + BAND_INPUT, base + SLOW_INPUT)
    g_band = _band(i, g, band, high_pass, S, base + BAND_DISTURBANCE, base + SLOW_DISTURBANCE)
    q_band = _band(i, q, band, high_pass, S, base + BAND_REFERENCE, base + SLOW_REFERENCE)
    power = base + REFERENCE_POWER
    S[power, i] += rate * (q_band * q_band - S[power, i])
    if S[base + WARM_UP, i] > 0.0:
        S[base + WARM_UP, i] -= 1.0
        return 0.0
    if saturated:
        return 0.0
    scale = floor + q_band * q_band + S[power, i]
    limit = GAIN_ADAPTATION_CLIP * math.sqrt(scale)
    error = min(max(g_band - theta * r_band, -limit), limit)
    step = rate * q_band * error / scale
    new = min(max(theta + step, GAIN_ERROR_RANGE[0]), GAIN_ERROR_RANGE[1])
    S[base + THETA, i] = new
    return (new - theta) * r


@kernel
def _band(i, value, band, high_pass, S, low_row, slow_row):
    """``value`` through the band: low-passed into S[low_row], its slow part into
    S[slow_row]; returns the difference."""
    S[low_row, i] += band * (value - S[low_row, i])
    S[slow_row, i] += high_pass * (S[low_row, i] - S[slow_row, i])
    return S[low_row, i] - S[slow_row, i]


__all__ = ["GAIN_ADAPTATION_BAND_HZ", "GAIN_ADAPTATION_CLIP", "GAIN_ADAPTATION_FLOOR_V",
           "GAIN_ADAPTATION_HIGH_PASS_S", "GAIN_ADAPTATION_WARM_UP", "GAIN_ERROR_RANGE",
           "GAIN_STATE_ROWS", "adapt_input_gain", "adaptation_rows"]
