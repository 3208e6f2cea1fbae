"""The same data as ROS 2 messages in a ROS 2 bag (``cosim export mcap --profile ros2``): a bag
folder (``metadata.yaml`` and its MCAP storage file) that ``ros2 bag info/play`` opens, written
and CDR-encoded by ``rosbags`` (its ROS 2 Jazzy type store; no ROS installation needed).

Topics (``ros_name`` makes every name a valid ROS 2 name), all stamped with the simulation
time (the header's ``stamp`` and the bag's time, ns), frame ``world`` (ENU) and ``body``
(FLU), as in the Foxglove profile (:mod:`cosim.viewers.content`):

- ``/<component>/<variable>``: ``std_msgs/msg/Float64``, one per row and column;
- ``/<component>/<variable>`` of a String signal: ``std_msgs/msg/String`` at each change;
- ``/tf``: ``tf2_msgs/msg/TFMessage`` of one ``geometry_msgs/msg/TransformStamped`` (world ->
  body, or trolley), every 10 ms of simulation time (as the Foxglove profile);
- ``/pose/truth``, ``/pose/reference``, ``/pose/estimate``: ``geometry_msgs/msg/PoseStamped``,
  every 10 ms;
- ``/path``: ``nav_msgs/msg/Path``, the whole planned path once, at the first row's time;
- ``/gps``: ``sensor_msgs/msg/NavSatFix`` at each change of the fix;
- ``/rosout``: ``rcl_interfaces/msg/Log``: the run's start, its events, its end and faults.
"""

from __future__ import annotations

import fnmatch
import math
import pathlib
import re

import numpy as np

from cosim.viewers import need
from cosim.viewers.content import (
    FRAMES_NOTE,
    POSE_PERIOD,
    WORLD,
    find_vehicle,
    log_times,
    poses,
    scene_rows,
    split_column,
)


def ros_name(text: str) -> str:
    """A ROS 2 topic-name token: letters, digits and single underscores, not starting with a
    digit (``x[1]`` -> ``x_1``, ``der(h)`` -> ``der_h``)."""
    token = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9_]", "_", text)).strip("_") or "_"
    return f"v{token}" if token[0].isdigit() else token


class _Bag:
    def __init__(self, writer, store, patterns):
        self.w, self.ts, self.patterns = writer, store, patterns
        self.conns: dict[str, object] = {}
        self.counts: dict[str, int] = {}

    def keep(self, topic: str) -> bool:
        if self.patterns is None:
            return True
        return any(fnmatch.fnmatchcase(topic, p) or fnmatch.fnmatchcase(topic[1:], p)
                   for p in self.patterns)  # fmt: skip

    def write(self, topic: str, msgtype: str, msg, ns: int) -> None:
        conn = self.conns.get(topic)
        if conn is None:
            conn = self.conns[topic] = self.w.add_connection(topic, msgtype, typestore=self.ts)
            self.counts[topic] = 0
        self.w.write(conn, int(ns), self.ts.serialize_cdr(msg, msgtype))
        self.counts[topic] += 1


def write_bag(sources, out, *, topics=None) -> dict[str, int]:
    """``sources`` (:class:`cosim.viewers.sources.Source`) as a ROS 2 bag folder ``out`` (it
    must not exist); the number of messages per topic. ``topics``: glob patterns of the
    topics kept (ValueError when they match none: then no bag is left)."""
    need("rosbags", "rosbags")
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    out = pathlib.Path(out)
    if out.exists():
        raise ValueError(f"-o {out}: exists already (a ROS 2 bag is a new folder)")
    store = get_typestore(Stores.ROS2_JAZZY)
    writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    bag = _Bag(writer, store, list(topics) if topics else None)
    try:
        for s in sources:
            _source(bag, s)
    except BaseException:
        writer.close()
        import shutil

        shutil.rmtree(out, ignore_errors=True)
        raise
    if not bag.counts:
        writer.close()
        import shutil

        shutil.rmtree(out, ignore_errors=True)
        raise ValueError(f"--topics {' '.join(topics or [])} matches none of the bag's topics")
    writer.close()
    return bag.counts


def _source(bag: _Bag, s) -> None:
    T = bag.ts.types
    Float64, String = T["std_msgs/msg/Float64"], T["std_msgs/msg/String"]
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Pose, PoseStamped = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/PoseStamped"]
    Point, Quat = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    Vec, Transform = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Transform"]
    TransformStamped, TFMessage = (
        T["geometry_msgs/msg/TransformStamped"],
        T["tf2_msgs/msg/TFMessage"],
    )  # noqa: E501
    Path, NavSatFix, NavSatStatus = (T["nav_msgs/msg/Path"], T["sensor_msgs/msg/NavSatFix"],
                                     T["sensor_msgs/msg/NavSatStatus"])  # fmt: skip
    Log = T["rcl_interfaces/msg/Log"]
    pre = f"/{ros_name(s.prefix)}" if s.prefix else ""
    rows = s.rows
    ns = log_times(rows[:, 0]).tolist() if len(rows) else []

    def stamp(t: int):
        return Time(sec=int(t // 1_000_000_000), nanosec=int(t % 1_000_000_000))

    def header(t: int, frame: str = WORLD):
        return Header(stamp=stamp(t), frame_id=frame)

    def log(t: int, level: int, text: str, name: str = "cosim") -> None:
        topic = pre + "/rosout"
        if bag.keep(topic):
            bag.write(topic, Log.__msgtype__, Log(stamp=stamp(t), level=level, name=name,
                                                  msg=text, file="", function="", line=0),
                      t)  # fmt: skip

    t0 = ns[0] if ns else 0
    log(t0, Log.INFO, f"run {s.meta.get('run_id', '?')}: {len(s.columns)} signals; {FRAMES_NOTE}")
    for t, text in s.notes:
        log(int(log_times([t])[0]), Log.INFO, text)
    # every column, one Float64 topic each
    used: set[str] = set()
    for j, name in enumerate(s.columns):
        comp, var = split_column(name)
        topic = f"{pre}/{ros_name(comp)}/{ros_name(var)}"
        while topic in used:
            topic += "_"
        used.add(topic)
        if not bag.keep(topic):
            continue
        for value, t in zip(rows[:, j + 1].tolist(), ns, strict=True):
            bag.write(topic, Float64.__msgtype__, Float64(data=value), t)
    for name, changes in (s.strings or {}).items():
        comp, var = split_column(name)
        topic = f"{pre}/{ros_name(comp)}/{ros_name(var)}"
        if bag.keep(topic):
            for row, value in changes:
                if row < len(ns):
                    bag.write(topic, String.__msgtype__, String(data=value), ns[row])
    v = find_vehicle(s.columns, s.meta)
    if v is not None and len(rows):
        child = (f"{ros_name(s.prefix)}/" if s.prefix else "") + v.child
        picks, _ = scene_rows(rows[:, 0], -math.inf, POSE_PERIOD)  # 100 Hz, as the file
        ps = poses(v, rows[picks])
        full_ns, ns = ns, [ns[k] for k in picks.tolist()]
        pos, quat = ps["truth"]
        if bag.keep(pre + "/tf"):
            for p, q, t in zip(pos.tolist(), quat.tolist(), ns, strict=True):
                tf = TransformStamped(header=header(t), child_frame_id=child,
                                      transform=Transform(translation=Vec(x=p[0], y=p[1], z=p[2]),
                                                          rotation=Quat(x=q[0], y=q[1], z=q[2],
                                                                        w=q[3])))  # fmt: skip
                bag.write(pre + "/tf", TFMessage.__msgtype__, TFMessage(transforms=[tf]), t)
        for which, (pos, quat) in ps.items():
            topic = f"{pre}/pose/{which}"
            if not bag.keep(topic):
                continue
            for p, q, t in zip(pos.tolist(), quat.tolist(), ns, strict=True):
                msg = PoseStamped(header=header(t), pose=Pose(
                    position=Point(x=p[0], y=p[1], z=p[2]),
                    orientation=Quat(x=q[0], y=q[1], z=q[2], w=q[3])))  # fmt: skip
                bag.write(topic, PoseStamped.__msgtype__, msg, t)
        if "reference" in ps and bag.keep(pre + "/path"):
            pos, quat = poses(v, rows)["reference"]  # every reference point
            ns = full_ns
            ok = np.isfinite(pos).all(axis=1)
            path = Path(header=header(t0), poses=[
                PoseStamped(header=header(t), pose=Pose(position=Point(x=p[0], y=p[1], z=p[2]),
                                                        orientation=Quat(x=q[0], y=q[1],
                                                                         z=q[2], w=q[3])))
                for p, q, t, good in zip(pos.tolist(), quat.tolist(), ns, ok.tolist(),
                                         strict=True) if good])  # fmt: skip
            bag.write(pre + "/path", Path.__msgtype__, path, t0)
        ns = full_ns
        if v.gps is not None and bag.keep(pre + "/gps"):
            last = None
            cov = np.zeros(9)
            for fix, t in zip(rows[:, list(v.gps)].tolist(), ns, strict=True):
                if tuple(fix) == last or not all(map(math.isfinite, fix)):
                    continue
                last = tuple(fix)
                msg = NavSatFix(header=header(t), status=NavSatStatus(status=0, service=1),
                                latitude=fix[0], longitude=fix[1], altitude=fix[2],
                                position_covariance=cov, position_covariance_type=0)  # fmt: skip
                bag.write(pre + "/gps", NavSatFix.__msgtype__, msg, t)
    end = ns[-1] if ns else 0
    for e in s.meta.get("events") or []:  # the scenario's events that fired, at their times
        t = float(e.get("time", 0.0))
        log(int(log_times([t])[0]) if math.isfinite(t) else end, Log.INFO,
            f"event {e.get('event', '?')}: {e.get('what', '')}", name="event")  # fmt: skip
    status = s.meta.get("status", "?")
    if status == "ok":
        log(end, Log.INFO, "run ended: ok")
    else:
        log(end, Log.ERROR, f"run ended: {status}: {s.meta.get('error') or ''}",
            name=str(s.meta.get("failed_component") or "cosim"))  # fmt: skip
