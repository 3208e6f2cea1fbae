/* A gain: one input, one output, y = k u + offset. Equations and units: gain.c. */
#ifndef COSIM_GAIN_H
#define COSIM_GAIN_H

#include "../common/cosim_model.h"

/* cdef-begin */
typedef struct {
    double k;      /* gain [1] */
    double offset; /* added to k u [1] */
} gain_params;

typedef struct {
    double u; /* input [1] */
} gain_inputs;

typedef struct {
    double y; /* output [1]: k u + offset */
} gain_outputs;

typedef struct {
    gain_params p;
    gain_inputs u;
    gain_outputs y;
    char error[256];
} gain_model;

void gain_params_default(gain_params *p);
int gain_params_check(const gain_params *p, char *msg, size_t len);
int gain_init(gain_model *g, const gain_params *p);
/* y = k u + offset for the held input (after init and after every step) */
void gain_outputs_update(gain_model *g);
int gain_step(gain_model *g, double dt);
const cosim_variable *gain_variables(size_t *n);
/* cdef-end */

#endif
