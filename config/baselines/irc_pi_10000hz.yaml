# Baseline preset: irc_pi at 10000 Hz, tuned by scripts/tune_baselines.py
# (procedure and ranges: docs/baselines.md). 'gains' maps gain names to values
# for pea_stage.core.baselines.make_baseline; 'tuning' records the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found it (160 evaluations, 367 s).
law: irc_pi
rate_hz: 10000.0
gains:
  irc_gain: 11.0088
  feedthrough: 33.9278
  kp: 0.0195799
  ki: 4760.88
tuning:
  objective: 0.007622
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.007622
    realistic_delay: 0.0167
    realistic_mode2: 0.007608
    realistic_b0_plus10: 0.005851
    realistic_b0_minus10: 0.340292
    realistic_a0_plus10: 0.263441
    realistic_a0_minus10: 0.006034
    realistic_a1_plus10: 0.007641
    realistic_a1_minus10: 0.00768
  worst_rmse_pct: 0.340292
  corner_bound_pct: 0.4
  budget: 160
  seed: 7
  best_index: 113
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
