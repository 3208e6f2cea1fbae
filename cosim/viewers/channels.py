"""A run's content (:mod:`cosim.viewers.content`) logged on Foxglove SDK channels of one
``foxglove.Context``: the MCAP writer (:mod:`cosim.viewers.mcapfile`) and the live server
(:mod:`cosim.viewers.live`) are sinks of such a context, so both carry the same channels.

Topics (docs/mcap.md): ``/<component>`` (JSON, schema ``cosim.<component>``: ``t`` and the
component's columns by variable name; NaN as ``null``, infinities as ``±1e999``, which JSON
readers parse back to ±inf), ``/<component>/text`` (its String signals, at each change),
``/tf`` (``foxglove.FrameTransform`` world -> body), ``/pose/truth``, ``/pose/reference``,
``/pose/estimate`` (``foxglove.PoseInFrame``), ``/tracking_error`` (JSON: truth - reference,
x, y, z and the norm, m): these four every 10 ms of simulation time (100 Hz: the 3D view's
rate; the component topics carry every row), ``/scene`` (``foxglove.SceneUpdate``: the
vehicle or the crane, every 20 ms of simulation time), ``/path`` (the planned path, one line
per block of rows), ``/gps`` (``foxglove.LocationFix``, when the fix changes), ``/log``
(``foxglove.Log``: the run's start, end, faults and the FMUs' warnings). The Foxglove
messages are the SDK's own (``foxglove.messages``), encoded by it (protobuf).
"""

from __future__ import annotations

import json
import math
from collections import deque

import numpy as np

from cosim.runfolder import JsonProgram, format_json
from cosim.viewers import need
from cosim.viewers.content import (
    BODY,
    FRAMES_NOTE,
    POSE_PERIOD,
    SCENE_PERIOD,
    WORLD,
    Group,
    Shapes,
    Vehicle,
    crane_shapes,
    current_scale,
    find_vehicle,
    groups,
    log_times,
    poses,
    scene_rows,
    vehicle_shapes,
    with_extent,
)

#: topics of the run as a whole (a component of such a name publishes on ``/<name>_signals``)
RUN_TOPICS = ("tf", "pose", "scene", "path", "gps", "log", "tracking_error")
#: ``/tracking_error``: truth - reference in the world frame (m) and its Euclidean norm (the
#: tracking error of run.json's metrics, cosim/results.py), per row
ERROR_KEYS = ("t", "x", "y", "z", "norm")
#: its messages by the C formatter (columns t, x, y, z, norm)
ERROR_JSON = JsonProgram([[(k, i) for i, k in enumerate(ERROR_KEYS)]])
#: the scene's parts kept for reuse (:meth:`FoxgloveChannels._part`)
PARTS = 256


def component_topic(component: str) -> str:
    return f"/{component}_signals" if component in RUN_TOPICS else f"/{component}"


def json_number(x: float) -> str:
    """A float64 as JSON text that reads back to the same double: ``repr`` (shortest
    round-trip), NaN as ``null``, infinities as ``1e999`` / ``-1e999``."""
    if math.isfinite(x):
        return repr(x)
    if math.isnan(x):
        return "null"
    return "1e999" if x > 0 else "-1e999"


class _Out:
    """Logs on one SDK channel: a Foxglove message (encoded by the SDK: ``msg.encode()``) or a
    JSON text; ``history`` (a :class:`cosim.viewers.live.History`, live only) keeps every
    message for the viewers that come later."""

    __slots__ = ("channel", "topic", "history")

    def __init__(self, channel, topic: str, history):
        # the SDK's base channel (``foxglove.Channel.base``): bytes in, no Python checks
        self.channel, self.topic, self.history = channel.base, topic, history

    def log(self, msg, log_time: int) -> None:
        if isinstance(msg, bytes):
            data = msg
        else:
            data = msg.encode("utf-8") if isinstance(msg, str) else msg.encode()
        self.channel.log(data, log_time)
        if self.history is not None:
            self.history.add(self.channel, data, log_time)


_TIMESTAMP = None


def _stamp(ns: int):
    global _TIMESTAMP
    if _TIMESTAMP is None:
        from foxglove.messages import Timestamp as _TIMESTAMP
    return _TIMESTAMP(int(ns // 1_000_000_000), int(ns % 1_000_000_000))


class FoxgloveChannels:
    """The channels of one run in ``context`` and what each block of rows logs on them.

    ``columns`` and ``meta`` (run.json: components, summary roles) say what the run holds;
    ``rows(block)`` logs a block (time first; row 0 first, blocks in order), ``finish(...)``
    the run's end (String signals, status, faults). ``topics`` (glob patterns, ``None``:
    all) keeps only the channels they match (:meth:`select`)."""

    def __init__(self, context, columns: list[str], meta: dict, *, topics=None, prefix="",
                 history=None):  # fmt: skip
        fg = need("foxglove", "foxglove-sdk")
        self.prefix = f"/{prefix}" if prefix else ""
        self.fg = fg
        from foxglove import messages as fm

        self.fm = fm  # foxglove.messages (imported once, not in each call)
        self.history = history
        self.context = context
        self.columns = list(columns)
        self.meta = meta
        self.patterns = list(topics) if topics else None
        self.groups = [Group(g.component, self.prefix + component_topic(g.component), g.names,
                             g.index, g.time_key) for g in groups(self.columns)]  # fmt: skip
        self.vehicle: Vehicle | None = find_vehicle(self.columns, meta)
        self._json = {}
        for g in self.groups:
            if not self.select(g.topic):
                continue
            schema = {"type": "object", "title": f"cosim.{g.component}",
                      "properties": {g.time_key: {"type": "number"},
                                     **{n: {"type": "number"} for n in g.names}}}  # fmt: skip
            cols = json.dumps([self.columns[i - 1] for i in g.index])
            channel = self._json_channel(g.topic, schema,
                                 metadata={"component": g.component, "time_key": g.time_key,
                                           "columns": cols})  # fmt: skip
            keys = [g.time_key, *g.names]
            template = "{" + ",".join(f"{json.dumps(k)}:%r" for k in keys) + "}"
            self._json[g.topic] = (channel, (0, *g.index), template, keys)
        #: the component messages of a row, all of them, for the C formatter
        self._json_outs = [ch for ch, _, _, _ in self._json.values()]
        self._program = JsonProgram([list(zip(keys, index, strict=True)) for _, index, _, keys
                                     in self._json.values()]) if self._json else None  # fmt: skip
        note, p = {"frames": FRAMES_NOTE}, self.prefix
        v = self.vehicle
        self.tf = self.scene = self.path = self.gps = self.error = None
        self.pose = {}
        if v is not None:
            if self.select(p + "/tf"):
                self.tf = self._channel(p + "/tf", fm.FrameTransform, note)
            for name in ("truth", "reference", "estimate"):
                have = name == "truth" or getattr(v, name) is not None
                if have and self.select(f"{p}/pose/{name}"):
                    self.pose[name] = self._channel(f"{p}/pose/{name}", fm.PoseInFrame, note)
            if v.kind in ("multirotor", "crane") and self.select(p + "/scene"):
                self.scene = self._channel(p + "/scene", fm.SceneUpdate, note)
            if v.reference is not None and self.select(p + "/path"):
                self.path = self._channel(p + "/path", fm.SceneUpdate, note)
            if v.reference is not None and self.select(p + "/tracking_error"):
                schema = {"type": "object", "title": "cosim.tracking_error",
                          "properties": {k: {"type": "number"} for k in ERROR_KEYS}}  # fmt: skip
                self.error = self._json_channel(p + "/tracking_error", schema, note)
            if v.gps is not None and self.select(p + "/gps"):
                self.gps = self._channel(p + "/gps", fm.LocationFix, note)
        self.log = self._channel(p + "/log", fm.Log, note) if self.select(p + "/log") else None
        self._text: dict[str, object] = {}
        self._parts: dict[tuple, object] = {}
        self._scene_last = self._pose_last = -math.inf
        self._scale = 1.0
        self._path_last: tuple | None = None
        self._path_k = 0
        self._gps_last: tuple | None = None
        self._first = True
        #: the vehicle's frame (``body``, ``trolley``; ``<prefix>/body`` with a topic prefix)
        self.child = (f"{prefix}/" if prefix else "") + (v.child if v is not None else BODY)

    # -- the channels: the SDK's schemas, the messages it encodes -------------------------
    def _channel(self, topic: str, kind, metadata: dict):
        """A channel of a Foxglove message type (``foxglove.messages.<kind>``): its schema is
        the SDK's (``kind.get_schema()``, protobuf), each message encoded by the SDK."""
        schema = kind.get_schema()
        base = self.fg.Channel(topic, schema=schema, message_encoding=schema.encoding,
                               context=self.context, metadata=metadata)  # fmt: skip
        return _Out(base, topic, self.history)

    def _json_channel(self, topic: str, schema: dict | None, metadata: dict):
        base = self.fg.Channel(topic, schema=schema, message_encoding="json",
                               context=self.context, metadata=metadata)  # fmt: skip
        return _Out(base, topic, self.history)

    # -- which channels ---------------------------------------------------------------------------
    def select(self, topic: str) -> bool:
        """Whether ``topic`` is kept by the topic patterns (fnmatch globs; ``/body`` also
        matches ``body``)."""
        if self.patterns is None:
            return True
        import fnmatch

        return any(fnmatch.fnmatchcase(topic, p) or fnmatch.fnmatchcase(topic[1:], p)
                   for p in self.patterns)  # fmt: skip

    def all_topics(self) -> list[str]:
        """Every topic the run would have without a filter (for the one-line refusal of a
        filter that matches nothing)."""
        out = [g.topic for g in self.groups]
        v, p = self.vehicle, self.prefix
        if v is not None:
            out += [p + "/tf", p + "/pose/truth"]
            out += [f"{p}/pose/{n}" for n in ("reference", "estimate") if getattr(v, n) is not None]
            out += [p + "/scene"] if v.kind in ("multirotor", "crane") else []
            out += [p + "/path", p + "/tracking_error"] if v.reference is not None else []
            out += [p + "/gps"] if v.gps is not None else []
        return [*out, p + "/log"]

    @property
    def empty(self) -> bool:
        return not (self._json or self.tf or self.pose or self.scene or self.path or self.gps
                    or self.error or self.log)  # fmt: skip

    # -- rows -------------------------------------------------------------------------------
    def rows(self, block: np.ndarray) -> None:
        """Log the rows of ``block`` (n, 1 + columns), time first, on every channel."""
        block = np.asarray(block, dtype=np.float64)
        if not len(block):
            return
        ns = log_times(block[:, 0]).tolist()
        if self._first:
            self._first = False
            self._start(block)
        text = format_json(block, self._program) if self._program is not None else None
        if text is not None:
            # every message in C (cosim.runfolder.format_json: %.17g, exact), one line each;
            # the SDK's log called by map (no Python loop per message)
            msgs = bytes(text).split(b"\n")
            outs = self._json_outs
            times = np.repeat(np.asarray(ns, dtype=np.int64), len(outs)).tolist()
            if self.history is None:
                chans = [o.channel for o in outs] * len(block)
                deque(map(type(chans[0]).log, chans, msgs, times), maxlen=0)
            else:
                deque(map(_Out.log, outs * len(block), msgs, times), maxlen=0)
            return self._vehicle_rows(block, ns) if self.vehicle is not None else None
        finite = bool(np.isfinite(block).all())
        for channel, index, template, keys in self._json.values():
            part = block[:, index]
            if finite:
                for vals, t in zip(part.tolist(), ns, strict=True):
                    channel.log(template % tuple(vals), log_time=t)
            else:
                for vals, t in zip(part.tolist(), ns, strict=True):
                    text = ",".join(f"{json.dumps(k)}:{json_number(x)}"
                                    for k, x in zip(keys, vals, strict=True))  # fmt: skip
                    channel.log("{" + text + "}", log_time=t)
        if self.vehicle is not None:
            self._vehicle_rows(block, ns)

    def _start(self, block: np.ndarray) -> None:
        v = self.vehicle
        if v is not None:
            with_extent(v, block)
            self._scale = current_scale(v, block[0])
        if self.log is not None:
            m = self.meta
            self._log(0 if not len(block) else log_times(block[:1, 0])[0], "Info",
                      f"run {m.get('run_id', '?')} of {m.get('scenario', '?')}: "
                      f"{len(self.columns)} signals; {FRAMES_NOTE}")  # fmt: skip

    def _vehicle_rows(self, block: np.ndarray, ns: list[int]) -> None:
        fm = self.fm

        v = self.vehicle
        assert v is not None
        picks, self._pose_last = scene_rows(block[:, 0], self._pose_last, POSE_PERIOD)
        full_ns, ns = ns, [ns[k] for k in picks.tolist()]
        sub = block[picks]
        ps = poses(v, sub)
        # per picked row: one Timestamp, the truth's Vector3 and Quaternion shared by the
        # transform and /pose/truth (the SDK's message objects cannot change once made)
        named = [(name, channel, ps[name][0].tolist(), ps[name][1].tolist())
                 for name, channel in self.pose.items()]  # fmt: skip
        truth_pos, truth_quat = (x.tolist() for x in ps["truth"])
        vec, quat, tf, child = fm.Vector3, fm.Quaternion, self.tf, self.child
        for k, t in enumerate(ns):
            stamp = _stamp(t)
            (x, y, z), (qx, qy, qz, qw) = truth_pos[k], truth_quat[k]
            tpos, trot = vec(x=x, y=y, z=z), quat(x=qx, y=qy, z=qz, w=qw)
            if tf is not None:
                tf.log(fm.FrameTransform(timestamp=stamp, parent_frame_id=WORLD,
                                         child_frame_id=child, translation=tpos, rotation=trot),
                       log_time=t)  # fmt: skip
            for name, channel, p_list, q_list in named:
                if name == "truth":
                    pos, rot = tpos, trot
                else:
                    (x, y, z), (qx, qy, qz, qw) = p_list[k], q_list[k]
                    pos, rot = vec(x=x, y=y, z=z), quat(x=qx, y=qy, z=qz, w=qw)
                channel.log(fm.PoseInFrame(timestamp=stamp, frame_id=WORLD,
                                           pose=fm.Pose(position=pos, orientation=rot)),
                            log_time=t)  # fmt: skip
        if self.error is not None and "reference" in ps and ns:
            err = ps["truth"][0] - ps["reference"][0]
            norm = np.sqrt(np.sum(err**2, axis=1))
            data = np.column_stack([sub[:, 0], err, norm])
            text = format_json(data, ERROR_JSON)  # the C formatter, as the component topics
            if text is not None:
                deque(map(self.error.log, bytes(text).split(b"\n"), ns), maxlen=0)
            else:
                template = "{" + ",".join(f'"{k}":%r' for k in ERROR_KEYS) + "}"
                for vals, t in zip(data.tolist(), ns, strict=True):
                    if all(map(math.isfinite, vals)):
                        self.error.log(template % tuple(vals), log_time=t)
                    else:
                        self.error.log("{" + ",".join(f'"{k}":{json_number(x)}' for k, x in
                                                      zip(ERROR_KEYS, vals, strict=True)) + "}",
                                       log_time=t)  # fmt: skip
        if self.scene is not None:
            picks, self._scene_last = scene_rows(block[:, 0], self._scene_last, SCENE_PERIOD)
            for k in picks.tolist():
                self.scene.log(self._scene_update(block[k], full_ns[k]), log_time=full_ns[k])
        if self.path is not None:  # every reference point
            self._path(poses(v, block)["reference"][0], full_ns)
        if self.gps is not None:
            self._gps(block, full_ns)

    def _entity(self, entity_id: str, frame: str, shapes: Shapes, ns: int):
        """One scene entity of ``shapes``. The SDK's objects of a primitive's parts are kept
        by their values (:meth:`_part`): a multirotor's arms, body, rotor poses and sizes
        are the same in every scene, only the rotors' colours change."""
        fm, part = self.fm, self._part

        def colour(c):  # not kept: a rotor's follows its current
            return fm.Color(r=c[0], g=c[1], b=c[2], a=c[3])

        def pose(p):
            return part(("pose", p), lambda: fm.Pose(
                position=fm.Vector3(x=p[0], y=p[1], z=p[2]),
                orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)))  # fmt: skip

        def size(s):
            return part(("size", s), lambda: fm.Vector3(x=s[0], y=s[1], z=s[2]))

        def line(pts, col, th):
            return part(("line", tuple(pts), col, th), lambda: fm.LinePrimitive(
                type=fm.LinePrimitiveLineType.LineList, thickness=th, color=colour(col),
                points=[fm.Point3(x=a, y=b, z=c) for a, b, c in pts]))  # fmt: skip

        def cube(p, s, c):
            return part(("cube", p, s, c), lambda: fm.CubePrimitive(pose=pose(p), size=size(s),
                                                                     color=colour(c)))  # fmt: skip

        return fm.SceneEntity(
            timestamp=_stamp(ns), frame_id=frame, id=entity_id, frame_locked=True,
            lines=[line(pts, col, th) for pts, col, th in shapes.lines],
            cubes=[cube(p, s, c) for p, s, c in shapes.boxes],
            cylinders=[fm.CylinderPrimitive(pose=pose(p), size=size(s), bottom_scale=1.0,
                                            top_scale=1.0, color=colour(c))
                       for p, s, c in shapes.cylinders],
            spheres=[fm.SpherePrimitive(pose=pose(p), size=size(s), color=colour(c))
                     for p, s, c in shapes.spheres],
        )  # fmt: skip

    def _part(self, key: tuple, make):
        """``make()`` (an SDK object of a scene primitive, or a part of one) once per
        ``key`` (the values it is made of), then the same object again: at most
        :data:`PARTS` kept (a crane's moving parts would fill it: it is emptied when full).
        The SDK's message objects have no attributes to change once made, so one part
        serves every message that holds it."""
        made = self._parts.get(key)
        if made is None:
            if len(self._parts) >= PARTS:
                self._parts.clear()
            made = self._parts[key] = make()
        return made

    def _scene_update(self, row: np.ndarray, ns: int):
        fm = self.fm

        v = self.vehicle
        if v.kind == "crane":
            entity = self._entity("crane", WORLD, crane_shapes(v, row), ns)
        else:
            entity = self._entity("vehicle", self.child, vehicle_shapes(v, row, self._scale), ns)
        return fm.SceneUpdate(entities=[entity])

    def _path(self, ref: np.ndarray, ns: list[int]) -> None:
        """One line of the block's reference points (joined to the previous block's last),
        entity ``path/<k>``: the viewer keeps every piece (no lifetime)."""
        fm = self.fm

        pts = ref[np.isfinite(ref).all(axis=1)].tolist()
        if self._path_last is not None:
            pts.insert(0, list(self._path_last))
        if len(pts) < 2:
            if pts:
                self._path_last = tuple(pts[-1])
            return
        self._path_last = tuple(pts[-1])
        line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=0.01,
                                points=[fm.Point3(x=a, y=b, z=c) for a, b, c in pts],
                                color=fm.Color(r=0.1, g=0.8, b=0.2, a=1.0))  # fmt: skip
        entity = fm.SceneEntity(timestamp=_stamp(ns[0]), frame_id=WORLD,
                                id=f"path/{self._path_k}", lines=[line])  # fmt: skip
        self._path_k += 1
        self.path.log(fm.SceneUpdate(entities=[entity]), log_time=ns[0])

    def _gps(self, block: np.ndarray, ns: list[int]) -> None:
        fm = self.fm

        lat, lon, alt = self.vehicle.gps
        for row, t in zip(block[:, [lat, lon, alt]].tolist(), ns, strict=True):
            fix = tuple(row)
            if fix == self._gps_last or not all(map(math.isfinite, fix)):
                continue
            self._gps_last = fix
            self.gps.log(fm.LocationFix(timestamp=_stamp(t), frame_id=WORLD, latitude=fix[0],
                                        longitude=fix[1], altitude=fix[2]), log_time=t)  # fmt: skip

    # -- the end ----------------------------------------------------------------------------------
    def note(self, t: float, text: str) -> None:
        """A line on the log at simulation time ``t`` (s)."""
        self._log(int(log_times([t])[0]), "Info", text)

    def _log(self, ns: int, level: str, text: str, name: str = "cosim") -> None:
        fm = self.fm

        if self.log is not None:
            self.log.log(fm.Log(timestamp=_stamp(int(ns)), level=getattr(fm.LogLevel, level),
                                message=text, name=name), log_time=int(ns))  # fmt: skip

    def strings(self, times: np.ndarray, strings: dict[str, list[tuple[int, str]]]) -> None:
        """The recorded String signals (``RunRecord.strings``: row -> value at each change) on
        ``/<component>/text``: ``{"t": t, "<variable>": "<value>"}`` at each change."""
        for name, changes in strings.items():
            comp, var = name.split(".", 1) if "." in name else (name, name)
            for row, value in changes:
                if row < len(times):
                    self.text(comp, var, float(times[row]), value)

    def text(self, comp: str, var: str, t: float, value: str) -> None:
        """One String signal's new value (live: as it comes) on ``/<component>/text``."""
        topic = f"{self.prefix}{component_topic(comp)}/text"
        if not self.select(topic):
            return
        channel = self._text.get(topic)
        if channel is None:
            channel = self._json_channel(topic, None, metadata={"component": comp})
            self._text[topic] = channel
        channel.log(json.dumps({"t": t, var: value}), log_time=int(log_times([t])[0]))

    def finish(self, meta: dict, end_time: float) -> None:
        """The run's end on ``/log``: the scenario's events that fired (run.json's ``events``,
        at their times), the FMUs' warnings and errors (``stats.fmu_log``: they carry no time
        of their own, so they are logged at the end) and the run's status (an error as Error,
        naming the failed component)."""
        ns = int(log_times([end_time])[0]) if math.isfinite(end_time) else 0
        for e in meta.get("events") or []:  # the scenario's events that fired, at their times
            t = float(e.get("time", end_time))
            what = f"event {e.get('event', '?')}: {e.get('what', '')}"
            self._log(int(log_times([t])[0]) if math.isfinite(t) else ns, "Info", what, "event")
        for comp, messages in ((meta.get("stats") or {}).get("fmu_log") or {}).items():
            for status, _category, text in messages:
                level = {"warning": "Warning", "error": "Error", "fatal": "Fatal"}.get(
                    str(status), "Info")  # fmt: skip
                self._log(ns, level, str(text), name=str(comp))
        status = meta.get("status", "?")
        if status == "ok":
            self._log(ns, "Info", f"run ended: ok at t = {end_time:.6g} s")
        else:
            error = meta.get("error") or ""
            self._log(ns, "Error", f"run ended: {status} at t = {end_time:.6g} s: {error}",
                      name=str(meta.get("failed_component") or "cosim"))  # fmt: skip
