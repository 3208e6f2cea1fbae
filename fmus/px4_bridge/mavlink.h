/* A MAVLink 2 codec for the messages of PX4's simulator interface, written from the public
 * protocol description (mavlink.io: serialization, CRC, common.xml): HEARTBEAT, COMMAND_LONG,
 * HIL_ACTUATOR_CONTROLS, HIL_SENSOR, HIL_GPS and HIL_STATE_QUATERNION. Frames, field order,
 * extensions, zero trimming, the CRC and the parser's resynchronisation: mavlink.c. */
#ifndef COSIM_MAVLINK_H
#define COSIM_MAVLINK_H

#include <stddef.h>
#include <stdint.h>

/* cdef-begin */
enum {
    MAV_STX_V1 = 0xFE,
    MAV_STX_V2 = 0xFD,
    MAV_HEADER_V2 = 10,          /* STX len incompat compat seq sysid compid msgid[3] */
    MAV_MAX_PAYLOAD = 255,
    MAV_MAX_FRAME = 10 + 255 + 2 + 13, /* with a signature */
    MAV_INCOMPAT_SIGNED = 0x01,
    MAV_PARSER_BUFFER = 4096,

    MAV_ID_HEARTBEAT = 0,
    MAV_ID_COMMAND_LONG = 76,
    MAV_ID_HIL_ACTUATOR_CONTROLS = 93,
    MAV_ID_HIL_SENSOR = 107,
    MAV_ID_HIL_GPS = 113,
    MAV_ID_HIL_STATE_QUATERNION = 115
};

typedef struct {
    uint32_t custom_mode;
    uint8_t type, autopilot, base_mode, system_status, mavlink_version;
} mav_heartbeat;

typedef struct {
    float param1, param2, param3, param4, param5, param6, param7;
    uint16_t command;
    uint8_t target_system, target_component, confirmation;
} mav_command_long;

typedef struct {
    uint64_t time_usec;
    float controls[16];
    uint8_t mode;
    uint64_t flags;
} mav_hil_actuator_controls;

typedef struct {
    uint64_t time_usec;
    float xacc, yacc, zacc, xgyro, ygyro, zgyro, xmag, ymag, zmag;
    float abs_pressure, diff_pressure, pressure_alt, temperature;
    uint32_t fields_updated;
    uint8_t id;                 /* extension */
} mav_hil_sensor;

typedef struct {
    uint64_t time_usec;
    uint8_t fix_type;
    int32_t lat, lon, alt;
    uint16_t eph, epv, vel;
    int16_t vn, ve, vd;
    uint16_t cog;
    uint8_t satellites_visible;
    uint8_t id;                 /* extension */
    uint16_t yaw;               /* extension */
} mav_hil_gps;

typedef struct {
    uint64_t time_usec;
    float attitude_quaternion[4];
    float rollspeed, pitchspeed, yawspeed;
    int32_t lat, lon, alt;
    int16_t vx, vy, vz;
    uint16_t ind_airspeed, true_airspeed;
    int16_t xacc, yacc, zacc;
} mav_hil_state_quaternion;

/* one frame that passed its checksum: the payload zero-filled to the message's full length */
typedef struct {
    uint32_t msgid;
    uint8_t version;            /* 1 or 2 */
    uint8_t sysid, compid, seq;
    uint8_t len;                /* payload bytes on the wire (after zero trimming) */
    uint8_t payload[MAV_MAX_PAYLOAD];
} mav_message;

/* a byte-stream parser: feed bytes in, take checked frames out */
typedef struct {
    uint8_t buf[MAV_PARSER_BUFFER];
    size_t len;
    unsigned long frames;       /* frames accepted */
    unsigned long skipped;      /* bytes skipped while looking for a valid frame */
} mav_parser;

/* CRC-16/MCRF4XX (the X.25 CRC MAVLink uses): init 0xFFFF, reflected polynomial 0x8408 */
uint16_t mav_crc_accumulate(uint16_t crc, uint8_t byte);
uint16_t mav_crc(const uint8_t *data, size_t n, uint16_t crc);
/* the CRC_EXTRA and full payload length (with extensions) of a known message, or -1 */
int mav_crc_extra(uint32_t msgid);
int mav_payload_length(uint32_t msgid);

/* a MAVLink 2 frame of a payload (trailing zeros trimmed) into out (>= MAV_MAX_FRAME bytes);
 * returns the frame length, or 0 for an unknown message or a payload too long */
size_t mav_frame(uint32_t msgid, const uint8_t *payload, size_t len, uint8_t sysid,
                 uint8_t compid, uint8_t seq, uint8_t *out);

/* payload encoders (MAVLink's wire order: fields by type size, then the extensions; returns
 * the full payload length) and decoders of a mav_message (0, or -1 for another msgid) */
size_t mav_pack_heartbeat(const mav_heartbeat *m, uint8_t *payload);
size_t mav_pack_command_long(const mav_command_long *m, uint8_t *payload);
size_t mav_pack_hil_actuator_controls(const mav_hil_actuator_controls *m, uint8_t *payload);
size_t mav_pack_hil_sensor(const mav_hil_sensor *m, uint8_t *payload);
size_t mav_pack_hil_gps(const mav_hil_gps *m, uint8_t *payload);
size_t mav_pack_hil_state_quaternion(const mav_hil_state_quaternion *m, uint8_t *payload);
int mav_unpack_heartbeat(const mav_message *msg, mav_heartbeat *m);
int mav_unpack_command_long(const mav_message *msg, mav_command_long *m);
int mav_unpack_hil_actuator_controls(const mav_message *msg, mav_hil_actuator_controls *m);
int mav_unpack_hil_sensor(const mav_message *msg, mav_hil_sensor *m);
int mav_unpack_hil_gps(const mav_message *msg, mav_hil_gps *m);
int mav_unpack_hil_state_quaternion(const mav_message *msg, mav_hil_state_quaternion *m);

void mav_parser_init(mav_parser *p);
/* append up to n bytes; returns how many fit (take frames out to make room) */
size_t mav_parser_feed(mav_parser *p, const uint8_t *data, size_t n);
/* the next valid frame of a known message (1), or 0 when the bytes so far hold none yet */
int mav_parser_next(mav_parser *p, mav_message *out);
/* cdef-end */

#endif
