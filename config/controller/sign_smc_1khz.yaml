# Controller parameters: law sign_smc at 1000 Hz, from the measured position alone.
# Gains: tuned by scripts/tune_baselines.py (the record: sign_smc_1khz.tuning.yaml, beside this file);
#   no candidate was stable on every tuning run: the hand design is kept.
# Drive limits: the realistic stage's amplifier (u_min, u_max, slew_rate).
# Use: controller --ros-args --params-file config/controller/sign_smc_1khz.yaml
# Written by scripts/tune_baselines.py.
/**/controller:
  ros__parameters:
    law: sign_smc
    rate_hz: 1000.0
    u_min: -4.0
    u_max: 20.0
    slew_rate: 10000.0
    sign_smc:
      lam: 10.0
      k_switch: 0.2
      observer_bandwidth_hz: 50.0
