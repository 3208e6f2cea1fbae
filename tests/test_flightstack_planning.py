"""Flight stack without a vehicle: frames, setpoint sampling, safety checks, metrics."""

import math

import numpy as np
import pytest

from cosim.trajectory.multiaxis import point_to_point
from flightstack.mission.frames import LocalFrame, wrap_angle
from flightstack.mission.missions import Mission, load_mission
from flightstack.mission.safety import (
    MissionRejected,
    SafetyLimits,
    check_mission,
    check_rate,
    largest_scale,
)
from flightstack.mission.setpoints import (
    CLOSED_LOOP_MODES,
    SETPOINT_MODES,
    TYPE_MASKS,
    TYPEMASK_ACCELERATION_IGNORE,
    TYPEMASK_POSITION_IGNORE,
    TYPEMASK_VELOCITY_IGNORE,
    TYPEMASK_YAW_IGNORE,
    TYPEMASK_YAW_RATE_IGNORE,
    position_target_fields,
    tabulate,
)
from flightstack.mission.tracking import ESTIMATE_COLUMNS
from flightstack.offboard.config import FlightConfig
from flightstack.offboard.outputs import RunRecord
from flightstack.publish import MODE_CODES, tick_values
from flightstack.report.flight import metrics, settle_time

RNG = np.random.default_rng(7)


def short_move(end=(1.0, 0.5, 0.5, 1.0), period=0.15):
    return Mission("move", point_to_point((0, 0, 0, 0), end, period=period))


# -- frames ---------------------------------------------------------------------------------
def test_frame_maps_axes_as_documented():
    # heading 0: x north, y west, z up; heading 90 deg: ENU (x east, y north)
    f0 = LocalFrame(heading=0.0)
    n, e, d = f0.rotate_to_ned(1.0, 2.0, 3.0)
    assert (float(n), float(e), float(d)) == pytest.approx((1.0, -2.0, -3.0))
    enu = LocalFrame(heading=math.pi / 2)
    n, e, d = enu.rotate_to_ned(1.0, 2.0, 3.0)
    assert (float(n), float(e), float(d)) == pytest.approx((2.0, 1.0, -3.0))
    # yaw: psi counter-clockwise about up == PX4 yaw clockwise about down
    assert float(enu.yaw_to_ned(0.0)) == pytest.approx(math.pi / 2)  # facing east
    assert float(enu.yaw_to_ned(math.pi / 2)) == pytest.approx(0.0)  # facing north


def test_frame_rotation_is_proper_and_round_trips():
    for h in RNG.uniform(-math.pi, math.pi, 5):
        f = LocalFrame(1.5, -2.0, -7.0, float(h), (0.3, -0.2, 0.1, 0.4))
        cols = [np.array(f.rotate_to_ned(*row)) for row in np.eye(3)]
        r = np.column_stack(cols)
        assert np.allclose(r.T @ r, np.eye(3)) and np.linalg.det(r) == pytest.approx(1.0)
        p = RNG.normal(size=(3, 10))
        back = np.array(f.position_from_ned(*f.position_to_ned(*p)))
        assert np.allclose(back, p)
        psi = RNG.uniform(-3, 3, 10)
        assert np.allclose(wrap_angle(f.yaw_from_ned(f.yaw_to_ned(psi)) - psi), 0.0)


def test_anchor_puts_the_start_point_at_the_vehicle_without_yaw_jump():
    start = (5.0, -1.0, 2.0, 0.7)
    f = LocalFrame.anchored(10.0, 20.0, -3.0, vehicle_yaw=1.2, start=start)
    n, e, d = f.position_to_ned(*start[:3])
    assert (float(n), float(e), float(d)) == pytest.approx((10.0, 20.0, -3.0))
    assert float(f.yaw_to_ned(start[3])) == pytest.approx(1.2)
    # climbing in the mission frame (z up) is a negative NED down
    assert float(f.position_to_ned(5.0, -1.0, 3.0)[2]) == pytest.approx(-4.0)
    fixed = LocalFrame.anchored(0, 0, 0, vehicle_yaw=1.2, start=start, heading=0.0)
    assert fixed.heading == 0.0


# -- setpoint tables ------------------------------------------------------------------------
def test_table_samples_the_trajectory_at_the_rate_in_ned():
    m = short_move()
    f = LocalFrame.anchored(1.0, 2.0, -2.5, 0.4, m.start())
    rate, hold = 50.0, 0.5
    tab = tabulate(m, f, rate, "pva", hold)
    assert np.allclose(np.diff(tab.t), 1.0 / rate)
    assert tab.t[-1] == pytest.approx(m.duration + hold, abs=1.0 / rate)
    d = m.derivatives(tab.t)
    n, e, dd = f.position_to_ned(d[0, 0], d[0, 1], d[0, 2])
    assert np.allclose(tab.ned[:, 0:3], np.column_stack([n, e, dd]))
    vn, ve, vd = f.rotate_to_ned(d[1, 0], d[1, 1], d[1, 2])
    assert np.allclose(tab.ned[:, 4:7], np.column_stack([vn, ve, vd]))
    an, ae, ad = f.rotate_to_ned(d[2, 0], d[2, 1], d[2, 2])
    assert np.allclose(tab.ned[:, 7:10], np.column_stack([an, ae, ad]))
    # the velocity is the derivative of the position stream (finite differences)
    dp = np.gradient(tab.ned[:, 0:3], tab.t, axis=0)
    assert np.max(np.abs(dp[2:-2] - tab.ned[2:-2, 4:7])) < 0.02
    # after the end: holding the end point, at rest
    after = tab.t > m.duration
    assert np.allclose(tab.ned[after, 4:], 0.0)


def test_modes_drop_the_feed_forward():
    m = short_move()
    f = LocalFrame()
    pvay, pva, pv, p = (tabulate(m, f, 50, mode) for mode in ("pvay", "pva", "pv", "p"))
    assert np.abs(pva.ned[:, 7:10]).max() > 0.1
    assert np.allclose(pvay.ned[:, :10], pva.ned[:, :10])
    assert np.abs(pvay.ned[:, 10]).max() > 0.1 and np.allclose(pva.ned[:, 10], 0)
    assert np.allclose(pv.ned[:, 7:], 0) and np.allclose(pv.ned[:, 4:7], pva.ned[:, 4:7])
    assert np.allclose(p.ned[:, 4:], 0) and np.allclose(p.ned[:, :4], pva.ned[:, :4])


@pytest.mark.parametrize("heading", [0.0, 0.4, math.pi / 2, -2.5])
def test_yaw_rate_is_the_derivative_of_the_ned_yaw(heading):
    # psi counter-clockwise about +z (up), PX4 yaw clockwise about +down: yaw' = -psi'
    m = short_move(end=(0.5, -0.3, 0.2, 2.5))
    f = LocalFrame.anchored(0.0, 0.0, -2.0, 0.0, m.start(), heading=heading)
    tab = tabulate(m, f, 100.0, "pvay")
    d = m.derivatives(tab.t)
    assert np.allclose(tab.ned[:, 10], -d[1, 3])
    dyaw = np.gradient(np.unwrap(tab.ned[:, 3]), tab.t)
    assert np.max(np.abs(dyaw[2:-2] - tab.ned[2:-2, 10])) < 0.02 * np.abs(d[1, 3]).max()
    assert tab.ned[:, 10].min() < -0.5  # psi grows, so PX4's yaw turns the other way
    assert float(f.yaw_rate_to_ned(1.0)) == -1.0


def test_position_target_fields_map_the_row_and_the_type_mask():
    row = np.arange(1.0, 12.0)  # n, e, d, yaw, vn, ve, vd, an, ae, ad, yaw_rate
    f = position_target_fields(row, "pvay", 7, 1, 12345)
    assert (f["target_system"], f["target_component"], f["time_boot_ms"]) == (7, 1, 12345)
    assert f["coordinate_frame"] == 1  # MAV_FRAME_LOCAL_NED
    assert [f[k] for k in ("x", "y", "z", "yaw")] == [1.0, 2.0, 3.0, 4.0]
    assert [f[k] for k in ("vx", "vy", "vz")] == [5.0, 6.0, 7.0]
    assert [f[k] for k in ("afx", "afy", "afz", "yaw_rate")] == [8.0, 9.0, 10.0, 11.0]
    assert f["type_mask"] == 0  # nothing ignored: every field is used
    # MAVLink's POSITION_TARGET_TYPEMASK bit values
    assert TYPEMASK_POSITION_IGNORE == 1 | 2 | 4 and TYPEMASK_VELOCITY_IGNORE == 8 | 16 | 32
    assert TYPEMASK_ACCELERATION_IGNORE == 64 | 128 | 256
    assert (TYPEMASK_YAW_IGNORE, TYPEMASK_YAW_RATE_IGNORE) == (1024, 2048)
    for mode, mask in TYPE_MASKS.items():
        assert not mask & (TYPEMASK_POSITION_IGNORE | TYPEMASK_YAW_IGNORE)  # always p and yaw
        assert bool(mask & TYPEMASK_YAW_RATE_IGNORE) == (mode != "pvay")
        assert bool(mask & TYPEMASK_ACCELERATION_IGNORE) == (mode in ("pv", "p"))
        assert bool(mask & TYPEMASK_VELOCITY_IGNORE) == (mode == "p")
    with pytest.raises(ValueError, match="setpoint mode"):
        position_target_fields(row, "pvy", 1, 1)
    # every mode has a published code and a report label
    assert set(MODE_CODES) == set(SETPOINT_MODES) == set(TYPE_MASKS) | CLOSED_LOOP_MODES
    assert len(set(MODE_CODES.values())) == len(MODE_CODES)


@pytest.mark.parametrize("rate", [19.9, 251.0, math.nan])
def test_rate_outside_range_is_refused(rate):
    with pytest.raises(ValueError, match="rate"):
        check_rate(rate)
    with pytest.raises(ValueError, match="rate"):
        FlightConfig(rate=rate)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="setpoint mode"):
        FlightConfig(modes=("pva", "acc"))
    with pytest.raises(ValueError, match="connection"):
        FlightConfig(connection="14540")
    with pytest.raises(ValueError, match="takeoff_altitude"):
        FlightConfig(takeoff_altitude=-1)


# -- safety ---------------------------------------------------------------------------------
def test_scaled_cube_fits_and_full_cube_is_refused_with_every_reason():
    limits = SafetyLimits()
    small = load_mission("cube", 0.1)
    pk = check_mission(small, limits, 2.5)
    # the cube moves every translational axis by the same profile: vz peak = v per axis
    assert pk.descent_rate == pytest.approx(0.8, rel=1e-3)
    assert pk.horizontal_speed == pytest.approx(0.8 * math.sqrt(2), rel=1e-3)
    assert pk.max_altitude == pytest.approx(2.5 + 6.4, rel=1e-6)
    with pytest.raises(MissionRejected) as err:
        check_mission(load_mission("cube", 1.0), limits, 2.5)
    text = str(err.value)
    for reason in ("descent rate", "climb rate", "altitude", "|x| from the anchor"):
        assert reason in text


def test_geofence_altitude_and_tilt_refusals():
    m = short_move(end=(3.0, 0.0, -2.0, 0.0))
    with pytest.raises(MissionRejected, match="falls below the minimum"):
        check_mission(m, SafetyLimits(), takeoff_altitude=2.5)
    m = short_move(end=(3.0, 0.0, 0.0, 0.0))
    with pytest.raises(MissionRejected, match=r"\|x\| from the anchor"):
        check_mission(m, SafetyLimits(geofence_half_width=2.0), 2.5)
    with pytest.raises(MissionRejected, match="tilt"):
        check_mission(
            short_move(end=(3.0, 0, 0, 0), period=0.05), SafetyLimits(max_tilt_deg=5), 2.5
        )


def test_largest_scale_is_the_boundary():
    limits = SafetyLimits()
    s = largest_scale(lambda k: load_mission("cube", k), limits, 2.5)
    check_mission(load_mission("cube", s), limits, 2.5)
    with pytest.raises(MissionRejected):
        check_mission(load_mission("cube", s * 1.01), limits, 2.5)
    # the binding limit is the descent rate: v per axis = 8 * scale <= 1.5
    assert s == pytest.approx(1.5 / 8.0, rel=2e-3)


def test_mission_axes_subset_and_bad_input():
    traj = point_to_point((0, 0), (1.0, 2.0), axes=("x", "z"), period=0.2)
    m = Mission("xz", traj)
    d = m.derivatives(np.linspace(0, m.duration, 5))
    assert np.allclose(d[:, 1], 0) and np.allclose(d[:, 3], 0)  # y and psi held at 0
    assert d[0, 2, -1] == pytest.approx(2.0)
    with pytest.raises(ValueError, match="mission must be one of"):
        load_mission("hexagon")
    with pytest.raises(ValueError, match="scale"):
        load_mission("cube", -1)


# -- metrics --------------------------------------------------------------------------------
def test_settle_time():
    t = np.arange(0, 10, 0.1)
    err = np.where(t < 7.0, 1.0, 0.01)
    assert settle_time(t, err, 5.0, 0.1) == pytest.approx(2.0)
    assert settle_time(t, np.ones_like(t), 5.0, 0.1) is None
    assert settle_time(t, np.zeros_like(t), 5.0, 0.1) == 0.0


def _run_following(mission, frame, offset_ned=(0.0, 0.0, 0.0)):
    tab = tabulate(mission, frame, 50.0, "pva", hold=1.0)
    est = np.full((len(tab), len(ESTIMATE_COLUMNS)), np.nan)
    est[:, 0:3] = tab.ned[:, 0:3] + np.asarray(offset_ned)
    est[:, 3:6] = tab.ned[:, 4:7]
    est[:, 8] = tab.ned[:, 3]
    est[:, 9] = 0.01  # position age (s): fresh
    est[:, 13] = np.inf  # no ground truth
    send = tab.t.copy()
    return RunRecord("pva", frame, tab, est, send, 0, len(tab))


def test_metrics_of_a_perfect_and_an_offset_vehicle():
    m = short_move()
    f = LocalFrame.anchored(3.0, -4.0, -2.5, 2.0, m.start())
    perfect = metrics(_run_following(m, f), 0.1)
    assert perfect.rms_error_est < 1e-9 and perfect.max_error_est < 1e-9
    assert perfect.yaw_max_deg < 1e-6
    assert perfect.settle_time == 0.0 and perfect.achieved_rate == pytest.approx(50.0)
    off = metrics(_run_following(m, f, (0.3, 0.0, -0.4)), 0.1)
    assert off.rms_error_est == pytest.approx(0.5) and off.final_error_est == pytest.approx(0.5)
    assert math.isnan(off.rms_error_true) and off.truth_ticks == 0
    assert off.settle_time is None


def test_published_values_are_in_the_mission_frame():
    m = short_move()
    f = LocalFrame.anchored(3.0, -4.0, -2.5, 2.0, m.start())
    run = _run_following(m, f, (0.0, 0.0, -0.2))  # 0.2 m too high
    k = len(run.table) // 2
    v = tick_values("pva", f, run.table.reference[k], run.estimate[k])
    assert v["z"] - v["z_ref"] == pytest.approx(0.2)
    assert v["x"] == pytest.approx(v["x_ref"]) and v["error_est"] == pytest.approx(0.2)
    assert math.isnan(v["error_true"])
    assert v["psi"] == pytest.approx(float(wrap_angle(v["psi_ref"])))


def test_response_lag_of_a_delayed_vehicle():
    m = short_move(period=0.3)
    f = LocalFrame.anchored(0.0, 0.0, -2.5, 0.3, m.start())
    run = _run_following(m, f)
    delay = 0.25
    late = m.derivatives(run.table.t - delay)
    run.estimate[:, 0:3] = np.column_stack(f.position_to_ned(*late[0, :3]))
    got = metrics(run, 0.1)
    assert got.lag == pytest.approx(delay, abs=0.011)
    assert got.rms_error_lagged < 0.05 * got.rms_error_est


def test_repeated_modes_get_numbered_labels():
    from flightstack.offboard.config import run_labels

    assert run_labels(["pva", "p", "pva"]) == ["pva1", "p", "pva2"]
    assert run_labels(["pvay"]) == ["pvay"]


# -- waypoint files as missions ---------------------------------------------------------------
def test_a_waypoint_file_mission_carries_its_frame_warnings_and_check_lines(tmp_path):
    from flightstack.mission.missions import FRAME_LINES, check_lines

    f = tmp_path / "survey.toml"
    f.write_text(
        'mode = "path"\nframe = "enu"\nyaw = "shortest"\n'
        'axes = ["x", "y", "psi"]\nwaypoints = [[0, 0, 3.0], [10, 0, -3.0], [10, 10, -3.0]]\n'
        "[limits.x]\nvelocity = 2\nacceleration = 1\n"
        "[limits.y]\nvelocity = 2\nacceleration = 1\n"
    )
    m = load_mission(str(f))
    assert m.frame == "enu" and m.plan.mode == "path" and m.name == "survey"
    assert any("no z axis" in w for w in m.warnings)  # z = 0 from home: home's altitude
    lines = check_lines(m)
    assert lines[0] == FRAME_LINES["enu"]
    assert lines[1].startswith("period P = ") and "chosen from the file's limits" in lines[1]
    assert "x velocity limit 2 m/s: reached" in lines
    assert any(line.startswith("mode path: largest distance") for line in lines)
    assert lines[-len(m.warnings) :] == [f"warning: {w}" for w in m.warnings]
    assert m.derivatives(np.array([m.duration]))[0, 3, 0] == pytest.approx(3.0 + 2 * math.pi - 6)
    # a named mission: anchored, nothing more to say
    cube = load_mission("cube", 0.1)
    assert cube.frame == "anchor" and cube.warnings == () and check_lines(cube) == []


def test_mission_frame_is_validated():
    traj = point_to_point((0, 0), (1.0, 2.0), axes=("x", "z"), period=0.2)
    assert Mission("m", traj, frame="ned").frame == "ned"
    with pytest.raises(ValueError, match="frame must be one of anchor, ned, enu, lla"):
        Mission("m", traj, frame="wgs84")
    with pytest.raises(ValueError, match="warnings must be a sequence of strings"):
        Mission("m", traj, warnings="z not flown")


def test_lla_waypoints_in_metres_planned_again_in_px4s_frame_and_fenced_from_home(tmp_path):
    """frame "lla": latitude, longitude, altitude above home read as north, east, down from
    the first waypoint (PX4's projection); flown in the frame PX4's origin gives that point,
    the fence checked once the offset from home is known; a file without x and y, or off the
    globe, refused at its line."""
    from cosim.trajectory.missions import read_waypoints
    from flightstack.mission.frames import (
        GeodeticOrigin,
        about_px4_origin,
        geodetic_frame,
        geodetic_origin_of,
    )
    from flightstack.mission.missions import check_lines
    from flightstack.mission.safety import Fence, check_fence

    lat0, lon0 = 47.3, 8.5
    o = GeodeticOrigin(lat0, lon0, 0.0)
    lat1, lon1, _ = o.from_ned(12.0, -5.0, 0.0)
    path = tmp_path / "geo.toml"
    path.write_text(f'frame = "lla"\nwaypoints = [[{lat0}, {lon0}, 2.0, 0.0], '
                    f"[{lat1!r}, {lon1!r}, 4.0, 1.0]]\n")  # fmt: skip
    plan = read_waypoints(path)
    assert plan.geo_origin == (lat0, lon0)
    assert plan.waypoints[:, :3] == pytest.approx(np.array([[0, 0, -2.0], [12.0, -5.0, -4.0]]),
                                                  abs=1e-9)  # fmt: skip
    m = load_mission(str(path))
    assert m.frame == "lla" and geodetic_origin_of(m) == (lat0, lon0)
    assert any("frame lla" in line for line in check_lines(m))
    # PX4's origin 100 m south, 40 m west of the first waypoint: planned again in PX4's own
    # projection, flown from PX4's local origin at home's altitude
    px4 = GeodeticOrigin(*o.from_ned(-100.0, -40.0, 0.0)[:2], 500.0)
    again = about_px4_origin(m, px4)
    assert geodetic_origin_of(again) == (px4.latitude, px4.longitude)
    frame = geodetic_frame(home_down=-0.2)
    end = again.derivatives(np.array([again.duration]))[0, :3, 0]
    n1, e1, _ = px4.to_ned(lat1, lon1, 0.0)
    n, e, d = frame.position_to_ned(*end)
    assert (float(n), float(e), float(d)) == pytest.approx((n1, e1, -4.2), abs=1e-9)
    assert abs(n1 - 112.0) < 0.01 and abs(e1 - 35.0) < 0.01  # the two projections nearly agree
    fence = Fence(radius=20.0, max_altitude=10.0, margin=1.0)
    assert check_fence([m], fence, 2.5) == []  # its offset from home not known yet
    assert check_fence([m], fence, 2.5, {m.name: (0.0, 0.0)}) == []
    bad = check_fence([m], fence, 2.5, {m.name: (10.0, 0.0)})
    assert len(bad) == 1 and "22.6 m from home" in bad[0]
    path.write_text('frame = "lla"\naxes = ["z", "psi"]\nwaypoints = [[1, 0], [2, 0]]\n')
    with pytest.raises(ValueError, match=r"geo\.toml:2: .*frame 'lla' needs the axes x"):
        read_waypoints(path)
    path.write_text('frame = "lla"\nwaypoints = [[95, 0, 1, 0], [96, 0, 1, 0]]\n')
    with pytest.raises(ValueError, match=r"geo\.toml:2: .*latitudes must be in"):
        read_waypoints(path)
