# Tuning record of irc_pi_1khz.yaml (beside it): irc_pi at 1000 Hz, tuned by
# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found the gains (160 evaluations, 145 s).
law: irc_pi
rate_hz: 1000.0
tuning:
  objective: 8.372562
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.245644
    realistic_delay: 0.198132
    realistic_mode2: 0.248987
    realistic_b0_plus10: 0.192758
    realistic_b0_minus10: 0.499189
    realistic_a0_plus10: 0.44047
    realistic_a0_minus10: 0.191047
    realistic_a1_plus10: 0.245589
    realistic_a1_minus10: 0.245592
    realistic_delay_0p5: 0.200584
    realistic_delay_1p5: 0.239707
    realistic_delay_3: 0.477637
    realistic_mode2_series_1p5k: 0.245583
    realistic_mode2_series: 0.245568
    realistic_mode2_series_2p5k: 0.245567
    realistic_payload: 0.24561
    realistic_noise_4nm: 0.2457
  worst_rmse_pct: 0.499189
  corner_bound_pct: 0.4
  step_overshoot_bound_pct: 2.0
  step_settling_bound_s: 0.02
  step_overshoot_pct:
    realistic: 11.2696
    realistic_delay: 20.6805
    realistic_mode2: 10.9536
    realistic_b0_plus10: 15.2923
    realistic_b0_minus10: 7.6279
    realistic_a0_plus10: 12.506
    realistic_a0_minus10: 18.8368
    realistic_a1_plus10: 10.8641
    realistic_a1_minus10: 11.683
  step_settling_s:
    realistic: 0.039216
    realistic_delay: 0.039025
    realistic_mode2: 0.039271
    realistic_b0_plus10: 0.041168
    realistic_b0_minus10: 0.037017
    realistic_a0_plus10: 0.039066
    realistic_a0_minus10: 0.038666
    realistic_a1_plus10: 0.039097
    realistic_a1_minus10: 0.041127
  delay_margin_bound_samples: null
  delay_margin_samples: null
  budget: 160
  seed: 7
  best_index: 153
  stages:
  - realistic
  - realistic_delay
  - realistic_mode2
  - realistic_b0_plus10
  - realistic_b0_minus10
  - realistic_a0_plus10
  - realistic_a0_minus10
  - realistic_a1_plus10
  - realistic_a1_minus10
  - realistic_delay_0p5
  - realistic_delay_1p5
  - realistic_delay_3
  - realistic_mode2_series_1p5k
  - realistic_mode2_series
  - realistic_mode2_series_2p5k
  - realistic_payload
  - realistic_noise_4nm
  reference: published complex signal from x(0) = 5.0 um, x'(0) = -2.0 um/s
  window_s:
  - 0.2
  - 2.2
