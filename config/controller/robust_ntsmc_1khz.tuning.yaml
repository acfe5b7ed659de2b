# Tuning record of robust_ntsmc_1khz.yaml (beside it): robust_ntsmc at 1000 Hz, tuned by
# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found the gains (160 evaluations, 61 s).
law: robust_ntsmc
rate_hz: 1000.0
tuning:
  objective: 0.949833
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.130867
    realistic_delay: 0.215915
    realistic_mode2: 0.134003
    realistic_b0_plus10: 0.189639
    realistic_b0_minus10: 0.446031
    realistic_a0_plus10: 0.376038
    realistic_a0_minus10: 0.243176
    realistic_a1_plus10: 0.130799
    realistic_a1_minus10: 0.130772
  worst_rmse_pct: 0.446031
  corner_bound_pct: 0.4
  step_overshoot_bound_pct: 2.0
  step_settling_bound_s: 0.02
  step_overshoot_pct:
    realistic: 0.1599
    realistic_delay: 4.3426
    realistic_mode2: 0.1953
    realistic_b0_plus10: 3.6007
    realistic_b0_minus10: 0.1048
    realistic_a0_plus10: 0.1057
    realistic_a0_minus10: 4.4613
    realistic_a1_plus10: 0.1337
    realistic_a1_minus10: 0.2056
  step_settling_s:
    realistic: 0.009599
    realistic_delay: 0.018824
    realistic_mode2: 0.009871
    realistic_b0_plus10: 0.016261
    realistic_b0_minus10: 0.024231
    realistic_a0_plus10: 0.023383
    realistic_a0_minus10: 0.02007
    realistic_a1_plus10: 0.009615
    realistic_a1_minus10: 0.009617
  budget: 160
  seed: 7
  best_index: 156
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
