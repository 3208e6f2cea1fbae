/* The public C library's plans from any state (include/cosim_trajectory.h, ctraj_plan_from):
 * the period resolved as cosim.trajectory.from_state.plan_from resolves it (fixed, the best
 * multiple of a settling time or free, both for the displacement: traj_best_multiple and
 * traj_free_period, windows.c), then
 * traj_plan_from (from_state.c, where the maths is). Marshalling only. */
#include "trajectory.h"

#include "include/cosim_trajectory.h"

#include <math.h>
#include <string.h>

typedef char ctraj_from_fits[sizeof(((ctraj_from *)0)->internal) >= sizeof(traj_from_plan)
                                 ? 1
                                 : -1];

static const traj_from_plan *inner(const ctraj_from *p)
{
    return (const traj_from_plan *)(const void *)p->internal;
}

/* limits (NULL: none) as the bounds of velocity .. pop, each > 0 (INFINITY: unbounded) */
static int from_bounds(const ctraj_limits *limits, double bounds[6], char *msg, size_t len)
{
    char b1[40];
    int k;
    if (limits == NULL) {
        for (k = 0; k < 6; k++) {
            bounds[k] = INFINITY;
        }
    } else {
        bounds[0] = limits->velocity, bounds[1] = limits->acceleration;
        bounds[2] = limits->jerk, bounds[3] = limits->snap;
        bounds[4] = limits->crackle, bounds[5] = limits->pop;
    }
    for (k = 0; k < 6; k++) {
        if (!(bounds[k] > 0.0)) {
            cosim_fail(msg, len, "limits: every limit must be a number > 0 (INFINITY = "
                       "unbounded), got %s", cosim_repr(bounds[k], b1, sizeof b1));
            return CTRAJ_ELIMITS;
        }
    }
    return CTRAJ_OK;
}

/* a refused plan from a state: its reason into msg and its status */
static int from_failed(const char *why, char *msg, size_t len)
{
    cosim_fail(msg, len, "%s", why);
    return strncmp(why, "duration", 8) == 0 ? CTRAJ_EDURATION : CTRAJ_ESTATE;
}

/* the public fields of a plan from a state, from the plan inside it */
static void from_result(ctraj_from *plan)
{
    const traj_from_plan *p = inner(plan);
    int k;
    plan->period = p->period;
    plan->duration = p->duration;
    for (k = 0; k < 7; k++) {
        plan->end[k] = p->end[k];
    }
}

int ctraj_plan_from(ctraj_from *plan, const double *start, double target_position,
                    double target_velocity, const ctraj_limits *limits,
                    const ctraj_options *options, char *msg, size_t len)
{
    double bounds[6], target[2], period, d;
    char why[COSIM_MSG_LEN];
    traj_from_plan *p;
    char b1[40];
    int k;
    if (plan == NULL || start == NULL) {
        cosim_fail(msg, len, "%s must not be NULL", plan == NULL ? "plan" : "start");
        return CTRAJ_ENULL;
    }
    if (options != NULL && options->sine_at != 0 && options->sine_at != CTRAJ_SINE_AT_POP) {
        cosim_fail(msg, len, "sine_at must be CTRAJ_SINE_AT_POP (or 0) for a plan from a "
                   "state, got %d", options->sine_at);
        return CTRAJ_ESINE;
    }
    if (from_bounds(limits, bounds, msg, len) != CTRAJ_OK) {
        return CTRAJ_ELIMITS;
    }
    for (k = 0; k < 7; k++) {
        if (!isfinite(start[k])) {
            cosim_fail(msg, len, "start[%d] must be a finite number, got %s", k,
                       cosim_repr(start[k], b1, sizeof b1));
            return CTRAJ_ESTATE;
        }
    }
    if (!isfinite(target_position) || !isfinite(target_velocity)) {
        cosim_fail(msg, len, "the target position and velocity must be finite numbers");
        return CTRAJ_ESTATE;
    }
    if (options != NULL && options->duration != 0.0 &&
        !(isfinite(options->duration) && options->duration > 0.0)) {
        cosim_fail(msg, len, "duration must be a finite number > 0 (0 = the minimum), got %s",
                   cosim_repr(options->duration, b1, sizeof b1));
        return CTRAJ_EDURATION;
    }
    period = options ? options->period : 0.0;
    if (period != 0.0 && options->settling_time != 0.0) {
        cosim_fail(msg, len, "give either period or settling_time, not both");
        return CTRAJ_EPERIOD;
    }
    d = target_position - start[0];
    if (period != 0.0) {
        if (!(isfinite(period) && period > 0.0)) {
            cosim_fail(msg, len, "period must be a finite number > 0, got %s",
                       cosim_repr(period, b1, sizeof b1));
            return CTRAJ_EPERIOD;
        }
    } else if (d == 0.0) {
        cosim_fail(msg, len, "period: give period (s) when the target position equals the "
                   "start's (the period is otherwise chosen for the displacement)");
        return CTRAJ_EPERIOD;
    } else if (options != NULL && options->settling_time != 0.0) {
        /* cosim.trajectory.smooth.choose_period for the displacement: the best multiple */
        double ts = options->settling_time;
        if (!(isfinite(ts) && ts > 0.0)) {
            cosim_fail(msg, len, "settling_time must be a finite number > 0, got %s",
                       cosim_repr(ts, b1, sizeof b1));
            return CTRAJ_EPERIOD;
        }
        period = traj_best_multiple(d, bounds, 4, ts);
        if (!(isfinite(period) && period > 0.0)) {
            cosim_fail(msg, len, "settling_time = %s s: no multiple of it gives a finite plan "
                       "for this displacement and these limits", cosim_repr(ts, b1, sizeof b1));
            return CTRAJ_ERANGE;
        }
    } else { /* free: needs a crackle or pop limit */
        if (!isfinite(bounds[4]) && !isfinite(bounds[5])) {
            cosim_fail(msg, len, "period: give period (s) or settling_time (s) > 0, or a "
                       "crackle or pop limit (which makes the optimal period finite)");
            return CTRAJ_ENOPERIOD;
        }
        period = traj_free_period(d, bounds, 4);
        if (!(isfinite(period) && period > 0.0)) {
            cosim_fail(msg, len, "period: no finite optimal period for displacement %s with "
                       "these limits", cosim_repr(d, b1, sizeof b1));
            return CTRAJ_ERANGE;
        }
    }
    memset(plan, 0, sizeof *plan);
    p = (traj_from_plan *)(void *)plan->internal;
    target[0] = target_position, target[1] = target_velocity;
    if (traj_plan_from(start, target, bounds, period, options ? options->duration : 0.0, p,
                       why, sizeof why)) {
        return from_failed(why, msg, len);
    }
    from_result(plan);
    return CTRAJ_OK;
}

int ctraj_plan_from_axes(ctraj_from *plans, int n_axes, const double *start,
                         const double *target_position, const double *target_velocity,
                         const ctraj_limits *limits, const ctraj_options *options,
                         int *bad_axis, char *msg, size_t len)
{
    double bounds[6 * CTRAJ_MAX_AXES], target[2 * CTRAJ_MAX_AXES], period, duration;
    traj_from_plan *inner_plans[CTRAJ_MAX_AXES];
    char b1[40], why[COSIM_MSG_LEN];
    int a, k, bad = -1, status;
    if (bad_axis != NULL) {
        *bad_axis = -1;
    }
    if (plans == NULL || start == NULL || target_position == NULL) {
        cosim_fail(msg, len, "%s must not be NULL", plans == NULL   ? "plans"
                                                    : start == NULL ? "start"
                                                                    : "target_position");
        return CTRAJ_ENULL;
    }
    if (n_axes < 1 || n_axes > CTRAJ_MAX_AXES || n_axes > TRAJ_FROM_MAX_AXES) {
        cosim_fail(msg, len, "n_axes must be 1..%d, got %d", CTRAJ_MAX_AXES, n_axes);
        return CTRAJ_EAXES;
    }
    if (options != NULL && options->sine_at != 0 && options->sine_at != CTRAJ_SINE_AT_POP) {
        cosim_fail(msg, len, "sine_at must be CTRAJ_SINE_AT_POP (or 0) for a plan from a "
                   "state, got %d", options->sine_at);
        return CTRAJ_ESINE;
    }
    period = options ? options->period : 0.0;
    if (!(isfinite(period) && period > 0.0) || options->settling_time != 0.0) {
        cosim_fail(msg, len, "period must be a finite number > 0 (and settling_time 0) for "
                   "several axes, got %s", cosim_repr(period, b1, sizeof b1));
        return CTRAJ_EPERIOD;
    }
    duration = options->duration;
    if (duration != 0.0 && !(isfinite(duration) && duration > 0.0)) {
        cosim_fail(msg, len, "duration must be a finite number > 0 (0 = the minimum), got %s",
                   cosim_repr(duration, b1, sizeof b1));
        return CTRAJ_EDURATION;
    }
    for (a = 0; a < n_axes; a++) {
        if (from_bounds(limits ? &limits[a] : NULL, bounds + 6 * a, msg, len) != CTRAJ_OK) {
            if (bad_axis != NULL) {
                *bad_axis = a;
            }
            return CTRAJ_ELIMITS;
        }
        for (k = 0; k < 7; k++) {
            if (!isfinite(start[7 * a + k])) {
                cosim_fail(msg, len, "start[%d] (axis %d) must be a finite number, got %s",
                           7 * a + k, a, cosim_repr(start[7 * a + k], b1, sizeof b1));
                if (bad_axis != NULL) {
                    *bad_axis = a;
                }
                return CTRAJ_ESTATE;
            }
        }
        target[2 * a] = target_position[a];
        target[2 * a + 1] = target_velocity ? target_velocity[a] : 0.0;
        if (!isfinite(target[2 * a]) || !isfinite(target[2 * a + 1])) {
            cosim_fail(msg, len, "the target position and velocity of axis %d must be finite "
                       "numbers", a);
            if (bad_axis != NULL) {
                *bad_axis = a;
            }
            return CTRAJ_ESTATE;
        }
        memset(&plans[a], 0, sizeof plans[a]);
        inner_plans[a] = (traj_from_plan *)(void *)plans[a].internal;
    }
    if (traj_plan_from_axes(n_axes, start, target, bounds, period, duration, inner_plans, &bad,
                            why, sizeof why)) {
        if (bad_axis != NULL) {
            *bad_axis = bad;
        }
        status = from_failed(why, msg, len);
        return status;
    }
    for (a = 0; a < n_axes; a++) {
        from_result(&plans[a]);
    }
    return CTRAJ_OK;
}

int ctraj_from_evaluate(const ctraj_from *plan, double t, double *out)
{
    if (plan == NULL || out == NULL) {
        return CTRAJ_ENULL;
    }
    traj_from_eval(inner(plan), t, out);
    return CTRAJ_OK;
}

int ctraj_from_evaluate_many(const ctraj_from *plan, const double *t, size_t n, double *out)
{
    if (plan == NULL || (n > 0 && (t == NULL || out == NULL))) {
        return CTRAJ_ENULL;
    }
    traj_from_eval_many(inner(plan), t, n, out, n);
    return CTRAJ_OK;
}

int ctraj_from_peaks(const ctraj_from *plan, double *out)
{
    if (plan == NULL || out == NULL) {
        return CTRAJ_ENULL;
    }
    traj_from_peaks(inner(plan), out);
    return CTRAJ_OK;
}

int ctraj_replan(ctraj_from *plan, const ctraj_profile *motion, double t,
                 double target_position, double target_velocity, const ctraj_limits *limits,
                 double duration, char *msg, size_t len)
{
    double bounds[6], target[2];
    char b1[40], why[COSIM_MSG_LEN];
    traj_from_plan *p;
    if (plan == NULL || motion == NULL) {
        cosim_fail(msg, len, "%s must not be NULL", plan == NULL ? "plan" : "motion");
        return CTRAJ_ENULL;
    }
    if (motion->boxes != CTRAJ_SINE_AT_POP) {
        cosim_fail(msg, len, "motion must be a plan of the paper's family (sine at pop, four "
                   "boxes), got %d boxes", motion->boxes);
        return CTRAJ_ESINE;
    }
    if (from_bounds(limits, bounds, msg, len) != CTRAJ_OK) {
        return CTRAJ_ELIMITS;
    }
    if (!isfinite(target_position) || !isfinite(target_velocity)) {
        cosim_fail(msg, len, "the target position and velocity must be finite numbers");
        return CTRAJ_ESTATE;
    }
    if (duration != 0.0 && !(isfinite(duration) && duration > 0.0)) {
        cosim_fail(msg, len, "duration must be a finite number > 0 (0 = the minimum), got %s",
                   cosim_repr(duration, b1, sizeof b1));
        return CTRAJ_EDURATION;
    }
    memset(plan, 0, sizeof *plan);
    p = (traj_from_plan *)(void *)plan->internal;
    target[0] = target_position, target[1] = target_velocity;
    if (traj_plan_from_motion((const traj_profile *)(const void *)motion->internal, t, target,
                              bounds, duration, p, why, sizeof why)) {
        return from_failed(why, msg, len);
    }
    from_result(plan);
    return CTRAJ_OK;
}
