/* cosim_trajectory.h: the public C interface of the smooth-trajectory planner and evaluator.
 *
 * The planner of the paper's family (sinusoidal pop, smooth crackle; docs/planner.md): a
 * rest-to-rest move of a given distance, time-optimal within limits on |velocity| .. |pop|,
 * and its closed-form evaluation (position .. pop at any time, no numerical integration, no
 * end-position error). The same C code as the Python API (cosim.trajectory.plan) and the
 * trajectory FMU, so the numbers are the same bit for bit.
 *
 * Link with -lcosim_trajectory (-lm): `pkg-config --cflags --libs cosim-trajectory`, or in
 * CMake `find_package(CosimTrajectory)` and the target CosimTrajectory::cosim_trajectory
 * (CosimTrajectory::cosim_trajectory_static for the static library). `python -m cosim.capi`
 * prints where the installed package keeps them (docs/planner.md, "From C and C++").
 *
 * Conventions
 * - Units: seconds, and the axis's unit (m, rad) per power of seconds.
 * - Limits: INFINITY (math.h) = unbounded; every limit must be > 0.
 * - Every function returns CTRAJ_OK (0) or a negative ctraj_status; a failing plan writes one
 *   line naming the parameter and its accepted range into msg (when msg is not NULL; len is
 *   its size, CTRAJ_MSG_LEN is enough).
 * - No allocation, no global state: every struct belongs to the caller (on the stack is
 *   fine), and any number of threads may plan and evaluate at once; a planned struct may
 *   be copied with memcpy or assignment and evaluated from any thread.
 * - Before t = 0 a move is at rest at its start, from its duration on at rest at its end.
 *
 * ABI: CTRAJ_ABI_VERSION is the soname's number (libcosim_trajectory.so.1). It changes when a
 * struct's size or layout, or a signature, changes; ctraj_abi_version() is the library's, to
 * be compared with the header's at run time. Fields named `internal` are the evaluator's
 * tables: never read or write them.
 */
#ifndef COSIM_TRAJECTORY_PUBLIC_H
#define COSIM_TRAJECTORY_PUBLIC_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#if defined(_WIN32) && defined(CTRAJ_BUILDING_SHARED)
#define CTRAJ_API __declspec(dllexport)
#elif defined(__GNUC__)
#define CTRAJ_API __attribute__((visibility("default")))
#else
#define CTRAJ_API
#endif

#define CTRAJ_ABI_VERSION 1
#define CTRAJ_VERSION "1.0.0"
#define CTRAJ_MSG_LEN 256
#define CTRAJ_MAX_AXES 8

/* Status codes (the return value of every function). */
typedef enum {
    CTRAJ_OK = 0,
    CTRAJ_EDISTANCE = -1, /* distance not finite or zero */
    CTRAJ_ELIMITS = -2,   /* a limit not > 0 (NaN, 0, negative) */
    CTRAJ_EPERIOD = -3,   /* period / settling_time not finite and > 0, or both given */
    CTRAJ_ENOPERIOD = -4, /* a free period needs a limit on the pulse or above (crackle or
                             pop for the paper's family; jerk .. pop for sine_at = snap) */
    CTRAJ_EDURATION = -5, /* duration below the minimum, or not finite and > 0 */
    CTRAJ_ERANGE = -6,    /* the numbers leave the range of doubles for this period
                             (msg names the periods that work) */
    CTRAJ_ESINE = -7,     /* sine_at not one of CTRAJ_SINE_AT_* */
    CTRAJ_EAXES = -8,     /* n_axes not 1 .. CTRAJ_MAX_AXES, or start = end */
    CTRAJ_ESTATE = -9,    /* a start state or target of ctraj_plan_from not finite, or
                             out of its limits */
    CTRAJ_ENULL = -10     /* a required pointer is NULL */
} ctraj_status;

/* Bounds on |derivative| of the motion; INFINITY = unbounded. */
typedef struct {
    double velocity, acceleration, jerk, snap, crackle, pop;
} ctraj_limits;

/* Which derivative is the sinusoid: pop (the paper's family, continuous up to pop: for
 * multirotors), or one or two levels lower (crackle, snap: the paper's choice for cranes and
 * manipulators, continuous up to snap). The value is the number of box windows. */
enum { CTRAJ_SINE_AT_POP = 4, CTRAJ_SINE_AT_CRACKLE = 3, CTRAJ_SINE_AT_SNAP = 2 };

/* How the period P is chosen, and the duration. Zeros (ctraj_options_default) = P free (needs
 * a limit on the pulse or above), the minimum duration, sine at pop. */
typedef struct {
    double period;        /* [s] > 0: P fixed (e.g. the actuator's settling time) */
    double settling_time; /* [s] > 0: P = the best integer multiple of it (period = 0) */
    double duration;      /* [s] > 0: exactly this long (>= the minimum; the cruise velocity
                             is lowered); 0 = the minimum */
    int sine_at;          /* CTRAJ_SINE_AT_*; 0 = CTRAJ_SINE_AT_POP */
} ctraj_options;

/* A planned rest-to-rest move of signed `distance` (mirrored for a negative one). The member
 * of the family: pulse G(1 - cos 2 pi t/P) on [0, P] convolved with `boxes` box windows of
 * the given widths; duration = P + w_1 + ... + w_boxes. */
typedef struct {
    double distance;  /* [unit] signed */
    double period;    /* P [s] */
    double gain;      /* G [unit/s^(boxes+1)]: the pulse's height is 2 G */
    double widths[4]; /* [s] widths[boxes..3] = 0 */
    int boxes;        /* 4, 3 or 2 (sine at pop, crackle, snap) */
    double duration;  /* [s] */
    double internal[384]; /* the evaluator's tables, with room to grow within this ABI */
} ctraj_profile;

/* A straight-line move of n_axes axes driven by one profile s(t): axis a is
 * start[a] + direction[a] s(t), direction = (end - start)/profile.distance; every axis starts
 * and stops together. */
typedef struct {
    int n_axes;
    double start[CTRAJ_MAX_AXES], end[CTRAJ_MAX_AXES], direction[CTRAJ_MAX_AXES];
    ctraj_profile profile;
} ctraj_line;

/* A move from any state (position .. pop) to a target position and velocity (every higher
 * derivative 0 there), at a fixed period; see ctraj_plan_from. */
typedef struct {
    double period;   /* P [s] */
    double duration; /* [s] after it: moving at the target velocity */
    double end[7];   /* position .. pop at the end */
    double internal[2048]; /* the plan's pieces, with room to grow within this ABI */
} ctraj_from;

/* The library's ABI version (compare with CTRAJ_ABI_VERSION) and version text. */
CTRAJ_API int ctraj_abi_version(void);
CTRAJ_API const char *ctraj_version(void);
/* The name of a status ("CTRAJ_ELIMITS"), "unknown status" for other numbers. */
CTRAJ_API const char *ctraj_status_name(int status);

/* Every limit INFINITY; options all zero (free P, minimum duration, sine at pop). */
CTRAJ_API void ctraj_limits_unbounded(ctraj_limits *limits);
CTRAJ_API void ctraj_options_default(ctraj_options *options);

/* Plan a rest-to-rest move of signed `distance` within `limits` (NULL = unbounded) with
 * `options` (NULL = ctraj_options_default). The result is cosim.trajectory.plan(distance,
 * limits, period=..., settling_time=..., duration=..., sine_at=...), bit for bit. */
CTRAJ_API int ctraj_plan(ctraj_profile *profile, double distance, const ctraj_limits *limits,
                         const ctraj_options *options, char *msg, size_t len);

/* Position, velocity, acceleration, jerk, snap, crackle, pop at time t [s] into out[7]. */
CTRAJ_API int ctraj_evaluate(const ctraj_profile *profile, double t, double *out);
/* The same at n times t[0..n-1]: derivative r at time t[i] into out[r * n + i] (out holds
 * 7 n doubles; rows by order, as numpy's derivatives(t) of shape (7, n)). */
CTRAJ_API int ctraj_evaluate_many(const ctraj_profile *profile, const double *t, size_t n,
                                  double *out);
/* The exact maxima of |derivative| (closed form): out[0] = |distance| (the displacement),
 * out[r] = max |derivative r| for r = 1 (velocity) .. 6 (pop). */
CTRAJ_API int ctraj_peaks(const ctraj_profile *profile, double *out);

/* A straight-line move from start[n_axes] to end[n_axes]: limits per axis
 * (axis_limits[n_axes], NULL = unbounded), limits on the Euclidean norm of the axes of the
 * bit mask `path_axes` (bit a = axis a; path_limits NULL = none), options as ctraj_plan. The
 * profile is planned over the norm of the path axes' displacement (or, when they do not
 * move, the largest displacement): for axes x, y, z, yaw and path_axes = 7 this is
 * cosim.trajectory.multiaxis.point_to_point(start, end, limits=..., path_limits=...), bit for
 * bit. */
CTRAJ_API int ctraj_plan_line(ctraj_line *line, int n_axes, const double *start,
                              const double *end, const ctraj_limits *axis_limits,
                              const ctraj_limits *path_limits, unsigned path_axes,
                              const ctraj_options *options, char *msg, size_t len);
/* Every derivative of every axis at time t: out[7 n_axes], axis-major
 * (x, vx, ax, jx, sx, cx, px, y, vy, ...). */
CTRAJ_API int ctraj_line_evaluate(const ctraj_line *line, double t, double *out);
/* At n times: derivative r of axis a at time t[i] into out[(r * n_axes + a) * n + i]. */
CTRAJ_API int ctraj_line_evaluate_many(const ctraj_line *line, const double *t, size_t n,
                                       double *out);

/* Plan from any state: start[7] = position, velocity, acceleration, jerk, snap, crackle, pop;
 * to target position `target_position` with velocity `target_velocity` (every higher
 * derivative 0 at the end), within `limits` (NULL = unbounded), at the fixed period
 * options->period > 0 (settling_time and sine_at must be 0 / pop here), in the minimum time
 * or exactly options->duration. cosim.trajectory.plan_from, bit for bit. */
CTRAJ_API int ctraj_plan_from(ctraj_from *plan, const double *start, double target_position,
                              double target_velocity, const ctraj_limits *limits,
                              const ctraj_options *options, char *msg, size_t len);
/* position .. pop at time t (out[7]); before 0 the start state, from the duration on the end
 * state moving at the target velocity. */
CTRAJ_API int ctraj_from_evaluate(const ctraj_from *plan, double t, double *out);
/* at n times: derivative r at t[i] into out[r * n + i] */
CTRAJ_API int ctraj_from_evaluate_many(const ctraj_from *plan, const double *t, size_t n,
                                       double *out);
/* max |derivative r| over the move into out[r - 1], r = 1 (velocity) .. 6 (pop) */
CTRAJ_API int ctraj_from_peaks(const ctraj_from *plan, double *out);
/* Several axes from any state arriving together: axis a from start[7 a .. 7 a + 6]
 * (position .. pop) to target_position[a] with target_velocity[a] (NULL: every target at
 * rest), within limits[a] (limits NULL: every axis unbounded), at the fixed period
 * options->period > 0 (settling_time and sine_at 0 / pop); n_axes 1 .. CTRAJ_MAX_AXES. Every
 * moving axis lasts the slowest one's minimum or, where an axis cannot last exactly that long
 * at this period, every axis the least common duration above it; options->duration > 0:
 * exactly that long, or refused. plans[n_axes] out; *bad_axis (NULL: not wanted) the axis at
 * fault of a refusal, -1 for none in particular. cosim.trajectory.plan_from_axes(starts,
 * targets, limits, period=...), bit for bit. */
CTRAJ_API int ctraj_plan_from_axes(ctraj_from *plans, int n_axes, const double *start,
                                   const double *target_position,
                                   const double *target_velocity, const ctraj_limits *limits,
                                   const ctraj_options *options, int *bad_axis, char *msg,
                                   size_t len);
/* Replan a move in progress: at time t of `motion` (a ctraj_plan result with the sine at pop,
 * planned within `limits`), towards target_position and target_velocity: the plan from its
 * state at t (at its period), or, when that is longer or refused, finishing `motion` and
 * planning from rest at its end: never slower than finishing it, never refused for that.
 * Positions are in the motion's frame (it starts at 0); the plan's time 0 is the motion's
 * time t. duration > 0: exactly that long (ctraj_plan_from from the state at t); 0: the
 * minimum. cosim.trajectory.plan_from_motion, bit for bit. */
CTRAJ_API int ctraj_replan(ctraj_from *plan, const ctraj_profile *motion, double t,
                           double target_position, double target_velocity,
                           const ctraj_limits *limits, double duration, char *msg, size_t len);

#ifdef __cplusplus
}
#endif

#endif
