/* Geometric tracking controller on SE(3) with flatness feed-forward, and the mixer.
 *
 * Lee, Leok, McClamroch, "Geometric tracking control of a quadrotor UAV on SE(3)", CDC 2010,
 * written for the z-up world frame (thrust along +b3):
 *
 *   e_x = x - x_d,  e_v = v - v_d
 *   F   = -k_x e_x - k_v e_v - k_i int e_x + m g e3 + m a_d     (+ drag feed-forward D v_d)
 *   f   = F . R e3                                              (collective thrust)
 *   b3d = F/|F| (tilt limited to max_tilt), b1c = (cos psi_d, sin psi_d, 0)
 *   b2d = b3d x b1c/|.|, b1d = b2d x b3d,  R_d = [b1d b2d b3d]
 *   e_R = 1/2 vee(R_d^T R - R^T R_d),  e_W = W - R^T R_d W_d
 *   M   = -k_R e_R - k_W e_W + W x J W - J (hat(W) R^T R_d W_d - R^T R_d W_d')
 *
 * The feed-forward W_d, W_d' come from the reference by differential flatness
 * (ctrl_reference_attitude): the same construction of R applied to the reference thrust
 * direction t = a_d + g e3 and its derivatives j_d, s_d, psi_d', psi_d'', differentiated in
 * closed form. (f, M) go through the mixer (airframe.c: saturation with priority
 * roll/pitch > thrust > yaw) to rotor speed references omega_ref_1..n.
 *
 * The controller is static apart from the integral of the position error: ctrl_step computes
 * the outputs for the inputs held (direct feed-through) and then advances the integral by dt.
 * The arithmetic follows the former Python model's order (math.hypot is cosim_hypot).
 *
 * Default gains, tuned for PX4's x500 (2 kg, inertia of airframe.h): position loop
 * w_n = 3 rad/s, zeta = 1 (k_x = 18 N/m, k_v = 12 N s/m); attitude loop w_n = 25 rad/s,
 * zeta = 0.9 (k_R = 13.5, 13.5, 12.5 N m/rad; k_W = 0.98, 0.98, 1.4 N m s/rad); tilt limit 60
 * degrees.
 */
#include "controller.h"

#include "../common/rotation.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static const char *const INPUT_NAMES[CTRL_N_INPUTS] = {
    "x_ref", "y_ref", "z_ref", "psi_ref", "vx_ref", "vy_ref", "vz_ref", "ax_ref", "ay_ref",
    "az_ref", "jx_ref", "jy_ref", "jz_ref", "sx_ref", "sy_ref", "sz_ref", "vpsi_ref", "apsi_ref",
    "x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "p", "q", "r"};
static const char *const OUTPUT_NAMES[CTRL_N_OUTPUTS] = {
    "omega_ref_1", "omega_ref_2", "omega_ref_3", "omega_ref_4", "omega_ref_5", "omega_ref_6",
    "thrust", "torque_x", "torque_y", "torque_z", "saturated"};
enum { X_REF, Y_REF, Z_REF, PSI_REF, VX_REF, VY_REF, VZ_REF, AX_REF, AY_REF, AZ_REF, JX_REF,
       JY_REF, JZ_REF, SX_REF, SY_REF, SZ_REF, VPSI_REF, APSI_REF, S_X, S_Y, S_Z, S_VX, S_VY,
       S_VZ, S_QW, S_QX, S_QY, S_QZ, S_P, S_Q, S_R };

#define G_(f) (GBASE + offsetof(ctrl_params, f))
#define GAIN(name, field, unit, desc, start) \
    { name, unit, desc, COSIM_REAL, COSIM_PARAMETER, COSIM_FIXED, start, G_(field), NULL }
#define GAINS3(name, field, unit, desc, a, b, c) \
    GAIN(name "[1]", field[0], unit, desc ", axis 1 (x, y, z)", a), \
    GAIN(name "[2]", field[1], unit, desc ", axis 2 (x, y, z)", b), \
    GAIN(name "[3]", field[2], unit, desc ", axis 3 (x, y, z)", c)
#define CTRL_GAIN_VARIABLES \
    GAINS3("k_x", k_x, "N/m", "position gain", 18.0, 18.0, 18.0), \
    GAINS3("k_v", k_v, "N.s/m", "velocity gain", 12.0, 12.0, 12.0), \
    GAINS3("k_i", k_i, "N/m.s", "position-error integral gain (0 = none)", 0.0, 0.0, 0.0), \
    GAIN("integral_limit", integral_limit, "m.s", \
         "limit of each component of the error integral", 2.0), \
    GAINS3("k_R", k_R, "N.m/rad", "attitude gain about the body axis", 13.5, 13.5, 12.5), \
    GAINS3("k_Omega", k_Omega, "N.m.s/rad", "angular-rate gain about the body axis", 0.98, 0.98, \
           1.4), \
    GAIN("max_tilt", max_tilt, "rad", "largest tilt of the commanded thrust direction", \
         60.0 * (COSIM_PI / 180.0)), \
    { "feedforward", "1", "1 = flatness feed-forward, 0 = feedback + gravity only", \
      COSIM_INTEGER, COSIM_PARAMETER, COSIM_FIXED, 1, G_(feedforward), NULL }

#define REF(name, unit, desc, i) \
    { name, unit, desc, COSIM_REAL, COSIM_INPUT, COSIM_CONTINUOUS, 0.0, \
      offsetof(ctrl_controller, u[i]), NULL }
#define OUTV(name, unit, desc, i) \
    { name, unit, desc, COSIM_REAL, COSIM_OUTPUT, COSIM_CONTINUOUS, 0.0, \
      offsetof(ctrl_controller, y[i]), NULL }

#define GBASE offsetof(ctrl_controller, p)
#define BASE offsetof(ctrl_controller, p_af)
static const cosim_variable VARIABLES[] = {
    CTRL_GAIN_VARIABLES,
    MR_AIRFRAME_VARIABLES,
    REF("x_ref", "m", "reference position of x", 0), REF("y_ref", "m", "reference position of y", 1),
    REF("z_ref", "m", "reference position of z", 2),
    REF("psi_ref", "rad", "reference position of psi", 3),
    REF("vx_ref", "m/s", "reference velocity of x", 4),
    REF("vy_ref", "m/s", "reference velocity of y", 5),
    REF("vz_ref", "m/s", "reference velocity of z", 6),
    REF("ax_ref", "m/s2", "reference acceleration of x", 7),
    REF("ay_ref", "m/s2", "reference acceleration of y", 8),
    REF("az_ref", "m/s2", "reference acceleration of z", 9),
    REF("jx_ref", "m/s3", "reference jerk of x", 10), REF("jy_ref", "m/s3", "reference jerk of y", 11),
    REF("jz_ref", "m/s3", "reference jerk of z", 12), REF("sx_ref", "m/s4", "reference snap of x", 13),
    REF("sy_ref", "m/s4", "reference snap of y", 14), REF("sz_ref", "m/s4", "reference snap of z", 15),
    REF("vpsi_ref", "rad/s", "reference velocity of psi", 16),
    REF("apsi_ref", "rad/s2", "reference acceleration of psi", 17),
    REF("x", "m", "measured position x", 18), REF("y", "m", "measured position y", 19),
    REF("z", "m", "measured position z (up)", 20), REF("vx", "m/s", "measured velocity x", 21),
    REF("vy", "m/s", "measured velocity y", 22), REF("vz", "m/s", "measured velocity z", 23),
    { "qw", "1", "measured attitude quaternion, scalar part", COSIM_REAL, COSIM_INPUT,
      COSIM_CONTINUOUS, 1.0, offsetof(ctrl_controller, u[24]), NULL },
    REF("qx", "1", "measured attitude quaternion, x part", 25),
    REF("qy", "1", "measured attitude quaternion, y part", 26),
    REF("qz", "1", "measured attitude quaternion, z part", 27),
    REF("p", "rad/s", "measured body rate about body x", 28),
    REF("q", "rad/s", "measured body rate about body y", 29),
    REF("r", "rad/s", "measured body rate about body z", 30),
    OUTV("omega_ref_1", "rad/s", "speed reference of rotor 1 (0 beyond the n rotors)", 0),
    OUTV("omega_ref_2", "rad/s", "speed reference of rotor 2 (0 beyond the n rotors)", 1),
    OUTV("omega_ref_3", "rad/s", "speed reference of rotor 3 (0 beyond the n rotors)", 2),
    OUTV("omega_ref_4", "rad/s", "speed reference of rotor 4 (0 beyond the n rotors)", 3),
    OUTV("omega_ref_5", "rad/s", "speed reference of rotor 5 (0 beyond the n rotors)", 4),
    OUTV("omega_ref_6", "rad/s", "speed reference of rotor 6 (0 beyond the n rotors)", 5),
    OUTV("thrust", "N", "commanded collective thrust", 6),
    OUTV("torque_x", "N.m", "commanded torque about body x", 7),
    OUTV("torque_y", "N.m", "commanded torque about body y", 8),
    OUTV("torque_z", "N.m", "commanded torque about body z", 9),
    OUTV("saturated", "1", "1 when the mixer clipped a rotor speed, else 0", 10),
};
#undef BASE
#undef GBASE
#define GBASE 0
static const cosim_variable PARAM_VARIABLES[] = {CTRL_GAIN_VARIABLES};
#undef GBASE

const cosim_variable *ctrl_variables(size_t *n)
{
    *n = sizeof VARIABLES / sizeof VARIABLES[0];
    return VARIABLES;
}

const cosim_variable *ctrl_params_variables(size_t *n)
{
    *n = sizeof PARAM_VARIABLES / sizeof PARAM_VARIABLES[0];
    return PARAM_VARIABLES;
}

const char *ctrl_input_name(int i)
{
    return i >= 0 && i < CTRL_N_INPUTS ? INPUT_NAMES[i] : NULL;
}

const char *ctrl_output_name(int i)
{
    return i >= 0 && i < CTRL_N_OUTPUTS ? OUTPUT_NAMES[i] : NULL;
}

void ctrl_params_default(ctrl_params *p)
{
    memset(p, 0, sizeof *p);
    cosim_apply_defaults(p, PARAM_VARIABLES, sizeof PARAM_VARIABLES / sizeof PARAM_VARIABLES[0],
                         0);
}

int ctrl_params_check(const ctrl_params *p, char *msg, size_t len)
{
    const char *names[] = {"k_x", "k_v", "k_i", "k_R", "k_Omega"};
    const double *vec[] = {p->k_x, p->k_v, p->k_i, p->k_R, p->k_Omega};
    char name[32];
    int i, j;
    for (i = 0; i < 5; i++) {
        for (j = 0; j < 3; j++) {
            snprintf(name, sizeof name, "%s[%d]", names[i], j + 1);
            if (cosim_check_non_negative(msg, len, name, vec[i][j])) {
                return -1;
            }
        }
    }
    if (cosim_check_positive(msg, len, "integral_limit", p->integral_limit) ||
        cosim_check_range(msg, len, "max_tilt", p->max_tilt, 1e-3, COSIM_PI / 2 - 1e-3)) {
        return -1;
    }
    return cosim_check_flag(msg, len, "feedforward", p->feedforward);
}

/* u = n/|n| and its first two derivatives from those of n */
static void unit_jet(const double *n, const double *dn, const double *ddn, double *u,
                     double *du, double *ddu)
{
    double k = 1.0 / sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    double m, dd, m2;
    int i;
    for (i = 0; i < 3; i++) {
        u[i] = k * n[i];
    }
    m = -(u[0] * dn[0] + u[1] * dn[1] + u[2] * dn[2]);
    for (i = 0; i < 3; i++) {
        du[i] = k * (dn[i] + m * u[i]);
    }
    dd = -(du[0] * dn[0] + du[1] * dn[1] + du[2] * dn[2] +
           (u[0] * ddn[0] + u[1] * ddn[1] + u[2] * ddn[2]));
    m2 = 2.0 * m;
    for (i = 0; i < 3; i++) {
        ddu[i] = k * (ddn[i] + m2 * du[i] + dd * u[i]);
    }
}

/* R = [b1 b2 b3] with b3 = t/|t|, b2 = b3 x b1c/|.|, b1 = b2 x b3, b1c = (cos psi, sin psi, 0);
 * hat(W) = R^T R', so W = (b3.b2', b1.b3', b2.b1') and W' = (b3'.b2' + b3.b2'', ...). The
 * vectorised version to higher orders is cosim/models/flatness.py. */
void ctrl_reference_attitude(const double *t, const double *dt, const double *ddt, double psi,
                             double dpsi, double ddpsi, double *cols, double *omega,
                             double *domega)
{
    double b3[3], db3[3], ddb3[3], b2[3], db2[3], ddb2[3], b1[3], db1[3], ddb1[3];
    double n[3], dn[3], ddn[3], x[3], y[3], z[3];
    double c = cos(psi), s = sin(psi);
    double e0, e1, f0, f1;
    int i;
    unit_jet(t, dt, ddt, b3, db3, ddb3);
    /* b1c = (c, s, 0), its derivatives (-s psi', c psi', 0) and (-s psi'' - c psi'^2,
     * c psi'' - s psi'^2, 0); the crosses with a vector of zero z written out */
    e0 = -s * dpsi, e1 = c * dpsi;
    f0 = -s * ddpsi - c * dpsi * dpsi, f1 = c * ddpsi - s * dpsi * dpsi;
    n[0] = b3[1] * 0.0 - b3[2] * s;
    n[1] = b3[2] * c - b3[0] * 0.0;
    n[2] = b3[0] * s - b3[1] * c;
    dn[0] = (db3[1] * 0.0 - db3[2] * s) + (b3[1] * 0.0 - b3[2] * e1);
    dn[1] = (db3[2] * c - db3[0] * 0.0) + (b3[2] * e0 - b3[0] * 0.0);
    dn[2] = (db3[0] * s - db3[1] * c) + (b3[0] * e1 - b3[1] * e0);
    ddn[0] = (ddb3[1] * 0.0 - ddb3[2] * s) + 2.0 * (db3[1] * 0.0 - db3[2] * e1) +
             (b3[1] * 0.0 - b3[2] * f1);
    ddn[1] = (ddb3[2] * c - ddb3[0] * 0.0) + 2.0 * (db3[2] * e0 - db3[0] * 0.0) +
             (b3[2] * f0 - b3[0] * 0.0);
    ddn[2] = (ddb3[0] * s - ddb3[1] * c) + 2.0 * (db3[0] * e1 - db3[1] * e0) +
             (b3[0] * f1 - b3[1] * f0);
    unit_jet(n, dn, ddn, b2, db2, ddb2);
    cosim_cross3(b2, b3, b1);
    cosim_cross3(db2, b3, x);
    cosim_cross3(b2, db3, y);
    for (i = 0; i < 3; i++) {
        db1[i] = x[i] + y[i];
    }
    cosim_cross3(ddb2, b3, x);
    cosim_cross3(db2, db3, y);
    cosim_cross3(b2, ddb3, z);
    for (i = 0; i < 3; i++) {
        ddb1[i] = x[i] + 2.0 * y[i] + z[i];
    }
    for (i = 0; i < 3; i++) {
        cols[i] = b1[i];
        cols[3 + i] = b2[i];
        cols[6 + i] = b3[i];
    }
    omega[0] = cosim_dot3(b3, db2);
    omega[1] = cosim_dot3(b1, db3);
    omega[2] = cosim_dot3(b2, db1);
    domega[0] = cosim_dot3(db3, db2) + cosim_dot3(b3, ddb2);
    domega[1] = cosim_dot3(db1, db3) + cosim_dot3(b1, ddb3);
    domega[2] = cosim_dot3(db2, db1) + cosim_dot3(b2, ddb1);
}

void ctrl_reset(ctrl_controller *c)
{
    const mr_airframe *af = &c->af;
    double w = mr_airframe_hover_omega(af);
    int i;
    for (i = 0; i < CTRL_N_INPUTS; i++) {
        c->u[i] = 0.0;
    }
    c->u[S_X] = af->x0, c->u[S_Y] = af->y0, c->u[S_Z] = af->z0, c->u[S_QW] = 1.0;
    c->u[X_REF] = af->x0, c->u[Y_REF] = af->y0, c->u[Z_REF] = af->z0;
    c->integral[0] = c->integral[1] = c->integral[2] = 0.0;
    for (i = 0; i < MR_MAX_ROTORS; i++) {
        c->y[i] = i < c->n ? w : 0.0;
    }
    c->y[6] = af->mass * af->gravity;
    c->y[7] = c->y[8] = c->y[9] = c->y[10] = 0.0;
}

int ctrl_init(ctrl_controller *c, const ctrl_params *p, const mr_airframe *af)
{
    memset(c, 0, sizeof *c);
    c->p = *p;
    c->p_af = *af;
    if (ctrl_params_check(p, c->error, sizeof c->error)) {
        return -1;
    }
    c->n = mr_airframe_resolve(af, &c->af, c->error, sizeof c->error);
    if (c->n < 0 || mr_mixer_init(&c->mixer, &c->af, c->error, sizeof c->error)) {
        return -1;
    }
    ctrl_reset(c);
    return 0;
}

static int compute(ctrl_controller *c)
{
    const ctrl_params *pr = &c->p;
    const mr_airframe *af = &c->af;
    const double *u = c->u;
    const double *k_x = pr->k_x, *k_v = pr->k_v, *k_i = pr->k_i, *k_R = pr->k_R;
    const double *k_Om = pr->k_Omega, *J = af->inertia;
    double m = af->mass, g = af->gravity;
    int ff = pr->feedforward;
    int iso = af->drag[0] == af->drag[1] && af->drag[1] == af->drag[2];
    double dm = iso ? af->drag[0] / m : 0.0, tmax = tan(pr->max_tilt);
    double psi = u[PSI_REF], dpsi = u[VPSI_REF], ddpsi = u[APSI_REF];
    double ex[3], ev[3], a_d[3] = {0.0, 0.0, 0.0}, j_d[3] = {0.0, 0.0, 0.0};
    double s_d[3] = {0.0, 0.0, 0.0}, t_ref[3], dt_ref[3], ddt_ref[3], F[3];
    double horiz, qn, qw, qx, qy, qz, c0[3], c1[3], c2[3], thrust, inv, b3d[3], b1c[3], n[3];
    double nn, b2d[3], b1d[3], om_d[3] = {0.0, 0.0, 0.0}, dom_d[3] = {0.0, 0.0, 0.0};
    double cols[9], r00, r01, r02, r10, r11, r12, r20, r21, r22, eR[3], om_b[3], dom_b[3];
    double Om[3], eOm[3], JOm[3], gyro[3], cor[3], M[3], w[MR_MAX_ROTORS];
    int i;
    for (i = 0; i < 3; i++) {
        ex[i] = u[S_X + i] - u[X_REF + i];
        ev[i] = u[S_VX + i] - u[VX_REF + i];
    }
    if (ff) {
        for (i = 0; i < 3; i++) {
            a_d[i] = u[AX_REF + i];
            j_d[i] = u[JX_REF + i];
            s_d[i] = u[SX_REF + i];
        }
    } else {
        dpsi = ddpsi = 0.0;
    }
    /* reference thrust direction t = a + g e3 + (d/m) v and its derivatives */
    t_ref[0] = a_d[0] + dm * u[VX_REF];
    t_ref[1] = a_d[1] + dm * u[VY_REF];
    t_ref[2] = a_d[2] + g + dm * u[VZ_REF];
    for (i = 0; i < 3; i++) {
        dt_ref[i] = j_d[i] + dm * a_d[i];
        ddt_ref[i] = s_d[i] + dm * j_d[i];
    }
    for (i = 0; i < 3; i++) {
        F[i] = -k_x[i] * ex[i] - k_v[i] * ev[i] - k_i[i] * c->integral[i] + m * t_ref[i];
    }
    /* tilt limit on the commanded direction */
    if (F[2] <= 0.0) {
        F[2] = 1e-3 * m * g;
    }
    horiz = cosim_hypot(F[0], F[1]);
    if (horiz > tmax * F[2]) {
        double k = tmax * F[2] / horiz;
        F[0] *= k;
        F[1] *= k;
    }
    qw = u[S_QW], qx = u[S_QX], qy = u[S_QY], qz = u[S_QZ];
    qn = sqrt(qw * qw + qx * qx + qy * qy + qz * qz);
    if (!(qn > 0.0)) { /* no attitude yet (a master that starts every input at 0): level */
        if (!c->held_level) {
            c->held_level = 1;
            snprintf(c->error, sizeof c->error, "controller: body quaternion (qw, qx, qy, qz) "
                     "is zero; holding a level attitude until a valid one arrives");
        }
        qw = 1.0, qx = qy = qz = 0.0;
    } else {
        qw = qw / qn, qx = qx / qn, qy = qy / qn, qz = qz / qn;
    }
    /* body axes in the world (columns of R) */
    c0[0] = 1 - 2 * (qy * qy + qz * qz), c0[1] = 2 * (qx * qy + qw * qz),
    c0[2] = 2 * (qx * qz - qw * qy);
    c1[0] = 2 * (qx * qy - qw * qz), c1[1] = 1 - 2 * (qx * qx + qz * qz),
    c1[2] = 2 * (qy * qz + qw * qx);
    c2[0] = 2 * (qx * qz + qw * qy), c2[1] = 2 * (qy * qz - qw * qx),
    c2[2] = 1 - 2 * (qx * qx + qy * qy);
    thrust = F[0] * c2[0] + F[1] * c2[1] + F[2] * c2[2];
    /* desired attitude from F and psi_ref; feed-forward rates from the reference */
    inv = 1.0 / sqrt(F[0] * F[0] + F[1] * F[1] + F[2] * F[2]);
    for (i = 0; i < 3; i++) {
        b3d[i] = inv * F[i];
    }
    b1c[0] = cos(psi), b1c[1] = sin(psi), b1c[2] = 0.0;
    cosim_cross3(b3d, b1c, n);
    nn = sqrt(cosim_dot3(n, n));
    if (nn < 1e-9) { /* thrust direction along b1c: keep the current heading axis */
        cosim_cross3(b3d, c0, n);
        nn = sqrt(cosim_dot3(n, n));
    }
    inv = 1.0 / nn;
    for (i = 0; i < 3; i++) {
        b2d[i] = inv * n[i];
    }
    cosim_cross3(b2d, b3d, b1d);
    if (ff) {
        ctrl_reference_attitude(t_ref, dt_ref, ddt_ref, psi, dpsi, ddpsi, cols, om_d, dom_d);
    }
    /* R^T R_d [i][j] = c_i . Rd_j */
    r00 = cosim_dot3(c0, b1d), r01 = cosim_dot3(c0, b2d), r02 = cosim_dot3(c0, b3d);
    r10 = cosim_dot3(c1, b1d), r11 = cosim_dot3(c1, b2d), r12 = cosim_dot3(c1, b3d);
    r20 = cosim_dot3(c2, b1d), r21 = cosim_dot3(c2, b2d), r22 = cosim_dot3(c2, b3d);
    /* e_R = 1/2 vee(R_d^T R - R^T R_d); (R^T R_d)^T = R_d^T R */
    eR[0] = 0.5 * (r12 - r21), eR[1] = 0.5 * (r20 - r02), eR[2] = 0.5 * (r01 - r10);
    om_b[0] = r00 * om_d[0] + r01 * om_d[1] + r02 * om_d[2]; /* R^T R_d W_d */
    om_b[1] = r10 * om_d[0] + r11 * om_d[1] + r12 * om_d[2];
    om_b[2] = r20 * om_d[0] + r21 * om_d[1] + r22 * om_d[2];
    dom_b[0] = r00 * dom_d[0] + r01 * dom_d[1] + r02 * dom_d[2];
    dom_b[1] = r10 * dom_d[0] + r11 * dom_d[1] + r12 * dom_d[2];
    dom_b[2] = r20 * dom_d[0] + r21 * dom_d[1] + r22 * dom_d[2];
    Om[0] = u[S_P], Om[1] = u[S_Q], Om[2] = u[S_R];
    for (i = 0; i < 3; i++) {
        eOm[i] = Om[i] - om_b[i];
        JOm[i] = J[i] * Om[i];
    }
    cosim_cross3(Om, JOm, gyro);
    cosim_cross3(Om, om_b, cor); /* hat(W) R^T R_d W_d */
    for (i = 0; i < 3; i++) {
        M[i] = -k_R[i] * eR[i] - k_Om[i] * eOm[i] + gyro[i] - J[i] * (cor[i] - dom_b[i]);
    }
    mr_mixer_rotor_speeds(&c->mixer, thrust, M[0], M[1], M[2], w);
    for (i = 0; i < MR_MAX_ROTORS; i++) {
        c->y[i] = i < c->n ? w[i] : 0.0;
    }
    c->y[6] = thrust;
    c->y[7] = M[0], c->y[8] = M[1], c->y[9] = M[2];
    c->y[10] = c->mixer.saturated ? 1.0 : 0.0;
    return 0;
}

int ctrl_outputs(ctrl_controller *c)
{
    return compute(c);
}

int ctrl_step(ctrl_controller *c, double dt)
{
    int i;
    if (cosim_check_positive(c->error, sizeof c->error, "dt", dt)) {
        return -1;
    }
    for (i = 0; i < CTRL_N_INPUTS; i++) {
        if (cosim_check_finite(c->error, sizeof c->error, INPUT_NAMES[i], c->u[i])) {
            return -1;
        }
    }
    if (compute(c)) {
        return -1;
    }
    if (c->p.k_i[0] != 0.0 || c->p.k_i[1] != 0.0 || c->p.k_i[2] != 0.0) {
        double lim = c->p.integral_limit;
        for (i = 0; i < 3; i++) {
            double e = c->u[S_X + i] - c->u[X_REF + i];
            c->integral[i] = cosim_pymin(cosim_pymax(c->integral[i] + e * dt, -lim), lim);
        }
    }
    return 0;
}
