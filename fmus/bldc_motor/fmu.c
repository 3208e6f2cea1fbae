/* The bldc_motor FMU: bldc_motor.c behind the shared FMI 2.0 layer (fmus/fmi2/).
 *
 * Parameters, inputs and outputs are the rows of the model's variable table (bldc_motor.c);
 * the communication step is one bldc_step (exponential Rosenbrock sub-steps, ESC ticks on
 * their own clock) with the inputs held. */
#include "../fmi2/cosim_fmu.h"
#include "bldc_motor.h"

static int init(void *m, double start_time, const cosim_fmu_env *env)
{
    bldc_motor *mo = (bldc_motor *)m;
    bldc_params p = mo->p;
    (void)start_time;
    (void)env;
    return bldc_init(mo, &p);
}

static int step(void *m, double t, double dt)
{
    (void)t;
    return bldc_step((bldc_motor *)m, dt);
}

static const cosim_fmu_model MODEL = {
    "bldc_motor",
    "BLDC motor + propeller + ESC speed loop (the paper's eqs. 3-11), C99",
    0.0, 0.5, 1e-3,
    sizeof(bldc_motor), offsetof(bldc_motor, error),
    bldc_variables, init, NULL, step, NULL, NULL, NULL,
    NULL, /* co-simulation only (no model exchange yet: the ESC is a sampled loop) */
};

const cosim_fmu_model *cosim_fmu_bldc_motor(void)
{
    return &MODEL;
}
