/* The trajectory FMU: the smooth trajectory (position .. pop) of x, y, z and yaw psi,
 * evaluated in closed form (cascade.c, motion.c) behind the shared FMI 2.0 layer.
 *
 * What it plays, planned at fmi2ExitInitializationMode (plan.c, windows.c):
 *   plan non-empty      a plan text (first line "cosim-plan 1") or the path of a file holding
 *                       one, as `cosim plan ... --plan-out FILE` writes it: anything the
 *                       Python planner makes (suppressed frequencies, a target duration, a
 *                       period from a settling time or free, reduced families, waypoint
 *                       legs, ZV/ZVD-shaped profiles), bit for bit; it replaces the mission;
 *   mission = "cube"    (the start value: what the shipped quad scenarios fly, so that a
 *                       master that sets no String parameter flies it too) the paper's
 *                       section 6 mission, the cube edge scaled by mission_scale;
 *   mission = ""        one synchronised point-to-point move from start_<a> by distance_<a>
 *                       at the fixed period `period`, time-optimal within the per-axis limits
 *                       <derivative>_limit_<a> and the limits on the (x, y, z) norm
 *                       path_<derivative>_limit (0 = no limit); the default is the paper's
 *                       base case, 64 m along x at P = 1 s (16 s, vmax 8 m/s).
 * The motion starts `delay` seconds after the start time. The outputs at the end of each
 * communication step: per axis a the derivatives a, va, aa, ja, sa, ca, pa; motion_end, the
 * time at which the motion is complete. Axes a plan does not move stay 0.
 *
 * Replanning online (replan_at): a rising edge of the input `replan` replans, at the start of
 * the next co-simulation step, every axis from its reference state (position .. pop) to the
 * target inputs target_<a> (and target_v<a> for x, y, z), synchronised; without an edge the
 * outputs are the plan's bit for bit. Model exchange evaluates a replan in play, makes none.
 *
 * Model exchange: no continuous state, no event indicator, no time event: the outputs are
 * functions of the time alone (outputs_at, what a co-simulation step evaluates at its end),
 * recomputed at each fmi2SetTime. The pieces of a plan need no events: every output, pop
 * included (sinusoidal pop windows, 0 at their ends), is continuous in t across the pieces
 * and the start and end of the motion (checked on a 5 us grid for the cube mission and the
 * base case: the largest jump between samples halves with the spacing).
 */
#include "../fmi2/cosim_fmu.h"
#include "trajectory.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

enum { N_AXES = 4, N_LIMITS = 6, N_TARGETS = 7, PLAN_FORMAT = 1, MAX_PLAN_FILE = 1 << 24 };

typedef struct {
    const char *mission;        /* STRING: "" or "cube" */
    double mission_scale;
    const char *plan;           /* STRING: plan text or file */
    double delay;               /* [s] */
    double start[N_AXES], distance[N_AXES];
    double limit[N_AXES][N_LIMITS]; /* velocity .. pop per axis, 0 = none */
    double path_limit[N_LIMITS];
    double period;              /* [s] */
    double y[7 * N_AXES];       /* x, vx, ..., px, y, ..., ppsi */
    double motion_end;          /* [s] */
    int plan_format;            /* constant */
    double target[N_TARGETS];   /* inputs: x, y, z [m], psi [rad], vx, vy, vz [m/s] */
    int replan;                 /* input: a rising edge replans at the next step */
    int replans, refused;       /* outputs: replans made, replans refused */
    /* state */
    double start_time;
    traj_plan plan_data;
    int block[TRAJ_MAX_AXES];   /* the FMU axis of each plan axis */
    int replan_before;          /* the replan input at the previous step */
    int replanned;              /* 1: the outputs are from[] since replan_time */
    double replan_time;         /* [s] */
    traj_from_plan from[N_AXES], next[N_AXES]; /* the replan in play, the one being made */
    char error[COSIM_MSG_LEN];
} traj_fmu;

static const char *const AXIS[N_AXES] = {"x", "y", "z", "psi"};

#define F_(f) offsetof(traj_fmu, f)
#define PAR(name, unit, desc, start, field) \
    { name, unit, desc, COSIM_REAL, COSIM_PARAMETER, COSIM_FIXED, start, F_(field), NULL }
#define AXIS_PARAMS(a, i, units) AXIS_PARAMS_(a, i, units)
#define AXIS_PARAMS_(a, i, u, u1, u2, u3, u4, u5, u6) \
    PAR("start_" a, u, "start " a " of the point-to-point move", 0.0, start[i]), \
    PAR("distance_" a, u, "signed displacement of " a " in the point-to-point move", \
        i == 0 ? 64.0 : 0.0, distance[i]), \
    PAR("velocity_limit_" a, u1, "limit on |velocity| of " a "; 0 = none", 0.0, limit[i][0]), \
    PAR("acceleration_limit_" a, u2, "limit on |acceleration| of " a "; 0 = none", 0.0, \
        limit[i][1]), \
    PAR("jerk_limit_" a, u3, "limit on |jerk| of " a "; 0 = none", 0.0, limit[i][2]), \
    PAR("snap_limit_" a, u4, "limit on |snap| of " a "; 0 = none", 0.0, limit[i][3]), \
    PAR("crackle_limit_" a, u5, "limit on |crackle| of " a "; 0 = none", 0.0, limit[i][4]), \
    PAR("pop_limit_" a, u6, "limit on |pop| of " a "; 0 = none", 0.0, limit[i][5])
#define OUT(name, unit, desc, i) \
    { name, unit, desc, COSIM_REAL, COSIM_OUTPUT, COSIM_CONTINUOUS, 0.0, F_(y[i]), NULL }
#define AXIS_OUTPUTS(a, i, units) AXIS_OUTPUTS_(a, i, units)
#define AXIS_OUTPUTS_(a, i, u, u1, u2, u3, u4, u5, u6) \
    OUT(a, u, "position of " a, 7 * i), OUT("v" a, u1, "velocity of " a, 7 * i + 1), \
    OUT("a" a, u2, "acceleration of " a, 7 * i + 2), OUT("j" a, u3, "jerk of " a, 7 * i + 3), \
    OUT("s" a, u4, "snap of " a, 7 * i + 4), OUT("c" a, u5, "crackle of " a, 7 * i + 5), \
    OUT("p" a, u6, "pop of " a, 7 * i + 6)
#define TARGET(name, unit, desc, i) \
    { name, unit, desc, COSIM_REAL, COSIM_INPUT, COSIM_CONTINUOUS, 0.0, F_(target[i]), NULL }
#define M_UNITS "m", "m/s", "m/s2", "m/s3", "m/s4", "m/s5", "m/s6"
#define R_UNITS "rad", "rad/s", "rad/s2", "rad/s3", "rad/s4", "rad/s5", "rad/s6"

static const cosim_variable VARIABLES[] = {
    { "mission", "", "named mission: cube (the paper's section 6 flight), or empty for the "
      "point-to-point move of the distance_ and limit parameters; a plan replaces it",
      COSIM_STRING, COSIM_PARAMETER, COSIM_FIXED, 0.0, F_(mission), "cube" },
    PAR("mission_scale", "1", "scale factor of the cube edge (64 m) of the cube mission", 1.0,
        mission_scale),
    { "plan", "", "plan text (first line 'cosim-plan 1') or the path of a plan file, as "
      "cosim plan --plan-out writes it; empty = mission or point-to-point move",
      COSIM_STRING, COSIM_PARAMETER, COSIM_FIXED, 0.0, F_(plan), "" },
    PAR("delay", "s", "time from the start time to the start of the motion", 0.0, delay),
    AXIS_PARAMS("x", 0, M_UNITS),
    AXIS_PARAMS("y", 1, M_UNITS),
    AXIS_PARAMS("z", 2, M_UNITS),
    AXIS_PARAMS("psi", 3, R_UNITS),
    PAR("path_velocity_limit", "m/s", "limit on the (x, y, z) norm of the velocity; 0 = none",
        0.0, path_limit[0]),
    PAR("path_acceleration_limit", "m/s2",
        "limit on the (x, y, z) norm of the acceleration; 0 = none", 0.0, path_limit[1]),
    PAR("path_jerk_limit", "m/s3", "limit on the (x, y, z) norm of the jerk; 0 = none", 0.0,
        path_limit[2]),
    PAR("path_snap_limit", "m/s4", "limit on the (x, y, z) norm of the snap; 0 = none", 0.0,
        path_limit[3]),
    PAR("path_crackle_limit", "m/s5", "limit on the (x, y, z) norm of the crackle; 0 = none",
        0.0, path_limit[4]),
    PAR("path_pop_limit", "m/s6", "limit on the (x, y, z) norm of the pop; 0 = none", 0.0,
        path_limit[5]),
    PAR("period", "s", "pop period P of the point-to-point move (fixed; other choices of P: "
        "a plan)", 1.0, period),
    AXIS_OUTPUTS("x", 0, M_UNITS),
    AXIS_OUTPUTS("y", 1, M_UNITS),
    AXIS_OUTPUTS("z", 2, M_UNITS),
    AXIS_OUTPUTS("psi", 3, R_UNITS),
    { "motion_end", "s", "time at which the motion is complete", COSIM_REAL, COSIM_OUTPUT,
      COSIM_CONTINUOUS, 0.0, F_(motion_end), NULL },
    { "plan_format", "1", "version of the plan text format this FMU reads", COSIM_INTEGER,
      COSIM_OUTPUT, COSIM_CONSTANT, PLAN_FORMAT, F_(plan_format), NULL },
    /* replanning online (after the rows above: their value references stay) */
    TARGET("target_x", "m", "target position x of a replan", 0),
    TARGET("target_y", "m", "target position y of a replan", 1),
    TARGET("target_z", "m", "target position z of a replan", 2),
    TARGET("target_psi", "rad", "target yaw psi of a replan (yaw rate 0 at the end)", 3),
    TARGET("target_vx", "m/s", "target velocity x of a replan (|vx| within velocity_limit_x)",
           4),
    TARGET("target_vy", "m/s", "target velocity y of a replan (|vy| within velocity_limit_y)",
           5),
    TARGET("target_vz", "m/s", "target velocity z of a replan (|vz| within velocity_limit_z)",
           6),
    { "replan", "1", "rising edge (false -> true): replan every axis from its reference state "
      "at the start of the next step to the target inputs, synchronised, at the period and "
      "within the limit parameters", COSIM_BOOLEAN, COSIM_INPUT, COSIM_DISCRETE, 0.0,
      F_(replan), NULL },
    { "replans", "1", "replans made", COSIM_INTEGER, COSIM_OUTPUT, COSIM_DISCRETE, 0.0,
      F_(replans), NULL },
    { "replans_refused", "1", "replans refused (the motion in progress continues; the reason "
      "is logged as a warning)", COSIM_INTEGER, COSIM_OUTPUT, COSIM_DISCRETE, 0.0, F_(refused),
      NULL },
};

static const cosim_variable *variables(size_t *n)
{
    *n = sizeof VARIABLES / sizeof VARIABLES[0];
    return VARIABLES;
}

static int fail(traj_fmu *f, const char *fmt, const char *a, double v)
{
    char b[40];
    return cosim_fail(f->error, sizeof f->error, fmt, a, cosim_repr(v, b, sizeof b));
}

/* the mission plays: a start or distance of the point-to-point move set away from its start
 * value would be ignored, so it is refused (naming the mission = "" that selects the move);
 * the limits and the period also govern replans (replan_at), so they are taken */
static int unused_move_parameter(traj_fmu *f)
{
    size_t n, i;
    const cosim_variable *v = variables(&n);
    for (i = 0; i < n; i++) {
        const char *name = v[i].name;
        if (v[i].type == COSIM_REAL && v[i].causality == COSIM_PARAMETER &&
            (strncmp(name, "start_", 6) == 0 || strncmp(name, "distance_", 9) == 0) &&
            *(const double *)((const char *)f + v[i].offset) != v[i].start) {
            return cosim_fail(f->error, sizeof f->error, "%s belongs to the point-to-point move, "
                              "which plays with mission = \"\" (the mission is '%s')", name,
                              f->mission);
        }
    }
    return 0;
}

/* the text of the plan parameter: itself, or the contents of the file it names (into
 * *owned, from the allocator) */
static const char *plan_text(traj_fmu *f, const cosim_alloc *mem, char **owned)
{
    const char *p = f->plan;
    FILE *file;
    long size;
    *owned = NULL;
    while (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r') {
        p++;
    }
    if (strncmp(p, "cosim-plan", 10) == 0) {
        return f->plan;
    }
    file = fopen(f->plan, "rb");
    if (file == NULL) {
        cosim_fail(f->error, sizeof f->error, "plan: not a plan text (first line 'cosim-plan "
                   "1') and no file '%s' can be read (%s)", f->plan, strerror(errno));
        return NULL;
    }
    if (fseek(file, 0, SEEK_END) != 0 || (size = ftell(file)) < 0 || size > MAX_PLAN_FILE ||
        fseek(file, 0, SEEK_SET) != 0) {
        fclose(file);
        cosim_fail(f->error, sizeof f->error, "plan: file '%s' cannot be read or is larger "
                   "than %d bytes", f->plan, MAX_PLAN_FILE);
        return NULL;
    }
    *owned = (char *)mem->alloc(mem->ctx, (size_t)size + 1);
    if (*owned == NULL || fread(*owned, 1, (size_t)size, file) != (size_t)size) {
        fclose(file);
        if (*owned != NULL) {
            mem->release(mem->ctx, *owned);
            *owned = NULL;
        }
        cosim_fail(f->error, sizeof f->error, "plan: file '%s' cannot be read", f->plan);
        return NULL;
    }
    fclose(file);
    (*owned)[size] = '\0';
    return *owned;
}

/* a refusal of the plan read from the file f->plan names the file and line as an editor
 * reads them: "plan line N: why" -> "<file>:N: why" (else "<file>: why") */
static void plan_file_located(traj_fmu *f)
{
    char why[sizeof f->error];
    int line = 0, used = 0;
    memcpy(why, f->error, sizeof why);
    if (sscanf(why, "plan line %d: %n", &line, &used) == 1 && used > 0) {
        snprintf(f->error, sizeof f->error, "%.200s:%d: %s", f->plan, line, why + used);
    } else {
        snprintf(f->error, sizeof f->error, "%.200s: %s", f->plan, why);
    }
}

/* plan_data from the parameters (checked); 0 or -1 with the message */
static int build_plan(traj_fmu *f, const cosim_alloc *mem)
{
    static const char *const LIMITS[N_LIMITS] = {"velocity", "acceleration", "jerk", "snap",
                                                 "crackle", "pop"};
    double bounds[N_AXES][N_LIMITS], path[N_LIMITS];
    char name[48];
    int a, k, i;
    memset(&f->plan_data, 0, sizeof f->plan_data);
    if (!(isfinite(f->delay) && f->delay >= 0.0)) {
        return fail(f, "%s must be a finite number >= 0 s, got %s", "delay", f->delay);
    }
    if (f->plan[0] != '\0') {
        char *owned;
        const char *text;
        int rc;
        text = plan_text(f, mem, &owned);
        if (text == NULL) {
            return -1;
        }
        rc = traj_plan_parse(&f->plan_data, text, mem, f->error, sizeof f->error);
        if (owned != NULL) {
            mem->release(mem->ctx, owned);
            if (rc) {
                plan_file_located(f);
            }
        }
        if (rc) {
            return -1;
        }
    } else if (f->mission[0] != '\0') {
        if (strcmp(f->mission, "cube") != 0) {
            return cosim_fail(f->error, sizeof f->error, "mission must be one of cube (or "
                              "empty; waypoint files: cosim plan --waypoints FILE --plan-out "
                              "PLAN, then plan = PLAN), got '%s'", f->mission);
        }
        if (unused_move_parameter(f)) {
            return -1;
        }
        if (traj_plan_cube(&f->plan_data, f->mission_scale, mem, f->error, sizeof f->error)) {
            return -1;
        }
    } else {
        for (a = 0; a < N_AXES; a++) {
            snprintf(name, sizeof name, "start_%s", AXIS[a]);
            if (cosim_check_finite(f->error, sizeof f->error, name, f->start[a])) {
                return -1;
            }
            snprintf(name, sizeof name, "distance_%s", AXIS[a]);
            if (cosim_check_finite(f->error, sizeof f->error, name, f->distance[a])) {
                return -1;
            }
        }
        for (k = 0; k < N_LIMITS; k++) {
            for (a = 0; a <= N_AXES; a++) {
                double v = a < N_AXES ? f->limit[a][k] : f->path_limit[k];
                if (a < N_AXES) {
                    snprintf(name, sizeof name, "%s_limit_%s", LIMITS[k], AXIS[a]);
                } else {
                    snprintf(name, sizeof name, "path_%s_limit", LIMITS[k]);
                }
                if (!(isfinite(v) && v >= 0.0)) {
                    return fail(f, "%s must be a finite number >= 0 (0 = no limit), got %s",
                                name, v);
                }
                (a < N_AXES ? bounds[a] : path)[k] = v > 0.0 ? v : INFINITY;
            }
        }
        if (!(isfinite(f->period) && f->period > 0.0)) {
            return fail(f, "%s must be a finite number > 0 s: this FMU plans at a fixed period "
                        "(for a free period, a settling time, a target duration or suppressed "
                        "frequencies write the plan with cosim plan ... --plan-out FILE and "
                        "give it as plan), got %s", "period", f->period);
        }
        if (traj_plan_point_to_point(&f->plan_data, f->start, f->distance,
                                     (const double(*)[6])bounds, path, f->period, mem,
                                     f->error, sizeof f->error)) {
            return -1;
        }
    }
    for (i = 0; i < f->plan_data.n_axes; i++) {
        for (a = 0; a < N_AXES && strcmp(f->plan_data.axes[i], AXIS[a]) != 0; a++) {
        }
        if (a == N_AXES) {
            char axis[16];
            snprintf(axis, sizeof axis, "%s", f->plan_data.axes[i]);
            traj_plan_free(&f->plan_data, mem);
            return cosim_fail(f->error, sizeof f->error, "plan: axis '%s' is not one of this "
                              "FMU's axes x, y, z, psi", axis);
        }
        f->block[i] = a;
    }
    return 0;
}

/* the outputs at simulation time t: the plan's, or those of the replan in play */
static void outputs_at(traj_fmu *f, double t)
{
    double cols[7 * TRAJ_MAX_AXES];
    int i, r;
    if (f->replanned) {
        for (i = 0; i < N_AXES; i++) {
            traj_from_eval(&f->from[i], t - f->replan_time, f->y + 7 * i);
        }
        return;
    }
    traj_plan_columns(&f->plan_data, t - f->start_time - f->delay, cols);
    for (i = 0; i < f->plan_data.n_axes; i++) {
        for (r = 0; r < 7; r++) {
            f->y[7 * f->block[i] + r] = cols[7 * i + r];
        }
    }
}

/* Replan at time t (the start of a step): every axis from its reference state at t (position
 * .. pop: the outputs at t, bit for bit, so nothing jumps at the junction) to the target
 * inputs (psi: yaw rate 0), with traj_plan_from (from_state.c) at the period `period` within
 * the limit parameters (0 = none; x, y, z also within path_<derivative>_limit / sqrt 3: each
 * component within it keeps the norm within it, as cosim.trajectory.plan_from_axes with
 * norm=True). Synchronised by traj_plan_from_axes (from_state.c), the function
 * plan_from_axes calls: each axis alone, then every moving axis to the slowest one's
 * duration, or where an axis cannot last exactly that long, the least common one above it
 * (an axis that does not move stays).
 * A refusal (a state the limits cannot brake, a target velocity beyond the limit, ...) keeps
 * the motion in progress and leaves the reason as a notice (a warning in the log). */
static void replan_at(traj_fmu *f, double t)
{
    static const char *const LIMITS[N_LIMITS] = {"velocity", "acceleration", "jerk", "snap",
                                                 "crackle", "pop"};
    double start[N_AXES][7], bounds[N_AXES][N_LIMITS], slowest = 0.0, v;
    double saved[7 * N_AXES];
    char why[COSIM_MSG_LEN], b[40];
    const char *bad = NULL;
    int a, k;
    memcpy(saved, f->y, sizeof saved);
    outputs_at(f, t); /* the reference state at t, as the previous step's end gave it */
    memcpy(start, f->y, sizeof start);
    memcpy(f->y, saved, sizeof saved);
    why[0] = '\0';
    if (!(isfinite(f->period) && f->period > 0.0)) {
        snprintf(why, sizeof why, "period must be a finite number > 0 s, got %s",
                 cosim_repr(f->period, b, sizeof b));
    }
    for (a = 0; a < N_AXES && why[0] == '\0'; a++) {
        for (k = 0; k < N_LIMITS; k++) {
            v = f->limit[a][k];
            bounds[a][k] = v > 0.0 ? v : INFINITY;
            if (a < 3 && f->path_limit[k] > 0.0) {
                bounds[a][k] = fmin(bounds[a][k], f->path_limit[k] / sqrt(3.0));
            }
            if (!(v >= 0.0 && !isnan(f->path_limit[k]) && f->path_limit[k] >= 0.0)) {
                snprintf(why, sizeof why, "%s_limit_%s and path_%s_limit must be numbers >= 0",
                         LIMITS[k], AXIS[a], LIMITS[k]);
                break;
            }
        }
    }
    if (why[0] == '\0') { /* synchronised: traj_plan_from_axes, as plan_from_axes */
        double goal[N_AXES][2];
        traj_from_plan *next[N_AXES];
        int bad_axis;
        for (a = 0; a < N_AXES; a++) {
            goal[a][0] = f->target[a];
            goal[a][1] = a < 3 ? f->target[4 + a] : 0.0;
            next[a] = &f->next[a];
        }
        if (traj_plan_from_axes(N_AXES, &start[0][0], &goal[0][0], &bounds[0][0], f->period,
                                0.0, next, &bad_axis, why, sizeof why)) {
            bad = bad_axis >= 0 ? AXIS[bad_axis] : NULL;
            if (why[0] == '\0') {
                snprintf(why, sizeof why, "no plan");
            }
        }
        for (a = 0; a < N_AXES && why[0] == '\0'; a++) {
            slowest = fmax(slowest, f->next[a].duration);
        }
    }
    if (why[0] != '\0') {
        f->refused++;
        snprintf(f->error, sizeof f->error, "replan refused (the motion in progress "
                 "continues): %s%s%.200s", bad ? bad : "", bad ? ": " : "", why);
        return;
    }
    memcpy(f->from, f->next, sizeof f->from);
    f->replanned = 1;
    f->replan_time = t;
    f->motion_end = t + slowest;
    f->replans++;
}

static int init(void *m, double start_time, const cosim_fmu_env *env)
{
    traj_fmu *f = (traj_fmu *)m;
    int r;
    f->error[0] = '\0';
    for (r = 0; r < 7 * N_AXES; r++) {
        f->y[r] = 0.0;
    }
    f->start_time = start_time;
    f->replan_before = 0;
    f->replanned = 0;
    f->replans = f->refused = 0;
    if (build_plan(f, env)) {
        return -1;
    }
    f->motion_end = f->start_time + f->delay + f->plan_data.duration;
    outputs_at(f, start_time);
    return 0;
}

static int step(void *m, double t, double dt)
{
    traj_fmu *f = (traj_fmu *)m;
    if (f->replan && !f->replan_before) {
        replan_at(f, t);
    }
    f->replan_before = f->replan;
    outputs_at(f, t + dt);
    return 0;
}

static void release(void *m, const cosim_fmu_env *env)
{
    traj_plan_free(&((traj_fmu *)m)->plan_data, env);
}

/* after a copy from an FMU state: the plan again (the same parameters plan the same bits),
 * the outputs as copied */
static int relink(void *m, const cosim_fmu_env *env)
{
    traj_fmu *f = (traj_fmu *)m;
    return build_plan(f, env);
}

/* ------------------------------------------------------------------ model exchange */

static void me_outputs(void *m, double t)
{
    outputs_at((traj_fmu *)m, t);
}

static const cosim_fmu_me ME = {
    0, NULL, NULL,
    0, NULL, NULL, NULL,
    0, NULL,
    NULL, NULL, NULL, NULL, NULL, me_outputs, NULL,
};

static const cosim_fmu_model MODEL = {
    "trajectory",
    "Smooth time-optimal trajectory of x, y, z, psi up to pop (sinusoidal pop), C99",
    0.0, 16.0, 1e-2,
    sizeof(traj_fmu), offsetof(traj_fmu, error),
    variables, init, NULL, step, release, relink, NULL, &ME,
};

const cosim_fmu_model *cosim_fmu_trajectory(void)
{
    return &MODEL;
}
