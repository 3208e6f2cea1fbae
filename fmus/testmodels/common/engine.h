/* The part of the test FMUs' layer that FMI 2 and FMI 3 share: the instance's values (an FMU
 * state is a byte copy of Engine.s and of the model's struct), lazy evaluation of the model
 * (calculate_values on demand after a change), event iteration, and the co-simulation step.
 *
 * Co-simulation step (engine_do_step): fixed-step forward Euler with the model's internal
 * step FIXED_STEP (generated from the build table; 0 means: one internal step per
 * communication step); an internal step is shortened to end exactly at the communication
 * point and at the model's next time event. At the end of every internal step the layer
 * evaluates the model, detects state events by a sign change of an event indicator between
 * the step's start and end (from > 0 to <= 0 or from < 0 to >= 0; no root finding: the event
 * is handled at the end of the internal step in which it happened), detects time events
 * (time within TIME_TOLERANCE of the next event time) and then iterates event_update until
 * the model needs no more iterations. A model's terminateSimulation ends the step at that
 * time. Non-finite states end it with an error (explicit Euler diverged: a stiff model).
 */
#ifndef TESTMODELS_ENGINE_H
#define TESTMODELS_ENGINE_H

#include "model.h"

#define ENGINE_NZ (N_EVENT_INDICATORS > 0 ? N_EVENT_INDICATORS : 1)
#define ENGINE_NX (N_STATES > 0 ? N_STATES : 1)
/* at most this many event iterations in one event (an endless event loop is an error) */
#define ENGINE_MAX_EVENT_ITERATIONS 100

typedef struct {
    int mode; /* the front end's state-machine state */
    ModelContext ctx;
    double start_time, stop_time;
    bool stop_time_defined;
    bool terminated;             /* the model requested termination */
    double last_successful_time; /* s, co-simulation */
    int last_step_status;        /* ModelStatus of the last doStep */
    bool dirty;                  /* calculate_values needed */
    double z_prev[ENGINE_NZ];    /* event indicators at the start of the internal step */
} EngineState;

typedef struct {
    EngineState s;
    Model *model;
} Engine;

/* a copy of an engine (an FMU state): the magic number, EngineState, the model's bytes */
typedef struct {
    uint32_t magic;
    uint32_t size; /* total bytes */
    EngineState s;
    unsigned char model[]; /* model_size() bytes */
} EngineSnapshot;

#define ENGINE_SNAPSHOT_MAGIC 0x54534d31u /* "TSM1" */

/* tolerance for "this time is that time" (s) */
double engine_time_tolerance(double t);

bool engine_create(Engine *e, bool is_cs);
void engine_destroy(Engine *e);
void engine_reset(Engine *e);
ModelStatus engine_calculate(Engine *e);
void engine_set_time(Engine *e, double t);
ModelStatus engine_exit_initialization(Engine *e);
/* one event iteration (ME: the master's NewDiscreteStates / UpdateDiscreteStates) */
ModelStatus engine_event_update(Engine *e);
/* co-simulation: event iterations until converged (at the end of an internal step/init) */
ModelStatus engine_handle_events(Engine *e);
ModelStatus engine_do_step(Engine *e, double current_communication_point,
                           double communication_step_size);

size_t engine_snapshot_size(void);
EngineSnapshot *engine_snapshot(const Engine *e);
void engine_restore(Engine *e, const EngineSnapshot *snap);
bool engine_snapshot_valid(const EngineSnapshot *snap, size_t size);

#endif
