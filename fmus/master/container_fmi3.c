/* The FMI 3.0 co-simulation interface of an exported co-simulation (container.h), over the
 * same shared part as the FMI 2.0 one (container.c): the children stay FMI 2.0 FMUs.
 *
 * Types: the outer Real variables are Float64, Integer Int32, Boolean Boolean, String String,
 * all scalars (nValues = nvr). Value reference 0 is `time`, the independent variable FMI 3.0
 * requires. Co-simulation in step mode only: no event mode, no intermediate update, no
 * clocks; every function of the standard is exported and the ones this FMU does not provide
 * return fmi3Error with a logged reason. */
#include <stdlib.h>

#include "fmi3/fmi3.h"
#include "master/container.h"

typedef struct {
    cc_container *cc;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} instance;

static void outer_log(void *env, const char *name, int status, const char *category,
                      const char *message)
{
    const instance *inst = env;
    (void)name;
    if (inst != NULL && inst->log != NULL) {
        inst->log(inst->env, (fmi3Status)status, category, message);
    }
}

#define CC(i) (((instance *)(i))->cc)
#define NEED(i)                                                                               \
    do {                                                                                      \
        if ((i) == NULL) {                                                                    \
            return fmi3Error;                                                                 \
        }                                                                                     \
    } while (0)
#define RET(i, expr) return (fmi3Status)cc_status(CC(i), (expr))

static fmi3Status refuse(fmi3Instance i, const char *fn, const char *why)
{
    NEED(i);
    cc_log(CC(i), 3, NULL, "%s: %s", fn, why);
    RET(i, 3);
}

const char *fmi3GetVersion(void) { return "3.0"; }

fmi3Status fmi3SetDebugLogging(fmi3Instance i, fmi3Boolean loggingOn, size_t n,
                               const fmi3String categories[])
{
    (void)n;
    (void)categories;
    NEED(i);
    if (!cc_allowed(CC(i), "fmi3SetDebugLogging", ~(1u << CC_FATAL))) {
        RET(i, 3);
    }
    CC(i)->logging = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    instance *inst;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (instanceName == NULL || instanceName[0] == '\0') {
        return NULL;
    }
    inst = calloc(1, sizeof *inst);
    if (inst == NULL) {
        return NULL;
    }
    inst->env = instanceEnvironment;
    inst->log = logMessage;
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        outer_log(inst, instanceName, 3, "logStatusError",
                  eventModeUsed ? "eventModeUsed: this FMU has no event mode"
                                : "requiredIntermediateVariables: this FMU has none");
        free(inst);
        return NULL;
    }
    if (resourcePath == NULL) {
        outer_log(inst, instanceName, 3, "logStatusError",
                  "resourcePath is missing: the container reads its children there");
        free(inst);
        return NULL;
    }
    inst->cc = cc_new(instanceName, instantiationToken, resourcePath, outer_log, inst, loggingOn,
                      0);
    if (inst->cc == NULL) {
        free(inst);
        return NULL;
    }
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String token,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback logMessage)
{
    (void)token;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    if (logMessage != NULL) {
        logMessage(env, fmi3Error, "logStatusError",
                   "this FMU has only the co-simulation interface");
    }
    (void)instanceName;
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String token,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment env,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lock,
                                               fmi3UnlockPreemptionCallback unlock)
{
    (void)clockUpdate;
    (void)lock;
    (void)unlock;
    return fmi3InstantiateModelExchange(instanceName, token, resourcePath, visible, loggingOn,
                                        env, logMessage);
}

void fmi3FreeInstance(fmi3Instance i)
{
    instance *inst = i;
    if (inst == NULL) {
        return;
    }
    cc_free(inst->cc);
    free(inst);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance i, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    int s;
    (void)toleranceDefined;
    (void)tolerance;
    NEED(i);
    if (stopTimeDefined && !(stopTime > startTime)) {
        cc_log(CC(i), 3, NULL, "stopTime %.17g s must be after startTime %.17g s", stopTime,
               startTime);
        RET(i, 3);
    }
    s = cc_setup(CC(i), startTime, stopTimeDefined, stopTime);
    if (s > 1) {
        RET(i, s);
    }
    RET(i, cc_enter_init(CC(i)));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance i)
{
    NEED(i);
    RET(i, cc_exit_init(CC(i)));
}

fmi3Status fmi3Terminate(fmi3Instance i)
{
    NEED(i);
    RET(i, cc_terminate(CC(i)));
}

fmi3Status fmi3Reset(fmi3Instance i)
{
    NEED(i);
    RET(i, cc_reset(CC(i)));
}

fmi3Status fmi3DoStep(fmi3Instance i, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    int s;
    (void)noSetPrior;
    NEED(i);
    s = cc_do_step(CC(i), t, h);
    if (eventHandlingNeeded != NULL) {
        *eventHandlingNeeded = false;
    }
    if (terminateSimulation != NULL) {
        *terminateSimulation = CC(i)->terminated != 0;
    }
    if (earlyReturn != NULL) {
        *earlyReturn = false;
    }
    if (lastSuccessfulTime != NULL) {
        *lastSuccessfulTime = CC(i)->last_time;
    }
    RET(i, s);
}

/* ------------------------------------------------------------------ variables */
fmi3Status fmi3GetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues)
{
    size_t k;
    NEED(i);
    if (nValues < nvr) {
        return refuse(i, "fmi3GetFloat64", "nValues is less than nValueReferences");
    }
    for (k = 0; k < nvr; k++) { /* vr 0: time, the others by runs */
        size_t run = k;
        if (vr[k] == 0) {
            if (!cc_allowed(CC(i), "fmi3GetFloat64",
                            ~((1u << CC_FATAL) | (1u << CC_INSTANTIATED)))) {
                RET(i, 3);
            }
            values[k] = CC(i)->last_time;
            continue;
        }
        while (run + 1 < nvr && vr[run + 1] != 0) {
            run++;
        }
        {
            int s = cc_get(CC(i), "fmi3GetFloat64", CC_REAL, vr + k, run - k + 1, values + k,
                           NULL, NULL);
            if (s > 1) {
                RET(i, s);
            }
        }
        k = run;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    size_t k;
    NEED(i);
    if (nValues < nvr) {
        return refuse(i, "fmi3SetFloat64", "nValues is less than nValueReferences");
    }
    for (k = 0; k < nvr; k++) {
        if (vr[k] == 0) {
            return refuse(i, "fmi3SetFloat64", "time (value reference 0) cannot be set");
        }
    }
    RET(i, cc_set(CC(i), "fmi3SetFloat64", CC_REAL, vr, nvr, values, NULL, NULL));
}

fmi3Status fmi3GetInt32(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues)
{
    size_t k;
    NEED(i);
    if (nValues < nvr) {
        return refuse(i, "fmi3GetInt32", "nValues is less than nValueReferences");
    }
    for (k = 0; k < nvr; k++) {
        int x = 0, s = cc_get(CC(i), "fmi3GetInt32", CC_INTEGER, vr + k, 1, NULL, &x, NULL);
        if (s > 1) {
            RET(i, s);
        }
        values[k] = (fmi3Int32)x;
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues)
{
    size_t k;
    NEED(i);
    if (nValues < nvr) {
        return refuse(i, "fmi3SetInt32", "nValues is less than nValueReferences");
    }
    for (k = 0; k < nvr; k++) {
        const int x = (int)values[k];
        int s = cc_set(CC(i), "fmi3SetInt32", CC_INTEGER, vr + k, 1, NULL, &x, NULL);
        if (s > 1) {
            RET(i, s);
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues)
{
    size_t k;
    NEED(i);
    if (nValues < nvr) {
        return refuse(i, "fmi3GetBoolean", "nValues is less than nValueReferences");
    }
    for (k = 0; k < nvr; k++) {
        int x = 0, s = cc_get(CC(i), "fmi3GetBoolean", CC_BOOLEAN, vr + k, 1, NULL, &x, NULL);
        if (s > 1) {
            RET(i, s);
        }
        values[k] = x != 0;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues)
{
    size_t k;
    NEED(i);
    if (nValues < nvr) {
        return refuse(i, "fmi3SetBoolean", "nValues is less than nValueReferences");
    }
    for (k = 0; k < nvr; k++) {
        const int x = values[k] ? 1 : 0;
        int s = cc_set(CC(i), "fmi3SetBoolean", CC_BOOLEAN, vr + k, 1, NULL, &x, NULL);
        if (s > 1) {
            RET(i, s);
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                         fmi3String values[], size_t nValues)
{
    NEED(i);
    if (nValues < nvr) {
        return refuse(i, "fmi3GetString", "nValues is less than nValueReferences");
    }
    RET(i, cc_get(CC(i), "fmi3GetString", CC_STRING, vr, nvr, NULL, NULL, values));
}

fmi3Status fmi3SetString(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues)
{
    NEED(i);
    if (nValues < nvr) {
        return refuse(i, "fmi3SetString", "nValues is less than nValueReferences");
    }
    RET(i, cc_set(CC(i), "fmi3SetString", CC_STRING, vr, nvr, NULL, NULL, values));
}

/* the types this FMU has no variable of */
#define NO_SUCH_TYPE(T, CT)                                                                   \
    fmi3Status fmi3Get##T(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,          \
                          CT values[], size_t nValues)                                        \
    {                                                                                         \
        (void)vr, (void)values, (void)nValues;                                                \
        return nvr == 0 ? fmi3OK                                                              \
                        : refuse(i, "fmi3Get" #T, "no variable is a " #T " (this FMU has "    \
                                 "Float64, Int32, Boolean and String variables)");            \
    }                                                                                         \
    fmi3Status fmi3Set##T(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,          \
                          const CT values[], size_t nValues)                                  \
    {                                                                                         \
        (void)vr, (void)values, (void)nValues;                                                \
        return nvr == 0 ? fmi3OK                                                              \
                        : refuse(i, "fmi3Set" #T, "no variable is a " #T " (this FMU has "    \
                                 "Float64, Int32, Boolean and String variables)");            \
    }

NO_SUCH_TYPE(Float32, fmi3Float32)
NO_SUCH_TYPE(Int8, fmi3Int8)
NO_SUCH_TYPE(UInt8, fmi3UInt8)
NO_SUCH_TYPE(Int16, fmi3Int16)
NO_SUCH_TYPE(UInt16, fmi3UInt16)
NO_SUCH_TYPE(UInt32, fmi3UInt32)
NO_SUCH_TYPE(Int64, fmi3Int64)
NO_SUCH_TYPE(UInt64, fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                         size_t sizes[], fmi3Binary values[], size_t nValues)
{
    (void)vr, (void)sizes, (void)values, (void)nValues;
    return nvr == 0 ? fmi3OK : refuse(i, "fmi3GetBinary", "no variable is a Binary");
}

fmi3Status fmi3SetBinary(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                         const size_t sizes[], const fmi3Binary values[], size_t nValues)
{
    (void)vr, (void)sizes, (void)values, (void)nValues;
    return nvr == 0 ? fmi3OK : refuse(i, "fmi3SetBinary", "no variable is a Binary");
}

/* ------------------------------------------------------------------ states */
fmi3Status fmi3GetFMUState(fmi3Instance i, fmi3FMUState *state)
{
    NEED(i);
    RET(i, cc_get_state(CC(i), state));
}

fmi3Status fmi3SetFMUState(fmi3Instance i, fmi3FMUState state)
{
    NEED(i);
    RET(i, cc_set_state(CC(i), state));
}

fmi3Status fmi3FreeFMUState(fmi3Instance i, fmi3FMUState *state)
{
    NEED(i);
    RET(i, cc_free_state(CC(i), state));
}

/* ------------------------------------------------------------------ not provided */
#define UNSUPPORTED(FN, WHY, ...)                                                             \
    fmi3Status FN(fmi3Instance i, __VA_ARGS__) { return refuse(i, #FN, WHY); }
#define UNSUPPORTED0(FN, WHY)                                                                 \
    fmi3Status FN(fmi3Instance i) { return refuse(i, #FN, WHY); }

#define NO_CLOCKS "this FMU has no clocks"
#define NO_EVENTS "this FMU has no event mode (co-simulation in step mode only)"
#define NO_ME "a model-exchange function: this is a co-simulation FMU"

UNSUPPORTED0(fmi3EnterEventMode, NO_EVENTS)
UNSUPPORTED0(fmi3EnterStepMode, NO_EVENTS)
UNSUPPORTED0(fmi3EnterConfigurationMode, "this FMU has no structural parameters")
UNSUPPORTED0(fmi3ExitConfigurationMode, "this FMU has no structural parameters")
UNSUPPORTED0(fmi3EvaluateDiscreteStates, "not provided (providesEvaluateDiscreteStates is "
             "false)")
UNSUPPORTED0(fmi3EnterContinuousTimeMode, NO_ME)

#if defined(__GNUC__) /* the arguments of the refused calls are not read */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
UNSUPPORTED(fmi3GetClock, NO_CLOCKS, const fmi3ValueReference a[], size_t b, fmi3Clock c[])
UNSUPPORTED(fmi3SetClock, NO_CLOCKS, const fmi3ValueReference a[], size_t b,
            const fmi3Clock c[])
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
UNSUPPORTED(fmi3UpdateDiscreteStates, NO_EVENTS, fmi3Boolean *a, fmi3Boolean *b,
            fmi3Boolean *c, fmi3Boolean *d, fmi3Boolean *e, fmi3Float64 *f)
UNSUPPORTED(fmi3CompletedIntegratorStep, NO_ME, fmi3Boolean a, fmi3Boolean *b, fmi3Boolean *c)
UNSUPPORTED(fmi3SetTime, NO_ME, fmi3Float64 a)
UNSUPPORTED(fmi3SetContinuousStates, NO_ME, const fmi3Float64 a[], size_t b)
UNSUPPORTED(fmi3GetContinuousStateDerivatives, NO_ME, fmi3Float64 a[], size_t b)
UNSUPPORTED(fmi3GetEventIndicators, NO_ME, fmi3Float64 a[], size_t b)
UNSUPPORTED(fmi3GetContinuousStates, NO_ME, fmi3Float64 a[], size_t b)
UNSUPPORTED(fmi3GetNominalsOfContinuousStates, NO_ME, fmi3Float64 a[], size_t b)
UNSUPPORTED(fmi3GetNumberOfEventIndicators, NO_ME, size_t *a)
UNSUPPORTED(fmi3GetNumberOfContinuousStates, NO_ME, size_t *a)
UNSUPPORTED(fmi3GetOutputDerivatives, "not supported (maxOutputDerivativeOrder is 0)",
            const fmi3ValueReference a[], size_t b, const fmi3Int32 c[], fmi3Float64 d[],
            size_t e)
UNSUPPORTED(fmi3ActivateModelPartition, "a scheduled-execution function: this is a "
            "co-simulation FMU", fmi3ValueReference a, fmi3Float64 b)
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif
