"""N realistic stages advanced together: :class:`~pea_stage.core.stage.RealisticStage`
vectorised across runs.

Every run keeps its own parts, model error, sensor seed and drive; a part a run does
not have gets coefficients that make it an exact no-op for that run (no creep mode:
zero weights; no second mode: zero matrix; no hysteresis: h = 0, gain 1; no slew:
an infinite step; no DAC/ADC: a mask). The discretisation coefficients are read from
a single-run ``RealisticStage`` built per run, so both share one source of truth.

Shapes: N runs, M = the most creep modes of any run, L = 1 + the longest sensor
delay. Per-run arrays have shape (N,), creep arrays (M, N), the sensor's delay line
(L, N). Units as in RealisticStage: µm, µm/s, V, s.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from ..closed_loop import MeasuredStage
from ..errors import ParameterError
from ..model import TrigDisturbance
from ..stage import RealisticStage
from ..jit import kernel


class StageArrays(NamedTuple):
    """Per-run coefficients (see module docstring for shapes)."""

    p11: np.ndarray    # first mode over one sub-step: state matrix, drive W,
    p12: np.ndarray    #   disturbance p and ramp-slope columns
    p21: np.ndarray
    p22: np.ndarray
    gw1: np.ndarray
    gw2: np.ndarray
    gp1: np.ndarray
    gp2: np.ndarray
    r1: np.ndarray
    r2: np.ndarray
    q11: np.ndarray    # second mode (zero where a run has none)
    q12: np.ndarray
    q21: np.ndarray
    q22: np.ndarray
    hw1: np.ndarray
    hw2: np.ndarray
    hr1: np.ndarray
    hr2: np.ndarray
    dx: np.ndarray     # (M, N): creep into the second mode
    dv: np.ndarray
    cx: np.ndarray     # (M, N): creep into the first mode
    cv: np.ndarray
    ez: np.ndarray     # (M, N): creep modes' own decay, drive and ramp gains
    fz: np.ndarray
    rz: np.ndarray
    dac: np.ndarray    # bool: DAC on
    dac_lo: np.ndarray
    dac_lsb: np.ndarray
    dac_max: np.ndarray
    amp_lo: np.ndarray
    amp_hi: np.ndarray
    max_move: np.ndarray  # V per sub-step (inf: no slew limit)
    hyst: np.ndarray   # bool: Bouc–Wen on
    bw_a: np.ndarray
    bw_beta: np.ndarray
    bw_gamma: np.ndarray
    drive_gain: np.ndarray  # d (1 without hysteresis)
    sigma: np.ndarray  # sensor noise, µm RMS
    adc: np.ndarray    # bool: ADC on
    adc_lo: np.ndarray
    adc_lsb: np.ndarray
    adc_max: np.ndarray
    delay: np.ndarray  # int64 samples
    cos_gain: np.ndarray
    sin_gain: np.ndarray
    k11: np.ndarray    # mode 1 (x1, v1, p) into a series second mode (zero otherwise)
    k12: np.ndarray
    k21: np.ndarray
    k22: np.ndarray
    hp1: np.ndarray
    hp2: np.ndarray
    allpass: np.ndarray  # bool: a fractional sensor delay's Thiran all-pass on
    ap_eta: np.ndarray   # its coefficient (0 where off)
    dt: float          # sub-step, s
    substeps: int


PER_RUN_FIELDS = tuple(f for f in StageArrays._fields
                       if f not in ("dx", "dv", "cx", "cv", "ez", "fz", "rz", "dt", "substeps"))
MODE_FIELDS = ("cx", "cv", "dx", "dv", "ez", "fz", "rz")
STATE_ROWS = ("x1", "v1", "x2", "v2", "h", "ua", "measured", "ap_in", "ap_out")


class StageState(NamedTuple):
    """The state; x1 … measured are rows of ``table`` (STATE_ROWS), one memory."""

    x1: np.ndarray
    v1: np.ndarray
    x2: np.ndarray
    v2: np.ndarray
    z: np.ndarray         # (M, N) creep modes, V
    h: np.ndarray         # Bouc–Wen state, V
    ua: np.ndarray        # amplifier output, V
    history: np.ndarray   # (L, N) sensed positions, µm
    measured: np.ndarray  # the measurement the controller reads now, µm
    slot: np.ndarray      # (1,) int64: the row of history written last
    table: np.ndarray     # (9, N): STATE_ROWS
    ap_in: np.ndarray     # the all-pass's last input and output, µm
    ap_out: np.ndarray


# -- kernels (numpy, or compiled by numba: see jit.py) --------------------------

@kernel
def _evolve(h, a, k, q):
    """h after progress q along dh/dq = a − k·h (exact), elementwise."""
    k_safe = np.where(k == 0.0, 1.0, k)
    return np.where(k == 0.0, h + a * q, h + (a - k * h) * (-np.expm1(-k * q)) / k_safe)


@kernel
def bouc_wen(h, du, A, beta, gamma, d):
    """:func:`~pea_stage.core.stage.bouc_wen_increment` elementwise (A·d > 0)."""
    s = np.where(du > 0.0, 1.0, -1.0)
    q = np.abs(du)
    a = s * A * d
    toward = h * s < 0.0  # h moves towards zero first, with k = β − γ
    k0 = beta - gamma
    ad = A * d
    magnitude = np.abs(h)
    q0 = np.where(k0 == 0.0, magnitude / ad,
                  np.log1p(k0 * magnitude / ad) / np.where(k0 == 0.0, 1.0, k0))
    inside = toward & (q0 >= q)
    h_inside = _evolve(h, a, k0, q)
    h_rest = _evolve(np.where(toward, 0.0, h), a, beta + gamma, np.where(toward, q - q0, q))
    return np.where(du == 0.0, h, np.where(inside, h_inside, h_rest))


@kernel
def _command(u, P):
    """The amplifier's target: DAC level of u within the amplifier limits, V."""
    code = np.minimum(np.maximum(np.floor((u - P.dac_lo) / P.dac_lsb + 0.5), 0.0), P.dac_max)
    u = np.where(P.dac, P.dac_lo + code * P.dac_lsb, u)
    return np.minimum(np.maximum(u, P.amp_lo), P.amp_hi)


@kernel
def _drive_substep(target, P, S):
    """Move the amplifier towards target for one sub-step: (W's mean, ramp slope)."""
    ua = S.ua
    delta = target - ua
    limit = P.max_move
    up = delta > limit
    down = delta < -limit
    ub = np.where(up, ua + limit, np.where(down, ua - limit, target))
    frac = np.where(up | down, 1.0, np.abs(delta) / limit)
    mean = ub - 0.5 * frac * (ub - ua)
    shape = frac * (3.0 - 2.0 * frac) / P.dt
    jump = frac == 0.0  # no slew: h follows the whole increment at once
    half = 0.5 * (ub - ua)
    ha = S.h
    hm = bouc_wen(ha, np.where(jump, ub - ua, half), P.bw_a, P.bw_beta, P.bw_gamma, P.drive_gain)
    hb = bouc_wen(hm, np.where(jump, 0.0, half), P.bw_a, P.bw_beta, P.bw_gamma, P.drive_gain)
    hm = np.where(P.hyst, hm, 0.0)
    hb = np.where(P.hyst, hb, 0.0)
    d = P.drive_gain
    ramp = (d * (ub - ua) - (hb - ha)) * shape
    w = d * mean - (frac * (ha + 4.0 * hm + hb) / 6.0 + (1.0 - frac) * hb)
    S.ua[:] = ub
    S.h[:] = hb
    return w, ramp


@kernel
def _sense(x, noise, P):
    """Sensor chain at the current true position x: noise, then ADC."""
    y = x + P.sigma * noise
    code = np.minimum(np.maximum(np.floor((y - P.adc_lo) / P.adc_lsb + 0.5), 0.0), P.adc_max)
    return np.where(P.adc, P.adc_lo + code * P.adc_lsb, y)


@kernel
def stage_advance(u, noise, P, S):
    """Hold u (V, shape (N,)) for one period; then sense with ``noise`` (N,)."""
    target = _command(u, P)
    x1, v1, x2, v2, z = S.x1.copy(), S.v1.copy(), S.x2.copy(), S.v2.copy(), S.z
    for _ in range(P.substeps):
        w, c = _drive_substep(target, P, S)
        p = P.cos_gain * np.cos(x1 + x2) + P.sin_gain * np.sin(v1 + v2)
        zx = np.zeros_like(x1)
        zv = np.zeros_like(x1)
        zx2 = np.zeros_like(x1)
        zv2 = np.zeros_like(x1)
        for j in range(z.shape[0]):
            zx = zx + P.cx[j] * z[j]
            zv = zv + P.cv[j] * z[j]
            zx2 = zx2 + P.dx[j] * z[j]
            zv2 = zv2 + P.dv[j] * z[j]
        x2, v2 = (P.q11 * x2 + P.q12 * v2 + P.hw1 * w + zx2 + P.hr1 * c
                  + P.k11 * x1 + P.k12 * v1 + P.hp1 * p,
                  P.q21 * x2 + P.q22 * v2 + P.hw2 * w + zv2 + P.hr2 * c
                  + P.k21 * x1 + P.k22 * v1 + P.hp2 * p)
        x1, v1 = (P.p11 * x1 + P.p12 * v1 + P.gw1 * w + P.gp1 * p + zx + P.r1 * c,
                  P.p21 * x1 + P.p22 * v1 + P.gw2 * w + P.gp2 * p + zv + P.r2 * c)
        for j in range(z.shape[0]):
            z[j] = P.ez[j] * z[j] + P.fz[j] * w + P.rz[j] * c
    S.x1[:] = x1
    S.v1[:] = v1
    S.x2[:] = x2
    S.v2[:] = v2
    rows = S.history.shape[0]
    slot = (S.slot[0] + 1) % rows
    S.slot[0] = slot
    S.history[slot] = _sense(x1 + x2, noise, P)
    n = x1.shape[0]
    index = ((slot - P.delay) % rows) * n + np.arange(n)
    S.measured[:] = _allpass(S.history.reshape(-1)[index], P, S)


@kernel
def _allpass(y, P, S):
    """The Thiran all-pass of a fractional delay where it is on (y elsewhere)."""
    out = P.ap_eta * y + S.ap_in - P.ap_eta * S.ap_out
    S.ap_in[:] = y
    S.ap_out[:] = out
    return np.where(P.allpass, out, y)


# -- the batch of stages -----------------------------------------------------------

def _coefficients(stage) -> dict:
    """One run's coefficients, read from its single-run stage object."""
    if isinstance(stage, MeasuredStage):
        s = stage.stage
        g1, g2 = s._g1, s._g2
        disturbance = s.disturbance
        out = dict(p11=s._p11, p12=s._p12, p21=s._p21, p22=s._p22, gw1=g1, gw2=g2,
                   gp1=g1 * s._inv_b0, gp2=g2 * s._inv_b0, r1=0.0, r2=0.0, modes=[],
                   mode2=None, dac=False, dac_lo=0.0, dac_lsb=1.0, dac_max=0.0,
                   amp_lo=-math.inf, amp_hi=math.inf, max_move=math.inf, hyst=None,
                   sigma=0.0, adc=False, adc_lo=0.0, adc_lsb=1.0, adc_max=0.0, delay=0,
                   seed=0, substeps=s.substeps, period=s.period, series=(0.0,) * 6, eta=None)
    elif isinstance(stage, RealisticStage):
        s = stage
        disturbance = s.disturbance
        if s._simple:  # RealisticStage's ZOH form: g·(W + p/b0)
            gw1, gw2 = s._g1, s._g2
            gp1, gp2 = s._g1 * s._inv_b0, s._g2 * s._inv_b0
            modes, mode2 = [], None
        else:
            gw1, gw2, gp1, gp2 = s._gw1, s._gw2, s._gp1, s._gp2
            modes = list(zip(s._cx, s._cv, s._ez, s._fz, s._rz,
                             s._dx if s._mode2 else [0.0] * s._n_creep,
                             s._dv if s._mode2 else [0.0] * s._n_creep))
            mode2 = (s._q11, s._q12, s._q21, s._q22, s._hw1, s._hw2, s._hr1, s._hr2) \
                if s._mode2 else None
        out = dict(p11=s._p11, p12=s._p12, p21=s._p21, p22=s._p22, gw1=gw1, gw2=gw2,
                   gp1=gp1, gp2=gp2, r1=s._r1, r2=s._r2, modes=modes, mode2=mode2,
                   dac=s._dac, dac_lo=s._dac_lo, dac_lsb=s._dac_lsb,
                   dac_max=float(s._dac_max_code), amp_lo=s._amp_lo, amp_hi=s._amp_hi,
                   max_move=s._max_move, hyst=s._bw if s._hyst is not None else None,
                   sigma=s._sigma, adc=s._adc, adc_lo=s._adc_lo, adc_lsb=s._adc_lsb,
                   adc_max=float(s._adc_max_code), delay=s._delay, seed=s._seed,
                   substeps=s.substeps, period=s.period, series=_series_coefficients(s),
                   eta=s._eta)
    else:
        raise ParameterError("stages", type(stage).__name__,
                             "RealisticStage or MeasuredStage objects")
    if type(disturbance) is not TrigDisturbance:
        raise ParameterError("stage.disturbance", type(disturbance).__name__,
                             "a TrigDisturbance (the batch evaluates p = a·cos x + b·sin x')")
    out.update(cos_gain=disturbance.cos_gain, sin_gain=disturbance.sin_gain)
    return out


class BatchStage:
    """N stages, one per single-run stage given (RealisticStage or MeasuredStage),
    all with the same period and substeps.

    ``reset(x0, v0)`` (µm, µm/s; scalars or shape (N,)); ``advance(u)`` with u of
    shape (N,) V; ``measure()`` → (N,) µm; ``x``, ``v`` → true state (N,).
    Each run's sensor noise is its own ``numpy.random.default_rng(seed)`` stream,
    drawn as the single-run stage draws it (block draws of standard_normal equal
    successive draws, tested).
    """

    def __init__(self, stages: Sequence) -> None:
        stages = list(stages)
        if not stages:
            raise ParameterError("stages", "[]", "at least one stage")
        runs = [_coefficients(s) for s in stages]
        for key in ("period", "substeps"):
            values = sorted({r[key] for r in runs})
            if len(values) > 1:
                raise ParameterError(f"stages' {key}", values, "one value shared by every run")
        self.n = len(runs)
        self.period = runs[0]["period"]
        m = max(len(r["modes"]) for r in runs)
        self.arrays = _build_arrays(runs, m)
        self.seeds = [r["seed"] for r in runs]
        self.rows = int(self.arrays.delay.max()) + 1
        # the same coefficients as tables, for the per-run kernels (scalar.py)
        self.table = np.array([np.asarray(getattr(self.arrays, f), dtype=float)
                               for f in PER_RUN_FIELDS])
        self.modes = np.array([getattr(self.arrays, f) for f in MODE_FIELDS])  # (7, M, N)

    def reset(self, x0=0.0, v0=0.0) -> None:
        n, shape = self.n, (self.n,)
        x1 = np.broadcast_to(np.asarray(x0, dtype=float), shape).copy()
        v1 = np.broadcast_to(np.asarray(v0, dtype=float), shape).copy()
        self.rngs = [np.random.default_rng(seed) for seed in self.seeds]
        first = self.draw_noise(1)[:, 0]
        y0 = _sense(x1, first, self.arrays)
        table = np.zeros((len(STATE_ROWS), n))
        table[0], table[1], table[6], table[7], table[8] = x1, v1, y0, y0, y0
        self.state = StageState(
            table[0], table[1], table[2], table[3], np.zeros((self.arrays.cx.shape[0], n)),
            table[4], table[5], np.tile(y0, (self.rows, 1)), table[6],
            np.zeros(1, dtype=np.int64), table, table[7], table[8])

    def draw_noise(self, count: int) -> np.ndarray:
        """The next ``count`` standard normal draws of every run's stream, (N, count)
        (zeros for runs without noise, which draw nothing)."""
        out = np.zeros((self.n, count))
        for i, (rng, sigma) in enumerate(zip(self.rngs, self.arrays.sigma)):
            if sigma:
                out[i] = rng.standard_normal(count)
        return out

    def advance(self, u, noise=None) -> None:
        """Hold u (N,) for one period; ``noise`` (N,) for the next sensor sample
        (default: the next draw of each run's stream)."""
        if noise is None:
            noise = self.draw_noise(1)[:, 0]
        stage_advance(np.asarray(u, dtype=float), noise, self.arrays, self.state)

    def measure(self) -> np.ndarray:
        return self.state.measured.copy()

    @property
    def x(self) -> np.ndarray:
        return self.state.x1 + self.state.x2

    @property
    def v(self) -> np.ndarray:
        return self.state.v1 + self.state.v2


def _series_coefficients(s: RealisticStage) -> tuple:
    """Mode 1 into mode 2 (k11, k12, k21, k22, hp1, hp2): zero unless in series."""
    if not (not s._simple and s._mode2 and s._series):
        return (0.0,) * 6
    return (s._k11, s._k12, s._k21, s._k22, s._hp1, s._hp2)


def _build_arrays(runs: list[dict], m: int) -> StageArrays:
    n = len(runs)
    col = lambda key: np.array([r[key] for r in runs], dtype=float)  # noqa: E731
    modes = np.zeros((7, m, n))  # cx, cv, ez, fz, rz, dx, dv
    mode2 = np.zeros((8, n))
    hyst = np.zeros((4, n))
    hyst[0], hyst[3] = 1.0, 1.0  # A = d = 1, beta = gamma = 0 where off (masked)
    for i, r in enumerate(runs):
        for j, coefficients in enumerate(r["modes"]):
            modes[:, j, i] = coefficients
        if r["mode2"] is not None:
            mode2[:, i] = r["mode2"]
        if r["hyst"] is not None:
            hyst[:, i] = r["hyst"]
    return StageArrays(
        *(col(k) for k in ("p11", "p12", "p21", "p22", "gw1", "gw2", "gp1", "gp2", "r1", "r2")),
        *mode2, modes[5], modes[6], modes[0], modes[1], modes[2], modes[3], modes[4],
        np.array([r["dac"] for r in runs], dtype=bool), col("dac_lo"), col("dac_lsb"),
        col("dac_max"), col("amp_lo"), col("amp_hi"), col("max_move"),
        np.array([r["hyst"] is not None for r in runs], dtype=bool),
        hyst[0], hyst[1], hyst[2], hyst[3],
        col("sigma"), np.array([r["adc"] for r in runs], dtype=bool), col("adc_lo"),
        col("adc_lsb"), col("adc_max"), np.array([r["delay"] for r in runs], dtype=np.int64),
        col("cos_gain"), col("sin_gain"),
        *np.array([r["series"] for r in runs], dtype=float).reshape(n, 6).T,
        np.array([r["eta"] is not None for r in runs], dtype=bool),
        np.array([r["eta"] or 0.0 for r in runs], dtype=float),
        runs[0]["period"] / runs[0]["substeps"],
        int(runs[0]["substeps"]))


__all__ = ["BatchStage", "MODE_FIELDS", "PER_RUN_FIELDS", "STATE_ROWS", "StageArrays", "StageState",
           "bouc_wen", "stage_advance"]
