# Tuning record of sign_smc_1khz.yaml (beside it): sign_smc at 1000 Hz, tuned by
# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found the gains (160 evaluations, 6 s).
law: sign_smc
rate_hz: 1000.0
tuning:
  objective: 1088.888889
  stable_on_every_run: false
  per_stage_rmse_pct:
    realistic: 4.915621
  worst_rmse_pct: 4.915621
  corner_bound_pct: 0.4
  budget: 160
  seed: 7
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
