# Baseline preset: pid_ff at 10000 Hz, tuned by scripts/tune_baselines.py
# (procedure and ranges: docs/baselines.md). 'gains' maps gain names to values
# for pea_stage.core.baselines.make_baseline; 'tuning' records the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found it (160 evaluations, 306 s).
law: pid_ff
rate_hz: 10000.0
gains:
  kp: 0.00116577
  ki: 362.675
  kd: 5.33834e-05
  derivative_cutoff_hz: 1459.17
tuning:
  objective: 0.012162
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.012162
    realistic_delay: 0.012578
    realistic_mode2: 0.012366
    realistic_b0_plus10: 0.006404
    realistic_b0_minus10: 0.306616
    realistic_a0_plus10: 0.229461
    realistic_a0_minus10: 0.006345
    realistic_a1_plus10: 0.012161
    realistic_a1_minus10: 0.012142
  worst_rmse_pct: 0.306616
  corner_bound_pct: 0.4
  budget: 160
  seed: 7
  best_index: 155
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
