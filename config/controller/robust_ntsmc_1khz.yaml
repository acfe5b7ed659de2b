# Controller parameters: law robust_ntsmc at 1000 Hz, from the measured position alone.
# Gains: tuned by scripts/tune_baselines.py (the record: robust_ntsmc_1khz.tuning.yaml, beside this file).
# Drive limits: the realistic stage's amplifier (u_min, u_max, slew_rate).
# Use: controller --ros-args --params-file config/controller/robust_ntsmc_1khz.yaml
# Written by scripts/tune_baselines.py.
/**/controller:
  ros__parameters:
    law: robust_ntsmc
    rate_hz: 1000.0
    u_min: -4.0
    u_max: 20.0
    slew_rate: 10000.0
    robust:
      control_bandwidth_hz: 98.6655
      damping: 1.10004
      exponent_n: 0.673976
      error_scale_um: 0.818958
      observer_bandwidth_hz: 32.3213
      extended_states: 2
      k1: 0.0
      k2: 0.0
      rho3: 8.0
      eta2: 0.2
      b0_scale: 0.891771
      discretisation: quasi_static
      delay_samples: 0.0
      notch_hz: 0.0
      notch_damping: 0.3
      nyquist_zero: true
      gain_adaptation_s: 0.0
