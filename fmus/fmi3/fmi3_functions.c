/* The FMI 3.0 front end of the same FMUs (co-simulation, and model exchange for the models with
 * model-exchange hooks): each fmi3 call maps onto the FMI 2.0 layer (fmus/fmi2/fmi2_functions.c, compiled into the binary without exporting it: see
 * fmi2_core.c), so both versions share one state machine, one value access by the model's
 * variable table and one set of checks and messages.
 *
 * Types: Real rows are Float64, Integer rows Int32, Boolean rows Boolean, String and CHOICE
 * rows String, all scalars (nValues = nvr). The value reference after the table's last row is
 * `time`, the independent variable FMI 3.0 requires; after it the state derivatives and event
 * indicators of model exchange (cosim_fmu.h). Model exchange: fmi3UpdateDiscreteStates is
 * fmi2NewDiscreteStates, fmi3GetContinuousStateDerivatives fmi2GetDerivatives, the others
 * their FMI 2.0 namesakes. Co-simulation: no event mode, no intermediate update; no clocks;
 * every function of the standard is exported and the unsupported ones return fmi3Error with a
 * logged reason. Memory: the FMI 3.0 API has no allocator callbacks, so the
 * instance comes from malloc/free.
 */
#define _POSIX_C_SOURCE 200809L
#define COSIM_FMI2_HIDDEN 1 /* the FMI 2.0 layer is internal here */

#include "fmi3.h"

#include "../fmi2/cosim_fmu.h"
#include "../fmi2/fmi2.h"
#include "../fmi2/fmi2_me.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>


typedef char int_is_int32[sizeof(int) == sizeof(fmi3Int32) ? 1 : -1];

enum { MAGIC = 0x464d5533u, MSG_LEN = 1024 };

typedef struct wrap {
    cosim_live_node node; /* first: the live list of fmi2_functions.c */
    unsigned magic;
    fmi2Component c;               /* the FMI 2.0 instance */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    fmi3ValueReference time_vr;    /* = number of table rows */
    int me;                        /* 1: model exchange, 0: co-simulation */
} wrap;

/* the FMI 2.0 layer's logger: its message is a printf format ('%' doubled), FMI 3.0's not */
static void core_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    wrap *w = (wrap *)env;
    char text[MSG_LEN];
    size_t i = 0, j = 0;
    (void)name;
    if (w == NULL || w->log == NULL) {
        return;
    }
    while (message != NULL && message[i] != '\0' && j + 1 < sizeof text) {
        if (message[i] == '%' && message[i + 1] == '%') {
            i++;
        }
        text[j++] = message[i++];
    }
    text[j] = '\0';
    w->log(w->env, (fmi3Status)status, category, text);
}

static fmi3Status refuse(wrap *w, const char *fn, const char *fmt, ...)
{
    char text[MSG_LEN], msg[MSG_LEN + 64];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    snprintf(msg, sizeof msg, "%s: %s", fn, text);
    if (w != NULL && w->log != NULL) {
        w->log(w->env, fmi3Error, "logStatusError", msg);
    }
    return fmi3Error;
}

static wrap *get(fmi3Instance instance)
{
    wrap *w = (wrap *)instance;
    return w != NULL && w->magic == MAGIC ? w : NULL;
}

#define W(FN)                                                                                \
    wrap *w = get(instance);                                                                 \
    if (w == NULL) {                                                                         \
        return fmi3Error;                                                                    \
    }

/* ------------------------------------------------------------------ instances */

const char *fmi3GetVersion(void)
{
    return "3.0";
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    W("fmi3SetDebugLogging")
    return (fmi3Status)fmi2SetDebugLogging(w->c, loggingOn, nCategories, categories);
}

/* an instance over an FMI 2.0 one of fmuType, or NULL (w freed; the layer logged why) */
static wrap *instantiate(wrap *w, fmi3String instanceName, int fmuType,
                         fmi3String instantiationToken, fmi3String resourcePath,
                         fmi3Boolean visible, fmi3Boolean loggingOn)
{
    const fmi2CallbackFunctions callbacks = {core_logger, calloc, free, NULL, w};
    size_t n;
    w->c = fmi2Instantiate(instanceName, (fmi2Type)fmuType, instantiationToken,
                           resourcePath != NULL ? resourcePath : "", &callbacks, visible,
                           loggingOn);
    if (w->c == NULL) {
        free(w);
        return NULL;
    }
    cosim_fmu_this_model()->variables(&n);
    w->time_vr = (fmi3ValueReference)n;
    w->me = fmuType == fmi2ModelExchange;
    w->magic = MAGIC;
    cosim_live_add(&w->node);
    return w;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    wrap probe, *w;
    if (logMessage == NULL) {
        return NULL;
    }
    if (cosim_fmu_this_model()->me == NULL) {
        probe.env = instanceEnvironment, probe.log = logMessage;
        refuse(&probe, "fmi3InstantiateModelExchange", "%s is a co-simulation FMU",
               cosim_fmu_this_model()->identifier);
        return NULL;
    }
    w = (wrap *)calloc(1, sizeof *w);
    if (w == NULL) {
        return NULL;
    }
    w->env = instanceEnvironment, w->log = logMessage;
    return instantiate(w, instanceName, fmi2ModelExchange, instantiationToken, resourcePath,
                       visible, loggingOn);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    wrap probe;
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible;
    (void)loggingOn, (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    probe.env = instanceEnvironment, probe.log = logMessage;
    refuse(&probe, "fmi3InstantiateScheduledExecution", "%s is a co-simulation FMU",
           cosim_fmu_this_model()->identifier);
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    wrap *w;
    (void)earlyReturnAllowed, (void)requiredIntermediateVariables, (void)intermediateUpdate;
    if (logMessage == NULL) {
        return NULL;
    }
    w = (wrap *)calloc(1, sizeof *w);
    if (w == NULL) {
        return NULL;
    }
    w->env = instanceEnvironment, w->log = logMessage;
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        refuse(w, "fmi3InstantiateCoSimulation", "%s has no event mode and no intermediate "
               "variables (eventModeUsed and requiredIntermediateVariables must be unset)",
               cosim_fmu_this_model()->identifier);
        free(w);
        return NULL;
    }
    return instantiate(w, instanceName, fmi2CoSimulation, instantiationToken, resourcePath,
                       visible, loggingOn);
}

void fmi3FreeInstance(fmi3Instance instance)
{
    wrap *w = (wrap *)instance;
    if (w != NULL && cosim_live_take(&w->node)) { /* a second free of the same pointer: no */
        fmi2FreeInstance(w->c);
        w->magic = 0;
        free(w);
    }
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    fmi2Status s;
    W("fmi3EnterInitializationMode")
    s = fmi2SetupExperiment(w->c, toleranceDefined, tolerance, startTime, stopTimeDefined,
                            stopTime);
    if (s > fmi2Warning) {
        return (fmi3Status)s;
    }
    return (fmi3Status)fmi2EnterInitializationMode(w->c);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    W("fmi3ExitInitializationMode")
    return (fmi3Status)fmi2ExitInitializationMode(w->c);
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    W("fmi3Terminate")
    return (fmi3Status)fmi2Terminate(w->c);
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    W("fmi3Reset")
    return (fmi3Status)fmi2Reset(w->c);
}

/* ------------------------------------------------------------------ values */

static int has_time(const wrap *w, const fmi3ValueReference vr[], size_t nvr)
{
    size_t i;
    for (i = 0; i < nvr && vr != NULL; i++) {
        if (vr[i] == w->time_vr) {
            return 1;
        }
    }
    return 0;
}

#define SCALARS(FN)                                                                          \
    if (nValues != nvr) {                                                                    \
        return refuse(w, FN, "every variable is a scalar: nValues (%lu) must equal nvr (%lu)", \
                      (unsigned long)nValues, (unsigned long)nvr);                           \
    }

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues)
{
    size_t i;
    W("fmi3GetFloat64")
    SCALARS("fmi3GetFloat64")
    if (!has_time(w, vr, nvr)) {
        return (fmi3Status)fmi2GetReal(w->c, vr, nvr, values);
    }
    for (i = 0; i < nvr; i++) {
        if (vr[i] == w->time_vr) {
            values[i] = cosim_fmu_time(w->c);
        } else if (fmi2GetReal(w->c, &vr[i], 1, &values[i]) > fmi2Warning) {
            return fmi3Error;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    W("fmi3SetFloat64")
    SCALARS("fmi3SetFloat64")
    if (has_time(w, vr, nvr)) {
        return refuse(w, "fmi3SetFloat64", "time (value reference %u) is the independent "
                      "variable: it cannot be set", w->time_vr);
    }
    return (fmi3Status)fmi2SetReal(w->c, vr, nvr, values);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues)
{
    W("fmi3GetInt32")
    SCALARS("fmi3GetInt32")
    return (fmi3Status)fmi2GetInteger(w->c, vr, nvr, (fmi2Integer *)values);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues)
{
    W("fmi3SetInt32")
    SCALARS("fmi3SetInt32")
    return (fmi3Status)fmi2SetInteger(w->c, vr, nvr, (const fmi2Integer *)values);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues)
{
    size_t i;
    W("fmi3GetBoolean")
    SCALARS("fmi3GetBoolean")
    for (i = 0; i < nvr; i++) {
        fmi2Boolean v;
        if (fmi2GetBoolean(w->c, &vr[i], 1, &v) > fmi2Warning) {
            return fmi3Error;
        }
        values[i] = v != fmi2False;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues)
{
    size_t i;
    W("fmi3SetBoolean")
    SCALARS("fmi3SetBoolean")
    for (i = 0; i < nvr; i++) {
        fmi2Boolean v = values[i] ? fmi2True : fmi2False;
        if (fmi2SetBoolean(w->c, &vr[i], 1, &v) > fmi2Warning) {
            return fmi3Error;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         fmi3String values[], size_t nValues)
{
    W("fmi3GetString")
    SCALARS("fmi3GetString")
    return (fmi3Status)fmi2GetString(w->c, vr, nvr, values);
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues)
{
    W("fmi3SetString")
    SCALARS("fmi3SetString")
    return (fmi3Status)fmi2SetString(w->c, vr, nvr, values);
}

/* the types this FMU has no variable of: any value reference is the wrong type */
#define NO_SUCH_TYPE(T, CT)                                                                  \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,  \
                          CT values[], size_t nValues)                                       \
    {                                                                                        \
        W("fmi3Get" #T)                                                                      \
        (void)values, (void)nValues;                                                         \
        return nvr == 0 ? fmi3OK                                                             \
                        : refuse(w, "fmi3Get" #T, "value reference %u is not a " #T          \
                                 " variable (this FMU has Float64, Int32, Boolean and "      \
                                 "String variables)", vr != NULL ? vr[0] : 0);               \
    }                                                                                        \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,  \
                          const CT values[], size_t nValues)                                 \
    {                                                                                        \
        W("fmi3Set" #T)                                                                      \
        (void)values, (void)nValues;                                                         \
        return nvr == 0 ? fmi3OK                                                             \
                        : refuse(w, "fmi3Set" #T, "value reference %u is not a " #T          \
                                 " variable (this FMU has Float64, Int32, Boolean and "      \
                                 "String variables)", vr != NULL ? vr[0] : 0);               \
    }

NO_SUCH_TYPE(Float32, fmi3Float32)
NO_SUCH_TYPE(Int8, fmi3Int8)
NO_SUCH_TYPE(UInt8, fmi3UInt8)
NO_SUCH_TYPE(Int16, fmi3Int16)
NO_SUCH_TYPE(UInt16, fmi3UInt16)
NO_SUCH_TYPE(UInt32, fmi3UInt32)
NO_SUCH_TYPE(Int64, fmi3Int64)
NO_SUCH_TYPE(UInt64, fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    W("fmi3GetBinary")
    (void)vr, (void)valueSizes, (void)values, (void)nValues;
    return nvr == 0 ? fmi3OK : refuse(w, "fmi3GetBinary", "this FMU has no Binary variable");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    W("fmi3SetBinary")
    (void)vr, (void)valueSizes, (void)values, (void)nValues;
    return nvr == 0 ? fmi3OK : refuse(w, "fmi3SetBinary", "this FMU has no Binary variable");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[])
{
    W("fmi3GetClock")
    (void)vr, (void)values;
    return nvr == 0 ? fmi3OK : refuse(w, "fmi3GetClock", "this FMU has no clock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[])
{
    W("fmi3SetClock")
    (void)vr, (void)values;
    return nvr == 0 ? fmi3OK : refuse(w, "fmi3SetClock", "this FMU has no clock");
}

/* ------------------------------------------------------------------ FMU states */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    W("fmi3GetFMUState")
    return (fmi3Status)fmi2GetFMUstate(w->c, state);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state)
{
    W("fmi3SetFMUState")
    return (fmi3Status)fmi2SetFMUstate(w->c, state);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    W("fmi3FreeFMUState")
    return (fmi3Status)fmi2FreeFMUstate(w->c, state);
}

/* ------------------------------------------------------------------ co-simulation */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    fmi2Status s;
    W("fmi3DoStep")
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL ||
        lastSuccessfulTime == NULL) {
        return refuse(w, "fmi3DoStep", "the output arguments must not be NULL");
    }
    s = fmi2DoStep(w->c, currentCommunicationPoint, communicationStepSize,
                   noSetFMUStatePriorToCurrentPoint);
    *eventHandlingNeeded = false;
    *terminateSimulation = false;
    *earlyReturn = false;
    *lastSuccessfulTime = cosim_fmu_time(w->c);
    return (fmi3Status)s;
}

/* ------------------------------------------------------------------ model exchange */

#define NO_EVENTS "this FMU has no event mode (co-simulation in step mode only)"

/* a model-exchange call on a co-simulation instance: refused, saying so */
static fmi3Status not_me(wrap *w, const char *fn)
{
    if (cosim_fmu_this_model()->me == NULL) {
        return refuse(w, fn, "a model-exchange function: this is a co-simulation FMU");
    }
    return refuse(w, fn, "a model-exchange function: this instance was instantiated for "
                  "co-simulation (fmi3InstantiateCoSimulation)");
}

#define ME(FN)                                                                               \
    W(FN)                                                                                    \
    if (!w->me) {                                                                            \
        return not_me(w, FN);                                                                \
    }

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    W("fmi3EnterEventMode")
    if (!w->me) {
        return refuse(w, "fmi3EnterEventMode", NO_EVENTS);
    }
    return (fmi3Status)fmi2EnterEventMode(w->c);
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    fmi2EventInfo info;
    fmi2Status s;
    W("fmi3UpdateDiscreteStates")
    if (!w->me) {
        return refuse(w, "fmi3UpdateDiscreteStates", NO_EVENTS);
    }
    s = fmi2NewDiscreteStates(w->c, &info);
    if (s > fmi2Warning) {
        return (fmi3Status)s;
    }
    /* (each output argument may be NULL: FMI 3.0, 3.2.2) */
    if (discreteStatesNeedUpdate != NULL) {
        *discreteStatesNeedUpdate = info.newDiscreteStatesNeeded != fmi2False;
    }
    if (terminateSimulation != NULL) {
        *terminateSimulation = info.terminateSimulation != fmi2False;
    }
    if (nominalsOfContinuousStatesChanged != NULL) {
        *nominalsOfContinuousStatesChanged = info.nominalsOfContinuousStatesChanged != fmi2False;
    }
    if (valuesOfContinuousStatesChanged != NULL) {
        *valuesOfContinuousStatesChanged = info.valuesOfContinuousStatesChanged != fmi2False;
    }
    if (nextEventTimeDefined != NULL) {
        *nextEventTimeDefined = info.nextEventTimeDefined != fmi2False;
    }
    if (nextEventTime != NULL) {
        *nextEventTime = info.nextEventTime;
    }
    return (fmi3Status)s;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    ME("fmi3EnterContinuousTimeMode")
    return (fmi3Status)fmi2EnterContinuousTimeMode(w->c);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation)
{
    fmi2Boolean event = fmi2False, terminate = fmi2False;
    fmi2Status s;
    ME("fmi3CompletedIntegratorStep")
    if (enterEventMode == NULL || terminateSimulation == NULL) {
        return refuse(w, "fmi3CompletedIntegratorStep", "enterEventMode and "
                      "terminateSimulation must not be NULL");
    }
    s = fmi2CompletedIntegratorStep(w->c, noSetFMUStatePriorToCurrentPoint, &event, &terminate);
    *enterEventMode = event != fmi2False;
    *terminateSimulation = terminate != fmi2False;
    return (fmi3Status)s;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    ME("fmi3SetTime")
    return (fmi3Status)fmi2SetTime(w->c, time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    ME("fmi3SetContinuousStates")
    return (fmi3Status)fmi2SetContinuousStates(w->c, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    ME("fmi3GetContinuousStateDerivatives")
    return (fmi3Status)fmi2GetDerivatives(w->c, derivatives, nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators)
{
    ME("fmi3GetEventIndicators")
    return (fmi3Status)fmi2GetEventIndicators(w->c, eventIndicators, nEventIndicators);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    ME("fmi3GetContinuousStates")
    return (fmi3Status)fmi2GetContinuousStates(w->c, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    ME("fmi3GetNominalsOfContinuousStates")
    return (fmi3Status)fmi2GetNominalsOfContinuousStates(w->c, nominals, nContinuousStates);
}

/* (no structural parameters: the numbers are those of the model, in any state) */
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    ME("fmi3GetNumberOfEventIndicators")
    if (nEventIndicators == NULL) {
        return refuse(w, "fmi3GetNumberOfEventIndicators", "nEventIndicators must not be NULL");
    }
    *nEventIndicators = cosim_fmu_this_model()->me->n_indicators;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    ME("fmi3GetNumberOfContinuousStates")
    if (nContinuousStates == NULL) {
        return refuse(w, "fmi3GetNumberOfContinuousStates", "nContinuousStates must not be NULL");
    }
    *nContinuousStates = cosim_fmu_this_model()->me->n_states;
    return fmi3OK;
}

/* ------------------------------------------------------------------ not provided */

#define UNSUPPORTED(FN, WHY, ...)                                                            \
    fmi3Status FN(fmi3Instance instance, __VA_ARGS__)                                        \
    {                                                                                        \
        W(#FN)                                                                               \
        return refuse(w, #FN, WHY);                                                          \
    }
#define UNSUPPORTED0(FN, WHY)                                                                \
    fmi3Status FN(fmi3Instance instance)                                                     \
    {                                                                                        \
        W(#FN)                                                                               \
        return refuse(w, #FN, WHY);                                                          \
    }

#define NO_CLOCKS "this FMU has no clocks"

UNSUPPORTED0(fmi3EnterStepMode, NO_EVENTS)
UNSUPPORTED0(fmi3EnterConfigurationMode, "this FMU has no structural parameters")
UNSUPPORTED0(fmi3ExitConfigurationMode, "this FMU has no structural parameters")
UNSUPPORTED0(fmi3EvaluateDiscreteStates, "not provided (providesEvaluateDiscreteStates is "
             "false)")

#if defined(__GNUC__) /* the arguments of the refused calls are not read */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
UNSUPPORTED(fmi3GetNumberOfVariableDependencies,
            "not provided (providesPerElementDependencies is false; the ModelStructure lists "
            "the dependencies: no output depends directly on an input)", fmi3ValueReference a,
            size_t *b)
UNSUPPORTED(fmi3GetVariableDependencies, "not provided (providesPerElementDependencies is "
            "false; the ModelStructure lists the dependencies)", fmi3ValueReference a,
            size_t b[], fmi3ValueReference c[], size_t d[], fmi3DependencyKind e[], size_t f)
UNSUPPORTED(fmi3SerializedFMUStateSize, "not supported (canSerializeFMUState is false)",
            fmi3FMUState a, size_t *b)
UNSUPPORTED(fmi3SerializeFMUState, "not supported (canSerializeFMUState is false)",
            fmi3FMUState a, fmi3Byte b[], size_t c)
UNSUPPORTED(fmi3DeserializeFMUState, "not supported (canSerializeFMUState is false)",
            const fmi3Byte a[], size_t b, fmi3FMUState *c)
UNSUPPORTED(fmi3GetDirectionalDerivative, "not supported (providesDirectionalDerivatives is "
            "false)", const fmi3ValueReference a[], size_t b, const fmi3ValueReference c[],
            size_t d, const fmi3Float64 e[], size_t f, fmi3Float64 g[], size_t h)
UNSUPPORTED(fmi3GetAdjointDerivative, "not supported (providesAdjointDerivatives is false)",
            const fmi3ValueReference a[], size_t b, const fmi3ValueReference c[], size_t d,
            const fmi3Float64 e[], size_t f, fmi3Float64 g[], size_t h)
UNSUPPORTED(fmi3GetIntervalDecimal, NO_CLOCKS, const fmi3ValueReference a[], size_t b,
            fmi3Float64 c[], fmi3IntervalQualifier d[])
UNSUPPORTED(fmi3GetIntervalFraction, NO_CLOCKS, const fmi3ValueReference a[], size_t b,
            fmi3UInt64 c[], fmi3UInt64 d[], fmi3IntervalQualifier e[])
UNSUPPORTED(fmi3GetShiftDecimal, NO_CLOCKS, const fmi3ValueReference a[], size_t b,
            fmi3Float64 c[])
UNSUPPORTED(fmi3GetShiftFraction, NO_CLOCKS, const fmi3ValueReference a[], size_t b,
            fmi3UInt64 c[], fmi3UInt64 d[])
UNSUPPORTED(fmi3SetIntervalDecimal, NO_CLOCKS, const fmi3ValueReference a[], size_t b,
            const fmi3Float64 c[])
UNSUPPORTED(fmi3SetIntervalFraction, NO_CLOCKS, const fmi3ValueReference a[], size_t b,
            const fmi3UInt64 c[], const fmi3UInt64 d[])
UNSUPPORTED(fmi3SetShiftDecimal, NO_CLOCKS, const fmi3ValueReference a[], size_t b,
            const fmi3Float64 c[])
UNSUPPORTED(fmi3SetShiftFraction, NO_CLOCKS, const fmi3ValueReference a[], size_t b,
            const fmi3UInt64 c[], const fmi3UInt64 d[])
UNSUPPORTED(fmi3GetOutputDerivatives, "not supported (maxOutputDerivativeOrder is 0)",
            const fmi3ValueReference a[], size_t b, const fmi3Int32 c[], fmi3Float64 d[],
            size_t e)
UNSUPPORTED(fmi3ActivateModelPartition, "a scheduled-execution function: this is a "
            "co-simulation FMU", fmi3ValueReference a, fmi3Float64 b)
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif
