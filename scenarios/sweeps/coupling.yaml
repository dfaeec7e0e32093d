# The paper comparison under the two couplings an FMI master can use (README: "The closed loop in
# other FMI tools"). gauss-seidel is our default: the law at t_n sees the plant at t_n. jacobi is
# what a fixed-step FMI master such as libcosim does with the exported SSP: the plant gets the τ
# of the previous controller update. The PID's Kd is the gain the one-step delay is hard on.
name: coupling
base: ../paper_comparison.yaml
grid:
  coupling: {path: simulation.coupling, values: [gauss-seidel, jacobi]}
  Kd_PID: {path: controllers.PID.gains.Kd, values: [7.5, 5.0, 4.0, 3.75, 2.5]}   # N·m·s/rad
