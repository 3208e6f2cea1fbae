/* The smooth family's members with prescribed box widths (vibration suppression): the
 * lexicographic rule of fmus/trajectory/windows.c with some widths fixed. Equations:
 * suppress.c. */
#ifndef COSIM_TRAJECTORY_SUPPRESS_H
#define COSIM_TRAJECTORY_SUPPRESS_H

/* cdef-begin */
/* The time-optimal member of `boxes` (2..4) boxes for |distance| at period P whose widths
 * fixed[j] > 0 are prescribed (fixed[j] <= 0: free); bounds[6] = velocity .. pop limits,
 * INFINITY when absent. Returns 1 and fills *gain, widths[boxes] when such a member exists
 * within the limits, 0 otherwise (widths left unchanged). */
int traj_windows_with_fixed(double distance, const double *bounds, double period, int boxes,
                            const double *fixed, double *gain, double *widths);
/* n problems at once (same limits, period and boxes): fixed[n * boxes] row-major ->
 * ok[n], gain[n], widths[n * boxes] */
void traj_windows_with_fixed_many(size_t n, double distance, const double *bounds,
                                  double period, int boxes, const double *fixed, int *ok,
                                  double *gain, double *widths);
/* cdef-end */

#endif
