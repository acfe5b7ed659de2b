# Uncertainty corner: the realistic stage with the plant's a1 + 10 %.
# The controller keeps the nominal model; only the plant changes.
description: realistic, plant a1 x 1.10 (the controller does not know)
base: realistic
model_error:
  a1: 1.10   # a1 + 10 %
