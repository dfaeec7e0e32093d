/* Fixed-step RK4 and adaptive Dormand-Prince 5(4) for the Co-Simulation step (model-independent).
 * Static: solver.c is compiled as part of fmi2Functions.c, so these names never leave the binary. */
#ifndef DELTA_COSIM_SOLVER_H
#define DELTA_COSIM_SOLVER_H

/* dx = f(t, x); returns 0 on success. */
typedef int (*solver_rhs)(void* ctx, double t, const double* x, double* dx);

/* Work array sizes in doubles for a system of n states. */
#define RK4_WORK(n)   (5 * (n))
#define DOPRI_WORK(n) (9 * (n))

/* Advance x from t over H with nsub classic RK4 steps. Returns 0, or the rhs error. */
static int rk4_advance(solver_rhs f, void* ctx, int n, double t, double* x, double H, int nsub, double* work);

/* Advance x from t over H with error-controlled Dormand-Prince 5(4) steps (mixed rtol/atol per state).
 * *h carries the step size between calls (0 = choose one). Returns 0; 1 when the step size underflows
 * or max_steps is exceeded; 2 when the states become non-finite; or the rhs error (< 0). */
static int dopri_advance(solver_rhs f, void* ctx, int n, double t, double* x, double H, double rtol,
                         double atol, double* h, long max_steps, double* work);

#endif
