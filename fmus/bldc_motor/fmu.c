/* The bldc_motor FMU: bldc_motor.c behind the shared FMI 2.0 layer (fmus/fmi2/).
 *
 * Parameters, inputs and outputs are the rows of the model's variable table (bldc_motor.c).
 *
 * Co-simulation: the communication step is one bldc_step (exponential Rosenbrock sub-steps,
 * ESC ticks on their own clock) with the inputs held.
 *
 * Model exchange: three continuous states x = (i, w, E) [A, rad/s, J] (the outputs current,
 * omega, energy), their derivatives from bldc_rates (the right-hand side every sub-step of
 * the step integrates: L_e di/dt = v - R_e i - K_b w, (J_M + J_R) dw/dt = K_tau i - gamma_M w
 * - K_d w|w|) and dE/dt = v i [W], under the applied voltage v. In mode 1 the ESC is the
 * sampled controller of the step: its ticks, at start + k / esc_rate, are time events (the
 * event hook runs esc_tick there: PI + feed-forward on the speed sampled at the tick,
 * saturation, anti-windup) and v is held between them, so both interfaces apply the same
 * voltages over the same intervals. The saturation acts only at the ticks and w|w| has a
 * continuous derivative: no state events (no event indicator). In mode 0 v is the voltage
 * input (no events); power and applied_voltage then feed it through.
 *
 * Faults (the tunable parameters efficiency, winding_open, rotor_stuck, esc_cutoff;
 * bldc_motor.c): set in event mode, their jumps (an open winding: i = 0, a stuck rotor:
 * w = 0) are made by the event hook (fmi2NewDiscreteStates: valuesOfContinuousStatesChanged),
 * in co-simulation at the start of the next step; the derivatives are those of the faulted
 * equations; an ESC cut-off applies 0 V from the next ESC tick (mode 1) or at once (mode 0). */
#include "../fmi2/cosim_fmu.h"
#include "bldc_motor.h"

#include <math.h>

static int init(void *m, double start_time, const cosim_fmu_env *env)
{
    bldc_motor *mo = (bldc_motor *)m;
    bldc_params p = mo->p;
    (void)env;
    if (bldc_init(mo, &p) != 0) {
        return -1;
    }
    mo->esc_start = start_time; /* the ESC's first tick (model exchange) */
    return 0;
}

static int step(void *m, double t, double dt)
{
    (void)t;
    return bldc_step((bldc_motor *)m, dt);
}

/* ------------------------------------------------------------------ model exchange */

/* the rows of bldc_motor.c's table holding the states: current, omega, energy */
static const unsigned STATE_VR[3] = {20 /* current */, 19 /* omega */, 23 /* energy */};
static const char *const DER_UNIT[3] = {"A/s", "rad/s2", "W"};
/* power, applied_voltage: the voltage input's (mode 0) */
static const unsigned DIRECT_VR[2] = {22, 24};

static void get_states(const void *m, double *x)
{
    const bldc_motor *mo = (const bldc_motor *)m;
    x[0] = mo->current;
    x[1] = mo->omega;
    x[2] = mo->energy;
}

static void set_states(void *m, const double *x)
{
    bldc_motor *mo = (bldc_motor *)m;
    mo->current = x[0];
    mo->omega = x[1];
    mo->energy = x[2];
}

static void derivatives(const void *m, double t, double *dx)
{
    (void)t;
    bldc_me_derivatives((const bldc_motor *)m, dx);
}

static int event(void *m, double t, int *values_changed, int *terminate, double *next_time)
{
    int jumped = bldc_apply_faults((bldc_motor *)m); /* a fault set at this event */
    *values_changed = jumped > 0, *terminate = 0, *next_time = INFINITY;
    if (jumped < 0) {
        return -1;
    }
    return bldc_me_event((bldc_motor *)m, t, next_time);
}

static void outputs(void *m, double t)
{
    (void)t;
    bldc_me_outputs((bldc_motor *)m);
}

static const cosim_fmu_me ME = {
    3, STATE_VR, DER_UNIT,
    0, NULL, NULL, NULL,
    2, DIRECT_VR,
    get_states, set_states, derivatives, NULL, event, outputs, NULL,
};

static const cosim_fmu_model MODEL = {
    "bldc_motor",
    "BLDC motor + propeller + ESC speed loop (the paper's eqs. 3-11), C99",
    0.0, 0.5, 1e-3,
    sizeof(bldc_motor), offsetof(bldc_motor, error),
    bldc_variables, init, NULL, step, NULL, NULL, NULL,
    &ME,
};

const cosim_fmu_model *cosim_fmu_bldc_motor(void)
{
    return &MODEL;
}
