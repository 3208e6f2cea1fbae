/* BLDC motor with a propeller load: the paper's eqs. (3)-(11), and a digital ESC speed loop.
 *
 * Equations (SI units), per motor:
 *
 *   electrical, eq. (3):   v = L_e di/dt + R_e i + K_b w
 *   mechanical, eq. (4):   K_tau i - tau_L = J_M dw/dt + gamma_M w
 *   load (rotor), eq. (5): tau_L = J_R dw/dt + K_d w|w|   (w|w| keeps the drag opposing the spin)
 *
 * so (J_M + J_R) dw/dt = K_tau i - gamma_M w - K_d w|w|.
 *
 * Integration. The state x = (i, w) is advanced with the exponential Rosenbrock-Euler method
 * x+ = x + h phi1(h A) f(x), A = df/dx evaluated at the start of each sub-step,
 * phi1(z) = (e^z - 1)/z computed in closed form for the 2x2 Jacobian (Newton divided
 * differences of its eigenvalues). The scheme is exact for the linear part (so the electrical
 * time constant L_e/R_e = 0.5 ms imposes no step-size limit, it is integrated exactly),
 * second-order accurate in the only nonlinearity K_d w|w|, and L-stable. Sub-steps are at most
 * max_substep long (default 0.25 ms); with the default parameters the result after a 0.2 s
 * transient differs between caller steps of 10 us, 1 ms and 20 ms by less than 1e-5 relative
 * in w and i (tests/test_bldc.py): the stated tolerance is 1e-4 relative.
 *
 * Inputs are held constant over a call of bldc_step (zero-order hold). In mode 1 the ESC is a
 * sampled-data PI speed controller with optional voltage feed-forward, updated at esc_rate (Hz)
 * on its own clock, with the voltage saturated to [0, v_supply] (or +-v_supply when
 * esc_bidirectional) and conditional-integration anti-windup; the motor integration is split
 * at every ESC tick, so the closed loop does not depend on the caller's step either.
 *
 * Stationary solution (eq. 8 with the transient side 0): v = K_b w + R_e (gamma_M w +
 * K_d w|w|)/K_tau. Settling time (eqs. 9-11): with J = J_M + J_R, B = L_e J,
 * C = R_e J + L_e gamma_M, D = L_e K_d, the transient side of eq. (8) is
 * B w'' + (C + D w) w' = 0, once integrated B w' = B E - C w - D w^2/2, a Riccati equation
 * whose solution is eq. (9), w(t) = -C/D - (A B/D) tanh(A (T_h - t)/2) with
 * A = sqrt(C^2/B^2 + 2 D E/B). Requiring w(inf) = w_stat gives E = (C w_stat + D w_stat^2/2)/B
 * and A = (C + D w_stat)/B, so P = 2 pi/A. (Eq. 11 of the paper writes B D E/B^2 where eq. 9
 * has 2 D E/B: its E is twice this one; both give the same A.)
 *
 * The arithmetic is written in the order of the former Python model (cosim.models.bldc before
 * the C core), so results are bit-identical to it: `x ** 2` there is pow(x, 2) here, Python's
 * min/max are cosim_pymin/cosim_pymax.
 *
 * Faults (tunable parameters: a host may set them between communication steps, FMI 2.0
 * variability "tunable"; all off by default, and then every result is bit for bit what it
 * was without them):
 *
 *   efficiency eta in [0, 1]  a damaged or slipping propeller: its thrust and its drag torque
 *                             both scale by eta (blade-element theory: both are proportional
 *                             to the lift of the blade sections, so a lost or bent blade tip
 *                             lowers them together). Here the load torque becomes
 *                             eta K_d w|w|; the thrust is the body's (fmus/multirotor_body):
 *                             the output thrust_efficiency = eta is wired to the body's
 *                             thrust_efficiency_<i> input, which scales k_T w^2 and k_Q w^2.
 *                             Under the ESC's speed loop the rotor keeps its speed with less
 *                             current: the vehicle loses the thrust.
 *   winding_open              an open armature circuit (a broken phase lead or solder joint):
 *                             no current can flow, i = 0 from the moment it opens (the
 *                             inductor's current is interrupted: modelled as a jump to 0, the
 *                             arc lasting microseconds), so no electromagnetic torque and no
 *                             power: J dw/dt = -gamma_M w - eta K_d w|w| (the rotor coasts
 *                             down under its drag).
 *   rotor_stuck               a seized bearing or a blocked propeller: w = 0 from the moment it
 *                             locks (a jump: the lock absorbs the rotor's momentum), dw/dt = 0;
 *                             the winding sees no back-EMF, L_e di/dt = v - R_e i, so the ESC
 *                             drives the stall current v/R_e (its PI winds up to v_supply).
 *   esc_cutoff                the ESC's bridge switches off the drive (a low-voltage or thermal
 *                             cut): it applies 0 V with the low-side switches closed, so the
 *                             windings are shorted, L_e di/dt = -R_e i - K_b w: the back-EMF
 *                             drives a braking current and the rotor stops within a few
 *                             mechanical time constants (an ESC with "brake" on; the free-
 *                             wheeling cut of one with brake off is winding_open's physics).
 *                             The ESC's integrator restarts from 0 when the cut ends (a re-arm).
 *
 * The jumps (i = 0, w = 0) happen at the start of the first step after the fault is set (in
 * model exchange at the event where it is set, fmi2NewDiscreteStates): both interfaces at the
 * same communication point. In a sub-step with a fault the exponential Rosenbrock-Euler
 * increment uses the Jacobian of the faulted equations (an open winding: the current row is
 * 0; a stuck rotor: the speed row is 0), still exact for their linear part.
 *
 * Default parameters: a Holybro 2216 KV920 motor with a 10x4.5" propeller on a 4S battery, the
 * power train of the Holybro X500 (V2) kit, made consistent with PX4's x500 Gazebo model
 * (PX4-gazebo-models, models/x500_base/model.sdf): see the variable table below.
 */
#include "bldc_motor.h"

#include <complex.h>
#include <math.h>
#include <string.h>

/* PX4 x500 Gazebo model: motorConstant [N s2] and momentConstant [m] (reaction torque =
 * momentConstant x thrust) */
#define X500_MOTOR_CONSTANT 8.54858e-06
#define X500_MOMENT_CONSTANT 0.016

#define P_(f) offsetof(bldc_motor, p.f)
#define U_(f) offsetof(bldc_motor, u.f)
#define Y_(f) offsetof(bldc_motor, y.f)
#define PAR(name, unit, desc, type, start) \
    { #name, unit, desc, type, COSIM_PARAMETER, COSIM_FIXED, start, P_(name), NULL }
#define IN(name, unit, desc) \
    { #name, unit, desc, COSIM_REAL, COSIM_INPUT, COSIM_CONTINUOUS, 0.0, U_(name), NULL }
#define TUN(name, unit, desc, type, start) \
    { #name, unit, desc, type, COSIM_PARAMETER, COSIM_TUNABLE, start, P_(name), NULL }
#define OUT(name, field, unit, desc) \
    { name, unit, desc, COSIM_REAL, COSIM_OUTPUT, COSIM_CONTINUOUS, 0.0, Y_(field), NULL }

static const cosim_variable VARIABLES[] = {
    /* 2216 KV920-class datasheets give about 0.1 Ohm */
    PAR(R_e, "Ohm", "armature (phase-to-phase) resistance", COSIM_REAL, 0.1),
    /* estimate for this motor size (not in the datasheet): L/R = 0.5 ms */
    PAR(L_e, "H", "armature inductance", COSIM_REAL, 5.0e-5),
    /* 60 / (2 pi KV) with KV = 920 rpm/V */
    PAR(K_b, "V.s/rad", "back-EMF constant", COSIM_REAL, 60.0 / (2.0 * COSIM_PI * 920.0)),
    /* equal to K_b in SI units for an ideal machine */
    PAR(K_tau, "N.m/A", "torque constant", COSIM_REAL, 60.0 / (2.0 * COSIM_PI * 920.0)),
    /* about a 20 g bell at 12 mm radius (estimate) */
    PAR(J_M, "kg.m2", "motor rotor inertia", COSIM_REAL, 3.0e-6),
    /* x500 Gazebo model rotor link izz */
    PAR(J_R, "kg.m2", "propeller inertia", COSIM_REAL, 2.649858234714004e-05),
    /* from a no-load current of about 0.4 A at about 960 rad/s (datasheet) */
    PAR(gamma_M, "N.m.s/rad", "viscous friction coefficient", COSIM_REAL, 4.0e-6),
    /* k_Q = momentConstant x motorConstant of the x500 model */
    PAR(K_d, "N.m.s2/rad2", "propeller drag coefficient (load torque K_d w|w|)", COSIM_REAL,
        X500_MOMENT_CONSTANT * X500_MOTOR_CONSTANT),
    /* 4S LiPo nominal */
    PAR(v_supply, "V", "supply voltage, the ESC output saturates there", COSIM_REAL, 14.8),
    PAR(mode, "1", "0 = the voltage input drives the motor, 1 = ESC follows omega_ref",
        COSIM_INTEGER, 1),
    /* with esc_ki a PI whose zero cancels the mechanical pole at hover (ki/kp = 1/tau_m,
     * tau_m = 23 ms): first-order closed loop with a time constant of about 12.5 ms at hover,
     * PX4's x500 timeConstantUp */
    PAR(esc_kp, "V.s/rad", "ESC speed loop proportional gain", COSIM_REAL, 0.0228),
    PAR(esc_ki, "V/rad", "ESC speed loop integral gain", COSIM_REAL, 1.0),
    PAR(esc_feedforward, "1", "1 = ESC adds the stationary voltage of omega_ref", COSIM_INTEGER,
        0),
    PAR(esc_bidirectional, "1", "1 = ESC may apply negative voltage, 0 = [0, v_supply]",
        COSIM_INTEGER, 0),
    PAR(esc_rate, "Hz", "ESC control loop rate", COSIM_REAL, 8000.0),
    PAR(omega0, "rad/s", "initial rotor speed (initial current is stationary there)",
        COSIM_REAL, 0.0),
    PAR(max_substep, "s", "longest internal integration sub-step", COSIM_REAL, 2.5e-4),
    IN(voltage, "V", "terminal voltage (used in mode 0)"),
    IN(omega_ref, "rad/s", "rotor speed reference of the ESC (used in mode 1)"),
    OUT("omega", omega, "rad/s", "rotor angular speed"),
    OUT("current", current, "A", "armature current"),
    OUT("torque", torque, "N.m", "load torque on the motor shaft (propeller inertia and drag)"),
    OUT("power", power, "W", "electrical input power v*i"),
    OUT("energy", energy, "J", "electrical energy drawn since the start"),
    OUT("applied_voltage", voltage, "V", "voltage applied to the motor (input or ESC output)"),
    OUT("omega_dot", omega_dot, "rad/s2", "rotor angular acceleration"),
    /* faults: tunable, appended after the rows of before (fmu.c's state rows stay) */
    TUN(efficiency, "1", "fault: thrust/torque efficiency of the propeller, 0..1 (1 = intact; "
        "scales the drag torque here and, through thrust_efficiency, the body's thrust)",
        COSIM_REAL, 1.0),
    TUN(winding_open, "1", "fault: the armature circuit is open (no current, no torque: the "
        "rotor coasts down)", COSIM_BOOLEAN, 0),
    TUN(rotor_stuck, "1", "fault: the rotor is mechanically locked (speed 0; the ESC drives "
        "the stall current)", COSIM_BOOLEAN, 0),
    TUN(esc_cutoff, "1", "fault: the ESC cuts the drive (0 V, windings shorted: the rotor is "
        "braked)", COSIM_BOOLEAN, 0),
    OUT("thrust_efficiency", thrust_efficiency, "1", "the propeller's thrust/torque efficiency "
        "(the body's thrust_efficiency input of this rotor)"),
};

const cosim_variable *bldc_variables(size_t *n)
{
    *n = sizeof VARIABLES / sizeof VARIABLES[0];
    return VARIABLES;
}

void bldc_params_default(bldc_params *p)
{
    bldc_motor m;
    memset(&m, 0, sizeof m);
    cosim_apply_defaults(&m, VARIABLES, sizeof VARIABLES / sizeof VARIABLES[0], 0);
    *p = m.p;
}

/* the fault parameters (tunable: checked again at every step) */
static int bldc_faults_check(const bldc_params *p, char *msg, size_t len)
{
    if (cosim_check_range(msg, len, "efficiency", p->efficiency, 0.0, 1.0) ||
        cosim_check_flag(msg, len, "winding_open", p->winding_open) ||
        cosim_check_flag(msg, len, "rotor_stuck", p->rotor_stuck) ||
        cosim_check_flag(msg, len, "esc_cutoff", p->esc_cutoff)) {
        return -1;
    }
    return 0;
}

int bldc_params_check(const bldc_params *p, char *msg, size_t len)
{
    const char *pos_names[] = {"R_e", "L_e", "K_b", "K_tau", "v_supply", "esc_rate",
                               "max_substep"};
    const double pos[] = {p->R_e, p->L_e, p->K_b, p->K_tau, p->v_supply, p->esc_rate,
                          p->max_substep};
    const char *nn_names[] = {"J_M", "J_R", "gamma_M", "K_d", "esc_kp", "esc_ki"};
    const double nn[] = {p->J_M, p->J_R, p->gamma_M, p->K_d, p->esc_kp, p->esc_ki};
    size_t i;
    for (i = 0; i < sizeof pos / sizeof pos[0]; i++) {
        if (cosim_check_positive(msg, len, pos_names[i], pos[i])) {
            return -1;
        }
    }
    for (i = 0; i < sizeof nn / sizeof nn[0]; i++) {
        if (cosim_check_non_negative(msg, len, nn_names[i], nn[i])) {
            return -1;
        }
    }
    if (!(p->J_M + p->J_R > 0.0)) {
        return cosim_fail(msg, len, "J_M + J_R must be > 0 (total rotor inertia)");
    }
    if (cosim_check_flag(msg, len, "mode", p->mode) ||
        cosim_check_flag(msg, len, "esc_feedforward", p->esc_feedforward) ||
        cosim_check_flag(msg, len, "esc_bidirectional", p->esc_bidirectional)) {
        return -1;
    }
    if (cosim_check_finite(msg, len, "omega0", p->omega0)) {
        return -1;
    }
    return bldc_faults_check(p, msg, len);
}

/* ------------------------------------------------------------------ stationary solution */

double bldc_stationary_current(const bldc_params *p, double w)
{
    return (p->gamma_M * w + p->K_d * w * fabs(w)) / p->K_tau;
}

double bldc_stationary_voltage(const bldc_params *p, double w)
{
    return p->K_b * w + p->R_e * bldc_stationary_current(p, w);
}

double bldc_stationary_omega(const bldc_params *p, double v)
{
    double a, b;
    if (v < 0.0) {
        return -bldc_stationary_omega(p, -v); /* odd in the voltage */
    }
    a = p->R_e * p->K_d / p->K_tau;
    b = p->K_b + p->R_e * p->gamma_M / p->K_tau;
    if (a == 0.0) {
        return v / b;
    }
    /* the positive root of a w^2 + b w - v = 0, in the cancellation-free form */
    return 2.0 * v / (b + sqrt(b * b + 4.0 * a * v));
}

void bldc_transient_constants(const bldc_params *p, double omega_stat, double *out)
{
    double w = fabs(omega_stat);
    double J = p->J_M + p->J_R;
    double B = p->L_e * J;
    double C = p->R_e * J + p->L_e * p->gamma_M;
    double D = p->L_e * p->K_d;
    double E = (C * w + 0.5 * D * w * w) / B;
    out[0] = sqrt(C * C / (B * B) + 2.0 * D * E / B);
    out[1] = B;
    out[2] = C;
    out[3] = D;
    out[4] = E;
}

/* P = 2 pi/A = 2 pi L_e J/(R_e J + L_e gamma_M + L_e K_d w_stat): 2 pi times the electrical
 * time constant L_e/R_e up to small corrections, the time after which the electrical
 * transient has decayed to e^-2pi = 0.19 %. (Eq. 8 puts the back-EMF coupling K^2 on the
 * stationary side, so this P is not the speed's time constant: see
 * bldc_mechanical_time_constant.) */
double bldc_settling_time(const bldc_params *p, double omega_stat)
{
    double c[5];
    bldc_transient_constants(p, omega_stat, c);
    return 2.0 * COSIM_PI / c[0];
}

/* eq. (10): w_t(t) = w_stat/2 (1 + tanh(pi/P (t - P/4))) with P of eq. (11) */
void bldc_transient_omega(const bldc_params *p, double omega_stat, const double *t, size_t n,
                          double *out)
{
    double big_p = bldc_settling_time(p, omega_stat);
    size_t i;
    for (i = 0; i < n; i++) {
        out[i] = 0.5 * omega_stat * (1.0 + tanh(COSIM_PI / big_p * (t[i] - big_p / 4.0)));
    }
}

/* small-signal time constant of the speed under voltage control at w:
 * J/(K_b K_tau/R_e + gamma_M + 2 K_d |w|) (electrical transient neglected) */
double bldc_mechanical_time_constant(const bldc_params *p, double omega)
{
    double w = fabs(omega);
    return (p->J_M + p->J_R) / (p->K_b * p->K_tau / p->R_e + p->gamma_M + 2.0 * p->K_d * w);
}

/* ------------------------------------------------------------------ integrator */

/* phi1(z) = (e^z - 1)/z, accurate near 0 */
static double phi1(double z)
{
    if (fabs(z) < 1e-4) {
        return 1.0 + z / 2.0 + z * z / 6.0 + z * z * z / 24.0;
    }
    return expm1(z) / z;
}

/* dphi1/dz = (z e^z - e^z + 1)/z^2, accurate near 0 */
static double dphi1(double z)
{
    if (fabs(z) < 1e-3) {
        return 0.5 + z / 3.0 + z * z / 8.0 + z * z * z / 30.0;
    }
    return (z * exp(z) - expm1(z)) / (z * z);
}

/* e^z - 1 for complex z without the cancellation of cexp(z) - 1 */
static double complex cexpm1_(double complex z)
{
    double x = creal(z), y = cimag(z), s = sin(0.5 * y);
    return (expm1(x) * cos(y) - 2.0 * s * s) + I * (exp(x) * sin(y));
}

static double complex cphi1(double complex z)
{
    if (cabs(z) < 1e-4) {
        return 1.0 + z / 2.0 + z * z / 6.0 + z * z * z / 24.0;
    }
    return cexpm1_(z) / z;
}

static double complex cdphi1(double complex z)
{
    double complex em1;
    if (cabs(z) < 1e-3) {
        return 0.5 + z / 3.0 + z * z / 8.0 + z * z * z / 30.0;
    }
    em1 = cexpm1_(z);
    return (z * em1 + z - em1) / (z * z);
}

/* h phi1(h A) f with phi(A) = phi(l1) I + phi[l1, l2] (A - l1 I): Newton divided difference
 * of the eigenvalues l1, l2 of A (real arithmetic when they are real, the usual case) */
void bldc_exp_rosenbrock_2x2(double a11, double a12, double a21, double a22, double f1,
                             double f2, double h, double *out)
{
    double tr = a11 + a22;
    double disc = 0.25 * pow(a11 - a22, 2) + a12 * a21;
    if (disc >= 0.0) {
        double sq = sqrt(disc);
        double l1 = 0.5 * tr + sq;
        double l2 = 0.5 * tr - sq;
        double z1 = h * l1;
        double g1 = fabs(z1) >= 1e-4 ? expm1(z1) / z1 : phi1(z1);
        double gap = l1 - l2;
        double dd, m11, m22;
        if (fabs(h * gap) < 1e-6) {
            dd = h * dphi1(0.5 * h * (l1 + l2));
        } else {
            double z2 = h * l2;
            dd = (g1 - (fabs(z2) >= 1e-4 ? expm1(z2) / z2 : phi1(z2))) / gap;
        }
        m11 = g1 + dd * (a11 - l1);
        m22 = g1 + dd * (a22 - l1);
        out[0] = h * (m11 * f1 + dd * a12 * f2);
        out[1] = h * (dd * a21 * f1 + m22 * f2);
    } else {
        double complex sq = I * sqrt(-disc);
        double complex l1 = 0.5 * tr + sq, l2 = 0.5 * tr - sq;
        double complex g1 = cphi1(h * l1), gap = l1 - l2, dd, m11, m22;
        if (cabs(h * gap) < 1e-6) {
            dd = h * cdphi1(0.5 * h * (l1 + l2));
        } else {
            dd = (g1 - cphi1(h * l2)) / gap;
        }
        m11 = g1 + dd * (a11 - l1);
        m22 = g1 + dd * (a22 - l1);
        out[0] = creal(h * (m11 * f1 + dd * a12 * f2));
        out[1] = creal(h * (dd * a21 * f1 + m22 * f2));
    }
}

/* f = (di/dt [A/s], dw/dt [rad/s2]) at (i, w) under v: the right-hand side every sub-step
 * integrates and model exchange hands to the host's integrator */
void bldc_rates(const bldc_motor *m, double v, double i, double w, double *f)
{
    const bldc_params *p = &m->p;
    /* eq. (3): L_e di/dt = v - R_e i - K_b w (an open winding: i stays 0) */
    f[0] = p->winding_open ? 0.0 : (v - p->R_e * i - p->K_b * w) * m->inv_L;
    /* eqs. (4)-(5): (J_M + J_R) dw/dt = K_tau i - gamma_M w - eta K_d w|w| (eta = 1: the
     * product eta K_d is K_d exactly; a stuck rotor: w stays 0) */
    f[1] = p->rotor_stuck
               ? 0.0
               : (p->K_tau * i - p->gamma_M * w - p->efficiency * p->K_d * w * fabs(w)) *
                     m->inv_J;
}

/* One exponential Rosenbrock-Euler sub-step of length h under the voltage v: the state, and
 * the energy v * charge with the charge from eq. (3) integrated over the sub-step:
 * int i dt = (v h - L_e di - K_b int w dt)/R_e, int w dt by the trapezoid (w is slow). */
static void substep(bldc_motor *m, double h, double v)
{
    const bldc_params *p = &m->p;
    double inv_l = m->inv_L, inv_j = m->inv_J;
    double a11 = -p->R_e * inv_l, a12 = -p->K_b * inv_l, a21 = p->K_tau * inv_j;
    double i = m->current, w = m->omega, aw = fabs(w);
    double a22 = -(p->gamma_M + 2.0 * p->efficiency * p->K_d * aw) * inv_j;
    double f[2], d[2], charge;
    bldc_rates(m, v, i, w, f);
    if (p->winding_open) { /* the current row of the Jacobian is 0 (i = 0 held) */
        a11 = a12 = a21 = 0.0;
    }
    if (p->rotor_stuck) { /* the speed row is 0 (w = 0 held) */
        a21 = a22 = 0.0;
    }
    bldc_exp_rosenbrock_2x2(a11, a12, a21, a22, f[0], f[1], h, d);
    charge = p->winding_open
                 ? 0.0
                 : (v * h - p->L_e * d[0] - p->K_b * h * (w + 0.5 * d[1])) / p->R_e;
    m->energy += v * charge;
    m->current = i + d[0];
    m->omega = w + d[1];
}

/* One tick of the digital ESC: PI + feed-forward, saturation, conditional integration (the
 * integrator freezes when it would deepen the saturation). */
static void esc_tick(bldc_motor *m, double v_ff)
{
    const bldc_params *p = &m->p;
    double v_hi = p->v_supply, v_lo = p->esc_bidirectional ? -v_hi : 0.0;
    double err = m->u.omega_ref - m->omega;
    double v_unsat = v_ff + p->esc_kp * err + p->esc_ki * m->esc_integral;
    if (p->esc_cutoff) { /* the drive cut: 0 V, the integrator restarts from 0 */
        m->voltage = 0.0;
        m->esc_integral = 0.0;
        m->esc_timer = m->esc_period;
        return;
    }
    m->voltage = cosim_pymin(cosim_pymax(v_unsat, v_lo), v_hi);
    if ((v_unsat <= v_hi || err < 0.0) && (v_unsat >= v_lo || err > 0.0)) {
        m->esc_integral += err * m->esc_period;
    }
    m->esc_timer = m->esc_period;
}

/* Mode 1 over dt: the ESC ticks on their own clock and the sub-steps between them. */
static void run_esc(bldc_motor *m, double dt, double tol)
{
    const bldc_params *p = &m->p;
    long n_tick = cosim_substeps(m->esc_period, p->max_substep);
    double v_ff = p->esc_feedforward ? bldc_stationary_voltage(p, m->u.omega_ref) : 0.0;
    double remaining = dt;
    while (remaining > tol) {
        double h, hs;
        long n, k;
        if (m->esc_timer <= tol) {
            esc_tick(m, v_ff);
        }
        h = m->esc_timer < remaining ? m->esc_timer : remaining;
        n = h == m->esc_period ? n_tick : cosim_substeps(h, p->max_substep);
        hs = h / (double)n;
        for (k = 0; k < n; k++) {
            substep(m, hs, m->voltage);
        }
        remaining -= h;
        m->esc_timer -= h;
    }
}

static void update_outputs(bldc_motor *m)
{
    const bldc_params *p = &m->p;
    double w = m->omega, i = m->current, f[2], dw;
    bldc_rates(m, m->voltage, i, w, f);
    dw = f[1];
    m->y.omega = w;
    m->y.current = i;
    m->y.torque = p->J_R * dw + p->efficiency * p->K_d * w * fabs(w);
    m->y.power = m->voltage * i;
    m->y.energy = m->energy;
    m->y.voltage = m->voltage;
    m->y.omega_dot = dw;
    m->y.thrust_efficiency = p->efficiency;
}

void bldc_reset(bldc_motor *m)
{
    const bldc_params *p = &m->p;
    double v0 = bldc_stationary_voltage(p, p->omega0);
    double v_ff = p->esc_feedforward ? v0 : 0.0;
    m->time = 0.0;
    m->omega = p->omega0;
    m->current = bldc_stationary_current(p, p->omega0);
    m->energy = 0.0;
    /* integrator preset so that the ESC holds omega0 without a transient */
    m->esc_integral = p->esc_ki > 0.0 ? (v0 - v_ff) / p->esc_ki : 0.0;
    m->esc_timer = 0.0;
    m->esc_start = 0.0;
    m->esc_ticks = 0;
    m->voltage = v0;
    m->u.omega_ref = p->omega0;
    m->u.voltage = v0;
    update_outputs(m);
}

int bldc_init(bldc_motor *m, const bldc_params *p)
{
    memset(m, 0, sizeof *m);
    if (bldc_params_check(p, m->error, sizeof m->error)) {
        return -1;
    }
    m->p = *p;
    m->inv_L = 1.0 / p->L_e;
    m->inv_J = 1.0 / (p->J_M + p->J_R);
    m->esc_period = 1.0 / p->esc_rate;
    bldc_reset(m);
    return 0;
}

int bldc_apply_faults(bldc_motor *m)
{
    int changed = 0;
    if (bldc_faults_check(&m->p, m->error, sizeof m->error)) {
        return -1;
    }
    if (m->p.winding_open && m->current != 0.0) {
        m->current = 0.0;
        changed = 1;
    }
    if (m->p.rotor_stuck && m->omega != 0.0) {
        m->omega = 0.0;
        changed = 1;
    }
    return changed;
}

int bldc_step(bldc_motor *m, double dt)
{
    const bldc_params *p = &m->p;
    if (bldc_apply_faults(m) < 0 ||
        cosim_check_positive(m->error, sizeof m->error, "dt", dt) ||
        cosim_check_finite(m->error, sizeof m->error, "voltage", m->u.voltage) ||
        cosim_check_finite(m->error, sizeof m->error, "omega_ref", m->u.omega_ref)) {
        return -1;
    }
    if (p->mode == 0) {
        long n = cosim_substeps(dt, p->max_substep), k;
        double h = dt / (double)n;
        m->voltage = p->esc_cutoff ? 0.0 : m->u.voltage;
        for (k = 0; k < n; k++) {
            substep(m, h, m->voltage);
        }
    } else {
        run_esc(m, dt, 1e-12 * cosim_pymax(dt, m->esc_period));
    }
    m->time += dt;
    update_outputs(m);
    if (!(isfinite(m->omega) && isfinite(m->current))) {
        return cosim_fail(m->error, sizeof m->error,
                          "bldc_motor: state became non-finite (check parameters and inputs)");
    }
    return 0;
}

/* ------------------------------------------------------------------ model exchange */

/* the voltage applied now [V]: the input in mode 0, the ESC's output held since its last
 * tick in mode 1 */
static double applied_voltage(const bldc_motor *m)
{
    if (m->p.mode == 0) {
        return m->p.esc_cutoff ? 0.0 : m->u.voltage;
    }
    return m->voltage;
}

void bldc_me_derivatives(const bldc_motor *m, double *dx)
{
    double v = applied_voltage(m);
    bldc_rates(m, v, m->current, m->omega, dx); /* di/dt [A/s], dw/dt [rad/s2] */
    dx[2] = v * m->current;                     /* dE/dt = v i [W] */
}

int bldc_me_event(bldc_motor *m, double t, double *next_time)
{
    const bldc_params *p = &m->p;
    double period = m->esc_period, tol = 1e-6 * period;
    if (cosim_check_finite(m->error, sizeof m->error, "voltage", m->u.voltage) ||
        cosim_check_finite(m->error, sizeof m->error, "omega_ref", m->u.omega_ref)) {
        return -1;
    }
    if (p->mode == 0) {
        m->voltage = applied_voltage(m);
        *next_time = INFINITY;
        return 0;
    }
    /* the tick due at t: esc_tick as in run_esc (the same feed-forward of the held
     * omega_ref), then the clock on to the first tick after t */
    if (t >= m->esc_start + (double)m->esc_ticks * period - tol) {
        esc_tick(m, p->esc_feedforward ? bldc_stationary_voltage(p, m->u.omega_ref) : 0.0);
        do {
            m->esc_ticks++;
        } while (m->esc_start + (double)m->esc_ticks * period <= t + tol);
    }
    *next_time = m->esc_start + (double)m->esc_ticks * period;
    return 0;
}

void bldc_me_outputs(bldc_motor *m)
{
    m->voltage = applied_voltage(m);
    update_outputs(m);
}
