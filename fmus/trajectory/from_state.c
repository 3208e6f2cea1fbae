/* Planning from any state: a motion of the smooth family (sinusoidal pop, crackle pulses
 * G(1 - cos 2 pi tau/P)) from a start state (position .. pop) to a target position and
 * velocity, every higher derivative zero at the end.
 *
 * The construction (docs/planner.md, "Planning from any state"):
 *
 *   brake: crackle, snap, jerk, acceleration brought to zero in turn, each with the family's
 *     own pulses and as fast as the limits allow:
 *       crackle: the pulse in progress is finished: c(tau) = G (1 - cos(phi + w tau)) with
 *         G, phi from c0 = G (1 - cos phi), pop0 = G w sin phi (pop0 = 0: the pulse's second
 *         half from its peak, at a period P' = max(P, pi |c0|/Q) that keeps |pop| <= Q);
 *       snap: one pulse of area -s, G = -s/P', P' = max(P, 2|s|/C, sqrt(2 pi |s|/Q));
 *       jerk: two pulses +-G a width w1 apart (a snap trapezoid), the one-box member:
 *         y0 = G P = min(P Gc, S, |j|/P), w1 = |j|/y0, Gc = min(C/2, Q P/(2 pi));
 *       acceleration: the two-box member moving the acceleration by -a (k = 2 of
 *         traj_optimal_windows_k on the limits shifted by two orders);
 *     or variants of it (held plateaus, the jerk reversed, the overlapped brake: the snap
 *     straight to a plateau against the acceleration, the jerk then held and brought to 0;
 *     plan_checked keeps the shortest feasible);
 *   velocity boundary: v0 -> vc (the three-box member moving the velocity: a ramp of
 *     duration T3(|vc - v0|) and displacement T3 (v0 + vc)/2, by its symmetry), a cruise at
 *     vc for Tc >= 0, vc -> v1; vc is the one of least duration with the exact displacement
 *     (cruise at +-V when it fits, else a search over vc); at rest at both ends (v0 = v1 = 0)
 *     it is the four-box member itself (traj_optimal_windows), the rest-to-rest plan bit for
 *     bit.
 *
 * Every piece is a start state (position .. snap) plus a crackle of the form
 * alpha + beta (1 - cos w tau) + gamma sin w tau, evaluated in closed form: the n-fold
 * integrals of (1 - cos w tau) are the pulse integrals H_n of cascade.c, those of sin w tau
 * are H_{n-1}/w. The members' segment-start states come from traj_profile_init (exact
 * nested windows); the orders each stage brings to zero are set to exactly zero after it.
 */
#include "trajectory.h"

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

static const char *const ORDER[7] = {"position", "velocity", "acceleration", "jerk",
                                     "snap",     "crackle",  "pop"};

/* relative slack of the limit checks */
#define FROM_RTOL 1e-9
/* a derivative, a change of velocity or acceleration, or a displacement below this is none:
 * the closed forms of members moving such amounts reach subnormal doubles (1e-100 of any unit
 * is no motion) */
#define FROM_NEGLIGIBLE 1e-100

/* ------------------------------------------------------------------ one piece */

/* the pulse's integrals at tau (s = sin w tau, c = cos w tau, w > 0, t2 = tau^2): h0 = 1 - c,
 * h_n = the integral of h_{n-1} from 0 to tau (h1 = tau - s/w, ..., h5); iw = 1/w */
static void pulse_integrals(double tau, double t2, double w, double s, double c, double *h,
                            double *iw_out)
{
    const double iw = 1.0 / w, iw2 = iw * iw, iw3 = iw2 * iw, iw4 = iw2 * iw2, iw5 = iw4 * iw;
    h[0] = 1.0 - c;
    h[1] = tau - s * iw;
    h[2] = 0.5 * t2 - h[0] * iw2;
    h[3] = tau * (t2 / 6.0 - iw2) + s * iw3;
    h[4] = t2 * (t2 / 24.0 - 0.5 * iw2) + h[0] * iw4;
    h[5] = tau * (t2 * (t2 / 120.0 - iw2 / 6.0) + iw4) - s * iw5;
    *iw_out = iw;
}

/* the piece's state at tau given s = sin w tau and c = cos w tau */
static void piece_eval_sc(const traj_from_piece *pc, double tau, double s, double c,
                          double *out)
{
    const double *x = pc->x;
    double w = pc->w, a = pc->alpha, b = pc->beta, g = pc->gamma;
    double t2 = tau * tau, t3 = t2 * tau, h[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0}, iw = 0.0;
    const int in_phase = a == 0.0 && g == 0.0 && !signbit(g) && (b == 0.0 || w > 0.0);
    /* in_phase: a gap (beta 0) or a pulse in phase (alpha = gamma = 0, the members' segments
     * and the brake's pulses): the expression below without its terms in alpha and gamma.
     * Those are exact zeros (alpha tau, gamma h0/w, ...: finite times 0) and its every sum
     * ends with the gamma term, +0 (gamma is +0): a zero term changes a sum's value only in
     * the sign of a zero result, which the last + 0.0 makes +0 in both; so the same doubles,
     * the gaps without the pulse integrals (all 0 there) */
    if (in_phase && b == 0.0) {
        s = 0.0, c = 1.0; /* (as below) */
        out[6] = b * w * s + g * w * c;
        out[5] = a + b * h[0] + g * s;
        out[4] = x[4] + 0.0;
        out[3] = x[3] + tau * x[4] + 0.0;
        out[2] = x[2] + tau * (x[3] + 0.5 * tau * x[4]) + 0.0;
        out[1] = x[1] + tau * (x[2] + tau * (0.5 * x[3] + tau * x[4] / 6.0)) + 0.0;
        out[0] = x[0] + tau * (x[1] + tau * (0.5 * x[2] + tau * (x[3] / 6.0 + tau * x[4] / 24.0))) +
                 0.0;
        return;
    }
    if (w > 0.0 && (b != 0.0 || g != 0.0)) {
        pulse_integrals(tau, t2, w, s, c, h, &iw);
    } else {
        s = 0.0, c = 1.0;
    }
    if (in_phase) {
        out[6] = b * w * s + g * w * c;
        out[5] = a + b * h[0] + g * s;
        out[4] = x[4] + b * h[1] + 0.0;
        out[3] = x[3] + tau * x[4] + b * h[2] + 0.0;
        out[2] = x[2] + tau * (x[3] + 0.5 * tau * x[4]) + b * h[3] + 0.0;
        out[1] = x[1] + tau * (x[2] + tau * (0.5 * x[3] + tau * x[4] / 6.0)) + b * h[4] + 0.0;
        out[0] = x[0] + tau * (x[1] + tau * (0.5 * x[2] + tau * (x[3] / 6.0 + tau * x[4] / 24.0))) +
                 b * h[5] + 0.0;
        return;
    }
    /* crackle and pop: c(tau) = alpha + beta (1 - cos w tau) + gamma sin w tau */
    out[6] = b * w * s + g * w * c;
    out[5] = a + b * h[0] + g * s;
    out[4] = x[4] + a * tau + b * h[1] + g * h[0] * iw;
    out[3] = x[3] + tau * x[4] + a * 0.5 * t2 + b * h[2] + g * h[1] * iw;
    out[2] = x[2] + tau * (x[3] + 0.5 * tau * x[4]) + a * t3 / 6.0 + b * h[3] + g * h[2] * iw;
    out[1] = x[1] + tau * (x[2] + tau * (0.5 * x[3] + tau * x[4] / 6.0)) + a * t2 * t2 / 24.0 +
             b * h[4] + g * h[3] * iw;
    out[0] = x[0] + tau * (x[1] + tau * (0.5 * x[2] + tau * (x[3] / 6.0 + tau * x[4] / 24.0))) +
             a * t3 * t2 / 120.0 + b * h[5] + g * h[4] * iw;
}

static void piece_eval(const traj_from_piece *pc, double tau, double *out)
{
    double s = 0.0, c = 1.0;
    if (pc->w > 0.0 && (pc->beta != 0.0 || pc->gamma != 0.0)) {
        double wt = pc->w * tau;
        s = sin(wt), c = cos(wt);
    }
    piece_eval_sc(pc, tau, s, c, out);
}

/* ------------------------------------------------------------------ building */

/* the brake's stages that several variants share (plan_checked's search of one start): the
 * state after the crackle stage (slot 0, every variant), and after the snap stage for the
 * snap holds none, bit 0 and bit 2 (slots 1..3, the variants without the overlapped brake):
 * restored instead of computed again (the same operations gave them: the same doubles) */
enum { CACHE_PIECES = 8 };
typedef struct {
    int have[4], used[4], n[4];
    int dropped[4]; /* slot 2, 3: that snap hold found not to apply (brake returned 1) */
    double t[4], cur[4][7], scale[7];
    traj_from_piece pieces[4][CACHE_PIECES];
    int have_ov, ov_applies; /* the overlapped brake's roots (snap_overlap): sgn, e, tau2 */
    double ov[3];
} brake_cache;

/* the three-box ramp's constants at a period and limits (ramp_init): the gain bound y0_fixed
 * from every order but the distance, the jerk and acceleration caps, P^3 2^3, and the
 * regimes' bounds (ramp_compute) */
typedef struct {
    double y0_fixed, cap1, cap2, p3x8, x_fix, d_cube, d_fix, half_iy0, h, h2, h3;
    int cube_fast; /* 1: P < 1e50 and 1e-90 < h^3 < 1e88 (cube_shifted_root's fast path) */
} ramp_consts;

/* The velocity searches of one plan_checked call share its limits and period, so the ramp's
 * constants and every ramp duration T3(d) it computed: a search evaluates speeds another
 * search (or itself: a root's end, the build's vc) evaluated before, and every search's
 * second ramp ends at the same v1 (37 % of the ramp durations of the benchmark's timed plans
 * repeated one of the same plan). Direct-mapped, keyed by the bits of d (a slot another d
 * took is computed again and overwritten): the same doubles as computed again */
enum { RAMP_MEMO_SHIFT = 56, RAMP_MEMO = 1 << (64 - RAMP_MEMO_SHIFT) };
typedef struct {
    int have; /* k computed */
    ramp_consts k;
    uint64_t key[RAMP_MEMO]; /* 0: empty (d > 0, never all zero bits) */
    double value[RAMP_MEMO];
} ramp_memo;

typedef struct {
    traj_from_plan *plan;
    double t;      /* time reached */
    int used;      /* the brake's holds actually applied (bits as `hold`) */
    int dry;       /* 1: only the times and the piece count (traj_plan_from_deferred) */
    int stop;      /* a search's brake variant: brake() stops (returns 1) at the first stage
                      where one of these holds did not apply (plan_variant would drop it) */
    brake_cache *cache; /* NULL, or the stages shared by the variants of one search */
    int lazy;      /* 1: a search (plan_variant's modes 3 and 5): the brake's last member
                      counted, not built (brake: its end in closed form) */
    int n_real;    /* the pieces built (-1: all); the others counted only */
    ramp_memo *vb; /* NULL, or the ramp durations of plan_checked's velocity searches */
    double cur[7]; /* state reached: position .. pop */
    char *msg;
    size_t len;
} builder;

/* append a piece of `duration` from the current state; the state moves to its end (full:
 * the piece is one whole pulse, w duration = 2 pi, its end taken with sin 0 and cos 1) */
static int push_piece(builder *b, double duration, double alpha, double beta, double gamma,
                      double w, int full)
{
    traj_from_plan *p = b->plan;
    traj_from_piece *pc;
    if (!(duration > 0.0)) {
        return 0;
    }
    if (p->n_pieces >= TRAJ_FROM_MAX_PIECES) {
        if (b->msg == NULL) {
            return -1; /* quiet: no message formatted */
        }
        return cosim_fail(b->msg, b->len, "plan_from: more than %d pieces (internal)",
                          TRAJ_FROM_MAX_PIECES);
    }
    if (b->dry) { /* the time and the count only: the state is not read again */
        p->n_pieces++;
        b->t += duration;
        return 0;
    }
    pc = &p->pieces[p->n_pieces++];
    pc->start = b->t, pc->duration = duration;
    memcpy(pc->x, b->cur, 5 * sizeof(double));
    pc->alpha = alpha, pc->beta = beta, pc->gamma = gamma, pc->w = w;
    if (full) {
        piece_eval_sc(pc, duration, 0.0, 1.0, b->cur);
    } else {
        piece_eval(pc, duration, b->cur);
    }
    b->t += duration;
    return 0;
}

static int push(builder *b, double duration, double alpha, double beta, double gamma, double w)
{
    return push_piece(b, duration, alpha, beta, gamma, w, 0);
}

/* one whole crackle pulse beta (1 - cos w tau) of period T (w = 2 pi/T) */
static int push_pulse(builder *b, double T, double beta)
{
    return push_piece(b, T, 0.0, beta, 0.0, 2.0 * COSIM_PI / T, 1);
}

/* the limits of a member moving derivative `order` (bounds of orders order + 1 ..) */
static void shifted_bounds(const double *bounds, int order, double *out)
{
    int r;
    for (r = 0; r < 6; r++) {
        out[r] = order + r < 6 ? bounds[order + r] : INFINITY;
    }
}

/* push_member without the member's states (a dry builder): its segments' durations pushed in
 * order, the segment starts computed as traj_profile_init computes them (cascade.c: the pulse
 * starts, each pulse's end, kept sorted; the duration P + (w_1 + ... + w_k)), so the times
 * and the piece count are the built plan's bit for bit */
static int dry_member(builder *b, double delta, double period, double gain,
                      const double *widths, int k)
{
    double seg[2 << TRAJ_MAX_BOXES], sum = 0.0, duration;
    int i, m, n = 1 << k;
    if (traj_check_member(delta, period, gain, widths, k, b->msg, b->len)) {
        return -1;
    }
    for (i = 0; i < k; i++) {
        sum += widths[i];
    }
    duration = period + sum;
    seg[0] = 0.0, seg[1] = period;
    for (m = 0; m < k; m++) { /* traj_pulse_starts's sums, in its order (binary: time order):
                                 its widths of i's bits added lowest first, so the sum of i
                                 in [2^m, 2^(m+1)) is the sum of i - 2^m plus widths[m]
                                 (0 + w = w exactly): the same doubles */
        int lo = 1 << m;
        for (i = lo; i < 2 * lo; i++) {
            double st = seg[2 * (i - lo)] + widths[m];
            seg[2 * i] = st;
            seg[2 * i + 1] = st + period;
        }
    }
    for (i = 1; i < 2 * n; i++) {
        seg[i] = cosim_pymax(seg[i], seg[i - 1]);
    }
    for (i = 0; i < 2 * n; i++) { /* push_piece's dry count, written in (its error: its own) */
        double dur = (i + 1 < 2 * n ? seg[i + 1] : duration) - seg[i];
        if (dur > 0.0) {
            if (b->plan->n_pieces >= TRAJ_FROM_MAX_PIECES) {
                return push(b, dur, 0.0, 0.0, 0.0, 0.0);
            }
            b->plan->n_pieces++;
            b->t += dur;
        }
    }
    return 0;
}

/* the k-box member (k = 5 - order) moving derivative `order` by delta, as pieces; its
 * windows were chosen by the caller (gain, widths) */
static int push_member(builder *b, int order, double delta, double period, double gain,
                       const double *widths)
{
    traj_profile pr;
    int k = 4 - order, i, r;
    double base = b->cur[order], dir;
    if (fabs(delta) < FROM_NEGLIGIBLE) {
        b->cur[order] = base + delta;
        return 0;
    }
    if (b->dry) {
        return dry_member(b, delta, period, gain, widths, k);
    }
    if (traj_profile_init(&pr, delta, period, gain, widths, k, b->msg, b->len)) {
        return -1;
    }
    dir = pr.direction;
    for (i = 0; i < pr.n_seg; i++) {
        double end = i + 1 < pr.n_seg ? pr.seg_start[i + 1] : pr.duration;
        double dur = end - pr.seg_start[i];
        if (!(dur > 0.0)) {
            continue;
        }
        /* the member's exact segment-start state for orders order .. 4 */
        b->cur[order] = base + dir * pr.states[i][0];
        for (r = 1; r <= k; r++) {
            b->cur[order + r] = dir * pr.states[i][r];
        }
        if (push(b, dur, 0.0, dir * pr.seg_sg[i], 0.0, pr.w)) {
            return -1;
        }
    }
    b->cur[order] = base + delta; /* exactly at the end: the member's distance */
    for (r = order + 1; r < 7; r++) {
        b->cur[r] = 0.0;
    }
    return 0;
}

/* ------------------------------------------------------------------ the brake */

/* the acceleration left after: the snap plateau s held for tau, its pulse (period ps, snap
 * to 0), then the jerk trapezoid (one-box member) bringing the jerk to 0 */
static double accel_after(double a, double j, double s, double ps, double tau, double period,
                          double gc_p, double smax, double *j1)
{
    double w = 2.0 * COSIM_PI / ps, jh = j + s * tau, ah = a + j * tau + 0.5 * s * tau * tau;
    double y0, t1;
    /* the pulse: jerk + s ps/2, acceleration + jh ps + s (ps^2/3 + 1/w^2) */
    ah += jh * ps + s * (ps * ps / 3.0 + 1.0 / (w * w));
    *j1 = jh + 0.5 * s * ps;
    y0 = cosim_pymin(cosim_pymin(gc_p, smax), fabs(*j1) / period);
    t1 = y0 > 0.0 ? period + fabs(*j1) / y0 : 0.0;
    return ah + 0.5 * *j1 * t1;
}

/* The one sign change of f(tau) = accel_after on (0, hi), in closed form, or -1 (none, more
 * than one, or a piece's quadratic nearly tangent to 0). With Y1 = min(gc_p, smax),
 * J0 = j + s ps/2 and K = s (ps^2/3 + 1/w^2): the acceleration before the trapezoid is
 * (a + j ps + K) + (j + s ps) tau + s tau^2/2, the jerk j1 = J0 + s tau, and the trapezoid
 * adds j1 P where |j1| <= P Y1 (its duration 2P), else j1 (P + |j1|/Y1)/2: a quadratic in tau
 * between the breakpoints (+-P Y1 - J0)/s */
static double extension_root(double a, double j, double s, double ps, double hi, double period,
                             double gc_p, double smax)
{
    double w = 2.0 * COSIM_PI / ps, y1 = cosim_pymin(gc_p, smax), py = period * y1;
    double j0 = j + 0.5 * s * ps, k = s * (ps * ps / 3.0 + 1.0 / (w * w)), x[4], r = -1.0;
    double cand[2] = {(py - j0) / s, (-py - j0) / s};
    int n = 0, i, m, found = 0;
    x[n++] = 0.0;
    for (i = 0; i < 2; i++) {
        if (cand[i] > 0.0 && cand[i] < hi) {
            x[n++] = cand[i];
        }
    }
    if (n == 3 && x[2] < x[1]) {
        double t = x[1];
        x[1] = x[2], x[2] = t;
    }
    x[n++] = hi;
    for (i = 0; i + 1 < n; i++) {
        double l = x[i], h = x[i + 1], mm = 0.5 * (l + h), jm = j0 + s * mm, c0, c1, c2, disc;
        double z[2];
        int nz = 0;
        if (!(h > l)) {
            continue;
        }
        c0 = a + j * ps + k, c1 = j + s * ps, c2 = 0.5 * s;
        if (fabs(jm) > py) {
            double sg = jm > 0.0 ? 1.0 : -1.0;
            c0 += 0.5 * period * j0 + 0.5 * sg * j0 * j0 / y1;
            c1 += 0.5 * period * s + sg * j0 * s / y1;
            c2 += 0.5 * sg * s * s / y1;
        } else {
            c0 += period * j0, c1 += period * s;
        }
        if (c2 == 0.0) {
            if (c1 != 0.0) {
                z[nz++] = -c0 / c1;
            }
        } else {
            disc = c1 * c1 - 4.0 * c2 * c0;
            if (fabs(disc) <= 1e-6 * c1 * c1) {
                return -1.0; /* (nearly tangent) */
            }
            if (disc > 0.0) {
                double q = -0.5 * (c1 + (c1 >= 0.0 ? 1.0 : -1.0) * sqrt(disc));
                z[nz++] = q / c2;
                if (q != 0.0) {
                    z[nz++] = c0 / q;
                }
            }
        }
        for (m = 0; m < nz; m++) {
            if (z[m] > l && z[m] < h) {
                r = z[m], found++;
            }
        }
        if (!isfinite(c0) || !isfinite(c1) || !isfinite(c2)) {
            return -1.0;
        }
    }
    return found == 1 ? r : -1.0;
}

/* how long to hold the snap plateau s (of the sign of the jerk j, against the acceleration
 * a) so that the jerk trapezoid after its pulse lands the acceleration at 0 (the jerk kept
 * within J): the family's own way to end an acceleration, by bisection. That bisection ends at
 * two neighbouring doubles, so where the test changes once near the one root r of
 * extension_root it ends at the last double before that change whatever its path: found
 * from r (a bracket stepped out by 4, 16, 64 .. ulps within 1e-12 hi, halved to neighbouring
 * doubles), else the bisection */
static double snap_extension(double a, double j, double s, double ps, const double *bounds,
                             double period)
{
    double J = bounds[2], gc = cosim_pymin(bounds[4] / 2.0, bounds[5] * period /
                                           (2.0 * COSIM_PI));
    double gc_p = gc * period, lo = 0.0, hi, j1, f_lo, f_hi;
    int it;
    hi = isfinite(J) ? ((s > 0.0 ? J : -J) - j - 0.5 * s * ps) / s : INFINITY;
    if (!(hi > 0.0)) {
        return 0.0;
    }
    f_lo = accel_after(a, j, s, ps, 0.0, period, gc_p, bounds[3], &j1);
    if (!isfinite(hi)) { /* no jerk limit: double until the sign changes */
        hi = ps;
        for (it = 0; it < 200; it++, hi *= 2.0) {
            f_hi = accel_after(a, j, s, ps, hi, period, gc_p, bounds[3], &j1);
            if ((f_hi > 0.0) != (f_lo > 0.0)) {
                break;
            }
        }
    }
    f_hi = accel_after(a, j, s, ps, hi, period, gc_p, bounds[3], &j1);
    if ((f_hi > 0.0) == (f_lo > 0.0)) {
        return (f_lo > 0.0) == (a > 0.0) ? hi : 0.0; /* the jerk limit first, or no need */
    }
    {
        double r = extension_root(a, j, s, ps, hi, period, gc_p, bounds[3]);
        if (r >= 1e-30 * hi) {
            double l = r, h = r, step = 4.0 * (nextafter(r, INFINITY) - r), win = 1e-12 * hi;
            int up = (accel_after(a, j, s, ps, r, period, gc_p, bounds[3], &j1) > 0.0) ==
                     (f_lo > 0.0);
            for (it = 0; it < 40; it++, step *= 4.0) { /* l: the test holds, h: not */
                double x = up ? cosim_pymin(r + step, hi) : cosim_pymax(r - step, 0.0);
                int same = (accel_after(a, j, s, ps, x, period, gc_p, bounds[3], &j1) > 0.0) ==
                           (f_lo > 0.0);
                if (fabs(x - r) > win) {
                    it = 40;
                    break;
                }
                if (up != same) {
                    if (up) {
                        h = x;
                    } else {
                        l = x;
                    }
                    break;
                }
                if (up) {
                    l = x;
                } else {
                    h = x;
                }
            }
            if (it < 40) {
                for (it = 0; it < 200; it++) {
                    double mid = 0.5 * (l + h);
                    if (mid == l || mid == h) {
                        return l;
                    }
                    if ((accel_after(a, j, s, ps, mid, period, gc_p, bounds[3], &j1) > 0.0) ==
                        (f_lo > 0.0)) {
                        l = mid;
                    } else {
                        h = mid;
                    }
                }
            }
        }
    }
    for (it = 0; it < 200; it++) {
        double mid = 0.5 * (lo + hi), fm;
        if (mid == lo || mid == hi) {
            break;
        }
        fm = accel_after(a, j, s, ps, mid, period, gc_p, bounds[3], &j1);
        if ((fm > 0.0) == (f_lo > 0.0)) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return lo;
}

/* the one-box member moving the jerk by dj (a snap trapezoid, y0 = G P = min(P Gc, S,
 * |dj|/P), w1 = |dj|/y0): its duration P + w1 */
static inline double trap_duration(double dj, double period, double gc_p, double smax)
{
    double y0 = cosim_pymin(cosim_pymin(gc_p, smax), fabs(dj) / period);
    return dj == 0.0 ? 0.0 : period + fabs(dj) / y0;
}

/* the acceleration after the jerk is moved from j to j2, then (no hold) from j2 to 0, from a:
 * each trapezoid adds (start + end)/2 times its duration */
static inline double accel_after_reversal(double a, double j, double j2, double period,
                                          double gc_p, double smax)
{
    return a + 0.5 * (j + j2) * trap_duration(j2 - j, period, gc_p, smax) +
           0.5 * j2 * trap_duration(-j2, period, gc_p, smax);
}

static int push_trap(builder *b, double dj, double period, double gc_p, double smax)
{
    double y0 = cosim_pymin(cosim_pymin(gc_p, smax), fabs(dj) / period), w1, g;
    double w = 2.0 * COSIM_PI / period, j_end = b->cur[3] + dj;
    if (dj == 0.0) {
        return 0;
    }
    w1 = fabs(dj) / y0, g = (dj > 0.0 ? 1.0 : -1.0) * y0 / period;
    if (push_pulse(b, period, g)) {
        return -1;
    }
    b->cur[4] = g * period, b->cur[5] = 0.0, b->cur[6] = 0.0;
    if (push(b, w1 - period, 0.0, 0.0, 0.0, w)) {
        return -1;
    }
    b->cur[5] = 0.0, b->cur[6] = 0.0;
    if (push_pulse(b, period, -g)) {
        return -1;
    }
    b->cur[3] = j_end, b->cur[4] = 0.0, b->cur[5] = 0.0, b->cur[6] = 0.0;
    return 0;
}

/* sa G(m), sa = sgn a: the acceleration left by the reversal to j2 = -sa m, signed so that
 * G > 0 while it does not overshoot */
/* the root of c0 + c1 x + c2 x^2 nearest mm (the linear root where c2 = 0; else the
 * quadratic's two roots in the cancellation-free form q = -(c1 + sign(c1) sqrt(disc)) / 2,
 * r1 = q / c2, r2 = c0 / q, a negative discriminant taken as 0) */
static double root_near(double c0, double c1, double c2, double mm) {
    double disc, q, r1, r2;
    if (c2 == 0.0) {
        return -c0 / c1;
    }
    disc = c1 * c1 - 4.0 * c2 * c0;
    q = -0.5 * (c1 + (c1 >= 0.0 ? 1.0 : -1.0) * sqrt(cosim_pymax(disc, 0.0)));
    r1 = q / c2, r2 = q != 0.0 ? c0 / q : r1;
    return fabs(r1 - mm) < fabs(r2 - mm) ? r1 : r2;
}

static double reversal_g(double a, double j, double m, double period, double gc_p,
                         double smax)
{
    double sa = a > 0.0 ? 1.0 : -1.0;
    return sa * accel_after_reversal(a, j, -sa * m, period, gc_p, smax);
}

/* The sign change of G on [0, J] (G(0) > 0 >= G(J)) that jerk_reversal's bisection for the
 * largest |j2| landing without a hold converges to, in closed form (the bisection then
 * evaluates only its midpoints within 1e-12 J of it). With u = sa j and
 * Y1 = min(gc_p, smax) (trap_duration(x) = P + max(P, |x|/Y1), 0 at x = 0)
 *   G(m) = |a| + (u - m)/2 (P + max(P, |m + u|/Y1)) - m/2 (P + max(P, m/Y1)),
 * a quadratic in m between the breakpoints P Y1, P Y1 - u, -P Y1 - u and -u (there the first
 * ramp vanishes): the first sign change, a root of a piece's quadratic (to rounding) or a
 * breakpoint where G jumps; -1 if none, or if G is positive again at a later breakpoint (not
 * monotone there: then the bisection alone decides, as it did; a rise and fall between two
 * breakpoints is not seen: none on the 4999 reversals of the benchmark's sets) */
static double reversal_root(double a, double j, double J, double period, double gc_p,
                            double smax)
{
    double y1 = cosim_pymin(gc_p, smax), u = (a > 0.0 ? 1.0 : -1.0) * j, py = period * y1;
    double x[6], cand[4] = {py, py - u, -py - u, -u}, r = -1.0;
    int n = 0, i, k;
    x[n++] = 0.0;
    for (i = 0; i < 4; i++) { /* the breakpoints inside (0, J), sorted */
        if (cand[i] > 0.0 && cand[i] < J) {
            for (k = n; k > 1 && x[k - 1] > cand[i]; k--) {
                x[k] = x[k - 1];
            }
            x[k] = cand[i];
            n++;
        }
    }
    x[n++] = J;
    for (i = 0; i + 1 < n; i++) {
        double lo = x[i], hi = x[i + 1], mm, c0, c1, c2, qlo, qhi;
        if (!(hi > lo)) {
            continue;
        }
        mm = 0.5 * (lo + hi), c0 = fabs(a), c1 = 0.0, c2 = 0.0;
        if (fabs(mm + u) > py) { /* (u - m)/2 (P + sg (m + u)/Y1) */
            double sg = mm + u > 0.0 ? 1.0 : -1.0;
            c0 += 0.5 * (period * u + sg * u * u / y1), c1 -= 0.5 * period, c2 -= 0.5 * sg / y1;
        } else { /* (u - m) P */
            c0 += period * u, c1 -= period;
        }
        if (mm > py) { /* -m/2 (P + m/Y1) */
            c1 -= 0.5 * period, c2 -= 0.5 / y1;
        } else { /* -m P */
            c1 -= period;
        }
        qlo = c0 + lo * (c1 + lo * c2), qhi = c0 + hi * (c1 + hi * c2);
        if (!(qlo > 0.0)) {
            r = lo; /* (G jumps down at lo) */
        } else if (qhi > 0.0) {
            if (reversal_g(a, j, hi, period, gc_p, smax) > 0.0) {
                continue;
            }
            r = hi; /* (G jumps down at hi) */
        } else {
            r = root_near(c0, c1, c2, mm);
        }
        for (k = i + 1; k + 1 < n; k++) { /* G positive again at a later breakpoint: not
                                             monotone, the bisection's own sign change */
            if (reversal_g(a, j, x[k], period, gc_p, smax) > 0.0) {
                return -1.0;
            }
        }
        return r == r ? cosim_pymin(cosim_pymax(r, lo), hi) : -1.0;
    }
    return -1.0;
}

/* The last double m in (0, J) before the acceleration left by the reversal to -sa m changes
 * sign (jerk_reversal's test: (f > 0) == (a > 0) holds at m, not at the next double), found
 * around r (reversal_root's, within 1e-12 J of that change as jerk_reversal's bisection
 * assumes): a bracket stepped out from r (4, 16, 64 .. ulps), then halved to neighbouring
 * doubles, the test evaluated at every point. -1 if no bracket is found within 1e-12 J of r
 * (then the bisection decides) */
static double reversal_landing(double a, double j, double J, double r, double period,
                               double gc_p, double smax)
{
    double sa = a > 0.0 ? 1.0 : -1.0, lo, hi, step = 4.0 * (nextafter(r, INFINITY) - r);
    double win = 1e-12 * J;
    int it, up = (accel_after_reversal(a, j, -sa * r, period, gc_p, smax) > 0.0) == (a > 0.0);
    lo = hi = r;
    for (it = 0; it < 40; it++, step *= 4.0) { /* lo: G > 0, hi: G <= 0 */
        double x = up ? cosim_pymin(r + step, J) : cosim_pymax(r - step, 0.0);
        int pos = (accel_after_reversal(a, j, -sa * x, period, gc_p, smax) > 0.0) == (a > 0.0);
        if (fabs(x - r) > win) {
            return -1.0;
        }
        if (up && !pos) {
            hi = x;
            break;
        }
        if (!up && pos) {
            lo = x;
            break;
        }
        if (up) {
            lo = x;
        } else {
            hi = x;
        }
    }
    if (it == 40) {
        return -1.0;
    }
    for (it = 0; it < 100; it++) {
        double mid = 0.5 * (lo + hi);
        if (mid == lo || mid == hi) {
            return lo;
        }
        if ((accel_after_reversal(a, j, -sa * mid, period, gc_p, smax) > 0.0) == (a > 0.0)) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return -1.0;
}

/* bit 3 of hold: the jerk reversed to j2 = -sign(a) J (or less, by bisection, where that would
 * overshoot), held, and brought back to 0 so that the acceleration lands at 0: one ramp-down of
 * the acceleration as the family ends one, instead of the jerk to 0 then a two-box member;
 * 1 if it applies (built), 0 if not */
static int jerk_reversal(builder *b, const double *bounds, double period, int *rc)
{
    double a = b->cur[2], j = b->cur[3], J = bounds[2], S = bounds[3];
    double gc_p = cosim_pymin(bounds[4] / 2.0, bounds[5] * period / (2.0 * COSIM_PI)) * period;
    double sa = a > 0.0 ? 1.0 : -1.0, j2 = -sa * J, f, tau;
    int it;
    *rc = 0;
    if (a == 0.0 || !isfinite(J)) {
        return 0;
    }
    f = accel_after_reversal(a, j, j2, period, gc_p, S);
    if ((f > 0.0) != (a > 0.0)) { /* overshoots at J: the largest |j2| that lands without hold */
        double lo, hi = J, f_lo = accel_after_reversal(a, j, 0.0, period, gc_p, S);
        if ((f_lo > 0.0) != (a > 0.0)) {
            return 0; /* even stopping the jerk overshoots: not this variant */
        }
        /* bisected; where the root r of G is known (reversal_root), the midpoints further
         * than 1e-12 J from it are decided by their side of r, the others evaluated. That
         * bisection ends at two neighbouring doubles (from [0, J], r >= 1e-6 J: at most 73
         * halvings), so where the sign of G falls once near r it ends at the last double
         * before that fall whatever its path: found from r directly (reversal_landing, -1
         * where it cannot say: then the bisection) */
        double r = reversal_root(a, j, J, period, gc_p, S);
        lo = r >= 1e-6 * J ? reversal_landing(a, j, J, r, period, gc_p, S) : -1.0;
        if (lo >= 0.0) {
            it = 100; /* (found) */
        } else {
            lo = 0.0, it = 0;
        }
        for (; it < 100; it++) {
            double mid = 0.5 * (lo + hi), fm;
            if (mid == lo || mid == hi) {
                break;
            }
            if (r >= 0.0 && fabs(mid - r) > 1e-12 * J) {
                fm = mid < r ? a : -a;
            } else {
                fm = accel_after_reversal(a, j, -sa * mid, period, gc_p, S);
            }
            if ((fm > 0.0) == (a > 0.0)) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        j2 = -sa * lo;
        f = accel_after_reversal(a, j, j2, period, gc_p, S);
    }
    if (j2 == 0.0) {
        return 0;
    }
    tau = -f / j2; /* the hold at j2 that lands the acceleration at 0 */
    b->used |= 8;
    if ((*rc = push_trap(b, j2 - j, period, gc_p, S)) != 0) {
        return 1;
    }
    if (tau > 0.0 && (*rc = push(b, tau, 0.0, 0.0, 0.0, 2.0 * COSIM_PI / period)) != 0) {
        return 1;
    }
    b->cur[3] = j2, b->cur[4] = 0.0, b->cur[5] = 0.0, b->cur[6] = 0.0;
    if ((*rc = push_trap(b, -j2, period, gc_p, S)) != 0) {
        return 1;
    }
    b->cur[2] = 0.0, b->cur[3] = 0.0;
    return 1;
}

/* a snap pulse of the brake for a snap change ds: area ds at a period T that keeps its
 * crackle peak 2|ds|/T within C and its pop peak 2 pi |ds|/T^2 within Q (never below P) */
static inline double snap_pulse_period(double ds, double period, double C, double Q)
{
    return cosim_pymax(cosim_pymax(period, 2.0 * fabs(ds) / C),
                       sqrt(2.0 * COSIM_PI * fabs(ds) / Q));
}

/* (a, j, s) moved by a pulse changing the snap by ds over T: snap s + (ds/T)(t - sin(wt)/w),
 * so jerk + s T + ds T/2, acceleration + j T + s T^2/2 + ds (T^2/6 - 1/w^2), w = 2 pi/T */
static inline void snap_pulse_moments(double *a, double *j, double s, double ds, double T)
{
    double w = 2.0 * COSIM_PI / T;
    *a += *j * T + 0.5 * s * T * T + ds * (T * T / 6.0 - 1.0 / (w * w));
    *j += s * T + 0.5 * ds * T;
}

/* the overlapped brake (bit 4 of hold): the snap taken from s straight to sstar (one pulse of
 * period t1, not to 0 first), held tau1, brought to 0 (a pulse of period t2), the jerk j2 so
 * reached held tau2, then brought to 0 by the one-box member (a snap trapezoid): the
 * acceleration at the end */
static inline double overlap_after(double a, double j, double s, double sstar, double t1,
                                   double t2, double tau1, double tau2, double period,
                                   double gc_p, double smax, double *j2)
{
    snap_pulse_moments(&a, &j, s, sstar - s, t1);
    a += tau1 * (j + 0.5 * sstar * tau1);
    j += sstar * tau1;
    snap_pulse_moments(&a, &j, sstar, -sstar, t2);
    *j2 = j;
    a += j * tau2;
    return a + 0.5 * j * trap_duration(-j, period, gc_p, smax);
}

/* the overlapped brake along its one parameter e >= 0: the snap plateau sstar = -sgn e up to
 * the limit S (no hold), then held tau1 = e - S at -sgn S; the acceleration at the end (the
 * jerk j2 held tau2) */
static inline double overlap_path(double a, double j, double s, double sgn, double e,
                                  double tau2, double period, const double *bounds, double gc_p,
                                  double *j2)
{
    double S = bounds[3], m = cosim_pymin(e, S), sstar = -sgn * m;
    double t1 = snap_pulse_period(sstar - s, period, bounds[4], bounds[5]);
    double t2 = snap_pulse_period(sstar, period, bounds[4], bounds[5]);
    return overlap_after(a, j, s, sstar, t1, t2, cosim_pymax(0.0, e - S), tau2, period, gc_p,
                         S, j2);
}

/* along overlap_path: g(e) = sgn j2 + J (which 1: the jerk's plateau at its limit at the
 * root) or sgn a_end (which 2: the acceleration landed at 0), both falling with e */
static double overlap_g(int which, double a, double j, double s, double sgn, double e,
                        double period, const double *bounds, double gc_p)
{
    double j2, f = overlap_path(a, j, s, sgn, e, 0.0, period, bounds, gc_p, &j2);
    return which == 1 ? sgn * j2 + bounds[2] : sgn * f;
}

/* a root of overlap_g in [lo, hi] (g(lo) > 0 >= g(hi)), Illinois, to the last bits: the end
 * of the final bracket on the side `side` (0: lo, g > 0; 1: hi, g <= 0) */
static double overlap_root(int which, double a, double j, double s, double sgn, double lo,
                           double hi, double glo, double ghi, double period,
                           const double *bounds, double gc_p, int side)
{
    int it, last = 0;
    for (it = 0; it < 100; it++) {
        double x = lo + (hi - lo) * glo / (glo - ghi), gx, tol = 0.45e-15 * hi;
        if (hi - lo > 4.0 * tol) { /* a secant point at an end (where g is about 0 there)
                                      moved in by tol: the bracket closes, no halvings */
            x = cosim_pymin(cosim_pymax(x, lo + tol), hi - tol);
        }
        if (!(x > lo && x < hi)) {
            x = 0.5 * (lo + hi);
        }
        if (!(x > lo && x < hi)) {
            break; /* the bracket is two neighbouring doubles */
        }
        gx = overlap_g(which, a, j, s, sgn, x, period, bounds, gc_p);
        if (gx > 0.0) {
            lo = x, glo = gx;
            if (last == 1) {
                ghi *= 0.5;
            }
            last = 1;
        } else {
            hi = x, ghi = gx;
            if (last == -1) {
                glo *= 0.5;
            }
            last = -1;
        }
        if (hi - lo <= 1e-15 * hi) {
            break;
        }
    }
    return side ? hi : lo;
}

/* The root of overlap_g(1, ...) in [lo, hi] (lo = 0, hi = S: no snap hold, tau1 = 0) in
 * closed form where the snap pulses' periods T(x) = max(P, 2x/C, sqrt(2 pi x/Q)) have no
 * square-root regime (x_l = C P/2 <= x_s = Q P^2/(2 pi): then T = P up to x_l, 2x/C beyond):
 * with sigma = sgn s, t1 = T(|e + sigma|), t2 = T(e),
 *   g(e) = sgn j + J + (sigma - e) t1/2 - e t2/2,
 * a quadratic in e between the breakpoints x_l - sigma, -x_l - sigma, -sigma and x_l; its
 * root in the piece where g changes sign, then stepped to the least double with g <= 0
 * (overlap_root's side 1, to a few ulps). -1 where it does not apply (then overlap_root) */
static double overlap_root1(double a, double j, double s, double sgn, double lo, double hi,
                            double period, const double *bounds, double gc_p)
{
    double C = bounds[4], Q = bounds[5], xl = C * period / 2.0;
    double sig = sgn * s, k0 = sgn * j + bounds[2], x[7], cand[4], r = -1.0, g;
    int n = 0, i, k, step;
    if (!(xl <= Q * period * period / (2.0 * COSIM_PI)) || !isfinite(C) || !(lo == 0.0)) {
        return -1.0;
    }
    cand[0] = xl - sig, cand[1] = -xl - sig, cand[2] = -sig, cand[3] = xl;
    x[n++] = lo;
    for (i = 0; i < 4; i++) {
        if (cand[i] > lo && cand[i] < hi) {
            for (k = n; k > 1 && x[k - 1] > cand[i]; k--) {
                x[k] = x[k - 1];
            }
            x[k] = cand[i];
            n++;
        }
    }
    x[n++] = hi;
    for (i = 0; i + 1 < n && r < 0.0; i++) {
        double l = x[i], h = x[i + 1], mm = 0.5 * (l + h), c0 = k0, c1 = 0.0, c2 = 0.0, ql, qh;
        double u = mm + sig;
        if (!(h > l)) {
            continue;
        }
        if (fabs(u) > xl) { /* t1 = 2 |e + sigma|/C */
            double sg = u > 0.0 ? 1.0 : -1.0;
            c0 += sg * sig * sig / C, c2 -= sg / C;
        } else { /* t1 = P */
            c0 += 0.5 * sig * period, c1 -= 0.5 * period;
        }
        if (mm > xl) { /* t2 = 2 e/C */
            c2 -= 1.0 / C;
        } else { /* t2 = P */
            c1 -= 0.5 * period;
        }
        ql = c0 + l * (c1 + l * c2), qh = c0 + h * (c1 + h * c2);
        if (!(ql > 0.0) || qh > 0.0) {
            continue; /* (g falls with e: its sign change is in a later piece) */
        }
        r = root_near(c0, c1, c2, mm);
        r = r == r ? cosim_pymin(cosim_pymax(r, l), h) : -1.0;
    }
    if (r < 0.0) {
        return -1.0;
    }
    /* the least double with g <= 0 near r: g(r) <= 0 < g(the double below r) */
    g = overlap_g(1, a, j, s, sgn, r, period, bounds, gc_p);
    for (step = 0; step < 8 && g > 0.0 && r < hi; step++) {
        r = nextafter(r, hi);
        g = overlap_g(1, a, j, s, sgn, r, period, bounds, gc_p);
    }
    if (g > 0.0) {
        return -1.0;
    }
    for (; step < 16 && r > lo; step++) {
        double down = nextafter(r, lo);
        if (overlap_g(1, a, j, s, sgn, down, period, bounds, gc_p) > 0.0) {
            return r;
        }
        r = down;
    }
    return -1.0;
}

/* bit 4 of hold: the snap pulse in progress and the jerk's reversal overlapped. The
 * sequential brake first brings the snap to 0 and only then starts the jerk's trapezoid;
 * here the snap goes from s straight to a plateau sstar of the sign against a_left (the
 * acceleration the plain brake would leave), held, back to 0, so the jerk reaches j2; j2 is
 * held and brought back to 0 so that the acceleration lands at 0. The plateau grows with
 * one parameter e (overlap_path) until |j2| = J (then the jerk hold tau2 lands a at 0) or,
 * where that would overshoot, until a lands at 0 with no jerk hold (both bracketed roots).
 * 1 if it applies (built), 0 if not */
static int snap_overlap(builder *b, const double *bounds, double period, int *rc)
{
    double a = b->cur[2], j = b->cur[3], s = b->cur[4], J = bounds[2], S = bounds[3];
    double C = bounds[4], Q = bounds[5];
    double gc_p = cosim_pymin(C / 2.0, Q * period / (2.0 * COSIM_PI)) * period;
    double left, sgn, sstar, t1, t2, tau1, tau2 = 0.0, j2, f, e, lo, hi;
    *rc = 0;
    if (!isfinite(J) || !isfinite(S) || (a == 0.0 && j == 0.0 && s == 0.0)) {
        return 0;
    }
    if (b->cache != NULL && b->cache->have_ov) { /* this search's: the same start (slot 0) */
        if (!b->cache->ov_applies) {
            return 0;
        }
        sgn = b->cache->ov[0], e = b->cache->ov[1], tau2 = b->cache->ov[2];
        goto build;
    }
    { /* the acceleration the plain brake leaves (snap pulse to 0, jerk trapezoid to 0) */
        double aa = a, jj = j;
        if (s != 0.0) {
            snap_pulse_moments(&aa, &jj, s, -s, snap_pulse_period(s, period, C, Q));
        }
        left = aa + 0.5 * jj * trap_duration(-jj, period, gc_p, S);
    }
    if (left == 0.0) {
        return 0;
    }
    sgn = left > 0.0 ? 1.0 : -1.0;
    /* e_J: the least e with sgn j2 <= -J (the jerk's plateau at its limit) */
    overlap_path(a, j, s, sgn, S, 0.0, period, bounds, gc_p, &j2);
    if (sgn * j2 <= -J) {
        lo = 0.0, hi = S;
    } else {
        double t2s = snap_pulse_period(S, period, C, Q), j1 = j, a1 = a;
        snap_pulse_moments(&a1, &j1, s, -sgn * S - s, snap_pulse_period(-sgn * S - s, period,
                                                                       C, Q));
        /* j1 - sgn S (tau1 + t2/2) = -sgn J */
        e = S + (J - sgn * j1 - 0.5 * S * t2s) / S;
        lo = hi = cosim_pymax(S, e);
    }
    if (lo < hi) {
        double glo = overlap_g(1, a, j, s, sgn, lo, period, bounds, gc_p);
        double ghi = overlap_g(1, a, j, s, sgn, hi, period, bounds, gc_p);
        if (glo > 0.0) {
            double r = overlap_root1(a, j, s, sgn, lo, hi, period, bounds, gc_p);
            hi = r >= 0.0 ? r
                          : overlap_root(1, a, j, s, sgn, lo, hi, glo, ghi, period, bounds, gc_p,
                                         1);
        } else {
            hi = lo;
        }
    }
    e = hi;
    f = overlap_path(a, j, s, sgn, e, 0.0, period, bounds, gc_p, &j2);
    if (!(sgn * f > 0.0)) { /* overshoots at e_J: the e in [0, e_J] that lands a at 0 */
        double fl = overlap_path(a, j, s, sgn, 0.0, 0.0, period, bounds, gc_p, &j2);
        if (!(sgn * fl > 0.0)) { /* even with no plateau it overshoots: not this variant */
            if (b->cache != NULL) {
                b->cache->have_ov = 1, b->cache->ov_applies = 0;
            }
            return 0;
        }
        e = overlap_root(2, a, j, s, sgn, 0.0, e, sgn * fl, sgn * f, period, bounds, gc_p, 0);
        f = overlap_path(a, j, s, sgn, e, 0.0, period, bounds, gc_p, &j2);
    }
    /* the jerk hold that lands a at 0 (where the jerk j2 is against it); none where the
     * bisection landed it (its residue below 1e-12 of the start's own scale: zero) */
    tau2 = sgn * j2 < 0.0 && sgn * f > 0.0 ? -f / j2 : 0.0;
    if (!(tau2 >= 0.0) || !isfinite(tau2) ||
        (tau2 == 0.0 &&
         fabs(f) > 1e-12 * (fabs(a) + period * (fabs(j) + period * fabs(s))))) {
        if (b->cache != NULL) {
            b->cache->have_ov = 1, b->cache->ov_applies = 0;
        }
        return 0;
    }
    if (b->cache != NULL) { /* (the check of this variant, mode 3, builds it again) */
        b->cache->have_ov = 1, b->cache->ov_applies = 1;
        b->cache->ov[0] = sgn, b->cache->ov[1] = e, b->cache->ov[2] = tau2;
    }
build:
    sstar = -sgn * cosim_pymin(e, S), tau1 = cosim_pymax(0.0, e - S);
    t1 = snap_pulse_period(sstar - s, period, C, Q), t2 = snap_pulse_period(sstar, period, C, Q);
    b->used |= 16;
    if ((*rc = push_pulse(b, t1, (sstar - s) / t1)) != 0) {
        return 1;
    }
    b->cur[4] = sstar, b->cur[5] = 0.0, b->cur[6] = 0.0;
    if ((*rc = push(b, tau1, 0.0, 0.0, 0.0, 2.0 * COSIM_PI / t1)) != 0) {
        return 1;
    }
    b->cur[4] = sstar, b->cur[5] = 0.0, b->cur[6] = 0.0;
    if ((*rc = push_pulse(b, t2, -sstar / t2)) != 0) {
        return 1;
    }
    b->cur[4] = 0.0, b->cur[5] = 0.0, b->cur[6] = 0.0;
    if ((*rc = push(b, tau2, 0.0, 0.0, 0.0, 2.0 * COSIM_PI / period)) != 0) {
        return 1;
    }
    b->cur[4] = 0.0, b->cur[5] = 0.0, b->cur[6] = 0.0;
    if ((*rc = push_trap(b, -b->cur[3], period, gc_p, S)) != 0) {
        return 1;
    }
    b->cur[2] = 0.0, b->cur[3] = 0.0;
    return 1;
}

/* hold: bit 2 = hold the snap plateau of the jerk's sign (against the acceleration) so the
 * jerk grows until its trapezoid lands the acceleration at 0 (snap_extension); bit 0 = hold
 * the snap plateau so that the pulse lands the jerk at 0, bit 1 = hold the jerk plateau so
 * that the trapezoid lands the acceleration at 0 (when the signs allow it: the higher order
 * is bringing the lower one towards zero) */
/* keep (save) or restore the builder's state and pieces in cache slot i */
static void cache_save(builder *b, int i)
{
    brake_cache *c = b->cache;
    if (c == NULL || b->plan->n_pieces > CACHE_PIECES) {
        return;
    }
    c->have[i] = 1, c->used[i] = b->used, c->n[i] = b->plan->n_pieces, c->t[i] = b->t;
    memcpy(c->cur[i], b->cur, sizeof b->cur);
    memcpy(c->pieces[i], b->plan->pieces, (size_t)c->n[i] * sizeof(traj_from_piece));
}

static int cache_restore(builder *b, int i)
{
    brake_cache *c = b->cache;
    if (c == NULL || !c->have[i]) {
        return 0;
    }
    b->used = c->used[i], b->plan->n_pieces = c->n[i], b->t = c->t[i];
    memcpy(b->cur, c->cur[i], sizeof b->cur);
    memcpy(b->plan->pieces, c->pieces[i], (size_t)c->n[i] * sizeof(traj_from_piece));
    return 1;
}

static int brake(builder *b, const double *bounds, double period, int hold)
{
    double V = bounds[0], S = bounds[3], C = bounds[4], Q = bounds[5];
    double c0 = b->cur[5], q0 = b->cur[6], s, j, a, w = 2.0 * COSIM_PI / period;
    double scale[7], tp;
    char b1[40], b2[40], b3[40];
    int r, k, slot = hold & 16 ? -1 : 1 + (hold & 1 ? 1 : hold & 4 ? 2 : 0);
    if (slot > 0 && cache_restore(b, slot)) { /* (slot 0's state is under it: not restored
                                                   first) */
        memcpy(scale, b->cache->scale, sizeof scale);
        goto snap_done;
    }
    if (cache_restore(b, 0)) {
        memcpy(scale, b->cache->scale, sizeof scale);
        goto crackle_done;
    }
    /* the start's own magnitude of each order, |x_r| + |x_(r+1)| P + |x_(r+2)| P^2 + ...: a
     * brake stage's rounding residue below 1e-10 of it is an exact zero (a residue would
     * cost a whole further stage of at least 2^k P) */
    for (r = 0; r < 7; r++) {
        scale[r] = 0.0, tp = 1.0;
        for (k = r; k < 7; k++, tp *= period) {
            scale[r] += fabs(b->cur[k]) * tp;
        }
    }
    /* crackle: the pulse in progress finished */
    if (c0 == 0.0 && q0 != 0.0) {
        /* a pulse's very end (or start): its crackle G (1 - cos phi) ~ G phi^2/2 rounds to 0
         * (the evaluator's 1 - cos) while its pop G w sin phi does not. Taken as the end of a
         * pulse of the largest gain the limits allow (G at the minimal nesting: the paper's
         * step 0 without the distance) if its crackle is below 1e-12 G there: that piece is
         * finished (pop continuous), else the start is refused below */
        double p2 = period * period, gmax = cosim_pymin(
            cosim_pymin(cosim_pymin(bounds[4] / 2.0, bounds[5] / w), bounds[3] / period),
            cosim_pymin(cosim_pymin(bounds[2] / p2, bounds[1] / (2.0 * p2 * period)),
                        bounds[0] / (8.0 * p2 * p2)));
        double sphi = isfinite(gmax) ? fabs(q0) / (w * gmax) : INFINITY;
        if (sphi < 1e-6 && gmax * (1.0 - sqrt(1.0 - sphi * sphi)) <= 1e-12 * gmax) {
            double g = q0 > 0.0 ? -gmax : gmax, phi = 2.0 * COSIM_PI - asin(sphi);
            /* at phi: crackle g (1 - cos phi) ~ 0, pop g w sin phi = q0 */
            if (push(b, (2.0 * COSIM_PI - phi) / w, 0.0, g * cos(phi), g * sin(phi), w)) {
                return -1;
            }
            b->cur[5] = 0.0, b->cur[6] = 0.0;
            q0 = 0.0;
        }
    }
    if (c0 != 0.0 || q0 != 0.0) {
        if (c0 == 0.0) {
            if (b->msg == NULL) {
                return -1; /* quiet: no message formatted */
            }
            return cosim_fail(b->msg, b->len, "start: pop must be 0 when crackle is 0 (a "
                              "crackle pulse starts with zero pop), got %s",
                              cosim_repr(q0, b1, sizeof b1));
        }
        if (q0 == 0.0) { /* at the pulse's peak: its second half */
            double pr = cosim_pymax(period, COSIM_PI * fabs(c0) / Q);
            if (push(b, 0.5 * pr, c0, -0.5 * c0, 0.0, 2.0 * COSIM_PI / pr)) {
                return -1;
            }
        } else {
            double qw = q0 / w, g = (c0 * c0 + qw * qw) / (2.0 * c0);
            double cphi = 1.0 - c0 / g, sphi = qw / g, phi = atan2(sphi, cphi);
            double gcap = cosim_pymin(bounds[4] / 2.0, bounds[5] / w);
            if (isfinite(g) && fabs(g) > gcap && fabs(sphi) < 0.5) {
                /* near a pulse's ends the crackle G (1 - cos phi) carries the rounding of
                 * 1 - cos (about 1e-16 G, relative 1e-16/phi^2), the pop G w sin phi does
                 * not: the largest gain the limits allow, phi from the pop, if it gives the
                 * crackle to 1e-9 G */
                double gc = c0 > 0.0 ? gcap : -gcap, sc = qw / gc;
                double cc = sqrt(cosim_pymax(0.0, 1.0 - sc * sc));
                if (fabs(gc * (1.0 - cc) - c0) <= 1e-9 * fabs(gc)) {
                    g = gc, cphi = cc, sphi = sc, phi = atan2(sphi, cphi);
                }
            }
            if (isfinite(g) && (2.0 * fabs(g) > bounds[4] * (1.0 + FROM_RTOL) ||
                                fabs(g) * w > bounds[5] * (1.0 + FROM_RTOL))) {
                if (b->msg == NULL) {
                    return -1; /* quiet: no message formatted */
                }
                return cosim_fail(b->msg, b->len, "start: crackle %s and pop %s lie on a pulse "
                                  "G (1 - cos 2 pi t/P) of gain G = %s at the period, beyond "
                                  "the limits (2|G| <= crackle, |G| 2 pi/P <= pop)",
                                  cosim_repr(c0, b1, sizeof b1), cosim_repr(q0, b2, sizeof b2),
                                  cosim_repr(g, b3, sizeof b3));
            }
            if (!isfinite(g) || !isfinite(phi)) {
                if (b->msg == NULL) {
                    return -1; /* quiet: no message formatted */
                }
                return cosim_fail(b->msg, b->len, "start: braking the crackle pulse in "
                                  "progress (crackle %s, pop %s) needs a pulse gain that is "
                                  "not a finite double at period %s s",
                                  cosim_repr(c0, b1, sizeof b1), cosim_repr(q0, b2, sizeof b2),
                                  cosim_repr(period, b3, sizeof b3));
            }
            if (phi <= 0.0) {
                phi += 2.0 * COSIM_PI;
            }
            if (push(b, (2.0 * COSIM_PI - phi) / w, c0, g * cphi, g * sphi, w)) {
                return -1;
            }
        }
        b->cur[5] = 0.0, b->cur[6] = 0.0;
    }
    for (r = 2; r < 5; r++) {
        if (fabs(b->cur[r]) <= 1e-10 * scale[r]) {
            b->cur[r] = 0.0;
        }
    }
    if (b->cache != NULL) {
        memcpy(b->cache->scale, scale, sizeof scale);
        cache_save(b, 0);
    }
crackle_done:
    if (slot > 0 && cache_restore(b, slot)) {
        goto snap_done;
    }
    if (hold & 16) { /* the overlapped brake: the snap, jerk and acceleration stages at once */
        int rc;
        if (snap_overlap(b, bounds, period, &rc) && rc) {
            return -1;
        }
    }
    if (b->stop & 16 & ~b->used) {
        return 1;
    }
    /* snap: one pulse of area -s */
    s = b->cur[4];
    if (s != 0.0) {
        double ps = cosim_pymax(cosim_pymax(period, 2.0 * fabs(s) / C),
                                sqrt(2.0 * COSIM_PI * fabs(s) / Q));
        double tau = -b->cur[3] / s - 0.5 * ps; /* jerk + s (tau + ps/2) = 0 */
        if (((b->stop & 4) && !(b->cur[3] * s > 0.0 && b->cur[2] * b->cur[3] < 0.0)) ||
            ((b->stop & 1) && !(tau > 0.0))) {
            if (b->cache != NULL && slot > 0) {
                b->cache->dropped[slot] = 1; /* (plan_checked skips its other variants) */
            }
            return 1; /* the snap hold does not apply: dropped below in any case (a search) */
        }
        if ((hold & 4) && b->cur[3] * s > 0.0 && b->cur[2] * b->cur[3] < 0.0) {
            tau = snap_extension(b->cur[2], b->cur[3], s, ps, bounds, period);
            b->used |= 4;
            hold |= 1; /* the hold below, then the jerk is left as it is */
            if (tau > 0.0 && push(b, tau, 0.0, 0.0, 0.0, 2.0 * COSIM_PI / ps)) {
                return -1;
            }
            b->cur[4] = s, b->cur[5] = 0.0, b->cur[6] = 0.0;
            tau = 0.0;
        }
        if ((hold & 1) && tau > 0.0) {
            b->used |= 1;
            if (push(b, tau, 0.0, 0.0, 0.0, 2.0 * COSIM_PI / ps)) {
                return -1;
            }
            b->cur[4] = s, b->cur[5] = 0.0, b->cur[6] = 0.0;
        }
        if (push_pulse(b, ps, -s / ps)) {
            return -1;
        }
        if ((hold & 1) && tau > 0.0) {
            b->cur[3] = 0.0;
        }
        b->cur[4] = 0.0, b->cur[5] = 0.0, b->cur[6] = 0.0;
    }
    for (r = 2; r < 4; r++) {
        if (fabs(b->cur[r]) <= 1e-10 * scale[r]) {
            b->cur[r] = 0.0;
        }
    }
    if (slot > 0) {
        cache_save(b, slot);
    }
snap_done:
    if (b->stop & 5 & ~b->used) { /* the snap's holds are decided */
        return 1;
    }
    /* jerk: the one-box member (a snap trapezoid), or (bit 3) its reversal */
    j = b->cur[3];
    if (hold & 8) {
        int rc;
        if (jerk_reversal(b, bounds, period, &rc) && rc) {
            return -1;
        }
        if (b->stop & 8 & ~b->used) {
            return 1; /* the reversal does not apply: dropped below in any case (a search) */
        }
        j = b->cur[3];
    }
    if (j != 0.0) {
        double gc = cosim_pymin(C / 2.0, Q * period / (2.0 * COSIM_PI));
        double y0 = cosim_pymin(cosim_pymin(gc * period, S), fabs(j) / period);
        double w1 = fabs(j) / y0;
        if (!(y0 > 0.0) || !isfinite(w1)) {
            if (b->msg == NULL) {
                return -1; /* quiet: no message formatted */
            }
            return cosim_fail(b->msg, b->len, "start: jerk %s cannot be braked with these "
                              "limits and period", cosim_repr(j, b1, sizeof b1));
        }
        double tau = -b->cur[2] / j - 0.5 * (period + w1); /* a + j (tau + T1/2) = 0 */
        if ((b->stop & 2) && !(tau > 0.0)) {
            return 1; /* the jerk hold does not apply: dropped below in any case (a search) */
        }
        if ((hold & 2) && tau > 0.0) {
            b->used |= 2;
            if (push(b, tau, 0.0, 0.0, 0.0, w)) {
                return -1;
            }
            b->cur[3] = j, b->cur[4] = 0.0, b->cur[5] = 0.0, b->cur[6] = 0.0;
        }
        if (push_trap(b, -j, period, gc * period, S)) { /* the jerk from j to 0 */
            return -1;
        }
        if ((hold & 2) && tau > 0.0) {
            b->cur[2] = 0.0;
        }
    }
    if (fabs(b->cur[2]) <= 1e-10 * scale[2]) {
        b->cur[2] = 0.0;
    }
    if (b->stop & 10 & ~b->used) { /* the jerk's */
        return 1;
    }
    /* acceleration: the two-box member */
    a = b->cur[2];
    if (a != 0.0) {
        double b2_[6], gain, widths[4], x0 = b->cur[0], v0 = b->cur[1], tm, var;
        int dry = b->dry;
        shifted_bounds(bounds, 2, b2_);
        traj_optimal_windows_k(-a, b2_, period, 2, &gain, widths);
        if (b->lazy) { /* a search: its pieces counted, not built (none is checked: below) */
            b->n_real = b->plan->n_pieces, b->dry = 1;
        }
        r = push_member(b, 2, -a, period, gain, widths);
        b->dry = dry;
        if (r) {
            return -1;
        }
        /* its end in closed form, in every mode (so a search's brake end is the build's, bit
         * for bit): the jerk j(t) = -a rho(t), rho the unit pulse of the member (the Hann
         * pulse and its two boxes convolved: symmetric on [0, T], T = P + w0 + w1, variance
         * var = P^2 (1/12 - 1/(2 pi^2)) + (w0^2 + w1^2)/12, each window's), so the velocity
         * gains a T - a T/2 and the position v0 T + a T^2/2 - a E[(T - tau)^2]/2 with
         * E[(T - tau)^2] = T^2/4 + var. Within the limits without its pieces' check: its
         * orders jerk .. pop by its windows (traj_optimal_windows_k on the limits shifted),
         * the acceleration between a and 0, the velocity monotone (the acceleration keeps its
         * sign), so at most its end's, checked below */
        tm = period + (widths[0] + widths[1]);
        var = period * period * (1.0 / 12.0 - 1.0 / (2.0 * COSIM_PI * COSIM_PI)) +
              (widths[0] * widths[0] + widths[1] * widths[1]) / 12.0;
        b->cur[0] = x0 + v0 * tm + a * (0.375 * tm * tm - 0.5 * var);
        b->cur[1] = v0 + 0.5 * a * tm;
        for (r = 2; r < 7; r++) {
            b->cur[r] = 0.0;
        }
    }
    if (fabs(b->cur[1]) > V * (1.0 + FROM_RTOL)) {
        if (b->msg == NULL) {
            return -1; /* quiet: no message formatted */
        }
        return cosim_fail(b->msg, b->len, "start: braking the acceleration .. crackle to 0 "
                          "ends at velocity %s, beyond the velocity limit %s (the start cannot "
                          "be braked within the limits)", cosim_repr(b->cur[1], b1, sizeof b1),
                          cosim_repr(V, b2, sizeof b2));
    }
    return 0;
}

/* max |A + B cos th + C sin th| over th in [0, th_end]: the ends and the stationary points
 * th = atan2(C, B) + k pi */
static double trig_peak_sc(double A, double B, double C, double th_end, double ce, double se)
{
    double best, th;
    int k;
    if (B == 0.0 && C == 0.0) {
        return fabs(A);
    }
    if (C == 0.0 || B == 0.0) { /* a pulse's crackle (C = 0) or pop (B = 0): the stationary
                                   points k pi (values A +- B) or pi/2 + k pi (A +- C) */
        double e = A + B * ce + C * se;
        double first = C == 0.0 ? COSIM_PI : 0.5 * COSIM_PI;
        best = fmax(fabs(A + B), fabs(e));
        for (k = 0; k < 4 && first + k * COSIM_PI <= th_end; k++) {
            double sg = k % 2 ? -1.0 : 1.0; /* cos k pi; sin (pi/2 + k pi) */
            best = fmax(best, fabs(C == 0.0 ? A - sg * B : A + sg * C));
        }
        return best;
    }
    best = fmax(fabs(A + B), fabs(A + B * ce + C * se));
    th = atan2(C, B);
    while (th > 0.0) {
        th -= COSIM_PI;
    }
    for (k = 0; k < 4 && th <= th_end; k++, th += COSIM_PI) {
        if (th > 0.0) {
            best = fmax(best, fabs(A + B * cos(th) + C * sin(th)));
        }
    }
    return best;
}

/* trig_peak_sc with ce = cos th_end, se = sin th_end */
static double trig_peak(double A, double B, double C, double th_end)
{
    if (B == 0.0 && C == 0.0) {
        return fabs(A);
    }
    return trig_peak_sc(A, B, C, th_end, cos(th_end), sin(th_end));
}

/* the maxima of |orders 1..6| over piece pc (N samples, then a golden-section refinement
 * of each order whose sample maximum exceeds `refine` times its bound: all with refine 0).
 * With refine > 0 (a check against the bounds) an order is not refined where it is proven
 * within its bound: between samples h apart |x_r| exceeds its largest sample by at most
 * max|x_(r+2)| h^2/8 (at an interior maximum x_(r+1) = 0), max|x_(r+2)| itself bounded so
 * from the top (crackle and pop exact) */
static void piece_peaks(const traj_from_piece *pc, const double *bounds, double refine, int N,
                        double *peaks)
{
    double v[7], best[7], at[7], ub[7], h2 = pc->duration * pc->duration / ((double)N * N);
    int i, r;
    for (r = 0; r < 7; r++) {
        best[r] = 0.0, at[r] = 0.0;
    }
    for (i = 0; i <= N; i++) {
        double tau = pc->duration * i / N;
        piece_eval(pc, tau, v);
        for (r = 1; r < 5; r++) {
            if (fabs(v[r]) > best[r]) {
                best[r] = fabs(v[r]), at[r] = tau;
            }
        }
    }
    { /* crackle alpha + beta (1 - cos) + gamma sin and pop w (beta sin + gamma cos): exact */
        double th = pc->w * pc->duration;
        best[5] = trig_peak(pc->alpha + pc->beta, -pc->beta, pc->gamma, th);
        best[6] = trig_peak(0.0, pc->gamma * pc->w, pc->beta * pc->w, th);
        peaks[4] = cosim_pymax(peaks[4], best[5]);
        peaks[5] = cosim_pymax(peaks[5], best[6]);
    }
    ub[5] = best[5], ub[6] = best[6];
    for (r = 4; r >= 1; r--) {
        ub[r] = best[r] + ub[r + 2] * h2 / 8.0;
    }
    for (r = 1; r < 5; r++) {
        if (best[r] > refine * bounds[r - 1] && best[r] > 0.0 &&
            (refine == 0.0 || ub[r] > bounds[r - 1] * (1.0 + FROM_RTOL))) {
            const double gr = 0.6180339887498949;
            double lo = cosim_pymax(0.0, at[r] - pc->duration / N);
            double hi = cosim_pymin(pc->duration, at[r] + pc->duration / N);
            double x1 = hi - gr * (hi - lo), x2 = lo + gr * (hi - lo), f1, f2;
            int it;
            piece_eval(pc, x1, v), f1 = fabs(v[r]);
            piece_eval(pc, x2, v), f2 = fabs(v[r]);
            for (it = 0; it < 32; it++) {
                if (f1 > f2) {
                    hi = x2, x2 = x1, f2 = f1, x1 = hi - gr * (hi - lo);
                    piece_eval(pc, x1, v), f1 = fabs(v[r]);
                } else {
                    lo = x1, x1 = x2, f1 = f2, x2 = lo + gr * (hi - lo);
                    piece_eval(pc, x2, v), f2 = fabs(v[r]);
                }
            }
            best[r] = cosim_pymax(best[r], cosim_pymax(f1, f2));
        }
        peaks[r - 1] = cosim_pymax(peaks[r - 1], best[r]);
    }
}

/* 1 if the piece is proven within the bounds of orders 1..6 (to the check's own relative
 * slack FROM_RTOL: a member at a limit reaches it to rounding) by the bound of piece_peaks with
 * one interval (the ends, exact, and |x_r| <= max(|x_r(0)|, |x_r(T)|) + max|x_(r+2)| T^2/8
 * from the top, crackle and pop exact): then none of its samples and refinements can exceed
 * a bound beyond that slack, so leaving it out of the sampled check changes neither the check
 * nor the peak its message names (a larger one, from a piece not proven); 0: not proven
 * (sampled) */
static int piece_within(const traj_from_piece *pc, const double *bounds)
{
    double e[7], ub[7], th = pc->w * pc->duration, h2 = pc->duration * pc->duration;
    double se = 0.0, ce = 1.0;
    int r, full = pc->alpha == 0.0 && pc->gamma == 0.0 && fabs(th - 2.0 * COSIM_PI) <= 1e-12;
    if (full) { /* one whole pulse (push_pulse): crackle 2|beta| at its middle, pop |beta| w
                   at its quarters (trig_peak's values), its end with sin 0 and cos 1 */
        ub[5] = fabs(pc->beta + pc->beta), ub[6] = fabs(pc->beta * pc->w);
    } else { /* the end's sine and cosine once (piece_eval's and trig_peak's: w T) */
        if (pc->w > 0.0 && (pc->beta != 0.0 || pc->gamma != 0.0)) {
            se = sin(th), ce = cos(th);
        }
        ub[5] = trig_peak_sc(pc->alpha + pc->beta, -pc->beta, pc->gamma, th, ce, se);
        ub[6] = trig_peak_sc(0.0, pc->gamma * pc->w, pc->beta * pc->w, th, ce, se);
    }
    if (!(ub[5] <= bounds[4] * (1.0 + FROM_RTOL)) || !(ub[6] <= bounds[5] * (1.0 + FROM_RTOL))) {
        return 0;
    }
    piece_eval_sc(pc, pc->duration, se, ce, e); /* (piece_eval's, full: sin 0, cos 1) */
    for (r = 4; r >= 1; r--) {
        ub[r] = cosim_pymax(fabs(pc->x[r]), fabs(e[r])) + ub[r + 2] * h2 / 8.0;
        if (!(ub[r] <= bounds[r - 1] * (1.0 + FROM_RTOL))) {
            return 0;
        }
    }
    return 1;
}

/* ------------------------------------------------------------------ velocity boundary */

typedef struct {
    double v0, v1, d; /* velocities at both ends, displacement to cover */
    const double *b3;
    double period;
    ramp_consts k;
    ramp_memo *memo; /* NULL, or the ramp durations of this plan_checked call */
} vb_problem;

/* the constants of ramp_compute for q's limits b3 and period (traj_optimal_windows_k, k = 3:
 * y0 = min(cap_0, cap_1/P, cap_2/(2 P^2), D/(8 P^3)) with only the last depending on D; the
 * first width w0 = max(P, min(x_fix, the cube root's)) with x_fix = min(J/y0, the root x of
 * x (x + P) = A/y0) fixed where y0 = y0_fixed) */
static void ramp_init(vb_problem *q)
{
    double p = q->period, y = 0.0;
    if (q->memo != NULL && q->memo->have) { /* (the same limits and period: the same values) */
        q->k = q->memo->k;
        return;
    }
    q->k.cap1 = q->b3[1], q->k.cap2 = q->b3[0];
    q->k.y0_fixed = cosim_pymin(cosim_pymin(traj_gain_cap(q->b3, p, 3), q->k.cap1 / p),
                                q->k.cap2 / ((p * p) * 2.0));
    q->k.p3x8 = ((p * p) * p) * 8.0;
    q->k.x_fix = cosim_pymin(q->k.cap1 / q->k.y0_fixed,
                             traj_quadratic_root(p, q->k.cap2 / q->k.y0_fixed));
    /* below d_cube = 8 P^3 y0_fixed the gain is the distance's (every width minimal); from
     * there up to d_fix = 2 y0 x_fix (x_fix + P)^2 the cube root's width is the least */
    q->k.d_cube = q->k.p3x8 * q->k.y0_fixed;
    y = q->k.x_fix + p;
    q->k.d_fix = 2.0 * q->k.y0_fixed * q->k.x_fix * y * y;
    q->k.half_iy0 = 0.5 / q->k.y0_fixed;
    q->k.h = p / 3.0, q->k.h2 = q->k.h * q->k.h, q->k.h3 = q->k.h2 * q->k.h;
    q->k.cube_fast = p < 1e50 && q->k.h3 > 1e-90 && q->k.h3 < 1e88;
    if (q->memo != NULL) {
        q->memo->k = q->k, q->memo->have = 1;
    }
}

/* z^(1/3) for z in (1e-90, 1e90) to about 1e-14 relative (the exponent divided by 3 in the
 * bits, then two Halley steps y <- y (y^3 + 2 z)/(2 y^3 + z), each cubing the error: 7e-15
 * at most on 10 million random z), else cbrt; cube_shifted_root's Newton step makes it exact */
static inline double cbrt_halley(double z)
{
    double y, y3;
    uint64_t i;
    memcpy(&i, &z, sizeof i);
    i = i / 3 + UINT64_C(0x2A9F7893782DA1CE);
    memcpy(&y, &i, sizeof y);
    y3 = y * y * y, y = y * (y3 + 2.0 * z) / (2.0 * y3 + z);
    y3 = y * y * y, y = y * (y3 + 2.0 * z) / (2.0 * y3 + z);
    return y;
}

static double cbrt_start(double z)
{
    return z > 1e-90 && z < 1e90 ? cbrt_halley(z) : cbrt(z);
}

/* the root y >= P of y^2 (y - P) = c (P = q->period), as traj_shifted_root(P, c, 3) of
 * windows.c (Newton from above, about eight steps) but in closed form: Cardano's formula for
 * the one real root of y^3 - P y^2 - c (its discriminant c (P^3/27 + c/4) > 0), written
 * without the cancellation of its second cube root (u v = h^2, h = P/3): y = h + u + h^2/u
 * with u^3 = h^3 + c/2 + sqrt(c (h^3 + c/4)), every term positive (h, h^2, h^3 from
 * ramp_init): within 7e-15 relative of traj_shifted_root (5 million random P in [1e-3, 1e2],
 * c/P^3 in [1e-20, 1e20]; the error of cbrt_start). Above 1e150 (where c^2 would overflow)
 * traj_shifted_root itself. */
static inline double cube_shifted_root(const vb_problem *q, double c)
{
    double u;
    if (q->k.cube_fast && c > 0.0 && c < 1e88) { /* the branches below known: the radicand
                                                    of cbrt_start within (1e-90, 1e90) */
        u = cbrt_halley(q->k.h3 + 0.5 * c + sqrt(c * (q->k.h3 + 0.25 * c)));
        return q->k.h + u + q->k.h2 / u;
    }
    if (c <= 0.0) {
        return q->period;
    }
    if (!(c < 1e150) || !(q->period < 1e50)) {
        return traj_shifted_root(q->period, c, 3);
    }
    u = cbrt_start(q->k.h3 + 0.5 * c + sqrt(c * (q->k.h3 + 0.25 * c)));
    return q->k.h + u + q->k.h2 / u;
}

/* The three-box ramp's duration for a velocity change d = |delta| (0 for none, below
 * FROM_NEGLIGIBLE): traj_optimal_duration_k(d, q->b3, q->period, 3) (windows.c) per regime
 * of its saturated limits, to rounding (the searches' durations; the ramps built are
 * traj_optimal_windows_k's own):
 *   d <= d_cube: the gain is the distance's, every width minimal (P, 2P, 4P): T = 8 P;
 *   d_cube < d < d_fix: y0 = y0_fixed, w0 = y - P with y the root of y^2 (y - P) = d/(2 y0)
 *     (the distance binds at the minimal nesting), w1 = y, w2 = 2 y: T = 4 y;
 *   else (w0 = max(P, x_fix), the jerk or the acceleration saturated): the general rule.
 * The general rule also wherever the cube's width is not above P (w0 = P, a nesting bound). */
static inline double ramp_compute(const vb_problem *q, double d)
{
    double p = q->period, y0, s, x, w0, w1, w2, t;
    if (d <= q->k.d_cube) {
        return 8.0 * p;
    }
    y0 = q->k.y0_fixed;
    if (d < q->k.d_fix) {
        double y = cube_shifted_root(q, d * q->k.half_iy0);
        if (y - p > p && y - p < q->k.x_fix) {
            return 4.0 * y;
        }
        w0 = cosim_pymax(cosim_pymin(q->k.x_fix, y - p), p);
    } else {
        w0 = cosim_pymax(q->k.x_fix, p);
    }
    s = p + w0;
    /* m = 2 (prod = w0) */
    x = cosim_pymin(INFINITY, q->k.cap2 / (y0 * w0));
    x = cosim_pymin(x, traj_quadratic_root(s, d / (y0 * w0)));
    w1 = cosim_pymax(x, s);
    w2 = d / (y0 * (w0 * w1));
    t = p + ((w0 + w1) + w2);
    return t == t ? t : INFINITY;
}

/* The windows of that ramp (gain G, widths w0, w1, w2 of the three-box member moving the
 * velocity by delta), per regime as ramp_compute: traj_optimal_windows_k(delta, q->b3,
 * q->period, 3) to rounding (the cube root in closed form; in the first two regimes the
 * nesting's equalities w1 = P + w0 set exactly), w2 = |delta|/(y0 w0 w1) so the member's
 * area is exact. The velocity part's ramps are built (and their pieces counted) from these */
static void ramp_windows(const vb_problem *q, double delta, double *gain, double *widths)
{
    double p = q->period, d = fabs(delta), y0, w0, w1;
    if (d <= q->k.d_cube) { /* the gain the distance's, every width minimal */
        y0 = d / q->k.p3x8, w0 = p, w1 = 2.0 * p;
    } else {
        double y = -1.0;
        y0 = q->k.y0_fixed;
        if (d < q->k.d_fix) {
            y = cube_shifted_root(q, d * q->k.half_iy0);
            w0 = cosim_pymax(cosim_pymin(q->k.x_fix, y - p), p);
        } else {
            w0 = cosim_pymax(q->k.x_fix, p);
        }
        if (y - p > p && y - p < q->k.x_fix) { /* the cube's width: w1 = P + w0 = y */
            w1 = p + w0;
        } else {
            double s = p + w0, x = cosim_pymin(INFINITY, q->k.cap2 / (y0 * w0));
            x = cosim_pymin(x, traj_quadratic_root(s, d / (y0 * w0)));
            w1 = cosim_pymax(x, s);
        }
    }
    widths[0] = w0, widths[1] = w1, widths[2] = d / (y0 * (w0 * w1)), widths[3] = 0.0;
    *gain = y0 / p;
}

static inline double ramp_fast(const vb_problem *q, double delta)
{
    double d = fabs(delta), t;
    ramp_memo *m = q->memo;
    uint64_t bits = 0;
    unsigned h;
    if (d < FROM_NEGLIGIBLE) {
        return 0.0;
    }
    if (d <= q->k.d_cube) {
        return 8.0 * q->period; /* (ramp_compute's first regime: no memo needed) */
    }
    h = 0;
    if (m != NULL) {
        memcpy(&bits, &d, sizeof bits);
        h = (unsigned)((bits * UINT64_C(0x9E3779B97F4A7C15)) >> RAMP_MEMO_SHIFT);
        if (m->key[h] == bits) {
            return m->value[h];
        }
    }
    t = ramp_compute(q, d); /* (one call: inlined) */
    if (m != NULL) {
        m->key[h] = bits, m->value[h] = t;
    }
    return t;
}

/* displacement of the two ramps through vc, and their durations */
static inline double ramps(const vb_problem *q, double vc, double *ta, double *tb)
{
    *ta = ramp_fast(q, vc - q->v0);
    *tb = ramp_fast(q, q->v1 - vc);
    return *ta * (q->v0 + vc) / 2.0 + *tb * (vc + q->v1) / 2.0;
}

/* the duration through vc (inf when the cruise would be negative) and the cruise time */
static double total(const vb_problem *q, double vc, double *tc)
{
    double ta, tb, g = q->d - ramps(q, vc, &ta, &tb);
    if (g == 0.0) {
        *tc = 0.0;
    } else if (vc == 0.0 || (g > 0.0) != (vc > 0.0)) {
        *tc = INFINITY;
        return INFINITY;
    } else {
        *tc = g / vc;
    }
    return ta + tb + *tc;
}

/* total() and gap() from one pair of ramps */
/* golden-section search of the total duration over [lo, hi] (60 steps, or until the interval
 * is at most tol wide; tol < 0: all 60), improving *best at *bx */
static void golden_refine(const vb_problem *q, double lo, double hi, double tol, double *best,
                          double *bx)
{
    const double gr = 0.6180339887498949;
    double tc, x1 = hi - gr * (hi - lo), x2 = lo + gr * (hi - lo);
    double f1 = total(q, x1, &tc), f2 = total(q, x2, &tc);
    int it;
    for (it = 0; it < 60 && (tol < 0.0 || hi - lo > tol); it++) {
        if (f1 < f2) {
            hi = x2, x2 = x1, f2 = f1, x1 = hi - gr * (hi - lo), f1 = total(q, x1, &tc);
        } else {
            lo = x1, x1 = x2, f1 = f2, x2 = lo + gr * (hi - lo), f2 = total(q, x2, &tc);
        }
    }
    if (f1 < *best) {
        *best = f1, *bx = x1;
    }
    if (f2 < *best) {
        *best = f2, *bx = x2;
    }
}

static double total_gap(const vb_problem *q, double vc, double *tc, double *g)
{
    double ta, tb;
    *g = q->d - ramps(q, vc, &ta, &tb);
    if (*g == 0.0) {
        *tc = 0.0;
    } else if (vc == 0.0 || (*g > 0.0) != (vc > 0.0)) {
        *tc = INFINITY;
        return INFINITY;
    } else {
        *tc = *g / vc;
    }
    return ta + tb + *tc;
}

static double gap(const vb_problem *q, double vc)
{
    double ta, tb;
    return q->d - ramps(q, vc, &ta, &tb);
}

/* a root of gap() in [lo, hi] (opposite signs at the ends), Illinois */
static double gap_root(const vb_problem *q, double lo, double hi, double glo, double ghi)
{
    int it, side = 0;
    for (it = 0; it < 60; it++) {
        double x = (lo * ghi - hi * glo) / (ghi - glo), gx, tol = 0.45e-15 * (fabs(lo) + fabs(hi));
        if (hi - lo > 4.0 * tol) { /* (as in overlap_root: a secant point at an end moved in) */
            x = cosim_pymin(cosim_pymax(x, lo + tol), hi - tol);
        }
        if (!(x > lo && x < hi)) {
            x = 0.5 * (lo + hi);
        }
        if (!(x > lo && x < hi)) {
            break;
        }
        gx = gap(q, x);
        if (gx == 0.0) {
            return x;
        }
        if ((gx > 0.0) == (ghi > 0.0)) {
            hi = x, ghi = gx;
            if (side == -1) {
                glo *= 0.5;
            }
            side = -1;
        } else {
            lo = x, glo = gx;
            if (side == 1) {
                ghi *= 0.5;
            }
            side = 1;
        }
        if (hi - lo <= 1e-15 * (fabs(lo) + fabs(hi))) {
            break;
        }
    }
    /* the end whose cruise is not negative (gap of the sign of vc): the displacement exact */
    if (glo == 0.0 || (glo > 0.0) == (lo > 0.0)) {
        return (ghi == 0.0 || (ghi > 0.0) == (hi > 0.0)) && fabs(ghi) < fabs(glo) ? hi : lo;
    }
    return hi;
}

enum { GRID = 24 };

/* the speed range searched: from the larger end speed, doubled until the two ramps alone
 * overshoot the displacement both ways (faster is infeasible), at most V: so the grid has the
 * problem's own scale (also when every speed is tiny against V) */
static double speed_range(const vb_problem *q, double vmax)
{
    double vb = cosim_pymax(fabs(q->v0), fabs(q->v1));
    int it;
    if (vb == 0.0) {
        vb = cosim_pymin(1.0, vmax);
    }
    for (it = 0; it < 2100 && vb < vmax && (gap(q, vb) > 0.0 || gap(q, -vb) < 0.0); it++) {
        vb *= 2.0;
    }
    return cosim_pymin(vb, vmax);
}

/* The grid's durations t[i] and gaps f[i] over indices [lo, hi) of a zone where the gap is
 * monotone: beyond hi3 = max(0, v0, v1) (side +1) or below lo3 = min(0, v0, v1) (side -1).
 * There both ramps are present and, with T3' >= 0 and T3' <= T3/delta (T3/delta falls with
 * delta: docs/planner.md), the gap d - D(vc) falls as vc rises: D' = A + B with
 * A = Ta'(v0 + vc)/2 + Ta/2 >= Ta/2 (1 - |v0 + vc|/|vc - v0|) > 0 unless vc lies between 0
 * and v0 (and B likewise with v1); so one sign change at most, at the last index k with
 * f > 0, found by bisection. Where a cruise exists there (side +1: f > 0, side -1: f < 0) the
 * duration falls as |vc| rises: for vc > max(v0, v1, 0), T = (2 d + phi(vc - v0) +
 * phi(vc - v1))/(2 vc) with phi(x) = x T3(x), and T' has the sign of
 * vc (phi'_a + phi'_b) - (2 d + phi_a + phi_b) < vc (phi'_a - 2 Ta + phi'_b - 2 Tb) <= 0 (the
 * cruise: 2 d > Ta (v0 + vc) + Tb (vc + v1); phi' = T3 + x T3' <= 2 T3), and the mirror
 * below; so the zone's least duration is at k (side +1) or k + 1 (side -1). (Before, the
 * zones began at max(|v0|, |v1|): the same argument, a narrower zone.) Both ends of the zone
 * and the pair k, k + 1 are evaluated; every other point gets its sign and t = inf (it
 * cannot be the least), so the search below sees the same signs, the same brackets and the
 * same least sample. A gap of exactly 0 at an evaluated point: every point evaluated. */
static void zone_grid(const vb_problem *q, const double *x, double *f, double *t, int lo,
                      int hi)
{
    double tc;
    int i, l, r, k;
    if (hi - lo <= 3) {
        for (i = lo; i < hi; i++) {
            t[i] = total_gap(q, x[i], &tc, &f[i]);
        }
        return;
    }
    t[lo] = total_gap(q, x[lo], &tc, &f[lo]);
    t[hi - 1] = total_gap(q, x[hi - 1], &tc, &f[hi - 1]);
    if (f[lo] == 0.0 || f[hi - 1] == 0.0 || isnan(f[lo]) || isnan(f[hi - 1]) ||
        (!(f[lo] > 0.0) && f[hi - 1] > 0.0)) { /* (a gap rising: not as derived) */
        goto every;
    }
    if (!(f[lo] > 0.0)) {
        k = lo - 1;
    } else if (f[hi - 1] > 0.0) {
        k = hi - 1;
    } else {
        l = lo, r = hi - 1; /* f[l] > 0 > f[r] */
        while (r - l > 1) {
            int mid = (l + r) / 2;
            t[mid] = total_gap(q, x[mid], &tc, &f[mid]);
            if (f[mid] == 0.0 || isnan(f[mid])) {
                goto every;
            }
            if (f[mid] > 0.0) {
                l = mid;
            } else {
                r = mid;
            }
        }
        k = l;
    }
    for (i = lo + 1; i < hi - 1; i++) { /* the pair around k as computed, the rest signs */
        if (i != k && i != k + 1) { /* (inside the zone k and k + 1 are the bisection's last
                                       l and r: evaluated there, kept) */
            f[i] = i < k ? 1.0 : -1.0, t[i] = INFINITY;
        }
    }
    return;
every:
    for (i = lo; i < hi; i++) {
        t[i] = total_gap(q, x[i], &tc, &f[i]);
    }
}

/* the least-duration vc in [-vb, vb] (grid, roots of gap, golden refinement) */
static double best_cruise(const vb_problem *q, double vb, double *best_t)
{
    double x[GRID + 5], f[GRID + 5], t[GRID + 5], tend[2], tc, best = INFINITY, bx = 0.0;
    int i, j, n = 0, bi = -1;
    for (i = 0; i <= GRID; i++) {
        x[n++] = -vb + 2.0 * vb * i / GRID;
    }
    { /* beside the jumps of T3 at v0 and v1 (no ramp exactly there), so a root of gap is
         bracketed where it is continuous: the up to 4 points sorted (stable), then merged
         into the sorted grid from its end, a grid point first where they are equal (the
         order of inserting each after every point <= it, as before: the same array) */
        double ex[4];
        int ne = 0, g = n - 1, w;
        for (i = 0; i < 4; i++) {
            double v = i < 2 ? q->v0 : q->v1, d = 1e-12 * cosim_pymax(fabs(v), vb);
            double xi = i % 2 ? v + d : v - d;
            if (xi > -vb && xi < vb) {
                for (j = ne; j > 0 && ex[j - 1] > xi; j--) {
                    ex[j] = ex[j - 1];
                }
                ex[j] = xi;
                ne++;
            }
        }
        n += ne;
        for (w = n - 1, j = ne - 1; j >= 0; w--) {
            if (g >= 0 && x[g] > ex[j]) {
                x[w] = x[g--];
            } else {
                x[w] = ex[j--];
            }
        }
    }
    for (i = 0; i < 2; i++) { /* no first (second) ramp: T3 jumps from 0 to 2^3 P there */
        double ce = i == 0 ? q->v0 : q->v1;
        tend[i] = fabs(ce) <= vb * (1.0 + FROM_RTOL) ? total(q, ce, &tc) : INFINITY;
    }
    { /* the grid: the monotone zones beyond lo3 and hi3 by zone_grid, the points between
         them (the middle) each evaluated, unless no speed there can beat a sample already
         evaluated or an end speed: in the middle |vc| <= m = max(|v0|, |v1|) and both ramps
         are present (each at least 2^3 P) and monotone, so the velocity part stays within m
         and lasts at least max(|d|/m, 16 P); then the middle's inner points (their samples,
         brackets and refinements) are left out: none could be the least */
        double lo3 = cosim_pymin(0.0, cosim_pymin(q->v0, q->v1));
        double hi3 = cosim_pymax(0.0, cosim_pymax(q->v0, q->v1));
        double m = cosim_pymax(fabs(q->v0), fabs(q->v1));
        int a = 0, c = n;
        while (a < n && x[a] < lo3) {
            a++;
        }
        while (c > a && x[c - 1] > hi3) {
            c--;
        }
        /* where the ramps cannot move against d (down: v0, v1 >= 0 > d; up: v0, v1 <= 0 < d),
         * at every vc >= 0 (down; <= 0, up) each term of the ramps' displacement
         * D = Ta (v0 + vc)/2 + Tb (vc + v1)/2 is >= 0 (<= 0), so the gap d - D < 0 (> 0) has
         * the sign of -vc or vc is 0: no cruise, total_gap's t = inf and its gap that sign.
         * Those points (down: every index from a, the first with vc >= lo3 = 0; up: every
         * one up to c - 1, the last with vc <= hi3 = 0) are given that sign and t = inf
         * without their evaluation, except the one beside the other side (a; c - 1), whose
         * gap's value a bracket may read: every other one has neighbours of its own sign, so
         * no bracket has it at an end, and the same signs, brackets, roots and least sample
         * follow */
        int down = q->v0 >= 0.0 && q->v1 >= 0.0 && q->d < 0.0;
        int up = q->v0 <= 0.0 && q->v1 <= 0.0 && q->d > 0.0;
        double sg = down ? -1.0 : 1.0;
        if (up) {
            for (i = 0; i < a; i++) {
                if (i < c - 1) {
                    t[i] = INFINITY, f[i] = sg;
                } else {
                    t[i] = total_gap(q, x[i], &tc, &f[i]);
                }
            }
        } else {
            zone_grid(q, x, f, t, 0, a);
        }
        if (down) {
            for (i = c; i < n; i++) {
                if (i > a) {
                    t[i] = INFINITY, f[i] = sg;
                } else {
                    t[i] = total_gap(q, x[i], &tc, &f[i]);
                }
            }
        } else {
            zone_grid(q, x, f, t, c, n);
        }
        if (c - a > 2 && m > 0.0) {
            double lb = cosim_pymax(fabs(q->d) / m, 16.0 * q->period);
            double reach = cosim_pymin(tend[0], tend[1]);
            if (up) {
                t[a] = INFINITY, f[a] = sg;
            } else {
                t[a] = total_gap(q, x[a], &tc, &f[a]);
            }
            if (down) {
                t[c - 1] = INFINITY, f[c - 1] = sg;
            } else {
                t[c - 1] = total_gap(q, x[c - 1], &tc, &f[c - 1]);
            }
            for (i = 0; i < n; i++) { /* (the zones' evaluated samples, the middle's ends) */
                if (i <= a || i >= c - 1) {
                    reach = cosim_pymin(reach, t[i]);
                }
            }
            for (i = a + 1; i < c - 1; i++) {
                if (lb >= reach) {
                    t[i] = INFINITY, f[i] = NAN;
                } else if (down || up) {
                    t[i] = INFINITY, f[i] = sg;
                } else {
                    t[i] = total_gap(q, x[i], &tc, &f[i]);
                }
            }
        } else {
            for (i = a; i < c; i++) {
                if ((down && i > a) || (up && i < c - 1)) {
                    t[i] = INFINITY, f[i] = sg;
                } else {
                    t[i] = total_gap(q, x[i], &tc, &f[i]);
                }
            }
        }
    }
    for (i = 0; i < n; i++) {
        if (t[i] < best) {
            best = t[i], bx = x[i], bi = i;
        }
    }
    for (i = 0; i + 1 < n; i++) { /* a sign change not across a jump (tested only there) */
        if (((f[i] > 0.0 && f[i + 1] < 0.0) || (f[i] < 0.0 && f[i + 1] > 0.0)) &&
            !((q->v0 > x[i] && q->v0 < x[i + 1]) || (q->v1 > x[i] && q->v1 < x[i + 1]))) {
            double r = gap_root(q, x[i], x[i + 1], f[i], f[i + 1]), tr = total(q, r, &tc);
            if (tr < best) {
                best = tr, bx = r, bi = -1;
            }
        }
    }
    for (i = 0; i < 2; i++) {
        if (tend[i] < best) {
            best = tend[i], bx = i == 0 ? q->v0 : q->v1, bi = -1;
        }
    }
    if (!isfinite(best)) { /* every sample's cruise negative: the feasible speeds lie near
                              0, on the side of the sign of gap(0) (the cruise there is
                              positive and long), and below the first root or jump */
        double g0 = gap(q, 0.0), side = g0 > 0.0 ? 1.0 : -1.0, xk = side * vb;
        for (i = 0; i < 1100 && xk != 0.0; i++, xk *= 0.5) { /* down to the subnormals */
            double tk = total(q, xk, &tc);
            if (tk < best) {
                best = tk, bx = xk;
            } else if (isfinite(best)) {
                break; /* past the best of the halvings */
            }
        }
        if (isfinite(best)) { /* refine over [bx/2, 2 bx] */
            double lo = 0.5 * bx, hi = 2.0 * bx;
            golden_refine(q, lo < hi ? lo : hi, lo < hi ? hi : lo, -1.0, &best, &bx);
        }
        bi = -1;
    }
    if (bi >= 0) { /* a cruise: refine between the neighbours (T is flat at its minimum) */
        golden_refine(q, x[bi > 0 ? bi - 1 : 0], x[bi + 1 < n ? bi + 1 : n - 1], 1e-8 * vb,
                      &best, &bx);
    }
    *best_t = best;
    return bx;
}

/* a vc whose duration is exactly `target` (>= the minimum): on the side of zero speed where
 * the cruise is positive, T(vc) -> inf as vc -> 0, so between there and the first root of
 * gap (or the range's end) T takes every value above its value there; -1 if target is not
 * in that range */
static int cruise_for_duration(const vb_problem *q, double vb, double target, double *vc)
{
    double g0 = gap(q, 0.0), side, lo, hi, tc, t_hi, prev, fprev;
    int i, it;
    if (g0 == 0.0) { /* the ramps through 0 cover the displacement: no cruise to slow (the
                        wait at zero speed is stretch_with_dwell's) */
        return -1;
    }
    side = g0 > 0.0 ? 1.0 : -1.0;
    hi = side * vb;
    prev = 0.0, fprev = g0;
    for (i = 1; i <= GRID; i++) { /* the first root of gap on this side */
        double x = side * vb * i / GRID, fx = gap(q, x);
        if ((fx > 0.0) != (fprev > 0.0) || fx == 0.0) {
            hi = fx == 0.0 ? x : gap_root(q, prev, x, fprev, fx);
            break;
        }
        prev = x, fprev = fx;
    }
    t_hi = total(q, hi, &tc);
    if (!(t_hi <= target)) { /* a grid over every speed: a crossing of T = target between
                                neighbours with no jump (v0, v1) between them, bisected */
        enum { N = 96 };
        double x[N + 1], f[N + 1];
        for (i = 0; i <= N; i++) {
            x[i] = -vb + 2.0 * vb * i / N;
            f[i] = total(q, x[i], &tc) - target;
        }
        for (i = 0; i < N; i++) {
            double a = x[i], c = x[i + 1], fa = f[i], fc = f[i + 1];
            int jump = (q->v0 > a && q->v0 < c) || (q->v1 > a && q->v1 < c);
            if (jump || !isfinite(fa) || !isfinite(fc) || (fa > 0.0) == (fc > 0.0)) {
                continue;
            }
            for (it = 0; it < 200; it++) {
                double mid = 0.5 * (a + c), fm;
                if (mid == a || mid == c) {
                    break;
                }
                fm = total(q, mid, &tc) - target;
                if (!isfinite(fm)) {
                    break;
                }
                if ((fm > 0.0) == (fa > 0.0)) {
                    a = mid, fa = fm;
                } else {
                    c = mid, fc = fm;
                }
            }
            if (fabs(fa) <= 1e-9 * target) {
                *vc = a;
                return 0;
            }
            if (fabs(fc) <= 1e-9 * target) {
                *vc = c;
                return 0;
            }
        }
        return -1;
    }
    lo = 0.0;
    for (it = 0; it < 200; it++) { /* T(lo) > target >= T(hi) */
        double mid = 0.5 * (lo + hi), tm;
        if (mid == lo || mid == hi) {
            break;
        }
        tm = total(q, mid, &tc);
        if (tm > target) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    *vc = hi;
    return fabs(total(q, hi, &tc) - target) <= 1e-9 * target ? 0 : -1;
}

/* the cruise times (w0 at v0, tc at vc, w1 at v1) of the velocity part through vc lasting
 * exactly `want`: its two ramps (minimal) leave Y = want - Ta - Tb and the displacement
 * R = d - Ta (v0 + vc)/2 - Tb (vc + v1)/2 to the three cruises, so their mean speed R/Y
 * must lie between the least and the greatest of v0, vc, v1; then the two speeds that
 * bracket it most tightly share Y (y_hi = Y (m - s_lo)/(s_hi - s_lo)). 0, or -1 if not */
static int cruises_for(const vb_problem *q, double vc, double want, double *w0, double *tc,
                       double *w1)
{
    double ta, tb, r = q->d - ramps(q, vc, &ta, &tb), y = want - ta - tb, m, sp[3], y3[3];
    double lo = -INFINITY, hi = INFINITY;
    int i, ilo = -1, ihi = -1;
    if (!(y > 0.0)) {
        return -1;
    }
    m = r / y;
    sp[0] = q->v0, sp[1] = vc, sp[2] = q->v1;
    { /* a mean speed at an end speed to rounding is that speed */
        double smin = cosim_pymin(cosim_pymin(sp[0], sp[1]), sp[2]);
        double smax = cosim_pymax(cosim_pymax(sp[0], sp[1]), sp[2]);
        if (m < smin && m >= smin - 1e-12 * fabs(smin)) {
            m = smin;
        }
        if (m > smax && m <= smax + 1e-12 * fabs(smax)) {
            m = smax;
        }
    }
    for (i = 0; i < 3; i++) { /* the tightest bracket lo <= m <= hi; vc first among equals */
        int k = i == 0 ? 1 : i == 1 ? 2 : 0;
        if (sp[k] <= m && sp[k] > lo) {
            lo = sp[k], ilo = k;
        }
        if (sp[k] >= m && sp[k] < hi) {
            hi = sp[k], ihi = k;
        }
    }
    if (ilo < 0 || ihi < 0) {
        return -1;
    }
    y3[0] = y3[1] = y3[2] = 0.0;
    if (hi == lo) {
        y3[ihi] = y;
    } else {
        y3[ihi] = y * ((m - lo) / (hi - lo));
        y3[ilo] = y - y3[ihi];
    }
    *w0 = y3[0], *tc = y3[1], *w1 = y3[2];
    return 0;
}

/* The exact duration `want` (> the minimum) where slowing the cruise does not reach it
 * (cruise_for_duration: T(vc) has gaps where a ramp appears or the cruise vanishes): the
 * velocity part v0 -> vc -> v1 with its time shared by cruises at v0 (before the first ramp),
 * at vc and at v1 (after the second ramp; at v0 = 0 or v1 = 0 a dwell at rest). Every cruise
 * keeps acceleration .. pop at 0, so the limits, the exact end state and the continuity are
 * those of the ramps. vc: the minimal plan's first (its mean speed R/Y falls towards 0 as
 * `want` grows: it fits while one of v0, vc, v1 is on the other side of 0 or below it), then
 * 0 (a dwell at rest: every long duration once the ramps through 0 leave a displacement of
 * the sign of the faster end speed), then a grid over [-vb, vb] and its halvings towards 0.
 * 0, or -1 if none fits */
static int stretch_with_dwell(const vb_problem *q, double vb, double want, double *vc,
                              double *w0, double *tc, double *w1)
{
    enum { N = 64 };
    double x;
    int i;
    if (cruises_for(q, *vc, want, w0, tc, w1) == 0) {
        return 0;
    }
    if (cruises_for(q, 0.0, want, w0, tc, w1) == 0) {
        *vc = 0.0;
        return 0;
    }
    for (i = 0; i <= N; i++) {
        x = -vb + 2.0 * vb * i / N;
        if (cruises_for(q, x, want, w0, tc, w1) == 0) {
            *vc = x;
            return 0;
        }
    }
    for (x = vb / N; x > 1e-12 * vb; x *= 0.5) {
        if (cruises_for(q, x, want, w0, tc, w1) == 0) {
            *vc = x;
            return 0;
        }
        if (cruises_for(q, -x, want, w0, tc, w1) == 0) {
            *vc = -x;
            return 0;
        }
    }
    return -1;
}

/* The least duration >= `want` that the cruises of cruises_for reach through some vc (every
 * vc of stretch_with_dwell's grid and v0, v1): through vc the cruises share Y = W - Ta - Tb
 * with mean speed R/Y between the least smin and the greatest smax of v0, vc, v1, so W lies
 * in one interval: Y >= R/smax (R > 0) or R/smin (R < 0), Y <= R/smin where smin > 0 (or
 * R/smax where smax < 0). That W (and its cruises) into *vc ..., *duration += W - want.
 * 0, or -1 if no vc reaches any */
static int next_with_dwell(const vb_problem *q, double vb, double want, double *vc,
                           double *w0, double *tc, double *w1, double *duration)
{
    enum { N = 64 };
    double best = INFINITY, bx = 0.0, cand[N + 5], x;
    int i, n = 0;
    cand[n++] = *vc, cand[n++] = 0.0, cand[n++] = q->v0, cand[n++] = q->v1;
    for (i = 0; i <= N; i++) {
        cand[n++] = -vb + 2.0 * vb * i / N;
    }
    for (i = 0; i < n; i++) {
        double ta, tb, r, f, smin, smax, ylo = 0.0, yhi = INFINITY, y;
        x = cand[i];
        r = q->d - ramps(q, x, &ta, &tb), f = ta + tb;
        smin = cosim_pymin(cosim_pymin(q->v0, x), q->v1);
        smax = cosim_pymax(cosim_pymax(q->v0, x), q->v1);
        if (r > 0.0) {
            if (!(smax > 0.0)) {
                continue;
            }
            ylo = r / smax, yhi = smin > 0.0 ? r / smin : INFINITY;
        } else if (r < 0.0) {
            if (!(smin < 0.0)) {
                continue;
            }
            ylo = r / smin, yhi = smax < 0.0 ? r / smax : INFINITY;
        } else if (smin > 0.0 || smax < 0.0) {
            continue;
        }
        y = cosim_pymax(ylo * (1.0 + 1e-12), want - f);
        if (y > 0.0 && y <= yhi && f + y < best) {
            best = f + y, bx = x;
        }
    }
    if (!isfinite(best)) {
        return -1;
    }
    *vc = bx;
    if (cruises_for(q, bx, best, w0, tc, w1)) {
        return -1;
    }
    *duration += best - want;
    return 0;
}

/* mode 0: search and build; 1: search only (io[0] = vc, io[1] = the total duration);
 * 2: build with vc = io[0] (found by mode 1); (plan_variant's mode 3: the brake alone,
 * checked against the limits; 5: the brake alone, unchecked) */
static int velocity_boundary(builder *b, const double *bounds, double period, double p1,
                             double v1, double duration, int at_rest, int mode, double *io)
{
    traj_from_plan *p = b->plan;
    double b3[6], vc, tc, t_min, d = p1 - b->cur[0], V = bounds[0];
    double dwell_before = 0.0, dwell_after = 0.0, tc_set = -1.0;
    double t_v = INFINITY, g_v = 0.0;
    char b1[40], b2[40];
    int at_least = duration < 0.0; /* -T: exactly T where reachable, else the least above */
    vb_problem q;
    duration = fabs(duration);
    if (at_rest) { /* the four-box member: the rest-to-rest plan */
        double gain, widths[4], tmin, want = duration - b->t;
        if (fabs(d) < FROM_NEGLIGIBLE) { /* no move (below it, no member is a finite double) */
            b->cur[0] = p1;
            if (duration > 0.0 && b->plan->n_pieces > 0 && duration >= b->t) {
                /* a brake that ends at the target: then at rest there until `duration` */
                if (mode == 1) {
                    io[0] = 0.0, io[1] = duration, io[5] = 0.0, io[6] = duration - b->t, io[7] = -1.0;
                    return 0;
                }
                dwell_after = mode == 2 ? io[6] : duration - b->t;
                return push(b, dwell_after, 0.0, 0.0, 0.0, 2.0 * COSIM_PI / period);
            }
            if (mode == 1) {
                io[0] = 0.0, io[1] = b->t, io[5] = 0.0, io[6] = 0.0, io[7] = -1.0;
            }
            if (duration > 0.0 && !at_least) {
                if (b->msg == NULL) {
                    return -1; /* quiet: no message formatted */
                }
                return cosim_fail(b->msg, b->len, "duration must be 0 (none) for a plan "
                                  "that does not move, got %s",
                                  cosim_repr(duration, b1, sizeof b1));
            }
            return 0;
        }
        traj_optimal_windows_k(d, bounds, period, 4, &gain, widths);
        tmin = period + (widths[0] + widths[1] + widths[2] + widths[3]);
        if (at_least && want <= tmin) {
            duration = 0.0; /* the least above: the minimum */
        }
        if (duration > 0.0) { /* the member after the brake lasts the rest: want */
            if (want < tmin * (1.0 - 1e-12)) {
                if (b->msg == NULL) {
                    return -1; /* quiet: no message formatted */
                }
                return cosim_fail(b->msg, b->len, "duration must be >= the minimum %s s for "
                                  "these limits and period, got %s",
                                  cosim_repr(b->t + tmin, b1, sizeof b1),
                                  cosim_repr(duration, b2, sizeof b2));
            }
            if (want > tmin * (1.0 + 1e-12) &&
                traj_fit_duration(d, bounds, period, 4, want, &gain, widths)) {
                if (b->msg == NULL) {
                    return -1; /* quiet: no message formatted */
                }
                return cosim_fail(b->msg, b->len, "duration %s s: no member of the family "
                                  "lasts that long", cosim_repr(duration, b1, sizeof b1));
            }
        }
        if (mode == 1) {
            io[0] = 0.0;
            io[1] = b->t + period + (widths[0] + widths[1] + widths[2] + widths[3]);
            io[5] = 0.0, io[6] = 0.0, io[7] = -1.0;
            return 0;
        }
        p->cruise_velocity = (d > 0 ? 1.0 : -1.0) * gain * period * widths[0] * widths[1] *
                             widths[2];
        if (b->plan->n_pieces == 0) { /* nothing before it: the member itself, shifted */
            if (b->dry) { /* its duration as traj_profile_init sums it */
                double sum = 0.0;
                int i;
                if (traj_check_member(d, period, gain, widths, 4, b->msg, b->len)) {
                    return -1;
                }
                for (i = 0; i < 4; i++) {
                    sum += widths[i];
                }
                p->rest = 1;
                p->offset = b->cur[0];
                b->t = period + sum;
                b->cur[0] = p1;
                return 0;
            }
            if (traj_profile_init(&p->profile, d, period, gain, widths, 4, b->msg, b->len)) {
                return -1;
            }
            p->rest = 1;
            p->offset = b->cur[0];
            b->t = p->profile.duration;
            b->cur[0] = p1;
            return 0;
        }
        return push_member(b, 0, d, period, gain, widths);
    }
    shifted_bounds(bounds, 1, b3);
    q.v0 = b->cur[1], q.v1 = v1, q.d = d, q.b3 = b3, q.period = period, q.memo = b->vb;
    ramp_init(&q);
    vc = 0.0;
    if (mode == 2) {
        vc = io[0], dwell_before = io[5], dwell_after = io[6], tc_set = io[7];
        goto build;
    }
    if (isfinite(V) && d != 0.0) { /* (the duration at +-V and its gap from one pair of ramps) */
        t_v = total_gap(&q, d > 0.0 ? V : -V, &tc, &g_v);
    }
    if (isfinite(V) && d != 0.0 && (d > 0.0 ? g_v >= 0.0 : g_v <= 0.0)) {
        /* a cruise at the limit fits: past max(v0, v1) the duration falls as vc rises
         * (docs/planner.md), so the fastest is vc = +-V or, where a ramp is left out (T3
         * jumps from 0 to 8 P), vc = v0 or v1 */
        double cand[3], tcand;
        int i;
        cand[0] = d > 0.0 ? V : -V, cand[1] = q.v0, cand[2] = q.v1;
        t_min = INFINITY;
        for (i = 0; i < 3; i++) {
            tcand = i == 0 ? t_v : total(&q, cand[i], &tc);
            if (tcand < t_min) {
                t_min = tcand, vc = cand[i];
            }
        }
    } else {
        vc = best_cruise(&q, speed_range(&q, V), &t_min);
    }
    if (!isfinite(t_min)) {
        if (b->msg == NULL) {
            return -1; /* quiet: no message formatted */
        }
        return cosim_fail(b->msg, b->len, "plan_from: no velocity profile reaches the target "
                          "(internal: the search found none)");
    }
    if (at_least && duration - b->t <= t_min * (1.0 + 1e-12)) {
        duration = 0.0; /* the least above: the minimum */
    }
    if (duration > 0.0) {
        double want = duration - b->t, vc_min = vc;
        if (want < t_min * (1.0 - 1e-12)) {
            if (b->msg == NULL) {
                return -1; /* quiet: no message formatted */
            }
            return cosim_fail(b->msg, b->len, "duration must be >= the minimum %s s for this "
                              "start, target, limits and period, got %s",
                              cosim_repr(b->t + t_min, b1, sizeof b1),
                              cosim_repr(duration, b2, sizeof b2));
        }
        if (want > t_min * (1.0 + 1e-12) &&
            cruise_for_duration(&q, speed_range(&q, V), want, &vc) &&
            (vc = vc_min, stretch_with_dwell(&q, speed_range(&q, V), want, &vc, &dwell_before,
                                             &tc_set, &dwell_after)) &&
            (!at_least ||
             (vc = vc_min, next_with_dwell(&q, speed_range(&q, V), want, &vc, &dwell_before,
                                           &tc_set, &dwell_after, &duration)))) {
            if (b->msg == NULL) {
                return -1; /* quiet: no message formatted */
            }
            return cosim_fail(b->msg, b->len, "duration %s s is not reachable by this brake "
                              "and velocity part at this period (the cruise slowed, cruises "
                              "at the end speeds, a dwell at rest; its minimum: %s s)",
                              cosim_repr(duration, b1, sizeof b1),
                              cosim_repr(b->t + t_min, b2, sizeof b2));
        }
    }
    if (mode == 1) {
        io[0] = vc, io[1] = b->t + t_min; /* (total(vc) itself: the search's value) */
        io[5] = dwell_before, io[6] = dwell_after, io[7] = tc_set;
        if (duration > 0.0) {
            io[1] = duration;
        }
        return 0;
    }
build:
    p->cruise_velocity = vc;
    total(&q, vc, &tc);
    if (tc_set >= 0.0) { /* the cruises of stretch_with_dwell */
        tc = tc_set;
    }
    if (push(b, dwell_before, 0.0, 0.0, 0.0, 2.0 * COSIM_PI / period)) {
        return -1;
    }
    {
        double gain, widths[4];
        if (vc != q.v0) {
            ramp_windows(&q, vc - q.v0, &gain, widths);
            if (push_member(b, 1, vc - q.v0, period, gain, widths)) {
                return -1;
            }
        }
        b->cur[1] = vc;
        if (isfinite(tc) && tc > 0.0 && push(b, tc, 0.0, 0.0, 0.0, 2.0 * COSIM_PI / period)) {
            return -1;
        }
        if (v1 != vc) {
            ramp_windows(&q, v1 - vc, &gain, widths);
            if (push_member(b, 1, v1 - vc, period, gain, widths)) {
                return -1;
            }
        }
        b->cur[1] = v1;
    }
    return push(b, dwell_after, 0.0, 0.0, 0.0, 2.0 * COSIM_PI / period);
}

/* ------------------------------------------------------------------ entry points */

/* the brake's pieces pc[0 .. n) within the limits: -1, or the first order r (0: velocity)
 * whose peak pk[r] (the largest over the pieces one interval does not prove) is beyond it */
static int brake_beyond(const traj_from_piece *pc, int n, const double *bounds, double *pk)
{
    int i, r;
    for (r = 0; r < 6; r++) {
        pk[r] = 0.0;
    }
    for (i = 0; i < n; i++) {
        if (!piece_within(&pc[i], bounds)) {
            piece_peaks(&pc[i], bounds, 0.8, 8, pk);
        }
    }
    for (r = 0; r < 6; r++) {
        if (pk[r] > bounds[r] * (1.0 + FROM_RTOL)) {
            return r;
        }
    }
    return -1;
}

/* one plan with brake variant `hold`: 0, or -1 with the reason in msg */
static int plan_variant(const double *start, const double *target, const double *bounds,
                        double period, double duration, int hold, int at_rest,
                        traj_from_plan *plan, int mode, double *io, char *msg, size_t len,
                        brake_cache *cache)
{
    builder b;
    char b1[40], b2[40];
    int r;
    if (mode == 0 || mode == 2) {
        memset(plan, 0, sizeof *plan); /* the plan kept: every byte defined */
    } else { /* a search: only what building reads (the pieces are written before read) */
        plan->n_pieces = 0, plan->rest = 0, plan->offset = 0.0, plan->duration = 0.0;
        plan->brake_duration = 0.0, plan->cruise_velocity = 0.0;
    }
    b.plan = plan, b.t = 0.0, b.msg = msg, b.len = len, b.used = 0, b.dry = 0, b.stop = 0;
    b.cache = mode == 3 || mode == 5 ? cache : NULL; /* (a build computes every stage) */
    plan->period = period;
    memcpy(b.cur, start, 7 * sizeof(double));
    b.used = 0, b.dry = 0;
    b.stop = mode == 1 || mode == 3 || mode == 5 ? hold : 0; /* (dropped below) */
    b.lazy = mode == 1 || mode == 3 || mode == 5, b.n_real = -1, b.vb = NULL;
    r = brake(&b, bounds, period, hold);
    if (r) {
        return r == 1 ? 1 : -1;
    }
    if ((mode == 1 || mode == 3 || mode == 5) && (hold & ~b.used)) {
        return 1; /* a hold that does not apply: the brake of a smaller variant */
    }
    plan->brake_duration = b.t;
    if (mode != 2 && mode != 5) { /* (2: built as checked before; 5: checked later) */
        double pk[6];
        r = brake_beyond(plan->pieces, b.n_real >= 0 ? b.n_real : plan->n_pieces, bounds, pk);
        if (r >= 0) {
            if (msg == NULL) {
                return -1; /* quiet: no message formatted */
            }
            return cosim_fail(msg, len, "start: braking it to zero acceleration .. crackle "
                              "reaches |%s| = %s, beyond its limit %s (the start cannot be "
                              "braked within the limits)", ORDER[r + 1],
                              cosim_repr(pk[r], b1, sizeof b1),
                              cosim_repr(bounds[r], b2, sizeof b2));
        }
    }
    if (duration > 0.0 && duration < b.t * (1.0 - 1e-12)) { /* (-T, at least T: any brake) */
        if (msg != NULL) {
            cosim_fail(msg, len, "duration must be >= the brake's %s s, got %s",
                       cosim_repr(b.t, b1, sizeof b1), cosim_repr(duration, b2, sizeof b2));
        }
        return -2;
    }
    if (mode == 1 || mode == 3 || mode == 5) {
        io[2] = b.t, io[3] = b.cur[0], io[4] = b.cur[1]; /* the brake's end */
        io[5] = b.n_real >= 0 ? b.n_real : plan->n_pieces; /* its pieces built */
    }
    if (mode == 3 || mode == 5) {
        return 0;
    }
    if (velocity_boundary(&b, bounds, period, target[0], target[1], duration,
                          at_rest || (b.cur[1] == 0.0 && target[1] == 0.0), mode, io)) {
        return -2; /* a brake within the limits, the rest not (a duration too short) */
    }
    if (mode == 1) {
        return 0;
    }
    plan->duration = b.t;
    for (r = 0; r < 7; r++) {
        plan->end[r] = 0.0;
    }
    plan->end[0] = target[0], plan->end[1] = target[1];
    if (duration > 0.0 && fabs(b.t - duration) > 1e-9 * duration) { /* never silently */
        if (msg != NULL) {
            cosim_fail(msg, len, "plan_from: built %s s for the exact duration %s s "
                       "(internal)", cosim_repr(b.t, b1, sizeof b1),
                       cosim_repr(duration, b2, sizeof b2));
        }
        return -1;
    }
    return 0;
}

static int plan_checked(const double *start, const double *target, const double *bounds,
                        double period, double duration, int deferred, traj_from_plan *plan,
                        char *msg, size_t len);

/* traj_plan_from; at_least: the duration is a floor, not exact (the plan lasts exactly
 * `duration` where the construction reaches it, else the least it reaches above: for the
 * synchronisation of traj_plan_from_axes) */
static int plan_from_args(const double *start, const double *target, const double *bounds,
                          double period, double duration, int at_least, int deferred,
                          traj_from_plan *plan, char *msg, size_t len)
{
    char b1[40], b2[40], name[32];
    int r;
    if (deferred) { /* every field but the pieces and the rest-to-rest member (the build's,
                       traj_from_complete: its plan_variant clears the whole plan first);
                       clearing their 7.9 kB was 2.5 % of a search */
        plan->n_pieces = 0, plan->rest = 0;
        memset(&plan->offset, 0, sizeof *plan - offsetof(traj_from_plan, offset));
    } else {
        memset(plan, 0, sizeof *plan);
    }
    if (cosim_check_positive(msg, len, "period", period)) {
        return -1;
    }
    if (!(duration >= 0.0) || !isfinite(duration)) {
        return cosim_fail(msg, len, "duration must be a finite number >= 0 (0 = the "
                          "shortest), got %s", cosim_repr(duration, b1, sizeof b1));
    }
    for (r = 0; r < 6; r++) {
        if (!(bounds[r] > 0.0)) {
            return cosim_fail(msg, len, "%s limit must be a number > 0 (inf = unbounded), "
                              "got %s", ORDER[r + 1], cosim_repr(bounds[r], b1, sizeof b1));
        }
    }
    for (r = 0; r < 7; r++) {
        if (!isfinite(start[r])) { /* the name formatted only for the message */
            snprintf(name, sizeof name, "start %s", ORDER[r]);
            return cosim_check_finite(msg, len, name, start[r]);
        }
        if (r > 0 && fabs(start[r]) > bounds[r - 1] * (1.0 + FROM_RTOL)) {
            return cosim_fail(msg, len, "start %s must be within the %s limit (|%s| <= %s), "
                              "got %s", ORDER[r], ORDER[r], ORDER[r],
                              cosim_repr(bounds[r - 1], b1, sizeof b1),
                              cosim_repr(start[r], b2, sizeof b2));
        }
    }
    if (cosim_check_finite(msg, len, "target position", target[0]) ||
        cosim_check_finite(msg, len, "target velocity", target[1])) {
        return -1;
    }
    if (fabs(target[1]) > bounds[0]) {
        return cosim_fail(msg, len, "target velocity must be within the velocity limit "
                          "(|velocity| <= %s), got %s", cosim_repr(bounds[0], b1, sizeof b1),
                          cosim_repr(target[1], b2, sizeof b2));
    }
    { /* derivatives below FROM_NEGLIGIBLE are none */
        double s0[7], t1[2];
        for (r = 0; r < 7; r++) {
            s0[r] = r > 0 && fabs(start[r]) < FROM_NEGLIGIBLE ? 0.0 : start[r];
        }
        t1[0] = target[0], t1[1] = fabs(target[1]) < FROM_NEGLIGIBLE ? 0.0 : target[1];
        return plan_checked(s0, t1, bounds, period, at_least ? -duration : duration, deferred,
                            plan, msg, len);
    }
}

int traj_plan_from(const double *start, const double *target, const double *bounds,
                   double period, double duration, traj_from_plan *plan, char *msg, size_t len)
{
    return plan_from_args(start, target, bounds, period, duration, 0, 0, plan, msg, len);
}

int traj_plan_from_deferred(const double *start, const double *target, const double *bounds,
                            double period, double duration, traj_from_plan *plan, char *msg,
                            size_t len)
{
    return plan_from_args(start, target, bounds, period, duration, 0, 1, plan, msg, len);
}

int traj_plan_from_deferred_values(double position, double velocity, double acceleration,
                                   double jerk, double snap, double crackle, double pop,
                                   double target_position, double target_velocity,
                                   double velocity_limit, double acceleration_limit,
                                   double jerk_limit, double snap_limit, double crackle_limit,
                                   double pop_limit, double period, double duration,
                                   traj_from_plan *plan, char *msg, size_t len)
{
    double start[7], target[2], bounds[6];
    start[0] = position, start[1] = velocity, start[2] = acceleration, start[3] = jerk;
    start[4] = snap, start[5] = crackle, start[6] = pop;
    target[0] = target_position, target[1] = target_velocity;
    bounds[0] = velocity_limit, bounds[1] = acceleration_limit, bounds[2] = jerk_limit;
    bounds[3] = snap_limit, bounds[4] = crackle_limit, bounds[5] = pop_limit;
    return plan_from_args(start, target, bounds, period, duration, 0, 1, plan, msg, len);
}

/* the plan traj_plan_from_deferred searched, built (its brake variant and velocity search
 * as kept: plan_variant's mode 2, as plan_checked builds it), and checked to be the one the
 * search described (the same duration and piece count, bit for bit) */
int traj_from_complete(const traj_from_plan *plan, traj_from_plan *out, char *msg, size_t len)
{
    double start[7], target[2], bounds[6], io[8], duration, period = plan->period;
    double want = plan->duration;
    int variant = plan->variant, n = plan->n_pieces, at_rest, r;
    char b1[40], b2[40];
    if (!plan->pending) {
        if (out != plan) {
            memcpy(out, plan, sizeof *out);
        }
        return 0;
    }
    memcpy(start, plan->request, sizeof start);
    memcpy(target, plan->request + 7, sizeof target);
    memcpy(bounds, plan->request + 9, sizeof bounds);
    duration = plan->request[15];
    memcpy(io, plan->request + 16, sizeof io);
    at_rest = target[1] == 0.0;
    for (r = 1; r < 7; r++) {
        at_rest = at_rest && start[r] == 0.0;
    }
    if (plan_variant(start, target, bounds, period, duration, variant, at_rest, out, 2, io, msg,
                     len, NULL)) {
        return -1;
    }
    if (out->duration != want || out->n_pieces != n) {
        return cosim_fail(msg, len, "plan_from: built %s s in %d pieces, searched %s s in %d "
                          "(internal)", cosim_repr(out->duration, b1, sizeof b1),
                          out->n_pieces, cosim_repr(want, b2, sizeof b2), n);
    }
    return 0;
}

/* N axes arriving together (docs/planner.md, "Several axes"): each axis alone (its minimum),
 * then every moving axis planned for the common duration T (the slowest, or `duration`) with
 * a floor, not an exact duration: exactly T where the construction reaches it (the cruise
 * slowed, else cruises at the end speeds or a dwell at rest: stretch_with_dwell), else the
 * least duration above T it reaches (next_with_dwell), which then becomes T for every axis,
 * until all last T. Every duration from some point on is reachable (a dwell at rest), so the
 * rounds end; an axis is refused only when it is refused alone. */
int traj_plan_from_axes(int n_axes, const double *start, const double *target,
                        const double *bounds, double period, double duration,
                        traj_from_plan *const *plans, int *bad_axis, char *msg, size_t len)
{
    char b1[40], b2[40];
    double t = 0.0;
    int i, round, moved = 1;
    *bad_axis = -1;
    if (n_axes < 1 || n_axes > TRAJ_FROM_MAX_AXES) {
        return cosim_fail(msg, len, "n_axes must be 1..%d, got %d", TRAJ_FROM_MAX_AXES,
                          n_axes);
    }
    if (!(duration >= 0.0) || !isfinite(duration)) {
        return cosim_fail(msg, len, "duration must be a finite number >= 0 (0 = the "
                          "shortest), got %s", cosim_repr(duration, b1, sizeof b1));
    }
    for (i = 0; i < n_axes; i++) { /* each alone */
        if (traj_plan_from(start + 7 * i, target + 2 * i, bounds + 6 * i, period, 0.0, plans[i],
                           msg, len)) {
            *bad_axis = i;
            return -1;
        }
        t = cosim_pymax(t, plans[i]->duration);
    }
    if (duration > 0.0) {
        if (duration < t * (1.0 - 1e-12)) {
            return cosim_fail(msg, len, "duration must be >= the slowest axis's minimum %s s, "
                              "got %s", cosim_repr(t, b1, sizeof b1),
                              cosim_repr(duration, b2, sizeof b2));
        }
        t = cosim_pymax(t, duration);
    }
    for (round = 0; round < 4 * TRAJ_FROM_MAX_AXES && moved; round++) {
        moved = 0;
        for (i = 0; i < n_axes; i++) {
            double di = plans[i]->duration;
            if (di == 0.0 || fabs(di - t) <= 1e-12 * t) {
                continue; /* it does not move, or lasts t */
            }
            if (plan_from_args(start + 7 * i, target + 2 * i, bounds + 6 * i, period, t, 1, 0,
                               plans[i], msg, len)) {
                *bad_axis = i;
                return -1;
            }
            if (plans[i]->duration > t * (1.0 + 1e-12)) { /* the least it reaches above t */
                t = plans[i]->duration;
                moved = 1;
            }
        }
    }
    if (moved) {
        return cosim_fail(msg, len, "plan_from_axes: the axes found no common duration in %d "
                          "rounds (internal)", 4 * TRAJ_FROM_MAX_AXES);
    }
    if (duration > 0.0 && t > duration * (1.0 + 1e-12)) {
        for (i = 0; i < n_axes && *bad_axis < 0; i++) {
            if (plans[i]->duration > duration * (1.0 + 1e-12)) {
                *bad_axis = i;
            }
        }
        return cosim_fail(msg, len, "duration %s s is not reachable by this construction at "
                          "this period (the least common duration above it: %s s)",
                          cosim_repr(duration, b1, sizeof b1), cosim_repr(t, b2, sizeof b2));
    }
    return 0;
}

/* traj_plan_from after its argument checks. The brake's variants (hold the snap, the jerk
 * plateau or not; extend the snap; reverse the jerk; the overlapped brake): every brake built
 * first (checked against the limits only once its plan would be kept; when none is, all
 * again, each checked, for the message), a brake end reached by an earlier variant dropped
 * (where checked); then the velocity
 * part searched per brake, in the order of a lower bound of the total (the brake, then at
 * least |d|/V: the velocity part stays within +-V), none once that bound passes the best
 * total found; the shortest feasible plan built, the lowest variant among equals (one
 * variant at rest: they coincide). With an exact duration every plan lasts it: the first
 * feasible variant is kept. */
static int plan_checked(const double *start, const double *target, const double *bounds,
                        double period, double duration, int deferred, traj_from_plan *plan,
                        char *msg, size_t len)
{
    enum { NV = 17, KEPT = 8, KEPT_PIECES = 12 };
    /* the pieces of the first KEPT brakes (up to KEPT_PIECES each: 8.4 kB of stack), checked
     * from here when their plan would be kept (else built again, plan_variant's mode 3); on
     * the benchmark's 6000 starts a brake had at most 10 pieces built (its last member is
     * counted, not built) and the checked ones were among the first 7 */
    traj_from_piece kept[KEPT][KEPT_PIECES];
    int n_kept[NV];
    char why[256] = "", first[256] = "";
    double io[8], best_io[8], ends[NV][3], lb[NV], vio[NV][5];
    int order[NV], var[NV], dup[NV], done[NV], nb[NV], variant, found, n, i, k, later = 0;
    int quiet = 1, best_e = -1;
    brake_cache cache;
    ramp_memo memo; /* (the velocity searches' and the dry pass's ramp durations) */
    int at_rest;
    at_rest = start[1] == 0.0 && start[2] == 0.0 && start[3] == 0.0 && start[4] == 0.0 &&
              start[5] == 0.0 && start[6] == 0.0 && target[1] == 0.0;
    cache.have[0] = cache.have[1] = cache.have[2] = cache.have[3] = 0;
    cache.dropped[0] = cache.dropped[1] = cache.dropped[2] = cache.dropped[3] = 0;
    cache.have_ov = 0;
    memo.have = 0;
    memset(memo.key, 0, sizeof memo.key);
again:
    n = 0, found = -1;
    for (variant = 0; variant < (at_rest ? 1 : NV); variant++) { /* the brakes */
        int rc, same = 0, sl;
        if (((variant & 1) && (variant & 4)) || ((variant & 8) && (variant & 2)) ||
            ((variant & 16) && variant != 16)) {
            continue; /* exclusive: the snap held or extended; the jerk held or reversed; the
                         overlapped brake alone */
        }
        sl = variant & 1 ? 2 : 3;
        if ((variant & 5) &&
            (cache.dropped[sl] || (cache.have[sl] && (variant & 5 & ~cache.used[sl])))) {
            continue; /* its snap hold, decided at the snap stage (brake's cache slot 2: bit
                         0, 3: bit 2) by an earlier variant, does not apply: brake would
                         return 1 there (or restore that slot and return 1: `b->stop & 5 &
                         ~b->used`) */
        }
        rc = plan_variant(start, target, bounds, period, duration, variant, at_rest, plan,
                          quiet ? 5 : 3, io, quiet ? NULL : why, quiet ? 0 : sizeof why,
                          &cache);
        if (rc == 1) {
            continue;
        }
        if (rc) { /* reported: the first failure after a feasible brake, else the plain
                     brake's own */
            if ((variant == 0 && !later) || (rc == -2 && !later)) {
                memcpy(first, why, sizeof why);
                later = rc == -2;
            }
            continue;
        }
        dup[n] = -1, done[n] = 0;
        for (k = 0; k < n && dup[n] < 0; k++) {
            if (ends[k][0] == io[2] && ends[k][1] == io[3] && ends[k][2] == io[4]) {
                same = !quiet, dup[n] = k; /* unchecked brakes: each kept, searched once */
            }
        }
        if (same) {
            continue;
        }
        ends[n][0] = io[2], ends[n][1] = io[3], ends[n][2] = io[4], var[n] = variant;
        nb[n] = plan->n_pieces;
        n_kept[n] = -1;
        if (quiet && n < KEPT && io[5] <= KEPT_PIECES) {
            n_kept[n] = (int)io[5];
            memcpy(kept[n], plan->pieces, (size_t)n_kept[n] * sizeof(traj_from_piece));
        }
        lb[n] = duration > 0.0 ? (double)n : io[2] + fabs(target[0] - io[3]) / bounds[0];
        for (k = n; k > 0 && lb[order[k - 1]] > lb[n]; k--) { /* stable: by lb, then variant */
            order[k] = order[k - 1];
        }
        order[k] = n++;
    }
    for (i = 0; i < n; i++) { /* the velocity parts */
        builder b;
        int e = order[i], r;
        if (found >= 0 && (duration > 0.0 || lb[e] > best_io[1])) {
            break; /* (an exact duration: the first feasible kept) */
        }
        b.plan = plan, b.t = ends[e][0], b.used = 0, b.dry = 0, b.stop = 0, b.cache = NULL;
        b.lazy = 0, b.n_real = -1, b.vb = &memo;
        b.msg = quiet ? NULL : why, b.len = quiet ? 0 : sizeof why;
        b.cur[0] = ends[e][1], b.cur[1] = ends[e][2];
        for (r = 2; r < 7; r++) {
            b.cur[r] = 0.0;
        }
        plan->n_pieces = 0;
        if (dup[e] >= 0) { /* the same brake end as an earlier (lower) variant: its search */
            done[e] = done[dup[e]], io[0] = vio[dup[e]][0], io[1] = vio[dup[e]][1];
            io[5] = vio[dup[e]][2], io[6] = vio[dup[e]][3], io[7] = vio[dup[e]][4];
            if (done[e] < 0) {
                continue;
            }
        } else if (velocity_boundary(&b, bounds, period, target[0], target[1], duration,
                                     at_rest || (b.cur[1] == 0.0 && target[1] == 0.0), 1,
                                     io)) {
            done[e] = -1;
            if (!later) { /* a brake within the limits, the rest not (a duration too short) */
                memcpy(first, why, sizeof why);
                later = 1;
            }
            continue;
        }
        done[e] = 1, vio[e][0] = io[0], vio[e][1] = io[1], vio[e][2] = io[5], vio[e][3] = io[6];
        vio[e][4] = io[7];
        if (found < 0 || io[1] < best_io[1] || (io[1] == best_io[1] && var[e] < found)) {
            double ck[8], pk[6];
            if (quiet && (n_kept[e] >= 0 ? brake_beyond(kept[e], n_kept[e], bounds, pk) >= 0
                                         : plan_variant(start, target, bounds, period, duration,
                                                        var[e], at_rest, plan, 3, ck, NULL, 0,
                                                        &cache) != 0)) {
                continue; /* the brake beyond a limit (checked only when it would be kept) */
            }
            memcpy(best_io, io, sizeof io);
            found = var[e], best_e = e;
        }
    }
    if (found < 0 && quiet && msg != NULL) { /* again with the messages (the formatting
                                                  costs; none asked for: refused as it is) */
        quiet = 0;
        goto again;
    }
    if (found < 0) {
        return cosim_fail(msg, len, "%s", first[0] ? first : why);
    }
    if (deferred) { /* the times and the piece count of the build below, not its pieces */
        builder b;
        int r;
        b.plan = plan, b.t = ends[best_e][0], b.used = 0, b.dry = 1, b.stop = 0, b.cache = NULL;
        b.lazy = 0, b.n_real = -1, b.vb = &memo;
        b.msg = msg, b.len = len;
        b.cur[0] = ends[best_e][1], b.cur[1] = ends[best_e][2];
        for (r = 2; r < 7; r++) {
            b.cur[r] = 0.0;
        }
        plan->n_pieces = nb[best_e], plan->rest = 0, plan->offset = 0.0;
        plan->period = period, plan->brake_duration = ends[best_e][0];
        plan->cruise_velocity = 0.0;
        if (velocity_boundary(&b, bounds, period, target[0], target[1], duration,
                              at_rest || (b.cur[1] == 0.0 && target[1] == 0.0), 2, best_io)) {
            return -1;
        }
        if (duration > 0.0 && fabs(b.t - duration) > 1e-9 * duration) { /* plan_variant's */
            char b1[40], b2[40];
            return cosim_fail(msg, len, "plan_from: built %s s for the exact duration %s s "
                              "(internal)", cosim_repr(b.t, b1, sizeof b1),
                              cosim_repr(duration, b2, sizeof b2));
        }
        plan->duration = b.t;
        for (r = 0; r < 7; r++) {
            plan->end[r] = 0.0;
        }
        plan->end[0] = target[0], plan->end[1] = target[1];
        plan->pending = 1, plan->variant = found;
        memcpy(plan->request, start, 7 * sizeof(double));
        memcpy(plan->request + 7, target, 2 * sizeof(double));
        memcpy(plan->request + 9, bounds, 6 * sizeof(double));
        plan->request[15] = duration;
        memcpy(plan->request + 16, best_io, 8 * sizeof(double));
        return 0;
    }
    return plan_variant(start, target, bounds, period, duration, found, at_rest, plan, 2,
                        best_io, msg, len, NULL)
               ? -1
               : 0;
}

void traj_from_eval(const traj_from_plan *plan, double t, double *out)
{
    int lo = 0, hi = plan->n_pieces, r;
    if (plan->rest && t < plan->duration) {
        traj_profile_eval(&plan->profile, t, out);
        if (plan->offset != 0.0) {
            out[0] += plan->offset;
        }
        return;
    }
    if (t >= plan->duration || plan->n_pieces == 0) {
        for (r = 0; r < 7; r++) {
            out[r] = plan->end[r];
        }
        if (t > plan->duration && plan->end[1] != 0.0) {
            out[0] = plan->end[0] + plan->end[1] * (t - plan->duration);
        }
        return;
    }
    if (t <= 0.0) {
        piece_eval(&plan->pieces[0], 0.0, out);
        return;
    }
    while (lo < hi) { /* the last piece starting at or before t */
        int mid = (lo + hi) / 2;
        if (t < plan->pieces[mid].start) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    lo = lo > 0 ? lo - 1 : 0;
    piece_eval(&plan->pieces[lo], t - plan->pieces[lo].start, out);
}

traj_state traj_from_state_at(const traj_from_plan *plan, double t)
{
    traj_state s;
    traj_from_eval(plan, t, s.v);
    return s;
}

void traj_from_eval_many(const traj_from_plan *plan, const double *t, size_t n, double *out,
                         size_t stride)
{
    size_t j;
    double v[7];
    int r;
    if (plan->rest) {
        traj_profile_eval_many(&plan->profile, t, n, out, stride);
        for (j = 0; j < n; j++) {
            if (t[j] >= plan->duration) {
                traj_from_eval(plan, t[j], v);
                for (r = 0; r < 7; r++) {
                    out[(size_t)r * stride + j] = v[r];
                }
            } else if (plan->offset != 0.0) {
                out[j] += plan->offset;
            }
        }
        return;
    }
    for (j = 0; j < n; j++) {
        traj_from_eval(plan, t[j], v);
        for (r = 0; r < 7; r++) {
            out[(size_t)r * stride + j] = v[r];
        }
    }
}

void traj_from_peaks(const traj_from_plan *plan, double *peaks)
{
    int i, r;
    for (r = 0; r < 6; r++) {
        peaks[r] = 0.0;
    }
    if (plan->rest) {
        const traj_profile *pr = &plan->profile;
        double y = pr->gain * pr->period;
        peaks[5] = pr->gain * pr->w, peaks[4] = 2.0 * pr->gain, peaks[3] = y;
        for (r = 2; r >= 0; r--) {
            y *= pr->widths[2 - r];
            peaks[r] = y;
        }
        return;
    }
    for (i = 0; i < plan->n_pieces; i++) {
        static const double none[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
        piece_peaks(&plan->pieces[i], none, 0.0, 64, peaks);
    }
    peaks[0] = cosim_pymax(peaks[0], fabs(plan->end[1])); /* the end (after it: its speed) */
}

/* ------------------------------------------------------------------ from a motion in progress */

/* the motion in progress finished from t0 (its partial segment, then its own segments), then
 * the velocity-boundary profile from rest at its end to the target */
static int finish_then_plan(const traj_profile *m, double t0, const double *target,
                            const double *bounds, traj_from_plan *plan, char *msg, size_t len)
{
    builder b;
    double dir = m->direction, w = m->w;
    int i0, i, r;
    memset(plan, 0, sizeof *plan);
    b.plan = plan, b.t = 0.0, b.msg = msg, b.len = len, b.used = 0, b.dry = 0, b.stop = 0;
    b.cache = NULL, b.lazy = 0, b.n_real = -1, b.vb = NULL;
    plan->period = m->period;
    if (t0 < m->duration) {
        int lo = 0, hi = m->n_seg;
        while (lo < hi) { /* the segment of t0 */
            int mid = (lo + hi) / 2;
            if (t0 < m->seg_start[mid]) {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        i0 = lo > 0 ? lo - 1 : 0;
        traj_profile_eval(m, t0, b.cur);
        for (i = i0; i < m->n_seg; i++) {
            double start = i == i0 ? t0 : m->seg_start[i];
            double end = i + 1 < m->n_seg ? m->seg_start[i + 1] : m->duration;
            double sg = dir * m->seg_sg[i], tau0 = start - m->seg_start[i];
            if (i > i0) {
                for (r = 0; r < 5; r++) {
                    b.cur[r] = dir * m->states[i][r];
                }
            }
            /* sg (1 - cos w (tau0 + tau)) = sg (1 - cos w tau0) + sg cos w tau0 (1 - cos w tau)
             *                               + sg sin w tau0 sin w tau */
            if (push(&b, end - start, sg * (1.0 - cos(w * tau0)), sg * cos(w * tau0),
                     sg * sin(w * tau0), w)) {
                return -1;
            }
        }
    }
    b.cur[0] = fabs(m->distance) * dir; /* at rest at the motion's end, exactly */
    for (r = 1; r < 7; r++) {
        b.cur[r] = 0.0;
    }
    plan->brake_duration = b.t;
    if (velocity_boundary(&b, bounds, m->period, target[0], target[1], 0.0, target[1] == 0.0, 0,
                          NULL)) {
        return -1;
    }
    plan->duration = b.t;
    for (r = 0; r < 7; r++) {
        plan->end[r] = 0.0;
    }
    plan->end[0] = target[0], plan->end[1] = target[1];
    return 0;
}

int traj_plan_from_motion(const traj_profile *motion, double t0, const double *target,
                          const double *bounds, double duration, traj_from_plan *plan,
                          char *msg, size_t len)
{
    static const char *const NAME[6] = {"velocity", "acceleration", "jerk", "snap", "crackle",
                                        "pop"};
    double state[7], peaks[6], y, tgt[2];
    char b1[40], b2[40];
    int r, rc;
    if (motion->boxes != 4) {
        return cosim_fail(msg, len, "motion must be a member of the paper's family (four "
                          "boxes), got %d boxes", motion->boxes);
    }
    if (!(t0 >= 0.0) || !isfinite(t0)) {
        return cosim_fail(msg, len, "t0 must be a finite time >= 0 s, got %s",
                          cosim_repr(t0, b1, sizeof b1));
    }
    /* a target velocity below FROM_NEGLIGIBLE is none, as in traj_plan_from (so the finish
     * candidate below is the same rest-to-rest member) */
    tgt[0] = target[0], tgt[1] = fabs(target[1]) < FROM_NEGLIGIBLE ? 0.0 : target[1];
    target = tgt;
    traj_profile_eval(motion, t0, state);
    /* the motion in progress within these limits (its exact peaks), so finishing it is
     * always a feasible candidate */
    y = motion->gain * motion->period;
    peaks[5] = motion->gain * motion->w, peaks[4] = 2.0 * motion->gain, peaks[3] = y;
    for (r = 2; r >= 0; r--) {
        y *= motion->widths[2 - r];
        peaks[r] = y;
    }
    for (r = 0; r < 6; r++) {
        if (peaks[r] > bounds[r] * (1.0 + FROM_RTOL)) {
            return cosim_fail(msg, len, "motion: its %s peak %s is beyond the limit %s (plan it "
                              "with these limits)", NAME[r], cosim_repr(peaks[r], b1, sizeof b1),
                              cosim_repr(bounds[r], b2, sizeof b2));
        }
    }
    rc = traj_plan_from(state, target, bounds, motion->period, duration, plan, msg, len);
    if (duration > 0.0) {
        return rc;
    }
    { /* the duration of finishing the motion first, then the velocity-boundary profile from
         rest at its end (searched only, nothing built): the shorter plan is built */
        builder b;
        double io[8];
        b.plan = plan, b.msg = NULL, b.len = 0, b.used = 0, b.dry = 0, b.stop = 0, b.cache = NULL;
        b.lazy = 0, b.n_real = -1, b.vb = NULL;
        b.t = motion->duration > t0 ? motion->duration - t0 : 0.0;
        b.cur[0] = fabs(motion->distance) * motion->direction;
        for (r = 1; r < 7; r++) {
            b.cur[r] = 0.0;
        }
        if (velocity_boundary(&b, bounds, motion->period, target[0], target[1], 0.0,
                              target[1] == 0.0, 1, io)) {
            return rc; /* (cannot happen: from rest every target is reachable) */
        }
        if (rc == 0 && !(io[1] < plan->duration)) {
            return 0;
        }
    }
    return finish_then_plan(motion, t0, target, bounds, plan, msg, len);
}
