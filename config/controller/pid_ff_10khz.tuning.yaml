# Tuning record of pid_ff_10khz.yaml (beside it): pid_ff at 10000 Hz, tuned by
# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found the gains (160 evaluations, 885 s).
law: pid_ff
rate_hz: 10000.0
tuning:
  objective: 4.953843
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.08591
    realistic_delay: 0.071408
    realistic_mode2: 0.087407
    realistic_b0_plus10: 0.048589
    realistic_b0_minus10: 0.263173
    realistic_a0_plus10: 0.203723
    realistic_a0_minus10: 0.048124
    realistic_a1_plus10: 0.085847
    realistic_a1_minus10: 0.085944
  worst_rmse_pct: 0.263173
  corner_bound_pct: 0.4
  step_overshoot_bound_pct: 2.0
  step_settling_bound_s: 0.02
  step_overshoot_pct:
    realistic: 11.0248
    realistic_delay: 19.9071
    realistic_mode2: 17.348
    realistic_b0_plus10: 16.3836
    realistic_b0_minus10: 5.0324
    realistic_a0_plus10: 3.0226
    realistic_a0_minus10: 20.5907
    realistic_a1_plus10: 10.7824
    realistic_a1_minus10: 11.2671
  step_settling_s:
    realistic: 0.005984
    realistic_delay: 0.010215
    realistic_mode2: 0.0187
    realistic_b0_plus10: 0.008721
    realistic_b0_minus10: 0.003203
    realistic_a0_plus10: 0.002182
    realistic_a0_minus10: 0.008887
    realistic_a1_plus10: 0.005973
    realistic_a1_minus10: 0.005993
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
