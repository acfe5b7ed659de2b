# Controller parameters: law pid_ff at 1000 Hz, from the measured position alone.
# Gains: tuned by scripts/tune_baselines.py (the record: pid_ff_1khz.tuning.yaml, beside this file).
# Drive limits: the realistic stage's amplifier (u_min, u_max, slew_rate).
# Use: controller --ros-args --params-file config/controller/pid_ff_1khz.yaml
# Written by scripts/tune_baselines.py.
/**/controller:
  ros__parameters:
    law: pid_ff
    rate_hz: 1000.0
    u_min: -4.0
    u_max: 20.0
    slew_rate: 10000.0
    pid_ff:
      kp: 0.00100378
      ki: 12.7927
      kd: 1.61327e-08
      derivative_cutoff_hz: 167.077
