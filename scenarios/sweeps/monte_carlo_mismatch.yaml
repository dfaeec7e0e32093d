# Monte Carlo over model mismatch: the plant's payload and friction, the nominal model's masses (the
# controllers' belief, ±10 % around Table 1) and encoder-side noise (its amplitude and its seed)
# are drawn per sample. Sample k draws from its own generator seeded with (seed, k), so it is the
# same whatever `samples` is, and a larger rerun into the same folder resumes.
# Run it:  delta-cosim sweep scenarios/sweeps/monte_carlo_mismatch.yaml --workers 2
name: monte_carlo_mismatch
description: >
  200 seeded samples of plant payload and friction, nominal-model mass errors and sensor noise.
base: ../paper_comparison.yaml
overrides:
  nominal.geometry: {}                       # start from the robot's geometry, then perturb masses
monte_carlo:
  samples: 200
  seed: 20240613
  parameters:
    payload:        {path: plant.parameters.payload, distribution: uniform, low: 0.0, high: 0.2}     # kg
    viscous:        {path: plant.parameters.bv, distribution: uniform, low: 0.0, high: 0.02}       # N·m·s/rad
    coulomb:        {path: plant.parameters.tau_c, distribution: uniform, low: 0.0, high: 0.05}    # N·m
    nominal_mn:     {path: nominal.geometry.mn, distribution: normal, mean: 0.1873, std: 0.01873, low: 0.0}   # kg
    nominal_mab:    {path: nominal.geometry.mab, distribution: normal, mean: 0.0531, std: 0.00531, low: 0.0}  # kg
    nominal_mb:     {path: nominal.geometry.mb, distribution: normal, mean: 0.088, std: 0.0088, low: 0.0}     # kg
    noise:          {path: sensors.noise_std, distribution: uniform, low: 0.0, high: 0.0001}       # rad
    noise_seed:     {path: sensors.seed, distribution: integers, low: 0, high: 999999}          # a new noise sequence per sample
