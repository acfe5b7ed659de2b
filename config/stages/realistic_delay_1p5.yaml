# Loop-delay corner: the realistic stage with 1.5 samples of loop delay, e.g. one
# sample of ADC conversion or bus transfer plus half a period of computation before
# the DAC. One whole sample in the delay line, the half in a first-order Thiran
# all-pass (see pea_stage.core.stage.parts.thiran_split).
description: realistic, 1.5 samples of loop delay (delay line + Thiran all-pass)
base: realistic
sensor:
  delay_samples: 1.5    # a common real loop: converter + transfer + computation
