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
enum { TRAJ_SUP_MAX_MODES = 4 };
/* The shortest exact cancellation of n (1..TRAJ_SUP_MAX_MODES) undamped modes omegas[n]
 * (rad/s) for the member (base_gain, base_widths) planned at these limits: per mode one width
 * at a nearby multiple m of 2 pi/omega (floor - 1 .. ceil + 2 of width/(2 pi/omega), the other
 * widths re-optimised) or a ZV shaper (+pi/omega); the shortest option for one mode, the 4
 * shortest per mode combined (shared widths agreeing) for several. Options are tried in the
 * order of a lower bound on their duration and skipped once they cannot win. Returns 1 and
 * fills *gain, widths[boxes], choice[n] (the width index 1..boxes, or 0 for ZV) and
 * multiple[n]; 0 when n is out of range. */
int traj_suppress_exact(double distance, const double *bounds, double period, int boxes,
                        double base_gain, const double *base_widths, const double *omegas,
                        int n, double *gain, double *widths, int *choice, int *multiple);
/* a lower bound on the duration of every member with the widths fixed[j] > 0 prescribed
 * (INFINITY when the nesting rules them out) */
double traj_duration_lower_bound(double period, int boxes, const double *fixed);
/* cdef-end */

#endif
