# Drive-gain corner: the realistic stage with an input gain 30 % under the model's,
# e.g. a piezo stack that has lost stroke with age or temperature, an amplifier gain
# off its data sheet, or a stack driven at low field where its d33 is lower. The
# static gain falls with it (b0/a0 x 0.7), the mode stays at 522 Hz.
description: realistic, drive gain 30 % under the model's (plant b0 x 0.70)
base: realistic
model_error:
  b0: 0.70              # 30 % less displacement per volt than the model assumes
