/* The wind FMU: wind.c behind the shared FMI 2.0 layer (fmus/fmi2/).
 *
 * No inputs. Outputs: the wind velocity (world, z up) for the multirotor body's wind inputs
 * (wind_x -> body.wind_x, ...) and its parts. The mean wind and the gust are tunable (a host
 * may change them between steps); the turbulence level, altitude, sweep speed and seed are
 * fixed. One communication step is one exact sample of the Dryden filters over the step
 * (wind.c). Co-simulation only: the turbulence is a sampled random process (no continuous
 * states to hand to an integrator). */
#include "../fmi2/cosim_fmu.h"
#include "wind.h"

static int init(void *m, double start_time, const cosim_fmu_env *env)
{
    wind_model *w = (wind_model *)m;
    wind_params p = w->p;
    (void)env;
    return wind_init(w, &p, start_time);
}

static int step(void *m, double t, double dt)
{
    wind_model *w = (wind_model *)m;
    w->time = t; /* the host's time of the step's start: the gust is sampled at t + dt */
    return wind_step(w, dt);
}

static const cosim_fmu_model MODEL = {
    "wind",
    "Wind: mean wind, 1-cos gust, Dryden turbulence (MIL-F-8785C low altitude), C99; "
    "co-simulation only",
    0.0, 10.0, 1e-3,
    sizeof(wind_model), offsetof(wind_model, error),
    wind_variables, init, NULL, step, NULL, NULL, NULL,
    NULL, /* co-simulation only: a sampled random process */
};

const cosim_fmu_model *cosim_fmu_wind(void)
{
    return &MODEL;
}
