"""A learned correction for a reference that repeats: the compiled memory of iterative
learning control over contiguous passes, that is repetitive control with a delay line of
one period. One step on a parameter column and a state block per run, called by every
loop through :func:`.step.control` (the batch loop, the fast loop): the same samples
offline and on the wall clock.

The law runs unchanged. The learned value is, by ``mode``, a correction Δr of the
reference it is given (REFERENCE: xd + Δr, xd' + Δr', xd'' + Δr'', the derivatives by
central differences of the learned pass) or a voltage u_ff added inside its one voltage
rule (INPUT). Per pass of N samples (p: the pass, n: the sample in it)::

    v[p+1](n) = Σ_j q_j·v[p](n+j) + Σ_j f_j·e[p](n+j)      f = q ⊛ L

that is v ← Q(v + L·e), with Q a zero-phase low-pass FIR and L a non-causal FIR inverse
of the loop's response from v to y (:mod:`pea_stage.core.learning.design`). In REFERENCE
mode a fixed shaping (Δx_s, Δv_s) per sample of the pass may be added as well: the
reference's content in a band taken out of the position and velocity the law is given
(a second mode's, where nothing is learned: :func:`.design.mode_band_shaping`).
e(n) = xd(n) − y(n + d_w): the measured position aligned by the sensor's whole-sample
delay d_w, so that the stage (not its delayed measurement) learns to be on the reference.

In absolute samples k since learning started, sample m = k − D of the last pass (D:
far enough back that every e(m + j) it needs is measured) gives v at m + N, so the
update runs as a sliding FIR, one sample per sample (no work at a pass boundary). The
rings hold M > 2N + taps samples: the pass being applied, the next one being computed,
and the latest whole pass (what :meth:`LearningTables.learned_pass` reads) never
overwritten.

Safety: the law's clamp after the sum keeps every output within the voltage and slew
limits whatever is learned; the learned value is held within ``ff_limit``. The samples
at the range limit and at the slew limit are counted per pass. The learning freezes
(the learned pass then repeats unchanged) when more than ``max_saturated`` of a pass's
samples sit at the range limit (a reference the drive cannot reach: more learning would
wind up), or when the RMS error of GROWN_PASSES passes in a row exceeds ``growth`` × the
best pass's (and the noise ``floor``) from the third learning pass on: it then reverts
to the best pass's values, which repeat from the next pass on. The revert assumes a loop
that repeats; from the second reverted pass on, a pass over the same bound shows that
the best pass's values no longer give its error (the loop moved: a held stage, creep, a
slew-limited corner answered differently), and the learning resumes from them, that
error its new best, at most ``resumes`` times. The state reports the freeze
(:data:`FREEZE_REASONS`), the pass it came at and the resumes. Units: µm (V for INPUT).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import kernel

FIELDS = ("mode", "period", "lead", "align", "q_half", "f_low", "f_high", "ring", "growth",
          "max_saturated", "ff_limit", "settle", "floor", "resumes", "shape_at")
"""mode (0 off, 1 on), N (samples a pass), D (samples back the update runs), d_w (the
sensor's whole-sample delay), the half-width of Q's taps, the first and last index of
f's taps (f_j for j in f_low … f_high), the rings' length M, the growth that freezes, the
share of saturated samples in a pass that freezes, the bound on |u_ff| (V), the passes
that only settle (the first pass starts from rest: its transient is not the reference's
and is not learned), the RMS error (µm) below which no growth freezes (the noise's), the
resumes allowed after a revert that did not give the best pass's error, the row of the
shaping's first value (0: none)."""
(MODE, PERIOD, LEAD, ALIGN, Q_HALF, F_LOW, F_HIGH, RING, GROWTH, MAX_SATURATED,
 FF_LIMIT, SETTLE, FLOOR, RESUMES, SHAPE_AT) = range(len(FIELDS))
TAPS = len(FIELDS)
"""Q's 2·q_half + 1 taps follow the fields, then f's f_high − f_low + 1, then the
shaping's Δx_s and Δv_s (N each) if any."""
STATE_ROWS = ("count", "passes", "sum_squares", "saturated", "best", "last", "first",
              "frozen", "reason", "frozen_at", "slewed", "saturated_last", "slewed_last",
              "bank", "best_bank", "reverted", "grown", "resumed", "loaded")
"""samples since learning started, whole passes since, Σe² and the samples at the range
limit of the pass so far, the best, last and first pass's RMS error (µm), frozen (1/0),
why (:data:`FREEZE_REASONS`), the pass it froze after, the samples of the pass so far
at the slew limit only, the last pass's samples at the range and at the slew limit, the
pass bank the applied values go to (0/1), the bank that holds the best pass's, whether
the learning reverted to it (1/0), the passes in a row whose error grew, the resumes so
far, whether it started from a learned pass (1/0)."""
(COUNT, PASSES, SUM_SQUARES, SATURATED, BEST, LAST, FIRST, FROZEN, REASON,
 FROZEN_AT, SLEWED, SATURATED_LAST, SLEWED_LAST, BANK, BEST_BANK,
 REVERTED, GROWN, RESUMED, LOADED) = range(len(STATE_ROWS))
FREEZE_REASONS = ("", "saturated", "error grew")
GROWN_PASSES = 2
"""Passes in a row over the growth bound that freeze (one alone is a transient: the
first learning passes, at µm errors, do not fall monotonically on every stage)."""
REVERT_PASSES = 2
"""The reverted pass from which a pass's error is judged (the first carries the last
learned pass's transient)."""
INPUT, REFERENCE = 1.0, 2.0
"""The modes: the learned value is a feedforward voltage added inside the law's voltage
rule, or a correction of the reference the law is given (with its derivatives)."""
U, E, R, HISTORY, PASS_BANKS = 0, 1, 2, 3, 4
"""The rings: the learned value by absolute sample, the aligned error, the reference's
position, each pass's RMS error (by pass); then two banks of one pass each (by sample in
the pass): the values applied in the pass now, and in the best pass so far (what a
growth freeze reverts to)."""
MEMORY_ROWS = 6


@kernel
def correction(i, t, LP, LS, LM):
    """(u_ff V, Δxd µm, Δxd' µm/s, Δxd'' µm/s²) of run i's next sample: all 0 with
    learning off; mode INPUT: the learned value is u_ff; mode REFERENCE: it is Δxd, its
    derivatives by central differences (the next sample's is computed by then), plus the
    shaping from the pass the first learned values apply in (after ``settle`` + 1; from
    the start when it started from a learned pass, which was learned with it)."""
    mode = LP[MODE, i]
    if mode == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    k = int(LS[COUNT, i])
    n = int(LP[PERIOD, i])
    if LS[REVERTED, i] != 0.0:  # the best pass, again and again
        row = PASS_BANKS + int(LS[BEST_BANK, i])
        now = LM[row, k % n, i]
        after, before = LM[row, (k + 1) % n, i], LM[row, (k - 1) % n, i]
    else:
        ring = int(LP[RING, i])
        now = LM[U, k % ring, i]
        after = LM[U, (k + 1) % ring, i]
        before = LM[U, (k - 1) % ring, i] if k > 0 else now
    if mode == INPUT:
        return now, 0.0, 0.0, 0.0
    dx, dv = now, (after - before) / (2.0 * t)
    at = int(LP[SHAPE_AT, i])
    if at and (LS[LOADED, i] != 0.0 or k >= (LP[SETTLE, i] + 1.0) * n):  # with what is learned
        dx += LP[at + k % n, i]
        dv += LP[at + n + k % n, i]
    return 0.0, dx, dv, (after - 2.0 * now + before) / (t * t)


@kernel
def learn(i, y, position, saturated, at_range, LP, LS, LM):
    """After run i's sample (``saturated``: its output hit a limit; ``at_range``: the
    range's): store its aligned error, compute one sample of the next pass, close a
    pass (its RMS error, the freeze rules), count the sample."""
    if LP[MODE, i] == 0.0:
        return
    k = int(LS[COUNT, i])
    ring = int(LP[RING, i])
    n = int(LP[PERIOD, i])
    align = int(LP[ALIGN, i])
    LM[R, k % ring, i] = position
    if LS[REVERTED, i] == 0.0:
        LM[PASS_BANKS + int(LS[BANK, i]), k % n, i] = LM[U, k % ring, i]  # applied now
    if k >= align:
        p = k - align
        e = LM[R, p % ring, i] - y
        LM[E, p % ring, i] = e
        LS[SUM_SQUARES, i] += e * e
    if at_range:
        LS[SATURATED, i] += 1.0
    elif saturated:
        LS[SLEWED, i] += 1.0
    m = k - int(LP[LEAD, i])
    if m >= 0:
        target = (m + n) % ring
        if LS[FROZEN, i] != 0.0 or m < LP[SETTLE, i] * n:
            value = LM[U, m % ring, i]
        else:
            value = 0.0
            half = int(LP[Q_HALF, i])
            for j in range(-half, half + 1):
                value += LP[TAPS + half + j, i] * LM[U, (m + j) % ring, i]
            base = TAPS + 2 * half + 1
            low = int(LP[F_LOW, i])
            for j in range(low, int(LP[F_HIGH, i]) + 1):
                if m + j >= 0:
                    value += LP[base + j - low, i] * LM[E, (m + j) % ring, i]
            bound = LP[FF_LIMIT, i]
            value = min(max(value, -bound), bound)
        LM[U, target, i] = value
    k += 1
    LS[COUNT, i] = k
    if k % n == 0:
        _close_pass(i, n, LP, LS, LM)


@kernel
def _close_pass(i, n, LP, LS, LM):
    """The end of a pass: its RMS error, and the freeze rules."""
    passes = LS[PASSES, i] + 1.0
    LS[PASSES, i] = passes
    rms = math.sqrt(LS[SUM_SQUARES, i] / n)
    LS[LAST, i] = rms
    LM[HISTORY, int(passes - 1.0) % LM.shape[1], i] = rms
    if passes == 1.0:
        LS[FIRST, i] = rms
    if passes <= LP[SETTLE, i] + 1.0 or rms < LS[BEST, i]:
        LS[BEST, i] = rms
        if LS[REVERTED, i] == 0.0:  # keep the best; the next pass fills the other bank
            LS[BEST_BANK, i] = LS[BANK, i]
            LS[BANK, i] = 1.0 - LS[BANK, i]
    grown = rms > LP[GROWTH, i] * max(LS[BEST, i], LP[FLOOR, i])
    if LS[FROZEN, i] == 0.0:
        if passes > LP[SETTLE, i] and LS[SATURATED, i] > LP[MAX_SATURATED, i] * n:
            LS[FROZEN, i], LS[REASON, i], LS[FROZEN_AT, i] = 1.0, 1.0, passes
        elif passes >= LP[SETTLE, i] + 3.0 and grown:
            LS[GROWN, i] += 1.0
            if LS[GROWN, i] >= GROWN_PASSES:
                LS[FROZEN, i], LS[REASON, i], LS[FROZEN_AT, i] = 1.0, 2.0, passes
                LS[REVERTED, i] = 1.0
                _revert(i, n, int(LS[COUNT, i]), LP, LM, int(LS[BEST_BANK, i]))
        else:
            LS[GROWN, i] = 0.0
    elif LS[REVERTED, i] != 0.0 and grown and LS[RESUMED, i] < LP[RESUMES, i] and \
            passes - LS[FROZEN_AT, i] >= REVERT_PASSES:
        # the best pass's values do not give its error on this loop: learn from them
        LS[FROZEN, i] = LS[REASON, i] = LS[REVERTED, i] = LS[GROWN, i] = 0.0
        LS[RESUMED, i] += 1.0
        LS[BEST, i] = rms
    LS[SATURATED_LAST, i], LS[SLEWED_LAST, i] = LS[SATURATED, i], LS[SLEWED, i]
    LS[SUM_SQUARES, i] = LS[SATURATED, i] = LS[SLEWED, i] = 0.0


@kernel
def _revert(i, n, k, LP, LM, bank):
    """The learned ring set to the best pass's values (bank ``bank``) by absolute sample,
    the ring's whole window up to the pass after sample k: the frozen copy carries them
    on, and a resume learns from them."""
    ring = int(LP[RING, i])
    for r in range(ring):
        a = k + n - ring + r
        if a >= 0:
            LM[U, a % ring, i] = LM[PASS_BANKS + bank, a % n, i]


def parameter_column(*, period: int, lead: int, align: int, q_taps, f_taps, f_low: int,
                     growth: float = 1.5, max_saturated: float = 0.01,
                     ff_limit: float = 10.0, settle: int = 1, floor: float = 0.0,
                     resumes: int = 3, mode: float = REFERENCE,
                     shaping=None) -> np.ndarray:
    """One run's learning parameters (FIELDS, then Q's and f's taps, then the shaping):
    ``period`` N, ``lead`` D, ``align`` d_w (samples), ``q_taps`` (odd count, centred),
    ``f_taps`` (f_j for j = f_low …), ``shaping`` (2, N): Δx_s (µm) and Δv_s (µm/s) by
    sample of the pass, REFERENCE mode only (None: none)."""
    q_taps = np.asarray(q_taps, dtype=float).ravel()
    f_taps = np.asarray(f_taps, dtype=float).ravel()
    half = (q_taps.size - 1) // 2
    f_high = f_low + f_taps.size - 1
    ring = 2 * period + max(half, f_high, 0) + lead + 2  # a whole learned pass stays readable
    parts = [q_taps, f_taps]
    shape_at = 0
    if shaping is not None:
        shaping = np.asarray(shaping, dtype=float)
        if shaping.shape != (2, period) or mode != REFERENCE:
            from ..errors import ParameterError
            raise ParameterError("shaping", shaping.shape,
                                 f"(2, {period}): Δx and Δv of one pass, in REFERENCE mode")
        shape_at = TAPS + q_taps.size + f_taps.size
        parts.append(shaping.ravel())
    values = (mode, period, lead, align, half, f_low, f_high, ring, growth, max_saturated,
              ff_limit, settle, floor, resumes, shape_at)
    return np.concatenate([np.array(values, dtype=float)] + parts)


class LearningTables:
    """N runs' learning: ``LP`` (rows, N) from their parameter columns (None: off for that
    run), ``LS`` (STATE_ROWS, N), ``LM`` (MEMORY_ROWS, M, N); :meth:`reset` clears the
    memory."""

    def __init__(self, columns) -> None:
        columns = list(columns)
        rows = max([TAPS] + [c.size for c in columns if c is not None])
        self.n = len(columns)
        self.LP = np.zeros((rows, self.n))
        for i, column in enumerate(columns):
            if column is not None:
                self.LP[:column.size, i] = column
        self.ring = int(max(1.0, self.LP[RING].max()))
        self.reset()

    @classmethod
    def off(cls, n: int) -> "LearningTables":
        return cls([None] * n)

    def reset(self) -> None:
        """The state and the memory zeroed (in place once made: a running loop holds
        them)."""
        if hasattr(self, "LS"):
            self.LS[:] = 0.0
            self.LM[:] = 0.0
            return
        self.LS = np.zeros((len(STATE_ROWS), self.n))
        self.LM = np.zeros((MEMORY_ROWS, self.ring, self.n))

    def load(self, learned: np.ndarray, i: int = 0) -> None:
        """Start run i from a learned pass (N,) (µm, V for INPUT; a file's: its first
        pass applies it; the memory is otherwise empty)."""
        n = int(self.LP[PERIOD, i])
        values = np.asarray(learned, dtype=float)
        if values.shape != (n,):
            from ..errors import ParameterError
            raise ParameterError("learned", values.shape, f"({n},): one pass of the period")
        self.LM[U, :n, i] = values
        self.LS[LOADED, i] = 1.0
        half = int(self.LP[Q_HALF, i])
        if half:  # the pass before it, as the FIR's left edge sees it: the same pass
            self.LM[U, self.ring - half:, i] = values[n - half:]

    def status(self, i: int = 0) -> dict:
        s = self.LS[:, i]
        return {"passes": int(s[PASSES]), "first_rmse_um": float(s[FIRST]),
                "last_rmse_um": float(s[LAST]), "best_rmse_um": float(s[BEST]),
                "frozen": bool(s[FROZEN]), "freeze_reason": FREEZE_REASONS[int(s[REASON])],
                "frozen_at_pass": int(s[FROZEN_AT]), "reverted": bool(s[REVERTED]),
                "resumed": int(s[RESUMED]),
                "range_samples": int(s[SATURATED_LAST]), "slew_samples": int(s[SLEWED_LAST])}

    def pass_rmse(self, i: int = 0) -> np.ndarray:
        """The RMS error (µm) of each pass since learning started (the last ``ring`` of
        them), oldest first."""
        passes = int(self.LS[PASSES, i])
        first = max(0, passes - self.ring)
        return self.LM[HISTORY, np.arange(first, passes) % self.ring, i].copy()

    def learned_pass(self, i: int = 0) -> np.ndarray:
        """The learned values (N,) of the latest pass whose every sample is computed
        (sample s of pass p is computed at p·N + s − N + D), or after a revert the best
        pass's: what a file keeps, and what :meth:`load` starts the next run from."""
        n = int(self.LP[PERIOD, i])
        if self.LS[REVERTED, i] != 0.0:
            return self.LM[PASS_BANKS + int(self.LS[BEST_BANK, i]), :n, i].copy()
        count = int(self.LS[COUNT, i])
        start = max(0, (count - int(self.LP[LEAD, i])) // n) * n
        idx = (start + np.arange(n)) % self.ring
        return self.LM[U, idx, i].copy()


__all__ = ["FIELDS", "FREEZE_REASONS", "INPUT", "LearningTables", "MODE", "REFERENCE",
           "STATE_ROWS", "correction", "learn", "parameter_column"]
