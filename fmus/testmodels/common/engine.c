/* See engine.h. */
#include "engine.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void model_log(const ModelContext *c, ModelStatus status, const char *category, const char *fmt,
               ...) {
    char message[1024];
    va_list ap;
    if (c == NULL || c->log == NULL) return;
    va_start(ap, fmt);
    vsnprintf(message, sizeof message, fmt, ap);
    va_end(ap);
    c->log(c->instance, status, category, message);
}

bool model_copy_string(char dst[MODEL_STRING_MAX + 1], const char *src) {
    size_t n = 0;
    if (src == NULL) return false;
    while (src[n] != '\0') {
        if (n >= MODEL_STRING_MAX) return false;
        n++;
    }
    memcpy(dst, src, n + 1);
    return true;
}

double engine_time_tolerance(double t) { return 1e-10 * (1.0 + fabs(t)); }

static ModelStatus worst(ModelStatus a, ModelStatus b) { return a > b ? a : b; }

bool engine_create(Engine *e, bool is_cs) {
    memset(e, 0, sizeof *e);
    e->model = (Model *)calloc(1, model_size());
    if (e->model == NULL) return false;
    e->s.ctx.is_cs = is_cs;
    engine_reset(e);
    return true;
}

void engine_destroy(Engine *e) {
    free(e->model);
    e->model = NULL;
}

void engine_reset(Engine *e) {
    ModelContext keep = e->s.ctx;
    memset(&e->s, 0, sizeof e->s);
    e->s.ctx.is_cs = keep.is_cs;
    e->s.ctx.log = keep.log;
    e->s.ctx.instance = keep.instance;
    e->s.ctx.log_events = keep.log_events;
    memset(e->model, 0, model_size());
    set_start_values(e->model);
    e->s.dirty = true;
}

ModelStatus engine_calculate(Engine *e) {
    ModelStatus status;
    if (!e->s.dirty) return MODEL_OK;
    status = calculate_values(e->model, &e->s.ctx);
    if (status <= MODEL_WARNING) e->s.dirty = false;
    return status;
}

void engine_set_time(Engine *e, double t) {
    e->s.ctx.time = t;
    e->s.dirty = true;
}

ModelStatus engine_exit_initialization(Engine *e) {
    ModelStatus status = model_initialize(e->model, &e->s.ctx);
    e->s.dirty = true;
    if (status > MODEL_WARNING) return status;
    status = worst(status, engine_calculate(e));
    if (status > MODEL_WARNING) return status;
    if (N_EVENT_INDICATORS > 0) get_event_indicators(e->model, e->s.z_prev);
    e->s.last_successful_time = e->s.ctx.time;
    if (e->s.ctx.is_cs) status = worst(status, engine_handle_events(e));
    return status;
}

ModelStatus engine_event_update(Engine *e) {
    ModelContext *c = &e->s.ctx;
    ModelStatus status = engine_calculate(e);
    if (status > MODEL_WARNING) return status;
    c->newDiscreteStatesNeeded = false;
    c->terminateSimulation = false;
    c->nominalsOfContinuousStatesChanged = false;
    c->valuesOfContinuousStatesChanged = false;
    c->nextEventTimeDefined = false;
    c->nextEventTime = 0.0;
    status = worst(status, event_update(e->model, c));
    e->s.dirty = true;
    if (status > MODEL_WARNING) return status;
    status = worst(status, engine_calculate(e));
    if (c->terminateSimulation) e->s.terminated = true;
    return status;
}

ModelStatus engine_handle_events(Engine *e) {
    ModelStatus status = MODEL_OK;
    int i;
    for (i = 0; i < ENGINE_MAX_EVENT_ITERATIONS; i++) {
        status = worst(status, engine_event_update(e));
        if (status > MODEL_WARNING) return status;
        if (e->s.terminated || !e->s.ctx.newDiscreteStatesNeeded) break;
    }
    if (i == ENGINE_MAX_EVENT_ITERATIONS) {
        model_log(&e->s.ctx, MODEL_ERROR, "logStatusError",
                  "the event iteration at t = %.17g did not converge in %d iterations",
                  e->s.ctx.time, ENGINE_MAX_EVENT_ITERATIONS);
        return MODEL_ERROR;
    }
    if (N_EVENT_INDICATORS > 0) get_event_indicators(e->model, e->s.z_prev);
    return status;
}

static bool crossed(double before, double after) {
    return (before > 0.0 && after <= 0.0) || (before < 0.0 && after >= 0.0);
}

ModelStatus engine_do_step(Engine *e, double t0, double h) {
    ModelContext *c = &e->s.ctx;
    const double t_end = t0 + h;
    const double tol = engine_time_tolerance(t_end);
    const double internal = FIXED_STEP > 0.0 ? FIXED_STEP : h;
    ModelStatus status = MODEL_OK;
    double x[ENGINE_NX], dx[ENGINE_NX], z[ENGINE_NZ];

    if (N_STATES > 0) {
        status = engine_calculate(e);
        if (status > MODEL_WARNING) return status;
    }
    while (c->time < t_end - tol && !e->s.terminated) {
        double t_next = c->time + internal;
        bool time_event = false, state_event = false;
        int i;
        if (t_next > t_end - tol) t_next = t_end;
        if (c->nextEventTimeDefined && c->nextEventTime > c->time + tol &&
            c->nextEventTime < t_next + tol)
            t_next = c->nextEventTime;
        if (N_STATES > 0) {
            ModelStatus s = get_derivatives(e->model, c, dx);
            status = worst(status, s);
            if (s > MODEL_WARNING) return status;
            get_continuous_states(e->model, x);
            for (i = 0; i < N_STATES; i++) {
                x[i] += (t_next - c->time) * dx[i];
                if (!isfinite(x[i])) {
                    model_log(c, MODEL_ERROR, "logStatusError",
                              "explicit Euler (internal step %g s) diverged at t = %.17g: "
                              "continuous state %d is not finite (a stiff model needs a "
                              "smaller step or an implicit solver)",
                              internal, t_next, i);
                    return MODEL_ERROR;
                }
            }
            set_continuous_states(e->model, x);
        }
        engine_set_time(e, t_next);
        {
            ModelStatus s = engine_calculate(e);
            status = worst(status, s);
            if (s > MODEL_WARNING) return status;
        }
        e->s.last_successful_time = c->time;
        if (N_EVENT_INDICATORS > 0) {
            get_event_indicators(e->model, z);
            for (i = 0; i < N_EVENT_INDICATORS; i++) state_event |= crossed(e->s.z_prev[i], z[i]);
            memcpy(e->s.z_prev, z, sizeof z);
        }
        time_event = c->nextEventTimeDefined &&
                     fabs(c->time - c->nextEventTime) <= engine_time_tolerance(c->time);
        if (time_event || state_event) {
            ModelStatus s;
            if (c->log_events)
                model_log(c, MODEL_OK, "logEvents", "%s event at t = %.17g",
                          time_event ? (state_event ? "time and state" : "time") : "state",
                          c->time);
            s = engine_handle_events(e);
            status = worst(status, s);
            if (s > MODEL_WARNING) return status;
        }
    }
    if (!e->s.terminated && fabs(c->time - t_end) <= tol) {
        c->time = t_end; /* exactly the communication point */
        e->s.last_successful_time = t_end;
    }
    return status;
}

size_t engine_snapshot_size(void) { return sizeof(EngineSnapshot) + model_size(); }

EngineSnapshot *engine_snapshot(const Engine *e) {
    EngineSnapshot *snap = (EngineSnapshot *)malloc(engine_snapshot_size());
    if (snap == NULL) return NULL;
    snap->magic = ENGINE_SNAPSHOT_MAGIC;
    snap->size = (uint32_t)engine_snapshot_size();
    snap->s = e->s;
    snap->s.ctx.log = NULL;
    snap->s.ctx.instance = NULL;
    memcpy(snap->model, e->model, model_size());
    return snap;
}

void engine_restore(Engine *e, const EngineSnapshot *snap) {
    ModelContext keep = e->s.ctx;
    e->s = snap->s;
    e->s.ctx.log = keep.log;
    e->s.ctx.instance = keep.instance;
    e->s.ctx.log_events = keep.log_events;
    e->s.ctx.is_cs = keep.is_cs;
    memcpy(e->model, snap->model, model_size());
}

bool engine_snapshot_valid(const EngineSnapshot *snap, size_t size) {
    return snap != NULL && size == engine_snapshot_size() && snap->magic == ENGINE_SNAPSHOT_MAGIC &&
           snap->size == size;
}
