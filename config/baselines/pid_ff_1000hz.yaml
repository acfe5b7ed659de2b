# Baseline preset: pid_ff at 1000 Hz, tuned by scripts/tune_baselines.py
# (procedure and ranges: docs/baselines.md). 'gains' maps gain names to values
# for pea_stage.core.baselines.make_baseline; 'tuning' records the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found it (160 evaluations, 28 s).
law: pid_ff
rate_hz: 1000.0
gains:
  kp: 0.00101144
  ki: 15.8732
  kd: 1.04474e-08
  derivative_cutoff_hz: 167.222
tuning:
  objective: 3.901833
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.273234
    realistic_delay: 0.166743
    realistic_mode2: 0.27615
    realistic_b0_plus10: 0.14182
    realistic_b0_minus10: 0.611395
    realistic_a0_plus10: 0.551465
    realistic_a0_minus10: 0.35717
    realistic_a1_plus10: 0.27316
    realistic_a1_minus10: 0.273158
  worst_rmse_pct: 0.611395
  corner_bound_pct: 0.4
  budget: 160
  seed: 7
  best_index: 142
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
