/* Wind at a multirotor: a constant mean wind with a direction, the 1-cos discrete gust and
 * Dryden turbulence. World frame x, y horizontal, z up; every speed in m/s.
 *
 *   wind(t) = W e(psi_m) + g(t) e(psi_g) + u(t) e(psi_m) + v(t) e_perp(psi_m) + w(t) e_z
 *
 * with e(psi) = (cos psi, sin psi, 0) (the direction the air moves towards, from +x to +y),
 * e_perp(psi) = (-sin psi, cos psi, 0) (to the left of the mean wind) and e_z = (0, 0, 1).
 *
 * Mean wind: W = mean_speed towards mean_heading (tunable: a host may change it between
 * steps, e.g. a wind shift at a scenario event).
 *
 * Discrete gust, the 1-cos shape (the "1-cosine" gust of MIL-F-8785C 3.7.4 / MIL-HDBK-1797
 * 4.9.2 and of CS-25.341, here as a function of time for a vehicle that is not flying through
 * it but hit by it):
 *
 *   g(t) = A/2 (1 - cos(2 pi (t - t0)/T))   for t0 <= t <= t0 + T, else 0
 *
 * A = gust_amplitude (its peak, at t0 + T/2), t0 = gust_start, T = gust_length (the whole
 * wave: the gust rises over T/2 and falls over T/2), towards gust_heading. All tunable.
 *
 * Dryden turbulence (MIL-F-8785C, 3.7.2 and 3.7.3; MIL-HDBK-1797, 4.9.1 and appendix,
 * low-altitude model, 10 ft <= h <= 1000 ft). The spectra, one-sided, of the components
 * along the mean wind (u), across it (v) and vertical (w) as functions of the angular
 * frequency omega [rad/s] of a field frozen in the air and swept past the vehicle at the
 * speed V (Taylor's hypothesis: spatial frequency Omega = omega / V):
 *
 *   Phi_u(omega) = sigma_u^2 2 L_u/(pi V) / (1 + (L_u omega/V)^2)
 *   Phi_v(omega) = sigma_v^2 L_v/(pi V) (1 + 3 (L_v omega/V)^2) / (1 + (L_v omega/V)^2)^2
 *   Phi_w(omega) = the same form as Phi_v with sigma_w, L_w
 *
 * (each integrates to sigma^2 over 0 <= omega < infinity). Scale lengths and intensities at
 * the altitude h in feet (MIL-F-8785C figures 10 and 11, low altitude):
 *
 *   L_w = h,  L_u = L_v = h / (0.177 + 0.000823 h)^1.2                 [ft]
 *   sigma_w = 0.1 W20,  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4
 *
 * with W20, the wind speed at 20 ft, of the turbulence level (MIL-F-8785C 3.7.3 / MIL-HDBK-1797
 * figure 263: light 15 kt, moderate 30 kt, severe 45 kt). Below 10 ft the values at 10 ft
 * are used (the model's lower bound); above 1000 ft (304.8 m, the medium/high-altitude model
 * with its exceedance-probability tables) is refused. 1 ft = 0.3048 m, 1 kt = 1852/3600 m/s.
 * V = sweep_speed, or the mean wind speed when sweep_speed is 0 (a hovering vehicle sees the
 * field carried past by the mean wind); V is fixed at initialisation.
 *
 * Shaping filters of unit-intensity white noise n (E n(t) n(t') = delta(t - t')):
 *
 *   u: sigma_u sqrt(2 L_u / V) / (1 + T_u s)                            (T = L/V)
 *   v: sigma_v sqrt(L_v / V) (1 + sqrt(3) T_v s) / (1 + T_v s)^2
 *
 * whose output spectra are pi Phi (the one-sided Phi above). Realisation and discretisation:
 * each filter is a linear stochastic differential equation, sampled exactly at the step h
 * (the discrete process has the continuous one's autocorrelation at the sample times, for
 * any h; no bilinear or Euler approximation):
 *
 *   u = sigma_u x,  dx = -a x dt + sqrt(2 a) dB,  a = V/L_u:
 *       x+ = e^{-a h} x + sqrt(1 - e^{-2 a h}) xi                     (xi ~ N(0, 1))
 *   v = sigma_v (sqrt(3) z1 + (1 - sqrt(3)) z2),
 *       z' = a [[-1, 0], [1, -1]] z + sqrt(a) (n, 0): two first-order stages in a row,
 *       1/(1 + T s) and 1/(1 + T s)^2 = the partial fractions of (1 + sqrt(3) T s)/(1 + T s)^2;
 *       stationary covariance P = [[1/2, 1/4], [1/4, 1/4]] (the Lyapunov equation), for which
 *       var v = sigma_v^2 (3/2 + 2 sqrt(3)(1 - sqrt(3))/4 + (1 - sqrt(3))^2/4) = sigma_v^2;
 *       z+ = Phi z + Lq xi2, Phi = e^{-r} [[1, 0], [r, 1]] (r = a h, the nilpotent part of the
 *       matrix exponential), Lq the Cholesky factor of Q = P - Phi P Phi^T (the exact noise
 *       covariance of one step)
 *   w: as v with sigma_w, L_w.
 *
 * The initial states are drawn from the stationary distributions (the turbulence is
 * stationary from the first sample). Three independent streams of the seeded generator of
 * fmus/sensors/prng.c (xoshiro256**, polar-method normals), one per component: the same
 * seed and the same steps give the same wind bit for bit. The turbulence is a
 * co-simulation model: it is sampled at the communication steps (a different step gives a
 * different realisation of the same process).
 */
#include "wind.h"

#include <math.h>
#include <string.h>

#define FT 0.3048             /* m per ft */
#define KT (1852.0 / 3600.0)  /* m/s per kt */
#define DEG (COSIM_PI / 180.0)
#define SQRT3 1.7320508075688772

#define P_(f) offsetof(wind_model, p.f)
#define Y_(f) offsetof(wind_model, y.f)
#define TUN(name, unit, desc, start) \
    { #name, unit, desc, COSIM_REAL, COSIM_PARAMETER, COSIM_TUNABLE, start, P_(name), NULL }
#define PAR(name, unit, desc, type, start) \
    { #name, unit, desc, type, COSIM_PARAMETER, COSIM_FIXED, start, P_(name), NULL }
#define OUT(name, unit, desc) \
    { #name, unit, desc, COSIM_REAL, COSIM_OUTPUT, COSIM_CONTINUOUS, 0.0, Y_(name), NULL }

static const cosim_variable VARIABLES[] = {
    TUN(mean_speed, "m/s", "speed of the mean wind", 0.0),
    TUN(mean_heading, "deg", "direction the mean wind blows towards, from world +x to +y", 0.0),
    TUN(gust_amplitude, "m/s", "peak speed of the 1-cos gust (0: no gust)", 0.0),
    TUN(gust_heading, "deg", "direction the gust blows towards, from world +x to +y", 0.0),
    TUN(gust_start, "s", "time the gust begins", 0.0),
    TUN(gust_length, "s", "duration of the gust (the whole 1-cos wave; peak at its middle)",
        1.0),
    { "turbulence", "", "Dryden turbulence level (MIL-F-8785C: W20 = 15, 30, 45 kt)",
      COSIM_CHOICE, COSIM_PARAMETER, COSIM_FIXED, 0, P_(turbulence),
      "none|light|moderate|severe" },
    PAR(altitude, "m", "height above the ground of the turbulence's intensities and scale "
        "lengths (low-altitude model: 3.048 m and below use 3.048 m; at most 304.8 m)",
        COSIM_REAL, 10.0),
    PAR(sweep_speed, "m/s", "speed the frozen turbulence field passes the vehicle (0 = the "
        "mean wind speed)", COSIM_REAL, 0.0),
    PAR(seed, "1", "seed of the turbulence (the same seed gives the same field)",
        COSIM_INTEGER, 1),
    OUT(wind_x, "m/s", "wind velocity x (world): mean + gust + turbulence"),
    OUT(wind_y, "m/s", "wind velocity y (world)"),
    OUT(wind_z, "m/s", "wind velocity z (world, up)"),
    OUT(gust, "m/s", "the gust's speed along gust_heading"),
    OUT(turb_u, "m/s", "Dryden turbulence along the mean wind"),
    OUT(turb_v, "m/s", "Dryden turbulence across the mean wind (horizontal, to its left)"),
    OUT(turb_w, "m/s", "Dryden turbulence, vertical (up)"),
};

const cosim_variable *wind_variables(size_t *n)
{
    *n = sizeof VARIABLES / sizeof VARIABLES[0];
    return VARIABLES;
}

void wind_params_default(wind_params *p)
{
    wind_model m;
    memset(&m, 0, sizeof m);
    cosim_apply_defaults(&m, VARIABLES, sizeof VARIABLES / sizeof VARIABLES[0], 0);
    *p = m.p;
}

/* the tunable parameters (checked again at every step) */
static int tunable_check(const wind_params *p, char *msg, size_t len)
{
    if (cosim_check_non_negative(msg, len, "mean_speed", p->mean_speed) ||
        cosim_check_finite(msg, len, "mean_heading", p->mean_heading) ||
        cosim_check_non_negative(msg, len, "gust_amplitude", p->gust_amplitude) ||
        cosim_check_finite(msg, len, "gust_heading", p->gust_heading) ||
        cosim_check_finite(msg, len, "gust_start", p->gust_start) ||
        cosim_check_positive(msg, len, "gust_length", p->gust_length)) {
        return -1;
    }
    return 0;
}

int wind_params_check(const wind_params *p, char *msg, size_t len)
{
    if (tunable_check(p, msg, len)) {
        return -1;
    }
    if (p->turbulence < WIND_NONE || p->turbulence > WIND_SEVERE) {
        return cosim_fail(msg, len, "turbulence must be one of none, light, moderate, severe "
                          "(0..3), got %d", p->turbulence);
    }
    if (cosim_check_range(msg, len, "altitude", p->altitude, 0.0, 1000.0 * FT) ||
        cosim_check_non_negative(msg, len, "sweep_speed", p->sweep_speed)) {
        return -1;
    }
    if (p->seed < 0) {
        return cosim_fail(msg, len, "seed must be an integer >= 0, got %d", p->seed);
    }
    if (p->turbulence != WIND_NONE && !(p->sweep_speed > 0.0 || p->mean_speed > 0.0)) {
        return cosim_fail(msg, len, "sweep_speed must be > 0 when there is turbulence and "
                          "mean_speed is 0 (the speed the turbulence passes the vehicle), got 0");
    }
    return 0;
}

int wind_dryden_parameters(int level, double altitude, double *out)
{
    static const double W20_KT[4] = {0.0, 15.0, 30.0, 45.0};
    double h, d, sw;
    if (level < WIND_NONE || level > WIND_SEVERE || !(altitude >= 0.0) ||
        !(altitude <= 1000.0 * FT)) {
        return -1;
    }
    h = cosim_pymax(altitude / FT, 10.0); /* [ft] */
    d = 0.177 + 0.000823 * h;
    sw = 0.1 * W20_KT[level] * KT;        /* [m/s] */
    out[0] = sw / pow(d, 0.4);
    out[1] = out[0];
    out[2] = sw;
    out[3] = h / pow(d, 1.2) * FT;        /* [m] */
    out[4] = out[3];
    out[5] = h * FT;
    return 0;
}

double wind_gust(double amplitude, double start, double length, double t)
{
    double s = t - start;
    if (!(s >= 0.0) || !(s <= length)) {
        return 0.0;
    }
    return 0.5 * amplitude * (1.0 - cos(2.0 * COSIM_PI * s / length));
}

double wind_dryden_psd(int axis, double sigma, double scale, double speed, double omega)
{
    double x = scale * omega / speed, x2 = x * x;
    if (axis == 0) {
        return sigma * sigma * 2.0 * scale / (COSIM_PI * speed) / (1.0 + x2);
    }
    return sigma * sigma * scale / (COSIM_PI * speed) * (1.0 + 3.0 * x2) /
           ((1.0 + x2) * (1.0 + x2));
}

void wind_dryden2_discrete(double a, double h, double *out)
{
    double r = a * h, e = exp(-r), e2 = e * e, one_e2 = -expm1(-2.0 * r);
    /* Q = P - Phi P Phi^T, P = [[1/2, 1/4], [1/4, 1/4]], Phi = e [[1, 0], [r, 1]] */
    double q11 = 0.5 * one_e2;
    double q12 = 0.25 * one_e2 - 0.5 * e2 * r;
    double q22 = 0.25 * one_e2 - 0.5 * e2 * r * (r + 1.0);
    double l11 = sqrt(q11), l21 = q11 > 0.0 ? q12 / l11 : 0.0;
    double l22sq = q22 - l21 * l21;
    out[0] = e;
    out[1] = e * r;
    out[2] = e;
    out[3] = l11;
    out[4] = l21;
    out[5] = l22sq > 0.0 ? sqrt(l22sq) : 0.0; /* (rounding near r = 0) */
}

/* the outputs at the model's time from the state and the parameters */
static void update_outputs(wind_model *m)
{
    const wind_params *p = &m->p;
    double cm = cos(p->mean_heading * DEG), sm = sin(p->mean_heading * DEG);
    double g = wind_gust(p->gust_amplitude, p->gust_start, p->gust_length, m->time);
    double u = m->sigma[0] * m->xu;
    double v = m->sigma[1] * (SQRT3 * m->xv[0] + (1.0 - SQRT3) * m->xv[1]);
    double w = m->sigma[2] * (SQRT3 * m->xw[0] + (1.0 - SQRT3) * m->xw[1]);
    double along = p->mean_speed + u;
    m->y.gust = g;
    m->y.turb_u = u, m->y.turb_v = v, m->y.turb_w = w;
    m->y.wind_x = along * cm - v * sm + g * cos(p->gust_heading * DEG);
    m->y.wind_y = along * sm + v * cm + g * sin(p->gust_heading * DEG);
    m->y.wind_z = w;
}

/* a draw from the stationary distribution of a v/w filter: N(0, P) */
static void stationary2(cosim_prng *g, double *z)
{
    double a = cosim_prng_normal(g), b = cosim_prng_normal(g);
    z[0] = sqrt(0.5) * a;
    z[1] = sqrt(0.125) * a + sqrt(0.125) * b; /* Cholesky of P: l21 = l22 = 1/sqrt(8) */
}

int wind_init(wind_model *m, const wind_params *p, double start_time)
{
    double d[6];
    int i;
    memset(m, 0, sizeof *m);
    if (wind_params_check(p, m->error, sizeof m->error) ||
        cosim_check_finite(m->error, sizeof m->error, "start_time", start_time)) {
        return -1;
    }
    m->p = *p;
    m->time = m->start_time = start_time;
    wind_dryden_parameters(p->turbulence, p->altitude, d);
    for (i = 0; i < 3; i++) {
        m->sigma[i] = d[i];
        m->scale[i] = d[3 + i];
        cosim_prng_seed(&m->rng[i], (unsigned long long)p->seed, (unsigned long long)i + 1);
    }
    m->speed = p->sweep_speed > 0.0 ? p->sweep_speed : p->mean_speed;
    if (p->turbulence != WIND_NONE) {
        m->xu = cosim_prng_normal(&m->rng[0]);
        stationary2(&m->rng[1], m->xv);
        stationary2(&m->rng[2], m->xw);
    }
    update_outputs(m);
    return 0;
}

/* one exact step of a v/w filter */
static void step2(cosim_prng *g, double a, double h, double *z)
{
    double c[6], n1 = cosim_prng_normal(g), n2 = cosim_prng_normal(g);
    double z0 = z[0], z1 = z[1];
    wind_dryden2_discrete(a, h, c);
    z[0] = c[0] * z0 + c[3] * n1;
    z[1] = c[1] * z0 + c[2] * z1 + c[4] * n1 + c[5] * n2;
}

int wind_step(wind_model *m, double dt)
{
    if (cosim_check_positive(m->error, sizeof m->error, "dt", dt) ||
        tunable_check(&m->p, m->error, sizeof m->error)) {
        return -1;
    }
    if (m->p.turbulence != WIND_NONE) {
        double au = m->speed / m->scale[0], e = exp(-au * dt);
        m->xu = e * m->xu + sqrt(-expm1(-2.0 * au * dt)) * cosim_prng_normal(&m->rng[0]);
        step2(&m->rng[1], m->speed / m->scale[1], dt, m->xv);
        step2(&m->rng[2], m->speed / m->scale[2], dt, m->xw);
    }
    m->time += dt;
    update_outputs(m);
    return 0;
}
