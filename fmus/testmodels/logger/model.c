/* Logger: y = u, with messages, for testing a master's logging and error handling.
 *
 *   u (Real continuous input), y = u (Real continuous output, direct feedthrough)
 *   fail_at (s, fixed parameter, default -1 = never)
 *
 * Every evaluation of y with u < 0 logs the warning "u is negative" (fmi2Warning /
 * fmi3Warning, category logStatusWarning) and answers fmi2Warning / fmi3Warning: in
 * co-simulation once per fmi2DoStep/fmi3DoStep (the evaluation at the step's end; the model
 * has no states, so one internal step per communication step), in model exchange at the first
 * get after u or the time changed. When fail_at >= 0 and the time reaches it (t >= fail_at),
 * the evaluation fails with a logged error ("t = ... reached fail_at = ..."): fmi2DoStep /
 * fmi3DoStep (or, in model exchange, the get) returns fmi2Error / fmi3Error and the instance
 * is in state Error.
 */
#include "model.h"

struct Model {
    double u, y, fail_at;
};

size_t model_size(void) { return sizeof(struct Model); }

void set_start_values(Model *m) {
    m->u = 0.0;
    m->y = 0.0;
    m->fail_at = -1.0;
}

ModelStatus model_initialize(Model *m, ModelContext *c) {
    (void)m;
    (void)c;
    return MODEL_OK;
}

ModelStatus calculate_values(Model *m, ModelContext *c) {
    if (m->fail_at >= 0.0 && c->time >= m->fail_at) {
        model_log(c, MODEL_ERROR, "logStatusError", "t = %.17g reached fail_at = %.17g", c->time,
                  m->fail_at);
        return MODEL_ERROR;
    }
    m->y = m->u;
    if (m->u < 0.0) {
        model_log(c, MODEL_WARNING, "logStatusWarning", "u is negative");
        return MODEL_WARNING;
    }
    return MODEL_OK;
}

MODEL_NO_CONTINUOUS_STATES

MODEL_NO_EVENT_INDICATORS

MODEL_NO_EVENT_UPDATE

ModelStatus get_float64(const Model *m, unsigned vr, double v[]) {
    switch (vr) {
    case VR_u: v[0] = m->u; return MODEL_OK;
    case VR_y: v[0] = m->y; return MODEL_OK;
    case VR_fail_at: v[0] = m->fail_at; return MODEL_OK;
    default: return MODEL_ERROR;
    }
}

ModelStatus set_float64(Model *m, ModelContext *c, unsigned vr, const double v[]) {
    (void)c;
    switch (vr) {
    case VR_u: m->u = v[0]; return MODEL_OK;
    case VR_fail_at: m->fail_at = v[0]; return MODEL_OK;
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
