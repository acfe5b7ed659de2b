# As "thesis" but with 0 < N < 1 (N = 5/6, alpha2 = N/(2-N) = 5/7), which satisfies
# the finite-time rule of the design. All other gains equal to the published ones.
controller:
  ros__parameters:
    law: ntsmc
    rate_hz: 10000.0
    ntsmc:
      c1: 6.0
      c2: 6.0
      alpha1: 0.8333333333333334   # 5/6 = N
      alpha2: 0.7142857142857143   # 5/7 = N/(2-N)
      k1: 1.0
      k2: 1.0
      beta1: 0.875
      beta2: 1.125
      eta2: 0.2
