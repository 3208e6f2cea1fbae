/* The sensors of a multirotor and the world they measure: IMU (accelerometer, gyroscope),
 * magnetometer, barometer and GPS with configurable noise and bias, sampled from the rigid
 * body's state, in the frames and units PX4's simulator interface expects (body FRD, NED,
 * gauss, hPa, degrees), plus the true state in the same frames (PX4's ground truth).
 * Equations, frames, defaults and their sources: sensors.c. */
#ifndef COSIM_SENSORS_H
#define COSIM_SENSORS_H

#include "../common/cosim_model.h"
#include "prng.h"

/* cdef-begin */
enum { SENSORS_GPS_QUEUE = 64, SENSORS_N_STREAMS = 5 };

typedef struct {
    int seed;                    /* noise seed (reproducible sequences) */
    int perfect;                 /* 1 = no noise, no bias, only the deterministic dither */
    double origin_lat;           /* geodetic origin of the world frame [deg] */
    double origin_lon;           /* [deg] */
    double origin_alt;           /* altitude of world z = 0 above mean sea level [m] */
    double mag_declination;      /* Earth field at the origin: declination [deg] (east +) */
    double mag_inclination;      /* inclination [deg] (down +) */
    double mag_strength;         /* total intensity [gauss] */
    double imu_rate, mag_rate, baro_rate, gps_rate; /* sample rates [Hz] */
    double accel_noise_density;  /* white noise [m/s2/sqrt(Hz)] */
    double accel_random_walk;    /* bias random walk [m/s3/sqrt(Hz)] */
    double accel_bias_tau;       /* bias correlation time [s] (0: pure random walk) */
    double accel_turn_on_bias;   /* initial bias, standard deviation per axis [m/s2] */
    double gyro_noise_density;   /* [rad/s/sqrt(Hz)] */
    double gyro_random_walk;     /* [rad/s2/sqrt(Hz)] */
    double gyro_bias_tau;        /* [s] */
    double gyro_turn_on_bias;    /* [rad/s] */
    double mag_noise_density;    /* [gauss/sqrt(Hz)] */
    double mag_random_walk;      /* [gauss/s/sqrt(Hz)] */
    double mag_bias_tau;         /* [s] */
    double baro_noise;           /* white noise per sample, standard deviation [Pa] */
    double baro_drift;           /* constant drift of the pressure [Pa/s] */
    double gps_noise_h;          /* position noise, standard deviation per horizontal axis [m] */
    double gps_noise_v;          /* vertical [m] */
    double gps_noise_tau;        /* its correlation time (first-order Gauss-Markov) [s]
                                    (0: white, independent per fix) */
    double gps_velocity_noise[3];/* velocity noise, standard deviation, north, east, down [m/s] */
    double gps_velocity_noise_tau; /* its correlation time [s] (0: white) */
    double gps_wander_h;         /* slow position error (Gauss-Markov), standard deviation,
                                    per horizontal axis [m] (0: none) */
    double gps_wander_v;         /* vertical [m] */
    double gps_wander_tau;       /* its correlation time [s] */
    double gps_delay;            /* latency of a fix [s] */
    double gps_accuracy_h;       /* reported horizontal accuracy (eph; 0: the model's) [m] */
    double gps_accuracy_v;       /* reported vertical accuracy (epv; 0: the model's) [m] */
    int gps_satellites_used;     /* satellites reported */
    int gps_fix_type;            /* 0 no fix, 2 2-D, 3 3-D */
    double mag_dither;           /* perfect sensors: +-this on every magnetometer axis, alternating
                                    per sample [gauss] */
    double baro_dither;          /* perfect sensors: +-this on the pressure [Pa] */
} sensors_params;

typedef struct {
    double x, y, z, vx, vy, vz;          /* body position [m], velocity [m/s] (world ENU) */
    double qw, qx, qy, qz;               /* attitude, body (FLU) to world (ENU) */
    double p, q, r;                      /* body rates (FLU) [rad/s] */
    double ax, ay, az;                   /* linear acceleration (world ENU) [m/s2] */
    double sfx, sfy, sfz;                /* specific force (body FLU) [m/s2] */
} sensors_inputs;

typedef struct {
    double acc_x, acc_y, acc_z;          /* accelerometer, body FRD [m/s2] */
    double gyro_x, gyro_y, gyro_z;       /* gyroscope, body FRD [rad/s] */
    double imu_count;                    /* IMU samples so far */
    double mag_x, mag_y, mag_z;          /* magnetometer, body FRD [gauss] */
    double mag_count;
    double pressure;                     /* absolute pressure [hPa] */
    double temperature;                  /* [degC] */
    double pressure_alt;                 /* altitude of the measured pressure (ISA) [m] */
    double baro_count;
    double gps_lat, gps_lon;             /* [deg] */
    double gps_alt;                      /* above mean sea level [m] */
    double gps_vn, gps_ve, gps_vd;       /* velocity NED [m/s] */
    double gps_eph, gps_epv;             /* reported accuracy [m] */
    double gps_fix, gps_satellites;
    double gps_count;                    /* fixes delivered so far */
    double true_lat, true_lon, true_alt; /* the true position [deg, deg, m MSL] */
    double true_qw, true_qx, true_qy, true_qz; /* true attitude, body FRD to NED */
    double true_rollspeed, true_pitchspeed, true_yawspeed; /* true rates, body FRD [rad/s] */
    double true_vn, true_ve, true_vd;    /* true velocity NED [m/s] */
    double true_an, true_ae, true_ad;    /* true acceleration NED [m/s2] */
} sensors_outputs;

typedef struct {
    double release;                      /* time the fix comes out [s] */
    double lat, lon, alt, vn, ve, vd;
} sensors_fix;

typedef struct {
    sensors_params p;
    sensors_inputs u;
    sensors_outputs y;
    double time;
    double imu_k, mag_k, baro_k, gps_k;  /* index of the last sample instant taken */
    cosim_prng rng[SENSORS_N_STREAMS];   /* accel, gyro, mag, baro, gps */
    double accel_bias[3], gyro_bias[3], mag_bias[3], gps_wander[3];
    double gps_pos_noise[3], gps_vel_noise[3]; /* the GPS noise now, NED [m], [m/s] */
    double mag_ned[3];                   /* the Earth field, NED [gauss] */
    sensors_fix queue[SENSORS_GPS_QUEUE];
    int queue_head, queue_len;
    char error[256];
} sensors_model;

void sensors_params_default(sensors_params *p);
int sensors_params_check(const sensors_params *p, char *msg, size_t len);
int sensors_init(sensors_model *m, const sensors_params *p);
void sensors_reset(sensors_model *m);
/* the outputs of the held inputs without a new sample (after the inputs are set at start) */
void sensors_update_truth(sensors_model *m);
int sensors_step(sensors_model *m, double dt);
const cosim_variable *sensors_variables(size_t *n);

/* the ISA atmosphere: pressure [Pa] and temperature [K] at altitude h [m MSL], and the
 * altitude of a pressure */
double sensors_isa_pressure(double h);
double sensors_isa_temperature(double h);
double sensors_isa_altitude(double pressure);
/* the body (FLU) to world (ENU) quaternion as body FRD to NED (qw >= 0) */
void sensors_quat_flu_enu_to_frd_ned(const double *q, double *out);
/* cdef-end */

#endif
