/* CVODE's right-hand side and root function over a model-exchange FMU (see me_rhs.h).
 *
 * f(t, y):  fmiXSetTime(t); fmiXSetContinuousStates(y); fmiXGetDerivatives -> ydot
 * g(t, y):  fmiXSetTime(t); fmiXSetContinuousStates(y); fmiXGetEventIndicators -> gout
 *
 * A model without states (nx = 0) integrates one dummy state with a zero derivative (CVODE
 * needs one): its derivative is 0 and no state is set. A status above fmi2Warning, or a
 * non-finite derivative, returns -1: CVODE then stops with CV_RHSFUNC_FAIL (or
 * CV_RTFUNC_FAIL) and the host reads `failure` to say why. */
#include "me_rhs.h"

#include <math.h>

static int fmi_failed(cosim_me_rhs *m, int status)
{
    m->failure = 1;
    m->fmi_status = status;
    return -1;
}

static int set_point(cosim_me_rhs *m, double t, void *y)
{
    int status = m->set_time(m->instance, t);
    if (status > 1) {
        return fmi_failed(m, status);
    }
    if (m->nx > 0) {
        status = m->set_states(m->instance, m->nv_data(y), m->nx);
        if (status > 1) {
            return fmi_failed(m, status);
        }
    }
    return 0;
}

int cosim_me_f(double t, void *y, void *ydot, void *user_data)
{
    cosim_me_rhs *m = (cosim_me_rhs *)user_data;
    double *dx = m->nv_data(ydot);
    size_t i;
    int status;
    if (set_point(m, t, y) != 0) {
        return -1;
    }
    if (m->nx == 0) {
        dx[0] = 0.0;
        return 0;
    }
    status = m->get_derivatives(m->instance, dx, m->nx);
    if (status > 1) {
        return fmi_failed(m, status);
    }
    for (i = 0; i < m->nx; i++) {
        if (!isfinite(dx[i])) {
            m->failure = 2;
            m->bad_state = i;
            m->bad_time = t;
            return -1;
        }
    }
    return 0;
}

int cosim_me_g(double t, void *y, double *gout, void *user_data)
{
    cosim_me_rhs *m = (cosim_me_rhs *)user_data;
    int status;
    if (set_point(m, t, y) != 0) {
        return -1;
    }
    status = m->get_indicators(m->instance, gout, m->nz);
    return status > 1 ? fmi_failed(m, status) : 0;
}
