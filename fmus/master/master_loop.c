/* The C stepping loop of cosim/run/native.py (see master_loop.h).
 *
 * One communication step from t_j = t0 + j h (j an integer, t computed as t0 + (double)j * h,
 * never accumulated, as the Python master does) to t_j+1, for the units in order (the step
 * h_j is h, the last one t_stop - t_j, so the run ends exactly at the stop time):
 *
 *   u_i   = the values of its sources: prev[c] (the outputs at t_j: Jacobi, delayed inputs)
 *           or next[c] (the outputs at t_j+1 of a unit already stepped: Gauss-Seidel direct)
 *   fmi2SetReal(u_i)            skipped when the unit has no inputs
 *   fmi2DoStep(t_j, h_j, fmi2True)
 *   fmi2GetReal(y_i) -> next    skipped when it has no outputs
 *
 * with next = the row of out for t_j+1, which starts as a copy of prev (the columns of units
 * not yet stepped keep their values at t_j, as the Python master's list(prev)). Then prev =
 * next. The values cross unchanged (double in, double out), so a run gives the results of
 * cosim.run.backend.SteppedBackend bit for bit.
 *
 * With rec_cols (a sweep's case, cosim/sweep/runner.py), next is the loop's own row of n_cols
 * and only the recorded columns go to out (column m of the row at out[m col_stride]: a
 * column-major record takes col_stride = its row count); the outputs of each step are then
 * checked finite there (isfinite), the first one that is not kept (nonfinite_step, its
 * row; nonfinite_col), since the record no longer holds them all. A row_hook then sees each
 * finished step's outputs (next) with its row: a sweep's metrics reduced as the loop goes
 * (metrics.c), so the case records none of their columns.
 *
 * A status above fmi2Warning ends the call at once: failed_unit, failed_call (which function),
 * failed_status and failed_time are set, completed counts the steps finished; the FMU's
 * message went to its logger. Nothing is allocated here; the caller owns every array. While a
 * unit is inside an FMI call, current names it and calls has been incremented, so another
 * thread can tell a hung FMU from a slow run without timing anything here.
 */
#include "master_loop.h"

#include <math.h>
#include <string.h>

static int failed(cosim_loop *loop, size_t i, int call, int status, double t)
{
    loop->failed_unit = (int)i;
    loop->failed_call = call;
    loop->failed_status = status;
    loop->failed_time = t;
    loop->current = -1;
    return -1;
}

int cosim_loop_advance(cosim_loop *loop, long long k, long long n, double h, double *out,
                       size_t row_stride)
{
    const size_t ncol = loop->n_cols;
    double *prev = loop->prev;
    long long j;
    size_t i, m;
    for (j = 0; j < n; j++) {
        const double t = loop->t0 + (double)(k + j) * h;
        const double hj = (k + j == loop->n_total - 1) ? loop->t_stop - t : h;
        double *row = out + (size_t)j * row_stride;
        double *next = loop->rec_cols != NULL ? loop->next : row;
        memcpy(next, prev, ncol * sizeof *next);
        for (i = 0; i < loop->n_units; i++) {
            const cosim_loop_unit *u = &loop->units[i];
            int status;
            loop->current = (int)i;
            if (u->n_in > 0) {
                for (m = 0; m < u->n_in; m++) {
                    const size_t c = u->in_src[m];
                    u->in_buf[m] = c < ncol ? prev[c] : next[c - ncol];
                }
                if (u->in_lin != NULL) {
                    for (m = 0; m < u->n_in; m++) {
                        const double f = u->in_lin[2 * m], o = u->in_lin[2 * m + 1];
                        if (f != 1.0 || o != 0.0) {
                            u->in_buf[m] = u->in_buf[m] * f + o;
                        }
                    }
                }
            }
            if (u->host_step != NULL) {
                loop->calls++;
                status = u->host_step(u->handle, t, hj, u->in_buf, next + u->out_col);
                if (status > 1) {
                    return failed(loop, i, COSIM_LOOP_DO_STEP, status, t);
                }
                continue;
            }
            if (u->n_in > 0) {
                loop->calls++;
                status = u->set_real(u->component, u->in_vr, u->n_in, u->in_buf);
                if (status > 1) {
                    return failed(loop, i, COSIM_LOOP_SET_REAL, status, t);
                }
            }
            loop->calls++;
            status = u->do_step(u->component, t, hj, 1);
            if (status > 1) {
                return failed(loop, i, COSIM_LOOP_DO_STEP, status, t);
            }
            if (u->n_out > 0) {
                loop->calls++;
                status = u->get_real(u->component, u->out_vr, u->n_out, next + u->out_col);
                if (status > 1) {
                    return failed(loop, i, COSIM_LOOP_GET_REAL, status, t);
                }
            }
        }
        loop->current = -1;
        if (loop->rec_cols != NULL) {
            int bad = 0;
            for (m = 0; m < loop->n_rec; m++) {
                row[m * loop->col_stride] = next[loop->rec_cols[m]];
            }
            for (m = 0; m < ncol; m++) { /* without a branch per value */
                bad |= !isfinite(next[m]);
            }
            if (bad && loop->nonfinite_step == 0) {
                for (m = 0; m < ncol && isfinite(next[m]); m++) {
                }
                loop->nonfinite_step = k + j + 1;
                loop->nonfinite_col = m;
            }
        }
        if (loop->row_hook != NULL) {
            loop->row_hook(loop->row_ctx, k + j + 1, next);
        }
        memcpy(prev, next, ncol * sizeof *prev);
        loop->completed = k + j + 1;
    }
    return 0;
}
