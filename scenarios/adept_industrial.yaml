# The paper's three controllers at industrial speed: the Adept cycle (25 mm up, 305 mm across,
# 25 mm down and back), the pick-and-place benchmark delta robots are rated on, three cycles of
# 0.35 s (171 picks a minute) on the rigid-body plant, gains as in the paper comparison.
# Why 0.35 s: the Table 1 robot then needs 4-5 N·m per joint (peak platform acceleration about
# 115 m/s², joint rates up to 20 rad/s), against about 0.3 N·m on the paper's flower. K = 1 N·m is
# then a fifth of the torque instead of three times it, so how much PD-SMC's K·sign(S) chatters,
# and whether the sliding laws still track, is measured where it matters: at 0.6 s the torques
# are under 3 N·m; at 0.3 s PID's error passes 9 mrad. README "What our runs show" reports it.
# Run it:  delta-cosim run scenarios/adept_industrial.yaml
name: adept_industrial
description: PID vs PD-SMC vs PD-ASMC on the Adept cycle at 0.35 s, rigid-body plant, Table 2 gains

plant:
  modelica: ../modelica/DeltaRobotRigid.mo
  parameters: {solver: 0, n_substeps: 1}      # RK4 inside the FMU

trajectory:
  type: adept_cycle
  centre: [0.0, 0.0, -0.29]                  # m, midpoint of pick and place (the 305 mm reach fits here)
  width: 0.305                               # m
  height: 0.025                              # m
  cycle_time: 0.35                           # s, there and back
  cycles: 3
  overlap: 0.5                               # the traverse starts halfway up: rounded corners
  profile: quintic                           # continuous acceleration

simulation:
  h: 0.001                                   # s
  controller_period: 0.001                   # s, 1 kHz
  # duration: the trajectory's, 3 × 0.35 = 1.05 s

controllers:
  - name: PID
    law: pid
    gains: {Kp: 375.0, KI: 6250.0, Kd: 7.5}
    start: bumpless                          # a fair start: z(0) = G(θd(0))/KI, τ(0) holds the robot
  - name: PD-SMC
    law: pd-smc
    gains: {Kp: 375.0, Kd: 7.5, K: 1.0}
    start: bumpless                          # no state: the same as zero
  - name: PD-ASMC
    law: pd-asmc
    gains: {Kp: 375.0, Kd: 7.5, beta: 4.0, delta: 2.0, K: 1.0, phi: 1.0}
    start: bumpless

report:
  paper_claims: true                         # the paper's claims against this run, in summary.md

output:
  folder: runs/adept_industrial
  formats: [png]
  figures: true
