# Tuning record of robust_ntsmc_1khz.yaml (beside it): robust_ntsmc at 1000 Hz, tuned by
# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found the gains (160 evaluations, 61 s).
law: robust_ntsmc
rate_hz: 1000.0
tuning:
  objective: 0.078951
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.063546
    realistic_delay: 0.225134
    realistic_mode2: 0.06489
    realistic_b0_plus10: 0.114187
    realistic_b0_minus10: 0.361832
    realistic_a0_plus10: 0.28648
    realistic_a0_minus10: 0.121304
    realistic_a1_plus10: 0.063605
    realistic_a1_minus10: 0.063466
  worst_rmse_pct: 0.361832
  corner_bound_pct: 0.4
  step_overshoot_bound_pct: 2.0
  step_settling_bound_s: 0.02
  step_overshoot_pct:
    realistic: 0.0598
    realistic_delay: 1.9125
    realistic_mode2: 0.0661
    realistic_b0_plus10: 0.0801
    realistic_b0_minus10: 0.059
    realistic_a0_plus10: 0.0581
    realistic_a0_minus10: 0.0785
    realistic_a1_plus10: 0.0707
    realistic_a1_minus10: 0.0798
  step_settling_s:
    realistic: 0.018894
    realistic_delay: 0.00853
    realistic_mode2: 0.016852
    realistic_b0_plus10: 0.016067
    realistic_b0_minus10: 0.021684
    realistic_a0_plus10: 0.021396
    realistic_a0_minus10: 0.015078
    realistic_a1_plus10: 0.019009
    realistic_a1_minus10: 0.018786
  delay_margin_bound_samples: 6.0
  delay_margin_samples: 6.3476
  budget: 160
  seed: 7
  best_index: 132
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
