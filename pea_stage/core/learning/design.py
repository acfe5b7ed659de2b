"""The design of a learned reference (:mod:`pea_stage.core.kernels.learning`) from a stage
file, a law and the scan: the loop's response, the learning filter L, the robustness
filter Q, and the check that the learning converges (docs/learning.md).

1. **T̂ = ∂y/∂Δr** (the learned channel: a correction of the law's reference, or a voltage
   inside its voltage rule) along the scan itself, on the stage the file describes (its
   model, hysteresis, creep, second mode, delay, drive): per frequency a run with a sine
   of ``amplitude`` and one with its negative, T̂ the spectrum of their difference at
   that line over the sine's (:func:`process_sensitivity`). The robust law is not
   linear, so T̂ is its response where it runs: along this scan, at this amplitude.
2. **L = γ·T̂*/(|T̂|² + ε²)**, ε = ``regularisation``·max|T̂|: T̂'s regularised inverse,
   whose phase carries the loop's delay as a lead; as an FIR of 2·``l_half`` + 1 taps
   around its peak (:func:`learning_filter`).
3. **Q**: a zero-phase low-pass FIR at f_Q (scipy.signal.firwin), with a stop band around
   a second mode under f_Q. f_Q is at most ``max_fraction`` × the rate, and lower where
   the drive's slew would not follow the scan band-limited to it (:func:`_slew_cutoff`).
   One pass maps Δr to Q(1 − L·T)·Δr + Q·L·e₀: the learning converges at every frequency
   where ρ = |Q(1 − L·T)| < 1 for the true T.
4. **The check**: T̂ of a family around the file's stage (:data:`IDENTIFY_TOLERANCE`, one
   part at a time, and the sine at other amplitudes). Where L learns (|L·T̂| ≥ ACTIVE)
   every member's ρ must be ≤ ``rho_max``, elsewhere ≤ 1; f_Q falls by 5 % until it
   holds, and a design that needs f_Q < ``min_cutoff_hz`` is refused (ParameterError).
5. **γ**: :func:`default_gain`, less for a noisy sensor.

Units: µm (or V), Hz, s.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, is_dataclass, replace

import numpy as np
from scipy import signal

from ..errors import ParameterError
from ..kernels.learning import REFERENCE, parameter_column
from ..kernels.law import LEARNING_KINDS
from ..model import StageModel
from ..stage import StageConfig
from .store import reference_pass

GRID = 4096          # FFT length of the FIRs' design (frequency step rate/GRID)
WINDOW = 4096        # samples of the identification's analysis window (at least)
LINES = 32           # the identification's frequencies, spaced logarithmically
HYSTERESIS_GAIN = 1.43  # the realistic drive's largest incremental gain over its chord
MIN_SLEW_CUTOFF_HZ = 50.0
AMPLITUDE = 2e-3      # µm (REFERENCE) or V (INPUT): the identification's sine
SINE_OVER_NOISE = 2.0  # ... at least this x the sensor's RMS noise (µm)
FLOOR_NOISE = 10.0    # the growth freeze's floor: this x the sensor's RMS noise
GAIN = 0.8            # the learning gain γ on a quiet sensor
NOISE_NM = 2.0        # RMS sensor noise above which γ falls
MODE_STOP = (0.8, 1.25)  # Q stops learning over this band around a second mode (x its f)
IDENTIFY_TOLERANCE = {"b0": 0.06, "a0": 0.02, "a1": 0.15, "delay_samples": 0.3,
                      "second_mode": 0.03}
"""The family the check runs on: each part of the stage file's model off by this (a
share; samples for the delay): what identify is found to give (docs/identify.md)."""
MODE_LINES = 24       # extra identification lines across that band
SHAPING_PASSES = 12   # passes of each trial, with and without the shaping (2 settle)
SHAPING_GAIN = 0.8    # kept if with it every family member's error is at most this share
ACTIVE = 0.5         # |L·T̂| above which L learns: ρ ≤ rho_max there, ρ ≤ 1 elsewhere


@dataclass(frozen=True)
class LearningDesign:
    """A designed learning: its filters and what they were checked for.

    ``q_taps`` (2·H_q + 1, centred), ``f_taps`` (f = q ⊛ L at n = f_low …), ``lead`` D
    (samples back the kernel's update runs), ``align`` d_w (the sensor's whole-sample
    delay), ``cutoff_hz`` f_Q, ``gain`` γ, ``rho`` the family's largest ρ, ``limited_by``
    what set f_Q, ``frequency_hz`` and ``t_hat`` (T̂ on the design grid),
    ``shaping_hz`` the band whose content the learning takes out of the reference's
    position and velocity (:func:`mode_band_shaping`; None: none)."""

    period: float
    q_taps: np.ndarray
    f_taps: np.ndarray
    f_low: int
    lead: int
    align: int
    cutoff_hz: float
    gain: float
    rho: float
    limited_by: str
    frequency_hz: np.ndarray
    t_hat: np.ndarray
    mode: float = REFERENCE
    floor: float = 0.0
    """µm: the pass RMS error under which no growth freezes (FLOOR_NOISE × the sensor's
    noise: a pass's RMS at the noise floor moves by that much from pass to pass)."""
    shaping_hz: tuple[float, float] | None = None
    shaping_ratio: float | None = None
    """The trial's worst family member: its error with the shaping over without (None:
    no trial, no second mode)."""

    def summary(self) -> dict:
        """The design's scalars (JSON): with :attr:`q_taps` and :attr:`f_taps`, what
        :meth:`from_summary` rebuilds it from (a learned file keeps them)."""
        return {"period": self.period, "f_low": self.f_low, "lead": self.lead,
                "align": self.align, "cutoff_hz": self.cutoff_hz, "gain": self.gain,
                "rho": self.rho, "limited_by": self.limited_by, "mode": self.mode,
                "floor": self.floor,
                "shaping_hz": None if self.shaping_hz is None else list(self.shaping_hz)}

    @classmethod
    def from_summary(cls, summary: dict, q_taps, f_taps) -> "LearningDesign":
        """The design a learned file kept (its filters; T̂ is not kept; a file from
        before the shaping has none)."""
        fields = {name: summary[name] for name in ("period", "f_low", "lead", "align",
                                                   "cutoff_hz", "gain", "rho",
                                                   "limited_by", "mode", "floor")}
        band = summary.get("shaping_hz")
        return cls(q_taps=np.asarray(q_taps, dtype=float), f_taps=np.asarray(f_taps, dtype=float),
                   frequency_hz=np.empty(0), t_hat=np.empty(0, dtype=complex),
                   shaping_hz=None if band is None else (float(band[0]), float(band[1])),
                   **fields)

    def parameter_column(self, period_samples: int, reference_pass=None,
                         **options) -> np.ndarray:
        """The kernel's parameters for a pass of ``period_samples`` (refused unless the
        pass is longer than the update's reach back, D: sample n of a pass is computed D
        samples into the pass before); ``reference_pass`` (positions and velocities of
        one pass, (≥ 2, N)): what the shaping is made from (required with one)."""
        reach = max(self.lead, len(self.q_taps)) + 2
        if period_samples < reach:
            raise ParameterError("period_samples", period_samples,
                                 f"a pass of at least {reach} samples for these filters")
        shaping = None
        if self.shaping_hz is not None:
            if reference_pass is None:
                raise ParameterError("reference_pass", None, "the pass the design's shaping "
                                     f"over {self.shaping_hz} Hz is made from")
            shaping = mode_band_shaping(reference_pass, self.shaping_hz, 1.0 / self.period)
        options = {"floor": self.floor} | options
        return parameter_column(period=int(period_samples), lead=self.lead, align=self.align,
                                q_taps=self.q_taps, f_taps=self.f_taps, f_low=self.f_low,
                                mode=self.mode, shaping=shaping, **options)


def process_sensitivity(law, stages, reference, *, period: float, samples: int = WINDOW,
                        amplitude=AMPLITUDE, lines: int = LINES, mode: float = REFERENCE,
                        extra_hz=(), hysteresis=None) -> tuple[np.ndarray, np.ndarray]:
    """(f Hz, T̂ (len(stages), f)): ∂y/∂(the learned channel) of ``law`` closing the loop
    on each of ``stages`` (RealisticStage objects, at rest at the reference's start)
    along ``reference``, at ``lines`` frequencies spaced logarithmically up to 0.45 ×
    rate (and ``extra_hz``): per stage and frequency, one run with a sine of
    ``amplitude`` (µm for REFERENCE, V for INPUT; a scalar or one per stage) and one
    with its negative, T̂ the spectrum of their difference over twice the sine's at
    that line (their noise is the same draw and cancels, and so does any even-order
    term of the loop's response); one batch per stage. One sine per run: the loop is not
    linear, and a multisine's lines would meet each other's intermodulation and the
    sensor's quantisation. The window is a whole number of the reference's periods and
    the frequencies avoid its harmonics (module text). ``hysteresis``: the fitted part
    whose inverse the loop adds to the law's output (None: none)."""
    from ..batch import simulate_batch
    from ..kernels.hysteresis import HysteresisFeedforward
    from ..kernels.learning import LearningTables
    stages = list(stages)
    amplitudes = np.broadcast_to(np.asarray(amplitude, dtype=float), (len(stages),))
    pass_samples = _pass_samples(reference, period)
    window = pass_samples * max(1, math.ceil(samples / pass_samples))
    harmonic = window // pass_samples  # the reference's harmonics fall on its multiples
    candidates = np.unique(np.r_[np.round(np.geomspace(2, 0.45 * window, lines)),
                                 np.round(np.asarray(extra_hz) * window * period)].astype(int))
    bins = np.unique([c + 1 if c % harmonic == 0 else c for c in candidates])
    settle = max(pass_samples, window // 2)
    k = np.arange(settle + window)
    waves = np.sin(2.0 * np.pi * np.outer(bins, k) / window)  # (lines, samples)
    lines_of = np.fft.rfft(waves[:, settle:], axis=-1)[np.arange(bins.size), bins]
    feed = parameter_column(period=k.size, lead=1, align=0, q_taps=[0.0], f_taps=[0.0],
                            f_low=0, settle=1 << 30, mode=mode)
    start = reference.sample(0.0).position
    out = np.empty((len(stages), bins.size), dtype=complex)
    for s, stage in enumerate(stages):
        tables = LearningTables([feed] * (2 * bins.size))
        for j in range(bins.size):
            tables.load(amplitudes[s] * waves[j], 2 * j)
            tables.load(-amplitudes[s] * waves[j], 2 * j + 1)
        runs = simulate_batch([law] * (2 * bins.size), reference,
                              [copy.deepcopy(stage) for _ in range(2 * bins.size)],
                              period=period, duration=(k.size - 1) * period, x0=start,
                              learning=tables,
                              hysteresis=HysteresisFeedforward([hysteresis] * (2 * bins.size)))
        if runs.diverged.any():
            raise ParameterError("law", type(law).__name__,
                                 "a loop that stays stable under a small learned correction")
        y = runs.y[:, settle:]
        spectra = np.fft.rfft(y[0::2] - y[1::2], axis=-1)[np.arange(bins.size), bins]
        out[s] = spectra / (2.0 * amplitudes[s] * lines_of)
    return bins / (window * period), _median3(out)


def _median3(response: np.ndarray) -> np.ndarray:
    """Each line's response as the median of itself and its neighbours, in magnitude and
    in unwrapped phase: a run in which the loop took another path along the reference
    (a limit met in one run and not in its twin) spoils one line, not the check."""
    magnitude, phase = np.abs(response), np.unwrap(np.angle(response), axis=-1)
    def median(a):
        padded = np.concatenate([a[:, :1], a, a[:, -1:]], axis=-1)
        return np.median(np.stack([padded[:, :-2], padded[:, 1:-1], padded[:, 2:]]), axis=0)
    return median(magnitude) * np.exp(1j * median(phase))


def _on_grid(f: np.ndarray, values: np.ndarray, rate: float) -> np.ndarray:
    """T̂ on the design grid: magnitude and unwrapped phase interpolated linearly between
    the lines (held beyond them)."""
    grid = np.fft.rfftfreq(GRID, 1.0 / rate)
    magnitude = np.interp(grid, f, np.abs(values))
    phase = np.interp(grid, f, np.unwrap(np.angle(values)))
    return magnitude * np.exp(1j * phase)


def _response(taps: np.ndarray, first: int, rate: float) -> np.ndarray:
    """The frequency response on the design grid of taps at n = first … (non-causal)."""
    omega = 2.0 * np.pi * np.fft.rfftfreq(GRID, 1.0 / rate) / rate
    n = first + np.arange(taps.size)
    return np.exp(1j * np.outer(omega, n)) @ taps


def learning_filter(t_hat: np.ndarray, *, gain: float, regularisation: float, half: int,
                    align: int):
    """(taps, first index) of L's FIR from T̂ on the design grid (module text, 2)."""
    eps = regularisation * np.max(np.abs(t_hat))
    inverse = gain * np.conj(t_hat) / (np.abs(t_hat) ** 2 + eps ** 2)
    # the error the kernel stores is aligned by the whole-sample delay: L sees T̂·z^d_w
    omega = np.pi * np.arange(t_hat.size) / (t_hat.size - 1)
    inverse = inverse * np.exp(-1j * omega * align)
    h = np.fft.irfft(inverse, GRID)  # u += Σ h[n]·e(m − n): convolution taps, n mod GRID
    # the kernel's form is u(m) += Σ l_j·e(m + j): l_j = h[−j]
    j = np.arange(-GRID // 2, GRID // 2)
    taps = h[(-j) % GRID]
    centre = int(j[np.argmax(np.abs(taps))])
    n = np.arange(centre - half, centre + half + 1)
    window = np.hanning(2 * half + 3)[1:-1]
    return h[(-n) % GRID] * window, int(n[0])


def mode_band_shaping(reference_pass, band_hz, rate: float) -> np.ndarray:
    """(2, N): minus the content in ``band_hz`` (Hz, Hz) of one pass's positions and
    velocities (rows 0 and 1 of ``reference_pass``; the pass repeats, so its spectrum is
    its harmonics, and the band is cut exactly). Added to what the law is given, the
    scan no longer drives a second mode through the law's reference and velocity
    feedforward where nothing is learned."""
    rows = np.asarray(reference_pass, dtype=float)[:2]
    frequency = np.fft.rfftfreq(rows.shape[1], 1.0 / rate)
    inside = (frequency >= band_hz[0]) & (frequency <= band_hz[1])
    spectrum = np.fft.rfft(rows, axis=1)
    return -np.fft.irfft(np.where(inside, spectrum, 0.0), rows.shape[1], axis=1)


def robustness_filter(cutoff_hz: float, rate: float, half: int, stop=None) -> np.ndarray:
    """Q's 2·half + 1 taps (scipy.signal.firwin, symmetric: zero phase when centred):
    a low-pass at ``cutoff_hz``, with a stop band ``stop`` (Hz, Hz) below it if given."""
    if stop is not None and stop[1] < cutoff_hz:
        return signal.firwin(2 * half + 1, [stop[0], stop[1], cutoff_hz], fs=rate)
    return signal.firwin(2 * half + 1, cutoff_hz, fs=rate)


def design(law, config: StageConfig, reference, model: StageModel = StageModel(), *,
           period: float, gain: float | None = None, regularisation: float = 0.01,
           q_half: int | None = None, l_half: int | None = None, max_fraction: float = 0.3,
           min_cutoff_hz: float = 100.0, rho_max: float = 0.9,
           tolerance: dict | None = None, amplitude: float | None = None,
           amplitude_factors=(0.5, 2.0), mode: float = REFERENCE,
           slew_budget: float = 0.7, identify_along=None,
           hysteresis=None) -> LearningDesign:
    """The learning for ``law`` on the stage of ``config`` (its file's model: the
    preset's, or identify's) along ``reference`` (one pass, or the periodic reference;
    module text). The FIRs' half-widths default to an eighth of a pass, at most 24 (Q)
    and 48 (L) taps. ``hysteresis``: the fitted part (a stage file's) whose inverse the
    loop adds to the law's output, so that T̂ is the loop's with it (None: none). Raises
    ParameterError for a law that takes no feedforward, or when no f_Q ≥
    ``min_cutoff_hz`` passes the check."""
    name = getattr(getattr(law, "KERNEL", None), "name", type(law).__name__)
    if name not in LEARNING_KINDS:
        raise ParameterError("law", name,
                             f"a law that takes a feedforward ({', '.join(LEARNING_KINDS)})")
    rate = 1.0 / period
    if gain is None:
        gain = default_gain(config)
    if amplitude is None:  # the sine well above the noise that does not cancel
        amplitude = max(AMPLITUDE, SINE_OVER_NOISE * 1e-3 * float(config.sensor.noise_rms_nm or 0))
    pass_samples = _pass_samples(reference, period)
    second = config.second_mode
    stop = None if second is None else (MODE_STOP[0] * second.frequency_hz,
                                        MODE_STOP[1] * second.frequency_hz)
    widest = 24 if stop is None else 48  # a stop band needs the sharper FIR
    q_half = min(widest, pass_samples // 8) if q_half is None else int(q_half)
    l_half = min(48, pass_samples // 8) if l_half is None else int(l_half)
    align = int(math.floor(float(config.sensor.delay_samples)))
    members = [(config, model, amplitude)] + list(
        _family(config, model, IDENTIFY_TOLERANCE | (tolerance or {}), amplitude,
                amplitude_factors))
    stages = [c.build(m, period=period) for c, m, _ in members]
    along = reference if identify_along is None else identify_along
    f, responses = process_sensitivity(law, stages, along, period=period,
                                       amplitude=[a for _, _, a in members], mode=mode,
                                       extra_hz=() if stop is None else np.linspace(
                                           *stop, MODE_LINES), hysteresis=hysteresis)
    family = [_on_grid(f, t, rate) for t in responses]
    t_hat = family[0]
    l_taps, l_first = learning_filter(t_hat, gain=gain, regularisation=regularisation,
                                      half=l_half, align=align)
    omega = np.pi * np.arange(t_hat.size) / (t_hat.size - 1)
    l_response = _response(l_taps, l_first, rate) * np.exp(1j * omega * align)
    grid = np.fft.rfftfreq(GRID, 1.0 / rate)
    cutoff, limited_by = max_fraction * rate, f"the cap {max_fraction:g} x rate"
    slewed = _slew_cutoff(reference, config, model, law, period, q_half, cutoff, slew_budget)
    if slewed < cutoff:
        cutoff, limited_by = slewed, "the drive's slew"
    active = np.abs(l_response * t_hat) >= ACTIVE  # where L learns; elsewhere ρ ≤ 1 will do
    while True:
        if stop is not None and stop[0] < cutoff <= stop[1]:
            cutoff = stop[0]
            limited_by = f"the second mode ({second.frequency_hz:g} Hz)"
        # with a second mode under f_Q, Q also stops its band: nothing is learned there
        # (the mode's inverse is not known well enough), nor does the learned reference
        # carry it
        q_taps = robustness_filter(cutoff, rate, q_half, stop)
        q_response = np.abs(_response(q_taps, -q_half, rate))
        rho_all = [q_response * np.abs(1.0 - l_response * t) for t in family]
        excess = [np.where(active, r / rho_max, r) for r in rho_all]
        worst = int(np.argmax([np.max(x) for x in excess]))
        rho = float(np.max(rho_all[worst]))
        if np.max(excess[worst]) <= 1.0:
            break
        at = grid[int(np.argmax(excess[worst]))]
        limited_by = f"the model's error near {at:.0f} Hz (family member {worst})"
        cutoff *= 0.95
        if cutoff < min_cutoff_hz:
            raise ParameterError("learning", f"rho {rho:.2f} at {at:.0f} Hz",
                                 f"a learning bandwidth of at least {min_cutoff_hz:g} Hz "
                                 f"with rho <= {rho_max} on the stage's family")
    f_taps = np.convolve(q_taps, l_taps)
    f_low = l_first - q_half
    lead = align + f_low + f_taps.size  # the last error f reaches is measured
    floor = FLOOR_NOISE * 1e-3 * float(config.sensor.noise_rms_nm or 0.0)
    learning = LearningDesign(period, q_taps, f_taps, f_low, int(lead), align,
                              float(cutoff), gain, rho, limited_by, grid, t_hat, mode, floor)
    if stop is None or mode != REFERENCE or stop[0] >= 0.5 * rate:
        return learning
    return _with_shaping_if_better(learning, (stop[0], min(stop[1], 0.5 * rate)), law,
                                   [(c, m) for c, m, _ in members], reference, hysteresis)


def _with_shaping_if_better(learning: LearningDesign, band, law, members, reference,
                            hysteresis) -> LearningDesign:
    """``learning`` with the shaping over ``band`` if, on every stage of the check's
    family (``members``: (config, model) pairs, the file's first), it ends SHAPING_PASSES
    passes of ``reference`` with at most SHAPING_GAIN of the RMS error without it; else
    as it is. One batch: each member with and without. The shaping is a fixed input (ρ
    does not change); whether the scan's harmonics in the band or the law's answer to
    their absence weigh more depends on the scan and on the stage: measured, 10 Hz
    triangles gain 3-4x, 50-100 Hz ones can lose, and a 5.7x gain on identify's file of
    realistic_mode2_series at 50 Hz was a 1.8x loss on the preset (its family's worst
    member: no gain, 0.98; docs/learning.md)."""
    from ..batch import simulate_batch
    from ..kernels.hysteresis import HysteresisFeedforward
    from ..kernels.learning import LearningTables
    if not (is_dataclass(reference) and hasattr(reference, "frequency_hz")):
        return learning  # not a periodic reference a trial can run
    period = learning.period
    n = int(round(1.0 / (reference.frequency_hz * period)))
    trial = replace(reference, duration=SHAPING_PASSES / reference.frequency_hz)
    one_pass = reference_pass(trial, n, period)
    shaped = replace(learning, shaping_hz=(float(band[0]), float(band[1])))
    columns = [candidate.parameter_column(n, one_pass) for candidate in (learning, shaped)]
    runs = [(c.build(m, period=period), column) for c, m in members for column in columns]
    record = simulate_batch([law] * len(runs), trial, [stage for stage, _ in runs],
                            period=period, duration=(SHAPING_PASSES * n - 1) * period,
                            x0=one_pass[0, 0], learning=LearningTables([c for _, c in runs]),
                            hysteresis=HysteresisFeedforward([hysteresis] * len(runs)))
    error = (record.x - record.xd)[:, -n:]
    final = np.sqrt(np.mean(error ** 2, axis=1)).reshape(len(members), 2)
    worst = float(np.max(final[:, 1] / final[:, 0])) if np.all(np.isfinite(final)) else math.inf
    return replace(shaped if worst <= SHAPING_GAIN else learning, shaping_ratio=worst)


def default_gain(config: StageConfig) -> float:
    """γ: GAIN, less for a noisy sensor (× √(NOISE_NM / noise) above NOISE_NM): what is
    learned carries γ/(2 − γ) of the measurement noise's variance in Q's band."""
    noise = float(config.sensor.noise_rms_nm or 0.0)
    return GAIN * min(1.0, math.sqrt(NOISE_NM / noise)) if noise > 0.0 else GAIN


def _slew_cutoff(reference, config: StageConfig, model: StageModel, law, period: float,
                 q_half: int, cap_hz: float, budget: float) -> float:
    """f_Q: ``cap_hz``, or lower where the drive's slew would not follow. Learning
    converges towards the reference band-limited by Q; the voltage that moves the
    stage's model (its file's, with its model error) along one pass of it,
    (x'' + a1·x' + a0·x)/b0 by central differences (times the hysteresis's largest
    incremental gain over its chord, 1.43), may move at most ``budget`` × the slew limit
    (the drive's or the law's, the lower) per sample."""
    n = _pass_samples(reference, period)
    x = np.array([reference.sample(k * period).position for k in range(n)])
    plant = config.model_error.apply(model)
    limits = [getattr(law, "max_step", math.inf)]
    if config.drive.slew_rate_v_per_s:
        limits.append(config.drive.slew_rate_v_per_s * period)
    step = budget * min(limits)
    gain = 1.0 if config.hysteresis is None else HYSTERESIS_GAIN
    cutoff = cap_hz
    spectrum = np.fft.rfft(x)
    while cutoff > MIN_SLEW_CUTOFF_HZ:
        q = robustness_filter(cutoff, 1.0 / period, q_half)
        kernel = np.roll(np.pad(q, (0, n - q.size)), -q_half)  # zero phase, periodic
        shaped = np.fft.irfft(spectrum * np.fft.rfft(kernel), n)
        v = (np.roll(shaped, -1) - np.roll(shaped, 1)) / (2.0 * period)
        a = (np.roll(shaped, -1) - 2.0 * shaped + np.roll(shaped, 1)) / period ** 2
        u = gain * (a + plant.a1 * v + plant.a0 * shaped) / plant.b0
        if np.max(np.abs(np.diff(u))) <= step:
            break
        cutoff *= 0.95
    return cutoff


def _pass_samples(reference, period: float) -> int:
    """One pass in samples: a periodic reference's period, else its duration."""
    frequency = getattr(reference, "frequency_hz", None)
    seconds = 1.0 / frequency if frequency else reference.duration
    return int(round(seconds / period))


def _family(config: StageConfig, model: StageModel, tolerance: dict, amplitude: float,
            amplitude_factors):
    """(config, model, amplitude) of the family the check runs on (module text, 4): each
    part of the model at either end of its ``tolerance``, one at a time."""
    for name in ("b0", "a0", "a1"):
        for sign in (-1.0, 1.0):
            yield config, replace(model, **{name: getattr(model, name) * (
                1.0 + sign * tolerance[name])}), amplitude
    delay = float(config.sensor.delay_samples)
    for sign in (-1.0, 1.0):
        shifted = round(max(0.0, delay + sign * tolerance["delay_samples"]), 6)
        if shifted != delay:
            yield config.with_parts(sensor=replace(config.sensor, delay_samples=shifted)), \
                model, amplitude
    if config.second_mode is not None:
        for sign in (-1.0, 1.0):
            mode = replace(config.second_mode, frequency_hz=config.second_mode.frequency_hz
                           * (1.0 + sign * tolerance["second_mode"]))
            yield config.with_parts(second_mode=mode), model, amplitude
    for factor in amplitude_factors:
        yield config, model, amplitude * factor


__all__ = ["LearningDesign", "design", "learning_filter", "process_sensitivity",
           "robustness_filter"]
