# Tuning record of pid_ff_10khz.yaml (beside it): pid_ff at 10000 Hz, tuned by
# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective
# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the
# search that found the gains (160 evaluations, 718 s).
law: pid_ff
rate_hz: 10000.0
tuning:
  objective: 38.905111
  stable_on_every_run: true
  per_stage_rmse_pct:
    realistic: 0.2477
    realistic_delay: 0.232191
    realistic_mode2: 0.247658
    realistic_b0_plus10: 0.122644
    realistic_b0_minus10: 0.577257
    realistic_a0_plus10: 0.516692
    realistic_a0_minus10: 0.121173
    realistic_a1_plus10: 0.247691
    realistic_a1_minus10: 0.247675
    realistic_delay_0p5: 0.239861
    realistic_delay_1p5: 0.224688
    realistic_delay_3: 0.203235
    realistic_mode2_series_1p5k: 0.247699
    realistic_mode2_series: 0.247694
    realistic_mode2_series_2p5k: 0.24773
    realistic_payload: 0.247719
    realistic_noise_4nm: 0.247692
  worst_rmse_pct: 0.577257
  corner_bound_pct: 0.4
  step_overshoot_bound_pct: 2.0
  step_settling_bound_s: 0.02
  step_overshoot_pct:
    realistic: 75.3524
    realistic_delay: 77.2442
    realistic_mode2: 69.9031
    realistic_b0_plus10: 92.3
    realistic_b0_minus10: 58.3515
    realistic_a0_plus10: 60.7765
    realistic_a0_minus10: 95.3922
    realistic_a1_plus10: 74.6525
    realistic_a1_minus10: 76.0669
  step_settling_s:
    realistic: 0.077312
    realistic_delay: 0.083432
    realistic_mode2: 0.073516
    realistic_b0_plus10: 0.084937
    realistic_b0_minus10: 0.069782
    realistic_a0_plus10: 0.070197
    realistic_a0_minus10: 0.085465
    realistic_a1_plus10: 0.065915
    realistic_a1_minus10: 0.092635
  delay_margin_bound_samples: null
  delay_margin_samples: null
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
  - realistic_delay_0p5
  - realistic_delay_1p5
  - realistic_delay_3
  - realistic_mode2_series_1p5k
  - realistic_mode2_series
  - realistic_mode2_series_2p5k
  - realistic_payload
  - realistic_noise_4nm
  reference: published complex signal from x(0) = 5.0 um, x'(0) = -2.0 um/s
  window_s:
  - 0.2
  - 2.2
