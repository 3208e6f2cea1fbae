/* Model-exchange children of the container (see container.h, cc_me_load): an FMI 2.0 or 3.0
 * model-exchange FMU integrated between communication points by a fixed-step solver, with
 * the calls and the arithmetic of cosim/fmi/me.py (ModelExchange._advance, _fixed_step,
 * _scheme, _event_iteration), so the container's run of a scenario with that component gives
 * the results of `cosim run` (and `--backend native`, which calls me.py back) bit for bit.
 *
 * Initialisation: fmiXExitInitializationMode, the initial event iteration (no Event Mode
 * entered: fmi2NewDiscreteStates / fmi3UpdateDiscreteStates until no new discrete states are
 * needed, at most max_iterations times), fmiXEnterContinuousTimeMode, the states x and the
 * event indicators z read.
 *
 * A communication step from t to t_end (the inputs set at t and held; t_end as the master's
 * grid: me.py _point_after):
 *   the next stop is t_end, or for substeps n the next of t + (j + 1) (h / n), or the model's
 *   next time event (nextEventTime) when it comes first (within 1e-12 of the stop's scale);
 *   one solver step from `now` to the stop, of dt = stop - now:
 *     Euler  x1 = x0 + dt k1,                     k1 = f(t0, x0)
 *     RK4    x1 = x0 + dt/6 (k1 + 2 k2 + 2 k3 + k4), k2 = f(t0 + dt/2, x0 + dt/2 k1),
 *            k3 = f(t0 + dt/2, x0 + dt/2 k2),      k4 = f(t0 + dt, x0 + dt k3)
 *   (f(t, x): fmiXSetTime(t), fmiXSetContinuousStates(x), the derivatives), evaluated in that
 *   order of operations (numpy's elementwise, no fused multiply-add);
 *   a state event: some indicator went from z > 0 to z <= 0 or back over the step; located by
 *   bisection of the step length until its bracket is at most event_tolerance (the state
 *   after the crossing taken), or at the step's end (locate_events = false);
 *   completedIntegratorStep(true) when the FMU needs it (a step event, or termination);
 *   at a time, state or step event: Event Mode, the event iteration, Continuous-Time Mode,
 *   x and z read again; more than max_events in one communication step is chattering;
 *   a non-finite state fails naming it; terminateSimulation ends the run (fmi2Discard with
 *   fmi2Terminated, lastSuccessfulTime the time of the event).
 * At the end, fmiXSetTime(t_end) unless the last stop was t_end itself.
 *
 * CVODE (solver 'C'): SUNDIALS CVODE (BDF, Newton, dense), the libraries the exported FMU
 * carries under resources/sundials/ (the build `cosim run` itself calls, through FMPy), set up
 * and called as cosim/fmi/me.py's Cvode class does, with its right-hand side and root
 * function (me_rhs.c: the FMU's own calls): integrate to the stop (CVodeSetStopTime at a
 * time event), a root is a state event, the FMU left at the time reached with CVODE's states;
 * restarted (CVodeReInit) after every event and at a communication point where an input
 * changed. Its memory is not part of an FMU state: a container with a CVODE child cannot get
 * and set its state.
 *
 * Every other call (the values, Terminate, Reset, FreeInstance, the FMU states) goes to the
 * child's own function. The FMU state of a model-exchange child is the FMU's own plus the
 * solver's: x and z as last read, the next time event, the termination. Nothing is allocated
 * while stepping. */
#include "container.h"

#include <dlfcn.h>
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2/fmi2.h"
#include "fmi2/fmi2_me.h"
#include "fmi3/fmi3.h"
#include "me_rhs.h"

typedef int (*me_inst_fn)(void *);
typedef int (*me_time_fn)(void *, double);
typedef int (*me_set_vec_fn)(void *, const double *, size_t);
typedef int (*me_get_vec_fn)(void *, double *, size_t);
typedef int (*me_update2_fn)(void *, fmi2EventInfo *);
typedef int (*me_update3_fn)(void *, fmi3Boolean *, fmi3Boolean *, fmi3Boolean *,
                             fmi3Boolean *, fmi3Boolean *, fmi3Float64 *);
typedef int (*me_completed2_fn)(void *, fmi2Boolean, fmi2Boolean *, fmi2Boolean *);
typedef int (*me_completed3_fn)(void *, fmi3Boolean, fmi3Boolean *, fmi3Boolean *);

/* ------------------------------------------------------------------ CVODE (SUNDIALS 7) */
typedef int (*cv_rhs_fn)(double, void *, void *, void *);
typedef int (*cv_root_fn)(double, void *, double *, void *);

#if defined(__APPLE__)
#define COSIM_CC_SHLIB_SUFFIX ".dylib"
#else
#define COSIM_CC_SHLIB_SUFFIX ".so"
#endif

/* the libraries, in the order their dependencies need (resources/sundials/<name>.so) */
static const char *const CV_LIBS[] = {"sundials_core", "sundials_nvecserial",
                                      "sundials_sunmatrixdense", "sundials_sunlinsoldense",
                                      "sundials_cvode"};
#define CV_NLIBS (sizeof CV_LIBS / sizeof CV_LIBS[0])

typedef struct {
    void *dl[CV_NLIBS];
    int (*ctx_create)(int, void **); /* SUNContext_Create(SUN_COMM_NULL = 0, &ctx) */
    int (*ctx_free)(void **);
    void *(*nv_new)(int64_t, void *);
    void (*nv_destroy)(void *);
    double *(*nv_data)(void *);
    void *(*create)(int, void *);
    int (*init)(void *, cv_rhs_fn, double, void *);
    int (*set_user_data)(void *, void *);
    int (*sv_tolerances)(void *, double, void *);
    int (*root_init)(void *, int, cv_root_fn);
    void *(*dense_matrix)(int64_t, int64_t, void *);
    void *(*linsol_dense)(void *, void *, void *);
    int (*set_linear_solver)(void *, void *, void *);
    int (*set_max_step)(void *, double);
    int (*set_max_num_steps)(void *, long);
    int (*set_no_inactive_root_warn)(void *);
    int (*set_stop_time)(void *, double);
    int (*clear_stop_time)(void *);
    int (*cvode)(void *, double, void *, double *, int);
    int (*reinit)(void *, double, void *);
    void (*free_mem)(void **);
    void (*mat_destroy)(void *);
    int (*linsol_free)(void *);
    /* the solver of one instance (created when it leaves Initialization Mode) */
    void *ctx, *y, *abstol, *mem, *A, *LS;
    cosim_me_rhs rhs;
    int stopped;
    size_t n; /* max(1, nx): CVODE needs a state */
} me_cvode;

struct cc_me {
    cc_child *ch;
    /* the child's functions before they were wrapped here, called with inst (FMI 2.0: the
     * fmi2Component; FMI 3.0: the cc_child, container.c's trampolines) */
    void *inst;
    void (*b_free)(void *);
    int (*b_setup)(void *, int, double, double, int, double);
    int (*b_enter)(void *);
    int (*b_exit)(void *);
    int (*b_terminate)(void *);
    int (*b_reset)(void *);
    cosim_fmi2_set_real b_set_real;
    cosim_fmi2_get_real b_get_real;
    int (*b_set_integer)(void *, const unsigned int *, size_t, const int *);
    int (*b_get_integer)(void *, const unsigned int *, size_t, int *);
    int (*b_set_boolean)(void *, const unsigned int *, size_t, const int *);
    int (*b_get_boolean)(void *, const unsigned int *, size_t, int *);
    int (*b_set_string)(void *, const unsigned int *, size_t, const char *const *);
    int (*b_get_string)(void *, const unsigned int *, size_t, const char **);
    int (*b_get_state)(void *, void **);
    int (*b_set_state)(void *, void *);
    int (*b_free_state)(void *, void **);
    /* the model-exchange functions, called with model (fmi2Component / fmi3Instance): FMI 2.0
     * and 3.0 have the same C shapes for these */
    void *model;
    const char *prefix; /* "fmi2" / "fmi3", for the failure lines */
    me_time_fn set_time;
    me_set_vec_fn set_states;
    me_get_vec_fn get_states, get_derivatives, get_indicators;
    me_inst_fn enter_event, enter_ct;
    me_update2_fn update2;       /* FMI 2.0: fmi2NewDiscreteStates */
    me_update3_fn update3;       /* FMI 3.0: fmi3UpdateDiscreteStates */
    me_completed2_fn completed2; /* fmi2CompletedIntegratorStep */
    me_completed3_fn completed3; /* fmi3CompletedIntegratorStep */
    /* the solver: me.py's self.x, self.z (x and z as last set or read) and scratch */
    size_t nx, nz;
    double *x, *z, *x0, *z0, *k1, *k2, *k3, *k4, *xt, *x1, *xm, *xhi;
    int next_defined;
    double next_event; /* the model's next time event (when next_defined) */
    int terminated;
    double last;       /* the time of the termination */
    double start, stop; /* the experiment (fmi2SetupExperiment) */
    /* CVODE: its functions and memory; the bound inputs as last set (me.py _last_inputs) */
    me_cvode *cv;
    int (*get_nominals)(void *, double *, size_t);
    double *last_in;
    size_t n_last;
    int have_last, restart;
};

/* the solver's part of an FMU state */
typedef struct {
    void *fmu; /* the child's own FMU state */
    double *x, *z;
    int next_defined, terminated;
    double next_event, last;
} me_state;

#define MX(c) (((cc_child *)(c))->mx)

/* an FMI call's status: above fmi2Warning, one line naming the call; the status returned
 * (a Discard of a model call is an error: me.py's fmpy raises on it) */
static int failed_call(struct cc_me *m, const char *call, int status, double t)
{
    cc_log(m->ch->owner, 3, m->ch->name, "%s%s returned status %d at t = %.17g s", m->prefix,
           call, status, t);
    return status > 3 ? status : 3;
}

#define CALL(m, expr, name, t)                                                                \
    do {                                                                                      \
        const int s_ = (expr);                                                                \
        if (s_ > 1) {                                                                         \
            return failed_call((m), (name), s_, (t));                                         \
        }                                                                                     \
    } while (0)

/* ------------------------------------------------------------------ model calls (me.py) */
static int read_states(struct cc_me *m, double t)
{
    if (m->nx > 0) {
        CALL(m, m->get_states(m->model, m->x, m->nx), "GetContinuousStates", t);
    }
    return 0;
}

static int write_states(struct cc_me *m, const double *x, double t)
{
    if (m->nx > 0) {
        if (x != m->x) {
            memcpy(m->x, x, m->nx * sizeof *m->x);
        }
        CALL(m, m->set_states(m->model, m->x, m->nx), "SetContinuousStates", t);
    }
    return 0;
}

static int read_indicators(struct cc_me *m, double t)
{
    if (m->nz > 0) {
        CALL(m, m->get_indicators(m->model, m->z, m->nz), "GetEventIndicators", t);
    }
    return 0;
}

static int set_time(struct cc_me *m, double t)
{
    CALL(m, m->set_time(m->model, t), "SetTime", t);
    return 0;
}

/* me.py _f: the derivatives at (t, x) into dx */
static int f(struct cc_me *m, double t, const double *x, double *dx)
{
    int s;
    if ((s = set_time(m, t)) != 0 || (s = write_states(m, x, t)) != 0) {
        return s;
    }
    CALL(m, m->get_derivatives(m->model, dx, m->nx),
         m->prefix[3] == '2' ? "GetDerivatives" : "GetContinuousStateDerivatives", t);
    return 0;
}

/* one update of the event iteration: (needed, terminate, next defined, next time) */
static int update(struct cc_me *m, double t, int *needed, int *terminate, int *defined,
                  double *next)
{
    if (m->prefix[3] == '2') {
        fmi2EventInfo info; /* fresh for each call, as fmpy's newDiscreteStates */
        memset(&info, 0, sizeof info);
        CALL(m, m->update2(m->model, &info), "NewDiscreteStates", t);
        *needed = info.newDiscreteStatesNeeded != 0;
        *terminate = info.terminateSimulation != 0;
        *defined = info.nextEventTimeDefined != 0;
        *next = info.nextEventTime;
    } else {
        fmi3Boolean a = false, b = false, c = false, d = false, e = false;
        fmi3Float64 x = 0.0;
        CALL(m, m->update3(m->model, &a, &b, &c, &d, &e, &x),
             "UpdateDiscreteStates", t);
        *needed = a;
        *terminate = b;
        *defined = e;
        *next = x;
    }
    return 0;
}

/* me.py _event_iteration: Event Mode at t (unless enter is 0), the iteration, the next time
 * event; 2 when the model terminates the simulation */
static int event_iteration(struct cc_me *m, double t, int enter)
{
    const cc_me_spec *spec = &m->ch->me_spec;
    int needed = 0, terminate = 0, defined = 0;
    double next = 0.0;
    size_t i;
    if (enter) {
        CALL(m, m->enter_event(m->model), "EnterEventMode", t);
    }
    for (i = 0; i < spec->max_iterations; i++) {
        int s = update(m, t, &needed, &terminate, &defined, &next);
        if (s != 0) {
            return s;
        }
        if (terminate) {
            m->terminated = 1;
            m->last = t;
            return 2;
        }
        if (!needed) {
            break;
        }
    }
    if (i == spec->max_iterations) {
        cc_log(m->ch->owner, 3, m->ch->name, "event iteration did not converge at t = %.6g s "
               "in %zu iterations (solver.max_iterations)", t, spec->max_iterations);
        return 3;
    }
    m->next_defined = defined;
    m->next_event = next;
    return 0;
}

/* completedIntegratorStep(noSetFMUStatePriorToCurrentPoint = true) */
static int completed(struct cc_me *m, double t, int *event, int *terminate)
{
    if (m->prefix[3] == '2') {
        fmi2Boolean a = 0, b = 0;
        CALL(m, m->completed2(m->model, 1, &a, &b),
             "CompletedIntegratorStep", t);
        *event = a != 0;
        *terminate = b != 0;
    } else {
        fmi3Boolean a = false, b = false;
        CALL(m, m->completed3(m->model, true, &a, &b),
             "CompletedIntegratorStep", t);
        *event = a;
        *terminate = b;
    }
    return 0;
}

/* ------------------------------------------------------------------ the solver (me.py) */
static double eps(double t) { return 1e-12 * fmax(1.0, fabs(t)); }

static int close_to(double a, double b) { return fabs(a - b) <= eps(b); }

/* an indicator changed sign between z0 and z1 (z > 0 to z <= 0 or back) */
static int crossed(const double *z0, const double *z1, size_t nz)
{
    size_t i;
    for (i = 0; i < nz; i++) {
        if ((z0[i] <= 0 && z1[i] > 0) || (z0[i] > 0 && z1[i] <= 0)) {
            return 1;
        }
    }
    return 0;
}

/* me.py _scheme: out = the solver's step of dt from (t, x) with k1 = f(t, x) */
static int scheme(struct cc_me *m, double t, const double *x, double dt, double *out)
{
    const size_t n = m->nx;
    size_t i;
    int s;
    if (n == 0) {
        return 0;
    }
    if (m->ch->me_spec.solver == 'E') {
        for (i = 0; i < n; i++) {
            out[i] = x[i] + dt * m->k1[i];
        }
        return 0;
    }
    {
        const double half = dt / 2, sixth = dt / 6;
        for (i = 0; i < n; i++) {
            m->xt[i] = x[i] + half * m->k1[i];
        }
        if ((s = f(m, t + dt / 2, m->xt, m->k2)) != 0) {
            return s;
        }
        for (i = 0; i < n; i++) {
            m->xt[i] = x[i] + half * m->k2[i];
        }
        if ((s = f(m, t + dt / 2, m->xt, m->k3)) != 0) {
            return s;
        }
        for (i = 0; i < n; i++) {
            m->xt[i] = x[i] + dt * m->k3[i];
        }
        if ((s = f(m, t + dt, m->xt, m->k4)) != 0) {
            return s;
        }
        for (i = 0; i < n; i++) {
            const double sum = m->k1[i] + 2 * m->k2[i] + 2 * m->k3[i] + m->k4[i];
            out[i] = x[i] + sixth * sum;
        }
    }
    return 0;
}

/* me.py _fixed_step: one step from t0 to t1 (the states and indicators left at the end, or at
 * the located state event); *reached the time reached, *event whether a state event */
static int fixed_step(struct cc_me *m, double t0, double t1, double *reached, int *event)
{
    const cc_me_spec *spec = &m->ch->me_spec;
    const double dt = t1 - t0;
    double lo = 0.0, hi = dt;
    int s;
    memcpy(m->x0, m->x, m->nx * sizeof *m->x);
    memcpy(m->z0, m->z, m->nz * sizeof *m->z);
    if (m->nx > 0 && (s = f(m, t0, m->x0, m->k1)) != 0) {
        return s;
    }
    if ((s = scheme(m, t0, m->x0, dt, m->x1)) != 0 || (s = set_time(m, t1)) != 0 ||
        (s = write_states(m, m->x1, t1)) != 0 || (s = read_indicators(m, t1)) != 0) {
        return s;
    }
    *reached = t1;
    *event = 0;
    if (m->nz == 0 || !crossed(m->z0, m->z, m->nz)) {
        return 0;
    }
    *event = 1;
    if (!spec->locate_events || m->nx == 0) {
        return 0;
    }
    memcpy(m->xhi, m->x1, m->nx * sizeof *m->x1); /* no crossing at lo, one at hi */
    while (hi - lo > spec->event_tolerance) {
        const double mid = 0.5 * (lo + hi);
        if ((s = scheme(m, t0, m->x0, mid, m->xm)) != 0 || (s = set_time(m, t0 + mid)) != 0 ||
            (s = write_states(m, m->xm, t0 + mid)) != 0 ||
            (s = read_indicators(m, t0 + mid)) != 0) {
            return s;
        }
        if (crossed(m->z0, m->z, m->nz)) {
            hi = mid;
            memcpy(m->xhi, m->xm, m->nx * sizeof *m->xm);
        } else {
            lo = mid;
        }
    }
    if ((s = set_time(m, t0 + hi)) != 0 || (s = write_states(m, m->xhi, t0 + hi)) != 0 ||
        (s = read_indicators(m, t0 + hi)) != 0) {
        return s;
    }
    *reached = t0 + hi;
    return 0;
}

/* ------------------------------------------------------------------ CVODE (me.py Cvode) */
static int cv_failed(struct cc_me *m, const char *call, int flag)
{
    cc_log(m->ch->owner, 3, m->ch->name, "%s failed with flag %d", call, flag);
    return 3;
}

#define CV_OK(m, expr, name)                                                                  \
    do {                                                                                      \
        const int f_ = (expr);                                                                \
        if (f_ != 0) {                                                                        \
            return cv_failed((m), (name), f_);                                                \
        }                                                                                     \
    } while (0)

static void cv_stop(me_cvode *cv)
{
    if (cv->mem != NULL) {
        cv->free_mem(&cv->mem);
    }
    if (cv->LS != NULL) {
        cv->linsol_free(cv->LS);
    }
    if (cv->A != NULL) {
        cv->mat_destroy(cv->A);
    }
    if (cv->y != NULL) {
        cv->nv_destroy(cv->y);
    }
    if (cv->abstol != NULL) {
        cv->nv_destroy(cv->abstol);
    }
    if (cv->ctx != NULL) {
        cv->ctx_free(&cv->ctx);
    }
    cv->mem = cv->LS = cv->A = cv->y = cv->abstol = cv->ctx = NULL;
}

/* Cvode._load: y = the FMU's states (0 for the dummy state of a model without) */
static void cv_load(struct cc_me *m)
{
    double *y = m->cv->nv_data(m->cv->y);
    size_t i;
    for (i = 0; i < m->cv->n; i++) {
        y[i] = m->nx > 0 ? m->x[i] : 0.0;
    }
}

/* Cvode.__init__ at t0 */
static int cv_start(struct cc_me *m, double t0)
{
    const cc_me_spec *spec = &m->ch->me_spec;
    me_cvode *cv = m->cv;
    double *atol;
    size_t i;
    cv_stop(cv);
    cv->n = m->nx > 0 ? m->nx : 1;
    CV_OK(m, cv->ctx_create(0, &cv->ctx), "SUNContext_Create");
    cv->y = cv->nv_new((int64_t)cv->n, cv->ctx);
    cv->abstol = cv->nv_new((int64_t)cv->n, cv->ctx);
    if (cv->y == NULL || cv->abstol == NULL) {
        return cv_failed(m, "N_VNew_Serial", -1);
    }
    atol = cv->nv_data(cv->abstol);
    if (spec->atol > 0.0) {
        for (i = 0; i < cv->n; i++) {
            atol[i] = spec->atol;
        }
    } else { /* rtol times each state's nominal value, as fmusim and FMPy */
        for (i = 0; i < cv->n; i++) {
            atol[i] = 1.0;
        }
        if (m->nx > 0) {
            CALL(m, m->get_nominals(m->model, atol, m->nx), "GetNominalsOfContinuousStates",
                 t0);
        }
        for (i = 0; i < cv->n; i++) {
            atol[i] *= spec->rtol;
        }
    }
    cv->rhs.instance = m->model;
    cv->rhs.set_time = m->set_time;
    cv->rhs.set_states = m->set_states;
    cv->rhs.get_derivatives = m->get_derivatives;
    cv->rhs.get_indicators = m->get_indicators;
    cv->rhs.nv_data = cv->nv_data;
    cv->rhs.nx = m->nx;
    cv->rhs.nz = m->nz;
    cv->mem = cv->create(2 /* CV_BDF */, cv->ctx);
    if (cv->mem == NULL) {
        return cv_failed(m, "CVodeCreate", -1);
    }
    cv_load(m);
    CV_OK(m, cv->init(cv->mem, cosim_me_f, t0, cv->y), "CVodeInit");
    CV_OK(m, cv->set_user_data(cv->mem, &cv->rhs), "CVodeSetUserData");
    CV_OK(m, cv->sv_tolerances(cv->mem, spec->rtol, cv->abstol), "CVodeSVtolerances");
    CV_OK(m, cv->root_init(cv->mem, (int)m->nz, cosim_me_g), "CVodeRootInit");
    cv->A = cv->dense_matrix((int64_t)cv->n, (int64_t)cv->n, cv->ctx);
    cv->LS = cv->A != NULL ? cv->linsol_dense(cv->y, cv->A, cv->ctx) : NULL;
    if (cv->LS == NULL) {
        return cv_failed(m, "SUNLinSol_Dense", -1);
    }
    CV_OK(m, cv->set_linear_solver(cv->mem, cv->LS, cv->A), "CVodeSetLinearSolver");
    if (spec->max_step > 0.0) {
        CV_OK(m, cv->set_max_step(cv->mem, spec->max_step), "CVodeSetMaxStep");
    }
    CV_OK(m, cv->set_max_num_steps(cv->mem, 100000), "CVodeSetMaxNumSteps");
    CV_OK(m, cv->set_no_inactive_root_warn(cv->mem), "CVodeSetNoInactiveRootWarn");
    cv->stopped = 0;
    return 0;
}

/* Cvode.reset: restart at t from the FMU's states */
static int cv_reset(struct cc_me *m, double t)
{
    cv_load(m);
    CV_OK(m, m->cv->reinit(m->cv->mem, t, m->cv->y), "CVodeReInit");
    return 0;
}

/* Cvode.step: from t to t_next or the first root before (exact: not past t_next, a time
 * event); the FMU left at the time reached with CVODE's states */
static int cv_step(struct cc_me *m, double t, double t_next, int exact, double *reached,
                   int *root)
{
    me_cvode *cv = m->cv;
    double tret = 0.0;
    int flag, s;
    *reached = t;
    *root = 0;
    if (t_next <= t) {
        return 0;
    }
    if (exact) {
        cv->set_stop_time(cv->mem, t_next);
        cv->stopped = 1;
    } else if (cv->stopped) {
        cv->clear_stop_time(cv->mem);
        cv->stopped = 0;
    }
    cv->rhs.failure = 0;
    flag = cv->cvode(cv->mem, t_next, cv->y, &tret, 1 /* CV_NORMAL */);
    if (flag < 0) {
        const cosim_me_rhs *r = &cv->rhs;
        if (r->failure == 2) {
            cc_log(m->ch->owner, 3, m->ch->name, "CVODE failed (flag %d) between t = %.6g and "
                   "%.6g s: the derivative of state %s is not finite at t = %.6g s", flag, t,
                   t_next, m->ch->me_spec.state_names[r->bad_state], r->bad_time);
        } else if (r->failure == 1) {
            cc_log(m->ch->owner, 3, m->ch->name, "CVODE failed (flag %d) between t = %.6g and "
                   "%.6g s: an FMI call of the right-hand side returned status %d", flag, t,
                   t_next, r->fmi_status);
        } else {
            cc_log(m->ch->owner, 3, m->ch->name, "CVODE failed (flag %d) between t = %.6g and "
                   "%.6g s", flag, t, t_next);
        }
        return r->failure == 1 && r->fmi_status > 3 ? r->fmi_status : 3;
    }
    s = m->set_time(m->model, tret);
    if (m->nx > 0) {
        int s2;
        memcpy(m->x, cv->nv_data(cv->y), m->nx * sizeof *m->x);
        s2 = m->set_states(m->model, m->x, m->nx);
        s = s2 > s ? s2 : s;
    }
    if (s > 1) {
        return failed_call(m, "SetTime", s, tret);
    }
    *reached = tret;
    *root = flag == 2; /* CV_ROOT_RETURN */
    return *root ? read_indicators(m, tret) : 0;
}

static void *cv_sym(const me_cvode *cv, const char *name)
{
    size_t i;
    for (i = CV_NLIBS; i-- > 0;) {
        void *p = dlsym(cv->dl[i], name);
        if (p != NULL) {
            return p;
        }
    }
    return NULL;
}

/* the libraries and their functions: 0, or -1 logged */
static int cv_open(cc_container *cc, cc_child *ch, me_cvode *cv)
{
    static const char *const names[] = {
        "SUNContext_Create", "SUNContext_Free", "N_VNew_Serial", "N_VDestroy",
        "N_VGetArrayPointer", "CVodeCreate", "CVodeInit", "CVodeSetUserData",
        "CVodeSVtolerances", "CVodeRootInit", "SUNDenseMatrix", "SUNLinSol_Dense",
        "CVodeSetLinearSolver", "CVodeSetMaxStep", "CVodeSetMaxNumSteps",
        "CVodeSetNoInactiveRootWarn", "CVodeSetStopTime", "CVodeClearStopTime", "CVode",
        "CVodeReInit", "CVodeFree", "SUNMatDestroy", "SUNLinSolFree"};
    void **fields[sizeof names / sizeof names[0]];
    size_t i;
    fields[0] = (void **)(void *)&cv->ctx_create;
    fields[1] = (void **)(void *)&cv->ctx_free;
    fields[2] = (void **)(void *)&cv->nv_new;
    fields[3] = (void **)(void *)&cv->nv_destroy;
    fields[4] = (void **)(void *)&cv->nv_data;
    fields[5] = (void **)(void *)&cv->create;
    fields[6] = (void **)(void *)&cv->init;
    fields[7] = (void **)(void *)&cv->set_user_data;
    fields[8] = (void **)(void *)&cv->sv_tolerances;
    fields[9] = (void **)(void *)&cv->root_init;
    fields[10] = (void **)(void *)&cv->dense_matrix;
    fields[11] = (void **)(void *)&cv->linsol_dense;
    fields[12] = (void **)(void *)&cv->set_linear_solver;
    fields[13] = (void **)(void *)&cv->set_max_step;
    fields[14] = (void **)(void *)&cv->set_max_num_steps;
    fields[15] = (void **)(void *)&cv->set_no_inactive_root_warn;
    fields[16] = (void **)(void *)&cv->set_stop_time;
    fields[17] = (void **)(void *)&cv->clear_stop_time;
    fields[18] = (void **)(void *)&cv->cvode;
    fields[19] = (void **)(void *)&cv->reinit;
    fields[20] = (void **)(void *)&cv->free_mem;
    fields[21] = (void **)(void *)&cv->mat_destroy;
    fields[22] = (void **)(void *)&cv->linsol_free;
    for (i = 0; i < CV_NLIBS; i++) {
        char path[4096];
        snprintf(path, sizeof path, "%ssundials/%s%s", cc->resources, CV_LIBS[i],
                 COSIM_CC_SHLIB_SUFFIX);
        cv->dl[i] = dlopen(path, RTLD_NOW | RTLD_LOCAL);
        if (cv->dl[i] == NULL) {
            cc_log(cc, 3, ch->name, "cannot load CVODE (%s): %s", path, dlerror());
            return -1;
        }
    }
    for (i = 0; i < sizeof names / sizeof names[0]; i++) {
        *fields[i] = cv_sym(cv, names[i]);
        if (*fields[i] == NULL) {
            cc_log(cc, 3, ch->name, "the SUNDIALS libraries have no %s", names[i]);
            return -1;
        }
    }
    return 0;
}

static void cv_close(me_cvode *cv)
{
    size_t i;
    if (cv == NULL) {
        return;
    }
    cv_stop(cv);
    for (i = CV_NLIBS; i-- > 0;) {
        if (cv->dl[i] != NULL) {
            dlclose(cv->dl[i]);
        }
    }
    free(cv);
}

/* me.py _point_after: the communication point after t (start + (k + 1) h as the master
 * computes it, the stop time for the last step) */
static double point_after(const struct cc_me *m, double t, double h)
{
    const double end = t + h, tol = 1e-12 * fmax(1.0, fabs(end));
    double grid;
    if (fabs(end - m->stop) <= tol) {
        return m->stop;
    }
    grid = m->start + (nearbyint((t - m->start) / h) + 1) * h;
    return fabs(grid - end) <= tol ? grid : end;
}

/* me.py _advance: from t to the point after it, the inputs set */
static int advance(struct cc_me *m, double t, double h)
{
    const cc_me_spec *spec = &m->ch->me_spec;
    const double t_end = point_after(m, t, h), sub = h / (double)spec->substeps;
    double now = t;
    size_t events = 0, j = 0, i;
    int s;
    if (m->cv != NULL && m->restart) { /* an input changed: CVODE restarted here */
        m->restart = 0;
        if ((s = read_states(m, now)) != 0 || (s = cv_reset(m, now)) != 0) {
            return s;
        }
    }
    while (now < t_end && !close_to(now, t_end)) {
        double stop = t_end, reached = now;
        int timed, state_event = 0, step_event = 0, terminate = 0, time_event;
        if (m->cv == NULL) {
            while (j < spec->substeps && t + (double)(j + 1) * sub <= now + eps(now)) {
                j++;
            }
            stop = j + 1 < spec->substeps ? t + (double)(j + 1) * sub : t_end;
        }
        timed = m->next_defined && m->next_event <= stop + eps(stop);
        if (timed) {
            stop = now > m->next_event ? now : m->next_event; /* max(next_event, now) */
        }
        if (m->cv != NULL) { /* its right-hand side checks the derivatives (me_rhs.c) */
            if ((s = cv_step(m, now, stop, timed, &reached, &state_event)) != 0) {
                return s;
            }
        } else if ((s = fixed_step(m, now, stop, &reached, &state_event)) != 0) {
            return s;
        }
        now = reached;
        for (i = 0; i < m->nx && m->cv == NULL; i++) {
            if (!isfinite(m->x[i])) {
                cc_log(m->ch->owner, 3, m->ch->name, "state %s is %g at t = %.6g s "
                       "(non-finite)", spec->state_names[i], m->x[i], now);
                return 3;
            }
        }
        if (spec->needs_completed) {
            if ((s = completed(m, now, &step_event, &terminate)) != 0) {
                return s;
            }
            if (terminate) {
                m->terminated = 1;
                m->last = now;
                return 2;
            }
        }
        time_event = timed && close_to(now, m->next_event);
        if (time_event || state_event || step_event) {
            if (++events > spec->max_events) {
                cc_log(m->ch->owner, 3, m->ch->name, "chattering: more than %zu events in the "
                       "communication step from t = %.6g s (the last at t = %.9g s; "
                       "solver.max_events)", spec->max_events, t, now);
                return 3;
            }
            if ((s = event_iteration(m, now, 1)) != 0) {
                return s;
            }
            CALL(m, m->enter_ct(m->model), "EnterContinuousTimeMode", now);
            if ((s = read_states(m, now)) != 0 || (s = read_indicators(m, now)) != 0 ||
                (m->cv != NULL && (s = cv_reset(m, now)) != 0)) {
                return s;
            }
        }
    }
    if (now != t_end) {
        return set_time(m, t_end);
    }
    return 0;
}

/* ------------------------------------------------------------------ the fmi2-shaped calls */
static void m_free(void *c) { MX(c)->b_free(MX(c)->inst); }

static int m_setup(void *c, int tol_defined, double tol, double start, int stop_defined,
                   double stop)
{
    struct cc_me *m = MX(c);
    m->start = start;
    m->stop = stop;
    return m->b_setup(m->inst, tol_defined, tol, start, stop_defined, stop);
}

static int m_enter(void *c) { return MX(c)->b_enter(MX(c)->inst); }

/* me.py _exit_initialization */
static int m_exit(void *c)
{
    struct cc_me *m = MX(c);
    int s = m->b_exit(m->inst);
    if (s > 1) {
        return s;
    }
    m->terminated = 0;
    m->next_defined = 0;
    if ((s = event_iteration(m, m->start, 0)) != 0) {
        if (s == 2) {
            cc_log(m->ch->owner, 3, m->ch->name, "the model terminated the simulation in its "
                   "initial event iteration at t = %.17g s", m->start);
        }
        return 3;
    }
    CALL(m, m->enter_ct(m->model), "EnterContinuousTimeMode", m->start);
    if ((s = read_states(m, m->start)) != 0 || (s = read_indicators(m, m->start)) != 0) {
        return s;
    }
    m->restart = 0;
    return m->cv != NULL ? cv_start(m, m->start) : 0;
}

static int m_terminate(void *c) { return MX(c)->b_terminate(MX(c)->inst); }

static int m_reset(void *c)
{
    struct cc_me *m = MX(c);
    m->terminated = 0;
    m->next_defined = 0;
    m->have_last = m->restart = 0;
    if (m->cv != NULL) {
        cv_stop(m->cv);
    }
    return m->b_reset(m->inst);
}

/* the bound inputs (vr: the child's own array of them) as me.py's set_inputs keeps them:
 * CVODE restarts at the next step where one of them changed */
static void note_inputs(struct cc_me *m, size_t n, const double *v)
{
    size_t i, common = n < m->n_last ? n : m->n_last;
    int differs = 0;
    for (i = 0; i < common; i++) {
        differs |= !(v[i] == m->last_in[i]);
    }
    if (differs && m->cv != NULL && m->cv->mem != NULL) {
        m->restart = m->have_last;
    }
    memcpy(m->last_in, v, n * sizeof *v);
    if (n > m->n_last) {
        m->n_last = n;
    }
    m->have_last = 1;
}

static int m_set_real(void *c, const unsigned int *vr, size_t n, const double *v)
{
    struct cc_me *m = MX(c);
    if (m->last_in != NULL && vr == m->ch->in_vr && n <= m->ch->n_in) {
        note_inputs(m, n, v);
    }
    return m->b_set_real(m->inst, vr, n, v);
}
static int m_get_real(void *c, const unsigned int *vr, size_t n, double *v)
{
    return MX(c)->b_get_real(MX(c)->inst, vr, n, v);
}
static int m_set_integer(void *c, const unsigned int *vr, size_t n, const int *v)
{
    return MX(c)->b_set_integer(MX(c)->inst, vr, n, v);
}
static int m_get_integer(void *c, const unsigned int *vr, size_t n, int *v)
{
    return MX(c)->b_get_integer(MX(c)->inst, vr, n, v);
}
static int m_set_boolean(void *c, const unsigned int *vr, size_t n, const int *v)
{
    return MX(c)->b_set_boolean(MX(c)->inst, vr, n, v);
}
static int m_get_boolean(void *c, const unsigned int *vr, size_t n, int *v)
{
    return MX(c)->b_get_boolean(MX(c)->inst, vr, n, v);
}
static int m_set_string(void *c, const unsigned int *vr, size_t n, const char *const *v)
{
    return MX(c)->b_set_string(MX(c)->inst, vr, n, v);
}
static int m_get_string(void *c, const unsigned int *vr, size_t n, const char **v)
{
    return MX(c)->b_get_string(MX(c)->inst, vr, n, v);
}

/* the step of the master loop: 0, 2 (terminated: fmi2Discard, then fmi2Terminated) or an
 * error status (logged) */
static int m_do_step(void *c, double t, double h, int no_set_prior)
{
    struct cc_me *m = MX(c);
    (void)no_set_prior;
    if (m->terminated) {
        return 2;
    }
    return advance(m, t, h);
}

static int m_get_boolean_status(void *c, int kind, int *v)
{
    if (kind != 3) { /* fmi2Terminated */
        return 3;
    }
    *v = MX(c)->terminated;
    return 0;
}

static int m_get_real_status(void *c, int kind, double *v)
{
    if (kind != 2) { /* fmi2LastSuccessfulTime */
        return 3;
    }
    *v = MX(c)->last;
    return 0;
}

static void drop(me_state *st)
{
    if (st != NULL) {
        free(st->x);
        free(st->z);
        free(st);
    }
}

static int m_get_state(void *c, void **state)
{
    struct cc_me *m = MX(c);
    me_state *st = *state;
    int s;
    if (m->cv != NULL) {
        cc_log(m->ch->owner, 3, m->ch->name, "CVODE's memory is not part of an FMU state");
        return 3;
    }
    if (st == NULL) {
        st = calloc(1, sizeof *st);
        if (st == NULL || (st->x = calloc(m->nx + 1, sizeof *st->x)) == NULL ||
            (st->z = calloc(m->nz + 1, sizeof *st->z)) == NULL) {
            drop(st);
            return 3;
        }
    }
    if ((s = m->b_get_state(m->inst, &st->fmu)) > 1) {
        if (*state == NULL) {
            drop(st);
        }
        return s;
    }
    memcpy(st->x, m->x, m->nx * sizeof *m->x);
    memcpy(st->z, m->z, m->nz * sizeof *m->z);
    st->next_defined = m->next_defined;
    st->next_event = m->next_event;
    st->terminated = m->terminated;
    st->last = m->last;
    *state = st;
    return s;
}

static int m_set_state(void *c, void *state)
{
    struct cc_me *m = MX(c);
    me_state *st = state;
    int s;
    if (st == NULL) {
        return 3;
    }
    if ((s = m->b_set_state(m->inst, st->fmu)) > 1) {
        return s;
    }
    memcpy(m->x, st->x, m->nx * sizeof *m->x);
    memcpy(m->z, st->z, m->nz * sizeof *m->z);
    m->next_defined = st->next_defined;
    m->next_event = st->next_event;
    m->terminated = st->terminated;
    m->last = st->last;
    return s;
}

static int m_free_state(void *c, void **state)
{
    struct cc_me *m = MX(c);
    me_state *st = state != NULL ? *state : NULL;
    int s = 0;
    if (st == NULL) {
        return 0;
    }
    if (st->fmu != NULL) {
        s = m->b_free_state(m->inst, &st->fmu);
    }
    drop(st);
    *state = NULL;
    return s;
}

/* ------------------------------------------------------------------ loading */
static void *sym(cc_container *cc, cc_child *ch, const char *prefix, const char *name,
                 int *bad)
{
    char full[64];
    void *p;
    snprintf(full, sizeof full, "%s%s", prefix, name);
    p = dlsym(ch->dl, full);
    if (p == NULL && !*bad) {
        cc_log(cc, 3, ch->name, "the FMU's binary has no %s", full);
        *bad = 1;
    }
    return p;
}

#define FN(type, p) (*(type *)(void *)&(p))

int cc_me_load(cc_container *cc, cc_child *ch)
{
    const cc_me_spec *spec = &ch->me_spec;
    const int v3 = ch->version == 3;
    const char *prefix = v3 ? "fmi3" : "fmi2";
    struct cc_me *m = calloc(1, sizeof *m);
    size_t n = spec->nx + 1, nz = spec->nz + 1;
    int bad = 0;
    if (m == NULL) {
        return -1;
    }
    ch->mx = m;
    m->ch = ch;
    m->prefix = prefix;
    m->nx = spec->nx;
    m->nz = spec->nz;
    m->inst = ch->c; /* FMI 2.0: the fmi2Component; FMI 3.0: ch (its trampolines) */
    m->model = v3 ? ch->c3 : ch->c;
    FN(void *, m->set_time) = sym(cc, ch, prefix, "SetTime", &bad);
    FN(void *, m->set_states) = sym(cc, ch, prefix, "SetContinuousStates", &bad);
    FN(void *, m->get_states) = sym(cc, ch, prefix, "GetContinuousStates", &bad);
    FN(void *, m->get_derivatives) =
        sym(cc, ch, prefix, v3 ? "GetContinuousStateDerivatives" : "GetDerivatives", &bad);
    FN(void *, m->get_indicators) = sym(cc, ch, prefix, "GetEventIndicators", &bad);
    FN(void *, m->enter_event) = sym(cc, ch, prefix, "EnterEventMode", &bad);
    FN(void *, m->enter_ct) = sym(cc, ch, prefix, "EnterContinuousTimeMode", &bad);
    if (v3) {
        FN(void *, m->update3) = sym(cc, ch, prefix, "UpdateDiscreteStates", &bad);
        FN(void *, m->completed3) = sym(cc, ch, prefix, "CompletedIntegratorStep", &bad);
    } else {
        FN(void *, m->update2) = sym(cc, ch, prefix, "NewDiscreteStates", &bad);
        FN(void *, m->completed2) = sym(cc, ch, prefix, "CompletedIntegratorStep", &bad);
    }
    m->x = calloc(n, sizeof(double));
    m->x0 = calloc(n, sizeof(double));
    m->k1 = calloc(n, sizeof(double));
    m->k2 = calloc(n, sizeof(double));
    m->k3 = calloc(n, sizeof(double));
    m->k4 = calloc(n, sizeof(double));
    m->xt = calloc(n, sizeof(double));
    m->x1 = calloc(n, sizeof(double));
    m->xm = calloc(n, sizeof(double));
    m->xhi = calloc(n, sizeof(double));
    m->z = calloc(nz, sizeof(double));
    m->z0 = calloc(nz, sizeof(double));
    if (spec->solver == 'C' && !bad) {
        FN(void *, m->get_nominals) = sym(cc, ch, prefix, "GetNominalsOfContinuousStates", &bad);
        m->last_in = calloc(ch->n_in + 1, sizeof(double));
        m->cv = calloc(1, sizeof *m->cv);
        if (m->last_in == NULL || m->cv == NULL || cv_open(cc, ch, m->cv) != 0) {
            bad = 1;
        }
    }
    if (bad || !m->x || !m->x0 || !m->k1 || !m->k2 || !m->k3 || !m->k4 || !m->xt || !m->x1 ||
        !m->xm || !m->xhi || !m->z || !m->z0) {
        return -1; /* cc_free frees the instance with the child's own function, then m */
    }
    m->b_free = ch->free_instance;
    m->b_setup = ch->setup;
    m->b_enter = ch->enter_init;
    m->b_exit = ch->exit_init;
    m->b_terminate = ch->terminate;
    m->b_reset = ch->reset;
    m->b_set_real = ch->set_real;
    m->b_get_real = ch->get_real;
    m->b_set_integer = ch->set_integer;
    m->b_get_integer = ch->get_integer;
    m->b_set_boolean = ch->set_boolean;
    m->b_get_boolean = ch->get_boolean;
    m->b_set_string = ch->set_string;
    m->b_get_string = ch->get_string;
    m->b_get_state = ch->get_state;
    m->b_set_state = ch->set_state;
    m->b_free_state = ch->free_state;
    ch->free_instance = m_free;
    ch->setup = m_setup;
    ch->enter_init = m_enter;
    ch->exit_init = m_exit;
    ch->terminate = m_terminate;
    ch->reset = m_reset;
    ch->set_real = m_set_real;
    ch->get_real = m_get_real;
    ch->set_integer = m_set_integer;
    ch->get_integer = m_get_integer;
    ch->set_boolean = m_set_boolean;
    ch->get_boolean = m_get_boolean;
    ch->set_string = m_set_string;
    ch->get_string = m_get_string;
    ch->do_step = m_do_step;
    ch->get_boolean_status = m_get_boolean_status;
    ch->get_real_status = m_get_real_status;
    ch->get_state = m_get_state;
    ch->set_state = m_set_state;
    ch->free_state = m_free_state;
    ch->c = ch;
    return 0;
}

void cc_me_free(cc_child *ch)
{
    struct cc_me *m = ch->mx;
    if (m == NULL) {
        return;
    }
    free(m->x);
    free(m->x0);
    free(m->k1);
    free(m->k2);
    free(m->k3);
    free(m->k4);
    free(m->xt);
    free(m->x1);
    free(m->xm);
    free(m->xhi);
    free(m->z);
    free(m->z0);
    free(m->last_in);
    cv_close(m->cv);
    free(m);
    ch->mx = NULL;
}
