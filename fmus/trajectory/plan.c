/* Plans the trajectory FMU plays: the plan text format, the paper's cube mission and the
 * synchronised point-to-point move at a fixed period, all as one traj_plan (segments over
 * profiles, in storage from the host's allocator).
 *
 * The plan text (format 1), written by `cosim plan --plan-out FILE` (cosim/trajectory/
 * planfile.py) with every number in %.17g, so that the doubles read back are the planner's:
 *
 *   cosim-plan 1
 *   axes x y z psi                  the axis names (1..8)
 *   sequence 4                      optional: n segments played one after the other
 *   line start <n> end <n> distance D period P gain G widths <k = 2..4> [shaper <a t>...]...
 *   hold duration T at <n>
 *
 * `#` starts a comment line. A line runs the profile (distance D, period P, gain G, widths;
 * optionally convolved with impulse trains a_i at t_i, innermost `shaper` first: ZV/ZVD
 * input shaping) along start + (end - start)/D s(t); a hold stays at its point. Without
 * `sequence` the plan is one segment evaluated on its own (a lone line ends at
 * start + (end - start)/D D, as cosim.trajectory.multiaxis.StraightLine does); a sequence is
 * at its first start before 0 and exactly at its last end from its duration on
 * (Concatenation). Numbers are read in the C locale whatever the host's.
 */
#include "trajectory.h"

#include <ctype.h>
#include <locale.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum { MAX_TOKEN = 64 };

typedef struct {
    const char *p;    /* next character */
    int line;         /* of the text, from 1 */
    char *msg;
    size_t len;
} reader;

/* the next token of the current text line into tok ("" at the end of the line) */
static int next_token(reader *r, char *tok)
{
    size_t n = 0;
    while (*r->p == ' ' || *r->p == '\t' || *r->p == '\r') {
        r->p++;
    }
    while (*r->p != '\0' && !isspace((unsigned char)*r->p)) {
        if (n + 1 >= MAX_TOKEN) {
            return cosim_fail(r->msg, r->len, "plan line %d: token longer than %d characters",
                              r->line, MAX_TOKEN - 1);
        }
        tok[n++] = *r->p++;
    }
    tok[n] = '\0';
    return 0;
}

/* to the start of the next non-empty, non-comment line; 0 at the end of the text */
static int next_line(reader *r, int first)
{
    if (!first) {
        while (*r->p != '\0' && *r->p != '\n') {
            r->p++;
        }
    }
    for (;;) {
        const char *q;
        if (*r->p == '\n') {
            r->p++;
            r->line++;
        } else if (first) {
            first = 0;
        }
        q = r->p;
        while (*q == ' ' || *q == '\t' || *q == '\r') {
            q++;
        }
        if (*q == '\0') {
            r->p = q;
            return 0;
        }
        if (*q != '\n' && *q != '#') {
            r->p = q;
            return 1;
        }
        while (*q != '\0' && *q != '\n') {
            q++;
        }
        r->p = q;
        if (*q == '\0') {
            return 0;
        }
    }
}

/* strtod in the C locale: the text's '.' becomes the locale's decimal point */
static int parse_number(reader *r, const char *tok, const char *what, double *out)
{
    char buf[MAX_TOKEN + 8], *end;
    const char *point = localeconv()->decimal_point;
    size_t i, j = 0;
    for (i = 0; tok[i] != '\0' && j + 8 < sizeof buf; i++) {
        if (tok[i] == '.' && point != NULL && strcmp(point, ".") != 0) {
            size_t k;
            for (k = 0; point[k] != '\0' && j + 1 < sizeof buf; k++) {
                buf[j++] = point[k];
            }
        } else {
            buf[j++] = tok[i];
        }
    }
    buf[j] = '\0';
    *out = strtod(buf, &end);
    if (tok[0] == '\0' || *end != '\0' || !isfinite(*out)) {
        return cosim_fail(r->msg, r->len, "plan line %d: %s must be a finite number, got '%s'",
                          r->line, what, tok);
    }
    return 0;
}

static int read_numbers(reader *r, const char *what, int n, double *out)
{
    char tok[MAX_TOKEN];
    int i;
    for (i = 0; i < n; i++) {
        if (next_token(r, tok) || parse_number(r, tok, what, &out[i])) {
            return -1;
        }
    }
    return 0;
}

static int expect(reader *r, const char *keyword)
{
    char tok[MAX_TOKEN];
    if (next_token(r, tok)) {
        return -1;
    }
    if (strcmp(tok, keyword) != 0) {
        return cosim_fail(r->msg, r->len, "plan line %d: expected '%s', got '%s'", r->line,
                          keyword, tok);
    }
    return 0;
}

static int is_number_start(const char *tok)
{
    return tok[0] != '\0' && (isdigit((unsigned char)tok[0]) || tok[0] == '-' || tok[0] == '+' ||
                              tok[0] == '.');
}

/* one `line ...` into seg and pr (without the keyword) */
static int read_line_segment(reader *r, int n_axes, traj_segment *seg, traj_profile *pr)
{
    char tok[MAX_TOKEN];
    double distance, period, gain, widths[TRAJ_MAX_BOXES];
    int k = 0, a;
    memset(seg, 0, sizeof *seg);
    seg->kind = TRAJ_LINE;
    if (expect(r, "start") || read_numbers(r, "start", n_axes, seg->start) ||
        expect(r, "end") || read_numbers(r, "end", n_axes, seg->end) ||
        expect(r, "distance") || read_numbers(r, "distance", 1, &distance) ||
        expect(r, "period") || read_numbers(r, "period", 1, &period) ||
        expect(r, "gain") || read_numbers(r, "gain", 1, &gain) || expect(r, "widths")) {
        return -1;
    }
    for (;;) {
        if (next_token(r, tok)) {
            return -1;
        }
        if (!is_number_start(tok)) {
            break;
        }
        if (k == TRAJ_MAX_BOXES) {
            return cosim_fail(r->msg, r->len, "plan line %d: widths: at most %d values",
                              r->line, TRAJ_MAX_BOXES);
        }
        if (parse_number(r, tok, "widths", &widths[k++])) {
            return -1;
        }
    }
    if (distance == 0.0) {
        return cosim_fail(r->msg, r->len, "plan line %d: distance must be non-zero", r->line);
    }
    if (traj_profile_init(pr, distance, period, gain, widths, k, r->msg, r->len)) {
        char inner[COSIM_MSG_LEN];
        snprintf(inner, sizeof inner, "%s", r->msg);
        return cosim_fail(r->msg, r->len, "plan line %d: %s", r->line, inner);
    }
    seg->profile = pr;
    seg->duration = pr->duration;
    while (strcmp(tok, "shaper") == 0) {
        int level = seg->n_shapers, m = 0;
        if (level == TRAJ_MAX_SHAPERS) {
            return cosim_fail(r->msg, r->len, "plan line %d: at most %d shapers", r->line,
                              TRAJ_MAX_SHAPERS);
        }
        for (;;) {
            if (next_token(r, tok)) {
                return -1;
            }
            if (!is_number_start(tok)) {
                break;
            }
            if (m == TRAJ_MAX_IMPULSES) {
                return cosim_fail(r->msg, r->len, "plan line %d: a shaper has at most %d "
                                  "impulses", r->line, TRAJ_MAX_IMPULSES);
            }
            if (parse_number(r, tok, "shaper amplitude", &seg->shaper_amp[level][m]) ||
                read_numbers(r, "shaper time", 1, &seg->shaper_time[level][m])) {
                return -1;
            }
            if (seg->shaper_time[level][m] < (m ? seg->shaper_time[level][m - 1] : 0.0) ||
                (m == 0 && seg->shaper_time[level][0] != 0.0)) {
                return cosim_fail(r->msg, r->len, "plan line %d: shaper times must start at 0 "
                                  "and not decrease", r->line);
            }
            m++;
        }
        if (m == 0) {
            return cosim_fail(r->msg, r->len, "plan line %d: a shaper needs impulses "
                              "(amplitude time pairs)", r->line);
        }
        seg->n_impulses[level] = m;
        seg->n_shapers = level + 1;
        seg->duration = seg->duration + seg->shaper_time[level][m - 1];
    }
    if (tok[0] != '\0') {
        return cosim_fail(r->msg, r->len, "plan line %d: unexpected '%s' after the widths",
                          r->line, tok);
    }
    for (a = 0; a < n_axes; a++) {
        seg->direction[a] = (seg->end[a] - seg->start[a]) / distance;
    }
    return 0;
}

static int read_hold(reader *r, int n_axes, traj_segment *seg)
{
    char tok[MAX_TOKEN];
    int a;
    memset(seg, 0, sizeof *seg);
    seg->kind = TRAJ_HOLD;
    if (expect(r, "duration") || read_numbers(r, "duration", 1, &seg->duration) ||
        expect(r, "at") || read_numbers(r, "at", n_axes, seg->start) || next_token(r, tok)) {
        return -1;
    }
    if (tok[0] != '\0') {
        return cosim_fail(r->msg, r->len, "plan line %d: unexpected '%s' after the point",
                          r->line, tok);
    }
    if (!(seg->duration >= 0.0)) {
        return cosim_fail(r->msg, r->len, "plan line %d: duration must be >= 0", r->line);
    }
    for (a = 0; a < n_axes; a++) {
        seg->end[a] = seg->start[a];
    }
    return 0;
}

/* storage for n segments (and as many profiles) */
static int plan_alloc(traj_plan *plan, int n, const cosim_alloc *mem, char *msg, size_t len)
{
    size_t bytes = (size_t)n * (sizeof(traj_segment) + sizeof(traj_profile)) +
                   (size_t)(n + 1) * sizeof(double);
    char *block = (char *)mem->alloc(mem->ctx, bytes);
    if (block == NULL) {
        return cosim_fail(msg, len, "plan: out of memory (%lu bytes)", (unsigned long)bytes);
    }
    plan->storage = block;
    plan->profiles = (traj_profile *)(void *)block;
    plan->segments = (traj_segment *)(void *)(block + (size_t)n * sizeof(traj_profile));
    plan->offsets = (double *)(void *)(block + (size_t)n * (sizeof(traj_profile) +
                                                              sizeof(traj_segment)));
    return 0;
}

void traj_plan_free(traj_plan *plan, const cosim_alloc *mem)
{
    if (plan->storage != NULL) {
        mem->release(mem->ctx, plan->storage);
    }
    memset(plan, 0, sizeof *plan);
}

static int plan_finish(traj_plan *plan, char *msg, size_t len)
{
    if (plan->sequence) {
        if (traj_motion_init(&plan->motion, plan->n_axes, plan->n_segments, plan->segments,
                             plan->offsets, msg, len)) {
            return -1;
        }
        plan->duration = plan->motion.duration;
    } else {
        plan->duration = plan->segments[0].duration;
    }
    return 0;
}

int traj_plan_parse(traj_plan *plan, const char *text, const cosim_alloc *mem, char *msg,
                    size_t len)
{
    reader r;
    char tok[MAX_TOKEN];
    double version;
    int n = 1, k, count;
    memset(plan, 0, sizeof *plan);
    r.p = text, r.line = 1, r.msg = msg, r.len = len;
    if (!next_line(&r, 1) || next_token(&r, tok) || strcmp(tok, "cosim-plan") != 0) {
        return cosim_fail(msg, len, "plan line %d: the text must start with 'cosim-plan 1'",
                          r.line);
    }
    if (read_numbers(&r, "the format version", 1, &version)) {
        return -1;
    }
    if (version != 1.0) {
        return cosim_fail(msg, len, "plan line %d: format version %g is not supported (this "
                          "FMU reads format 1)", r.line, version);
    }
    if (!next_line(&r, 0) || expect(&r, "axes")) {
        return cosim_fail(msg, len, "plan line %d: expected 'axes <names>' after the header",
                          r.line);
    }
    for (;;) {
        if (next_token(&r, tok)) {
            return -1;
        }
        if (tok[0] == '\0') {
            break;
        }
        if (plan->n_axes == TRAJ_MAX_AXES || strlen(tok) >= sizeof plan->axes[0]) {
            return cosim_fail(msg, len, "plan line %d: at most %d axes with names of at most "
                              "%d characters", r.line, TRAJ_MAX_AXES,
                              (int)sizeof plan->axes[0] - 1);
        }
        for (k = 0; k < plan->n_axes; k++) {
            if (strcmp(plan->axes[k], tok) == 0) {
                return cosim_fail(msg, len, "plan line %d: axis '%s' given twice", r.line, tok);
            }
        }
        strcpy(plan->axes[plan->n_axes++], tok);
    }
    if (plan->n_axes == 0) {
        return cosim_fail(msg, len, "plan line %d: axes: at least one axis name", r.line);
    }
    if (!next_line(&r, 0)) {
        return cosim_fail(msg, len, "plan line %d: no segment after the axes", r.line);
    }
    {
        const char *save = r.p;
        if (next_token(&r, tok)) {
            return -1;
        }
        if (strcmp(tok, "sequence") == 0) {
            double v;
            if (read_numbers(&r, "sequence", 1, &v)) {
                return -1;
            }
            if (!(v >= 1.0 && v <= 1e6 && v == floor(v))) {
                return cosim_fail(msg, len, "plan line %d: sequence must be a count of "
                                  "segments >= 1, got %g", r.line, v);
            }
            n = (int)v;
            plan->sequence = 1;
            if (!next_line(&r, 0)) {
                return cosim_fail(msg, len, "plan line %d: sequence %d but no segment follows",
                                  r.line, n);
            }
        } else {
            r.p = save;
        }
    }
    if (plan_alloc(plan, n, mem, msg, len)) {
        return -1;
    }
    for (count = 0; count < n; count++) {
        int rc;
        if (count > 0 && !next_line(&r, 0)) {
            rc = cosim_fail(msg, len, "plan line %d: sequence %d but only %d segments", r.line,
                            n, count);
            traj_plan_free(plan, mem);
            return rc;
        }
        rc = next_token(&r, tok);
        if (!rc && strcmp(tok, "line") == 0) {
            rc = read_line_segment(&r, plan->n_axes, &plan->segments[count],
                                   &plan->profiles[count]);
        } else if (!rc && strcmp(tok, "hold") == 0) {
            rc = read_hold(&r, plan->n_axes, &plan->segments[count]);
        } else if (!rc) {
            rc = cosim_fail(msg, len, "plan line %d: expected 'line' or 'hold', got '%s'",
                            r.line, tok);
        }
        if (rc) {
            traj_plan_free(plan, mem);
            return -1;
        }
    }
    plan->n_segments = n;
    if (next_line(&r, 0)) {
        int line = r.line;
        traj_plan_free(plan, mem);
        return cosim_fail(msg, len, "plan line %d: more segments than %s", line,
                          n > 1 ? "the sequence count" : "one (use 'sequence <n>')");
    }
    if (plan_finish(plan, msg, len)) {
        traj_plan_free(plan, mem);
        return -1;
    }
    return 0;
}

/* ------------------------------------------------------------------ built-in plans */

static void set_axes(traj_plan *plan)
{
    static const char *const names[4] = {"x", "y", "z", "psi"};
    int a;
    plan->n_axes = 4;
    for (a = 0; a < 4; a++) {
        strcpy(plan->axes[a], names[a]);
    }
}

static int line_between(traj_segment *seg, traj_profile *pr, const double *start,
                        const double *end, double distance, const double *bounds, double period,
                        char *msg, size_t len)
{
    double gain, widths[4];
    int a;
    traj_optimal_windows(distance, bounds, period, &gain, widths);
    if (traj_profile_init(pr, distance, period, gain, widths, 4, msg, len)) {
        return -1;
    }
    memset(seg, 0, sizeof *seg);
    seg->kind = TRAJ_LINE;
    seg->profile = pr;
    seg->duration = pr->duration;
    for (a = 0; a < 4; a++) {
        seg->start[a] = start[a];
        seg->end[a] = end[a];
        seg->direction[a] = (end[a] - start[a]) / distance;
    }
    return 0;
}

static void hold_at(traj_segment *seg, const double *point, double duration)
{
    int a;
    memset(seg, 0, sizeof *seg);
    seg->kind = TRAJ_HOLD;
    seg->duration = duration;
    for (a = 0; a < 4; a++) {
        seg->start[a] = seg->end[a] = point[a];
    }
}

/* cosim.trajectory.missions.cube_mission: (0, 0, 0, 0) to (64 s, 64 s, 64 s, 2 pi) at P = 1 s
 * with no limits (the paper's base parametrisation), 1 s dwell, back, 1 s hold */
int traj_plan_cube(traj_plan *plan, double scale, const cosim_alloc *mem, char *msg,
                   size_t len)
{
    const double none[6] = {INFINITY, INFINITY, INFINITY, INFINITY, INFINITY, INFINITY};
    double edge, origin[4] = {0.0, 0.0, 0.0, 0.0}, corner[4];
    memset(plan, 0, sizeof *plan);
    if (cosim_check_positive(msg, len, "mission_scale", scale)) {
        return -1;
    }
    edge = 64.0 * scale;
    corner[0] = corner[1] = corner[2] = edge;
    corner[3] = 2.0 * COSIM_PI;
    set_axes(plan);
    if (plan_alloc(plan, 4, mem, msg, len)) {
        return -1;
    }
    plan->sequence = 1;
    plan->n_segments = 4;
    if (line_between(&plan->segments[0], &plan->profiles[0], origin, corner, edge, none, 1.0,
                     msg, len)) {
        traj_plan_free(plan, mem);
        return -1;
    }
    hold_at(&plan->segments[1], corner, 1.0);
    plan->segments[2] = plan->segments[0]; /* the same profile, back */
    plan->segments[2].kind = TRAJ_LINE;
    {
        int a;
        for (a = 0; a < 4; a++) {
            plan->segments[2].start[a] = corner[a];
            plan->segments[2].end[a] = origin[a];
            plan->segments[2].direction[a] = (origin[a] - corner[a]) / edge;
        }
    }
    hold_at(&plan->segments[3], origin, 1.0);
    if (plan_finish(plan, msg, len)) {
        traj_plan_free(plan, mem);
        return -1;
    }
    return 0;
}

/* The reference length and the limits on s(t) of a straight line by d[n_axes]
 * (cosim.trajectory.multiaxis._line_profile and profile_limits): the reference is the
 * Euclidean norm of the displacement of the axes in the bit mask `path_axes` (or, when they
 * do not move, the largest |d_a|); axis a moves d_a s/reference, so its order-k limit L
 * bounds s^(k) by L reference/|d_a|, and the path norm moves norm s/reference
 * (path_bounds NULL = none). axis_bounds[a][6] (INFINITY = none; NULL = no axis limits).
 * 0, or -1 (start = end: *reference = 0; or a bound that is not > 0) with one line in msg. */
int traj_line_bounds(int n_axes, const double *d, const double (*axis_bounds)[6],
                     const double *path_bounds, unsigned path_axes, double *reference,
                     double *bound, char *msg, size_t len)
{
    static const char *const names[6] = {"velocity", "acceleration", "jerk", "snap", "crackle",
                                         "pop"};
    double trans[TRAJ_MAX_AXES], norm, ref = 0.0;
    int a, k, n_trans = 0;
    *reference = 0.0;
    for (a = 0; a < n_axes; a++) {
        if (path_axes >> a & 1u) {
            trans[n_trans++] = d[a];
        }
    }
    norm = n_trans ? cosim_norm(n_trans, trans) : 0.0;
    ref = norm;
    if (ref == 0.0) { /* a pure rotation: the largest displacement */
        for (a = 0; a < n_axes; a++) {
            ref = cosim_pymax(ref, fabs(d[a]));
        }
    }
    if (ref == 0.0) {
        return cosim_fail(msg, len, "start and end coincide: a point-to-point move needs a "
                          "displacement");
    }
    *reference = ref;
    for (k = 0; k < 6; k++) { /* cosim.trajectory.multiaxis.profile_limits */
        bound[k] = INFINITY;
        for (a = 0; axis_bounds != NULL && a < n_axes; a++) {
            if (d[a] != 0.0 && !isinf(axis_bounds[a][k])) {
                bound[k] = cosim_pymin(bound[k], axis_bounds[a][k] * ref / fabs(d[a]));
            }
        }
        if (path_bounds != NULL && norm > 0.0 && !isinf(path_bounds[k])) {
            bound[k] = cosim_pymin(bound[k], path_bounds[k] * ref / norm);
        }
        if (!(bound[k] > 0.0)) {
            char b[40];
            return cosim_fail(msg, len, "%s must be a finite number > 0, got %s", names[k],
                              cosim_repr(bound[k], b, sizeof b));
        }
    }
    return 0;
}

/* cosim.trajectory.multiaxis.point_to_point at a fixed period: start[4], distance[4] (end =
 * start + distance), per-axis limits axis_bounds[4][6] and path_bounds[6] (INFINITY = none) */
int traj_plan_point_to_point(traj_plan *plan, const double *start, const double *distance,
                             const double (*axis_bounds)[6], const double *path_bounds,
                             double period, const cosim_alloc *mem, char *msg, size_t len)
{
    double end[4], d[4], reference, bound[6];
    int a, moved = 0;
    memset(plan, 0, sizeof *plan);
    set_axes(plan);
    for (a = 0; a < 4; a++) {
        end[a] = start[a] + distance[a];
        d[a] = end[a] - start[a];
        moved |= distance[a] != 0.0;
    }
    if (plan_alloc(plan, 1, mem, msg, len)) {
        return -1;
    }
    plan->n_segments = 1;
    if (!moved) { /* at rest at the start */
        hold_at(&plan->segments[0], start, 0.0);
        return plan_finish(plan, msg, len);
    }
    if (traj_line_bounds(4, d, axis_bounds, path_bounds, 7u, &reference, bound, msg, len) ||
        line_between(&plan->segments[0], &plan->profiles[0], start, end, reference, bound,
                     period, msg, len) ||
        plan_finish(plan, msg, len)) {
        traj_plan_free(plan, mem);
        return -1;
    }
    return 0;
}

/* ------------------------------------------------------------------ evaluation */

void traj_plan_columns(const traj_plan *plan, double t, double *out)
{
    if (plan->sequence) {
        traj_motion_columns(&plan->motion, t, out);
    } else {
        traj_segment_columns(&plan->segments[0], plan->n_axes, t, out);
    }
}
