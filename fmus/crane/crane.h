/* Nonlinear 3D overhead crane (INTECO 3D crane family). Equations, integrator and the sources
 * of the default numbers: crane.c. */
#ifndef COSIM_CRANE_H
#define COSIM_CRANE_H

#include "../common/cosim_model.h"

/* cdef-begin */
enum { CRANE_N_STATE = 10, CRANE_N_OUTPUTS = 19 };

typedef struct {
    double payload_mass;  /* payload mass m_c [kg] */
    double cart_mass;     /* cart (trolley) mass m_w [kg] */
    double rail_mass;     /* moving rail (bridge) mass m_s [kg] */
    double friction_x;    /* viscous friction of the rail drive T_x [N s/m] */
    double friction_y;    /* viscous friction of the cart drive T_y [N s/m] */
    double length;        /* cable length R at reset [m] */
    double length_min;    /* shortest admissible cable length [m] */
    double gravity;       /* [m/s2] */
    int mode;             /* 0 = rail/cart accelerations imposed, 1 = forces fx, fy drive them */
    double x0, y0;        /* initial rail and cart positions [m] */
    double alpha0, beta0; /* initial swing angles [rad] */
    double alpha_dot0, beta_dot0; /* initial swing rates [rad/s] */
    double max_substep;   /* longest RK4 sub-step [s] */
} crane_params;

typedef struct {
    double ax, ay;        /* rail and cart accelerations [m/s2] (mode 0) */
    double ar;            /* cable-length acceleration [m/s2] (both modes) */
    double fx, fy;        /* rail and cart drive forces [N] (mode 1) */
} crane_inputs;

typedef struct {
    double x_rail, vx_rail, y_cart, vy_cart, length, alpha, beta, alpha_dot, beta_dot, theta;
    double payload_x, payload_y, payload_z, length_dot, force_x, force_y, ax_rail, ay_cart;
    double energy;
} crane_outputs;

typedef struct {
    crane_params p;
    crane_inputs u;
    crane_outputs y;
    double s[10];         /* X, X', Y, Y', R, R', alpha, alpha', beta, beta' */
    double time;
    char error[256];
} crane_model;

void crane_params_default(crane_params *p);
int crane_params_check(const crane_params *p, char *msg, size_t len);
int crane_init(crane_model *c, const crane_params *p);
void crane_reset(crane_model *c);
int crane_step(crane_model *c, double dt);
/* recompute c->y from the state and the held inputs (the forces feed the inputs through) */
void crane_outputs_update(crane_model *c);
double crane_omega0(const crane_params *p);
/* mode 0 driven by samples ax(t), ay(t), ar(t) (n >= 2, t increasing): every output at every
 * sample into out (CRANE_N_OUTPUTS x n, row-major); between samples the input is held at the
 * interval's mean (a_k + a_k+1)/2 */
int crane_feedforward(crane_model *c, size_t n, const double *t, const double *ax,
                      const double *ay, const double *ar, double *out);
const cosim_variable *crane_variables(size_t *n);
/* cdef-end */

/* ds/dt for the state s (10 values, in the order of c->s) with the inputs held in c->u: the
 * right-hand side crane_step integrates (the FMU's model exchange hands it to the host) */
void crane_derivatives(const crane_model *c, const double *s, double *ds);

#endif
