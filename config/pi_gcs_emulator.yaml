# The hardware path without hardware: plant (backend pi_gcs) on a PI controller at
# 127.0.0.1:50000 (the GCS emulator: `gcs_emulator`), controller pid_ff from the
# position alone (gains of config/controller/pid_ff_1khz.yaml), a 10 µm step, all in
# real time at 500 Hz (two GCS round trips a period: the rate this path holds on a
# loaded 2-core machine; scripts/bench_hardware.py measures yours).
# Use:  gcs_emulator &
#       scripts/run_experiment.sh -p config/pi_gcs_emulator.yaml -o runs/hw -r runs/hw/bag
# For a real controller set plant pi_gcs.host (or pi_gcs.serial_port), u_min/u_max and
# safety.slew_rate for your amplifier, and start with lower gains (README, Hardware).
controller:
  ros__parameters:
    law: pid_ff
    timing: realtime
    rate_hz: 500.0
    u_min: -4.0
    u_max: 20.0
    slew_rate: 10000.0
    measurement_timeout_periods: 50
    pid_ff:
      kp: 0.00101144
      ki: 15.8732
      kd: 1.04474e-08
      derivative_cutoff_hz: 167.222
plant:
  ros__parameters:
    timing: realtime
    rate_hz: 500.0
    backend: pi_gcs
    pi_gcs:
      host: 127.0.0.1
      port: 50000
    u_min: -4.0
    u_max: 20.0
    safe_voltage: 0.0
    safety:
      slew_rate: 4000.0        # 8 V per period: any fault reaches 0 V within 3 periods
      watchdog_periods: 50     # 0.1 s without a command: ramp to the safe voltage
trajectory:
  ros__parameters:
    timing: realtime
    experiment: step
    sample_rate_hz: 500.0
    start_delay: 0.5
    chunk_duration: 0.02
    step:
      amplitude_um: 10.0
      duration: 5.0
