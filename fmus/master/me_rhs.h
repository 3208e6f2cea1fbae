/* The right-hand side and root function CVODE calls for a model-exchange FMU
 * (cosim/fmi/me.py), in C: per call fmiXSetTime, fmiXSetContinuousStates and
 * fmiXGetDerivatives (FMI 2.0) or fmi3GetContinuousStateDerivatives (FMI 3.0), or
 * fmiXGetEventIndicators, with no Python in between. FMI 2.0 and 3.0 have the same C shapes
 * for these calls (instance, double) and (instance, double *, size_t), so one struct serves
 * both. The N_Vector's data comes from the library's own N_VGetArrayPointer (the caller gives
 * its address: SUNDIALS is loaded by the host, not linked here). Details: me_rhs.c. */
#ifndef COSIM_ME_RHS_H
#define COSIM_ME_RHS_H

#include <stddef.h>

/* cdef-begin */
typedef struct {
    void *instance;                                        /* fmi2Component / fmi3Instance */
    int (*set_time)(void *c, double t);
    int (*set_states)(void *c, const double *x, size_t nx);
    int (*get_derivatives)(void *c, double *dx, size_t nx);
    int (*get_indicators)(void *c, double *z, size_t nz);
    double *(*nv_data)(void *v);                           /* N_VGetArrayPointer */
    size_t nx, nz;
    /* why the last call returned -1: 1 an FMI call above warning (status in fmi_status),
     * 2 a non-finite derivative (index in bad_state, time in bad_time) */
    int failure, fmi_status;
    size_t bad_state;
    double bad_time;
} cosim_me_rhs;

/* CVRhsFn: dx/dt at (t, y) into ydot; 0, or -1 (an unrecoverable failure, see failure) */
int cosim_me_f(double t, void *y, void *ydot, void *user_data);
/* CVRootFn: the event indicators at (t, y) into gout; 0 or -1 */
int cosim_me_g(double t, void *y, double *gout, void *user_data);
/* cdef-end */

#endif
