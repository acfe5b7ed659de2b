# Tuning record of irc_pi_1khz.yaml (beside it): irc_pi at 1000 Hz, tuned by
# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found the gains (160 evaluations, 125 s).
law: irc_pi
rate_hz: 1000.0
tuning:
  objective: 7.113071
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.227428
    realistic_delay: 0.197028
    realistic_mode2: 0.230353
    realistic_b0_plus10: 0.184994
    realistic_b0_minus10: 0.470683
    realistic_a0_plus10: 0.410843
    realistic_a0_minus10: 0.183417
    realistic_a1_plus10: 0.227408
    realistic_a1_minus10: 0.227331
  worst_rmse_pct: 0.470683
  corner_bound_pct: 0.4
  step_overshoot_bound_pct: 2.0
  step_settling_bound_s: 0.02
  step_overshoot_pct:
    realistic: 11.3134
    realistic_delay: 20.7688
    realistic_mode2: 11.249
    realistic_b0_plus10: 14.9811
    realistic_b0_minus10: 9.0089
    realistic_a0_plus10: 13.5598
    realistic_a0_minus10: 18.4713
    realistic_a1_plus10: 10.9007
    realistic_a1_minus10: 11.6859
  step_settling_s:
    realistic: 0.039287
    realistic_delay: 0.037668
    realistic_mode2: 0.039304
    realistic_b0_plus10: 0.041124
    realistic_b0_minus10: 0.039134
    realistic_a0_plus10: 0.039243
    realistic_a0_minus10: 0.038561
    realistic_a1_plus10: 0.039209
    realistic_a1_minus10: 0.041158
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
  reference: published complex signal from x(0) = 5.0 um, x'(0) = -2.0 um/s
  window_s:
  - 0.2
  - 2.2
