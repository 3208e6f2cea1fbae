/* The time-optimal member of the smooth family with some box widths prescribed.
 *
 * The work vector y = (y0 = G P, w1, ..., wk) holds the prefix-product factors: the peaks are
 * snap* = y0 (order k), then y0 w1, y0 w1 w2, ... (orders k-1 .. 1), the displacement
 * y0 w1 ... wk = D, the duration P + w1 + ... + wk, and the nesting conditions read
 * w_j >= P + w_1 + ... + w_{j-1}. With some widths prescribed (a width equal to whole periods
 * 2 pi m / omega cancels the mode omega: cosim/trajectory/suppression.py), the same
 * lexicographic rule as fmus/trajectory/windows.c holds: each free factor in turn (y0 first,
 * the last free width excluded: D fixes it) takes the largest value for which the later free
 * widths at their minimal nesting, the prescribed ones as given and the distance-determined
 * last one still meet the constraints that tighten as it grows (prefix products below the
 * last free width bounded by the limits; nesting of the prescribed widths and of the last).
 * Each step is a bisection (doubling to bracket, then halving to the last representable
 * double); the remaining constraints are checked at the end. This is the C form of
 * cosim.trajectory.windows.windows_with_fixed, the same operations in the same order (the
 * tests compare the two).
 */
#include <math.h>
#include <stddef.h>

#include "trajectory.h"
#include "suppress.h"

/* relative tolerance of the feasibility checks while searching, and at the end */
#define SUP_TOL 1e-13
#define SUP_FINAL_TOL 1e-9

typedef struct {
    int n;             /* boxes */
    int last;          /* the free width the distance determines */
    int fixed[5];      /* 1 where y[j] is prescribed (j = 1..n) */
    double p, d;
    double caps[4];    /* bounds on the prefix products y0, y0 w1, ... (orders n .. 1) */
} sup_problem;

/* P + w_1 + ... + w_{j-1}: the minimal nesting of w_j (summed as Python's sum, from 0) */
static double nest_floor(const double *y, int j, double p)
{
    double s = 0.0;
    int i;
    for (i = 1; i < j; i++) {
        s += y[i];
    }
    return p + s;
}

/* y[k+1..n]: prescribed widths as given, free ones at minimal nesting, y[last] = D / rest */
static void completion(const sup_problem *q, double *y, int k)
{
    double prod = 1.0;
    int j;
    for (j = k + 1; j <= q->n; j++) {
        if (q->fixed[j]) {
            continue; /* already holds its prescribed value */
        }
        if (j != q->last) {
            y[j] = nest_floor(y, j, q->p);
        }
    }
    for (j = 0; j <= q->n; j++) {
        if (j != q->last) {
            prod *= y[j];
        }
    }
    y[q->last] = q->d / prod;
}

/* the constraints that tighten as an earlier factor grows */
static int upper_ok(const sup_problem *q, const double *y)
{
    double prod = 1.0;
    int j;
    for (j = 0; j < q->last; j++) {
        prod *= y[j];
        if (prod > q->caps[j] * (1.0 + SUP_TOL)) {
            return 0;
        }
    }
    for (j = 1; j <= q->last; j++) {
        if ((q->fixed[j] || j == q->last) && y[j] < nest_floor(y, j, q->p) * (1.0 - SUP_TOL)) {
            return 0;
        }
    }
    return 1;
}

static int trial_ok(const sup_problem *q, const double *y, int k, double x)
{
    double t[5];
    int j;
    for (j = 0; j <= q->n; j++) {
        t[j] = y[j];
    }
    t[k] = x;
    completion(q, t, k);
    return upper_ok(q, t);
}

int traj_windows_with_fixed(double distance, const double *bounds, double period, int boxes,
                            const double *fixed, double *gain, double *widths)
{
    sup_problem q;
    double y[5], prod, lo, hi, mid, x;
    int j, k, it, any_free = 0;
    if (boxes < 2 || boxes > TRAJ_MAX_BOXES || !(period > 0.0) || !isfinite(period)) {
        return 0;
    }
    q.n = boxes;
    q.p = period;
    q.d = fabs(distance);
    /* caps: G P by the limits of orders >= k (traj_gain_cap), then orders k-1 .. 1 */
    q.caps[0] = traj_gain_cap(bounds, period, boxes);
    for (j = 1; j < boxes; j++) {
        q.caps[j] = bounds[boxes - j - 1];
    }
    q.last = 0;
    q.fixed[0] = 0;
    y[0] = 0.0;
    for (j = 1; j <= boxes; j++) {
        q.fixed[j] = fixed[j - 1] > 0.0;
        y[j] = q.fixed[j] ? fixed[j - 1] : 0.0;
        if (!q.fixed[j]) {
            q.last = j;
            any_free = 1;
        }
    }
    if (!any_free) {
        return 0;
    }
    for (k = 0; k < q.last; k++) {
        if (k > 0 && q.fixed[k]) {
            continue;
        }
        lo = k == 0 ? 0.0 : nest_floor(y, k, q.p);
        if (k == 0) {
            /* y0 -> 0 makes every prefix product vanish: search downward for a feasible value */
            x = cosim_pymin(q.caps[0], q.d);
            while (!trial_ok(&q, y, 0, x)) {
                x *= 0.5;
                if (x < 1e-300) {
                    return 0;
                }
            }
            lo = x;
        } else if (!trial_ok(&q, y, k, lo)) {
            return 0;
        }
        hi = (lo > 1e-300 ? lo : 1e-300) * 2.0;
        while (trial_ok(&q, y, k, hi)) {
            lo = hi;
            hi = hi * 2.0;
            if (hi > 1e300) {
                return 0;
            }
        }
        for (it = 0; it < 200; it++) {
            mid = 0.5 * (lo + hi);
            if (mid <= lo || mid >= hi) {
                break;
            }
            if (trial_ok(&q, y, k, mid)) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        y[k] = lo;
    }
    prod = 1.0;
    for (j = 0; j <= boxes; j++) {
        if (j != q.last) {
            prod *= y[j];
        }
    }
    y[q.last] = q.d / prod;
    /* every constraint, with the final tolerance */
    prod = 1.0;
    for (j = 0; j < boxes; j++) {
        prod *= y[j];
        if (prod > q.caps[j] * (1.0 + SUP_FINAL_TOL)) {
            return 0;
        }
    }
    for (j = 1; j <= boxes; j++) {
        if (y[j] < nest_floor(y, j, q.p) * (1.0 - SUP_FINAL_TOL)) {
            return 0;
        }
    }
    if (!(isfinite(y[0]) && y[0] > 0.0)) {
        return 0;
    }
    *gain = y[0] / period;
    for (j = 1; j <= boxes; j++) {
        widths[j - 1] = y[j];
    }
    return 1;
}

void traj_windows_with_fixed_many(size_t n, double distance, const double *bounds,
                                  double period, int boxes, const double *fixed, int *ok,
                                  double *gain, double *widths)
{
    size_t i;
    for (i = 0; i < n; i++) {
        ok[i] = traj_windows_with_fixed(distance, bounds, period, boxes, fixed + i * boxes,
                                        gain + i, widths + i * boxes);
    }
}
