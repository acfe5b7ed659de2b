# Second-mode corner: the realistic stage with a lightly damped second mode in series
# with the first, at the low end of a flexure stage's 1.5-3 kHz (the nearest to the
# loop), seen by the sensor (non-collocated, as realistic_mode2_series).
description: realistic, series second mode at 1.5 kHz (zeta 0.014, 12.3 dB under the first)
base: realistic
second_mode:
  topology: series      # seen by the sensor, in series with the first mode
  frequency_hz: 1500.0  # the low end of 1.5-3 kHz: 2.9x the first mode (522 Hz)
  damping: 0.014        # its peak is then 12.3 dB under the first mode's (|G1 G2|):
                        #   the harshest of the 12-25 dB range at this frequency
