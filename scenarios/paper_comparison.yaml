# The comparison of the journal article "A comparative study between PID and PD-SMC and PD-ASMC
# control applied on a delta robot" (its section "Simulation and results"): PID, PD-SMC and
# PD-ASMC on the rigid-body plant, following the quintic flower. Gains are paper Table 2; the
# controllers use the lumped nominal model (PHYSICS.md §3) while the plant is the rigid multibody
# model (§4), as in the paper, where the plant was a SOLIDWORKS/Simscape model.
# Run it:  delta-cosim run scenarios/paper_comparison.yaml
name: paper_comparison
description: PID vs PD-SMC vs PD-ASMC, rigid-body plant, flower trajectory, paper Table 2 gains

plant:
  modelica: ../modelica/DeltaRobotRigid.mo   # built into fmu/build/ on first use (cached)
  parameters:
    solver: 0                                # RK4 inside the FMU
    n_substeps: 1

trajectory:
  type: quintic_flower
  centre: [0.0, 0.0, -0.30]                  # m, mid-workspace of the Table 1 robot
  R: 0.06                                    # m, outer petal radius
  a: 0.3                                     # petal depth
  n: 5                                       # petals
  k: 1.0                                     # turns
  T: 10.0                                    # s

simulation:
  h: 0.001                                   # s, communication step
  controller_period: 0.001                   # s, the controllers run at 1 kHz
  duration: 10.0                             # s

controllers:
  - name: PID
    law: pid
    gains: {Kp: 375.0, KI: 6250.0, Kd: 7.5}  # Table 2 (Khalil & Dombre, a = 0.05, ω = 50 rad/s)
  - name: PD-SMC
    law: pd-smc
    # The paper states no switching gain K; we use K = 1 N·m. Sliding needs K above the torque the
    # nominal (lumped) model misses on this rigid plant: τ − τ_nominal(θ, θ̇, θ̈) measured along this
    # flower is at most 0.013 N·m per joint, so K = 1 N·m has a wide margin, also for the payload
    # and friction scenarios that reuse it. It is about 3× the peak torque the flower needs
    # (≈ 0.34 N·m), so K·sign(S) at 1 kHz chatters strongly, which is the paper's observation.
    gains: {Kp: 375.0, Kd: 7.5, K: 1.0}
  - name: PD-ASMC
    law: pd-asmc
    # Same K as PD-SMC for a fair comparison; φ = 1 N·m is the paper's tanh(S) (S is in N·m here,
    # since Kp, Kd are torque gains), β = 4, δ = 2 from Table 2. With K/φ = 1 the boundary layer
    # pulls S back at Kd·K/(φ·M) ≈ 700–1700 1/s: smooth torque, small error.
    gains: {Kp: 375.0, Kd: 7.5, beta: 4.0, delta: 2.0, K: 1.0, phi: 1.0}

report:
  paper_claims: true                         # summary.md sets the paper's claims against this run

output:
  folder: runs/paper_comparison
  formats: [png]
  figures: true
  mat: false
