/* The time-optimal window widths of the smooth family at a fixed period P (four boxes).
 *
 * With y0 = G P (the snap peak) the peaks are the prefix products of (y0, w1, w2, w3, w4):
 * snap y0, jerk y0 w1, acceleration y0 w1 w2, velocity y0 w1 w2 w3, displacement
 * y0 w1 w2 w3 w4, duration P + w1 + w2 + w3 + w4; the nesting conditions (every plateau >= 0)
 * read w_k >= P + w_1 + ... + w_{k-1}. Minimising the duration is a geometric programme whose
 * optimum is the lexicographic maximum of (y0, w1, w2, w3): raising an earlier factor while
 * lowering a later (longer) one keeps the products and shortens the motion, so each factor in
 * turn takes the largest value for which the remaining ones, at their minimal nesting, still
 * meet every limit:
 *
 *   y0 = min(gain cap, J/P, A/(2 P^2), V/(8 P^3), D/(64 P^4))     (the paper's step 0)
 *   w1 = max(P, min(J/y0, root of w1 (P + w1) = A/y0, of 2 w1 (P + w1)^2 = V/y0,
 *                   of 8 w1 (P + w1)^3 = D/y0))
 *   w2 = max(P + w1, min(A/(y0 w1), root of w1 w2 (b + w2) = V/y0, of 2 w1 w2 (b + w2)^2 = D/y0))
 *   w3 = max(P + w1 + w2, min(V/(y0 w1 w2), root of w1 w2 w3 (e + w3) = D/y0))
 *   w4 = D/(y0 w1 w2 w3)
 *
 * cosim/trajectory/windows.py binds it (the planner's tests compare it with a numerical
 * optimiser) and keeps the bisection for prescribed widths and fewer boxes. Integer powers
 * are products and the roots' Newton steps use no pow(): the closed form is called some
 * seventy times per plan by the searches over P and V below, so it is kept cheap (about
 * 0.1 us). (Until 2026-12 it repeated the former Python closed form operation for operation,
 * pow() included, bit for bit; the results now differ from that in the last bit or two.)
 * Limits are bounds[0..5] = velocity .. pop, INFINITY when absent.
 */
#include "trajectory.h"

#include <math.h>

double traj_gain_cap(const double *bounds, double period, int boxes)
{
    double omega = 2.0 * COSIM_PI / period, cap = INFINITY;
    int order;
    for (order = boxes; order < 7; order++) {
        double bound = bounds[order - 1];
        if (order == boxes) {
            cap = cosim_pymin(cap, bound);
        } else if (order == boxes + 1) {
            cap = cosim_pymin(cap, bound * period / 2.0);
        } else {
            double pw = 1.0;
            int j;
            for (j = 0; j < order - boxes - 1; j++) {
                pw *= omega;
            }
            cap = cosim_pymin(cap, bound * period / pw);
        }
    }
    return cap;
}

/* y^e for a small integer e >= 0 */
static double ipow(double y, int e)
{
    double r = 1.0;
    for (; e > 0; e--) {
        r *= y;
    }
    return r;
}

/* the root y >= b of y^(n-1) (y - b) = c (c >= 0, n = 2..4), by Newton from above: f is
 * convex and increasing on [b, inf) and the start lies above the root (y - b >= c^(1/n) or
 * c/b^(n-1) both give f >= 0), so the iterates decrease to it */
double traj_shifted_root(double b, double c, int n)
{
    double y, r;
    int it;
    if (c <= 0.0) {
        return b;
    }
    if (isinf(c)) {
        return INFINITY;
    }
    r = n == 2 ? sqrt(c) : n == 3 ? cbrt(c) : sqrt(sqrt(c)); /* c^(1/n) */
    y = b + cosim_pymin(r, c / ipow(b, n - 1));
    for (it = 0; it < 100; it++) {
        double yn2 = ipow(y, n - 2), yn1 = yn2 * y;
        double f = yn1 * (y - b) - c;
        double df = (double)n * yn1 - (double)(n - 1) * b * yn2;
        double step = f / df;
        double y_new = y - step;
        if (!(y_new < y)) { /* monotone convergence stalled: at the root to rounding */
            break;
        }
        y = y_new;
        if (step <= 1e-16 * y) {
            break;
        }
    }
    return y;
}

/* the positive root x of x^2 + b x = c (b, c >= 0), in the cancellation-free form */
double traj_quadratic_root(double b, double c)
{
    if (isinf(c)) {
        return INFINITY;
    }
    return 2.0 * c / (b + sqrt(b * b + 4.0 * c));
}

void traj_optimal_windows(double distance, const double *bounds, double period, double *gain,
                          double *widths)
{
    double p = period, d = fabs(distance);
    double jerk = bounds[2], acc = bounds[1], vel = bounds[0];
    double y0, l1, l2, l3, l4, w1, w2, w3, w4, b, e;
    y0 = cosim_pymin(cosim_pymin(cosim_pymin(cosim_pymin(traj_gain_cap(bounds, p, 4), jerk / p),
                                             acc / (2.0 * (p * p))),
                                 vel / (8.0 * (p * p * p))),
                     d / (64.0 * (p * p * p * p)));
    l1 = jerk / y0, l2 = acc / y0, l3 = vel / y0, l4 = d / y0;
    w1 = cosim_pymin(cosim_pymin(cosim_pymin(l1, traj_quadratic_root(p, l2)),
                                 traj_shifted_root(p, l3 / 2.0, 3) - p),
                     traj_shifted_root(p, l4 / 8.0, 4) - p);
    w1 = cosim_pymax(w1, p);
    b = p + w1;
    w2 = cosim_pymin(cosim_pymin(l2 / w1, traj_quadratic_root(b, l3 / w1)),
                     traj_shifted_root(b, l4 / (2.0 * w1), 3) - b);
    w2 = cosim_pymax(w2, b);
    e = b + w2;
    w3 = cosim_pymin(l3 / (w1 * w2), traj_quadratic_root(e, l4 / (w1 * w2)));
    w3 = cosim_pymax(w3, e);
    w4 = l4 / (w1 * w2 * w3);
    *gain = y0 / p;
    widths[0] = w1, widths[1] = w2, widths[2] = w3, widths[3] = w4;
}

void traj_optimal_windows_many(size_t n, const double *distance, const double *bounds,
                               const double *period, double *gain, double *widths)
{
    size_t i;
    for (i = 0; i < n; ++i)
        traj_optimal_windows(distance[i], bounds + 6 * i, period[i], gain + i, widths + 4 * i);
}

/* ------------------------------------------------------------------ searches over P and V
 *
 * With the period free the programme is still a geometric programme: the limits y0 <= C P/2
 * and y0 <= Q P^2/(2 pi) are monomial, the nesting (P + w_1 + ... + w_{k-1})/w_k <= 1
 * posynomial, the objective P + w_1 + ... + w_4 posynomial. So the minimum over the widths of
 * log T is a convex function of log P (partial minimisation keeps convexity): T(P) is
 * unimodal in log P, a golden-section search in log P finds its minimum, and over the
 * multiples n Ts of a settling time the best n is the floor or the ceiling of the continuous
 * minimiser. These replace cosim/trajectory/period.py's scan of 200 periods. */

double traj_optimal_duration(double distance, const double *bounds, double period)
{
    double gain, w[4], sum;
    traj_optimal_windows(distance, bounds, period, &gain, w);
    sum = ((w[0] + w[1]) + w[2]) + w[3]; /* Windows.duration: period + sum(widths) */
    sum = period + sum;
    return sum == sum ? sum : INFINITY; /* NaN (a period out of range) is never the best */
}

#define INVPHI 0.6180339887498949 /* (sqrt 5 - 1)/2 */

/* the minimum of T(exp(u)) over u in [a, b] to |b - a| < 1e-13, the best point seen */
static double golden_log(double distance, const double *bounds, double a, double b)
{
    double c = b - INVPHI * (b - a), d = a + INVPHI * (b - a);
    double fc = traj_optimal_duration(distance, bounds, exp(c));
    double fd = traj_optimal_duration(distance, bounds, exp(d));
    double fa = traj_optimal_duration(distance, bounds, exp(a));
    double fb = traj_optimal_duration(distance, bounds, exp(b));
    double best_u = a, best_t = fa;
    int it;
    if (fb < best_t) {
        best_u = b, best_t = fb;
    }
    for (it = 0; it < 200 && fabs(b - a) >= 1e-13; it++) {
        if (fc < fd) {
            b = d, d = c, fd = fc;
            c = b - INVPHI * (b - a);
            fc = traj_optimal_duration(distance, bounds, exp(c));
        } else {
            a = c, c = d, fc = fd;
            d = a + INVPHI * (b - a);
            fd = traj_optimal_duration(distance, bounds, exp(d));
        }
    }
    if (fc < best_t) {
        best_u = c, best_t = fc;
    }
    if (fd < best_t) {
        best_u = d, best_t = fd;
    }
    return exp(best_u);
}

/* an upper bound of the optimal period: T(P) >= 16 P, so no P above T(1)/16 beats P = 1 */
static double period_above(double distance, const double *bounds)
{
    return cosim_pymax(1.0, traj_optimal_duration(distance, bounds, 1.0) / 16.0);
}

double traj_free_period(double distance, const double *bounds)
{
    double d = fabs(distance), crackle = bounds[4], pop = bounds[5];
    double hi = period_above(distance, bounds);
    double t_ref = cosim_pymin(traj_optimal_duration(distance, bounds, 1.0),
                               traj_optimal_duration(distance, bounds, hi));
    double lo = 0.0, t4 = pow(t_ref / 4.0, 4.0);
    /* a lower bound: D = G P w_1 ... w_4 <= G P (T/4)^4 (AM-GM), with G <= C/2 and
     * G <= Q P/(2 pi), so a period beating t_ref has P >= 2 D/(C (T/4)^4) and
     * P >= sqrt(2 pi D/(Q (T/4)^4)) */
    if (isfinite(crackle)) {
        lo = cosim_pymax(lo, 2.0 * d / (crackle * t4));
    }
    if (isfinite(pop)) {
        lo = cosim_pymax(lo, sqrt(2.0 * COSIM_PI * d / (pop * t4)));
    }
    if (!(lo > 0.0) || !isfinite(lo) || !isfinite(hi)) {
        return NAN; /* no crackle or pop limit, or out of range: the caller says which */
    }
    lo = cosim_pymin(lo, hi);
    return golden_log(distance, bounds, log(lo), log(hi));
}

double traj_best_multiple(double distance, const double *bounds, double settling_time)
{
    double ts = settling_time, hi, p, best_n = 1.0, best_t, n0;
    int k;
    hi = cosim_pymax(ts, traj_optimal_duration(distance, bounds, ts) / 16.0);
    if (!isfinite(hi) || !(ts > 0.0)) {
        return NAN;
    }
    p = hi > ts ? golden_log(distance, bounds, log(ts), log(hi)) : ts;
    best_t = traj_optimal_duration(distance, bounds, ts);
    n0 = floor(p / ts);
    for (k = -1; k <= 2; k++) { /* floor and ceiling of the minimiser, and one either side
                                   against its rounding */
        double n = n0 + k, t;
        if (n < 1.0) {
            continue;
        }
        t = traj_optimal_duration(distance, bounds, n * ts);
        if (t < best_t) {
            best_n = n, best_t = t;
        }
    }
    return best_n * ts;
}

/* The member of duration `target` at period P with the velocity limit lowered (the duration
 * falls continuously as the limit rises; D <= V T, so at V = D/target it lasts >= target):
 * bisection in log V to adjacent doubles, then the closer of the two ends. 0, or -1 when the
 * target is below the minimum. */
int traj_fit_duration(double distance, const double *bounds, double period, double target,
                      double *gain, double *widths)
{
    double b[6], lo, hi, t_lo, t_hi, g2, w2[4];
    int k, it;
    for (k = 0; k < 6; k++) {
        b[k] = bounds[k];
    }
    traj_optimal_windows(distance, b, period, gain, widths);
    t_hi = period + (((widths[0] + widths[1]) + widths[2]) + widths[3]);
    if (!(target >= t_hi * (1.0 - 1e-12))) {
        return -1;
    }
    if (target <= t_hi * (1.0 + 1e-12)) {
        return 0;
    }
    hi = *gain * period * widths[0] * widths[1] * widths[2]; /* the velocity reached */
    lo = fabs(distance) / target;
    if (!(lo < hi)) {
        return -1;
    }
    for (it = 0; it < 200; it++) {
        double mid = sqrt(lo * hi), t;
        if (!(lo < mid && mid < hi)) {
            break;
        }
        b[0] = mid;
        t = traj_optimal_duration(distance, b, period);
        if (t > target) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    b[0] = lo;
    traj_optimal_windows(distance, b, period, gain, widths);
    t_lo = period + (((widths[0] + widths[1]) + widths[2]) + widths[3]);
    b[0] = hi;
    traj_optimal_windows(distance, b, period, &g2, w2);
    t_hi = period + (((w2[0] + w2[1]) + w2[2]) + w2[3]);
    if (fabs(t_hi - target) < fabs(t_lo - target)) {
        *gain = g2;
        for (k = 0; k < 4; k++) {
            widths[k] = w2[k];
        }
    }
    return 0;
}
