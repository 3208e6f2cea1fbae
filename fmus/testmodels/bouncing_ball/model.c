/* Bouncing ball: a ball falls from height h under gravity g and bounces on the ground with
 * coefficient of restitution e.
 *
 *   der(h) = v        h: height (m), state, start 1 (initial="exact": a master may set it)
 *   der(v) = g        v: velocity (m/s, up is positive), state, start 0
 *                     g = -9.81 m/s2 (fixed parameter), e = 0.7 (1, tunable parameter)
 *
 * Event indicator z = h. At the state event where h has crossed below 0 while falling
 * (h <= 0 and v < 0): h := 0, v := -e*v, bounces += 1. When the speed after a bounce is below
 * v_min = 0.1 m/s (fixed parameter), the ball stops: h = 0, v = 0, the derivatives are zero and
 * the indicator is held at 1 (no more events). Outputs: h, v (continuous), bounces (Integer).
 * Continuous state vector: x = (h, v).
 */
#include "model.h"

struct Model {
    double h, v;   /* m, m/s */
    double g;      /* m/s2 */
    double e;      /* 1 */
    double v_min;  /* m/s */
    int32_t bounces;
    bool stopped;
};

size_t model_size(void) { return sizeof(struct Model); }

void set_start_values(Model *m) {
    m->h = 1.0;
    m->v = 0.0;
    m->g = -9.81;
    m->e = 0.7;
    m->v_min = 0.1;
    m->bounces = 0;
    m->stopped = false;
}

ModelStatus model_initialize(Model *m, ModelContext *c) {
    if (m->e < 0.0 || m->e > 1.0) {
        model_log(c, MODEL_ERROR, "logStatusError", "e = %g is not in [0, 1]", m->e);
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

ModelStatus calculate_values(Model *m, ModelContext *c) {
    (void)m; /* the outputs are the states */
    (void)c;
    return MODEL_OK;
}

void get_continuous_states(const Model *m, double x[]) {
    x[0] = m->h;
    x[1] = m->v;
}

void set_continuous_states(Model *m, const double x[]) {
    m->h = x[0];
    m->v = x[1];
}

ModelStatus get_derivatives(Model *m, ModelContext *c, double dx[]) {
    (void)c;
    dx[0] = m->stopped ? 0.0 : m->v;
    dx[1] = m->stopped ? 0.0 : m->g;
    return MODEL_OK;
}

void get_event_indicators(const Model *m, double z[]) { z[0] = m->stopped ? 1.0 : m->h; }

ModelStatus event_update(Model *m, ModelContext *c) {
    if (!m->stopped && m->h <= 0.0 && m->v < 0.0) {
        m->h = 0.0;
        m->v = -m->e * m->v;
        m->bounces++;
        if (m->v < m->v_min) {
            m->v = 0.0;
            m->stopped = true;
        }
        c->valuesOfContinuousStatesChanged = true;
        if (c->log_events)
            model_log(c, MODEL_OK, "logEvents", "bounce %d at t = %.17g: v = %g m/s%s",
                      (int)m->bounces, c->time, m->v, m->stopped ? " (the ball stops)" : "");
    }
    return MODEL_OK;
}

ModelStatus get_float64(const Model *m, unsigned vr, double v[]) {
    switch (vr) {
    case VR_h: v[0] = m->h; return MODEL_OK;
    case VR_der_h: v[0] = m->stopped ? 0.0 : m->v; return MODEL_OK;
    case VR_v: v[0] = m->v; return MODEL_OK;
    case VR_der_v: v[0] = m->stopped ? 0.0 : m->g; return MODEL_OK;
    case VR_g: v[0] = m->g; return MODEL_OK;
    case VR_e: v[0] = m->e; return MODEL_OK;
    case VR_v_min: v[0] = m->v_min; return MODEL_OK;
    default: return MODEL_ERROR;
    }
}

ModelStatus set_float64(Model *m, ModelContext *c, unsigned vr, const double v[]) {
    switch (vr) {
    case VR_h: m->h = v[0]; return MODEL_OK;
    case VR_v: m->v = v[0]; return MODEL_OK;
    case VR_g: m->g = v[0]; return MODEL_OK;
    case VR_e:
        if (v[0] < 0.0 || v[0] > 1.0) {
            model_log(c, MODEL_ERROR, "logStatusError", "e = %g is not in [0, 1]", v[0]);
            return MODEL_ERROR;
        }
        m->e = v[0];
        return MODEL_OK;
    case VR_v_min: m->v_min = v[0]; return MODEL_OK;
    default: return MODEL_ERROR;
    }
}

ModelStatus get_int32(const Model *m, unsigned vr, int32_t v[]) {
    if (vr != VR_bounces) return MODEL_ERROR;
    v[0] = m->bounces;
    return MODEL_OK;
}

ModelStatus set_int32(Model *m, ModelContext *c, unsigned vr, const int32_t v[]) {
    (void)c;
    if (vr != VR_bounces) return MODEL_ERROR;
    m->bounces = v[0];
    return MODEL_OK;
}

MODEL_NO_ACCESSORS(float32, float)
MODEL_NO_ACCESSORS(int8, int8_t)
MODEL_NO_ACCESSORS(uint8, uint8_t)
MODEL_NO_ACCESSORS(int16, int16_t)
MODEL_NO_ACCESSORS(uint16, uint16_t)
MODEL_NO_ACCESSORS(uint32, uint32_t)
MODEL_NO_ACCESSORS(int64, int64_t)
MODEL_NO_ACCESSORS(uint64, uint64_t)
MODEL_NO_ACCESSORS(boolean, bool)
MODEL_NO_ACCESSORS(string, model_string)
