/* Multirotor airframe parameters (quad-X and hexa-X layouts in PX4 motor order) and the
 * motor mixer (control allocation). Shared by the rigid body and the controller. Sources of
 * the numbers: airframe.c. */
#ifndef COSIM_AIRFRAME_H
#define COSIM_AIRFRAME_H

#include "../common/cosim_model.h"

/* cdef-begin */
enum { MR_MAX_ROTORS = 6, MR_QUAD_X = 0, MR_HEXA_X = 1, MR_N_LAYOUTS = 2 };

typedef struct {
    double mass;          /* total mass [kg] */
    double inertia[3];    /* principal inertia Ixx, Iyy, Izz [kg m2] */
    double arm_length;    /* centre-to-rotor distance [m] */
    double k_T;           /* thrust coefficient [N s2]: thrust k_T w|w| */
    double k_Q;           /* reaction-torque coefficient [N m s2] */
    int layout;           /* MR_QUAD_X or MR_HEXA_X */
    int spin[6];          /* +1 CCW seen from above, -1 CW; all 0 = the layout's */
    double rotor_angles_deg[6]; /* azimuths [deg] counter-clockwise from body x; all 0 = layout's */
    double drag[3];       /* linear drag coefficients along body x, y, z [N s/m] */
    double omega_min;     /* rotor speed range [rad/s] */
    double omega_max;
    double gravity;       /* [m/s2] */
    double x0, y0, z0;    /* initial position [m] */
    double yaw0;          /* initial yaw [rad] */
    double max_substep;   /* longest RK4 sub-step [s] */
} mr_airframe;

typedef struct {
    int n;                  /* rotors */
    double matrix[4][6];    /* [T, tau_x, tau_y, tau_z] = matrix . (w_i |w_i|) */
    double pinv[6][4];      /* pseudo-inverse matrix^T (matrix matrix^T)^-1 */
    double w_min, w_max;    /* omega_min^2, omega_max^2 */
    int saturated;          /* 1 when the last mr_mixer_rotor_speeds had to saturate */
} mr_mixer;

void mr_airframe_default(mr_airframe *af);
/* the x500 values changed into a derived hexa-X (see airframe.c) */
void mr_airframe_hexa_x500(mr_airframe *af);
const char *mr_layout_name(int layout);
int mr_layout_rotors(int layout);
/* the default azimuths and spins of a layout (n entries) */
void mr_layout_defaults(int layout, double *angles_deg, int *spin);
/* number of rotors, or -1 with the message: the airframe with layout defaults resolved */
int mr_airframe_check(const mr_airframe *af, char *msg, size_t len);
int mr_airframe_resolve(const mr_airframe *af, mr_airframe *out, char *msg, size_t len);
double mr_airframe_hover_omega(const mr_airframe *af);
/* rotor positions (x_i, y_i) in the body frame [m], out[2 n] */
void mr_airframe_rotor_positions(const mr_airframe *af, double *out);
const cosim_variable *mr_airframe_variables(size_t *n);

int mr_mixer_init(mr_mixer *mx, const mr_airframe *af, char *msg, size_t len);
void mr_mixer_wrench(const mr_mixer *mx, const double *omega, double *wrench);
void mr_mixer_rotor_speeds(mr_mixer *mx, double thrust, double tx, double ty, double tz,
                           double *omega);
/* column-wise over N samples: omega (n x N) -> wrench (4 x N); wrench (4 x N) -> w^2 (n x N) */
void mr_mixer_wrench_many(const mr_mixer *mx, const double *omega, size_t count, double *out);
void mr_mixer_speeds_squared_many(const mr_mixer *mx, const double *wrench, size_t count,
                                  double *out);
/* cdef-end */

/* The airframe parameters as variable-table entries of a struct that holds an mr_airframe
 * at byte offset BASE (the body and controller tables use it). */
#define MR_AF_(f) (BASE + offsetof(mr_airframe, f))
#define MR_AF_REAL(name, field, unit, desc, start) \
    { name, unit, desc, COSIM_REAL, COSIM_PARAMETER, COSIM_FIXED, start, MR_AF_(field), NULL }
#define MR_AF_INT(name, field, unit, desc, start) \
    { name, unit, desc, COSIM_INTEGER, COSIM_PARAMETER, COSIM_FIXED, start, MR_AF_(field), NULL }
/* PX4's x500 Gazebo model (PX4-gazebo-models, models/x500_base/model.sdf and
 * models/x500/model.sdf): base_link mass 2.0 kg and inertia (0.02167, 0.02167, 0.04) kg m2,
 * rotors at (+-0.174, +-0.174) m, motorConstant 8.54858e-06 N s2, momentConstant 0.016 m,
 * maxRotVelocity 1000 rad/s (idle: 10 % of it) */
#define MR_AIRFRAME_VARIABLES \
    MR_AF_REAL("mass", mass, "kg", "total mass", 2.0), \
    MR_AF_REAL("inertia[1]", inertia[0], "kg.m2", \
               "principal moment of inertia about body axis 1 (x, y, z)", 0.02166666666666667), \
    MR_AF_REAL("inertia[2]", inertia[1], "kg.m2", \
               "principal moment of inertia about body axis 2 (x, y, z)", 0.02166666666666667), \
    MR_AF_REAL("inertia[3]", inertia[2], "kg.m2", \
               "principal moment of inertia about body axis 3 (x, y, z)", 0.04), \
    /* 0.174 sqrt(2): the double nearest to it, checked against Python in the tests */ \
    MR_AF_REAL("arm_length", arm_length, "m", "distance from the centre to each rotor", \
               0.24607315985291853), \
    MR_AF_REAL("k_T", k_T, "N.s2/rad2", "rotor thrust coefficient (thrust k_T w^2)", \
               8.54858e-06), \
    MR_AF_REAL("k_Q", k_Q, "N.m.s2/rad2", "rotor reaction-torque coefficient (torque k_Q w^2)", \
               0.016 * 8.54858e-06), \
    { "layout", "", "rotor layout", COSIM_CHOICE, COSIM_PARAMETER, COSIM_FIXED, 0, \
      MR_AF_(layout), "quad_x|hexa_x" }, \
    MR_AF_INT("spin[1]", spin[0], "1", "spin of rotor 1: +1 CCW seen from above, -1 CW; all 0 = layout", 0), \
    MR_AF_INT("spin[2]", spin[1], "1", "spin of rotor 2: +1 CCW seen from above, -1 CW; all 0 = layout", 0), \
    MR_AF_INT("spin[3]", spin[2], "1", "spin of rotor 3: +1 CCW seen from above, -1 CW; all 0 = layout", 0), \
    MR_AF_INT("spin[4]", spin[3], "1", "spin of rotor 4: +1 CCW seen from above, -1 CW; all 0 = layout", 0), \
    MR_AF_INT("spin[5]", spin[4], "1", "spin of rotor 5: +1 CCW seen from above, -1 CW; all 0 = layout", 0), \
    MR_AF_INT("spin[6]", spin[5], "1", "spin of rotor 6: +1 CCW seen from above, -1 CW; all 0 = layout", 0), \
    MR_AF_REAL("rotor_angles_deg[1]", rotor_angles_deg[0], "deg", "azimuth of rotor 1 from body x; all 0 = layout", 0.0), \
    MR_AF_REAL("rotor_angles_deg[2]", rotor_angles_deg[1], "deg", "azimuth of rotor 2 from body x; all 0 = layout", 0.0), \
    MR_AF_REAL("rotor_angles_deg[3]", rotor_angles_deg[2], "deg", "azimuth of rotor 3 from body x; all 0 = layout", 0.0), \
    MR_AF_REAL("rotor_angles_deg[4]", rotor_angles_deg[3], "deg", "azimuth of rotor 4 from body x; all 0 = layout", 0.0), \
    MR_AF_REAL("rotor_angles_deg[5]", rotor_angles_deg[4], "deg", "azimuth of rotor 5 from body x; all 0 = layout", 0.0), \
    MR_AF_REAL("rotor_angles_deg[6]", rotor_angles_deg[5], "deg", "azimuth of rotor 6 from body x; all 0 = layout", 0.0), \
    MR_AF_REAL("drag[1]", drag[0], "N.s/m", "linear drag coefficient along body axis 1 (x, y, z)", 0.0), \
    MR_AF_REAL("drag[2]", drag[1], "N.s/m", "linear drag coefficient along body axis 2 (x, y, z)", 0.0), \
    MR_AF_REAL("drag[3]", drag[2], "N.s/m", "linear drag coefficient along body axis 3 (x, y, z)", 0.0), \
    MR_AF_REAL("omega_min", omega_min, "rad/s", "lowest rotor speed (idle)", 100.0), \
    MR_AF_REAL("omega_max", omega_max, "rad/s", "highest rotor speed", 1000.0), \
    MR_AF_REAL("gravity", gravity, "m/s2", "gravitational acceleration", 9.81), \
    MR_AF_REAL("x0", x0, "m", "initial position x", 0.0), \
    MR_AF_REAL("y0", y0, "m", "initial position y", 0.0), \
    MR_AF_REAL("z0", z0, "m", "initial position z (up)", 0.0), \
    MR_AF_REAL("yaw0", yaw0, "rad", "initial yaw", 0.0), \
    MR_AF_REAL("max_substep", max_substep, "s", "longest internal integration sub-step", 1.0e-3)

#endif
