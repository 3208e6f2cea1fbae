/* Dahlquist's test equation:
 *
 *   der(x) = -k*x     x (1), state, start 1 (initial="exact"); k = 1 (1/s, fixed parameter)
 *
 * Analytic solution x(t) = x(t0)*exp(-k*(t - t0)): for solver accuracy tests. Output x
 * (continuous). No events. Continuous state vector: x = (x).
 */
#include "model.h"

struct Model {
    double x, k;
};

size_t model_size(void) { return sizeof(struct Model); }

void set_start_values(Model *m) {
    m->x = 1.0;
    m->k = 1.0;
}

ModelStatus model_initialize(Model *m, ModelContext *c) {
    (void)m;
    (void)c;
    return MODEL_OK;
}

ModelStatus calculate_values(Model *m, ModelContext *c) {
    (void)m;
    (void)c;
    return MODEL_OK;
}

void get_continuous_states(const Model *m, double x[]) { x[0] = m->x; }

void set_continuous_states(Model *m, const double x[]) { m->x = x[0]; }

ModelStatus get_derivatives(Model *m, ModelContext *c, double dx[]) {
    (void)c;
    dx[0] = -m->k * m->x;
    return MODEL_OK;
}

MODEL_NO_EVENT_INDICATORS

MODEL_NO_EVENT_UPDATE

ModelStatus get_float64(const Model *m, unsigned vr, double v[]) {
    switch (vr) {
    case VR_x: v[0] = m->x; return MODEL_OK;
    case VR_der_x: v[0] = -m->k * m->x; return MODEL_OK;
    case VR_k: v[0] = m->k; return MODEL_OK;
    default: return MODEL_ERROR;
    }
}

ModelStatus set_float64(Model *m, ModelContext *c, unsigned vr, const double v[]) {
    (void)c;
    switch (vr) {
    case VR_x: m->x = v[0]; return MODEL_OK;
    case VR_k: m->k = v[0]; return MODEL_OK;
    default: return MODEL_ERROR;
    }
}

MODEL_NO_ACCESSORS(float32, float)
MODEL_NO_ACCESSORS(int8, int8_t)
MODEL_NO_ACCESSORS(uint8, uint8_t)
MODEL_NO_ACCESSORS(int16, int16_t)
MODEL_NO_ACCESSORS(uint16, uint16_t)
MODEL_NO_ACCESSORS(int32, int32_t)
MODEL_NO_ACCESSORS(uint32, uint32_t)
MODEL_NO_ACCESSORS(int64, int64_t)
MODEL_NO_ACCESSORS(uint64, uint64_t)
MODEL_NO_ACCESSORS(boolean, bool)
MODEL_NO_ACCESSORS(string, model_string)
