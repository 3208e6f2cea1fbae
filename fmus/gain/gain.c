/* A gain, the smallest model of the core: one input u, one output y, two parameters.
 *
 *   y = k u + offset        (dimensionless; a static block, no state)
 *
 * The output follows the held input: after initialisation it is computed from the input's
 * start value (or the value set in initialization mode), after a step from the input held
 * over it. It is the floor of what an FMU of this code base costs a master per communication
 * step (one fmi2SetReal, fmi2DoStep and fmi2GetReal of one value, no physics): see
 * benchmarks/cosim_speed.py. */
#include "gain.h"

#include <string.h>

#define P_(f) offsetof(gain_model, p.f)
#define U_(f) offsetof(gain_model, u.f)
#define Y_(f) offsetof(gain_model, y.f)

static const cosim_variable VARIABLES[] = {
    {"k", "1", "gain: y = k u + offset", COSIM_REAL, COSIM_PARAMETER, COSIM_FIXED, 1.0, P_(k),
     NULL},
    {"offset", "1", "offset: y = k u + offset", COSIM_REAL, COSIM_PARAMETER, COSIM_FIXED, 0.0,
     P_(offset), NULL},
    {"u", "1", "input", COSIM_REAL, COSIM_INPUT, COSIM_CONTINUOUS, 0.0, U_(u), NULL},
    {"y", "1", "output: k u + offset", COSIM_REAL, COSIM_OUTPUT, COSIM_CONTINUOUS, 0.0, Y_(y),
     NULL},
};

const cosim_variable *gain_variables(size_t *n)
{
    *n = sizeof VARIABLES / sizeof VARIABLES[0];
    return VARIABLES;
}

void gain_params_default(gain_params *p)
{
    gain_model g;
    memset(&g, 0, sizeof g);
    cosim_apply_defaults(&g, VARIABLES, sizeof VARIABLES / sizeof VARIABLES[0], 0);
    *p = g.p;
}

int gain_params_check(const gain_params *p, char *msg, size_t len)
{
    if (cosim_check_finite(msg, len, "k", p->k)) {
        return -1;
    }
    return cosim_check_finite(msg, len, "offset", p->offset);
}

int gain_init(gain_model *g, const gain_params *p)
{
    memset(g, 0, sizeof *g);
    if (gain_params_check(p, g->error, sizeof g->error)) {
        return -1;
    }
    g->p = *p;
    return 0;
}

void gain_outputs_update(gain_model *g)
{
    g->y.y = g->p.k * g->u.u + g->p.offset;
}

int gain_step(gain_model *g, double dt)
{
    if (cosim_check_positive(g->error, sizeof g->error, "dt", dt)
        || cosim_check_finite(g->error, sizeof g->error, "u", g->u.u)) {
        return -1;
    }
    gain_outputs_update(g);
    return 0;
}
