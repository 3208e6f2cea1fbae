/* PX4's simulator interface (simulator_mavlink, "lockstep") as a co-simulation component.
 *
 * PX4 SITL started with a MAVLink-simulator airframe (PX4 1.15: 10016 none_iris) connects as
 * a TCP client to port 4560 (+ instance) and lets the simulator set its clock: every
 * HIL_SENSOR with id 0 sets PX4's time to its time_usec, PX4 runs what is due, and answers
 * with one HIL_ACTUATOR_CONTROLS whose time_usec is that time. This component is the
 * simulator side:
 *
 * - At its first step it listens on address:port (non-blocking). Until PX4 connects, and
 *   from the connection until PX4's first HIL_ACTUATOR_CONTROLS (PX4's start-up script waits
 *   for the first HIL_SENSOR; its controllers start later, in wall time), the co-simulation is
 *   paced at wall-clock time and the sensors are sent without waiting for replies. The
 *   connection must come within connect_timeout s, the first reply within boot_timeout s.
 * - Lockstep: at every multiple k of exchange_period (4 ms: PX4's 250 Hz; PX4 1.15 with its
 *   default IMU_GYRO_RATEMAX/IMU_INTEG_RATE does not answer every message at 1 or 2 ms) the
 *   step ending there sends HIL_SENSOR (time_usec = k * period in us; accelerometer and
 *   gyroscope always, the magnetometer and barometer when they have a new sample), HIL_GPS
 *   when the GPS has a new fix, HIL_STATE_QUATERNION (the truth) at the interval PX4 asks
 *   for with MAV_CMD_SET_MESSAGE_INTERVAL (or truth_rate), a HEARTBEAT every second, and
 *   then waits for the HIL_ACTUATOR_CONTROLS with that time_usec (older ones are dropped):
 *   no reply within reply_timeout s fails the step, naming PX4. Between exchanges the
 *   outputs hold PX4's last answer (zero-order hold).
 * - Pacing: from the first reply on, simulated time runs at realtime_factor times wall time
 *   (the step sleeps until its end is due; 0 = as fast as PX4 answers). Pacing here paces the
 *   whole co-simulation in lockstep. lag says how far behind the pace the run is.
 * - Outputs: controls[i] of HIL_ACTUATOR_CONTROLS (PX4's output channel i+1, in [0, 1] for
 *   motors; 10016's channels 1..4 are Motor 1..4 in PX4's quad-X order, the order of
 *   multirotor_body's quad_x layout) become the ESC speed references
 *
 *       omega_ref_i = omega_min + (omega_max - omega_min) u_i   when armed (mode & 128)
 *       omega_ref_i = 0                                          when disarmed
 *
 *   as PX4 1.15 maps them for its x500 in Gazebo (airframe 4001_gz_x500: SIM_GZ_EC_MIN 150,
 *   SIM_GZ_EC_MAX 1000 rad/s for motors 1-4; gz_bridge's GZMixingInterfaceESC interpolates
 *   the mixer output x = 2 u - 1 in [-1, 1] onto [MIN, MAX]: omega = 150 + 850 u; 0 when
 *   disarmed, SIM_GZ_EC_DIS). With thrust k_T omega^2 the thrust is T_max (a + (1 - a) u)^2,
 *   a = omega_min / omega_max; PX4's thrust model T/T_max = f u^2 + (1 - f) u with THR_MDL_FAC
 *   f = (1 - a)^2 matches it to within a^2 (1 - u) T_max (2.25 % of T_max at a = 0.15), so set
 *   THR_MDL_FAC to (1 - a)^2 (0.7225). (PX4's 4001_gz_x500 leaves THR_MDL_FAC at 0 and
 *   MPC_THR_HOVER at 0.60: flightstack/px4/params.py sets both from this map.)
 *
 * Units and frames on the wire (what PX4 1.15's simulator_mavlink reads): HIL_SENSOR
 * accelerometer (specific force) m/s2 and gyroscope rad/s in body FRD, magnetometer gauss,
 * abs_pressure hPa, temperature degC, fields_updated bits accel 0x7, gyro 0x38, mag 0x1C0,
 * baro 0x1A00 (abs_pressure | pressure_alt | temperature: PX4 needs all three); HIL_GPS lat/lon
 * degE7, alt mm, eph/epv cm, velocities cm/s NED, cog cdeg (65535 unknown), time_usec = UTC us
 * (utc_start + simulated time); HIL_STATE_QUATERNION attitude body FRD -> NED, rates FRD,
 * lat/lon degE7, alt mm, velocity cm/s NED, acceleration NED in mm/s2 (PX4 divides by 1000
 * into its ground-truth local position). The inputs carry these quantities in SI units, the
 * frames already PX4's (the sensors component). */
#define _POSIX_C_SOURCE 200809L

#include "px4_bridge.h"

#include "link.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

enum {
    SYS_ID = 1,               /* the simulator's MAVLink system and component id */
    COMP_ID = 200,
    FIELDS_ACCEL = 0x7,
    FIELDS_GYRO = 0x38,
    FIELDS_MAG = 0x1C0,
    FIELDS_BARO = 0x1A00,
    MODE_ARMED = 128,         /* MAV_MODE_FLAG_SAFETY_ARMED */
    CMD_SET_MESSAGE_INTERVAL = 511
};

#define P_(f) offsetof(px4_bridge, p.f)
#define U_(f) offsetof(px4_bridge, u.f)
#define Y_(f) offsetof(px4_bridge, y.f)
#define PAR(name, unit, desc, type, start) \
    { #name, unit, desc, type, COSIM_PARAMETER, COSIM_FIXED, start, P_(name), NULL }
#define IN(name, unit, desc) \
    { #name, unit, desc, COSIM_REAL, COSIM_INPUT, COSIM_CONTINUOUS, 0.0, U_(name), NULL }
#define OUT(name, field, unit, desc) \
    { name, unit, desc, COSIM_REAL, COSIM_OUTPUT, COSIM_CONTINUOUS, 0.0, Y_(field), NULL }
#define MOTOR(k) \
    OUT("omega_ref_" #k, omega_ref[k - 1], "rad/s", "rotor speed reference of motor " #k \
        " (ESC input)"), \
    OUT("control_" #k, control[k - 1], "1", "PX4's output " #k " (HIL_ACTUATOR_CONTROLS)")

static const cosim_variable VARIABLES[] = {
    { "address", "", "IPv4 address the bridge listens on for PX4", COSIM_STRING,
      COSIM_PARAMETER, COSIM_FIXED, 0.0, P_(address), "127.0.0.1" },
    /* PX4's simulator_mavlink connects to 4560 + instance */
    PAR(port, "1", "TCP port PX4 connects to (0: any free port)", COSIM_INTEGER, 4560),
    /* PX4's 250 Hz lockstep rate (IMU_INTEG_RATE 250 in PX4's simulator start-up) */
    PAR(exchange_period, "s", "simulated time between two exchanges with PX4", COSIM_REAL,
        0.004),
    PAR(realtime_factor, "1", "simulated s per wall s once PX4 runs (0: as fast as PX4 answers)",
        COSIM_REAL, 1.0),
    PAR(connect_timeout, "s", "wall time to wait for PX4 to connect", COSIM_REAL, 60.0),
    PAR(boot_timeout, "s", "wall time from PX4's connection to its first actuator outputs",
        COSIM_REAL, 30.0),
    /* below cosim run's --step-timeout (4 s) */
    PAR(reply_timeout, "s", "wall time to wait for each of PX4's HIL_ACTUATOR_CONTROLS",
        COSIM_REAL, 2.0),
    PAR(motors, "1", "motors driven (PX4's outputs 1..motors)", COSIM_INTEGER, 4),
    /* PX4 1.15's x500 in Gazebo (4001_gz_x500): SIM_GZ_EC_MIN1..4 150, SIM_GZ_EC_MAX1..4 1000 */
    PAR(omega_min, "rad/s", "rotor speed of an armed motor at output 0 (SIM_GZ_EC_MIN)",
        COSIM_REAL, 150.0),
    PAR(omega_max, "rad/s", "rotor speed at output 1 (SIM_GZ_EC_MAX)", COSIM_REAL, 1000.0),
    /* 2024-07-01T00:00:00Z, the epoch of PX4 1.15's magnetic tables */
    PAR(utc_start, "s", "UTC of simulated time 0, s since 1970 (the GPS time)", COSIM_REAL,
        1719792000.0),
    PAR(truth_rate, "Hz", "HIL_STATE_QUATERNION rate (0: the interval PX4 asks for)",
        COSIM_REAL, 0.0),
    IN(acc_x, "m/s2", "accelerometer, body FRD x"),
    IN(acc_y, "m/s2", "accelerometer, body FRD y"),
    IN(acc_z, "m/s2", "accelerometer, body FRD z"),
    IN(gyro_x, "rad/s", "gyroscope, body FRD x"),
    IN(gyro_y, "rad/s", "gyroscope, body FRD y"),
    IN(gyro_z, "rad/s", "gyroscope, body FRD z"),
    IN(imu_count, "1", "IMU samples taken"),
    IN(mag_x, "G", "magnetometer, body FRD x"),
    IN(mag_y, "G", "magnetometer, body FRD y"),
    IN(mag_z, "G", "magnetometer, body FRD z"),
    IN(mag_count, "1", "magnetometer samples taken (a change: a new sample)"),
    IN(pressure, "hPa", "absolute pressure"),
    IN(temperature, "degC", "air temperature"),
    IN(pressure_alt, "m", "pressure altitude"),
    IN(baro_count, "1", "barometer samples taken (a change: a new sample)"),
    IN(gps_lat, "deg", "GPS latitude"),
    IN(gps_lon, "deg", "GPS longitude"),
    IN(gps_alt, "m", "GPS altitude above mean sea level"),
    IN(gps_vn, "m/s", "GPS velocity north"),
    IN(gps_ve, "m/s", "GPS velocity east"),
    IN(gps_vd, "m/s", "GPS velocity down"),
    IN(gps_eph, "m", "GPS horizontal accuracy"),
    IN(gps_epv, "m", "GPS vertical accuracy"),
    IN(gps_fix, "1", "GPS fix type"),
    IN(gps_satellites, "1", "GPS satellites"),
    IN(gps_count, "1", "GPS fixes delivered (a change: a new fix)"),
    IN(true_lat, "deg", "true latitude"),
    IN(true_lon, "deg", "true longitude"),
    IN(true_alt, "m", "true altitude above mean sea level"),
    { "true_qw", "1", "true attitude (body FRD to NED), scalar part", COSIM_REAL, COSIM_INPUT,
      COSIM_CONTINUOUS, 1.0, U_(true_qw), NULL },
    IN(true_qx, "1", "true attitude, x part"),
    IN(true_qy, "1", "true attitude, y part"),
    IN(true_qz, "1", "true attitude, z part"),
    IN(true_rollspeed, "rad/s", "true body rate about FRD x"),
    IN(true_pitchspeed, "rad/s", "true body rate about FRD y"),
    IN(true_yawspeed, "rad/s", "true body rate about FRD z"),
    IN(true_vn, "m/s", "true velocity north"),
    IN(true_ve, "m/s", "true velocity east"),
    IN(true_vd, "m/s", "true velocity down"),
    IN(true_an, "m/s2", "true acceleration north"),
    IN(true_ae, "m/s2", "true acceleration east"),
    IN(true_ad, "m/s2", "true acceleration down"),
    MOTOR(1), MOTOR(2), MOTOR(3), MOTOR(4), MOTOR(5), MOTOR(6),
    OUT("armed", armed, "1", "1 while PX4 is armed"),
    OUT("px4_time", px4_time, "s", "PX4's clock at its last reply"),
    OUT("connected", connected, "1", "1 once PX4 connected"),
    OUT("exchanges", exchanges, "1", "HIL_SENSOR messages sent"),
    OUT("replies", replies, "1", "HIL_ACTUATOR_CONTROLS received"),
    OUT("wait_time", wait_time, "s", "wall time spent waiting for PX4's replies"),
    OUT("lag", lag, "s", "wall time behind the pace (0: on time)"),
    OUT("listen_port", port, "1", "the TCP port the bridge listens on"),
    OUT("wall_clock", wall_clock, "s", "monotonic wall clock (CLOCK_MONOTONIC) at the end of "
        "the step: aligns the run with other processes' records"),
};

const cosim_variable *bridge_variables(size_t *n)
{
    *n = sizeof VARIABLES / sizeof VARIABLES[0];
    return VARIABLES;
}

void bridge_params_default(bridge_params *p)
{
    px4_bridge b;
    memset(&b, 0, sizeof b);
    cosim_apply_defaults(&b, VARIABLES, sizeof VARIABLES / sizeof VARIABLES[0], 0);
    *p = b.p;
    p->address = "127.0.0.1";
}

int bridge_params_check(const bridge_params *p, char *msg, size_t len)
{
    double us = p->exchange_period * 1e6;
    if (p->address == NULL || p->address[0] == '\0') {
        return cosim_fail(msg, len, "address must be an IPv4 address like 127.0.0.1, got ''");
    }
    if (p->port < 0 || p->port > 65535) {
        return cosim_fail(msg, len, "port must be in [0, 65535], got %d", p->port);
    }
    if (cosim_check_range(msg, len, "exchange_period", p->exchange_period, 1e-4, 0.1) ||
        cosim_check_range(msg, len, "realtime_factor", p->realtime_factor, 0.0, 1000.0) ||
        cosim_check_positive(msg, len, "connect_timeout", p->connect_timeout) ||
        cosim_check_positive(msg, len, "boot_timeout", p->boot_timeout) ||
        cosim_check_positive(msg, len, "reply_timeout", p->reply_timeout) ||
        cosim_check_non_negative(msg, len, "omega_min", p->omega_min) ||
        cosim_check_positive(msg, len, "omega_max", p->omega_max) ||
        cosim_check_non_negative(msg, len, "utc_start", p->utc_start) ||
        cosim_check_non_negative(msg, len, "truth_rate", p->truth_rate)) {
        return -1;
    }
    if (fabs(us - floor(us + 0.5)) > 1e-6) {
        return cosim_fail(msg, len, "exchange_period must be a whole number of microseconds, "
                                    "got %.17g s", p->exchange_period);
    }
    if (p->motors < 1 || p->motors > BRIDGE_MAX_MOTORS) {
        return cosim_fail(msg, len, "motors must be in [1, %d], got %d", BRIDGE_MAX_MOTORS,
                          p->motors);
    }
    if (!(p->omega_min < p->omega_max)) {
        return cosim_fail(msg, len, "omega_min must be below omega_max (%g rad/s), got %g",
                          p->omega_max, p->omega_min);
    }
    return 0;
}

double bridge_omega_ref(const bridge_params *p, double u, int armed)
{
    if (!armed || !isfinite(u)) {
        return 0.0;
    }
    u = u < 0.0 ? 0.0 : u > 1.0 ? 1.0 : u;
    return p->omega_min + (p->omega_max - p->omega_min) * u;
}

int bridge_init(px4_bridge *b, const bridge_params *p)
{
    memset(b, 0, sizeof *b);
    b->u.true_qw = 1.0;
    if (bridge_params_check(p, b->error, sizeof b->error)) {
        return -1;
    }
    b->p = *p;
    b->period_us = (long long)floor(p->exchange_period * 1e6 + 0.5);
    b->y.port = p->port;
    b->last_mag = b->last_baro = b->last_gps = -1.0;
    if (p->truth_rate > 0.0) {
        b->truth_interval_us = (long long)floor(1e6 / p->truth_rate + 0.5);
    }
    mav_parser_init(&b->parser);
    return 0;
}

void bridge_release(px4_bridge *b)
{
    if (b->connected) {
        link_close(b->conn_fd);
        b->connected = 0;
    }
    if (b->listening) {
        link_close(b->listen_fd);
        b->listening = 0;
    }
}

/* ------------------------------------------------------------------ messages out */

static int send_frame(px4_bridge *b, uint32_t msgid, const uint8_t *payload, size_t n)
{
    uint8_t frame[MAV_MAX_FRAME];
    size_t len = mav_frame(msgid, payload, n, SYS_ID, COMP_ID, b->seq++, frame);
    return link_send(b->conn_fd, frame, len, b->p.reply_timeout, b->error, sizeof b->error);
}

static double clampd(double v, double lo, double hi)
{
    return v < lo ? lo : v > hi ? hi : v;
}

static long long round_ll(double v)
{
    return (long long)floor(v + 0.5);
}

static int send_heartbeat(px4_bridge *b)
{
    mav_heartbeat h;
    uint8_t payload[MAV_MAX_PAYLOAD];
    memset(&h, 0, sizeof h);
    h.type = 0;            /* MAV_TYPE_GENERIC */
    h.autopilot = 8;       /* MAV_AUTOPILOT_INVALID: not a flight controller */
    h.system_status = 4;   /* MAV_STATE_ACTIVE */
    h.mavlink_version = 3;
    return send_frame(b, MAV_ID_HEARTBEAT, payload, mav_pack_heartbeat(&h, payload));
}

static int send_sensor(px4_bridge *b, long long t_us)
{
    const bridge_inputs *u = &b->u;
    mav_hil_sensor s;
    uint8_t payload[MAV_MAX_PAYLOAD];
    memset(&s, 0, sizeof s);
    s.time_usec = (uint64_t)t_us;
    s.xacc = (float)u->acc_x, s.yacc = (float)u->acc_y, s.zacc = (float)u->acc_z;
    s.xgyro = (float)u->gyro_x, s.ygyro = (float)u->gyro_y, s.zgyro = (float)u->gyro_z;
    s.xmag = (float)u->mag_x, s.ymag = (float)u->mag_y, s.zmag = (float)u->mag_z;
    s.abs_pressure = (float)u->pressure;
    s.pressure_alt = (float)u->pressure_alt;
    s.temperature = (float)u->temperature;
    s.fields_updated = FIELDS_ACCEL | FIELDS_GYRO;
    if (u->mag_count != b->last_mag) {
        s.fields_updated |= FIELDS_MAG;
        b->last_mag = u->mag_count;
    }
    if (u->baro_count != b->last_baro) {
        s.fields_updated |= FIELDS_BARO;
        b->last_baro = u->baro_count;
    }
    s.id = 0; /* the lockstep IMU */
    return send_frame(b, MAV_ID_HIL_SENSOR, payload, mav_pack_hil_sensor(&s, payload));
}

static int send_gps(px4_bridge *b, long long t_us)
{
    const bridge_inputs *u = &b->u;
    mav_hil_gps g;
    uint8_t payload[MAV_MAX_PAYLOAD];
    double speed = sqrt(u->gps_vn * u->gps_vn + u->gps_ve * u->gps_ve), cog;
    memset(&g, 0, sizeof g);
    g.time_usec = (uint64_t)(round_ll(b->p.utc_start * 1e6) + t_us);
    g.fix_type = (uint8_t)clampd(u->gps_fix, 0.0, 8.0);
    g.lat = (int32_t)round_ll(clampd(u->gps_lat, -90.0, 90.0) * 1e7);
    g.lon = (int32_t)round_ll(clampd(u->gps_lon, -180.0, 180.0) * 1e7);
    g.alt = (int32_t)round_ll(clampd(u->gps_alt * 1000.0, -2e9, 2e9));
    g.eph = (uint16_t)round_ll(clampd(u->gps_eph * 100.0, 0.0, 65534.0));
    g.epv = (uint16_t)round_ll(clampd(u->gps_epv * 100.0, 0.0, 65534.0));
    g.vel = (uint16_t)round_ll(clampd(speed * 100.0, 0.0, 65534.0));
    g.vn = (int16_t)round_ll(clampd(u->gps_vn * 100.0, -32767.0, 32767.0));
    g.ve = (int16_t)round_ll(clampd(u->gps_ve * 100.0, -32767.0, 32767.0));
    g.vd = (int16_t)round_ll(clampd(u->gps_vd * 100.0, -32767.0, 32767.0));
    cog = atan2(u->gps_ve, u->gps_vn) * 180.0 / COSIM_PI;
    g.cog = speed > 0.0 ? (uint16_t)(round_ll((cog < 0.0 ? cog + 360.0 : cog) * 100.0) % 36000)
                        : 65535; /* unknown */
    g.satellites_visible = (uint8_t)clampd(u->gps_satellites, 0.0, 255.0);
    return send_frame(b, MAV_ID_HIL_GPS, payload, mav_pack_hil_gps(&g, payload));
}

static int send_truth(px4_bridge *b, long long t_us)
{
    const bridge_inputs *u = &b->u;
    mav_hil_state_quaternion h;
    uint8_t payload[MAV_MAX_PAYLOAD];
    double speed = sqrt(u->true_vn * u->true_vn + u->true_ve * u->true_ve +
                        u->true_vd * u->true_vd);
    memset(&h, 0, sizeof h);
    h.time_usec = (uint64_t)t_us;
    h.attitude_quaternion[0] = (float)u->true_qw;
    h.attitude_quaternion[1] = (float)u->true_qx;
    h.attitude_quaternion[2] = (float)u->true_qy;
    h.attitude_quaternion[3] = (float)u->true_qz;
    h.rollspeed = (float)u->true_rollspeed;
    h.pitchspeed = (float)u->true_pitchspeed;
    h.yawspeed = (float)u->true_yawspeed;
    h.lat = (int32_t)round_ll(clampd(u->true_lat, -90.0, 90.0) * 1e7);
    h.lon = (int32_t)round_ll(clampd(u->true_lon, -180.0, 180.0) * 1e7);
    h.alt = (int32_t)round_ll(clampd(u->true_alt * 1000.0, -2e9, 2e9));
    h.vx = (int16_t)round_ll(clampd(u->true_vn * 100.0, -32767.0, 32767.0));
    h.vy = (int16_t)round_ll(clampd(u->true_ve * 100.0, -32767.0, 32767.0));
    h.vz = (int16_t)round_ll(clampd(u->true_vd * 100.0, -32767.0, 32767.0));
    h.ind_airspeed = h.true_airspeed = (uint16_t)round_ll(clampd(speed * 100.0, 0.0, 65534.0));
    h.xacc = (int16_t)round_ll(clampd(u->true_an * 1000.0, -32767.0, 32767.0));
    h.yacc = (int16_t)round_ll(clampd(u->true_ae * 1000.0, -32767.0, 32767.0));
    h.zacc = (int16_t)round_ll(clampd(u->true_ad * 1000.0, -32767.0, 32767.0));
    return send_frame(b, MAV_ID_HIL_STATE_QUATERNION, payload,
                      mav_pack_hil_state_quaternion(&h, payload));
}

/* ------------------------------------------------------------------ messages in */

static void apply_controls(px4_bridge *b, const mav_hil_actuator_controls *c)
{
    int armed = (c->mode & MODE_ARMED) != 0, i;
    b->y.armed = armed;
    b->y.px4_time = (double)c->time_usec * 1e-6;
    b->y.replies += 1.0;
    for (i = 0; i < BRIDGE_MAX_MOTORS; i++) {
        double u = c->controls[i];
        b->y.control[i] = isfinite(u) ? u : 0.0;
        b->y.omega_ref[i] = i < b->p.motors ? bridge_omega_ref(&b->p, u, armed) : 0.0;
    }
}

/* handle what PX4 sent; 1 when a HIL_ACTUATOR_CONTROLS of time >= want_us came (-1: any) */
static int handle_messages(px4_bridge *b, long long want_us)
{
    mav_message msg;
    int got = 0;
    while (mav_parser_next(&b->parser, &msg)) {
        if (msg.msgid == MAV_ID_HIL_ACTUATOR_CONTROLS) {
            mav_hil_actuator_controls c;
            mav_unpack_hil_actuator_controls(&msg, &c);
            if (want_us < 0 || (long long)c.time_usec >= want_us) {
                apply_controls(b, &c);
                got = 1;
            }
        } else if (msg.msgid == MAV_ID_COMMAND_LONG) {
            mav_command_long c;
            mav_unpack_command_long(&msg, &c);
            if (c.command == CMD_SET_MESSAGE_INTERVAL &&
                (int)c.param1 == MAV_ID_HIL_STATE_QUATERNION && b->p.truth_rate == 0.0) {
                b->truth_interval_us = c.param2 > 0.0f ? (long long)c.param2 : 0;
            }
        } /* HEARTBEAT and anything else: nothing to do */
    }
    return got;
}

/* read what arrived within timeout s into the parser; 0, or -1 with the message */
static int receive(px4_bridge *b, double timeout)
{
    uint8_t buf[2048];
    size_t room = sizeof b->parser.buf - b->parser.len;
    long n = link_recv(b->conn_fd, buf, room < sizeof buf ? room : sizeof buf, timeout, b->error,
                       sizeof b->error);
    if (n < 0) {
        return -1;
    }
    mav_parser_feed(&b->parser, buf, (size_t)n);
    return 0;
}

/* ------------------------------------------------------------------ the step */

static int fail_at(px4_bridge *b, double t)
{
    char reason[sizeof b->error];
    memcpy(reason, b->error, sizeof reason);
    return cosim_fail(b->error, sizeof b->error, "%s (at t = %.6g s)", reason, t);
}

static void pace(px4_bridge *b, double te, double rate, double now)
{
    if (rate != b->pace_rate) { /* a new pace starts here */
        b->pace_rate = rate;
        b->pace_wall = now;
        b->pace_sim = te;
    }
    if (rate > 0.0) {
        double due = b->pace_wall + (te - b->pace_sim) / rate;
        b->y.lag = now > due ? now - due : 0.0;
        link_sleep_until(due);
    } else {
        b->y.lag = 0.0;
    }
}

static int exchange(px4_bridge *b, long long t_us, double te)
{
    double t0;
    if (send_sensor(b, t_us) != 0) {
        return -1;
    }
    if (b->u.gps_count != b->last_gps && b->u.gps_count > 0.0) {
        b->last_gps = b->u.gps_count;
        if (send_gps(b, t_us) != 0) {
            return -1;
        }
    }
    if (b->truth_interval_us > 0 && t_us >= b->next_truth_us) {
        if (send_truth(b, t_us) != 0) {
            return -1;
        }
        while (b->next_truth_us <= t_us) {
            b->next_truth_us += b->truth_interval_us;
        }
    }
    if (te >= b->next_heartbeat) {
        if (send_heartbeat(b) != 0) {
            return -1;
        }
        b->next_heartbeat = te + 1.0;
    }
    b->y.exchanges += 1.0;
    if (!b->lockstep) { /* PX4 starting: no reply to wait for */
        if (receive(b, 0.0) != 0) {
            return -1;
        }
        if (handle_messages(b, -1)) {
            b->lockstep = 1;
        }
        return 0;
    }
    t0 = link_now();
    while (!handle_messages(b, t_us)) {
        double left = t0 + b->p.reply_timeout - link_now();
        if (left <= 0.0) {
            return cosim_fail(b->error, sizeof b->error,
                              "PX4 did not answer HIL_SENSOR of time %lld us within %g s "
                              "(reply_timeout; PX4 stalled or stopped, see its console log)",
                              t_us, b->p.reply_timeout);
        }
        if (receive(b, left) != 0) {
            return -1;
        }
    }
    b->y.wait_time += link_now() - t0;
    return 0;
}

int bridge_step(px4_bridge *b, double dt)
{
    double te = b->time + dt, now;
    long long k;
    if (cosim_check_positive(b->error, sizeof b->error, "dt", dt)) {
        return -1;
    }
    if (dt > b->p.exchange_period * (1.0 + 1e-9)) {
        return cosim_fail(b->error, sizeof b->error,
                          "the communication step (%g s) must not exceed exchange_period "
                          "(%g s)", dt, b->p.exchange_period);
    }
    now = link_now();
    if (!b->listening && !b->connected) {
        int bound;
        if (link_listen(b->p.address, b->p.port, &b->listen_fd, &bound, b->error,
                        sizeof b->error) != 0) {
            return fail_at(b, b->time);
        }
        b->listening = 1;
        b->y.port = bound;
        b->start_wall = now;
    }
    if (!b->connected) {
        int r = link_accept(b->listen_fd, 0.0, &b->conn_fd, b->error, sizeof b->error);
        if (r < 0) {
            return fail_at(b, b->time);
        }
        if (r == 1) {
            b->connected = 1;
            b->y.connected = 1.0;
            b->connect_wall = now;
            link_close(b->listen_fd); /* one PX4 per bridge */
            b->listening = 0;
        } else if (now - b->start_wall > b->p.connect_timeout) {
            return cosim_fail(b->error, sizeof b->error,
                              "PX4 did not connect to %s:%d within %g s (connect_timeout; "
                              "start PX4 SITL with its MAVLink simulator airframe, e.g. "
                              "PX4_SYS_AUTOSTART=10016 PX4_SIM_MODEL=none_iris)",
                              b->p.address, (int)b->y.port, b->p.connect_timeout);
        }
    }
    k = (long long)floor(te / b->p.exchange_period + 1e-6);
    if (b->connected && k > b->exchange_k) {
        b->exchange_k = k;
        if (exchange(b, k * b->period_us, te) != 0) {
            return fail_at(b, te);
        }
        if (!b->lockstep && now - b->connect_wall > b->p.boot_timeout) {
            return cosim_fail(b->error, sizeof b->error,
                              "PX4 connected but sent no HIL_ACTUATOR_CONTROLS within %g s "
                              "(boot_timeout; see PX4's console log)", b->p.boot_timeout);
        }
    }
    b->time = te;
    pace(b, te, b->lockstep ? b->p.realtime_factor : 1.0, link_now());
    b->y.wall_clock = link_now();
    return 0;
}
