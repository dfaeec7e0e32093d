# Payload mismatch: the rigid plant carries 0.5 kg on the platform (2.7× the platform's own mass)
# that the controllers' nominal model does not know (nominal.payload = 0). The switching term K must
# now cover the missing gravity and inertia torques: Jᵀ(0, 0, 0.5 kg · 9.81 m/s²) is 0.32 N·m per
# joint at the flower's centre, plus the payload's inertia, hence K = 2 N·m here.
name: payload_mismatch
description: rigid plant with an unmodelled 0.5 kg payload

plant:
  modelica: ../modelica/DeltaRobotRigid.mo
  parameters:
    payload: 0.5            # kg, carried by the plant only

nominal:
  payload: 0.0              # kg, what the controllers assume

trajectory: {type: quintic_flower, centre: [0.0, 0.0, -0.30], R: 0.06, a: 0.3, n: 5, k: 1.0, T: 10.0}

simulation: {h: 0.001, controller_period: 0.001, duration: 10.0}

controllers:
  - {name: PID, law: pid, gains: {Kp: 375.0, KI: 6250.0, Kd: 7.5}}
  - {name: PD-SMC, law: pd-smc, gains: {Kp: 375.0, Kd: 7.5, K: 2.0}}
  - {name: PD-ASMC, law: pd-asmc, gains: {Kp: 375.0, Kd: 7.5, beta: 4.0, delta: 2.0, K: 2.0, phi: 1.0}}

output: {folder: runs/payload_mismatch}
