"""What a PX4 flight log (ULog, the format PX4 documents as "ULog File Format") says about
failures: the ``failure_detector_status`` topic's flags and the logged messages.

A small reader of the format, enough for that: the 16-byte header (``ULog`` magic, version,
start time in µs), then messages of ``uint16 size, uint8 type`` and ``size`` bytes: ``F``
(a format: ``name:type field;type field;...`` with the C types int8_t .. uint64_t, float,
double, bool, char, arrays ``type[n]`` and other formats nested), ``A`` (a topic instance
subscribed: ``uint8 multi_id, uint16 msg_id, name``), ``D`` (data: ``uint16 msg_id`` then the
format's fields, packed little-endian) and ``L`` / ``C`` (logged messages: level, [tag,]
``uint64`` timestamp, text); the rest (info, parameters, sync, dropouts) is skipped by its
size. A trailing padding field may be left out of the data (the reader takes what is there).
"""

from __future__ import annotations

import pathlib
import struct

MAGIC = b"ULog\x01\x12\x35"
#: C type -> struct code
TYPES = {"int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i",
         "uint32_t": "I", "int64_t": "q", "uint64_t": "Q", "float": "f", "double": "d",
         "bool": "?", "char": "c"}  # fmt: skip
TOPIC = "failure_detector_status"


def _fields(formats: dict[str, list[tuple[str, int, str]]], name: str, prefix: str = ""):
    """(flat field name, struct code, count) of format ``name``, nested formats expanded."""
    out = []
    for typ, count, field in formats[name]:
        if typ in TYPES:
            out.append((prefix + field, TYPES[typ], count))
        elif typ in formats:
            for i in range(count):
                sub = f"{prefix}{field}" + (f"[{i}]" if count > 1 else "") + "."
                out += _fields(formats, typ, sub)
        else:
            raise ValueError(f"ULog format {name!r}: unknown type {typ!r}")
    return out


def _parse_format(text: str) -> tuple[str, list[tuple[str, int, str]]]:
    name, _, body = text.partition(":")
    fields = []
    for item in filter(None, (s.strip() for s in body.split(";"))):
        typ, _, field = item.rpartition(" ")
        count = 1
        if "[" in typ:
            typ, _, n = typ.partition("[")
            count = int(n.rstrip("]"))
        fields.append((typ, count, field))
    return name, fields


def read(path: pathlib.Path, topics=(TOPIC,)) -> tuple[dict[str, list[dict]], list[dict]]:
    """({topic: [decoded rows]}, [logged messages {"t" (s), "level", "text"}]) of the log at
    ``path``; ValueError when it is not a ULog."""
    data = pathlib.Path(path).read_bytes()
    if len(data) < 16 or data[:7] != MAGIC:
        raise ValueError(f"{path}: not a ULog file (no ULog header)")
    formats: dict[str, list[tuple[str, int, str]]] = {}
    subscribed: dict[int, str] = {}
    decoders: dict[str, tuple[struct.Struct, list[tuple[str, str, int]]]] = {}
    rows: dict[str, list[dict]] = {t: [] for t in topics}
    messages: list[dict] = []
    i = 16
    while i + 3 <= len(data):
        size, kind = struct.unpack_from("<HB", data, i)
        body = data[i + 3 : i + 3 + size]
        i += 3 + size
        if len(body) < size:
            break  # a torn last message
        if kind == ord("F"):
            name, fields = _parse_format(body.decode(errors="replace"))
            formats[name] = fields
        elif kind == ord("A"):
            _multi, msg_id = struct.unpack_from("<BH", body)
            subscribed[msg_id] = body[3:].decode(errors="replace")
        elif kind == ord("D"):
            (msg_id,) = struct.unpack_from("<H", body)
            topic = subscribed.get(msg_id)
            if topic not in rows:
                continue
            if topic not in decoders:
                flat = _fields(formats, topic)
                code = "<" + "".join(f"{n}{c}" for _, c, n in flat)
                decoders[topic] = (struct.Struct(code), flat)
            st, flat = decoders[topic]
            payload = body[2:].ljust(st.size, b"\0")  # a left-out trailing padding
            values = list(st.unpack_from(payload))
            row, k = {}, 0
            for field, _c, n in flat:
                row[field] = values[k] if n == 1 else values[k : k + n]
                k += n
            rows[topic].append(row)
        elif kind in (ord("L"), ord("C")):
            if kind == ord("L"):
                level, ts = struct.unpack_from("<BQ", body)
                text = body[9:]
            else:
                level, _tag, ts = struct.unpack_from("<BHQ", body)
                text = body[11:]
            messages.append({"t": ts * 1e-6, "level": chr(level) if level >= 48 else level,
                             "text": text.decode(errors="replace").rstrip("\0")})  # fmt: skip
    return rows, messages


def failure_summary(path: pathlib.Path) -> dict:
    """The failure detector's flags in the log at ``path`` — {flag: first time set, s of
    PX4's clock} for every ``fd_*`` flag that was ever true, and ``motor_failure_mask`` when
    it was ever non-zero — and the logged messages."""
    rows, messages = read(path)
    flags: dict[str, float] = {}
    for row in rows[TOPIC]:
        t = row.get("timestamp", 0) * 1e-6
        for k, v in row.items():
            if k.startswith("fd_") and v and k not in flags:
                flags[k] = t
        mask = row.get("motor_failure_mask")
        if mask and f"motor_failure_mask={mask:#x}" not in flags:
            flags[f"motor_failure_mask={mask:#x}"] = t
    return {"file": str(path), "samples": len(rows[TOPIC]), "failure_flags": flags,
            "messages": messages}  # fmt: skip
