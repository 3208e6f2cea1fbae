/* The px4_bridge FMU: px4_bridge.c behind the shared FMI 2.0 layer (fmus/fmi2/).
 *
 * Inputs: the sensors component's outputs (samples, counts and the truth). Outputs: the rotor
 * speed references for the ESCs, PX4's raw outputs, its arming state and clock. The TCP
 * socket opens at the first fmi2DoStep (nothing is opened while the host only initialises or
 * reads start values) and closes at fmi2FreeInstance or fmi2Reset; a step waits for PX4 at
 * most reply_timeout s (keep it below the master's step timeout). No FMU states: the connection
 * to PX4 cannot be rewound (no_fmu_state: canGetAndSetFMUstate="false", fmi2GetFMUstate and
 * fmi2SetFMUstate refuse, saying so). */
#include "../fmi2/cosim_fmu.h"
#include "px4_bridge.h"

#include <string.h>

static int init(void *m, double start_time, const cosim_fmu_env *env)
{
    px4_bridge *b = (px4_bridge *)m;
    bridge_params p = b->p;
    (void)env;
    if (bridge_init(b, &p) != 0) {
        return -1;
    }
    b->time = start_time;
    return 0;
}

static int step(void *m, double t, double dt)
{
    (void)t;
    return bridge_step((px4_bridge *)m, dt);
}

static void release(void *m, const cosim_fmu_env *env)
{
    (void)env;
    bridge_release((px4_bridge *)m);
}

static const cosim_fmu_model MODEL = {
    "px4_bridge",
    "PX4 SITL's MAVLink simulator interface in lockstep (TCP server: HIL_SENSOR, HIL_GPS, "
    "HIL_STATE_QUATERNION out, HIL_ACTUATOR_CONTROLS in), C99 + POSIX sockets; co-simulation "
    "only (it exchanges with PX4 at the communication steps)",
    0.0, 60.0, 1e-3,
    sizeof(px4_bridge), offsetof(px4_bridge, error),
    bridge_variables, init, NULL, step, release, NULL,
    "the connection to PX4 cannot be rewound",
    NULL, /* co-simulation only: it exchanges with PX4 at the communication steps */
};

const cosim_fmu_model *cosim_fmu_px4_bridge(void)
{
    return &MODEL;
}
