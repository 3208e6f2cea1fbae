/* The controller FMU: controller.c behind the shared FMI 2.0 layer (fmus/fmi2/).
 *
 * Parameters: the gains and the controller's model of the airframe (the same names as the
 * multirotor_body FMU). The controller feeds its inputs straight through.
 *
 * Co-simulation: a communication step computes the outputs for the inputs held (the
 * reference and the body state) and then advances the error integral, so the outputs after a
 * step belong to that step's inputs.
 *
 * Model exchange: no continuous state and no event indicator; the outputs are algebraic
 * functions of the inputs (ctrl_outputs: the computation of ctrl_step), recomputed whenever
 * an input changed. The error integral is a discrete state of the co-simulation step with no
 * continuous counterpart here: model exchange requires k_i = 0 (the default). */
#include "../fmi2/cosim_fmu.h"
#include "controller.h"

#include <math.h>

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

/* ------------------------------------------------------------------ model exchange */

/* omega_ref_1..6, thrust, torque_x, torque_y, torque_z, saturated: all of the inputs */
static const unsigned DIRECT_VR[CTRL_N_OUTPUTS] = {80, 81, 82, 83, 84, 85, 86, 87, 88, 89, 90};

static int event(void *m, double t, int *values_changed, int *terminate, double *next_time)
{
    ctrl_controller *c = (ctrl_controller *)m;
    (void)t;
    *values_changed = 0, *terminate = 0, *next_time = INFINITY;
    if (c->p.k_i[0] != 0.0 || c->p.k_i[1] != 0.0 || c->p.k_i[2] != 0.0) {
        return cosim_fail(c->error, sizeof c->error,
                          "controller: model exchange has no state for the position-error "
                          "integral: k_i must be 0 (the integral is a co-simulation feature)");
    }
    return 0;
}

static void outputs(void *m, double t)
{
    (void)t;
    ctrl_outputs((ctrl_controller *)m);
}

static const cosim_fmu_me ME = {
    0, NULL, NULL,
    0, NULL, NULL, NULL,
    CTRL_N_OUTPUTS, DIRECT_VR,
    NULL, NULL, NULL, NULL, event, outputs, NULL,
};

static const cosim_fmu_model MODEL = {
    "controller",
    "Geometric SE(3) tracking controller with flatness feed-forward and mixer, C99",
    0.0, 1.0, 1e-3,
    sizeof(ctrl_controller), offsetof(ctrl_controller, error),
    ctrl_variables, init, NULL, step, NULL, NULL, NULL, &ME,
};

const cosim_fmu_model *cosim_fmu_controller(void)
{
    return &MODEL;
}
