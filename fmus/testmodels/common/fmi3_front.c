/* FMI 3.0 front end of the test FMUs: model exchange (fmi3InstantiateModelExchange) and
 * co-simulation (fmi3InstantiateCoSimulation) in one binary, as HAS_ME / HAS_CS of the
 * generated model_config.h say; scheduled execution is not offered
 * (fmi3InstantiateScheduledExecution logs an error and returns NULL).
 *
 * State machine: each function checks the instance's state against the states the standard
 * allows it in (FMI 3.0, section 3.2 / 4.2) and answers fmi3Error with a logged message
 * otherwise. Co-simulation: hasEventMode="false" (events are handled inside fmi3DoStep, an
 * instantiation with eventModeUsed is refused), no early return; fmi3DoStep integrates with
 * the engine's fixed-step forward Euler (engine.h). When the model requests termination,
 * fmi3DoStep returns fmi3OK with *terminateSimulation = fmi3True and *lastSuccessfulTime the
 * time reached; a later fmi3DoStep does not advance and answers fmi3Warning with
 * *terminateSimulation = fmi3True again. Clocks, binaries, configuration mode,
 * directional/adjoint derivatives, output derivatives and variable dependencies at run time
 * are not supported (fmi3Error).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../../fmi3/fmi3.h"
#include "engine.h"

enum {
    S_INSTANTIATED = 1 << 0,
    S_INIT = 1 << 1,
    S_EVENT = 1 << 2,      /* ME */
    S_CONTINUOUS = 1 << 3, /* ME */
    S_STEP = 1 << 4,       /* CS */
    S_TERMINATED = 1 << 5,
    S_ERROR = 1 << 6
};
#define S_ANY 0x7f
#define S_GET (S_INIT | S_EVENT | S_CONTINUOUS | S_STEP | S_TERMINATED | S_ERROR)
#define SETTABLE (S_INSTANTIATED | S_INIT | S_EVENT | S_CONTINUOUS | S_STEP)
#define STATEFUL (S_INSTANTIATED | S_INIT | S_EVENT | S_CONTINUOUS | S_STEP | S_TERMINATED)

typedef struct {
    Engine e;
    bool cs;
    char name[128];
    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment env;
    bool logging_on;
    bool log_all;
} Instance;

static int live_instances = 0; /* for canBeInstantiatedOnlyOncePerProcess */

static const char *state_name(int mode) {
    switch (mode) {
    case S_INSTANTIATED: return "Instantiated";
    case S_INIT: return "Initialization Mode";
    case S_EVENT: return "Event Mode";
    case S_CONTINUOUS: return "Continuous-Time Mode";
    case S_STEP: return "Step Mode";
    case S_TERMINATED: return "Terminated";
    default: return "Error";
    }
}

static void emit(Instance *inst, fmi3Status status, const char *category, const char *message) {
    if (inst->logger == NULL) return;
    if (status == fmi3OK && !inst->logging_on) return;
    inst->logger(inst->env, status, category, message);
}

static void logf_(Instance *inst, fmi3Status status, const char *category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
static void logf_(Instance *inst, fmi3Status status, const char *category, const char *fmt, ...) {
    char message[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(message, sizeof message, fmt, ap);
    va_end(ap);
    emit(inst, status, category, message);
}

static void model_logger(void *instance, ModelStatus status, const char *category,
                         const char *message) {
    Instance *inst = (Instance *)instance;
    if (status == MODEL_OK && !inst->e.s.ctx.log_events && !inst->log_all) return;
    emit(inst, (fmi3Status)status, category, message);
}

static bool allowed(Instance *inst, const char *f, int states) {
    if (inst == NULL) return false;
    if (inst->e.s.mode & states) return true;
    logf_(inst, fmi3Error, "logStatusError", "%s must not be called in state %s", f,
          state_name(inst->e.s.mode));
    return false;
}

static bool is_me(Instance *inst, const char *f) {
    if (!inst->cs) return true;
    logf_(inst, fmi3Error, "logStatusError",
          "%s is a model-exchange function; this instance is a co-simulation one", f);
    return false;
}

static bool is_cs(Instance *inst, const char *f) {
    if (inst->cs) return true;
    logf_(inst, fmi3Error, "logStatusError",
          "%s is a co-simulation function; this instance is a model-exchange one", f);
    return false;
}

static fmi3Status result(Instance *inst, ModelStatus status) {
    if (status >= MODEL_ERROR) inst->e.s.mode = S_ERROR;
    return (fmi3Status)status;
}

static fmi3Status unsupported(Instance *inst, const char *f) {
    logf_(inst, fmi3Error, "logStatusError", "%s is not supported by this FMU", f);
    return fmi3Error;
}

#define INST(f, states)                                                                       \
    Instance *inst = (Instance *)instance;                                                    \
    if (!allowed(inst, f, states)) return fmi3Error

#define UNSUPPORTED(f)                                                                        \
    INST(f, S_ANY);                                                                           \
    return unsupported(inst, f)

const char *fmi3GetVersion(void) { return "3.0"; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    size_t i;
    INST("fmi3SetDebugLogging", S_ANY);
    inst->logging_on = loggingOn;
    inst->e.s.ctx.log_events = loggingOn && nCategories == 0;
    inst->log_all = loggingOn && nCategories == 0;
    for (i = 0; i < nCategories; i++) {
        const char *cat = categories[i];
        if (cat == NULL) continue;
        if (strcmp(cat, "logEvents") == 0) {
            inst->e.s.ctx.log_events = loggingOn;
        } else if (strcmp(cat, "logAll") == 0) {
            inst->log_all = loggingOn;
            inst->e.s.ctx.log_events = loggingOn;
        } else if (strcmp(cat, "logStatusWarning") != 0 && strcmp(cat, "logStatusError") != 0) {
            logf_(inst, fmi3Error, "logStatusError", "unknown log category \"%s\"", cat);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

static void refuse(fmi3LogMessageCallback logger, fmi3InstanceEnvironment env, const char *fmt,
                   ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
static void refuse(fmi3LogMessageCallback logger, fmi3InstanceEnvironment env, const char *fmt,
                   ...) {
    char message[512];
    va_list ap;
    if (logger == NULL) return;
    va_start(ap, fmt);
    vsnprintf(message, sizeof message, fmt, ap);
    va_end(ap);
    logger(env, fmi3Error, "logStatusError", message);
}

static Instance *instantiate(const char *f, bool cs, fmi3String instanceName,
                             fmi3String instantiationToken, fmi3Boolean loggingOn,
                             fmi3InstanceEnvironment env, fmi3LogMessageCallback logger) {
    Instance *inst;
    if (instantiationToken == NULL || strcmp(instantiationToken, INSTANTIATION_TOKEN) != 0) {
        refuse(logger, env, "%s: instantiationToken \"%s\" does not match this FMU's \"%s\"", f,
               instantiationToken != NULL ? instantiationToken : "(null)", INSTANTIATION_TOKEN);
        return NULL;
    }
    if ((cs && !HAS_CS) || (!cs && !HAS_ME)) {
        refuse(logger, env, "%s: this FMU does not offer %s", f,
               cs ? "co-simulation" : "model exchange");
        return NULL;
    }
    if (ONCE_PER_PROCESS && live_instances > 0) {
        refuse(logger, env,
               "%s: canBeInstantiatedOnlyOncePerProcess: an instance exists already", f);
        return NULL;
    }
    inst = (Instance *)calloc(1, sizeof *inst);
    if (inst == NULL) return NULL;
    snprintf(inst->name, sizeof inst->name, "%s", instanceName != NULL ? instanceName : "");
    inst->cs = cs;
    inst->logger = logger;
    inst->env = env;
    inst->logging_on = loggingOn;
    inst->log_all = loggingOn;
    if (!engine_create(&inst->e, cs)) {
        free(inst);
        return NULL;
    }
    inst->e.s.ctx.log = model_logger;
    inst->e.s.ctx.instance = inst;
    inst->e.s.ctx.log_events = loggingOn;
    inst->e.s.mode = S_INSTANTIATED;
    live_instances++;
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath;
    (void)visible;
    return instantiate("fmi3InstantiateModelExchange", false, instanceName, instantiationToken,
                       loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed) {
        refuse(logMessage, instanceEnvironment,
               "fmi3InstantiateCoSimulation: eventModeUsed, but this FMU has no event mode in "
               "co-simulation (hasEventMode=\"false\")");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        refuse(logMessage, instanceEnvironment,
               "fmi3InstantiateCoSimulation: no intermediate variables are provided");
        return NULL;
    }
    return instantiate("fmi3InstantiateCoSimulation", true, instanceName, instantiationToken,
                       loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    refuse(logMessage, instanceEnvironment,
           "fmi3InstantiateScheduledExecution: this FMU does not offer scheduled execution");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    if (inst == NULL) return;
    engine_destroy(&inst->e);
    free(inst);
    live_instances--;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    INST("fmi3EnterInitializationMode", S_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;
    if (stopTimeDefined && stopTime < startTime) {
        logf_(inst, fmi3Error, "logStatusError",
              "fmi3EnterInitializationMode: stopTime %g < startTime %g", stopTime, startTime);
        return fmi3Error;
    }
    inst->e.s.start_time = startTime;
    inst->e.s.stop_time = stopTime;
    inst->e.s.stop_time_defined = stopTimeDefined;
    engine_set_time(&inst->e, startTime);
    inst->e.s.mode = S_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    ModelStatus status;
    INST("fmi3ExitInitializationMode", S_INIT);
    status = engine_exit_initialization(&inst->e);
    if (status >= MODEL_ERROR) return result(inst, status);
    inst->e.s.mode = inst->cs ? S_STEP : S_EVENT;
    return (fmi3Status)status;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    INST("fmi3EnterEventMode", S_EVENT | S_CONTINUOUS);
    if (!is_me(inst, "fmi3EnterEventMode")) return fmi3Error;
    inst->e.s.mode = S_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    INST("fmi3Terminate", S_EVENT | S_CONTINUOUS | S_STEP);
    inst->e.s.mode = S_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    INST("fmi3Reset", S_ANY);
    engine_reset(&inst->e);
    inst->e.s.mode = S_INSTANTIATED;
    return fmi3OK;
}

/* ---- get/set ---------------------------------------------------------------------------- */

static bool check_vr(Instance *inst, const char *f, fmi3ValueReference vr, VarType type) {
    if (vr < N_VRS && MODEL_VARS[vr].type != TYPE_NONE && MODEL_VARS[vr].type == type)
        return true;
    if (vr == 0 && type == TYPE_FLOAT64) return true; /* time, the independent variable */
    logf_(inst, fmi3Error, "logStatusError", "%s: no variable of this type has value reference %u",
          f, (unsigned)vr);
    return false;
}

static bool check_set(Instance *inst, const char *f, fmi3ValueReference vr) {
    unsigned need = 0;
    switch (inst->e.s.mode) {
    case S_INSTANTIATED:
    case S_INIT: need = SET_INIT; break;
    case S_EVENT:
    case S_STEP: need = SET_DISCRETE; break;
    case S_CONTINUOUS: need = SET_CONTINUOUS; break;
    default: need = 0; break;
    }
    if (vr != 0 && need != 0 && (MODEL_VARS[vr].set & need)) return true;
    logf_(inst, fmi3Error, "logStatusError", "%s: variable %s cannot be set in state %s", f,
          MODEL_VARS[vr].name, state_name(inst->e.s.mode));
    return false;
}

static bool check_count(Instance *inst, const char *f, size_t used, size_t nValues) {
    if (used == nValues) return true;
    logf_(inst, fmi3Error, "logStatusError", "%s: nValues is %zu, the variables have %zu values", f,
          nValues, used);
    return false;
}

/* Get/set of one type: T its name in the API, N the model accessor, CT its C type, VT its
 * VarType, TIME what a get of value reference 0 (time, Float64 only) does. */
#define GETSET(T, N, CT, VT, TIME)                                                               \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,   \
                          CT values[], size_t nValues) {                                      \
        size_t i, k = 0;                                                                      \
        ModelStatus status = MODEL_OK;                                                        \
        INST("fmi3Get" #T, S_GET);                                                            \
        if (nvr == 0) return fmi3OK;                                                          \
        if (inst->e.s.mode != S_ERROR) {                                                      \
            status = engine_calculate(&inst->e);                                              \
            if (status >= MODEL_ERROR) return result(inst, status);                           \
        }                                                                                     \
        for (i = 0; i < nvr; i++) {                                                           \
            size_t n;                                                                         \
            if (!check_vr(inst, "fmi3Get" #T, vr[i], VT)) return fmi3Error;                   \
            n = vr[i] == 0 ? 1 : MODEL_VARS[vr[i]].size;                                      \
            if (k + n > nValues) {                                                            \
                check_count(inst, "fmi3Get" #T, k + n, nValues);                              \
                return fmi3Error;                                                             \
            }                                                                                 \
            if (vr[i] == 0) {                                                                 \
                TIME;                                                                         \
            } else if (get_##N(inst->e.model, vr[i], &values[k]) >= MODEL_ERROR) {            \
                return fmi3Error;                                                             \
            }                                                                                 \
            k += n;                                                                           \
        }                                                                                     \
        if (!check_count(inst, "fmi3Get" #T, k, nValues)) return fmi3Error;                   \
        return (fmi3Status)status;                                                            \
    }                                                                                         \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,   \
                          const CT values[], size_t nValues) {                                \
        size_t i, k = 0;                                                                      \
        ModelStatus status = MODEL_OK, s;                                                     \
        INST("fmi3Set" #T, SETTABLE);                                                         \
        for (i = 0; i < nvr; i++) {                                                           \
            size_t n;                                                                         \
            if (!check_vr(inst, "fmi3Set" #T, vr[i], VT) || !check_set(inst, "fmi3Set" #T, vr[i])) \
                return fmi3Error;                                                             \
            n = MODEL_VARS[vr[i]].size;                                                       \
            if (k + n > nValues) {                                                            \
                check_count(inst, "fmi3Set" #T, k + n, nValues);                              \
                return fmi3Error;                                                             \
            }                                                                                 \
            s = set_##N(inst->e.model, &inst->e.s.ctx, vr[i], &values[k]);                    \
            if (s >= MODEL_ERROR) return fmi3Error;                                           \
            status = s > status ? s : status;                                                 \
            inst->e.s.dirty = true;                                                           \
            k += n;                                                                           \
        }                                                                                     \
        if (!check_count(inst, "fmi3Set" #T, k, nValues)) return fmi3Error;                   \
        return (fmi3Status)status;                                                            \
    }

GETSET(Float32, float32, fmi3Float32, TYPE_FLOAT32, (void)0)
GETSET(Float64, float64, fmi3Float64, TYPE_FLOAT64, values[k] = inst->e.s.ctx.time)
GETSET(Int8, int8, fmi3Int8, TYPE_INT8, (void)0)
GETSET(UInt8, uint8, fmi3UInt8, TYPE_UINT8, (void)0)
GETSET(Int16, int16, fmi3Int16, TYPE_INT16, (void)0)
GETSET(UInt16, uint16, fmi3UInt16, TYPE_UINT16, (void)0)
GETSET(Int32, int32, fmi3Int32, TYPE_INT32, (void)0)
GETSET(UInt32, uint32, fmi3UInt32, TYPE_UINT32, (void)0)
GETSET(UInt64, uint64, fmi3UInt64, TYPE_UINT64, (void)0)
GETSET(Boolean, boolean, fmi3Boolean, TYPE_BOOLEAN, (void)0)
GETSET(String, string, fmi3String, TYPE_STRING, (void)0)

/* Int64: the Int64 variables and the enumerations (FMI 3 accesses those as Int64) */
static bool is_int64(fmi3ValueReference vr) {
    return vr < N_VRS &&
           (MODEL_VARS[vr].type == TYPE_INT64 || MODEL_VARS[vr].type == TYPE_ENUMERATION);
}

fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int64 values[], size_t nValues) {
    size_t i, k = 0;
    ModelStatus status = MODEL_OK;
    INST("fmi3GetInt64", S_GET);
    if (nvr == 0) return fmi3OK;
    if (inst->e.s.mode != S_ERROR) {
        status = engine_calculate(&inst->e);
        if (status >= MODEL_ERROR) return result(inst, status);
    }
    for (i = 0; i < nvr; i++) {
        size_t n;
        if (!is_int64(vr[i])) {
            check_vr(inst, "fmi3GetInt64", vr[i], TYPE_INT64);
            return fmi3Error;
        }
        n = MODEL_VARS[vr[i]].size;
        if (k + n > nValues) {
            check_count(inst, "fmi3GetInt64", k + n, nValues);
            return fmi3Error;
        }
        if (get_int64(inst->e.model, vr[i], &values[k]) >= MODEL_ERROR) return fmi3Error;
        k += n;
    }
    if (!check_count(inst, "fmi3GetInt64", k, nValues)) return fmi3Error;
    return (fmi3Status)status;
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int64 values[], size_t nValues) {
    size_t i, k = 0;
    ModelStatus status = MODEL_OK, s;
    INST("fmi3SetInt64", SETTABLE);
    for (i = 0; i < nvr; i++) {
        size_t n;
        if (!is_int64(vr[i])) {
            check_vr(inst, "fmi3SetInt64", vr[i], TYPE_INT64);
            return fmi3Error;
        }
        if (!check_set(inst, "fmi3SetInt64", vr[i])) return fmi3Error;
        n = MODEL_VARS[vr[i]].size;
        if (k + n > nValues) {
            check_count(inst, "fmi3SetInt64", k + n, nValues);
            return fmi3Error;
        }
        s = set_int64(inst->e.model, &inst->e.s.ctx, vr[i], &values[k]);
        if (s >= MODEL_ERROR) return fmi3Error;
        status = s > status ? s : status;
        inst->e.s.dirty = true;
        k += n;
    }
    if (!check_count(inst, "fmi3SetInt64", k, nValues)) return fmi3Error;
    return (fmi3Status)status;
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)vr, (void)nvr, (void)valueSizes, (void)values, (void)nValues;
    UNSUPPORTED("fmi3GetBinary (no Binary variables)");
}
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)vr, (void)nvr, (void)valueSizes, (void)values, (void)nValues;
    UNSUPPORTED("fmi3SetBinary (no Binary variables)");
}
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    (void)vr, (void)nvr, (void)values;
    UNSUPPORTED("fmi3GetClock (no clocks)");
}
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    (void)vr, (void)nvr, (void)values;
    UNSUPPORTED("fmi3SetClock (no clocks)");
}
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference vr,
                                               size_t *n) {
    (void)vr, (void)n;
    UNSUPPORTED("fmi3GetNumberOfVariableDependencies");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t n) {
    (void)dependent, (void)elementIndicesOfDependent, (void)independents;
    (void)elementIndicesOfIndependents, (void)dependencyKinds, (void)n;
    UNSUPPORTED("fmi3GetVariableDependencies");
}

/* ---- FMU state ---------------------------------------------------------------------------- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state) {
    EngineSnapshot *snap;
    INST("fmi3GetFMUState", STATEFUL);
    if (state == NULL) return fmi3Error;
    snap = engine_snapshot(&inst->e);
    if (snap == NULL) {
        logf_(inst, fmi3Error, "logStatusError", "fmi3GetFMUState: out of memory");
        return fmi3Error;
    }
    if (*state != NULL) free(*state);
    *state = snap;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state) {
    INST("fmi3SetFMUState", STATEFUL);
    if (!engine_snapshot_valid((const EngineSnapshot *)state, engine_snapshot_size())) {
        logf_(inst, fmi3Error, "logStatusError", "fmi3SetFMUState: not an FMU state of this FMU");
        return fmi3Error;
    }
    engine_restore(&inst->e, (const EngineSnapshot *)state);
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state) {
    INST("fmi3FreeFMUState", S_ANY);
    if (state == NULL) return fmi3OK;
    free(*state);
    *state = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state, size_t *size) {
    INST("fmi3SerializedFMUStateSize", S_ANY);
    (void)state;
    *size = engine_snapshot_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state,
                                 fmi3Byte serializedState[], size_t size) {
    INST("fmi3SerializeFMUState", S_ANY);
    if (!engine_snapshot_valid((const EngineSnapshot *)state, engine_snapshot_size()) ||
        size < engine_snapshot_size()) {
        logf_(inst, fmi3Error, "logStatusError", "fmi3SerializeFMUState: bad state or size");
        return fmi3Error;
    }
    memcpy(serializedState, state, engine_snapshot_size());
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *state) {
    EngineSnapshot *snap;
    INST("fmi3DeserializeFMUState", S_ANY);
    if (size != engine_snapshot_size()) {
        logf_(inst, fmi3Error, "logStatusError",
              "fmi3DeserializeFMUState: %zu bytes, expected %zu", size, engine_snapshot_size());
        return fmi3Error;
    }
    snap = (EngineSnapshot *)malloc(size);
    if (snap == NULL) return fmi3Error;
    memcpy(snap, serializedState, size);
    if (!engine_snapshot_valid(snap, size)) {
        free(snap);
        logf_(inst, fmi3Error, "logStatusError", "fmi3DeserializeFMUState: not a state of this FMU");
        return fmi3Error;
    }
    *state = snap;
    return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference u[],
                                        size_t nu, const fmi3ValueReference k[], size_t nk,
                                        const fmi3Float64 seed[], size_t ns,
                                        fmi3Float64 sensitivity[], size_t nsens) {
    (void)u, (void)nu, (void)k, (void)nk, (void)seed, (void)ns, (void)sensitivity, (void)nsens;
    UNSUPPORTED("fmi3GetDirectionalDerivative (providesDirectionalDerivatives=false)");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference u[],
                                    size_t nu, const fmi3ValueReference k[], size_t nk,
                                    const fmi3Float64 seed[], size_t ns,
                                    fmi3Float64 sensitivity[], size_t nsens) {
    (void)u, (void)nu, (void)k, (void)nk, (void)seed, (void)ns, (void)sensitivity, (void)nsens;
    UNSUPPORTED("fmi3GetAdjointDerivative (providesAdjointDerivatives=false)");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    UNSUPPORTED("fmi3EnterConfigurationMode (no structural parameters)");
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    UNSUPPORTED("fmi3ExitConfigurationMode (no structural parameters)");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)nvr, (void)intervals, (void)qualifiers;
    UNSUPPORTED("fmi3GetIntervalDecimal (no clocks)");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions, (void)qualifiers;
    UNSUPPORTED("fmi3GetIntervalFraction (no clocks)");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    (void)vr, (void)nvr, (void)shifts;
    UNSUPPORTED("fmi3GetShiftDecimal (no clocks)");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    UNSUPPORTED("fmi3GetShiftFraction (no clocks)");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Float64 intervals[]) {
    (void)vr, (void)nvr, (void)intervals;
    UNSUPPORTED("fmi3SetIntervalDecimal (no clocks)");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    UNSUPPORTED("fmi3SetIntervalFraction (no clocks)");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr, (void)nvr, (void)shifts;
    UNSUPPORTED("fmi3SetShiftDecimal (no clocks)");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    UNSUPPORTED("fmi3SetShiftFraction (no clocks)");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    UNSUPPORTED("fmi3EvaluateDiscreteStates (no clocks)");
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference, (void)activationTime;
    UNSUPPORTED("fmi3ActivateModelPartition (no scheduled execution)");
}

/* ---- model exchange ----------------------------------------------------------------------- */

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    ModelStatus status;
    const ModelContext *ctx;
    INST("fmi3UpdateDiscreteStates", S_EVENT);
    status = engine_event_update(&inst->e);
    if (status >= MODEL_ERROR) return result(inst, status);
    ctx = &inst->e.s.ctx;
    *discreteStatesNeedUpdate = ctx->newDiscreteStatesNeeded;
    *terminateSimulation = ctx->terminateSimulation;
    *nominalsOfContinuousStatesChanged = ctx->nominalsOfContinuousStatesChanged;
    *valuesOfContinuousStatesChanged = ctx->valuesOfContinuousStatesChanged;
    *nextEventTimeDefined = ctx->nextEventTimeDefined;
    *nextEventTime = ctx->nextEventTimeDefined ? ctx->nextEventTime : 0.0;
    return (fmi3Status)status;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    INST("fmi3EnterContinuousTimeMode", S_EVENT);
    if (!is_me(inst, "fmi3EnterContinuousTimeMode")) return fmi3Error;
    inst->e.s.mode = S_CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    INST("fmi3CompletedIntegratorStep", S_CONTINUOUS);
    (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = false; /* no step events */
    *terminateSimulation = false;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    INST("fmi3SetTime", S_EVENT | S_CONTINUOUS);
    if (!is_me(inst, "fmi3SetTime")) return fmi3Error;
    engine_set_time(&inst->e, time);
    return fmi3OK;
}

static bool check_nx(Instance *inst, const char *f, size_t n, size_t expected) {
    if (n == expected) return true;
    logf_(inst, fmi3Error, "logStatusError", "%s: %zu values, the model has %zu", f, n, expected);
    return false;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    INST("fmi3SetContinuousStates", S_CONTINUOUS);
    if (!check_nx(inst, "fmi3SetContinuousStates", nx, N_STATES)) return fmi3Error;
    if (N_STATES > 0) set_continuous_states(inst->e.model, x);
    inst->e.s.dirty = true;
    return fmi3OK;
}

#define ME_GET (S_INIT | S_EVENT | S_CONTINUOUS | S_TERMINATED | S_ERROR)

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nx) {
    ModelStatus status, s;
    INST("fmi3GetContinuousStateDerivatives", ME_GET);
    if (!is_me(inst, "fmi3GetContinuousStateDerivatives") ||
        !check_nx(inst, "fmi3GetContinuousStateDerivatives", nx, N_STATES))
        return fmi3Error;
    if (N_STATES == 0) return fmi3OK;
    status = engine_calculate(&inst->e);
    if (status >= MODEL_ERROR) return result(inst, status);
    s = get_derivatives(inst->e.model, &inst->e.s.ctx, derivatives);
    if (s >= MODEL_ERROR) return result(inst, s);
    return (fmi3Status)(s > status ? s : status);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t ni) {
    ModelStatus status;
    INST("fmi3GetEventIndicators", ME_GET);
    if (!is_me(inst, "fmi3GetEventIndicators") ||
        !check_nx(inst, "fmi3GetEventIndicators", ni, N_EVENT_INDICATORS))
        return fmi3Error;
    if (N_EVENT_INDICATORS == 0) return fmi3OK;
    status = engine_calculate(&inst->e);
    if (status >= MODEL_ERROR) return result(inst, status);
    get_event_indicators(inst->e.model, eventIndicators);
    return (fmi3Status)status;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    INST("fmi3GetContinuousStates", ME_GET);
    if (!is_me(inst, "fmi3GetContinuousStates") ||
        !check_nx(inst, "fmi3GetContinuousStates", nx, N_STATES))
        return fmi3Error;
    if (N_STATES > 0) get_continuous_states(inst->e.model, x);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nx) {
    size_t i;
    INST("fmi3GetNominalsOfContinuousStates", ME_GET);
    if (!is_me(inst, "fmi3GetNominalsOfContinuousStates") ||
        !check_nx(inst, "fmi3GetNominalsOfContinuousStates", nx, N_STATES))
        return fmi3Error;
    for (i = 0; i < nx; i++) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    INST("fmi3GetNumberOfEventIndicators", S_ANY);
    *n = N_EVENT_INDICATORS;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) {
    INST("fmi3GetNumberOfContinuousStates", S_ANY);
    *n = N_STATES;
    return fmi3OK;
}

/* ---- co-simulation ------------------------------------------------------------------------ */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    UNSUPPORTED("fmi3EnterStepMode (no event mode in co-simulation: hasEventMode=false)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int32 order[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)vr, (void)nvr, (void)order, (void)values, (void)nValues;
    UNSUPPORTED("fmi3GetOutputDerivatives (maxOutputDerivativeOrder=0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    ModelStatus status;
    INST("fmi3DoStep", S_STEP);
    if (!is_cs(inst, "fmi3DoStep")) return fmi3Error;
    (void)noSetFMUStatePriorToCurrentPoint;
    *eventHandlingNeeded = false;
    *earlyReturn = false;
    *terminateSimulation = false;
    *lastSuccessfulTime = inst->e.s.ctx.time;
    if (!(communicationStepSize > 0.0)) {
        logf_(inst, fmi3Error, "logStatusError", "fmi3DoStep: communicationStepSize %g <= 0",
              communicationStepSize);
        return fmi3Error;
    }
    if (fabs(currentCommunicationPoint - inst->e.s.ctx.time) >
        engine_time_tolerance(currentCommunicationPoint)) {
        logf_(inst, fmi3Error, "logStatusError",
              "fmi3DoStep: currentCommunicationPoint %.17g is not the FMU's time %.17g",
              currentCommunicationPoint, inst->e.s.ctx.time);
        return fmi3Error;
    }
    if (inst->e.s.terminated) {
        logf_(inst, fmi3Warning, "logStatusWarning",
              "fmi3DoStep: the model has requested to terminate the simulation at t = %.17g",
              inst->e.s.ctx.time);
        *terminateSimulation = true;
        return fmi3Warning;
    }
    status = engine_do_step(&inst->e, currentCommunicationPoint, communicationStepSize);
    *lastSuccessfulTime = inst->e.s.last_successful_time;
    if (status >= MODEL_ERROR) return result(inst, status);
    if (inst->e.s.terminated) {
        *terminateSimulation = true;
        logf_(inst, fmi3OK, "logEvents", "the model requested termination at t = %.17g",
              inst->e.s.ctx.time);
    }
    return (fmi3Status)status;
}
