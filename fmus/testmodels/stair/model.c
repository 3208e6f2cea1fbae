/* Stair: no continuous states; a counter that steps up by 1 at every time event.
 *
 *   counter (Integer output): 1 from the start, +1 at each time event
 *   y (Real output, 1)      : counter as a float
 *   label (String output)   : the counter as text, "step N"
 *   max_counter (Integer fixed parameter, default 10)
 *
 * Time events at every whole second after the start time (t = 1, 2, 3, ... s for a start at
 * 0; nextEventTime reports the next one). At the event where counter reaches max_counter
 * (t = max_counter - 1 s for a start at 0, i.e. 9 s by default) the model requests
 * terminateSimulation (model exchange: in the event update; co-simulation: the step ends
 * there). With max_counter <= 1 it requests it in the initial event update.
 */
#include <math.h>
#include <stdio.h>

#include "model.h"

struct Model {
    int32_t counter;
    int32_t max_counter;
    double y;
    double next_tick; /* s */
    char label[32];
};

static void set_label(Model *m) { snprintf(m->label, sizeof m->label, "step %d", (int)m->counter); }

size_t model_size(void) { return sizeof(struct Model); }

void set_start_values(Model *m) {
    m->counter = 1;
    m->max_counter = 10;
    m->y = 1.0;
    m->next_tick = 1.0;
    set_label(m);
}

ModelStatus model_initialize(Model *m, ModelContext *c) {
    m->next_tick = floor(c->time + 1e-9) + 1.0;
    return MODEL_OK;
}

ModelStatus calculate_values(Model *m, ModelContext *c) {
    (void)c;
    m->y = (double)m->counter;
    set_label(m);
    return MODEL_OK;
}

MODEL_NO_CONTINUOUS_STATES

MODEL_NO_EVENT_INDICATORS

ModelStatus event_update(Model *m, ModelContext *c) {
    if (c->time >= m->next_tick - 1e-9 * (1.0 + fabs(m->next_tick))) {
        m->counter++;
        m->next_tick += 1.0;
        if (c->log_events)
            model_log(c, MODEL_OK, "logEvents", "time event at t = %.17g: counter = %d", c->time,
                      (int)m->counter);
    }
    m->y = (double)m->counter;
    set_label(m);
    if (m->counter >= m->max_counter) {
        c->terminateSimulation = true;
        if (c->log_events)
            model_log(c, MODEL_OK, "logEvents",
                      "counter = %d reached max_counter at t = %.17g: terminating",
                      (int)m->counter, c->time);
    } else {
        c->nextEventTimeDefined = true;
        c->nextEventTime = m->next_tick;
    }
    return MODEL_OK;
}

ModelStatus get_float64(const Model *m, unsigned vr, double v[]) {
    if (vr != VR_y) return MODEL_ERROR;
    v[0] = m->y;
    return MODEL_OK;
}

ModelStatus set_float64(Model *m, ModelContext *c, unsigned vr, const double v[]) {
    (void)m;
    (void)c;
    (void)vr;
    (void)v;
    return MODEL_ERROR;
}

ModelStatus get_int32(const Model *m, unsigned vr, int32_t v[]) {
    switch (vr) {
    case VR_counter: v[0] = m->counter; return MODEL_OK;
    case VR_max_counter: v[0] = m->max_counter; return MODEL_OK;
    default: return MODEL_ERROR;
    }
}

ModelStatus set_int32(Model *m, ModelContext *c, unsigned vr, const int32_t v[]) {
    (void)c;
    switch (vr) {
    case VR_counter: m->counter = v[0]; return MODEL_OK;
    case VR_max_counter: m->max_counter = v[0]; return MODEL_OK;
    default: return MODEL_ERROR;
    }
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

ModelStatus get_string(const Model *m, unsigned vr, model_string v[]) {
    if (vr != VR_label) return MODEL_ERROR;
    v[0] = m->label;
    return MODEL_OK;
}

ModelStatus set_string(Model *m, ModelContext *c, unsigned vr, const model_string v[]) {
    (void)m;
    (void)c;
    (void)vr;
    (void)v;
    return MODEL_ERROR;
}
