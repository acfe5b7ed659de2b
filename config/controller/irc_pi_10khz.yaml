# Controller parameters: law irc_pi at 10000 Hz, from the measured position alone.
# Gains: tuned by scripts/tune_baselines.py (the record: irc_pi_10khz.tuning.yaml, beside this file).
# Drive limits: the realistic stage's amplifier (u_min, u_max, slew_rate).
# Use: controller --ros-args --params-file config/controller/irc_pi_10khz.yaml
# Written by scripts/tune_baselines.py; the defaults of these parameters
#   (pea_stage.params) are read from it.
/**/controller:
  ros__parameters:
    law: irc_pi
    rate_hz: 10000.0
    u_min: -4.0
    u_max: 20.0
    slew_rate: 10000.0
    irc_pi:
      irc_gain: 355.242
      feedthrough: 6.92726
      kp: 1.40891
      ki: 568.438
