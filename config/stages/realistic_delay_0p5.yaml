# Loop-delay corner: the realistic stage with half a sample of sensor delay, e.g. an
# ADC that converts in the middle of the period, or a computation that takes half a
# period before the command reaches the DAC (the loop sees one delay either way).
# The half sample is a first-order Thiran all-pass (unit gain, phase delay 0.5 at
# low frequency; see pea_stage.core.stage.parts.thiran_split).
description: realistic, half a sample of loop delay (Thiran all-pass)
base: realistic
sensor:
  delay_samples: 0.5    # the low end of a real loop's delay: 0.5-3 samples
