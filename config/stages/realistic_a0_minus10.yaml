# Uncertainty corner: the realistic stage with the plant's a0 - 10 %.
# The controller keeps the nominal model; only the plant changes.
description: realistic, plant a0 x 0.90 (the controller does not know)
base: realistic
model_error:
  a0: 0.90   # a0 - 10 %
