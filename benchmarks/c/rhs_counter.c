/* Counts right-hand-side evaluations of an FMU built from the shared glue (bench_fmu_rhs.py).
 *
 * The benchmark puts this file in place of the FMU's model.c, which fmi2Functions.c includes, with
 * the generated code renamed model_generated.c: its model_ode becomes model_ode_counted, and the
 * glue's calls to model_ode land here first. bench_rhs_evaluations() is read by cosim_loop through
 * dlsym (the one function besides the fmi2 ones that the binary exports).
 */
#define model_ode model_ode_counted
#include "model_generated.c"
#undef model_ode

static long long evaluations = 0;

static int model_ode(const double** arg, double** res, long long int* iw, double* w, int mem)
{
    evaluations++;
    return model_ode_counted(arg, res, iw, w, mem);
}

long long bench_rhs_evaluations(void);
long long bench_rhs_evaluations(void) { return evaluations; }
