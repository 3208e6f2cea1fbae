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
 * optimiser) and keeps the bisection for prescribed widths and fewer boxes. The arithmetic is
 * that of the former Python closed form, operation for operation (x ** k is libm's pow(x, k),
 * called so that the compiler cannot turn pow(x, 2) into x * x, which differs in about 0.1 %
 * of cases; Python's min/max are cosim_pymin/cosim_pymax), so every result is bit-identical
 * to it.
 * Limits are bounds[0..5] = velocity .. pop, INFINITY when absent.
 */
#include "trajectory.h"

#include <math.h>

/* CPython's float ** float for the positive arguments used here: libm's pow, not folded */
static double py_pow(double x, double y)
{
    volatile double e = y;
    return pow(x, e);
}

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
            cap = cosim_pymin(cap, bound * period / py_pow(omega, (double)(order - boxes - 1)));
        }
    }
    return cap;
}

/* the root y >= b of y^(n-1) (y - b) = c (c >= 0), by Newton from above: f is convex and
 * increasing on [b, inf) and the start lies above the root, so the iterates decrease to it */
double traj_shifted_root(double b, double c, int n)
{
    double y;
    int it;
    if (c <= 0.0) {
        return b;
    }
    if (isinf(c)) {
        return INFINITY;
    }
    y = b + cosim_pymin(py_pow(c, 1.0 / (double)n), c / py_pow(b, (double)(n - 1)));
    for (it = 0; it < 100; it++) {
        double yn1 = py_pow(y, (double)(n - 1));
        double f = yn1 * (y - b) - c;
        double df = (double)n * yn1 - (double)(n - 1) * b * py_pow(y, (double)(n - 2));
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
                                             acc / (2.0 * py_pow(p, 2.0))),
                                 vel / (8.0 * py_pow(p, 3.0))),
                     d / (64.0 * py_pow(p, 4.0)));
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
