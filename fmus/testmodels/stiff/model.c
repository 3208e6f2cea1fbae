/* Stiff: the Van der Pol oscillator with a large damping parameter mu.
 *
 *   der(x0) = x1                          x0 (1), state, start 2 (initial="exact")
 *   der(x1) = mu*(1 - x0^2)*x1 - x0       x1 (1/s), state, start 0
 *   mu = 1000 (1, fixed parameter)
 *
 * From (2, 0) the solution follows the slow manifold x1 ~ x0 / (mu*(1 - x0^2)), on which
 * ln(x0) - x0^2/2 = ln(2) - 2 + t/mu, while the fast direction has the eigenvalue
 * ~ mu*(1 - x0^2) = -3000 1/s at x0 = 2: explicit (forward) Euler with h = 1e-3 s is unstable
 * (|1 + h*lambda| = 2) and diverges within a second of model time, a BDF solver (CVODE) is
 * fine. Non-finite states give an error (get_derivatives), so a diverging explicit solver
 * fails loudly. With mu = 1 the model is the ordinary (non-stiff) Van der Pol oscillator.
 * Continuous state vector: x = (x0, x1). No events.
 */
#include <math.h>

#include "model.h"

struct Model {
    double x0, x1, mu;
};

size_t model_size(void) { return sizeof(struct Model); }

void set_start_values(Model *m) {
    m->x0 = 2.0;
    m->x1 = 0.0;
    m->mu = 1000.0;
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

void get_continuous_states(const Model *m, double x[]) {
    x[0] = m->x0;
    x[1] = m->x1;
}

void set_continuous_states(Model *m, const double x[]) {
    m->x0 = x[0];
    m->x1 = x[1];
}

static double der_x1(const Model *m) { return m->mu * (1.0 - m->x0 * m->x0) * m->x1 - m->x0; }

ModelStatus get_derivatives(Model *m, ModelContext *c, double dx[]) {
    if (!isfinite(m->x0) || !isfinite(m->x1)) {
        model_log(c, MODEL_ERROR, "logStatusError",
                  "the states are not finite at t = %.17g (x0 = %g, x1 = %g): the solver "
                  "diverged on this stiff model (mu = %g)",
                  c->time, m->x0, m->x1, m->mu);
        return MODEL_ERROR;
    }
    dx[0] = m->x1;
    dx[1] = der_x1(m);
    return MODEL_OK;
}

MODEL_NO_EVENT_INDICATORS

MODEL_NO_EVENT_UPDATE

ModelStatus get_float64(const Model *m, unsigned vr, double v[]) {
    switch (vr) {
    case VR_x0: v[0] = m->x0; return MODEL_OK;
    case VR_der_x0: v[0] = m->x1; return MODEL_OK;
    case VR_x1: v[0] = m->x1; return MODEL_OK;
    case VR_der_x1: v[0] = der_x1(m); return MODEL_OK;
    case VR_mu: v[0] = m->mu; return MODEL_OK;
    default: return MODEL_ERROR;
    }
}

ModelStatus set_float64(Model *m, ModelContext *c, unsigned vr, const double v[]) {
    (void)c;
    switch (vr) {
    case VR_x0: m->x0 = v[0]; return MODEL_OK;
    case VR_x1: m->x1 = v[0]; return MODEL_OK;
    case VR_mu: m->mu = v[0]; return MODEL_OK;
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
