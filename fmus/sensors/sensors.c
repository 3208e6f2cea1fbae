/* The sensors of a multirotor, sampled from its rigid-body state (see sensors.h).
 *
 * Frames. The project's world frame is ENU (x east, y north, z up) and its body frame FLU
 * (x forward, y left, z up); PX4 works in NED and body FRD. With T (ENU -> NED: n = y, e = x,
 * d = -z) and D = diag(1, -1, -1) (FRD <-> FLU), the attitude is R_nb = T R_wb D, a body
 * vector v_FRD = (v_x, -v_y, -v_z) of the FLU one. The geodetic position is PX4's map
 * projection (fmus/common/geodetic.c) about (origin_lat, origin_lon), altitude origin_alt + z.
 *
 * Sampling. Each sensor samples when the end of a step reaches its next sample instant
 * k / rate (at most one sample per step; the first at the first instant after t = 0); its
 * outputs hold the last sample, and its count output says how many there were.
 *
 * Error models (per axis, independent streams of one seeded generator, prng.c):
 *   white noise of density N sampled at rate f:   sigma = N sqrt(f)          (IMU, magnetometer)
 *   bias: first-order Gauss-Markov, correlation time tau, driven by a random walk of density
 *   sigma_b (exact discretisation, Maybeck 4-114, as PX4's Gazebo IMU plugin):
 *       b_k+1 = phi b_k + sigma_b sqrt(tau/2 (1 - phi^2)) w,   phi = exp(-dt/tau)
 *   (tau = 0: a pure random walk, b_k+1 = b_k + sigma_b sqrt(dt) w), started at a turn-on
 *   bias drawn with standard deviation sigma_on;
 *   barometer: white noise of standard deviation sigma per sample plus a linear drift;
 *   GPS: noise per fix on position (horizontal, vertical) and velocity (N, E, D), each
 *   first-order Gauss-Markov of standard deviation sigma and correlation time tau, exactly
 *   discretised and started stationary (n_k+1 = phi n_k + sigma sqrt(1 - phi^2) w,
 *   phi = exp(-dt/tau); tau = 0: white), plus an optional slow wander (the same process with
 *   sigma_w, tau_w), and a latency.
 *
 *   accelerometer = specific force (body FRD) + bias + noise        [m/s2] (-g on z at rest)
 *   gyroscope     = body rates (FRD) + bias + noise                 [rad/s]
 *   magnetometer  = R_nb^T m_NED + bias + noise                     [gauss]
 *     m_NED = F (cos I cos D, cos I sin D, sin I): declination D, inclination I, intensity F
 *   barometer     = ISA pressure at origin_alt + z, + drift + noise [hPa]; ISA temperature [degC]
 *     ISA: T = T0 - L h, p = p0 (T / T0)^(g0 M / (R L)), T0 = 288.15 K, p0 = 101325 Pa,
 *     L = 0.0065 K/m, g0 = 9.80665 m/s2, M = 0.0289644 kg/mol, R = 8.3144598 J/(mol K)
 *   GPS           = geodetic position + wander + noise, NED velocity + noise, delivered gps_delay
 *                   after the instant it describes
 *
 * Perfect sensors (perfect = 1): no noise and no bias, but the magnetometer (every axis) and
 * the pressure get a deterministic alternating dither of +-mag_dither and +-baro_dither: PX4's
 * DataValidator declares a sensor stale when its value changes by less than 1e-6 over 100
 * consecutive axis samples, which a vehicle at rest with exact sensors would trip (the dither
 * must also survive the float32 of MAVLink: at 956 hPa one float32 step is 6.1e-5 hPa = 0.006
 * Pa). The defaults (0.02 Pa, 1e-5 gauss) move PX4's baro height by 2 mm.
 *
 * Defaults and their sources:
 * - geodetic origin: PX4's default SITL home (PX4_HOME_LAT/LON/ALT 47.397742, 8.545594, 488 m);
 *   the Earth field there as PX4 1.15's own world magnetic model gives it (WMM-2020 tables of
 *   src/lib/world_magnetic_model, bilinear in 10 deg cells): declination 3.3505 deg,
 *   inclination 63.1497 deg, 0.48224 gauss. PX4 checks the measured field against its tables
 *   (strength within EKF2_MAG_CHK_STR 0.2 gauss, inclination within EKF2_MAG_CHK_INC 20 deg)
 *   and uses their declination: another origin needs the field of that place.
 * - The noise is that of PX4's own simulation of the x500 (the vehicle flown here), as PX4's
 *   maintainers revised it in 2025-2026: its Gazebo model (PX4-gazebo-models
 *   models/x500_base/model.sdf: "imu: model after IIM42653, remove random walk" 1a73e1f,
 *   "baro: model after BMP390" 23170a9, magnetometer 6c18846) and PX4's simulated GPS
 *   (PX4-Autopilot src/modules/simulation/gz_bridge GZBridge::addGpsNoise, "based on ublox
 *   F9P", and sensor_gps_sim, made to match it in PR 26697). PX4 1.15's own simulation models
 *   (Gazebo Classic iris IMU with a bias random walk, white GPS noise of 0.2/0.5 m) are the
 *   `px4_1_15` sensor setting of flightstack/hil.py; PX4 removed that random walk from both
 *   its Gazebo models in 2025 (also PX4-SITL_gazebo-classic 70683dc, PR 1065); under it PX4's
 *   height estimate drifts here (docs/hil.md).
 * - IMU at 250 Hz (PX4's lockstep rate, IMU_INTEG_RATE 250). White noise of the TDK IIM-42653
 *   as PX4's x500 model gives it per sample at 250 Hz, as a density sigma / sqrt(250):
 *   accelerometer 0.70 mg RMS (the z axis; x and y 0.65 mg) = 6.86e-3 m/s2 -> 4.339e-4
 *   m/s2/sqrt(Hz), gyroscope 0.05 deg/s RMS = 8.727e-4 rad/s -> 5.519e-5 rad/s/sqrt(Hz). No
 *   bias random walk and no turn-on bias, as in PX4's model: an IMU PX4 has calibrated (PX4
 *   requires an accelerometer and gyroscope calibration before it arms a real vehicle). PX4
 *   1.15's Gazebo Classic iris (PX4-SITL_gazebo-classic da7206e0, models/iris/iris.sdf.jinja)
 *   drew an uncalibrated turn-on bias, accelerometer 0.196 m/s2 (20 mg), gyroscope 0.0087 rad/s
 *   (0.5 deg/s) per axis: accel_turn_on_bias, gyro_turn_on_bias (the px4_1_15 setting has
 *   them; PX4's estimator learns accelerometer biases up to EKF2_ABL_LIM = 0.4 m/s2, a 2-sigma
 *   draw of that bias). (Datasheet class: Bosch BMI055 0.014 deg/s/sqrt(Hz) and 150
 *   ug/sqrt(Hz); TDK ICM-20602 4 mdps/sqrt(Hz), 100 ug/sqrt(Hz).)
 * - magnetometer at 100 Hz: the ST IIS2MDC of PX4's x500 model, 3 mgauss RMS per sample ->
 *   3e-4 gauss/sqrt(Hz), no bias random walk.
 * - barometer at 50 Hz: the Bosch BMP390 of PX4's x500 model, 3 Pa RMS white noise per
 *   sample, no drift (MS5611 datasheet: 1.2 Pa RMS at OSR 4096).
 * - GPS at 8 Hz (PX4's u-blox driver configures an M9 to 125 ms, PX4-GPSDrivers ubx.cpp; an
 *   M8 to 5 Hz), PX4's simulated GPS at the same 8 Hz (sensor_gps_sim: per fix
 *   n = 0.76 n + 0.016 w horizontally, 0.024 w vertically; v = 0.54 v + 0.02 w, 0.024 w down)
 *   as sigma and tau: position 0.02462 m per horizontal axis and 0.03693 m vertical with
 *   tau = 0.125 s / ln(1/0.76) = 0.4555 s, velocity 0.02376 m/s north and east, 0.02851 m/s
 *   down with tau = 0.125 s / ln(1/0.54) = 0.2029 s (GZBridge's 30 Hz coefficients give the
 *   same within 12 %: 0.0218 m, 0.459 s; 0.0190 m/s, 0.205 s). Reported as PX4's simulated
 *   GPS reports it: eph 0.9 m, epv 1.78 m (a receiver's accuracy estimate covers its absolute
 *   error, not only this short-term noise; PX4's estimator fuses a fix with max(eph,
 *   EKF2_GPS_P_NOISE) and max(epv, 1.5 EKF2_GPS_P_NOISE)), 10 satellites (SIM_GPS_USED), 3-D
 *   fix. No wander (a stand-alone u-blox M8/M9 also wanders by about a metre over minutes,
 *   CEP 1.5-2.5 m: gps_wander_h/_v/_tau; a mission anchored at the estimate when it starts
 *   sees only the change of that error during the mission), no latency (PX4's simulator
 *   start-up sets EKF2_GPS_DELAY to 10 ms; give gps_delay the value EKF2_GPS_DELAY assumes).
 */
#include "sensors.h"

#include "../common/geodetic.h"
#include "../common/rotation.h"

#include <math.h>
#include <string.h>

#define ISA_T0 288.15
#define ISA_P0 101325.0
#define ISA_L 0.0065
#define ISA_EXPONENT (9.80665 * 0.0289644 / (8.3144598 * ISA_L))
#define KELVIN 273.15
#define DEG (COSIM_PI / 180.0)

enum { S_ACCEL = 0, S_GYRO = 1, S_MAG = 2, S_BARO = 3, S_GPS = 4 };

#define P_(f) offsetof(sensors_model, p.f)
#define U_(f) offsetof(sensors_model, u.f)
#define Y_(f) offsetof(sensors_model, y.f)
#define PAR(name, unit, desc, start) \
    { #name, unit, desc, COSIM_REAL, COSIM_PARAMETER, COSIM_FIXED, start, P_(name), NULL }
#define PARI(name, unit, desc, type, start) \
    { #name, unit, desc, type, COSIM_PARAMETER, COSIM_FIXED, start, P_(name), NULL }
#define IN(name, unit, desc) \
    { #name, unit, desc, COSIM_REAL, COSIM_INPUT, COSIM_CONTINUOUS, 0.0, U_(name), NULL }
#define OUT(name, unit, desc) \
    { #name, unit, desc, COSIM_REAL, COSIM_OUTPUT, COSIM_CONTINUOUS, 0.0, Y_(name), NULL }

static const cosim_variable VARIABLES[] = {
    PARI(seed, "1", "seed of the noise (the same seed gives the same noise)", COSIM_INTEGER, 1),
    PARI(perfect, "1", "perfect sensors: no noise, no bias, only the deterministic dither",
         COSIM_BOOLEAN, 0),
    /* PX4's default SITL home */
    PAR(origin_lat, "deg", "latitude of the world origin", 47.397742),
    PAR(origin_lon, "deg", "longitude of the world origin", 8.545594),
    PAR(origin_alt, "m", "altitude of the world origin (z = 0) above mean sea level", 488.0),
    /* PX4 1.15's WMM-2020 tables at the default home */
    PAR(mag_declination, "deg", "declination of the Earth's field at the origin (east +)",
        3.3505),
    PAR(mag_inclination, "deg", "inclination of the Earth's field at the origin (down +)",
        63.1497),
    PAR(mag_strength, "G", "intensity of the Earth's field at the origin", 0.48224),
    PAR(imu_rate, "Hz", "accelerometer and gyroscope sample rate", 250.0),
    PAR(mag_rate, "Hz", "magnetometer sample rate", 100.0),
    PAR(baro_rate, "Hz", "barometer sample rate", 50.0),
    PAR(gps_rate, "Hz", "GPS fix rate", 8.0),
    /* the IMU of PX4's x500 simulation model (IIM-42653): white noise only (calibrated) */
    PAR(accel_noise_density, "m/s2.rtHz", "accelerometer white noise density", 4.339e-4),
    PAR(accel_random_walk, "m/s3.rtHz", "accelerometer bias random walk", 0.0),
    PAR(accel_bias_tau, "s", "accelerometer bias correlation time (0: random walk)", 300.0),
    PAR(accel_turn_on_bias, "m/s2", "accelerometer turn-on bias, standard deviation", 0.0),
    PAR(gyro_noise_density, "rad/s.rtHz", "gyroscope white noise density", 5.519e-5),
    PAR(gyro_random_walk, "rad/s2.rtHz", "gyroscope bias random walk", 0.0),
    PAR(gyro_bias_tau, "s", "gyroscope bias correlation time (0: random walk)", 1000.0),
    PAR(gyro_turn_on_bias, "rad/s", "gyroscope turn-on bias, standard deviation", 0.0),
    /* the magnetometer (IIS2MDC) and barometer (BMP390) of PX4's x500 simulation model */
    PAR(mag_noise_density, "G/rtHz", "magnetometer white noise density", 3.0e-4),
    PAR(mag_random_walk, "G/s.rtHz", "magnetometer bias random walk", 0.0),
    PAR(mag_bias_tau, "s", "magnetometer bias correlation time (0: random walk)", 600.0),
    PAR(baro_noise, "Pa", "barometer white noise per sample, standard deviation", 3.0),
    PAR(baro_drift, "Pa/s", "barometer drift", 0.0),
    /* PX4's simulated GPS (GZBridge, sensor_gps_sim: Gauss-Markov, after a u-blox F9P) */
    PAR(gps_noise_h, "m", "GPS position noise, standard deviation per horizontal axis",
        0.02462),
    PAR(gps_noise_v, "m", "GPS altitude noise, standard deviation", 0.03693),
    PAR(gps_noise_tau, "s", "correlation time of the GPS position noise (0: white per fix)",
        0.4555),
    { "gps_velocity_noise[1]", "m/s", "GPS velocity noise, standard deviation, north",
      COSIM_REAL, COSIM_PARAMETER, COSIM_FIXED, 0.02376, P_(gps_velocity_noise[0]), NULL },
    { "gps_velocity_noise[2]", "m/s", "GPS velocity noise, standard deviation, east",
      COSIM_REAL, COSIM_PARAMETER, COSIM_FIXED, 0.02376, P_(gps_velocity_noise[1]), NULL },
    { "gps_velocity_noise[3]", "m/s", "GPS velocity noise, standard deviation, down",
      COSIM_REAL, COSIM_PARAMETER, COSIM_FIXED, 0.02851, P_(gps_velocity_noise[2]), NULL },
    PAR(gps_velocity_noise_tau, "s",
        "correlation time of the GPS velocity noise (0: white per fix)", 0.2029),
    PAR(gps_wander_h, "m", "GPS slow position error (Gauss-Markov), standard deviation per "
        "horizontal axis", 0.0),
    PAR(gps_wander_v, "m", "GPS slow altitude error, standard deviation", 0.0),
    PAR(gps_wander_tau, "s", "correlation time of the slow GPS error", 300.0),
    PAR(gps_delay, "s", "GPS latency (a fix describes the vehicle this long before)", 0.0),
    PAR(gps_accuracy_h, "m", "GPS horizontal accuracy reported (eph; 0: the model's own)", 0.9),
    PAR(gps_accuracy_v, "m", "GPS vertical accuracy reported (epv; 0: the model's own)", 1.78),
    PARI(gps_satellites_used, "1", "GPS satellites reported", COSIM_INTEGER, 10),
    PARI(gps_fix_type, "1", "fix type reported: 0 none, 2 2-D, 3 3-D", COSIM_INTEGER, 3),
    PAR(mag_dither, "G", "perfect sensors: alternating dither on each magnetometer axis", 1e-5),
    PAR(baro_dither, "Pa", "perfect sensors: alternating dither on the pressure", 0.02),
    IN(x, "m", "body position x (world: east)"),
    IN(y, "m", "body position y (world: north)"),
    IN(z, "m", "body position z (world: up)"),
    IN(vx, "m/s", "body velocity x (world)"),
    IN(vy, "m/s", "body velocity y (world)"),
    IN(vz, "m/s", "body velocity z (world, up)"),
    { "qw", "1", "attitude quaternion, scalar part (body FLU to world ENU)", COSIM_REAL,
      COSIM_INPUT, COSIM_CONTINUOUS, 1.0, U_(qw), NULL },
    IN(qx, "1", "attitude quaternion, x part"),
    IN(qy, "1", "attitude quaternion, y part"),
    IN(qz, "1", "attitude quaternion, z part"),
    IN(p, "rad/s", "body rate about body x (FLU)"),
    IN(q, "rad/s", "body rate about body y (FLU)"),
    IN(r, "rad/s", "body rate about body z (FLU)"),
    IN(ax, "m/s2", "linear acceleration x (world)"),
    IN(ay, "m/s2", "linear acceleration y (world)"),
    IN(az, "m/s2", "linear acceleration z (world, up)"),
    IN(sfx, "m/s2", "specific force along body x (FLU)"),
    IN(sfy, "m/s2", "specific force along body y (FLU)"),
    IN(sfz, "m/s2", "specific force along body z (FLU; +g at rest)"),
    OUT(acc_x, "m/s2", "accelerometer, body FRD x"),
    OUT(acc_y, "m/s2", "accelerometer, body FRD y"),
    OUT(acc_z, "m/s2", "accelerometer, body FRD z (-g at rest)"),
    OUT(gyro_x, "rad/s", "gyroscope, body FRD x"),
    OUT(gyro_y, "rad/s", "gyroscope, body FRD y"),
    OUT(gyro_z, "rad/s", "gyroscope, body FRD z"),
    OUT(imu_count, "1", "IMU samples taken"),
    OUT(mag_x, "G", "magnetometer, body FRD x"),
    OUT(mag_y, "G", "magnetometer, body FRD y"),
    OUT(mag_z, "G", "magnetometer, body FRD z"),
    OUT(mag_count, "1", "magnetometer samples taken"),
    OUT(pressure, "hPa", "absolute pressure"),
    OUT(temperature, "degC", "air temperature"),
    OUT(pressure_alt, "m", "altitude of the measured pressure (ISA)"),
    OUT(baro_count, "1", "barometer samples taken"),
    OUT(gps_lat, "deg", "GPS latitude"),
    OUT(gps_lon, "deg", "GPS longitude"),
    OUT(gps_alt, "m", "GPS altitude above mean sea level"),
    OUT(gps_vn, "m/s", "GPS velocity north"),
    OUT(gps_ve, "m/s", "GPS velocity east"),
    OUT(gps_vd, "m/s", "GPS velocity down"),
    OUT(gps_eph, "m", "GPS reported horizontal accuracy"),
    OUT(gps_epv, "m", "GPS reported vertical accuracy"),
    OUT(gps_fix, "1", "GPS fix type (0 none, 2 2-D, 3 3-D)"),
    OUT(gps_satellites, "1", "GPS satellites"),
    OUT(gps_count, "1", "GPS fixes delivered"),
    OUT(true_lat, "deg", "true latitude"),
    OUT(true_lon, "deg", "true longitude"),
    OUT(true_alt, "m", "true altitude above mean sea level"),
    OUT(true_qw, "1", "true attitude quaternion (body FRD to NED), scalar part"),
    OUT(true_qx, "1", "true attitude quaternion (body FRD to NED), x part"),
    OUT(true_qy, "1", "true attitude quaternion (body FRD to NED), y part"),
    OUT(true_qz, "1", "true attitude quaternion (body FRD to NED), z part"),
    OUT(true_rollspeed, "rad/s", "true body rate about FRD x"),
    OUT(true_pitchspeed, "rad/s", "true body rate about FRD y"),
    OUT(true_yawspeed, "rad/s", "true body rate about FRD z"),
    OUT(true_vn, "m/s", "true velocity north"),
    OUT(true_ve, "m/s", "true velocity east"),
    OUT(true_vd, "m/s", "true velocity down"),
    OUT(true_an, "m/s2", "true acceleration north"),
    OUT(true_ae, "m/s2", "true acceleration east"),
    OUT(true_ad, "m/s2", "true acceleration down"),
};

const cosim_variable *sensors_variables(size_t *n)
{
    *n = sizeof VARIABLES / sizeof VARIABLES[0];
    return VARIABLES;
}

void sensors_params_default(sensors_params *p)
{
    sensors_model m;
    memset(&m, 0, sizeof m);
    cosim_apply_defaults(&m, VARIABLES, sizeof VARIABLES / sizeof VARIABLES[0], 0);
    *p = m.p;
}

int sensors_params_check(const sensors_params *p, char *msg, size_t len)
{
    const char *pos_names[] = {"imu_rate", "mag_rate", "baro_rate", "gps_rate",
                               "mag_strength", "gps_wander_tau"};
    const double pos[] = {p->imu_rate, p->mag_rate, p->baro_rate, p->gps_rate,
                          p->mag_strength, p->gps_wander_tau};
    const char *nn_names[] = {
        "accel_noise_density", "accel_random_walk", "accel_bias_tau", "accel_turn_on_bias",
        "gyro_noise_density", "gyro_random_walk", "gyro_bias_tau", "gyro_turn_on_bias",
        "mag_noise_density", "mag_random_walk", "mag_bias_tau", "baro_noise",
        "gps_noise_h", "gps_noise_v", "gps_noise_tau", "gps_velocity_noise[1]",
        "gps_velocity_noise[2]", "gps_velocity_noise[3]", "gps_velocity_noise_tau", "gps_wander_h", "gps_wander_v", "gps_delay",
        "gps_accuracy_h", "gps_accuracy_v", "mag_dither", "baro_dither"};
    const double nn[] = {
        p->accel_noise_density, p->accel_random_walk, p->accel_bias_tau, p->accel_turn_on_bias,
        p->gyro_noise_density, p->gyro_random_walk, p->gyro_bias_tau, p->gyro_turn_on_bias,
        p->mag_noise_density, p->mag_random_walk, p->mag_bias_tau, p->baro_noise,
        p->gps_noise_h, p->gps_noise_v, p->gps_noise_tau, p->gps_velocity_noise[0],
        p->gps_velocity_noise[1], p->gps_velocity_noise[2], p->gps_velocity_noise_tau, p->gps_wander_h, p->gps_wander_v, p->gps_delay,
        p->gps_accuracy_h, p->gps_accuracy_v, p->mag_dither, p->baro_dither};
    size_t i;
    if (p->seed < 0) {
        return cosim_fail(msg, len, "seed must be an integer >= 0, got %d", p->seed);
    }
    if (cosim_check_flag(msg, len, "perfect", p->perfect) ||
        cosim_check_range(msg, len, "origin_lat", p->origin_lat, -89.0, 89.0) ||
        cosim_check_range(msg, len, "origin_lon", p->origin_lon, -180.0, 180.0) ||
        cosim_check_range(msg, len, "origin_alt", p->origin_alt, -500.0, 10000.0) ||
        cosim_check_range(msg, len, "mag_declination", p->mag_declination, -180.0, 180.0) ||
        cosim_check_range(msg, len, "mag_inclination", p->mag_inclination, -90.0, 90.0)) {
        return -1;
    }
    for (i = 0; i < sizeof pos / sizeof pos[0]; i++) {
        if (cosim_check_positive(msg, len, pos_names[i], pos[i])) {
            return -1;
        }
    }
    for (i = 0; i < sizeof nn / sizeof nn[0]; i++) {
        if (cosim_check_non_negative(msg, len, nn_names[i], nn[i])) {
            return -1;
        }
    }
    if (cosim_check_finite(msg, len, "baro_drift", p->baro_drift)) {
        return -1;
    }
    if (p->gps_delay * p->gps_rate > SENSORS_GPS_QUEUE - 2) {
        return cosim_fail(msg, len,
                          "gps_delay must hold at most %d fixes (gps_delay * gps_rate <= %d), "
                          "got %g s at %g Hz",
                          SENSORS_GPS_QUEUE - 2, SENSORS_GPS_QUEUE - 2, p->gps_delay,
                          p->gps_rate);
    }
    if (p->gps_satellites_used < 0 || p->gps_satellites_used > 255) {
        return cosim_fail(msg, len, "gps_satellites_used must be in [0, 255], got %d",
                          p->gps_satellites_used);
    }
    if (p->gps_fix_type < 0 || p->gps_fix_type > 8) {
        return cosim_fail(msg, len, "gps_fix_type must be in [0, 8], got %d", p->gps_fix_type);
    }
    return 0;
}

/* ------------------------------------------------------------------ atmosphere and frames */

double sensors_isa_temperature(double h)
{
    return ISA_T0 - ISA_L * h;
}

double sensors_isa_pressure(double h)
{
    return ISA_P0 * pow(sensors_isa_temperature(h) / ISA_T0, ISA_EXPONENT);
}

double sensors_isa_altitude(double pressure)
{
    return ISA_T0 / ISA_L * (1.0 - pow(pressure / ISA_P0, 1.0 / ISA_EXPONENT));
}

/* R_nb = T R_wb D (row-major): rows n, e, d of FRD columns */
static void rotation_frd_ned(const double *q, double *m)
{
    double r[9];
    cosim_quat_to_matrix(q, r);
    m[0] = r[3], m[1] = -r[4], m[2] = -r[5];
    m[3] = r[0], m[4] = -r[1], m[5] = -r[2];
    m[6] = -r[6], m[7] = r[7], m[8] = r[8];
}

void sensors_quat_flu_enu_to_frd_ned(const double *q, double *out)
{
    double m[9], qn[4];
    if (cosim_quat_normalize(q, qn) != 0) {
        qn[0] = 1.0, qn[1] = qn[2] = qn[3] = 0.0;
    }
    rotation_frd_ned(qn, m);
    if (cosim_matrix_to_quat(m, out) != 0) {
        out[0] = 1.0, out[1] = out[2] = out[3] = 0.0;
    }
}

/* the 1-sigma error of white noise and a wander of standard deviations a, b: sqrt(a^2 + b^2) [m],
 * at least GPS_MIN_ACCURACY */
#define GPS_MIN_ACCURACY 0.01
static double reported_accuracy(double a, double b)
{
    double s = sqrt(a * a + b * b);
    return s > GPS_MIN_ACCURACY ? s : GPS_MIN_ACCURACY;
}

/* ------------------------------------------------------------------ noise */

/* one step of a Gauss-Markov bias driven by a random walk of density sigma_b (see above) */
static double gauss_markov(cosim_prng *g, double b, double sigma_b, double tau, double dt)
{
    double phi, s;
    if (sigma_b == 0.0 && tau == 0.0) {
        return b;
    }
    if (tau > 0.0) {
        phi = exp(-dt / tau);
        s = sigma_b * sqrt(0.5 * tau * (1.0 - phi * phi));
    } else {
        phi = 1.0;
        s = sigma_b * sqrt(dt);
    }
    return phi * b + s * cosim_prng_normal(g);
}

/* one step dt of noise of standard deviation sigma: first-order Gauss-Markov of correlation
 * time tau, exactly discretised (n_k+1 = phi n_k + sigma sqrt(1 - phi^2) w, phi = exp(-dt/tau):
 * stationary, sigma at every sample), or white (tau = 0: n_k+1 = sigma w) */
static double correlated(cosim_prng *g, double n, double sigma, double tau, double dt)
{
    double phi = tau > 0.0 ? exp(-dt / tau) : 0.0;
    return phi * n + sigma * sqrt(1.0 - phi * phi) * cosim_prng_normal(g);
}

/* the sample index of time t at rate f: the instants k / f reached by t */
static double sample_index(double t, double rate)
{
    return floor(t * rate + 1e-6);
}

/* ------------------------------------------------------------------ model */

static void truth(sensors_model *m, double *r_nb, double *ned)
{
    const sensors_inputs *u = &m->u;
    double q[4] = {u->qw, u->qx, u->qy, u->qz}, qn[4], g[3];
    sensors_outputs *y = &m->y;
    if (cosim_quat_normalize(q, qn) != 0) {
        qn[0] = 1.0, qn[1] = qn[2] = qn[3] = 0.0;
    }
    rotation_frd_ned(qn, r_nb);
    if (cosim_matrix_to_quat(r_nb, q) != 0) {
        q[0] = 1.0, q[1] = q[2] = q[3] = 0.0;
    }
    ned[0] = u->y, ned[1] = u->x, ned[2] = -u->z;
    cosim_geo_from_ned(m->p.origin_lat, m->p.origin_lon, m->p.origin_alt, ned[0], ned[1],
                       ned[2], g);
    y->true_lat = g[0], y->true_lon = g[1], y->true_alt = g[2];
    y->true_qw = q[0], y->true_qx = q[1], y->true_qy = q[2], y->true_qz = q[3];
    y->true_rollspeed = u->p, y->true_pitchspeed = -u->q, y->true_yawspeed = -u->r;
    y->true_vn = u->vy, y->true_ve = u->vx, y->true_vd = -u->vz;
    y->true_an = u->ay, y->true_ae = u->ax, y->true_ad = -u->az;
}

static void sample_imu(sensors_model *m, int noisy)
{
    const sensors_params *p = &m->p;
    const sensors_inputs *u = &m->u;
    double f[3] = {u->sfx, -u->sfy, -u->sfz}, w[3] = {u->p, -u->q, -u->r};
    double dt = 1.0 / p->imu_rate, sa = p->accel_noise_density * sqrt(p->imu_rate);
    double sg = p->gyro_noise_density * sqrt(p->imu_rate);
    int i;
    for (i = 0; i < 3 && noisy; i++) {
        m->accel_bias[i] = gauss_markov(&m->rng[S_ACCEL], m->accel_bias[i],
                                        p->accel_random_walk, p->accel_bias_tau, dt);
        f[i] += m->accel_bias[i] + sa * cosim_prng_normal(&m->rng[S_ACCEL]);
        m->gyro_bias[i] = gauss_markov(&m->rng[S_GYRO], m->gyro_bias[i], p->gyro_random_walk,
                                       p->gyro_bias_tau, dt);
        w[i] += m->gyro_bias[i] + sg * cosim_prng_normal(&m->rng[S_GYRO]);
    }
    m->y.acc_x = f[0], m->y.acc_y = f[1], m->y.acc_z = f[2];
    m->y.gyro_x = w[0], m->y.gyro_y = w[1], m->y.gyro_z = w[2];
}

/* a magnetometer sample; dither: -1, 0 or +1 times mag_dither (perfect sensors only) */
static void sample_mag(sensors_model *m, const double *r_nb, int noisy, int dither_sign)
{
    const sensors_params *p = &m->p;
    double b[3], dt = 1.0 / p->mag_rate, s = p->mag_noise_density * sqrt(p->mag_rate);
    double dither = p->perfect ? dither_sign * p->mag_dither : 0.0;
    int i;
    for (i = 0; i < 3; i++) { /* R_nb^T m_NED */
        b[i] = r_nb[i] * m->mag_ned[0] + r_nb[3 + i] * m->mag_ned[1] + r_nb[6 + i] * m->mag_ned[2];
        if (noisy) {
            m->mag_bias[i] = gauss_markov(&m->rng[S_MAG], m->mag_bias[i], p->mag_random_walk,
                                          p->mag_bias_tau, dt);
            b[i] += m->mag_bias[i] + s * cosim_prng_normal(&m->rng[S_MAG]);
        }
        b[i] += dither;
    }
    m->y.mag_x = b[0], m->y.mag_y = b[1], m->y.mag_z = b[2];
}

static void sample_baro(sensors_model *m, double t, int noisy, int dither_sign)
{
    const sensors_params *p = &m->p;
    double h = p->origin_alt + m->u.z, pa = sensors_isa_pressure(h);
    if (noisy) {
        pa += p->baro_drift * t + p->baro_noise * cosim_prng_normal(&m->rng[S_BARO]);
    }
    if (p->perfect) {
        pa += dither_sign * p->baro_dither;
    }
    m->y.pressure = pa / 100.0;
    m->y.temperature = sensors_isa_temperature(h) - KELVIN;
    m->y.pressure_alt = sensors_isa_altitude(pa);
}

/* a fix of the state now, queued for release after gps_delay */
static void take_fix(sensors_model *m, double t, const double *ned, int noisy)
{
    const sensors_params *p = &m->p;
    sensors_fix *f;
    double pos[3] = {ned[0], ned[1], ned[2]}, vel[3] = {m->u.vy, m->u.vx, -m->u.vz}, g[3];
    double dt = 1.0 / p->gps_rate;
    const double wander[3] = {p->gps_wander_h, p->gps_wander_h, p->gps_wander_v};
    const double noise[3] = {p->gps_noise_h, p->gps_noise_h, p->gps_noise_v};
    int i;
    for (i = 0; i < 3 && noisy; i++) {
        if (wander[i] > 0.0) {
            m->gps_wander[i] = correlated(&m->rng[S_GPS], m->gps_wander[i], wander[i],
                                          p->gps_wander_tau, dt);
        }
        m->gps_pos_noise[i] = correlated(&m->rng[S_GPS], m->gps_pos_noise[i], noise[i],
                                         p->gps_noise_tau, dt);
        m->gps_vel_noise[i] = correlated(&m->rng[S_GPS], m->gps_vel_noise[i],
                                         p->gps_velocity_noise[i], p->gps_velocity_noise_tau, dt);
        pos[i] += m->gps_wander[i] + m->gps_pos_noise[i];
        vel[i] += m->gps_vel_noise[i];
    }
    cosim_geo_from_ned(p->origin_lat, p->origin_lon, p->origin_alt, pos[0], pos[1], pos[2], g);
    if (m->queue_len == SENSORS_GPS_QUEUE) { /* cannot happen with a checked gps_delay */
        m->queue_head = (m->queue_head + 1) % SENSORS_GPS_QUEUE;
        m->queue_len--;
    }
    f = &m->queue[(m->queue_head + m->queue_len) % SENSORS_GPS_QUEUE];
    f->release = t + p->gps_delay;
    f->lat = g[0], f->lon = g[1], f->alt = g[2];
    f->vn = vel[0], f->ve = vel[1], f->vd = vel[2];
    m->queue_len++;
}

/* deliver the fixes due by t (the last one becomes the output) */
static void release_fixes(sensors_model *m, double t)
{
    while (m->queue_len > 0 && m->queue[m->queue_head].release <= t + 1e-9) {
        const sensors_fix *f = &m->queue[m->queue_head];
        sensors_outputs *y = &m->y;
        y->gps_lat = f->lat, y->gps_lon = f->lon, y->gps_alt = f->alt;
        y->gps_vn = f->vn, y->gps_ve = f->ve, y->gps_vd = f->vd;
        y->gps_count += 1.0;
        m->queue_head = (m->queue_head + 1) % SENSORS_GPS_QUEUE;
        m->queue_len--;
    }
}

void sensors_update_truth(sensors_model *m)
{
    double r_nb[9], ned[3], g[3];
    sensors_outputs *y = &m->y;
    truth(m, r_nb, ned);
    if (y->imu_count == 0.0) { /* before the first sample: the exact values */
        sample_imu(m, 0);
    }
    if (y->mag_count == 0.0) {
        sample_mag(m, r_nb, 0, 0);
    }
    if (y->baro_count == 0.0) {
        sample_baro(m, 0.0, 0, 0);
    }
    if (y->gps_count == 0.0) {
        cosim_geo_from_ned(m->p.origin_lat, m->p.origin_lon, m->p.origin_alt, ned[0], ned[1],
                           ned[2], g);
        y->gps_lat = g[0], y->gps_lon = g[1], y->gps_alt = g[2];
        y->gps_vn = m->u.vy, y->gps_ve = m->u.vx, y->gps_vd = -m->u.vz;
    }
}

void sensors_reset(sensors_model *m)
{
    const sensors_params *p = &m->p;
    int i;
    memset(&m->y, 0, sizeof m->y);
    memset(m->queue, 0, sizeof m->queue);
    m->queue_head = m->queue_len = 0;
    m->time = 0.0;
    m->imu_k = m->mag_k = m->baro_k = m->gps_k = 0.0;
    for (i = 0; i < SENSORS_N_STREAMS; i++) {
        cosim_prng_seed(&m->rng[i], (unsigned long long)p->seed, (unsigned long long)i + 1);
    }
    for (i = 0; i < 3; i++) {
        int on = !p->perfect;
        m->accel_bias[i] = on ? p->accel_turn_on_bias * cosim_prng_normal(&m->rng[S_ACCEL]) : 0.0;
        m->gyro_bias[i] = on ? p->gyro_turn_on_bias * cosim_prng_normal(&m->rng[S_GYRO]) : 0.0;
        m->mag_bias[i] = 0.0;
        m->gps_wander[i] = on ? (i < 2 ? p->gps_wander_h : p->gps_wander_v) *
                                    cosim_prng_normal(&m->rng[S_GPS])
                              : 0.0;
    }
    for (i = 0; i < 3; i++) { /* the correlated noise starts stationary */
        int on = !p->perfect;
        m->gps_pos_noise[i] = on && p->gps_noise_tau > 0.0
                                  ? (i < 2 ? p->gps_noise_h : p->gps_noise_v) *
                                        cosim_prng_normal(&m->rng[S_GPS])
                                  : 0.0;
        m->gps_vel_noise[i] = on && p->gps_velocity_noise_tau > 0.0
                                  ? p->gps_velocity_noise[i] * cosim_prng_normal(&m->rng[S_GPS])
                                  : 0.0;
    }
    {
        double dec = p->mag_declination * DEG, inc = p->mag_inclination * DEG;
        double h = p->mag_strength * cos(inc);
        m->mag_ned[0] = h * cos(dec);
        m->mag_ned[1] = h * sin(dec);
        m->mag_ned[2] = p->mag_strength * sin(inc);
    }
    /* what a receiver reports is its own 1-sigma error, per horizontal axis and vertical (PX4's
     * estimator reads eph/epv so: EKF2 fuses GPS with max(eph, EKF2_GPS_P_NOISE)); 0 = that of
     * this model (white noise and wander; 1 cm at least, so perfect sensors report 0.01 m) */
    m->y.gps_eph = p->gps_accuracy_h > 0.0 ? p->gps_accuracy_h : reported_accuracy(
        p->perfect ? 0.0 : p->gps_noise_h, p->perfect ? 0.0 : p->gps_wander_h);
    m->y.gps_epv = p->gps_accuracy_v > 0.0 ? p->gps_accuracy_v : reported_accuracy(
        p->perfect ? 0.0 : p->gps_noise_v, p->perfect ? 0.0 : p->gps_wander_v);
    m->y.gps_fix = p->gps_fix_type, m->y.gps_satellites = p->gps_satellites_used;
    sensors_update_truth(m);
}

int sensors_init(sensors_model *m, const sensors_params *p)
{
    memset(m, 0, sizeof *m);
    m->u.qw = 1.0;
    if (sensors_params_check(p, m->error, sizeof m->error)) {
        return -1;
    }
    m->p = *p;
    sensors_reset(m);
    return 0;
}

int sensors_step(sensors_model *m, double dt)
{
    const sensors_params *p = &m->p;
    const sensors_inputs *u = &m->u;
    const double in[] = {u->x, u->y, u->z, u->vx, u->vy, u->vz, u->qw, u->qx, u->qy, u->qz,
                         u->p, u->q, u->r, u->ax, u->ay, u->az, u->sfx, u->sfy, u->sfz};
    double te, r_nb[9], ned[3], k;
    int noisy = !p->perfect;
    size_t i;
    static const char *const names[] = {"x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz",
                                        "p", "q", "r", "ax", "ay", "az", "sfx", "sfy", "sfz"};
    if (cosim_check_positive(m->error, sizeof m->error, "dt", dt)) {
        return -1;
    }
    for (i = 0; i < sizeof names / sizeof names[0]; i++) {
        if (cosim_check_finite(m->error, sizeof m->error, names[i], in[i])) {
            return -1;
        }
    }
    te = m->time + dt;
    truth(m, r_nb, ned);
    if ((k = sample_index(te, p->imu_rate)) > m->imu_k) {
        m->imu_k = k;
        sample_imu(m, noisy);
        m->y.imu_count += 1.0;
    }
    if ((k = sample_index(te, p->mag_rate)) > m->mag_k) {
        m->mag_k = k;
        m->y.mag_count += 1.0;
        sample_mag(m, r_nb, noisy, fmod(m->y.mag_count, 2.0) == 1.0 ? 1 : -1);
    }
    if ((k = sample_index(te, p->baro_rate)) > m->baro_k) {
        m->baro_k = k;
        m->y.baro_count += 1.0;
        sample_baro(m, te, noisy, fmod(m->y.baro_count, 2.0) == 1.0 ? 1 : -1);
    }
    if ((k = sample_index(te, p->gps_rate)) > m->gps_k) {
        m->gps_k = k;
        take_fix(m, te, ned, noisy);
    }
    release_fixes(m, te);
    m->time = te;
    return 0;
}
