# Robustness to an unknown payload: the plant carries 0–200 g on the platform, the controllers'
# nominal model assumes none (nominal.payload stays 0). Each payload value is one sample; all three
# controllers run on each.
# Run it:  delta-cosim sweep scenarios/sweeps/robustness_payload.yaml --workers 2
name: robustness_payload
description: >
  Paper comparison with an unmodelled payload of 0 to 200 g on the rigid-body plant.
base: ../paper_comparison.yaml
grid:
  payload:
    path: plant.parameters.payload           # kg, the plant FMU's payload parameter
    linspace: {start: 0.0, stop: 0.2, num: 9}   # 0, 25, ..., 200 g
