/* Nanoseconds per evaluation of a generated model right-hand side, model_ode(t, x, u, p) -> dx.
 *
 * Usage: rhs_time PARAMS STATES OUT LOOPS
 *   PARAMS  NP doubles (the Modelica parameters as the run set them)
 *   STATES  rows of NX + NU doubles (x then u), recorded along a real closed-loop run
 *   OUT     written: one row of NX doubles (dx) per state row, from the last loop
 * Every loop evaluates every row once; prints {"ns_per_evaluation": [...per loop...], "rows": N}.
 * Built once per variant of model.c (bench_fmu_rhs.py), which it includes (its functions are static),
 * against that variant's config.h.
 */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "bench_util.h"
#include "model.h"

int main(int argc, char** argv)
{
    static long long int iw[SZ_IW + 1];
    static double w[SZ_W + 1];
    long n_p, n_values, rows, r, loop, loops;
    double *p, *states, *dx, t = 0.0;
    FILE* out;
    if (argc != 5) { fprintf(stderr, "usage: rhs_time PARAMS STATES OUT LOOPS\n"); return 2; }
    p = read_doubles(argv[1], &n_p);
    states = read_doubles(argv[2], &n_values);
    if (!p || !states) { fprintf(stderr, "rhs_time: cannot read %s\n", p ? argv[2] : argv[1]); return 2; }
    loops = atol(argv[4]);
    if (n_p != NP || n_values % (NX + NU) || loops < 1) { fprintf(stderr, "rhs_time: bad input sizes\n"); return 2; }
    rows = n_values / (NX + NU);
    dx = malloc(sizeof(double) * NX * rows);
    printf("{\"ns_per_evaluation\": [");
    for (loop = 0; loop < loops; loop++) {
        double start = seconds(), stop;
        for (r = 0; r < rows; r++) {
            const double* x = states + (NX + NU) * r;
            const double* arg[SZ_ARG + 1] = {&t, x, x + NX, p};
            double* res[SZ_RES + 1] = {dx + NX * r};
            if (model_ode(arg, res, iw, w, 0)) { fprintf(stderr, "rhs_time: model_ode failed at row %ld\n", r); return 1; }
        }
        stop = seconds();
        printf("%s%.3f", loop ? ", " : "", 1e9 * (stop - start) / rows);
    }
    printf("], \"rows\": %ld}\n", rows);
    out = fopen(argv[3], "wb");
    if (!out || fwrite(dx, sizeof(double) * NX, rows, out) != (size_t)rows) { fprintf(stderr, "rhs_time: cannot write %s\n", argv[3]); return 2; }
    fclose(out);
    return 0;
}

/* The model variant under test, compiled into this translation unit as in fmi2Functions.c. */
#include "model.c"
