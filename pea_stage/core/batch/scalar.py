"""The per-run form of the batch kernels, for the compiled (numba) backend.

numpy's kernels (stage.py, laws.py) step all runs with one array operation at a
time; compiled, each of those operations still writes a temporary array, so the
cost is set by hundreds of temporaries per sample (measured in
scripts/bench_batch.py). Here the same arithmetic is written per run and the
compiled loop runs over runs inside the loop over samples: no temporaries, no masks,
and a stopped run is simply skipped. Each function is the single-run code
(RealisticStage, RobustNtsmc, PositionPid) transcribed for run i; the Bouc–Wen
increment is the single-run function itself.

The coefficients and states are read from 2-D tables (a row per quantity, a column
per run: BatchStage.table, .modes, StageState.table, Batch*.table, their state
tables), whose rows are views shared with the numpy kernels' named arrays. Tables,
not tuples of arrays: a compiled call that takes a tuple of 40 arrays updates 40
reference counts, which cost more than the arithmetic (measured: 280 ns per call).
"""

from __future__ import annotations

import math

from ..stage.hysteresis import _bw_evolve, bouc_wen_increment
from ..jit import kernel
from ..robust_kernel import S_ROBUST, robust_update
from .laws import PID_FIELDS
from .stage import MODE_FIELDS, PER_RUN_FIELDS, STATE_ROWS

kernel(_bw_evolve)
bouc_wen = kernel(bouc_wen_increment)


def _rows(names: str, fields) -> range:
    """Row indices for ``names``, checked against the tables' field order."""
    names = names.split()
    if [n.lower().rstrip("_") for n in names] != list(fields):
        raise RuntimeError(f"table rows {names} do not match the fields {list(fields)}")
    return range(len(names))


(P11, P12, P21, P22, GW1, GW2, GP1, GP2, R1, R2, Q11, Q12, Q21, Q22, HW1, HW2, HR1, HR2,
 DAC, DAC_LO, DAC_LSB, DAC_MAX, AMP_LO, AMP_HI, MAX_MOVE, HYST, BW_A, BW_BETA, BW_GAMMA,
 DRIVE_GAIN, SIGMA, ADC, ADC_LO, ADC_LSB, ADC_MAX, DELAY, COS_GAIN, SIN_GAIN,
 K11, K12, K21, K22, HP1, HP2, ALLPASS, AP_ETA) = _rows(
    "P11 P12 P21 P22 GW1 GW2 GP1 GP2 R1 R2 Q11 Q12 Q21 Q22 HW1 HW2 HR1 HR2 DAC DAC_LO "
    "DAC_LSB DAC_MAX AMP_LO AMP_HI MAX_MOVE HYST BW_A BW_BETA BW_GAMMA DRIVE_GAIN SIGMA ADC "
    "ADC_LO ADC_LSB ADC_MAX DELAY COS_GAIN SIN_GAIN K11 K12 K21 K22 HP1 HP2 ALLPASS AP_ETA",
    PER_RUN_FIELDS)
CX, CV, DX, DV, EZ, FZ, RZ = _rows("CX CV DX DV EZ FZ RZ", MODE_FIELDS)
X1, V1, X2, V2, H, UA, MEASURED, AP_IN, AP_OUT = _rows(
    "X1 V1 X2 V2 H UA MEASURED AP_IN AP_OUT", STATE_ROWS)
KP, KI, KD, FEEDFORWARD, POLE, PID_U_MIN, PID_U_MAX = _rows(
    "KP KI KD FEEDFORWARD A_ U_MIN_ U_MAX_", PID_FIELDS)
INTEGRAL, VELOCITY, Y_LAST, S_PID = 0, 1, 2, 3  # PidState's rows


# -- stage: P = BatchStage.table, M = .modes, S = StageState.table ----------------------

@kernel
def _quantise(value, lo, lsb, top):
    code = float(math.floor((value - lo) / lsb + 0.5))
    return lo + min(max(code, 0.0), top) * lsb


@kernel
def _drive_substep(i, target, dt, P, S):
    """RealisticStage._drive_substep for run i: (W's mean, ramp slope)."""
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
def stage_step(i, u, noise, slot, substeps, dt, P, M, S, z, history):
    """Hold u (V) on run i for one period, then write its sensor sample to
    history[slot] and its measurement. z: (modes, N) creep states."""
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
    y = x1 + x2
    if P[SIGMA, i] != 0.0:
        y += P[SIGMA, i] * noise
    if P[ADC, i] != 0.0:
        y = _quantise(y, P[ADC_LO, i], P[ADC_LSB, i], P[ADC_MAX, i])
    rows = history.shape[0]
    history[slot, i] = y
    S[MEASURED, i] = _allpass(i, history[(slot - int(P[DELAY, i])) % rows, i], P, S)


@kernel
def _allpass(i, y, P, S):
    """RealisticStage._allpass for run i where the all-pass is on (y elsewhere)."""
    if P[ALLPASS, i] == 0.0:
        return y
    eta = P[AP_ETA, i]
    out = eta * y + S[AP_IN, i] - eta * S[AP_OUT, i]
    S[AP_IN, i], S[AP_OUT, i] = y, out
    return out


# -- PID + feedforward ------------------------------------------------------------------

@kernel
def pid_update(i, y, position, velocity, acceleration, t, first, P, phi, gamma, gain, S, z):
    """PositionPid.update for run i: u (V). P: BatchPid.table; S: PidState.table
    (phi, gamma, gain, z unused: the robust law's signature)."""
    if not first:
        a = P[POLE, i]
        S[VELOCITY, i] = a * S[VELOCITY, i] + (1.0 - a) * (y - S[Y_LAST, i]) / t
    S[Y_LAST, i] = y
    e = position - y
    e_dot = velocity - S[VELOCITY, i]
    S[S_PID, i] = e
    base = P[FEEDFORWARD, i] * position + P[KP, i] * e + P[KD, i] * e_dot
    candidate = S[INTEGRAL, i] + t * e
    u = base + P[KI, i] * candidate
    if u > P[PID_U_MAX, i]:
        if e < 0.0:
            S[INTEGRAL, i] = candidate
        return P[PID_U_MAX, i]
    if u < P[PID_U_MIN, i]:
        if e > 0.0:
            S[INTEGRAL, i] = candidate
        return P[PID_U_MIN, i]
    S[INTEGRAL, i] = candidate
    return u


def driver_args(batch, stage, s_row: int) -> tuple:
    """The law's and the stage's arguments of a driver, after (… noise, t)."""
    s = stage.state
    return (s_row, *batch.scalar_args(), stage.arrays.substeps, stage.arrays.dt,
            stage.table, stage.modes, s.table, s.z, s.history, s.slot)


__all__ = ["S_PID", "S_ROBUST", "driver_args", "pid_update", "robust_update", "stage_step"]
