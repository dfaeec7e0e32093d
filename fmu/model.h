/* The interface between the shared FMI 2.0 glue (fmi2Functions.c) and one generated model.
 *
 * delta_cosim.fmu_build generates, per model:
 *   config.h  sizes, GUID, value-reference layout, start values and names (this file includes it);
 *   model.c   the CasADi-generated functions declared below (equations only, no FMI code).
 *
 * Every function has CasADi's calling convention: arg[] and res[] point to column vectors
 * (t, x, u, p, ...), iw/w are caller-owned work arrays of at least SZ_IW/SZ_W elements, the return
 * value is 0 on success. They are static: fmi2Functions.c includes model.c, and the generated code
 * is made private to it (see delta_cosim/fmu_build/codegen.py).
 */
#ifndef DELTA_COSIM_MODEL_H
#define DELTA_COSIM_MODEL_H

#include "config.h"

/* Real value references come in blocks, in this order; integers follow the reals. */
#define VR_P     0                   /* Modelica parameters, NP of them     */
#define VR_RTOL  (VR_P + NP)         /* solver parameters owned by the glue */
#define VR_ATOL  (VR_RTOL + 1)
#define VR_X     (VR_ATOL + 1)       /* continuous states, NX               */
#define VR_DX    (VR_X + NX)         /* their derivatives, NX               */
#define VR_U     (VR_DX + NX)        /* inputs, NU                          */
#define VR_Y     (VR_U + NU)         /* algebraic outputs, NY               */
#define N_REALS  (VR_Y + NY)
#define VR_SOLVER     (N_REALS)      /* Integer: 0 = RK4, 1 = Dormand-Prince 5(4) */
#define VR_N_SUBSTEPS (N_REALS + 1)  /* Integer: RK4 substeps per communication step */
#define N_INTEGERS 2

/* (t, x, u, p) -> dx */
static int model_ode(const double** arg, double** res, long long int* iw, double* w, int mem);
/* (t, x, u, p) -> y */
static int model_outputs(const double** arg, double** res, long long int* iw, double* w, int mem);
/* (t, u, p) -> x0: the consistent initial state */
static int model_initial(const double** arg, double** res, long long int* iw, double* w, int mem);
/* (t, x, u, p, seed_x, seed_u) -> (d dx, d y): forward directional derivatives */
static int model_directional(const double** arg, double** res, long long int* iw, double* w, int mem);
/* (t, u, p, seed_u, seed_p) -> (d x0, d dx, d y): the same at the start, x0 = x0(t, u, p) included */
static int model_initial_directional(const double** arg, double** res, long long int* iw, double* w, int mem);

#endif
