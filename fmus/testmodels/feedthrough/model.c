/* Feedthrough: one input and one output of every type, output = input (direct feedthrough),
 * and parameters of several types that feed outputs. No states, no events.
 *
 *   float64_continuous_in -> float64_continuous_out   (FMI 2: Real, continuous)
 *   float64_discrete_in   -> float64_discrete_out     (FMI 2: Real, discrete)
 *   float32_continuous_in -> float32_continuous_out   (FMI 3 only)
 *   int8/uint8/int16/uint16/uint32/int64/uint64_in -> ..._out   (FMI 3 only)
 *   int32_in -> int32_out                             (FMI 2: Integer)
 *   boolean_in -> boolean_out, string_in -> string_out
 *   enum_in -> enum_out (type Options: 1 "Option 1", 2 "Option 2", 3 "Option 3"; FMI 2
 *                        Integer access, FMI 3 Int64 access; other values are refused)
 *   p_real -> p_real_out, p_integer -> p_integer_out, p_boolean -> p_boolean_out,
 *   p_string -> p_string_out                          (parameters -> discrete outputs)
 *   y_array[3] = (1, 2, 3) * float64_continuous_in    (FMI 3, builder option array_out)
 *
 * Strings hold at most MODEL_STRING_MAX characters (a longer one is refused with an error).
 */
#include <string.h>

#include "model.h"

#define FT_NUMERIC(X)                                                                         \
    X(float32, float, float32_continuous)                                                     \
    X(int8, int8_t, int8)                                                                     \
    X(uint8, uint8_t, uint8)                                                                  \
    X(int16, int16_t, int16)                                                                  \
    X(uint16, uint16_t, uint16)                                                               \
    X(int32, int32_t, int32)                                                                  \
    X(uint32, uint32_t, uint32)                                                               \
    X(uint64, uint64_t, uint64)

#define FT_FIELDS(N, CT, V) CT V##_in, V##_out;

struct Model {
    double float64_continuous_in, float64_continuous_out;
    double float64_discrete_in, float64_discrete_out;
    FT_NUMERIC(FT_FIELDS)
    int64_t int64_in, int64_out;
    bool boolean_in, boolean_out;
    char string_in[MODEL_STRING_MAX + 1], string_out[MODEL_STRING_MAX + 1];
    int64_t enum_in, enum_out;
    double p_real, p_real_out;
    int32_t p_integer, p_integer_out;
    bool p_boolean, p_boolean_out;
    char p_string[MODEL_STRING_MAX + 1], p_string_out[MODEL_STRING_MAX + 1];
    double y_array[3];
};

size_t model_size(void) { return sizeof(struct Model); }

ModelStatus calculate_values(Model *m, ModelContext *c) {
    (void)c;
    m->float64_continuous_out = m->float64_continuous_in;
    m->float64_discrete_out = m->float64_discrete_in;
#define FT_COPY(N, CT, V) m->V##_out = m->V##_in;
    FT_NUMERIC(FT_COPY)
#undef FT_COPY
    m->int64_out = m->int64_in;
    m->boolean_out = m->boolean_in;
    memcpy(m->string_out, m->string_in, sizeof m->string_out);
    m->enum_out = m->enum_in;
    m->p_real_out = m->p_real;
    m->p_integer_out = m->p_integer;
    m->p_boolean_out = m->p_boolean;
    memcpy(m->p_string_out, m->p_string, sizeof m->p_string_out);
    m->y_array[0] = 1.0 * m->float64_continuous_in;
    m->y_array[1] = 2.0 * m->float64_continuous_in;
    m->y_array[2] = 3.0 * m->float64_continuous_in;
    return MODEL_OK;
}

void set_start_values(Model *m) {
    memset(m, 0, sizeof *m); /* every input 0 / false / "" */
    m->enum_in = 1;
    m->p_real = 1.5;
    m->p_integer = 7;
    m->p_boolean = true;
    model_copy_string(m->p_string, "hello");
    calculate_values(m, NULL);
}

ModelStatus model_initialize(Model *m, ModelContext *c) {
    (void)m;
    (void)c;
    return MODEL_OK;
}

MODEL_NO_CONTINUOUS_STATES

MODEL_NO_EVENT_INDICATORS

MODEL_NO_EVENT_UPDATE

ModelStatus get_float64(const Model *m, unsigned vr, double v[]) {
    switch (vr) {
    case VR_float64_continuous_in: v[0] = m->float64_continuous_in; return MODEL_OK;
    case VR_float64_continuous_out: v[0] = m->float64_continuous_out; return MODEL_OK;
    case VR_float64_discrete_in: v[0] = m->float64_discrete_in; return MODEL_OK;
    case VR_float64_discrete_out: v[0] = m->float64_discrete_out; return MODEL_OK;
    case VR_p_real: v[0] = m->p_real; return MODEL_OK;
    case VR_p_real_out: v[0] = m->p_real_out; return MODEL_OK;
    case VR_y_array: memcpy(v, m->y_array, sizeof m->y_array); return MODEL_OK;
    default: return MODEL_ERROR;
    }
}

ModelStatus set_float64(Model *m, ModelContext *c, unsigned vr, const double v[]) {
    (void)c;
    switch (vr) {
    case VR_float64_continuous_in: m->float64_continuous_in = v[0]; return MODEL_OK;
    case VR_float64_discrete_in: m->float64_discrete_in = v[0]; return MODEL_OK;
    case VR_p_real: m->p_real = v[0]; return MODEL_OK;
    default: return MODEL_ERROR;
    }
}

/* the numeric types with one input and one output each */
#define FT_ACCESSORS(N, CT, V)                                                                \
    ModelStatus get_##N(const Model *m, unsigned vr, CT v[]) {                                \
        switch (vr) {                                                                         \
        case VR_##V##_in: v[0] = m->V##_in; return MODEL_OK;                                  \
        case VR_##V##_out: v[0] = m->V##_out; return MODEL_OK;                                \
        default: return FT_EXTRA_GET_##N(m, vr, v);                                           \
        }                                                                                     \
    }                                                                                         \
    ModelStatus set_##N(Model *m, ModelContext *c, unsigned vr, const CT v[]) {               \
        (void)c;                                                                              \
        if (vr != VR_##V##_in) return FT_EXTRA_SET_##N(m, vr, v);                             \
        m->V##_in = v[0];                                                                     \
        return MODEL_OK;                                                                      \
    }

/* int32 also has the Integer parameter and its output */
static ModelStatus extra_get_int32(const Model *m, unsigned vr, int32_t v[]) {
    switch (vr) {
    case VR_p_integer: v[0] = m->p_integer; return MODEL_OK;
    case VR_p_integer_out: v[0] = m->p_integer_out; return MODEL_OK;
    default: return MODEL_ERROR;
    }
}
static ModelStatus extra_set_int32(Model *m, unsigned vr, const int32_t v[]) {
    if (vr != VR_p_integer) return MODEL_ERROR;
    m->p_integer = v[0];
    return MODEL_OK;
}
#define FT_NONE(m, vr, v) ((void)(m), (void)(vr), (void)(v), MODEL_ERROR)
#define FT_EXTRA_GET_float32 FT_NONE
#define FT_EXTRA_SET_float32 FT_NONE
#define FT_EXTRA_GET_int8 FT_NONE
#define FT_EXTRA_SET_int8 FT_NONE
#define FT_EXTRA_GET_uint8 FT_NONE
#define FT_EXTRA_SET_uint8 FT_NONE
#define FT_EXTRA_GET_int16 FT_NONE
#define FT_EXTRA_SET_int16 FT_NONE
#define FT_EXTRA_GET_uint16 FT_NONE
#define FT_EXTRA_SET_uint16 FT_NONE
#define FT_EXTRA_GET_int32 extra_get_int32
#define FT_EXTRA_SET_int32 extra_set_int32
#define FT_EXTRA_GET_uint32 FT_NONE
#define FT_EXTRA_SET_uint32 FT_NONE
#define FT_EXTRA_GET_uint64 FT_NONE
#define FT_EXTRA_SET_uint64 FT_NONE

FT_NUMERIC(FT_ACCESSORS)

/* int64: the Int64 pair and the enumeration (FMI 3 accesses enumerations as Int64) */
ModelStatus get_int64(const Model *m, unsigned vr, int64_t v[]) {
    switch (vr) {
    case VR_int64_in: v[0] = m->int64_in; return MODEL_OK;
    case VR_int64_out: v[0] = m->int64_out; return MODEL_OK;
    case VR_enum_in: v[0] = m->enum_in; return MODEL_OK;
    case VR_enum_out: v[0] = m->enum_out; return MODEL_OK;
    default: return MODEL_ERROR;
    }
}

ModelStatus set_int64(Model *m, ModelContext *c, unsigned vr, const int64_t v[]) {
    switch (vr) {
    case VR_int64_in: m->int64_in = v[0]; return MODEL_OK;
    case VR_enum_in:
        if (v[0] < 1 || v[0] > 3) {
            model_log(c, MODEL_ERROR, "logStatusError",
                      "enum_in = %lld is not an item of Options (1, 2, 3)", (long long)v[0]);
            return MODEL_ERROR;
        }
        m->enum_in = v[0];
        return MODEL_OK;
    default: return MODEL_ERROR;
    }
}

ModelStatus get_boolean(const Model *m, unsigned vr, bool v[]) {
    switch (vr) {
    case VR_boolean_in: v[0] = m->boolean_in; return MODEL_OK;
    case VR_boolean_out: v[0] = m->boolean_out; return MODEL_OK;
    case VR_p_boolean: v[0] = m->p_boolean; return MODEL_OK;
    case VR_p_boolean_out: v[0] = m->p_boolean_out; return MODEL_OK;
    default: return MODEL_ERROR;
    }
}

ModelStatus set_boolean(Model *m, ModelContext *c, unsigned vr, const bool v[]) {
    (void)c;
    switch (vr) {
    case VR_boolean_in: m->boolean_in = v[0]; return MODEL_OK;
    case VR_p_boolean: m->p_boolean = v[0]; return MODEL_OK;
    default: return MODEL_ERROR;
    }
}

ModelStatus get_string(const Model *m, unsigned vr, model_string v[]) {
    switch (vr) {
    case VR_string_in: v[0] = m->string_in; return MODEL_OK;
    case VR_string_out: v[0] = m->string_out; return MODEL_OK;
    case VR_p_string: v[0] = m->p_string; return MODEL_OK;
    case VR_p_string_out: v[0] = m->p_string_out; return MODEL_OK;
    default: return MODEL_ERROR;
    }
}

ModelStatus set_string(Model *m, ModelContext *c, unsigned vr, const model_string v[]) {
    char *dst;
    switch (vr) {
    case VR_string_in: dst = m->string_in; break;
    case VR_p_string: dst = m->p_string; break;
    default: return MODEL_ERROR;
    }
    if (!model_copy_string(dst, v[0])) {
        model_log(c, MODEL_ERROR, "logStatusError", "a string longer than %d characters",
                  MODEL_STRING_MAX);
        return MODEL_ERROR;
    }
    return MODEL_OK;
}
