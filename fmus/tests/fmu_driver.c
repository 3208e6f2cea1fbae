/* A minimal FMI 2.0 co-simulation master in C for the native FMU binaries: dlopen each
 * binary, wire the outputs to the inputs, step them all with Jacobi coupling (every input
 * from the previous communication point), print the recorded outputs at the end; then call
 * the FMUs the wrong way (out of order, unknown references, non-finite inputs, terminate
 * twice, double free) and check each call is refused. Run under valgrind memcheck (or
 * ASan + UBSan) by tests/test_fmu_portability.py.
 *
 * Input: a wiring file, one item per line (value references from the modelDescription):
 *   fmu <name> <binary> <guid>
 *   real <fmu> <vr> <value>          a Real parameter, set before initialization
 *   integer <fmu> <vr> <value>       an Integer parameter
 *   string <fmu> <vr> <value>        a String parameter (no spaces)
 *   connect <fmu> <vr> <fmu> <vr>    output -> input
 *   record <fmu> <vr>                printed at the end, %.17g
 *   run <step> <steps>
 * Output: "record <fmu> <vr> <value>" lines, then "misuse: <n> checks, <m> failed".
 */
#define _POSIX_C_SOURCE 200809L

#include "../fmi2/fmi2.h"

#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum { MAX_FMUS = 16, MAX_LINKS = 128, MAX_PARAMS = 64, MAX_RECORDS = 64 };

typedef struct {
    char name[64], path[512], guid[64];
    void *lib;
    fmi2Component c;
    fmi2Component (*instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                 const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
    void (*free_instance)(fmi2Component);
    fmi2Status (*setup)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
    fmi2Status (*enter)(fmi2Component);
    fmi2Status (*exit_init)(fmi2Component);
    fmi2Status (*terminate)(fmi2Component);
    fmi2Status (*reset)(fmi2Component);
    fmi2Status (*set_real)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *);
    fmi2Status (*get_real)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
    fmi2Status (*set_string)(fmi2Component, const fmi2ValueReference *, size_t,
                             const fmi2String *);
    fmi2Status (*set_integer)(fmi2Component, const fmi2ValueReference *, size_t,
                              const fmi2Integer *);
    fmi2Status (*do_step)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    fmi2Status (*get_state)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*set_state)(fmi2Component, fmi2FMUstate);
    fmi2Status (*free_state)(fmi2Component, fmi2FMUstate *);
} fmu_t;

typedef struct {
    int from, to;
    fmi2ValueReference out, in;
    double value;
} link_t;

static fmu_t fmus[MAX_FMUS];
static int n_fmus, n_errors_logged;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    if (status >= fmi2Error) {
        n_errors_logged++;
    }
    if (getenv("FMU_DRIVER_VERBOSE") != NULL) {
        fprintf(stderr, "[%s %d %s] %s\n", name, (int)status, category, message);
    }
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

static int find(const char *name)
{
    int i;
    for (i = 0; i < n_fmus; i++) {
        if (strcmp(fmus[i].name, name) == 0) {
            return i;
        }
    }
    fprintf(stderr, "unknown fmu %s\n", name);
    exit(2);
}

#define LOAD(field, symbol)                                                         \
    do {                                                                            \
        *(void **)(&f->field) = dlsym(f->lib, symbol);                              \
        if (f->field == NULL) {                                                     \
            fprintf(stderr, "%s: no symbol %s\n", f->path, symbol);                 \
            exit(2);                                                                \
        }                                                                           \
    } while (0)

static void load(fmu_t *f)
{
    f->lib = dlopen(f->path, RTLD_NOW | RTLD_LOCAL);
    if (f->lib == NULL) {
        fprintf(stderr, "dlopen %s: %s\n", f->path, dlerror());
        exit(2);
    }
    LOAD(instantiate, "fmi2Instantiate");
    LOAD(free_instance, "fmi2FreeInstance");
    LOAD(setup, "fmi2SetupExperiment");
    LOAD(enter, "fmi2EnterInitializationMode");
    LOAD(exit_init, "fmi2ExitInitializationMode");
    LOAD(terminate, "fmi2Terminate");
    LOAD(reset, "fmi2Reset");
    LOAD(set_real, "fmi2SetReal");
    LOAD(get_real, "fmi2GetReal");
    LOAD(set_string, "fmi2SetString");
    LOAD(set_integer, "fmi2SetInteger");
    LOAD(do_step, "fmi2DoStep");
    LOAD(get_state, "fmi2GetFMUstate");
    LOAD(set_state, "fmi2SetFMUstate");
    LOAD(free_state, "fmi2FreeFMUstate");
}

static void must(fmi2Status s, const char *what, const fmu_t *f)
{
    if (s > fmi2Warning) {
        fprintf(stderr, "%s failed for %s (status %d)\n", what, f->name, (int)s);
        exit(3);
    }
}

static int checks, failed;

static void expect(int ok, const char *what)
{
    checks++;
    if (!ok) {
        failed++;
        printf("misuse FAILED: %s\n", what);
    }
}

/* the wrong calls: each refused with fmi2Error and a logged error, none crashes */
static void misuse(fmu_t *f, fmi2ValueReference input, fmi2ValueReference output)
{
    fmi2Component c, d;
    fmi2FMUstate state = NULL;
    double nan_value = NAN, one = 1.0, x, y;
    int logged;
    c = f->instantiate("misuse", fmi2CoSimulation, f->guid, "", &CALLBACKS, fmi2False, fmi2False);
    expect(c != NULL, "instantiate");
    logged = n_errors_logged;
    expect(f->do_step(c, 0.0, 1e-3, fmi2True) == fmi2Error && n_errors_logged > logged,
           "doStep before initialization");
    expect(f->reset(c) == fmi2OK, "reset out of the error state");
    expect(f->get_real(c, &output, 1, &x) == fmi2Error, "getReal while instantiated");
    expect(f->reset(c) == fmi2OK, "reset");
    must(f->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "setup", f);
    must(f->enter(c), "enter", f);
    must(f->exit_init(c), "exit", f);
    expect(f->exit_init(c) == fmi2Error, "exitInitializationMode twice");
    expect(f->reset(c) == fmi2OK, "reset");
    must(f->enter(c), "enter", f);
    must(f->exit_init(c), "exit", f);
    {
        fmi2ValueReference unknown = 100000;
        expect(f->get_real(c, &unknown, 1, &x) == fmi2Error, "unknown value reference");
    }
    f->reset(c);
    must(f->enter(c), "enter", f);
    must(f->exit_init(c), "exit", f);
    expect(f->set_real(c, &input, 1, &nan_value) == fmi2Error, "NaN input");
    f->reset(c);
    must(f->enter(c), "enter", f);
    must(f->exit_init(c), "exit", f);
    expect(f->set_real(c, &output, 1, &one) == fmi2Error, "setReal on an output");
    f->reset(c);
    must(f->enter(c), "enter", f);
    must(f->exit_init(c), "exit", f);
    expect(f->get_state(c, &state) == fmi2OK, "getFMUstate");
    must(f->do_step(c, 0.0, 1e-3, fmi2True), "step", f);
    must(f->get_real(c, &output, 1, &x), "get", f);
    expect(f->set_state(c, state) == fmi2OK, "setFMUstate");
    must(f->do_step(c, 0.0, 1e-3, fmi2True), "step", f);
    must(f->get_real(c, &output, 1, &y), "get", f);
    expect(x == y, "the step repeats from the restored state");
    expect(f->free_state(c, &state) == fmi2OK && state == NULL, "freeFMUstate");
    expect(f->terminate(c) == fmi2OK, "terminate");
    expect(f->terminate(c) == fmi2Error, "terminate twice");
    f->free_instance(c);
    f->free_instance(c); /* double free: the pointer is no longer a live instance */
    d = f->instantiate("wrong", fmi2CoSimulation, "{not-the-guid}", "", &CALLBACKS, fmi2False,
                       fmi2False);
    expect(d == NULL, "wrong GUID refused");
}

int main(int argc, char **argv)
{
    static link_t links[MAX_LINKS];
    static struct { int fmu; fmi2ValueReference vr; double value; char text[512]; int kind; }
        params[MAX_PARAMS]; /* kind: 0 Real, 1 Integer, 2 String */
    static struct { int fmu; fmi2ValueReference vr; } records[MAX_RECORDS];
    int n_links = 0, n_params = 0, n_records = 0, i, k;
    long steps = 0;
    double h = 0.0;
    char line[4096], a[512], b[512];
    FILE *in;
    if (argc != 2 || (in = fopen(argv[1], "r")) == NULL) {
        fprintf(stderr, "usage: fmu_driver WIRING\n");
        return 2;
    }
    while (fgets(line, sizeof line, in) != NULL) {
        fmu_t *f = &fmus[n_fmus];
        unsigned vr1, vr2;
        if (sscanf(line, "fmu %63s %511s %63s", f->name, f->path, f->guid) == 3) {
            load(f);
            n_fmus++;
        } else if (sscanf(line, "real %511s %u %lf", a, &vr1, &params[n_params].value) == 3) {
            params[n_params].fmu = find(a), params[n_params].vr = vr1;
            params[n_params++].kind = 0;
        } else if (sscanf(line, "integer %511s %u %lf", a, &vr1, &params[n_params].value) == 3) {
            params[n_params].fmu = find(a), params[n_params].vr = vr1;
            params[n_params++].kind = 1;
        } else if (sscanf(line, "string %511s %u %511s", a, &vr1, params[n_params].text) == 3) {
            params[n_params].fmu = find(a), params[n_params].vr = vr1;
            params[n_params++].kind = 2;
        } else if (sscanf(line, "connect %511s %u %511s %u", a, &vr1, b, &vr2) == 4) {
            links[n_links].from = find(a), links[n_links].out = vr1;
            links[n_links].to = find(b), links[n_links++].in = vr2;
        } else if (sscanf(line, "record %511s %u", a, &vr1) == 2) {
            records[n_records].fmu = find(a), records[n_records++].vr = vr1;
        } else if (sscanf(line, "run %lf %ld", &h, &steps) != 2) {
            fprintf(stderr, "bad line: %s", line);
            return 2;
        }
    }
    fclose(in);
    for (i = 0; i < n_fmus; i++) {
        fmu_t *f = &fmus[i];
        f->c = f->instantiate(f->name, fmi2CoSimulation, f->guid, "", &CALLBACKS, fmi2False,
                              fmi2False);
        if (f->c == NULL) {
            fprintf(stderr, "instantiate %s failed\n", f->name);
            return 3;
        }
        must(f->setup(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "setup", f);
        for (k = 0; k < n_params; k++) {
            if (params[k].fmu == i && params[k].kind == 2) {
                fmi2String s = params[k].text;
                must(f->set_string(f->c, &params[k].vr, 1, &s), "setString", f);
            } else if (params[k].fmu == i && params[k].kind == 1) {
                fmi2Integer v = (fmi2Integer)params[k].value;
                must(f->set_integer(f->c, &params[k].vr, 1, &v), "setInteger", f);
            } else if (params[k].fmu == i) {
                must(f->set_real(f->c, &params[k].vr, 1, &params[k].value), "setReal", f);
            }
        }
        must(f->enter(f->c), "enter", f);
        must(f->exit_init(f->c), "exit", f);
    }
    for (k = 0; k < n_links; k++) { /* initial inputs: the outputs after initialization */
        must(fmus[links[k].from].get_real(fmus[links[k].from].c, &links[k].out, 1,
                                          &links[k].value), "get", &fmus[links[k].from]);
    }
    for (i = 0; i < steps; i++) {
        double t = (double)i * h;
        for (k = 0; k < n_links; k++) {
            must(fmus[links[k].to].set_real(fmus[links[k].to].c, &links[k].in, 1,
                                            &links[k].value), "set", &fmus[links[k].to]);
        }
        for (k = 0; k < n_fmus; k++) {
            must(fmus[k].do_step(fmus[k].c, t, h, fmi2True), "doStep", &fmus[k]);
        }
        for (k = 0; k < n_links; k++) {
            must(fmus[links[k].from].get_real(fmus[links[k].from].c, &links[k].out, 1,
                                              &links[k].value), "get", &fmus[links[k].from]);
        }
    }
    for (k = 0; k < n_records; k++) {
        double v;
        must(fmus[records[k].fmu].get_real(fmus[records[k].fmu].c, &records[k].vr, 1, &v),
             "get", &fmus[records[k].fmu]);
        printf("record %s %u %.17g\n", fmus[records[k].fmu].name, records[k].vr, v);
    }
    for (i = 0; i < n_fmus; i++) {
        must(fmus[i].terminate(fmus[i].c), "terminate", &fmus[i]);
        fmus[i].free_instance(fmus[i].c);
    }
    for (k = 0; k < n_links; k++) { /* each binary once: an input and an output it has */
        int seen = 0;
        for (i = 0; i < k; i++) {
            seen |= links[i].to == links[k].to;
        }
        if (!seen) {
            fmu_t *f = &fmus[links[k].to];
            fmi2ValueReference out = 0;
            for (i = 0; i < n_links; i++) {
                if (links[i].from == links[k].to) {
                    out = links[i].out;
                }
            }
            misuse(f, links[k].in, out);
        }
    }
    printf("misuse: %d checks, %d failed\n", checks, failed);
    for (i = 0; i < n_fmus; i++) {
        dlclose(fmus[i].lib);
    }
    return failed ? 1 : 0;
}
