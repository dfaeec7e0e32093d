/* Shared FMI 3.0 glue for every delta-cosim plant FMU (Co-Simulation and Model Exchange).
 *
 * FMI 3.0 is served by the same implementation as FMI 2.0: each fmi3 function checks what is new in
 * FMI 3.0 (array sizes, the argument blocks of fmi3DoStep, event mode in Co-Simulation, the types
 * FMI 2.0 does not have) and hands the call to fmi2Functions.c, linked into the same binary. So the
 * lifecycle masks, the logger categories, the solvers and the FMU state exist once. The variables
 * keep their FMI 2.0 value references (model.h); FMI 3.0's independent variable `time` follows them.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi3Functions.h"
#include "model.h"

#define VR_TIME (N_REALS + N_INTEGERS) /* the independent variable (FMI 3.0 requires one) */

typedef struct {
    fmi2Component inner;              /* the FMI 2.0 instance doing the work */
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback logMessage;
    double time;                      /* for reads of `time` */
} Instance3;

static void forward_log(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                        fmi2String message, ...)
{
    Instance3* c = (Instance3*)env;
    char buf[1024];
    va_list ap;
    (void)name;
    if (!c || !c->logMessage) return;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap);
    va_end(ap);
    c->logMessage(c->environment, (fmi3Status)status, category, buf); /* the status codes coincide */
}

/* A message from this layer, through the same logger (errors are always reported). */
static fmi3Status fail(Instance3* c, const char* fmt, ...)
{
    char buf[1024];
    va_list ap;
    if (!c || !c->logMessage) return fmi3Error;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->logMessage(c->environment, fmi3Error, "logStatusError", buf);
    return fmi3Error;
}

#define SELF Instance3* c = (Instance3*)instance; if (!c) return fmi3Error;
#define S(call) ((fmi3Status)(call))

static fmi3Instance instantiate(fmi3String name, fmi2Type type, fmi3String token, fmi3Boolean visible,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback log)
{
    Instance3* c = (Instance3*)calloc(1, sizeof(Instance3));
    if (!c) return NULL;
    c->environment = env;
    c->logMessage = log;
    {
        /* Its logger forwards to logMessage; fmi2Instantiate copies the members it keeps, so the
         * struct may be a local one, initialised (FMI 2.0.0 declares its members const). */
        const fmi2CallbackFunctions callbacks = {forward_log, NULL, NULL, NULL, c};
        c->inner = fmi2Instantiate(name, type, token, NULL, &callbacks, visible, loggingOn);
    }
    if (!c->inner) {
        free(c);
        return NULL;
    }
    return c;
}

/* ---- common functions ------------------------------------------------------------------------- */
const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    SELF
    return S(fmi2SetDebugLogging(c->inner, loggingOn, nCategories, categories));
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage)
{
    (void)resourcePath;
    return instantiate(instanceName, fmi2ModelExchange, instantiationToken, visible, loggingOn, instanceEnvironment,
                       logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)resourcePath; (void)earlyReturnAllowed; (void)requiredIntermediateVariables; (void)intermediateUpdate;
    if (eventModeUsed || nRequiredIntermediateVariables) {
        Instance3 probe = {NULL, instanceEnvironment, logMessage, 0.0};
        fail(&probe, "fmi3InstantiateCoSimulation: %s has no event mode and no intermediate variables "
                     "(hasEventMode=false); instantiate it with eventModeUsed=false", MODEL_NAME);
        return NULL;
    }
    return instantiate(instanceName, fmi2CoSimulation, instantiationToken, visible, loggingOn, instanceEnvironment,
                       logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    Instance3 probe = {NULL, instanceEnvironment, logMessage, 0.0};
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    fail(&probe, "fmi3InstantiateScheduledExecution: %s provides Co-Simulation and Model Exchange only", MODEL_NAME);
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    Instance3* c = (Instance3*)instance;
    if (!c) return;
    fmi2FreeInstance(c->inner);
    free(c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    fmi2Status s;
    SELF
    if ((s = fmi2SetupExperiment(c->inner, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime)) > fmi2Warning)
        return S(s);
    c->time = startTime;
    return S(fmi2EnterInitializationMode(c->inner));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) { SELF return S(fmi2ExitInitializationMode(c->inner)); }
fmi3Status fmi3EnterEventMode(fmi3Instance instance) { SELF return S(fmi2EnterEventMode(c->inner)); }
fmi3Status fmi3Terminate(fmi3Instance instance) { SELF return S(fmi2Terminate(c->inner)); }

fmi3Status fmi3Reset(fmi3Instance instance)
{
    SELF
    c->time = 0.0;
    return S(fmi2Reset(c->inner));
}

/* ---- getting and setting variables ------------------------------------------------------------ */
/* The scalar variables' sizes: one value per value reference. */
#define SCALARS(fn, nvr, nValues)                                                                  \
    if ((nvr) != (nValues))                                                                        \
        return fail(c, #fn ": %zu values for %zu value references; every variable of %s is a scalar", \
                    (size_t)(nValues), (size_t)(nvr), MODEL_NAME);

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues)
{
    size_t k;
    fmi2Status s;
    SELF
    SCALARS(fmi3GetFloat64, nvr, nValues)
    for (k = 0; k < nvr; k++)
        if (vr[k] == VR_TIME) break;
    if (k == nvr) return S(fmi2GetReal(c->inner, vr, nvr, values)); /* the usual case: no time among them */
    for (k = 0; k < nvr; k++) {
        if (vr[k] == VR_TIME) values[k] = c->time;
        else if ((s = fmi2GetReal(c->inner, vr + k, 1, values + k)) > fmi2Warning) return S(s);
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues)
{
    size_t k;
    SELF
    SCALARS(fmi3SetFloat64, nvr, nValues)
    for (k = 0; k < nvr; k++)
        if (vr[k] == VR_TIME) return fail(c, "fmi3SetFloat64: time is the independent variable and cannot be set");
    return S(fmi2SetReal(c->inner, vr, nvr, values));
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues)
{
    SELF
    SCALARS(fmi3GetInt32, nvr, nValues)
    return S(fmi2GetInteger(c->inner, vr, nvr, values));
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues)
{
    SELF
    SCALARS(fmi3SetInt32, nvr, nValues)
    return S(fmi2SetInteger(c->inner, vr, nvr, values));
}

/* The models have Float64 and Int32 variables only: any value reference of another type is unknown. */
#define NO_VARIABLES(fn, T)                                                                        \
    fmi3Status fn(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, T values[], size_t nValues) \
    {                                                                                              \
        SELF                                                                                       \
        (void)values; (void)nValues;                                                               \
        if (nvr == 0) return fmi3OK;                                                               \
        return fail(c, #fn ": unknown value reference %u (%s has no such variables)", vr[0], MODEL_NAME); \
    }

NO_VARIABLES(fmi3GetFloat32, fmi3Float32)
NO_VARIABLES(fmi3GetInt8, fmi3Int8)
NO_VARIABLES(fmi3GetUInt8, fmi3UInt8)
NO_VARIABLES(fmi3GetInt16, fmi3Int16)
NO_VARIABLES(fmi3GetUInt16, fmi3UInt16)
NO_VARIABLES(fmi3GetUInt32, fmi3UInt32)
NO_VARIABLES(fmi3GetInt64, fmi3Int64)
NO_VARIABLES(fmi3GetUInt64, fmi3UInt64)
NO_VARIABLES(fmi3GetBoolean, fmi3Boolean)
NO_VARIABLES(fmi3GetString, fmi3String)
NO_VARIABLES(fmi3SetFloat32, const fmi3Float32)
NO_VARIABLES(fmi3SetInt8, const fmi3Int8)
NO_VARIABLES(fmi3SetUInt8, const fmi3UInt8)
NO_VARIABLES(fmi3SetInt16, const fmi3Int16)
NO_VARIABLES(fmi3SetUInt16, const fmi3UInt16)
NO_VARIABLES(fmi3SetUInt32, const fmi3UInt32)
NO_VARIABLES(fmi3SetInt64, const fmi3Int64)
NO_VARIABLES(fmi3SetUInt64, const fmi3UInt64)
NO_VARIABLES(fmi3SetBoolean, const fmi3Boolean)
NO_VARIABLES(fmi3SetString, const fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues)
{
    SELF
    (void)valueSizes; (void)values; (void)nValues;
    return nvr ? fail(c, "fmi3GetBinary: unknown value reference %u (%s has no Binary variables)", vr[0], MODEL_NAME) : fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    SELF
    (void)valueSizes; (void)values; (void)nValues;
    return nvr ? fail(c, "fmi3SetBinary: unknown value reference %u (%s has no Binary variables)", vr[0], MODEL_NAME) : fmi3OK;
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    SELF
    (void)values;
    return nvr ? fail(c, "fmi3GetClock: unknown value reference %u (%s has no clocks)", vr[0], MODEL_NAME) : fmi3OK;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{
    SELF
    (void)values;
    return nvr ? fail(c, "fmi3SetClock: unknown value reference %u (%s has no clocks)", vr[0], MODEL_NAME) : fmi3OK;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t* nDependencies)
{
    SELF
    (void)valueReference; (void)nDependencies;
    return fail(c, "fmi3GetNumberOfVariableDependencies: not provided; the dependencies are in ModelStructure");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    SELF
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return fail(c, "fmi3GetVariableDependencies: not provided; the dependencies are in ModelStructure");
}

/* ---- FMU state ------------------------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* state) { SELF return S(fmi2GetFMUstate(c->inner, state)); }
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state) { SELF return S(fmi2SetFMUstate(c->inner, state)); }
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* state) { SELF return S(fmi2FreeFMUstate(c->inner, state)); }

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state, size_t* size)
{
    SELF
    return S(fmi2SerializedFMUstateSize(c->inner, state, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state, fmi3Byte serializedState[], size_t size)
{
    SELF
    return S(fmi2SerializeFMUstate(c->inner, state, (fmi2Byte*)serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState* state)
{
    SELF
    return S(fmi2DeSerializeFMUstate(c->inner, (const fmi2Byte*)serializedState, size, state));
}

/* ---- partial derivatives ---------------------------------------------------------------------- */
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    SELF
    if (nSeed != nKnowns || nSensitivity != nUnknowns)
        return fail(c, "fmi3GetDirectionalDerivative: %zu seeds for %zu knowns, %zu sensitivities for %zu unknowns; "
                       "every variable is a scalar", nSeed, nKnowns, nSensitivity, nUnknowns);
    return S(fmi2GetDirectionalDerivative(c->inner, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity));
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    SELF
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return fail(c, "fmi3GetAdjointDerivative: not provided (providesAdjointDerivatives=false)");
}

/* ---- configuration, clocks and discrete states: none in these models ---------------------------- */
#define NOT_PROVIDED(call, why)                                                                    \
    {                                                                                              \
        SELF                                                                                       \
        return fail(c, #call ": not provided (%s)", why);                                          \
    }

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) NOT_PROVIDED(fmi3EnterConfigurationMode, "no structural parameters")
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) NOT_PROVIDED(fmi3ExitConfigurationMode, "no structural parameters")

#define NO_CLOCKS(fn, ...)                                                                         \
    fmi3Status fn(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, __VA_ARGS__)   \
    {                                                                                              \
        SELF                                                                                       \
        (void)vr;                                                                                  \
        return nvr ? fail(c, #fn ": %s has no clocks", MODEL_NAME) : fmi3OK;                       \
    }

NO_CLOCKS(fmi3GetIntervalDecimal, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
NO_CLOCKS(fmi3GetIntervalFraction, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
NO_CLOCKS(fmi3GetShiftDecimal, fmi3Float64 shifts[])
NO_CLOCKS(fmi3GetShiftFraction, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
NO_CLOCKS(fmi3SetIntervalDecimal, const fmi3Float64 intervals[])
NO_CLOCKS(fmi3SetIntervalFraction, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
NO_CLOCKS(fmi3SetShiftDecimal, const fmi3Float64 shifts[])
NO_CLOCKS(fmi3SetShiftFraction, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { SELF return fmi3OK; /* there are none */ }

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate,
                                    fmi3Boolean* terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged,
                                    fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined,
                                    fmi3Float64* nextEventTime)
{
    fmi2EventInfo info;
    fmi2Status s;
    SELF
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return fail(c, "fmi3UpdateDiscreteStates: NULL argument");
    if ((s = fmi2NewDiscreteStates(c->inner, &info)) > fmi2Warning) return S(s);
    *discreteStatesNeedUpdate = info.newDiscreteStatesNeeded;
    *terminateSimulation = info.terminateSimulation;
    *nominalsOfContinuousStatesChanged = info.nominalsOfContinuousStatesChanged;
    *valuesOfContinuousStatesChanged = info.valuesOfContinuousStatesChanged;
    *nextEventTimeDefined = info.nextEventTimeDefined;
    *nextEventTime = info.nextEventTime;
    return S(s);
}

/* ---- Model Exchange ---------------------------------------------------------------------------- */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { SELF return S(fmi2EnterContinuousTimeMode(c->inner)); }

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation)
{
    fmi2Boolean event = fmi2False, stop = fmi2False;
    fmi2Status s;
    SELF
    if (!enterEventMode || !terminateSimulation) return fail(c, "fmi3CompletedIntegratorStep: NULL argument");
    s = fmi2CompletedIntegratorStep(c->inner, noSetFMUStatePriorToCurrentPoint, &event, &stop);
    *enterEventMode = event;
    *terminateSimulation = stop;
    return S(s);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    fmi2Status s;
    SELF
    if ((s = fmi2SetTime(c->inner, time)) <= fmi2Warning) c->time = time;
    return S(s);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx)
{
    SELF
    return S(fmi2SetContinuousStates(c->inner, x, nx));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx)
{
    SELF
    return S(fmi2GetDerivatives(c->inner, dx, nx));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 indicators[], size_t n)
{
    SELF
    return S(fmi2GetEventIndicators(c->inner, indicators, n));
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx)
{
    SELF
    return S(fmi2GetContinuousStates(c->inner, x, nx));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx)
{
    SELF
    return S(fmi2GetNominalsOfContinuousStates(c->inner, nominals, nx));
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* n)
{
    SELF
    if (!n) return fail(c, "fmi3GetNumberOfEventIndicators: NULL argument");
    *n = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* n)
{
    SELF
    if (!n) return fail(c, "fmi3GetNumberOfContinuousStates: NULL argument");
    *n = NX;
    return fmi3OK;
}

/* ---- Co-Simulation ---------------------------------------------------------------------------- */
fmi3Status fmi3EnterStepMode(fmi3Instance instance) NOT_PROVIDED(fmi3EnterStepMode, "hasEventMode=false: the FMU is in step mode after initialization")

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{
    SELF
    SCALARS(fmi3GetOutputDerivatives, nvr, nValues)
    return S(fmi2GetRealOutputDerivatives(c->inner, vr, nvr, orders, values));
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean* eventHandlingNeeded,
                      fmi3Boolean* terminateSimulation, fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime)
{
    fmi2Status s;
    SELF
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return fail(c, "fmi3DoStep: NULL argument");
    s = fmi2DoStep(c->inner, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint);
    *eventHandlingNeeded = *terminateSimulation = *earlyReturn = fmi3False;
    if (s <= fmi2Warning) c->time = currentCommunicationPoint + communicationStepSize;
    *lastSuccessfulTime = c->time;
    return S(s);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime)
{
    SELF
    (void)clockReference; (void)activationTime;
    return fail(c, "fmi3ActivateModelPartition: %s provides no Scheduled Execution", MODEL_NAME);
}
