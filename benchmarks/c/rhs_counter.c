/* Counts right-hand-side evaluations of an FMU built from the shared glue (bench_fmu_rhs.py).
 *
 * The benchmark compiles the FMU's own model.c with -Dmodel_ode=model_ode_counted, so the glue's
 * calls to model_ode land here first; bench_rhs_evaluations() is read by cosim_loop through dlsym.
 */
#include "model.h"

int model_ode_counted(const double** arg, double** res, long long int* iw, double* w, int mem);

static long long evaluations = 0;

int model_ode(const double** arg, double** res, long long int* iw, double* w, int mem)
{
    evaluations++;
    return model_ode_counted(arg, res, iw, w, mem);
}

long long bench_rhs_evaluations(void) { return evaluations; }
