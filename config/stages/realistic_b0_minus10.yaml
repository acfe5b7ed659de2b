# Uncertainty corner: the realistic stage with the plant's b0 - 10 %.
# The controller keeps the nominal model; only the plant changes.
description: realistic, plant b0 x 0.90 (the controller does not know)
base: realistic
model_error:
  b0: 0.90   # b0 - 10 %
