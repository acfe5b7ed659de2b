# Tuning record of robust_ntsmc_20khz.yaml (beside it): robust_ntsmc at 20000 Hz, tuned by
# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found the gains (2 evaluations, 37 s).
law: robust_ntsmc
rate_hz: 20000.0
tuning:
  objective: 0.001956
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.001956
    realistic_delay: 0.010966
    realistic_mode2: 0.002034
    realistic_b0_plus10: 0.002029
    realistic_b0_minus10: 0.333458
    realistic_a0_plus10: 0.256779
    realistic_a0_minus10: 0.002055
    realistic_a1_plus10: 0.001953
    realistic_a1_minus10: 0.001941
  worst_rmse_pct: 0.333458
  corner_bound_pct: 0.4
  step_overshoot_bound_pct: 2.0
  step_settling_bound_s: 0.02
  step_overshoot_pct:
    realistic: 0.0233
    realistic_delay: 0.0201
    realistic_mode2: 0.0883
    realistic_b0_plus10: 0.0227
    realistic_b0_minus10: 0.0209
    realistic_a0_plus10: 0.0211
    realistic_a0_minus10: 0.0279
    realistic_a1_plus10: 0.0258
    realistic_a1_minus10: 0.0229
  step_settling_s:
    realistic: 0.006271
    realistic_delay: 0.006484
    realistic_mode2: 0.006797
    realistic_b0_plus10: 0.006294
    realistic_b0_minus10: 0.004789
    realistic_a0_plus10: 0.004907
    realistic_a0_minus10: 0.006019
    realistic_a1_plus10: 0.006276
    realistic_a1_minus10: 0.006263
  delay_margin_bound_samples: 6.0
  delay_margin_samples: 6.2511
  budget: 2
  seed: 7
  global_fraction: 0.5
  start: config/controller/robust_ntsmc_20khz.yaml
  best_index: 0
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
