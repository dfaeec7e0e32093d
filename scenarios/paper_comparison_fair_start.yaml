# The paper's comparison with fair starts: paper_comparison.yaml with every controller started
# bumpless. The PID's integral is preloaded so that τ(0) is the nominal model's gravity torque at
# θd(0), as a PID switched on over a held robot would start; in the paper's start (zero) it starts
# with τ(0) = 0 and the robot sags under gravity until the integral winds up. The model-based laws
# start the same either way (their equivalent control already contains G; they have no state).
# Run it:  delta-cosim run scenarios/paper_comparison_fair_start.yaml
#
# From here on as paper_comparison.yaml: PID, PD-SMC and PD-ASMC on the rigid-body plant,
# following the quintic flower. Gains are paper Table 2; the controllers use the lumped nominal
# model (PHYSICS.md §3) while the plant is the rigid multibody model (§4), as in the paper, where
# the plant was a SOLIDWORKS/Simscape model.
name: paper_comparison_fair_start
description: PID vs PD-SMC vs PD-ASMC, rigid-body plant, flower trajectory, paper Table 2 gains, bumpless starts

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
    start: bumpless                          # z(0) = G(θd(0))/KI: τ(0) holds the robot
  - name: PD-SMC
    law: pd-smc
    # The paper states no switching gain K; we use K = 1 N·m. Sliding needs K above the torque the
    # nominal (lumped) model misses on this rigid plant: τ − τ_nominal(θ, θ̇, θ̈) measured along this
    # flower is at most 0.013 N·m per joint, so K = 1 N·m has a wide margin, also for the payload
    # and friction scenarios that reuse it. It is about 3× the peak torque the flower needs
    # (≈ 0.34 N·m), so K·sign(S) at 1 kHz chatters strongly, which is the paper's observation.
    gains: {Kp: 375.0, Kd: 7.5, K: 1.0}
    start: bumpless                          # no state: the same as zero
  - name: PD-ASMC
    law: pd-asmc
    # Same K as PD-SMC for a fair comparison; φ = 1 N·m is the paper's tanh(S) (S is in N·m here,
    # since Kp, Kd are torque gains), β = 4, δ = 2 from Table 2. With K/φ = 1 the boundary layer
    # pulls S back at Kd·K/(φ·M) ≈ 700–1700 1/s: smooth torque, small error.
    gains: {Kp: 375.0, Kd: 7.5, beta: 4.0, delta: 2.0, K: 1.0, phi: 1.0}
    start: bumpless                          # no state: the same as zero

report:
  paper_claims: true                         # summary.md sets the paper's claims against this run

output:
  folder: runs/paper_comparison_fair_start
  formats: [png]
  figures: true
  mat: false
