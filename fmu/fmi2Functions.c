/* Shared, hand-written FMI 2.0 glue for every delta-cosim FMU (Co-Simulation and Model Exchange).
 *
 * The model is reached only through model.h (generated config.h + CasADi functions). Like the
 * Modelica Reference-FMUs, every FMI function declares the lifecycle states it may be called in and
 * checks them on entry; a call in the wrong state logs a message and returns fmi2Error.
 *
 * This file is the FMU's only translation unit: it includes the solvers (solver.c) and the generated
 * model (model.c) at its end, and everything but the fmi2 functions is static. The binary therefore
 * exports exactly the FMI functions, whatever the compiler flags, and the sources of two FMUs link
 * into one program when each is compiled with its own FMI2_FUNCTION_PREFIX.
 */
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"
#include "solver.h"

/* ---- lifecycle states (one bit each, so a function's allowed set is a mask) -------------------- */
enum {
    StartAndEnd = 1 << 0, Instantiated = 1 << 1, InitializationMode = 1 << 2, EventMode = 1 << 3,
    ContinuousTimeMode = 1 << 4, StepComplete = 1 << 5, Terminated = 1 << 6, Error = 1 << 7,
    /* the interfaces a function belongs to; an instance is of one of them */
    ME = 1 << 8, CS = 1 << 9
};
#define BOTH (ME | CS)
#define ALIVE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepComplete | Terminated | Error)
#define READABLE (InitializationMode | EventMode | ContinuousTimeMode | StepComplete | Terminated | Error)

/* Where each function may be called: the tables "allowed function calls" of FMI 2.0 §3.2.3 (Model
 * Exchange) and §4.2.4 (Co-Simulation), one line per function. EventMode and ContinuousTimeMode are
 * Model Exchange states, StepComplete a Co-Simulation one; this FMU's steps are synchronous and never
 * fail by fmi2Discard, so stepInProgress, stepFailed and stepCanceled do not occur. Conditions the
 * tables attach to single variables (which variables may be set where) are checked in the functions. */
#define MASK_fmi2SetDebugLogging               (BOTH | ALIVE)
#define MASK_fmi2SetupExperiment               (BOTH | Instantiated)
#define MASK_fmi2EnterInitializationMode       (BOTH | Instantiated)
#define MASK_fmi2ExitInitializationMode        (BOTH | InitializationMode)
#define MASK_fmi2Terminate                     (BOTH | EventMode | ContinuousTimeMode | StepComplete)
#define MASK_fmi2Reset                         (BOTH | ALIVE)
#define MASK_fmi2GetReal                       (BOTH | READABLE)
#define MASK_fmi2GetInteger                    (BOTH | READABLE)
#define MASK_fmi2GetBoolean                    (BOTH | READABLE)
#define MASK_fmi2GetString                     (BOTH | READABLE)
#define MASK_fmi2SetReal                       (BOTH | Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepComplete)
#define MASK_fmi2SetInteger                    (BOTH | Instantiated | InitializationMode | EventMode | StepComplete)
#define MASK_fmi2SetBoolean                    (BOTH | Instantiated | InitializationMode | EventMode | StepComplete)
#define MASK_fmi2SetString                     (BOTH | Instantiated | InitializationMode | EventMode | StepComplete)
#define MASK_fmi2GetFMUstate                   (BOTH | ALIVE)
#define MASK_fmi2SetFMUstate                   (BOTH | ALIVE)
#define MASK_fmi2FreeFMUstate                  (BOTH | ALIVE)
#define MASK_fmi2SerializedFMUstateSize        (BOTH | ALIVE)
#define MASK_fmi2SerializeFMUstate             (BOTH | ALIVE)
#define MASK_fmi2DeSerializeFMUstate           (BOTH | ALIVE)
#define MASK_fmi2GetDirectionalDerivative      (BOTH | READABLE)
#define MASK_fmi2EnterEventMode                (ME | EventMode | ContinuousTimeMode)
#define MASK_fmi2NewDiscreteStates             (ME | EventMode)
#define MASK_fmi2EnterContinuousTimeMode       (ME | EventMode)
#define MASK_fmi2CompletedIntegratorStep       (ME | ContinuousTimeMode)
#define MASK_fmi2SetTime                       (ME | ContinuousTimeMode) /* Event Mode: pure discrete-time FMUs only */
#define MASK_fmi2SetContinuousStates           (ME | ContinuousTimeMode)
#define MASK_fmi2GetEventIndicators            (ME | InitializationMode | EventMode | ContinuousTimeMode | Terminated | Error)
#define MASK_fmi2GetContinuousStates           (ME | InitializationMode | EventMode | ContinuousTimeMode | Terminated | Error)
#define MASK_fmi2GetDerivatives                (ME | InitializationMode | EventMode | ContinuousTimeMode | Terminated | Error)
#define MASK_fmi2GetNominalsOfContinuousStates (ME | Instantiated | EventMode | ContinuousTimeMode | Terminated | Error)
#define MASK_fmi2SetRealInputDerivatives       (CS | Instantiated | InitializationMode | StepComplete)
#define MASK_fmi2GetRealOutputDerivatives      (CS | StepComplete | Terminated | Error)
#define MASK_fmi2DoStep                        (CS | StepComplete)
#define MASK_fmi2CancelStep                    (CS)                    /* stepInProgress only: never */
#define MASK_fmi2GetStatus                     (CS | StepComplete | Terminated)
#define MASK_fmi2GetRealStatus                 (CS | StepComplete | Terminated)
#define MASK_fmi2GetIntegerStatus              (CS | StepComplete | Terminated)
#define MASK_fmi2GetBooleanStatus              (CS | StepComplete | Terminated)
#define MASK_fmi2GetStringStatus               (CS | StepComplete | Terminated)

/* ---- log categories (listed in modelDescription.xml in this order) ---------------------------- */
enum { LOG_EVENTS, LOG_WARNING, LOG_DISCARD, LOG_ERROR, N_CATEGORIES };
static const char* const CATEGORY_NAMES[N_CATEGORIES] = {"logEvents", "logStatusWarning", "logStatusDiscard",
                                                          "logStatusError"};

/* Everything fmi2GetFMUstate snapshots: plain values only, so serializing is a memcpy. */
typedef struct {
    int type;  /* fmi2ModelExchange or fmi2CoSimulation: a state fits only an instance of its interface */
    int state;
    int init_pending; /* parameters or inputs changed in initialization mode: recompute x0 */
    int stop_defined;
    double stop_time;
    double time;
    double r[N_REALS];
    int i[N_INTEGERS];
    double h_dopri; /* Dormand-Prince step size carried between communication steps */
} Data;

typedef struct {
    Data d;
    char* name;
    /* Copied member by member: FMI 2.0.0's fmi2CallbackFunctions has const members (not assignable). */
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment environment;
    fmi2Boolean category_on[N_CATEGORIES];
    int dirty; /* dx and y are stale with respect to x, u, p */
    long long int iw[SZ_IW + 1];
    double w[SZ_W + 1];
    double work[DOPRI_WORK(NX) + 1]; /* shared by both solvers, one at a time; DOPRI_WORK >= RK4_WORK */
} Instance;

typedef struct {
    unsigned magic;
    unsigned size;
    char guid[64]; /* a state only fits the build it came from */
    Data d;
} Snapshot;
#define SNAPSHOT_MAGIC 0x44435332u /* "DCS2" */

static const double REAL_START[N_REALS] = REAL_START_VALUES;
static const char* const REAL_NAMES[N_REALS] = REAL_VARIABLE_NAMES;
static const unsigned char REAL_TUNABLE[N_REALS] = REAL_TUNABLE_FLAGS;
static const double REAL_MIN[N_REALS] = REAL_MIN_VALUES;
static const double REAL_MAX[N_REALS] = REAL_MAX_VALUES;
static const int INTEGER_START[N_INTEGERS] = INTEGER_START_VALUES;
static const int INTEGER_MIN[N_INTEGERS] = INTEGER_MIN_VALUES;
static const int INTEGER_MAX[N_INTEGERS] = INTEGER_MAX_VALUES;
static const char* const INTEGER_NAMES[N_INTEGERS] = INTEGER_VARIABLE_NAMES;

/* ---- logging ---------------------------------------------------------------------------------- */
static void log_message(Instance* c, fmi2Status status, int category, const char* fmt, ...)
{
    char buf[1024];
    va_list ap;
    if (!c || !c->logger) return;
    /* Errors and refused values always reach the importer; other categories only when switched on. */
    if (status < fmi2Discard && !c->category_on[category]) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->logger(c->environment, c->name, status, CATEGORY_NAMES[category], "%s", buf);
}

#define ERROR(...) (log_message(c, fmi2Error, LOG_ERROR, __VA_ARGS__), fmi2Error)
#define DISCARD(...) (log_message(c, fmi2Discard, LOG_DISCARD, __VA_ARGS__), fmi2Discard)

static const char* state_name(int s)
{
    switch (s) {
    case Instantiated: return "Instantiated";
    case InitializationMode: return "InitializationMode";
    case EventMode: return "EventMode";
    case ContinuousTimeMode: return "ContinuousTimeMode";
    case StepComplete: return "StepComplete";
    case Terminated: return "Terminated";
    case Error: return "Error";
    default: return "StartAndEnd";
    }
}

static const char* interface_name(int type) { return type == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange"; }

/* Entry check of every function that takes an instance: not NULL, of the function's interface and in
 * an allowed state. fn_name is the standard's name, also when FMI2_FUNCTION_PREFIX renames the symbol. */
#define ENTER(fn)                                                                                  \
    Instance* c = (Instance*)component;                                                           \
    const char* const fn_name = #fn;                                                               \
    (void)fn_name;                                                                                 \
    if (!c) return fmi2Error;                                                                      \
    if (!(MASK_##fn & (c->d.type == fmi2CoSimulation ? CS : ME)))                                  \
        return ERROR("%s is a %s function; instance \"%s\" is %s", #fn,                           \
                     interface_name(c->d.type == fmi2CoSimulation ? fmi2ModelExchange : fmi2CoSimulation), \
                     c->name, interface_name(c->d.type));                                           \
    if (!(MASK_##fn & c->d.state))                                                                 \
        return ERROR("%s must not be called in state %s", #fn, state_name(c->d.state));

#define NULL_CHECK(p)                                                                              \
    if (!(p) && nvr > 0) return ERROR("%s: argument %s must not be NULL", fn_name, #p);

static void set_state(Instance* c, int s)
{
    log_message(c, fmi2OK, LOG_EVENTS, "%s -> %s at t = %g", state_name(c->d.state), state_name(s), c->d.time);
    c->d.state = s;
}

/* A failure of the model itself (non-finite values, a solver that gives up), as opposed to a refused
 * call: the instance goes to the Error state, from which fmi2Reset or fmi2SetFMUstate recover. */
#define FAIL(...) (set_state(c, Error), ERROR(__VA_ARGS__))

/* ---- model evaluation ------------------------------------------------------------------------- */
static int call(Instance* c, int (*fn)(const double**, double**, long long int*, double*, int),
                const double** arg, double** res)
{
    return fn(arg, res, c->iw, c->w, 0);
}

static int rhs(void* ctx, double t, const double* x, double* dx)
{
    Instance* c = (Instance*)ctx;
    const double* arg[SZ_ARG + 1] = {&t, x, c->d.r + VR_U, c->d.r + VR_P};
    double* res[SZ_RES + 1] = {dx};
    return call(c, model_ode, arg, res);
}

static int initialize_states(Instance* c)
{
    const double* arg[SZ_ARG + 1] = {&c->d.time, c->d.r + VR_U, c->d.r + VR_P};
    double* res[SZ_RES + 1] = {c->d.r + VR_X};
    c->d.init_pending = 0;
    c->dirty = 1;
    return call(c, model_initial, arg, res);
}

/* Bring x (in initialization mode), dx and y up to date with the current x, u, p. */
static fmi2Status update(Instance* c)
{
    int k;
    /* In the Error state values are for debugging only (FMI 2.0 tables, condition 7): read as they are. */
    if (c->d.state == Error) return fmi2OK;
    if (c->d.state == InitializationMode && c->d.init_pending) {
        if (initialize_states(c)) return FAIL("the initial equations failed to evaluate");
        for (k = VR_X; k < VR_X + NX; k++)
            if (!isfinite(c->d.r[k]))
                return FAIL("the initial equations give a non-finite %s: no consistent start for these parameters "
                            "(for a delta plant: are the start angles theta0 those of an assembled pose?)",
                            REAL_NAMES[k]);
    }
    if (c->dirty) {
        const double* arg[SZ_ARG + 1] = {&c->d.time, c->d.r + VR_X, c->d.r + VR_U, c->d.r + VR_P};
        double* res[SZ_RES + 1] = {c->d.r + VR_Y};
        if (rhs(c, c->d.time, c->d.r + VR_X, c->d.r + VR_DX) || call(c, model_outputs, arg, res))
            return FAIL("the model equations failed to evaluate at t = %g", c->d.time);
        for (k = VR_X; k < N_REALS; k++)
            if (!isfinite(c->d.r[k]))
                return FAIL("%s is not finite at t = %g: the model reached a singular configuration (for a delta "
                            "plant: a pose the forearms cannot close); check the inputs and start values",
                            REAL_NAMES[k], c->d.time);
        c->dirty = 0;
    }
    return fmi2OK;
}

static void reset_values(Instance* c, int type)
{
    memset(&c->d, 0, sizeof c->d);
    memcpy(c->d.r, REAL_START, sizeof c->d.r);
    memcpy(c->d.i, INTEGER_START, sizeof c->d.i);
    c->d.type = type;
    c->d.init_pending = 1;
    c->dirty = 1;
    c->d.state = Instantiated;
}


/* ---- common functions ------------------------------------------------------------------------- */
const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

/* loggingOn switches debug logging on or off: for the listed categories, or for all when none is listed. */
static fmi2Status set_logging(Instance* c, fmi2Boolean loggingOn, size_t nCategories, const fmi2String categories[])
{
    size_t k;
    int j;
    for (j = 0; j < N_CATEGORIES; j++) c->category_on[j] = loggingOn && nCategories == 0;
    if (!loggingOn) return fmi2OK;
    if (nCategories && !categories) return ERROR("fmi2SetDebugLogging: categories must not be NULL");
    for (k = 0; k < nCategories; k++) {
        for (j = 0; j < N_CATEGORIES; j++)
            if (categories[k] && !strcmp(categories[k], CATEGORY_NAMES[j])) break;
        if (j == N_CATEGORIES)
            return ERROR("fmi2SetDebugLogging: unknown log category \"%s\"; this FMU has logEvents, "
                         "logStatusWarning, logStatusDiscard and logStatusError",
                         categories[k] ? categories[k] : "(null)");
        c->category_on[j] = fmi2True;
    }
    return fmi2OK;
}

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    ENTER(fmi2SetDebugLogging)
    return set_logging(c, loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance* c;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    c = (Instance*)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->logger = functions->logger;
    c->environment = functions->componentEnvironment;
    c->name = (char*)malloc(strlen(instanceName ? instanceName : "") + 1);
    if (!c->name) {
        free(c);
        return NULL;
    }
    strcpy(c->name, instanceName ? instanceName : "");
    set_logging(c, loggingOn, 0, NULL);
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID)) {
        log_message(c, fmi2Error, LOG_ERROR, "fmi2Instantiate: GUID \"%s\" does not match this binary's %s; "
                    "the modelDescription.xml belongs to another build", fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        free(c->name);
        free(c);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        log_message(c, fmi2Error, LOG_ERROR, "fmi2Instantiate: unknown FMU type %d", (int)fmuType);
        free(c->name);
        free(c);
        return NULL;
    }
    reset_values(c, fmuType);
    log_message(c, fmi2OK, LOG_EVENTS, "instantiated %s (%s)", MODEL_NAME, interface_name(fmuType));
    return c;
}

void fmi2FreeInstance(fmi2Component component)
{
    Instance* c = (Instance*)component;
    if (!c) return;
    free(c->name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    ENTER(fmi2SetupExperiment)
    if (!isfinite(startTime)) return ERROR("fmi2SetupExperiment: startTime = %g, must be a finite time", startTime);
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))
        return ERROR("fmi2SetupExperiment: stopTime = %g, must be a finite time >= startTime = %g", stopTime, startTime);
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0))
        return ERROR("fmi2SetupExperiment: tolerance = %g, must be > 0", tolerance);
    /* An importer's tolerance is the relative tolerance of the adaptive solver. */
    if (toleranceDefined) c->d.r[VR_RTOL] = tolerance;
    c->d.time = startTime;
    c->d.stop_defined = stopTimeDefined != fmi2False;
    c->d.stop_time = stopTime;
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component)
{
    ENTER(fmi2EnterInitializationMode)
    c->d.init_pending = 1;
    set_state(c, InitializationMode);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component)
{
    fmi2Status s;
    ENTER(fmi2ExitInitializationMode)
    /* The consistent start (PHYSICS.md §4) is computed here from the parameters the importer set. */
    c->d.init_pending = 1;
    if ((s = update(c)) != fmi2OK) return s;
    c->d.h_dopri = 0.0;
    set_state(c, c->d.type == fmi2CoSimulation ? StepComplete : EventMode);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component component)
{
    ENTER(fmi2Terminate)
    set_state(c, Terminated);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component component)
{
    ENTER(fmi2Reset)
    log_message(c, fmi2OK, LOG_EVENTS, "reset to the start values");
    reset_values(c, c->d.type);
    return fmi2OK;
}

/* ---- getting and setting variables ------------------------------------------------------------ */
static int is_parameter(fmi2ValueReference vr) { return vr < VR_X; }
static int is_state(fmi2ValueReference vr) { return vr >= VR_X && vr < VR_X + NX; }

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    size_t k;
    fmi2Status s;
    int needs_update;
    ENTER(fmi2GetReal)
    NULL_CHECK(vr) NULL_CHECK(value)
    /* After fmi2DoStep the states, inputs and parameters are current; derivatives and algebraic
     * outputs are evaluated only when read (the solvers never reuse them, and a plant's master
     * usually reads states only: one RHS evaluation less per RK4 step). In initialization mode
     * any read may need the consistent start. */
    needs_update = c->d.state == InitializationMode;
    for (k = 0; k < nvr && !needs_update; k++)
        needs_update = (vr[k] >= VR_DX && vr[k] < VR_U) || vr[k] >= VR_Y;
    if (needs_update && (s = update(c)) != fmi2OK) return s;
    for (k = 0; k < nvr; k++) {
        if (vr[k] >= N_REALS) return ERROR("fmi2GetReal: unknown value reference %u", vr[k]);
        value[k] = c->d.r[vr[k]];
    }
    return fmi2OK;
}

/* The declared range of a parameter as text for messages: "[0, 1]", ">= 0". */
static const char* range_text(char* buf, size_t n, double low, double high)
{
    if (low > -DBL_MAX && high < DBL_MAX) snprintf(buf, n, "[%g, %g]", low, high);
    else if (low > -DBL_MAX) snprintf(buf, n, ">= %g", low);
    else snprintf(buf, n, "<= %g", high);
    return buf;
}

/* Which Reals fmi2SetReal takes, by state (FMI 2.0 §2.2.7 and the tables' conditions 1, 3-6):
 * parameters and inputs before and during initialization; inputs and tunable parameters in Event Mode
 * and at communication points; inputs and states in Continuous-Time Mode. Returns fmi2OK or the refusal. */
static fmi2Status check_settable(Instance* c, fmi2ValueReference r, double value)
{
    char range[64];
    const int before_exit = c->d.state & (Instantiated | InitializationMode);
    if (r >= N_REALS) return ERROR("fmi2SetReal: unknown value reference %u", r);
    if (r >= VR_Y) return ERROR("fmi2SetReal: %s is an output and cannot be set", REAL_NAMES[r]);
    if (r >= VR_X && r < VR_U && !(is_state(r) && c->d.state == ContinuousTimeMode))
        return ERROR("fmi2SetReal: %s is computed by the model and cannot be set in state %s", REAL_NAMES[r],
                     state_name(c->d.state));
    if (is_parameter(r) && !before_exit && !REAL_TUNABLE[r])
        return ERROR("fmi2SetReal: parameter %s can only be set before fmi2ExitInitializationMode", REAL_NAMES[r]);
    /* A tunable parameter changes between communication steps (CS) or in event mode (ME), never
     * during continuous integration. */
    if (is_parameter(r) && !before_exit && !(c->d.state & (EventMode | StepComplete)))
        return ERROR("fmi2SetReal: tunable parameter %s can be changed between communication steps "
                     "(Co-Simulation) or in event mode (Model Exchange), not in state %s",
                     REAL_NAMES[r], state_name(c->d.state));
    /* The variable may be set now; a value it cannot take is refused with fmi2Discard, as FMI 2.0
     * §2.2.7 (min/max) prescribes for a parameter outside its declared range. */
    if (!isfinite(value))
        return DISCARD("fmi2SetReal: %s = %g, must be a finite number; the value is not taken", REAL_NAMES[r], value);
    if (is_parameter(r) && (value < REAL_MIN[r] || value > REAL_MAX[r]))
        return DISCARD("fmi2SetReal: %s = %g is outside its declared range %s; the value is not taken",
                       REAL_NAMES[r], value, range_text(range, sizeof range, REAL_MIN[r], REAL_MAX[r]));
    if ((r == VR_RTOL || r == VR_ATOL) && !(value > 0))
        return DISCARD("fmi2SetReal: %s = %g, must be > 0; the value is not taken", REAL_NAMES[r], value);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    size_t k;
    fmi2Status s;
    ENTER(fmi2SetReal)
    NULL_CHECK(vr) NULL_CHECK(value)
    /* Marked before the loop: values set before a refused one stay set, and must not be read stale. */
    c->dirty = 1;
    if (c->d.state & (Instantiated | InitializationMode)) c->d.init_pending = 1;
    for (k = 0; k < nvr; k++) {
        if ((s = check_settable(c, vr[k], value[k])) != fmi2OK) return s;
        c->d.r[vr[k]] = value[k];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    size_t k;
    ENTER(fmi2GetInteger)
    NULL_CHECK(vr) NULL_CHECK(value)
    for (k = 0; k < nvr; k++) {
        if (vr[k] < VR_SOLVER || vr[k] >= VR_SOLVER + N_INTEGERS)
            return ERROR("fmi2GetInteger: unknown value reference %u", vr[k]);
        value[k] = c->d.i[vr[k] - VR_SOLVER];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    size_t k;
    ENTER(fmi2SetInteger)
    NULL_CHECK(vr) NULL_CHECK(value)
    for (k = 0; k < nvr; k++) {
        int j;
        if (vr[k] < VR_SOLVER || vr[k] >= VR_SOLVER + N_INTEGERS)
            return ERROR("fmi2SetInteger: unknown value reference %u", vr[k]);
        j = (int)(vr[k] - VR_SOLVER);
        if (c->d.state > InitializationMode)
            return ERROR("fmi2SetInteger: parameter %s can only be set before fmi2ExitInitializationMode",
                         INTEGER_NAMES[j]);
        if (value[k] < INTEGER_MIN[j] || value[k] > INTEGER_MAX[j]) {
            char range[64];
            return DISCARD("fmi2SetInteger: %s = %d is outside its declared range %s%s; the value is not taken",
                           INTEGER_NAMES[j], value[k],
                           range_text(range, sizeof range, INTEGER_MIN[j] == INT_MIN ? -DBL_MAX : INTEGER_MIN[j],
                                      INTEGER_MAX[j] == INT_MAX ? DBL_MAX : INTEGER_MAX[j]),
                           vr[k] == VR_SOLVER ? " (0 = RK4, 1 = Dormand-Prince)" : "");
        }
        c->d.i[j] = value[k];
    }
    return fmi2OK;
}

/* The models have no Boolean or String variables: any value reference is unknown. The function is
 * named without its fmi2 head, so that FMI2_FUNCTION_PREFIX does not rename it before ENTER pastes it. */
#define NO_VARIABLES(name)                                                                         \
    ENTER(fmi2##name)                                                                              \
    (void)value;                                                                                   \
    if (nvr > 0 && !vr) return ERROR("%s: argument vr must not be NULL", fn_name);                 \
    if (nvr > 0) return ERROR("%s: unknown value reference %u (the model has no such variables)", fn_name, vr[0]); \
    return fmi2OK;

fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{ NO_VARIABLES(GetBoolean) }
fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{ NO_VARIABLES(SetBoolean) }
fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{ NO_VARIABLES(GetString) }
fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{ NO_VARIABLES(SetString) }

/* ---- FMU state ------------------------------------------------------------------------------- */
/* A state carries its interface: a Model Exchange state (Event Mode, no solver step size) means
 * nothing to a Co-Simulation instance, and the other way round. */
static fmi2Status check_interface(Instance* c, const char* fn, const Data* d)
{
    if (d->type == c->d.type) return fmi2OK;
    return ERROR("%s: the FMU state was taken from a %s instance; \"%s\" is %s", fn, interface_name(d->type),
                 c->name, interface_name(c->d.type));
}

fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate* FMUstate)
{
    ENTER(fmi2GetFMUstate)
    if (!FMUstate) return ERROR("fmi2GetFMUstate: FMUstate must not be NULL");
    if (!*FMUstate && !(*FMUstate = malloc(sizeof(Data)))) return ERROR("fmi2GetFMUstate: out of memory");
    memcpy(*FMUstate, &c->d, sizeof(Data));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate)
{
    fmi2Status s;
    ENTER(fmi2SetFMUstate)
    if (!FMUstate) return ERROR("fmi2SetFMUstate: FMUstate must not be NULL");
    if ((s = check_interface(c, "fmi2SetFMUstate", (const Data*)FMUstate)) != fmi2OK) return s;
    memcpy(&c->d, FMUstate, sizeof(Data));
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate* FMUstate)
{
    ENTER(fmi2FreeFMUstate)
    if (FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate, size_t* size)
{
    ENTER(fmi2SerializedFMUstateSize)
    (void)FMUstate;
    if (!size) return ERROR("fmi2SerializedFMUstateSize: size must not be NULL");
    *size = sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    Snapshot s;
    ENTER(fmi2SerializeFMUstate)
    if (!FMUstate || !serializedState) return ERROR("fmi2SerializeFMUstate: NULL argument");
    if (size < sizeof s) return ERROR("fmi2SerializeFMUstate: buffer of %zu bytes, need %zu", size, sizeof s);
    memset(&s, 0, sizeof s);
    s.magic = SNAPSHOT_MAGIC;
    s.size = (unsigned)sizeof s;
    strncpy(s.guid, MODEL_GUID, sizeof s.guid - 1);
    memcpy(&s.d, FMUstate, sizeof(Data));
    memcpy(serializedState, &s, sizeof s);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte serializedState[], size_t size, fmi2FMUstate* FMUstate)
{
    Snapshot s;
    fmi2Status status;
    ENTER(fmi2DeSerializeFMUstate)
    if (!serializedState || !FMUstate) return ERROR("fmi2DeSerializeFMUstate: NULL argument");
    if (size != sizeof s) return ERROR("fmi2DeSerializeFMUstate: %zu bytes, this FMU writes %zu", size, sizeof s);
    memcpy(&s, serializedState, sizeof s);
    if (s.magic != SNAPSHOT_MAGIC || s.size != sizeof s || strncmp(s.guid, MODEL_GUID, sizeof s.guid - 1))
        return ERROR("fmi2DeSerializeFMUstate: the bytes are not a state of this FMU (GUID %s)", MODEL_GUID);
    if ((status = check_interface(c, "fmi2DeSerializeFMUstate", &s.d)) != fmi2OK) return status;
    if (!*FMUstate && !(*FMUstate = malloc(sizeof(Data)))) return ERROR("fmi2DeSerializeFMUstate: out of memory");
    memcpy(*FMUstate, &s.d, sizeof(Data));
    return fmi2OK;
}

/* ---- directional derivatives (generated from CasADi's forward-mode AD) ------------------------ */
/* In initialization mode: the initialization Jacobian of ModelStructure/InitialUnknowns. The knowns
 * are the inputs and the parameters (initial = "exact"); the unknowns the states x0, which the
 * initial equations compute, and the derivatives and outputs at the start. */
static fmi2Status initial_directional(Instance* c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                      const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                      const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    double seed_u[NU + 1] = {0}, seed_p[NP + 1] = {0}, out[2 * NX + NY + 1];
    size_t k;
    for (k = 0; k < nKnown; k++) {
        const fmi2ValueReference r = vKnown_ref[k];
        if (r < VR_P + NP) seed_p[r - VR_P] = dvKnown[k];
        else if (r == VR_RTOL || r == VR_ATOL) continue; /* solver settings: nothing at the start depends on them */
        else if (r >= VR_U && r < VR_U + NU) seed_u[r - VR_U] = dvKnown[k];
        else if (r < N_REALS)
            return ERROR("fmi2GetDirectionalDerivative: %s is not a known of initialization mode (the inputs and "
                         "the parameters are; the states are computed by the initial equations)", REAL_NAMES[r]);
        else return ERROR("fmi2GetDirectionalDerivative: value reference %u is not a Real of this FMU", r);
    }
    {
        const double* arg[SZ_ARG + 1] = {&c->d.time, c->d.r + VR_U, c->d.r + VR_P, seed_u, seed_p};
        double* res[SZ_RES + 1] = {out, out + NX, out + 2 * NX};
        if (call(c, model_initial_directional, arg, res)) return ERROR("initial directional derivative failed to evaluate");
    }
    for (k = 0; k < nUnknown; k++) {
        const fmi2ValueReference r = vUnknown_ref[k];
        if (r >= VR_X && r < VR_U) dvUnknown[k] = out[r - VR_X]; /* states, then their derivatives */
        else if (r >= VR_Y && r < N_REALS) dvUnknown[k] = out[2 * NX + r - VR_Y];
        else return ERROR("fmi2GetDirectionalDerivative: value reference %u is not an initial unknown "
                          "(a state, a derivative or an output)", r);
    }
    return fmi2OK;
}

/* After initialization: d(der(x), y)/d(x, u), the Jacobians of ModelStructure/Derivatives and Outputs. */
static fmi2Status run_directional(Instance* c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                  const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                  const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    double seed[NX + NU + 1] = {0}, out[NX + NY + 1];
    size_t k;
    for (k = 0; k < nKnown; k++) {
        const fmi2ValueReference r = vKnown_ref[k];
        if (is_state(r)) seed[r - VR_X] = dvKnown[k];
        else if (r >= VR_U && r < VR_U + NU) seed[NX + r - VR_U] = dvKnown[k];
        else return ERROR("fmi2GetDirectionalDerivative: value reference %u is not a state or an input", r);
    }
    {
        const double* arg[SZ_ARG + 1] = {&c->d.time, c->d.r + VR_X, c->d.r + VR_U, c->d.r + VR_P, seed, seed + NX};
        double* res[SZ_RES + 1] = {out, out + NX};
        if (call(c, model_directional, arg, res)) return ERROR("directional derivative failed to evaluate");
    }
    for (k = 0; k < nUnknown; k++) {
        const fmi2ValueReference r = vUnknown_ref[k];
        if (r >= VR_DX && r < VR_DX + NX) dvUnknown[k] = out[r - VR_DX];
        else if (r >= VR_Y && r < VR_Y + NY) dvUnknown[k] = out[NX + r - VR_Y];
        else if (is_state(r)) dvUnknown[k] = seed[r - VR_X];
        else return ERROR("fmi2GetDirectionalDerivative: value reference %u is not a derivative or an output", r);
    }
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    fmi2Status s;
    ENTER(fmi2GetDirectionalDerivative)
    if ((nKnown && (!vKnown_ref || !dvKnown)) || (nUnknown && (!vUnknown_ref || !dvUnknown)))
        return ERROR("fmi2GetDirectionalDerivative: NULL argument");
    if ((s = update(c)) != fmi2OK) return s;
    if (c->d.state == InitializationMode)
        return initial_directional(c, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown);
    return run_directional(c, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown);
}

/* ---- Model Exchange ---------------------------------------------------------------------------- */
fmi2Status fmi2EnterEventMode(fmi2Component component)
{
    ENTER(fmi2EnterEventMode)
    set_state(c, EventMode);
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component component, fmi2EventInfo* info)
{
    ENTER(fmi2NewDiscreteStates)
    if (!info) return ERROR("fmi2NewDiscreteStates: eventInfo must not be NULL");
    /* A purely continuous model: no discrete states, no time events. */
    memset(info, 0, sizeof *info);
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component component)
{
    ENTER(fmi2EnterContinuousTimeMode)
    set_state(c, ContinuousTimeMode);
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component component, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean* enterEventMode, fmi2Boolean* terminateSimulation)
{
    ENTER(fmi2CompletedIntegratorStep)
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation) return ERROR("fmi2CompletedIntegratorStep: NULL argument");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component component, fmi2Real time)
{
    ENTER(fmi2SetTime)
    /* No stop-time check here: integrators evaluate derivatives at trial times a little past their
     * output time (CVODE does), which is not computing the solution there. */
    if (!isfinite(time)) return ERROR("fmi2SetTime: time = %g, must be a finite time", time);
    c->d.time = time;
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component component, const fmi2Real x[], size_t nx)
{
    ENTER(fmi2SetContinuousStates)
    if (nx != NX || !x) return ERROR("fmi2SetContinuousStates: %zu states given, the model has %d", nx, NX);
    memcpy(c->d.r + VR_X, x, sizeof(double) * NX);
    c->dirty = 1;
    return fmi2OK;
}

/* Copy the NX values of the block at offset (states or derivatives) after bringing them up to date. */
static fmi2Status get_block(Instance* c, const char* fn, fmi2Real out[], size_t n, int offset)
{
    fmi2Status s;
    if (n != NX || !out) return ERROR("%s: %zu values asked, the model has %d states", fn, n, NX);
    if ((s = update(c)) != fmi2OK) return s;
    memcpy(out, c->d.r + offset, sizeof(double) * NX);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component component, fmi2Real derivatives[], size_t nx)
{
    ENTER(fmi2GetDerivatives)
    return get_block(c, fn_name, derivatives, nx, VR_DX);
}

fmi2Status fmi2GetEventIndicators(fmi2Component component, fmi2Real eventIndicators[], size_t ni)
{
    ENTER(fmi2GetEventIndicators)
    (void)eventIndicators;
    if (ni != 0) return ERROR("fmi2GetEventIndicators: %zu indicators asked, the model has none", ni);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component component, fmi2Real x[], size_t nx)
{
    ENTER(fmi2GetContinuousStates)
    return get_block(c, fn_name, x, nx, VR_X);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component component, fmi2Real x_nominal[], size_t nx)
{
    size_t k;
    ENTER(fmi2GetNominalsOfContinuousStates)
    if (nx != NX || !x_nominal)
        return ERROR("fmi2GetNominalsOfContinuousStates: %zu nominals asked, the model has %d states", nx, NX);
    for (k = 0; k < nx; k++) x_nominal[k] = 1.0;
    return fmi2OK;
}

/* ---- Co-Simulation ---------------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    ENTER(fmi2SetRealInputDerivatives)
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    return ERROR("fmi2SetRealInputDerivatives: inputs are held constant over a step (canInterpolateInputs=false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    size_t k;
    fmi2Status s;
    double dy[NX + NY + 1];
    ENTER(fmi2GetRealOutputDerivatives)
    NULL_CHECK(vr) NULL_CHECK(order) NULL_CHECK(value)
    if (nvr == 0) return fmi2OK;
    if ((s = update(c)) != fmi2OK) return s;
    {
        /* dy/dt = dy/dx * dx/dt with the inputs held: a directional derivative along dx. */
        const double zero_u[NU + 1] = {0};
        const double* arg[SZ_ARG + 1] = {&c->d.time, c->d.r + VR_X, c->d.r + VR_U, c->d.r + VR_P, c->d.r + VR_DX, zero_u};
        double* res[SZ_RES + 1] = {dy, dy + NX};
        if (call(c, model_directional, arg, res)) return ERROR("output derivatives failed to evaluate");
    }
    for (k = 0; k < nvr; k++) {
        if (order[k] != 1) return ERROR("fmi2GetRealOutputDerivatives: order %d, only 1 is provided", order[k]);
        if (is_state(vr[k])) value[k] = c->d.r[VR_DX + vr[k] - VR_X];
        else if (vr[k] >= VR_Y && vr[k] < VR_Y + NY) value[k] = dy[NX + vr[k] - VR_Y];
        else return ERROR("fmi2GetRealOutputDerivatives: value reference %u is not an output", vr[k]);
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    int rc, k;
    double* x;
    ENTER(fmi2DoStep)
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!isfinite(currentCommunicationPoint))
        return ERROR("fmi2DoStep: currentCommunicationPoint = %g, must be a finite time", currentCommunicationPoint);
    if (!(communicationStepSize > 0 && isfinite(communicationStepSize)))
        return ERROR("fmi2DoStep: communicationStepSize = %g at t = %g, must be finite and > 0", communicationStepSize,
                     currentCommunicationPoint);
    if (fabs(currentCommunicationPoint - c->d.time) > 1e-9 * (1.0 + fabs(c->d.time)))
        return ERROR("fmi2DoStep: currentCommunicationPoint = %.17g but the FMU is at t = %.17g",
                     currentCommunicationPoint, c->d.time);
    /* FMI 2.0 §2.1.6: a step past the stop time given to fmi2SetupExperiment is an error. */
    if (c->d.stop_defined && currentCommunicationPoint + communicationStepSize >
                                 c->d.stop_time + 1e-9 * (1.0 + fabs(c->d.stop_time)))
        return ERROR("fmi2DoStep: the step from t = %.17g to %.17g goes past the stop time %.17g given to "
                     "fmi2SetupExperiment", currentCommunicationPoint, currentCommunicationPoint + communicationStepSize,
                     c->d.stop_time);
    x = c->d.r + VR_X;
    if (c->d.i[0] == 0) /* i[0] = solver, i[1] = n_substeps */
        rc = rk4_advance(rhs, c, NX, currentCommunicationPoint, x, communicationStepSize, c->d.i[1], c->work);
    else
        rc = dopri_advance(rhs, c, NX, currentCommunicationPoint, x, communicationStepSize, c->d.r[VR_RTOL],
                           c->d.r[VR_ATOL], &c->d.h_dopri, 1000000L, c->work);
    for (k = 0; k < NX && rc == 0; k++)
        if (!isfinite(x[k])) rc = 2;
    /* t = t_n + h from the importer's own communication point, so time does not drift. */
    c->d.time = currentCommunicationPoint + communicationStepSize;
    c->dirty = 1;
    if (rc)
        return FAIL("fmi2DoStep: the %s solver failed between t = %g and %g (%s)",
                    c->d.i[0] == 0 ? "RK4" : "Dormand-Prince", currentCommunicationPoint, c->d.time,
                    rc == 1 ? "step size underflow or too many steps; loosen rtol/atol"
                            : "non-finite states; reduce the step size or check the inputs");
    /* der(x) and algebraic outputs at the new state are computed when read (see fmi2GetReal);
     * a non-finite one is reported then, or by the next step, which meets it in its first stage. */
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component component)
{
    ENTER(fmi2CancelStep)
    return fmi2Error; /* not reached: the mask allows no state */
}

/* Status queries: the kinds a synchronous FMU can answer (fmi2LastSuccessfulTime, fmi2Terminated);
 * for the others FMI 2.0 §4.2.3 prescribes fmi2Discard ("a status the slave cannot retrieve"). */
static const char* const STATUS_KIND_NAMES[] = {"fmi2DoStepStatus", "fmi2PendingStatus", "fmi2LastSuccessfulTime",
                                                "fmi2Terminated"};

static fmi2Status no_status(Instance* c, const char* fn, fmi2StatusKind s)
{
    return DISCARD("%s: status kind %s is not provided: %s", fn,
                   (unsigned)s < 4 ? STATUS_KIND_NAMES[s] : "(unknown)",
                   s == fmi2DoStepStatus || s == fmi2PendingStatus ? "fmi2DoStep never returns fmi2Pending"
                                                                   : "it is not of this function's type");
}

#define STATUS_GETTER(name, T, kind, expr)                                                         \
    fmi2Status fmi2##name(fmi2Component component, const fmi2StatusKind s, T* value)              \
    {                                                                                              \
        ENTER(fmi2##name)                                                                          \
        if (!value) return ERROR("%s: value must not be NULL", fn_name);                           \
        if ((int)s != (kind)) return no_status(c, fn_name, s);                                     \
        *value = (expr);                                                                           \
        return fmi2OK;                                                                             \
    }

STATUS_GETTER(GetStatus, fmi2Status, -1, fmi2OK)
STATUS_GETTER(GetIntegerStatus, fmi2Integer, -1, 0)
STATUS_GETTER(GetStringStatus, fmi2String, -1, "")
STATUS_GETTER(GetRealStatus, fmi2Real, fmi2LastSuccessfulTime, c->d.time)
STATUS_GETTER(GetBooleanStatus, fmi2Boolean, fmi2Terminated, fmi2False)

/* ---- the solvers and the generated model, compiled into this translation unit ----------------- */
#include "solver.c"
/* CasADi writes an API per function (n_in, sparsity_out, work, ...) that the glue does not call, and
 * arguments its functions ignore: not warnings about this FMU. */
#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
#include "model.c"
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif
