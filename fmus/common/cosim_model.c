/* Error reporting, parameter checks and CPython-compatible helpers (see cosim_model.h). */
#include "cosim_model.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int cosim_fail(char *msg, size_t len, const char *fmt, ...)
{
    if (msg != NULL && len > 0) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(msg, len, fmt, ap);
        va_end(ap);
    }
    return -1;
}

const char *cosim_repr(double x, char *buf, size_t len)
{
    int digits;
    if (isnan(x)) {
        snprintf(buf, len, "nan");
        return buf;
    }
    if (isinf(x)) {
        snprintf(buf, len, x > 0 ? "inf" : "-inf");
        return buf;
    }
    for (digits = 1; digits <= 17; digits++) { /* the shortest string that reads back as x */
        snprintf(buf, len, "%.*g", digits, x);
        if (strtod(buf, NULL) == x) {
            break;
        }
    }
    if (strpbrk(buf, ".en") == NULL && strlen(buf) + 2 < len) {
        strcat(buf, ".0"); /* Python writes floats with integral values as 2.0 */
    }
    return buf;
}

/* CPython 3.11 Modules/mathmodule.c vector_norm() for n = 2: scale by a power of two,
 * square and sum without rounding error (fma), one square root with a differential
 * correction. Correctly rounded in all but vanishingly rare cases, as math.hypot is; the
 * binding's tests check it against math.hypot on random inputs. */
typedef struct {
    double hi, lo;
} dl_t;

static dl_t dl_fast_sum(double a, double b)
{
    dl_t r;
    r.hi = a + b;
    r.lo = (a - r.hi) + b;
    return r;
}

static dl_t dl_mul(double x, double y)
{
    dl_t r;
    r.hi = x * y;
    r.lo = fma(x, y, -r.hi);
    return r;
}

static double vector_norm(int n, double *vec, double max, int found_nan)
{
    double x, h, scale, csum = 1.0, frac1 = 0.0, frac2 = 0.0;
    dl_t pr, sm;
    int max_e, i;
    if (isinf(max)) {
        return max;
    }
    if (found_nan) {
        return NAN;
    }
    if (max == 0.0 || n <= 1) {
        return max;
    }
    frexp(max, &max_e);
    if (max_e < -1023) {
        for (i = 0; i < n; i++) {
            vec[i] /= 2.2250738585072014e-308; /* DBL_MIN: subnormals to normals */
        }
        return 2.2250738585072014e-308 * vector_norm(n, vec, max / 2.2250738585072014e-308, 0);
    }
    scale = ldexp(1.0, -max_e);
    for (i = 0; i < n; i++) {
        x = vec[i] * scale;
        pr = dl_mul(x, x);
        sm = dl_fast_sum(csum, pr.hi);
        csum = sm.hi;
        frac1 += pr.lo;
        frac2 += sm.lo;
    }
    h = sqrt(csum - 1.0 + (frac1 + frac2));
    pr = dl_mul(-h, h);
    sm = dl_fast_sum(csum, pr.hi);
    csum = sm.hi;
    frac1 += pr.lo;
    frac2 += sm.lo;
    x = csum - 1.0 + (frac1 + frac2);
    h += x / (2.0 * h);
    return h / scale;
}

double cosim_hypot(double x, double y)
{
    double v[2];
    v[0] = x;
    v[1] = y;
    return cosim_norm(2, v);
}

double cosim_norm(int n, const double *x)
{
    double v[COSIM_NORM_MAX], max = 0.0;
    int i, found_nan = 0, found_inf = 0;
    if (n < 0 || n > COSIM_NORM_MAX) {
        return NAN;
    }
    for (i = 0; i < n; i++) {
        v[i] = fabs(x[i]);
        found_nan |= isnan(v[i]);
        found_inf |= isinf(v[i]);
        if (v[i] > max) {
            max = v[i];
        }
    }
    if (found_inf) {
        return INFINITY;
    }
    return vector_norm(n, v, max, found_nan);
}

int cosim_check_finite(char *msg, size_t len, const char *name, double v)
{
    char b[40];
    if (!isfinite(v)) {
        return cosim_fail(msg, len, "%s must be a finite number, got %s", name,
                          cosim_repr(v, b, sizeof b));
    }
    return 0;
}

int cosim_check_positive(char *msg, size_t len, const char *name, double v)
{
    char b[40];
    if (!isfinite(v) || !(v > 0.0)) {
        return cosim_fail(msg, len, "%s must be a finite number > 0, got %s", name,
                          cosim_repr(v, b, sizeof b));
    }
    return 0;
}

int cosim_check_non_negative(char *msg, size_t len, const char *name, double v)
{
    char b[40];
    if (!isfinite(v) || !(v >= 0.0)) {
        return cosim_fail(msg, len, "%s must be a finite number >= 0, got %s", name,
                          cosim_repr(v, b, sizeof b));
    }
    return 0;
}

int cosim_check_range(char *msg, size_t len, const char *name, double v, double lo, double hi)
{
    char b[40], bl[40], bh[40];
    if (!isfinite(v) || !(lo <= v && v <= hi)) {
        return cosim_fail(msg, len, "%s must be in [%s, %s], got %s", name,
                          cosim_repr(lo, bl, sizeof bl), cosim_repr(hi, bh, sizeof bh),
                          cosim_repr(v, b, sizeof b));
    }
    return 0;
}

int cosim_check_flag(char *msg, size_t len, const char *name, int v)
{
    if (v != 0 && v != 1) {
        return cosim_fail(msg, len, "%s must be 0 or 1, got %d", name, v);
    }
    return 0;
}

void cosim_apply_defaults(void *base, const cosim_variable *vars, size_t n, int inputs_too)
{
    size_t i;
    for (i = 0; i < n; i++) {
        const cosim_variable *v = &vars[i];
        char *at = (char *)base + v->offset;
        if (v->causality == COSIM_OUTPUT || (v->causality == COSIM_INPUT && !inputs_too)) {
            continue;
        }
        if (v->type == COSIM_REAL) {
            memcpy(at, &v->start, sizeof(double));
        } else if (v->type != COSIM_STRING) {
            int k = (int)v->start;
            memcpy(at, &k, sizeof(int));
        }
    }
}

int cosim_choice_index(const char *choices, const char *name)
{
    size_t n = strlen(name);
    int i = 0;
    const char *p = choices;
    while (p != NULL && *p != '\0') {
        const char *bar = strchr(p, '|');
        size_t len = bar != NULL ? (size_t)(bar - p) : strlen(p);
        if (len == n && strncmp(p, name, n) == 0) {
            return i;
        }
        p = bar != NULL ? bar + 1 : NULL;
        i++;
    }
    return -1;
}

const char *cosim_choice_name(const char *choices, int i, char *buf, size_t len)
{
    const char *p = choices;
    int k;
    if (len == 0) {
        return buf;
    }
    buf[0] = '\0';
    for (k = 0; p != NULL && k < i; k++) {
        p = strchr(p, '|');
        p = p != NULL ? p + 1 : NULL;
    }
    if (p != NULL && i >= 0) {
        const char *bar = strchr(p, '|');
        size_t n = bar != NULL ? (size_t)(bar - p) : strlen(p);
        if (n >= len) {
            n = len - 1;
        }
        memcpy(buf, p, n);
        buf[n] = '\0';
    }
    return buf;
}

long cosim_substeps(double dt, double max_substep)
{
    double n = ceil(dt / max_substep - 1e-9);
    return n < 1.0 ? 1 : (long)n;
}

void cosim_rk4_step(int n, double *s, double h, cosim_rhs f, const void *ctx)
{
    double k1[16], k2[16], k3[16], k4[16], t[16], hh = 0.5 * h, h6 = h / 6.0;
    int i;
    f(ctx, s, k1);
    for (i = 0; i < n; i++) {
        t[i] = s[i] + hh * k1[i];
    }
    f(ctx, t, k2);
    for (i = 0; i < n; i++) {
        t[i] = s[i] + hh * k2[i];
    }
    f(ctx, t, k3);
    for (i = 0; i < n; i++) {
        t[i] = s[i] + h * k3[i];
    }
    f(ctx, t, k4);
    for (i = 0; i < n; i++) {
        s[i] = s[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}
