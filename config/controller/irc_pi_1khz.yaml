# Controller parameters: law irc_pi at 1000 Hz, from the measured position alone.
# Gains: tuned by scripts/tune_baselines.py (the record: irc_pi_1khz.tuning.yaml, beside this file).
# Drive limits: the realistic stage's amplifier (u_min, u_max, slew_rate).
# Use: controller --ros-args --params-file config/controller/irc_pi_1khz.yaml
# Written by scripts/tune_baselines.py.
/**/controller:
  ros__parameters:
    law: irc_pi
    rate_hz: 1000.0
    u_min: -4.0
    u_max: 20.0
    slew_rate: 10000.0
    irc_pi:
      irc_gain: 5.36897
      feedthrough: 28.3074
      kp: 2.37562
      ki: 185.478
