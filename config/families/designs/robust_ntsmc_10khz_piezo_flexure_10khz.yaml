# Controller parameters: law robust_ntsmc at 10000 Hz, from the measured position alone.
# Gains: tune (optuna TPE, 40 trials, seed 7) on 32 plants of the family piezo_flexure_10khz (seed 1; p95 + 0.2 x worst, delay margin >= 4.2 samples on realistic): objective 1.10167 at trial 37, start 2.48549 (config/controller/robust_ntsmc_10khz.yaml with notch_hz=1900 notch_damping=1 control_bandwidth_hz=200 observer_bandwidth_hz=250 b0_scale=1.5).
# Drive limits: the realistic stage's amplifier (u_min, u_max, slew_rate).
# Use: controller --ros-args --params-file config/families/designs/robust_ntsmc_10khz_piezo_flexure_10khz.yaml
# Written by tune robust_ntsmc --family piezo_flexure_10khz --plants 32 --plant-seed 1 --budget 40 --seed 7 --worst-weight 0.2 --delay-margin-bound 4.2 --margin-stage realistic --blind-notch --start-set notch_hz=1900 notch_damping=1 control_bandwidth_hz=200 observer_bandwidth_hz=250 b0_scale=1.5 --workers 2 --evaluate 0 --out config/families/designs/robust_ntsmc_10khz_piezo_flexure_10khz.yaml --force.
/**/controller:
  ros__parameters:
    law: robust_ntsmc
    rate_hz: 10000.0
    u_min: -4.0
    u_max: 20.0
    slew_rate: 10000.0
    robust:
      control_bandwidth_hz: 77.2771387619221
      damping: 2.1852136443398478
      exponent_n: 0.9307823363333773
      error_scale_um: 0.13354615089173064
      observer_bandwidth_hz: 319.5589273794289
      extended_states: 2
      k1: 1000.0
      k2: 1000.0
      rho3: 8.0
      eta2: 0.2
      b0_scale: 1.631819421463452
      discretisation: dynamic
      delay_samples: 0.0
      notch_hz: 2097.249874575035
      notch_damping: 0.5901138718071284
      nyquist_zero: false
      gain_adaptation_s: 0.25
