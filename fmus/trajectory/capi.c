/* The public C library (include/cosim_trajectory.h) over the planner's C core: argument
 * checks and marshalling only. The maths is where the Python API has it too: the plan in
 * windows.c (traj_plan_member), the evaluation in cascade.c (traj_profile_*), lines in
 * motion.c and plan.c (traj_line_columns, traj_line_bounds); plans from any state in
 * capi_from.c. */
#include "trajectory.h"

#include "include/cosim_trajectory.h"

#include <math.h>
#include <string.h>

/* the public structs hold the internal ones: sizes checked at compile time (C99: a negative
 * array size is an error) */
typedef char ctraj_profile_fits[sizeof(((ctraj_profile *)0)->internal) >= sizeof(traj_profile)
                                    ? 1
                                    : -1];
/* the status codes are the core's */
typedef char ctraj_codes_match[((int)CTRAJ_EDISTANCE == (int)TRAJ_EDISTANCE &&
                                (int)CTRAJ_ELIMITS == (int)TRAJ_ELIMITS &&
                                (int)CTRAJ_EPERIOD == (int)TRAJ_EPERIOD &&
                                (int)CTRAJ_ENOPERIOD == (int)TRAJ_ENOPERIOD &&
                                (int)CTRAJ_EDURATION == (int)TRAJ_EDURATION &&
                                (int)CTRAJ_ERANGE == (int)TRAJ_ERANGE &&
                                (int)CTRAJ_ESINE == (int)TRAJ_EBOXES &&
                                (int)CTRAJ_EAXES == (int)TRAJ_EAXES &&
                                (int)CTRAJ_ESTATE == (int)TRAJ_ESTATE)
                                   ? 1
                                   : -1];

static const traj_profile *inner(const ctraj_profile *p)
{
    return (const traj_profile *)(const void *)p->internal;
}

int ctraj_abi_version(void)
{
    return CTRAJ_ABI_VERSION;
}

const char *ctraj_version(void)
{
    return CTRAJ_VERSION;
}

const char *ctraj_status_name(int status)
{
    static const char *const names[] = {"CTRAJ_OK",       "CTRAJ_EDISTANCE", "CTRAJ_ELIMITS",
                                        "CTRAJ_EPERIOD",  "CTRAJ_ENOPERIOD", "CTRAJ_EDURATION",
                                        "CTRAJ_ERANGE",   "CTRAJ_ESINE",     "CTRAJ_EAXES",
                                        "CTRAJ_ESTATE",   "CTRAJ_ENULL"};
    return status <= 0 && status >= -10 ? names[-status] : "unknown status";
}

void ctraj_limits_unbounded(ctraj_limits *limits)
{
    if (limits != NULL) {
        limits->velocity = limits->acceleration = limits->jerk = INFINITY;
        limits->snap = limits->crackle = limits->pop = INFINITY;
    }
}

void ctraj_options_default(ctraj_options *options)
{
    if (options != NULL) {
        memset(options, 0, sizeof *options);
    }
}

static void bounds_of(const ctraj_limits *lim, double *bounds)
{
    if (lim == NULL) {
        int k;
        for (k = 0; k < 6; k++) {
            bounds[k] = INFINITY;
        }
        return;
    }
    bounds[0] = lim->velocity, bounds[1] = lim->acceleration, bounds[2] = lim->jerk;
    bounds[3] = lim->snap, bounds[4] = lim->crackle, bounds[5] = lim->pop;
}

static int null_fail(char *msg, size_t len, const char *what)
{
    cosim_fail(msg, len, "%s must not be NULL", what);
    return CTRAJ_ENULL;
}

/* the boxes of options->sine_at (0 = pop), or -1 */
static int boxes_of(const ctraj_options *opt, char *msg, size_t len)
{
    int s = opt == NULL ? 0 : opt->sine_at;
    if (s == 0) {
        return CTRAJ_SINE_AT_POP;
    }
    if (s == CTRAJ_SINE_AT_POP || s == CTRAJ_SINE_AT_CRACKLE || s == CTRAJ_SINE_AT_SNAP) {
        return s;
    }
    cosim_fail(msg, len, "sine_at must be CTRAJ_SINE_AT_POP (4), CTRAJ_SINE_AT_CRACKLE (3) or "
               "CTRAJ_SINE_AT_SNAP (2), got %d", s);
    return -1;
}

/* plan the member of |distance| (signed) with these bounds into the public profile */
static int plan_into(ctraj_profile *profile, double distance, const double *bounds,
                     const ctraj_options *opt, char *msg, size_t len)
{
    traj_member m;
    int boxes = boxes_of(opt, msg, len), k;
    if (boxes < 0) {
        return CTRAJ_ESINE;
    }
    if (traj_plan_member(&m, distance, bounds, boxes, opt ? opt->period : 0.0,
                         opt ? opt->settling_time : 0.0, opt ? opt->duration : 0.0, msg, len)) {
        return m.status;
    }
    memset(profile, 0, sizeof *profile);
    if (traj_profile_init((traj_profile *)(void *)profile->internal, distance, m.period, m.gain,
                          m.widths, boxes, msg, len)) {
        return CTRAJ_ERANGE;
    }
    profile->distance = distance, profile->period = m.period, profile->gain = m.gain;
    for (k = 0; k < 4; k++) {
        profile->widths[k] = m.widths[k];
    }
    profile->boxes = boxes, profile->duration = m.duration;
    return CTRAJ_OK;
}

int ctraj_plan(ctraj_profile *profile, double distance, const ctraj_limits *limits,
               const ctraj_options *options, char *msg, size_t len)
{
    double bounds[6];
    if (profile == NULL) {
        return null_fail(msg, len, "profile");
    }
    bounds_of(limits, bounds);
    return plan_into(profile, distance, bounds, options, msg, len);
}

int ctraj_evaluate(const ctraj_profile *profile, double t, double *out)
{
    if (profile == NULL || out == NULL) {
        return CTRAJ_ENULL;
    }
    traj_profile_eval(inner(profile), t, out);
    return CTRAJ_OK;
}

int ctraj_evaluate_many(const ctraj_profile *profile, const double *t, size_t n, double *out)
{
    if (profile == NULL || (n > 0 && (t == NULL || out == NULL))) {
        return CTRAJ_ENULL;
    }
    traj_profile_eval_many(inner(profile), t, n, out, n);
    return CTRAJ_OK;
}

int ctraj_peaks(const ctraj_profile *profile, double *out)
{
    if (profile == NULL || out == NULL) {
        return CTRAJ_ENULL;
    }
    traj_peaks(profile->period, profile->gain, profile->widths, profile->boxes, out);
    return CTRAJ_OK;
}

int ctraj_plan_line(ctraj_line *line, int n_axes, const double *start, const double *end,
                    const ctraj_limits *axis_limits, const ctraj_limits *path_limits,
                    unsigned path_axes, const ctraj_options *options, char *msg, size_t len)
{
    double d[TRAJ_MAX_AXES], axis_bounds[TRAJ_MAX_AXES][6], path_bounds[6], bounds[6], ref;
    int a, rc;
    if (line == NULL || start == NULL || end == NULL) {
        return null_fail(msg, len, line == NULL ? "line" : start == NULL ? "start" : "end");
    }
    if (n_axes < 1 || n_axes > CTRAJ_MAX_AXES) {
        cosim_fail(msg, len, "n_axes must be 1 .. %d, got %d", CTRAJ_MAX_AXES, n_axes);
        return CTRAJ_EAXES;
    }
    for (a = 0; a < n_axes; a++) {
        char b[40];
        if (!isfinite(start[a]) || !isfinite(end[a])) {
            cosim_fail(msg, len, "%s[%d] must be a finite number, got %s",
                       isfinite(start[a]) ? "end" : "start", a,
                       cosim_repr(isfinite(start[a]) ? end[a] : start[a], b, sizeof b));
            return CTRAJ_EAXES;
        }
        d[a] = end[a] - start[a];
        bounds_of(axis_limits ? &axis_limits[a] : NULL, axis_bounds[a]);
        for (rc = 0; rc < 6; rc++) {
            if (!(axis_bounds[a][rc] > 0.0)) {
                cosim_fail(msg, len, "axis_limits[%d]: every limit must be a number > 0 "
                           "(INFINITY = unbounded), got %s", a,
                           cosim_repr(axis_bounds[a][rc], b, sizeof b));
                return CTRAJ_ELIMITS;
            }
        }
    }
    bounds_of(path_limits, path_bounds);
    if (traj_line_bounds(n_axes, d, (const double(*)[6])axis_bounds,
                         path_limits ? path_bounds : NULL, path_axes, &ref, bounds, msg, len)) {
        return ref == 0.0 ? CTRAJ_EAXES : CTRAJ_ELIMITS;
    }
    memset(line, 0, sizeof *line);
    rc = plan_into(&line->profile, ref, bounds, options, msg, len);
    if (rc) {
        return rc;
    }
    line->n_axes = n_axes;
    for (a = 0; a < n_axes; a++) { /* multiaxis.StraightLine: (end - start)/distance */
        line->start[a] = start[a];
        line->end[a] = end[a];
        line->direction[a] = (end[a] - start[a]) / ref;
    }
    return CTRAJ_OK;
}

/* the motion.c segment of a line (no pointer kept in the public struct: it may be copied) */
static void segment_of(const ctraj_line *line, traj_segment *seg)
{
    int a;
    memset(seg, 0, sizeof *seg);
    seg->kind = TRAJ_LINE;
    seg->duration = line->profile.duration;
    seg->profile = inner(&line->profile);
    for (a = 0; a < line->n_axes; a++) {
        seg->start[a] = line->start[a];
        seg->end[a] = line->end[a];
        seg->direction[a] = line->direction[a];
    }
}

int ctraj_line_evaluate(const ctraj_line *line, double t, double *out)
{
    traj_segment seg;
    if (line == NULL || out == NULL) {
        return CTRAJ_ENULL;
    }
    segment_of(line, &seg);
    traj_segment_columns(&seg, line->n_axes, t, out);
    return CTRAJ_OK;
}

int ctraj_line_evaluate_many(const ctraj_line *line, const double *t, size_t n, double *out)
{
    traj_segment seg;
    if (line == NULL || (n > 0 && (t == NULL || out == NULL))) {
        return CTRAJ_ENULL;
    }
    segment_of(line, &seg);
    traj_segment_eval_many(&seg, line->n_axes, t, n, out, n);
    return CTRAJ_OK;
}
