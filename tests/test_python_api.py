"""The Python API (docs/python.md): ``cosim.simulate`` returns what ``cosim run`` writes, bit
for bit; scenarios built in code equal the same scenarios read from TOML; bad input gives the
command line's one-line messages as exceptions; the examples run."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim.cli import main as cli
from cosim.fmus.testmodels.build import build_test_fmu
from cosim.results import load_run
from cosim.spec import ScenarioError, load_scenario, parse_scenario, shipped_scenarios
from cosim.spec.build import scenario, to_toml

ROOT = Path(__file__).resolve().parent.parent
#: every shipped scenario that runs without outside software (px4_cube waits for PX4)
LOCAL = sorted(n for n in shipped_scenarios() if n != "px4_cube")
#: the metrics of the wall clock, not of the simulation
CLOCK = {"wall_time_s", "macro_steps_per_s", "real_time_factor"}


@pytest.fixture
def in_process_cli(monkeypatch):
    """``cosim run`` called in this process: no hard exit, the signal handlers restored."""
    monkeypatch.setattr(sys, "_cosim_no_hard_exit", True, raising=False)
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield lambda *argv: cli(list(argv))
    for s, h in saved.items():
        signal.signal(s, h)


@pytest.mark.parametrize("name", LOCAL)
def test_simulate_equals_cosim_run_bitwise(name, in_process_cli, tmp_path, capsys):
    for backend in ("python", "native"):
        out = tmp_path / backend
        code = in_process_cli("run", name, "--stop-time", "0.2", "--backend", backend,
                              "--publish-every", "0", "--no-plots", "--no-progress",
                              "--out", str(out))  # fmt: skip
        assert code == 0, capsys.readouterr().err
        rec = load_run(out)
        r = cosim.simulate(name, stop_time=0.2, backend=backend)
        assert r.ok and r.status == "ok"
        assert r.record.columns == rec.columns
        np.testing.assert_array_equal(r.record.rows, rec.rows)
        # the same summary numbers (run.json's metrics) but those of the clock
        mine = {k: v for k, v in r.metrics.items() if k not in CLOCK}
        theirs = {k: v for k, v in rec.metrics.items() if k not in CLOCK}
        assert mine == theirs


def test_result_access_and_conversions(tmp_path):
    r = cosim.simulate("quad_cube", stop_time=0.05, set={"motor_*.R_e": 0.1})
    assert len(r) == 51 and r.time[0] == 0.0 and r.time[-1] == 0.05
    assert r.signals["body.z"] == "m" and r.signals["motor_1.omega"] == "rad/s"
    assert r.record.components["motor_3"]["parameters"]["R_e"] == 0.1  # the glob reached all
    np.testing.assert_array_equal(r["time"], r.time)
    a = r.to_numpy()
    assert a.dtype.names[0] == "time" and a.dtype.names[1:] == tuple(r.record.columns)
    np.testing.assert_array_equal(a["body.z"], r["body.z"])
    t = r.to_arrow()
    assert t.column_names[0] == "time" and t.schema.field("body.z").metadata == {b"unit": b"m"}
    np.testing.assert_array_equal(t.column("body.z").to_numpy(), r["body.z"])
    with pytest.raises(KeyError, match="no signal 'body.zz'"):
        r["body.zz"]  # noqa: B018
    folder = r.save(tmp_path / "run")
    back = load_run(folder)
    np.testing.assert_array_equal(back.rows, r.record.rows)
    assert json.loads((folder / "run.json").read_text())["status"] == "ok"
    fig = r.plot("body.z", "motor_1.omega")
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["body.z [m]", "motor_1.omega [rad/s]"]
    assert fig.axes[-1].get_xlabel() == "time [s]"
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_out_writes_the_run_folder_of_cosim_run(tmp_path):
    r = cosim.simulate("crane_smooth", stop_time=0.1, out=tmp_path / "o",
                       output_interval=0.01)  # fmt: skip
    rec = load_run(tmp_path / "o")
    assert r.out_dir == tmp_path / "o" and (tmp_path / "o" / "summary.md").exists()
    np.testing.assert_array_equal(rec.rows, r.record.rows[::10])  # every 10th step on disk


def test_a_scenario_built_in_code_equals_its_toml(tmp_path):
    sc = scenario(
        "loop", {"g1": {"kind": "gain", "parameters": {"k": 0.5, "offset": 1.0}},
                 "g2": {"kind": "gain", "parameters": {"k": -0.8}}},
        ["g1.y -> g2.u", ("g2.y", "g1.u", {"factor": 0.5})],
        step=0.1, stop_time=1.0, record=["g1.u"],
    )  # fmt: skip
    text = """
name = "loop"
step = 0.1
stop_time = 1.0
connections = ["g1.y -> g2.u", { connect = "g2.y -> g1.u", factor = 0.5 }]
record = ["g1.u"]
[components.g1]
kind = "gain"
parameters = { k = 0.5, offset = 1.0 }
[components.g2]
kind = "gain"
parameters = { k = -0.8 }
"""
    path = tmp_path / "loop.toml"
    path.write_text(text)
    from_file = load_scenario(path)
    strip = lambda s: [(str(c), c.factor, c.offset) for c in s.connections]  # noqa: E731
    assert strip(sc) == strip(from_file)
    assert [(c.name, c.kind, c.parameters) for c in sc.components] == [
        (c.name, c.kind, c.parameters) for c in from_file.components]  # fmt: skip
    assert (sc.step, sc.stop_time, sc.record) == (from_file.step, from_file.stop_time,
                                                   from_file.record)  # fmt: skip
    a, b = cosim.simulate(sc), cosim.simulate(from_file)
    np.testing.assert_array_equal(a.record.rows, b.record.rows)
    # and back to text: the file reader reads what to_toml writes
    again = parse_scenario(sc.to_toml(), tmp_path / "again.toml")
    assert strip(again) == strip(sc) and again.components[0].parameters == {"k": 0.5,
                                                                            "offset": 1.0}


@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_to_toml_round_trips_every_shipped_scenario(name):
    sc = load_scenario(name)
    back = parse_scenario(to_toml(sc), sc.path)

    def norm(s):
        return (s.name, s.step, s.start_time, s.stop_time, s.coupling, s.output, s.record,
                s.summary, s.plots, s.description, s.bus, s.output_interval, s.fmu_log,
                [(c.name, c.kind, c.fmu, c.parameters, c.interface, c.solver)
                 for c in s.components],
                [(str(c), c.factor, c.offset, c.suppress_unit_conversion)
                 for c in s.connections])  # fmt: skip

    assert norm(back) == norm(sc)


def test_bad_input_gives_the_command_lines_one_line(in_process_cli, capsys):
    with pytest.raises(ValueError) as info:
        cosim.simulate("quad_cube", set={"motor_1.R_ee": 0.1}, stop_time=0.01)
    assert str(info.value).startswith("set= motor_1.R_ee=0.1: unknown parameter motor_1.R_ee")
    # the command line names its flag, not the shipped file the user never edited
    assert in_process_cli("run", "quad_cube", "--set", "motor_1.R_ee=0.1", "--no-plots") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--set motor_1.R_ee=0.1: unknown parameter" in err[0], err
    assert "quad_cube.toml" not in err[0]
    with pytest.raises(ValueError, match=r"set= 'motor_9.R_e': no component 'motor_9'"):
        cosim.simulate("quad_cube", set={"motor_9.R_e": 1.0})
    with pytest.raises(ValueError, match=r"stop_time must be a finite number > 0 \(s\)"):
        cosim.simulate("quad_cube", stop_time=float("nan"))
    with pytest.raises(ValueError, match="backend must be one of"):
        cosim.simulate("quad_cube", backend="fast")
    with pytest.raises(ScenarioError, match=r"loop \(built in code\): unknown component 'g9'"):
        scenario("loop", {"g1": {"kind": "gain"}}, ["g1.y -> g9.u"])
    with pytest.raises(ScenarioError, match=r"components\['g1'\] must be a dict"):
        scenario("loop", {"g1": "gain"})


def test_a_run_that_ends_early_raises_with_its_partial_result(tmp_path):
    """The stair test model ends the run itself: a normal end, kept as an event. The logger
    test model fails its step at t >= fail_at: SimulationError with the rows done."""
    fmus = tmp_path / "fmus"
    stair = build_test_fmu("stair", 2, fmus)
    r = cosim.simulate(stair, stop_time=12.0, step=0.2)
    assert r.ok and r.status == "fmu-terminated"
    assert r.events and r.events[0][1] == "terminated" and r.time[-1] == pytest.approx(9.0)
    logger = build_test_fmu("logger", 2, fmus)
    sc = scenario("fails", {"src": {"kind": "gain", "parameters": {"offset": 1.0}},
                            "log": {"fmu": str(logger), "parameters": {"fail_at": 0.5}}},
                  ["src.y -> log.u"], stop_time=1.0, step=0.1, record=["log.y"])  # fmt: skip
    with pytest.raises(cosim.SimulationError) as info:
        cosim.simulate(sc)
    exc = info.value
    assert "log" in str(exc) and "fail_at" in str(exc) and "\n" not in str(exc)
    assert exc.status != "ok" and not exc.result.ok
    assert exc.result.time[-1] == pytest.approx(0.4)  # the last step that succeeded ended here
    np.testing.assert_array_equal(exc.result["log.y"][1:], 1.0)


def test_the_examples_run(tmp_path):
    """From the checkout (where the suite's built FMUs are), writing only into tmp_path."""
    env_out = tmp_path / "ex"
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "quickstart.py"), str(env_out)],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "tracking error" in p.stdout and (env_out / "body_z.png").exists()
    nb = json.loads((ROOT / "examples" / "quickstart.ipynb").read_text())
    code = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300, cwd=ROOT)  # fmt: skip
    assert p.returncode == 0, p.stderr


def test_set_takes_quoted_names_and_globs():
    from cosim.commands.run import parse_setting

    assert parse_setting("a.'m.x[1,2]'=3") == ("a", "m.x[1,2]", 3)
    assert parse_setting("b.'x=y'=2.5") == ("b", "x=y", 2.5)  # '=' inside the quotes
    assert parse_setting("motor_*.R_e=0.1") == ("motor_*", "R_e", 0.1)
    with pytest.raises(ValueError, match="--set takes COMPONENT.PARAMETER=VALUE"):
        parse_setting("nodot=1")
    sc = load_scenario("quad_cube").with_({"motor_[12].R_e": 0.2})
    assert [c.parameters.get("R_e") for c in sc.components if c.name.startswith("motor")][:3] \
        == [0.2, 0.2, load_scenario("quad_cube").component("motor_3").parameters.get("R_e")]


def test_nothing_is_built_in_the_current_folder(tmp_path):
    """An installed cosim run from any folder: the FMUs go to the user's cache (keyed by the
    version and the C sources), the results to ./out only; a read-only folder for them is
    one line."""
    import os

    from cosim import __version__, _csources

    work, cache = tmp_path / "work", tmp_path / "cache"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "COSIM_FMU_DIR"}
    env["COSIM_CACHE_DIR"] = str(cache)
    p = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "crane_smooth", "--stop-time",
                        "0.05", "--no-plots", "--no-progress", "--publish-every", "0"],
                       cwd=work, env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert sorted(x.name for x in work.iterdir()) == ["out"]
    built = cache / "built" / f"{__version__}-{_csources.digest()[:12]}"
    assert (built / "crane.fmu").is_file() and (built / "trajectory.fmu").is_file()
    # an FMU folder that cannot be made (under a file: refused for root too): one line, exit 2
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    env["COSIM_FMU_DIR"] = str(blocker / "fmus")
    p = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "crane_smooth", "--stop-time",
                        "0.05", "--no-plots", "--no-progress"],
                       cwd=work, env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert str(blocker) in lines[0], lines


def test_report_compares_two_runs_side_by_side(in_process_cli, tmp_path, capsys):
    a = cosim.simulate("crane_smooth", stop_time=0.5, out=tmp_path / "a", run_id="run-a")
    cosim.simulate("crane_smooth", stop_time=0.5, out=tmp_path / "b", run_id="run-b",
                   set={"crane.length0": 0.6})  # fmt: skip
    assert in_process_cli("report", str(tmp_path / "a"), str(tmp_path / "b")) == 1
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"A: {tmp_path / 'a'} (run run-a, crane_smooth")
    assert out[1].startswith(f"B: {tmp_path / 'b'} (run run-b")
    assert out[2].split() == ["metric", "A", "B", "B", "-", "A", "B", "/", "A"]
    swing = next(line for line in out if line.startswith("max_swing_deg [deg]"))
    x, y = a.metrics["max_swing_deg"], float(swing.split()[3])
    assert float(swing.split()[2]) == pytest.approx(x, rel=1e-5) and y != x
    assert out[-1].startswith("signals: ") and "columns differ" in out[-1]
    assert not any(line.startswith("  ") for line in out)  # the columns only with --signals
    assert in_process_cli("report", str(tmp_path / "a"), str(tmp_path / "a"), "--signals") == 0
    assert capsys.readouterr().out.splitlines()[-1] == "signals: identical (bitwise)"


def test_settings_take_booleans_numbers_and_text():
    from cosim.spec.build import with_settings

    sc = with_settings(load_scenario("quad_cube_gyro"), {"sensors.perfect": True,
                                                         "motor_*.R_e": 0.1})  # fmt: skip
    assert sc.component("sensors").parameters["perfect"] is True
    with pytest.raises(ValueError, match=r"a value is a number, a boolean or a string"):
        with_settings(sc, {"sensors.perfect": [1]})


def test_sweep_from_python_matches_single_runs(tmp_path):
    r = cosim.study("crane_smooth", vary={"crane.length0": (0.4, 0.6, 3)}, stop_time=1.0,
                    workers=1, out=tmp_path / "sweep")  # fmt: skip
    assert (r.status, r.cases, r.ok, r.failed) == ("ok", 3, 3, 0)
    t = r.table
    assert t.column("crane.length0").to_pylist() == [0.4, 0.5, 0.6]
    one = cosim.simulate("crane_smooth", stop_time=1.0, backend="native",
                         set={"crane.length0": 0.5})  # fmt: skip
    assert t.column("max_swing_deg").to_pylist()[1] == one.metrics["max_swing_deg"]
    with pytest.raises(ValueError, match="is not a sweep file nor a shipped sweep"):
        cosim.study("crane_smooth")
