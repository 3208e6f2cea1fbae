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
 * Each step brackets the value (doubling), then closes in on it (largest_feasible: regula
 * falsi on the constraints' margin, then bisection to neighbouring doubles); the remaining
 * constraints are checked at the end. This is the C form of
 * cosim.trajectory.windows.windows_with_fixed (which bisects alone): the same rule, the same
 * feasibility tests, the same resulting doubles (the tests compare the two).
 *
 * traj_suppress_exact below is the planner's search for the shortest exact cancellation of
 * undamped modes over such members (cosim/trajectory/suppression.py describes the options).
 */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>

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

/* The same trial, with the relative margin of its tightest constraint that depends on x in
 * *slack (>= 0 where feasible, < 0 beyond): the prefix products 1 - prod/cap, the nesting
 * widths/floor - 1 (the others do not move with x, and a saturated one would hide the rest). */
static int trial_slack(const sup_problem *q, const double *y, int k, double x, double *slack)
{
    double t[5], prod = 1.0, s = INFINITY, floor_;
    int j;
    for (j = 0; j <= q->n; j++) {
        t[j] = y[j];
    }
    t[k] = x;
    completion(q, t, k);
    for (j = 0; j < q->last; j++) {
        prod *= t[j];
        if (j >= k && isfinite(q->caps[j])) { /* the products that involve x */
            s = cosim_pymin(s, 1.0 - prod / (q->caps[j] * (1.0 + SUP_TOL)));
        }
    }
    for (j = k + 1; j <= q->last; j++) { /* the nesting floors that involve x */
        if (q->fixed[j] || j == q->last) {
            floor_ = nest_floor(t, j, q->p) * (1.0 - SUP_TOL);
            s = cosim_pymin(s, t[j] / floor_ - 1.0);
        }
    }
    *slack = s;
    return upper_ok(q, t);
}

/* The largest feasible x in [lo, hi) (lo feasible, hi not), to the last bisection step:
 * first regula falsi on the margin (the Illinois variant: an end kept twice has its margin
 * halved, so both ends close in) until the bracket is 1e-14 of x wide (or, when the answer
 * is at lo, a probe 1e-14 above it shows so), then bisection. Every
 * point is classified by the exact test (trial_ok's); the margin only places the next point.
 * The feasible set is an interval, so this finds the same pair of neighbouring doubles as
 * bisection alone (cosim.trajectory.windows.windows_with_fixed), in about a third of the
 * trials. */
static double largest_feasible(const sup_problem *q, const double *y, int k, double lo,
                               double hi)
{
    double s_lo, s_hi, x, s, mid;
    int it, side = 0;
    trial_slack(q, y, k, lo, &s_lo);
    trial_slack(q, y, k, hi, &s_hi);
    for (it = 0; it < 40 && isfinite(s_lo) && isfinite(s_hi) && s_lo > s_hi; it++) {
        if (hi - lo <= 1e-14 * fabs(lo)) {
            break;
        }
        x = lo + (hi - lo) * (s_lo / (s_lo - s_hi));
        if (!(x > lo && x < hi)) {
            break;
        }
        if (trial_slack(q, y, k, x, &s)) {
            lo = x;
            s_lo = s > 0.0 ? s : 0.0;
            if (side == 1) {
                s_hi *= 0.5;
            }
            side = 1;
        } else {
            hi = x;
            s_hi = s < 0.0 ? s : -0.0;
            if (side == -1) {
                s_lo *= 0.5;
            }
            side = -1;
        }
    }
    /* the answer often sits at lo (a constraint binding there, margin 0): probe just above */
    x = lo + 1e-14 * fabs(lo);
    if (hi - lo > 1e-14 * fabs(lo) && x > lo && x < hi && !trial_ok(q, y, k, x)) {
        hi = x;
    }
    for (it = 0; it < 200; it++) {
        mid = 0.5 * (lo + hi);
        if (mid <= lo || mid >= hi) {
            break;
        }
        if (trial_ok(q, y, k, mid)) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return lo;
}

int traj_windows_with_fixed(double distance, const double *bounds, double period, int boxes,
                            const double *fixed, double *gain, double *widths)
{
    sup_problem q;
    double y[5], prod, lo, hi, x;
    int j, k, any_free = 0;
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
        y[k] = largest_feasible(&q, y, k, lo, hi);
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

/* Lower bound on the duration: with S_j = P + w_1 + ... + w_j the nesting gives w_j >= S_{j-1},
 * so S_j >= 2 S_{j-1} for a free width and S_{j-1} + w_j for a prescribed one (S_0 = P, the
 * duration is S_k); a prescribed width below S_{j-1} (relative 1e-9) cannot nest. */
double traj_duration_lower_bound(double period, int boxes, const double *fixed)
{
    double total = period;
    int j;
    for (j = 0; j < boxes; j++) {
        if (fixed[j] > 0.0) {
            if (fixed[j] < total * (1.0 - 1e-9)) {
                return INFINITY;
            }
            total += fixed[j];
        } else {
            total += total;
        }
    }
    return total;
}

/* the duration P + (w_1 + ... + w_k), summed as Python's sum (from 0) */
static double sup_duration(double period, int boxes, const double *widths)
{
    double s = 0.0;
    int j;
    for (j = 0; j < boxes; j++) {
        s += widths[j];
    }
    return period + s;
}

/* math.isclose(a, b, rel_tol) with abs_tol = 0 */
static int sup_isclose(double a, double b, double rel)
{
    double scale;
    if (a == b) {
        return 1;
    }
    scale = fabs(a) > fabs(b) ? fabs(a) : fabs(b);
    return fabs(a - b) <= rel * scale;
}

enum { SUP_MAX_CAND = 48, SUP_KEEP = 4, SUP_CACHE = 96, SUP_MAX_COMBO = 625 };

typedef struct {
    double lb, duration, value;
    int idx, width, m;
} sup_cand;

/* members already solved (prescribed widths -> feasible, gain, widths) */
typedef struct {
    int n;
    double fixed[SUP_CACHE][4];
    int ok[SUP_CACHE];
    double gain[SUP_CACHE], widths[SUP_CACHE][4];
} sup_cache;

static int sup_member(sup_cache *c, double distance, const double *bounds, double period,
                      int boxes, const double *fixed, double *gain, double *widths)
{
    int i, j, same, ok;
    double g = 0.0, w[4] = {0.0, 0.0, 0.0, 0.0};
    for (i = 0; i < c->n; i++) {
        same = 1;
        for (j = 0; j < 4; j++) {
            if (c->fixed[i][j] != fixed[j]) {
                same = 0;
                break;
            }
        }
        if (same) {
            if (c->ok[i]) {
                *gain = c->gain[i];
                for (j = 0; j < boxes; j++) {
                    widths[j] = c->widths[i][j];
                }
            }
            return c->ok[i];
        }
    }
    ok = traj_windows_with_fixed(distance, bounds, period, boxes, fixed, &g, w);
    if (c->n < SUP_CACHE) {
        for (j = 0; j < 4; j++) {
            c->fixed[c->n][j] = fixed[j];
            c->widths[c->n][j] = w[j];
        }
        c->ok[c->n] = ok;
        c->gain[c->n] = g;
        c->n++;
    }
    if (ok) {
        *gain = g;
        for (j = 0; j < boxes; j++) {
            widths[j] = w[j];
        }
    }
    return ok;
}

/* one combination of per-mode options: its prescribed widths, ZV delay, duration bound */
typedef struct {
    double lb, delay, fixed[4];
    int idx, digit[4];
} sup_combo;

/* qsort order: by (lb, idx) */
static int sup_combo_order(const void *a, const void *b)
{
    const sup_combo *x = a, *y = b;
    if (x->lb != y->lb) {
        return x->lb < y->lb ? -1 : 1;
    }
    return (x->idx > y->idx) - (x->idx < y->idx);
}

/* insertion sort by (key, idx) */
static void sup_sort(sup_cand *c, int n, int by_duration)
{
    int i, j;
    for (i = 1; i < n; i++) {
        sup_cand x = c[i];
        double kx = by_duration ? x.duration : x.lb;
        for (j = i - 1; j >= 0; j--) {
            double kj = by_duration ? c[j].duration : c[j].lb;
            if (kj < kx || (kj == kx && c[j].idx < x.idx)) {
                break;
            }
            c[j + 1] = c[j];
        }
        c[j + 1] = x;
    }
}

int traj_suppress_exact(double distance, const double *bounds, double period, int boxes,
                        double base_gain, const double *base_widths, const double *omegas,
                        int n, double *gain, double *widths, int *choice, int *multiple)
{
    static const double pi = 3.14159265358979323846;
    sup_cand found[TRAJ_SUP_MAX_MODES][SUP_MAX_CAND];
    int n_found[TRAJ_SUP_MAX_MODES], n_opt[TRAJ_SUP_MAX_MODES], digit[TRAJ_SUP_MAX_MODES];
    sup_cache cache;
    double base_duration, best_duration = INFINITY, best_gain = 0.0, best_widths[4];
    int best_choice[TRAJ_SUP_MAX_MODES], best_m[TRAJ_SUP_MAX_MODES];
    sup_combo combo[SUP_MAX_COMBO];
    int need = n == 1 ? 1 : SUP_KEEP, j, i, r, have = 0, best_idx = -1, n_combo;
    if (n < 1 || n > TRAJ_SUP_MAX_MODES || boxes < 2 || boxes > TRAJ_MAX_BOXES) {
        return 0;
    }
    cache.n = 0;
    base_duration = sup_duration(period, boxes, base_widths);
    for (j = 0; j < n; j++) {
        sup_cand cand[SUP_MAX_CAND];
        int nc = 0, c;
        double tau = 2.0 * pi / omegas[j], zv_duration = base_duration + pi / omegas[j];
        for (i = 1; i <= boxes; i++) {
            double k0 = base_widths[i - 1] / tau;
            long lo = (long)floor(k0) - 1, hi = (long)ceil(k0) + 2, m;
            for (m = lo; m <= hi; m++) {
                double fixed[4] = {0.0, 0.0, 0.0, 0.0};
                if (m < 1 || nc >= SUP_MAX_CAND) {
                    continue;
                }
                cand[nc].value = (double)m * tau;
                fixed[i - 1] = cand[nc].value;
                cand[nc].lb = traj_duration_lower_bound(period, boxes, fixed);
                cand[nc].idx = nc;
                cand[nc].width = i;
                cand[nc].m = (int)m;
                nc++;
            }
        }
        sup_sort(cand, nc, 0);
        n_found[j] = 0;
        for (c = 0; c < nc; c++) {
            double beat = n_found[j] >= need ? found[j][need - 1].duration : INFINITY;
            double fixed[4] = {0.0, 0.0, 0.0, 0.0}, g, w[4];
            if (need == 1) {
                beat = cosim_pymin(beat, zv_duration);
            }
            if (cand[c].lb * (1.0 - 1e-8) > beat) {
                break;
            }
            fixed[cand[c].width - 1] = cand[c].value;
            if (sup_member(&cache, distance, bounds, period, boxes, fixed, &g, w)) {
                found[j][n_found[j]] = cand[c];
                found[j][n_found[j]].duration = sup_duration(period, boxes, w);
                n_found[j]++;
                sup_sort(found[j], n_found[j], 1);
            }
        }
        n_opt[j] = (n_found[j] < need ? n_found[j] : need) + 1; /* the last option: ZV */
        digit[j] = 0;
    }
    /* every combination (index: the last mode varying fastest, as itertools.product), with a
     * lower bound on its duration: the nesting bound of its widths and the duration of each of
     * its single options (more prescribed widths cannot shorten the member), plus the ZV
     * delays; then the combinations in the order of that bound until it exceeds the best
     * duration found (ties: the lower index, so the choice is the first shortest in product
     * order) */
    n_combo = 0;
    for (;;) {
        double fixed[4] = {0.0, 0.0, 0.0, 0.0}, delay = 0.0, bound = base_duration;
        int clash = 0;
        for (j = 0; j < n && !clash; j++) {
            if (digit[j] == n_opt[j] - 1) {
                delay += pi / (omegas[j] * sqrt(1.0)); /* ZV: half the period */
            } else {
                const sup_cand *c = &found[j][digit[j]];
                double *slot = &fixed[c->width - 1];
                if (*slot > 0.0 && !sup_isclose(*slot, c->value, 1e-12)) {
                    clash = 1;
                }
                *slot = c->value;
                bound = cosim_pymax(bound, c->duration);
            }
        }
        if (!clash && n_combo < SUP_MAX_COMBO) {
            sup_combo *cb = &combo[n_combo++];
            cb->lb = cosim_pymax(bound, traj_duration_lower_bound(period, boxes, fixed)) + delay;
            cb->delay = delay;
            cb->idx = n_combo - 1;
            for (j = 0; j < 4; j++) {
                cb->fixed[j] = fixed[j];
            }
            for (j = 0; j < n; j++) {
                cb->digit[j] = digit[j];
            }
        }
        for (j = n - 1; j >= 0; j--) {
            if (++digit[j] < n_opt[j]) {
                break;
            }
            digit[j] = 0;
        }
        if (j < 0) {
            break;
        }
    }
    qsort(combo, (size_t)n_combo, sizeof(sup_combo), sup_combo_order);
    for (r = 0; r < n_combo; r++) {
        const sup_combo *cb = &combo[r];
        double g, w[4], total;
        int ok, any = 0;
        if (cb->lb * (1.0 - 1e-8) > best_duration) {
            break;
        }
        for (j = 0; j < 4; j++) {
            any |= cb->fixed[j] > 0.0;
        }
        if (any) {
            ok = sup_member(&cache, distance, bounds, period, boxes, cb->fixed, &g, w);
            total = ok ? sup_duration(period, boxes, w) + cb->delay : INFINITY;
        } else {
            ok = 1;
            g = base_gain;
            for (i = 0; i < boxes; i++) {
                w[i] = base_widths[i];
            }
            total = base_duration + cb->delay;
        }
        if (ok && (total < best_duration || (total == best_duration && cb->idx < best_idx))) {
            best_duration = total;
            best_idx = cb->idx;
            best_gain = g;
            for (i = 0; i < boxes; i++) {
                best_widths[i] = w[i];
            }
            for (i = 0; i < n; i++) {
                int zv = cb->digit[i] == n_opt[i] - 1;
                best_choice[i] = zv ? 0 : found[i][cb->digit[i]].width;
                best_m[i] = zv ? 0 : found[i][cb->digit[i]].m;
            }
            have = 1;
        }
    }
    if (!have) {
        return 0;
    }
    *gain = best_gain;
    for (i = 0; i < boxes; i++) {
        widths[i] = best_widths[i];
    }
    for (i = 0; i < n; i++) {
        choice[i] = best_choice[i];
        multiple[i] = best_m[i];
    }
    return 1;
}
