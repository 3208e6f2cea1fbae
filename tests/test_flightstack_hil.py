"""`flightstack hil` without PX4: the x500's parameters for PX4 and their MAVLink setting (against
a stand-in parameter server), the co-simulation's truth mapped into the mission frame, the
stop time, the reference profiles of the cube and the run plan, the command line's refusals."""

from __future__ import annotations

import math
import os
import socket
import struct
import threading

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")

from cosim._native import ffi, lib  # noqa: E402
from cosim.models.multirotor import x500  # noqa: E402
from flightstack.mission.frames import GeodeticOrigin, LocalFrame  # noqa: E402
from flightstack.px4.params import ParameterError, set_parameters, x500_parameters  # noqa: E402


def bridge_map():
    p = ffi.new("bridge_params *")
    lib.bridge_params_default(p)
    return p


def test_x500_parameters_are_its_geometry_in_frd_and_its_thrust_model():
    p = bridge_map()
    params = {q.name: q.value for q in x500_parameters(omega_min=p.omega_min,
                                                       omega_max=p.omega_max)}  # fmt: skip
    af = x500()
    # PX4's quad-X order: 1 front right CCW, 2 back left CCW, 3 front left CW, 4 back right CW
    for i, (px, py, km) in enumerate(
        [
            (0.174, 0.174, 0.016),
            (-0.174, -0.174, 0.016),
            (0.174, -0.174, -0.016),
            (-0.174, 0.174, -0.016),
        ]
    ):
        assert params[f"CA_ROTOR{i}_PX"] == pytest.approx(px, abs=1e-12)  # fmt: skip
        assert params[f"CA_ROTOR{i}_PY"] == pytest.approx(py, abs=1e-12)
        assert params[f"CA_ROTOR{i}_KM"] == pytest.approx(km, rel=1e-12)
        assert params[f"CA_ROTOR{i}_CT"] == pytest.approx(af.k_T * p.omega_max**2)
    # PX4's thrust model f u^2 + (1 - f) u against the bridge's map through k_T omega^2
    f, a = params["THR_MDL_FAC"], p.omega_min / p.omega_max
    u = np.linspace(0.0, 1.0, 1001)
    omega = np.array([lib.bridge_omega_ref(p, x, 1) for x in u])
    real = (omega / p.omega_max) ** 2
    model = f * u**2 + (1 - f) * u
    assert np.max(np.abs(real - model)) <= a**2 + 1e-12
    assert np.max(np.abs(real - model)) > 0.5 * a**2  # not a better map by accident
    # hover: the normalised thrust that holds the weight
    hover = params["MPC_THR_HOVER"]
    assert hover * af.n_rotors * af.k_T * p.omega_max**2 == pytest.approx(af.mass * af.gravity)


class ParamServer:
    """PX4's GCS link, as far as parameters go: HEARTBEATs to the port, PARAM_VALUE for
    PARAM_REQUEST_READ and PARAM_SET (integers bytewise, as PX4 does)."""

    def __init__(self, port: int, params: dict[str, tuple[float, int]], deaf=()):
        from pymavlink import mavutil

        self.params, self.deaf = dict(params), set(deaf)
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                               source_component=1)  # fmt: skip
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _value(self, name):
        raw, kind = self.params[name]
        self.conn.mav.param_value_send(name.encode(), raw, kind, len(self.params), 0)

    def _run(self):
        while not self.stop.is_set():
            self.conn.mav.heartbeat_send(2, 12, 0, 0, 3)
            m = self.conn.recv_match(blocking=True, timeout=0.05)
            if m is None:
                continue
            name = getattr(m, "param_id", "")
            name = name if isinstance(name, str) else name.decode()
            if m.get_type() == "PARAM_REQUEST_READ" and name in self.params:
                self._value(name)
            elif m.get_type() == "PARAM_SET" and name in self.params and name not in self.deaf:
                self.params[name] = (m.param_value, self.params[name][1])
                self._value(name)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(5)
        self.conn.close()


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def int_bits(v: int) -> float:
    return struct.unpack("<f", struct.pack("<i", v))[0]


def test_parameters_are_set_and_confirmed_floats_and_integers():
    port = free_udp_port()
    from flightstack.px4.params import Px4Parameter

    start = {"THR_MDL_FAC": (0.0, 9), "EKF2_HGT_REF": (int_bits(1), 6)}
    wanted = [Px4Parameter("THR_MDL_FAC", 0.81, "test"), Px4Parameter("EKF2_HGT_REF", 0, "test")]
    with ParamServer(port, start) as server:
        done = set_parameters(wanted, port=port, timeout=10.0, per_parameter=1.0)
        stored = dict(server.params)
    assert done == {"THR_MDL_FAC": pytest.approx(0.81), "EKF2_HGT_REF": 0.0}
    assert stored["THR_MDL_FAC"][0] == pytest.approx(0.81, rel=1e-7)
    assert struct.unpack("<i", struct.pack("<f", stored["EKF2_HGT_REF"][0]))[0] == 0


def test_a_parameter_px4_does_not_take_is_named():
    from flightstack.px4.params import Px4Parameter

    port = free_udp_port()
    with ParamServer(port, {"CA_ROTOR0_PX": (0.15, 9)}, deaf={"CA_ROTOR0_PX"}):
        with pytest.raises(ParameterError, match="PX4 did not confirm CA_ROTOR0_PX = 0.174"):
            set_parameters([Px4Parameter("CA_ROTOR0_PX", 0.174, "t")], port=port, timeout=10,
                           per_parameter=0.3)  # fmt: skip
    port = free_udp_port()
    with ParamServer(port, {}):
        with pytest.raises(ParameterError, match="PX4 has no parameter NOPE"):
            set_parameters([Px4Parameter("NOPE", 1.0, "t")], port=port, timeout=10,
                           per_parameter=0.3)  # fmt: skip
    with pytest.raises(ParameterError, match="no HEARTBEAT from PX4"):
        set_parameters([], port=free_udp_port(), timeout=0.5)


class _Record:
    """The parts of a co-simulation record the truth mapping reads."""

    def __init__(self, t, x, y, z):
        self.rows = np.stack([t, x, y, z], axis=1)
        self.columns = ["body.x", "body.y", "body.z"]

    def column(self, name):
        return self.rows[:, 1 + self.columns.index(name)]


def test_the_cosimulation_truth_lands_in_the_mission_frame():
    """World ENU about the sensors' origin -> PX4's local NED about the estimator's origin (a
    few metres and a few cm of altitude away) -> the mission frame anchored at offboard start:
    against a hand-computed map of the same points."""
    from flightstack.report.hil import truth_in_mission_frame

    sensors = GeodeticOrigin(47.397742, 8.545594, 488.0)
    # the estimator's origin: 3 m north, 2 m west and 0.05 m up of the sensors' origin
    lat, lon, alt = sensors.from_ned(3.0, -2.0, -0.05)
    estimator = GeodeticOrigin(float(lat), float(lon), float(alt))
    frame = LocalFrame.anchored(-3.0, 2.0, -2.5, math.radians(90.0), (0.0, 0.0, 0.0, 0.0))
    t = np.linspace(0.0, 10.0, 101)
    x, y, z = 0.5 * t, -0.2 * t, 2.55 + 0.1 * t  # east, north, up in the world
    rec = _Record(t, x, y, z)
    got = truth_in_mission_frame(rec, sensors, estimator, frame, t[::7])
    n, e, d = y - 3.0, x + 2.0, 0.05 - z  # NED about the estimator's origin
    mx, my, mz = frame.position_from_ned(n, e, d)
    assert np.allclose(got, np.stack([mx, my, mz], axis=1)[::7], atol=2e-6)
    # anchored where the vehicle was at t = 0: the mission starts at its origin
    assert got[0] == pytest.approx([0.0, 0.0, 0.0], abs=2e-6)


def test_cube_references_fly_the_same_path_in_the_same_time():
    from flightstack.mission.missions import load_mission

    missions = {r: load_mission("cube", 0.15, r) for r in ("smooth", "min_jerk", "min_snap",
                                                             "min_crackle")}  # fmt: skip
    t = np.array([0.0, 8.0, 16.0, 16.5, 33.0, 34.0])
    for name, m in missions.items():
        assert m.duration == 34.0, name
        p = m.derivatives(t)[0]
        assert p[:3, 0] == pytest.approx([0.0, 0.0, 0.0]) and p[:3, 2] == pytest.approx([9.6] * 3)
        assert p[:3, 1] == pytest.approx([4.8] * 3, abs=1e-9)  # symmetric legs: half at 8 s
        assert p[:3, 5] == pytest.approx([0.0] * 3, abs=1e-12)
    v = {n: np.max(np.abs(m.derivatives(np.linspace(0, 16, 3201))[1, 0])) for n, m in
         missions.items()}  # fmt: skip
    assert v["min_jerk"] == pytest.approx(1.875 * 9.6 / 16)  # 30/16 D/T
    assert v["min_snap"] == pytest.approx(2.1875 * 9.6 / 16)  # 35/16 D/T
    with pytest.raises(ValueError, match="reference must be one of"):
        load_mission("cube", 0.15, "bang")


def test_run_plan_flies_every_mode_with_each_reference():
    from flightstack.offboard.config import FlightConfig, run_plan

    plan = run_plan(FlightConfig(modes=("pvay", "p"), references=("smooth", "min_snap")))
    assert plan == [
        ("pvay_smooth", "pvay", "smooth"),
        ("p_smooth", "p", "smooth"),
        ("pvay_min_snap", "pvay", "min_snap"),
        ("p_min_snap", "p", "min_snap"),
    ]
    assert [label for label, _, _ in run_plan(FlightConfig(modes=("pva", "pva")))] == [
        "pva1", "pva2"]  # fmt: skip


def test_explicit_runs_fly_in_their_order_and_only_those():
    from flightstack.cli import build_parser
    from flightstack.offboard.config import FlightConfig, run_plan

    args = build_parser().parse_args(
        ["offboard", "--runs", "pvay:smooth,pva,p:smooth,pvay:min_snap,pvay:min_jerk"]
    )
    assert args.runs == (("pvay", "smooth"), ("pva", "smooth"), ("p", "smooth"),
                         ("pvay", "min_snap"), ("pvay", "min_jerk"))  # fmt: skip
    refs = ("smooth", "min_snap", "min_jerk")
    config = FlightConfig(modes=("pvay", "pva", "p"), references=refs, runs=args.runs)
    assert [label for label, _, _ in run_plan(config)] == [
        "pvay_smooth", "pva_smooth", "p_smooth", "pvay_min_snap", "pvay_min_jerk"]  # fmt: skip
    with pytest.raises(ValueError, match="run p:min_jerk"):
        FlightConfig(modes=("pvay",), references=("min_jerk",), runs=(("p", "min_jerk"),))


@pytest.mark.parametrize("text", ["pvay:bang", "q:smooth", ","])
def test_bad_runs_are_refused(text, capsys):
    from flightstack.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["offboard", "--runs", text])
    assert "runs" in capsys.readouterr().err


def test_sensor_settings_are_a_list_of_known_ones(capsys):
    from flightstack.cli import build_parser

    args = build_parser().parse_args(["hil", "--sensors", "default,perfect,default"])
    assert args.sensors == ("default", "perfect")
    with pytest.raises(SystemExit):
        build_parser().parse_args(["hil", "--sensors", "default,noisy"])
    assert "sensor settings are a comma-separated list" in capsys.readouterr().err


def test_every_sensor_setting_is_a_valid_set_of_sensors_parameters():
    """Each setting names only parameters of the sensors component, with values it accepts;
    `px4_1_15` differs from the defaults where PX4 1.15's models did (the bias random walk, the
    white GPS noise) and `perfect` only in the flag."""
    from cosim.models.sensors import PARAMETERS, Sensors
    from flightstack.cli import build_parser
    from flightstack.px4.sensors import SENSOR_SETTINGS

    def value(text):
        if text in ("true", "false"):
            return text == "true"
        return float(text) if any(c in text for c in ".e") else int(text)

    for name, setting in SENSOR_SETTINGS.items():
        assert set(setting) <= set(PARAMETERS), name
        Sensors(**{k: value(v) for k, v in setting.items()})  # raises on a bad value
    assert build_parser().parse_args(["hil", "--sensors", "px4_1_15"]).sensors == ("px4_1_15",)
    old = {k: value(v) for k, v in SENSOR_SETTINGS["px4_1_15"].items()}
    assert old["accel_random_walk"] > 0 and PARAMETERS["accel_random_walk"] == 0
    assert old["gps_noise_tau"] == 0 < PARAMETERS["gps_noise_tau"]
    assert SENSOR_SETTINGS["perfect"] == {"perfect": "true"}


def test_combined_report_has_one_row_per_run_of_every_setting(tmp_path):
    import json

    from flightstack.report.hil import combined_report

    run = dict(label="pvay", mode="pvay", reference="smooth", rms_true=0.05, max_true=0.1,
               rms_est=0.04, estimate_off_truth_rms=0.02, max_rotor_speed=800.0,
               max_rotor_acceleration=3000.0, p99_rotor_acceleration=400.0,
               rms_rotor_acceleration=120.0, max_current=11.0, rms_current=7.9,
               energy=9000.0)  # fmt: skip
    for setting, rms in (("default", 0.0987), ("perfect", 0.0321)):
        (tmp_path / setting).mkdir()
        metrics = {"runs": [dict(run, rms_true=rms), dict(run, label="p", mode="p")],
                   "speed": {"real_time_factor": 0.999}}  # fmt: skip
        (tmp_path / setting / "hil.json").write_text(
            json.dumps({"sensors": setting, "metrics": metrics}))  # fmt: skip
    text = combined_report(tmp_path, [tmp_path / "default", tmp_path / "perfect", tmp_path / "x"])
    rows = [line for line in text.splitlines() if line.startswith(("| default |", "| perfect |"))]
    # per setting: one pace row and two runs
    assert len(rows) == 6
    assert any("| default | pvay | pvay | smooth | 0.0987 |" in r for r in rows)
    assert any("| perfect | pvay | pvay | smooth | 0.0321 |" in r for r in rows)
    assert "| x | no hil.json" in text
    assert (tmp_path / "summary.md").read_text() == text


def test_stop_time_covers_the_flight():
    from flightstack.cli import build_parser
    from flightstack.px4.hil import AFTER_FLIGHT, BEFORE_FLIGHT, stop_time

    one = build_parser().parse_args(["offboard", "--scale", "0.15", "--setpoints", "pvay"])
    three = build_parser().parse_args(["offboard", "--scale", "0.15", "--setpoints", "pvay,pva,p",
                                       "--reference", "smooth,min_jerk"])  # fmt: skip
    assert stop_time(one) >= BEFORE_FLIGHT + 34 + 5 + 1.5 + AFTER_FLIGHT
    assert stop_time(three) - stop_time(one) >= 5 * (34 + 5 + 1.5)
    two = build_parser().parse_args(["offboard", "--scale", "0.15", "--runs", "pvay,p:min_jerk"])
    assert stop_time(two) - stop_time(one) >= 34 + 5 + 1.5


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--realtime-factor", "0", "--", "offboard"], "fly with --realtime-factor 1"),
        (["--", "offboard", "--out", "x"], "give --out to hil"),
        (["--", "sitl"], "only 'offboard ARGS'"),
        (["--realtime-factor", "-1"], "--realtime-factor must be in [0, 1000]"),
        (["--px4-param", "EKF2_HGT_REF"], "--px4-param takes NAME=VALUE"),
        (["--sim-time", "0"], "--sim-time must be a finite number > 0"),
        (["--output-interval", "-0.004"], "--output-interval must be a finite number > 0"),
    ],
)
def test_hil_refuses_bad_arguments_in_one_line(stand_in_px4, capsys, argv, message):
    from flightstack.cli import main

    assert main(["hil", "--px4", str(stand_in_px4), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and err[0].startswith("flightstack hil: error:")


def test_several_sensor_settings_are_one_bring_up_each_and_one_summary(tmp_path, monkeypatch):
    import json

    import flightstack.commands.hil as hil
    from flightstack.cli import build_parser
    from flightstack.px4.hil import Offboard

    calls = []

    def one(args, then, sensors, offboard):
        calls.append((args.out, sensors, list(then)))
        out = tmp_path / "out" / sensors
        out.mkdir(parents=True)
        run = dict(label="pvay", mode="pvay", reference="smooth", rms_true=0.1)
        info = {"sensors": sensors, "metrics": {"runs": [run], "speed": {}}}
        (out / "hil.json").write_text(json.dumps(info))
        return 0 if sensors == "default" else 3

    monkeypatch.setattr(hil, "run_one", one)
    args = build_parser().parse_args(["hil", "--out", str(tmp_path / "out"),
                                      "--sensors", "default,perfect"])  # fmt: skip
    code = hil.run_hil(args, ["offboard", "--scale", "0.15"], Offboard(parse=None, fly=None))
    assert code == 3  # the first failing bring-up's code
    base = tmp_path / "out"
    assert [(c[0], c[1]) for c in calls] == [
        (str(base / "default"), "default"), (str(base / "perfect"), "perfect")]  # fmt: skip
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "| default | pvay |" in summary and "| perfect | pvay |" in summary
    assert args.out == str(tmp_path / "out")  # each bring-up got its own copy of the arguments


def test_the_currents_high_frequency_content_in_closed_form():
    """A 5 Hz and a 50 Hz sine on a mean: above 20 Hz only the 50 Hz one counts, its RMS
    a/√2 and its share of the power about the mean a²/(a² + b²)."""
    from flightstack.report.hil import current_spectrum, high_frequency

    dt = 1e-3
    t = np.arange(0, 4.0, dt)
    a, b = 0.3, 1.2
    x = 7.9 + b * np.sin(2 * np.pi * 5 * t) + a * np.sin(2 * np.pi * 50 * t)
    rms, share = high_frequency(x, dt)
    assert rms == pytest.approx(a / np.sqrt(2), rel=1e-6)
    assert share == pytest.approx(a**2 / (a**2 + b**2), rel=1e-6)
    f, amp = current_spectrum(x, dt)
    assert amp[np.argmin(abs(f - 50))] == pytest.approx(a, rel=1e-6)
    assert high_frequency(7.9 + 0 * t, dt)[0] == pytest.approx(0.0, abs=1e-12)


def test_the_cosimulation_summary_over_the_missions_leaves_out_the_spin_up():
    """A spin-up spike before the missions: the whole run's peaks are the spike's, the
    missions' window (the same metrics, cosim.results.metrics) only sees the flight."""
    from cosim.results import RunRecord, metrics
    from flightstack.report.hil import cosim_window_metrics

    t = np.arange(0.0, 10.0 + 1e-9, 1e-3)
    current = 7.9 + 0.5 * np.sin(2 * np.pi * 0.5 * t)
    current[(t > 1.0) & (t < 1.05)] = 38.5  # arming: the ESCs from rest to idle
    omega = np.where(t < 1.0, 0.0, 757.0 + 10.0 * np.sin(2 * np.pi * 0.5 * t))
    data = np.column_stack([t, current, omega])
    meta = {"summary_roles": {"current": ["motor_1.current"], "rotor_speed": ["motor_1.omega"]},
            "steps_done": len(t) - 1, "wall_time": 10.0}  # fmt: skip
    rec = RunRecord.from_meta(["motor_1.current", "motor_1.omega"], data, meta)
    whole = metrics(rec)
    assert whole["max_current_A"] == 38.5 and whole["max_rotor_acceleration_rad_s2"] > 1e5
    m = cosim_window_metrics(rec, 3.0, 9.0)
    assert m["max_current_A"] == pytest.approx(8.4, abs=1e-6)
    assert m["max_rotor_acceleration_rad_s2"] == pytest.approx(10 * np.pi, rel=1e-3)
    assert "real_time_factor" not in m and "wall_time_s" not in m
    assert cosim_window_metrics(rec, 20.0, 30.0) == {}
    assert cosim_window_metrics(rec, math.nan, math.nan) == {}
    # the summary shows both, the rows' interval with them
    from flightstack.report.hil import HilReport, _markdown

    info = {"output_interval": 0.004, "metrics": {"cosim_summary": {
        "mission_window_s": [3.0, 9.0], "mission": m, "whole_run": whole}}}  # fmt: skip
    text = _markdown(HilReport("completed", [], {}, info), {"mission": "cube"}, None)
    assert "| max motor current (A) | 8.4 | 38.5 |" in text
    assert "results every 4 ms" in text


def test_a_bring_up_that_flew_says_completed():
    """The statuses of a bring-up, and the co-simulation stopped after the flight (SIGINT:
    its record says interrupted) reported as completed, any other end as it was."""
    from types import SimpleNamespace

    from flightstack.exitcodes import EXIT_FLIGHT, EXIT_INTERRUPTED, EXIT_OK
    from flightstack.px4.hil import bring_up_status
    from flightstack.report.hil import _cosim_status

    assert bring_up_status(EXIT_OK) == "completed"
    assert bring_up_status(EXIT_INTERRUPTED).startswith("interrupted")
    assert bring_up_status(EXIT_FLIGHT) == f"failed (exit code {EXIT_FLIGHT})"
    rec = SimpleNamespace(status="interrupted", rows=np.array([[0.0], [152.25]]))
    text = _cosim_status(rec, {"cosim_stopped_by_hil": "after the flight"})
    assert text.startswith("completed: stopped by flightstack hil after the flight at t = 152.25")
    assert "interrupted" not in text
    assert _cosim_status(rec, {"cosim_stopped_by_hil": "on a failure"}) == "interrupted"
    assert _cosim_status(SimpleNamespace(status="failed", rows=rec.rows), {}) == "failed"


def test_the_switches_roughness_apart_from_the_steady_part_in_closed_form():
    """ω̇ = A sin(2π f t) on every motor, ±B alternating on successive rows in [2, 3] s (the
    chatter), the current a ramp of slope c: the window's peak is B, the steady part's median
    A sin(π/4) (|sin| over whole periods), its RMS dI/dt c; the report's table shows the
    chatter ratio, the combined report the same."""
    from cosim.results import RunRecord
    from flightstack.report.hil import chatter, handover_lines, roughness

    dt, a, b, c = 1e-3, 200.0, 4000.0, 3.0
    t = np.arange(0.0, 10.0 + 1e-9, dt)
    w = a * np.sin(2 * np.pi * 2.0 * t)
    hop = (t >= 2.0) & (t <= 3.0)
    w[hop] = b * np.where(np.arange(hop.sum()) % 2 == 0, 1.0, -1.0)
    cols, data = [], [t]
    for i in range(1, 5):
        cols += [f"motor_{i}.omega_dot", f"motor_{i}.current"]
        data += [w, 8.0 + c * t]
    rec = RunRecord.from_meta(cols, np.column_stack(data), {"steps_done": len(t) - 1})
    into, steady = roughness(rec, 2.0, 3.0), roughness(rec, 3.5, 9.5)
    assert into["max_rotor_acceleration"] == b and into["p99_rotor_acceleration"] == b
    assert steady["median_rotor_acceleration"] == pytest.approx(a * np.sin(np.pi / 4), rel=1e-2)
    assert steady["rms_current_rate"] == pytest.approx(c, rel=1e-9)
    assert chatter(into, steady) == pytest.approx(b / (a * np.sin(np.pi / 4)), rel=1e-2)
    assert roughness(rec, 20.0, 21.0)["rows"] == 0 and math.isnan(chatter(None, steady))

    from types import SimpleNamespace

    run = SimpleNamespace(label="rates", handover_in=into, handover_out=steady, steady=steady)
    table = "\n".join(handover_lines([run]))
    assert f"| rates | {b:.4g} | {b:.4g} | {c:.4g} | {chatter(into, steady):.3g} |" in table
