# Controller parameters: law pid_ff at 10000 Hz, from the measured position alone.
# Gains: tuned by scripts/tune_baselines.py (the record: pid_ff_10khz.tuning.yaml, beside this file).
# Drive limits: the realistic stage's amplifier (u_min, u_max, slew_rate).
# Use: controller --ros-args --params-file config/controller/pid_ff_10khz.yaml
# Written by scripts/tune_baselines.py; the defaults of these parameters
#   (pea_stage.params) are read from it.
/**/controller:
  ros__parameters:
    law: pid_ff
    rate_hz: 10000.0
    u_min: -4.0
    u_max: 20.0
    slew_rate: 10000.0
    pid_ff:
      kp: 0.00100755
      ki: 17.2231
      kd: 1.26975e-06
      derivative_cutoff_hz: 173.674
