/* 6-DOF multirotor rigid body (quaternion attitude), quad-X and hexa-X airframes.
 *
 * World frame x, y horizontal, z up; body frame x forward, y left, z up along the thrust.
 * Equations (rotor speeds w_i held over a step; rotor dynamics in fmus/bldc_motor):
 *
 *   p' = v
 *   m v' = R e3 k_T sum w_i|w_i| - m g e3 + R F_air
 *   q' = 1/2 q (x) (0, W)
 *   J W' = tau + tau_air - W x J W,
 *   tau = (sum k_T y_i w_i^2, -sum k_T x_i w_i^2, -sum s_i k_Q w_i^2)
 *
 * (the wrench [T, tau] is the mixer matrix of airframe.c applied to eta_i w_i|w_i|: eta_i,
 * the input thrust_efficiency_<i> (1 unless wired), is rotor i's propeller efficiency, the
 * fault of fmus/bldc_motor/bldc_motor.c: a damaged propeller's thrust and drag torque both
 * scale by it; eta_i = 1 multiplies exactly, so an intact rotor's arithmetic is unchanged).
 *
 * Wind: the inputs wind_x, wind_y, wind_z (world frame, z up, m/s; the wind FMU,
 * fmus/wind) are the air's velocity, held over a step; the air's forces below act on the
 * airspeed v - wind. With every air coefficient 0 (a vacuum) the wind has no effect.
 *
 * The air (F_air, tau_air in the body frame), all of the airspeed u = R^T (v - wind) (wind:
 * world, the wind inputs):
 *
 *   linear drag        F = -D u                        (D = diag(drag) [N s/m], airframe.h)
 *   body drag          F = -1/2 rho diag(C_D A) |u| u  (quadratic, bluff body)
 *   rotor drag         F_i = -|w_i| c_d V_i,perp at the hub r_i = (x_i, y_i, h): its torque
 *                      r_i x F_i; V_i = u + W x r_i, V_i,perp = V_i - (V_i . e3) e3 (the part
 *                      across the rotor axis)
 *   rolling moment     M_i = -|w_i| mu V_i,perp
 *
 * The rotor terms are gz-sim's MulticopterMotorModel (gz-sim src/systems/
 * multicopter_motor_model/MulticopterMotorModel.cc: airDrag = -|w| rotorDragCoefficient
 * V_perp applied at the rotor link, rollingMoment = -|w| rollingMomentCoefficient V_perp on the
 * parent link, V the rotor link's world velocity minus the wind; after Martin and Salaun, "The
 * true role of accelerometer feedback in quadrotor control", ICRA 2010), with the x500's
 * coefficients (PX4-gazebo-models, models/x500/model.sdf: rotorDragCoefficient 8.06428e-05,
 * rollingMomentCoefficient 1e-06, the same for the four rotors; the rotor links sit at
 * z = 0.06 m above base_link, models/x500_base/model.sdf). As there, the rolling moment does
 * not depend on the spin direction. A hover at w_h = 757 rad/s gives 4 w_h c_d = 0.244 N s/m:
 * 0.41 N at 1.7 m/s. Gazebo puts no drag on the x500's body (base_link has an empty
 * velocity_decay and the world no wind or drag plugin); the body drag here is an estimate from
 * the x500 model's collision boxes (models/x500_base/model.sdf): frontal areas along x, y, z
 * of 0.0244, 0.0313, 0.125 m2 (the 0.354 x 0.354 x 0.05 m plate, the two legs, the skids),
 * with flat-plate and bar coefficients (Hoerner, Fluid-Dynamic Drag, 1965: 0.9 for the plate
 * edge-on, 2.0 for the square bars across the flow, 1.17 for the plate face-on): C_D A =
 * 0.029, 0.043, 0.146 m2, i.e. 0.05 N at 1.7 m/s horizontally, 0.09 N at 1 m/s vertically.
 * rho = 1.225 kg/m3 (ISA sea level). Set every coefficient 0 for Gazebo's x500 without the
 * body drag, or all of them for a vacuum.
 *
 * Ground contact (optional, off by default): four feet at r_i = (+-gear_x, +-gear_y, gear_z)
 * in the body frame. A foot below the ground plane z_ground (penetration
 * d_i = z_ground - (p + R r_i)_z > 0) with velocity u_i = v + (R W) x (R r_i) gets
 *
 *   normal force      N_i = max(0, k d_i - c u_i,z)                (spring-damper, no pull)
 *   tangential force  F_i = -b u_i,xy, scaled down to |F_i| = mu N_i where b |u_i,xy| > mu N_i
 *
 * (viscous friction below the Coulomb limit: a regularised Coulomb law; a tangential load F
 * below mu N makes the foot creep at F / b), added to the force (world) and, as
 * R^T ((R r_i) x (F_i + N_i e3)), to the torque (body). With it the body starts resting on the
 * ground: level, its centre of mass at z_ground - gear_z - m g / (4 k), where the feet carry
 * exactly its weight (unless z0 is higher: then it falls from z0). Defaults (mr_ground_default):
 * the feet are the ends of the skids of PX4's x500 Gazebo model (PX4-gazebo-models,
 * models/x500_base/model.sdf: collision boxes 0.25 m long at y = +-0.132 m, centred at
 * z = -0.2195 m, 0.015 m thick: bottom at -0.227 m); k = 2000 N/m per foot (2.5 mm static
 * compression for the 2 kg x500; vertical mode omega_n = sqrt(4 k / m) = 63 rad/s);
 * c = 40 N s/m per foot (damping ratio 0.63: a touchdown at 0.3 / 0.7 / 1.5 m/s with 80 %
 * hover thrust peaks at 3.2 / 6.5 / 13 g of specific force, a stiff landing gear); mu = 1
 * (ODE's default friction, which the x500's collision surfaces keep); b = 100 N s/m per foot.
 * The contact modes stay within RK4's stability region at the 1 ms sub-step (vertical
 * h omega_n = 0.06, tangential h 4 b / m = 0.2, roll/pitch about the feet
 * h (4 b gear_z^2) / Ixx = 1.0 for the x500).
 *
 * Outputs derived from the state at the end of a step (with the inputs of that step):
 * the linear acceleration (world), the specific force R^T (a + g e3) in the body frame (what
 * an accelerometer reads: contact forces, thrust and the air's force over the mass, (0, 0, g)
 * at rest), the angular acceleration, the total normal force and the air's force (body).
 * Integration:
 * classical RK4 with sub-steps of at most max_substep (default 1 ms), the quaternion
 * renormalised after every sub-step. Gyroscopic rotor effects and blade flapping are
 * neglected. The default airframe is PX4's x500 Gazebo model (airframe.h). Without the air
 * the arithmetic follows the former Python model's order, so results are bit-identical to it.
 */
#include "multirotor_body.h"

#include "../common/rotation.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define Y_(f) offsetof(mr_body, y.f)
#define OUT(name, unit, desc) \
    { #name, unit, desc, COSIM_REAL, COSIM_OUTPUT, COSIM_CONTINUOUS, 0.0, Y_(name), NULL }
#define IN(k) \
    { "omega_" #k, "rad/s", "speed of rotor " #k " (PX4 motor order; unused beyond n)", \
      COSIM_REAL, COSIM_INPUT, COSIM_CONTINUOUS, 0.0, offsetof(mr_body, u.omega[k - 1]), NULL }

#define G_(f) offsetof(mr_body, g.f)
#define GROUND(name, field, unit, desc, start) \
    { name, unit, desc, COSIM_REAL, COSIM_PARAMETER, COSIM_FIXED, start, G_(field), NULL }

#define A_(f) offsetof(mr_body, a.f)
#define AERO(name, field, unit, desc, start) \
    { name, unit, desc, COSIM_REAL, COSIM_PARAMETER, COSIM_FIXED, start, A_(field), NULL }

#define WIND(name, i, desc) \
    { name, "m/s", desc, COSIM_REAL, COSIM_INPUT, COSIM_CONTINUOUS, 0.0, A_(wind[i]), NULL }
#define EFF(k) \
    { "thrust_efficiency_" #k, "1", "propeller efficiency of rotor " #k " in [0, 1]: its " \
      "thrust and drag torque scale by it (a fault; 1 = intact)", COSIM_REAL, COSIM_INPUT, \
      COSIM_CONTINUOUS, 1.0, offsetof(mr_body, u.thrust_efficiency[k - 1]), NULL }

#define BASE offsetof(mr_body, p)
static const cosim_variable VARIABLES[] = {
    MR_AIRFRAME_VARIABLES,
    { "ground", "1", "ground contact: 1 = the body rests on (and lands on) a ground plane with "
      "four feet, 0 = free flight", COSIM_BOOLEAN, COSIM_PARAMETER, COSIM_FIXED, 0, G_(enabled),
      NULL },
    GROUND("ground_z", z_ground, "m", "height of the ground plane (world, z up)", 0.0),
    GROUND("gear_x", gear_x, "m", "feet at +-gear_x along body x (x500 skid ends)", 0.125),
    GROUND("gear_y", gear_y, "m", "feet at +-gear_y along body y (x500 skids)", 0.132),
    GROUND("gear_z", gear_z, "m", "height of the feet relative to the centre of mass (below: "
           "negative; x500 skid bottoms)", -0.227),
    GROUND("ground_stiffness", stiffness, "N/m", "normal spring constant per foot", 2000.0),
    GROUND("ground_damping", damping, "N.s/m", "normal damping per foot", 40.0),
    GROUND("ground_friction", friction, "1", "Coulomb friction coefficient of the feet", 1.0),
    GROUND("ground_viscosity", viscosity, "N.s/m", "tangential damping per foot below the "
           "Coulomb limit (regularised friction)", 100.0),
    IN(1), IN(2), IN(3), IN(4), IN(5), IN(6),
    OUT(x, "m", "position x (world, z up)"),
    OUT(y, "m", "position y (world)"),
    OUT(z, "m", "position z (world, up)"),
    OUT(vx, "m/s", "velocity x (world)"),
    OUT(vy, "m/s", "velocity y (world)"),
    OUT(vz, "m/s", "velocity z (world, up)"),
    OUT(qw, "1", "attitude quaternion, scalar part (body to world)"),
    OUT(qx, "1", "attitude quaternion, x part (body to world)"),
    OUT(qy, "1", "attitude quaternion, y part (body to world)"),
    OUT(qz, "1", "attitude quaternion, z part (body to world)"),
    OUT(roll, "rad", "roll angle (ZYX Euler)"),
    OUT(pitch, "rad", "pitch angle (ZYX Euler)"),
    OUT(yaw, "rad", "yaw angle (ZYX Euler)"),
    OUT(p, "rad/s", "body angular rate about body x"),
    OUT(q, "rad/s", "body angular rate about body y"),
    OUT(r, "rad/s", "body angular rate about body z"),
    OUT(ax, "m/s2", "linear acceleration x (world)"),
    OUT(ay, "m/s2", "linear acceleration y (world)"),
    OUT(az, "m/s2", "linear acceleration z (world, up)"),
    OUT(sfx, "m/s2", "specific force along body x (accelerometer at the centre of mass)"),
    OUT(sfy, "m/s2", "specific force along body y (accelerometer at the centre of mass)"),
    OUT(sfz, "m/s2", "specific force along body z (accelerometer; +g at rest, z up)"),
    OUT(p_dot, "rad/s2", "angular acceleration about body x"),
    OUT(q_dot, "rad/s2", "angular acceleration about body y"),
    OUT(r_dot, "rad/s2", "angular acceleration about body z"),
    OUT(contact_force, "N", "total normal force of the ground on the feet"),
    /* appended after the outputs of before (fmu.c's state rows stay); sources: above */
    AERO("rotor_drag", rotor_drag, "N.s2/m", "rotor drag coefficient: each rotor's force "
         "-|omega| c V_perp across its axis (x500: rotorDragCoefficient)", 8.06428e-05),
    AERO("rolling_moment", rolling_moment, "N.s2", "rotor rolling-moment coefficient: "
         "-|omega| mu V_perp (x500: rollingMomentCoefficient)", 1.0e-06),
    AERO("rotor_height", rotor_height, "m", "height of the rotor hubs above the centre of mass "
         "(x500 rotor links)", 0.06),
    AERO("drag_area[1]", drag_area[0], "m2", "body drag coefficient x area C_D A along body "
         "x (quadratic drag; estimate from the x500's shape)", 0.029),
    AERO("drag_area[2]", drag_area[1], "m2", "body drag coefficient x area C_D A along body "
         "y (quadratic drag; estimate from the x500's shape)", 0.043),
    AERO("drag_area[3]", drag_area[2], "m2", "body drag coefficient x area C_D A along body "
         "z (quadratic drag; estimate from the x500's shape)", 0.146),
    AERO("air_density", air_density, "kg/m3", "air density (ISA sea level)", 1.225),
    OUT(air_x, "N", "the air's force on the body along body x (rotor and body drag)"),
    OUT(air_y, "N", "the air's force on the body along body y (rotor and body drag)"),
    OUT(air_z, "N", "the air's force on the body along body z (rotor and body drag)"),
    /* appended: the wind (world frame) and the rotors' efficiencies (faults) */
    WIND("wind_x", 0, "wind velocity x (world; the air moves towards +x)"),
    WIND("wind_y", 1, "wind velocity y (world)"),
    WIND("wind_z", 2, "wind velocity z (world, up)"),
    EFF(1), EFF(2), EFF(3), EFF(4), EFF(5), EFF(6),
};
#undef BASE

static const char *const STATE_NAMES[13] = {"x", "y", "z", "vx", "vy", "vz", "qw", "qx",
                                            "qy", "qz", "p", "q", "r"};

const cosim_variable *mr_body_variables(size_t *n)
{
    *n = sizeof VARIABLES / sizeof VARIABLES[0];
    return VARIABLES;
}

typedef struct {
    const mr_body *b;
    double wr[4]; /* thrust, tau_x, tau_y, tau_z of the held rotor speeds */
    double contact; /* out: the total normal force of the last evaluation [N] */
    double air[3];  /* out: the air's force (body) of the last evaluation [N] */
    /* the contact mode of each foot held (MR_FOOT_CONTACT | MR_FOOT_SLIDING; model exchange,
     * between events), or NULL: decided from the state at every evaluation (the step) */
    const int *modes;
} rhs_ctx;

static void deriv(const void *ctx_, const double *s, double *d);

/* the outputs of the state and the held inputs (modes: as in rhs_ctx) */
static void outputs_with(mr_body *b, const int *modes)
{
    const double *s = b->s;
    double rpy[3], d[13], m[9], f[3];
    rhs_ctx ctx;
    cosim_quat_to_euler(s + 6, rpy);
    b->y.x = s[0], b->y.y = s[1], b->y.z = s[2];
    b->y.vx = s[3], b->y.vy = s[4], b->y.vz = s[5];
    b->y.qw = s[6], b->y.qx = s[7], b->y.qy = s[8], b->y.qz = s[9];
    b->y.roll = rpy[0], b->y.pitch = rpy[1], b->y.yaw = rpy[2];
    b->y.p = s[10], b->y.q = s[11], b->y.r = s[12];
    ctx.b = b;
    ctx.contact = 0.0;
    ctx.air[0] = ctx.air[1] = ctx.air[2] = 0.0;
    ctx.modes = modes;
    mr_body_wrench(b, ctx.wr);
    deriv(&ctx, s, d);
    b->y.ax = d[3], b->y.ay = d[4], b->y.az = d[5];
    f[0] = d[3], f[1] = d[4], f[2] = d[5] + b->af.gravity;
    cosim_quat_to_matrix(s + 6, m); /* body to world: the body frame sees R^T f */
    b->y.sfx = m[0] * f[0] + m[3] * f[1] + m[6] * f[2];
    b->y.sfy = m[1] * f[0] + m[4] * f[1] + m[7] * f[2];
    b->y.sfz = m[2] * f[0] + m[5] * f[1] + m[8] * f[2];
    b->y.p_dot = d[10], b->y.q_dot = d[11], b->y.r_dot = d[12];
    b->y.contact_force = ctx.contact;
    b->y.air_x = ctx.air[0], b->y.air_y = ctx.air[1], b->y.air_z = ctx.air[2];
}

static void update_outputs(mr_body *b)
{
    outputs_with(b, NULL);
}

void mr_body_outputs_update(mr_body *b, const int *modes)
{
    outputs_with(b, modes);
}

void mr_ground_default(mr_ground *g)
{
    mr_body tmp;
    memset(&tmp, 0, sizeof tmp);
    cosim_apply_defaults(&tmp, VARIABLES, sizeof VARIABLES / sizeof VARIABLES[0], 0);
    *g = tmp.g;
}

int mr_ground_check(const mr_ground *g, char *msg, size_t len)
{
    if (cosim_check_flag(msg, len, "ground", g->enabled) ||
        cosim_check_finite(msg, len, "ground_z", g->z_ground) ||
        cosim_check_non_negative(msg, len, "gear_x", g->gear_x) ||
        cosim_check_non_negative(msg, len, "gear_y", g->gear_y) ||
        cosim_check_finite(msg, len, "gear_z", g->gear_z) ||
        cosim_check_positive(msg, len, "ground_stiffness", g->stiffness) ||
        cosim_check_non_negative(msg, len, "ground_damping", g->damping) ||
        cosim_check_non_negative(msg, len, "ground_friction", g->friction) ||
        cosim_check_non_negative(msg, len, "ground_viscosity", g->viscosity)) {
        return -1;
    }
    return 0;
}

void mr_aero_default(mr_aero *a)
{
    mr_body tmp;
    memset(&tmp, 0, sizeof tmp);
    cosim_apply_defaults(&tmp, VARIABLES, sizeof VARIABLES / sizeof VARIABLES[0], 0);
    *a = tmp.a;
}

int mr_aero_check(const mr_aero *a, char *msg, size_t len)
{
    const char *names[] = {"rotor_drag", "rolling_moment", "drag_area[1]", "drag_area[2]",
                           "drag_area[3]", "air_density"};
    const double values[] = {a->rotor_drag, a->rolling_moment, a->drag_area[0],
                             a->drag_area[1], a->drag_area[2], a->air_density};
    char name[16];
    int i;
    for (i = 0; i < 6; i++) {
        if (cosim_check_non_negative(msg, len, names[i], values[i])) {
            return -1;
        }
    }
    if (cosim_check_finite(msg, len, "rotor_height", a->rotor_height)) {
        return -1;
    }
    for (i = 0; i < 3; i++) {
        snprintf(name, sizeof name, "wind[%d]", i + 1);
        if (cosim_check_finite(msg, len, name, a->wind[i])) {
            return -1;
        }
    }
    return 0;
}

double mr_body_rest_height(const mr_body *b)
{
    const mr_ground *g = &b->g;
    return g->z_ground - g->gear_z - b->af.mass * b->af.gravity / (MR_N_FEET * g->stiffness);
}

void mr_body_reset(mr_body *b)
{
    const mr_airframe *af = &b->af;
    double q[4];
    int i;
    cosim_euler_to_quat(0.0, 0.0, af->yaw0, q);
    memset(b->s, 0, sizeof b->s);
    b->s[0] = af->x0, b->s[1] = af->y0, b->s[2] = af->z0;
    if (b->g.enabled) {
        b->s[2] = cosim_pymax(af->z0, mr_body_rest_height(b));
    }
    for (i = 0; i < 4; i++) {
        b->s[6 + i] = q[i];
    }
    for (i = 0; i < MR_MAX_ROTORS; i++) {
        b->u.omega[i] = 0.0;
        b->u.thrust_efficiency[i] = 1.0;
    }
    b->time = 0.0;
    update_outputs(b);
}

int mr_body_init_full(mr_body *b, const mr_airframe *af, const mr_ground *g, const mr_aero *a)
{
    const mr_aero none = {0.0, 0.0, 0.0, {0.0, 0.0, 0.0}, 0.0, {0.0, 0.0, 0.0}};
    int i;
    memset(b, 0, sizeof *b);
    b->p = *af;
    if (mr_aero_check(a != NULL ? a : &none, b->error, sizeof b->error)) {
        return -1;
    }
    b->a = a != NULL ? *a : none;
    if (g != NULL) {
        if (mr_ground_check(g, b->error, sizeof b->error)) {
            return -1;
        }
        b->g = *g;
    } else {
        mr_ground_default(&b->g);
        b->g.enabled = 0;
    }
    b->n = mr_airframe_resolve(af, &b->af, b->error, sizeof b->error);
    if (b->n < 0 || mr_mixer_init(&b->mixer, &b->af, b->error, sizeof b->error)) {
        return -1;
    }
    mr_airframe_rotor_positions(&b->af, b->rotor_xy);
    /* the air acts when the air density carries the body drag or the rotors drag */
    b->air = b->a.rotor_drag != 0.0 || b->a.rolling_moment != 0.0;
    for (i = 0; i < 3; i++) {
        b->air |= b->af.drag[i] != 0.0 || (b->a.drag_area[i] != 0.0 && b->a.air_density != 0.0);
    }
    mr_body_reset(b);
    return 0;
}

int mr_body_init_ground(mr_body *b, const mr_airframe *af, const mr_ground *g)
{
    return mr_body_init_full(b, af, g, NULL);
}

int mr_body_init(mr_body *b, const mr_airframe *af)
{
    return mr_body_init_full(b, af, NULL, NULL);
}

int mr_body_set_state(mr_body *b, const double *s)
{
    double qn;
    int i;
    for (i = 0; i < 13; i++) {
        if (cosim_check_finite(b->error, sizeof b->error, STATE_NAMES[i], s[i])) {
            return -1;
        }
    }
    qn = sqrt(s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9]);
    if (!(qn > 0.0)) {
        return cosim_fail(b->error, sizeof b->error,
                          "quaternion (qw, qx, qy, qz) must be non-zero");
    }
    for (i = 0; i < 13; i++) {
        b->s[i] = i >= 6 && i < 10 ? s[i] / qn : s[i];
    }
    update_outputs(b);
    return 0;
}

/* the mixer of airframe.c (mr_mixer_wrench) on eta_i w_i|w_i| */
void mr_body_wrench(const mr_body *b, double *out)
{
    const mr_mixer *mx = &b->mixer;
    double t = 0.0, tx = 0.0, ty = 0.0, tz = 0.0;
    int i;
    for (i = 0; i < mx->n; i++) {
        double w = b->u.omega[i], w2 = w * fabs(w) * b->u.thrust_efficiency[i];
        t += mx->matrix[0][i] * w2;
        tx += mx->matrix[1][i] * w2;
        ty += mx->matrix[2][i] * w2;
        tz += mx->matrix[3][i] * w2;
    }
    out[0] = t;
    out[1] = tx;
    out[2] = ty;
    out[3] = tz;
}

/* the rotation matrix m (body to world) of s's quaternion and the angular velocity w in the
 * world */
static void ground_frame(const double *s, double *m, double *w)
{
    int i;
    cosim_quat_to_matrix(s + 6, m);
    for (i = 0; i < 3; i++) {
        w[i] = m[3 * i] * s[10] + m[3 * i + 1] * s[11] + m[3 * i + 2] * s[12];
    }
}

/* foot i: its position relative to the centre of mass in the world (pw) and its velocity u
 * (world); returns its penetration depth d_i = z_ground - foot height [m] */
static double foot(const mr_ground *g, const double *s, const double *m, const double *w, int i,
                   double *pw, double *u)
{
    double r[3];
    r[0] = (i & 1) ? -g->gear_x : g->gear_x;
    r[1] = (i & 2) ? -g->gear_y : g->gear_y;
    r[2] = g->gear_z;
    pw[0] = m[0] * r[0] + m[1] * r[1] + m[2] * r[2];
    pw[1] = m[3] * r[0] + m[4] * r[1] + m[5] * r[2];
    pw[2] = m[6] * r[0] + m[7] * r[1] + m[8] * r[2];
    cosim_cross3(w, pw, u);
    u[0] += s[3], u[1] += s[4], u[2] += s[5];
    return g->z_ground - (s[2] + pw[2]);
}

/* The ground's force (world, added to f) and torque (body, added to tau) on the body in state
 * s; returns the total normal force. The rotation is that of s's quaternion (as in deriv).
 * modes NULL: each foot's contact and sliding decided from s (the step, in co-simulation);
 * else held (model exchange between events: the same laws continued across the switching
 * surfaces, which the event indicators of mr_body_contact locate). */
static double ground_wrench(const mr_body *b, const double *s, const int *modes, double *f,
                            double *tau)
{
    const mr_ground *g = &b->g;
    double m[9], w[3], total = 0.0;
    int i;
    ground_frame(s, m, w);
    for (i = 0; i < MR_N_FEET; i++) {
        double pw[3], u[3], fw[3], tw[3], depth, normal, speed, lim;
        int sliding;
        depth = foot(g, s, m, w, i, pw, u);
        if (modes == NULL ? !(depth > 0.0) : !(modes[i] & MR_FOOT_CONTACT)) {
            continue;
        }
        normal = g->stiffness * depth - g->damping * u[2];
        if (modes == NULL && !(normal > 0.0)) {
            continue; /* separating faster than the spring pushes: no pull */
        }
        fw[0] = -g->viscosity * u[0];
        fw[1] = -g->viscosity * u[1];
        fw[2] = normal;
        speed = sqrt(u[0] * u[0] + u[1] * u[1]);
        lim = g->friction * normal;
        sliding = modes == NULL ? g->viscosity * speed > lim
                                : (modes[i] & MR_FOOT_SLIDING) && speed > 0.0;
        if (sliding) { /* sliding: the Coulomb limit */
            fw[0] = -lim * u[0] / speed;
            fw[1] = -lim * u[1] / speed;
        }
        cosim_cross3(pw, fw, tw);
        f[0] += fw[0], f[1] += fw[1], f[2] += fw[2];
        tau[0] += m[0] * tw[0] + m[3] * tw[1] + m[6] * tw[2];
        tau[1] += m[1] * tw[0] + m[4] * tw[1] + m[7] * tw[2];
        tau[2] += m[2] * tw[0] + m[5] * tw[1] + m[8] * tw[2];
        total += normal;
    }
    return total;
}

/* The air's force fb and torque tb on the body in state s with the held rotor speeds, both in
 * the body frame (the header's equations); m: the rotation (body to world) of s. */
static void air_wrench(const mr_body *b, const double *s, const double *m, double *fb,
                       double *tb)
{
    const mr_aero *a = &b->a;
    const double *dl = b->af.drag;
    double va[3], u[3], speed, half_rho = 0.5 * a->air_density, h = a->rotor_height;
    double p = s[10], q = s[11], r = s[12];
    int i, j;
    for (i = 0; i < 3; i++) { /* airspeed (world) */
        va[i] = s[3 + i] - a->wind[i];
    }
    for (j = 0; j < 3; j++) { /* in the body: R^T va */
        u[j] = m[j] * va[0] + m[3 + j] * va[1] + m[6 + j] * va[2];
    }
    speed = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    for (j = 0; j < 3; j++) { /* linear and quadratic body drag [N] */
        fb[j] = -(dl[j] + half_rho * a->drag_area[j] * speed) * u[j];
        tb[j] = 0.0;
    }
    for (i = 0; i < b->n; i++) {
        double w = fabs(b->u.omega[i]), x = b->rotor_xy[2 * i], y = b->rotor_xy[2 * i + 1];
        /* the hub's airspeed across the rotor axis (body z): u + W x (x, y, h) [m/s] */
        double vx = u[0] + q * h - r * y, vy = u[1] + r * x - p * h;
        double fx = -w * a->rotor_drag * vx, fy = -w * a->rotor_drag * vy; /* [N] */
        fb[0] += fx;
        fb[1] += fy;
        tb[0] += -h * fy - w * a->rolling_moment * vx; /* (x, y, h) x (fx, fy, 0) + M_i */
        tb[1] += h * fx - w * a->rolling_moment * vy;
        tb[2] += x * fy - y * fx;
    }
}

/* the right-hand side */
static void deriv(const void *ctx_, const double *s, double *d)
{
    const rhs_ctx *ctx = ctx_;
    const mr_body *b = ctx->b;
    const double *wr = ctx->wr;
    const mr_airframe *af = &b->af;
    double m = af->mass, mg = m * af->gravity;
    double ixx = af->inertia[0], iyy = af->inertia[1], izz = af->inertia[2];
    double c_p = izz - iyy, c_q = ixx - izz, c_r = iyy - ixx;
    double vx = s[3], vy = s[4], vz = s[5], qw = s[6], qx = s[7], qy = s[8], qz = s[9];
    double p = s[10], q = s[11], r = s[12], thrust = wr[0];
    double r02 = 2 * (qx * qz + qw * qy);
    double r12 = 2 * (qy * qz - qw * qx);
    double r22 = 1 - 2 * (qx * qx + qy * qy);
    double fx = r02 * thrust, fy = r12 * thrust, fz = r22 * thrust - mg;
    double ta[3] = {0.0, 0.0, 0.0};
    if (b->air) {
        /* the air's force (body frame) back to the world, its torque (body) */
        double m9[9], fa[3];
        cosim_quat_to_matrix(s + 6, m9);
        air_wrench(b, s, m9, fa, ta);
        fx += m9[0] * fa[0] + m9[1] * fa[1] + m9[2] * fa[2];
        fy += m9[3] * fa[0] + m9[4] * fa[1] + m9[5] * fa[2];
        fz += m9[6] * fa[0] + m9[7] * fa[1] + m9[8] * fa[2];
        /* the caller's own (non-const) rhs_ctx collects it, as the normal force */
        ((rhs_ctx *)ctx_)->air[0] = fa[0];
        ((rhs_ctx *)ctx_)->air[1] = fa[1];
        ((rhs_ctx *)ctx_)->air[2] = fa[2];
    }
    d[0] = vx, d[1] = vy, d[2] = vz;
    d[3] = fx / m, d[4] = fy / m, d[5] = fz / m;
    d[6] = 0.5 * (-qx * p - qy * q - qz * r);
    d[7] = 0.5 * (qw * p + qy * r - qz * q);
    d[8] = 0.5 * (qw * q + qz * p - qx * r);
    d[9] = 0.5 * (qw * r + qx * q - qy * p);
    if (b->g.enabled) {
        double fg[3] = {0.0, 0.0, 0.0}, tg[3] = {0.0, 0.0, 0.0};
        /* the context is the caller's own (non-const) rhs_ctx: it collects the normal force */
        ((rhs_ctx *)ctx_)->contact = ground_wrench(b, s, ctx->modes, fg, tg);
        d[3] = (fx + fg[0]) / m, d[4] = (fy + fg[1]) / m, d[5] = (fz + fg[2]) / m;
        d[10] = (wr[1] + ta[0] + tg[0] - c_p * q * r) / ixx;
        d[11] = (wr[2] + ta[1] + tg[1] - c_q * r * p) / iyy;
        d[12] = (wr[3] + ta[2] + tg[2] - c_r * p * q) / izz;
        return;
    }
    d[10] = (wr[1] + ta[0] - c_p * q * r) / ixx;
    d[11] = (wr[2] + ta[1] - c_q * r * p) / iyy;
    d[12] = (wr[3] + ta[2] - c_r * p * q) / izz;
}

int mr_body_step(mr_body *b, double dt)
{
    double s[13], h, qn;
    long n, k;
    int i;
    char name[32];
    rhs_ctx ctx;
    if (cosim_check_positive(b->error, sizeof b->error, "dt", dt)) {
        return -1;
    }
    for (i = 0; i < b->n; i++) {
        snprintf(name, sizeof name, "omega_%d", i + 1);
        if (cosim_check_finite(b->error, sizeof b->error, name, b->u.omega[i])) {
            return -1;
        }
        snprintf(name, sizeof name, "thrust_efficiency_%d", i + 1);
        if (cosim_check_range(b->error, sizeof b->error, name, b->u.thrust_efficiency[i], 0.0,
                              1.0)) {
            return -1;
        }
    }
    for (i = 0; i < 3; i++) {
        snprintf(name, sizeof name, "wind_%c", "xyz"[i]);
        if (cosim_check_finite(b->error, sizeof b->error, name, b->a.wind[i])) {
            return -1;
        }
    }
    ctx.b = b;
    ctx.modes = NULL; /* contact decided from the state at every evaluation */
    mr_body_wrench(b, ctx.wr);
    memcpy(s, b->s, sizeof s); /* the state changes only if the whole step succeeds */
    n = cosim_substeps(dt, b->af.max_substep);
    h = dt / (double)n;
    for (k = 0; k < n; k++) {
        cosim_rk4_step(13, s, h, deriv, &ctx);
        qn = sqrt(s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9]);
        s[6] /= qn;
        s[7] /= qn;
        s[8] /= qn;
        s[9] /= qn;
    }
    for (i = 0; i < 13; i++) {
        if (!isfinite(s[i])) {
            return cosim_fail(b->error, sizeof b->error,
                              "multirotor_body: state became non-finite (check inputs)");
        }
    }
    memcpy(b->s, s, sizeof s);
    b->time += dt;
    update_outputs(b);
    return 0;
}

void mr_body_derivatives(const mr_body *b, const double *s, const int *modes, double *ds)
{
    rhs_ctx ctx;
    ctx.b = b;
    ctx.contact = 0.0;
    ctx.modes = modes;
    mr_body_wrench(b, ctx.wr);
    deriv(&ctx, s, ds);
}

void mr_body_contact(const mr_body *b, const double *s, double *z)
{
    const mr_ground *g = &b->g;
    double m[9], w[3];
    int i;
    if (!g->enabled) {
        for (i = 0; i < 3 * MR_N_FEET; i++) {
            z[i] = 1.0;
        }
        return;
    }
    ground_frame(s, m, w);
    for (i = 0; i < MR_N_FEET; i++) {
        double pw[3], u[3], depth, normal, speed;
        depth = foot(g, s, m, w, i, pw, u);                   /* d_i [m] */
        normal = g->stiffness * depth - g->damping * u[2];    /* k d_i - c u_i,z [N] */
        speed = sqrt(u[0] * u[0] + u[1] * u[1]);              /* |u_i,xy| [m/s] */
        z[3 * i] = depth;
        z[3 * i + 1] = normal;
        z[3 * i + 2] = g->friction * normal - g->viscosity * speed; /* mu N - b |u| [N] */
    }
}

void mr_body_contact_modes(const mr_body *b, const double *z, int *modes)
{
    int i;
    for (i = 0; i < MR_N_FEET; i++) {
        /* the conditions of ground_wrench without modes: touching while d_i > 0 and
         * N_i > 0, sliding where b |u_i,xy| > mu N_i */
        int contact = b->g.enabled && z[3 * i] > 0.0 && z[3 * i + 1] > 0.0;
        modes[i] = contact ? MR_FOOT_CONTACT : 0;
        if (contact && z[3 * i + 2] < 0.0) {
            modes[i] |= MR_FOOT_SLIDING;
        }
    }
}
