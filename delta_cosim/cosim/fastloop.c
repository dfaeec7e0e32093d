/* The master loop of delta_cosim/cosim/master.py (step_loop), compiled: same algorithm, same order,
 * same arithmetic, so both give bit-identical records. Python builds every table (references,
 * sensor noise, disturbance pulses) and owns every buffer; this file only indexes and copies.
 *
 * Per step n (t = n*h): read the plant outputs straight into record row n and the joint errors
 * e = theta_d - theta, de = dtheta_d - dtheta beside it; every `ratio` steps measure (quantize, add
 * noise: a standard normal draw times its std), set the references, evaluate the compiled law (CasADi's C calling
 * convention) and advance its state; on updates and disturbance edges write u = tau + d[n] (tau as
 * coupled: this update's, or with Jacobi coupling the previous one's); record that tau and S; check
 * the limits; advance the FMU by h. A force on the platform adds J(theta)^T F, from its own
 * compiled function, to u whenever u is written.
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
/* The same three calls of an FMI 3.0 plant (fmi3GetFloat64/fmi3SetFloat64/fmi3DoStep): one more
 * size, and the step's four result pointers. */
typedef int (*exchange3_fn)(void *c, const unsigned int *vr, size_t nvr, double *value, size_t nvalue);
typedef int (*do_step3_fn)(void *c, double t, double h, _Bool no_prior_state, _Bool *event, _Bool *terminate,
                           _Bool *early, double *last_time);

/* Why cosim_run returned: the one list of codes, each with the name Python reads (cosim_failure). */
#define FAILURES(X) X(OK, "ok") X(GET_REAL, "fmi2GetReal") X(SET_REAL, "fmi2SetReal") \
    X(DO_STEP, "fmi2DoStep") X(LIMIT, "limit") X(LAW, "law") X(STOPPED, "stopped")
#define AS_CODE(code, name) code,
#define AS_NAME(code, name) name,
enum { FAILURES(AS_CODE) N_FAILURES };
static const char *const failure_names[] = {FAILURES(AS_NAME)};

/* The name of failure `code` ("fmi2DoStep", "limit", ...); NULL for no such code. */
const char *cosim_failure(int code) { return code >= 0 && code < N_FAILURES ? failure_names[code] : NULL; }

/* Mirrored field by field in fastloop.py (Loop), which checks it against cosim_field at load. */
typedef struct {
    void *component;
    exchange_fn get_real, set_real;
    do_step_fn do_step;
    const unsigned int *vr_out, *vr_in;
    long n_out, n_in;       /* outputs (the plant layout's y) and torque inputs per step */
    long i_theta, i_omega;  /* where theta and omega start in y */
    law_fn law;
    const double **arg;   /* the law's inputs, in its declared order */
    double **res;         /* the law's outputs, in its declared order */
    long long *iw;
    double *w;
    double *theta, *dtheta, *theta_d, *dtheta_d, *ddtheta_d, *state;  /* law inputs this loop writes */
    const double *tau, *S, *state_next;                                /* law outputs it reads */
    double *applied;      /* 3: the tau the plant receives; == tau for Gauss-Seidel coupling */
    int jacobi;           /* 1: the plant receives the previous update's tau (master.ControllerStage) */
    int fmi3;             /* 1: get_real, set_real and do_step are the FMI 3.0 functions */
    long state_size;
    double h;
    long ratio, n_steps;
    const double *ref_theta, *ref_dtheta, *ref_ddtheta;  /* (n_steps+1) x 3 */
    const double *disturbance;                            /* (n_steps+1) x 3 */
    const unsigned char *edges;                           /* n_steps+1 */
    const double *draws;      /* n_updates x 6 standard normals (3 for theta, 3 for dtheta), or NULL */
    double noise_std, velocity_noise_std;                 /* rad, rad/s: the draws' scales */
    double quantum;                                       /* rad, 0: no quantization */
    const double *bound;                                  /* n_out */
    double *u;                                            /* n_in, the plant input buffer */
    double *rec_y, *rec_tau, *rec_S;                      /* (n_steps+1) x n_out, x 3, x 3 */
    double *rec_e, *rec_de;                               /* (n_steps+1) x 3 each */
    long count;                                           /* rows recorded */
    int failed;                                           /* OK or which call failed */
    int status;                                           /* its FMI status (or law return) */
    long where;                                           /* step of the failure */
    law_fn force_fn;      /* force_tau = J(theta)^T F of a platform force, or NULL (CasADi's convention) */
    const double **force_arg;                             /* force_theta force_in kinematics */
    double **force_res;                                   /* force_tau */
    long long *force_iw;
    double *force_w;
    double *force_theta, *force_in, *force_tau;           /* its buffers, 3 each */
    const double *force;                                  /* (n_steps+1) x 3, N */
    double *rec_force_tau;                                /* (n_steps+1) x 3 */
} Loop;

#define LOOP_FIELDS(X) X(component) X(get_real) X(set_real) X(do_step) X(vr_out) X(vr_in) X(n_out) X(n_in) \
    X(i_theta) X(i_omega) X(law) X(arg) X(res) X(iw) X(w) X(theta) X(dtheta) X(theta_d) X(dtheta_d) \
    X(ddtheta_d) X(state) X(tau) X(S) X(state_next) X(applied) X(jacobi) X(fmi3) X(state_size) X(h) X(ratio) \
    X(n_steps) X(ref_theta) X(ref_dtheta) X(ref_ddtheta) X(disturbance) X(edges) X(draws) X(noise_std) \
    X(velocity_noise_std) X(quantum) X(bound) X(u) X(rec_y) X(rec_tau) X(rec_S) X(rec_e) X(rec_de) X(count) \
    X(failed) X(status) X(where) X(force_fn) X(force_arg) X(force_res) X(force_iw) X(force_w) X(force_theta) \
    X(force_in) X(force_tau) X(force) X(rec_force_tau)
#define FIELD_NAME(field) #field,
#define FIELD_OFFSET(field) (long)offsetof(Loop, field),
static const char *const field_names[] = {LOOP_FIELDS(FIELD_NAME)};
static const long field_offsets[] = {LOOP_FIELDS(FIELD_OFFSET)};

/* Field i of Loop: its name, and its offset in *offset; NULL past the last. */
const char *cosim_field(long i, long *offset) {
    if (i < 0 || i >= (long)(sizeof field_offsets / sizeof field_offsets[0])) return NULL;
    *offset = field_offsets[i];
    return field_names[i];
}

/* sizeof(Loop), for the same check. */
long cosim_loop_size(void) { return (long)sizeof(Loop); }

static int get_outputs(Loop *c, double *y) {
    size_t n = (size_t)c->n_out;
    return c->fmi3 ? ((exchange3_fn)c->get_real)(c->component, c->vr_out, n, y, n)
                   : c->get_real(c->component, c->vr_out, n, y);
}

static int set_inputs(Loop *c) {
    size_t n = (size_t)c->n_in;
    return c->fmi3 ? ((exchange3_fn)c->set_real)(c->component, c->vr_in, n, c->u, n)
                   : c->set_real(c->component, c->vr_in, n, c->u);
}

static int step_plant(Loop *c, double t) {
    _Bool event, terminate, early;
    double last;
    return c->fmi3 ? ((do_step3_fn)c->do_step)(c->component, t, c->h, 1, &event, &terminate, &early, &last)
                   : c->do_step(c->component, t, c->h, 1);
}

static void copy3(double *dst, const double *src) { dst[0] = src[0]; dst[1] = src[1]; dst[2] = src[2]; }

static void measure(Loop *c, const double *y_theta, const double *y_omega, long k) {
    for (int j = 0; j < 3; j++) {
        /* The same operations in the same order as SensorModel.measure (rint: round half to even;
         * the noise is draw * std, rounded, then added: built with -ffp-contract=off, no fused multiply-add). */
        double th = c->quantum > 0 ? rint(y_theta[j] / c->quantum) * c->quantum : y_theta[j];
        c->theta[j] = c->draws ? th + c->draws[6 * k + j] * c->noise_std : th;
        c->dtheta[j] = c->draws ? y_omega[j] + c->draws[6 * k + 3 + j] * c->velocity_noise_std : y_omega[j];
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
        int s = get_outputs(c, y);
        if (s > 1) return fail(c, GET_REAL, s, n);
        int update = n % c->ratio == 0;
        if (update) {
            const double *y_theta = y + c->i_theta, *y_omega = y + c->i_omega;
            if (c->draws || c->quantum > 0) measure(c, y_theta, y_omega, n / c->ratio);
            else { copy3(c->theta, y_theta); copy3(c->dtheta, y_omega); }
            copy3(c->theta_d, c->ref_theta + 3 * n);
            copy3(c->dtheta_d, c->ref_dtheta + 3 * n);
            copy3(c->ddtheta_d, c->ref_ddtheta + 3 * n);
            if (c->jacobi && n) copy3(c->applied, c->tau);  /* Jacobi: the previous update's tau */
            s = c->law(c->arg, c->res, c->iw, c->w, 0);
            if (s) return fail(c, LAW, s, n);
            if (c->state_size) memcpy(c->state, c->state_next, sizeof(double) * c->state_size);
            if (c->jacobi && !n) copy3(c->applied, c->tau);  /* the first update's tau from t_0 */
        }
        if (update || c->edges[n]) {
            for (int j = 0; j < 3; j++) c->u[j] = c->applied[j] + c->disturbance[3 * n + j];
            if (c->force_fn) {  /* + J(theta_n)^T F_n at the plant's true angles, as PlatformForce.add */
                copy3(c->force_theta, y + c->i_theta);
                copy3(c->force_in, c->force + 3 * n);
                s = c->force_fn(c->force_arg, c->force_res, c->force_iw, c->force_w, 0);
                if (s) return fail(c, LAW, s, n);
                for (int j = 0; j < 3; j++) c->u[j] += c->force_tau[j];
            }
            s = set_inputs(c);
            if (s > 1) return fail(c, SET_REAL, s, n);
        }
        for (int j = 0; j < 3; j++) {  /* the record's joint errors, while the row is at hand */
            c->rec_e[3 * n + j] = c->ref_theta[3 * n + j] - y[c->i_theta + j];
            c->rec_de[3 * n + j] = c->ref_dtheta[3 * n + j] - y[c->i_omega + j];
        }
        copy3(c->rec_tau + 3 * n, c->applied);
        copy3(c->rec_S + 3 * n, c->S);
        if (c->force_fn) copy3(c->rec_force_tau + 3 * n, c->force_tau);
        c->count = n + 1;  /* row n is complete: as the Python Recorder, which a SetReal failure precedes */
        for (long i = 0; i < c->n_out; i++)  /* after recording, as the Python loop's LimitCheck */
            if (!(fabs(y[i]) <= c->bound[i])) return fail(c, LIMIT, 0, n);  /* NaN fails too */
        if (n < c->n_steps) {
            s = step_plant(c, n * c->h);
            if (s > 1) return fail(c, DO_STEP, s, n);
        }
    }
    return OK;
}
