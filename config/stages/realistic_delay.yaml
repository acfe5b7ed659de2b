# Uncertainty corner: the realistic stage with one sample of sensor delay
# (the measurement available at t_k is the position at t_(k-1)), e.g. an ADC
# conversion or a bus transfer that takes one period.
description: realistic, one sample of sensor delay
base: realistic
sensor:
  delay_samples: 1      # one sample of sensor delay
