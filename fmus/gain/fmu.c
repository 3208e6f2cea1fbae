/* The gain FMU: gain.c behind the shared FMI 2.0 layer (fmus/fmi2/).
 *
 * One communication step is one gain_step: y = k u + offset with the input held; after the
 * initialisation y is computed from the input's value then. */
#include "../fmi2/cosim_fmu.h"
#include "gain.h"

static int init(void *m, double start_time, const cosim_fmu_env *env)
{
    gain_model *g = (gain_model *)m;
    gain_params p = g->p;
    (void)start_time;
    (void)env;
    return gain_init(g, &p);
}

static void initialized(void *m)
{
    gain_outputs_update((gain_model *)m);
}

static int step(void *m, double t, double dt)
{
    (void)t;
    return gain_step((gain_model *)m, dt);
}

static const cosim_fmu_model MODEL = {
    "gain",
    "Gain y = k u + offset: one input, one output, no state (the floor of an FMU step), C99",
    0.0, 1.0, 1e-3,
    sizeof(gain_model), offsetof(gain_model, error),
    gain_variables, init, initialized, step, NULL, NULL, NULL,
    NULL, /* co-simulation only */
};

const cosim_fmu_model *cosim_fmu_gain(void)
{
    return &MODEL;
}
