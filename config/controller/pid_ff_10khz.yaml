# Controller parameters: law pid_ff at 10000 Hz, from the measured position alone.
# Gains: config/baselines/pid_ff_10000hz.yaml (scripts/tune_baselines.py).
# Drive limits: the realistic stage's amplifier (u_min, u_max, slew_rate).
# Use: controller --ros-args --params-file config/controller/pid_ff_10khz.yaml
# Written by python -m pea_stage.tools.controller_params: do not edit.
/**/controller:
  ros__parameters:
    law: pid_ff
    rate_hz: 10000.0
    u_min: -4.0
    u_max: 20.0
    slew_rate: 10000.0
    pid_ff:
      kp: 0.00138042
      ki: 52.0871
      kd: 6.34323e-05
      derivative_cutoff_hz: 3070.93
