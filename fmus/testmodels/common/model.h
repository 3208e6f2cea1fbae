/* The model API of the project's test FMUs (fmus/testmodels/): what one model (one
 * fmus/testmodels/<model>/model.c) provides to the shared FMI layer (engine.c, fmi2_front.c,
 * fmi3_front.c).
 *
 * A model is a plain struct of values (struct Model, defined in its model.c and opaque here):
 * no pointers in it, so the layer copies it byte-wise for FMU states. Value references, the
 * numbers of continuous states and event indicators and the variable table come from
 * "model_config.h", which cosim/fmus/testmodels/build.py generates from its Python table of the
 * model's variables (the same table writes both modelDescription.xml files), so C and XML
 * cannot disagree.
 *
 * The layer checks, before a model's get_<type>/set_<type> is called, that the value
 * reference is declared in this FMU with that type and that the variable may be set in the
 * current state of the FMI state machine: a model's accessors only see valid requests
 * (default: return MODEL_ERROR). FMI 2 Integer maps to int32, Real to float64, and an
 * Enumeration to int64 (as in FMI 3).
 */
#ifndef TESTMODELS_MODEL_H
#define TESTMODELS_MODEL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "model_config.h" /* generated: MODEL_IDENTIFIER, N_STATES, VR_<name>, ... */

typedef enum { MODEL_OK = 0, MODEL_WARNING = 1, MODEL_DISCARD = 2, MODEL_ERROR = 3 } ModelStatus;

/* the type of a variable in the generated table (TYPE_NONE: not declared in this FMU) */
typedef enum {
    TYPE_NONE = 0,
    TYPE_FLOAT32,
    TYPE_FLOAT64,
    TYPE_INT8,
    TYPE_UINT8,
    TYPE_INT16,
    TYPE_UINT16,
    TYPE_INT32,
    TYPE_UINT32,
    TYPE_INT64,
    TYPE_UINT64,
    TYPE_BOOLEAN,
    TYPE_STRING,
    TYPE_ENUMERATION /* int64 accessors */
} VarType;

/* when a variable may be set (the FMI state machines of FMI 2 and 3 agree on these) */
#define SET_INIT 1u       /* Instantiated and Initialization Mode (initial exact/approx, input) */
#define SET_DISCRETE 2u   /* Event Mode, Step Mode / stepComplete (inputs, tunable parameters) */
#define SET_CONTINUOUS 4u /* Continuous-Time Mode (continuous inputs) */

typedef struct {
    const char *name;
    VarType type;  /* TYPE_NONE: this value reference is not declared in this FMU */
    size_t size;   /* number of elements: 1 for a scalar, the product of the dimensions */
    unsigned set;  /* SET_* flags */
} VarInfo;

/* generated (model_vars.c): indexed by value reference, N_VRS entries */
extern const VarInfo MODEL_VARS[N_VRS];

/* the longest string a String variable holds (characters, without the terminating NUL) */
#define MODEL_STRING_MAX 255

/* What the layer tells a model and what the model's event_update answers. */
typedef struct ModelContext {
    double time;  /* s */
    bool is_cs;   /* instantiated as co-simulation */
    /* event_update results: the layer clears them before each call */
    bool newDiscreteStatesNeeded;
    bool terminateSimulation;
    bool nominalsOfContinuousStatesChanged;
    bool valuesOfContinuousStatesChanged;
    bool nextEventTimeDefined;
    double nextEventTime; /* s */
    /* logging, set by the front end (not part of an FMU state) */
    void (*log)(void *instance, ModelStatus status, const char *category, const char *message);
    void *instance;
    bool log_events; /* debug logging of the "logEvents" category is on */
} ModelContext;

/* Log through the FMI logger callback (printf-style; keep messages free of '%'-surprises). */
void model_log(const ModelContext *c, ModelStatus status, const char *category, const char *fmt,
               ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

typedef struct Model Model;

size_t model_size(void);
/* the start values of every variable (at instantiation and fmi2Reset/fmi3Reset) */
void set_start_values(Model *m);
/* at the exit of Initialization Mode, after the master's start values */
ModelStatus model_initialize(Model *m, ModelContext *c);
/* outputs (and other dependent variables) from time, states, inputs and parameters */
ModelStatus calculate_values(Model *m, ModelContext *c);
void get_continuous_states(const Model *m, double x[]);
void set_continuous_states(Model *m, const double x[]);
ModelStatus get_derivatives(Model *m, ModelContext *c, double dx[]);
void get_event_indicators(const Model *m, double z[]);
/* one event iteration at c->time: time events (the model keeps its next event time and reports
 * it in c->nextEventTime) and state events (indicator sign changes); sets the flags of c */
ModelStatus event_update(Model *m, ModelContext *c);

typedef const char *model_string;

/* per-type access by value reference; v has MODEL_VARS[vr].size elements */
#define MODEL_ACCESSOR_TYPES(X)                                                               \
    X(float32, float)                                                                         \
    X(float64, double)                                                                        \
    X(int8, int8_t)                                                                           \
    X(uint8, uint8_t)                                                                         \
    X(int16, int16_t)                                                                         \
    X(uint16, uint16_t)                                                                       \
    X(int32, int32_t)                                                                         \
    X(uint32, uint32_t)                                                                       \
    X(int64, int64_t)                                                                         \
    X(uint64, uint64_t)                                                                       \
    X(boolean, bool)                                                                          \
    X(string, model_string)

#define MODEL_DECLARE_ACCESSORS(N, CT)                                                        \
    ModelStatus get_##N(const Model *m, unsigned vr, CT v[]);                                 \
    ModelStatus set_##N(Model *m, ModelContext *c, unsigned vr, const CT v[]);
MODEL_ACCESSOR_TYPES(MODEL_DECLARE_ACCESSORS)

/* in a model.c: accessors of a type the model has no variables of */
#define MODEL_NO_ACCESSORS(N, CT)                                                             \
    ModelStatus get_##N(const Model *m, unsigned vr, CT v[]) {                                \
        (void)m;                                                                              \
        (void)vr;                                                                             \
        (void)v;                                                                              \
        return MODEL_ERROR;                                                                   \
    }                                                                                         \
    ModelStatus set_##N(Model *m, ModelContext *c, unsigned vr, const CT v[]) {               \
        (void)m;                                                                              \
        (void)c;                                                                              \
        (void)vr;                                                                             \
        (void)v;                                                                              \
        return MODEL_ERROR;                                                                   \
    }

/* in a model.c: the hooks of a model without continuous states */
#define MODEL_NO_CONTINUOUS_STATES                                                            \
    void get_continuous_states(const Model *m, double x[]) {                                  \
        (void)m;                                                                              \
        (void)x;                                                                              \
    }                                                                                         \
    void set_continuous_states(Model *m, const double x[]) {                                  \
        (void)m;                                                                              \
        (void)x;                                                                              \
    }                                                                                         \
    ModelStatus get_derivatives(Model *m, ModelContext *c, double dx[]) {                     \
        (void)m;                                                                              \
        (void)c;                                                                              \
        (void)dx;                                                                             \
        return MODEL_OK;                                                                      \
    }

/* in a model.c: the indicator hook of a model without event indicators */
#define MODEL_NO_EVENT_INDICATORS                                                             \
    void get_event_indicators(const Model *m, double z[]) {                                   \
        (void)m;                                                                              \
        (void)z;                                                                              \
    }

/* in a model.c: the event hook of a model whose events change nothing */
#define MODEL_NO_EVENT_UPDATE                                                                 \
    ModelStatus event_update(Model *m, ModelContext *c) {                                     \
        (void)m;                                                                              \
        (void)c;                                                                              \
        return MODEL_OK;                                                                      \
    }

/* copy a string into a model's buffer of MODEL_STRING_MAX + 1 chars (false: too long/NULL) */
bool model_copy_string(char dst[MODEL_STRING_MAX + 1], const char *src);

#endif
