/* The GUID of an FMU from its variable table (see cosim_fmu.h). */
#include "cosim_fmu.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* 64-bit FNV-1a over bytes, continued from h */
static unsigned long long fnv1a(unsigned long long h, const void *data, size_t n)
{
    const unsigned char *p = (const unsigned char *)data;
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= p[i];
        h *= 1099511628211ULL;
    }
    return h;
}

static unsigned long long fnv_text(unsigned long long h, const char *s)
{
    return fnv1a(h, s != NULL ? s : "", (s != NULL ? strlen(s) : 0) + 1);
}

/* an integer, as decimal digits (independent of byte order and locale) */
static unsigned long long fnv_int(unsigned long long h, long long v)
{
    char num[24];
    snprintf(num, sizeof num, "%lld", v);
    return fnv_text(h, num);
}

/* a double exactly, as sign, binary exponent and 53-bit integer mantissa */
static unsigned long long fnv_real(unsigned long long h, double x)
{
    int e = 0;
    double m;
    if (isnan(x)) {
        return fnv_text(h, "nan");
    }
    if (isinf(x)) {
        return fnv_text(h, x > 0 ? "inf" : "-inf");
    }
    m = frexp(x, &e);
    h = fnv_int(h, e);
    return fnv_int(h, (long long)ldexp(m, 53));
}

const char *cosim_fmu_guid(const cosim_fmu_model *model, char *buf, size_t len)
{
    /* two independent streams (different offset bases) make 128 bits */
    unsigned long long h[2] = {14695981039346656037ULL, 0x6c62272e07bb0142ULL};
    size_t n, i;
    int k;
    const cosim_variable *v = model->variables(&n);
    for (k = 0; k < 2; k++) {
        h[k] = fnv_text(h[k], "cosim-fmu 1");
        h[k] = fnv_text(h[k], model->identifier);
        h[k] = fnv_text(h[k], model->no_fmu_state != NULL ? "no FMU state" : "FMU state");
        if (model->me != NULL) { /* the model-exchange interface: a description with it and
                                    a binary without (or with other states) refuse each other */
            const cosim_fmu_me *me = model->me;
            h[k] = fnv_text(h[k], "model exchange");
            h[k] = fnv_int(h[k], (long long)me->n_states);
            for (i = 0; i < me->n_states; i++) {
                h[k] = fnv_int(h[k], me->state_vr[i]);
                h[k] = fnv_text(h[k], me->der_unit[i]);
            }
            h[k] = fnv_int(h[k], (long long)me->n_indicators);
            for (i = 0; i < me->n_indicators; i++) {
                h[k] = fnv_text(h[k], me->indicator_name[i]);
                h[k] = fnv_text(h[k], me->indicator_unit[i]);
                h[k] = fnv_text(h[k], me->indicator_description[i]);
            }
            h[k] = fnv_int(h[k], (long long)me->n_direct);
            for (i = 0; i < me->n_direct; i++) {
                h[k] = fnv_int(h[k], me->direct_vr[i]);
            }
        }
        for (i = 0; i < n; i++) {
            h[k] = fnv_text(h[k], v[i].name);
            h[k] = fnv_text(h[k], v[i].unit);
            h[k] = fnv_text(h[k], v[i].description);
            h[k] = fnv_int(h[k], v[i].type);
            h[k] = fnv_int(h[k], v[i].causality);
            h[k] = fnv_int(h[k], v[i].variability);
            h[k] = fnv_real(h[k], v[i].start);
            h[k] = fnv_text(h[k], v[i].text);
        }
    }
    snprintf(buf, len, "{%08lx-%04lx-%04lx-%04lx-%012llx}", (unsigned long)(h[0] >> 32),
             (unsigned long)((h[0] >> 16) & 0xffffUL), (unsigned long)(h[0] & 0xffffUL),
             (unsigned long)(h[1] >> 48), h[1] & 0xffffffffffffULL);
    return buf;
}
