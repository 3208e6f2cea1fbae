/* The time-optimal window widths of the smooth family at a fixed period P (four boxes here;
 * two or three in traj_optimal_windows_k), and the searches over P and V that call them.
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
 * optimiser) and keeps the bisection for prescribed widths. Integer powers are products and
 * the roots' Newton steps use no pow(): the searches over P and V below call the closed form
 * 10 to 25 times per plan, so it is kept cheap (about 0.2 us). (Until 2026-12 it repeated the
 * former Python closed form operation for operation, pow() included, bit for bit; the results
 * now differ from that in the last bit or two.)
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

/* The same lexicographic rule for k = 2..4 boxes (k = 4 is traj_optimal_windows itself): with
 * prefix caps c_0 = the gain cap (orders >= k), c_j = the bound of order k - j (j = 1..k-1)
 * and c_k = D, y0 = min_j c_j/(P^j 2^(j(j-1)/2)) (every later width at its minimal nesting
 * 2^(l-1) P), then w_m (m = 1..k-1), with s = P + w_1 + ... + w_{m-1}: the later widths at
 * minimal nesting are q = s + w_m, 2q, 4q, ..., so prefix j = m + r needs
 * y0 w_1 ... w_{m-1} w_m q^r 2^(r(r-1)/2) <= c_j — w_m <= K (r = 0), the root of
 * w (s + w) = K (r = 1), of w (s + w)^r = K (r >= 2) — and w_m >= s; w_k = D/(y0 w_1 ...). */
void traj_optimal_windows_k(double distance, const double *bounds, double period, int boxes,
                            double *gain, double *widths)
{
    double d = fabs(distance), p = period, cap[TRAJ_MAX_BOXES + 1], y0, prod = 1.0, s = p;
    int k = boxes, j, m;
    if (k == 4) {
        traj_optimal_windows(distance, bounds, period, gain, widths);
        return;
    }
    cap[0] = traj_gain_cap(bounds, p, k);
    for (j = 1; j < k; j++) {
        cap[j] = bounds[k - j - 1]; /* bounds[0] is order 1 (velocity) */
    }
    cap[k] = d;
    y0 = cap[0];
    for (j = 1; j <= k; j++) {
        y0 = cosim_pymin(y0, cap[j] / (ipow(p, j) * ipow(2.0, j * (j - 1) / 2)));
    }
    for (m = 1; m < k; m++) {
        double x = INFINITY;
        for (j = m; j <= k; j++) {
            int r = j - m;
            double c = cap[j] / (y0 * prod * ipow(2.0, r * (r - 1) / 2));
            double root = r == 0   ? c
                          : r == 1 ? traj_quadratic_root(s, c)
                                   : traj_shifted_root(s, c, r + 1) - s;
            x = cosim_pymin(x, root);
        }
        x = cosim_pymax(x, s);
        widths[m - 1] = x;
        prod *= x;
        s += x;
    }
    widths[k - 1] = d / (y0 * prod);
    *gain = y0 / p;
}

/* ------------------------------------------------------------------ searches over P and V
 *
 * With the period free the programme is still a geometric programme: the limits y0 <= C P/2
 * and y0 <= Q P^2/(2 pi) are monomial, the nesting (P + w_1 + ... + w_{k-1})/w_k <= 1
 * posynomial, the objective P + w_1 + ... + w_4 posynomial. So the minimum over the widths of
 * log T is a convex function of log P (partial minimisation keeps convexity): T(P) is
 * unimodal in log P (log T is convex in it), its minimum is found from samples by the
 * convexity bound below, and over the
 * multiples n Ts of a settling time the best n is the floor or the ceiling of the continuous
 * minimiser. These replace cosim/trajectory/period.py's scan of 200 periods. */

/* P + w_1 + ... + w_k, summed as Windows.duration (period + sum(widths)) */
static double duration_of(double period, const double *w, int k)
{
    double sum = 0.0;
    int i;
    for (i = 0; i < k; i++) {
        sum += w[i];
    }
    return period + sum;
}

double traj_optimal_duration_k(double distance, const double *bounds, double period, int boxes)
{
    double gain, w[4], t;
    traj_optimal_windows_k(distance, bounds, period, boxes, &gain, w);
    t = duration_of(period, w, boxes);
    return t == t ? t : INFINITY; /* NaN (a period out of range) is never the best */
}

double traj_optimal_duration(double distance, const double *bounds, double period)
{
    return traj_optimal_duration_k(distance, bounds, period, 4);
}

/* The minimum of a convex function f(u) = log T(exp u) on [a, b] from its samples. By
 * convexity a secant through two samples, extended beyond them, lies below f; so between two
 * neighbouring samples f is at least the larger of the secant of the two samples to the left
 * and that of the two to the right, and its minimum there is at least that maximum's lowest
 * point (where the two secants cross). Each step samples that crossing in whichever of the
 * two intervals beside the best sample has the lower bound (the midpoint when a secant is
 * missing; kept 1 % inside the interval), and the search stops when the best sample is
 * within 1e-15 of the lower bound (log T: relative in T) or the intervals are below 1e-14.
 * A kink (a change of the binding limits, where the minimum usually sits) is found in a few
 * steps instead of the ~65 of a golden section. */
enum { MAX_SAMPLES = 64 };

static double log_duration(double distance, const double *bounds, int k, double u)
{
    return log(traj_optimal_duration_k(distance, bounds, exp(u), k));
}

/* the secant of samples i, i + 1 at u; 0 if it cannot be formed (out of range, inf) */
static int secant(const double *u, const double *f, int n, int i, double x, double *value,
                  double *slope)
{
    if (i < 0 || i + 1 >= n || !isfinite(f[i]) || !isfinite(f[i + 1])) {
        return 0;
    }
    *slope = (f[i + 1] - f[i]) / (u[i + 1] - u[i]);
    *value = f[i] + *slope * (x - u[i]);
    return 1;
}

/* the lower bound of f on [u_i, u_{i+1}] and where to sample next */
static double interval_bound(const double *u, const double *f, int n, int i, double *next)
{
    double lo = u[i], hi = u[i + 1], w = hi - lo, vl, sl, vr, sr, x, bound;
    int left = secant(u, f, n, i - 1, lo, &vl, &sl), right = secant(u, f, n, i + 1, hi, &vr, &sr);
    if (!left || !right) { /* one side unknown: bisect, no bound */
        *next = lo + 0.5 * w;
        return -INFINITY;
    }
    /* lines vl + sl (x - lo) and vr + sr (x - hi); convexity gives sl <= sr */
    if (sr > sl) {
        x = (vl - vr - sl * lo + sr * hi) / (sr - sl);
    } else {
        x = lo + 0.5 * w;
    }
    x = cosim_pymin(cosim_pymax(x, lo), hi);
    bound = cosim_pymax(vl + sl * (x - lo), vr + sr * (x - hi));
    *next = cosim_pymin(cosim_pymax(x, lo + 0.01 * w), hi - 0.01 * w);
    return bound;
}

static double convex_min_log(double distance, const double *bounds, int k, double a, double b)
{
    double u[MAX_SAMPLES], f[MAX_SAMPLES];
    int n = 0, i, m, side;
    for (i = 0; i < 5; i++) {
        u[n] = a + (b - a) * i / 4.0;
        f[n] = log_duration(distance, bounds, k, u[n]);
        n++;
    }
    while (n < MAX_SAMPLES) {
        double best_bound = INFINITY, next = 0.0, x, fx, width = 0.0;
        m = 0;
        for (i = 1; i < n; i++) {
            if (f[i] < f[m]) {
                m = i;
            }
        }
        for (side = m - 1; side <= m; side++) { /* the intervals beside the best sample */
            double cand, bound;
            if (side < 0 || side + 1 >= n) {
                continue;
            }
            bound = interval_bound(u, f, n, side, &cand);
            width = cosim_pymax(width, u[side + 1] - u[side]);
            if (bound < best_bound || best_bound == INFINITY) {
                best_bound = bound, next = cand;
            }
        }
        if (!(f[m] - best_bound > 1e-15) || width < 1e-14 * (1.0 + fabs(u[m]))) {
            break; /* the best sample is within 1e-15 of the minimum (or no room is left) */
        }
        x = next;
        fx = log_duration(distance, bounds, k, x);
        for (i = n; i > 0 && u[i - 1] > x; i--) { /* insert, keeping u sorted */
            u[i] = u[i - 1], f[i] = f[i - 1];
        }
        u[i] = x, f[i] = fx;
        n++;
    }
    m = 0;
    for (i = 1; i < n; i++) {
        if (f[i] < f[m]) {
            m = i;
        }
    }
    return exp(u[m]);
}

/* an upper bound of the optimal period: T(P) >= 2^k P, so no P above T(1)/2^k beats P = 1 */
static double period_above(double distance, const double *bounds, int k)
{
    return cosim_pymax(1.0, traj_optimal_duration_k(distance, bounds, 1.0, k) / ipow(2.0, k));
}

double traj_free_period(double distance, const double *bounds, int boxes)
{
    double d = fabs(distance), hi = period_above(distance, bounds, boxes), lo = 0.0, tk;
    double t_ref = cosim_pymin(traj_optimal_duration_k(distance, bounds, 1.0, boxes),
                               traj_optimal_duration_k(distance, bounds, hi, boxes));
    int k = boxes, j;
    /* a lower bound: D = G P w_1 ... w_k <= G P (T/k)^k (AM-GM); the limit L of order
     * k + 1 + j bounds G by L/2 (j = 0: the pulse, 2G) or L (P/2 pi)^j (j >= 1: G w^j), so a
     * period beating t_ref has P >= 2 D/(L (T/k)^k), or P^(j+1) >= D (2 pi)^j/(L (T/k)^k)
     * (for four boxes: crackle and pop) */
    tk = ipow(t_ref / k, k);
    for (j = 0; k + 1 + j <= 6; j++) {
        double bound = bounds[k + j]; /* order k + 1 + j */
        if (isfinite(bound)) {
            lo = cosim_pymax(lo, j == 0 ? 2.0 * d / (bound * tk)
                                        : pow(d * ipow(2.0 * COSIM_PI, j) / (bound * tk),
                                              1.0 / (j + 1)));
        }
    }
    if (!(lo > 0.0) || !isfinite(lo) || !isfinite(hi)) {
        return NAN; /* no limit on the pulse or above, or out of range: the caller says which */
    }
    lo = cosim_pymin(lo, hi);
    return convex_min_log(distance, bounds, k, log(lo), log(hi));
}

double traj_best_multiple(double distance, const double *bounds, int boxes, double settling_time)
{
    double ts = settling_time, hi, p, best_n = 1.0, best_t, n0;
    int k;
    hi = cosim_pymax(ts, traj_optimal_duration_k(distance, bounds, ts, boxes) / ipow(2.0, boxes));
    if (!isfinite(hi) || !(ts > 0.0)) {
        return NAN;
    }
    p = hi > ts ? convex_min_log(distance, bounds, boxes, log(ts), log(hi)) : ts;
    best_t = traj_optimal_duration_k(distance, bounds, ts, boxes);
    n0 = floor(p / ts);
    for (k = -1; k <= 2; k++) { /* floor and ceiling of the minimiser, and one either side
                                   against its rounding */
        double n = n0 + k, t;
        if (n < 1.0) {
            continue;
        }
        t = traj_optimal_duration_k(distance, bounds, n * ts, boxes);
        if (t < best_t) {
            best_n = n, best_t = t;
        }
    }
    return best_n * ts;
}

/* The member of duration `target` at period P with the velocity limit lowered (the duration
 * falls continuously as the limit rises; D <= V T, so at V = D/target it lasts >= target):
 * regula falsi with the Illinois rule on T(log V) - target (superlinear on each
 * smooth piece, the bracket always kept; in V itself for the last bits, where log V is too
 * coarse) to adjacent doubles, then the closer of the two ends. 0, or -1 when the target is below the minimum. */
int traj_fit_duration(double distance, const double *bounds, double period, int boxes,
                      double target, double *gain, double *widths)
{
    double b[6], lo, hi, t_lo, t_hi, g2, w2[4], x_lo, x_hi, g_lo, g_hi;
    int k, it, side = 0;
    for (k = 0; k < 6; k++) {
        b[k] = bounds[k];
    }
    traj_optimal_windows_k(distance, b, period, boxes, gain, widths);
    t_hi = duration_of(period, widths, boxes);
    if (!(target >= t_hi * (1.0 - 1e-12))) {
        return -1;
    }
    if (target <= t_hi * (1.0 + 1e-12)) {
        return 0;
    }
    hi = *gain * period; /* the velocity reached: G P w_1 ... w_{k-1} */
    for (k = 0; k + 1 < boxes; k++) {
        hi *= widths[k];
    }
    lo = fabs(distance) / target;
    if (!(lo < hi)) {
        return -1;
    }
    x_lo = log(lo), x_hi = log(hi);
    b[0] = lo;
    g_lo = traj_optimal_duration_k(distance, b, period, boxes) - target; /* >= 0 */
    g_hi = t_hi - target;                                        /* < 0 */
    for (it = 0; it < 200 && g_lo > 0.0 && g_hi < 0.0; it++) {
        double x = (x_lo * g_hi - x_hi * g_lo) / (g_hi - g_lo), g, v;
        if (!(x > x_lo && x < x_hi)) {
            x = 0.5 * (x_lo + x_hi);
        }
        v = exp(x);
        if (!(v > lo && v < hi)) { /* log V too coarse near the end: the secant in V itself */
            v = lo + (hi - lo) * (g_lo / (g_lo - g_hi));
            if (!(v > lo && v < hi)) {
                v = lo + 0.5 * (hi - lo);
            }
            if (!(v > lo && v < hi)) { /* adjacent doubles: done */
                break;
            }
            x = log(v);
        }
        b[0] = v;
        g = traj_optimal_duration_k(distance, b, period, boxes) - target;
        if (g > 0.0) {
            x_lo = x, g_lo = g, lo = v;
            if (side == -1) {
                g_hi *= 0.5; /* Illinois: the end kept twice is halved */
            }
            side = -1;
        } else {
            x_hi = x, g_hi = g, hi = v;
            if (side == 1) {
                g_lo *= 0.5;
            }
            side = 1;
        }
    }
    b[0] = lo;
    traj_optimal_windows_k(distance, b, period, boxes, gain, widths);
    t_lo = duration_of(period, widths, boxes);
    b[0] = hi;
    traj_optimal_windows_k(distance, b, period, boxes, &g2, w2);
    t_hi = duration_of(period, w2, boxes);
    if (fabs(t_hi - target) < fabs(t_lo - target)) {
        *gain = g2;
        for (k = 0; k < boxes; k++) {
            widths[k] = w2[k];
        }
    }
    return 0;
}

/* ------------------------------------------------------------------ one plan, one call
 *
 * cosim.trajectory.smooth.plan without vibration suppression, in one call (its Python side
 * only marshals; the public C library fmus/trajectory/include/cosim_trajectory.h calls it
 * too): the period P fixed (period > 0), the best multiple of settling_time (> 0), or free
 * (both 0: needs a limit on the pulse's order or above); the time-optimal member at P
 * (traj_optimal_windows_k); with target > 0 the member lasting exactly target
 * (traj_fit_duration, the velocity limit lowered; target within a relative 1e-12 of the
 * minimum: the minimum itself); the member checked (traj_check_member). The same steps, in
 * the same order, as smooth.plan / choose_period / fit_duration, so the numbers are the same
 * bit for bit. out->status is 0 or one of the TRAJ_E* codes (and -1 returned, with one line
 * in msg when it is not NULL). */
static int plan_fail(traj_member *out, int status)
{
    out->status = status;
    return -1;
}

int traj_plan_member(traj_member *out, double distance, const double *bounds, int boxes,
                     double period, double settling_time, double target, char *msg,
                     size_t len)
{
    static const char *const names[6] = {"velocity", "acceleration", "jerk", "snap", "crackle",
                                         "pop"};
    char b1[40];
    double p, base;
    int k;
    out->status = TRAJ_OK;
    out->boxes = boxes;
    out->distance = distance;
    if (!isfinite(distance) || distance == 0.0) {
        cosim_fail(msg, len, "distance must be a finite non-zero number, got %s",
                   cosim_repr(distance, b1, sizeof b1));
        return plan_fail(out, TRAJ_EDISTANCE);
    }
    for (k = 0; k < 6; k++) {
        if (!(bounds[k] > 0.0)) {
            cosim_fail(msg, len, "%s must be a number > 0 (inf = unbounded), got %s", names[k],
                       cosim_repr(bounds[k], b1, sizeof b1));
            return plan_fail(out, TRAJ_ELIMITS);
        }
    }
    if (boxes < 2 || boxes > TRAJ_MAX_BOXES) {
        cosim_fail(msg, len, "boxes must be 2, 3 or 4, got %d", boxes);
        return plan_fail(out, TRAJ_EBOXES);
    }
    if (target != 0.0 && !(isfinite(target) && target > 0.0)) {
        cosim_fail(msg, len, "duration must be a finite number > 0 (0 = the minimum), got %s",
                   cosim_repr(target, b1, sizeof b1));
        return plan_fail(out, TRAJ_EDURATION);
    }
    if (period != 0.0 && settling_time != 0.0) {
        cosim_fail(msg, len, "give either period or settling_time, not both");
        return plan_fail(out, TRAJ_EPERIOD);
    }
    if (period != 0.0) {
        if (!(isfinite(period) && period > 0.0)) {
            cosim_fail(msg, len, "period must be a finite number > 0, got %s",
                       cosim_repr(period, b1, sizeof b1));
            return plan_fail(out, TRAJ_EPERIOD);
        }
        p = period;
    } else if (settling_time != 0.0) {
        if (!(isfinite(settling_time) && settling_time > 0.0)) {
            cosim_fail(msg, len, "settling_time must be a finite number > 0, got %s",
                       cosim_repr(settling_time, b1, sizeof b1));
            return plan_fail(out, TRAJ_EPERIOD);
        }
        p = traj_best_multiple(distance, bounds, boxes, settling_time);
        if (!(isfinite(p) && p > 0.0)) {
            cosim_fail(msg, len, "settling_time = %s s: no multiple of it gives a finite plan "
                       "for this distance and these limits",
                       cosim_repr(settling_time, b1, sizeof b1));
            return plan_fail(out, TRAJ_ERANGE);
        }
    } else {
        int bounded = 0;
        for (k = boxes; k < 6; k++) { /* orders k + 1 .. 6: the pulse and above */
            bounded |= isfinite(bounds[k]);
        }
        if (!bounded) {
            cosim_fail(msg, len, "period: give period (s) or settling_time (s) > 0, or a limit "
                       "on the pulse or above (crackle or pop for four boxes), which makes "
                       "the optimal period finite");
            return plan_fail(out, TRAJ_ENOPERIOD);
        }
        p = traj_free_period(distance, bounds, boxes);
        if (!(isfinite(p) && p > 0.0)) {
            cosim_fail(msg, len, "period: no finite optimal period for distance %s with these "
                       "limits", cosim_repr(distance, b1, sizeof b1));
            return plan_fail(out, TRAJ_ERANGE);
        }
    }
    out->period = p;
    traj_optimal_windows_k(distance, bounds, p, boxes, &out->gain, out->widths);
    if (traj_check_member(distance, p, out->gain, out->widths, boxes, msg, len)) {
        return plan_fail(out, TRAJ_ERANGE);
    }
    base = duration_of(p, out->widths, boxes);
    if (target != 0.0) {
        if (target < base * (1.0 - 1e-12)) {
            cosim_fail(msg, len, "duration must be >= the minimum %.12g s for these limits and "
                       "period, got %s", base, cosim_repr(target, b1, sizeof b1));
            return plan_fail(out, TRAJ_EDURATION);
        }
        if (target > base * (1.0 + 1e-12)) {
            if (traj_fit_duration(distance, bounds, p, boxes, target, &out->gain,
                                  out->widths)) {
                cosim_fail(msg, len, "duration = %s s is below the minimum for these limits",
                           cosim_repr(target, b1, sizeof b1));
                return plan_fail(out, TRAJ_EDURATION);
            }
            if (traj_check_member(distance, p, out->gain, out->widths, boxes, msg, len)) {
                return plan_fail(out, TRAJ_ERANGE);
            }
        }
    }
    for (k = boxes; k < TRAJ_MAX_BOXES; k++) {
        out->widths[k] = 0.0;
    }
    out->duration = duration_of(p, out->widths, boxes);
    return 0;
}

int traj_plan_member_into(double *out, double distance, double velocity, double acceleration,
                          double jerk, double snap, double crackle, double pop, int boxes,
                          double period, double settling_time, double target)
{
    const double bounds[6] = {velocity, acceleration, jerk, snap, crackle, pop};
    traj_member m;
    int k;
    traj_plan_member(&m, distance, bounds, boxes, period, settling_time, target, NULL, 0);
    out[0] = m.period, out[1] = m.gain;
    for (k = 0; k < TRAJ_MAX_BOXES; k++) {
        out[2 + k] = m.widths[k];
    }
    out[6] = m.duration;
    return m.status;
}
