/* The controller FMU: controller.c behind the shared FMI 2.0 layer (fmus/fmi2/).
 *
 * Parameters: the gains and the controller's model of the airframe (the same names as the
 * multirotor_body FMU). The controller feeds its inputs straight through: a communication
 * step computes the outputs for the inputs held (the reference and the body state) and then
 * advances the error integral, so the outputs after a step belong to that step's inputs. */
#include "../fmi2/cosim_fmu.h"
#include "controller.h"

static int init(void *m, double start_time, const cosim_fmu_env *env)
{
    ctrl_controller *c = (ctrl_controller *)m;
    ctrl_params p = c->p;
    mr_airframe af = c->p_af;
    (void)start_time;
    (void)env;
    return ctrl_init(c, &p, &af);
}

static int step(void *m, double t, double dt)
{
    (void)t;
    return ctrl_step((ctrl_controller *)m, dt);
}

static const cosim_fmu_model MODEL = {
    "controller",
    "Geometric SE(3) tracking controller with flatness feed-forward and mixer, C99",
    0.0, 1.0, 1e-3,
    sizeof(ctrl_controller), offsetof(ctrl_controller, error),
    ctrl_variables, init, NULL, step, NULL, NULL, NULL,
};

const cosim_fmu_model *cosim_fmu_controller(void)
{
    return &MODEL;
}
