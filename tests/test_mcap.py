"""MCAP out of runs (cosim.viewers, docs/mcap.md): every value read back (the `mcap` reader, the
protobuf decoders of the schemas in the file) equals the run's bitwise; the Foxglove schemas
are the SDK's; the vehicle's transform, poses, scene, path, GPS fixes, String signals, log,
metadata and attachments; `cosim run --format mcap` against the CSV run, bit for bit; a killed
run's file holds its prefix; `cosim export mcap` of run, flight and sweep folders; bad input
in one line each."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import wait_for
from test_master_fixtures import fixture_fmus, loop_scenario  # noqa: F401
from test_parquet_results import _cosim, _env

pytest.importorskip("foxglove", reason="the [mcap] extra (foxglove-sdk) is not installed")
pytest.importorskip("mcap_protobuf", reason="the [mcap] extra (mcap-protobuf-support) is absent")

from foxglove import messages as fm  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory  # noqa: E402

from cosim.cli import build_parser, run_command  # noqa: E402
from cosim.results import MCAP_NAME, RunRecord, load_run, run_status  # noqa: E402
from cosim.viewers import MissingExtra, need  # noqa: E402
from cosim.viewers.content import POSE_PERIOD, SCENE_PERIOD, log_times  # noqa: E402
from cosim.viewers.mcapfile import read_mcap, write_mcap  # noqa: E402

N, DT = 251, 0.004
BODY_VARS = ("x", "y", "z", "qw", "qx", "qy", "qz")


def _quad_record(tmp_path) -> RunRecord:
    """A multirotor-shaped record: a reference with heading, a body with its attitude (and a
    variable called ``t``), four motor currents (one with NaN and infinities), GPS."""
    rng = np.random.default_rng(7)
    t = np.arange(N) * DT
    cols = {
        "trajectory.x": np.sin(t), "trajectory.y": np.cos(t) / 3.0, "trajectory.z": 1.0 + t,
        "trajectory.psi": 0.3 * t,
    }  # fmt: skip
    q = rng.normal(size=(N, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    cols.update({"body.x": np.sin(t) + 1e-3 * rng.normal(size=N), "body.y": rng.normal(size=N),
                 "body.z": 1.0 + t / 7.0, "body.qw": q[:, 0], "body.qx": q[:, 1],
                 "body.qy": q[:, 2], "body.qz": q[:, 3], "body.t": rng.normal(size=N)})  # fmt: skip
    for k in range(1, 5):
        cols[f"motor_{k}.current"] = 10.0 + rng.normal(size=N)
    cols["motor_2.current"][[5, 17]] = np.nan
    cols["motor_2.current"][9], cols["motor_2.current"][11] = np.inf, -np.inf
    lat = 47.397742 + np.floor(t / 0.1) * 1e-7  # a fix every 100 ms
    cols.update({"sensors.gps_lat": lat, "sensors.gps_lon": 8.545594 + 0 * t,
                 "sensors.gps_alt": 488.0 + np.floor(t / 0.1)})  # fmt: skip
    names = list(cols)
    data = np.column_stack([t, *cols.values()])
    rec = RunRecord("r1", names, data, scenario="synthetic", step=DT, stop_time=t[-1],
                    steps_done=N - 1, status="ok")  # fmt: skip
    rec.summary_roles = {"reference": ["trajectory.x", "trajectory.y", "trajectory.z"],
                         "flown": ["body.x", "body.y", "body.z"],
                         "current": [f"motor_{k}.current" for k in range(1, 5)]}  # fmt: skip
    rec.components = {"trajectory": {"kind": "trajectory", "parameters": {}},
                      "body": {"kind": "multirotor_body", "parameters": {"layout": "quad_x"}},
                      "sensors": {"kind": "sensors", "parameters": {}}}  # fmt: skip
    rec.strings = {"trajectory.label": [(0, "climb"), (100, 'cruise, "fast"')]}
    rec.stats = {"fmu_log": {"body": [["warning", "logStatusWarning", "a warning"]]}}
    return rec


class JsonDecoders:
    """The decoders of JSON channels (the component topics): ``json.loads``."""

    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


def _read(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoders()])
        summary = reader.get_summary()
        out: dict[str, list] = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((message, decoded, schema, channel))
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        attach = {a.name: a.data for a in reader.iter_attachments()}
    return summary, out, meta, attach


def _picked(ns, times, period: float) -> np.ndarray:
    """The rows (of log times ``ns``) at ``times``, checked to be the first row and then one
    row at least ``period`` s after the previous pick, no later than the first row that is."""
    rows = np.searchsorted(ns, times)
    assert rows[0] == 0 and np.array_equal(ns[rows], times)
    for a, b in zip(rows[:-1], rows[1:], strict=True):
        assert ns[b] - ns[a] >= period * 1e9 - 1 and ns[b - 1] - ns[a] < period * 1e9 - 1
    assert ns[-1] - ns[rows[-1]] < period * 1e9 - 1  # none missed at the end
    return rows


def _same(a, b) -> bool:
    """Bitwise equal float64 arrays (NaN where NaN)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    nan = np.isnan(a)
    return bool(np.array_equal(nan, np.isnan(b))
                and np.array_equal(a[~nan].view(np.int64), b[~nan].view(np.int64)))  # fmt: skip


def test_every_value_and_message_of_a_run_read_back_bitwise(tmp_path):
    rec = _quad_record(tmp_path)
    path = write_mcap(rec, tmp_path / "run.mcap", block=64)
    summary, msgs, meta, attach = _read(path)
    t = rec.rows[:, 0]
    ns = log_times(t)
    # component topics: one JSON message per row, every column by name, t exactly
    for comp, key in (("trajectory", "t"), ("body", "t_"), ("motor_2", "t"), ("sensors", "t")):
        got = msgs[f"/{comp}"]
        assert len(got) == N and [m.log_time for m, *_ in got] == ns.tolist()
        docs = [d for _, d, _, _ in got]
        assert _same([d[key] for d in docs], t)
        for name in rec.columns:
            c, v = name.split(".", 1)
            if c == comp:
                vals = [math.nan if d[v] is None else d[v] for d in docs]
                assert _same(vals, rec.column(name)), name
    # the Foxglove topics carry the SDK's own schemas
    kinds = {"/tf": fm.FrameTransform, "/pose/truth": fm.PoseInFrame,
             "/pose/reference": fm.PoseInFrame, "/scene": fm.SceneUpdate,
             "/path": fm.SceneUpdate, "/gps": fm.LocationFix, "/log": fm.Log}  # fmt: skip
    for topic, kind in kinds.items():
        _, _, schema, channel = msgs[topic][0]
        sdk = kind.get_schema()
        assert (schema.name, schema.encoding, schema.data) == (sdk.name, sdk.encoding, sdk.data)
        assert channel.message_encoding == "protobuf"
    tf = [(m.log_time, d) for m, d, _, _ in msgs["/tf"]]
    rows = _picked(ns, [t for t, _ in tf], POSE_PERIOD)  # every 10 ms of simulation time
    frames = {(d.parent_frame_id, d.child_frame_id) for _, d in tf}
    assert frames == {("world", "body")}
    for axis in "xyz":
        assert _same([getattr(d.translation, axis) for _, d in tf],
                     rec.column(f"body.{axis}")[rows])  # fmt: skip
    for axis in "wxyz":
        assert _same([getattr(d.rotation, axis) for _, d in tf], rec.column(f"body.q{axis}")[rows])
    assert [d.timestamp.seconds * 10**9 + d.timestamp.nanos for _, d in tf] == ns[rows].tolist()
    ref = [d.pose for m, d, _, _ in msgs["/pose/reference"]]
    assert [m.log_time for m, *_ in msgs["/pose/reference"]] == ns[rows].tolist()
    assert _same([p.position.y for p in ref], rec.column("trajectory.y")[rows])
    psi = rec.column("trajectory.psi")[rows]
    assert _same([p.orientation.z for p in ref], np.sin(0.5 * psi))
    err = [d for _, d, _, _ in msgs["/tracking_error"]]
    e = np.column_stack([rec.column(f"body.{a}") - rec.column(f"trajectory.{a}") for a in "xyz"])
    e = e[rows]
    assert _same([d["norm"] for d in err], np.sqrt(np.sum(e**2, axis=1)))
    assert _same([d["z"] for d in err], e[:, 2]) and _same([d["t"] for d in err], t[rows])
    truth = [d.pose for _, d, _, _ in msgs["/pose/truth"]]
    assert _same([p.orientation.x for p in truth], rec.column("body.qx")[rows])
    # the scene every 20 ms of simulation time: the vehicle with four rotors
    scene = msgs["/scene"]
    _picked(ns, [m.log_time for m, *_ in scene], SCENE_PERIOD)
    entity = scene[0][1].entities[0]
    assert entity.frame_id == "body" and len(entity.cylinders) == 4
    assert len(entity.lines[0].points) == 8  # four arms, centre to rotor
    # the path: one piece per block, joined, covering every reference point
    pieces = [d.entities[0] for _, d, _, _ in msgs["/path"]]
    assert len(pieces) == math.ceil(N / 64) and len({e.id for e in pieces}) == len(pieces)
    xs = [p.x for e in pieces for p in e.lines[0].points]
    assert len(xs) == N + len(pieces) - 1 and _same(xs[:64], rec.column("trajectory.x")[:64])
    # GPS: one fix per change
    lat = rec.column("sensors.gps_lat")
    fixes = [d for _, d, _, _ in msgs["/gps"]]
    assert len(fixes) == 1 + int(np.count_nonzero(np.diff(lat)))
    assert fixes[-1].latitude == lat[-1] and fixes[-1].altitude == rec.column("sensors.gps_alt")[-1]
    # String signals, the log, run.json, the summary
    text = [json.loads(m.data) for m, *_ in msgs["/trajectory/text"]]
    assert text == [{"t": 0.0, "label": "climb"}, {"t": t[100], "label": 'cruise, "fast"'}]
    logs = [(d.level, d.name, d.message) for _, d, _, _ in msgs["/log"]]
    assert (fm.LogLevel.Warning.value, "body", "a warning") in logs
    assert logs[-1][2].startswith("run ended: ok")
    assert json.loads(meta["run.json"]["summary_roles"]) == rec.summary_roles
    assert json.loads(meta["cosim"]["columns"]) == rec.columns
    assert b"# Run r1" in attach["summary.md"]
    # and back as a run's rows
    columns, data, torn, back = read_mcap(path)
    assert columns == rec.columns and torn == 0 and back["run_id"] == "r1"
    assert _same(data, rec.rows)


def test_a_crane_is_drawn_with_rails_trolley_cable_and_payload(tmp_path):
    t = np.arange(60) * 0.01
    x, y = 0.5 * t, 0.4 * t
    a = 0.05 * np.sin(4.43 * t)
    cols = {"trajectory.x": x, "trajectory.y": y, "crane.x_rail": x, "crane.y_cart": y,
            "crane.payload_x": x + 0.5 * np.sin(a), "crane.payload_y": y,
            "crane.payload_z": -0.5 * np.cos(a)}  # fmt: skip
    rec = RunRecord("c", list(cols), np.column_stack([t, *cols.values()]), steps_done=59)
    rec.summary_roles = {"reference": ["trajectory.x", "trajectory.y"],
                         "flown": ["crane.x_rail", "crane.y_cart"]}  # fmt: skip
    rec.components = {"crane": {"kind": "crane", "parameters": {"length0": 0.5}}}
    _, msgs, _, _ = _read(write_mcap(rec, tmp_path / "crane.mcap"))
    tf = [d for _, d, _, _ in msgs["/tf"]]
    assert tf[0].child_frame_id == "trolley" and _same([d.translation.x for d in tf], x)  # 100 Hz
    message, update, _, _ = msgs["/scene"][-1]
    entity = update.entities[0]
    assert entity.id == "crane" and entity.frame_id == "world"
    k = int(np.searchsorted(log_times(t), message.log_time))
    h = 0.5 + 0.2  # the cable's length and the margin above the ground
    top, end = entity.lines[2].points  # the cable: trolley to payload
    assert (top.x, top.y, top.z) == (x[k], y[k], h)
    assert (end.x, end.y, end.z) == (cols["crane.payload_x"][k], y[k],
                                     h + cols["crane.payload_z"][k])  # fmt: skip
    assert len(entity.spheres) == 1 and len(entity.cubes) == 1


def test_events_and_faults_are_log_entries_at_their_times(tmp_path):
    from cosim.viewers.mcapfile import write_sources
    from cosim.viewers.sources import Source

    t = np.arange(10) * 0.1
    meta = {"run_id": "e", "status": "failed", "error": "motor_2: doStep failed",
            "failed_component": "motor_2",
            "events": [{"time": 0.3, "event": "gust", "what": "body.wind_x = 3"}]}  # fmt: skip
    write_sources([Source(["a.x"], np.column_stack([t, t]), meta)], tmp_path / "e.mcap")
    _, msgs, _, _ = _read(tmp_path / "e.mcap")
    logs = [(m.log_time, d.level, d.name, d.message) for m, d, _, _ in msgs["/log"]]
    assert (300_000_000, fm.LogLevel.Info.value, "event", "event gust: body.wind_x = 3") in logs
    assert logs[-1] == (900_000_000, fm.LogLevel.Error.value, "motor_2",
                        "run ended: failed at t = 0.9 s: motor_2: doStep failed")  # fmt: skip


def test_missing_extra_is_one_line():
    with pytest.raises(MissingExtra, match=r"^no_such_pkg is not installed: install "
                       r"cosim-smooth\[mcap\] for this$"):  # fmt: skip
        need("cosim_no_such_module", "no_such_pkg")


def _export(*argv) -> int:
    args = build_parser("export").parse_args(["export", "mcap", *map(str, argv)])
    return run_command(args)


def test_export_bad_input_is_one_line_each(tmp_path, capsys):
    assert _export(tmp_path) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a run folder" in err
    rec = _quad_record(tmp_path)
    from cosim.results import write_run

    write_run(rec, tmp_path / "run", plots=False)
    assert _export(tmp_path / "run", "--topics", "/nothing*") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "matches none of the topics (/trajectory," in err
    assert not (tmp_path / "run" / "export.mcap").exists()
    for args, said in (((tmp_path / "gone",), "gone: no such folder"),
                       ((tmp_path / "run", "-o", tmp_path / "gone" / "x.mcap"),
                        f"-o {tmp_path / 'gone' / 'x.mcap'}: no such folder")):  # fmt: skip
        assert _export(*map(str, args)) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and said in err, err
    assert _export(tmp_path / "run", "--topics", "/motor_*", "--topics", "/tf") == 0
    summary, msgs, _, _ = _read(tmp_path / "run" / "export.mcap")
    assert sorted(msgs) == ["/motor_1", "/motor_2", "/motor_3", "/motor_4", "/tf"]


def _flight_folder(folder):
    from flightstack.record import CSV_COLUMNS, FORMAT

    folder.mkdir(parents=True)
    runs = []
    for label in ("pvay", "p"):
        rows = np.full((40, len(CSV_COLUMNS)), 0.0)
        rows[:, 0] = np.arange(40) * 0.02
        for j, name in enumerate(CSV_COLUMNS):
            if name != "t":
                rows[:, j] = np.sin(rows[:, 0] + j)
        path = folder / f"telemetry_{label}.csv"
        np.savetxt(path, rows, fmt="%.17g", delimiter=",", header=",".join(CSV_COLUMNS),
                   comments="")  # fmt: skip
        runs.append({"label": label, "mode": label, "file": path.name, "status": "done"})
    (folder / "flight.json").write_text(json.dumps({"format": FORMAT, "status": "completed",
                                                    "mission": "cube", "runs": runs}))  # fmt: skip
    return CSV_COLUMNS


def test_export_of_a_flight_folder_has_reference_estimate_and_truth(tmp_path):
    folder = tmp_path / "flight"
    CSV_COLUMNS = _flight_folder(folder)
    assert _export(folder, "-o", tmp_path / "f.mcap") == 0
    _, msgs, _, _ = _read(tmp_path / "f.mcap")
    est = [d.pose.position.x for _, d, _, _ in msgs["/pose/estimate"]]
    x_est = CSV_COLUMNS.index("x_est")
    want = np.sin(np.arange(40) * 0.02 + x_est)
    assert len(est) == 80 and _same(est[:40], want) and _same(est[40:], want)
    ref = msgs["/reference"]
    times = [m.log_time for m, *_ in ref]
    assert times == sorted(times) and times[40] == log_times([0.78 + 1.0])[0]  # 1 s apart
    assert {"/setpoint", "/estimate", "/tracking", "/pose/truth", "/pose/reference"} <= set(msgs)
    notes = [d.message for _, d, _, _ in msgs["/log"]]
    assert any(n.startswith("run p (p, done): 40 ticks") for n in notes)


def test_export_of_a_hil_folder_has_the_cosimulation_and_the_flight(tmp_path):
    from cosim.results import write_run

    folder = tmp_path / "hil"
    write_run(_quad_record(tmp_path), folder / "cosim", plots=False)
    _flight_folder(folder / "flight")
    (folder / "hil.json").write_text("{}")
    assert _export(folder) == 0
    _, msgs, _, _ = _read(folder / "export.mcap")
    assert {"/body", "/tf", "/flight/pose/estimate", "/flight/estimate", "/flight/log"} <= set(msgs)
    frames = {d.child_frame_id for _, d, _, _ in msgs["/flight/tf"]}
    assert frames == {"flight/body"} and len(msgs["/body"]) == N


def test_export_of_a_sweep_keeps_each_case_under_its_prefix(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder = tmp_path / "sweep"
    (folder / "signals").mkdir(parents=True)
    (folder / "sweep.json").write_text(json.dumps({"sweep_id": "s1", "scenario": "quad_cube"}))
    for case in (0, 1):
        t = np.arange(5) * 0.01
        pq.write_table(pa.table({"time": t, "body.x": t * (case + 1)}),
                       folder / "signals" / f"case-{case}.parquet")  # fmt: skip
    assert _export(folder) == 0
    _, msgs, _, _ = _read(folder / "export.mcap")
    assert _same([d["x"] for _, d, _, _ in msgs["/case-1/body"]], np.arange(5) * 0.02)
    assert "/case-0/body" in msgs and "/case-0/log" in msgs


@pytest.fixture
def loop_runs(fixture_fmus, tmp_path):  # noqa: F811
    sc = loop_scenario(fixture_fmus, tmp_path, stop=2.5)
    outs = {}
    for fmt in ("csv", "mcap"):
        outs[fmt] = tmp_path / fmt
        run = subprocess.run(_cosim("run", str(sc.path), "--format", fmt, "--out", str(outs[fmt]),
                                    "--no-progress", "--no-plots"),
                             env=_env(), capture_output=True, text=True, timeout=300)  # fmt: skip
        assert run.returncode == 0, run.stderr
    return outs


def test_cosim_run_mcap_is_the_csv_run_bit_for_bit(loop_runs):
    mc = loop_runs["mcap"]
    assert not (mc / "results.csv").exists()
    assert json.loads((mc / "run.json").read_text())["results"] == MCAP_NAME
    a, b = load_run(loop_runs["csv"]), load_run(mc)
    assert a.columns == b.columns and a.status == b.status == "ok" and b.torn_lines == 0
    assert _same(a.rows, b.rows)
    summary, msgs, meta, attach = _read(mc / MCAP_NAME)
    assert summary.statistics.message_count == sum(len(v) for v in msgs.values())
    assert json.loads(meta["run.json"]["status"]) == "ok" and "summary.md" in attach
    assert "loop.toml" in attach


@pytest.mark.parametrize("kill", ["run", "group"])
def test_a_killed_mcap_run_leaves_its_prefix_readable(fixture_fmus, tmp_path, kill):  # noqa: F811
    """SIGKILL of the run's process: its writer process ends the file (summary section and
    all); of the whole process group: the file is cut, its complete chunks are read."""
    sc = loop_scenario(fixture_fmus, tmp_path, stop=1000.0, step=0.001)
    out, ready = tmp_path / "run", tmp_path / "stepping"
    # paced at 20 x real time: the million steps take at least 50 s, so the run is still going
    # when the first rows are read, however busy the machine (unpaced, a loaded reader saw
    # the run end first)
    proc = subprocess.Popen(_cosim("run", str(sc.path), "--format", "mcap", "--out", str(out),
                                   "--no-progress", "--no-plots", "--publish-every", "0",
                                   "--real-time", "20", "--ready-file", str(ready)),
                            env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)  # fmt: skip
    seen = {}

    def rows_on_disk() -> bool:
        mcap = out / MCAP_NAME
        if not mcap.is_file() or not mcap.stat().st_size:
            return False  # the writer process is starting (open does not wait for it)
        seen["rec"] = load_run(out)
        return len(seen["rec"].rows) >= 1001

    try:
        wait_for(lambda: ready.exists() or proc.poll() is not None, 180, "the first step")
        assert proc.poll() is None, proc.stderr.read()
        wait_for(rows_on_disk, 300, "a flush after row 0 on disk")
        live = seen["rec"]
        assert live.status == "running" and live.torn_lines == 1  # no summary section yet
        if kill == "group":
            os.killpg(proc.pid, signal.SIGKILL)
        else:
            proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    if kill == "run":  # the writer process sees its pipe close and ends the file
        wait_for(lambda: load_run(out).torn_lines == 0, 120, "the file ended")
    dead = load_run(out)
    assert dead.torn_lines == (1 if kill == "group" else 0) and len(dead.rows) >= len(live.rows)
    assert _same(dead.rows[: len(live.rows)], live.rows)
    assert _same(dead.rows[:, 0], np.arange(len(dead.rows)) * sc.step)
    assert dead.status == "running"
    assert run_status(dead).startswith("incomplete (process ended at t = ")


def test_the_shipped_layouts_are_the_sdks_and_name_topics_a_run_has():
    import foxglove

    from cosim.viewers.channels import FoxgloveChannels
    from cosim.viewers.content import infer_meta
    from cosim.viewers.layout import layout_text, layouts

    root = Path(__file__).resolve().parent.parent / "docs" / "foxglove"
    quad = ["trajectory.x", "trajectory.y", "trajectory.z", "trajectory.psi",
            *(f"body.{v}" for v in BODY_VARS),
            *(f"motor_{k}.{v}" for k in range(1, 7) for v in ("omega", "current"))]  # fmt: skip
    crane = ["trajectory.x", "trajectory.y", "trajectory.z", "trajectory.psi",
             *(f"crane.{v}" for v in ("x_rail", "y_cart", "theta", "alpha", "beta"))]  # fmt: skip
    for name, layout in layouts().items():
        text = (root / f"{name}.json").read_text()
        assert text == layout_text(layout), f"docs/foxglove/{name}.json: regenerate it"
        cols = crane if name == "crane" else quad
        ch = FoxgloveChannels(foxglove.Context(), cols, infer_meta(cols))
        have = set(ch.all_topics())
        doc = json.loads(text)
        paths = re.findall(r'"value": "(/[^".]+)\.', json.dumps(doc))
        assert paths and set(paths) <= have, set(paths) - have
        for topic in re.findall(r'"(/pose/[a-z]+|/scene|/path)": \{', json.dumps(doc)):
            assert topic in have or topic == "/pose/estimate"  # a flight's


def test_a_writer_that_cannot_write_is_one_failure_naming_the_file(tmp_path):
    from cosim.runfolder import WriteFailure
    from cosim.viewers.mcapfile import McapStream

    path = tmp_path / "missing" / "results.mcap"  # its folder does not exist
    stream = McapStream(path, fsync=False)
    with pytest.raises(WriteFailure) as err:
        stream.open("time,a.x", np.zeros((1, 2)))
    line = str(err.value)
    assert line.startswith(f"cannot write {path}: ") and "\n" not in line
    assert stream.child is None and not path.exists()


def test_the_c_message_formatter_and_the_python_one_read_back_the_same_doubles(
    tmp_path, monkeypatch
):
    """The component messages made in C (cosim.runfolder.format_json) and, without it, in
    Python read back to the same float64 values, bit for bit: random bit patterns (NaN,
    infinities, subnormals), both zeros, the largest and smallest doubles."""
    import cosim.viewers.channels as channels
    from cosim.runfolder import JsonProgram, format_json

    rng = np.random.default_rng(3)
    n = 400
    vals = rng.integers(0, 2**63, size=(n, 3), dtype=np.uint64).view(np.float64)
    vals[:8, 0] = [0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, -1.7976931348623157e308, 1e16]
    data = np.column_stack([np.arange(n) * 0.001, vals])
    names = ["a.x", "a.y", "b.z"]
    # the formatter alone: each line a message, each value back exactly
    prog = JsonProgram([[("t", 0), ("x", 1), ("y", 2)], [("t", 0), ("z", 3)]])
    text = format_json(data, prog)
    if text is None:
        pytest.skip("cosim._rowformat is not built (the Python formatter is the only one)")
    lines = bytes(text).split(b"\n")
    assert lines[-1] == b"" and len(lines) == 2 * n + 1
    docs = [json.loads(line) for line in lines[:-1]]
    back = np.array([[math.nan if v is None else v for v in d.values()] for d in docs[0::2]])
    assert _same(back, data[:, :3]) and _same([d["z"] for d in docs[1::2]], data[:, 3])
    assert math.copysign(1.0, docs[2]["x"]) == -1.0  # -0.0 keeps its sign (a float, not 0)
    # a run's file, C against Python
    rec = RunRecord("r", names, data, scenario="synthetic", step=0.001, steps_done=n - 1,
                    status="ok")  # fmt: skip
    _, c_rows, _, _ = read_mcap(write_mcap(rec, tmp_path / "c.mcap", block=97))
    monkeypatch.setattr(channels, "format_json", lambda block, program: None)
    _, py_rows, _, _ = read_mcap(write_mcap(rec, tmp_path / "py.mcap", block=97))
    assert _same(c_rows, data) and _same(py_rows, data)


def test_a_stream_never_opened_leaves_no_writer_process_nor_file(tmp_path):
    """The writer process starts with the stream (its imports overlap the FMUs' loading): a
    stream closed, or dropped, before ``open`` ends it without a file."""
    import gc

    from cosim.viewers.mcapfile import McapStream

    closed = McapStream(tmp_path / "a.mcap", fsync=False)
    child = closed.child
    assert child is not None and child.poll() is None
    closed.close()
    assert child.wait(timeout=60) == 0 and closed.child is None
    dropped = McapStream(tmp_path / "b.mcap", fsync=False)
    child = dropped.child
    del dropped
    gc.collect()
    assert child.wait(timeout=60) == 0
    assert not (tmp_path / "a.mcap").exists() and not (tmp_path / "b.mcap").exists()


def test_the_scene_and_pose_picks_follow_the_rule_row_by_row():
    """``scene_rows`` (bisection over a run's ordered times) picks the rows the rule picks
    row by row: a row whose time is at least the last pick's + period - 1e-12; the first row
    after -inf or NaN; also blocks that start after a previous pick, out-of-order times, NaN
    and repeated times."""
    from cosim.viewers.content import scene_rows

    def rule(times, last, period):
        picks = []
        for k, t in enumerate(times.tolist()):
            if not math.isfinite(last) or t >= last + period - 1e-12:
                picks.append(k)
                last = t
        return picks, last

    rng = np.random.default_rng(11)
    for case in range(600):
        n = int(rng.integers(0, 80))
        step = (0.001, 0.004, 0.0033, 0.01, 0.02)[case % 5]
        t = float(rng.integers(0, 3)) * 0.5 + np.arange(n) * step
        if case % 7 == 0:
            t = np.sort(rng.uniform(0.0, 1.0, n))
        if case % 11 == 0 and n > 3:
            t[2] = np.nan
        if case % 13 == 0 and n > 3:
            t = t[::-1].copy()
        if case % 17 == 0 and n > 3:
            t[1] = t[2]
        first = float(t[0]) if n and math.isfinite(t[0]) else 0.0
        last = (-math.inf, first - 0.005, math.nan, first)[case % 4]
        for period in (POSE_PERIOD, SCENE_PERIOD):
            picks, end = scene_rows(t, last, period)
            want, want_end = rule(t, last, period)
            assert picks.tolist() == want
            assert end == want_end or (math.isnan(end) and math.isnan(want_end))


def test_each_chunk_compression_reads_back_bitwise_and_the_error_topic_in_python_too(
    tmp_path, monkeypatch
):
    """The streamed file with uncompressed chunks (the benchmark's comparison: the writer
    process is told in its first frame), and ``lz4``: every value back bit for bit; the
    tracking error made without the C formatter reads back the same doubles; a compression
    that is not one is one line naming the parameter."""
    import cosim.viewers.channels as channels
    from cosim.results import csv_header
    from cosim.viewers.mcapfile import McapFile, McapStream

    rec = _quad_record(tmp_path)
    stream = McapStream(tmp_path / "none.mcap", fsync=False)
    stream.compression, stream.record = "none", rec
    stream.open(csv_header(rec.columns), rec.rows[:1])
    stream.hand(rec.rows[1:])
    stream.close()
    assert stream.failure is None
    with open(tmp_path / "none.mcap", "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert chunks and {c.compression for c in chunks} == {""}
    columns, rows, torn, _ = read_mcap(tmp_path / "none.mcap")
    assert columns == rec.columns and torn == 0 and _same(rows, rec.rows)
    f = McapFile(tmp_path / "lz4.mcap", rec.columns, rec.meta, compression="lz4")
    f.begin(rec.meta)
    f.rows(rec.rows, flush=True)
    f.close()
    assert _same(read_mcap(tmp_path / "lz4.mcap")[1], rec.rows)
    with pytest.raises(ValueError, match=r"^compression must be one of zstd, lz4, none, got 'x'$"):
        McapFile(tmp_path / "x.mcap", rec.columns, rec.meta, compression="x")
    # /tracking_error: C and Python
    c_err = [d for _, d, _, _ in _read(write_mcap(rec, tmp_path / "c.mcap"))[1]["/tracking_error"]]
    monkeypatch.setattr(channels, "format_json", lambda block, program: None)
    py = _read(write_mcap(rec, tmp_path / "py.mcap"))[1]["/tracking_error"]
    for key in ("t", "x", "y", "z", "norm"):
        assert _same([d[key] for d in c_err], [d[key] for _, d, _, _ in py]), key
    assert len(c_err) == len(py) > 10


def test_a_prestarted_writer_process_is_the_next_streams_and_one_left_ends_with_its_parent(
    tmp_path,
):
    """``prestart`` (``cosim run --format mcap``: before it loads the scenario) starts the
    writer process of the next stream: that stream takes it (the file's path in its first
    frame) and its file reads back bitwise; one that ended is not taken; one no stream takes
    ends when its parent does, leaving no file."""
    import sys

    from cosim.results import csv_header
    from cosim.viewers import mcapfile

    rec = _quad_record(tmp_path)
    mcapfile.prestart()
    spare = mcapfile._SPARE[0]
    mcapfile.prestart()  # one waits at most
    assert mcapfile._SPARE == [spare]
    stream = mcapfile.McapStream(tmp_path / "r.mcap", fsync=False)
    assert stream.child is spare and not mcapfile._SPARE
    stream.record = rec
    stream.open(csv_header(rec.columns), rec.rows[:1])
    stream.hand(rec.rows[1:])
    stream.close()
    assert stream.failure is None and spare.returncode == 0
    assert _same(read_mcap(tmp_path / "r.mcap")[1], rec.rows)
    mcapfile.prestart()  # one that ended before a stream took it is not taken
    dead = mcapfile._SPARE[0]
    dead.kill()
    dead.wait(timeout=60)
    other = mcapfile.McapStream(tmp_path / "o.mcap", fsync=False)
    assert other.child is not dead and other.child.poll() is None and not mcapfile._SPARE
    other.close()
    left = tmp_path / "left"
    left.mkdir()
    code = ("from cosim.viewers import mcapfile; mcapfile.prestart(); "
            "print(mcapfile._SPARE[0].pid, flush=True)")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True, cwd=left)  # fmt: skip
    pid = int(out.stdout.split()[0])

    def ended() -> bool:  # gone, or a zombie its new parent has not reaped yet
        try:
            return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
        except (FileNotFoundError, ProcessLookupError):
            return True

    wait_for(ended, timeout=60, what="the writer process left behind ends")
    assert list(left.iterdir()) == []
