/* The master's integrator of a Model Exchange FMU: one communication step of a plant that has no
 * solver of its own, with the calling sequence of FMI 2.0 section 3.2.3.
 *
 * The integration is the one our Co-Simulation FMUs do inside fmi2DoStep, the very same C
 * (fmu/solver.c is compiled into this library): fixed-step RK4 with n substeps, or adaptive
 * Dormand-Prince 5(4) with rtol/atol. Its right-hand side sets the time and the states and reads
 * the derivatives through the FMU. After every substep (RK4) or communication step (DP5):
 * fmi2CompletedIntegratorStep; the event indicators are compared with their previous signs, and a
 * sign change (a state event) is located by bisection in time, integrating again from the start of
 * the interval, to 1e-12 s relative. Time events (nextEventTime) end a substep early. At an event:
 * fmi2EnterEventMode, fmi2NewDiscreteStates until no new discrete states are needed,
 * fmi2EnterContinuousTimeMode, and the states read again if their values changed.
 *
 * me_do_step, me_get_real and me_set_real have the signatures of fmi2DoStep, fmi2GetReal and
 * fmi2SetReal with an MEStepper in place of the component, so the compiled master loop drives an
 * ME plant exactly as a CS one.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>
#include "solver.h"

typedef struct {
    int newDiscreteStatesNeeded, terminateSimulation, nominalsOfContinuousStatesChanged,
        valuesOfContinuousStatesChanged, nextEventTimeDefined;
    double nextEventTime;
} EventInfo; /* fmi2EventInfo */

typedef int (*set_time_fn)(void *c, double t);
typedef int (*vector_fn)(void *c, double *v, size_t n); /* Set/GetContinuousStates, GetDerivatives, GetEventIndicators */
typedef int (*completed_fn)(void *c, int no_prior, int *enter_event_mode, int *terminate);
typedef int (*mode_fn)(void *c);
typedef int (*new_states_fn)(void *c, EventInfo *info);
typedef int (*exchange_fn)(void *c, const unsigned int *vr, size_t n, double *value);

enum { METHOD_RK4 = 0, METHOD_DOPRI = 1 };

typedef struct {
    void *component;
    set_time_fn set_time;
    vector_fn set_states, get_states, get_derivatives, get_indicators;
    completed_fn completed;
    mode_fn enter_event_mode, enter_continuous_time_mode;
    new_states_fn new_discrete_states;
    exchange_fn get_real, set_real;
    long nx, nz;
    double *x, *x0, *z, *z0, *work;   /* nx, nx, nz, nz, DOPRI_WORK(nx) */
    int method;
    long substeps;
    double rtol, atol, h_dopri;
    int time_event;                   /* a time event is pending at next_event_time */
    double next_event_time;
    long events;                      /* events handled so far (time, state and step events) */
    int failed;                       /* 0, or the FMI status / solver code of the failure */
} MEStepper;

/* Mirrored field by field in model_exchange.py, which checks it against me_field at load. */
#define STEPPER_FIELDS(X) X(component) X(set_time) X(set_states) X(get_states) X(get_derivatives) \
    X(get_indicators) X(completed) X(enter_event_mode) X(enter_continuous_time_mode) X(new_discrete_states) \
    X(get_real) X(set_real) X(nx) X(nz) X(x) X(x0) X(z) X(z0) X(work) X(method) X(substeps) X(rtol) X(atol) \
    X(h_dopri) X(time_event) X(next_event_time) X(events) X(failed)
#define FIELD_NAME(field) #field,
#define FIELD_OFFSET(field) (long)offsetof(MEStepper, field),
static const char *const field_names[] = {STEPPER_FIELDS(FIELD_NAME)};
static const long field_offsets[] = {STEPPER_FIELDS(FIELD_OFFSET)};

const char *me_field(long i, long *offset) {
    if (i < 0 || i >= (long)(sizeof field_offsets / sizeof field_offsets[0])) return NULL;
    *offset = field_offsets[i];
    return field_names[i];
}

long me_stepper_size(void) { return (long)sizeof(MEStepper); }

static int rhs(void *ctx, double t, const double *x, double *dx) {
    MEStepper *s = (MEStepper *)ctx;
    int st = s->set_time(s->component, t);
    if (st > 1) return -st;
    st = s->set_states(s->component, (double *)x, (size_t)s->nx);
    if (st > 1) return -st;
    st = s->get_derivatives(s->component, dx, (size_t)s->nx);
    return st > 1 ? -st : 0;
}

/* Integrate s->x from t over h (one RK4 step of n substeps, or DP5), and leave the FMU at t + h. */
static int integrate(MEStepper *s, double t, double h, long n) {
    int rc = s->method == METHOD_RK4 ? rk4_advance(rhs, s, (int)s->nx, t, s->x, h, (int)n, s->work)
                                      : dopri_advance(rhs, s, (int)s->nx, t, s->x, h, s->rtol, s->atol,
                                                      &s->h_dopri, 1000000L, s->work);
    if (rc) return rc;
    int st = s->set_time(s->component, t + h);
    if (st <= 1) st = s->set_states(s->component, s->x, (size_t)s->nx);
    return st > 1 ? -st : 0;
}

static int crossed(const MEStepper *s) {
    for (long i = 0; i < s->nz; i++)
        if ((s->z0[i] > 0) != (s->z[i] > 0)) return 1;
    return 0;
}

/* Event mode at the FMU's current time: iterate the discrete states, back to continuous time. */
static int handle_event(MEStepper *s) {
    EventInfo info;
    int st = s->enter_event_mode(s->component);
    if (st > 1) return -st;
    memset(&info, 0, sizeof info);
    info.newDiscreteStatesNeeded = 1;
    for (int k = 0; info.newDiscreteStatesNeeded && !info.terminateSimulation; k++) {
        if (k == 1000) return -3;  /* an FMU that never settles */
        st = s->new_discrete_states(s->component, &info);
        if (st > 1) return -st;
    }
    if (info.terminateSimulation) return -3;
    st = s->enter_continuous_time_mode(s->component);
    if (st > 1) return -st;
    if (info.valuesOfContinuousStatesChanged) {
        st = s->get_states(s->component, s->x, (size_t)s->nx);
        if (st > 1) return -st;
    }
    s->time_event = info.nextEventTimeDefined;
    s->next_event_time = info.nextEventTime;
    s->events++;
    if (s->nz) {
        st = s->get_indicators(s->component, s->z0, (size_t)s->nz);
        if (st > 1) return -st;
    }
    return 0;
}

/* One interval [t, t + h] of n RK4 substeps (or DP5) from s->x, with its events. */
static int interval(MEStepper *s, double t, double h, long n) {
    int rc, st, enter = 0, terminate = 0;
    if (s->nz) memcpy(s->x0, s->x, sizeof(double) * s->nx);
    double h_dopri = s->h_dopri;
    if ((rc = integrate(s, t, h, n))) return rc;
    if (s->nz) {
        st = s->get_indicators(s->component, s->z, (size_t)s->nz);
        if (st > 1) return -st;
        if (crossed(s)) {  /* a state event inside: bisect for its time, integrating again from t */
            double lo = 0.0, hi = h;
            while (hi - lo > 1e-12 * (1.0 + fabs(t))) {
                double mid = 0.5 * (lo + hi);
                memcpy(s->x, s->x0, sizeof(double) * s->nx);
                s->h_dopri = h_dopri;
                if ((rc = integrate(s, t, mid, 1))) return rc;
                st = s->get_indicators(s->component, s->z, (size_t)s->nz);
                if (st > 1) return -st;
                if (crossed(s)) hi = mid; else lo = mid;
            }
            memcpy(s->x, s->x0, sizeof(double) * s->nx);
            s->h_dopri = h_dopri;
            if ((rc = integrate(s, t, hi, 1))) return rc;
            st = s->completed(s->component, 1, &enter, &terminate);
            if (st > 1) return -st;
            if ((rc = handle_event(s))) return rc;
            /* the rest of the interval, after the event */
            return hi < h ? interval(s, t + hi, h - hi, 1) : 0;
        }
    }
    st = s->completed(s->component, 1, &enter, &terminate);
    if (st > 1) return -st;
    if (terminate) return -3;
    if (enter) return handle_event(s);  /* a step event */
    if (s->nz) memcpy(s->z0, s->z, sizeof(double) * s->nz);
    return 0;
}

/* Advance the FMU from t by h, as fmi2DoStep would. Returns an fmi2Status (0 OK, 3 Error). */
int me_do_step(MEStepper *s, double t, double h, int no_prior) {
    (void)no_prior;
    long n = s->method == METHOD_RK4 ? s->substeps : 1;
    double sub = h / n;
    s->failed = 0;
    if (!s->time_event && !s->nz) {  /* no events possible: exactly the CS solver's step */
        int rc = integrate(s, t, h, n);
        int enter = 0, terminate = 0;
        if (!rc) {
            int st = s->completed(s->component, 1, &enter, &terminate);
            rc = st > 1 ? -st : terminate ? -3 : enter ? handle_event(s) : 0;
        }
        s->failed = rc;
        return rc ? 3 : 0;
    }
    for (long k = 0; k < n; k++) {
        double ta = t + k * sub, tb = k + 1 == n ? t + h : t + (k + 1) * sub;
        int rc;
        /* a time event inside this substep: integrate up to it, handle it, then the rest */
        while (s->time_event && s->next_event_time > ta && s->next_event_time < tb) {
            double te = s->next_event_time;
            if ((rc = interval(s, ta, te - ta, 1)) || (rc = handle_event(s))) { s->failed = rc; return 3; }
            ta = te;
        }
        if ((rc = interval(s, ta, tb - ta, 1))) { s->failed = rc; return 3; }
        if (s->time_event && s->next_event_time <= tb && (rc = handle_event(s))) { s->failed = rc; return 3; }
    }
    return 0;
}

int me_get_real(MEStepper *s, const unsigned int *vr, size_t n, double *value) {
    return s->get_real(s->component, vr, n, value);
}

int me_set_real(MEStepper *s, const unsigned int *vr, size_t n, double *value) {
    return s->set_real(s->component, vr, n, value);
}
