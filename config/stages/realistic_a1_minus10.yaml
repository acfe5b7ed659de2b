# Uncertainty corner: the realistic stage with the plant's a1 - 10 %.
# The controller keeps the nominal model; only the plant changes.
description: realistic, plant a1 x 0.90 (the controller does not know)
base: realistic
model_error:
  a1: 0.90   # a1 - 10 %
