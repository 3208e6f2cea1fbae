/* 6-DOF multirotor rigid body (quaternion attitude), quad-X and hexa-X airframes.
 *
 * World frame x, y horizontal, z up; body frame x forward, y left, z up along the thrust.
 * Equations (rotor speeds w_i held over a step; rotor dynamics in fmus/bldc_motor):
 *
 *   p' = v
 *   m v' = R e3 k_T sum w_i|w_i| - m g e3 - R D R^T v          (D = diag(drag), linear drag)
 *   q' = 1/2 q (x) (0, W)
 *   J W' = tau - W x J W,   tau = (sum k_T y_i w_i^2, -sum k_T x_i w_i^2, -sum s_i k_Q w_i^2)
 *
 * (the wrench [T, tau] is the mixer matrix of airframe.c applied to w|w|). Integration:
 * classical RK4 with sub-steps of at most max_substep (default 1 ms), the quaternion
 * renormalised after every sub-step. Gyroscopic rotor effects and blade flapping are
 * neglected. The default airframe is PX4's x500 Gazebo model (airframe.h). The arithmetic
 * follows the former Python model's order, so results are bit-identical to it.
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

#define BASE offsetof(mr_body, p)
static const cosim_variable VARIABLES[] = {
    MR_AIRFRAME_VARIABLES,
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
};
#undef BASE

static const char *const STATE_NAMES[13] = {"x", "y", "z", "vx", "vy", "vz", "qw", "qx",
                                            "qy", "qz", "p", "q", "r"};

const cosim_variable *mr_body_variables(size_t *n)
{
    *n = sizeof VARIABLES / sizeof VARIABLES[0];
    return VARIABLES;
}

static void update_outputs(mr_body *b)
{
    const double *s = b->s;
    double rpy[3];
    cosim_quat_to_euler(s + 6, rpy);
    b->y.x = s[0], b->y.y = s[1], b->y.z = s[2];
    b->y.vx = s[3], b->y.vy = s[4], b->y.vz = s[5];
    b->y.qw = s[6], b->y.qx = s[7], b->y.qy = s[8], b->y.qz = s[9];
    b->y.roll = rpy[0], b->y.pitch = rpy[1], b->y.yaw = rpy[2];
    b->y.p = s[10], b->y.q = s[11], b->y.r = s[12];
}

void mr_body_reset(mr_body *b)
{
    const mr_airframe *af = &b->af;
    double q[4];
    int i;
    cosim_euler_to_quat(0.0, 0.0, af->yaw0, q);
    memset(b->s, 0, sizeof b->s);
    b->s[0] = af->x0, b->s[1] = af->y0, b->s[2] = af->z0;
    for (i = 0; i < 4; i++) {
        b->s[6 + i] = q[i];
    }
    for (i = 0; i < MR_MAX_ROTORS; i++) {
        b->u.omega[i] = 0.0;
    }
    b->time = 0.0;
    update_outputs(b);
}

int mr_body_init(mr_body *b, const mr_airframe *af)
{
    memset(b, 0, sizeof *b);
    b->p = *af;
    b->n = mr_airframe_resolve(af, &b->af, b->error, sizeof b->error);
    if (b->n < 0 || mr_mixer_init(&b->mixer, &b->af, b->error, sizeof b->error)) {
        return -1;
    }
    mr_body_reset(b);
    return 0;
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

void mr_body_wrench(const mr_body *b, double *out)
{
    mr_mixer_wrench(&b->mixer, b->u.omega, out);
}

typedef struct {
    const mr_body *b;
    double wr[4]; /* thrust, tau_x, tau_y, tau_z of the held rotor speeds */
} rhs_ctx;

/* the right-hand side */
static void deriv(const void *ctx_, const double *s, double *d)
{
    const rhs_ctx *ctx = ctx_;
    const mr_body *b = ctx->b;
    const double *wr = ctx->wr;
    const mr_airframe *af = &b->af;
    double m = af->mass, mg = m * af->gravity;
    double dx = af->drag[0], dy = af->drag[1], dz = af->drag[2];
    double ixx = af->inertia[0], iyy = af->inertia[1], izz = af->inertia[2];
    double c_p = izz - iyy, c_q = ixx - izz, c_r = iyy - ixx;
    double vx = s[3], vy = s[4], vz = s[5], qw = s[6], qx = s[7], qy = s[8], qz = s[9];
    double p = s[10], q = s[11], r = s[12], thrust = wr[0];
    double r02 = 2 * (qx * qz + qw * qy);
    double r12 = 2 * (qy * qz - qw * qx);
    double r22 = 1 - 2 * (qx * qx + qy * qy);
    double fx = r02 * thrust, fy = r12 * thrust, fz = r22 * thrust - mg;
    if (dx != 0.0 || dy != 0.0 || dz != 0.0) {
        /* body velocity, drag in the body frame, back to the world */
        double r00 = 1 - 2 * (qy * qy + qz * qz), r01 = 2 * (qx * qy - qw * qz);
        double r10 = 2 * (qx * qy + qw * qz), r11 = 1 - 2 * (qx * qx + qz * qz);
        double r20 = 2 * (qx * qz - qw * qy), r21 = 2 * (qy * qz + qw * qx);
        double bu = r00 * vx + r10 * vy + r20 * vz;
        double bv = r01 * vx + r11 * vy + r21 * vz;
        double bw = r02 * vx + r12 * vy + r22 * vz;
        bu = -dx * bu, bv = -dy * bv, bw = -dz * bw;
        fx += r00 * bu + r01 * bv + r02 * bw;
        fy += r10 * bu + r11 * bv + r12 * bw;
        fz += r20 * bu + r21 * bv + r22 * bw;
    }
    d[0] = vx, d[1] = vy, d[2] = vz;
    d[3] = fx / m, d[4] = fy / m, d[5] = fz / m;
    d[6] = 0.5 * (-qx * p - qy * q - qz * r);
    d[7] = 0.5 * (qw * p + qy * r - qz * q);
    d[8] = 0.5 * (qw * q + qz * p - qx * r);
    d[9] = 0.5 * (qw * r + qx * q - qy * p);
    d[10] = (wr[1] - c_p * q * r) / ixx;
    d[11] = (wr[2] - c_q * r * p) / iyy;
    d[12] = (wr[3] - c_r * p * q) / izz;
}

int mr_body_step(mr_body *b, double dt)
{
    double s[13], h, qn;
    long n, k;
    int i;
    char name[16];
    rhs_ctx ctx;
    if (cosim_check_positive(b->error, sizeof b->error, "dt", dt)) {
        return -1;
    }
    for (i = 0; i < b->n; i++) {
        snprintf(name, sizeof name, "omega_%d", i + 1);
        if (cosim_check_finite(b->error, sizeof b->error, name, b->u.omega[i])) {
            return -1;
        }
    }
    ctx.b = b;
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
