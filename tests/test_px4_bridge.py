"""The PX4 bridge: its MAVLink 2 codec against pymavlink (the bytes it packs decode there with
the same values and equal pymavlink's own frames; pymavlink's frames parse in C; garbage,
truncated frames and bad checksums are skipped and the parser resynchronises), and its lockstep
in a whole co-simulation (``cosim run px4_cube``) against a fake PX4 written with pymavlink
(tests/fake_px4.py): one exchange every 4 ms, start-up without replies, the u -> omega map, the
sensors and the truth on the wire, and the failures — a PX4 that stops answering, one that
disconnects, none at all — each one line naming PX4, the partial results kept."""

from __future__ import annotations

import os
import random
import subprocess
import sys

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from cosim._native import ffi, lib  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from fake_px4 import FakePx4, free_port, hover  # noqa: E402

MESSAGES = {  # C name -> (pymavlink class, id)
    "heartbeat": mavlink.MAVLink_heartbeat_message,
    "command_long": mavlink.MAVLink_command_long_message,
    "hil_actuator_controls": mavlink.MAVLink_hil_actuator_controls_message,
    "hil_sensor": mavlink.MAVLink_hil_sensor_message,
    "hil_gps": mavlink.MAVLink_hil_gps_message,
    "hil_state_quaternion": mavlink.MAVLink_hil_state_quaternion_message,
}
INTEGER_RANGES = {"B": (0, 255), "H": (0, 65535), "h": (-32768, 32767), "I": (0, 2**32 - 1),
                  "i": (-(2**31), 2**31 - 1), "Q": (0, 2**64 - 1)}  # fmt: skip


class _Buffer:
    def __init__(self):
        self.data = b""

    def write(self, b):
        self.data += b


def random_values(cls, rng: random.Random) -> dict:
    """Random field values of a message (float32-exact floats, zeros now and then: the trailing
    zero trimming must round-trip)."""
    import struct

    values, types = {}, dict(zip(cls.ordered_fieldnames, _field_codes(cls), strict=True))
    for name in cls.fieldnames:
        code, n = types[name]

        def one(code=code):
            if rng.random() < 0.2:
                return 0
            if code == "f":
                return struct.unpack("<f", struct.pack("<f", rng.uniform(-1e4, 1e4)))[0]
            lo, hi = INTEGER_RANGES[code]
            return rng.randint(lo, hi)

        values[name] = [one() for _ in range(n)] if n > 1 else one()
    return values


def _field_codes(cls) -> list[tuple[str, int]]:
    """(struct code, array length) of each wire-ordered field."""
    import re

    parts = re.findall(r"(\d*)([a-zA-Z])", cls.unpacker.format.lstrip("<"))
    out = []
    for count, code in parts:
        out.append((code, int(count) if count else 1))
    return out


def c_pack(kind: str, values: dict, seq: int, sysid: int, compid: int) -> bytes:
    m = ffi.new(f"mav_{kind} *")
    for name, v in values.items():
        if isinstance(v, list):
            arr = getattr(m, name)
            for i, x in enumerate(v):
                arr[i] = x
        else:
            setattr(m, name, v)
    payload = ffi.new("uint8_t[255]")
    n = getattr(lib, f"mav_pack_{kind}")(m, payload)
    frame = ffi.new("uint8_t[300]")
    length = lib.mav_frame(MESSAGES[kind].id, payload, n, sysid, compid, seq, frame)
    return bytes(ffi.buffer(frame, length))


def c_parse(data: bytes) -> list:
    p = ffi.new("mav_parser *")
    lib.mav_parser_init(p)
    out = []
    msg = ffi.new("mav_message *")
    for i in range(0, len(data), 97):  # in chunks, as they come off a socket
        lib.mav_parser_feed(p, data[i : i + 97], len(data[i : i + 97]))
        while lib.mav_parser_next(p, msg):
            out.append((msg.msgid, bytes(ffi.buffer(msg.payload, 255))))
    return out


def c_unpack(kind: str, payload: bytes) -> dict:
    msg = ffi.new("mav_message *")
    msg.msgid = MESSAGES[kind].id
    ffi.memmove(msg.payload, payload, 255)
    m = ffi.new(f"mav_{kind} *")
    assert getattr(lib, f"mav_unpack_{kind}")(msg, m) == 0
    cls = MESSAGES[kind]
    arrays = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    return {n: list(getattr(m, n)) if arrays[n] else getattr(m, n) for n in cls.fieldnames}


@pytest.mark.parametrize("kind", list(MESSAGES))
def test_crc_extra_and_length_are_pymavlinks(kind):
    cls = MESSAGES[kind]
    assert lib.mav_crc_extra(cls.id) == cls.crc_extra
    assert lib.mav_payload_length(cls.id) == cls.unpacker.size


@pytest.mark.parametrize("kind", list(MESSAGES))
def test_c_frames_equal_pymavlinks_and_decode_there(kind):
    cls = MESSAGES[kind]
    rng = random.Random(kind)
    for trial in range(200):
        values = random_values(cls, rng)
        seq, sysid, compid = trial % 256, rng.randint(1, 255), rng.randint(0, 255)
        ours = c_pack(kind, values, seq, sysid, compid)
        buf = _Buffer()
        mav = mavlink.MAVLink(buf, srcSystem=sysid, srcComponent=compid)
        mav.seq = seq
        getattr(mav, f"{kind}_send")(*(values[n] for n in cls.fieldnames))
        assert ours == buf.data, (kind, values)
        decoded = mavlink.MAVLink(_Buffer()).parse_buffer(ours)
        assert len(decoded) == 1 and decoded[0].get_type() == kind.upper()
        for n in cls.fieldnames:
            assert getattr(decoded[0], n) == values[n], (kind, n)


@pytest.mark.parametrize("kind", list(MESSAGES))
def test_pymavlink_frames_parse_in_c(kind):
    cls = MESSAGES[kind]
    rng = random.Random("parse" + kind)
    buf = _Buffer()
    mav = mavlink.MAVLink(buf, srcSystem=1, srcComponent=1)
    sent = []
    for _ in range(50):
        values = random_values(cls, rng)
        sent.append(values)
        getattr(mav, f"{kind}_send")(*(values[n] for n in cls.fieldnames))
    got = c_parse(buf.data)
    assert [m for m, _ in got] == [cls.id] * 50
    for (_, payload), values in zip(got, sent, strict=True):
        assert c_unpack(kind, payload) == values


def test_the_parser_survives_garbage_and_resynchronises():
    """Random bytes (rich in STX values), truncated frames, flipped bits and v1 frames around
    valid frames, cut into random chunks: every valid frame comes out once, in order; nothing
    else does; nothing crashes."""
    rng = random.Random(13)
    buf = _Buffer()
    mav = mavlink.MAVLink(buf, srcSystem=1, srcComponent=1)
    stream, expected = b"", []
    for k in range(400):
        buf.data = b""
        mav.hil_actuator_controls_send(k, [rng.random() for _ in range(16)], 129, 1)
        good = buf.data
        r = rng.random()
        if r < 0.25:
            stream += bytes(rng.choice((0xFD, 0xFE, rng.randrange(256))) for _ in
                            range(rng.randrange(1, 200)))  # fmt: skip
        elif r < 0.45:
            stream += good[: rng.randrange(1, len(good) - 1)]  # a truncated frame
        elif r < 0.6:
            bad = bytearray(good)
            bad[rng.randrange(1, len(bad))] ^= 1 << rng.randrange(8)
            stream += bytes(bad)  # a corrupted frame: its checksum fails
        stream += good
        expected.append(k)
    p = ffi.new("mav_parser *")
    lib.mav_parser_init(p)
    msg = ffi.new("mav_message *")
    c = ffi.new("mav_hil_actuator_controls *")
    got, i = [], 0
    while i < len(stream):
        n = rng.randrange(1, 300)
        chunk = stream[i : i + n]
        lib.mav_parser_feed(p, chunk, len(chunk))
        i += n
        while lib.mav_parser_next(p, msg):
            assert msg.msgid == 93
            lib.mav_unpack_hil_actuator_controls(msg, c)
            got.append(c.time_usec)
    assert got == expected
    assert p.skipped > 0


# --------------------------------------------------------------------------- lockstep


def cosim(tmp_path, port: int, stop: float = 1.5, *more: str, rtf: float = 0.0):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "cosim.cli", "run", "px4_cube", "--stop-time", repr(stop),
           "--out", str(out), "--no-progress", "--no-plots", "--fmu-dir",
           str(tmp_path.parent / "fmus"), "--set", f"px4.port={port}",
           "--set", f"px4.realtime_factor={rtf}", *more]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    return proc, out


def columns(out):
    from cosim.results import read_csv

    names, data, _ = read_csv(out / "results.csv")
    return {n: data[:, i + 1] for i, n in enumerate(names)} | {"time": data[:, 0]}


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory):
    """One co-simulation against the fake PX4: it arms at 0.5 s and commands u = 0.8 on all
    motors (the x500 climbs)."""
    tmp = tmp_path_factory.mktemp("lockstep")
    port = free_port()
    fake = FakePx4(port, hover(0.8, arm_at=0.5), boot=5).start()
    try:
        proc, out = cosim(tmp, port, 1.5)
    finally:
        fake.stop()
    return proc, out, fake


def test_one_exchange_every_4_ms_answered_in_lockstep(lockstep):
    proc, out, fake = lockstep
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert fake.error is None and fake.heartbeats >= 1
    t = np.array([m.time_usec for m in fake.sensors])
    assert t[0] % 4000 == 0 and set(np.diff(t)) == {4000}  # strictly 4 ms apart
    assert t[0] < 500_000 and t[-1] == 1_500_000  # from the connection to the end, no gap
    assert fake.replies == len(t) - 5  # every message after PX4's start-up answered
    assert all(m.id == 0 for m in fake.sensors)
    c = columns(out)
    assert c["px4.exchanges"][-1] == len(t)
    # the bridge uses every reply but the one or two PX4 sent while the bridge still saw it
    # starting (they came after the next HIL_SENSOR had gone out: stale, dropped)
    assert fake.replies - 2 <= c["px4.replies"][-1] <= fake.replies
    # the truth at the rate PX4 asked for (5 ms: every exchange that reaches the next due time)
    truth_t = np.array([m.time_usec for m in fake.truth])
    assert np.all(np.diff(truth_t) >= 4000) and np.all(np.diff(truth_t) <= 8000)


def test_what_goes_to_px4_is_the_sensors_and_the_truth(lockstep):
    proc, out, fake = lockstep
    c = columns(out)
    rows = {round(float(t) * 1e6): i for i, t in enumerate(c["time"])}
    flags = [m.fields_updated for m in fake.sensors]
    assert all(f & 0x3F == 0x3F for f in flags)  # accelerometer and gyroscope every time
    assert sum(1 for f in flags if f & 0x1C0 == 0x1C0) == pytest.approx(len(flags) * 0.4, abs=2)
    assert sum(1 for f in flags if f & 0x1A00 == 0x1A00) == pytest.approx(len(flags) * 0.2, abs=2)
    for m in fake.sensors[50::37]:
        i = rows[m.time_usec]  # the sample of the step ending at that time
        assert m.zacc == pytest.approx(c["sensors.acc_z"][i], abs=1e-5)
        assert m.xgyro == pytest.approx(c["sensors.gyro_x"][i], abs=1e-6)
        assert m.abs_pressure == pytest.approx(c["sensors.pressure"][i], rel=1e-7)  # hPa
    assert len(fake.gps) == 12  # 8 Hz over 1.5 s
    for g in fake.gps:
        i = rows[g.time_usec - round(1719792000.0 * 1e6)]  # UTC of simulated time
        assert g.lat == round(c["sensors.gps_lat"][i] * 1e7)
        assert g.alt == round(c["sensors.gps_alt"][i] * 1000)  # mm
        assert g.vd == round(c["sensors.gps_vd"][i] * 100)  # cm/s
        assert g.fix_type == 3 and g.satellites_visible == 10
        assert (g.eph, g.epv) == (round(c["sensors.gps_eph"][i] * 100),
                                  round(c["sensors.gps_epv"][i] * 100))  # cm  # fmt: skip
    for h in fake.truth[100::50]:
        i = rows[h.time_usec]
        assert h.alt == round(c["sensors.true_alt"][i] * 1000)
        assert h.vz == round(c["sensors.true_vd"][i] * 100)
        assert h.attitude_quaternion[0] == pytest.approx(c["sensors.true_qw"][i], abs=1e-7)


def test_px4s_outputs_drive_the_escs_and_the_x500_climbs(lockstep):
    proc, out, fake = lockstep
    c = columns(out)
    t = c["time"]
    armed = c["px4.armed"]
    assert armed[t < 0.49].max() == 0 and armed[t > 0.51].min() == 1
    ref = c["px4.omega_ref_1"]
    assert ref[t < 0.49].max() == 0.0
    # PX4 1.15's x500 (4001_gz_x500): SIM_GZ_EC_MIN 150, SIM_GZ_EC_MAX 1000 rad/s
    assert np.all(ref[t > 0.52] == pytest.approx(150.0 + 850.0 * np.float32(0.8)))
    # the motors follow through the ESC; thrust > weight: off the ground and up
    assert c["motor_1.omega"][-1] == pytest.approx(830.0, rel=0.01)
    assert c["body.contact_force"][-1] == 0.0
    assert c["body.z"][-1] > c["body.z"][0] + 0.2


def test_a_px4_that_stops_answering_fails_the_step_naming_px4(tmp_path):
    port = free_port()
    with FakePx4(port, hover(0.0), boot=5, stop_after=100):
        proc, out = cosim(tmp_path, port, 3.0, "--set", "px4.reply_timeout=0.5")
    assert proc.returncode == 1
    line = proc.stderr.strip().splitlines()[-1]
    assert "component 'px4'" in line and "PX4 did not answer HIL_SENSOR" in line, line
    assert "reply_timeout" in line and "partial results" in line
    c = columns(out)  # the rows up to the failure are kept
    assert 0.3 < c["time"][-1] < 1.0


def test_a_px4_that_disconnects_fails_the_step_naming_px4(tmp_path):
    port = free_port()
    with FakePx4(port, hover(0.0), boot=5, close_after=60):
        proc, out = cosim(tmp_path, port, 3.0)
    assert proc.returncode == 1
    line = proc.stderr.strip().splitlines()[-1]
    assert "PX4 closed the simulator connection" in line and "component 'px4'" in line, line
    # one line besides cosim run's note at the start (where it waits for PX4)
    assert len([ln for ln in proc.stderr.strip().splitlines() if "waiting for PX4" not in ln]) == 1
    assert 0.2 < columns(out)["time"][-1] < 1.0


def test_no_px4_within_the_connect_timeout(tmp_path):
    proc, out = cosim(tmp_path, free_port(), 5.0, "--set", "px4.connect_timeout=0.3")
    assert proc.returncode == 1
    line = proc.stderr.strip().splitlines()[-1]
    assert "PX4 did not connect to 127.0.0.1:" in line and "connect_timeout" in line, line
    # waiting is paced at wall time: about 0.3 s of simulated time passed; no row of that
    # wait is written (cosim run holds the rows until PX4 connects): row 0 alone
    import re

    assert 0.25 < float(re.search(r"at t = ([0-9.]+) s", line).group(1)) < 1.0
    assert len(columns(out)["time"]) == 1


def test_a_taken_port_is_one_line(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        proc, _ = cosim(tmp_path, s.getsockname()[1], 1.0)
    assert proc.returncode == 1
    assert "cannot listen on 127.0.0.1:" in proc.stderr and "for PX4" in proc.stderr
