/* Shared, hand-written FMI 2.0 glue for every delta-cosim FMU (Co-Simulation and Model Exchange).
 *
 * The model is reached only through model.h (generated config.h + CasADi functions). Like the
 * Modelica Reference-FMUs, every FMI function declares the lifecycle states it may be called in and
 * checks them on entry; a call in the wrong state logs a message and returns fmi2Error.
 */
/* strdup is POSIX: a strict ISO C compiler (CC="gcc -std=c11") declares it only with this; undeclared,
 * it returns a truncated int and the instance name crashes fmi2FreeInstance. */
#define _POSIX_C_SOURCE 200809L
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
    ContinuousTimeMode = 1 << 4, StepComplete = 1 << 5, Terminated = 1 << 6, Error = 1 << 7
};
#define ANY_ALIVE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepComplete | Terminated | Error)
#define AFTER_INIT (InitializationMode | EventMode | ContinuousTimeMode | StepComplete | Terminated | Error)
#define RUNNING (EventMode | ContinuousTimeMode | StepComplete)
#define TUNABLE_STATES (EventMode | StepComplete) /* where tunable parameters may change after initialization */

#define MASK_fmi2SetDebugLogging ANY_ALIVE
#define MASK_fmi2FreeInstance ANY_ALIVE
#define MASK_fmi2SetupExperiment Instantiated
#define MASK_fmi2EnterInitializationMode Instantiated
#define MASK_fmi2ExitInitializationMode InitializationMode
#define MASK_fmi2Terminate (RUNNING | Error)
#define MASK_fmi2Reset ANY_ALIVE
#define MASK_fmi2GetVariable AFTER_INIT
#define MASK_fmi2SetVariable (Instantiated | InitializationMode | RUNNING)
#define MASK_fmi2FMUstate ANY_ALIVE
#define MASK_fmi2GetDirectionalDerivative AFTER_INIT
#define MASK_fmi2EnterEventMode (EventMode | ContinuousTimeMode)
#define MASK_fmi2NewDiscreteStates EventMode
#define MASK_fmi2EnterContinuousTimeMode EventMode
#define MASK_fmi2CompletedIntegratorStep ContinuousTimeMode
#define MASK_fmi2SetTime (EventMode | ContinuousTimeMode)
#define MASK_fmi2SetContinuousStates ContinuousTimeMode
#define MASK_fmi2GetDerivatives (EventMode | ContinuousTimeMode | Terminated | Error)
#define MASK_fmi2GetContinuousStates AFTER_INIT
#define MASK_fmi2SetRealInputDerivatives (Instantiated | InitializationMode | StepComplete)
#define MASK_fmi2GetRealOutputDerivatives (StepComplete | Terminated | Error)
#define MASK_fmi2DoStep StepComplete
#define MASK_fmi2GetStatus (StepComplete | Terminated)

/* ---- log categories (listed in modelDescription.xml in this order) ---------------------------- */
enum { LOG_EVENTS, LOG_WARNING, LOG_ERROR, N_CATEGORIES };
static const char* CATEGORY_NAMES[N_CATEGORIES] = {"logEvents", "logStatusWarning", "logStatusError"};

/* Everything fmi2GetFMUstate snapshots: plain values only, so serializing is a memcpy. */
typedef struct {
    int state;
    int init_pending; /* parameters or inputs changed in initialization mode: recompute x0 */
    double time;
    double r[N_REALS];
    int i[N_INTEGERS];
    double h_dopri; /* Dormand-Prince step size carried between communication steps */
} Data;

typedef struct {
    Data d;
    char* name;
    fmi2Type type;
    fmi2CallbackFunctions cb;
    fmi2Boolean logging;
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
#define SNAPSHOT_MAGIC 0x44435331u /* "DCS1" */

static const double REAL_START[N_REALS] = REAL_START_VALUES;
static const char* REAL_NAMES[N_REALS] = REAL_VARIABLE_NAMES;
static const unsigned char REAL_TUNABLE[N_REALS] = REAL_TUNABLE_FLAGS;
static const int INTEGER_START[N_INTEGERS] = INTEGER_START_VALUES;

/* ---- logging ---------------------------------------------------------------------------------- */
static void log_message(Instance* c, fmi2Status status, int category, const char* fmt, ...)
{
    char buf[1024];
    va_list ap;
    if (!c || !c->cb.logger) return;
    /* Errors always reach the importer; other categories only when switched on. */
    if (status < fmi2Error && !(c->logging && c->category_on[category])) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->cb.logger(c->cb.componentEnvironment, c->name, status, CATEGORY_NAMES[category], "%s", buf);
}

#define ERROR(...) (log_message(c, fmi2Error, LOG_ERROR, __VA_ARGS__), fmi2Error)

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

/* Entry check of every function that takes an instance: not NULL and in an allowed state. */
#define ENTER(fn)                                                                                  \
    Instance* c = (Instance*)component;                                                           \
    if (!c) return fmi2Error;                                                                      \
    if (!(c->d.state & MASK_##fn)) {                                                               \
        log_message(c, fmi2Error, LOG_ERROR, "%s must not be called in state %s", #fn,             \
                    state_name(c->d.state));                                                       \
        return fmi2Error;                                                                          \
    }

#define NULL_CHECK(p)                                                                              \
    if (!(p) && nvr > 0) return ERROR("%s: argument %s must not be NULL", __func__, #p);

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
    if (c->d.state == InitializationMode && c->d.init_pending) {
        if (initialize_states(c)) return ERROR("the initial equations failed to evaluate");
        for (k = VR_X; k < VR_X + NX; k++)
            if (!isfinite(c->d.r[k]))
                return ERROR("the initial equations give a non-finite %s: no consistent start for these parameters "
                             "(for a delta plant: are the start angles theta0 those of an assembled pose?)",
                             REAL_NAMES[k]);
    }
    if (c->dirty) {
        const double* arg[SZ_ARG + 1] = {&c->d.time, c->d.r + VR_X, c->d.r + VR_U, c->d.r + VR_P};
        double* res[SZ_RES + 1] = {c->d.r + VR_Y};
        if (rhs(c, c->d.time, c->d.r + VR_X, c->d.r + VR_DX) || call(c, model_outputs, arg, res))
            return ERROR("the model equations failed to evaluate at t = %g", c->d.time);
        for (k = VR_X; k < N_REALS; k++)
            if (!isfinite(c->d.r[k]))
                return ERROR("%s is not finite at t = %g: the model reached a singular configuration (for a delta "
                             "plant: a pose the forearms cannot close); check the inputs and start values",
                             REAL_NAMES[k], c->d.time);
        c->dirty = 0;
    }
    return fmi2OK;
}

static void set_state(Instance* c, int s)
{
    log_message(c, fmi2OK, LOG_EVENTS, "%s -> %s at t = %g", state_name(c->d.state), state_name(s), c->d.time);
    c->d.state = s;
}

static void reset_values(Instance* c)
{
    memset(&c->d, 0, sizeof c->d);
    memcpy(c->d.r, REAL_START, sizeof c->d.r);
    memcpy(c->d.i, INTEGER_START, sizeof c->d.i);
    c->d.init_pending = 1;
    c->dirty = 1;
    c->d.state = Instantiated;
}

/* ---- common functions ------------------------------------------------------------------------- */
const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    size_t k;
    int j;
    ENTER(fmi2SetDebugLogging)
    c->logging = loggingOn;
    if (nCategories == 0)
        for (j = 0; j < N_CATEGORIES; j++) c->category_on[j] = loggingOn;
    for (k = 0; k < nCategories; k++) {
        for (j = 0; j < N_CATEGORIES; j++)
            if (categories[k] && !strcmp(categories[k], CATEGORY_NAMES[j])) break;
        if (j == N_CATEGORIES)
            return ERROR("fmi2SetDebugLogging: unknown log category \"%s\"", categories[k] ? categories[k] : "(null)");
        c->category_on[j] = loggingOn;
    }
    return fmi2OK;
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
    c->cb = *functions;
    c->name = strdup(instanceName ? instanceName : "");
    c->type = fmuType;
    c->logging = loggingOn;
    c->category_on[LOG_ERROR] = c->category_on[LOG_WARNING] = fmi2True;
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
    reset_values(c);
    log_message(c, fmi2OK, LOG_EVENTS, "instantiated %s (%s)", MODEL_NAME,
                fmuType == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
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
    (void)stopTimeDefined;
    (void)stopTime;
    /* An importer's tolerance is the relative tolerance of the adaptive solver. */
    if (toleranceDefined && tolerance > 0) c->d.r[VR_RTOL] = tolerance;
    c->d.time = startTime;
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
    set_state(c, c->type == fmi2CoSimulation ? StepComplete : EventMode);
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
    reset_values(c);
    return fmi2OK;
}

/* ---- getting and setting variables ------------------------------------------------------------ */
static int is_parameter(fmi2ValueReference vr) { return vr < VR_X; }

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    size_t k;
    fmi2Status s;
    int needs_update;
    ENTER(fmi2GetVariable)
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

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    size_t k;
    ENTER(fmi2SetVariable)
    NULL_CHECK(vr) NULL_CHECK(value)
    /* Marked before the loop: values set before a refused one stay set, and must not be read stale. */
    c->dirty = 1;
    if (c->d.state & (Instantiated | InitializationMode)) c->d.init_pending = 1;
    for (k = 0; k < nvr; k++) {
        const fmi2ValueReference r = vr[k];
        if (r >= N_REALS) return ERROR("fmi2SetReal: unknown value reference %u", r);
        if (r >= VR_X && r < VR_U) return ERROR("fmi2SetReal: %s is computed by the model and cannot be set", REAL_NAMES[r]);
        if (r >= VR_Y) return ERROR("fmi2SetReal: %s is an output and cannot be set", REAL_NAMES[r]);
        if (is_parameter(r) && c->d.state > InitializationMode && !REAL_TUNABLE[r])
            return ERROR("fmi2SetReal: parameter %s can only be set before fmi2ExitInitializationMode", REAL_NAMES[r]);
        /* FMI 2.0: a tunable parameter changes between communication steps (CS) or in event mode
         * (ME), never during continuous integration. dirty (above) makes der(x) and y follow it. */
        if (is_parameter(r) && !(c->d.state & (Instantiated | InitializationMode | TUNABLE_STATES)))
            return ERROR("fmi2SetReal: tunable parameter %s can be changed between communication steps "
                         "(Co-Simulation) or in event mode (Model Exchange), not in state %s",
                         REAL_NAMES[r], state_name(c->d.state));
        if ((r == VR_RTOL || r == VR_ATOL) && !(value[k] > 0))
            return ERROR("fmi2SetReal: %s = %g must be > 0", REAL_NAMES[r], value[k]);
        c->d.r[r] = value[k];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    size_t k;
    ENTER(fmi2GetVariable)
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
    ENTER(fmi2SetVariable)
    NULL_CHECK(vr) NULL_CHECK(value)
    for (k = 0; k < nvr; k++) {
        if (vr[k] < VR_SOLVER || vr[k] >= VR_SOLVER + N_INTEGERS)
            return ERROR("fmi2SetInteger: unknown value reference %u", vr[k]);
        if (c->d.state > InitializationMode)
            return ERROR("fmi2SetInteger: solver parameters can only be set before fmi2ExitInitializationMode");
        if (vr[k] == VR_SOLVER && (value[k] < 0 || value[k] > 1))
            return ERROR("fmi2SetInteger: solver = %d, must be 0 (RK4) or 1 (Dormand-Prince)", value[k]);
        if (vr[k] == VR_N_SUBSTEPS && value[k] < 1)
            return ERROR("fmi2SetInteger: n_substeps = %d, must be >= 1", value[k]);
        c->d.i[vr[k] - VR_SOLVER] = value[k];
    }
    return fmi2OK;
}

/* The models have no Boolean or String variables: any value reference is unknown. */
#define NO_VARIABLES(fn, mask)                                                                     \
    ENTER(mask)                                                                                    \
    (void)value;                                                                                   \
    if (nvr > 0) return ERROR(#fn ": unknown value reference %u (the model has no such variables)", vr[0]); \
    return fmi2OK;

fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{ NO_VARIABLES(fmi2GetBoolean, fmi2GetVariable) }
fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{ NO_VARIABLES(fmi2SetBoolean, fmi2SetVariable) }
fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{ NO_VARIABLES(fmi2GetString, fmi2GetVariable) }
fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{ NO_VARIABLES(fmi2SetString, fmi2SetVariable) }

/* ---- FMU state ------------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate* FMUstate)
{
    ENTER(fmi2FMUstate)
    if (!FMUstate) return ERROR("fmi2GetFMUstate: FMUstate must not be NULL");
    if (!*FMUstate && !(*FMUstate = malloc(sizeof(Data)))) return ERROR("fmi2GetFMUstate: out of memory");
    memcpy(*FMUstate, &c->d, sizeof(Data));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate)
{
    ENTER(fmi2FMUstate)
    if (!FMUstate) return ERROR("fmi2SetFMUstate: FMUstate must not be NULL");
    memcpy(&c->d, FMUstate, sizeof(Data));
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate* FMUstate)
{
    ENTER(fmi2FMUstate)
    if (FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate, size_t* size)
{
    ENTER(fmi2FMUstate)
    (void)FMUstate;
    if (!size) return ERROR("fmi2SerializedFMUstateSize: size must not be NULL");
    *size = sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    Snapshot s;
    ENTER(fmi2FMUstate)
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
    ENTER(fmi2FMUstate)
    if (!serializedState || !FMUstate) return ERROR("fmi2DeSerializeFMUstate: NULL argument");
    if (size != sizeof s) return ERROR("fmi2DeSerializeFMUstate: %zu bytes, this FMU writes %zu", size, sizeof s);
    memcpy(&s, serializedState, sizeof s);
    if (s.magic != SNAPSHOT_MAGIC || s.size != sizeof s || strncmp(s.guid, MODEL_GUID, sizeof s.guid - 1))
        return ERROR("fmi2DeSerializeFMUstate: the bytes are not a state of this FMU (GUID %s)", MODEL_GUID);
    if (!*FMUstate && !(*FMUstate = malloc(sizeof(Data)))) return ERROR("fmi2DeSerializeFMUstate: out of memory");
    memcpy(*FMUstate, &s.d, sizeof(Data));
    return fmi2OK;
}

/* ---- directional derivatives (generated from CasADi's forward-mode AD) ------------------------ */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    double seed[NX + NU + 1] = {0}, out[NX + NY + 1];
    size_t k;
    fmi2Status s;
    ENTER(fmi2GetDirectionalDerivative)
    if ((nKnown && (!vKnown_ref || !dvKnown)) || (nUnknown && (!vUnknown_ref || !dvUnknown)))
        return ERROR("fmi2GetDirectionalDerivative: NULL argument");
    if ((s = update(c)) != fmi2OK) return s;
    for (k = 0; k < nKnown; k++) {
        const fmi2ValueReference r = vKnown_ref[k];
        if (r >= VR_X && r < VR_X + NX) seed[r - VR_X] = dvKnown[k];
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
        else if (r >= VR_X && r < VR_X + NX) dvUnknown[k] = seed[r - VR_X];
        else return ERROR("fmi2GetDirectionalDerivative: value reference %u is not a derivative or an output", r);
    }
    return fmi2OK;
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
    return get_block(c, "fmi2GetDerivatives", derivatives, nx, VR_DX);
}

fmi2Status fmi2GetEventIndicators(fmi2Component component, fmi2Real eventIndicators[], size_t ni)
{
    ENTER(fmi2GetVariable)
    (void)eventIndicators;
    if (ni != 0) return ERROR("fmi2GetEventIndicators: %zu indicators asked, the model has none", ni);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component component, fmi2Real x[], size_t nx)
{
    ENTER(fmi2GetContinuousStates)
    return get_block(c, "fmi2GetContinuousStates", x, nx, VR_X);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component component, fmi2Real x_nominal[], size_t nx)
{
    size_t k;
    ENTER(fmi2GetContinuousStates)
    if (nx != NX || !x_nominal) return ERROR("fmi2GetNominalsOfContinuousStates: %zu asked, the model has %d", nx, NX);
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
        if (vr[k] >= VR_X && vr[k] < VR_X + NX) value[k] = c->d.r[VR_DX + vr[k] - VR_X];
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
    if (!(communicationStepSize > 0))
        return ERROR("fmi2DoStep: communicationStepSize = %g at t = %g, must be > 0", communicationStepSize,
                     currentCommunicationPoint);
    if (fabs(currentCommunicationPoint - c->d.time) > 1e-9 * (1.0 + fabs(c->d.time)))
        return ERROR("fmi2DoStep: currentCommunicationPoint = %.17g but the FMU is at t = %.17g",
                     currentCommunicationPoint, c->d.time);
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
    if (rc) {
        set_state(c, Error);
        return ERROR("fmi2DoStep: the %s solver failed between t = %g and %g (%s)",
                     c->d.i[0] == 0 ? "RK4" : "Dormand-Prince", currentCommunicationPoint, c->d.time,
                     rc == 1 ? "step size underflow or too many steps; loosen rtol/atol"
                             : "non-finite states; reduce the step size or check the inputs");
    }
    /* der(x) and algebraic outputs at the new state are computed when read (see fmi2GetReal);
     * a non-finite one is reported then, or by the next step, which meets it in its first stage. */
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component component)
{
    Instance* c = (Instance*)component;
    if (!c) return fmi2Error;
    return ERROR("fmi2CancelStep: fmi2DoStep never returns fmi2Pending, so there is no step to cancel");
}

#define STATUS_GETTER(fn, T)                                                                       \
    fmi2Status fn(fmi2Component component, const fmi2StatusKind s, T* value)                      \
    {                                                                                              \
        ENTER(fmi2GetStatus)                                                                       \
        (void)value;                                                                               \
        return ERROR(#fn ": status kind %d is not provided (no asynchronous steps)", (int)s);      \
    }

STATUS_GETTER(fmi2GetStatus, fmi2Status)
STATUS_GETTER(fmi2GetIntegerStatus, fmi2Integer)
STATUS_GETTER(fmi2GetStringStatus, fmi2String)

fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real* value)
{
    ENTER(fmi2GetStatus)
    if (s != fmi2LastSuccessfulTime || !value) return ERROR("fmi2GetRealStatus: only fmi2LastSuccessfulTime is provided");
    *value = c->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s, fmi2Boolean* value)
{
    ENTER(fmi2GetStatus)
    if (s != fmi2Terminated || !value) return ERROR("fmi2GetBooleanStatus: only fmi2Terminated is provided");
    *value = fmi2False;
    return fmi2OK;
}
