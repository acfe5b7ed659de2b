# Payload corner: the realistic stage carrying a payload the controller's model does
# not know. A mass m -> m / 0.75 (a payload of a third of the moving mass) divides
# both the stiffness term a0 = k/m and the input gain b0 = (force per volt)/m by the
# same factor: the static gain b0/a0 is unchanged, the first mode falls from 522 to
# 452 Hz and the loop's high-frequency gain b0 falls by 25 %.
description: realistic, payload (plant a0 and b0 x 0.75, the controller does not know)
base: realistic
model_error:
  a0: 0.75              # k/m with m / 0.75
  b0: 0.75              # (force per volt)/m with m / 0.75, together with a0
                        # a1 = c/m is kept, so that this corner moves a0 and b0 only;
                        #   the mode's damping ratio thereby rises from 0.028 to 0.032
