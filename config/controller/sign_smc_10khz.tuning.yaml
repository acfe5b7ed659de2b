# Tuning record of sign_smc_10khz.yaml (beside it): sign_smc at 10000 Hz, tuned by
# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found the gains (160 evaluations, 480 s).
law: sign_smc
rate_hz: 10000.0
tuning:
  objective: 235.586476
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 3.34575
    realistic_delay: 2.909565
    realistic_mode2: 3.422257
    realistic_b0_plus10: 1.707096
    realistic_b0_minus10: 4.997347
    realistic_a0_plus10: 4.705713
    realistic_a0_minus10: 1.784405
    realistic_a1_plus10: 3.306485
    realistic_a1_minus10: 3.348468
  worst_rmse_pct: 4.997347
  corner_bound_pct: 0.4
  budget: 160
  seed: 7
  best_index: 158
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
