# Loop-delay corner: the realistic stage with three samples of loop delay, e.g. an
# oversampling (sigma-delta) ADC's filter group delay plus a transfer and a period of
# computation: the high end of what real digital loops have at 10 kHz.
description: realistic, three samples of loop delay
base: realistic
sensor:
  delay_samples: 3      # the high end of a real loop's delay: 0.5-3 samples
