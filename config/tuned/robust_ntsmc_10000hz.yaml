# Controller parameters: law robust_ntsmc at 10000 Hz, from the measured position alone.
# Gains: tune (optuna TPE, 100 trials, seed 7) on 32 plants around realistic (seed 1): objective 0.034819 at trial 78, start 0.409372 (config/robust/robust_ntsmc_10000hz.yaml (over the built-in ROBUST_10KHZ)).
# Drive limits: the realistic stage's amplifier (u_min, u_max, slew_rate).
# Use: controller --ros-args --params-file config/tuned/robust_ntsmc_10000hz.yaml
# Written by tune robust_ntsmc --budget 100 --plants 32 --evaluate 200 --out config/tuned/robust_ntsmc_10000hz.yaml --force.
/**/controller:
  ros__parameters:
    law: robust_ntsmc
    rate_hz: 10000.0
    u_min: -4.0
    u_max: 20.0
    slew_rate: 10000.0
    robust:
      control_bandwidth_hz: 293.0345437029201
      damping: 1.643510775751265
      exponent_n: 0.7285632731289375
      error_scale_um: 0.08009485179096308
      observer_bandwidth_hz: 814.2919496466366
      extended_states: 2
      k1: 1000.0
      k2: 1000.0
      rho3: 8.0
      eta2: 0.2
      b0_scale: 0.7644121134959234
      discretisation: dynamic
