# Tuning record of robust_ntsmc_20khz.yaml (beside it): robust_ntsmc at 20000 Hz, tuned by
# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found the gains (120 evaluations, 2056 s).
law: robust_ntsmc
rate_hz: 20000.0
tuning:
  objective: 0.002174
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.002174
    realistic_delay: 0.011202
    realistic_mode2: 0.002311
    realistic_b0_plus10: 0.002344
    realistic_b0_minus10: 0.33204
    realistic_a0_plus10: 0.25456
    realistic_a0_minus10: 0.002334
    realistic_a1_plus10: 0.002213
    realistic_a1_minus10: 0.002193
  worst_rmse_pct: 0.33204
  corner_bound_pct: 0.4
  step_overshoot_bound_pct: 2.0
  step_settling_bound_s: 0.02
  step_overshoot_pct:
    realistic: 0.0197
    realistic_delay: 0.0205
    realistic_mode2: 0.0252
    realistic_b0_plus10: 0.0211
    realistic_b0_minus10: 0.0221
    realistic_a0_plus10: 0.0231
    realistic_a0_minus10: 0.0222
    realistic_a1_plus10: 0.0212
    realistic_a1_minus10: 0.0244
  step_settling_s:
    realistic: 0.007048
    realistic_delay: 0.007203
    realistic_mode2: 0.007296
    realistic_b0_plus10: 0.007538
    realistic_b0_minus10: 0.005479
    realistic_a0_plus10: 0.005613
    realistic_a0_minus10: 0.007776
    realistic_a1_plus10: 0.007057
    realistic_a1_minus10: 0.007046
  delay_margin_bound_samples: 6.0
  delay_margin_samples: 6.0687
  budget: 120
  seed: 7
  global_fraction: 0.2
  start: config/controller/robust_ntsmc_10khz.yaml
  best_index: 113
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
  reference: published complex signal from x(0) = 5.0 um, x'(0) = -2.0 um/s
  window_s:
  - 0.2
  - 2.2
