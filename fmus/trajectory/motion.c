/* Multi-axis motions: x, y, z and yaw psi (up to TRAJ_MAX_AXES axes) moved together.
 *
 * A line runs one rest-to-rest profile s(t) of distance S along the straight line from
 * `start` to `end`: axis i is start_i + d_i s(t) with d_i = (end_i - start_i)/S, so every
 * axis starts and stops at the same instants and every derivative of every axis is the
 * profile's derivative times d_i. A hold stays at its point. A motion is segments one after
 * another (each starts where the previous one ends); before 0 it is at its start, from its
 * duration on at rest at its end. Columns are axis-major: x, vx, ax, jx, sx, cx, px, y, ...
 * The arithmetic is that of cosim/trajectory/multiaxis.py before the C core (d s + start).
 */
#include "trajectory.h"

#include <string.h>

enum { CHUNK = 256 };

void traj_line_columns(const traj_segment *seg, int n_axes, const double *s7, double *out)
{
    int a, r;
    for (a = 0; a < n_axes; a++) {
        double d = seg->direction[a];
        double *o = out + 7 * a;
        o[0] = d * s7[0] + seg->start[a];
        for (r = 1; r < 7; r++) {
            o[r] = d * s7[r];
        }
    }
}

void traj_line_apply(const traj_segment *seg, int n_axes, const double *s, size_t s_stride,
                     size_t n, double *out, size_t out_stride)
{
    int a, r;
    size_t j;
    for (a = 0; a < n_axes; a++) {
        double d = seg->direction[a], p0 = seg->start[a];
        for (r = 0; r < 7; r++) {
            double *o = out + ((size_t)r * n_axes + a) * out_stride;
            const double *sr = s + (size_t)r * s_stride;
            if (r == 0) {
                for (j = 0; j < n; j++) {
                    o[j] = d * sr[j] + p0;
                }
            } else {
                for (j = 0; j < n; j++) {
                    o[j] = d * sr[j];
                }
            }
        }
    }
}

static void rest_columns(int n_axes, const double *point, double *out)
{
    int a, r;
    for (a = 0; a < n_axes; a++) {
        out[7 * a] = point[a];
        for (r = 1; r < 7; r++) {
            out[7 * a + r] = 0.0;
        }
    }
}

static void rest_many(int n_axes, const double *point, size_t n, double *out, size_t stride)
{
    int a, r;
    size_t j;
    for (a = 0; a < n_axes; a++) {
        for (r = 0; r < 7; r++) {
            double *o = out + ((size_t)r * n_axes + a) * stride, v = r == 0 ? point[a] : 0.0;
            for (j = 0; j < n; j++) {
                o[j] = v;
            }
        }
    }
}

/* the line's s(t): its profile, or the profile through the shapers up to `level` (the
 * arithmetic of cosim.trajectory.shaping.ShapedProfile: 0 + a_1 s(t - t_1) + a_2 s(t - t_2)) */
static void shaped_eval(const traj_segment *seg, int level, double t, double *s7)
{
    double v[7];
    int i, r;
    if (level < 0) {
        traj_profile_eval(seg->profile, t, s7);
        return;
    }
    for (r = 0; r < 7; r++) {
        s7[r] = 0.0;
    }
    for (i = 0; i < seg->n_impulses[level]; i++) {
        double a = seg->shaper_amp[level][i];
        shaped_eval(seg, level - 1, t - seg->shaper_time[level][i], v);
        for (r = 0; r < 7; r++) {
            s7[r] = s7[r] + a * v[r];
        }
    }
}

void traj_segment_columns(const traj_segment *seg, int n_axes, double t, double *out)
{
    double s7[7];
    if (seg->kind == TRAJ_LINE) {
        shaped_eval(seg, seg->n_shapers - 1, t, s7);
        traj_line_columns(seg, n_axes, s7, out);
    } else {
        rest_columns(n_axes, seg->start, out);
    }
}

traj_columns traj_segment_columns_at(const traj_segment *seg, int n_axes, double t)
{
    traj_columns c;
    traj_segment_columns(seg, n_axes, t, c.v);
    return c;
}

void traj_segment_eval_many(const traj_segment *seg, int n_axes, const double *t, size_t n,
                            double *out, size_t out_stride)
{
    double s[7 * CHUNK];
    size_t i, j, c;
    int r;
    if (seg->kind != TRAJ_LINE) {
        rest_many(n_axes, seg->start, n, out, out_stride);
        return;
    }
    for (i = 0; i < n; i += c) {
        c = n - i < CHUNK ? n - i : CHUNK;
        if (seg->n_shapers == 0) {
            traj_profile_eval_many(seg->profile, t + i, c, s, CHUNK);
        } else {
            for (j = 0; j < c; j++) {
                double s7[7];
                shaped_eval(seg, seg->n_shapers - 1, t[i + j], s7);
                for (r = 0; r < 7; r++) {
                    s[(size_t)r * CHUNK + j] = s7[r];
                }
            }
        }
        traj_line_apply(seg, n_axes, s, CHUNK, c, out + i, out_stride);
    }
}

int traj_motion_init(traj_motion *m, int n_axes, int n_segments, const traj_segment *segments,
                     double *offsets, char *msg, size_t len)
{
    int k;
    if (n_axes < 1 || n_axes > TRAJ_MAX_AXES) {
        return cosim_fail(msg, len, "n_axes must be in 1..%d, got %d", TRAJ_MAX_AXES, n_axes);
    }
    if (n_segments < 1) {
        return cosim_fail(msg, len, "a motion needs at least one segment, got %d", n_segments);
    }
    offsets[0] = 0.0;
    for (k = 0; k < n_segments; k++) {
        const traj_segment *s = &segments[k];
        if ((s->kind != TRAJ_LINE && s->kind != TRAJ_HOLD) ||
            (s->kind == TRAJ_LINE && s->profile == NULL)) {
            return cosim_fail(msg, len, "segment %d: kind must be a hold or a line with a "
                              "profile", k);
        }
        if (cosim_check_non_negative(msg, len, "segment duration", s->duration)) {
            return -1;
        }
        offsets[k + 1] = offsets[k] + s->duration;
    }
    m->n_axes = n_axes, m->n_segments = n_segments, m->segments = segments;
    m->offsets = offsets, m->duration = offsets[n_segments];
    return 0;
}

/* bisect_right(offsets[1:], t), clipped to the last segment */
static int motion_segment(const traj_motion *m, double t)
{
    int lo = 0, hi = m->n_segments;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (t < m->offsets[mid + 1]) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    return lo > m->n_segments - 1 ? m->n_segments - 1 : lo;
}

void traj_motion_columns(const traj_motion *m, double t, double *out)
{
    int k, a;
    if (t >= m->duration) {
        rest_columns(m->n_axes, m->segments[m->n_segments - 1].end, out);
        return;
    }
    k = motion_segment(m, t);
    traj_segment_columns(&m->segments[k], m->n_axes, t - m->offsets[k], out);
    if (t < 0.0) {
        for (a = 0; a < m->n_axes; a++) {
            out[7 * a] = m->segments[0].start[a];
        }
    }
}

void traj_motion_eval_many(const traj_motion *m, const double *t, size_t n, double *out)
{
    double tt[CHUNK];
    const traj_segment *first = &m->segments[0], *last = &m->segments[m->n_segments - 1];
    size_t i = 0, j, c;
    while (i < n) {
        int k;
        if (t[i] < 0.0 || t[i] >= m->duration) { /* at rest before and after */
            rest_many(m->n_axes, t[i] < 0.0 ? first->start : last->end, 1, out + i, n);
            i++;
            continue;
        }
        k = motion_segment(m, t[i]);
        for (c = 1; i + c < n && c < CHUNK && t[i + c] >= 0.0 && t[i + c] < m->duration &&
                    motion_segment(m, t[i + c]) == k;
             c++) {
        }
        for (j = 0; j < c; j++) {
            tt[j] = t[i + j] - m->offsets[k];
        }
        traj_segment_eval_many(&m->segments[k], m->n_axes, tt, c, out + i, n);
        i += c;
    }
}

traj_columns traj_motion_columns_at(const traj_motion *m, double t)
{
    traj_columns c;
    traj_motion_columns(m, t, c.v);
    return c;
}
