/* Fixed-step RK4 and adaptive Dormand-Prince 5(4) (Hairer, Norsett & Wanner, "Solving ODEs I",
 * II.5 and II.4: tableau, error estimate and step-size control). Included by fmi2Functions.c. */
#include <math.h>
#include <string.h>
#include "solver.h"

static int rk4_advance(solver_rhs f, void* ctx, int n, double t, double* x, double H, int nsub, double* work)
{
    double *k1 = work, *k2 = work + n, *k3 = work + 2 * n, *k4 = work + 3 * n, *xt = work + 4 * n;
    const double h = H / nsub;
    int s, i, rc;
    for (s = 0; s < nsub; s++) {
        /* t = t0 + s*h instead of t += h: no drift over many substeps. */
        const double ts = t + s * h;
        if ((rc = f(ctx, ts, x, k1))) return rc;
        for (i = 0; i < n; i++) xt[i] = x[i] + 0.5 * h * k1[i];
        if ((rc = f(ctx, ts + 0.5 * h, xt, k2))) return rc;
        for (i = 0; i < n; i++) xt[i] = x[i] + 0.5 * h * k2[i];
        if ((rc = f(ctx, ts + 0.5 * h, xt, k3))) return rc;
        for (i = 0; i < n; i++) xt[i] = x[i] + h * k3[i];
        if ((rc = f(ctx, ts + h, xt, k4))) return rc;
        for (i = 0; i < n; i++) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    return 0;
}

/* Dormand-Prince 5(4) tableau. */
static const double C2 = 1.0 / 5, C3 = 3.0 / 10, C4 = 4.0 / 5, C5 = 8.0 / 9;
static const double A21 = 1.0 / 5;
static const double A31 = 3.0 / 40, A32 = 9.0 / 40;
static const double A41 = 44.0 / 45, A42 = -56.0 / 15, A43 = 32.0 / 9;
static const double A51 = 19372.0 / 6561, A52 = -25360.0 / 2187, A53 = 64448.0 / 6561, A54 = -212.0 / 729;
static const double A61 = 9017.0 / 3168, A62 = -355.0 / 33, A63 = 46732.0 / 5247, A64 = 49.0 / 176,
                    A65 = -5103.0 / 18656;
static const double B1 = 35.0 / 384, B3 = 500.0 / 1113, B4 = 125.0 / 192, B5 = -2187.0 / 6784, B6 = 11.0 / 84;
/* Differences between the 5th-order weights (above) and the embedded 4th-order ones. */
static const double E1 = 71.0 / 57600, E3 = -71.0 / 16695, E4 = 71.0 / 1920, E5 = -17253.0 / 339200,
                    E6 = 22.0 / 525, E7 = -1.0 / 40;

static int dopri_advance(solver_rhs f, void* ctx, int n, double t, double* x, double H, double rtol,
                         double atol, double* h, long max_steps, double* work)
{
    double *k1 = work, *k2 = work + n, *k3 = work + 2 * n, *k4 = work + 3 * n, *k5 = work + 4 * n,
           *k6 = work + 5 * n, *k7 = work + 6 * n, *xt = work + 7 * n, *xn = work + 8 * n;
    const double t_end = t + H;
    long steps = 0;
    int i, rc;
    if (*h <= 0.0 || *h > H) *h = H;
    if ((rc = f(ctx, t, x, k1))) return rc;
    while (t < t_end) {
        double hs = *h, err = 0.0, fac;
        int last = 0;
        if (++steps > max_steps) return 1;
        /* Underflow is a property of the controller's step, tested before a last step is shortened:
         * a tiny remainder up to t_end is simply taken. */
        if (hs <= 1e-14 * (fabs(t) + 1.0)) return 1;
        if (t + hs >= t_end - 1e-12 * fabs(t_end)) { hs = t_end - t; last = 1; }
        for (i = 0; i < n; i++) xt[i] = x[i] + hs * A21 * k1[i];
        if ((rc = f(ctx, t + C2 * hs, xt, k2))) return rc;
        for (i = 0; i < n; i++) xt[i] = x[i] + hs * (A31 * k1[i] + A32 * k2[i]);
        if ((rc = f(ctx, t + C3 * hs, xt, k3))) return rc;
        for (i = 0; i < n; i++) xt[i] = x[i] + hs * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
        if ((rc = f(ctx, t + C4 * hs, xt, k4))) return rc;
        for (i = 0; i < n; i++) xt[i] = x[i] + hs * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
        if ((rc = f(ctx, t + C5 * hs, xt, k5))) return rc;
        for (i = 0; i < n; i++)
            xt[i] = x[i] + hs * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
        if ((rc = f(ctx, t + hs, xt, k6))) return rc;
        for (i = 0; i < n; i++)
            xn[i] = x[i] + hs * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]);
        if ((rc = f(ctx, t + hs, xn, k7))) return rc;  /* FSAL: k7 is k1 of the next step */
        for (i = 0; i < n; i++) {
            const double e = hs * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
            const double sc = atol + rtol * fmax(fabs(x[i]), fabs(xn[i]));
            err += (e / sc) * (e / sc);
        }
        err = sqrt(err / n);
        if (!isfinite(err)) return 2;
        /* Standard controller: safety 0.9, growth limited to [0.2, 5]. */
        fac = err > 0.0 ? 0.9 * pow(err, -0.2) : 5.0;
        fac = fmin(5.0, fmax(0.2, fac));
        if (err <= 1.0) {
            t = last ? t_end : t + hs;
            memcpy(x, xn, sizeof(double) * n);
            memcpy(k1, k7, sizeof(double) * n);
            /* Keep the controller's proposal, not the shortened last step, for the next call. */
            if (!last || fac < 1.0) *h = hs * fac;
        } else {
            *h = hs * fmin(1.0, fac);
        }
    }
    return 0;
}
