# Controller parameters: law sign_smc at 10000 Hz, from the measured position alone.
# Gains: tuned by scripts/tune_baselines.py (the record: sign_smc_10khz.tuning.yaml, beside this file).
# Drive limits: the realistic stage's amplifier (u_min, u_max, slew_rate).
# Use: controller --ros-args --params-file config/controller/sign_smc_10khz.yaml
# Written by scripts/tune_baselines.py; the defaults of these parameters
#   (pea_stage.params) are read from it.
/**/controller:
  ros__parameters:
    law: sign_smc
    rate_hz: 10000.0
    u_min: -4.0
    u_max: 20.0
    slew_rate: 10000.0
    sign_smc:
      lam: 6260.29
      k_switch: 0.656046
      observer_bandwidth_hz: 248.688
