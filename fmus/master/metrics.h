/* The summary metrics of a run (cosim/results.py: metrics) as streaming reductions over its
 * rows: one accumulator set per run, fed one row at a time (time, the row's values), in the
 * order of the rows. The same code serves a record read column by column after the run (one
 * call over its rows, cosim_metrics_rows) and the native loop as it steps (master_loop.c's
 * row hook, a sweep's case that records none of these columns), so both give the same
 * numbers bit for bit. Formulas and NaN semantics: metrics.c. */
#ifndef COSIM_METRICS_H
#define COSIM_METRICS_H

#include <stddef.h>

/* cdef-begin */
/* the metrics, in the summary's order: out[COSIM_METRIC_*] of cosim_metrics_finish, defined
 * where bit COSIM_METRIC_* of its result is set */
enum {
    COSIM_METRIC_TRACKING_RMS = 0,   /* tracking error RMS [m] */
    COSIM_METRIC_TRACKING_MAX = 1,   /* tracking error max [m] */
    COSIM_METRIC_FINAL_ERROR = 2,    /* tracking error of the last row [m] */
    COSIM_METRIC_MAX_TILT = 3,       /* [deg] */
    COSIM_METRIC_ROTOR_SPEED = 4,    /* max |rotor speed| [rad/s] */
    COSIM_METRIC_ROTOR_ACC = 5,      /* max |rotor acceleration| [rad/s^2] */
    COSIM_METRIC_MAX_CURRENT = 6,    /* max |current| [A] */
    COSIM_METRIC_RMS_CURRENT = 7,    /* [A] */
    COSIM_METRIC_ENERGY = 8,         /* electrical energy, last - first [J] */
    COSIM_METRIC_PEAK_POWER = 9,     /* [W] */
    COSIM_METRIC_MEAN_POWER = 10,    /* [W] */
    COSIM_METRIC_MAX_SWING = 11,     /* [deg] */
    COSIM_METRIC_REFERENCE_END = 12, /* the time the reference is at rest from [s] */
    COSIM_METRIC_RESIDUAL_SWING = 13, /* max |swing| from then on [deg] */
    COSIM_METRIC_COUNT = 14
};

typedef struct {
    /* the roles, as positions of a row's values (value c of a row at values[c * stride]):
     * n_pairs reference and flown signals (the tracking error, 0: none); n_ref reference
     * signals (when to tell the reference's last move, for the residual swing; 0: none);
     * n_tilt angles (0: none; 1: its magnitude is the tilt; >= 2: roll and pitch are the first
     * two); rotor speeds, currents, energy counters, powers, swing angles */
    size_t n_pairs, n_ref, n_tilt, n_rotor, n_current, n_energy, n_power, n_swing;
    const size_t *reference, *flown, *moving, *tilt, *rotor, *current, *energy, *power,
        *swing;
    /* n_rotor + n_ref + 2 n_energy values, scratch owned by the caller: the previous row's
     * rotor speeds and reference, the energy counters' first and last values */
    double *state;
    /* the row hook of the native loop (cosim_metrics_on_row): row j's time is times[j] */
    const double *times;
    /* the accumulators (cosim_metrics_reset) */
    long long rows;                   /* rows fed */
    long long end;                    /* the first row after the reference's last move */
    double t_last, t_end;             /* the last row's time, the time of row end */
    double err2_sum, err2_comp;       /* sum of the squared tracking errors (compensated) */
    double err2_max, err2_last;       /* their max, the last row's */
    double cos_min;                   /* min cos(roll) cos(pitch), clipped to [-1, 1] */
    double tilt_max;                  /* max |tilt| (one tilt signal) */
    double rotor_max, rotor_acc_max;
    double current_max, current2_sum, current2_comp;
    double power_max, power_sum, power_comp;
    double swing_max, residual_max;
} cosim_metrics;

/* Every accumulator to its start (no rows); the roles and arrays are kept. */
void cosim_metrics_reset(cosim_metrics *m);
/* One row: its time t [s] and its values (value c at values[c * stride]). */
void cosim_metrics_row(cosim_metrics *m, double t, const double *values, size_t stride);
/* n rows of a record: row r's time at times[r * time_stride], its value c at
 * values[r * row_stride + c * col_stride] (strides in doubles). */
void cosim_metrics_rows(cosim_metrics *m, const double *times, size_t time_stride,
                        const double *values, size_t row_stride, size_t col_stride, size_t n);
/* The native loop's row hook (master_loop.h): row j of the run, its values at stride 1, its
 * time m->times[j]. */
void cosim_metrics_on_row(void *m, long long row, const double *values);
/* The metrics of the rows fed into out[COSIM_METRIC_COUNT]; returns the mask of those
 * defined (bit k: out[k]; the others are NaN). */
unsigned int cosim_metrics_finish(const cosim_metrics *m, double *out);
/* cdef-end */

#endif
