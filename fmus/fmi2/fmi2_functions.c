/* The FMI 2.0 layer shared by every FMU of this project: co-simulation, and model exchange for
 * the models with model-exchange hooks (cosim_fmu_me, cosim_fmu.h).
 *
 * One instance = the model struct of cosim_fmu_this_model() (cosim_fmu.h) plus the state of
 * the FMI state machine (FMI 2.0, section 4.2.4 for co-simulation, 3.2.3 for model
 * exchange). Every function first checks that it is
 * allowed in the instance's state and otherwise logs why and returns fmi2Error; every
 * fmi2Error puts the instance in the error state, from which fmi2Reset, fmi2SetFMUstate and
 * fmi2FreeInstance lead out (the get functions still answer, for diagnosis).
 *
 *   instantiated --SetupExperiment, set parameters/inputs--> EnterInitializationMode
 *   initializationMode --ExitInitializationMode: model init, parameters validated-->
 *   stepComplete --DoStep: the model's own step--> stepComplete --Terminate--> terminated
 *
 * Model exchange (fmi2Instantiate with fmi2ModelExchange, for a model with cosim_fmu_me):
 *
 *   initializationMode --ExitInitializationMode: model init, the event hook (the initial
 *   discrete states)--> eventMode --NewDiscreteStates (the event hook), EnterContinuousTimeMode
 *   --> continuousTimeMode --SetTime, SetContinuousStates, GetDerivatives, GetEventIndicators,
 *   CompletedIntegratorStep; EnterEventMode--> eventMode ... --Terminate--> terminated
 *
 * The derivatives are the model's own right-hand side (the one its step integrates), the
 * outputs are recomputed by its outputs hook when read after the time, the states or an input
 * changed. der(x_i) and the event indicators are readable by value reference after the
 * table's rows (cosim_fmu.h).
 *
 * Values are read and written by value reference = row of the model's variable table, at
 * the row's byte offset in the model struct, with the type the row gives (Real, Integer,
 * Boolean, String; a CHOICE row is an FMI String naming one of its choices). Parameters are
 * fixed: settable before fmi2ExitInitializationMode only; inputs at any time before
 * fmi2Terminate (finite values only); outputs and constants never. The parameters are
 * validated by the model's init at fmi2ExitInitializationMode, whose one-line message is
 * logged (category logStatusError) when it refuses them. A stopTime given to
 * fmi2SetupExperiment is kept (until fmi2Reset): a step ending after it is an error (FMI 2.0,
 * 2.1.6), with the slack of time_slack() for the rounding of k steps of h.
 *
 * Memory comes only from the host's allocateMemory/freeMemory callbacks: the instance, the
 * copies of strings, FMU states and whatever a model's init asks for through cosim_fmu_env.
 * A list of live instances (under a lock) makes a second fmi2FreeInstance of the same
 * pointer harmless. FMU states belong to their instance (a list in it): another instance
 * refuses them, and fmi2FreeInstance frees those the host did not. fmi2GetFMUstate and
 * fmi2SetFMUstate copy first and commit after, so running out of memory leaves the instance
 * and the state as they were (fmi2Error). A model whose cosim_fmu_model.no_fmu_state says why
 * has no FMU states (canGetAndSetFMUstate="false"). Every status other than fmi2OK reaches the
 * logger (logStatusWarning, logStatusDiscard, logStatusError); logEvents (the state changes)
 * only with logging on.
 */
#define _POSIX_C_SOURCE 200809L

#include "cosim_fmu.h"
#include "fmi2.h"
#include "fmi2_me.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#if defined(_WIN32)
#include <windows.h>
static SRWLOCK live_lock = SRWLOCK_INIT;
#define LIVE_LOCK() AcquireSRWLockExclusive(&live_lock)
#define LIVE_UNLOCK() ReleaseSRWLockExclusive(&live_lock)
#else
#include <pthread.h>
static pthread_mutex_t live_lock = PTHREAD_MUTEX_INITIALIZER;
#define LIVE_LOCK() pthread_mutex_lock(&live_lock)
#define LIVE_UNLOCK() pthread_mutex_unlock(&live_lock)
#endif

/* ------------------------------------------------------------------ instance */

enum {
    S_INSTANTIATED = 1 << 0,
    S_INIT = 1 << 1,
    S_STEP_COMPLETE = 1 << 2, /* co-simulation */
    S_STEP_FAILED = 1 << 3,   /* co-simulation */
    S_EVENT = 1 << 4,         /* model exchange */
    S_CONT = 1 << 5,          /* model exchange */
    S_TERMINATED = 1 << 6,
    S_ERROR = 1 << 7,
    S_FATAL = 1 << 8
};
#define S_ANY (S_INSTANTIATED | S_INIT | S_STEP_COMPLETE | S_STEP_FAILED | S_EVENT | S_CONT | \
               S_TERMINATED | S_ERROR)
#define S_GET (S_INIT | S_STEP_COMPLETE | S_STEP_FAILED | S_EVENT | S_CONT | S_TERMINATED | \
               S_ERROR)
#define S_SET (S_INSTANTIATED | S_INIT | S_STEP_COMPLETE | S_EVENT | S_CONT)
#define S_RUN (S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED)
/* where the model-exchange values (states, derivatives, indicators) can be read */
#define S_ME_GET (S_INIT | S_EVENT | S_CONT | S_TERMINATED | S_ERROR)

enum { LOG_EVENTS = 1, LOG_WARNING = 2, LOG_DISCARD = 4, LOG_ERROR = 8, LOG_ALL = 15 };
enum { N_CATEGORIES = 4 };
static const char *const CATEGORIES[N_CATEGORIES] = {"logEvents", "logStatusWarning",
                                                     "logStatusDiscard", "logStatusError"};

enum { MAGIC = 0x464d5532u, STATE_MAGIC = 0x53544154u, CHOICE_LEN = 64, MSG_LEN = 1024 };

struct snapshot;

typedef struct instance {
    cosim_live_node node;  /* first: the live list */
    unsigned magic;
    const cosim_fmu_model *model;
    const cosim_variable *vars;
    size_t n_vars;
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocate;
    fmi2CallbackFreeMemory deallocate;
    fmi2ComponentEnvironment environment;
    cosim_fmu_env env;
    char *name;
    int logging;     /* LOG_* categories delivered */
    int state;       /* S_* */
    int owns;        /* the model's init allocated (release before init/reset/free) */
    int me;          /* 1: a model-exchange instance (fmi2ModelExchange), 0: co-simulation */
    int dirty;       /* model exchange: the outputs are stale (time, states or inputs set) */
    double start_time, time;
    double stop_time; /* of fmi2SetupExperiment; INFINITY when not defined */
    struct snapshot *states; /* the FMU states of this instance not freed yet */
    char *m;         /* the model struct */
    char *scratch;   /* a second one: saved values around init, initialization-mode outputs */
    char *choices;   /* CHOICE_LEN bytes per row: the names fmi2GetString returns */
    double *dx, *z;  /* model exchange: der(x) and the indicators read by value reference */
} instance;

static cosim_live_node *live = NULL;

void cosim_live_add(cosim_live_node *node)
{
    LIVE_LOCK();
    node->next = live;
    live = node;
    LIVE_UNLOCK();
}

int cosim_live_take(cosim_live_node *node)
{
    cosim_live_node **p;
    int found = 0;
    LIVE_LOCK();
    for (p = &live; *p != NULL; p = &(*p)->next) {
        if (*p == node) {
            *p = node->next;
            found = 1;
            break;
        }
    }
    LIVE_UNLOCK();
    return found;
}

static const char *state_name(int state)
{
    switch (state) {
    case S_INSTANTIATED: return "instantiated";
    case S_INIT: return "initializationMode";
    case S_STEP_COMPLETE: return "stepComplete";
    case S_STEP_FAILED: return "stepFailed";
    case S_EVENT: return "eventMode";
    case S_CONT: return "continuousTimeMode";
    case S_TERMINATED: return "terminated";
    case S_ERROR: return "error";
    default: return "fatal";
    }
}

static void log_message(instance *s, fmi2Status status, int category, const char *fmt, ...)
{
    char text[MSG_LEN], escaped[2 * MSG_LEN];
    const char *cat = CATEGORIES[category == LOG_ERROR     ? 3
                                 : category == LOG_DISCARD ? 2
                                 : category == LOG_WARNING ? 1
                                                           : 0];
    size_t i, j = 0;
    va_list ap;
    if (s == NULL || s->logger == NULL) {
        return;
    }
    if (category == LOG_EVENTS && !(s->logging & LOG_EVENTS)) {
        return;
    }
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    for (i = 0; text[i] != '\0' && j + 2 < sizeof escaped; i++) { /* the logger's message is a
                                                                     printf format */
        if (text[i] == '%') {
            escaped[j++] = '%';
        }
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    s->logger(s->environment, s->name, status, cat, escaped);
}

/* fmi2Error, with the message, and the instance in the error state */
static fmi2Status fail(instance *s, const char *fn, const char *fmt, ...)
{
    char text[MSG_LEN];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    log_message(s, fmi2Error, LOG_ERROR, "%s: %s", fn, text);
    if (s->state != S_FATAL) {
        s->state = S_ERROR;
    }
    return fmi2Error;
}

/* fmi2Discard, with the message (the instance stays in its state) */
static fmi2Status discard(instance *s, const char *fn, const char *why)
{
    log_message(s, fmi2Discard, LOG_DISCARD, "%s: %s", fn, why);
    return fmi2Discard;
}

/* how far two times may differ by rounding: that of k steps of h summing to t */
static double time_slack(double t)
{
    return 1e-9 * (1.0 + fabs(t));
}

/* the instance of c when the call is allowed in its state, else NULL (logged) */
static instance *begin(fmi2Component c, const char *fn, int allowed)
{
    instance *s = (instance *)c;
    if (s == NULL || s->magic != MAGIC) {
        return NULL;
    }
    if (!(s->state & allowed)) {
        int was = s->state, bit;
        char list[160] = "";
        for (bit = S_INSTANTIATED; bit <= S_ERROR; bit <<= 1) {
            if (allowed & bit) {
                if (list[0] != '\0') {
                    strncat(list, ", ", sizeof list - strlen(list) - 1);
                }
                strncat(list, state_name(bit), sizeof list - strlen(list) - 1);
            }
        }
        fail(s, fn, "not allowed in state %s (only in: %s)", state_name(was), list);
        return NULL;
    }
    return s;
}

static void *env_alloc(void *ctx, size_t size)
{
    instance *s = (instance *)ctx;
    return size == 0 ? NULL : s->allocate(1, size);
}

static void env_release(void *ctx, void *p)
{
    instance *s = (instance *)ctx;
    if (p != NULL) {
        s->deallocate(p);
    }
}

static char *copy_text(instance *s, const char *text)
{
    size_t n = strlen(text) + 1;
    char *p = (char *)s->allocate(n, 1);
    if (p != NULL) {
        memcpy(p, text, n);
    }
    return p;
}

#define AT(base, v, T) ((T *)(void *)((base) + (v)->offset))

static void free_strings(instance *s, char *base)
{
    size_t i;
    for (i = 0; i < s->n_vars; i++) {
        if (s->vars[i].type == COSIM_STRING) {
            char **p = AT(base, &s->vars[i], char *);
            if (*p != NULL) {
                s->deallocate(*p);
                *p = NULL;
            }
        }
    }
}

static void release_model(instance *s)
{
    if (s->owns && s->model->release != NULL) {
        s->model->release(s->m, &s->env);
    }
    s->owns = 0;
}

/* every variable at its start value (parameters, inputs, constants, strings); 0 or -1 */
static int set_defaults(instance *s)
{
    size_t i;
    release_model(s);
    free_strings(s, s->m);
    memset(s->m, 0, s->model->size);
    cosim_apply_defaults(s->m, s->vars, s->n_vars, 1);
    for (i = 0; i < s->n_vars; i++) {
        const cosim_variable *v = &s->vars[i];
        if (v->variability == COSIM_CONSTANT) {
            if (v->type == COSIM_REAL) {
                *AT(s->m, v, double) = v->start;
            } else if (v->type != COSIM_STRING) {
                *AT(s->m, v, int) = (int)v->start;
            }
        }
        if (v->type == COSIM_STRING) {
            char *p = copy_text(s, v->text != NULL ? v->text : "");
            if (p == NULL) {
                return -1;
            }
            *AT(s->m, v, char *) = p;
        }
    }
    s->time = s->start_time = 0.0;
    s->stop_time = INFINITY;
    return 0;
}

/* the values the model's init does not own: inputs, strings (pointers) and constants */
static void restore_held(instance *s, char *target, const char *saved)
{
    size_t i, w;
    for (i = 0; i < s->n_vars; i++) {
        const cosim_variable *v = &s->vars[i];
        if (v->causality == COSIM_INPUT || v->type == COSIM_STRING ||
            v->variability == COSIM_CONSTANT) {
            w = v->type == COSIM_REAL     ? sizeof(double)
                : v->type == COSIM_STRING ? sizeof(char *)
                                          : sizeof(int);
            memcpy(target + v->offset, saved + v->offset, w);
        }
    }
}

/* run the model's init on target (saved: the values set by the host, target's copy); on
 * failure target gets back the saved values and the model's message; 0 or -1 */
static int initialize(instance *s, char *target, const char *saved)
{
    const cosim_fmu_model *md = s->model;
    char msg[COSIM_MSG_LEN];
    if (md->init(target, s->start_time, &s->env) != 0) {
        memcpy(msg, target + md->error_offset, sizeof msg);
        msg[sizeof msg - 1] = '\0';
        memcpy(target, saved, md->size);
        memcpy(target + md->error_offset, msg, sizeof msg);
        return -1;
    }
    restore_held(s, target, saved);
    if (md->initialized != NULL) {
        md->initialized(target);
    }
    return 0;
}

static const char *model_error(instance *s, const char *base)
{
    return base + s->model->error_offset;
}

double cosim_fmu_time(void *c)
{
    const instance *s = (const instance *)c;
    return s != NULL && s->magic == MAGIC ? s->time : 0.0;
}

/* ------------------------------------------------------------------ common functions */

const char *fmi2GetTypesPlatform(void)
{
    return "default";
}

const char *fmi2GetVersion(void)
{
    return "2.0";
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    instance *s = begin(c, "fmi2SetDebugLogging", S_ANY);
    size_t i;
    int mask = 0, k;
    if (s == NULL) {
        return fmi2Error;
    }
    if (!loggingOn) {
        s->logging = 0;
        return fmi2OK;
    }
    if (nCategories == 0) {
        s->logging = LOG_ALL;
        return fmi2OK;
    }
    if (categories == NULL) {
        return fail(s, "fmi2SetDebugLogging", "categories is NULL with nCategories = %lu",
                    (unsigned long)nCategories);
    }
    for (i = 0; i < nCategories; i++) {
        for (k = 0; k < N_CATEGORIES; k++) {
            if (categories[i] != NULL && strcmp(categories[i], CATEGORIES[k]) == 0) {
                break;
            }
        }
        if (k == N_CATEGORIES) {
            return fail(s, "fmi2SetDebugLogging",
                        "unknown log category '%s' (known: logEvents, logStatusWarning, "
                        "logStatusDiscard, logStatusError)",
                        categories[i] != NULL ? categories[i] : "(null)");
        }
        mask |= 1 << k;
    }
    s->logging = mask;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    const cosim_fmu_model *md = cosim_fmu_this_model();
    instance probe, *s;
    char guid[48];
    size_t size, head = (sizeof(instance) + 15) / 16 * 16, body = (md->size + 15) / 16 * 16;
    size_t n_me = md->me != NULL ? md->me->n_states + md->me->n_indicators : 0;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->logger == NULL) {
        return NULL; /* no way to say why */
    }
    memset(&probe, 0, sizeof probe); /* for messages before the instance exists */
    probe.magic = MAGIC;
    probe.logger = functions->logger;
    probe.environment = functions->componentEnvironment;
    probe.name = (char *)(instanceName != NULL ? instanceName : md->identifier);
    probe.logging = LOG_ALL;
    if (functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        fail(&probe, "fmi2Instantiate", "allocateMemory and freeMemory callbacks are required");
        return NULL;
    }
    if (instanceName == NULL || instanceName[0] == '\0') {
        fail(&probe, "fmi2Instantiate", "instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && !(fmuType == fmi2ModelExchange && md->me != NULL)) {
        if (md->me != NULL) {
            fail(&probe, "fmi2Instantiate", "fmuType must be fmi2ModelExchange (0) or "
                 "fmi2CoSimulation (1), got %d", (int)fmuType);
        } else {
            fail(&probe, "fmi2Instantiate",
                 "%s is a co-simulation FMU: fmuType must be fmi2CoSimulation (1), got %d",
                 md->identifier, (int)fmuType);
        }
        return NULL;
    }
    cosim_fmu_guid(md, guid, sizeof guid);
    if (fmuGUID == NULL || strcmp(fmuGUID, guid) != 0) {
        fail(&probe, "fmi2Instantiate",
             "fmuGUID %s does not match this binary's %s (modelDescription.xml and binary come "
             "from different builds)",
             fmuGUID != NULL ? fmuGUID : "(null)", guid);
        return NULL;
    }
    md->variables(&size); /* the number of rows: CHOICE_LEN bytes each for choice names */
    size = head + 2 * body + size * CHOICE_LEN + n_me * sizeof(double);
    s = (instance *)functions->allocateMemory(1, size);
    if (s == NULL) {
        fail(&probe, "fmi2Instantiate", "out of memory (%lu bytes)", (unsigned long)size);
        return NULL;
    }
    memset(s, 0, size);
    s->magic = MAGIC;
    s->model = md;
    s->vars = md->variables(&s->n_vars);
    s->logger = functions->logger;
    s->allocate = functions->allocateMemory;
    s->deallocate = functions->freeMemory;
    s->environment = functions->componentEnvironment;
    s->env.alloc = env_alloc;
    s->env.release = env_release;
    s->env.ctx = s;
    s->logging = loggingOn ? LOG_ALL : 0;
    s->m = (char *)s + head;
    s->scratch = s->m + body;
    s->choices = s->scratch + body;
    s->dx = (double *)(void *)(s->choices + s->n_vars * CHOICE_LEN); /* 16-byte aligned */
    s->z = s->dx + (md->me != NULL ? md->me->n_states : 0);
    s->me = fmuType == fmi2ModelExchange;
    s->dirty = 1;
    s->name = copy_text(s, instanceName);
    if (s->name == NULL || set_defaults(s) != 0) {
        fail(&probe, "fmi2Instantiate", "out of memory");
        free_strings(s, s->m);
        if (s->name != NULL) {
            s->deallocate(s->name);
        }
        s->magic = 0;
        s->deallocate(s);
        return NULL;
    }
    s->state = S_INSTANTIATED;
    cosim_live_add(&s->node);
    log_message(s, fmi2OK, LOG_EVENTS, "fmi2Instantiate: %s (GUID %s, %s)", md->identifier, guid,
                s->me ? "model exchange" : "co-simulation");
    return s;
}

static void free_states(instance *s);

void fmi2FreeInstance(fmi2Component c)
{
    instance *s = (instance *)c;
    if (s == NULL || !cosim_live_take(&s->node)) {
        return; /* freed before, or never an instance of this FMU */
    }
    log_message(s, fmi2OK, LOG_EVENTS, "fmi2FreeInstance");
    free_states(s);
    release_model(s);
    free_strings(s, s->m);
    s->deallocate(s->name);
    s->magic = 0;
    s->deallocate(s);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    instance *s = begin(c, "fmi2SetupExperiment", S_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;
    if (s == NULL) {
        return fmi2Error;
    }
    if (!isfinite(startTime)) {
        return fail(s, "fmi2SetupExperiment", "startTime must be a finite number, got %g",
                    startTime);
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        return fail(s, "fmi2SetupExperiment", "stopTime must be >= startTime %g, got %g",
                    startTime, stopTime);
    }
    s->start_time = s->time = startTime;
    s->stop_time = stopTimeDefined ? stopTime : INFINITY;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    instance *s = begin(c, "fmi2EnterInitializationMode", S_INSTANTIATED);
    if (s == NULL) {
        return fmi2Error;
    }
    s->state = S_INIT;
    log_message(s, fmi2OK, LOG_EVENTS, "fmi2EnterInitializationMode");
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    instance *s = begin(c, "fmi2ExitInitializationMode", S_INIT);
    if (s == NULL) {
        return fmi2Error;
    }
    memcpy(s->scratch, s->m, s->model->size);
    if (initialize(s, s->m, s->scratch) != 0) {
        return fail(s, "fmi2ExitInitializationMode", "%s", model_error(s, s->m));
    }
    s->owns = 1;
    s->time = s->start_time;
    s->dirty = 1;
    if (s->me) { /* the initial discrete states (e.g. which feet touch the ground) */
        int changed = 0, terminate = 0;
        double next = INFINITY;
        if (s->model->me->event != NULL &&
            s->model->me->event(s->m, s->time, &changed, &terminate, &next) != 0) {
            return fail(s, "fmi2ExitInitializationMode", "%s", model_error(s, s->m));
        }
        s->state = S_EVENT;
    } else {
        s->state = S_STEP_COMPLETE;
    }
    log_message(s, fmi2OK, LOG_EVENTS, "fmi2ExitInitializationMode: initialized at t = %.9g s",
                s->start_time);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    instance *s = begin(c, "fmi2Terminate", S_STEP_COMPLETE | S_STEP_FAILED | S_EVENT | S_CONT);
    if (s == NULL) {
        return fmi2Error;
    }
    s->state = S_TERMINATED;
    log_message(s, fmi2OK, LOG_EVENTS, "fmi2Terminate at t = %.9g s", s->time);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    instance *s = begin(c, "fmi2Reset", S_ANY);
    if (s == NULL) {
        return fmi2Error;
    }
    if (set_defaults(s) != 0) {
        s->state = S_FATAL;
        log_message(s, fmi2Fatal, LOG_ERROR, "fmi2Reset: out of memory");
        return fmi2Fatal;
    }
    s->state = S_INSTANTIATED;
    s->dirty = 1;
    log_message(s, fmi2OK, LOG_EVENTS, "fmi2Reset");
    return fmi2OK;
}

/* ------------------------------------------------------------------ get and set */

static const char *type_name(int type)
{
    switch (type) {
    case COSIM_REAL: return "Real";
    case COSIM_INTEGER: return "Integer";
    case COSIM_BOOLEAN: return "Boolean";
    default: return "String";
    }
}

/* the model-exchange variables after the table's rows: der(x_i) at n + 1 + i, the event
 * indicator z_j at n + 1 + n_states + j (cosim_fmu.h); their count */
static size_t n_me_vars(const instance *s)
{
    const cosim_fmu_me *me = s->model->me;
    return me != NULL ? me->n_states + me->n_indicators : 0;
}

/* 1 + the index into (der(x), z) of a model-exchange variable's vr, else 0 */
static size_t me_var(const instance *s, fmi2ValueReference vr)
{
    size_t k = (size_t)vr;
    return k > s->n_vars && k <= s->n_vars + n_me_vars(s) ? k - s->n_vars : 0;
}

/* the row of vr with FMI type `type` (CHOICE rows are Strings), or NULL (logged) */
static const cosim_variable *row(instance *s, const char *fn, fmi2ValueReference vr, int type)
{
    const cosim_variable *v;
    int fmi_type;
    if (vr >= s->n_vars) {
        if (me_var(s, vr) != 0) { /* fmi2GetReal reads them before it asks for a row */
            const char *what = me_var(s, vr) <= s->model->me->n_states ? "a state derivative"
                                                                        : "an event indicator";
            if (type == COSIM_REAL) {
                fail(s, fn, "value reference %u (%s) is calculated by the FMU: it cannot be "
                     "set", vr, what);
            } else {
                fail(s, fn, "value reference %u (%s) is a Real variable, not a %s", vr, what,
                     type_name(type));
            }
        } else if (n_me_vars(s) > 0) {
            fail(s, fn, "unknown value reference %u (%s has 0..%lu, and %lu..%lu for the state "
                 "derivatives and event indicators)", vr, s->model->identifier,
                 (unsigned long)s->n_vars - 1, (unsigned long)s->n_vars + 1,
                 (unsigned long)(s->n_vars + n_me_vars(s)));
        } else {
            fail(s, fn, "unknown value reference %u (%s has 0..%lu)", vr, s->model->identifier,
                 (unsigned long)s->n_vars - 1);
        }
        return NULL;
    }
    v = &s->vars[vr];
    fmi_type = v->type == COSIM_CHOICE ? COSIM_STRING : v->type;
    if (fmi_type != type) {
        fail(s, fn, "value reference %u (%s) is a %s variable, not a %s", vr, v->name,
             type_name(fmi_type), type_name(type));
        return NULL;
    }
    return v;
}

/* the struct the values of vr come from: in initialization mode the outputs are those the
 * model's init gives for the values set so far (computed into scratch) */
static int needs_outputs(instance *s, const fmi2ValueReference vr[], size_t nvr)
{
    size_t i;
    if (s->state != S_INIT) {
        return 0;
    }
    for (i = 0; i < nvr; i++) {
        if ((vr[i] < s->n_vars && s->vars[vr[i]].causality == COSIM_OUTPUT &&
             s->vars[vr[i]].variability != COSIM_CONSTANT) ||
            me_var(s, vr[i]) != 0) {
            return 1;
        }
    }
    return 0;
}

/* model exchange: the outputs of base recomputed by the model's outputs hook; a notice it
 * leaves is logged once as a warning (logged: 0 for a scratch copy, whose notice is dropped) */
static void me_outputs(instance *s, char *base, int logged)
{
    char *note = base + s->model->error_offset;
    s->model->me->outputs(base, s->time);
    if (note[0] != '\0') {
        if (logged) {
            log_message(s, fmi2Warning, LOG_WARNING, "t = %.9g s: %s", s->time, note);
        }
        note[0] = '\0';
    }
}

/* model exchange: the outputs up to date with the time, states and inputs set */
static void refresh(instance *s)
{
    if (s->me && s->dirty && s->owns) {
        me_outputs(s, s->m, 1);
        s->dirty = 0;
    }
}

static char *values_for(instance *s, const char *fn, const fmi2ValueReference vr[], size_t nvr,
                        int *scratch_init)
{
    *scratch_init = 0;
    if (!needs_outputs(s, vr, nvr)) {
        refresh(s);
        return s->m;
    }
    memcpy(s->scratch, s->m, s->model->size);
    if (initialize(s, s->scratch, s->m) != 0) {
        fail(s, fn, "outputs in initialization mode: %s", model_error(s, s->scratch));
        return NULL;
    }
    if (s->me) { /* the outputs of the inputs set so far (direct feed-through) */
        me_outputs(s, s->scratch, 0);
    }
    *scratch_init = 1;
    return s->scratch;
}

static void done_values(instance *s, int scratch_init)
{
    if (scratch_init && s->model->release != NULL) {
        s->model->release(s->scratch, &s->env);
    }
}

#define GET_BEGIN(FN)                                                                        \
    instance *s = begin(c, FN, S_GET);                                                       \
    size_t i;                                                                                \
    int scratch_init;                                                                        \
    char *base;                                                                              \
    if (s == NULL) {                                                                         \
        return fmi2Error;                                                                    \
    }                                                                                        \
    if (nvr == 0) {                                                                          \
        return fmi2OK;                                                                       \
    }                                                                                        \
    if (vr == NULL || value == NULL) {                                                       \
        return fail(s, FN, "vr and value must not be NULL (nvr = %lu)", (unsigned long)nvr); \
    }                                                                                        \
    base = values_for(s, FN, vr, nvr, &scratch_init);                                        \
    if (base == NULL) {                                                                      \
        return fmi2Error;                                                                    \
    }

/* the loop of fmi2GetReal/Integer/Boolean: value[i] = EXPR of the row v in base */
#define GET_VALUES(FN, TYPE, EXPR)                                                           \
    GET_BEGIN(FN)                                                                            \
    for (i = 0; i < nvr; i++) {                                                              \
        const cosim_variable *v = row(s, FN, vr[i], TYPE);                                   \
        if (v == NULL) {                                                                     \
            done_values(s, scratch_init);                                                    \
            return fmi2Error;                                                                \
        }                                                                                    \
        value[i] = EXPR;                                                                     \
    }                                                                                        \
    done_values(s, scratch_init);                                                            \
    return fmi2OK;

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    int have_dx = 0, have_z = 0;
    GET_BEGIN("fmi2GetReal")
    for (i = 0; i < nvr; i++) {
        size_t k = me_var(s, vr[i]);
        const cosim_fmu_me *me = s->model->me;
        const cosim_variable *v;
        if (k != 0 && k <= me->n_states) { /* der(x_k) */
            if (!have_dx) {
                me->derivatives(base, s->time, s->dx);
                have_dx = 1;
            }
            value[i] = s->dx[k - 1];
            continue;
        }
        if (k != 0) { /* an event indicator */
            if (!have_z) {
                me->indicators(base, s->time, s->z);
                have_z = 1;
            }
            value[i] = s->z[k - 1 - me->n_states];
            continue;
        }
        v = row(s, "fmi2GetReal", vr[i], COSIM_REAL);
        if (v == NULL) {
            done_values(s, scratch_init);
            return fmi2Error;
        }
        value[i] = *AT(base, v, double);
    }
    done_values(s, scratch_init);
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    GET_VALUES("fmi2GetInteger", COSIM_INTEGER, *AT(base, v, int))
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    GET_VALUES("fmi2GetBoolean", COSIM_BOOLEAN, *AT(base, v, int) ? fmi2True : fmi2False)
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    GET_BEGIN("fmi2GetString")
    for (i = 0; i < nvr; i++) {
        const cosim_variable *v = row(s, "fmi2GetString", vr[i], COSIM_STRING);
        if (v == NULL) {
            done_values(s, scratch_init);
            return fmi2Error;
        }
        if (v->type == COSIM_CHOICE) {
            char *name = s->choices + (size_t)vr[i] * CHOICE_LEN;
            value[i] = cosim_choice_name(v->text, *AT(base, v, int), name, CHOICE_LEN);
        } else {
            value[i] = *AT(base, v, char *);
        }
    }
    done_values(s, scratch_init);
    return fmi2OK;
}

/* may the host write v now? NULL when yes, else the reason */
static const char *not_settable(instance *s, const cosim_variable *v)
{
    if (v->variability == COSIM_CONSTANT) {
        return "is a constant";
    }
    if (v->causality == COSIM_OUTPUT) {
        return "is an output, calculated by the FMU";
    }
    if (v->causality == COSIM_PARAMETER && v->variability == COSIM_FIXED &&
        !(s->state & (S_INSTANTIATED | S_INIT))) {
        return "is a fixed parameter: it can be set only before fmi2ExitInitializationMode";
    }
    return NULL;
}

#define SET_BEGIN(FN)                                                                        \
    instance *s = begin(c, FN, S_SET);                                                       \
    size_t i;                                                                                \
    if (s == NULL) {                                                                         \
        return fmi2Error;                                                                    \
    }                                                                                        \
    s->dirty = 1; /* model exchange: the outputs follow the inputs */                        \
    if (nvr == 0) {                                                                          \
        return fmi2OK;                                                                       \
    }                                                                                        \
    if (vr == NULL || value == NULL) {                                                       \
        return fail(s, FN, "vr and value must not be NULL (nvr = %lu)", (unsigned long)nvr); \
    }

#define SET_CHECK(FN, TYPE)                                                                  \
    for (i = 0; i < nvr; i++) { /* every value checked before any is written */             \
        const cosim_variable *v = row(s, FN, vr[i], TYPE);                                   \
        const char *why;                                                                     \
        if (v == NULL) {                                                                     \
            return fmi2Error;                                                                \
        }                                                                                    \
        why = not_settable(s, v);                                                            \
        if (why != NULL) {                                                                   \
            return fail(s, FN, "%s (value reference %u) %s", v->name, vr[i], why);           \
        }

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    char b[40];
    SET_BEGIN("fmi2SetReal")
    SET_CHECK("fmi2SetReal", COSIM_REAL)
        if (v->causality == COSIM_INPUT && !isfinite(value[i])) {
            return fail(s, "fmi2SetReal", "input %s must be a finite number, got %s", v->name,
                        cosim_repr(value[i], b, sizeof b));
        }
    }
    for (i = 0; i < nvr; i++) {
        *AT(s->m, &s->vars[vr[i]], double) = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    SET_BEGIN("fmi2SetInteger")
    SET_CHECK("fmi2SetInteger", COSIM_INTEGER)
    }
    for (i = 0; i < nvr; i++) {
        *AT(s->m, &s->vars[vr[i]], int) = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    SET_BEGIN("fmi2SetBoolean")
    SET_CHECK("fmi2SetBoolean", COSIM_BOOLEAN)
    }
    for (i = 0; i < nvr; i++) {
        *AT(s->m, &s->vars[vr[i]], int) = value[i] ? 1 : 0;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    SET_BEGIN("fmi2SetString")
    SET_CHECK("fmi2SetString", COSIM_STRING)
        if (value[i] == NULL) {
            return fail(s, "fmi2SetString", "%s: the value must not be NULL", v->name);
        }
        if (v->type == COSIM_CHOICE && cosim_choice_index(v->text, value[i]) < 0) {
            char names[256];
            size_t k, n = strlen(v->text);
            for (k = 0; k < n && k + 1 < sizeof names; k++) {
                names[k] = v->text[k] == '|' ? ',' : v->text[k];
            }
            names[k] = '\0';
            return fail(s, "fmi2SetString", "%s must be one of %s, got '%s'", v->name, names,
                        value[i]);
        }
    }
    for (i = 0; i < nvr; i++) {
        const cosim_variable *v = &s->vars[vr[i]];
        if (v->type == COSIM_CHOICE) {
            *AT(s->m, v, int) = cosim_choice_index(v->text, value[i]);
        } else {
            char **p = AT(s->m, v, char *), *copy = copy_text(s, value[i]);
            if (copy == NULL) {
                return fail(s, "fmi2SetString", "out of memory");
            }
            s->deallocate(*p);
            *p = copy;
        }
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMU state */

typedef struct snapshot {
    unsigned magic;
    struct snapshot *next; /* the instance's list */
    int state, owns;
    double start_time, time, stop_time;
    char **strings; /* one per row (NULL except STRING rows) */
    char *m;        /* the model struct */
} snapshot;

/* the FMU state p when it is one of this instance's (found in its list, so a pointer of
 * another instance or a freed one is never read), else NULL */
static snapshot *own_state(instance *s, const void *p)
{
    snapshot *st;
    for (st = s->states; st != NULL; st = st->next) {
        if ((const void *)st == p) {
            return st;
        }
    }
    return NULL;
}

static void free_contents(instance *s, char **strings, char *m)
{
    size_t i;
    if (strings != NULL) {
        for (i = 0; i < s->n_vars; i++) {
            if (strings[i] != NULL) {
                s->deallocate(strings[i]);
            }
        }
        s->deallocate(strings);
    }
    if (m != NULL) {
        s->deallocate(m);
    }
}

static void free_states(instance *s)
{
    while (s->states != NULL) {
        snapshot *st = s->states;
        s->states = st->next;
        free_contents(s, st->strings, st->m);
        st->magic = 0;
        s->deallocate(st);
    }
}

/* a copy of the instance's model struct and strings: 0, or -1 (out of memory, nothing kept) */
static int copy_contents(instance *s, char ***strings, char **m)
{
    size_t i;
    *strings = (char **)s->allocate(s->n_vars, sizeof(char *));
    *m = (char *)s->allocate(1, s->model->size);
    if (*strings == NULL || *m == NULL) {
        free_contents(s, *strings, *m);
        return -1;
    }
    memset(*strings, 0, s->n_vars * sizeof(char *));
    for (i = 0; i < s->n_vars; i++) {
        if (s->vars[i].type == COSIM_STRING) {
            (*strings)[i] = copy_text(s, *AT(s->m, &s->vars[i], char *));
            if ((*strings)[i] == NULL) {
                free_contents(s, *strings, *m);
                return -1;
            }
        }
    }
    memcpy(*m, s->m, s->model->size);
    return 0;
}

static fmi2Status no_states(instance *s, const char *fn)
{
    return fail(s, fn, "not supported (canGetAndSetFMUstate is false: %s)",
                s->model->no_fmu_state);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    instance *s = begin(c, "fmi2GetFMUstate", S_ANY);
    snapshot *st;
    char **strings;
    char *m;
    if (s == NULL) {
        return fmi2Error;
    }
    if (s->model->no_fmu_state != NULL) {
        return no_states(s, "fmi2GetFMUstate");
    }
    if (state == NULL) {
        return fail(s, "fmi2GetFMUstate", "state must not be NULL");
    }
    st = NULL;
    if (*state != NULL && (st = own_state(s, *state)) == NULL) {
        return fail(s, "fmi2GetFMUstate", "*state is not an FMU state of this instance (%s)",
                    s->name);
    }
    if (copy_contents(s, &strings, &m) != 0) {
        return fail(s, "fmi2GetFMUstate", "out of memory");
    }
    if (st == NULL) {
        st = (snapshot *)s->allocate(1, sizeof *st);
        if (st == NULL) {
            free_contents(s, strings, m);
            return fail(s, "fmi2GetFMUstate", "out of memory");
        }
        memset(st, 0, sizeof *st);
        st->magic = STATE_MAGIC;
        st->next = s->states;
        s->states = st;
    } else {
        free_contents(s, st->strings, st->m);
    }
    st->strings = strings, st->m = m;
    st->state = s->state, st->owns = s->owns;
    st->start_time = s->start_time, st->time = s->time, st->stop_time = s->stop_time;
    *state = st;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    instance *s = begin(c, "fmi2SetFMUstate", S_ANY);
    snapshot *st;
    char *next;
    size_t i;
    if (s == NULL) {
        return fmi2Error;
    }
    if (s->model->no_fmu_state != NULL) {
        return no_states(s, "fmi2SetFMUstate");
    }
    st = own_state(s, state);
    if (st == NULL) {
        return fail(s, "fmi2SetFMUstate", "state is not an FMU state of this instance (%s)",
                    s->name);
    }
    /* the restored struct is built in scratch: the instance changes only when all is there */
    next = s->scratch;
    memcpy(next, st->m, s->model->size);
    for (i = 0; i < s->n_vars; i++) {
        if (s->vars[i].type == COSIM_STRING) {
            *AT(next, &s->vars[i], char *) = NULL;
        }
    }
    for (i = 0; i < s->n_vars; i++) {
        if (s->vars[i].type == COSIM_STRING) {
            char *copy = copy_text(s, st->strings[i]);
            if (copy == NULL) {
                free_strings(s, next);
                return fail(s, "fmi2SetFMUstate", "out of memory");
            }
            *AT(next, &s->vars[i], char *) = copy;
        }
    }
    if (st->owns && s->model->relink != NULL && s->model->relink(next, &s->env) != 0) {
        fmi2Status status = fail(s, "fmi2SetFMUstate", "%s", model_error(s, next));
        free_strings(s, next);
        return status;
    }
    release_model(s);
    free_strings(s, s->m);
    memcpy(s->m, next, s->model->size);
    s->owns = st->owns;
    s->state = st->state;
    s->dirty = 1;
    s->start_time = st->start_time, s->time = st->time, s->stop_time = st->stop_time;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    instance *s = begin(c, "fmi2FreeFMUstate", S_ANY);
    snapshot *st, **p;
    if (s == NULL) {
        return fmi2Error;
    }
    if (state == NULL) {
        return fail(s, "fmi2FreeFMUstate", "state must not be NULL");
    }
    if (*state == NULL) {
        return fmi2OK;
    }
    st = own_state(s, *state);
    if (st == NULL) {
        return fail(s, "fmi2FreeFMUstate", "*state is not an FMU state of this instance (%s)",
                    s->name);
    }
    for (p = &s->states; *p != st; p = &(*p)->next) {
    }
    *p = st->next;
    free_contents(s, st->strings, st->m);
    st->magic = 0;
    s->deallocate(st);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    instance *s = begin(c, "fmi2SerializedFMUstateSize", S_ANY);
    (void)state;
    (void)size;
    return s == NULL ? fmi2Error
                     : fail(s, "fmi2SerializedFMUstateSize",
                            "not supported (canSerializeFMUstate is false)");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state,
                                 fmi2Byte serializedState[], size_t size)
{
    instance *s = begin(c, "fmi2SerializeFMUstate", S_ANY);
    (void)state;
    (void)serializedState;
    (void)size;
    return s == NULL ? fmi2Error
                     : fail(s, "fmi2SerializeFMUstate",
                            "not supported (canSerializeFMUstate is false)");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *state)
{
    instance *s = begin(c, "fmi2DeSerializeFMUstate", S_ANY);
    (void)serializedState;
    (void)size;
    (void)state;
    return s == NULL ? fmi2Error
                     : fail(s, "fmi2DeSerializeFMUstate",
                            "not supported (canSerializeFMUstate is false)");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c,
                                        const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    instance *s = begin(c, "fmi2GetDirectionalDerivative", S_GET);
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown;
    (void)dvUnknown;
    return s == NULL ? fmi2Error
                     : fail(s, "fmi2GetDirectionalDerivative",
                            "not supported (providesDirectionalDerivative is false)");
}

/* ------------------------------------------------------------------ co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    instance *s = begin(c, "fmi2SetRealInputDerivatives", S_SET);
    (void)vr, (void)nvr, (void)order, (void)value;
    return s == NULL ? fmi2Error
                     : fail(s, "fmi2SetRealInputDerivatives",
                            "not supported (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    instance *s = begin(c, "fmi2GetRealOutputDerivatives", S_RUN);
    (void)vr, (void)nvr, (void)order, (void)value;
    return s == NULL ? fmi2Error
                     : fail(s, "fmi2GetRealOutputDerivatives",
                            "not supported (maxOutputDerivativeOrder is 0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    instance *s = begin(c, "fmi2DoStep", S_STEP_COMPLETE);
    double t = currentCommunicationPoint, h = communicationStepSize;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (s == NULL) {
        return fmi2Error;
    }
    if (!(isfinite(h) && h > 0.0)) {
        return fail(s, "fmi2DoStep", "communicationStepSize must be a finite number > 0, got %g",
                    h);
    }
    if (!isfinite(t) || fabs(t - s->time) > time_slack(s->time)) {
        return fail(s, "fmi2DoStep",
                    "currentCommunicationPoint %.17g is not the FMU's time %.17g (the end of "
                    "the previous step)",
                    t, s->time);
    }
    if (t + h > s->stop_time + time_slack(s->stop_time)) {
        return fail(s, "fmi2DoStep",
                    "a step from t = %.17g s by %.17g s ends after stopTime = %.17g s (of "
                    "fmi2SetupExperiment): the FMU must not compute past it",
                    t, h, s->stop_time);
    }
    if (s->model->step(s->m, t, h) != 0) {
        return fail(s, "fmi2DoStep", "step from t = %.9g s: %s", t, model_error(s, s->m));
    }
    if (model_error(s, s->m)[0] != '\0') { /* a step that succeeded left a notice: a warning
                                              in the log, the step itself is fmi2OK */
        char *note = (char *)s->m + s->model->error_offset;
        log_message(s, fmi2Warning, LOG_WARNING, "step from t = %.9g s: %s", t, note);
        note[0] = '\0';
    }
    s->time = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    instance *s = begin(c, "fmi2CancelStep", S_ANY);
    return s == NULL ? fmi2Error
                     : fail(s, "fmi2CancelStep",
                            "no step is in progress (fmi2DoStep returns when the step is done)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Status *value)
{
    instance *s = begin(c, "fmi2GetStatus", S_RUN);
    (void)kind;
    (void)value;
    if (s == NULL) {
        return fmi2Error;
    }
    return discard(s, "fmi2GetStatus", "fmi2DoStep is never asynchronous: there is no "
                   "fmi2DoStepStatus or fmi2PendingStatus to report");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value)
{
    instance *s = begin(c, "fmi2GetRealStatus", S_RUN);
    if (s == NULL) {
        return fmi2Error;
    }
    if (kind != fmi2LastSuccessfulTime || value == NULL) {
        return discard(s, "fmi2GetRealStatus", "only fmi2LastSuccessfulTime, with a value "
                       "pointer, is a Real status");
    }
    *value = s->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Integer *value)
{
    instance *s = begin(c, "fmi2GetIntegerStatus", S_RUN);
    (void)kind;
    (void)value;
    return s == NULL ? fmi2Error
                     : discard(s, "fmi2GetIntegerStatus", "there is no Integer status");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Boolean *value)
{
    instance *s = begin(c, "fmi2GetBooleanStatus", S_RUN);
    if (s == NULL) {
        return fmi2Error;
    }
    if (kind != fmi2Terminated || value == NULL) {
        return discard(s, "fmi2GetBooleanStatus", "only fmi2Terminated, with a value "
                       "pointer, is a Boolean status");
    }
    *value = fmi2False; /* the FMU never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind kind, fmi2String *value)
{
    instance *s = begin(c, "fmi2GetStringStatus", S_RUN);
    (void)kind;
    (void)value;
    return s == NULL ? fmi2Error
                     : discard(s, "fmi2GetStringStatus", "fmi2DoStep is never asynchronous: "
                               "there is no fmi2PendingStatus to report");
}

/* ------------------------------------------------------------------ model exchange */

/* the ME instance of c when the call is allowed in its state, else NULL (logged); a
 * co-simulation instance is never in an ME state, so begin refuses it naming its state */
static instance *begin_me(fmi2Component c, const char *fn, int allowed)
{
    instance *s = begin(c, fn, allowed);
    if (s != NULL && !s->me) { /* (S_INIT, S_TERMINATED, S_ERROR, S_INSTANTIATED are shared) */
        fail(s, fn, "a model-exchange function: this instance was instantiated for "
             "co-simulation (fmi2CoSimulation)");
        return NULL;
    }
    return s;
}

/* n (the argument `name`) must be the model's count of states (nx) or indicators (ni) */
static int check_count(instance *s, const char *fn, const char *name, size_t n, size_t want,
                       const void *array)
{
    if (n != want) {
        fail(s, fn, "%s must be %lu (the number of %s of %s), got %lu", name,
             (unsigned long)want,
             strcmp(name, "nx") == 0 ? "continuous states" : "event indicators",
             s->model->identifier, (unsigned long)n);
        return -1;
    }
    if (n > 0 && array == NULL) {
        fail(s, fn, "the array must not be NULL (%s = %lu)", name, (unsigned long)n);
        return -1;
    }
    return 0;
}

/* the struct the ME values come from: in initialization mode those the model's init gives for
 * the values set so far (in scratch, released by done_values), else the instance's */
static char *me_values(instance *s, const char *fn, int *scratch_init)
{
    *scratch_init = 0;
    if (s->state != S_INIT) {
        return s->m;
    }
    memcpy(s->scratch, s->m, s->model->size);
    if (initialize(s, s->scratch, s->m) != 0) {
        fail(s, fn, "values in initialization mode: %s", model_error(s, s->scratch));
        return NULL;
    }
    *scratch_init = 1;
    return s->scratch;
}

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    instance *s = begin_me(c, "fmi2EnterEventMode", S_EVENT | S_CONT);
    if (s == NULL) {
        return fmi2Error;
    }
    s->state = S_EVENT;
    log_message(s, fmi2OK, LOG_EVENTS, "fmi2EnterEventMode at t = %.17g s", s->time);
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    instance *s = begin_me(c, "fmi2NewDiscreteStates", S_EVENT);
    int changed = 0, terminate = 0;
    double next = INFINITY;
    if (s == NULL) {
        return fmi2Error;
    }
    if (eventInfo == NULL) {
        return fail(s, "fmi2NewDiscreteStates", "eventInfo must not be NULL");
    }
    if (s->model->me->event != NULL &&
        s->model->me->event(s->m, s->time, &changed, &terminate, &next) != 0) {
        return fail(s, "fmi2NewDiscreteStates", "t = %.17g s: %s", s->time,
                    model_error(s, s->m));
    }
    s->dirty = 1;
    /* one update settles every discrete state: the event hooks do not depend on their own
     * result (no event iteration needed) */
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = terminate ? fmi2True : fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;
    eventInfo->nextEventTimeDefined = isfinite(next) ? fmi2True : fmi2False;
    eventInfo->nextEventTime = isfinite(next) ? next : 0.0;
    if (terminate) {
        log_message(s, fmi2OK, LOG_EVENTS, "fmi2NewDiscreteStates: the model asks to end the "
                    "simulation at t = %.17g s", s->time);
    }
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    instance *s = begin_me(c, "fmi2EnterContinuousTimeMode", S_EVENT);
    if (s == NULL) {
        return fmi2Error;
    }
    s->state = S_CONT;
    log_message(s, fmi2OK, LOG_EVENTS, "fmi2EnterContinuousTimeMode at t = %.17g s", s->time);
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation)
{
    instance *s = begin_me(c, "fmi2CompletedIntegratorStep", S_CONT);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (s == NULL) {
        return fmi2Error;
    }
    if (enterEventMode == NULL || terminateSimulation == NULL) {
        return fail(s, "fmi2CompletedIntegratorStep", "enterEventMode and terminateSimulation "
                    "must not be NULL");
    }
    *enterEventMode = fmi2False; /* no step events: the models' events are state events */
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    instance *s = begin_me(c, "fmi2SetTime", S_EVENT | S_CONT);
    if (s == NULL) {
        return fmi2Error;
    }
    if (!isfinite(time)) {
        return fail(s, "fmi2SetTime", "time must be a finite number, got %g", time);
    }
    s->time = time;
    s->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    instance *s = begin_me(c, "fmi2SetContinuousStates", S_CONT);
    size_t i;
    if (s == NULL) {
        return fmi2Error;
    }
    if (check_count(s, "fmi2SetContinuousStates", "nx", nx, s->model->me->n_states, x) != 0) {
        return fmi2Error;
    }
    for (i = 0; i < nx; i++) { /* every value checked before any is written */
        if (!isfinite(x[i])) {
            return fail(s, "fmi2SetContinuousStates", "x[%lu] (%s) must be a finite number, "
                        "got %g", (unsigned long)i, s->vars[s->model->me->state_vr[i]].name,
                        x[i]);
        }
    }
    if (nx > 0) {
        s->model->me->set_states(s->m, x);
    }
    s->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    instance *s = begin_me(c, "fmi2GetContinuousStates", S_ME_GET);
    int scratch_init;
    char *base;
    if (s == NULL) {
        return fmi2Error;
    }
    if (check_count(s, "fmi2GetContinuousStates", "nx", nx, s->model->me->n_states, x) != 0) {
        return fmi2Error;
    }
    if (nx == 0) {
        return fmi2OK;
    }
    base = me_values(s, "fmi2GetContinuousStates", &scratch_init);
    if (base == NULL) {
        return fmi2Error;
    }
    s->model->me->get_states(base, x);
    done_values(s, scratch_init);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    instance *s = begin_me(c, "fmi2GetDerivatives", S_ME_GET);
    int scratch_init;
    char *base;
    if (s == NULL) {
        return fmi2Error;
    }
    if (check_count(s, "fmi2GetDerivatives", "nx", nx, s->model->me->n_states,
                    derivatives) != 0) {
        return fmi2Error;
    }
    if (nx == 0) {
        return fmi2OK;
    }
    base = me_values(s, "fmi2GetDerivatives", &scratch_init);
    if (base == NULL) {
        return fmi2Error;
    }
    s->model->me->derivatives(base, s->time, derivatives);
    done_values(s, scratch_init);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    instance *s = begin_me(c, "fmi2GetEventIndicators", S_ME_GET);
    int scratch_init;
    char *base;
    if (s == NULL) {
        return fmi2Error;
    }
    if (check_count(s, "fmi2GetEventIndicators", "ni", ni, s->model->me->n_indicators,
                    eventIndicators) != 0) {
        return fmi2Error;
    }
    if (ni == 0) {
        return fmi2OK;
    }
    base = me_values(s, "fmi2GetEventIndicators", &scratch_init);
    if (base == NULL) {
        return fmi2Error;
    }
    s->model->me->indicators(base, s->time, eventIndicators);
    done_values(s, scratch_init);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    instance *s = begin_me(c, "fmi2GetNominalsOfContinuousStates", S_INSTANTIATED | S_ME_GET);
    size_t i;
    if (s == NULL) {
        return fmi2Error;
    }
    if (check_count(s, "fmi2GetNominalsOfContinuousStates", "nx", nx, s->model->me->n_states,
                    x_nominal) != 0) {
        return fmi2Error;
    }
    if (s->model->me->nominals != NULL) {
        s->model->me->nominals(s->m, x_nominal);
    } else {
        for (i = 0; i < nx; i++) {
            x_nominal[i] = 1.0;
        }
    }
    return fmi2OK;
}
