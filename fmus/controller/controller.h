/* Geometric tracking controller on SE(3) with flatness feed-forward, and the motor mixer.
 * Equations and the sources of the gains: controller.c. */
#ifndef COSIM_CONTROLLER_H
#define COSIM_CONTROLLER_H

#include "../multirotor_body/airframe.h"

/* cdef-begin */
/* inputs, in this order: the reference (x_ref .. apsi_ref) and the body state (x .. r) */
enum { CTRL_N_REF = 18, CTRL_N_INPUTS = 31, CTRL_N_OUTPUTS = 11 };

typedef struct {
    double k_x[3];         /* position gain [N/m] per axis */
    double k_v[3];         /* velocity gain [N s/m] per axis */
    double k_i[3];         /* integral gain [N/(m s)] per axis (0 = none) */
    double integral_limit; /* limit of each component of the position-error integral [m s] */
    double k_R[3];         /* attitude gain [N m/rad] about body x, y, z */
    double k_Omega[3];     /* angular-rate gain [N m s/rad] about body x, y, z */
    double max_tilt;       /* maximum tilt of the commanded thrust direction [rad] */
    int feedforward;       /* 1 = flatness feed-forward (a_d, W_d, W_d'), 0 = feedback + gravity */
} ctrl_params;

typedef struct {
    ctrl_params p;
    mr_airframe p_af;      /* the controller's model of the airframe, as given */
    double u[31];          /* inputs (see ctrl_input_name) */
    double y[11];          /* omega_ref_1..6 (0 beyond n), thrust, torque_x/y/z, saturated */
    double integral[3];    /* integral of the position error [m s] */
    mr_airframe af;        /* resolved */
    mr_mixer mixer;
    int n;
    int held_level;        /* 1 once a zero body quaternion was seen (noted once in the log) */
    char error[256];
} ctrl_controller;

void ctrl_params_default(ctrl_params *p);
int ctrl_params_check(const ctrl_params *p, char *msg, size_t len);
int ctrl_init(ctrl_controller *c, const ctrl_params *p, const mr_airframe *af);
void ctrl_reset(ctrl_controller *c);
/* outputs for the inputs held in c->u (direct feed-through), then the integral advances by dt */
int ctrl_step(ctrl_controller *c, double dt);
const char *ctrl_input_name(int i);
const char *ctrl_output_name(int i);
const cosim_variable *ctrl_variables(size_t *n);
const cosim_variable *ctrl_params_variables(size_t *n);
/* flatness map of one instant: thrust direction t = a + g e3 (+ drag) with derivatives dt, ddt
 * and yaw psi, psi', psi'' -> R as columns b1, b2, b3 (cols[9]), body rate W (omega[3]) and
 * body angular acceleration W' (domega[3]), body frame */
void ctrl_reference_attitude(const double *t, const double *dt, const double *ddt, double psi,
                             double dpsi, double ddpsi, double *cols, double *omega,
                             double *domega);
/* cdef-end */

/* the outputs for the inputs held in c->u and the error integral as it is (what ctrl_step
 * computes before it advances the integral): the FMU's model exchange, where the controller
 * is algebraic; 0 (a zero body quaternion is noted in c->error, as in ctrl_step) */
int ctrl_outputs(ctrl_controller *c);

#endif
