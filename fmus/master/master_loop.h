/* A fixed-step co-simulation loop in C over instantiated and initialised FMI 2.0
 * co-simulation FMUs: the host gives each FMU's fmi2Component and its fmi2SetReal, fmi2DoStep
 * and fmi2GetReal, the value references of its inputs and outputs and the columns its inputs
 * come from; cosim_loop_advance then steps n communication steps and writes every output of
 * every step into the caller's rows. The scheme, the order of the calls and the values passed
 * are those of the Python master (cosim/run/backend.py), so the results are the same bit for
 * bit. Details: master_loop.c. */
#ifndef COSIM_MASTER_LOOP_H
#define COSIM_MASTER_LOOP_H

#include <stddef.h>

/* cdef-begin */
/* the FMI 2.0 functions the loop calls (fmi2Component = void *, fmi2ValueReference =
 * unsigned int, fmi2Real = double, fmi2Boolean and fmi2Status = int) */
typedef int (*cosim_fmi2_set_real)(void *c, const unsigned int *vr, size_t nvr,
                                   const double *value);
typedef int (*cosim_fmi2_get_real)(void *c, const unsigned int *vr, size_t nvr, double *value);
typedef int (*cosim_fmi2_do_step)(void *c, double t, double h, int no_set_prior);

/* the FMI call a failure happened in */
enum { COSIM_LOOP_SET_REAL = 1, COSIM_LOOP_DO_STEP = 2, COSIM_LOOP_GET_REAL = 3 };

typedef struct {
    void *component;             /* the fmi2Component */
    cosim_fmi2_set_real set_real;
    cosim_fmi2_do_step do_step;
    cosim_fmi2_get_real get_real;
    size_t n_in, n_out;
    const unsigned int *in_vr;   /* n_in value references of the inputs */
    const unsigned int *out_vr;  /* n_out value references of the outputs */
    /* per input, where its value comes from: a column c < n_cols is that output at t_k (a
     * Jacobi or delayed input), n_cols + c the output at t_k+1 of a unit stepped before this
     * one in the same step (a Gauss-Seidel direct input) */
    const size_t *in_src;
    /* NULL, or per input (factor, offset): the input is factor * value + offset (a linear
     * transformation of the connection; 1, 0 for an input without one) */
    const double *in_lin;
    double *in_buf;              /* n_in values, scratch */
    size_t out_col;              /* the column of its first output */
    /* NULL, or a unit the host steps itself (cosim/run/native.py: an FMU that is not FMI 2.0
     * co-simulation with Real signals only): set the inputs in, step from t by h, write the
     * outputs to out, in one call; returns a status as fmi2DoStep does (above 1: the loop
     * ends as after a failed fmi2DoStep); component, set_real, do_step, get_real unused */
    int (*host_step)(void *handle, double t, double h, const double *in, double *out);
    void *handle;
} cosim_loop_unit;

typedef struct {
    size_t n_units;
    cosim_loop_unit *units;      /* in stepping order (Gauss-Seidel: level by level) */
    size_t n_cols;               /* outputs of all units together */
    double *prev;                /* n_cols: the outputs at t_k (the caller sets them first) */
    /* the clock: t_j = t0 + j h; the step from t_{n_total - 1} ends exactly at t_stop
     * (n_total = 0: no last step is clamped) */
    double t0, t_stop;
    long long n_total;
    /* progress, for a watchdog in another thread (written here, read there) */
    volatile long long completed; /* steps done in total */
    volatile long long calls;     /* FMI calls begun in total */
    volatile int current;         /* the unit inside an FMI call, or -1 */
    /* NULL: every output of a step is written to its row of out (column c at out[c]). Else
     * the step's outputs are made in next (n_cols, owned by the caller) and only the n_rec
     * columns rec_cols[r] are written to the row, at out[r * col_stride] (a record of the
     * columns a sweep's metrics and signals read, cosim/sweep/runner.py); every output of
     * every step is then checked finite, the first that is not kept in nonfinite_step (the
     * step's row, 1-based as the record's rows; 0: none) and nonfinite_col */
    const size_t *rec_cols;
    size_t n_rec, col_stride;
    double *next;
    long long nonfinite_step;
    size_t nonfinite_col;
    /* NULL, or called after each step with the step's row j (1-based, as the record's rows)
     * and its n_cols outputs (a sweep's metrics as the loop goes: metrics.h's
     * cosim_metrics_on_row, row_ctx its cosim_metrics) */
    void (*row_hook)(void *ctx, long long row, const double *values);
    void *row_ctx;
    /* the failure that ended cosim_loop_advance (when it returned -1) */
    int failed_unit, failed_call, failed_status;
    double failed_time;           /* t_k of the failed step [s] */
} cosim_loop;

/* Steps k .. k+n-1 (t_j = t0 + j h): for each unit in order, fmi2SetReal of its inputs,
 * fmi2DoStep(t_j, h_j, fmi2True) (h_j = h, the last step t_stop - t_j), fmi2GetReal of its
 * outputs into row j - k of out (rows row_stride doubles apart; with rec_cols, into next and
 * the recorded columns copied to the row), row_hook called; prev then becomes those outputs.
 * Returns 0, or -1 after the first call whose status is above fmi2Warning (failed_* say
 * which; completed counts the steps finished). */
int cosim_loop_advance(cosim_loop *loop, long long k, long long n, double h, double *out,
                       size_t row_stride);
/* cdef-end */

#endif
