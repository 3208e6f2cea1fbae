/* FMI 2.0 front end of the test FMUs: every FMI 2.0 function, model exchange and
 * co-simulation in one binary (which interfaces an FMU offers is HAS_ME / HAS_CS of the
 * generated model_config.h, as its modelDescription.xml declares them).
 *
 * State machine: each function checks the instance's state against the states the standard
 * allows it in (FMI 2.0, sections 3.2.3 and 4.2.4) and answers fmi2Error with a logged message
 * otherwise. Errors and warnings are always logged; info messages ("logEvents", "logAll") only
 * with debug logging on. FMU states are byte copies (engine.h), serializable. Directional
 * derivatives, input interpolation, output derivatives and asynchronous steps are not
 * supported (fmi2Error), as the description declares.
 *
 * Co-simulation: fmi2DoStep integrates with the engine's fixed-step forward Euler (engine.h).
 * When the model requests termination, fmi2DoStep returns fmi2Discard,
 * fmi2GetBooleanStatus(fmi2Terminated) gives fmi2True and fmi2GetRealStatus(
 * fmi2LastSuccessfulTime) the time reached; a model error gives fmi2Error (state Error).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "engine.h"
#include "../../fmi2/fmi2_me.h" /* the model-exchange part of the project's FMI 2.0 header */

enum {
    S_INSTANTIATED = 1 << 0,
    S_INIT = 1 << 1,
    S_EVENT = 1 << 2,      /* ME */
    S_CONTINUOUS = 1 << 3, /* ME */
    S_STEP_COMPLETE = 1 << 4,
    S_STEP_FAILED = 1 << 5,
    S_TERMINATED = 1 << 6,
    S_ERROR = 1 << 7
};
#define S_ANY 0xff
#define S_GET (S_INIT | S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED | S_ERROR)

typedef struct {
    Engine e;
    fmi2Type type;
    char name[128];
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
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
    case S_STEP_COMPLETE: return "stepComplete";
    case S_STEP_FAILED: return "stepFailed";
    case S_TERMINATED: return "Terminated";
    default: return "Error";
    }
}

static void emit(Instance *inst, fmi2Status status, const char *category, const char *message) {
    char escaped[2048];
    size_t i, j = 0;
    if (inst->logger == NULL) return;
    if (status == fmi2OK && !inst->logging_on) return;
    for (i = 0; message[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (message[i] == '%') escaped[j++] = '%'; /* the message is a format string */
        escaped[j++] = message[i];
    }
    escaped[j] = '\0';
    inst->logger(inst->env, inst->name, status, category, escaped);
}

static void logf_(Instance *inst, fmi2Status status, const char *category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
static void logf_(Instance *inst, fmi2Status status, const char *category, const char *fmt, ...) {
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
    emit(inst, (fmi2Status)status, category, message);
}

static bool allowed(Instance *inst, const char *f, int states) {
    if (inst == NULL) return false;
    if (inst->e.s.mode & states) return true;
    logf_(inst, fmi2Error, "logStatusError", "%s must not be called in state %s", f,
          state_name(inst->e.s.mode));
    return false;
}

static bool is_me(Instance *inst, const char *f) {
    if (inst->type == fmi2ModelExchange) return true;
    logf_(inst, fmi2Error, "logStatusError",
          "%s is a model-exchange function; this instance is a co-simulation one", f);
    return false;
}

static bool is_cs(Instance *inst, const char *f) {
    if (inst->type == fmi2CoSimulation) return true;
    logf_(inst, fmi2Error, "logStatusError",
          "%s is a co-simulation function; this instance is a model-exchange one", f);
    return false;
}

/* a model status -> fmi2Status; an error puts the instance in state Error */
static fmi2Status result(Instance *inst, ModelStatus status) {
    if (status >= MODEL_ERROR) inst->e.s.mode = S_ERROR;
    return (fmi2Status)status;
}

#define INST(f, states)                                                                       \
    Instance *inst = (Instance *)c;                                                           \
    if (!allowed(inst, f, states)) return fmi2Error

const char *fmi2GetTypesPlatform(void) { return "default"; }
const char *fmi2GetVersion(void) { return "2.0"; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    size_t i;
    INST("fmi2SetDebugLogging", S_ANY);
    inst->logging_on = loggingOn != fmi2False;
    inst->e.s.ctx.log_events = inst->logging_on && nCategories == 0;
    inst->log_all = inst->logging_on && nCategories == 0;
    for (i = 0; i < nCategories; i++) {
        const char *cat = categories[i];
        if (cat == NULL) continue;
        if (strcmp(cat, "logEvents") == 0) {
            inst->e.s.ctx.log_events = inst->logging_on;
        } else if (strcmp(cat, "logAll") == 0) {
            inst->log_all = inst->logging_on;
            inst->e.s.ctx.log_events = inst->logging_on;
        } else if (strcmp(cat, "logStatusWarning") != 0 && strcmp(cat, "logStatusError") != 0) {
            logf_(inst, fmi2Error, "logStatusError", "unknown log category \"%s\"", cat);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *inst;
    fmi2CallbackLogger logger = functions != NULL ? functions->logger : NULL;
    fmi2ComponentEnvironment env = functions != NULL ? functions->componentEnvironment : NULL;
    const char *name = instanceName != NULL ? instanceName : "";
    (void)fmuResourceLocation;
    (void)visible;
#define FAIL(...)                                                                             \
    do {                                                                                      \
        char msg_[512];                                                                       \
        snprintf(msg_, sizeof msg_, __VA_ARGS__);                                             \
        if (logger != NULL) logger(env, name, fmi2Error, "logStatusError", "%s", msg_);       \
        return NULL;                                                                          \
    } while (0)
    if (fmuGUID == NULL || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0)
        FAIL("fmi2Instantiate: GUID \"%s\" does not match this FMU's \"%s\"",
             fmuGUID != NULL ? fmuGUID : "(null)", INSTANTIATION_TOKEN);
    if (fmuType == fmi2ModelExchange && !HAS_ME)
        FAIL("fmi2Instantiate: this FMU does not offer model exchange");
    if (fmuType == fmi2CoSimulation && !HAS_CS)
        FAIL("fmi2Instantiate: this FMU does not offer co-simulation");
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation)
        FAIL("fmi2Instantiate: unknown fmuType %d", (int)fmuType);
    if (ONCE_PER_PROCESS && live_instances > 0)
        FAIL("fmi2Instantiate: canBeInstantiatedOnlyOncePerProcess: an instance exists already");
#undef FAIL
    inst = (Instance *)calloc(1, sizeof *inst);
    if (inst == NULL) return NULL;
    snprintf(inst->name, sizeof inst->name, "%s", name);
    inst->type = fmuType;
    inst->logger = logger;
    inst->env = env;
    inst->logging_on = loggingOn != fmi2False;
    inst->log_all = inst->logging_on;
    if (!engine_create(&inst->e, fmuType == fmi2CoSimulation)) {
        free(inst);
        return NULL;
    }
    inst->e.s.ctx.log = model_logger;
    inst->e.s.ctx.instance = inst;
    inst->e.s.ctx.log_events = inst->logging_on;
    inst->e.s.mode = S_INSTANTIATED;
    live_instances++;
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (inst == NULL) return;
    engine_destroy(&inst->e);
    free(inst);
    live_instances--;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    INST("fmi2SetupExperiment", S_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;
    if (stopTimeDefined && stopTime < startTime) {
        logf_(inst, fmi2Error, "logStatusError", "fmi2SetupExperiment: stopTime %g < startTime %g",
              stopTime, startTime);
        return fmi2Error;
    }
    inst->e.s.start_time = startTime;
    inst->e.s.stop_time = stopTime;
    inst->e.s.stop_time_defined = stopTimeDefined != fmi2False;
    engine_set_time(&inst->e, startTime);
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    INST("fmi2EnterInitializationMode", S_INSTANTIATED);
    inst->e.s.mode = S_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ModelStatus status;
    INST("fmi2ExitInitializationMode", S_INIT);
    status = engine_exit_initialization(&inst->e);
    if (status >= MODEL_ERROR) return result(inst, status);
    inst->e.s.mode = inst->type == fmi2ModelExchange ? S_EVENT : S_STEP_COMPLETE;
    return (fmi2Status)status;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    INST("fmi2Terminate", S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE | S_STEP_FAILED);
    inst->e.s.mode = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    INST("fmi2Reset", S_ANY);
    engine_reset(&inst->e);
    inst->e.s.mode = S_INSTANTIATED;
    return fmi2OK;
}

/* ---- get/set ---------------------------------------------------------------------------- */

static bool check_vr(Instance *inst, const char *f, fmi2ValueReference vr, VarType t1, VarType t2) {
    if (vr < N_VRS && MODEL_VARS[vr].type != TYPE_NONE &&
        (MODEL_VARS[vr].type == t1 || MODEL_VARS[vr].type == t2)) {
        if (MODEL_VARS[vr].size == 1) return true;
        logf_(inst, fmi2Error, "logStatusError", "%s: variable %s is an array", f,
              MODEL_VARS[vr].name);
        return false;
    }
    logf_(inst, fmi2Error, "logStatusError", "%s: no variable of this type has value reference %u",
          f, vr);
    return false;
}

static bool check_set(Instance *inst, const char *f, fmi2ValueReference vr) {
    unsigned need = 0;
    switch (inst->e.s.mode) {
    case S_INSTANTIATED:
    case S_INIT: need = SET_INIT; break;
    case S_EVENT:
    case S_STEP_COMPLETE: need = SET_DISCRETE; break;
    case S_CONTINUOUS: need = SET_CONTINUOUS; break;
    default: need = 0; break;
    }
    if (need != 0 && (MODEL_VARS[vr].set & need)) return true;
    logf_(inst, fmi2Error, "logStatusError", "%s: variable %s cannot be set in state %s", f,
          MODEL_VARS[vr].name, state_name(inst->e.s.mode));
    return false;
}

static fmi2Status calculate(Instance *inst) {
    ModelStatus status = engine_calculate(&inst->e);
    return result(inst, status);
}

#define SETTABLE (S_INSTANTIATED | S_INIT | S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE)

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    size_t i;
    fmi2Status status;
    INST("fmi2GetReal", S_GET);
    if (nvr == 0) return fmi2OK;
    status = inst->e.s.mode == S_ERROR ? fmi2OK : calculate(inst);
    if (status >= fmi2Error) return status;
    for (i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2GetReal", vr[i], TYPE_FLOAT64, TYPE_FLOAT64)) return fmi2Error;
        if (get_float64(inst->e.model, vr[i], &value[i]) >= MODEL_ERROR) return fmi2Error;
    }
    return status;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    size_t i;
    fmi2Status status;
    INST("fmi2GetInteger", S_GET);
    if (nvr == 0) return fmi2OK;
    status = inst->e.s.mode == S_ERROR ? fmi2OK : calculate(inst);
    if (status >= fmi2Error) return status;
    for (i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2GetInteger", vr[i], TYPE_INT32, TYPE_ENUMERATION))
            return fmi2Error;
        if (MODEL_VARS[vr[i]].type == TYPE_ENUMERATION) {
            int64_t v;
            if (get_int64(inst->e.model, vr[i], &v) >= MODEL_ERROR) return fmi2Error;
            value[i] = (fmi2Integer)v;
        } else {
            int32_t v;
            if (get_int32(inst->e.model, vr[i], &v) >= MODEL_ERROR) return fmi2Error;
            value[i] = (fmi2Integer)v;
        }
    }
    return status;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    size_t i;
    fmi2Status status;
    INST("fmi2GetBoolean", S_GET);
    if (nvr == 0) return fmi2OK;
    status = inst->e.s.mode == S_ERROR ? fmi2OK : calculate(inst);
    if (status >= fmi2Error) return status;
    for (i = 0; i < nvr; i++) {
        bool v;
        if (!check_vr(inst, "fmi2GetBoolean", vr[i], TYPE_BOOLEAN, TYPE_BOOLEAN)) return fmi2Error;
        if (get_boolean(inst->e.model, vr[i], &v) >= MODEL_ERROR) return fmi2Error;
        value[i] = v ? fmi2True : fmi2False;
    }
    return status;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    size_t i;
    fmi2Status status;
    INST("fmi2GetString", S_GET);
    if (nvr == 0) return fmi2OK;
    status = inst->e.s.mode == S_ERROR ? fmi2OK : calculate(inst);
    if (status >= fmi2Error) return status;
    for (i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2GetString", vr[i], TYPE_STRING, TYPE_STRING)) return fmi2Error;
        if (get_string(inst->e.model, vr[i], &value[i]) >= MODEL_ERROR) return fmi2Error;
    }
    return status;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    size_t i;
    ModelStatus status = MODEL_OK, s;
    INST("fmi2SetReal", SETTABLE);
    for (i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2SetReal", vr[i], TYPE_FLOAT64, TYPE_FLOAT64) ||
            !check_set(inst, "fmi2SetReal", vr[i]))
            return fmi2Error;
        s = set_float64(inst->e.model, &inst->e.s.ctx, vr[i], &value[i]);
        if (s >= MODEL_ERROR) return fmi2Error;
        status = s > status ? s : status;
        inst->e.s.dirty = true;
    }
    return (fmi2Status)status;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    size_t i;
    ModelStatus status = MODEL_OK, s;
    INST("fmi2SetInteger", SETTABLE);
    for (i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2SetInteger", vr[i], TYPE_INT32, TYPE_ENUMERATION) ||
            !check_set(inst, "fmi2SetInteger", vr[i]))
            return fmi2Error;
        if (MODEL_VARS[vr[i]].type == TYPE_ENUMERATION) {
            int64_t v = value[i];
            s = set_int64(inst->e.model, &inst->e.s.ctx, vr[i], &v);
        } else {
            int32_t v = value[i];
            s = set_int32(inst->e.model, &inst->e.s.ctx, vr[i], &v);
        }
        if (s >= MODEL_ERROR) return fmi2Error;
        status = s > status ? s : status;
        inst->e.s.dirty = true;
    }
    return (fmi2Status)status;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    size_t i;
    ModelStatus status = MODEL_OK, s;
    INST("fmi2SetBoolean", SETTABLE);
    for (i = 0; i < nvr; i++) {
        bool v = value[i] != fmi2False;
        if (!check_vr(inst, "fmi2SetBoolean", vr[i], TYPE_BOOLEAN, TYPE_BOOLEAN) ||
            !check_set(inst, "fmi2SetBoolean", vr[i]))
            return fmi2Error;
        s = set_boolean(inst->e.model, &inst->e.s.ctx, vr[i], &v);
        if (s >= MODEL_ERROR) return fmi2Error;
        status = s > status ? s : status;
        inst->e.s.dirty = true;
    }
    return (fmi2Status)status;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    size_t i;
    ModelStatus status = MODEL_OK, s;
    INST("fmi2SetString", SETTABLE);
    for (i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2SetString", vr[i], TYPE_STRING, TYPE_STRING) ||
            !check_set(inst, "fmi2SetString", vr[i]))
            return fmi2Error;
        if (value[i] == NULL) {
            logf_(inst, fmi2Error, "logStatusError", "fmi2SetString: NULL for %s",
                  MODEL_VARS[vr[i]].name);
            return fmi2Error;
        }
        s = set_string(inst->e.model, &inst->e.s.ctx, vr[i], &value[i]);
        if (s >= MODEL_ERROR) return fmi2Error;
        status = s > status ? s : status;
        inst->e.s.dirty = true;
    }
    return (fmi2Status)status;
}

/* ---- FMU state ---------------------------------------------------------------------------- */

#define STATEFUL (S_INSTANTIATED | S_INIT | S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE | \
                  S_STEP_FAILED | S_TERMINATED)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    EngineSnapshot *snap;
    INST("fmi2GetFMUstate", STATEFUL);
    if (state == NULL) return fmi2Error;
    snap = engine_snapshot(&inst->e);
    if (snap == NULL) {
        logf_(inst, fmi2Error, "logStatusError", "fmi2GetFMUstate: out of memory");
        return fmi2Error;
    }
    if (*state != NULL) free(*state); /* "overwrite" a state the master passes back */
    *state = snap;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    INST("fmi2SetFMUstate", STATEFUL);
    if (!engine_snapshot_valid((const EngineSnapshot *)state, engine_snapshot_size())) {
        logf_(inst, fmi2Error, "logStatusError", "fmi2SetFMUstate: not an FMU state of this FMU");
        return fmi2Error;
    }
    engine_restore(&inst->e, (const EngineSnapshot *)state);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    INST("fmi2FreeFMUstate", S_ANY);
    if (state == NULL) return fmi2OK;
    free(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    INST("fmi2SerializedFMUstateSize", S_ANY);
    (void)state;
    *size = engine_snapshot_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state,
                                 fmi2Byte serializedState[], size_t size) {
    INST("fmi2SerializeFMUstate", S_ANY);
    if (!engine_snapshot_valid((const EngineSnapshot *)state, engine_snapshot_size()) ||
        size < engine_snapshot_size()) {
        logf_(inst, fmi2Error, "logStatusError", "fmi2SerializeFMUstate: bad state or size");
        return fmi2Error;
    }
    memcpy(serializedState, state, engine_snapshot_size());
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *state) {
    EngineSnapshot *snap;
    INST("fmi2DeSerializeFMUstate", S_ANY);
    if (size != engine_snapshot_size()) {
        logf_(inst, fmi2Error, "logStatusError",
              "fmi2DeSerializeFMUstate: %zu bytes, expected %zu", size, engine_snapshot_size());
        return fmi2Error;
    }
    snap = (EngineSnapshot *)malloc(size);
    if (snap == NULL) return fmi2Error;
    memcpy(snap, serializedState, size);
    if (!engine_snapshot_valid(snap, size)) {
        free(snap);
        logf_(inst, fmi2Error, "logStatusError", "fmi2DeSerializeFMUstate: not a state of this FMU");
        return fmi2Error;
    }
    *state = snap;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    INST("fmi2GetDirectionalDerivative", S_ANY);
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    logf_(inst, fmi2Error, "logStatusError",
          "fmi2GetDirectionalDerivative is not supported (providesDirectionalDerivative=false)");
    return fmi2Error;
}

/* ---- model exchange ----------------------------------------------------------------------- */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    INST("fmi2EnterEventMode", S_EVENT | S_CONTINUOUS);
    if (!is_me(inst, "fmi2EnterEventMode")) return fmi2Error;
    inst->e.s.mode = S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    ModelStatus status;
    const ModelContext *ctx;
    INST("fmi2NewDiscreteStates", S_EVENT);
    if (!is_me(inst, "fmi2NewDiscreteStates")) return fmi2Error;
    status = engine_event_update(&inst->e);
    if (status >= MODEL_ERROR) return result(inst, status);
    ctx = &inst->e.s.ctx;
    eventInfo->newDiscreteStatesNeeded = ctx->newDiscreteStatesNeeded;
    eventInfo->terminateSimulation = ctx->terminateSimulation;
    eventInfo->nominalsOfContinuousStatesChanged = ctx->nominalsOfContinuousStatesChanged;
    eventInfo->valuesOfContinuousStatesChanged = ctx->valuesOfContinuousStatesChanged;
    eventInfo->nextEventTimeDefined = ctx->nextEventTimeDefined;
    eventInfo->nextEventTime = ctx->nextEventTime;
    return (fmi2Status)status;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    INST("fmi2EnterContinuousTimeMode", S_EVENT);
    if (!is_me(inst, "fmi2EnterContinuousTimeMode")) return fmi2Error;
    inst->e.s.mode = S_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    INST("fmi2CompletedIntegratorStep", S_CONTINUOUS);
    if (!is_me(inst, "fmi2CompletedIntegratorStep")) return fmi2Error;
    (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = fmi2False; /* no step events */
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    INST("fmi2SetTime", S_EVENT | S_CONTINUOUS);
    if (!is_me(inst, "fmi2SetTime")) return fmi2Error;
    engine_set_time(&inst->e, time);
    return fmi2OK;
}

static bool check_nx(Instance *inst, const char *f, size_t n, size_t expected) {
    if (n == expected) return true;
    logf_(inst, fmi2Error, "logStatusError", "%s: %zu values, the model has %zu", f, n, expected);
    return false;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    INST("fmi2SetContinuousStates", S_CONTINUOUS);
    if (!is_me(inst, "fmi2SetContinuousStates") ||
        !check_nx(inst, "fmi2SetContinuousStates", nx, N_STATES))
        return fmi2Error;
    if (N_STATES > 0) set_continuous_states(inst->e.model, x);
    inst->e.s.dirty = true;
    return fmi2OK;
}

#define ME_GET (S_INIT | S_EVENT | S_CONTINUOUS | S_TERMINATED | S_ERROR)

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    fmi2Status status;
    INST("fmi2GetDerivatives", ME_GET);
    if (!is_me(inst, "fmi2GetDerivatives") ||
        !check_nx(inst, "fmi2GetDerivatives", nx, N_STATES))
        return fmi2Error;
    if (N_STATES == 0) return fmi2OK;
    status = calculate(inst);
    if (status >= fmi2Error) return status;
    {
        ModelStatus s = get_derivatives(inst->e.model, &inst->e.s.ctx, derivatives);
        if (s >= MODEL_ERROR) return result(inst, s);
        return (fmi2Status)s > status ? (fmi2Status)s : status;
    }
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    fmi2Status status;
    INST("fmi2GetEventIndicators", ME_GET);
    if (!is_me(inst, "fmi2GetEventIndicators") ||
        !check_nx(inst, "fmi2GetEventIndicators", ni, N_EVENT_INDICATORS))
        return fmi2Error;
    if (N_EVENT_INDICATORS == 0) return fmi2OK;
    status = calculate(inst);
    if (status >= fmi2Error) return status;
    get_event_indicators(inst->e.model, eventIndicators);
    return status;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    INST("fmi2GetContinuousStates", ME_GET);
    if (!is_me(inst, "fmi2GetContinuousStates") ||
        !check_nx(inst, "fmi2GetContinuousStates", nx, N_STATES))
        return fmi2Error;
    if (N_STATES > 0) get_continuous_states(inst->e.model, x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    size_t i;
    INST("fmi2GetNominalsOfContinuousStates", ME_GET);
    if (!is_me(inst, "fmi2GetNominalsOfContinuousStates") ||
        !check_nx(inst, "fmi2GetNominalsOfContinuousStates", nx, N_STATES))
        return fmi2Error;
    for (i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}

/* ---- co-simulation ------------------------------------------------------------------------ */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    INST("fmi2SetRealInputDerivatives", S_ANY);
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    logf_(inst, fmi2Error, "logStatusError",
          "fmi2SetRealInputDerivatives is not supported (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    INST("fmi2GetRealOutputDerivatives", S_ANY);
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    logf_(inst, fmi2Error, "logStatusError",
          "fmi2GetRealOutputDerivatives is not supported (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    ModelStatus status;
    INST("fmi2DoStep", S_STEP_COMPLETE);
    if (!is_cs(inst, "fmi2DoStep")) return fmi2Error;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!(communicationStepSize > 0.0)) {
        logf_(inst, fmi2Error, "logStatusError", "fmi2DoStep: communicationStepSize %g <= 0",
              communicationStepSize);
        return fmi2Error;
    }
    if (fabs(currentCommunicationPoint - inst->e.s.ctx.time) >
        engine_time_tolerance(currentCommunicationPoint)) {
        logf_(inst, fmi2Error, "logStatusError",
              "fmi2DoStep: currentCommunicationPoint %.17g is not the FMU's time %.17g",
              currentCommunicationPoint, inst->e.s.ctx.time);
        return fmi2Error;
    }
    if (inst->e.s.terminated) {
        inst->e.s.mode = S_STEP_FAILED;
        inst->e.s.last_step_status = fmi2Discard;
        logf_(inst, fmi2Warning, "logStatusWarning",
              "fmi2DoStep: the model has requested to terminate the simulation at t = %.17g",
              inst->e.s.ctx.time);
        return fmi2Discard;
    }
    status = engine_do_step(&inst->e, currentCommunicationPoint, communicationStepSize);
    inst->e.s.last_step_status = (int)status;
    if (status >= MODEL_ERROR) return result(inst, status);
    if (inst->e.s.terminated) {
        inst->e.s.mode = S_STEP_FAILED;
        inst->e.s.last_step_status = fmi2Discard;
        logf_(inst, fmi2OK, "logEvents", "the model requested termination at t = %.17g",
              inst->e.s.ctx.time);
        return fmi2Discard;
    }
    return (fmi2Status)status;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    INST("fmi2CancelStep", S_ANY);
    logf_(inst, fmi2Error, "logStatusError",
          "fmi2CancelStep: fmi2DoStep never returns fmi2Pending here");
    return fmi2Error;
}

#define CS_STATUS (S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED | S_ERROR)

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    INST("fmi2GetStatus", CS_STATUS);
    if (!is_cs(inst, "fmi2GetStatus")) return fmi2Error;
    if (s == fmi2DoStepStatus) {
        *value = (fmi2Status)inst->e.s.last_step_status;
        return fmi2OK;
    }
    logf_(inst, fmi2Error, "logStatusError", "fmi2GetStatus: status kind %d not available", (int)s);
    return fmi2Error;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    INST("fmi2GetRealStatus", CS_STATUS);
    if (!is_cs(inst, "fmi2GetRealStatus")) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = inst->e.s.last_successful_time;
        return fmi2OK;
    }
    logf_(inst, fmi2Error, "logStatusError", "fmi2GetRealStatus: status kind %d not available",
          (int)s);
    return fmi2Error;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    INST("fmi2GetIntegerStatus", CS_STATUS);
    (void)value;
    logf_(inst, fmi2Error, "logStatusError", "fmi2GetIntegerStatus: status kind %d not available",
          (int)s);
    return fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    INST("fmi2GetBooleanStatus", CS_STATUS);
    if (!is_cs(inst, "fmi2GetBooleanStatus")) return fmi2Error;
    if (s == fmi2Terminated) {
        *value = inst->e.s.terminated ? fmi2True : fmi2False;
        return fmi2OK;
    }
    logf_(inst, fmi2Error, "logStatusError", "fmi2GetBooleanStatus: status kind %d not available",
          (int)s);
    return fmi2Error;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    INST("fmi2GetStringStatus", CS_STATUS);
    if (s == fmi2PendingStatus) {
        *value = "";
        logf_(inst, fmi2Discard, "logStatusWarning", "fmi2GetStringStatus: no step is pending");
        return fmi2Discard;
    }
    logf_(inst, fmi2Error, "logStatusError", "fmi2GetStringStatus: status kind %d not available",
          (int)s);
    return fmi2Error;
}
