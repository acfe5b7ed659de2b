# Plant family "piezo_stack_payload": the realistic stage carrying a payload the
# controller's model does not know, on top of the flexure family's spread. A payload
# of mass dm on a moving mass m divides a0 = k/m and b0 = (force per volt)/m by the
# same factor m/(m + dm) (realistic_payload: 0.75); here 0.5-1, a payload up to the
# moving mass, the first mode down to 369 Hz (Fleming, Aphale and Moheimani, IEEE
# T-Nano 2010, hold their design while the resonance moves from 934 Hz to 140 Hz: a
# far wider range, for a damping loop designed for it). A stiff mount: the second mode
# is in parallel (a modal sum, realistic_mode2), not in series. Seen by a 10 kHz loop;
# the controllers keep the nominal model and are told nothing of the draws.
description: stack stage with an unknown payload (a0, b0 x 0.5-1), parallel second mode
base: realistic_mode2          # realistic with a parallel 2 kHz mode (zeta 0.02, 5 %)
rate_hz: 10000
reach_um: [-15.7, 100.0]       # as piezo_flexure_10khz: the reach at the model's static
                               #   gain; a plant's is this times its b0/a0 factor (a payload
                               #   leaves the static gain as it is)
keep_hysteresis_chord: true    # a wider loop is not a weaker drive: each plant's
                               #   hysteresis.d keeps the loop's chord at the base's gain
                               #   (the data sheets' gain is the chord; b0 varies the gain).
                               #   Without it A x 0.38-1.5 alone moves the chord 1.26-0.75
draws:
  - name: payload              # m/(m + dm): 0.5-1 (none up to a payload equal to the moving
    fields: [model_error.a0, model_error.b0]  # mass); both coefficients together
    uniform: [0.5, 1.0]
  - name: a0                   # stiffness tolerance on top: +-10 % (the presets' corners,
    fields: [model_error.a0]   #   realistic_a0_*)
    mode: scale
    uniform: [0.9, 1.1]
  - name: a1                   # damping c/m: a payload lowers it, its mount can add some:
    fields: [model_error.a1]   #   x 0.5-2 as in piezo_flexure_10khz
    log_uniform: [0.5, 2.0]
  - name: b0                   # the stack's d33 and the amplifier's gain on top: +-20 %, the
    fields: [model_error.b0]   #   data sheets' stroke tolerance
    mode: scale
    uniform: [0.8, 1.2]
  - name: delay_samples        # 0-4 samples at 10 kHz, as piezo_flexure_10khz
    fields: [sensor.delay_samples]
    uniform: [0.0, 4.0]
  - name: mode2_hz             # the stack's or the mount's next mode: 1.5-4 kHz
    fields: [second_mode.frequency_hz]  # (realistic_mode2: 2 kHz)
    uniform: [1500.0, 4000.0]
  - name: mode2_zeta           # 0.01-0.05 (realistic_mode2: 0.02)
    fields: [second_mode.damping]
    log_uniform: [0.01, 0.05]
  - name: hysteresis_A         # loop width 5-20 % of the range, as piezo_flexure_10khz
    fields: [hysteresis.A]
    mode: scale
    uniform: [0.379, 1.515]
  - name: noise_nm             # 0.5-5 nm RMS, as piezo_flexure_10khz
    fields: [sensor.noise_rms_nm]
    log_uniform: [0.5, 5.0]
