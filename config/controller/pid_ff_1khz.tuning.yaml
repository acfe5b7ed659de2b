# Tuning record of pid_ff_1khz.yaml (beside it): pid_ff at 1000 Hz, tuned by
# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found the gains (160 evaluations, 96 s).
law: pid_ff
rate_hz: 1000.0
tuning:
  objective: 43.418002
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.335264
    realistic_delay: 0.216441
    realistic_mode2: 0.338952
    realistic_b0_plus10: 0.174225
    realistic_b0_minus10: 0.709624
    realistic_a0_plus10: 0.649772
    realistic_a0_minus10: 0.172685
    realistic_a1_plus10: 0.335289
    realistic_a1_minus10: 0.33519
    realistic_delay_0p5: 0.265391
    realistic_delay_1p5: 0.204639
    realistic_delay_3: 0.375002
    realistic_mode2_series_1p5k: 0.335266
    realistic_mode2_series: 0.335224
    realistic_mode2_series_2p5k: 0.335225
    realistic_payload: 0.335362
    realistic_noise_4nm: 0.335488
  worst_rmse_pct: 0.709624
  corner_bound_pct: 0.4
  step_overshoot_bound_pct: 2.0
  step_settling_bound_s: 0.02
  step_overshoot_pct:
    realistic: 80.7888
    realistic_delay: 80.4225
    realistic_mode2: 75.8647
    realistic_b0_plus10: 99.0643
    realistic_b0_minus10: 62.6169
    realistic_a0_plus10: 65.617
    realistic_a0_minus10: 96.3165
    realistic_a1_plus10: 79.6875
    realistic_a1_minus10: 83.0516
  step_settling_s:
    realistic: 0.061114
    realistic_delay: 0.028303
    realistic_mode2: 0.059445
    realistic_b0_plus10: 0.08
    realistic_b0_minus10: 0.058081
    realistic_a0_plus10: 0.058082
    realistic_a0_minus10: 0.137312
    realistic_a1_plus10: 0.059053
    realistic_a1_minus10: 0.082065
  delay_margin_bound_samples: null
  delay_margin_samples: null
  budget: 160
  seed: 7
  best_index: 150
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
