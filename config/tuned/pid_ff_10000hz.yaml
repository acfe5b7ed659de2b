# Controller parameters: law pid_ff at 10000 Hz, from the measured position alone.
# Gains: tune (optuna TPE, 100 trials, seed 7) on 32 plants around realistic (seed 1): objective 1.1594 at trial 81, start 1.52228 (config/baselines/pid_ff_10000hz.yaml).
# Drive limits: the realistic stage's amplifier (u_min, u_max, slew_rate).
# Use: controller --ros-args --params-file config/tuned/pid_ff_10000hz.yaml
# Written by tune pid_ff --budget 100 --plants 32 --evaluate 200 --out config/tuned/pid_ff_10000hz.yaml --force.
/**/controller:
  ros__parameters:
    law: pid_ff
    rate_hz: 10000.0
    u_min: -4.0
    u_max: 20.0
    slew_rate: 10000.0
    pid_ff:
      kp: 0.0029293604749944207
      ki: 23.882334670877107
      kd: 9.993301623055609e-05
      derivative_cutoff_hz: 3266.2484228672647
