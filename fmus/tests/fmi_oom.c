/* Out of memory at every allocation of fmi2GetFMUstate and fmi2SetFMUstate, for one native
 * FMU binary: a host whose allocateMemory counts its calls and fails the k-th, for every k,
 * checking each failure is fmi2Error with a logged message and that the instance goes on
 * (restored from an FMU state taken before). Run under valgrind memcheck by
 * tests/test_fmi_conformance.py, which checks there is no invalid access or free and no leak.
 *
 * Usage: fmi_oom BINARY GUID [real:VR=VALUE | integer:VR=VALUE | string:VR=VALUE ...]
 * (parameters set in initialization mode). Output: the number of allocations of each call
 * ("allocations: get <n> update <n> set <n>"), then "oom: <n> checks, <m> failed".
 */
#define _POSIX_C_SOURCE 200809L

#include "../fmi2/fmi2.h"

#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static long attempts, fail_at, live;
static int errors_logged, checks, failed;

static void *allocate(size_t n, size_t size)
{
    void *p;
    attempts++;
    if (attempts == fail_at) {
        return NULL;
    }
    p = calloc(n, size);
    live += p != NULL;
    return p;
}

static void release(void *p)
{
    live -= p != NULL;
    free(p);
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env, (void)name, (void)category, (void)message;
    errors_logged += status >= fmi2Error;
}

static const fmi2CallbackFunctions CALLBACKS = {logger, allocate, release, NULL, NULL};

static void expect(int ok, const char *what, long k)
{
    checks++;
    if (!ok) {
        failed++;
        printf("oom FAILED: %s (allocation %ld)\n", what, k);
    }
}

static void arm(long k)
{
    attempts = 0;
    fail_at = k;
}

typedef struct {
    fmi2Component (*instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                 const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
    void (*free_instance)(fmi2Component);
    fmi2Status (*setup)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
    fmi2Status (*enter)(fmi2Component);
    fmi2Status (*exit_init)(fmi2Component);
    fmi2Status (*set_real)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *);
    fmi2Status (*set_integer)(fmi2Component, const fmi2ValueReference *, size_t,
                              const fmi2Integer *);
    fmi2Status (*set_string)(fmi2Component, const fmi2ValueReference *, size_t,
                             const fmi2String *);
    fmi2Status (*do_step)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    fmi2Status (*get_state)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*set_state)(fmi2Component, fmi2FMUstate);
    fmi2Status (*free_state)(fmi2Component, fmi2FMUstate *);
} api;

#define LOAD(field, symbol)                                                                  \
    do {                                                                                     \
        *(void **)(&f.field) = dlsym(lib, symbol);                                           \
        if (f.field == NULL) {                                                               \
            fprintf(stderr, "%s: no symbol %s\n", argv[1], symbol);                          \
            return 2;                                                                        \
        }                                                                                    \
    } while (0)

static int must(fmi2Status s, const char *what)
{
    if (s > fmi2Warning) {
        fprintf(stderr, "%s failed (status %d)\n", what, (int)s);
        exit(3);
    }
    return 0;
}

/* the call failed as it should: fmi2Error, and an error reached the logger */
static void refused(fmi2Status s, int logged_before, const char *what, long k)
{
    expect(s == fmi2Error && errors_logged > logged_before, what, k);
}

int main(int argc, char **argv)
{
    api f;
    void *lib;
    fmi2Component c;
    fmi2FMUstate probe = NULL, fresh;
    long k, n_new, n_update, n_set;
    double t = 0.0, h = 1e-3;
    int i, logged;
    if (argc < 3) {
        fprintf(stderr, "usage: fmi_oom BINARY GUID [TYPE:VR=VALUE ...]\n");
        return 2;
    }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "dlopen %s: %s\n", argv[1], dlerror());
        return 2;
    }
    LOAD(instantiate, "fmi2Instantiate");
    LOAD(free_instance, "fmi2FreeInstance");
    LOAD(setup, "fmi2SetupExperiment");
    LOAD(enter, "fmi2EnterInitializationMode");
    LOAD(exit_init, "fmi2ExitInitializationMode");
    LOAD(set_real, "fmi2SetReal");
    LOAD(set_integer, "fmi2SetInteger");
    LOAD(set_string, "fmi2SetString");
    LOAD(do_step, "fmi2DoStep");
    LOAD(get_state, "fmi2GetFMUstate");
    LOAD(set_state, "fmi2SetFMUstate");
    LOAD(free_state, "fmi2FreeFMUstate");
    c = f.instantiate("oom", fmi2CoSimulation, argv[2], "", &CALLBACKS, fmi2False, fmi2False);
    if (c == NULL) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        return 3;
    }
    must(f.setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "setup");
    must(f.enter(c), "enter");
    for (i = 3; i < argc; i++) {
        char type[16], value[512];
        unsigned vr;
        if (sscanf(argv[i], "%15[a-z]:%u=%511s", type, &vr, value) != 3) {
            fprintf(stderr, "bad parameter %s (TYPE:VR=VALUE)\n", argv[i]);
            return 2;
        }
        if (strcmp(type, "real") == 0) {
            double x = strtod(value, NULL);
            must(f.set_real(c, &vr, 1, &x), argv[i]);
        } else if (strcmp(type, "integer") == 0) {
            fmi2Integer x = (fmi2Integer)strtol(value, NULL, 10);
            must(f.set_integer(c, &vr, 1, &x), argv[i]);
        } else {
            fmi2String x = value;
            must(f.set_string(c, &vr, 1, &x), argv[i]);
        }
    }
    must(f.exit_init(c), "exit");
    for (i = 0; i < 3; i++, t += h) {
        must(f.do_step(c, t, h, fmi2False), "step");
    }
    arm(0);
    must(f.get_state(c, &probe), "getFMUstate");
    n_new = attempts;
    arm(0);
    must(f.get_state(c, &probe), "getFMUstate (update)");
    n_update = attempts;
    arm(0);
    must(f.set_state(c, probe), "setFMUstate");
    n_set = attempts;
    for (k = 1; k <= n_new; k++) { /* a new state */
        long before = live;
        fresh = NULL;
        logged = errors_logged;
        arm(k);
        refused(f.get_state(c, &fresh), logged, "fmi2GetFMUstate (new state)", k);
        arm(0);
        expect(fresh == NULL && live == before, "nothing allocated is kept", k);
        must(f.set_state(c, probe), "setFMUstate after the failure");
        must(f.do_step(c, t, h, fmi2False), "step");
        must(f.set_state(c, probe), "setFMUstate");
    }
    for (k = 1; k <= n_update; k++) { /* the state updated in place */
        long before = live;
        logged = errors_logged;
        arm(k);
        refused(f.get_state(c, &probe), logged, "fmi2GetFMUstate (update)", k);
        arm(0);
        expect(probe != NULL && live == before, "the state kept, nothing leaked", k);
        must(f.set_state(c, probe), "setFMUstate after the failure");
        must(f.do_step(c, t, h, fmi2False), "step");
        must(f.set_state(c, probe), "setFMUstate");
    }
    for (k = 1; k <= n_set; k++) {
        long before = live;
        must(f.do_step(c, t, h, fmi2False), "step");
        logged = errors_logged;
        arm(k);
        refused(f.set_state(c, probe), logged, "fmi2SetFMUstate", k);
        arm(0);
        expect(live == before, "nothing leaked", k);
        must(f.set_state(c, probe), "setFMUstate after the failure");
        must(f.do_step(c, t, h, fmi2False), "step from the restored state");
        must(f.set_state(c, probe), "setFMUstate");
    }
    must(f.free_state(c, &probe), "freeFMUstate");
    f.free_instance(c);
    expect(live == 0, "fmi2FreeInstance gave everything back", 0);
    printf("allocations: get %ld update %ld set %ld\n", n_new, n_update, n_set);
    printf("oom: %d checks, %d failed\n", checks, failed);
    dlclose(lib);
    return failed ? 1 : 0;
}
