# Uncertainty corner: the realistic stage with a second, lightly damped
# mode above the first, in parallel with it (modal sum; the static gain is unchanged).
description: realistic, second mode at 2 kHz (zeta 0.02, 5 % of the static gain)
base: realistic
second_mode:
  frequency_hz: 2000.0  # about 1.5-3 kHz, here about 4x the first mode (522 Hz)
  damping: 0.02         # zeta about 0.02
  gain_fraction: 0.05   # chosen: its resonance peak 0.05 / (2 x 0.02) = 1.25 x the static
                        #   gain, 23 dB below the first mode's 1 / (2 x 0.028) = 17.9
