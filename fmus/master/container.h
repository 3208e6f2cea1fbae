/* A whole co-simulation as one FMU ("cosim export-fmu", cosim/export_fmu.py): the container.
 *
 * The exported FMU carries the scenario's FMUs, extracted and unmodified, under
 * resources/<component folder>/, and a configuration, resources/container.txt, written by
 * cosim/export_fmu.py: the children (folder, model identifier, GUID, the scenario's parameter
 * values), the wiring as the C master loop takes it (value references, input columns, linear
 * transformations, output columns, stepping order: master_loop.h), the initialisation order and
 * feed-through of the Initialization Mode, the time grid, and the outer variables (each an output
 * column, an unconnected input or a child's parameter). The container loads every child's binary
 * (dlopen), instantiates and initialises the children exactly as cosim/run/backend.py does, and
 * steps them with cosim_loop_advance (master_loop.c: one loop, two hosts), so a run of the
 * container gives the results of `cosim run --backend native` bit for bit.
 *
 * Children supported: FMI 2.0 and 3.0 co-simulation FMUs, and FMI 2.0 and 3.0 model-exchange
 * FMUs integrated by a fixed-step solver (container_me.c), whose connected and recorded signals
 * are Real / Float64 (parameters: FMI 2.0's types; FMI 3.0's Float64, Int32, Boolean, String).
 * An FMI 3.0 child and a model-exchange child are called through trampolines with the FMI 2.0
 * co-simulation signatures, so the master loop steps them as it steps the others. The export
 * refuses every other kind in one line.
 *
 * The outer FMI 2.0 functions are in container_fmi2.c; this file's functions are the part both
 * outer interfaces share. Every function returns an FMI status (0 OK, 1 Warning, 2 Discard,
 * 3 Error, 4 Fatal), the same numbers in FMI 2.0 and 3.0.
 */
#ifndef COSIM_CONTAINER_H
#define COSIM_CONTAINER_H

#include <stddef.h>

#include "master_loop.h"

/* the host's logger, called with the message already formatted (FMI 2.0: '%' doubled, since
 * an FMI 2.0 host may format it as printf does; FMI 3.0 messages are plain text) */
typedef void (*cc_log_fn)(void *env, const char *instance, int status, const char *category,
                          const char *message);

/* the value types of the outer variables and of the children's parameters */
enum { CC_REAL = 'R', CC_INTEGER = 'I', CC_BOOLEAN = 'B', CC_STRING = 'S' };
/* what an outer variable is */
enum { CC_OUTPUT = 'O', CC_INPUT = 'U', CC_PARAMETER = 'P' };
/* the container's states (FMI 2.0 section 4.2.4, the same for FMI 3.0's co-simulation) */
enum { CC_INSTANTIATED, CC_INITIALIZATION, CC_STEPPING, CC_TERMINATED, CC_FAILED, CC_FATAL };

typedef struct {
    int type;    /* CC_REAL ... */
    double real; /* Real */
    int integer; /* Integer, Boolean, Enumeration */
    char *text;  /* String (owned) */
} cc_value;

struct cc_container;
struct cc_me;

/* a model-exchange child's solver (cosim/spec/solver.py: SolverSpec; fixed step only) and
 * its model's sizes (container_me.c) */
typedef struct {
    int solver;            /* 'E' explicit Euler, 'K' classical Runge-Kutta (rk4), 'C' CVODE
                            * (SUNDIALS, the libraries under resources/sundials/) */
    double rtol, atol, max_step; /* CVODE: atol 0 is rtol times each state's nominal,
                                  * max_step 0 the communication step (no limit set) */
    size_t substeps;       /* steps per communication step */
    int locate_events;     /* 1: a state event located by bisection to event_tolerance */
    double event_tolerance; /* s */
    size_t max_events;     /* per communication step (more: chattering, an error) */
    size_t max_iterations; /* of the event iteration at one time */
    int needs_completed;   /* the FMU needs completedIntegratorStep */
    size_t nx, nz;         /* continuous states, event indicators */
    char **state_names;    /* nx names, for a failure's line */
} cc_me_spec;

typedef struct {
    struct cc_container *owner;
    char *name;       /* the component's name in the scenario */
    char *dir;        /* its folder under resources/ */
    char *model_id;   /* the child's co-simulation modelIdentifier */
    char *guid;
    int can_state;    /* canGetAndSetFMUstate */
    int version;      /* 2, or 3: an FMI 3.0 child, called through the fmi2-shaped
                       * trampolines of container.c (c is then this cc_child) */
    int me;           /* a model-exchange child: integrated by container_me.c, called
                       * through its fmi2-shaped functions (c is then this cc_child) */
    cc_me_spec me_spec;
    struct cc_me *mx; /* its solver's state and the model-exchange functions */
    void *c3;         /* FMI 3.0: the fmi3Instance */
    void *f3[24];     /* FMI 3.0: its functions (container.c: F3_*) */
    int f3_terminated;
    double f3_last, f3_start, f3_stop;
    void *dl;         /* dlopen handle */
    void *c;          /* fmi2Component */
    /* the child's FMI 2.0 functions (dlsym) */
    void *(*instantiate)(const char *, int, const char *, const char *, const void *, int, int);
    void (*free_instance)(void *);
    int (*setup)(void *, int, double, double, int, double);
    int (*enter_init)(void *);
    int (*exit_init)(void *);
    int (*terminate)(void *);
    int (*reset)(void *);
    cosim_fmi2_set_real set_real;
    cosim_fmi2_get_real get_real;
    int (*set_integer)(void *, const unsigned int *, size_t, const int *);
    int (*get_integer)(void *, const unsigned int *, size_t, int *);
    int (*set_boolean)(void *, const unsigned int *, size_t, const int *);
    int (*get_boolean)(void *, const unsigned int *, size_t, int *);
    int (*set_string)(void *, const unsigned int *, size_t, const char *const *);
    int (*get_string)(void *, const unsigned int *, size_t, const char **);
    cosim_fmi2_do_step do_step;
    int (*get_boolean_status)(void *, int, int *);
    int (*get_real_status)(void *, int, double *);
    int (*get_state)(void *, void **);
    int (*set_state)(void *, void *);
    int (*free_state)(void *, void **);
    /* the callbacks given to the child (an fmi2CallbackFunctions) */
    void *callbacks;
    /* the scenario's parameters, set after fmi2SetupExperiment in the scenario's order */
    size_t n_par;
    unsigned int *par_vr;
    cc_value *par_val;
    /* bound inputs: the n_conn connected ones first, then the unconnected (outer) ones */
    size_t n_in, n_conn;
    unsigned int *in_vr;
    size_t *in_src;   /* master_loop.h: the column (n_cols + column: Gauss-Seidel direct) */
    size_t *init_src; /* the column of the source in Initialization Mode */
    double *in_lin;   /* 2 n_in: factor, offset */
    double *in_buf;
    double *init_old; /* n_conn: the inputs set in the last pass of Initialization Mode */
    int init_set;
    size_t n_out, out_col;
    unsigned int *out_vr;
    size_t n_thr;     /* feed-through: positions of connected inputs some output depends on */
    size_t *thr;
} cc_child;

typedef struct {
    int kind;         /* CC_OUTPUT, CC_INPUT, CC_PARAMETER */
    int type;         /* CC_REAL ... */
    size_t col;       /* output, input: the column */
    size_t child;     /* parameter: the child */
    unsigned int cvr; /* parameter: the child's value reference */
    cc_value start;   /* parameter: its value until Initialization Mode (scenario's or start) */
    int set;          /* parameter: set by the host before Initialization Mode */
} cc_var;

typedef struct cc_container {
    char *instance;
    cc_log_fn log;
    void *log_env;
    int logging;
    int printf_log;   /* FMI 2.0: the message is a printf format */
    int state;
    char *resources;  /* the container's resources folder (a path, ending in '/') */
    size_t n_children;
    cc_child *children;
    size_t n_cols;    /* the children's outputs, then the outer inputs */
    double *prev;     /* n_cols: the values at the current communication point */
    double *row;      /* n_cols: the loop's scratch row */
    size_t *order;    /* stepping order (child indices) */
    size_t *init_order;
    cosim_loop loop;
    cosim_loop_unit *units;
    double t0, t_stop, h; /* the scenario's grid */
    long long n_total;
    double start, stop;   /* the experiment (fmi2SetupExperiment, else the scenario's) */
    int stop_defined;     /* the host defined stop: no step may end beyond it */
    size_t n_vars;        /* outer value references 1 .. n_vars */
    cc_var *vars;
    int terminated;       /* a child ended the simulation (fmi2Terminated) */
    double last_time;     /* the last communication point reached */
    char *guid;           /* the container's GUID (the configuration's last line) */
    /* --threads N (Jacobi only): the units of the one level stepped on n_threads threads,
     * unit p (stepping order) on thread thread_of[p]; each thread runs cosim_loop_advance over
     * its units (container.c, "threads") */
    size_t n_threads;
    size_t *thread_of;
    struct cc_pool *pool;
} cc_container;

/* the container of the configuration in resources (a folder path), with its children
 * instantiated, if token is its GUID; NULL after a message to log */
cc_container *cc_new(const char *instance, const char *token, const char *resources,
                     cc_log_fn log, void *env, int logging, int printf_log);
void cc_free(cc_container *cc);
/* one line to the host's logger: "[component] text" when component is not NULL */
void cc_log(cc_container *cc, int status, const char *component, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
/* the status rule: the call is allowed in the states of the mask (1 << CC_...) */
int cc_allowed(cc_container *cc, const char *call, unsigned mask);
/* a call's status: the container enters the error state at fmi2Error, fatal at fmi2Fatal */
int cc_status(cc_container *cc, int status);
int cc_setup(cc_container *cc, double start, int stop_defined, double stop);
int cc_enter_init(cc_container *cc);
int cc_exit_init(cc_container *cc);
int cc_do_step(cc_container *cc, double t, double h);
int cc_terminate(cc_container *cc);
int cc_reset(cc_container *cc);
/* the variables by outer value reference (strings stay owned by the container/children) */
int cc_get(cc_container *cc, const char *call, int type, const unsigned int *vr, size_t n,
           double *real, int *integer, const char **text);
int cc_set(cc_container *cc, const char *call, int type, const unsigned int *vr, size_t n,
           const double *real, const int *integer, const char *const *text);
/* the children's states and the loop's, for fmi2GetFMUstate / fmi3GetFMUState */
int cc_get_state(cc_container *cc, void **state);
int cc_set_state(cc_container *cc, void *state);
int cc_free_state(cc_container *cc, void **state);
int cc_can_state(const cc_container *cc);

/* container_me.c: a model-exchange child, its binary loaded and instantiated (container.c:
 * load_child / load_child3, as FMI 2.0 fmi2ModelExchange or fmi3InstantiateModelExchange),
 * behind fmi2-shaped functions whose first argument is the cc_child: fmi2DoStep is the
 * solver's communication step (cosim/fmi/me.py, bit for bit), fmi2ExitInitializationMode
 * adds the initial event iteration and Continuous-Time Mode, the FMU states carry the
 * solver's values, fmi2GetBooleanStatus(fmi2Terminated) and
 * fmi2GetRealStatus(fmi2LastSuccessfulTime) tell a termination. 0, or -1 logged. */
int cc_me_load(cc_container *cc, cc_child *ch);
void cc_me_free(cc_child *ch);

#endif
