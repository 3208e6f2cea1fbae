/* 6-DOF multirotor rigid body (quaternion attitude), quad-X and hexa-X airframes, with an
 * optional ground contact (four landing-gear feet). Equations and integrator:
 * multirotor_body.c; airframe and mixer: airframe.h. */
#ifndef COSIM_MULTIROTOR_BODY_H
#define COSIM_MULTIROTOR_BODY_H

#include "airframe.h"

/* cdef-begin */
enum { MR_N_STATE = 13, MR_N_BODY_OUTPUTS = 16, MR_N_FEET = 4 };

typedef struct {
    double omega[6];   /* rotor speeds omega_1..omega_n [rad/s], held over a step */
    double thrust_efficiency[6]; /* each rotor's propeller efficiency eta_i in [0, 1]: thrust
                                    eta_i k_T w_i|w_i|, drag torque eta_i k_Q w_i|w_i| (1 after
                                    a reset; fmus/bldc_motor's thrust_efficiency output) */
} mr_body_inputs;

typedef struct {
    double x, y, z, vx, vy, vz;   /* position [m], velocity [m/s] (world, z up) */
    double qw, qx, qy, qz;        /* attitude quaternion, body to world */
    double roll, pitch, yaw;      /* ZYX Euler angles [rad] */
    double p, q, r;               /* body rates [rad/s] */
    /* derived at the end of a step from the state and the held inputs (not integrated) */
    double ax, ay, az;            /* linear acceleration [m/s2] (world, z up) */
    double sfx, sfy, sfz;         /* specific force (acceleration minus gravity) [m/s2] in the
                                     body frame: what an accelerometer at the centre of mass
                                     reads, (0, 0, +g) at rest */
    double p_dot, q_dot, r_dot;   /* angular acceleration [rad/s2] (body) */
    double contact_force;         /* total normal force of the ground on the feet [N] */
    double air_x, air_y, air_z;   /* the air's force on the body (rotor drag, body drag, linear
                                     drag) in the body frame [N] */
} mr_body_outputs;

/* The air's forces (multirotor_body.c): the rotor drag and rolling moment of PX4's x500 Gazebo
 * model (gz-sim's MulticopterMotorModel) and a quadratic body drag, all of the airspeed
 * v - wind. All zero: none. */
typedef struct {
    double rotor_drag;     /* rotor drag coefficient [N s2/m]: F_i = -|w_i| c V_perp,i */
    double rolling_moment; /* rolling-moment coefficient [N s2]: M_i = -|w_i| mu V_perp,i */
    double rotor_height;   /* height of the rotor hubs above the centre of mass [m] */
    double drag_area[3];   /* drag coefficient x area C_D A along body x, y, z [m2] */
    double air_density;    /* [kg/m3] */
    double wind[3];        /* wind velocity (world, z up) [m/s]: the inputs wind_x, wind_y,
                              wind_z (held over a step) */
} mr_aero;

/* The ground: a horizontal plane at z = z_ground (world, z up) touched by four feet at
 * (+-gear_x, +-gear_y, gear_z) in the body frame. Each foot in contact gets a spring-damper
 * normal force and a viscous friction force bounded by the Coulomb limit (multirotor_body.c). */
typedef struct {
    int enabled;           /* 0 = no ground (free flight), 1 = ground contact */
    double z_ground;       /* height of the ground plane [m] */
    double gear_x, gear_y; /* half spacing of the feet along body x and y [m] */
    double gear_z;         /* height of the feet below the centre of mass (negative) [m] */
    double stiffness;      /* normal spring constant per foot [N/m] */
    double damping;        /* normal damping per foot [N s/m] */
    double friction;       /* Coulomb friction coefficient (tangential force <= mu * normal) */
    double viscosity;      /* tangential damping per foot below the Coulomb limit [N s/m] */
} mr_ground;

typedef struct {
    mr_airframe p;        /* as given */
    mr_ground g;          /* the ground contact, as given */
    mr_aero a;            /* the air's forces, as given */
    mr_body_inputs u;
    mr_body_outputs y;
    double s[13];         /* x y z vx vy vz qw qx qy qz p q r */
    double time;
    mr_airframe af;       /* resolved (layout defaults filled in) */
    mr_mixer mixer;
    int n;                /* rotors */
    double rotor_xy[12];  /* rotor positions (x_i, y_i) in the body frame [m] */
    int air;              /* 1 when any of the air's coefficients (a, af.drag) is not 0 */
    char error[256];
} mr_body;

int mr_body_init(mr_body *b, const mr_airframe *af);
/* the same with a ground contact (NULL = none); with one the body starts resting on the
 * ground unless z0 puts it higher (see multirotor_body.c) */
int mr_body_init_ground(mr_body *b, const mr_airframe *af, const mr_ground *g);
/* the same with the air's forces (NULL = none: every coefficient 0) */
int mr_body_init_full(mr_body *b, const mr_airframe *af, const mr_ground *g, const mr_aero *a);
void mr_ground_default(mr_ground *g);
/* the x500's (the FMU's defaults; sources in multirotor_body.c) */
void mr_aero_default(mr_aero *a);
int mr_aero_check(const mr_aero *a, char *msg, size_t len);
int mr_ground_check(const mr_ground *g, char *msg, size_t len);
/* height of the centre of mass at rest on the ground, level [m] */
double mr_body_rest_height(const mr_body *b);
void mr_body_reset(mr_body *b);
int mr_body_step(mr_body *b, double dt);
/* overwrite the state (13 values, finite); the quaternion is renormalised */
int mr_body_set_state(mr_body *b, const double *s);
/* body thrust [N] and torques [N m] of the held rotor speeds and efficiencies */
void mr_body_wrench(const mr_body *b, double *out);
const cosim_variable *mr_body_variables(size_t *n);
/* cdef-end */

/* Model exchange (the FMU's fmu.c): the same right-hand side as mr_body_step with each foot's
 * contact mode held between events instead of decided at every evaluation. */
enum { MR_FOOT_CONTACT = 1, MR_FOOT_SLIDING = 2 };
/* ds/dt for the state s (13 values, in the order of b->s) with the held rotor speeds; modes:
 * MR_N_FEET contact modes (NULL: from s, as the step) */
void mr_body_derivatives(const mr_body *b, const double *s, const int *modes, double *ds);
/* the outputs of b's state with the held inputs and contact modes (NULL: from the state) */
void mr_body_outputs_update(mr_body *b, const int *modes);
/* the 3 MR_N_FEET event indicators of the state s (per foot: the depth d_i [m], the
 * spring-damper force k d_i - c u_i,z [N], the friction margin mu N_i - b |u_i,xy| [N];
 * without the ground all 1) */
void mr_body_contact(const mr_body *b, const double *s, double *z);
/* the contact mode of each foot (MR_N_FEET values) from indicators z: touching while the
 * depth and the normal force are > 0, sliding while the friction margin is < 0 */
void mr_body_contact_modes(const mr_body *b, const double *z, int *modes);

#endif
