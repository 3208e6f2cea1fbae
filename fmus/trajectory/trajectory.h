/* Closed-form evaluation of the smooth trajectory family (sinusoidal pop, smooth crackle) and
 * the multi-axis pieces a mission is made of. Equations: cascade.c and motion.c. */
#ifndef COSIM_TRAJECTORY_H
#define COSIM_TRAJECTORY_H

#include "../common/cosim_model.h"

/* cdef-begin */
enum { TRAJ_MAX_BOXES = 4, TRAJ_MAX_SEGMENTS = 32, TRAJ_MAX_AXES = 8 };
enum { TRAJ_MAX_SHAPERS = 4, TRAJ_MAX_IMPULSES = 3 };
enum { TRAJ_HOLD = 0, TRAJ_LINE = 1 };

/* One rest-to-rest profile of the family: period P, gain G, k = 2..4 box widths. */
typedef struct {
    double distance;      /* signed displacement */
    double period, gain;
    double widths[4];
    int boxes;            /* k: the pulse G(1 - cos 2 pi t/P) is derivative k + 1 */
    double duration;      /* P + w_1 + ... + w_k */
    double direction;     /* +1, or -1 for a negative distance (the profile is mirrored) */
    int n_seg;            /* 2 * 2^k segments: each pulse, then the gap to the next */
    double seg_start[32];
    double seg_sg[32];    /* +-G inside a pulse, 0 in a gap */
    double states[32][5]; /* orders 0..k at each segment start, exact (nested windows) */
    double w, iw, iw2, iw3, iw4, iw5; /* 2 pi/P and powers of its inverse */
} traj_profile;

/* A piece of a multi-axis motion: a hold at `start`, or the line start + direction s(t).
 * A line's s may be its profile convolved with impulse trains (input shapers, innermost
 * first): s(t) = sum_i a_i s_inner(t - t_i). */
typedef struct {
    int kind;                 /* TRAJ_HOLD or TRAJ_LINE */
    double duration;          /* [s] */
    double start[8];          /* per axis */
    double end[8];            /* per axis (the hold's point, the line's end point) */
    double direction[8];      /* (end - start)/distance of the profile (lines) */
    const traj_profile *profile; /* lines only; owned by the caller */
    int n_shapers;            /* 0 = the profile itself */
    int n_impulses[4];
    double shaper_amp[4][3];  /* amplitudes a_i of each shaper */
    double shaper_time[4][3]; /* times t_i [s] (0 first, not decreasing) */
} traj_segment;

typedef struct {
    int n_axes, n_segments;
    const traj_segment *segments; /* owned by the caller */
    const double *offsets;        /* n_segments + 1 start times (cumulative), caller's */
    double duration;
} traj_motion;

/* Position .. pop at one time, or every column of up to TRAJ_MAX_AXES axes, returned by
 * value: the caller's copy, so any number of threads may evaluate one profile at once. */
typedef struct {
    double v[7];
} traj_state;
typedef struct {
    double v[56]; /* 7 TRAJ_MAX_AXES */
} traj_columns;

/* A member of the family is checked before use: 2..4 widths, period, gain and widths finite
 * and > 0, the nesting w_i >= P + w_0 + ... + w_{i-1} (to a relative TRAJ_MEMBER_RTOL), every
 * peak and the duration finite (traj_check_windows), and |distance| = G P w_0 ... w_{k-1} (to
 * the same relative tolerance; traj_check_member). 0, or -1 with one line in msg. */
int traj_check_windows(double period, double gain, const double *widths, int boxes, char *msg,
                       size_t len);
int traj_check_member(double distance, double period, double gain, const double *widths,
                      int boxes, char *msg, size_t len);
int traj_profile_init(traj_profile *pr, double distance, double period, double gain,
                      const double *widths, int boxes, char *msg, size_t len);
/* position .. pop at one time (out[7]) */
void traj_profile_eval(const traj_profile *pr, double t, double *out);
traj_state traj_profile_state(const traj_profile *pr, double t);
/* position .. pop at n times: row r (order r) at out + r * stride */
void traj_profile_eval_many(const traj_profile *pr, const double *t, size_t n, double *out,
                            size_t stride);
/* the exact maxima of |derivative| of a member, by order: out[7] (out[0] = G P w_1 ... w_k) */
void traj_peaks(double period, double gain, const double *widths, int boxes, double *out);
/* start times and signs of the 2^k pulses (ascending) */
void traj_pulse_starts(const double *widths, int boxes, double *starts, double *signs);
/* orders 0..k at time t through the nested windows (out[k + 1]) */
void traj_nested_state(double gain, double period, const double *widths, int boxes, double t,
                       double *out);

/* the line start + direction s(t) of the derivatives s7[7] of its profile: out[7 n_axes],
 * axis-major (x, vx, ..., px, y, ...) */
void traj_line_columns(const traj_segment *seg, int n_axes, const double *s7, double *out);
/* the same at n times: s row r at s + r * s_stride; out (order r, axis a, sample j) at
 * out[(r * n_axes + a) * out_stride + j] */
void traj_line_apply(const traj_segment *seg, int n_axes, const double *s, size_t s_stride,
                     size_t n, double *out, size_t out_stride);
/* one segment on its own (a line evaluates its profile, a hold stays at its point) */
void traj_segment_columns(const traj_segment *seg, int n_axes, double t, double *out);
traj_columns traj_segment_columns_at(const traj_segment *seg, int n_axes, double t);
void traj_segment_eval_many(const traj_segment *seg, int n_axes, const double *t, size_t n,
                            double *out, size_t out_stride);
/* offsets[n_segments + 1] are filled in; the segments must chain (checked by the caller) */
int traj_motion_init(traj_motion *m, int n_axes, int n_segments, const traj_segment *segments,
                     double *offsets, char *msg, size_t len);
/* every derivative of every axis at one time: out[7 n_axes], axis-major */
void traj_motion_columns(const traj_motion *m, double t, double *out);
traj_columns traj_motion_columns_at(const traj_motion *m, double t);
/* at n times: out[(order * n_axes + axis) * n + i] */
void traj_motion_eval_many(const traj_motion *m, const double *t, size_t n, double *out);

/* the time-optimal widths at a fixed period P (four boxes, fmus/trajectory/windows.c);
 * bounds[6] = velocity .. pop limits, INFINITY when absent */
double traj_gain_cap(const double *bounds, double period, int boxes);
double traj_shifted_root(double b, double c, int n);
double traj_quadratic_root(double b, double c);
void traj_optimal_windows(double distance, const double *bounds, double period, double *gain,
                          double *widths);
/* n plans at once: distance[n], bounds[6 n] (row i = plan i's six limits), period[n] ->
 * gain[n], widths[4 n] (row i = plan i's four widths); each as traj_optimal_windows */
void traj_optimal_windows_many(size_t n, const double *distance, const double *bounds,
                               const double *period, double *gain, double *widths);
/* the same rule for boxes = 2..4 (4: traj_optimal_windows itself); widths[boxes] */
void traj_optimal_windows_k(double distance, const double *bounds, double period, int boxes,
                            double *gain, double *widths);
/* the duration P + w_1 + ... + w_k of traj_optimal_windows_k (inf for a period out of range);
 * traj_optimal_duration: four boxes */
double traj_optimal_duration_k(double distance, const double *bounds, double period, int boxes);
double traj_optimal_duration(double distance, const double *bounds, double period);
/* the period of the shortest duration (needs a limit on the pulse's order k + 1 or above:
 * crackle or pop for four boxes; NaN otherwise) */
double traj_free_period(double distance, const double *bounds, int boxes);
/* the multiple n settling_time (n >= 1 an integer) of the shortest duration */
double traj_best_multiple(double distance, const double *bounds, int boxes, double settling_time);
/* the member lasting `target` (>= the minimum) at `period`, the velocity limit lowered:
 * gain, widths[boxes]; 0, or -1 when target is below the minimum duration */
int traj_fit_duration(double distance, const double *bounds, double period, int boxes,
                      double target, double *gain, double *widths);

/* One rest-to-rest plan in one call (fmus/trajectory/windows.c, traj_plan_member): what
 * cosim.trajectory.smooth.plan returns without vibration suppression, and what the public
 * library (fmus/trajectory/include/cosim_trajectory.h) plans with. Status codes: */
enum { TRAJ_OK = 0, TRAJ_EDISTANCE = -1, TRAJ_ELIMITS = -2, TRAJ_EPERIOD = -3,
       TRAJ_ENOPERIOD = -4, TRAJ_EDURATION = -5, TRAJ_ERANGE = -6, TRAJ_EBOXES = -7,
       TRAJ_EAXES = -8, TRAJ_ESTATE = -9 };
typedef struct {
    int status;           /* TRAJ_OK or a TRAJ_E* code */
    int boxes;
    double distance;      /* signed */
    double period, gain;
    double widths[4];     /* widths[boxes..3] = 0 */
    double duration;      /* period + (w_1 + ... + w_k), summed as Windows.duration */
} traj_member;
/* period > 0: fixed; else settling_time > 0: its best multiple; else free. target > 0: that
 * duration (0: the minimum). 0, or -1 (out->status, one line in msg if not NULL) */
int traj_plan_member(traj_member *out, double distance, const double *bounds, int boxes,
                     double period, double settling_time, double target, char *msg,
                     size_t len);
/* the same with the six bounds as numbers, into out[7] = period, gain, widths[4], duration;
 * returns the status (no message: the Python binding's one call) */
int traj_plan_member_into(double *out, double distance, double velocity, double acceleration,
                          double jerk, double snap, double crackle, double pop, int boxes,
                          double period, double settling_time, double target);

/* A plan the trajectory FMU plays (fmus/trajectory/plan.c): one segment evaluated on its own,
 * or a sequence; its storage comes from a cosim_alloc. */
typedef struct {
    int n_axes;
    char axes[8][16];
    int sequence;             /* 1 = a sequence (traj_motion), 0 = one segment alone */
    int n_segments;
    traj_segment *segments;
    traj_profile *profiles;
    double *offsets;
    traj_motion motion;
    double duration;
    void *storage;            /* the one block of segments, profiles and offsets */
} traj_plan;

int traj_plan_parse(traj_plan *plan, const char *text, const cosim_alloc *mem, char *msg,
                    size_t len);
int traj_plan_cube(traj_plan *plan, double scale, const cosim_alloc *mem, char *msg,
                   size_t len);
int traj_plan_point_to_point(traj_plan *plan, const double *start, const double *distance,
                             const double (*axis_bounds)[6], const double *path_bounds,
                             double period, const cosim_alloc *mem, char *msg, size_t len);
void traj_plan_free(traj_plan *plan, const cosim_alloc *mem);
/* the reference length and the limits bound[6] on s(t) of a straight line by d[n_axes]
 * (path_axes: the bit mask of the axes whose norm is the path; plan.c) */
int traj_line_bounds(int n_axes, const double *d, const double (*axis_bounds)[6],
                     const double *path_bounds, unsigned path_axes, double *reference,
                     double *bound, char *msg, size_t len);
/* every derivative of every plan axis at one time: out[7 n_axes], axis-major */
void traj_plan_columns(const traj_plan *plan, double t, double *out);
/* Planning from any state (fmus/trajectory/from_state.c): a member of the family from a
 * start state (position .. pop) to a target position and velocity, every higher derivative
 * zero at the end. A brake (crackle .. acceleration to zero, the family's own pulses) then a
 * velocity-boundary profile (v0 -> cruise vc -> v1, the exact displacement); at rest at both
 * ends the rest-to-rest member itself (traj_optimal_windows: the plan, bit for bit). */
enum { TRAJ_FROM_MAX_PIECES = 64 };
/* crackle(tau) = alpha + beta (1 - cos w tau) + gamma sin w tau on [0, duration); x[5] =
 * position .. snap at the piece's start (time `start`) */
typedef struct {
    double start, duration;
    double x[5];
    double alpha, beta, gamma, w;
} traj_from_piece;
typedef struct {
    int n_pieces;
    traj_from_piece pieces[64];
    int rest;               /* 1: the rest-to-rest member `profile`, shifted by `offset` */
    traj_profile profile;
    double offset;
    double period, duration;
    double brake_duration;  /* [s] the brake part */
    double cruise_velocity; /* vc of the velocity-boundary part */
    double end[7];          /* position .. pop at the end (after it: moving at end[1]) */
    /* 1: searched by traj_plan_from_deferred, its pieces not built yet (every field above but
     * pieces[] and profile set as the built plan's); traj_from_complete builds it */
    int pending;
    int variant;            /* the brake variant kept */
    double request[24];     /* start[7], target[2], bounds[6], duration (signed), the search's
                               io[8] */
} traj_from_plan;
/* start[7] = position .. pop; target[2] = position, velocity; bounds[6] = |velocity| ..
 * |pop| limits (INFINITY = unbounded); period P > 0; duration 0 = the shortest, else the
 * exact duration (>= the shortest). 0, or -1 with one line in msg. No allocation, no
 * globals: the caller owns the plan. */
int traj_plan_from(const double *start, const double *target, const double *bounds,
                   double period, double duration, traj_from_plan *plan, char *msg,
                   size_t len);
/* traj_plan_from without building the pieces (as plan() defers its segment states): the
 * same search, the same duration, brake_duration, cruise_velocity, n_pieces, rest and end
 * (bit for bit), plan->pending = 1; traj_from_complete(plan, out) then builds the plan that
 * traj_plan_from returns (out may be plan itself). A pending plan is not evaluated. */
int traj_plan_from_deferred(const double *start, const double *target, const double *bounds,
                            double period, double duration, traj_from_plan *plan, char *msg,
                            size_t len);
int traj_from_complete(const traj_from_plan *plan, traj_from_plan *out, char *msg, size_t len);
/* the same with every number as an argument (start position .. pop, target position and
 * velocity, velocity .. pop limits): the Python binding's one call, no arrays to convert;
 * msg may be NULL (no message formatted) */
int traj_plan_from_deferred_values(double position, double velocity, double acceleration,
                                   double jerk, double snap, double crackle, double pop,
                                   double target_position, double target_velocity,
                                   double velocity_limit, double acceleration_limit,
                                   double jerk_limit, double snap_limit, double crackle_limit,
                                   double pop_limit, double period, double duration,
                                   traj_from_plan *plan, char *msg, size_t len);
/* position .. pop at t (out[7]); t <= 0: the start state; t >= duration: the end state */
void traj_from_eval(const traj_from_plan *plan, double t, double *out);
traj_state traj_from_state_at(const traj_from_plan *plan, double t);
/* at n times: row r (order r) at out + r * stride */
void traj_from_eval_many(const traj_from_plan *plan, const double *t, size_t n, double *out,
                         size_t stride);
/* max |derivative| of orders 1..6 over the plan: peaks[0..5] */
void traj_from_peaks(const traj_from_plan *plan, double *peaks);
/* N axes (1..TRAJ_FROM_MAX_AXES) from start[7 i ..] to target[2 i ..] within
 * bounds[6 i ..], at one period, all arriving together: each alone, then every moving axis
 * planned to last the slowest one's duration exactly or, where this construction cannot last
 * that long, every axis the least common duration above it (docs/planner.md, "Several
 * axes"); duration > 0: exactly that long (>= the slowest's minimum), else refused.
 * plans[a] (n_axes pointers) out; 0, or -1 with one line in msg and the axis at fault in
 * *bad_axis (-1: none in particular). */
enum { TRAJ_FROM_MAX_AXES = 8 };
int traj_plan_from_axes(int n_axes, const double *start, const double *target,
                        const double *bounds, double period, double duration,
                        traj_from_plan *const *plans, int *bad_axis, char *msg, size_t len);
/* the replan at t0 of `motion` (a four-box member planned within `bounds`): traj_plan_from
 * from its state at t0 (its period), or, when shorter (or the replan is refused), finishing
 * it and planning from rest at its end: never slower than that, never refused; duration > 0:
 * traj_plan_from alone */
int traj_plan_from_motion(const traj_profile *motion, double t0, const double *target,
                          const double *bounds, double duration, traj_from_plan *plan,
                          char *msg, size_t len);
/* cdef-end */

/* the relative tolerance of the nesting and distance checks (traj_check_member): the widths
 * of cosim/trajectory/windows.py's bisection (windows_with_fixed) meet their constraints to
 * 1e-9 */
#define TRAJ_MEMBER_RTOL 1e-9

#endif
