# Controller parameters: law robust_ntsmc at 10000 Hz, from the measured position alone.
# Gains: tuned by scripts/tune_baselines.py (the record: robust_ntsmc_10khz.tuning.yaml, beside this file).
# Drive limits: the realistic stage's amplifier (u_min, u_max, slew_rate).
# Use: controller --ros-args --params-file config/controller/robust_ntsmc_10khz.yaml
# Written by scripts/tune_baselines.py; the defaults of these parameters
#   (pea_stage.params) are read from it.
/**/controller:
  ros__parameters:
    law: robust_ntsmc
    rate_hz: 10000.0
    u_min: -4.0
    u_max: 20.0
    slew_rate: 10000.0
    robust:
      control_bandwidth_hz: 400.271
      damping: 1.46568
      exponent_n: 0.981934
      error_scale_um: 0.631485
      observer_bandwidth_hz: 697.807
      extended_states: 2
      k1: 1000.0
      k2: 1000.0
      rho3: 8.0
      eta2: 0.2
      b0_scale: 1.23713
      discretisation: dynamic
      delay_samples: 0.0
