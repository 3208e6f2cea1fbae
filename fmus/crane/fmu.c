/* The crane FMU: crane.c behind the shared FMI 2.0 layer (fmus/fmi2/).
 *
 * Co-simulation: one communication step is one crane_step (RK4 sub-steps of at most
 * max_substep) with the inputs held; the outputs (drive forces, accelerations) are then
 * updated for the state and the held inputs, as after the initialisation.
 *
 * Model exchange: the ten states of crane_step, x = (X, X', Y, Y', R, R', alpha, alpha',
 * beta, beta') [m, m/s, m, m/s, m, m/s, rad, rad/s, rad, rad/s] (the outputs x_rail, vx_rail,
 * y_cart, vy_cart, length, length_dot, alpha, alpha_dot, beta, beta_dot), their derivatives
 * from crane_derivatives (the right-hand side RK4 integrates in the step: the same equations,
 * crane.c), and one event indicator, R - length_min [m]: where the cable reaches its shortest
 * admissible length the simulation fails, as a co-simulation step does. The drive forces and
 * accelerations (force_x, force_y, ax_rail, ay_cart) feed the inputs through.
 *
 * payload_mass is tunable (crane.c): set between communication steps or at an event, it is
 * checked there and changes the drive forces and the energy from then on. */
#include "../fmi2/cosim_fmu.h"
#include "crane.h"

#include <math.h>

static int init(void *m, double start_time, const cosim_fmu_env *env)
{
    crane_model *c = (crane_model *)m;
    crane_params p = c->p;
    (void)start_time;
    (void)env;
    return crane_init(c, &p);
}

static void initialized(void *m)
{
    crane_outputs_update((crane_model *)m);
}

static int step(void *m, double t, double dt)
{
    crane_model *c = (crane_model *)m;
    (void)t;
    if (crane_step(c, dt) != 0) {
        return -1;
    }
    crane_outputs_update(c);
    return 0;
}

/* ------------------------------------------------------------------ model exchange */

/* the rows of crane.c's table holding the states, in the order of c->s */
static const unsigned STATE_VR[CRANE_N_STATE] = {
    21 /* x_rail */, 22 /* vx_rail */, 23 /* y_cart */, 24 /* vy_cart */, 25 /* length */,
    34 /* length_dot */, 26 /* alpha */, 28 /* alpha_dot */, 27 /* beta */, 29 /* beta_dot */};
static const char *const DER_UNIT[CRANE_N_STATE] = {"m/s", "m/s2", "m/s", "m/s2", "m/s",
                                                    "m/s2", "rad/s", "rad/s2", "rad/s",
                                                    "rad/s2"};
static const char *const IND_NAME[1] = {"length_margin"};
static const char *const IND_UNIT[1] = {"m"};
static const char *const IND_DESC[1] = {
    "event indicator: cable length above length_min (R - length_min; at 0 the simulation "
    "fails, as a co-simulation step does)"};
/* force_x, force_y, ax_rail, ay_cart: the drive forces and accelerations of the inputs */
static const unsigned DIRECT_VR[4] = {35, 36, 37, 38};

static void get_states(const void *m, double *x)
{
    const crane_model *c = (const crane_model *)m;
    int i;
    for (i = 0; i < CRANE_N_STATE; i++) {
        x[i] = c->s[i];
    }
}

static void set_states(void *m, const double *x)
{
    crane_model *c = (crane_model *)m;
    int i;
    for (i = 0; i < CRANE_N_STATE; i++) {
        c->s[i] = x[i];
    }
}

static void derivatives(const void *m, double t, double *dx)
{
    const crane_model *c = (const crane_model *)m;
    (void)t;
    crane_derivatives(c, c->s, dx);
}

static void indicators(const void *m, double t, double *z)
{
    const crane_model *c = (const crane_model *)m;
    (void)t;
    z[0] = c->s[4] - c->p.length_min; /* [m] */
}

static int event(void *m, double t, int *values_changed, int *terminate, double *next_time)
{
    crane_model *c = (crane_model *)m;
    (void)t;
    *values_changed = 0, *terminate = 0, *next_time = INFINITY;
    if (cosim_check_positive(c->error, sizeof c->error, "payload_mass", c->p.payload_mass)) {
        return -1; /* tunable: a value set at this event, checked as crane_step does */
    }
    if (c->s[4] < c->p.length_min) { /* the condition and message of crane_step */
        char b[40];
        return cosim_fail(c->error, sizeof c->error,
                          "crane: cable length %.4g m fell below length_min=%s m", c->s[4],
                          cosim_repr(c->p.length_min, b, sizeof b));
    }
    return 0;
}

static void outputs(void *m, double t)
{
    (void)t;
    crane_outputs_update((crane_model *)m);
}

static const cosim_fmu_me ME = {
    CRANE_N_STATE, STATE_VR, DER_UNIT,
    1, IND_NAME, IND_UNIT, IND_DESC,
    4, DIRECT_VR,
    get_states, set_states, derivatives, indicators, event, outputs, NULL,
};

static const cosim_fmu_model MODEL = {
    "crane",
    "Nonlinear 3D overhead crane, INTECO 3D crane defaults, C99",
    0.0, 5.0, 1e-3,
    sizeof(crane_model), offsetof(crane_model, error),
    crane_variables, init, initialized, step, NULL, NULL, NULL, &ME,
};

const cosim_fmu_model *cosim_fmu_crane(void)
{
    return &MODEL;
}
