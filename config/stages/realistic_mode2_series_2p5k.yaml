# Second-mode corner: the realistic stage with a second mode in series with the
# first, between it and the sensor (non-collocated), higher and better damped than
# realistic_mode2_series: the mild end of what a real stage has.
description: realistic, series second mode at 2.5 kHz (zeta 0.02, 24.3 dB under the first)
base: realistic
second_mode:
  topology: series      # seen by the sensor, in series with the first mode
  frequency_hz: 2500.0  # within 1.5-3 kHz: 4.8x the first mode (522 Hz)
  damping: 0.02         # within 0.01-0.05: its peak is then 24.3 dB under the first
                        #   mode's (|G1 G2|), the mild end of the 12-25 dB range
