/* MAVLink 2 framing and the simulator messages (see mavlink.h), from the protocol description:
 *
 * Frame (v2): STX 0xFD | len | incompat_flags | compat_flags | seq | sysid | compid |
 *             msgid (3 bytes, little endian) | payload (len bytes) | checksum (2 bytes, LE) |
 *             signature (13 bytes, only with incompat_flags & 0x01)
 * Frame (v1): STX 0xFE | len | seq | sysid | compid | msgid (1 byte) | payload | checksum
 * Checksum: CRC-16/MCRF4XX over every byte after STX up to the end of the payload, then over
 * the message's CRC_EXTRA byte (a hash of its definition, so both ends agree on the layout).
 * Payload: the fields in little-endian byte order, sorted by the size of their type (8-byte
 * types first, then 4, 2, 1; arrays by their element type; stable among equals), followed by
 * the extension fields in the order of their definition. A v2 sender trims trailing zero bytes
 * of the payload (down to one byte); a receiver fills what is missing with zeros. A receiver
 * ignores payload bytes beyond the length it knows (extensions added later).
 *
 * The parser accepts only frames of the messages it knows whose checksum matches; anything
 * else (garbage, a truncated frame followed by a new one, a message it does not know, an
 * unknown incompatibility flag) is skipped one byte at a time until the next STX that starts
 * a valid frame, so it resynchronises on any stream. A start that still lacks bytes is given
 * up as soon as a later STX starts a complete valid frame (a false STX claiming a long payload
 * must not hide the frames behind it: in lockstep no more bytes would come). */
#include "mavlink.h"

#include <string.h>

typedef struct {
    uint32_t id;
    uint8_t crc_extra;
    uint8_t length; /* full payload length, extensions included */
} msg_info;

/* common.xml: CRC_EXTRA and payload lengths */
static const msg_info MESSAGES[] = {
    {MAV_ID_HEARTBEAT, 50, 9},
    {MAV_ID_COMMAND_LONG, 152, 33},
    {MAV_ID_HIL_ACTUATOR_CONTROLS, 47, 81},
    {MAV_ID_HIL_SENSOR, 108, 65},
    {MAV_ID_HIL_GPS, 124, 39},
    {MAV_ID_HIL_STATE_QUATERNION, 4, 64},
};

static const msg_info *info(uint32_t msgid)
{
    size_t i;
    for (i = 0; i < sizeof MESSAGES / sizeof MESSAGES[0]; i++) {
        if (MESSAGES[i].id == msgid) {
            return &MESSAGES[i];
        }
    }
    return NULL;
}

int mav_crc_extra(uint32_t msgid)
{
    const msg_info *m = info(msgid);
    return m != NULL ? m->crc_extra : -1;
}

int mav_payload_length(uint32_t msgid)
{
    const msg_info *m = info(msgid);
    return m != NULL ? m->length : -1;
}

uint16_t mav_crc_accumulate(uint16_t crc, uint8_t byte)
{
    uint8_t tmp = (uint8_t)(byte ^ (uint8_t)(crc & 0xFF));
    tmp = (uint8_t)(tmp ^ (uint8_t)(tmp << 4));
    return (uint16_t)((crc >> 8) ^ ((uint16_t)tmp << 8) ^ ((uint16_t)tmp << 3) ^
                      ((uint16_t)tmp >> 4));
}

uint16_t mav_crc(const uint8_t *data, size_t n, uint16_t crc)
{
    size_t i;
    for (i = 0; i < n; i++) {
        crc = mav_crc_accumulate(crc, data[i]);
    }
    return crc;
}

size_t mav_frame(uint32_t msgid, const uint8_t *payload, size_t len, uint8_t sysid,
                 uint8_t compid, uint8_t seq, uint8_t *out)
{
    const msg_info *m = info(msgid);
    uint16_t crc;
    if (m == NULL || len > MAV_MAX_PAYLOAD) {
        return 0;
    }
    while (len > 1 && payload[len - 1] == 0) { /* v2 zero trimming (at least one byte) */
        len--;
    }
    out[0] = MAV_STX_V2;
    out[1] = (uint8_t)len;
    out[2] = 0; /* incompat_flags: not signed */
    out[3] = 0; /* compat_flags */
    out[4] = seq;
    out[5] = sysid;
    out[6] = compid;
    out[7] = (uint8_t)(msgid & 0xFF);
    out[8] = (uint8_t)((msgid >> 8) & 0xFF);
    out[9] = (uint8_t)((msgid >> 16) & 0xFF);
    memcpy(out + MAV_HEADER_V2, payload, len);
    crc = mav_crc(out + 1, MAV_HEADER_V2 - 1 + len, 0xFFFF);
    crc = mav_crc_accumulate(crc, m->crc_extra);
    out[MAV_HEADER_V2 + len] = (uint8_t)(crc & 0xFF);
    out[MAV_HEADER_V2 + len + 1] = (uint8_t)(crc >> 8);
    return MAV_HEADER_V2 + len + 2;
}

/* ------------------------------------------------------------------ little-endian fields */

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v, p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v)
{
    int i;
    for (i = 0; i < 4; i++) {
        p[i] = (uint8_t)(v >> (8 * i));
    }
}

static void put_u64(uint8_t *p, uint64_t v)
{
    int i;
    for (i = 0; i < 8; i++) {
        p[i] = (uint8_t)(v >> (8 * i));
    }
}

static void put_f32(uint8_t *p, float v)
{
    uint32_t u;
    memcpy(&u, &v, sizeof u);
    put_u32(p, u);
}

static uint16_t get_u16(const uint8_t *p)
{
    return (uint16_t)(p[0] | (p[1] << 8));
}

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

static uint64_t get_u64(const uint8_t *p)
{
    return (uint64_t)get_u32(p) | ((uint64_t)get_u32(p + 4) << 32);
}

static float get_f32(const uint8_t *p)
{
    uint32_t u = get_u32(p);
    float v;
    memcpy(&v, &u, sizeof v);
    return v;
}

#define PUT_I16(p, v) put_u16(p, (uint16_t)(v))
#define PUT_I32(p, v) put_u32(p, (uint32_t)(v))
#define GET_I16(p) ((int16_t)get_u16(p))
#define GET_I32(p) ((int32_t)get_u32(p))

/* ------------------------------------------------------------------ messages */

size_t mav_pack_heartbeat(const mav_heartbeat *m, uint8_t *b)
{
    put_u32(b, m->custom_mode);
    b[4] = m->type, b[5] = m->autopilot, b[6] = m->base_mode;
    b[7] = m->system_status, b[8] = m->mavlink_version;
    return 9;
}

int mav_unpack_heartbeat(const mav_message *msg, mav_heartbeat *m)
{
    const uint8_t *b = msg->payload;
    if (msg->msgid != MAV_ID_HEARTBEAT) {
        return -1;
    }
    m->custom_mode = get_u32(b);
    m->type = b[4], m->autopilot = b[5], m->base_mode = b[6];
    m->system_status = b[7], m->mavlink_version = b[8];
    return 0;
}

size_t mav_pack_command_long(const mav_command_long *m, uint8_t *b)
{
    const float params[7] = {m->param1, m->param2, m->param3, m->param4,
                             m->param5, m->param6, m->param7};
    int i;
    for (i = 0; i < 7; i++) {
        put_f32(b + 4 * i, params[i]);
    }
    put_u16(b + 28, m->command);
    b[30] = m->target_system, b[31] = m->target_component, b[32] = m->confirmation;
    return 33;
}

int mav_unpack_command_long(const mav_message *msg, mav_command_long *m)
{
    const uint8_t *b = msg->payload;
    if (msg->msgid != MAV_ID_COMMAND_LONG) {
        return -1;
    }
    m->param1 = get_f32(b), m->param2 = get_f32(b + 4), m->param3 = get_f32(b + 8);
    m->param4 = get_f32(b + 12), m->param5 = get_f32(b + 16), m->param6 = get_f32(b + 20);
    m->param7 = get_f32(b + 24);
    m->command = get_u16(b + 28);
    m->target_system = b[30], m->target_component = b[31], m->confirmation = b[32];
    return 0;
}

size_t mav_pack_hil_actuator_controls(const mav_hil_actuator_controls *m, uint8_t *b)
{
    int i;
    put_u64(b, m->time_usec);
    put_u64(b + 8, m->flags);
    for (i = 0; i < 16; i++) {
        put_f32(b + 16 + 4 * i, m->controls[i]);
    }
    b[80] = m->mode;
    return 81;
}

int mav_unpack_hil_actuator_controls(const mav_message *msg, mav_hil_actuator_controls *m)
{
    const uint8_t *b = msg->payload;
    int i;
    if (msg->msgid != MAV_ID_HIL_ACTUATOR_CONTROLS) {
        return -1;
    }
    m->time_usec = get_u64(b);
    m->flags = get_u64(b + 8);
    for (i = 0; i < 16; i++) {
        m->controls[i] = get_f32(b + 16 + 4 * i);
    }
    m->mode = b[80];
    return 0;
}

size_t mav_pack_hil_sensor(const mav_hil_sensor *m, uint8_t *b)
{
    const float f[13] = {m->xacc, m->yacc, m->zacc, m->xgyro, m->ygyro, m->zgyro,
                         m->xmag, m->ymag, m->zmag, m->abs_pressure, m->diff_pressure,
                         m->pressure_alt, m->temperature};
    int i;
    put_u64(b, m->time_usec);
    for (i = 0; i < 13; i++) {
        put_f32(b + 8 + 4 * i, f[i]);
    }
    put_u32(b + 60, m->fields_updated);
    b[64] = m->id;
    return 65;
}

int mav_unpack_hil_sensor(const mav_message *msg, mav_hil_sensor *m)
{
    const uint8_t *b = msg->payload;
    float f[13];
    int i;
    if (msg->msgid != MAV_ID_HIL_SENSOR) {
        return -1;
    }
    m->time_usec = get_u64(b);
    for (i = 0; i < 13; i++) {
        f[i] = get_f32(b + 8 + 4 * i);
    }
    m->xacc = f[0], m->yacc = f[1], m->zacc = f[2];
    m->xgyro = f[3], m->ygyro = f[4], m->zgyro = f[5];
    m->xmag = f[6], m->ymag = f[7], m->zmag = f[8];
    m->abs_pressure = f[9], m->diff_pressure = f[10], m->pressure_alt = f[11];
    m->temperature = f[12];
    m->fields_updated = get_u32(b + 60);
    m->id = b[64];
    return 0;
}

size_t mav_pack_hil_gps(const mav_hil_gps *m, uint8_t *b)
{
    put_u64(b, m->time_usec);
    PUT_I32(b + 8, m->lat);
    PUT_I32(b + 12, m->lon);
    PUT_I32(b + 16, m->alt);
    put_u16(b + 20, m->eph);
    put_u16(b + 22, m->epv);
    put_u16(b + 24, m->vel);
    PUT_I16(b + 26, m->vn);
    PUT_I16(b + 28, m->ve);
    PUT_I16(b + 30, m->vd);
    put_u16(b + 32, m->cog);
    b[34] = m->fix_type;
    b[35] = m->satellites_visible;
    b[36] = m->id;
    put_u16(b + 37, m->yaw);
    return 39;
}

int mav_unpack_hil_gps(const mav_message *msg, mav_hil_gps *m)
{
    const uint8_t *b = msg->payload;
    if (msg->msgid != MAV_ID_HIL_GPS) {
        return -1;
    }
    m->time_usec = get_u64(b);
    m->lat = GET_I32(b + 8), m->lon = GET_I32(b + 12), m->alt = GET_I32(b + 16);
    m->eph = get_u16(b + 20), m->epv = get_u16(b + 22), m->vel = get_u16(b + 24);
    m->vn = GET_I16(b + 26), m->ve = GET_I16(b + 28), m->vd = GET_I16(b + 30);
    m->cog = get_u16(b + 32);
    m->fix_type = b[34], m->satellites_visible = b[35], m->id = b[36];
    m->yaw = get_u16(b + 37);
    return 0;
}

size_t mav_pack_hil_state_quaternion(const mav_hil_state_quaternion *m, uint8_t *b)
{
    int i;
    put_u64(b, m->time_usec);
    for (i = 0; i < 4; i++) {
        put_f32(b + 8 + 4 * i, m->attitude_quaternion[i]);
    }
    put_f32(b + 24, m->rollspeed);
    put_f32(b + 28, m->pitchspeed);
    put_f32(b + 32, m->yawspeed);
    PUT_I32(b + 36, m->lat);
    PUT_I32(b + 40, m->lon);
    PUT_I32(b + 44, m->alt);
    PUT_I16(b + 48, m->vx);
    PUT_I16(b + 50, m->vy);
    PUT_I16(b + 52, m->vz);
    put_u16(b + 54, m->ind_airspeed);
    put_u16(b + 56, m->true_airspeed);
    PUT_I16(b + 58, m->xacc);
    PUT_I16(b + 60, m->yacc);
    PUT_I16(b + 62, m->zacc);
    return 64;
}

int mav_unpack_hil_state_quaternion(const mav_message *msg, mav_hil_state_quaternion *m)
{
    const uint8_t *b = msg->payload;
    int i;
    if (msg->msgid != MAV_ID_HIL_STATE_QUATERNION) {
        return -1;
    }
    m->time_usec = get_u64(b);
    for (i = 0; i < 4; i++) {
        m->attitude_quaternion[i] = get_f32(b + 8 + 4 * i);
    }
    m->rollspeed = get_f32(b + 24), m->pitchspeed = get_f32(b + 28);
    m->yawspeed = get_f32(b + 32);
    m->lat = GET_I32(b + 36), m->lon = GET_I32(b + 40), m->alt = GET_I32(b + 44);
    m->vx = GET_I16(b + 48), m->vy = GET_I16(b + 50), m->vz = GET_I16(b + 52);
    m->ind_airspeed = get_u16(b + 54), m->true_airspeed = get_u16(b + 56);
    m->xacc = GET_I16(b + 58), m->yacc = GET_I16(b + 60), m->zacc = GET_I16(b + 62);
    return 0;
}

/* ------------------------------------------------------------------ parser */

void mav_parser_init(mav_parser *p)
{
    memset(p, 0, sizeof *p);
}

size_t mav_parser_feed(mav_parser *p, const uint8_t *data, size_t n)
{
    size_t room = sizeof p->buf - p->len;
    if (n > room) {
        n = room;
    }
    memcpy(p->buf + p->len, data, n);
    p->len += n;
    return n;
}

static void drop(mav_parser *p, size_t n)
{
    memmove(p->buf, p->buf + n, p->len - n);
    p->len -= n;
}

/* a frame at byte `at` of the buffer: its length (> 0), 0 = need more bytes, -1 = not a
 * valid frame of a known message */
static long try_frame(const mav_parser *p, size_t at, mav_message *out)
{
    const uint8_t *b = p->buf + at;
    const msg_info *m;
    size_t head, total, len, have = p->len - at;
    uint32_t msgid;
    uint16_t crc;
    int v2 = b[0] == MAV_STX_V2;
    head = v2 ? MAV_HEADER_V2 : 6;
    if (have < head) {
        return 0;
    }
    len = b[1];
    msgid = v2 ? (uint32_t)b[7] | ((uint32_t)b[8] << 8) | ((uint32_t)b[9] << 16) : b[5];
    m = info(msgid);
    if (m == NULL || len == 0) {
        return -1; /* no message of this parser has an empty payload */
    }
    if (v2 && (b[2] & ~MAV_INCOMPAT_SIGNED) != 0) {
        return -1; /* an incompatibility this parser does not know */
    }
    total = head + len + 2 + (v2 && (b[2] & MAV_INCOMPAT_SIGNED) ? 13 : 0);
    if (have < total) {
        return 0;
    }
    crc = mav_crc(b + 1, head - 1 + len, 0xFFFF);
    crc = mav_crc_accumulate(crc, m->crc_extra);
    if (b[head + len] != (crc & 0xFF) || b[head + len + 1] != (crc >> 8)) {
        return -1;
    }
    memset(out, 0, sizeof *out);
    out->msgid = msgid;
    out->version = v2 ? 2 : 1;
    out->len = (uint8_t)len;
    out->seq = v2 ? b[4] : b[2];
    out->sysid = v2 ? b[5] : b[3];
    out->compid = v2 ? b[6] : b[4];
    memcpy(out->payload, b + head, len < m->length ? len : m->length);
    return (long)total;
}

int mav_parser_next(mav_parser *p, mav_message *out)
{
    while (p->len > 0) {
        size_t i = 0;
        long n;
        while (i < p->len && p->buf[i] != MAV_STX_V2 && p->buf[i] != MAV_STX_V1) {
            i++;
        }
        if (i > 0) {
            p->skipped += i;
            drop(p, i);
            continue;
        }
        n = try_frame(p, 0, out);
        if (n == 0) {
            size_t j;
            for (j = 1; j < p->len; j++) { /* a complete valid frame later: this start is false */
                if ((p->buf[j] == MAV_STX_V2 || p->buf[j] == MAV_STX_V1) &&
                    try_frame(p, j, out) > 0) {
                    break;
                }
            }
            if (j < p->len || p->len == sizeof p->buf) {
                p->skipped++;
                drop(p, 1);
                continue;
            }
            return 0;
        }
        if (n < 0) {
            p->skipped++;
            drop(p, 1);
            continue;
        }
        drop(p, (size_t)n);
        p->frames++;
        return 1;
    }
    return 0;
}
