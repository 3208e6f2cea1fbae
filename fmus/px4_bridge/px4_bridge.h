/* PX4's simulator (HIL) interface as a co-simulation component: a TCP server PX4 SITL connects
 * to, exchanging MAVLink in lockstep every exchange_period of simulated time (HIL_SENSOR,
 * HIL_GPS, HIL_STATE_QUATERNION out, HIL_ACTUATOR_CONTROLS in) and turning PX4's motor
 * outputs into rotor speed references. Protocol, timing, start-up and the u -> omega mapping:
 * px4_bridge.c. */
#ifndef COSIM_PX4_BRIDGE_H
#define COSIM_PX4_BRIDGE_H

#include "../common/cosim_model.h"
#include "mavlink.h"

/* cdef-begin */
enum { BRIDGE_MAX_MOTORS = 6 };

typedef struct {
    const char *address;      /* IPv4 address to listen on */
    int port;                 /* TCP port PX4 connects to (0: any free one) */
    double exchange_period;   /* simulated time between HIL_SENSOR messages [s] */
    double realtime_factor;   /* simulated s per wall s once PX4 runs (0: as fast as it answers) */
    double connect_timeout;   /* wall s to wait for PX4 to connect */
    double boot_timeout;      /* wall s from the connection to PX4's first actuator outputs */
    double reply_timeout;     /* wall s to wait for each HIL_ACTUATOR_CONTROLS */
    int motors;               /* motor outputs used (controls[0 .. motors-1]) */
    double omega_min;         /* rotor speed of an armed motor at output 0 [rad/s] */
    double omega_max;         /* rotor speed at output 1 [rad/s] */
    double utc_start;         /* UTC of simulated time 0, s since 1970 (HIL_GPS time) */
    double truth_rate;        /* HIL_STATE_QUATERNION rate [Hz] (0: the interval PX4 asks) */
} bridge_params;

typedef struct {
    double acc_x, acc_y, acc_z, gyro_x, gyro_y, gyro_z, imu_count;
    double mag_x, mag_y, mag_z, mag_count;
    double pressure, temperature, pressure_alt, baro_count;
    double gps_lat, gps_lon, gps_alt, gps_vn, gps_ve, gps_vd, gps_eph, gps_epv, gps_fix,
        gps_satellites, gps_count;
    double true_lat, true_lon, true_alt, true_qw, true_qx, true_qy, true_qz, true_rollspeed,
        true_pitchspeed, true_yawspeed, true_vn, true_ve, true_vd, true_an, true_ae, true_ad;
} bridge_inputs;

typedef struct {
    double omega_ref[BRIDGE_MAX_MOTORS]; /* rotor speed references [rad/s] */
    double control[BRIDGE_MAX_MOTORS];   /* PX4's outputs controls[0..5] */
    double armed;                        /* 1 when PX4 reports armed */
    double px4_time;                     /* PX4's clock at the last reply [s] */
    double connected;                    /* 1 once PX4 connected */
    double exchanges;                    /* HIL_SENSOR messages sent */
    double replies;                      /* HIL_ACTUATOR_CONTROLS received */
    double wait_time;                    /* wall s spent waiting for PX4's replies */
    double lag;                          /* wall time behind the pace [s] (0 when on time) */
    double port;                         /* the port listened on */
    double wall_clock;                   /* the monotonic clock at the end of the step [s]
                                            (CLOCK_MONOTONIC: to align with other processes) */
} bridge_outputs;

typedef struct {
    bridge_params p;
    bridge_inputs u;
    bridge_outputs y;
    double time;
    int listening, connected, listen_fd, conn_fd;
    int lockstep;                /* 1 from PX4's first HIL_ACTUATOR_CONTROLS on */
    double start_wall;           /* wall time of the first step */
    double connect_wall;         /* wall time of the connection */
    double pace_wall, pace_sim;  /* the anchor of the pacing */
    double pace_rate;            /* simulated s per wall s of the current pacing (0: none) */
    double next_heartbeat;       /* simulated time of the next HEARTBEAT [s] */
    long long exchange_k;        /* index of the last exchange (time = k * period) */
    long long period_us;
    long long truth_interval_us; /* 0: none */
    long long next_truth_us;
    double last_mag, last_baro, last_gps; /* sample counts at the last exchange */
    uint8_t seq;
    mav_parser parser;
    char error[256];
} px4_bridge;

void bridge_params_default(bridge_params *p);
int bridge_params_check(const bridge_params *p, char *msg, size_t len);
int bridge_init(px4_bridge *b, const bridge_params *p);
/* close the sockets (the connection ends; PX4's clock stops) */
void bridge_release(px4_bridge *b);
int bridge_step(px4_bridge *b, double dt);
const cosim_variable *bridge_variables(size_t *n);
/* the rotor speed reference of a PX4 output u in [0, 1] (armed; 0 when disarmed) */
double bridge_omega_ref(const bridge_params *p, double u, int armed);
/* cdef-end */

#endif
