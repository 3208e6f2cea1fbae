/* Shared declarations of the C99 physics core: the variable table, error reporting and the
 * checks every parameter set uses.
 *
 * Every model folder (fmus/<model>/) has one header and one .c file. A model is a plain
 * struct (parameters `p`, held inputs `u`, outputs `y`, state) with
 *
 *   <m>_params_default(p)        the defaults, taken from the model's variable table
 *   <m>_params_check(p, msg, n)  0, or -1 with a one-line message naming the parameter and
 *                                its accepted range ("L_e must be a finite number > 0, got 0.0")
 *   <m>_init(m, p)               check, copy and reset; -1 with the message in m->error
 *   <m>_reset(m)                 back to the initial state
 *   <m>_step(m, dt)              advance by dt with the inputs in m->u held; the outputs in
 *                                m->y are those at the end of the step
 *   <m>_variables(&n)            the variable table: name, unit, description, type,
 *                                causality, variability, start value and the byte offset of
 *                                the value in the model struct (what a modelDescription.xml
 *                                and a generic fmi2Get/SetReal need)
 *
 * No allocation anywhere: the caller owns every struct. All arithmetic is IEEE double,
 * compiled with -ffp-contract=off and without -ffast-math, so results are reproducible.
 *
 * The blocks between the cdef markers are read by cosim/_core_build.py as the cffi
 * declarations of the Python binding: keep them free of macros.
 */
#ifndef COSIM_MODEL_H
#define COSIM_MODEL_H

#include <stddef.h>

/* cdef-begin */
enum { COSIM_MSG_LEN = 256 };

/* type of a variable's value in the model struct: double (REAL), int (INTEGER, BOOLEAN 0/1,
 * CHOICE: the index of one of the '|'-separated names in `text`, an FMI String for hosts),
 * const char * (STRING: NUL-terminated, owned by whoever hosts the model) */
enum { COSIM_REAL = 0, COSIM_INTEGER = 1, COSIM_BOOLEAN = 2, COSIM_STRING = 3, COSIM_CHOICE = 4 };
/* FMI 2.0 causality and variability */
enum { COSIM_PARAMETER = 0, COSIM_INPUT = 1, COSIM_OUTPUT = 2 };
enum { COSIM_FIXED = 0, COSIM_TUNABLE = 1, COSIM_DISCRETE = 2, COSIM_CONTINUOUS = 3,
       COSIM_CONSTANT = 4 };

typedef struct {
    const char *name;        /* FMI variable name, e.g. "inertia[2]" */
    const char *unit;        /* SI unit (cosim/fmus/units.py syntax: "kg.m2", "rad/s") */
    const char *description; /* one line */
    int type;                /* COSIM_REAL (double) or COSIM_INTEGER (int) */
    int causality;           /* COSIM_PARAMETER, COSIM_INPUT or COSIM_OUTPUT */
    int variability;         /* COSIM_FIXED for parameters, COSIM_CONTINUOUS for inputs and
                                outputs, COSIM_CONSTANT for an output that never changes */
    double start;            /* default of a parameter, start of an input, value of a
                                constant (a CHOICE: the index); outputs: 0 here, their start is
                                what <m>_init gives with the parameters (FMI: calculated) */
    size_t offset;           /* byte offset of the value in the model struct */
    const char *text;        /* STRING: the default; CHOICE: the names "a|b|c"; else NULL */
} cosim_variable;

/* memory from whoever hosts a model (an FMU: the FMI callbacks); alloc returns zeroed memory
 * or NULL */
typedef struct {
    void *(*alloc)(void *ctx, size_t size);
    void (*release)(void *ctx, void *p);
    void *ctx;
} cosim_alloc;

/* Python-compatible repr of a double into buf (shortest round trip, "2.0", "nan", "inf") */
const char *cosim_repr(double x, char *buf, size_t len);
/* CPython's math.hypot for two arguments (correctly rounded; differs from libm's hypot) */
double cosim_hypot(double x, double y);
/* CPython's math.hypot(*x) for n <= COSIM_NORM_MAX values: the Euclidean norm, correctly
 * rounded (the one norm of the trajectory planner, Python and C alike) */
enum { COSIM_NORM_MAX = 8 };
double cosim_norm(int n, const double *x);
/* cdef-end */

/* Write a formatted one-line message into msg (if not NULL) and return -1. */
int cosim_fail(char *msg, size_t len, const char *fmt, ...);

/* The parameter checks. Each returns 0, or -1 with the message in msg. */
int cosim_check_finite(char *msg, size_t len, const char *name, double v);
int cosim_check_positive(char *msg, size_t len, const char *name, double v);
int cosim_check_non_negative(char *msg, size_t len, const char *name, double v);
int cosim_check_range(char *msg, size_t len, const char *name, double v, double lo, double hi);
int cosim_check_flag(char *msg, size_t len, const char *name, int v);

/* Copy the start values of the parameters (and inputs) of a table into the struct at base
 * (numbers only: STRING rows are left alone, their storage belongs to the host). */
void cosim_apply_defaults(void *base, const cosim_variable *vars, size_t n, int inputs_too);
/* The index of `name` among the '|'-separated names of a CHOICE row's text, or -1. */
int cosim_choice_index(const char *choices, const char *name);
/* The i-th name of a CHOICE row into buf (empty when out of range); returns buf. */
const char *cosim_choice_name(const char *choices, int i, char *buf, size_t len);

/* The number of equal sub-steps of at most max_substep in dt: max(1, ceil(dt/max_substep - 1e-9)). */
long cosim_substeps(double dt, double max_substep);

/* One classical RK4 step of length h of s' = f(ctx, s) for n <= 16 states, in place. */
typedef void (*cosim_rhs)(const void *ctx, const double *s, double *ds);
void cosim_rk4_step(int n, double *s, double h, cosim_rhs f, const void *ctx);

/* Python's min(a, b) and max(a, b) for two floats: the first argument unless the second one
 * compares smaller (larger). Not fmin/fmax, which treat NaN differently. */
static inline double cosim_pymin(double a, double b) { return b < a ? b : a; }
static inline double cosim_pymax(double a, double b) { return b > a ? b : a; }

#define COSIM_PI 3.141592653589793

#endif
