/* The FMI 2.0 co-simulation interface of an exported co-simulation (container.h): each
 * function checks its arguments and the state, then calls the shared part (container.c).
 * The host's callbacks are copied at fmi2Instantiate; messages go to its logger. */
#include <stdlib.h>
#include <string.h>

#include "fmi2/fmi2.h"
#include "master/container.h"

typedef struct {
    fmi2CallbackFunctions functions;
} host_callbacks;

static void outer_log(void *env, const char *instance, int status, const char *category,
                      const char *message)
{
    const host_callbacks *h = env;
    if (h != NULL && h->functions.logger != NULL) {
        h->functions.logger(h->functions.componentEnvironment, instance, (fmi2Status)status,
                            category, message);
    }
}

static int hexval(char c)
{
    if (c >= '0' && c <= '9') {
        return c - '0';
    }
    if (c >= 'a' && c <= 'f') {
        return c - 'a' + 10;
    }
    if (c >= 'A' && c <= 'F') {
        return c - 'A' + 10;
    }
    return -1;
}

/* the path of a file URI (file:///p, file://localhost/p, file:/p), percent-decoded; a plain
 * path is taken as it is */
static char *uri_path(const char *uri)
{
    const char *p = uri;
    char *out;
    size_t n = 0;
    if (strncmp(p, "file://localhost/", 17) == 0) {
        p += 16;
    } else if (strncmp(p, "file:///", 8) == 0) {
        p += 7;
    } else if (strncmp(p, "file:/", 6) == 0) {
        p += 5;
    }
    out = malloc(strlen(p) + 1);
    if (out == NULL) {
        return NULL;
    }
    for (; *p != '\0'; p++) {
        if (p[0] == '%' && hexval(p[1]) >= 0 && hexval(p[2]) >= 0) {
            out[n++] = (char)(hexval(p[1]) * 16 + hexval(p[2]));
            p += 2;
        } else {
            out[n++] = *p;
        }
    }
    out[n] = '\0';
    return out;
}

typedef struct {
    cc_container *cc;
    host_callbacks *host;
} instance;

#define CC(c) (((instance *)(c))->cc)
/* a call's status, the container's state following it (cc_status) */
#define RET(c, expr) return (fmi2Status)cc_status(CC(c), (expr))
/* fmi2Get*Status: stepComplete and terminated (FMI 2.0 section 4.2.4) */
#define STATUS_STATES ((1u << CC_STEPPING) | (1u << CC_TERMINATED))
#define NEED(c)                                                                               \
    do {                                                                                      \
        if ((c) == NULL) {                                                                    \
            return fmi2Error;                                                                 \
        }                                                                                     \
    } while (0)

const char *fmi2GetTypesPlatform(void) { return "default"; }

const char *fmi2GetVersion(void) { return "2.0"; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)nCategories;
    (void)categories;
    NEED(c);
    if (!cc_allowed(CC(c), "fmi2SetDebugLogging", ~(1u << CC_FATAL))) {
        return fmi2Error;
    }
    CC(c)->logging = loggingOn != fmi2False;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    instance *inst;
    host_callbacks *host;
    char *resources;
    (void)visible;
    if (functions == NULL || instanceName == NULL || instanceName[0] == '\0') {
        return NULL;
    }
    host = malloc(sizeof *host);
    if (host == NULL) {
        return NULL;
    }
    memcpy(host, functions, sizeof *functions);
    if (fmuType != fmi2CoSimulation) {
        outer_log(host, instanceName, fmi2Error, "logStatusError",
                  "fmuType: this FMU has only the co-simulation interface (fmi2CoSimulation)");
        free(host);
        return NULL;
    }
    if (fmuResourceLocation == NULL || (resources = uri_path(fmuResourceLocation)) == NULL) {
        outer_log(host, instanceName, fmi2Error, "logStatusError",
                  "fmuResourceLocation is missing: the container reads its children there");
        free(host);
        return NULL;
    }
    inst = calloc(1, sizeof *inst);
    if (inst == NULL) {
        free(resources);
        free(host);
        return NULL;
    }
    inst->host = host;
    inst->cc = cc_new(instanceName, fmuGUID, resources, outer_log, host, loggingOn != fmi2False,
                      1);
    free(resources);
    if (inst->cc == NULL) {
        free(host);
        free(inst);
        return NULL;
    }
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    instance *inst = c;
    if (inst == NULL) {
        return;
    }
    cc_free(inst->cc);
    free(inst->host);
    free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined;
    (void)tolerance;
    NEED(c);
    if (stopTimeDefined && !(stopTime > startTime)) {
        cc_log(CC(c), 3, NULL, "stopTime %.17g s must be after startTime %.17g s", stopTime,
               startTime);
        RET(c, 3);
    }
    RET(c, cc_setup(CC(c), startTime, stopTimeDefined != fmi2False, stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    NEED(c);
    RET(c, cc_enter_init(CC(c)));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    NEED(c);
    RET(c, cc_exit_init(CC(c)));
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    NEED(c);
    RET(c, cc_terminate(CC(c)));
}

fmi2Status fmi2Reset(fmi2Component c)
{
    NEED(c);
    RET(c, cc_reset(CC(c)));
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    NEED(c);
    RET(c, cc_get(CC(c), "fmi2GetReal", CC_REAL, vr, nvr, value, NULL, NULL));
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    NEED(c);
    RET(c, cc_get(CC(c), "fmi2GetInteger", CC_INTEGER, vr, nvr, NULL, value, NULL));
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    NEED(c);
    RET(c, cc_get(CC(c), "fmi2GetBoolean", CC_BOOLEAN, vr, nvr, NULL, value, NULL));
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    NEED(c);
    RET(c, cc_get(CC(c), "fmi2GetString", CC_STRING, vr, nvr, NULL, NULL, value));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    NEED(c);
    RET(c, cc_set(CC(c), "fmi2SetReal", CC_REAL, vr, nvr, value, NULL, NULL));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    NEED(c);
    RET(c, cc_set(CC(c), "fmi2SetInteger", CC_INTEGER, vr, nvr, NULL, value, NULL));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    NEED(c);
    RET(c, cc_set(CC(c), "fmi2SetBoolean", CC_BOOLEAN, vr, nvr, NULL, value, NULL));
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    NEED(c);
    RET(c, cc_set(CC(c), "fmi2SetString", CC_STRING, vr, nvr, NULL, NULL, value));
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    NEED(c);
    RET(c, cc_get_state(CC(c), state));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    NEED(c);
    RET(c, cc_set_state(CC(c), state));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    NEED(c);
    RET(c, cc_free_state(CC(c), state));
}

static fmi2Status unsupported(fmi2Component c, const char *call)
{
    NEED(c);
    cc_log(CC(c), 3, NULL, "%s is not supported by this FMU (its capability flags say so)",
           call);
    RET(c, 3);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    (void)state;
    (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state,
                                 fmi2Byte serializedState[], size_t size)
{
    (void)state;
    (void)serializedState;
    (void)size;
    return unsupported(c, "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *state)
{
    (void)serializedState;
    (void)size;
    (void)state;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c,
                                        const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    NEED(c);
    if (!cc_allowed(CC(c), "fmi2SetRealInputDerivatives",
                    (1u << CC_INSTANTIATED) | (1u << CC_INITIALIZATION) | (1u << CC_STEPPING))) {
        RET(c, 3);
    }
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    NEED(c);
    RET(c, cc_do_step(CC(c), currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return unsupported(c, "fmi2CancelStep (doStep is synchronous)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    NEED(c);
    if (!cc_allowed(CC(c), "fmi2GetStatus", STATUS_STATES)) {
        RET(c, 3);
    }
    if (s == fmi2DoStepStatus && value != NULL) {
        *value = fmi2OK; /* doStep is synchronous: never pending */
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetStatus of this kind");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    NEED(c);
    if (!cc_allowed(CC(c), "fmi2GetRealStatus", STATUS_STATES)) {
        RET(c, 3);
    }
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = CC(c)->last_time;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetRealStatus of this kind");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    NEED(c);
    if (!cc_allowed(CC(c), "fmi2GetBooleanStatus", STATUS_STATES)) {
        RET(c, 3);
    }
    if (s == fmi2Terminated && value != NULL) {
        *value = CC(c)->terminated ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetBooleanStatus of this kind");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
