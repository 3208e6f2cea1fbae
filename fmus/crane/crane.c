/* Nonlinear 3D overhead crane (INTECO 3D crane family) and the paper's section 7 set-up.
 *
 * Coordinates: rail (bridge) position X along world x, cart (trolley) position Y along world
 * y, cable length R, swing angles alpha, beta. The suspension point is s = (X, Y, 0) and the
 * payload
 *
 *   p = s + R u(alpha, beta),   u = (sin a cos b, sin b, -cos a cos b)
 *
 * (alpha: swing in the x-z plane, beta: out of it; the total swing from the vertical is
 * Theta with cos Theta = cos a cos b). With the cable straight and massless, the payload
 * equations are the projections of m (p'' + g e3) = -T u on the tangents dp/da = R u_a,
 * dp/db = R u_b (u_a.u_b = 0, |u_a| = cos b, |u_b| = 1):
 *
 *   R cos b a'' + 2 R' cos b a' - 2 R sin b a' b' + cos a X'' + g sin a = 0
 *   R b'' + 2 R' b' + R sin b cos b a'^2 - sin a sin b X'' + cos b Y'' + g cos a sin b = 0
 *
 * Small angles, constant R: a'' = -(g a + X'')/R, a pendulum of w0 = sqrt(g/R).
 *
 * Inputs (mode 0, the paper's section 7 feed-forward set-up): rail and cart accelerations ax,
 * ay and the cable-length acceleration ar are imposed (the drives follow them exactly, as in
 * the paper, which neglects the actuator dynamics). The drive forces needed for that,
 * force_x = (m_rail + m_cart) X'' + b_x X' + m p_x'' and force_y = m_cart Y'' + b_y Y' +
 * m p_y'', are outputs (they give the torque/energy cost). Mode 1 drives rail and cart by the
 * forces fx, fy instead (the full coupled Lagrangian: the four accelerations are solved from a
 * linear system at every evaluation); the cable length stays acceleration-driven.
 *
 * Integration: classical RK4, sub-steps of at most max_substep (default 1 ms), inputs held.
 * The arithmetic follows the former Python model's order (bit-identical to it).
 *
 * Defaults: the INTECO 3D Crane laboratory set-up as modelled in its user's manual (masses of
 * payload, cart and rail; rail/cart friction coefficients; to be checked against a given
 * unit); the cable length is a free parameter (the INTECO lift range is about 0.5 m).
 */
#include "crane.h"

#include <math.h>
#include <string.h>

#define P_(f) offsetof(crane_model, p.f)
#define Y_(f) offsetof(crane_model, y.f)
#define PAR(name, field, unit, desc, type, start) \
    { name, unit, desc, type, COSIM_PARAMETER, COSIM_FIXED, start, P_(field), NULL }
#define TUN(name, field, unit, desc, type, start) \
    { name, unit, desc, type, COSIM_PARAMETER, COSIM_TUNABLE, start, P_(field), NULL }
#define IN(name, unit, desc) \
    { #name, unit, desc, COSIM_REAL, COSIM_INPUT, COSIM_CONTINUOUS, 0.0, \
      offsetof(crane_model, u.name), NULL }
#define OUT(name, unit, desc) \
    { #name, unit, desc, COSIM_REAL, COSIM_OUTPUT, COSIM_CONTINUOUS, 0.0, Y_(name), NULL }

static const cosim_variable VARIABLES[] = {
    /* INTECO 3D crane: 1.0 kg payload, 1.155 kg cart, 2.2 kg rail. The payload mass is
     * tunable (a load taken on or set down during a run, checked again at every step): the
     * cable is massless and the payload a point, so its position and velocity stay continuous
     * and only what m multiplies changes at once -- the drive forces' m p'' terms and the
     * payload's energy; in mode 0 the swing does not depend on m at all (the equations above
     * are m-free), in mode 1 the coupled accelerations do. */
    TUN("payload_mass", payload_mass, "kg", "payload mass (tunable: a load taken on or set "
        "down during the run)", COSIM_REAL, 1.0),
    PAR("cart_mass", cart_mass, "kg", "cart (trolley) mass", COSIM_REAL, 1.155),
    PAR("rail_mass", rail_mass, "kg", "moving rail (bridge) mass", COSIM_REAL, 2.2),
    /* INTECO model: T_x = 100, T_y = 82 N s/m */
    PAR("friction_x", friction_x, "N.s/m", "viscous friction of the rail drive", COSIM_REAL,
        100.0),
    PAR("friction_y", friction_y, "N.s/m", "viscous friction of the cart drive", COSIM_REAL,
        82.0),
    /* named length0 because length is an output */
    PAR("length0", length, "m", "cable length at the start", COSIM_REAL, 0.5),
    PAR("length_min", length_min, "m", "shortest admissible cable length", COSIM_REAL, 0.05),
    PAR("gravity", gravity, "m/s2", "gravitational acceleration", COSIM_REAL, 9.81),
    PAR("mode", mode, "1", "0 = accelerations ax, ay imposed, 1 = forces fx, fy drive",
        COSIM_INTEGER, 0),
    PAR("x0", x0, "m", "initial rail position", COSIM_REAL, 0.0),
    PAR("y0", y0, "m", "initial cart position", COSIM_REAL, 0.0),
    PAR("alpha0", alpha0, "rad", "initial swing angle alpha (x-z plane)", COSIM_REAL, 0.0),
    PAR("beta0", beta0, "rad", "initial swing angle beta (out of the x-z plane)", COSIM_REAL,
        0.0),
    PAR("alpha_dot0", alpha_dot0, "rad/s", "initial swing rate of alpha", COSIM_REAL, 0.0),
    PAR("beta_dot0", beta_dot0, "rad/s", "initial swing rate of beta", COSIM_REAL, 0.0),
    PAR("max_substep", max_substep, "s", "longest internal integration sub-step", COSIM_REAL,
        1.0e-3),
    IN(ax, "m/s2", "rail (bridge) acceleration along x (mode 0)"),
    IN(ay, "m/s2", "cart (trolley) acceleration along y (mode 0)"),
    IN(fx, "N", "rail drive force along x (mode 1)"),
    IN(fy, "N", "cart drive force along y (mode 1)"),
    IN(ar, "m/s2", "cable length acceleration (0 = constant length)"),
    OUT(x_rail, "m", "rail (bridge) position x"),
    OUT(vx_rail, "m/s", "rail (bridge) velocity"),
    OUT(y_cart, "m", "cart (trolley) position y"),
    OUT(vy_cart, "m/s", "cart (trolley) velocity"),
    OUT(length, "m", "cable length"),
    OUT(alpha, "rad", "swing angle alpha (x-z plane)"),
    OUT(beta, "rad", "swing angle beta (out of the x-z plane)"),
    OUT(alpha_dot, "rad/s", "swing rate of alpha"),
    OUT(beta_dot, "rad/s", "swing rate of beta"),
    OUT(theta, "rad", "total swing from the vertical"),
    OUT(payload_x, "m", "payload position x"),
    OUT(payload_y, "m", "payload position y"),
    OUT(payload_z, "m", "payload position z (up, suspension point at 0)"),
    OUT(length_dot, "m/s", "cable length rate"),
    OUT(force_x, "N", "rail drive force"),
    OUT(force_y, "N", "cart drive force"),
    OUT(ax_rail, "m/s2", "rail acceleration"),
    OUT(ay_cart, "m/s2", "cart acceleration"),
    OUT(energy, "J", "mechanical energy of the payload"),
};

const cosim_variable *crane_variables(size_t *n)
{
    *n = sizeof VARIABLES / sizeof VARIABLES[0];
    return VARIABLES;
}

void crane_params_default(crane_params *p)
{
    crane_model c;
    memset(&c, 0, sizeof c);
    cosim_apply_defaults(&c, VARIABLES, sizeof VARIABLES / sizeof VARIABLES[0], 0);
    *p = c.p;
}

int crane_params_check(const crane_params *p, char *msg, size_t len)
{
    const char *pos[] = {"payload_mass", "length", "length_min", "gravity", "max_substep"};
    const double posv[] = {p->payload_mass, p->length, p->length_min, p->gravity,
                           p->max_substep};
    const char *nn[] = {"cart_mass", "rail_mass", "friction_x", "friction_y"};
    const double nnv[] = {p->cart_mass, p->rail_mass, p->friction_x, p->friction_y};
    char b1[40], b2[40];
    int i;
    for (i = 0; i < 5; i++) {
        if (cosim_check_positive(msg, len, pos[i], posv[i])) {
            return -1;
        }
    }
    for (i = 0; i < 4; i++) {
        if (cosim_check_non_negative(msg, len, nn[i], nnv[i])) {
            return -1;
        }
    }
    if (p->length < p->length_min) {
        return cosim_fail(msg, len, "length must be >= length_min=%s, got %s",
                          cosim_repr(p->length_min, b1, sizeof b1),
                          cosim_repr(p->length, b2, sizeof b2));
    }
    if (cosim_check_flag(msg, len, "mode", p->mode) ||
        cosim_check_finite(msg, len, "x0", p->x0) || cosim_check_finite(msg, len, "y0", p->y0) ||
        cosim_check_finite(msg, len, "alpha_dot0", p->alpha_dot0) ||
        cosim_check_finite(msg, len, "beta_dot0", p->beta_dot0) ||
        cosim_check_range(msg, len, "alpha0", p->alpha0, -1.5, 1.5) ||
        cosim_check_range(msg, len, "beta0", p->beta0, -1.5, 1.5)) {
        return -1;
    }
    if (p->mode == 1 && !(p->cart_mass + p->rail_mass > 0.0)) {
        return cosim_fail(msg, len, "cart_mass + rail_mass must be > 0 in mode 1 (force input)");
    }
    if (p->mode == 1 && !(p->cart_mass > 0.0)) {
        return cosim_fail(msg, len, "cart_mass must be > 0 in mode 1 (force input)");
    }
    return 0;
}

double crane_omega0(const crane_params *p)
{
    return sqrt(p->gravity / p->length);
}

/* (X'', Y'', a'', b'', force_x, force_y) for the state s; (u1, u2) = (ax, ay) in mode 0 or
 * (fx, fy) in mode 1 */
static void accelerations(const crane_model *c, const double *s, double u1, double u2,
                          double ar, double *out)
{
    const crane_params *p = &c->p;
    double g = p->gravity, m = p->payload_mass, mx = p->rail_mass + p->cart_mass;
    double my = p->cart_mass, bx = p->friction_x, by = p->friction_y;
    double vx = s[1], vy = s[3], R = s[4], vR = s[5], a = s[6], da = s[7], b = s[8], db = s[9];
    double sa = sin(a), ca = cos(a), sb = sin(b), cb = cos(b);
    /* u = (sa cb, sb, -ca cb), u_a = (ca cb, 0, sa cb), u_b = (-sa sb, cb, ca sb),
     * u_aa = (-sa cb, 0, ca cb), u_ab = (-ca sb, 0, -sa sb), u_bb = (-sa cb, -sb, ca cb) */
    double ua0 = ca * cb, ua2 = sa * cb;
    double ub0 = -sa * sb, ub1 = cb, ub2 = ca * sb;
    double uaa0 = -sa * cb, uaa2 = ca * cb;
    double uab0 = -ca * sb, uab2 = -sa * sb;
    double ubb0 = -sa * cb, ubb1 = -sb, ubb2 = ca * cb;
    double vR2 = 2.0 * vR;
    double rest0 = ar * (sa * cb) + vR2 * (ua0 * da + ub0 * db) +
                   R * (uaa0 * da * da + 2.0 * uab0 * da * db + ubb0 * db * db);
    double rest1 = ar * sb + vR2 * (ub1 * db) + R * (ubb1 * db * db);
    double rest2 = ar * (-ca * cb) + vR2 * (ua2 * da + ub2 * db) +
                   R * (uaa2 * da * da + 2.0 * uab2 * da * db + ubb2 * db * db);
    double qa = ua0 * rest0 + ua2 * (rest2 + g); /* u_a.(rest + g e3), u_a,y = 0 */
    double qb = ub0 * rest0 + ub1 * rest1 + ub2 * (rest2 + g);
    double ra = R * cb * cb;
    double xdd, ydd, add, bdd, pxdd, pydd;
    if (p->mode == 0) {
        xdd = u1, ydd = u2;
    } else {
        /* a'' = -(qa + ua_x X'')/ra, b'' = -(qb + ub_x X'' + ub_y Y'')/R,
         * p_x'' = c0x + cxx X'' + cxy Y'', p_y'' = c0y + cyx X'' + cyy Y'';
         * mx X'' + m p_x'' = fx - bx X', my Y'' + m p_y'' = fy - by Y' */
        double c0x = rest0 - R * ua0 * qa / ra - ub0 * qb;
        double cxx = 1.0 - R * ua0 * ua0 / ra - ub0 * ub0;
        double cxy = -ub0 * ub1;
        double c0y = rest1 - ub1 * qb;
        double cyx = -ub1 * ub0;
        double cyy = 1.0 - ub1 * ub1;
        double a11 = mx + m * cxx, a12 = m * cxy, a21 = m * cyx, a22 = my + m * cyy;
        double r1 = u1 - bx * vx - m * c0x, r2 = u2 - by * vy - m * c0y;
        double det = a11 * a22 - a12 * a21;
        xdd = (r1 * a22 - a12 * r2) / det;
        ydd = (a11 * r2 - a21 * r1) / det;
    }
    add = -(qa + ua0 * xdd) / ra;
    bdd = -(qb + ub0 * xdd + ub1 * ydd) / R;
    pxdd = xdd + rest0 + R * (ua0 * add + ub0 * bdd);
    pydd = ydd + rest1 + R * (ub1 * bdd);
    out[0] = xdd, out[1] = ydd, out[2] = add, out[3] = bdd;
    out[4] = mx * xdd + bx * vx + m * pxdd;
    out[5] = my * ydd + by * vy + m * pydd;
}

static void held(const crane_model *c, double *u1, double *u2)
{
    *u1 = c->p.mode == 0 ? c->u.ax : c->u.fx;
    *u2 = c->p.mode == 0 ? c->u.ay : c->u.fy;
}

static void deriv(const void *ctx, const double *s, double *d)
{
    const crane_model *c = ctx;
    double u1, u2, acc[6];
    held(c, &u1, &u2);
    accelerations(c, s, u1, u2, c->u.ar, acc);
    d[0] = s[1], d[1] = acc[0], d[2] = s[3], d[3] = acc[1], d[4] = s[5], d[5] = c->u.ar;
    d[6] = s[7], d[7] = acc[2], d[8] = s[9], d[9] = acc[3];
}

void crane_derivatives(const crane_model *c, const double *s, double *ds)
{
    deriv(c, s, ds);
}

void crane_outputs_update(crane_model *c)
{
    const double *s = c->s;
    double u1, u2, acc[6];
    double X = s[0], vx = s[1], Y = s[2], vy = s[3], R = s[4], vR = s[5];
    double a = s[6], da = s[7], b = s[8], db = s[9], m = c->p.payload_mass;
    double sa = sin(a), ca = cos(a), sb = sin(b), cb = cos(b), v[3], u[3], ua[3], ub[3];
    double vs[3] = {vx, vy, 0.0};
    int k;
    held(c, &u1, &u2);
    accelerations(c, s, u1, u2, c->u.ar, acc);
    c->y.x_rail = s[0], c->y.vx_rail = s[1], c->y.y_cart = s[2], c->y.vy_cart = s[3];
    c->y.length = s[4], c->y.alpha = s[6], c->y.beta = s[8], c->y.alpha_dot = s[7];
    c->y.beta_dot = s[9];
    /* Theta = angle between the cable and the downward vertical (atan2: exact for tiny Theta) */
    c->y.theta = atan2(cosim_hypot(sa * cb, sb), ca * cb);
    c->y.payload_x = X + R * sin(a) * cos(b);
    c->y.payload_y = Y + R * sin(b);
    c->y.payload_z = -R * cos(a) * cos(b);
    c->y.length_dot = s[5];
    c->y.force_x = acc[4], c->y.force_y = acc[5], c->y.ax_rail = acc[0], c->y.ay_cart = acc[1];
    /* kinetic + potential energy of the payload (zero potential at the rail level) */
    u[0] = sa * cb, u[1] = sb, u[2] = -ca * cb;
    ua[0] = ca * cb, ua[1] = 0.0, ua[2] = sa * cb;
    ub[0] = -sa * sb, ub[1] = cb, ub[2] = ca * sb;
    for (k = 0; k < 3; k++) {
        v[k] = vs[k] + vR * u[k] + R * (ua[k] * da + ub[k] * db);
    }
    c->y.energy = 0.5 * m * (pow(v[0], 2) + pow(v[1], 2) + pow(v[2], 2)) +
                  m * c->p.gravity * (-R * ca * cb);
}

void crane_reset(crane_model *c)
{
    const crane_params *p = &c->p;
    double s[10] = {0.0};
    s[0] = p->x0, s[2] = p->y0, s[4] = p->length, s[6] = p->alpha0, s[7] = p->alpha_dot0;
    s[8] = p->beta0, s[9] = p->beta_dot0;
    memcpy(c->s, s, sizeof s);
    memset(&c->u, 0, sizeof c->u);
    c->time = 0.0;
    crane_outputs_update(c);
}

int crane_init(crane_model *c, const crane_params *p)
{
    memset(c, 0, sizeof *c);
    if (crane_params_check(p, c->error, sizeof c->error)) {
        return -1;
    }
    c->p = *p;
    crane_reset(c);
    return 0;
}

int crane_step(crane_model *c, double dt)
{
    double s[10], h;
    const double *uv = &c->u.ax;
    const char *in[] = {"ax", "ay", "ar", "fx", "fy"};
    char b1[40];
    long n, k;
    int i;
    if (cosim_check_positive(c->error, sizeof c->error, "dt", dt) ||
        cosim_check_positive(c->error, sizeof c->error, "payload_mass", c->p.payload_mass)) {
        return -1; /* payload_mass is tunable: a value set between steps is checked here */
    }
    for (i = 0; i < 5; i++) {
        if (cosim_check_finite(c->error, sizeof c->error, in[i], uv[i])) {
            return -1;
        }
    }
    memcpy(s, c->s, sizeof s); /* the state changes only if the whole step succeeds */
    n = cosim_substeps(dt, c->p.max_substep);
    h = dt / (double)n;
    for (k = 0; k < n; k++) {
        cosim_rk4_step(10, s, h, deriv, c);
        if (s[4] < c->p.length_min) {
            return cosim_fail(c->error, sizeof c->error,
                              "crane: cable length %.4g m fell below length_min=%s m", s[4],
                              cosim_repr(c->p.length_min, b1, sizeof b1));
        }
    }
    for (i = 0; i < 10; i++) {
        if (!isfinite(s[i])) {
            return cosim_fail(c->error, sizeof c->error,
                              "crane: state became non-finite (check inputs)");
        }
    }
    memcpy(c->s, s, sizeof s);
    c->time += dt;
    crane_outputs_update(c);
    return 0;
}

int crane_feedforward(crane_model *c, size_t n, const double *t, const double *ax,
                      const double *ay, const double *ar, double *out)
{
    size_t i, k;
    const double *y = &c->y.x_rail;
    if (c->p.mode != 0) {
        return cosim_fail(c->error, sizeof c->error,
                          "mode must be 0 (acceleration inputs) for the feed-forward run");
    }
    c->u.ax = ax[0], c->u.ay = ay[0], c->u.ar = ar[0];
    crane_outputs_update(c);
    for (k = 0; k < CRANE_N_OUTPUTS; k++) {
        out[k * n] = y[k];
    }
    for (i = 0; i + 1 < n; i++) {
        c->u.ax = 0.5 * (ax[i] + ax[i + 1]);
        c->u.ay = 0.5 * (ay[i] + ay[i + 1]);
        c->u.ar = 0.5 * (ar[i] + ar[i + 1]);
        if (crane_step(c, t[i + 1] - t[i])) {
            return -1;
        }
        c->u.ax = ax[i + 1], c->u.ay = ay[i + 1], c->u.ar = ar[i + 1];
        crane_outputs_update(c);
        for (k = 0; k < CRANE_N_OUTPUTS; k++) {
            out[k * n + i + 1] = y[k];
        }
    }
    return 0;
}
