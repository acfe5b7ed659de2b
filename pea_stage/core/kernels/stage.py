"""The realistic stage (and the published model's exact ZOH form, its special case) as one
compiled step on tables with a column per run: the single source of the stage's state
equations that :class:`~pea_stage.core.stage.RealisticStage`, the batch loop and the fast
loop call. The stage's physics and its coefficients: :mod:`pea_stage.core.stage.plant`.

Per period, for run i: the command through the DAC and the amplifier's limits, then
``substeps`` sub-steps of the amplifier's slew, the Bouc–Wen increment, the disturbance
p = a·cos x + b·sin x′, the creep modes and both modes (exact ZOH matrices), then the
sensor: noise, ADC, delay line, Thiran all-pass.

Tables (a row per quantity, a column per run): P (:data:`FIELDS`), M (:data:`MODE_FIELDS`
× creep modes × runs), S (:data:`STATE_ROWS`), z (creep modes × runs), history (delay
line rows × runs). A part a run does not have gets coefficients that make it an exact
no-op. :class:`StageTables` builds them from single-run stage objects (their
``kernel_coefficients()``); :func:`advance_all` steps every run, :func:`advance_one` the
one run of a single stage's tables (:class:`~pea_stage.core.stage.RealisticStage`). The
Bouc–Wen increment: :mod:`.hysteresis`. Units: µm, µm/s, V, s.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..errors import ParameterError
from ..jit import HAVE_NUMBA, compiled, kernel
from .hysteresis import bouc_wen_increment as bouc_wen

FIELDS = ("p11", "p12", "p21", "p22", "gw1", "gw2", "gp1", "gp2", "r1", "r2",
          "q11", "q12", "q21", "q22", "hw1", "hw2", "hr1", "hr2",
          "dac", "dac_lo", "dac_lsb", "dac_max", "amp_lo", "amp_hi", "max_move",
          "hyst", "bw_a", "bw_beta", "bw_gamma", "drive_gain", "sigma",
          "adc", "adc_lo", "adc_lsb", "adc_max", "delay", "cos_gain", "sin_gain",
          "k11", "k12", "k21", "k22", "hp1", "hp2", "allpass", "ap_eta")
"""Mode 1 over one sub-step (state matrix, drive W, disturbance p and ramp-slope columns);
mode 2 (zero where none); the DAC (on, range low, LSB, top code), the amplifier (limits,
V per sub-step: inf no slew); Bouc–Wen (on, A, β, γ, d); the sensor (noise µm RMS, ADC on,
low, LSB, top code, delay samples), p's gains, mode 1 into a series mode 2, the Thiran
all-pass (on, η)."""
(P11, P12, P21, P22, GW1, GW2, GP1, GP2, R1, R2, Q11, Q12, Q21, Q22, HW1, HW2, HR1, HR2,
 DAC, DAC_LO, DAC_LSB, DAC_MAX, AMP_LO, AMP_HI, MAX_MOVE, HYST, BW_A, BW_BETA, BW_GAMMA,
 DRIVE_GAIN, SIGMA, ADC, ADC_LO, ADC_LSB, ADC_MAX, DELAY, COS_GAIN, SIN_GAIN,
 K11, K12, K21, K22, HP1, HP2, ALLPASS, AP_ETA) = range(len(FIELDS))
MODE_FIELDS = ("cx", "cv", "dx", "dv", "ez", "fz", "rz")
"""Per creep mode: into mode 1 (x, v), into mode 2 (x, v), its decay, drive and ramp gains."""
CX, CV, DX, DV, EZ, FZ, RZ = range(len(MODE_FIELDS))
STATE_ROWS = ("x1", "v1", "x2", "v2", "h", "ua", "measured", "ap_in", "ap_out")
"""Both modes' x, v (µm, µm/s), the Bouc–Wen state and the amplifier's output (V), the
measurement the law reads now and the all-pass's last input and output (µm)."""
X1, V1, X2, V2, H, UA, MEASURED, AP_IN, AP_OUT = range(len(STATE_ROWS))


@kernel
def _quantise(value, lo, lsb, top):
    """The nearest level lo + code·lsb, code in 0..top: a value beyond the range, however
    far (±inf too), reads as its end; NaN stays NaN. Clipped before the floor: compiled,
    the floor is an int64, which 1e300 or inf would overflow."""
    code = (value - lo) / lsb + 0.5
    if code != code:
        return code
    return lo + math.floor(min(max(code, 0.0), top)) * lsb


@kernel
def _drive_substep(i, target, dt, P, S):
    """Move run i's amplifier towards ``target`` for one sub-step: (W's mean over it,
    the slope of W's ramp part: 0 without slew). u ramps for the fraction f of the
    sub-step, then holds: its mean, and the slope of the zero-mean ramp with the same
    first moment, (Δu/dt)·(3f − 2f²); h's mean along the ramp by Simpson's rule."""
    ua = S[UA, i]
    delta = target - ua
    hyst = P[HYST, i] != 0.0
    d = P[DRIVE_GAIN, i]
    if delta == 0.0:
        return (d * ua - S[H, i] if hyst else ua), 0.0
    limit = P[MAX_MOVE, i]
    if delta > limit:
        ub, frac = ua + limit, 1.0
    elif delta < -limit:
        ub, frac = ua - limit, 1.0
    else:
        ub, frac = target, (abs(delta) / limit if limit != math.inf else 0.0)
    S[UA, i] = ub
    mean = ub - 0.5 * frac * (ub - ua)
    shape = frac * (3.0 - 2.0 * frac) / dt
    if not hyst:
        return mean, (ub - ua) * shape
    A, beta, gamma = P[BW_A, i], P[BW_BETA, i], P[BW_GAMMA, i]
    ha = S[H, i]
    if frac == 0.0:  # no slew: the voltage jumps, h follows it at once
        hb = bouc_wen(ha, ub - ua, A, beta, gamma, d)
        S[H, i] = hb
        return d * ub - hb, 0.0
    half = 0.5 * (ub - ua)
    hm = bouc_wen(ha, half, A, beta, gamma, d)
    hb = bouc_wen(hm, half, A, beta, gamma, d)
    S[H, i] = hb
    ramp = (d * (ub - ua) - (hb - ha)) * shape
    return d * mean - (frac * (ha + 4.0 * hm + hb) / 6.0 + (1.0 - frac) * hb), ramp


@kernel
def sense(i, x, noise, P):
    """The sensor chain at true position x (µm) with a standard normal draw: noise, ADC."""
    y = x
    if P[SIGMA, i] != 0.0:
        y += P[SIGMA, i] * noise
    if P[ADC, i] != 0.0:
        y = _quantise(y, P[ADC_LO, i], P[ADC_LSB, i], P[ADC_MAX, i])
    return y


@kernel
def stage_step(i, u, noise, slot, substeps, dt, P, M, S, z, history):
    """Hold u (V) on run i for one period, then write its sensor sample to
    history[slot] and its measurement (S[MEASURED]). z: (modes, N) creep states."""
    if P[DAC, i] != 0.0:
        u = _quantise(u, P[DAC_LO, i], P[DAC_LSB, i], P[DAC_MAX, i])
    target = min(max(u, P[AMP_LO, i]), P[AMP_HI, i])
    x1, v1, x2, v2 = S[X1, i], S[V1, i], S[X2, i], S[V2, i]
    modes = z.shape[0]
    for _ in range(substeps):
        w, c = _drive_substep(i, target, dt, P, S)
        p = P[COS_GAIN, i] * math.cos(x1 + x2) + P[SIN_GAIN, i] * math.sin(v1 + v2)
        zx = zv = zx2 = zv2 = 0.0
        for j in range(modes):
            zx += M[CX, j, i] * z[j, i]
            zv += M[CV, j, i] * z[j, i]
            zx2 += M[DX, j, i] * z[j, i]
            zv2 += M[DV, j, i] * z[j, i]
        x2, v2 = (P[Q11, i] * x2 + P[Q12, i] * v2 + P[HW1, i] * w + zx2 + P[HR1, i] * c
                  + P[K11, i] * x1 + P[K12, i] * v1 + P[HP1, i] * p,
                  P[Q21, i] * x2 + P[Q22, i] * v2 + P[HW2, i] * w + zv2 + P[HR2, i] * c
                  + P[K21, i] * x1 + P[K22, i] * v1 + P[HP2, i] * p)
        x1, v1 = (P[P11, i] * x1 + P[P12, i] * v1 + P[GW1, i] * w + P[GP1, i] * p + zx
                  + P[R1, i] * c,
                  P[P21, i] * x1 + P[P22, i] * v1 + P[GW2, i] * w + P[GP2, i] * p + zv
                  + P[R2, i] * c)
        for j in range(modes):
            z[j, i] = M[EZ, j, i] * z[j, i] + M[FZ, j, i] * w + M[RZ, j, i] * c
    S[X1, i], S[V1, i], S[X2, i], S[V2, i] = x1, v1, x2, v2
    y = sense(i, x1 + x2, noise, P)
    rows = history.shape[0]
    history[slot, i] = y
    S[MEASURED, i] = _allpass(i, history[(slot - int(P[DELAY, i])) % rows, i], P, S)


@kernel
def _allpass(i, y, P, S):
    """The fractional part of run i's sensor delay: the first-order Thiran all-pass (y
    where it is off)."""
    if P[ALLPASS, i] == 0.0:
        return y
    eta = P[AP_ETA, i]
    out = eta * y + S[AP_IN, i] - eta * S[AP_OUT, i]
    S[AP_IN, i], S[AP_OUT, i] = y, out
    return out


def _advance_all(u, noise, substeps, dt, P, M, S, z, history, slot):
    """Every run one period (u, noise: (N,)); the history's next row."""
    rows = history.shape[0]
    next_slot = (slot[0] + 1) % rows
    for i in range(u.shape[0]):
        stage_step(i, u[i], noise[i], next_slot, substeps, dt, P, M, S, z, history)
    slot[0] = next_slot


advance_all = compiled(_advance_all) if HAVE_NUMBA else _advance_all


def _advance_one(u, noise, substeps, dt, P, M, S, z, history, slot):
    """Run 0 one period (the single-run stage's step: u, noise scalars); its true (x, v)."""
    next_slot = (slot[0] + 1) % history.shape[0]
    stage_step(0, u, noise, next_slot, substeps, dt, P, M, S, z, history)
    slot[0] = next_slot
    return S[X1, 0] + S[X2, 0], S[V1, 0] + S[V2, 0]


advance_one = compiled(_advance_one) if HAVE_NUMBA else _advance_one


def run_coefficients(parts: dict) -> dict:
    """One run's FIELDS (and "modes", "period", "substeps", "seed")
    from a stage's ``kernel_coefficients()``: its matrices by name, ``modes`` as (cx, cv,
    dx, dv, ez, fz, rz: MODE_FIELDS) per creep mode, ``mode2`` (q11 … hr2) or None, ``hyst`` (A, β, γ,
    d) or None, ``series`` (k11 … hp2), ``eta`` (the all-pass) or None."""
    out = {k: parts[k] for k in ("p11", "p12", "p21", "p22", "gw1", "gw2", "gp1", "gp2",
                                  "r1", "r2", "dac", "dac_lo", "dac_lsb", "dac_max", "amp_lo",
                                  "amp_hi", "max_move", "sigma", "adc", "adc_lo", "adc_lsb",
                                  "adc_max", "delay", "cos_gain", "sin_gain", "period",
                                  "substeps", "seed")}
    out.update(zip(FIELDS[Q11:HR2 + 1], parts["mode2"] or (0.0,) * 8))
    hyst = parts["hyst"]
    out.update(hyst=hyst is not None,
               **dict(zip(("bw_a", "bw_beta", "bw_gamma", "drive_gain"),
                          (1.0, 0.0, 0.0, 1.0) if hyst is None else hyst)))
    out.update(zip(FIELDS[K11:HP2 + 1], parts["series"]))
    out.update(allpass=parts["eta"] is not None, ap_eta=parts["eta"] or 0.0)
    out["modes"] = parts["modes"]
    return out


class StageTables:
    """The tables of N stages, one per single-run stage object given (each with a
    ``kernel_coefficients()``: RealisticStage, MeasuredStage), all with one period and
    number of sub-steps; :meth:`reset` sets their state, :meth:`draw_noise` draws their
    sensors' noise (each run its own ``numpy.random.default_rng(seed)`` stream, drawn as
    the single-run stage draws it), :meth:`advance` steps all of them one period."""

    def __init__(self, stages: Sequence) -> None:
        stages = list(stages)
        if not stages:
            raise ParameterError("stages", "[]", "at least one stage")
        for stage in stages:
            if not hasattr(stage, "kernel_coefficients"):
                raise ParameterError("stages", type(stage).__name__,
                                     "RealisticStage or MeasuredStage objects")
        runs = [run_coefficients(stage.kernel_coefficients()) for stage in stages]
        for key in ("period", "substeps"):
            values = sorted({r[key] for r in runs})
            if len(values) > 1:
                raise ParameterError(f"stages' {key}", values, "one value shared by every run")
        self.n = len(runs)
        self.period = runs[0]["period"]
        self.substeps = int(runs[0]["substeps"])
        self.dt = self.period / self.substeps
        self.seeds = [r["seed"] for r in runs]
        self.table = np.ascontiguousarray(np.array([[float(r[f]) for r in runs] for f in FIELDS]))
        m = max(len(r["modes"]) for r in runs)
        self.modes = np.zeros((len(MODE_FIELDS), m, self.n))
        for i, r in enumerate(runs):
            if r["modes"]:
                self.modes[:, :len(r["modes"]), i] = np.asarray(r["modes"], dtype=float).T
        self.rows = int(self.table[DELAY].max()) + 1

    @property
    def sigma(self) -> np.ndarray:
        return self.table[SIGMA]

    def reset(self, x0=0.0, v0=0.0) -> None:
        """State (x0, v0) (µm, µm/s; scalars or shape (N,)) with 0 V applied, the noise
        restarted from each seed, the delay line filled with the first measurement."""
        n = self.n
        self.rngs = [np.random.default_rng(seed) for seed in self.seeds]
        first = self.draw_noise(1)[:, 0]
        self.state = np.zeros((len(STATE_ROWS), n))
        self.state[X1] = np.broadcast_to(np.asarray(x0, dtype=float), (n,))
        self.state[V1] = np.broadcast_to(np.asarray(v0, dtype=float), (n,))
        y0 = np.array([sense(i, self.state[X1, i], first[i], self.table) for i in range(n)])
        self.state[MEASURED] = self.state[AP_IN] = self.state[AP_OUT] = y0
        self.z = np.zeros((self.modes.shape[1], n))
        self.history = np.tile(y0, (self.rows, 1))
        self.slot = np.zeros(1, dtype=np.int64)

    def draw_noise(self, count: int) -> np.ndarray:
        """The next ``count`` standard normal draws of every run's stream, (N, count)
        (zeros for runs without noise, which draw nothing)."""
        out = np.zeros((self.n, count))
        for i, (rng, sigma) in enumerate(zip(self.rngs, self.sigma)):
            if sigma:
                out[i] = rng.standard_normal(count)
        return out

    def advance(self, u, noise=None) -> None:
        """Hold u (N,) V for one period; ``noise`` (N,): the next sensor draws (default:
        each run's stream)."""
        if noise is None:
            noise = self.draw_noise(1)[:, 0]
        advance_all(np.asarray(u, dtype=float).reshape(self.n), np.asarray(noise, dtype=float),
                    self.substeps, self.dt, self.table, self.modes, self.state, self.z,
                    self.history, self.slot)

    def measure(self) -> np.ndarray:
        return self.state[MEASURED].copy()

    @property
    def x(self) -> np.ndarray:
        return self.state[X1] + self.state[X2]

    @property
    def v(self) -> np.ndarray:
        return self.state[V1] + self.state[V2]

    def kernel_args(self):
        """(substeps, dt, P, M, S, z, history, slot) for the compiled loops."""
        return (self.substeps, self.dt, self.table, self.modes, self.state, self.z,
                self.history, self.slot)


__all__ = ["FIELDS", "MODE_FIELDS", "STATE_ROWS", "StageTables", "advance_all", "advance_one",
           "bouc_wen", "sense", "stage_step"]
