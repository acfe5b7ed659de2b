# Controller parameters: law robust_ntsmc at 20000 Hz, from the measured position alone.
# Gains: tuned by scripts/tune_baselines.py (the record: robust_ntsmc_20khz.tuning.yaml, beside this file).
# Drive limits: the realistic stage's amplifier (u_min, u_max, slew_rate).
# Use: controller --ros-args --params-file config/controller/robust_ntsmc_20khz.yaml
# Written by scripts/tune_baselines.py.
/**/controller:
  ros__parameters:
    law: robust_ntsmc
    rate_hz: 20000.0
    u_min: -4.0
    u_max: 20.0
    slew_rate: 10000.0
    robust:
      control_bandwidth_hz: 382.084
      damping: 1.79426
      exponent_n: 0.999314
      error_scale_um: 0.125136
      observer_bandwidth_hz: 415.0
      extended_states: 2
      k1: 250.0
      k2: 250.0
      rho3: 8.0
      eta2: 0.2
      b0_scale: 0.848363
      discretisation: dynamic
      delay_samples: 0.0
      notch_hz: 0.0
      notch_damping: 0.3
      nyquist_zero: false
      gain_adaptation_s: 0.25
