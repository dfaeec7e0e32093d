# No model mismatch: the plant is the lumped-mass model (PHYSICS.md §3) that the controllers use as
# their nominal model, so PD-SMC/PD-ASMC's equivalent control is exact and the tracking error shows
# what the discretisation (1 kHz) and the switching term alone cost.
name: no_mismatch
description: PID vs PD-SMC vs PD-ASMC on the lumped plant FMU (plant = nominal model)

plant:
  modelica: ../modelica/DeltaRobotLumped.mo

trajectory: {type: quintic_flower, centre: [0.0, 0.0, -0.30], R: 0.06, a: 0.3, n: 5, k: 1.0, T: 10.0}

simulation: {h: 0.001, controller_period: 0.001, duration: 10.0}

controllers:
  - {name: PID, law: pid, gains: {Kp: 375.0, KI: 6250.0, Kd: 7.5}}
  - {name: PD-SMC, law: pd-smc, gains: {Kp: 375.0, Kd: 7.5, K: 1.0}}
  - {name: PD-ASMC, law: pd-asmc, gains: {Kp: 375.0, Kd: 7.5, beta: 4.0, delta: 2.0, K: 1.0, phi: 1.0}}

output: {folder: runs/no_mismatch}
