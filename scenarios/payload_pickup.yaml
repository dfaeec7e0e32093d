# A payload picked up mid-run: the paper's comparison (PID, PD-SMC, PD-ASMC on the rigid-body plant,
# paper Table 2 gains) with 0.2 kg added to the platform at t = 5 s, halfway along the flower, which
# the paper could not study. The controllers are not told: their nominal model keeps payload = 0.
# The FMU's `payload` parameter is FMI tunable, so the master sets it between two communication
# steps (plant_events); the records up to t = 5 s are those of paper_comparison.yaml.
# Jᵀ(0, 0, 0.2 kg · 9.81 m/s²) is about 0.13 N·m per joint at the flower's centre, below the
# switching gain K = 1 N·m. What to expect after the pick-up: PID's integral winds the new gravity
# load out; PD-ASMC's boundary layer (φ = 1 N·m) answers a steady missing torque d with a steady
# S ≈ d, so its joint error settles near d/Kp ≈ 0.13/375 ≈ 3.5e-4 rad; PD-SMC's sign(S) keeps
# sliding, its error dominated by the chattering it had before.
# Run it:  delta-cosim run scenarios/payload_pickup.yaml
name: payload_pickup
description: paper comparison on the rigid plant, 0.2 kg picked up at t = 5 s, controllers not told

plant:
  modelica: ../modelica/DeltaRobotRigid.mo
  parameters:
    solver: 0                 # RK4 inside the FMU
    n_substeps: 1
    payload: 0.0              # kg, until the pick-up

plant_events:
  - {time: 5.0, parameter: payload, value: 0.2}   # s, FMU parameter, kg (snapped to the h grid)

nominal:
  payload: 0.0                # kg, what the controllers assume throughout

trajectory: {type: quintic_flower, centre: [0.0, 0.0, -0.30], R: 0.06, a: 0.3, n: 5, k: 1.0, T: 10.0}

simulation: {h: 0.001, controller_period: 0.001, duration: 10.0}

controllers:
  - {name: PID, law: pid, gains: {Kp: 375.0, KI: 6250.0, Kd: 7.5}}
  - {name: PD-SMC, law: pd-smc, gains: {Kp: 375.0, Kd: 7.5, K: 1.0}}
  - {name: PD-ASMC, law: pd-asmc, gains: {Kp: 375.0, Kd: 7.5, beta: 4.0, delta: 2.0, K: 1.0, phi: 1.0}}

output: {folder: runs/payload_pickup}
