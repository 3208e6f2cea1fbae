/* The crane FMU: crane.c behind the shared FMI 2.0 layer (fmus/fmi2/).
 *
 * One communication step is one crane_step (RK4 sub-steps of at most max_substep) with the
 * inputs held; the outputs (drive forces, accelerations) are then updated for the state and
 * the held inputs, as after the initialisation. */
#include "../fmi2/cosim_fmu.h"
#include "crane.h"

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

static const cosim_fmu_model MODEL = {
    "crane",
    "Nonlinear 3D overhead crane, INTECO 3D crane defaults, C99",
    0.0, 5.0, 1e-3,
    sizeof(crane_model), offsetof(crane_model, error),
    crane_variables, init, initialized, step, NULL, NULL, NULL,
};

const cosim_fmu_model *cosim_fmu_crane(void)
{
    return &MODEL;
}
