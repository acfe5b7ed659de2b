"""The fast loop: read → safety → law → write at a fixed rate in one compiled call.

:class:`FastLoop` runs a position-only law on a simulated realistic stage in a
thread that does not hold the GIL: one numba ``njit(nogil=True)`` call runs every
sample of the run, paced on absolute CLOCK_MONOTONIC deadlines
(:mod:`~pea_stage.backends.rt_clock`: an absolute sleep to ``spin_us`` before each
deadline, chosen from the period by default, then a spin). A run is bounded (an
experiment, then the end) or continuous (until stopped, references streamed in). The
law, the safety rule and the stage are the kernels of :mod:`pea_stage.core.kernels`
(:func:`~pea_stage.core.kernels.step.control`, then the stage's step or the DAQ's
write), the ones the batch loop runs, so the samples equal
:func:`~pea_stage.core.batch.loop.simulate_batch`'s for the same law, stage and
seed, whatever the pacing (tested).

Per sample k, at deadline t0 + k·T:
  read the sensor sample y_k → the reference point k from the reference ring (slot
  k mod size holds it when its index there is k: written by Python ahead of the
  loop, values first, index last, so no lock; without one the last point's position
  is held at rest, and an open trajectory's missing point past the grace is "dry",
  counted: :mod:`.reference_stream` says when) → the law (u_k, s_k) → the safety
  layer: a non-finite u, an e-stop or (bounded runs) a sample past the experiment's
  end ramps the output to ``safe_voltage`` at the slew limit and keeps it there (the
  law is no longer updated: the loop stays safe until the run ends); otherwise u
  moves at most ±slew_rate·T from the last output, within [u_min, u_max] (the one
  voltage rule, :func:`~pea_stage.core.kernels.safety.limit`) → write u_k
  (the stage holds it for the period) → the record of sample k into the ring.

A late sample (woken after its deadline) is computed as any other, with the
law's nominal period: the stage has held u_{k−1} for longer, and the law sees
that as a small delay, which its margin covers; the alternative, a dt stretched
by the lateness, would change the law's discretisation at every wake-up jitter.
Late samples are counted (lateness > ``late_threshold_us``) and their lateness is
in each record.

Parameter changes are double-buffered: :meth:`FastLoop.set_law` writes the new
law's tables into the inactive slot and flips the slot index; the loop reads the
index once per sample, so a change takes effect whole at one sample boundary
(:attr:`FastLoop.applied_at`), the law's state carries over, and the safety
layer's slew limit bounds the output's step.

Records (the ring's columns, :data:`FIELDS`): k; t (s from the first deadline);
y (µm, measured); x (µm, the simulated true position); xd (µm); u (V, written);
s (the law's sliding variable or error); lateness, latency (read → write) and the
law's execution time (µs); xd_dot (µm/s); fault (0 ok, 1 e-stop, 2 reference missing, 3 a
non-finite law output); ref (0 tracking, 1 holding, 2 dry); pass (the learning's pass of
the sample, -1 where it does not run). The ring holds ``ring_size`` samples (default: RING_S of them,
at least 2^16); :meth:`drain` hands
out the new ones (a reader that falls behind by more than the ring loses the
oldest, and :attr:`lost` counts them).

**On an NI-DAQmx device** (``FastLoop(..., daq=HwTimedChain)``, no simulated stage:
:mod:`~pea_stage.backends.daqmx_c`), the same compiled call paces on the device: per
sample k it waits for the AI task's next hardware sample clock
(``DAQmxWaitForNextSampleClock``, hardware-timed single point) instead of a
CLOCK_MONOTONIC deadline, reads the AI scalar (y = sensor_offset_um +
sensor_um_per_v × volts), runs the law and the same safety layer, writes the AO
scalar and resets the hardware watchdog's timer (when the chain has one; it is
started right before sample 0). A late sample — isLate set, a missed-clock status
(−209802/−209803) from the wait, −209800 from the read (the last y stands) or
−209801 from the write — is counted in the late counter (its record's lateness is
one period, µs) and the loop goes on. Any other error from one of these calls ends
the run: the loop reads the driver's text (``DAQmxGetExtendedErrorInfo``, at once),
writes ``safe_voltage`` once (its status in ``ctrl[C_SAFE_STATUS]``), records sample
k with fault 4 (FAULT_DAQ) and u = safe_voltage, and stops; :attr:`FastLoop.error`
is then a :class:`~pea_stage.backends.daqmx_c.DaqmxError` naming the call, code and
text, :attr:`FastLoop.error_at` the sample. The x column is NaN (no true position).
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from ..core.batch.loop import NOISE_CHUNK
from ..core.errors import ParameterError
from ..core.kernels.hysteresis import HysteresisFeedforward
from ..core.kernels.learning import LearningTables
from ..core.kernels.stage import StageTables
from ..core.kernels.step import LawTables
from ..core.kernels.robust import QUASI_STATIC, gain_factor
from . import daqmx_c, rt_clock
from .safety_config import SafetyConfig
from .fastloop_kernels import (  # noqa: F401 - the record layout and fault codes, public here
    C_ACTIVE, C_APPLIED_AT, C_AT_SAFE, C_DONE, C_ERROR, C_ERROR_AT, C_ERROR_CALL, C_ESTOP,
    C_IN_USE, C_LATE, C_LEARN_FROM, C_REF_DRY, C_REF_FROM, C_REF_GRACE, C_REF_LAST, C_REF_OPEN, C_REF_VALID,
    C_SAFE_STATUS, C_STOP, C_SWITCH_AT, C_T0, C_WRITTEN, CTRL_WORDS, F_FAULT, F_K, F_LATE,
    F_LATENCY, F_LAW, F_PASS, F_REF, F_S, F_T, F_U, F_X, F_XD, F_XD_DOT, F_Y, FAULT_DAQ, FAULT_ESTOP,
    FAULT_OUTPUT, FAULT_REFERENCE, FIELDS, REF_DRY, REF_HOLD, REF_TRACK, _bare, _run,
    _run_daq)

SLOT_WAIT_S = 1.0  # s: a second gain change waits this long at most for the loop to take the first
RING_S = 10.0  # s of records the ring holds for a reader that stalls (rounded up to 2^n)
REFERENCE_RING = 1 << 17  # samples of streamed reference the loop can hold ahead (13 s at 10 kHz)
NOISE_RING = 1 << 16  # samples of sensor noise drawn ahead in a continuous run
NEVER = np.iinfo(np.int64).max


def default_spin_us(period_s: float) -> float:
    """µs before each deadline at which the loop stops sleeping and spins, chosen from
    the period (:func:`~pea_stage.backends.rt_clock.spin_ns_for`)."""
    return rt_clock.spin_ns_for(int(round(period_s * 1e9))) * 1e-3

def bare_lateness_us(rate_hz: float, duration_s: float, *, spin_us: float | None = None,
                     thread_setup=None) -> np.ndarray:
    """Run the bare paced loop in a thread (``thread_setup()`` first, e.g. rt options);
    the lateness of every deadline, µs (``spin_us`` None: chosen from the period)."""
    count = int(round(duration_s * rate_hz))
    lateness = np.zeros(count, dtype=np.int64)
    ts = np.zeros(2, np.int64)
    if spin_us is None:
        spin_us = default_spin_us(1.0 / rate_hz)
    period_ns, spin_ns = int(round(1e9 / rate_hz)), int(spin_us * 1e3)
    _bare(2, period_ns, spin_ns, lateness[:2], ts)  # compile outside the timing

    def body():
        if thread_setup is not None:
            thread_setup()
        _bare(count, period_ns, spin_ns, lateness, ts)

    worker = threading.Thread(target=body, name="bare loop")
    worker.start()
    worker.join()
    return lateness * 1e-3


class FastLoop:
    """``law`` (a single-run position-only law with a compiled kernel) on the simulated ``stage``
    (RealisticStage / MeasuredStage), or with ``daq`` (an open
    :class:`~pea_stage.backends.daqmx_c.HwTimedChain` at the law's rate; ``stage`` is
    then ignored) on that DAQmx device (module text).

    ``reference`` (an object with ``sample(t)`` and ``duration``, µm) is the
    experiment, its points written into the reference ring from sample 0. Without
    ``continuous`` the run ends after its last sample (a bounded experiment: the
    offline twin's samples); with it the loop runs until :meth:`stop` (or
    :meth:`shutdown`), holds the last point between trajectories and takes streamed
    points (:meth:`write_reference`, :class:`~.reference_stream.ReferenceStream`).
    ``reference=None`` is a continuous run that starts by holding the first measured
    position.

    ``start()`` runs it in its own thread (``thread_setup()`` first there: rt
    options); ``drain()`` returns the new records (and draws the next noise of a
    continuous simulated run); ``set_law()`` changes the gains live; ``estop()``;
    ``stop()``; ``join()``. ``paced=False`` runs as fast as it can (the offline run of
    the same samples). ``spin_us`` None: chosen from the period. The law and stage
    objects are not modified.

    ``limits`` (a :class:`~.safety_config.SafetyConfig` at the law's period, checked
    when made) gives the in-loop safety layer its range, slew rate and safe voltage
    (the plant's other checks do not apply here); a sample woken more than
    ``late_threshold_us`` (µs) after its deadline counts as late. ``learning``: one
    run's learned feedforward (:class:`~pea_stage.core.kernels.learning.LearningTables`,
    the batch loop's; it learns in place as the loop runs) on the samples that follow a
    reference point: from sample 0 in a bounded run, from the sample :meth:`learn_from`
    arms in a continuous one (a streamed trajectory's pass). ``hysteresis``: one run's
    hysteresis feedforward (:class:`~pea_stage.core.kernels.hysteresis.
    HysteresisFeedforward`: a fitted Bouc–Wen's inverse added to the law's output).
    """

    def __init__(self, law, stage, reference=None, *, limits: SafetyConfig,
                 late_threshold_us: float = 10.0, x0: float = 0.0,
                 v0: float = 0.0, spin_us: float | None = None, paced: bool = True,
                 ring_size: int | None = None, daq: "daqmx_c.HwTimedChain | None" = None,
                 continuous: bool = False, reference_ring: int = REFERENCE_RING,
                 grace_s: float = 0.1, learning: LearningTables | None = None,
                 hysteresis: HysteresisFeedforward | None = None) -> None:
        self.batch = LawTables([law])
        self.learning = LearningTables.off(1) if learning is None else learning
        if self.learning.n != 1:
            raise ParameterError("learning", f"{self.learning.n} runs", "one run's tables")
        self.hysteresis = HysteresisFeedforward.off(1) if hysteresis is None else hysteresis
        if self.hysteresis.n != 1:
            raise ParameterError("hysteresis", f"{self.hysteresis.n} runs", "one run's tables")
        self.hysteresis.reset()
        self.kind = self.batch.kind
        self.period = self.batch.period
        self.rate_hz = 1.0 / self.period
        self.daq = daq
        self.continuous = bool(continuous) or reference is None
        samples = 0 if reference is None else int(round(reference.duration / self.period)) + 1
        self.count = -1 if self.continuous else samples
        size = max(int(reference_ring), samples + 1) if self.continuous else max(samples, 1)
        self.ref = np.full((3, size), np.nan)
        self.ref_index = np.full(size, -1, dtype=np.int64)
        if samples:
            self.ref[:, :samples] = np.array([tuple(reference.sample(k * self.period))
                                              for k in range(samples)]).T
            self.ref_index[:samples] = np.arange(samples)
        self.point = np.full(3, np.nan)  # the reference point in use (the hold)
        self.noise = None
        self._noise_drawn = 0
        self.stage = None
        if daq is None:
            self._simulate(stage, x0, v0)
        self._check_limits(limits, late_threshold_us)
        self._tables = self._slots(self.batch, limits)
        self._state = (self.batch.S, self.batch.z, self.batch.samples)
        self.limits = limits
        self.late_threshold_us = float(late_threshold_us)
        self._safety = np.array([limits.u_min, limits.u_max, limits.slew_rate * self.period,
                                 limits.safe_voltage, self.late_threshold_us * 1e3])
        self.ctrl = np.zeros(CTRL_WORDS, dtype=np.int64)
        self.ctrl[C_REF_VALID] = NEVER if self.continuous else self.count
        self.ctrl[C_SWITCH_AT] = -1
        self.ctrl[C_REF_LAST] = -1
        self.ctrl[C_REF_GRACE] = max(1, int(round(grace_s / self.period)))
        self.ctrl[C_LEARN_FROM] = -1 if self.continuous else 0
        self._learning_off = LearningTables.off(1).LP
        if ring_size is None:  # RING_S of records, whatever the rate
            ring_size = max(1 << 16, int(2 ** math.ceil(math.log2(RING_S * self.rate_hz))))
        self.ring = np.full((int(ring_size), len(FIELDS)), np.nan)
        if spin_us is None:
            spin_us = default_spin_us(self.period)
        self.spin_ns = int(spin_us * 1e3)
        self.paced = bool(paced)
        self._read = 0
        self.lost = 0
        self._changed = False
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self._daq_error_text = np.zeros(2048, dtype=np.uint8)
        self._compile()

    def _check_limits(self, limits, late_threshold_us) -> None:
        if not isinstance(limits, SafetyConfig):
            raise ParameterError("limits", limits, "a SafetyConfig")
        if not math.isclose(limits.period, self.period, rel_tol=1e-9):
            raise ParameterError("limits.period", limits.period,
                                 f"the law's period {self.period} s")
        if isinstance(late_threshold_us, bool) or \
                not isinstance(late_threshold_us, (int, float)) or not late_threshold_us >= 0.0:
            raise ParameterError("late_threshold_us", late_threshold_us, ">= 0 µs")

    def _slots(self, batch: LawTables, limits) -> list[np.ndarray]:
        """The law's tables in both slots (P, φ, Γ, L), its limit rows narrowed to the
        safety config's: the law's clamp is the loop's one voltage rule."""
        batch.set_limits(limits.u_min, limits.u_max, limits.slew_rate * self.period)
        return [np.stack([a, a]) for a in (batch.P, batch.phi, batch.gamma, batch.gain)]

    def _simulate(self, stage, x0: float, v0: float) -> None:
        """The simulated stage (its tables) at x0, v0, and its noise (the batch loop's
        draws: all of a bounded run's, a ring of them for a continuous one)."""
        tables = StageTables([stage])
        if tables.period != self.period:
            raise ParameterError("stage's period", tables.period,
                                 f"the law's period {self.period} s")
        tables.reset(np.array([x0]), np.array([v0]))
        self.stage = tables
        self.noise = np.zeros(NOISE_RING if self.continuous else max(self.count, 1))
        self._draw_noise(self.noise.size)

    def _draw_noise(self, upto: int) -> None:
        """Draw the noise of samples [drawn, upto) into its ring (NOISE_CHUNK at a time,
        as the batch loop draws)."""
        size = self.noise.size
        while self._noise_drawn < upto:
            n = min(NOISE_CHUNK, upto - self._noise_drawn)
            k = np.arange(self._noise_drawn, self._noise_drawn + n) % size
            self.noise[k] = self.stage.draw_noise(n)[0]
            self._noise_drawn += n

    def _compile(self) -> None:
        """Compile the loop for these tables before the run (a run of no sample; numba
        caches it on disk, the first compilation takes seconds)."""
        args = list(self._args())
        args[1] = 0
        self._kernel(*args)
        self.ctrl[C_DONE] = self.ctrl[C_T0] = 0

    # -- control --------------------------------------------------------------
    @property
    def _kernel(self):
        return _run if self.daq is None else _run_daq

    def _args(self):
        s_row = self.batch.kernel.s_row
        kind, period_ns = self.batch.kernel.kind, int(round(self.period * 1e9))
        if self.daq is not None:
            daq = self.daq
            return (kind, self.count, period_ns, self.ref, self.ref_index, self.point,
                    self.period, s_row, *self._tables, *self._state, self._safety, self.ctrl,
                    self.ring,
                    np.zeros(2, np.int64), np.array(daq.handles(), dtype=np.int64),
                    np.array([daq.timeout_s, daq.sensor_um_per_v, daq.sensor_offset_um]),
                    np.zeros(1, np.uint32), np.zeros(1), self._daq_error_text,
                    *self._feedforward_args())
        return (kind, self.count, period_ns, self.spin_ns, self.paced, self.ref, self.ref_index,
                self.point, self.noise, self.period, s_row, *self._tables,
                *self._state, *self.stage.kernel_args(), self._safety, self.ctrl, self.ring,
                np.zeros(2, np.int64), *self._feedforward_args())

    def _feedforward_args(self):
        return (self.learning.LP, self.learning.LS, self.learning.LM, self._learning_off,
                self.hysteresis.HP, self.hysteresis.HS)

    # -- learning on streamed trajectories ----------------------------------------
    def stop_learning(self) -> None:
        """The learning runs no more (its tables keep what it learned) from the next
        sample, and a sample being computed has finished with them when this returns."""
        self.ctrl[C_LEARN_FROM] = -1
        self._wait_samples(2)

    def learn_from(self, k0: int, learned: np.ndarray | None = None) -> None:
        """Learn from sample ``k0`` on (a pass starts there): the learning's memory
        cleared, then started from ``learned`` (one pass, a file's) if given. ``k0``
        must be ahead of the loop (ParameterError otherwise: the memory would be
        cleared under a running pass)."""
        self.stop_learning()
        if k0 < self.next_free_sample:
            raise ParameterError("learning from sample", k0,
                                 f"a sample ahead of the loop (from {self.next_free_sample})")
        self.learning.reset()
        if learned is not None:
            self.learning.load(learned)
        self.ctrl[C_LEARN_FROM] = int(k0)

    @property
    def next_free_sample(self) -> int:
        """The first sample the running loop cannot be computing yet (0 before the
        start)."""
        return 0 if self._thread is None else self.written + 1

    @property
    def learning_from(self) -> int:
        """The sample the learning runs from (-1: off)."""
        return int(self.ctrl[C_LEARN_FROM])

    def _wait_samples(self, n: int, timeout_s: float = 0.5) -> None:
        """Return once the running loop has written n more samples (or timeout_s)."""
        if not self.running:
            return
        target, deadline = self.written + n, time.monotonic() + timeout_s
        while self.running and self.written < target and time.monotonic() < deadline:
            time.sleep(self.period)

    def _finish(self) -> None:
        """A DAQmx error that ended the run becomes :attr:`error` (a DaqmxError)."""
        code = int(self.ctrl[C_ERROR])
        if code != 0:
            text = bytes(self._daq_error_text).split(b"\0", 1)[0].decode("utf-8", "replace")
            self.error = daqmx_c.DaqmxError(daqmx_c.CALLS[int(self.ctrl[C_ERROR_CALL])], code,
                                            text)

    def start(self, thread_setup=None) -> "FastLoop":
        args, kernel = self._args(), self._kernel

        def body():
            try:
                if thread_setup is not None:
                    thread_setup()
                if self.daq is not None:
                    self.daq.arm_watchdog()
                kernel(*args)
                self._finish()
            except BaseException as error:  # noqa: BLE001 - handed to the owner
                self.error = error
                self.ctrl[C_DONE] = 1

        self._thread = threading.Thread(target=body, name="fast loop", daemon=True)
        self._thread.start()
        return self

    def run(self) -> "FastLoop":
        """Run to the end in the calling thread."""
        args = self._args()
        if self.daq is not None:
            self.daq.arm_watchdog()
        self._kernel(*args)
        self._finish()
        return self

    def join(self, timeout: float | None = None) -> bool:
        if self._thread is not None:
            self._thread.join(timeout)
            return not self._thread.is_alive()
        return True

    def stop(self) -> None:
        self.ctrl[C_STOP] = 1

    def estop(self) -> None:
        self.ctrl[C_ESTOP] = 1

    def shutdown(self, timeout_s: float = 2.0) -> bool:
        """Ramp the output to the safe voltage at the slew limit (an e-stop), then stop
        the loop and wait for its thread; True if the ramp ended at the safe voltage
        within ``timeout_s`` (or the loop had already ended)."""
        if not self.running:
            self.stop()
            return self.join(timeout_s)
        self.estop()
        deadline = time.monotonic() + timeout_s
        while self.running and not self.ctrl[C_AT_SAFE] and time.monotonic() < deadline:
            time.sleep(0.002)
        at_safe = bool(self.ctrl[C_AT_SAFE]) or not self.running
        self.stop()
        return self.join(max(0.1, deadline - time.monotonic())) and at_safe

    @property
    def at_safe(self) -> bool:
        """True once a fault (or an e-stop) has brought the output to the safe voltage."""
        return bool(self.ctrl[C_AT_SAFE])

    @property
    def dry_samples(self) -> int:
        """Samples held because an open trajectory's point was missing (REF_DRY)."""
        return int(self.ctrl[C_REF_DRY])

    def write_reference(self, k0: int, values: np.ndarray) -> None:
        """Points for samples k0, k0+1, … (``values``: (n, 3) µm, µm/s, µm/s²) into the
        ring: the values first, the indices last, so that the loop never reads a point
        half written. The caller keeps them ahead of the loop and within the ring
        (:class:`~.reference_stream.ReferenceStream` does)."""
        n = values.shape[0]
        if n == 0:
            return
        k = np.arange(k0, k0 + n, dtype=np.int64)
        slots = k % self.ref_index.size
        self.ref[:, slots] = values.T
        self.ref_index[slots] = k

    @property
    def done(self) -> bool:
        return bool(self.ctrl[C_DONE])

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive() and not self.done

    @property
    def written(self) -> int:
        return int(self.ctrl[C_WRITTEN])

    @property
    def t0_ns(self) -> int:
        """CLOCK_MONOTONIC of sample 0's deadline (ns; 0 before the start)."""
        return int(self.ctrl[C_T0])

    @property
    def late_samples(self) -> int:
        return int(self.ctrl[C_LATE])

    @property
    def error_at(self) -> int:
        """The sample at which a DAQmx error ended the run (-1: none)."""
        return int(self.ctrl[C_ERROR_AT]) if self.ctrl[C_ERROR] != 0 else -1

    @property
    def law_status(self) -> dict[str, float]:
        """The robust law's (dynamic) input gain over b0·b0_scale, as the law object's
        law_status reports it (1 until its adaptation moves it); {} for the others."""
        if self.kind != "robust_ntsmc" or self.batch.P[QUASI_STATIC, 0] != 0.0:
            return {}
        table = self._tables[0][int(self.ctrl[C_ACTIVE])]  # the parameters in use
        return {"input_gain_factor": float(gain_factor(0, table.reshape(-1, 1), self._state[0]))}

    @property
    def applied_at(self) -> int:
        """The sample from which the last set_law's tables are in effect (-1: none yet)."""
        return int(self.ctrl[C_APPLIED_AT]) if self._changed else -1

    def set_law(self, law, *, at_sample: int | None = None) -> None:
        """Take ``law``'s gains (a law of the same kind and period, already validated
        by its constructor) from the next sample boundary, or from ``at_sample``
        (the offline twin of a live change). One change at a time: while the loop
        has not taken the previous one (the slot it would overwrite may still be in
        use), this waits, SLOT_WAIT_S at most (then ParameterError)."""
        batch = LawTables([law])  # (its state is not used: the running law's carries over)
        if batch.kind != self.kind or batch.period != self.period:
            raise ParameterError("law", f"{batch.kind} at {batch.period} s",
                                 f"{self.kind} at {self.period} s (the running law)")
        deadline = time.monotonic() + SLOT_WAIT_S
        while self.running and self.ctrl[C_IN_USE] != self.ctrl[C_ACTIVE]:
            if time.monotonic() > deadline:  # the loop has not taken the last change
                raise ParameterError("law", "a change", "one at a time: the loop has not "
                                     f"taken the previous one within {SLOT_WAIT_S:g} s")
            time.sleep(self.period)
        inactive = 1 - int(self.ctrl[C_ACTIVE])
        for slots, new in zip(self._tables, self._slots(batch, self.limits)):
            slots[inactive] = new[0]
        self._changed = True
        if at_sample is None:
            self.ctrl[C_ACTIVE] = inactive
        else:
            self.ctrl[C_SWITCH_AT] = int(at_sample)

    # -- records ----------------------------------------------------------------
    def drain(self) -> np.ndarray:
        """The records written since the last drain, (n, len(FIELDS)), oldest first.

        While the loop runs, the newest record is left for the next drain (its
        words may still be in flight); once done, everything is handed out."""
        written = self.written
        if self.noise is not None and self.continuous:  # the noise stays a ring ahead
            self._draw_noise(written + self.noise.size - NOISE_CHUNK)
        end = written if self.done else max(written - 1, self._read)
        rows = self.ring.shape[0]
        start = max(self._read, end - rows)
        self.lost += start - self._read
        self._read = end
        if end <= start:
            return np.empty((0, len(FIELDS)))
        index = np.arange(start, end) % rows
        return self.ring[index].copy()


__all__ = ["FIELDS", "FastLoop", "bare_lateness_us"]
