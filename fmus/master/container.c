/* The container of an exported co-simulation (see container.h): its configuration, its
 * children, their initialisation and the steps of the C master loop.
 *
 * Initialization Mode is that of cosim/run/backend.py (instantiate, initialise,
 * settle_initial_inputs), call for call:
 *   per child, in the scenario's order: fmi2SetupExperiment(toleranceDefined = false, 0,
 *     start, stopDefined = true, stop), the scenario's parameters in its order (a value the
 *     host set replaces the scenario's; the host's other parameters follow), then
 *     fmi2EnterInitializationMode;
 *   at the outer exit: the unconnected inputs the container exposes are set (their start
 *     values unless the host set them); every child's outputs are read; then, in the order of
 *     the direct dependencies (init order), each child with connected inputs gets them from
 *     its sources' outputs (factor * value + offset) when they differ from what it was given
 *     last, and its outputs are read again; passes repeat while an input an output depends on
 *     (feed-through) moved by more than INIT_ULPS units in the last place, at most INIT_PASSES;
 *     then every child leaves Initialization Mode in the scenario's order and its outputs are
 *     the values at the start time.
 * A step of the host (t, H) is cosim_loop_advance over the communication steps from the
 * current point to t + H (H a whole number of the scenario's step h; the scenario's last step
 * ends at its stop time exactly, as in the native run).
 *
 * With --threads N (a Jacobi scenario: one level) each communication step is stepped by N
 * threads, the calling one included: thread t runs cosim_loop_advance over its own units (a
 * loop of its own over the same children, with its own copy of the values at t_k), then the
 * calling thread copies each unit's outputs into the values at t_k+1. Every unit gets the
 * values it gets in one thread, in the same calls: the results are the same bits. The threads
 * start when the container leaves Initialization Mode and are joined in fmi2FreeInstance.
 *
 * Nothing is written to any file. */
#define _GNU_SOURCE /* RTLD_DEEPBIND */
#include "container.h"

#include <dlfcn.h>
#include <pthread.h>
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2/fmi2.h"
#include "fmi3/fmi3.h"

#if defined(__aarch64__)
#define COSIM_FMI3_ARCH "aarch64"
#else
#define COSIM_FMI3_ARCH "x86_64"
#endif
#if defined(__APPLE__)
#define COSIM_FMI3_PLATFORM COSIM_FMI3_ARCH "-darwin"
#else
#define COSIM_FMI3_PLATFORM COSIM_FMI3_ARCH "-linux"
#endif
#if defined(__APPLE__)
#define COSIM_FMI_PLATFORM "darwin64"
#define COSIM_SHLIB_SUFFIX ".dylib"
#else
#define COSIM_FMI_PLATFORM "linux64"
#define COSIM_SHLIB_SUFFIX ".so"
#endif

#define INIT_ULPS 4   /* cosim/run/backend.py: INIT_ULPS */
#define INIT_PASSES 50 /* cosim/run/backend.py: INIT_PASSES */

/* the names of FMI 2.0 section 4.2.4 (FMI 3.0's Step Mode is stepComplete) */
static const char *const STATE_NAMES[] = {"instantiated", "initializationMode", "stepComplete",
                                          "terminated", "error", "fatal"};

/* ------------------------------------------------------------------ logging */
static void log_text(cc_container *cc, int status, const char *category, const char *text)
{
    char out[2048];
    size_t i, n = 0;
    if (cc->log == NULL) {
        return;
    }
    if (!cc->logging && status < 1) {
        return;
    }
    for (i = 0; text[i] != '\0' && n + 2 < sizeof out; i++) {
        out[n++] = text[i];
        if (text[i] == '%' && cc->printf_log) { /* the host formats it: keep a '%' */
            out[n++] = '%';
        }
    }
    out[n] = '\0';
    cc->log(cc->log_env, cc->instance != NULL ? cc->instance : "?", status, category, out);
}

static void vlog(cc_container *cc, int status, const char *category, const char *component,
                 const char *fmt, va_list ap)
{
    char text[1800];
    size_t n = 0;
    if (component != NULL) {
        n = (size_t)snprintf(text, sizeof text, "[%s] ", component);
        if (n >= sizeof text) {
            n = sizeof text - 1;
        }
    }
    vsnprintf(text + n, sizeof text - n, fmt, ap);
    log_text(cc, status, category, text);
}

/* a message already formatted, with its component's name */
static void cc_log_text(cc_container *cc, int status, const char *category,
                        const char *component, const char *text)
{
    char out[1800];
    snprintf(out, sizeof out, "[%s] %s", component, text);
    log_text(cc, status, category, out);
}

void cc_log(cc_container *cc, int status, const char *component, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(cc, status, status >= 3 ? "logStatusError" : status >= 1 ? "logStatusWarning" : "cosim",
         component, fmt, ap);
    va_end(ap);
}

/* the children's logger (fmi2CallbackLogger): their messages with their component's name */
static void child_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                         fmi2String category, fmi2String message, ...)
{
    cc_child *ch = env;
    va_list ap;
    (void)instance;
    if (ch == NULL || ch->owner == NULL || message == NULL) {
        return;
    }
    va_start(ap, message);
    vlog(ch->owner, (int)status, category != NULL ? category : "", ch->name, message, ap);
    va_end(ap);
}

static void *child_alloc(size_t n, size_t size) { return calloc(n, size); }

/* the outer interface's name of a call (written with its FMI 2.0 name) */
static const char *outer(const cc_container *cc, const char *fmi2_name)
{
    static const char *const names[][2] = {
        {"fmi2SetupExperiment", "fmi3EnterInitializationMode"},
        {"fmi2EnterInitializationMode", "fmi3EnterInitializationMode"},
        {"fmi2ExitInitializationMode", "fmi3ExitInitializationMode"},
        {"fmi2DoStep", "fmi3DoStep"},
        {"fmi2Terminate", "fmi3Terminate"},
        {"fmi2Reset", "fmi3Reset"},
        {"fmi2GetFMUstate", "fmi3GetFMUState"},
        {"fmi2SetFMUstate", "fmi3SetFMUState"},
        {"fmi2FreeFMUstate", "fmi3FreeFMUState"},
    };
    size_t i;
    if (cc->printf_log) {
        return fmi2_name;
    }
    for (i = 0; i < sizeof names / sizeof names[0]; i++) {
        if (strcmp(names[i][0], fmi2_name) == 0) {
            return names[i][1];
        }
    }
    return fmi2_name;
}

int cc_allowed(cc_container *cc, const char *call, unsigned mask)
{
    if (cc == NULL) {
        return 0;
    }
    if (mask & (1u << cc->state)) {
        return 1;
    }
    cc_log(cc, 3, NULL, "%s is not allowed in state %s", call, STATE_NAMES[cc->state]);
    return 0;
}

/* ------------------------------------------------------------------ the configuration */
typedef struct {
    char *p;
    int bad;
    const char *what;
} reader;

static char *token(reader *r)
{
    char *start;
    while (*r->p == ' ' || *r->p == '\n' || *r->p == '\t' || *r->p == '\r') {
        r->p++;
    }
    if (*r->p == '\0') {
        r->bad = 1;
        return NULL;
    }
    start = r->p;
    while (*r->p != '\0' && *r->p != ' ' && *r->p != '\n' && *r->p != '\t' && *r->p != '\r') {
        r->p++;
    }
    if (*r->p != '\0') {
        *r->p++ = '\0';
    }
    return start;
}

static void expect(reader *r, const char *word)
{
    char *t = token(r);
    if (t == NULL || strcmp(t, word) != 0) {
        if (!r->bad) {
            r->what = word;
        }
        r->bad = 1;
    }
}

static double number(reader *r)
{
    char *t = token(r), *end;
    double x;
    if (t == NULL) {
        return 0.0;
    }
    x = strtod(t, &end);
    if (*end != '\0') {
        r->bad = 1;
    }
    return x;
}

static size_t count(reader *r)
{
    double x = number(r);
    if (!(x >= 0.0 && x < 1e9) || x != floor(x)) {
        r->bad = 1;
        return 0;
    }
    return (size_t)x;
}

static int hexval(char c)
{
    if (c >= '0' && c <= '9') {
        return c - '0';
    }
    if (c >= 'a' && c <= 'f') {
        return c - 'a' + 10;
    }
    if (c >= 'A' && c <= 'F') {
        return c - 'A' + 10;
    }
    return -1;
}

/* a string: '=' then its UTF-8 bytes percent-encoded (cosim/export_fmu.py: _text) */
static char *text(reader *r)
{
    char *t = token(r), *out;
    size_t i, n = 0;
    if (t == NULL || t[0] != '=') {
        r->bad = 1;
        return NULL;
    }
    out = malloc(strlen(t) + 1);
    if (out == NULL) {
        r->bad = 1;
        return NULL;
    }
    for (i = 1; t[i] != '\0'; i++) {
        if (t[i] == '%' && hexval(t[i + 1]) >= 0 && hexval(t[i + 2]) >= 0) {
            out[n++] = (char)(hexval(t[i + 1]) * 16 + hexval(t[i + 2]));
            i += 2;
        } else {
            out[n++] = t[i];
        }
    }
    out[n] = '\0';
    return out;
}

static void value(reader *r, int type, cc_value *v)
{
    v->type = type;
    if (type == CC_REAL) {
        v->real = number(r);
    } else if (type == CC_INTEGER || type == CC_BOOLEAN) {
        v->integer = (int)number(r);
    } else if (type == CC_STRING) {
        v->text = text(r);
    } else {
        r->bad = 1;
    }
}

static int type_of(reader *r)
{
    char *t = token(r);
    if (t == NULL || t[1] != '\0' ||
        (t[0] != CC_REAL && t[0] != CC_INTEGER && t[0] != CC_BOOLEAN && t[0] != CC_STRING)) {
        r->bad = 1;
        return CC_REAL;
    }
    return t[0];
}

#define NEW(p, n) ((p) = calloc((n) > 0 ? (n) : 1, sizeof *(p)))

/* "cs", or "me" and the solver (cosim/export_fmu.py: _me_line): E|K|C substeps locate_events
 * event_tolerance max_events max_iterations needs_completed nx nz, for C then rtol atol
 * max_step (0: none), then the nx state names */
static int read_interface(reader *r, cc_child *ch)
{
    cc_me_spec *m = &ch->me_spec;
    char *kind = token(r);
    size_t i;
    double x;
    if (kind == NULL || (strcmp(kind, "cs") != 0 && strcmp(kind, "me") != 0)) {
        r->bad = 1;
        return -1;
    }
    if (kind[0] == 'c') {
        return 0;
    }
    ch->me = 1;
    kind = token(r);
    if (kind == NULL || kind[1] != '\0' ||
        (kind[0] != 'E' && kind[0] != 'K' && kind[0] != 'C')) {
        r->bad = 1;
        return -1;
    }
    m->solver = kind[0];
    m->substeps = count(r);
    m->locate_events = (int)count(r);
    m->event_tolerance = number(r);
    x = number(r); /* solver.max_events and max_iterations: 1 .. 1e9 */
    m->max_events = (x >= 1.0 && x <= 1e9 && x == floor(x)) ? (size_t)x : 0;
    x = number(r);
    m->max_iterations = (x >= 1.0 && x <= 1e9 && x == floor(x)) ? (size_t)x : 0;
    m->needs_completed = (int)count(r);
    m->nx = count(r);
    m->nz = count(r);
    if (m->solver == 'C') {
        m->rtol = number(r);
        m->atol = number(r);
        m->max_step = number(r);
        if (!(m->rtol > 0.0 && m->rtol < 1.0) || !(m->atol >= 0.0) || !(m->max_step >= 0.0)) {
            r->bad = 1;
        }
    }
    if (r->bad || m->substeps < 1 || m->max_events < 1 || m->max_iterations < 1 ||
        !(m->event_tolerance > 0.0) || !NEW(m->state_names, m->nx)) {
        r->bad = 1;
        return -1;
    }
    for (i = 0; i < m->nx && !r->bad; i++) {
        m->state_names[i] = text(r);
    }
    return r->bad ? -1 : 0;
}

static int read_child(reader *r, cc_child *ch, size_t n_cols)
{
    size_t m;
    expect(r, "child");
    ch->name = text(r);
    ch->dir = text(r);
    ch->model_id = text(r);
    ch->guid = text(r);
    ch->can_state = (int)count(r);
    ch->version = (int)count(r);
    if (ch->version != 2 && ch->version != 3) {
        r->bad = 1;
    }
    if (read_interface(r, ch) != 0) {
        return -1;
    }
    expect(r, "par");
    ch->n_par = count(r);
    if (r->bad || !NEW(ch->par_vr, ch->n_par) || !NEW(ch->par_val, ch->n_par)) {
        return -1;
    }
    for (m = 0; m < ch->n_par && !r->bad; m++) {
        int type;
        ch->par_vr[m] = (unsigned int)count(r);
        type = type_of(r);
        value(r, type, &ch->par_val[m]);
    }
    expect(r, "in");
    ch->n_in = count(r);
    ch->n_conn = count(r);
    if (r->bad || ch->n_conn > ch->n_in || !NEW(ch->in_vr, ch->n_in) ||
        !NEW(ch->in_src, ch->n_in) || !NEW(ch->init_src, ch->n_in) ||
        !NEW(ch->in_lin, 2 * ch->n_in) || !NEW(ch->in_buf, ch->n_in) ||
        !NEW(ch->init_old, ch->n_in)) {
        return -1;
    }
    for (m = 0; m < ch->n_in && !r->bad; m++) {
        ch->in_vr[m] = (unsigned int)count(r);
        ch->in_src[m] = count(r);
        ch->init_src[m] = count(r);
        ch->in_lin[2 * m] = number(r);
        ch->in_lin[2 * m + 1] = number(r);
        if (ch->in_src[m] >= 2 * n_cols || ch->init_src[m] >= n_cols) {
            r->bad = 1;
        }
    }
    expect(r, "out");
    ch->n_out = count(r);
    ch->out_col = count(r);
    if (r->bad || ch->out_col + ch->n_out > n_cols || !NEW(ch->out_vr, ch->n_out)) {
        return -1;
    }
    for (m = 0; m < ch->n_out; m++) {
        ch->out_vr[m] = (unsigned int)count(r);
    }
    expect(r, "thr");
    ch->n_thr = count(r);
    if (r->bad || !NEW(ch->thr, ch->n_thr)) {
        return -1;
    }
    for (m = 0; m < ch->n_thr; m++) {
        ch->thr[m] = count(r);
        if (ch->thr[m] >= ch->n_conn) {
            r->bad = 1;
        }
    }
    return r->bad ? -1 : 0;
}

static int read_indices(reader *r, const char *word, size_t n, size_t **out)
{
    size_t m;
    expect(r, word);
    if (count(r) != n || r->bad || !NEW(*out, n)) {
        r->bad = 1;
        return -1;
    }
    for (m = 0; m < n; m++) {
        (*out)[m] = count(r);
        if ((*out)[m] >= n) {
            r->bad = 1;
        }
    }
    return r->bad ? -1 : 0;
}

static int read_config(cc_container *cc, char *data)
{
    reader r = {data, 0, NULL};
    size_t i;
    expect(&r, "cosim-container");
    expect(&r, "1");
    expect(&r, "grid");
    cc->t0 = number(&r);
    cc->t_stop = number(&r);
    cc->h = number(&r);
    cc->n_total = (long long)count(&r);
    expect(&r, "cols");
    cc->n_cols = count(&r);
    expect(&r, "children");
    cc->n_children = count(&r);
    if (r.bad || !(cc->h > 0.0) || !NEW(cc->children, cc->n_children) ||
        !NEW(cc->prev, cc->n_cols) || !NEW(cc->row, cc->n_cols)) {
        return -1;
    }
    for (i = 0; i < cc->n_children; i++) {
        cc->children[i].owner = cc;
        if (read_child(&r, &cc->children[i], cc->n_cols) != 0) {
            return -1;
        }
    }
    if (read_indices(&r, "order", cc->n_children, &cc->order) != 0 ||
        read_indices(&r, "init", cc->n_children, &cc->init_order) != 0) {
        return -1;
    }
    expect(&r, "threads");
    cc->n_threads = count(&r);
    if (r.bad || cc->n_threads < 1 || cc->n_threads > 256 ||
        !NEW(cc->thread_of, cc->n_children)) {
        return -1;
    }
    for (i = 0; i < cc->n_children; i++) {
        cc->thread_of[i] = count(&r);
        if (cc->thread_of[i] >= cc->n_threads) {
            r.bad = 1;
        }
    }
    expect(&r, "vars");
    cc->n_vars = count(&r);
    if (r.bad || !NEW(cc->vars, cc->n_vars)) {
        return -1;
    }
    for (i = 0; i < cc->n_vars && !r.bad; i++) {
        cc_var *v = &cc->vars[i];
        char *kind;
        expect(&r, "var");
        kind = token(&r);
        if (kind == NULL) {
            break;
        }
        v->kind = kind[0];
        v->type = type_of(&r);
        if (v->kind == CC_OUTPUT || v->kind == CC_INPUT) {
            v->col = count(&r);
            if (v->col >= cc->n_cols || v->type != CC_REAL) {
                r.bad = 1;
            }
            if (v->kind == CC_INPUT) {
                value(&r, CC_REAL, &v->start);
                if (!r.bad) {
                    cc->prev[v->col] = v->start.real;
                }
            }
        } else if (v->kind == CC_PARAMETER) {
            v->child = count(&r);
            v->cvr = (unsigned int)count(&r);
            value(&r, v->type, &v->start);
            if (v->child >= cc->n_children) {
                r.bad = 1;
            }
        } else {
            r.bad = 1;
        }
    }
    expect(&r, "end");
    expect(&r, "guid");
    cc->guid = text(&r);
    return r.bad ? -1 : 0;
}

static char *read_file(const char *path)
{
    FILE *f = fopen(path, "rb");
    char *data;
    long n;
    if (f == NULL) {
        return NULL;
    }
    if (fseek(f, 0, SEEK_END) != 0 || (n = ftell(f)) < 0 || fseek(f, 0, SEEK_SET) != 0) {
        fclose(f);
        return NULL;
    }
    data = malloc((size_t)n + 1);
    if (data != NULL && fread(data, 1, (size_t)n, f) != (size_t)n) {
        free(data);
        data = NULL;
    }
    if (data != NULL) {
        data[n] = '\0';
    }
    fclose(f);
    return data;
}

/* ------------------------------------------------------------------ the children */
static char *joined(const char *a, const char *b, const char *c, const char *d)
{
    size_t n = strlen(a) + strlen(b) + strlen(c) + strlen(d) + 1;
    char *s = malloc(n);
    if (s != NULL) {
        snprintf(s, n, "%s%s%s%s", a, b, c, d);
    }
    return s;
}

/* a file URI of a path (RFC 8089; the bytes outside the unreserved set percent-encoded) */
static char *file_uri(const char *path)
{
    static const char hex[] = "0123456789ABCDEF";
    size_t i, n = 0, len = strlen(path);
    char *s = malloc(3 * len + 8);
    if (s == NULL) {
        return NULL;
    }
    memcpy(s, "file://", 7);
    n = 7;
    for (i = 0; i < len; i++) {
        unsigned char c = (unsigned char)path[i];
        if ((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
            c == '/' || c == '-' || c == '_' || c == '.' || c == '~') {
            s[n++] = (char)c;
        } else {
            s[n++] = '%';
            s[n++] = hex[c >> 4];
            s[n++] = hex[c & 15];
        }
    }
    s[n] = '\0';
    return s;
}

#define SYM(ch, field, sym)                                                                   \
    do {                                                                                      \
        *(void **)(&(ch)->field) = dlsym((ch)->dl, sym);                                      \
        if ((ch)->field == NULL && required) {                                                \
            cc_log(cc, 3, (ch)->name, "the FMU's binary has no %s", sym);                     \
            return -1;                                                                        \
        }                                                                                     \
    } while (0)

/* ------------------------------------------------------------------ FMI 3.0 children */
/* an FMI 3.0 co-simulation child behind fmi2-shaped functions (the first argument: its
 * cc_child), called as cosim/fmi/cs3.py calls it: fmi3InstantiateCoSimulation without event
 * mode or early return, the parameters in the instantiated state, then
 * fmi3EnterInitializationMode(no tolerance, start, stop); a step is fmi3DoStep(t, h, true);
 * terminateSimulation is fmi2Discard with fmi2Terminated (lastSuccessfulTime kept), an early
 * return an error */
enum {
    F3_FREE, F3_ENTER, F3_EXIT, F3_TERMINATE, F3_RESET, F3_SET_F64, F3_GET_F64, F3_SET_I32,
    F3_GET_I32, F3_SET_BOOL, F3_GET_BOOL, F3_SET_STR, F3_GET_STR, F3_DO_STEP, F3_GET_STATE,
    F3_SET_STATE, F3_FREE_STATE, F3_INSTANTIATE, F3_N
};
static const char *const F3_NAMES[F3_N] = {
    "fmi3FreeInstance", "fmi3EnterInitializationMode", "fmi3ExitInitializationMode",
    "fmi3Terminate", "fmi3Reset", "fmi3SetFloat64", "fmi3GetFloat64", "fmi3SetInt32",
    "fmi3GetInt32", "fmi3SetBoolean", "fmi3GetBoolean", "fmi3SetString", "fmi3GetString",
    "fmi3DoStep", "fmi3GetFMUState", "fmi3SetFMUState", "fmi3FreeFMUState",
    "fmi3InstantiateCoSimulation"};

#define F3(ch, i, type) (*(type *)(void *)&(ch)->f3[i])
#define CH(c) ((cc_child *)(c))

typedef fmi3Status (*f3_inst_fn)(fmi3Instance);
typedef void (*f3_free_fn)(fmi3Instance);
typedef fmi3Status (*f3_set_f64_fn)(fmi3Instance, const fmi3ValueReference[], size_t,
                                    const fmi3Float64[], size_t);
typedef fmi3Status (*f3_get_f64_fn)(fmi3Instance, const fmi3ValueReference[], size_t,
                                    fmi3Float64[], size_t);
typedef fmi3Status (*f3_set_i32_fn)(fmi3Instance, const fmi3ValueReference[], size_t,
                                    const fmi3Int32[], size_t);
typedef fmi3Status (*f3_get_i32_fn)(fmi3Instance, const fmi3ValueReference[], size_t,
                                    fmi3Int32[], size_t);
typedef fmi3Status (*f3_set_bool_fn)(fmi3Instance, const fmi3ValueReference[], size_t,
                                     const fmi3Boolean[], size_t);
typedef fmi3Status (*f3_get_bool_fn)(fmi3Instance, const fmi3ValueReference[], size_t,
                                     fmi3Boolean[], size_t);
typedef fmi3Status (*f3_set_str_fn)(fmi3Instance, const fmi3ValueReference[], size_t,
                                    const fmi3String[], size_t);
typedef fmi3Status (*f3_get_str_fn)(fmi3Instance, const fmi3ValueReference[], size_t,
                                    fmi3String[], size_t);
typedef fmi3Status (*f3_enter_fn)(fmi3Instance, fmi3Boolean, fmi3Float64, fmi3Float64,
                                  fmi3Boolean, fmi3Float64);
typedef fmi3Status (*f3_step_fn)(fmi3Instance, fmi3Float64, fmi3Float64, fmi3Boolean,
                                 fmi3Boolean *, fmi3Boolean *, fmi3Boolean *, fmi3Float64 *);
typedef fmi3Status (*f3_state_fn)(fmi3Instance, fmi3FMUState *);
typedef fmi3Status (*f3_set_state_fn)(fmi3Instance, fmi3FMUState);
typedef fmi3Instance (*f3_instantiate_fn)(fmi3String, fmi3String, fmi3String, fmi3Boolean,
                                          fmi3Boolean, fmi3Boolean, fmi3Boolean,
                                          const fmi3ValueReference[], size_t,
                                          fmi3InstanceEnvironment, fmi3LogMessageCallback,
                                          fmi3IntermediateUpdateCallback);
typedef fmi3Instance (*f3_instantiate_me_fn)(fmi3String, fmi3String, fmi3String, fmi3Boolean,
                                             fmi3Boolean, fmi3InstanceEnvironment,
                                             fmi3LogMessageCallback);

#define BOOLS 64 /* Booleans converted per call (more: in several calls) */

static void t3_free(void *c) { F3(CH(c), F3_FREE, f3_free_fn)(CH(c)->c3); }
static int t3_setup(void *c, int tol_defined, double tol, double start, int stop_defined,
                    double stop)
{
    (void)tol_defined;
    (void)tol;
    (void)stop_defined; /* the container always gives a stop time */
    CH(c)->f3_start = start;
    CH(c)->f3_stop = stop;
    return 0;
}
static int t3_enter(void *c)
{
    return F3(CH(c), F3_ENTER, f3_enter_fn)(CH(c)->c3, false, 0.0, CH(c)->f3_start, true,
                                            CH(c)->f3_stop);
}
static int t3_exit(void *c) { return F3(CH(c), F3_EXIT, f3_inst_fn)(CH(c)->c3); }
static int t3_terminate(void *c) { return F3(CH(c), F3_TERMINATE, f3_inst_fn)(CH(c)->c3); }
static int t3_reset(void *c)
{
    CH(c)->f3_terminated = 0;
    return F3(CH(c), F3_RESET, f3_inst_fn)(CH(c)->c3);
}
static int t3_set_real(void *c, const unsigned int *vr, size_t n, const double *v)
{
    return F3(CH(c), F3_SET_F64, f3_set_f64_fn)(CH(c)->c3, vr, n, v, n);
}
static int t3_get_real(void *c, const unsigned int *vr, size_t n, double *v)
{
    return F3(CH(c), F3_GET_F64, f3_get_f64_fn)(CH(c)->c3, vr, n, v, n);
}
static int t3_set_integer(void *c, const unsigned int *vr, size_t n, const int *v)
{
    return F3(CH(c), F3_SET_I32, f3_set_i32_fn)(CH(c)->c3, vr, n, (const fmi3Int32 *)v, n);
}
static int t3_get_integer(void *c, const unsigned int *vr, size_t n, int *v)
{
    return F3(CH(c), F3_GET_I32, f3_get_i32_fn)(CH(c)->c3, vr, n, (fmi3Int32 *)v, n);
}
static int t3_set_boolean(void *c, const unsigned int *vr, size_t n, const int *v)
{
    fmi3Boolean b[BOOLS];
    size_t i, k;
    for (k = 0; k < n; k += BOOLS) {
        const size_t m = n - k < BOOLS ? n - k : BOOLS;
        int s;
        for (i = 0; i < m; i++) {
            b[i] = v[k + i] != 0;
        }
        if ((s = F3(CH(c), F3_SET_BOOL, f3_set_bool_fn)(CH(c)->c3, vr + k, m, b, m)) > 1) {
            return s;
        }
    }
    return 0;
}
static int t3_get_boolean(void *c, const unsigned int *vr, size_t n, int *v)
{
    fmi3Boolean b[BOOLS];
    size_t i, k;
    for (k = 0; k < n; k += BOOLS) {
        const size_t m = n - k < BOOLS ? n - k : BOOLS;
        int s;
        if ((s = F3(CH(c), F3_GET_BOOL, f3_get_bool_fn)(CH(c)->c3, vr + k, m, b, m)) > 1) {
            return s;
        }
        for (i = 0; i < m; i++) {
            v[k + i] = b[i] ? 1 : 0;
        }
    }
    return 0;
}
static int t3_set_string(void *c, const unsigned int *vr, size_t n, const char *const *v)
{
    return F3(CH(c), F3_SET_STR, f3_set_str_fn)(CH(c)->c3, vr, n, v, n);
}
static int t3_get_string(void *c, const unsigned int *vr, size_t n, const char **v)
{
    return F3(CH(c), F3_GET_STR, f3_get_str_fn)(CH(c)->c3, vr, n, v, n);
}
static int t3_do_step(void *c, double t, double h, int no_set_prior)
{
    cc_child *ch = CH(c);
    fmi3Boolean event = false, terminate = false, early = false;
    fmi3Float64 last = t + h;
    int s = F3(ch, F3_DO_STEP, f3_step_fn)(ch->c3, t, h, no_set_prior != 0, &event, &terminate,
                                           &early, &last);
    if (terminate && s <= 2) {
        ch->f3_terminated = 1;
        ch->f3_last = last;
        return 2; /* fmi2Discard, then fmi2Terminated */
    }
    if (early && s <= 1) {
        cc_log(ch->owner, 3, ch->name, "fmi3DoStep returned early at t = %.17g s (early "
               "return was not allowed)", last);
        return 3;
    }
    return s;
}
static int t3_get_boolean_status(void *c, int kind, int *v)
{
    if (kind != 3) { /* fmi2Terminated */
        return 3;
    }
    *v = CH(c)->f3_terminated;
    return 0;
}
static int t3_get_real_status(void *c, int kind, double *v)
{
    if (kind != 2) { /* fmi2LastSuccessfulTime */
        return 3;
    }
    *v = CH(c)->f3_last;
    return 0;
}
static int t3_get_state(void *c, void **state)
{
    return F3(CH(c), F3_GET_STATE, f3_state_fn)(CH(c)->c3, state);
}
static int t3_set_state(void *c, void *state)
{
    return F3(CH(c), F3_SET_STATE, f3_set_state_fn)(CH(c)->c3, state);
}
static int t3_free_state(void *c, void **state)
{
    return F3(CH(c), F3_FREE_STATE, f3_state_fn)(CH(c)->c3, state);
}

/* the FMI 3.0 children's logger: plain text */
static void child_logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                          fmi3String message)
{
    cc_child *ch = env;
    if (ch == NULL || ch->owner == NULL || message == NULL) {
        return;
    }
    cc_log_text(ch->owner, (int)status, category != NULL ? category : "", ch->name, message);
}

/* dlopen the child's binary for `platform` (binaries/<platform>/<model id><suffix> of its
 * folder in the resources): 0, or -1 logged. RTLD_DEEPBIND where there is one: the child's
 * own fmi2/fmi3 functions, not the container's */
static int open_child(cc_container *cc, cc_child *ch, const char *platform)
{
    char *path, *dir;
    int mode = RTLD_NOW | RTLD_LOCAL;
#ifdef RTLD_DEEPBIND
    mode |= RTLD_DEEPBIND;
#endif
    dir = joined("/binaries/", platform, "/", "");
    if (dir == NULL) {
        return -1;
    }
    path = joined(cc->resources, ch->dir, dir, ch->model_id);
    free(dir);
    if (path == NULL) {
        return -1;
    }
    {
        char *so = joined(path, COSIM_SHLIB_SUFFIX, "", "");
        free(path);
        path = so;
    }
    if (path == NULL) {
        return -1;
    }
    ch->dl = dlopen(path, mode);
    if (ch->dl == NULL) {
        cc_log(cc, 3, ch->name, "cannot load %s: %s", path, dlerror());
        free(path);
        return -1;
    }
    free(path);
    return 0;
}

static int load_child3(cc_container *cc, cc_child *ch)
{
    char *folder;
    size_t i;
    if (open_child(cc, ch, COSIM_FMI3_PLATFORM) != 0) {
        return -1;
    }
    for (i = 0; i < F3_N; i++) {
        const int cs_only = i == F3_DO_STEP || i == F3_INSTANTIATE;
        ch->f3[i] = dlsym(ch->dl, F3_NAMES[i]);
        if (ch->f3[i] == NULL && !(ch->me && cs_only) &&
            (ch->can_state || (i != F3_GET_STATE && i != F3_SET_STATE && i != F3_FREE_STATE))) {
            cc_log(cc, 3, ch->name, "the FMU's binary has no %s", F3_NAMES[i]);
            return -1;
        }
    }
    ch->free_instance = t3_free;
    ch->setup = t3_setup;
    ch->enter_init = t3_enter;
    ch->exit_init = t3_exit;
    ch->terminate = t3_terminate;
    ch->reset = t3_reset;
    ch->set_real = t3_set_real;
    ch->get_real = t3_get_real;
    ch->set_integer = t3_set_integer;
    ch->get_integer = t3_get_integer;
    ch->set_boolean = t3_set_boolean;
    ch->get_boolean = t3_get_boolean;
    ch->set_string = t3_set_string;
    ch->get_string = t3_get_string;
    ch->do_step = t3_do_step;
    ch->get_boolean_status = t3_get_boolean_status;
    ch->get_real_status = t3_get_real_status;
    ch->get_state = t3_get_state;
    ch->set_state = t3_set_state;
    ch->free_state = t3_free_state;
    /* FMI 3.0: a path, ending in '/' (FMPy passes unzipdir/resources/) */
    folder = joined(cc->resources, ch->dir, "/resources/", "");
    if (folder == NULL) {
        return -1;
    }
    if (ch->me) { /* as cosim/fmi/me.py: not visible, logging on */
        f3_instantiate_me_fn me;
        *(void **)(void *)&me = dlsym(ch->dl, "fmi3InstantiateModelExchange");
        ch->c3 = me != NULL ? me(ch->name, ch->guid, folder, false, true, ch, child_logger3)
                            : NULL;
    } else {
        ch->c3 = F3(ch, F3_INSTANTIATE, f3_instantiate_fn)(ch->name, ch->guid, folder, false,
                                                            true, false, false, NULL, 0, ch,
                                                            child_logger3, NULL);
    }
    free(folder);
    if (ch->c3 == NULL) {
        cc_log(cc, 3, ch->name, "%s failed",
               ch->me ? "fmi3InstantiateModelExchange" : "fmi3InstantiateCoSimulation");
        return -1;
    }
    ch->c = ch;
    return ch->me ? cc_me_load(cc, ch) : 0;
}

static int load_child(cc_container *cc, cc_child *ch)
{
    char *folder, *uri;
    int required = 1;
    if (open_child(cc, ch, COSIM_FMI_PLATFORM) != 0) {
        return -1;
    }
    SYM(ch, instantiate, "fmi2Instantiate");
    SYM(ch, free_instance, "fmi2FreeInstance");
    SYM(ch, setup, "fmi2SetupExperiment");
    SYM(ch, enter_init, "fmi2EnterInitializationMode");
    SYM(ch, exit_init, "fmi2ExitInitializationMode");
    SYM(ch, terminate, "fmi2Terminate");
    SYM(ch, reset, "fmi2Reset");
    SYM(ch, set_real, "fmi2SetReal");
    SYM(ch, get_real, "fmi2GetReal");
    SYM(ch, set_integer, "fmi2SetInteger");
    SYM(ch, get_integer, "fmi2GetInteger");
    SYM(ch, set_boolean, "fmi2SetBoolean");
    SYM(ch, get_boolean, "fmi2GetBoolean");
    SYM(ch, set_string, "fmi2SetString");
    SYM(ch, get_string, "fmi2GetString");
    required = !ch->me; /* co-simulation only */
    SYM(ch, do_step, "fmi2DoStep");
    SYM(ch, get_boolean_status, "fmi2GetBooleanStatus");
    SYM(ch, get_real_status, "fmi2GetRealStatus");
    required = ch->can_state;
    SYM(ch, get_state, "fmi2GetFMUstate");
    SYM(ch, set_state, "fmi2SetFMUstate");
    SYM(ch, free_state, "fmi2FreeFMUstate");
    {
        const fmi2CallbackFunctions cb = {child_logger, child_alloc, free, NULL, ch};
        ch->callbacks = malloc(sizeof cb);
        if (ch->callbacks == NULL) {
            return -1;
        }
        memcpy(ch->callbacks, &cb, sizeof cb);
    }
    folder = joined(cc->resources, ch->dir, "/resources", "");
    uri = folder != NULL ? file_uri(folder) : NULL;
    free(folder);
    if (uri == NULL) {
        return -1;
    }
    /* as cosim/fmi/cs2.py and me.py: fmi2CoSimulation (fmi2ModelExchange), not visible,
     * logging on */
    ch->c = ch->instantiate(ch->name, ch->me ? 0 : 1, ch->guid, uri, ch->callbacks, 0, 1);
    free(uri);
    if (ch->c == NULL) {
        cc_log(cc, 3, ch->name, "fmi2Instantiate failed");
        return -1;
    }
    return ch->me ? cc_me_load(cc, ch) : 0;
}

static int set_value(cc_child *ch, unsigned int vr, const cc_value *v)
{
    if (v->type == CC_REAL) {
        return ch->set_real(ch->c, &vr, 1, &v->real);
    }
    if (v->type == CC_INTEGER) {
        return ch->set_integer(ch->c, &vr, 1, &v->integer);
    }
    if (v->type == CC_BOOLEAN) {
        return ch->set_boolean(ch->c, &vr, 1, &v->integer);
    }
    {
        const char *s = v->text != NULL ? v->text : "";
        return ch->set_string(ch->c, &vr, 1, &s);
    }
}

static void free_value(cc_value *v)
{
    free(v->text);
    v->text = NULL;
}

static void copy_value(cc_value *to, const cc_value *from)
{
    free_value(to);
    *to = *from;
    if (from->text != NULL) {
        to->text = malloc(strlen(from->text) + 1);
        if (to->text != NULL) {
            strcpy(to->text, from->text);
        }
    }
}

/* ------------------------------------------------------------------ threads */
typedef struct {
    struct cc_pool *pool;
    cosim_loop loop;
    cosim_loop_unit *units;
    size_t *pos;   /* per unit: its position in the stepping order */
    double *prev;  /* n_cols: this thread's copy of the values at t_k */
    double *row;   /* n_cols: its scratch row (the values at t_k+1 of its units) */
    int status;    /* cosim_loop_advance's */
} cc_share;

struct cc_pool {
    cc_container *cc;
    size_t n;          /* threads, the calling one included */
    pthread_t *threads; /* n - 1 */
    size_t started;
    cc_share *shares;  /* n */
    pthread_mutex_t mu;
    pthread_cond_t go, done;
    long long gen, k;  /* the step to do, its generation */
    double h;
    size_t pending;    /* threads not done with the current step */
    int quit;
};

static void share_step(struct cc_pool *pool, cc_share *sh)
{
    memcpy(sh->prev, pool->cc->prev, pool->cc->n_cols * sizeof *sh->prev);
    sh->status = cosim_loop_advance(&sh->loop, pool->k, 1, pool->h, sh->row, 0);
}

/* the name of the container's worker threads (seen in /proc/<pid>/task/<tid>/comm) */
#define CC_THREAD_NAME "cosim-share"

static void *worker(void *arg)
{
    cc_share *sh = arg;
    struct cc_pool *pool = sh->pool;
    long long seen = 0;
    for (;;) {
        pthread_mutex_lock(&pool->mu);
        while (pool->gen == seen && !pool->quit) {
            pthread_cond_wait(&pool->go, &pool->mu);
        }
        if (pool->quit) {
            pthread_mutex_unlock(&pool->mu);
            return NULL;
        }
        seen = pool->gen;
        pthread_mutex_unlock(&pool->mu);
        share_step(pool, sh);
        pthread_mutex_lock(&pool->mu);
        if (--pool->pending == 0) {
            pthread_cond_signal(&pool->done);
        }
        pthread_mutex_unlock(&pool->mu);
    }
}

static void pool_free(struct cc_pool *pool)
{
    size_t t;
    if (pool == NULL) {
        return;
    }
    pthread_mutex_lock(&pool->mu);
    pool->quit = 1;
    pthread_cond_broadcast(&pool->go);
    pthread_mutex_unlock(&pool->mu);
    for (t = 0; t < pool->started; t++) {
        pthread_join(pool->threads[t], NULL);
    }
    for (t = 0; t < pool->n && pool->shares != NULL; t++) {
        free(pool->shares[t].units);
        free(pool->shares[t].pos);
        free(pool->shares[t].prev);
        free(pool->shares[t].row);
    }
    pthread_cond_destroy(&pool->go);
    pthread_cond_destroy(&pool->done);
    pthread_mutex_destroy(&pool->mu);
    free(pool->shares);
    free(pool->threads);
    free(pool);
}

/* the time grid of the threads' loops: the container's */
static void pool_sync(cc_container *cc)
{
    size_t t;
    for (t = 0; cc->pool != NULL && t < cc->pool->n; t++) {
        cosim_loop *l = &cc->pool->shares[t].loop;
        l->t0 = cc->loop.t0;
        l->t_stop = cc->loop.t_stop;
        l->n_total = cc->loop.n_total;
    }
}

static int pool_start(cc_container *cc)
{
    struct cc_pool *pool;
    size_t t, p;
    if (cc->n_threads <= 1 || cc->pool != NULL) {
        pool_sync(cc);
        return 0;
    }
    pool = calloc(1, sizeof *pool);
    if (pool == NULL) {
        return -1;
    }
    pool->cc = cc;
    pool->n = cc->n_threads;
    pthread_mutex_init(&pool->mu, NULL);
    pthread_cond_init(&pool->go, NULL);
    pthread_cond_init(&pool->done, NULL);
    NEW(pool->shares, pool->n);
    NEW(pool->threads, pool->n);
    if (pool->shares == NULL || pool->threads == NULL) {
        pool_free(pool);
        return -1;
    }
    for (t = 0; t < pool->n; t++) {
        cc_share *sh = &pool->shares[t];
        size_t m = 0;
        for (p = 0; p < cc->n_children; p++) {
            m += cc->thread_of[p] == t;
        }
        sh->pool = pool;
        sh->units = calloc(m > 0 ? m : 1, sizeof *sh->units);
        sh->pos = calloc(m > 0 ? m : 1, sizeof *sh->pos);
        NEW(sh->prev, cc->n_cols);
        NEW(sh->row, cc->n_cols);
        if (sh->units == NULL || sh->pos == NULL || sh->prev == NULL || sh->row == NULL) {
            pool_free(pool);
            return -1;
        }
        m = 0;
        for (p = 0; p < cc->n_children; p++) {
            if (cc->thread_of[p] == t) {
                sh->units[m] = cc->units[p];
                sh->pos[m++] = p;
            }
        }
        sh->loop.n_units = m;
        sh->loop.units = sh->units;
        sh->loop.n_cols = cc->n_cols;
        sh->loop.prev = sh->prev;
        sh->loop.current = -1;
    }
    for (t = 1; t < pool->n; t++) {
        if (pthread_create(&pool->threads[t - 1], NULL, worker, &pool->shares[t]) != 0) {
            pool_free(pool);
            cc_log(cc, 3, NULL, "cannot start thread %zu of %zu", t + 1, cc->n_threads);
            return -1;
        }
#ifdef __linux__
        /* named here, not by the thread itself: named once pool_start returns */
        pthread_setname_np(pool->threads[t - 1], CC_THREAD_NAME);
#endif
        pool->started++;
    }
    cc->pool = pool;
    pool_sync(cc);
    return 0;
}

/* cosim_loop_advance's contract, over the threads: n steps from k */
static int pool_advance(cc_container *cc, long long k, long long n, double h)
{
    struct cc_pool *pool = cc->pool;
    long long j;
    size_t t, u;
    for (j = 0; j < n; j++) {
        int failed = -1;
        pthread_mutex_lock(&pool->mu);
        pool->k = k + j;
        pool->h = h;
        pool->pending = pool->n - 1;
        pool->gen++;
        pthread_cond_broadcast(&pool->go);
        pthread_mutex_unlock(&pool->mu);
        share_step(pool, &pool->shares[0]);
        pthread_mutex_lock(&pool->mu);
        while (pool->pending > 0) {
            pthread_cond_wait(&pool->done, &pool->mu);
        }
        pthread_mutex_unlock(&pool->mu);
        for (t = 0; t < pool->n; t++) { /* the first failed unit in the stepping order */
            cc_share *sh = &pool->shares[t];
            if (sh->status != 0) {
                const int p = (int)sh->pos[sh->loop.failed_unit];
                if (failed < 0 || p < failed) {
                    failed = p;
                    cc->loop.failed_unit = p;
                    cc->loop.failed_call = sh->loop.failed_call;
                    cc->loop.failed_status = sh->loop.failed_status;
                    cc->loop.failed_time = sh->loop.failed_time;
                }
            }
        }
        if (failed >= 0) {
            cc->loop.completed = k + j;
            return -1;
        }
        for (t = 0; t < pool->n; t++) {
            const cc_share *sh = &pool->shares[t];
            for (u = 0; u < sh->loop.n_units; u++) {
                const cosim_loop_unit *x = &sh->units[u];
                memcpy(cc->prev + x->out_col, sh->row + x->out_col, x->n_out * sizeof *cc->prev);
            }
        }
        cc->loop.completed = k + j + 1;
    }
    return 0;
}

/* ------------------------------------------------------------------ life cycle */
static void build_loop(cc_container *cc)
{
    size_t p;
    for (p = 0; p < cc->n_children; p++) {
        cc_child *ch = &cc->children[cc->order[p]];
        cosim_loop_unit *u = &cc->units[p];
        memset(u, 0, sizeof *u);
        u->component = ch->c;
        u->set_real = ch->set_real;
        u->do_step = ch->do_step;
        u->get_real = ch->get_real;
        u->n_in = ch->n_in;
        u->n_out = ch->n_out;
        u->in_vr = ch->in_vr;
        u->out_vr = ch->out_vr;
        u->in_src = ch->in_src;
        u->in_lin = ch->in_lin;
        u->in_buf = ch->in_buf;
        u->out_col = ch->out_col;
    }
    memset(&cc->loop, 0, sizeof cc->loop);
    cc->loop.n_units = cc->n_children;
    cc->loop.units = cc->units;
    cc->loop.n_cols = cc->n_cols;
    cc->loop.prev = cc->prev;
    cc->loop.current = -1;
}

cc_container *cc_new(const char *instance, const char *token, const char *resources,
                     cc_log_fn log, void *env, int logging, int printf_log)
{
    cc_container *cc = calloc(1, sizeof *cc);
    char *config_path, *data;
    size_t i, n;
    if (cc == NULL) {
        return NULL;
    }
    cc->log = log;
    cc->log_env = env;
    cc->logging = logging;
    cc->printf_log = printf_log;
    cc->instance = malloc(strlen(instance) + 1);
    n = strlen(resources);
    cc->resources = joined(resources, n > 0 && resources[n - 1] == '/' ? "" : "/", "", "");
    if (cc->instance == NULL || cc->resources == NULL) {
        cc_free(cc);
        return NULL;
    }
    strcpy(cc->instance, instance);
    config_path = joined(cc->resources, "container.txt", "", "");
    data = config_path != NULL ? read_file(config_path) : NULL;
    if (data == NULL) {
        cc_log(cc, 3, NULL, "cannot read the configuration %s",
               config_path != NULL ? config_path : "container.txt");
        free(config_path);
        cc_free(cc);
        return NULL;
    }
    free(config_path);
    if (read_config(cc, data) != 0) {
        cc_log(cc, 3, NULL, "resources/container.txt is not a valid configuration");
        free(data);
        cc_free(cc);
        return NULL;
    }
    free(data);
    if (token == NULL || strcmp(token, cc->guid) != 0) {
        cc_log(cc, 3, NULL, "the GUID (instantiation token) %s is not this FMU's (%s)",
               token != NULL ? token : "(null)", cc->guid);
        cc_free(cc);
        return NULL;
    }
    NEW(cc->units, cc->n_children);
    if (cc->units == NULL) {
        cc_free(cc);
        return NULL;
    }
    for (i = 0; i < cc->n_children; i++) {
        cc_child *ch = &cc->children[i];
        if ((ch->version == 3 ? load_child3(cc, ch) : load_child(cc, ch)) != 0) {
            cc_free(cc);
            return NULL;
        }
    }
    cc->start = cc->t0;
    cc->stop = cc->t_stop;
    cc->stop_defined = 0;
    cc->last_time = cc->t0;
    build_loop(cc);
    cc->state = CC_INSTANTIATED;
    return cc;
}

void cc_free(cc_container *cc)
{
    size_t i;
    if (cc == NULL) {
        return;
    }
    pool_free(cc->pool); /* the threads first: they step the children */
    cc->pool = NULL;
    for (i = 0; i < cc->n_children; i++) {
        cc_child *ch = &cc->children[i];
        size_t m;
        if (ch->c != NULL && ch->free_instance != NULL) {
            ch->free_instance(ch->c);
        }
        cc_me_free(ch);
        for (m = 0; m < ch->me_spec.nx && ch->me_spec.state_names != NULL; m++) {
            free(ch->me_spec.state_names[m]);
        }
        free(ch->me_spec.state_names);
        if (ch->dl != NULL) {
            dlclose(ch->dl);
        }
        for (m = 0; m < ch->n_par && ch->par_val != NULL; m++) {
            free_value(&ch->par_val[m]);
        }
        free(ch->name);
        free(ch->dir);
        free(ch->model_id);
        free(ch->guid);
        free(ch->par_vr);
        free(ch->par_val);
        free(ch->in_vr);
        free(ch->in_src);
        free(ch->init_src);
        free(ch->in_lin);
        free(ch->in_buf);
        free(ch->init_old);
        free(ch->out_vr);
        free(ch->thr);
        free(ch->callbacks);
    }
    for (i = 0; i < cc->n_vars && cc->vars != NULL; i++) {
        free_value(&cc->vars[i].start);
    }
    free(cc->children);
    free(cc->vars);
    free(cc->prev);
    free(cc->row);
    free(cc->order);
    free(cc->init_order);
    free(cc->thread_of);
    free(cc->units);
    free(cc->resources);
    free(cc->instance);
    free(cc->guid);
    free(cc);
}

int cc_status(cc_container *cc, int status)
{
    if (cc == NULL) {
        return status;
    }
    if (status == 4) {
        cc->state = CC_FATAL;
    } else if (status == 3 && cc->state != CC_FATAL) {
        cc->state = CC_FAILED;
    }
    return status;
}

/* a child's call failed: one line naming it, the container's state follows */
static int child_failed(cc_container *cc, cc_child *ch, const char *call, int status)
{
    cc_log(cc, 3, ch->name, "%s returned status %d", call, status);
    return cc_status(cc, status > 3 ? status : 3);
}

int cc_setup(cc_container *cc, double start, int stop_defined, double stop)
{
    if (!cc_allowed(cc, outer(cc, "fmi2SetupExperiment"), 1u << CC_INSTANTIATED)) {
        return 3;
    }
    cc->start = start;
    cc->stop_defined = stop_defined; /* the children always get one, as in the native run */
    cc->stop = stop_defined ? stop : cc->t_stop;
    return 0;
}

static int read_outputs(cc_container *cc, double *into)
{
    size_t i;
    for (i = 0; i < cc->n_children; i++) {
        cc_child *ch = &cc->children[i];
        int s;
        if (ch->n_out > 0 && (s = ch->get_real(ch->c, ch->out_vr, ch->n_out,
                                                into + ch->out_col)) > 1) {
            return child_failed(cc, ch, "fmi2GetReal", s);
        }
    }
    return 0;
}

int cc_enter_init(cc_container *cc)
{
    size_t i, m, v;
    if (!cc_allowed(cc, outer(cc, "fmi2EnterInitializationMode"), 1u << CC_INSTANTIATED)) {
        return 3;
    }
    for (i = 0; i < cc->n_children; i++) {
        cc_child *ch = &cc->children[i];
        int s = ch->setup(ch->c, 0, 0.0, cc->start, 1, cc->stop);
        if (s > 1) {
            return child_failed(cc, ch, "fmi2SetupExperiment", s);
        }
        for (m = 0; m < ch->n_par; m++) {
            const cc_value *val = &ch->par_val[m];
            for (v = 0; v < cc->n_vars; v++) {
                const cc_var *x = &cc->vars[v];
                if (x->kind == CC_PARAMETER && x->set && x->child == i &&
                    x->cvr == ch->par_vr[m] && x->type == val->type) {
                    val = &x->start;
                }
            }
            if ((s = set_value(ch, ch->par_vr[m], val)) > 1) {
                return child_failed(cc, ch, "setting a parameter", s);
            }
        }
        for (v = 0; v < cc->n_vars; v++) { /* the host's other parameters */
            const cc_var *x = &cc->vars[v];
            int in_scenario = 0;
            if (x->kind != CC_PARAMETER || !x->set || x->child != i) {
                continue;
            }
            for (m = 0; m < ch->n_par; m++) {
                in_scenario |= ch->par_vr[m] == x->cvr && ch->par_val[m].type == x->type;
            }
            if (!in_scenario && (s = set_value(ch, x->cvr, &x->start)) > 1) {
                return child_failed(cc, ch, "setting a parameter", s);
            }
        }
        if ((s = ch->enter_init(ch->c)) > 1) {
            return child_failed(cc, ch, "fmi2EnterInitializationMode", s);
        }
    }
    cc->state = CC_INITIALIZATION;
    return read_outputs(cc, cc->prev);
}

static int settled(double a, double b)
{
    return a == b || fabs(a - b) <= INIT_ULPS * DBL_EPSILON * fmax(fabs(a), fabs(b));
}

/* cosim/run/backend.py: settle_initial_inputs, over the values in vals */
static int settle(cc_container *cc, double *vals)
{
    int pass;
    size_t p, m;
    for (pass = 0; pass < INIT_PASSES; pass++) {
        int changed = 0;
        for (p = 0; p < cc->n_children; p++) {
            cc_child *ch = &cc->children[cc->init_order[p]];
            int differs = !ch->init_set, s;
            if (ch->n_conn == 0) {
                continue;
            }
            for (m = 0; m < ch->n_conn; m++) {
                double x = vals[ch->init_src[m]];
                const double f = ch->in_lin[2 * m], o = ch->in_lin[2 * m + 1];
                if (f != 1.0 || o != 0.0) {
                    x = x * f + o;
                }
                ch->in_buf[m] = x;
                differs |= ch->init_set && !(x == ch->init_old[m]);
            }
            if (!differs) {
                continue;
            }
            if ((s = ch->set_real(ch->c, ch->in_vr, ch->n_conn, ch->in_buf)) > 1) {
                return child_failed(cc, ch, "fmi2SetReal", s);
            }
            if (ch->n_out > 0 &&
                (s = ch->get_real(ch->c, ch->out_vr, ch->n_out, vals + ch->out_col)) > 1) {
                return child_failed(cc, ch, "fmi2GetReal", s);
            }
            if (!ch->init_set) {
                changed |= ch->n_thr > 0;
            } else {
                for (m = 0; m < ch->n_thr; m++) {
                    changed |= !settled(ch->in_buf[ch->thr[m]], ch->init_old[ch->thr[m]]);
                }
            }
            memcpy(ch->init_old, ch->in_buf, ch->n_conn * sizeof *ch->in_buf);
            ch->init_set = 1;
        }
        if (!changed) {
            return 0;
        }
    }
    cc_log(cc, 3, NULL, "the initial values of a loop did not settle in %d passes",
           INIT_PASSES);
    return cc_status(cc, 3);
}

int cc_exit_init(cc_container *cc)
{
    size_t i;
    int s;
    if (!cc_allowed(cc, outer(cc, "fmi2ExitInitializationMode"), 1u << CC_INITIALIZATION)) {
        return 3;
    }
    for (i = 0; i < cc->n_children; i++) { /* the unconnected inputs the container exposes */
        cc_child *ch = &cc->children[i];
        size_t m, n = ch->n_in - ch->n_conn;
        if (n == 0) {
            continue;
        }
        for (m = 0; m < n; m++) {
            ch->in_buf[ch->n_conn + m] = cc->prev[ch->init_src[ch->n_conn + m]];
        }
        if ((s = ch->set_real(ch->c, ch->in_vr + ch->n_conn, n, ch->in_buf + ch->n_conn)) > 1) {
            return child_failed(cc, ch, "fmi2SetReal", s);
        }
    }
    memcpy(cc->row, cc->prev, cc->n_cols * sizeof *cc->row);
    for (i = 0; i < cc->n_children; i++) {
        cc->children[i].init_set = 0;
    }
    if ((s = read_outputs(cc, cc->row)) > 1 || (s = settle(cc, cc->row)) > 1) {
        return s;
    }
    for (i = 0; i < cc->n_children; i++) {
        cc_child *ch = &cc->children[i];
        if ((s = ch->exit_init(ch->c)) > 1) {
            return child_failed(cc, ch, "fmi2ExitInitializationMode", s);
        }
    }
    if ((s = read_outputs(cc, cc->prev)) > 1) {
        return s;
    }
    build_loop(cc);
    cc->loop.t0 = cc->start;
    cc->loop.t_stop = cc->stop;
    /* cosim/spec/scenario.py: n_steps = round((stop - start) / step), ties to even */
    cc->loop.n_total = (long long)nearbyint((cc->stop - cc->start) / cc->h);
    cc->loop.completed = 0;
    cc->last_time = cc->start;
    cc->terminated = 0;
    if (pool_start(cc) != 0) {
        cc_log(cc, 3, NULL, "the %zu threads of --threads could not be started", cc->n_threads);
        return cc_status(cc, 3);
    }
    cc->state = CC_STEPPING;
    return 0;
}

/* the communication point k of the grid: t0 + k h, the stop time from the last step on */
static double point(const cc_container *cc, long long k)
{
    const cosim_loop *l = &cc->loop;
    return (l->n_total > 0 && k >= l->n_total) ? l->t_stop + (double)(k - l->n_total) * cc->h
                                                : l->t0 + (double)k * cc->h;
}

int cc_do_step(cc_container *cc, double t, double hh)
{
    const long long k = cc->loop.completed;
    const double here = point(cc, k), tol = 1e-6 * cc->h;
    long long n;
    if (!cc_allowed(cc, outer(cc, "fmi2DoStep"), 1u << CC_STEPPING)) {
        return 3;
    }
    if (cc->terminated) {
        cc_log(cc, 3, NULL, "%s after the simulation terminated at t = %.17g s",
               outer(cc, "fmi2DoStep"), cc->last_time);
        return 3;
    }
    if (!(fabs(t - here) <= tol)) {
        cc_log(cc, 3, NULL, "%s from t = %.17g s: the container is at t = %.17g s "
               "(currentCommunicationPoint must be the last point reached)",
               outer(cc, "fmi2DoStep"), t, here);
        return 3;
    }
    if (!(hh > 0.0) || !isfinite(hh)) {
        cc_log(cc, 3, NULL, "communicationStepSize must be > 0, got %.17g s", hh);
        return 3;
    }
    n = (long long)nearbyint(hh / cc->h);
    if (n < 1 || !(fabs(point(cc, k + n) - (t + hh)) <= tol)) {
        cc_log(cc, 3, NULL, "communicationStepSize %.17g s is not a whole number of the "
               "co-simulation's step %.17g s", hh, cc->h);
        return 3;
    }
    if (cc->stop_defined && t + hh > cc->stop + tol) {
        cc_log(cc, 3, NULL, "%s to t = %.17g s: beyond stopTime %.17g s",
               outer(cc, "fmi2DoStep"), t + hh, cc->stop);
        return 3;
    }
    if ((cc->pool != NULL ? pool_advance(cc, k, n, cc->h)
                          : cosim_loop_advance(&cc->loop, k, n, cc->h, cc->row, 0)) != 0) {
        const int unit = cc->loop.failed_unit, call = cc->loop.failed_call;
        const int status = cc->loop.failed_status;
        cc_child *ch = &cc->children[cc->order[unit]];
        static const char *const calls[] = {"?", "fmi2SetReal", "fmi2DoStep", "fmi2GetReal"};
        cc->last_time = point(cc, cc->loop.completed);
        if (call == COSIM_LOOP_DO_STEP && status == 2) {
            int done = 0;
            double last = cc->loop.failed_time;
            if (ch->get_boolean_status(ch->c, 3 /* fmi2Terminated */, &done) <= 1 && done) {
                if (ch->get_real_status(ch->c, 2 /* fmi2LastSuccessfulTime */, &last) > 1) {
                    last = cc->loop.failed_time;
                }
                cc->terminated = 1;
                cc->last_time = last;
                cc_log(cc, 1, ch->name, "the FMU terminated the simulation at t = %.17g s",
                       last);
                return 2;
            }
        }
        cc_log(cc, 3, ch->name, "%s returned status %d at t = %.17g s",
               calls[call >= 1 && call <= 3 ? call : 0], status, cc->loop.failed_time);
        return cc_status(cc, status > 3 ? status : 3);
    }
    cc->last_time = point(cc, k + n);
    return 0;
}

int cc_terminate(cc_container *cc)
{
    size_t i;
    int worst = 0;
    if (!cc_allowed(cc, outer(cc, "fmi2Terminate"), 1u << CC_STEPPING)) {
        return 3;
    }
    for (i = 0; i < cc->n_children; i++) {
        cc_child *ch = &cc->children[i];
        int s = ch->terminate(ch->c);
        if (s > 1) {
            worst = child_failed(cc, ch, "fmi2Terminate", s);
        }
    }
    if (worst <= 1) {
        cc->state = CC_TERMINATED;
    }
    return worst;
}

int cc_reset(cc_container *cc)
{
    size_t i;
    if (!cc_allowed(cc, outer(cc, "fmi2Reset"), ~(1u << CC_FATAL))) {
        return 3;
    }
    for (i = 0; i < cc->n_children; i++) {
        cc_child *ch = &cc->children[i];
        int s = ch->reset(ch->c);
        if (s > 1) {
            return child_failed(cc, ch, "fmi2Reset", s);
        }
        ch->init_set = 0;
    }
    for (i = 0; i < cc->n_vars; i++) {
        cc_var *v = &cc->vars[i];
        v->set = 0;
        if (v->kind == CC_INPUT) {
            cc->prev[v->col] = v->start.real;
        }
    }
    cc->start = cc->t0;
    cc->stop = cc->t_stop;
    cc->stop_defined = 0;
    cc->terminated = 0;
    cc->loop.completed = 0;
    cc->last_time = cc->t0;
    cc->state = CC_INSTANTIATED;
    return 0;
}

/* ------------------------------------------------------------------ variables */
static cc_var *var_of(cc_container *cc, const char *call, int type, unsigned int vr)
{
    cc_var *v;
    if (vr < 1 || vr > cc->n_vars) {
        cc_log(cc, 3, NULL, "%s: no variable has the value reference %u (1 .. %zu)", call, vr,
               cc->n_vars);
        return NULL;
    }
    v = &cc->vars[vr - 1];
    if (v->type != type) {
        cc_log(cc, 3, NULL, "%s: the variable of value reference %u is of another type", call,
               vr);
        return NULL;
    }
    return v;
}

int cc_get(cc_container *cc, const char *call, int type, const unsigned int *vr, size_t n,
           double *real, int *integer, const char **text)
{
    size_t i;
    if (!cc_allowed(cc, call, ~((1u << CC_FATAL) | (1u << CC_INSTANTIATED)))) {
        return 3;
    }
    if (n > 0 && vr == NULL) {
        cc_log(cc, 3, NULL, "%s: vr is NULL", call);
        return 3;
    }
    if (cc->state == CC_INITIALIZATION && type == CC_REAL) {
        int s = read_outputs(cc, cc->prev);
        if (s > 1) {
            return s;
        }
    }
    for (i = 0; i < n; i++) {
        cc_var *v = var_of(cc, call, type, vr[i]);
        int s = 0;
        if (v == NULL) {
            return 3;
        }
        if (v->kind != CC_PARAMETER) {
            real[i] = cc->prev[v->col];
            continue;
        }
        if (cc->state == CC_INSTANTIATED) {
            if (type == CC_REAL) {
                real[i] = v->start.real;
            } else if (type == CC_STRING) {
                text[i] = v->start.text != NULL ? v->start.text : "";
            } else {
                integer[i] = v->start.integer;
            }
            continue;
        }
        {
            cc_child *ch = &cc->children[v->child];
            if (type == CC_REAL) {
                s = ch->get_real(ch->c, &v->cvr, 1, &real[i]);
            } else if (type == CC_INTEGER) {
                s = ch->get_integer(ch->c, &v->cvr, 1, &integer[i]);
            } else if (type == CC_BOOLEAN) {
                s = ch->get_boolean(ch->c, &v->cvr, 1, &integer[i]);
            } else {
                s = ch->get_string(ch->c, &v->cvr, 1, &text[i]);
            }
            if (s > 1) {
                return child_failed(cc, ch, call, s);
            }
        }
    }
    return 0;
}

int cc_set(cc_container *cc, const char *call, int type, const unsigned int *vr, size_t n,
           const double *real, const int *integer, const char *const *text)
{
    size_t i;
    if (!cc_allowed(cc, call, (1u << CC_INSTANTIATED) | (1u << CC_INITIALIZATION) |
                                  (1u << CC_STEPPING))) {
        return 3;
    }
    if (n > 0 && vr == NULL) {
        cc_log(cc, 3, NULL, "%s: vr is NULL", call);
        return 3;
    }
    for (i = 0; i < n; i++) {
        cc_var *v = var_of(cc, call, type, vr[i]);
        if (v == NULL) {
            return 3;
        }
        if (v->kind == CC_OUTPUT) {
            cc_log(cc, 3, NULL, "%s: value reference %u is an output: it cannot be set", call,
                   vr[i]);
            return 3;
        }
        if (v->kind == CC_INPUT) {
            cc->prev[v->col] = real[i];
            continue;
        }
        if (cc->state == CC_INSTANTIATED) {
            cc_value x = {type, 0.0, 0, NULL};
            if (type == CC_REAL) {
                x.real = real[i];
            } else if (type == CC_STRING) {
                x.text = (char *)(text[i] != NULL ? text[i] : "");
            } else {
                x.integer = integer[i];
            }
            copy_value(&v->start, &x);
            v->set = 1;
            continue;
        }
        {
            cc_child *ch = &cc->children[v->child];
            int s;
            if (type == CC_REAL) {
                s = ch->set_real(ch->c, &v->cvr, 1, &real[i]);
            } else if (type == CC_INTEGER) {
                s = ch->set_integer(ch->c, &v->cvr, 1, &integer[i]);
            } else if (type == CC_BOOLEAN) {
                s = ch->set_boolean(ch->c, &v->cvr, 1, &integer[i]);
            } else {
                s = ch->set_string(ch->c, &v->cvr, 1, &text[i]);
            }
            if (s > 1) {
                return child_failed(cc, ch, call, s);
            }
        }
    }
    return 0;
}

/* ------------------------------------------------------------------ states */
typedef struct {
    size_t n_children, n_cols;
    void **children;
    double *prev;
    long long completed;
    double last_time, start, stop;
    int terminated, state;
} cc_state;

int cc_can_state(const cc_container *cc)
{
    size_t i;
    for (i = 0; i < cc->n_children; i++) {
        if (!cc->children[i].can_state) {
            return 0;
        }
    }
    return 1;
}

static void drop_state(cc_container *cc, cc_state *st)
{
    size_t i;
    for (i = 0; i < st->n_children; i++) {
        if (st->children[i] != NULL) {
            cc_child *ch = &cc->children[i];
            ch->free_state(ch->c, &st->children[i]);
        }
    }
    free(st->children);
    free(st->prev);
    free(st);
}

int cc_get_state(cc_container *cc, void **state)
{
    cc_state *st;
    size_t i;
    if (!cc_allowed(cc, outer(cc, "fmi2GetFMUstate"), ~(1u << CC_FATAL))) {
        return 3;
    }
    if (!cc_can_state(cc)) {
        cc_log(cc, 3, NULL, "%s: not every child can get and set its state",
               outer(cc, "fmi2GetFMUstate"));
        return 3;
    }
    if (state == NULL) {
        cc_log(cc, 3, NULL, "%s: the state's address is NULL", outer(cc, "fmi2GetFMUstate"));
        return 3;
    }
    st = *state != NULL ? *state : calloc(1, sizeof *st);
    if (st == NULL) {
        return 3;
    }
    if (*state == NULL) {
        st->n_children = cc->n_children;
        st->n_cols = cc->n_cols;
        NEW(st->children, cc->n_children);
        NEW(st->prev, cc->n_cols);
        if (st->children == NULL || st->prev == NULL) {
            drop_state(cc, st);
            return 3;
        }
    }
    for (i = 0; i < cc->n_children; i++) {
        cc_child *ch = &cc->children[i];
        int s = ch->get_state(ch->c, &st->children[i]);
        if (s > 1) {
            if (*state == NULL) {
                drop_state(cc, st);
            }
            return child_failed(cc, ch, "fmi2GetFMUstate", s);
        }
    }
    memcpy(st->prev, cc->prev, cc->n_cols * sizeof *st->prev);
    st->completed = cc->loop.completed;
    st->last_time = cc->last_time;
    st->start = cc->start;
    st->stop = cc->stop;
    st->terminated = cc->terminated;
    st->state = cc->state;
    *state = st;
    return 0;
}

int cc_set_state(cc_container *cc, void *state)
{
    cc_state *st = state;
    size_t i;
    if (!cc_allowed(cc, outer(cc, "fmi2SetFMUstate"), ~(1u << CC_FATAL))) {
        return 3;
    }
    if (st == NULL || st->n_children != cc->n_children || st->n_cols != cc->n_cols) {
        cc_log(cc, 3, NULL, "%s: not a state of this FMU", outer(cc, "fmi2SetFMUstate"));
        return 3;
    }
    for (i = 0; i < cc->n_children; i++) {
        cc_child *ch = &cc->children[i];
        int s = ch->set_state(ch->c, st->children[i]);
        if (s > 1) {
            return child_failed(cc, ch, "fmi2SetFMUstate", s);
        }
    }
    memcpy(cc->prev, st->prev, cc->n_cols * sizeof *cc->prev);
    if (st->state == CC_STEPPING || st->state == CC_TERMINATED) {
        build_loop(cc);
        cc->loop.t0 = st->start;
        cc->loop.t_stop = st->stop;
        cc->loop.n_total = (long long)nearbyint((st->stop - st->start) / cc->h);
        pool_sync(cc);
    }
    cc->loop.completed = st->completed;
    cc->last_time = st->last_time;
    cc->start = st->start;
    cc->stop = st->stop;
    cc->terminated = st->terminated;
    cc->state = st->state;
    return 0;
}

int cc_free_state(cc_container *cc, void **state)
{
    if (!cc_allowed(cc, outer(cc, "fmi2FreeFMUstate"), ~0u)) {
        return 3;
    }
    if (state == NULL || *state == NULL) {
        return 0;
    }
    drop_state(cc, *state);
    *state = NULL;
    return 0;
}
