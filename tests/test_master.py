"""The local master: coupling schemes against their defining recurrences, faults, results."""

from __future__ import annotations

import csv
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from test_master_fixtures import fixture_fmus, loop_scenario_text  # noqa: F401

from cosim.fmi import resolve_fmus
from cosim.results import load_run, write_results
from cosim.run import LocalBackend, Master, run_local
from cosim.spec import load_scenario, parse_scenario

A, W, K_INT, Y0, K_FB = 2.0, 3.0, 0.5, 1.0, -1.0  # the fixture loop's parameters


def _scenario(fmus, tmp_path, **kw):
    text = loop_scenario_text(fmus["sine"].parent, tmp_path / "out", **kw)
    path = tmp_path / "loop.toml"
    path.write_text(text)
    return parse_scenario(text, path)


def reference_jacobi(n, h):
    """src -> amp (pass-through) -> integ -> fb, every connection one step late."""
    src, amp, integ, fb = 0.0, 0.0, Y0, 0.0
    rows = [(src, amp, integ)]
    for k in range(n):
        t = k * h
        src, amp, integ, fb = (
            A * math.sin(W * (t + h)),
            src,
            integ + K_INT * amp * h,
            fb + K_FB * integ * h,
        )
        rows.append((src, amp, integ))
    return np.array(rows)


def reference_gauss_seidel(n, h):
    """Same chain, each component sees its direct source's output of the same step."""
    src, amp, integ = 0.0, 0.0, Y0
    rows = [(src, amp, integ)]
    for k in range(n):
        t = k * h
        src = A * math.sin(W * (t + h))
        amp = src
        integ = integ + K_INT * amp * h
        rows.append((src, amp, integ))
    return np.array(rows)


@pytest.mark.parametrize("coupling", ["jacobi", "gauss-seidel"])
def test_coupling_schemes_follow_their_recurrences(fixture_fmus, tmp_path, coupling):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path, coupling=coupling)
    r = run_local(sc)
    assert r.ok, r.error
    assert r.columns == ["src.y", "amp.y", "integ.y"]
    ref = (reference_jacobi if coupling == "jacobi" else reference_gauss_seidel)(
        sc.n_steps, sc.step
    )
    np.testing.assert_allclose(r.data[:, 1:], ref, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(r.data[:, 0], np.arange(sc.n_steps + 1) * sc.step)


def test_delayed_connection_in_gauss_seidel_reads_the_previous_step(fixture_fmus, tmp_path):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path, coupling="gauss-seidel")
    text = sc.path.read_text().replace('"amp.y -> integ.u"', '"amp.y ~> integ.u"')
    sc = parse_scenario(text, sc.path)
    r = run_local(sc)
    h = sc.step
    src = A * np.sin(W * np.arange(sc.n_steps + 1) * h)
    amp = r.column("amp.y")
    np.testing.assert_allclose(amp, src, atol=1e-12)  # direct: same step
    integ = Y0 + K_INT * h * np.concatenate([[0.0], np.cumsum(amp[:-1])])  # delayed by one
    np.testing.assert_allclose(r.column("integ.y"), integ, atol=1e-12)


def test_zero_initial_inputs(fixture_fmus, tmp_path):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path)
    text = sc.path.read_text().replace("connections = [", 'record = ["fb.y"]\nconnections = [')
    sc = parse_scenario(text, sc.path)
    h = sc.step
    a = Master(sc, LocalBackend(sc, resolve_fmus(sc)), initial_inputs="outputs").run()
    b = Master(sc, LocalBackend(sc, resolve_fmus(sc)), initial_inputs="zero").run()
    # fb integrates integ.y (initially y0 = 1): one step later -h, or 0 with zero inputs
    assert a.column("fb.y")[1] == pytest.approx(K_FB * Y0 * h, abs=1e-15)
    assert b.column("fb.y")[1] == 0.0
    assert b.column("integ.y")[1] == Y0  # amp.y starts at 0 either way
    with pytest.raises(ValueError, match="initial_inputs"):
        Master(sc, LocalBackend(sc, resolve_fmus(sc)), initial_inputs="random").run()


def test_fmu_error_names_the_component_and_keeps_partial_results(fixture_fmus, tmp_path):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path, fail_at=0.5)
    r = run_local(sc)
    assert r.status == "failed"
    assert r.failed_component == "amp"
    assert "'amp'" in r.error and "t = 0.5" in r.error
    assert r.steps_done == 50 and len(r.data) == 51
    out = write_results(r, tmp_path / "partial")
    rd = load_run(out)
    assert rd.meta["status"] == "failed" and len(rd.data) == 51
    assert "failed" in (out / "summary.md").read_text()


def test_cli_fmu_error_exit_code_and_partial_results(fixture_fmus, tmp_path):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path, fail_at=0.3)
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "run", str(sc.path), "--out", str(out),
         "--no-progress", "--publish-every", "0"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 1
    assert "component 'amp'" in proc.stderr
    with open(out / "results.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][0] == "time" and len(rows) == 1 + 31


def test_hanging_fmu_is_named_within_the_timeout(fixture_fmus, tmp_path):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path, hang_at=0.2)
    out = tmp_path / "run"
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "run", str(sc.path), "--out", str(out),
         "--no-progress", "--publish-every", "0", "--step-timeout", "1.5"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    elapsed = time.monotonic() - t0
    assert proc.returncode == 3, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert "component 'amp'" in lines[0] and "within 1.5 s" in lines[0] and "t = 0.2" in lines[0]
    assert elapsed < 15
    rd = load_run(out)
    assert rd.meta["status"] == "stalled" and len(rd.data) == 21
    # an elapsed wall time (seconds since the start), not a clock reading
    assert 1.5 <= rd.meta["wall_time"] < elapsed


def test_default_scenario_runs_end_to_end_locally(tmp_path):
    out = tmp_path / "quad"
    proc = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "run", "--stop-time", "0.5", "--out", str(out),
         "--publish-every", "0", "--progress"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "quad_cube (local)" in proc.stderr  # the progress bar
    for name in ("results.csv", "summary.md", "trajectory.png", "rotor_speeds.png",
                 "currents.png"):  # fmt: skip
        assert (out / name).is_file(), name
    rd = load_run(out)
    assert rd.columns[:3] == ["trajectory.x", "trajectory.y", "trajectory.z"]
    assert len(rd.data) == 501
    m = rd.meta["metrics"]
    # the quad tracks the start of the cube mission closely and stays upright
    assert m["tracking_error_max_m"] < 0.05
    assert m["max_tilt_deg"] < 30
    assert m["electrical_energy_J"] > 0
    summary = (out / "summary.md").read_text()
    for words in ("tracking error RMS", "max tilt", "max rotor acceleration",
                  "electrical energy", "wall time", "real-time factor"):  # fmt: skip
        assert words in summary


def test_quad_hovers_in_place_with_a_zero_size_mission():
    sc = load_scenario("quad_cube").with_overrides(stop_time=0.3)
    comps = tuple(
        c
        if c.name != "trajectory"
        else type(c)(c.name, c.kind, c.fmu, {"mission": "", "distance_x": 0.0})
        for c in sc.components
    )
    from dataclasses import replace

    r = run_local(replace(sc, components=comps), publish_every=0)
    assert r.ok, r.error
    # hover start: the body stays at the origin (gravity balanced by four hover thrusts)
    for axis in ("x", "y", "z"):
        assert np.max(np.abs(r.column(f"body.{axis}"))) < 1e-3


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("distributed", [False, True])
def test_ctrl_c_stops_cleanly_with_partial_results(fixture_fmus, tmp_path, distributed, signum):  # noqa: F811
    import os

    from cosim.bus import free_port

    sc = _scenario(fixture_fmus, tmp_path, stop=400.0, step=0.001)
    out, ready = tmp_path / "run", tmp_path / "stepping"
    env = dict(
        os.environ, COSIM_ZENOH_LISTEN=f"tcp/127.0.0.1:{free_port()}", COSIM_ZENOH_CONNECT=""
    )
    cmd = [sys.executable, "-m", "cosim.cli", "run", str(sc.path), "--out", str(out),
           "--no-progress", "--no-plots", "--publish-every", "0",
           "--ready-file", str(ready)]  # fmt: skip
    if distributed:
        cmd.append("--distributed")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        wait_for_file(ready, proc, timeout=120)  # the run says it is stepping: no fixed sleep
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    name = signal.Signals(signum).name
    expected = {signal.SIGINT: (130, "interrupted"), signal.SIGTERM: (143, "terminated")}[signum]
    assert proc.returncode == expected[0], err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"{expected[1]} ({name}) at t = " in lines[0], lines
    assert "Ctrl-C" not in err
    rd = load_run(out)
    assert rd.meta["status"] == expected[1]
    assert 1 <= len(rd.data) < sc.n_steps
    assert ready.read_text().strip() == rd.meta["run_id"]
    if distributed:  # no node is left behind
        assert not any(
            f"--run-id\0{rd.meta['run_id']}".encode() in _cmdline(pid) for pid in _pids()
        )


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_start_up_leaves_one_clear_line(fixture_fmus, tmp_path, signum):  # noqa: F811
    """Distributed, no nodes: the master waits in its start-up; the signal comes once the
    master's run token is on the bus (an event, not a delay)."""
    import os

    from cosim.bus import BusConfig, control_key, free_port, open_session

    sc = _scenario(fixture_fmus, tmp_path)
    ep = f"tcp/127.0.0.1:{free_port()}"
    env = dict(os.environ, COSIM_ZENOH_LISTEN=ep, COSIM_ZENOH_CONNECT="", COSIM_ZENOH_MODE="peer")
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim.cli", "run", str(sc.path), "--distributed", "--no-spawn",
         "--run-id", "startup-signal", "--out", str(out), "--no-progress",
         "--startup-timeout", "300"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    probe = None
    try:
        deadline = time.monotonic() + 120
        token = control_key("startup-signal", "alive", "@master")
        while proc.poll() is None and time.monotonic() < deadline:
            if probe is None:
                probe = open_session(BusConfig(connect=(ep,)))
            if any(r.ok is not None for r in probe.liveliness().get(token, timeout=1.0)):
                break
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=30)
    finally:
        if probe is not None:
            probe.close()
        if proc.poll() is None:
            proc.kill()
    code, word = {signal.SIGINT: (130, "interrupted"), signal.SIGTERM: (143, "terminated")}[signum]
    assert proc.returncode == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert f"{word} ({signal.Signals(signum).name}) during start-up" in lines[0]
    assert not out.exists()


def wait_for_file(path, proc, timeout: float) -> None:
    """Until ``path`` exists (the child wrote it), failing if the child ends first."""
    deadline = time.monotonic() + timeout
    while not path.exists():
        if proc.poll() is not None:
            raise AssertionError(f"the run ended ({proc.returncode}) before stepping: "
                                 f"{proc.stderr.read()}")  # fmt: skip
        if time.monotonic() > deadline:
            raise AssertionError(f"{path} not written within {timeout} s")
        time.sleep(0.05)


def _pids():
    import os

    return [p for p in os.listdir("/proc") if p.isdigit()]


def _cmdline(pid) -> bytes:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read()
    except OSError:
        return b""


def test_full_cube_mission_locally(tmp_path):
    """The whole 34 s mission: the quad tracks the cube and comes back to the origin (about
    1.5 s: in the default suite)."""
    sc = load_scenario("quad_cube")
    r = run_local(sc, publish_every=0)
    assert r.ok, r.error
    out = write_results(r, tmp_path / "full")
    m = load_run(out).meta["metrics"]
    # the model-level tracking (no coupling delay) is below 1 mm; the Jacobi scheme adds three
    # 1 ms delays around the loop and the ESC lag is not fed forward: a few mm, bound 1 cm
    assert m["tracking_error_max_m"] < 0.01
    assert m["tracking_error_rms_m"] < 0.005
    assert m["final_error_m"] < 0.005
    assert np.max(r.column("trajectory.x")) == pytest.approx(64.0, abs=1e-6)
    for axis in ("x", "y", "z"):
        assert abs(r.column(f"body.{axis}")[-1]) < 0.05


def test_hexa_scenario_flies_a_short_leg():
    sc = load_scenario("hexa_cube").with_overrides(stop_time=0.3)
    r = run_local(sc, publish_every=0)
    assert r.ok, r.error
    assert [c for c in r.columns if c.endswith(".omega")] == [
        f"motor_{i}.omega" for i in range(1, 7)
    ]
    err = np.hypot(r.column("body.x") - r.column("trajectory.x"),
                   r.column("body.z") - r.column("trajectory.z"))  # fmt: skip
    assert np.max(err) < 0.01


BAD_PARAMETERS = [
    ("bldc_motor", "L_e = -1e-5", "L_e must be a finite number > 0"),
    ("bldc_motor", "L_e = nan", "L_e must be a finite number"),
    ("multirotor_body", "mass = -1.0", "mass must be a finite number > 0"),
]


@pytest.mark.parametrize("distributed", [False, True])
@pytest.mark.parametrize("kind, assignment, message", BAD_PARAMETERS)
def test_rejected_parameter_is_one_line_with_its_toml_line(
    tmp_path, kind, assignment, message, distributed
):
    """The model's own message, the component and the TOML line of that parameter, in one
    line, exit code 4; the same through a node (the reason travels over the bus)."""
    import os

    from cosim.bus import free_port

    scenario = tmp_path / "bad.toml"
    scenario.write_text(
        'name = "bad"\nstep = 0.001\nstop_time = 0.01\nconnections = []\n'
        f'[components.other]\nkind = "{kind}"\n'
        f'[components.motor]\nkind = "{kind}"\nparameters = {{ {assignment} }}\n'
    )
    cmd = [sys.executable, "-m", "cosim.cli", "run", str(scenario), "--no-progress",
           "--out", str(tmp_path / "out")] + ["--distributed"] * distributed  # fmt: skip
    ep = f"tcp/127.0.0.1:{free_port()}"
    env = dict(os.environ, COSIM_ZENOH_LISTEN=ep, COSIM_ZENOH_CONNECT="")
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=env)
    assert r.returncode == 4, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"cosim run: error: component 'motor' ({scenario}:9): ")
    assert message in lines[0] and "Traceback" not in r.stderr
    if distributed:  # the node said it in one line too, no traceback
        text = (tmp_path / "out" / "nodes" / "node-motor.log").read_text()
        assert "Traceback" not in text and message in text.strip().splitlines()[-1]
