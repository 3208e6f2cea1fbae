/* Closed-form evaluation of a member of the smooth family (sinusoidal pop, smooth crackle).
 *
 * The family: velocity = Hann_P * Box(w_1) * ... * Box(w_k) (k = 4 for the paper's family;
 * k = 3 or 2 put the pulse one or two levels lower, the paper's suggestion for cranes), where
 * Hann_P is the pulse G(1 - cos 2 pi tau/P), tau in [0, P], of area G P. Derivative k + 1 is
 * a train of 2^k non-overlapping pulses +-G(1 - cos 2 pi tau/P) starting at the subset sums
 * of the widths, with sign (-1)^(subset size); between pulses it is zero and derivative k
 * constant. The state (orders 0..k) is carried exactly from segment to segment and any time
 * is evaluated from the state at the start of its segment (a pulse or the gap after it) with
 * the pulse's integrals H_m (a polynomial plus one sine/cosine term):
 *
 *   H1(t) = G (t - s/w),  H2 = G (t^2/2 - (1 - c)/w^2),  H3 = G (t^3/6 - t/w^2 + s/w^3),
 *   H4 = G (t^4/24 - t^2/(2 w^2) + (1 - c)/w^4),
 *   H5 = G (t^5/120 - t^3/(6 w^2) + t/w^4 - s/w^5),   w = 2 pi/P, s = sin wt, c = cos wt
 *
 * No numerical integration, no end-position error (the paper's discrete algorithm has one,
 * its section 5): at and after the duration the position is the distance exactly.
 *
 * Segment-start states (the nesting): phi_k = phi_{k-1} * Box(w_k), phi_0 the Hann pulse;
 * integral(m, k, t) is the m-fold integral of phi_k (support S_k = P + w_1 + ... + w_k,
 * symmetric about S_k/2). On the first half of its support phi_k equals the integral of
 * phi_{k-1} (the later copy has not started, by the nesting conditions w_k >= S_{k-1}); on
 * the second half the reflection t -> S_k - t applies; beyond it the integral is a polynomial
 * in t - S_k/2 whose coefficients are the area and the central moments of phi_k (cumulants
 * add under convolution: a box of width w adds w^2/12 to the variance and -w^4/120 to the
 * fourth cumulant). Each value is a short sum of terms no larger than itself: no cancellation,
 * so the end position and the plateaus come out exact to rounding.
 *
 * The states of the orders that are constant in a gap are set exactly (exact_after), so no
 * rounding residue grows over a long gap. Two evaluators of the same formulas:
 * traj_profile_eval (one time; the arithmetic of the former Python evaluator, operation for
 * operation) and traj_profile_eval_many (many times: blocks of sorted times inside one segment
 * share the segment's constants and one libm sine/cosine, the other samples' sine and cosine
 * come from the angle addition with a Taylor series of the small offset, |offset| <= 0.02 rad:
 * truncation below 1e-20, within a few ulp of libm; every other sample takes the one-time
 * path).
 */
#include "trajectory.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* ------------------------------------------------------------------ nested windows */

typedef struct {
    double support, area, mu2, mu4;
} level_t;

typedef struct {
    double gain, period;
    const double *widths;
    int k;
    level_t levels[TRAJ_MAX_BOXES + 1];
} nested_t;

static void nested_init(nested_t *nw, double gain, double period, const double *widths, int k)
{
    double s = period / 2.0;
    double mu2 = s * s * (1.0 / 3.0 - 2.0 / pow(COSIM_PI, 2));
    double mu4 = pow(s, 4) * (1.0 / 5.0 - 4.0 / pow(COSIM_PI, 2) + 24.0 / pow(COSIM_PI, 4));
    double k2 = mu2, k4 = mu4 - 3.0 * mu2 * mu2, area = gain * period, support = period;
    int i;
    nw->gain = gain, nw->period = period, nw->widths = widths, nw->k = k;
    nw->levels[0].support = support, nw->levels[0].area = area;
    nw->levels[0].mu2 = mu2, nw->levels[0].mu4 = mu4;
    for (i = 0; i < k; i++) {
        double w = widths[i];
        k2 += w * w / 12.0;
        k4 -= pow(w, 4) / 120.0;
        area *= w;
        support += w;
        nw->levels[i + 1].support = support, nw->levels[i + 1].area = area;
        nw->levels[i + 1].mu2 = k2, nw->levels[i + 1].mu4 = k4 + 3.0 * k2 * k2;
    }
}

/* m-fold integral of a symmetric pulse past its support, x = t - centre */
static double beyond(int m, double area, double mu2, double mu4, double x)
{
    switch (m) {
    case 1:
        return area;
    case 2:
        return area * x;
    case 3:
        return area * (x * x + mu2) / 2.0;
    case 4:
        return area * x * (x * x + 3.0 * mu2) / 6.0;
    case 5:
        return area * (pow(x, 4) + 6.0 * x * x * mu2 + mu4) / 24.0;
    default:
        return 0.0;
    }
}

/* H_m(tau) of the pulse (m = 0: the pulse itself) */
static double hann_integral(int m, double tau, double g, double period)
{
    double w, c, s;
    if (m == 0) {
        return g * (1.0 - cos(2.0 * COSIM_PI * tau / period));
    }
    w = 2.0 * COSIM_PI / period;
    c = cos(w * tau), s = sin(w * tau);
    switch (m) {
    case 1:
        return g * (tau - s / w);
    case 2:
        return g * (pow(tau, 2) / 2 - (1 - c) / pow(w, 2));
    case 3:
        return g * (pow(tau, 3) / 6 - tau / pow(w, 2) + s / pow(w, 3));
    case 4:
        return g * (pow(tau, 4) / 24 - pow(tau, 2) / (2 * pow(w, 2)) + (1 - c) / pow(w, 4));
    default:
        return g * (pow(tau, 5) / 120 - pow(tau, 3) / (6 * pow(w, 2)) + tau / pow(w, 4) -
                    s / pow(w, 5));
    }
}

static double nested_integral(const nested_t *nw, int m, int k, double t)
{
    const level_t *lv = &nw->levels[k];
    double c = lv->support / 2.0, mirrored;
    if (t <= 0.0) {
        return 0.0;
    }
    if (t >= lv->support) {
        return beyond(m, lv->area, lv->mu2, lv->mu4, t - c);
    }
    if (k == 0) {
        return hann_integral(m, t, nw->gain, nw->period);
    }
    if (t <= c) {
        return nested_integral(nw, m + 1, k - 1, t);
    }
    mirrored = nested_integral(nw, m, k, lv->support - t);
    return beyond(m, lv->area, lv->mu2, lv->mu4, t - c) + (m % 2 == 0 ? mirrored : -mirrored);
}

static int popcount(unsigned v)
{
    int n = 0;
    for (; v; v >>= 1) {
        n += (int)(v & 1u);
    }
    return n;
}

/* order 0..k of the position at t: the sum over the non-overlapping shifted copies */
static double nested_derivative(const nested_t *nw, int order, double t)
{
    double shifts[1 << TRAJ_MAX_BOXES], total = 0.0;
    int level, n = 1, i, j;
    if (order == 0) {
        return nested_integral(nw, 1, nw->k, t);
    }
    level = nw->k + 1 - order;
    shifts[0] = 0.0;
    for (i = level; i < nw->k; i++) {
        for (j = 0; j < n; j++) {
            shifts[n + j] = shifts[j] + nw->widths[i];
        }
        n *= 2;
    }
    for (i = 0; i < n; i++) {
        double sign = popcount((unsigned)i) % 2 ? -1.0 : 1.0;
        total += sign * nested_integral(nw, 0, level, t - shifts[i]);
    }
    return total;
}

void traj_nested_state(double gain, double period, const double *widths, int boxes, double t,
                       double *out)
{
    nested_t nw;
    int r;
    nested_init(&nw, gain, period, widths, boxes);
    for (r = 0; r <= boxes; r++) {
        out[r] = nested_derivative(&nw, r, t);
    }
}

void traj_pulse_starts(const double *widths, int boxes, double *starts, double *signs)
{
    unsigned bits;
    int k;
    for (bits = 0; bits < (1u << boxes); bits++) { /* with nested widths, binary order is time
                                                      order */
        double s = 0.0;
        for (k = 0; k < boxes; k++) {
            if (bits >> k & 1u) {
                s += widths[k];
            }
        }
        starts[bits] = s;
        signs[bits] = popcount(bits) % 2 ? -1.0 : 1.0;
    }
}

/* ------------------------------------------------------------------ checked members */

/* |x - y| <= rtol max(|x|, |y|) */
static int close_to(double x, double y, double rtol)
{
    return fabs(x - y) <= rtol * fmax(fabs(x), fabs(y));
}

int traj_check_windows(double period, double gain, const double *widths, int boxes, char *msg,
                       size_t len)
{
    char name[24], b1[40], b2[40];
    double support, peak, total, min_peak, max_peak, top, max_prefix, t4;
    int i;
    if (boxes < 2 || boxes > TRAJ_MAX_BOXES) {
        return cosim_fail(msg, len, "widths must hold 2, 3 or 4 values, got %d", boxes);
    }
    if (cosim_check_positive(msg, len, "period", period) ||
        cosim_check_positive(msg, len, "gain", gain)) {
        return -1;
    }
    support = period, peak = gain * period, total = period, min_peak = peak, max_peak = peak;
    for (i = 0; i < boxes; i++) {
        int bad_width = !isfinite(widths[i]) || !(widths[i] > 0.0);
        /* the nesting: plateau i = w_i - (P + w_0 + ... + w_{i-1}) >= 0 (to TRAJ_MEMBER_RTOL) */
        int bad_nesting = widths[i] < support * (1.0 - TRAJ_MEMBER_RTOL);
        if (bad_width || bad_nesting) { /* the name is formatted only for the message */
            snprintf(name, sizeof name, "widths[%d]", i);
        }
        if (bad_width) {
            return cosim_check_positive(msg, len, name, widths[i]);
        }
        if (bad_nesting) {
            return cosim_fail(msg, len, "%s must be >= period + the earlier widths = %s s (the "
                              "nesting: every plateau >= 0), got %s", name,
                              cosim_repr(support, b1, sizeof b1), cosim_repr(widths[i], b2,
                                                                              sizeof b2));
        }
        support += widths[i];
        total += widths[i];
        peak *= widths[i];
        min_peak = fmin(min_peak, peak), max_peak = fmax(max_peak, peak);
    }
    /* every peak (pop 2 pi G/P, crackle 2G, the gain, the prefix products G P w_0 ...) and
     * the duration a finite normal double: no overflow, no precision lost below DBL_MIN */
    max_prefix = max_peak; /* the largest of G P, G P w_0, ..., the displacement */
    top = gain; /* orders k + 2 .. 6: G (2 pi/P)^j, j = 1 .. 5 - k */
    for (i = 0; i < 5 - boxes; i++) {
        top *= 2.0 * COSIM_PI / period;
        min_peak = fmin(min_peak, top), max_peak = fmax(max_peak, top);
    }
    /* and the evaluation's own terms finite: the segment-start states and the Taylor steps
     * carry a peak times up to T^4 (the nested moments: a box of width w adds w^4/120), and
     * the pulse integrals up to T^5 */
    t4 = total * total * total * total;
    if (!isfinite(total) || !isfinite(2.0 * gain) || !isnormal(gain) || !isnormal(min_peak) ||
        !isfinite(max_peak) || !isnormal(peak) || !isfinite(t4 * total) ||
        !isfinite(max_prefix * t4)) {
        return cosim_fail(msg, len, "period %s s and gain %s give a peak, a duration or an "
                          "evaluation that is not a finite non-zero double",
                          cosim_repr(period, b1, sizeof b1), cosim_repr(gain, b2, sizeof b2));
    }
    return 0;
}

int traj_check_member(double distance, double period, double gain, const double *widths,
                      int boxes, char *msg, size_t len)
{
    char b1[40], b2[40];
    double area;
    int i;
    if (cosim_check_finite(msg, len, "distance", distance)) {
        return -1;
    }
    if (traj_check_windows(period, gain, widths, boxes, msg, len)) {
        return -1;
    }
    area = gain * period; /* |D| = G P w_1 ... w_k, the area of the velocity window */
    for (i = 0; i < boxes; i++) {
        area *= widths[i];
    }
    if (!close_to(fabs(distance), area, TRAJ_MEMBER_RTOL)) {
        return cosim_fail(msg, len, "distance must be +-gain*period*prod(widths) = +-%s (to a "
                          "relative 1e-9), got %s", cosim_repr(area, b1, sizeof b1),
                          cosim_repr(distance, b2, sizeof b2));
    }
    return 0;
}

/* The exact maxima of |derivative| of a member (valid because the nesting holds), by order
 * into out[7]: the pulse's integral (order k) peaks at G P and each lower order multiplies
 * one width in (out[0] = G P w_1 ... w_k, the displacement); the pulse (order k + 1) at 2 G;
 * the orders above it at G (2 pi/P)^j, multiplied up (as traj_check_windows). Windows.peaks
 * (cosim/trajectory/windows.py) and ctraj_peaks (capi.c) call it. */
void traj_peaks(double period, double gain, const double *widths, int boxes, double *out)
{
    double prod = gain * period, top = gain, omega = 2.0 * COSIM_PI / period;
    int j;
    out[boxes] = prod;
    for (j = 1; j <= boxes; j++) {
        prod *= widths[j - 1];
        out[boxes - j] = prod;
    }
    out[boxes + 1] = 2.0 * gain;
    for (j = boxes + 2; j < 7; j++) {
        top *= omega;
        out[j] = top;
    }
}

/* The orders that are exact constants in the gap after pulse j (j = 0 .. 2^k - 1, time
 * order): derivative k (the pulse's integral) after pulse j is y0 c with y0 = G P and
 * c = sum_{i <= j} (-1)^popcount(i), which is 0 for odd j (the pulses pair off) and
 * (-1)^popcount(j) for even j. When it is 0 (j odd), derivative k - 1 is constant in the gap:
 * the order-k "bumps" (rise, plateau, fall, area y0 w_1) sit at the subset sums of
 * w_2 .. w_k, so the same rule applies to j >> 1 with y0 w_1; and so on down. So: order k - m
 * is exactly 0 while bit m of j is 1, and the first order whose bit is 0 is exactly
 * +-y0 w_1 ... w_m (the sign of popcount(j >> m)); the orders below it are left as computed.
 * In floating point the nested sums give those zeros only to rounding, and over a long gap
 * (T/P ~ 1e10) a snap of 1e-22 grows into a visible acceleration: here they are exact. */
static void exact_after(const traj_profile *pr, unsigned j, double *state)
{
    int k = pr->boxes, m;
    double level = pr->gain * pr->period;
    for (m = 0; m <= k; m++) {
        unsigned q = j >> m;
        if (m > 0) {
            level *= pr->widths[m - 1];
        }
        if (q & 1u) {
            state[k - m] = 0.0;
            continue;
        }
        state[k - m] = popcount(q) % 2 ? -level : level;
        return;
    }
}

int traj_profile_init(traj_profile *pr, double distance, double period, double gain,
                      const double *widths, int boxes, char *msg, size_t len)
{
    double starts[1 << TRAJ_MAX_BOXES], signs[1 << TRAJ_MAX_BOXES], sum = 0.0;
    nested_t nw;
    int i, r, n;
    memset(pr, 0, sizeof *pr);
    if (traj_check_member(distance, period, gain, widths, boxes, msg, len)) {
        return -1;
    }
    pr->distance = distance, pr->period = period, pr->gain = gain, pr->boxes = boxes;
    for (i = 0; i < boxes; i++) {
        pr->widths[i] = widths[i];
        sum += widths[i];
    }
    pr->duration = period + sum;
    pr->direction = distance >= 0 ? 1.0 : -1.0;
    n = 1 << boxes;
    pr->n_seg = 2 * n;
    traj_pulse_starts(widths, boxes, starts, signs);
    nested_init(&nw, gain, period, pr->widths, boxes);
    for (i = 0; i < n; i++) {
        pr->seg_start[2 * i] = starts[i];
        pr->seg_start[2 * i + 1] = starts[i] + period;
        pr->seg_sg[2 * i] = signs[i] * gain;
        pr->seg_sg[2 * i + 1] = 0.0 * gain;
    }
    for (i = 1; i < pr->n_seg; i++) { /* at minimal nesting a gap is empty, and the two sums
                                         of its ends may round apart: keep the starts sorted */
        pr->seg_start[i] = cosim_pymax(pr->seg_start[i], pr->seg_start[i - 1]);
    }
    for (i = 0; i < pr->n_seg; i++) {
        /* exact_after sets the orders k, k - 1, ..., k - (ones + 1) - 1 (ones = the trailing
         * one bits of j): only the orders below them are summed (the same values, a third
         * of the work) */
        int computed = boxes + 1;
        unsigned j = (unsigned)(i % 2 ? i / 2 : i / 2 - 1);
        if (i > 0) {
            int ones = 0;
            while (ones <= boxes && (j >> ones & 1u)) {
                ones++;
            }
            computed = boxes + 1 - (ones <= boxes ? ones + 1 : boxes + 1);
        }
        for (r = 0; r < computed; r++) {
            pr->states[i][r] = nested_derivative(&nw, r, pr->seg_start[i]);
        }
        if (i > 0) { /* a gap (after pulse i/2) or a pulse start (after pulse i/2 - 1) */
            exact_after(pr, j, pr->states[i]);
        }
    }
    pr->w = 2.0 * COSIM_PI / period;
    pr->iw = 1.0 / pr->w;
    pr->iw2 = pr->iw * pr->iw;
    pr->iw3 = pow(pr->iw, 3);
    pr->iw4 = pow(pr->iw, 4);
    pr->iw5 = pow(pr->iw, 5);
    return 0;
}

/* ------------------------------------------------------------------ evaluation */

/* the segment of t: bisect_right(seg_start, t) - 1, clipped to the segments */
static int segment_of(const traj_profile *pr, double t)
{
    int lo = 0, hi = pr->n_seg;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (t < pr->seg_start[mid]) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    lo -= 1;
    return lo < 0 ? 0 : lo > pr->n_seg - 1 ? pr->n_seg - 1 : lo;
}

static void rest(const traj_profile *pr, double t, double *out)
{
    int r;
    for (r = 0; r < 7; r++) {
        out[r] = 0.0;
    }
    if (t >= pr->duration) {
        out[0] = fabs(pr->distance) * pr->direction;
    }
}

/* k boxes (2, 3): orders 0..k by Taylor of the segment-start state + the pulse integrals,
 * order k + 1 the pulse G(1 - cos), higher orders its derivatives (inside the pulses) */
static void eval_reduced(const traj_profile *pr, int i, double tau, double *out)
{
    int k = pr->boxes, r, j;
    double w = pr->w, sg = pr->seg_sg[i], c = cos(w * tau), s = sin(w * tau), omc = 1.0 - c;
    double hann[6], trig[4];
    const double *st = pr->states[i];
    hann[0] = omc;
    hann[1] = tau - s / w;
    hann[2] = pow(tau, 2) / 2 - omc / pow(w, 2);
    hann[3] = pow(tau, 3) / 6 - tau / pow(w, 2) + s / pow(w, 3);
    hann[4] = pow(tau, 4) / 24 - pow(tau, 2) / (2 * pow(w, 2)) + omc / pow(w, 4);
    hann[5] = pow(tau, 5) / 120 - pow(tau, 3) / (6 * pow(w, 2)) + tau / pow(w, 4) - s / pow(w, 5);
    for (r = 0; r <= k; r++) {
        double value = sg * hann[k + 1 - r], fact = 1.0;
        for (j = 0; j <= k - r; j++) {
            if (j > 1) {
                fact *= j;
            }
            value = value + st[r + j] * pow(tau, j) / fact;
        }
        out[r] = value;
    }
    trig[0] = s, trig[1] = c, trig[2] = -s, trig[3] = -c;
    for (r = k + 1; r < 7; r++) {
        j = r - k - 1;
        out[r] = sg * (j == 0 ? omc : pow(w, j) * trig[(j - 1) % 4]);
    }
}

void traj_profile_eval(const traj_profile *pr, double t, double *out)
{
    double tau, sg, x0, x1, x2, x3, x4, wt, s, omc, t2, iw = pr->iw, iw2 = pr->iw2;
    double iw3 = pr->iw3, iw4 = pr->iw4, iw5 = pr->iw5;
    int i, r;
    if (t < 0.0 || t >= pr->duration) {
        rest(pr, t, out);
        return;
    }
    i = segment_of(pr, t);
    tau = t - pr->seg_start[i];
    if (pr->boxes != 4) {
        eval_reduced(pr, i, tau, out);
    } else {
        sg = pr->seg_sg[i];
        x0 = pr->states[i][0], x1 = pr->states[i][1], x2 = pr->states[i][2];
        x3 = pr->states[i][3], x4 = pr->states[i][4];
        wt = pr->w * tau;
        s = sin(wt);
        omc = 1.0 - cos(wt);
        t2 = tau * tau;
        out[4] = x4 + sg * (tau - s * iw);
        out[3] = x3 + tau * x4 + sg * (0.5 * t2 - omc * iw2);
        out[2] = x2 + tau * (x3 + 0.5 * tau * x4) + sg * (tau * (t2 / 6.0 - iw2) + s * iw3);
        out[1] = x1 + tau * (x2 + tau * (0.5 * x3 + tau * x4 / 6.0)) +
                 sg * (t2 * (t2 / 24.0 - 0.5 * iw2) + omc * iw4);
        out[0] = x0 + tau * (x1 + tau * (0.5 * x2 + tau * (x3 / 6.0 + tau * x4 / 24.0))) +
                 sg * (tau * (t2 * (t2 / 120.0 - iw2 / 6.0) + iw4) - s * iw5);
        out[5] = sg * omc;
        out[6] = sg * pr->w * s;
    }
    if (pr->direction < 0) {
        for (r = 0; r < 7; r++) {
            out[r] = -out[r];
        }
    }
}

enum { BLOCK = 64 };

/* One block of BLOCK sorted times inside segment i of a 4-box profile (the fast path). The
 * formulas of traj_profile_eval with the segment's constants hoisted, the mirror sign folded
 * into them (exact: negation distributes over + and *), and the sine and cosine of
 * w tau = th0 + dl from those of th0 (libm) by the angle addition, sin dl and cos dl - 1 by
 * their Taylor series to dl^7 and dl^8 (|dl| <= 0.02: truncation below 1e-20). */
static void eval_block4(const traj_profile *pr, int i, const double *restrict t,
                        double *restrict o0, double *restrict o1, double *restrict o2,
                        double *restrict o3, double *restrict o4, double *restrict o5,
                        double *restrict o6)
{
    double tau[BLOCK], sn[BLOCK], om[BLOCK];
    const double *x = pr->states[i];
    double sign = pr->direction, t0 = pr->seg_start[i], sg = sign * pr->seg_sg[i];
    double w = pr->w, iw = pr->iw, iw2 = pr->iw2, iw3 = pr->iw3, iw4 = pr->iw4, iw5 = pr->iw5;
    double sgw = sg * w, x0 = sign * x[0], x1 = sign * x[1], x2 = sign * x[2];
    double x3 = sign * x[3], x4 = sign * x[4];
    double hx2 = 0.5 * x2, hx3 = 0.5 * x3, hx4 = 0.5 * x4, x3_6 = x3 * (1.0 / 6.0);
    double x4_6 = x4 * (1.0 / 6.0), x4_24 = x4 * (1.0 / 24.0), hiw2 = 0.5 * iw2;
    double iw2_6 = iw2 * (1.0 / 6.0);
    int j;
    for (j = 0; j < BLOCK; j++) {
        tau[j] = t[j] - t0;
    }
    if (sg != 0.0) {
        double th0 = w * tau[0], s0 = sin(th0), c0 = cos(th0);
        for (j = 0; j < BLOCK; j++) {
            double dl = w * tau[j] - th0, d2 = dl * dl;
            double sd = dl * (1.0 + d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0))));
            double cm = d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40320.0))));
            sn[j] = s0 + (s0 * cm + c0 * sd);
            om[j] = 1.0 - (c0 + (c0 * cm - s0 * sd));
        }
    } else { /* a gap: the pulse terms vanish */
        for (j = 0; j < BLOCK; j++) {
            sn[j] = 0.0;
            om[j] = 0.0;
        }
    }
    for (j = 0; j < BLOCK; j++) {
        double a = tau[j], s = sn[j], omc = om[j], t2 = a * a;
        o4[j] = x4 + sg * (a - s * iw);
        o3[j] = x3 + a * x4 + sg * (0.5 * t2 - omc * iw2);
        o2[j] = x2 + a * (x3 + hx4 * a) + sg * (a * (t2 * (1.0 / 6.0) - iw2) + s * iw3);
        o1[j] = x1 + a * (x2 + a * (hx3 + a * x4_6)) +
                sg * (t2 * (t2 * (1.0 / 24.0) - hiw2) + omc * iw4);
        o0[j] = x0 + a * (x1 + a * (hx2 + a * (x3_6 + a * x4_24))) +
                sg * (a * (t2 * (t2 * (1.0 / 120.0) - iw2_6) + iw4) - s * iw5);
        o5[j] = sg * omc;
        o6[j] = sgw * s;
    }
}

void traj_profile_eval_many(const traj_profile *pr, const double *t, size_t n, double *out,
                            size_t stride)
{
    size_t j = 0;
    double v[7];
    int r;
    while (j < n) {
        if (pr->boxes == 4 && j + BLOCK <= n && t[j] >= 0.0 && t[j + BLOCK - 1] < pr->duration) {
            int i = segment_of(pr, t[j]), ok = 1, b;
            double end = i + 1 < pr->n_seg ? pr->seg_start[i + 1] : INFINITY;
            double span = pr->w * (t[j + BLOCK - 1] - t[j]);
            for (b = 0; b + 1 < BLOCK; b++) {
                ok &= t[j + b] <= t[j + b + 1];
            }
            if (ok && t[j + BLOCK - 1] < end && span <= 0.02) {
                double *o = out + j;
                eval_block4(pr, i, t + j, o, o + stride, o + 2 * stride, o + 3 * stride,
                            o + 4 * stride, o + 5 * stride, o + 6 * stride);
                j += BLOCK;
                continue;
            }
        }
        traj_profile_eval(pr, t[j], v);
        for (r = 0; r < 7; r++) {
            out[(size_t)r * stride + j] = v[r];
        }
        j++;
    }
}

traj_state traj_profile_state(const traj_profile *pr, double t)
{
    traj_state s;
    traj_profile_eval(pr, t, s.v);
    return s;
}
