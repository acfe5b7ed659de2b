# Drive-gain corner: the realistic stage with an input gain 30 % under the model's,
# e.g. a piezo stack that has lost stroke with age or temperature, an amplifier gain
# off its data sheet, or a stack driven at low field where its d33 is lower. The
# static gain falls with it (b0/a0 x 0.7), the mode stays at 522 Hz.
description: realistic, drive gain 30 % under the model's (plant b0 x 0.70)
base: realistic
model_error:
  b0: 0.70              # 30 % less displacement per volt than the model assumes
# The stroke falls with the gain: -4 V gives -15.3 um static (-21.8 um on realistic),
# and less once the hysteresis loop is open (the robust law needs -3.97 V for -12 um
# on the complex signal). The published complex signal (down to -19 um) leaves this
# stage's stroke: every law sits at -4 V for 7 % of it (RMSE 2.4-2.7 %). A user keeps
# the motion inside the travel, so the benchmark moves its references up into it
# (the complex signal by 8 um, to -11 ... 27 um).
travel_um: [-11.0, 70.0]  # 70 um: 76.4 um static at 20 V, less the loop's width
