# Plant family "piezo_flexure_10khz": a flexure-guided piezo stage of the realistic
# kind (100 um stroke, first mode near 522 Hz, capacitive sensor, 16-bit chains), its
# sensor on a part that resonates against the platform (a series second mode), seen
# by a 10 kHz loop. The controllers keep the nominal model and are told nothing of
# the draws: no delay, no notch. `benchmark monte-carlo --family piezo_flexure_10khz N`
# draws N plants of it; the format is in
# pea_stage/analysis/families.py.
description: flexure piezo stage, series second mode, unknown delay, gains, damping, noise
base: realistic_mode2_series   # realistic (hysteresis, creep, 16-bit ADC/DAC, amplifier
                               #   -4 ... 20 V, slew 10 kV/s) with a 1.8 kHz series mode
rate_hz: 10000
reach_um: [-15.7, 100.0]       # at the model's static gain 5.46 um/V, scaled from
                               #   realistic_drive_gain_minus30's travel [-11, 70] um at 0.7 x
                               #   that gain (-11 um of its -15.3 um static at -4 V: 1.1 V of
                               #   the amplifier's -4 V left for the loop's dynamics and the
                               #   hysteresis loop). A plant's reach is this times its static
                               #   gain factor b0/a0 (the stroke scales with it); the complex
                               #   signal (-19 ... 19 um) moves up on most plants
second_mode_below_first_db: [8.0, 25.0]  # the series mode's peak under the first mode's:
                               #   12.6 dB on realistic_mode2_series; 12-25 dB for flexure
                               #   stages with a non-collocated sensor (the preset's text),
                               #   widened to 8 dB for a mode close to the first
keep_hysteresis_chord: true    # a wider loop is not a weaker drive: each plant's
                               #   hysteresis.d keeps the loop's chord at the base's gain
                               #   (the data sheets' gain is the chord; b0 varies the gain).
                               #   Without it A x 0.38-1.5 alone moves the chord 1.26-0.75
draws:
  - name: a0                   # stiffness / mass: the first mode 467-572 Hz. P-62x / P-733
    fields: [model_error.a0]   #   data sheets state the resonant frequency to +-20 %
    uniform: [0.8, 1.2]        #   (unloaded), this is +-10 % in frequency; the presets'
                               #   corners are +-10 % (realistic_a0_*)
  - name: a1                   # damping: zeta 0.014-0.056 around realistic's 0.028; metal
    fields: [model_error.a1]   #   flexures without added damping run 0.01-0.05 (Fleming &
    log_uniform: [0.5, 2.0]    #   Leang, Design, Modeling and Control of Nanopositioning
                               #   Systems, 2014, ch. 2)
  - name: b0                   # input gain: a stack's d33 moves with field, temperature and
    fields: [model_error.b0]   #   age; data sheets state the stroke to +-20 %, the amplifier
    uniform: [0.7, 1.3]        #   gain adds a few %; realistic_drive_gain_minus30 is the -30 %
                               #   end
  - name: delay_samples        # loop delay the law is not told: 0-400 us (ADC conversion and
    fields: [sensor.delay_samples]  # filters, DSP, a bus frame); the presets run 0.5-3
    uniform: [0.0, 4.0]        #   samples (realistic_delay_*), issue 32 measured 2 and 3
  - name: mode2_hz             # the flexure's next mode 1.2-3 kHz, 2.3-5.7x the first (the
    fields: [second_mode.frequency_hz]  # presets' 1.5, 1.8, 2.5 kHz: realistic_mode2_series*)
    uniform: [1200.0, 3000.0]
  - name: mode2_zeta           # 0.005-0.05: metal flexures and a mounted sensor target
    fields: [second_mode.damping]  # (realistic_mode2_series: 0.01)
    log_uniform: [0.005, 0.05]
  - name: hysteresis_A         # loop width 5-20 % of the range (13.2 % at x1 on realistic;
    fields: [hysteresis.A]     #   SPEC 5: 10-15 %, soft PZT at full field up to 20 %, hard
    mode: scale                #   PZT or small fields 5 %). Bouc-Wen with n = 1 is linear in
    uniform: [0.379, 1.515]    #   A, so the width scales with A: 0.05 / 0.132 ... 0.20 / 0.132
  - name: noise_nm             # sensor noise 0.5-5 nm RMS: capacitive sensors 0.3-2.4 nm on
    fields: [sensor.noise_rms_nm]  # 100 um (realistic: 1 nm), strain gauges and long
    log_uniform: [0.5, 5.0]    #   cables several nm (realistic_noise_4nm)
