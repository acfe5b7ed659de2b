# Published NTSMC gains (Q. Xu, IEEE T-ASE 14(1), 2017): the "thesis" preset.
# N = alpha1 = 7/6 > 1 breaks the paper's own finite-time rule; kept as published.
# Use: --ros-args --params-file config/thesis.yaml   (or: simulate --preset thesis)
controller:
  ros__parameters:
    law: ntsmc
    rate_hz: 10000.0
    ntsmc:
      c1: 6.0
      c2: 6.0
      alpha1: 1.1666666666666667   # 7/6 = N
      alpha2: 1.4                  # 7/5 = N/(2-N)
      k1: 1.0
      k2: 1.0
      beta1: 0.875                 # 7/8 = 1 - 1/rho3, rho3 = 8
      beta2: 1.125                 # 9/8 = 1 + 1/rho3
      eta2: 0.2
