# Joint friction the controllers do not model: viscous bv·ω plus smoothed Coulomb τc·tanh(ω/ωs)
# in the rigid plant (PHYSICS.md §4). τc = 0.2 N·m is typical of a small geared servo; the
# switching gain K = 1 N·m exceeds it, so the sliding-mode laws can reject it.
name: friction
description: rigid plant with unmodelled viscous and Coulomb joint friction

plant:
  modelica: ../modelica/DeltaRobotRigid.mo
  parameters:
    bv: 0.02                # N·m·s/rad, viscous
    tau_c: 0.2              # N·m, Coulomb
    omega_s: 0.05           # rad/s, tanh smoothing speed

trajectory: {type: quintic_flower, centre: [0.0, 0.0, -0.30], R: 0.06, a: 0.3, n: 5, k: 1.0, T: 10.0}

simulation: {h: 0.001, controller_period: 0.001, duration: 10.0}

# Encoder quantization as on a 17-bit absolute encoder (2π/131072 ≈ 48 µrad), and no noise: a
# noise_std > 0 adds some, the same sequence for every controller (the seed fixes it).
sensors: {encoder_counts_per_rev: 131072, noise_std: 0.0, seed: 1}

controllers:
  - {name: PID, law: pid, gains: {Kp: 375.0, KI: 6250.0, Kd: 7.5}}
  - {name: PD-SMC, law: pd-smc, gains: {Kp: 375.0, Kd: 7.5, K: 1.0}}
  - {name: PD-ASMC, law: pd-asmc, gains: {Kp: 375.0, Kd: 7.5, beta: 4.0, delta: 2.0, K: 1.0, phi: 1.0}}

output: {folder: runs/friction}
