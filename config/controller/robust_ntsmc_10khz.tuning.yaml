# Tuning record of robust_ntsmc_10khz.yaml (beside it): robust_ntsmc at 10000 Hz, tuned by
# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found the gains (160 evaluations, 1298 s).
law: robust_ntsmc
rate_hz: 10000.0
tuning:
  objective: 0.004614
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.004614
    realistic_delay: 0.023764
    realistic_mode2: 0.004745
    realistic_b0_plus10: 0.004726
    realistic_b0_minus10: 0.338569
    realistic_a0_plus10: 0.263185
    realistic_a0_minus10: 0.004782
    realistic_a1_plus10: 0.004565
    realistic_a1_minus10: 0.004604
  worst_rmse_pct: 0.338569
  corner_bound_pct: 0.4
  step_overshoot_bound_pct: 2.0
  step_settling_bound_s: 0.02
  step_overshoot_pct:
    realistic: 0.027
    realistic_delay: 0.0322
    realistic_mode2: 0.1289
    realistic_b0_plus10: 0.032
    realistic_b0_minus10: 0.0254
    realistic_a0_plus10: 0.0227
    realistic_a0_minus10: 0.0386
    realistic_a1_plus10: 0.0242
    realistic_a1_minus10: 0.0254
  step_settling_s:
    realistic: 0.007124
    realistic_delay: 0.007505
    realistic_mode2: 0.007321
    realistic_b0_plus10: 0.007831
    realistic_b0_minus10: 0.005466
    realistic_a0_plus10: 0.005563
    realistic_a0_minus10: 0.008034
    realistic_a1_plus10: 0.007133
    realistic_a1_minus10: 0.007111
  delay_margin_bound_samples: 3.0
  delay_margin_samples: 3.0453
  budget: 160
  seed: 7
  best_index: 157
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
