# Tuning record of robust_ntsmc_10khz.yaml (beside it): robust_ntsmc at 10000 Hz, tuned by
# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found the gains (160 evaluations, 1983 s).
law: robust_ntsmc
rate_hz: 10000.0
tuning:
  objective: 0.004078
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.004078
    realistic_delay: 0.023278
    realistic_mode2: 0.006275
    realistic_b0_plus10: 0.003846
    realistic_b0_minus10: 0.225908
    realistic_a0_plus10: 0.147695
    realistic_a0_minus10: 0.003834
    realistic_a1_plus10: 0.004085
    realistic_a1_minus10: 0.00411
  worst_rmse_pct: 0.225908
  corner_bound_pct: 0.4
  step_overshoot_bound_pct: 2.0
  step_settling_bound_s: 0.02
  step_overshoot_pct:
    realistic: 0.1411
    realistic_delay: 1.2917
    realistic_mode2: 1.5248
    realistic_b0_plus10: 0.0299
    realistic_b0_minus10: 1.1718
    realistic_a0_plus10: 1.0791
    realistic_a0_minus10: 0.0302
    realistic_a1_plus10: 0.136
    realistic_a1_minus10: 0.1596
  step_settling_s:
    realistic: 0.003209
    realistic_delay: 0.003113
    realistic_mode2: 0.003287
    realistic_b0_plus10: 0.003486
    realistic_b0_minus10: 0.002984
    realistic_a0_plus10: 0.003018
    realistic_a0_minus10: 0.003586
    realistic_a1_plus10: 0.003205
    realistic_a1_minus10: 0.003216
  budget: 160
  seed: 7
  best_index: 147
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
