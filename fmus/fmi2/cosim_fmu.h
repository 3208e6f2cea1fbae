/* What one model tells the shared FMI 2.0 layer (fmi2_functions.c): the Reference-FMUs split
 * (per model a description and its model code, one shared layer), with the model's own step
 * in place of a generic integrator for co-simulation, and for model exchange (optional: the
 * cosim_fmu_me hooks) the same equations handed to the host's integrator.
 *
 * Each model folder has an fmu.c defining its cosim_fmu_model (the variable table of the
 * model, the size of its struct, and the hooks below) and an fmi2_<kind>.c that names it as
 * the model of that binary. The value reference of a variable is its row in the table; the
 * modelDescription.xml of the FMU is generated from the same table (cosim/fmus/model_description.py)
 * and its GUID is cosim_fmu_guid(), a hash of the table, so a description and a binary made
 * from different tables refuse each other at fmi2Instantiate.
 *
 * The blocks between the cdef markers are read by cosim/_core_build.py (the Python binding
 * reads the tables and GUIDs for the modelDescription).
 */
#ifndef COSIM_FMU_H
#define COSIM_FMU_H

#include "../common/cosim_model.h"

/* cdef-begin */
/* the memory a model's init may ask for: the host's, through the FMI callbacks */
typedef cosim_alloc cosim_fmu_env;

/* The model-exchange interface of a model (cosim_fmu_model.me; NULL = co-simulation only):
 * the same equations as its own step, seen by a host's integrator (FMI 2.0 section 3, FMI
 * 3.0 section 3). The continuous states x are existing rows of the table (outputs the model
 * keeps equal to its state), in the order of state_vr; their derivatives der(x_i) and the
 * event indicators z_j are variables after the table's rows: with n rows, der(x_i) has value
 * reference n + 1 + i and z_j n + 1 + n_states + j (n itself is FMI 3.0's `time`), so both
 * versions share them. The layer holds the time (fmi2SetTime) and the inputs in the struct;
 * a hook reads them there. */
typedef struct {
    size_t n_states;                  /* continuous states (0: algebraic outputs only) */
    const unsigned *state_vr;         /* the table row of each state, in the order of x */
    const char *const *der_unit;      /* the unit of each der(x_i) */
    size_t n_indicators;              /* event indicators */
    const char *const *indicator_name;        /* the variable of each z_j (a C identifier) */
    const char *const *indicator_unit;
    const char *const *indicator_description; /* what crossing zero means */
    size_t n_direct;                  /* outputs that depend directly on the inputs ... */
    const unsigned *direct_vr;        /* ... their rows (the others: on the states only) */
    /* x = the state of m (n_states values) */
    void (*get_states)(const void *m, double *x);
    /* the state of m = x (finite, checked by the layer); outputs follow through `outputs` */
    void (*set_states)(void *m, const double *x);
    /* dx = dx/dt at time t for the state and the held inputs and discrete states of m */
    void (*derivatives)(const void *m, double t, double *dx);
    /* z = the event indicators at time t (a crossing of zero is a state event); NULL when
     * n_indicators = 0 */
    void (*indicators)(const void *m, double t, double *z);
    /* the discrete update at an event at time t (initialization's end, a state event, or
     * fmi2NewDiscreteStates on request): 0, or -1 with the model's message; *values_changed
     * = 1 if it changed x, *terminate = 1 to end the simulation, *next_time = the next time
     * event (INFINITY: none). NULL = nothing discrete */
    int (*event)(void *m, double t, int *values_changed, int *terminate, double *next_time);
    /* recompute the outputs of m at time t from its state and inputs (what fmi2GetReal reads
     * after fmi2SetTime, fmi2SetContinuousStates or an input changed); a message left in the
     * model's error is a notice (logged once as a warning) */
    void (*outputs)(void *m, double t);
    /* the nominal value of each state (NULL: 1 for every state) */
    void (*nominals)(const void *m, double *nominal);
} cosim_fmu_me;

typedef struct {
    const char *identifier;  /* modelIdentifier: the binary's name, a C identifier */
    const char *description; /* one line */
    double start_time, stop_time, step_size; /* the DefaultExperiment */
    size_t size;             /* bytes of the model struct */
    size_t error_offset;     /* offset of the model's char error[COSIM_MSG_LEN] */
    const cosim_variable *(*variables)(size_t *n);
    /* validate the parameters held in m (written there by the layer) and initialise the
     * model at start_time: 0, or -1 with the one-line message in the model's error. The layer
     * puts the values of the inputs and the STRING pointers back after it returns. */
    int (*init)(void *m, double start_time, const cosim_fmu_env *env);
    /* called after init once the inputs are back (NULL = nothing to do) */
    void (*initialized)(void *m);
    /* one communication step from t to t + dt with the inputs held: 0 or -1 with message; a
     * message left after a step that returned 0 is logged once as a warning (a notice) */
    int (*step)(void *m, double t, double dt);
    /* free what init allocated through env (NULL = init allocates nothing) */
    void (*release)(void *m, const cosim_fmu_env *env);
    /* after a struct copy from an FMU state (pointers in it are stale): rebuild what init
     * allocated, keeping the dynamic state; NULL = the copy is complete */
    int (*relink)(void *m, const cosim_fmu_env *env);
    /* NULL: FMU states restore the instance (canGetAndSetFMUstate="true"); else why they
     * cannot (the capability flag is false and fmi2Get/SetFMUstate refuse, saying this) */
    const char *no_fmu_state;
    /* the model-exchange interface (NULL = none: a co-simulation FMU only) */
    const cosim_fmu_me *me;
} cosim_fmu_model;

/* the GUID of a model: "{8-4-4-4-12 hex}" from a hash of its identifier and table (names,
 * units, descriptions, types, causalities, variabilities, start values, texts) and of its
 * capability flag (no_fmu_state) and of its model-exchange interface (states, indicators);
 * buf >= 39 */
const char *cosim_fmu_guid(const cosim_fmu_model *model, char *buf, size_t len);

const cosim_fmu_model *cosim_fmu_bldc_motor(void);
const cosim_fmu_model *cosim_fmu_multirotor_body(void);
const cosim_fmu_model *cosim_fmu_controller(void);
const cosim_fmu_model *cosim_fmu_crane(void);
const cosim_fmu_model *cosim_fmu_trajectory(void);
const cosim_fmu_model *cosim_fmu_gain(void);
const cosim_fmu_model *cosim_fmu_table(void);
const cosim_fmu_model *cosim_fmu_sensors(void);
const cosim_fmu_model *cosim_fmu_px4_bridge(void);
const cosim_fmu_model *cosim_fmu_wind(void);
/* cdef-end */

/* the model of this binary (defined by fmi2_<kind>.c; not in the Python binding) */
const cosim_fmu_model *cosim_fmu_this_model(void);

/* the time of an instance of fmi2_functions.c (the start time, or the end of its last step;
 * that of an FMU state once restored), in any state: the FMI 3.0 front end's `time` */
double cosim_fmu_time(void *c);

/* The live instances of a binary (fmi2_functions.c, under a lock): an instance embeds a node;
 * cosim_live_take removes it and returns 1 if it was live, 0 if not (freed before), so a
 * second free of the same pointer is recognised without touching its memory. */
typedef struct cosim_live_node {
    struct cosim_live_node *next;
} cosim_live_node;
void cosim_live_add(cosim_live_node *node);
int cosim_live_take(cosim_live_node *node);

#endif
