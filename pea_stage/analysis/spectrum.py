"""The tracking error's amplitude spectrum (scipy.signal.welch), the sensor's noise
floor on the same scale, and the largest peak near a frequency.

The spectrum is the amplitude spectral density of e = x − xd over the steady-state
window, in nm/√Hz (one-sided, Hann windows, 50 % overlap, segments of about 0.2 s).
White sensor noise of σ nm RMS sampled at fs lies at σ·√(2/fs) nm/√Hz on it
(:func:`noise_floor_asd`): where the error's spectrum sits on that line the loop
tracks down to the sensor; a peak above it is a resonance or a limit cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

SEGMENT_S = 0.2  # Welch segment: 5 Hz resolution
NM_PER_UM = 1e3


@dataclass(frozen=True)
class Spectrum:
    """freq_hz and asd_nm_rthz of equal length; rate_hz the sampling rate."""

    freq_hz: np.ndarray
    asd_nm_rthz: np.ndarray
    rate_hz: float

    def as_dict(self, digits: int = 4) -> dict:
        """The plotted data, rounded to ``digits`` significant figures (for JSON)."""
        return {"rate_hz": self.rate_hz,
                "freq_hz": [float(f"{v:.{digits}g}") for v in self.freq_hz],
                "asd_nm_rthz": [float(f"{v:.{digits}g}") for v in self.asd_nm_rthz]}

    def peak_near(self, frequency_hz: float, *, relative_band: float = 0.15) -> tuple[float, float]:
        """(frequency Hz, ASD) of the largest bin within ± ``relative_band`` of
        ``frequency_hz``."""
        band = np.abs(self.freq_hz - frequency_hz) <= relative_band * frequency_hz
        if not np.any(band):
            raise ValueError(f"no bin near {frequency_hz:g} Hz (up to {self.freq_hz[-1]:g} Hz)")
        index = np.flatnonzero(band)[np.argmax(self.asd_nm_rthz[band])]
        return float(self.freq_hz[index]), float(self.asd_nm_rthz[index])


def error_spectrum(t, error_um, *, t_start: float = 0.0, segment_s: float = SEGMENT_S) -> Spectrum:
    """The ASD of ``error_um`` (µm, sampled at ``t`` s, uniform) over t ≥ ``t_start``."""
    t = np.asarray(t, dtype=float)
    e = np.asarray(error_um, dtype=float)[t >= t_start - 1e-12] * NM_PER_UM
    if t.size < 2 or e.size < 8:
        raise ValueError(f"too few samples for a spectrum ({e.size} from {t_start:g} s)")
    rate = 1.0 / float(np.median(np.diff(t)))
    nperseg = int(min(e.size, max(8, round(segment_s * rate))))
    freq, psd = signal.welch(e, fs=rate, window="hann", nperseg=nperseg, detrend="constant",
                             scaling="density")
    return Spectrum(freq, np.sqrt(psd), rate)


def noise_floor_asd(noise_rms_nm: float, rate_hz: float) -> float:
    """The one-sided ASD (nm/√Hz) of white noise of ``noise_rms_nm`` RMS sampled at
    ``rate_hz``."""
    return noise_rms_nm * math.sqrt(2.0 / rate_hz)


__all__ = ["Spectrum", "error_spectrum", "noise_floor_asd"]
