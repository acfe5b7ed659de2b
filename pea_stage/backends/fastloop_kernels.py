"""The fast loop's compiled kernels: one call runs every sample of a run
(:func:`_run` on the simulated stage, :func:`_run_daq` on an NI-DAQmx chain), with the
record layout (FIELDS), the words shared with Python (ctrl, safety) and the bare
pacing loop (:func:`_bare`). :mod:`pea_stage.backends.fastloop` says what a sample
does and holds the loop; this module is what numba compiles (nogil, cached).
"""

from __future__ import annotations

import math

from ..core.jit import HAVE_NUMBA, numba_module
from ..core.kernels.learning import COUNT, PERIOD
from ..core.kernels.stage import MEASURED, X1, X2, stage_step
from ..core.kernels.step import FAULT_DAQ, FAULT_ESTOP, FAULT_OUTPUT, FAULT_REFERENCE, control
from . import daqmx_c, rt_clock

numba = numba_module() if HAVE_NUMBA else None  # after the imports: their kernels registered

FIELDS = ("k", "t", "y", "x", "xd", "u", "s", "lateness_us", "latency_us", "law_us", "fault",
          "xd_dot", "ref", "pass")
(F_K, F_T, F_Y, F_X, F_XD, F_U, F_S, F_LATE, F_LATENCY, F_LAW, F_FAULT,
 F_XD_DOT, F_REF, F_PASS) = range(len(FIELDS))
# the pass column: the learning's pass the sample is in (0 the first), -1 without learning
# the ref column: the sample followed a reference point (track), held the last point's
# position at rest between trajectories (hold), or held it because an open trajectory's
# point was missing past the grace (dry: a reference fault, counted)
REF_TRACK, REF_HOLD, REF_DRY = 0, 1, 2
# ctrl: the int64 words the loop and Python share
(C_WRITTEN, C_STOP, C_ESTOP, C_ACTIVE, C_APPLIED_AT, C_LATE, C_REF_VALID, C_SWITCH_AT,
 C_DONE, C_T0, C_ERROR, C_ERROR_CALL, C_ERROR_AT, C_SAFE_STATUS, C_IN_USE, C_REF_OPEN,
 C_REF_LAST, C_REF_GRACE, C_REF_DRY, C_AT_SAFE, C_REF_FROM, C_LEARN_FROM) = range(22)
CTRL_WORDS = 22
# C_LEARN_FROM: the learning runs on the samples from this one on that follow a reference
# point (REF_TRACK); -1: not at all (a continuous loop until a trajectory is armed)
# safety: the float64 words of the in-loop safety layer
S_U_MIN, S_U_MAX, S_MAX_STEP, S_SAFE, S_LATE_NS = range(5)


def _njit(function):
    return numba.njit(nogil=True, cache=True)(function) if numba is not None else function


_now_ns = rt_clock.monotonic_ns


@_njit
def _wait_until(deadline, spin_ns, ts):
    """Sleep (absolute) to spin_ns before ``deadline``, spin to it; the wake time."""
    wake = deadline - spin_ns
    if wake - _now_ns(ts) > 0:
        rt_clock.sleep_until_ns(wake, ts)
    now = _now_ns(ts)
    while now < deadline:
        now = _now_ns(ts)
    return now


@_njit
def _boundary(k, ctrl, active):
    """A scheduled switch at sample k, and a parameter change taken whole here: the
    active slot."""
    if k == ctrl[C_SWITCH_AT]:
        ctrl[C_ACTIVE] = 1 - ctrl[C_ACTIVE]
    if ctrl[C_ACTIVE] != active:
        active = ctrl[C_ACTIVE]
        ctrl[C_APPLIED_AT] = k
        ctrl[C_IN_USE] = active  # the other slot is free to write again
    return active


@_njit
def _reference(k, y, ref, ref_index, point, ctrl):
    """Sample k's reference point into ``point`` (µm, µm/s, µm/s²) and its REF_* state.

    The ring holds the point of sample k in slot k % size when ``ref_index`` there is
    k (Python writes the values first, the index last). Without one the last point's
    position is held at rest (before any point: the first measurement, so that the
    loop starts where the stage is); a trajectory that is open (C_REF_OPEN, its first
    point at C_REF_FROM) and has had no point for more than C_REF_GRACE samples is
    dry."""
    slot = k % ref_index.size
    if ref_index[slot] == k:
        point[0] = ref[0, slot]
        point[1] = ref[1, slot]
        point[2] = ref[2, slot]
        ctrl[C_REF_LAST] = k
        return REF_TRACK
    if math.isnan(point[0]):
        point[0] = y
    point[1] = 0.0
    point[2] = 0.0
    if ctrl[C_REF_OPEN] != 0 and \
            k - max(ctrl[C_REF_LAST], ctrl[C_REF_FROM] - 1) > ctrl[C_REF_GRACE]:
        ctrl[C_REF_DRY] += 1
        return REF_DRY
    return REF_HOLD


@_njit
def _learning_pass(k, ref_state, ctrl, QP, QS):
    """The learning's pass of sample k (-1: the learning does not run for it: before
    C_LEARN_FROM, or off the reference)."""
    start = ctrl[C_LEARN_FROM]
    if start < 0 or k < start or ref_state != REF_TRACK or QP[PERIOD, 0] <= 0.0:
        return -1
    return int(QS[COUNT, 0] // QP[PERIOD, 0])


@_njit
def _control(kind, k, y, point, t, s_row, LP2, phi2, gamma2, gain2, LS, LZ, law_samples,
             active, ctrl, fault, u_last, safety, ts, QP, QS, QM, HP, HS):
    """The sample's fault checks, then law → safety (:func:`~pea_stage.core.kernels.step.
    control`: the law's output under the voltage rule, or the ramp to the safe voltage):
    (u, s, fault, the time the law returned). On a fault, C_AT_SAFE tells when the output
    has reached the safe voltage. QP: the learning's parameters for this sample (the
    loop passes a column of zeros, learning off, where it does not run)."""
    if fault == 0:
        if ctrl[C_ESTOP] != 0:
            fault = FAULT_ESTOP
        elif k >= ctrl[C_REF_VALID]:
            fault = FAULT_REFERENCE
    ran = fault == 0
    u, fault = control(kind, 0, y, point[0], point[1], point[2], t, law_samples[0] == 0,
                       LP2[active], phi2[active], gamma2[active], gain2[active], LS, LZ, fault,
                       u_last, safety[S_SAFE], safety[S_U_MIN], safety[S_U_MAX],
                       safety[S_MAX_STEP], QP, QS, QM, HP, HS)
    s = math.nan
    if ran:
        law_samples[0] += 1
        s = LS[s_row, 0]
    t_law = _now_ns(ts)
    if fault != 0 and u == safety[S_SAFE]:
        ctrl[C_AT_SAFE] = 1
    return u, s, fault, t_law


@_njit
def _update(kind, k, y, ref, ref_index, point, t, s_row, LP2, phi2, gamma2, gain2, LS, LZ,
            law_samples, active, ctrl, fault, u_last, safety, ts, QP, QS, QM, QOFF, HP, HS):
    """Sample k between its read and its write, whatever the clock: its reference point,
    then the fault checks, the law (with the learning where it runs: QOFF, learning off,
    elsewhere) and the safety rule: (ref state, u, s, fault, the time the law returned,
    the learning's pass)."""
    ref_state = _reference(k, y, ref, ref_index, point, ctrl)
    learning_pass = _learning_pass(k, ref_state, ctrl, QP, QS)
    u, s, fault, t_law = _control(kind, k, y, point, t, s_row, LP2, phi2, gamma2, gain2, LS,
                                  LZ, law_samples, active, ctrl, fault, u_last, safety, ts,
                                  QP if learning_pass >= 0 else QOFF, QS, QM, HP, HS)
    return ref_state, u, s, fault, t_law, learning_pass


@_njit
def _record(ring, ctrl, k, period_ns, y, x_true, point, ref_state, u, s, lateness_ns, t_read,
            t_law, t_write, fault, learning_pass):
    row = ring[k % ring.shape[0]]
    row[F_PASS] = learning_pass
    row[F_K] = k
    row[F_T] = k * period_ns * 1e-9
    row[F_Y] = y
    row[F_X] = x_true
    row[F_XD] = point[0]
    row[F_XD_DOT] = point[1]
    row[F_REF] = ref_state
    row[F_U] = u
    row[F_S] = s
    row[F_LATE] = lateness_ns * 1e-3
    row[F_LATENCY] = (t_write - t_read) * 1e-3
    row[F_LAW] = (t_law - t_read) * 1e-3
    row[F_FAULT] = fault
    ctrl[C_WRITTEN] = k + 1


@_njit
def _run(kind, count, period_ns, spin_ns, paced, ref, ref_index, point, noise, t, s_row, LP2,
         phi2, gamma2, gain2, LS, LZ, law_samples, substeps, dt, SP, SM, SS, z, history,
         slot_now, safety, ctrl, ring, ts, QP, QS, QM, QOFF, HP, HS):
    """Every sample of the run (count < 0: until told to stop; module text)."""
    hist_rows = history.shape[0]
    u_last = 0.0
    fault = 0
    active = ctrl[C_ACTIVE]
    t0 = _now_ns(ts) + 2 * period_ns
    ctrl[C_T0] = t0
    k = 0
    while k < count or count < 0:
        if ctrl[C_STOP] != 0:
            break
        deadline = t0 + k * period_ns
        woke = _wait_until(deadline, spin_ns, ts) if paced else _now_ns(ts)
        lateness = woke - deadline if paced else 0
        if lateness > safety[S_LATE_NS]:
            ctrl[C_LATE] += 1
        active = _boundary(k, ctrl, active)
        # read
        y = SS[MEASURED, 0]
        x_true = SS[X1, 0] + SS[X2, 0]
        t_read = _now_ns(ts)
        ref_state, u, s, fault, t_law, learning_pass = _update(
            kind, k, y, ref, ref_index, point, t, s_row, LP2, phi2, gamma2, gain2, LS, LZ,
            law_samples, active, ctrl, fault, u_last, safety, ts, QP, QS, QM, QOFF, HP, HS)
        u_last = u
        # write: the stage holds u for the period and gives its next sensor sample
        t_write = _now_ns(ts)
        slot = (slot_now[0] + 1) % hist_rows
        stage_step(0, u, noise[k % noise.size], slot, substeps, dt, SP, SM, SS, z, history)
        slot_now[0] = slot
        _record(ring, ctrl, k, period_ns, y, x_true, point, ref_state, u, s, lateness, t_read,
                t_law, t_write, fault, learning_pass)
        k += 1
    ctrl[C_DONE] = 1


@_njit
def _late_status(status):
    """A DAQmx status of a late loop (the errors −209800…−209803, the warnings
    209800…209802)."""
    return -209803 <= status <= -209800 or 209800 <= status <= 209802


@_njit
def _daq_fail(call, status, k, ctrl, err, ao, timeout, safety, ring, period_ns, point, y, s,
              t_read, t_law, t_write):
    """An error from ``call``: its code, call and sample, the driver's text (now, before
    another call replaces it), one write of the safe voltage (its status kept), and
    sample k's record with that output and FAULT_DAQ."""
    ctrl[C_ERROR] = status
    ctrl[C_ERROR_CALL] = call
    ctrl[C_ERROR_AT] = k
    daqmx_c.extended_error_info(err, err.size)
    ctrl[C_SAFE_STATUS] = daqmx_c.write_analog_scalar(ao, 0, timeout, safety[S_SAFE])
    _record(ring, ctrl, k, period_ns, y, math.nan, point, REF_HOLD, safety[S_SAFE], s, 0,
            t_read, t_law, t_write, FAULT_DAQ, -1)


@_njit
def _run_daq(kind, count, period_ns, ref, ref_index, point, t, s_row, LP2, phi2, gamma2, gain2,
             LS, LZ, law_samples, safety, ctrl, ring, ts, handles, io, is_late, value, err, QP,
             QS, QM, QOFF, HP, HS):
    """Every sample of the run on a DAQmx device (count < 0: until told to stop;
    FastLoop's text); returns when done, told to stop, or on a DAQmx error."""
    ai, ao, watchdog = handles[0], handles[1], handles[2]
    timeout, um_per_v, offset_um = io[0], io[1], io[2]
    u_last = safety[S_SAFE]  # the chain starts at the safe voltage
    y = math.nan
    fault = 0
    active = ctrl[C_ACTIVE]
    ctrl[C_T0] = _now_ns(ts)
    k = 0
    while k < count or count < 0:
        if ctrl[C_STOP] != 0:
            break
        is_late[0] = 0
        status = daqmx_c.wait_for_next_sample_clock(ai, timeout, is_late)
        late = is_late[0] != 0 or _late_status(status)
        if status < 0 and not late:
            _daq_fail(1, status, k, ctrl, err, ao, timeout, safety, ring, period_ns, point,
                      math.nan, math.nan, 0, 0, 0)
            break
        active = _boundary(k, ctrl, active)
        t_read = _now_ns(ts)
        status = daqmx_c.read_analog_scalar(ai, timeout, value)
        if _late_status(status):
            late = True  # the sample is not there in time: the last one stands
        elif status < 0:
            _daq_fail(2, status, k, ctrl, err, ao, timeout, safety, ring, period_ns, point,
                      math.nan, math.nan, t_read, t_read, t_read)
            break
        else:
            y = offset_um + um_per_v * value[0]
        ref_state, u, s, fault, t_law, learning_pass = _update(
            kind, k, y, ref, ref_index, point, t, s_row, LP2, phi2, gamma2, gain2, LS, LZ,
            law_samples, active, ctrl, fault, u_last, safety, ts, QP, QS, QM, QOFF, HP, HS)
        u_last = u
        t_write = _now_ns(ts)
        status = daqmx_c.write_analog_scalar(ao, 0, timeout, u)
        if _late_status(status):
            late = True
        elif status < 0:
            _daq_fail(3, status, k, ctrl, err, ao, timeout, safety, ring, period_ns, point, y,
                      s, t_read, t_law, t_write)
            break
        if watchdog != 0:
            status = daqmx_c.control_watchdog(watchdog, daqmx_c.VAL_RESET_TIMER)
            if status < 0:
                _daq_fail(4, status, k, ctrl, err, ao, timeout, safety, ring, period_ns, point,
                          y, s, t_read, t_law, t_write)
                break
        if late:
            ctrl[C_LATE] += 1
        _record(ring, ctrl, k, period_ns, y, math.nan, point, ref_state, u, s,
                period_ns if late else 0, t_read, t_law, t_write, fault, learning_pass)
        k += 1
    ctrl[C_DONE] = 1


@_njit
def _bare(count, period_ns, spin_ns, lateness, ts):
    """The pacing alone: the machine's limit for the same deadlines (lateness in ns)."""
    t0 = _now_ns(ts) + 2 * period_ns
    for k in range(count):
        deadline = t0 + k * period_ns
        lateness[k] = _wait_until(deadline, spin_ns, ts) - deadline
