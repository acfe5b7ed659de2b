# Baseline preset: irc_pi at 1000 Hz, tuned by scripts/tune_baselines.py
# (procedure and ranges: docs/baselines.md). 'gains' maps gain names to values
# for pea_stage.core.baselines.make_baseline; 'tuning' records the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found it (160 evaluations, 31 s).
law: irc_pi
rate_hz: 1000.0
gains:
  irc_gain: 66.2647
  feedthrough: 8.66711
  kp: 5.0179
  ki: 3284.96
tuning:
  objective: 0.023141
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.023141
    realistic_delay: 0.20253
    realistic_mode2: 0.023254
    realistic_b0_plus10: 0.016136
    realistic_b0_minus10: 0.330076
    realistic_a0_plus10: 0.255742
    realistic_a0_minus10: 0.016204
    realistic_a1_plus10: 0.023247
    realistic_a1_minus10: 0.023239
  worst_rmse_pct: 0.330076
  corner_bound_pct: 0.4
  budget: 160
  seed: 7
  best_index: 124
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
