"""`cosim export mcap --profile ros2`: a ROS 2 bag (metadata.yaml and its MCAP file) read back
with a ROS-free reader (rosbags): message types, counts and values (bitwise) of every topic."""

from __future__ import annotations

import numpy as np
import pytest
from test_mcap import N, _export, _picked, _quad_record, _same

pytest.importorskip("rosbags", reason="the [mcap] extra (rosbags) is not installed")

from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from cosim.results import write_run  # noqa: E402
from cosim.viewers.content import POSE_PERIOD, log_times  # noqa: E402
from cosim.viewers.ros2 import ros_name  # noqa: E402


def _bag(path):
    ts = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list] = {}
    types = {}
    with Reader(path) as r:
        for c in r.connections:
            types[c.topic] = c.msgtype
        for c, t, raw in r.messages():
            out.setdefault(c.topic, []).append((t, ts.deserialize_cdr(raw, c.msgtype)))
    return types, out


def test_a_ros2_bag_holds_the_run_as_ros_messages(tmp_path):
    rec = _quad_record(tmp_path)
    write_run(rec, tmp_path / "run", plots=False)
    assert _export(tmp_path / "run", "--profile", "ros2", "-o", tmp_path / "bag") == 0
    assert (tmp_path / "bag" / "metadata.yaml").is_file()
    types, msgs = _bag(tmp_path / "bag")
    ns = log_times(rec.rows[:, 0]).tolist()
    assert types["/tf"] == "tf2_msgs/msg/TFMessage" and types["/path"] == "nav_msgs/msg/Path"
    assert types["/pose/truth"] == types["/pose/reference"] == "geometry_msgs/msg/PoseStamped"
    assert types["/gps"] == "sensor_msgs/msg/NavSatFix"
    assert types["/rosout"] == "rcl_interfaces/msg/Log"
    for name in rec.columns:  # every column: a std_msgs Float64 per row, its value bitwise
        comp, var = name.split(".", 1)
        topic = f"/{comp}/{ros_name(var)}"
        assert types[topic] == "std_msgs/msg/Float64"
        assert [t for t, _ in msgs[topic]] == ns
        assert _same([m.data for _, m in msgs[topic]], rec.column(name)), name
    assert types["/trajectory/label"] == "std_msgs/msg/String"
    assert [m.data for _, m in msgs["/trajectory/label"]] == ["climb", 'cruise, "fast"']
    rows = _picked(np.asarray(ns), [t for t, _ in msgs["/tf"]], POSE_PERIOD)  # 100 Hz
    tf = [m.transforms[0] for _, m in msgs["/tf"]]
    assert tf[0].header.frame_id == "world" and tf[0].child_frame_id == "body"
    assert _same([x.transform.translation.z for x in tf], rec.column("body.z")[rows])
    assert _same([x.transform.rotation.w for x in tf], rec.column("body.qw")[rows])
    stamps = [x.header.stamp.sec * 10**9 + x.header.stamp.nanosec for x in tf]
    assert stamps == [ns[k] for k in rows]
    ref = [m.pose for _, m in msgs["/pose/reference"]]
    assert _same([p.position.x for p in ref], rec.column("trajectory.x")[rows])
    ((t0, path),) = msgs["/path"]
    assert t0 == 0 and len(path.poses) == N
    assert _same([p.pose.position.y for p in path.poses], rec.column("trajectory.y"))
    lat = rec.column("sensors.gps_lat")
    fixes = [m for _, m in msgs["/gps"]]
    assert len(fixes) == 1 + int(np.count_nonzero(np.diff(lat)))
    assert fixes[0].latitude == lat[0]
    logs = [m.msg for _, m in msgs["/rosout"]]
    assert logs[-1] == "run ended: ok"


def test_a_ros2_topic_filter_that_matches_nothing_leaves_no_bag(tmp_path, capsys):
    rec = _quad_record(tmp_path)
    write_run(rec, tmp_path / "run", plots=False)
    bag = tmp_path / "bag"
    assert _export(tmp_path / "run", "--profile", "ros2", "-o", bag, "--topics", "/x*") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "matches none" in err and not bag.exists()
