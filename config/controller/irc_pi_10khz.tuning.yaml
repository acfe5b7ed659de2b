# Tuning record of irc_pi_10khz.yaml (beside it): irc_pi at 10000 Hz, tuned by
# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found the gains (160 evaluations, 684 s).
law: irc_pi
rate_hz: 10000.0
tuning:
  objective: 4.045281
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.198531
    realistic_delay: 0.183741
    realistic_mode2: 0.198532
    realistic_b0_plus10: 0.10237
    realistic_b0_minus10: 0.503093
    realistic_a0_plus10: 0.440633
    realistic_a0_minus10: 0.10111
    realistic_a1_plus10: 0.198539
    realistic_a1_minus10: 0.198499
    realistic_delay_0p5: 0.191002
    realistic_delay_1p5: 0.176679
    realistic_delay_3: 0.157381
    realistic_mode2_series_1p5k: 0.198556
    realistic_mode2_series: 0.198532
    realistic_mode2_series_2p5k: 0.198542
    realistic_payload: 0.198585
    realistic_noise_4nm: 0.198556
  worst_rmse_pct: 0.503093
  corner_bound_pct: 0.4
  step_overshoot_bound_pct: 2.0
  step_settling_bound_s: 0.02
  step_overshoot_pct:
    realistic: 4.7862
    realistic_delay: 5.6467
    realistic_mode2: 4.7876
    realistic_b0_plus10: 17.675
    realistic_b0_minus10: 0.2576
    realistic_a0_plus10: 0.257
    realistic_a0_minus10: 19.7001
    realistic_a1_plus10: 4.6352
    realistic_a1_minus10: 4.959
  step_settling_s:
    realistic: 0.005916
    realistic_delay: 0.009404
    realistic_mode2: 0.005918
    realistic_b0_plus10: 0.012247
    realistic_b0_minus10: 0.011042
    realistic_a0_plus10: 0.010431
    realistic_a0_minus10: 0.012426
    realistic_a1_plus10: 0.005907
    realistic_a1_minus10: 0.005922
  delay_margin_bound_samples: null
  delay_margin_samples: null
  budget: 160
  seed: 7
  best_index: 137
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
