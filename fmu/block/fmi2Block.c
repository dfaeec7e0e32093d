/* Shared, hand-written FMI 2.0 Co-Simulation glue for every sampled block delta-cosim exports: the
 * controller FMUs (a control law) and the reference FMUs (a trajectory).
 *
 * The block is reached only through block.h. The style is that of fmu/fmi2Functions.c, the plants'
 * glue: every FMI function declares the lifecycle states it may be called in and checks them on
 * entry (a call in the wrong state logs a message and returns fmi2Error), messages go through the
 * importer's logger by category, and the whole instance state is plain values, so getting, setting
 * and serializing the FMU state is a copy.
 *
 * Sampling: the outputs are (y, z') = block_eval(t, u, z, p) at the current inputs and state,
 * evaluated when read after an input or parameter changed. fmi2DoStep(t_n, h) takes the sample at
 * t_n (from the inputs set for t_n), commits z <- z' and advances the time; until new inputs are
 * set the outputs then hold that sample, the value over [t_n, t_n + h] (zero-order hold), or, for
 * a block whose outputs depend on time only (TIME_VARYING), are those of the new time. So a master
 * that sets inputs, reads outputs, then steps (Gauss-Seidel) gets each sample at once, and one
 * that sets, steps, then reads (Jacobi) gets it one communication step later.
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
#include "block.h"

/* ---- lifecycle states (one bit each, so a function's allowed set is a mask) -------------------- */
enum {
    StartAndEnd = 1 << 0, Instantiated = 1 << 1, InitializationMode = 1 << 2, StepComplete = 1 << 5,
    Terminated = 1 << 6, Error = 1 << 7
};
#define ANY_ALIVE (Instantiated | InitializationMode | StepComplete | Terminated | Error)
#define AFTER_INIT (InitializationMode | StepComplete | Terminated | Error)

#define MASK_fmi2SetDebugLogging ANY_ALIVE
#define MASK_fmi2SetupExperiment Instantiated
#define MASK_fmi2EnterInitializationMode Instantiated
#define MASK_fmi2ExitInitializationMode InitializationMode
#define MASK_fmi2Terminate (StepComplete | Error)
#define MASK_fmi2Reset ANY_ALIVE
#define MASK_fmi2GetVariable AFTER_INIT
#define MASK_fmi2SetVariable (Instantiated | InitializationMode | StepComplete)
#define MASK_fmi2FMUstate ANY_ALIVE
#define MASK_fmi2GetDirectionalDerivative AFTER_INIT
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
    int dirty;                /* y and z_next are stale with respect to t, u, z, p */
    double time;
    double r[N_REALS];
    double z_next[NZ + 1];
} Data;

typedef struct {
    Data d;
    char* name;
    /* Copied member by member: FMI 2.0.0's fmi2CallbackFunctions has const members (not assignable). */
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment environment;
    fmi2Boolean logging;
    fmi2Boolean category_on[N_CATEGORIES];
    void* block;              /* what block_load read from the resources (shared by snapshots) */
} Instance;

typedef struct {
    unsigned magic;
    unsigned size;
    char guid[64]; /* a state only fits the build it came from */
    Data d;
} Snapshot;
#define SNAPSHOT_MAGIC 0x44434231u /* "DCB1" */

static const double REAL_START[N_REALS] = REAL_START_VALUES;
static const char* REAL_NAMES[N_REALS] = REAL_VARIABLE_NAMES;
static const unsigned char REAL_TUNABLE[N_REALS] = REAL_TUNABLE_FLAGS;
/* Lower bounds of the parameters (-HUGE_VAL: none) and whether they are strict (value > bound). */
static const double P_MIN[NP + 1] = PARAMETER_MIN_VALUES;
static const unsigned char P_STRICT[NP + 1] = PARAMETER_MIN_STRICT;

/* ---- logging ---------------------------------------------------------------------------------- */
static void log_message(Instance* c, fmi2Status status, int category, const char* fmt, ...)
{
    char buf[1024];
    va_list ap;
    if (!c || !c->logger) return;
    /* Errors always reach the importer; other categories only when switched on. */
    if (status < fmi2Error && !(c->logging && c->category_on[category])) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->logger(c->environment, c->name, status, CATEGORY_NAMES[category], "%s", buf);
}

#define ERROR(...) (log_message(c, fmi2Error, LOG_ERROR, __VA_ARGS__), fmi2Error)

static const char* state_name(int s)
{
    switch (s) {
    case Instantiated: return "Instantiated";
    case InitializationMode: return "InitializationMode";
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

/* ---- block evaluation ------------------------------------------------------------------------- */
/* Bring y and z_next up to date with t, u, z, p. */
static fmi2Status update(Instance* c)
{
    int k;
    if (!c->d.dirty) return fmi2OK;
    if (block_eval(c->block, c->d.time, c->d.r + VR_U, c->d.r + VR_Z, c->d.r + VR_P, c->d.r + VR_Y, c->d.z_next))
        return ERROR("the block failed to evaluate at t = %g", c->d.time);
    for (k = VR_Y; k < VR_Y + NY; k++)
        if (!isfinite(c->d.r[k]))
            return ERROR("%s is not finite at t = %g; check the inputs and parameters", REAL_NAMES[k], c->d.time);
    c->d.dirty = 0;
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
    c->d.dirty = 1;
    c->d.state = Instantiated;
}

/* The local path of a file:// URI (percent-escapes decoded), or NULL. The caller frees it. */
static char* uri_to_path(const char* uri)
{
    const char* s;
    char *path, *out;
    if (!uri) return NULL;
    if (!strncmp(uri, "file://localhost/", 17)) s = uri + 16;
    else if (!strncmp(uri, "file:///", 8)) s = uri + 7;
    else if (!strncmp(uri, "file:/", 6)) s = uri + 5;
    else return NULL;
    path = out = (char*)malloc(strlen(s) + 1);
    if (!path) return NULL;
    for (; *s; s++) {
        unsigned hex;
        if (*s == '%' && s[1] && s[2] && sscanf(s + 1, "%2x", &hex) == 1) {
            *out++ = (char)hex;
            s += 2;
        } else {
            *out++ = *s;
        }
    }
    *out = 0;
    return path;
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

static fmi2Component refuse(Instance* c, const char* fmt, const char* detail)
{
    log_message(c, fmi2Error, LOG_ERROR, fmt, detail);
    free(c->name);
    free(c);
    return NULL;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance* c;
    char msg[512] = "", *resources;
    int failed;
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    c = (Instance*)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->logger = functions->logger;
    c->environment = functions->componentEnvironment;
    c->name = strdup(instanceName ? instanceName : "");
    c->logging = loggingOn;
    c->category_on[LOG_ERROR] = c->category_on[LOG_WARNING] = fmi2True;
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID))
        return refuse(c, "fmi2Instantiate: GUID \"%s\" does not match this binary's " MODEL_GUID
                         "; the modelDescription.xml belongs to another build", fmuGUID ? fmuGUID : "(null)");
    if (fmuType != fmi2CoSimulation)
        return refuse(c, "fmi2Instantiate: %s is a Co-Simulation FMU only (a sampled block)", MODEL_NAME);
    resources = uri_to_path(fmuResourceLocation);
    failed = block_load(resources, &c->block, msg, sizeof msg);
    free(resources);
    if (failed) return refuse(c, "fmi2Instantiate: %s", msg);
    reset_values(c);
    log_message(c, fmi2OK, LOG_EVENTS, "instantiated %s (Co-Simulation, sampled block)", MODEL_NAME);
    return c;
}

void fmi2FreeInstance(fmi2Component component)
{
    Instance* c = (Instance*)component;
    if (!c) return;
    block_free(c->block);
    free(c->name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    ENTER(fmi2SetupExperiment)
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    c->d.time = startTime;
    c->d.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component)
{
    ENTER(fmi2EnterInitializationMode)
    set_state(c, InitializationMode);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component)
{
    fmi2Status s;
    ENTER(fmi2ExitInitializationMode)
    if ((s = update(c)) != fmi2OK) return s;
    set_state(c, StepComplete);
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
fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    size_t k;
    fmi2Status s;
    ENTER(fmi2GetVariable)
    NULL_CHECK(vr) NULL_CHECK(value)
    for (k = 0; k < nvr; k++)
        if (vr[k] >= VR_Y && vr[k] < VR_Y + NY && (s = update(c)) != fmi2OK) return s;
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
    c->d.dirty = 1;
    for (k = 0; k < nvr; k++) {
        const fmi2ValueReference r = vr[k];
        if (r >= N_REALS) return ERROR("fmi2SetReal: unknown value reference %u", r);
        if (r >= VR_Y) return ERROR("fmi2SetReal: %s is computed by the block and cannot be set", REAL_NAMES[r]);
        if (r < VR_U) {
            if (c->d.state == StepComplete && !REAL_TUNABLE[r])
                return ERROR("fmi2SetReal: parameter %s can only be set before fmi2ExitInitializationMode", REAL_NAMES[r]);
            if (!(P_STRICT[r] ? value[k] > P_MIN[r] : value[k] >= P_MIN[r]) || !isfinite(value[k]))
                return ERROR("fmi2SetReal: %s = %g is not allowed; it must be a finite number %s %g",
                             REAL_NAMES[r], value[k], P_STRICT[r] ? ">" : ">=", P_MIN[r]);
        }
        c->d.r[r] = value[k];
    }
    return fmi2OK;
}

/* The blocks have no Integer, Boolean or String variables: any value reference is unknown. */
#define NO_VARIABLES(fn, mask)                                                                     \
    ENTER(mask)                                                                                    \
    (void)value;                                                                                   \
    if (nvr > 0) return ERROR(#fn ": unknown value reference %u (the block has no such variables)", vr[0]); \
    return fmi2OK;

fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{ NO_VARIABLES(fmi2GetInteger, fmi2GetVariable) }
fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{ NO_VARIABLES(fmi2SetInteger, fmi2SetVariable) }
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

fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    ENTER(fmi2GetDirectionalDerivative)
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return ERROR("fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
}

/* ---- Co-Simulation ---------------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    ENTER(fmi2SetRealInputDerivatives)
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    return ERROR("fmi2SetRealInputDerivatives: inputs are sampled, not interpolated (canInterpolateInputs=false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    ENTER(fmi2GetRealOutputDerivatives)
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    return ERROR("fmi2GetRealOutputDerivatives: the outputs are sampled (maxOutputDerivativeOrder=0)");
}

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    fmi2Status s;
    ENTER(fmi2DoStep)
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!(communicationStepSize > 0))
        return ERROR("fmi2DoStep: communicationStepSize = %g at t = %g, must be > 0", communicationStepSize,
                     currentCommunicationPoint);
    if (SAMPLE_PERIOD > 0 && fabs(communicationStepSize - SAMPLE_PERIOD) > 1e-9 * SAMPLE_PERIOD)
        return ERROR("fmi2DoStep: communicationStepSize = %.17g at t = %g, but %s samples every %.17g s "
                     "(its DefaultExperiment stepSize); step it by that period", communicationStepSize,
                     currentCommunicationPoint, MODEL_NAME, SAMPLE_PERIOD);
    if (fabs(currentCommunicationPoint - c->d.time) > 1e-9 * (1.0 + fabs(c->d.time)))
        return ERROR("fmi2DoStep: currentCommunicationPoint = %.17g but the FMU is at t = %.17g",
                     currentCommunicationPoint, c->d.time);
    /* The sample at t_n, taken whether or not the inputs changed: outputs from the inputs and the
     * state at t_n, then the state moves on. */
    c->d.dirty = 1;
    if ((s = update(c)) != fmi2OK) {
        set_state(c, Error);
        return s;
    }
    memcpy(c->d.r + VR_Z, c->d.z_next, sizeof(double) * NZ);
    /* t = t_n + h from the importer's own communication point, so time does not drift. */
    c->d.time = currentCommunicationPoint + communicationStepSize;
    c->d.dirty = TIME_VARYING;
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
