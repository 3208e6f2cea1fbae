/* The summary metrics of a run as streaming reductions (see metrics.h). Row r of n rows has
 * the time t_r [s] and the values of the roles; with the roles of cosim/spec/scenario.py:
 *
 *   tracking error   e_r^2 = sum_i (flown_i - reference_i)^2   (the pairs in order)
 *                    RMS = sqrt(sum_r e_r^2 / n), max_r e_r = sqrt(max_r e_r^2) (sqrt, correctly
 *                    rounded, keeps the order), final e_{n-1}
 *   tilt             two angles: max_r acos(clip(cos(roll_r) cos(pitch_r), -1, 1))
 *                    = acos(min_r clip(...)) (acos decreases), one angle: max_r |angle_r|;
 *                    in degrees (x 180/pi, numpy's degrees)
 *   rotor speed      max_{r,i} |w_i,r|; acceleration (n > 1)
 *                    max_{r>0,i} |(w_i,r - w_i,r-1) / (t_r - t_r-1)|
 *                    = max_i |w_i,r - w_i,r-1| / (t_r - t_r-1) when t_r - t_r-1 > 0 (a
 *                    correctly rounded division by the same positive number keeps the
 *                    order), else per rotor
 *   current          max_{r,i} |I_i,r|; RMS = sqrt(sum_r (sum_i I_i,r^2) / n / n_current)
 *   energy           sum_i (E_i,n-1 - E_i,0)                         (counters in order)
 *   power            P_r = sum_i P_i,r (in order); max_r P_r, mean sum_r P_r / n
 *   swing            max_{r,i} |s_i,r| [deg]; with a reference: end = 1 + the last row r
 *                    where some |reference_j,r - reference_j,r-1| > 1e-12 (0 when none);
 *                    when end < n - 1, t_end and max_{r>=end,i} |s_i,r| [deg]
 *
 * The sums over the rows are compensated (Neumaier: the running sum is the plain one, its
 * rounding errors summed apart and added at the end when the sum is finite), so the mean of
 * 34 000 rows is as good as a pairwise sum. Every max propagates NaN, as numpy's: a NaN
 * anywhere in what a metric reads makes it NaN. n = 0 defines nothing, n = 1 no
 * acceleration. Every operation is IEEE double with -ffp-contract=off, so the same rows fed
 * in the same order give the same bits, whoever feeds them. */
#include "metrics.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

#define DEG_PER_RAD (180.0 / 3.14159265358979323846) /* numpy's degrees: x * (180 / pi) */
#define MOVE 1e-12 /* a reference step above this moves [the reference's unit] */
#define EPS 2.220446049250313e-16 /* DBL_EPSILON, 2^-52 */

/* max(m, v), NaN once either is (numpy's max) */
static double nan_max(double m, double v) { return (v > m || v != v) ? v : m; }

static double nan_min(double m, double v) { return (v < m || v != v) ? v : m; }

/* Neumaier's compensated sum: s the plain sum, c its rounding errors */
static void add(double *s, double *c, double x)
{
    const double t = *s + x;
    if (fabs(*s) >= fabs(x)) {
        *c += (*s - t) + x;
    } else {
        *c += (x - t) + *s;
    }
    *s = t;
}

static double total(double s, double c) { return isfinite(s) ? s + c : s; }

/* |x| as its bits: for non-negative doubles (and NaN once fabs cleared its sign) the IEEE
 * patterns order as unsigned integers, every NaN above +inf, so their integer max is numpy's
 * max of the magnitudes, NaN first, without a branch (a row's signals combined so) */
static uint64_t mag_bits(double x)
{
    uint64_t b;
    x = fabs(x);
    memcpy(&b, &x, sizeof b);
    return b;
}

static double from_bits(uint64_t b)
{
    double x;
    memcpy(&x, &b, sizeof x);
    return x;
}

static uint64_t max_bits(uint64_t a, uint64_t b) { return a > b ? a : b; }

void cosim_metrics_reset(cosim_metrics *m)
{
    m->rows = 0;
    m->end = 0;
    m->t_last = m->t_end = 0.0;
    m->err2_sum = m->err2_comp = 0.0;
    m->err2_max = m->tilt_max = m->rotor_max = m->rotor_acc_max = -INFINITY;
    m->current_max = m->power_max = m->swing_max = m->residual_max = -INFINITY;
    m->err2_last = NAN;
    m->cos_min = INFINITY;
    m->current2_sum = m->current2_comp = 0.0;
    m->power_sum = m->power_comp = 0.0;
}

void cosim_metrics_row(cosim_metrics *m, double t, const double *v, size_t stride)
{
    double *prev_rotor = m->state, *prev_ref = m->state + m->n_rotor;
    double *first_energy = prev_ref + m->n_ref, *last_energy = first_energy + m->n_energy;
    const int later = m->rows > 0;
    size_t i;
#define VAL(list, k) v[(list)[k] * stride]
    if (m->n_pairs > 0) { /* e_r^2: the error's square root taken at the end only */
        double s = 0.0;
        for (i = 0; i < m->n_pairs; i++) {
            const double d = VAL(m->flown, i) - VAL(m->reference, i);
            s += d * d;
        }
        add(&m->err2_sum, &m->err2_comp, s);
        m->err2_max = nan_max(m->err2_max, s);
        m->err2_last = s;
    }
    if (m->n_tilt >= 2) {
        const double roll = VAL(m->tilt, 0), pitch = VAL(m->tilt, 1);
        /* cos x >= 1 - x^2/2 for every x, so cos(roll) cos(pitch) >= lb = a b when both
         * factors a, b are positive. In doubles (values <= 1: cos within an ulp, <= eps/2;
         * a and b within eps of theirs; each product's rounding <= eps/2) the computed
         * product is above the computed lb - 6 eps, so a row with lb - 8 eps > cos_min cannot
         * lower the min: its cosines are skipped (most rows: the tilt below its running max)
         * and the result is the same bits. NaN or infinite angles fail the test and are
         * computed. */
        const double a = 1.0 - 0.5 * roll * roll, b = 1.0 - 0.5 * pitch * pitch;
        if (!(a > 0.0 && b > 0.0 && a * b - 8.0 * EPS > m->cos_min)) {
            double c = cos(roll) * cos(pitch);
            c = c > 1.0 ? 1.0 : (c < -1.0 ? -1.0 : c); /* NaN stays NaN */
            m->cos_min = nan_min(m->cos_min, c);
        }
    } else if (m->n_tilt == 1) {
        m->tilt_max = nan_max(m->tilt_max, fabs(VAL(m->tilt, 0)));
    }
    if (m->n_rotor > 0) {
        const double dt = t - m->t_last;
        uint64_t speed = 0, step = 0;
        double acc = -INFINITY;
        for (i = 0; i < m->n_rotor; i++) {
            const double w = VAL(m->rotor, i);
            speed = max_bits(speed, mag_bits(w));
            if (later) {
                const double d = w - prev_rotor[i];
                step = max_bits(step, mag_bits(d));
                if (!(dt > 0.0)) {
                    acc = nan_max(acc, fabs(d / dt));
                }
            }
            prev_rotor[i] = w;
        }
        m->rotor_max = nan_max(m->rotor_max, from_bits(speed));
        if (later) {
            m->rotor_acc_max = nan_max(m->rotor_acc_max, dt > 0.0 ? from_bits(step) / dt : acc);
        }
    }
    if (m->n_current > 0) {
        uint64_t peak = 0;
        double sq = 0.0;
        for (i = 0; i < m->n_current; i++) {
            const double c = VAL(m->current, i);
            peak = max_bits(peak, mag_bits(c));
            sq += c * c;
        }
        m->current_max = nan_max(m->current_max, from_bits(peak));
        add(&m->current2_sum, &m->current2_comp, sq); /* the row's squares, then the rows */
    }
    for (i = 0; i < m->n_energy; i++) {
        last_energy[i] = VAL(m->energy, i);
        if (!later) {
            first_energy[i] = last_energy[i];
        }
    }
    if (m->n_power > 0) {
        double p = 0.0;
        for (i = 0; i < m->n_power; i++) {
            p += VAL(m->power, i);
        }
        m->power_max = nan_max(m->power_max, p);
        add(&m->power_sum, &m->power_comp, p);
    }
    if (m->n_swing > 0) {
        uint64_t bits = 0;
        double s;
        int moved = 0;
        for (i = 0; i < m->n_swing; i++) {
            bits = max_bits(bits, mag_bits(VAL(m->swing, i)));
        }
        s = from_bits(bits);
        m->swing_max = nan_max(m->swing_max, s);
        for (i = 0; i < m->n_ref; i++) {
            const double r = VAL(m->moving, i);
            moved |= later && fabs(r - prev_ref[i]) > MOVE;
            prev_ref[i] = r;
        }
        if (moved) { /* the residual starts after this row */
            m->end = m->rows + 1;
            m->residual_max = -INFINITY;
        } else {
            if (m->rows == m->end) {
                m->t_end = t;
            }
            m->residual_max = nan_max(m->residual_max, s);
        }
    }
#undef VAL
    m->t_last = t;
    m->rows++;
}

void cosim_metrics_rows(cosim_metrics *m, const double *times, size_t time_stride,
                        const double *values, size_t row_stride, size_t col_stride, size_t n)
{
    size_t r;
    for (r = 0; r < n; r++) {
        cosim_metrics_row(m, times[r * time_stride], values + r * row_stride, col_stride);
    }
}

void cosim_metrics_on_row(void *m, long long row, const double *values)
{
    cosim_metrics *acc = m;
    cosim_metrics_row(acc, acc->times[row], values, 1);
}

unsigned int cosim_metrics_finish(const cosim_metrics *m, double *out)
{
    const double n = (double)m->rows;
    const double *first_energy = m->state + m->n_rotor + m->n_ref;
    const double *last_energy = first_energy + m->n_energy;
    unsigned int mask = 0;
    size_t i;
    for (i = 0; i < COSIM_METRIC_COUNT; i++) {
        out[i] = NAN;
    }
    if (m->rows == 0) {
        return 0;
    }
#define SET(k, x) (out[k] = (x), mask |= 1u << (k))
    if (m->n_pairs > 0) {
        SET(COSIM_METRIC_TRACKING_RMS, sqrt(total(m->err2_sum, m->err2_comp) / n));
        SET(COSIM_METRIC_TRACKING_MAX, sqrt(m->err2_max));
        SET(COSIM_METRIC_FINAL_ERROR, sqrt(m->err2_last));
    }
    if (m->n_tilt >= 2) {
        SET(COSIM_METRIC_MAX_TILT, acos(m->cos_min) * DEG_PER_RAD);
    } else if (m->n_tilt == 1) {
        SET(COSIM_METRIC_MAX_TILT, m->tilt_max * DEG_PER_RAD);
    }
    if (m->n_rotor > 0 && m->rows > 1) {
        SET(COSIM_METRIC_ROTOR_SPEED, m->rotor_max);
        SET(COSIM_METRIC_ROTOR_ACC, m->rotor_acc_max);
    }
    if (m->n_current > 0) {
        SET(COSIM_METRIC_MAX_CURRENT, m->current_max);
        SET(COSIM_METRIC_RMS_CURRENT,
            sqrt(total(m->current2_sum, m->current2_comp) / n / (double)m->n_current));
    }
    if (m->n_energy > 0) {
        double e = 0.0;
        for (i = 0; i < m->n_energy; i++) {
            e += last_energy[i] - first_energy[i];
        }
        SET(COSIM_METRIC_ENERGY, e);
    }
    if (m->n_power > 0) {
        SET(COSIM_METRIC_PEAK_POWER, m->power_max);
        SET(COSIM_METRIC_MEAN_POWER, total(m->power_sum, m->power_comp) / n);
    }
    if (m->n_swing > 0) {
        SET(COSIM_METRIC_MAX_SWING, m->swing_max * DEG_PER_RAD);
        if (m->n_ref > 0 && m->end < m->rows - 1) {
            SET(COSIM_METRIC_REFERENCE_END, m->t_end);
            SET(COSIM_METRIC_RESIDUAL_SWING, m->residual_max * DEG_PER_RAD);
        }
    }
#undef SET
    return mask;
}
