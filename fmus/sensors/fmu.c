/* The sensors FMU: sensors.c behind the shared FMI 2.0 layer (fmus/fmi2/).
 *
 * Inputs: the rigid body's state and accelerations (multirotor_body's outputs of the same
 * names). Outputs: the IMU, magnetometer, barometer and GPS samples in PX4's frames and units,
 * their sample counts, and the true state in the same frames. One communication step from t
 * takes the samples due at t + dt from the inputs (see sensors.c); at initialization the
 * outputs are the exact values of the start inputs. */
#include "../fmi2/cosim_fmu.h"
#include "sensors.h"

static int init(void *m, double start_time, const cosim_fmu_env *env)
{
    sensors_model *s = (sensors_model *)m;
    sensors_params p = s->p;
    (void)env;
    if (sensors_init(s, &p) != 0) {
        return -1;
    }
    s->time = start_time;
    return 0;
}

static void initialized(void *m)
{
    sensors_update_truth((sensors_model *)m);
}

static int step(void *m, double t, double dt)
{
    (void)t;
    return sensors_step((sensors_model *)m, dt);
}

static const cosim_fmu_model MODEL = {
    "sensors",
    "IMU, magnetometer, barometer and GPS of a multirotor with seeded noise and bias, in PX4's "
    "frames and units, C99; co-simulation only (it samples at its own rates)",
    0.0, 1.0, 1e-3,
    sizeof(sensors_model), offsetof(sensors_model, error),
    sensors_variables, init, initialized, step, NULL, NULL, NULL,
    NULL, /* co-simulation only: the sensors sample at their rates */
};

const cosim_fmu_model *cosim_fmu_sensors(void)
{
    return &MODEL;
}
