# Second-mode corner: the realistic stage with a lightly damped second mode in series
# with the first, between it and the sensor (a non-collocated sensor: the sensor's
# target sits on a part that resonates against the actuated platform). Unlike
# realistic_mode2 (a mode in parallel, a modal sum), every motion of the first mode
# passes through this one on its way to the sensor.
description: realistic, series second mode at 1.8 kHz (zeta 0.01, 12.6 dB under the first)
base: realistic
second_mode:
  topology: series      # seen by the sensor, in series with the first mode
  frequency_hz: 1800.0  # a flexure stage's next mode: 1.5-3 kHz, here 3.4x the first (522 Hz)
  damping: 0.01         # the light end of 0.01-0.05 (metal flexures, no added damping):
                        #   its peak is then 12.6 dB under the first mode's (|G1 G2|),
                        #   the harshest of the 12-25 dB range
