/* The master loop of delta_cosim/cosim/master.py (step_loop), compiled: same algorithm, same order,
 * same arithmetic, so both give bit-identical records. Python builds every table (references,
 * sensor noise, disturbance pulses) and owns every buffer; this file only indexes and copies.
 *
 * Per step n (t = n*h): read the plant outputs straight into record row n; every `ratio` steps
 * measure (quantize, add noise), set the references, evaluate the compiled law (CasADi's C calling
 * convention) and advance its state; on updates and disturbance edges write u = tau + d[n]; record
 * tau and S; check the limits; advance the FMU by h.
 *
 * A SIGINT or SIGTERM arriving while C runs is noticed at the next step: while cosim_watch_signals
 * is on, a handler in front of Python's own (which it still calls, so Python's handler runs once C
 * returns) sets a flag that the loop reads at the top of every step, and cosim_run returns STOPPED
 * with every row before that step recorded. Python then decides, exactly as between two bytecodes.
 */
#define _XOPEN_SOURCE 700  /* sigaction, siginfo_t, SA_ONSTACK */
#include <math.h>
#include <signal.h>
#include <stddef.h>
#include <string.h>

typedef int (*exchange_fn)(void *c, const unsigned int *vr, size_t nvr, double *value);
typedef int (*do_step_fn)(void *c, double t, double h, int no_prior_state);
typedef int (*law_fn)(const double **arg, double **res, long long *iw, double *w, int mem);

enum { OK = 0, GET_REAL = 1, SET_REAL = 2, DO_STEP = 3, LIMIT = 4, LAW = 5, STOPPED = 6 };

typedef struct {
    void *component;
    exchange_fn get_real, set_real;
    do_step_fn do_step;
    const unsigned int *vr_out, *vr_in;
    long n_out;           /* outputs per step, the plant layout's y */
    long i_theta, i_omega;  /* where theta and omega start in y */
    law_fn law;
    const double **arg;   /* theta dtheta theta_d dtheta_d ddtheta_d state gains nominal dt */
    double **res;         /* tau S state_next */
    long long *iw;
    double *w;
    long state_size;
    double h;
    long ratio, n_steps;
    const double *ref_theta, *ref_dtheta, *ref_ddtheta;  /* (n_steps+1) x 3 */
    const double *disturbance;                            /* (n_steps+1) x 3 */
    const unsigned char *edges;                           /* n_steps+1 */
    const double *noise_theta, *noise_omega;              /* n_updates x 3, or NULL */
    double quantum;                                       /* rad, 0: no quantization */
    const double *bound;                                  /* n_out */
    double *u;                                            /* 3, the plant input buffer */
    double *rec_y, *rec_tau, *rec_S;                      /* (n_steps+1) x n_out, x 3, x 3 */
    long count;                                           /* rows recorded */
    int failed;                                           /* OK or which call failed */
    int status;                                           /* its FMI status (or law return) */
    long where;                                           /* step of the failure */
} Loop;

static void copy3(double *dst, const double *src) { dst[0] = src[0]; dst[1] = src[1]; dst[2] = src[2]; }

static void measure(Loop *c, const double *y_theta, const double *y_omega, long k) {
    double *theta = (double *)c->arg[0], *dtheta = (double *)c->arg[1];
    for (int j = 0; j < 3; j++) {
        /* The same operations in the same order as SensorModel.measure (rint: round half to even). */
        double th = c->quantum > 0 ? rint(y_theta[j] / c->quantum) * c->quantum : y_theta[j];
        theta[j] = c->noise_theta ? th + c->noise_theta[3 * k + j] : th;
        dtheta[j] = c->noise_omega ? y_omega[j] + c->noise_omega[3 * k + j] : y_omega[j];
    }
}

static int fail(Loop *c, int failed, int status, long where) {
    c->failed = failed;
    c->status = status;
    c->where = where;
    return failed;
}

static volatile sig_atomic_t pending_signal = 0;
static const int watched[2] = {SIGINT, SIGTERM};
static struct sigaction previous[2];
static int installed[2];

static void on_signal(int sig, siginfo_t *info, void *context) {
    pending_signal = sig;
    for (int i = 0; i < 2; i++) {
        if (watched[i] != sig) continue;
        if (previous[i].sa_flags & SA_SIGINFO) previous[i].sa_sigaction(sig, info, context);
        else previous[i].sa_handler(sig);  /* Python's C-level handler: marks the signal pending */
    }
}

/* on = 1: put on_signal in front of every watched signal that has a handler (not default/ignored:
 * those keep their meaning); on = 0: restore what was there. Returns how many are watched. */
int cosim_watch_signals(int on) {
    int count = 0;
    for (int i = 0; i < 2; i++) {
        if (on && !installed[i]) {
            struct sigaction now;
            if (sigaction(watched[i], NULL, &now) != 0) continue;
            int has_handler = (now.sa_flags & SA_SIGINFO) ? now.sa_sigaction != NULL
                              : (now.sa_handler != SIG_DFL && now.sa_handler != SIG_IGN);
            if (!has_handler) continue;
            struct sigaction ours;
            memset(&ours, 0, sizeof ours);
            ours.sa_sigaction = on_signal;
            ours.sa_flags = SA_SIGINFO | (now.sa_flags & (SA_ONSTACK | SA_RESTART));  /* as Python's */
            sigemptyset(&ours.sa_mask);
            previous[i] = now;
            if (sigaction(watched[i], &ours, NULL) == 0) installed[i] = 1;
        } else if (!on && installed[i]) {
            sigaction(watched[i], &previous[i], NULL);
            installed[i] = 0;
        }
        count += installed[i];
    }
    pending_signal = 0;
    return count;
}

/* Run steps n0 .. n1-1 (n1 <= n_steps + 1). Returns OK, or the failed call (details in c). */
int cosim_run(Loop *c, long n0, long n1) {
    for (long n = n0; n < n1; n++) {
        if (pending_signal) {  /* rows 0 .. n-1 are recorded; Python's handler runs on return */
            pending_signal = 0;
            return fail(c, STOPPED, 0, n);
        }
        double *y = c->rec_y + n * c->n_out;
        int s = c->get_real(c->component, c->vr_out, (size_t)c->n_out, y);
        if (s > 1) return fail(c, GET_REAL, s, n);
        int update = n % c->ratio == 0;
        if (update) {
            const double *y_theta = y + c->i_theta, *y_omega = y + c->i_omega;
            if (c->noise_theta || c->quantum > 0) measure(c, y_theta, y_omega, n / c->ratio);
            else { copy3((double *)c->arg[0], y_theta); copy3((double *)c->arg[1], y_omega); }
            copy3((double *)c->arg[2], c->ref_theta + 3 * n);
            copy3((double *)c->arg[3], c->ref_dtheta + 3 * n);
            copy3((double *)c->arg[4], c->ref_ddtheta + 3 * n);
            s = c->law(c->arg, c->res, c->iw, c->w, 0);
            if (s) return fail(c, LAW, s, n);
            if (c->state_size) memcpy((double *)c->arg[5], c->res[2], sizeof(double) * c->state_size);
        }
        if (update || c->edges[n]) {
            for (int j = 0; j < 3; j++) c->u[j] = c->res[0][j] + c->disturbance[3 * n + j];
            s = c->set_real(c->component, c->vr_in, 3, c->u);
            if (s > 1) return fail(c, SET_REAL, s, n);
        }
        copy3(c->rec_tau + 3 * n, c->res[0]);
        copy3(c->rec_S + 3 * n, c->res[1]);
        c->count = n + 1;  /* row n is complete: as the Python Recorder, which a SetReal failure precedes */
        for (long i = 0; i < c->n_out; i++)  /* after recording, as the Python loop's LimitCheck */
            if (!(fabs(y[i]) <= c->bound[i])) return fail(c, LIMIT, 0, n);  /* NaN fails too */
        if (n < c->n_steps) {
            s = c->do_step(c->component, n * c->h, c->h, 1);
            if (s > 1) return fail(c, DO_STEP, s, n);
        }
    }
    return OK;
}
