# The paper does not report the switching gain K; the PD-SMC vs PD-ASMC ranking depends on it.
# This grid varies K (the same value for both sliding-mode laws, for a fair comparison) and the
# PD-ASMC boundary layer φ; PID runs unchanged in every sample as the reference.
# Run it:  delta-cosim sweep scenarios/sweeps/gain_K.yaml --workers 2
name: gain_K
description: >
  Switching gain K of PD-SMC and PD-ASMC (0.1 to 10 N·m) against the PD-ASMC boundary layer φ.
base: ../paper_comparison.yaml
grid:
  K:
    paths: [controllers.PD-SMC.gains.K, controllers.PD-ASMC.gains.K]   # N·m
    values: [0.1, 0.3, 1.0, 3.0, 10.0]
  phi:
    path: controllers.PD-ASMC.gains.phi      # N·m, tanh(S/φ)
    values: [0.3, 1.0, 3.0]
