/* The multirotor_body FMU: multirotor_body.c behind the shared FMI 2.0 layer (fmus/fmi2/).
 *
 * The airframe parameters (layout quad_x or hexa_x, a String for the host) select the rotors
 * omega_1 .. omega_n that are read; the other inputs are ignored. The ground parameters
 * (ground = 1) add the landing gear's contact with a ground plane. One communication step is
 * one mr_body_step (RK4 sub-steps of at most max_substep) with the rotor speeds held. */
#include "../fmi2/cosim_fmu.h"
#include "multirotor_body.h"

static int init(void *m, double start_time, const cosim_fmu_env *env)
{
    mr_body *b = (mr_body *)m;
    mr_airframe af = b->p;
    mr_ground g = b->g;
    (void)start_time;
    (void)env;
    return mr_body_init_ground(b, &af, &g);
}

static int step(void *m, double t, double dt)
{
    (void)t;
    return mr_body_step((mr_body *)m, dt);
}

static const cosim_fmu_model MODEL = {
    "multirotor_body",
    "6-DOF multirotor rigid body, quad-X/hexa-X, PX4 x500 defaults, C99",
    0.0, 1.0, 1e-3,
    sizeof(mr_body), offsetof(mr_body, error),
    mr_body_variables, init, NULL, step, NULL, NULL, NULL,
};

const cosim_fmu_model *cosim_fmu_multirotor_body(void)
{
    return &MODEL;
}
