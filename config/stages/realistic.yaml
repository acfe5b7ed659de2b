# Stage preset "realistic": the published model (SPEC section 1) with the behaviour of
# a real piezo stage (SPEC section 5): hysteresis, creep, sensor noise,
# 16-bit ADC and DAC, amplifier limits and slew. `characterize --stage realistic`
# measures the figures quoted below.
description: hysteresis, creep, 1 nm RMS noise, 16-bit ADC/DAC, amplifier limits and slew

hysteresis:             # Bouc-Wen, h' = A d u' - beta |u'| h - gamma u' |h|, W = d u - h
  A: 0.406              # the published identification quoted in SPEC section 5 (A ~ 0.406)
  beta: 0.045           # 1/V. SPEC 5 quotes beta = gamma ~ 0.0083 /V for a drive of another
  gamma: 0.045          #   span; the loop's shape depends on (beta + gamma) x span, so both are
                        #   chosen for the loop width: 13.2 % of the range at 1 Hz over 0-100 um
                        #   (triangle, with the creep below), inside SPEC 5's 10-15 %.
                        #   beta = gamma: the common symmetric choice (bounded: beta >= gamma).
  d: 1.43               # gain of the hysteretic drive; chosen so that the chord of that loop
                        #   (-2.97 ... 15.35 V for 0-100 um) has the nominal static gain
                        #   b0/a0 = 5.46 um/V: the nominal model is the stage's linear fit.

creep:                  # sum of first-order modes on the hysteretic drive (a linear system)
  per_decade: 0.015     # middle of SPEC 5's 1-2 % per decade
  tau_min_s: 0.03       # time constants 0.03, 0.3, ..., 3000 s, one per decade, equal weights
  tau_max_s: 3000.0     #   (0.015 each): fitted on y(t)/y(0.1 s) - 1 against log10(t / 0.1 s)
  modes_per_decade: 1   #   this gives 1.48 %/decade over 0.1-100 s, within 0.04 % of the log law

second_mode: off        # see realistic_mode2

sensor:                 # capacitive position sensor and its ADC
  noise_rms_nm: 1.0     # 1 nm RMS (capacitive sensors: 0.3-2.4 nm RMS on 100 um)
  adc_bits: 16          # SPEC 5: 16-bit ADC
  range_um: [-25.0, 125.0]  # the 100 um stroke with margin: the published complex signal
                        #   swings +-19 um about 0 and steps overshoot; LSB 2.29 nm
  delay_samples: 0      # the measurement is the position at the sample (see realistic_delay)
  seed: 1               # noise generator seed; reset() restarts the same sequence

drive:                  # DAC and voltage amplifier (u in the model's volts)
  dac_bits: 16          # SPEC 5: 16-bit DAC
  dac_range_v: [-5.0, 20.0]         # the controller's default command range (u_min, u_max):
                                    #   LSB 0.38 mV, 2.1 nm at the nominal gain
  amplifier_limits_v: [-4.0, 20.0]  # -4 V = -20 % of the top, the usual negative-drive limit
                                    #   of a stack; the 0-100 um loop needs -3.0 ... 15.4 V,
                                    #   the complex signal about +-3.7 V
  slew_rate_v_per_s: 10000.0        # full stroke (about 18 V) in about 2 ms, four periods of
                                    #   the 522 Hz mode: a current-limited amplifier into the
                                    #   stack's capacitance (chosen, no datasheet behind it)

model_error:            # the plant's coefficients over the nominal ones
  a0: 1.0               # none here: the uncertainty corners (realistic_a0_plus10, ...)
  a1: 1.0               #   scale one of them by +-10 %
  b0: 1.0               #   (the controller keeps the nominal model throughout)
