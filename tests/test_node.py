"""Distributed mode: bit-identical to local mode; dead and stalled nodes are named in time."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from multihost_helpers import wait_line
from test_master import wait_for_file
from test_master_fixtures import fixture_fmus, loop_scenario_text  # noqa: F401

from cosim.bus import free_port
from cosim.fmi import resolve_fmus
from cosim.results import load_run
from cosim.run import StartupFailure, make_run_id, run_distributed, run_local
from cosim.run.spawn import spawn_nodes, stop_processes
from cosim.spec import parse_scenario


@pytest.fixture
def bus_env(monkeypatch):
    """An explicit loopback endpoint per test (no clash with other zenoh users)."""
    port = free_port()
    monkeypatch.setenv("COSIM_ZENOH_MODE", "peer")
    monkeypatch.setenv("COSIM_ZENOH_LISTEN", f"tcp/127.0.0.1:{port}")
    monkeypatch.delenv("COSIM_ZENOH_CONNECT", raising=False)
    return f"tcp/127.0.0.1:{port}"


def _scenario(fmus, tmp_path, **kw):
    text = loop_scenario_text(fmus["sine"].parent, tmp_path / "out", **kw)
    path = tmp_path / "loop.toml"
    path.write_text(text)
    return parse_scenario(text, path)


@pytest.mark.parametrize("coupling", ["jacobi", "gauss-seidel"])
def test_distributed_equals_local_bitwise(fixture_fmus, tmp_path, bus_env, coupling):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path, coupling=coupling, stop=0.5, step=0.005)
    local = run_local(sc)
    dist = run_distributed(sc, log_dir=tmp_path / "logs")
    assert dist.ok, dist.error
    assert dist.mode == "distributed"
    assert dist.columns == local.columns
    np.testing.assert_array_equal(dist.data, local.data)


@pytest.mark.parametrize("stop", ["0.2", pytest.param("34", id="whole-mission")])
def test_default_scenario_distributed_equals_local(tmp_path, bus_env, stop):
    out_l, out_d = tmp_path / "local", tmp_path / "dist"
    common = ["--stop-time", stop, "--no-progress", "--no-plots", "--publish-every", "0"]
    env = dict(os.environ)
    for args, out in ((["run"], out_l), (["run", "--distributed"], out_d)):
        proc = subprocess.run(
            [sys.executable, "-m", "cosim.cli", *args, "--out", str(out), *common],
            capture_output=True, text=True, timeout=600, env=env,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    a, b = load_run(out_l), load_run(out_d)
    assert b.meta["mode"] == "distributed"
    assert a.columns == b.columns and len(a.data) == round(float(stop) / 0.001) + 1
    np.testing.assert_array_equal(a.data, b.data)
    # the CSV files themselves are identical too
    assert (out_l / "results.csv").read_bytes() == (out_d / "results.csv").read_bytes()
    proc = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "report", str(out_l), str(out_d)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 0 and "identical (bitwise)" in proc.stdout


class _Stepping:
    """A row sink that says when the run has stepped ``after`` steps (the fault comes then)."""

    def __init__(self, after: int):
        self.after, self.event = after, threading.Event()

    def open(self, record):
        pass

    def rows(self, record, start, stop):
        if stop > self.after:
            self.event.set()

    def close(self, record):
        self.event.set()


def _run_with_fault(sc, tmp_path, bus_env, fault, victim="integ", step_timeout=2.0):
    """Start the nodes, run the master, hit ``victim`` with ``fault`` once the run is under
    way (after 200 steps: an event of the run, not a delay)."""
    run_id = make_run_id(sc.name)
    paths = resolve_fmus(sc)
    procs, _ = spawn_nodes(sc, run_id, (bus_env,), fmu_paths=paths, log_dir=tmp_path / "logs")
    stepping = _Stepping(200)
    hit = {}

    def strike():
        stepping.event.wait(120)
        hit["t"] = time.monotonic()
        os.kill(procs[victim].pid, fault)

    th = threading.Thread(target=strike, daemon=True)
    th.start()
    try:
        kw = {} if step_timeout is None else {"step_timeout": step_timeout}
        result = run_distributed(sc, paths, run_id=run_id, spawn=False, sinks=[stepping], **kw)
        returned = time.monotonic()
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
        stop_processes(procs, timeout=1.0)
    th.join()
    return result, returned - hit["t"]


def test_killed_node_is_named_quickly(fixture_fmus, tmp_path, bus_env):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path, stop=400.0, step=0.001)
    result, latency = _run_with_fault(sc, tmp_path, bus_env, signal.SIGKILL)
    assert result.status == "failed"
    assert result.failed_component == "integ"
    assert "'integ'" in result.error
    assert latency < 5.0
    assert 0 < result.steps_done < sc.n_steps
    assert len(result.data) == result.steps_done + 1
    assert not np.isnan(result.data).any()  # partial results are complete rows


def test_stalled_node_is_named_within_5_s_by_default(fixture_fmus, tmp_path, bus_env):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path, stop=400.0, step=0.001)
    result, latency = _run_with_fault(
        sc, tmp_path, bus_env, signal.SIGSTOP, victim="fb", step_timeout=None
    )
    assert result.status == "stalled"
    assert result.failed_component == "fb"
    assert "no answer" in result.error and "within 4 s" in result.error
    assert latency < 5.0


@pytest.mark.parametrize("fault, code, words", [
    (signal.SIGKILL, 1, "node died during step"),
    (signal.SIGSTOP, 3, "no answer to step"),
])  # fmt: skip
def test_cli_faulty_node_exit_code_and_partial_results(
    fixture_fmus,  # noqa: F811
    tmp_path,
    bus_env,
    fault,
    code,
    words,
):
    """A killed node (1) or a stalled one (3): one line naming it, the partial results, the
    stalled one named within 5 s after the step it missed."""
    sc = _scenario(fixture_fmus, tmp_path, stop=400.0, step=0.001)
    out, ready = tmp_path / "run", tmp_path / "stepping"
    master = subprocess.Popen(
        [sys.executable, "-m", "cosim.cli", "run", str(sc.path), "--distributed",
         "--out", str(out), "--no-progress", "--no-plots", "--publish-every", "0",
         "--ready-file", str(ready)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        victim = _wait_for_child(master.pid, "--component", "src", timeout=60)
        wait_for_file(ready, master, timeout=120)
        t_hit = time.monotonic()
        os.kill(victim, fault)
        _, err = master.communicate(timeout=30)
        latency = time.monotonic() - t_hit
    finally:
        if master.poll() is None:
            master.kill()
        try:
            os.kill(victim, signal.SIGKILL)
        except OSError:
            pass
    assert master.returncode == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "component 'src'" in lines[0] and words in lines[0], lines
    assert latency < 4.0 + 1.0 + 2.0  # the 4 s step timeout, one step, writing the results
    rd = load_run(out)
    assert rd.meta["status"] == ("failed" if code == 1 else "stalled")
    assert rd.meta["failed_component"] == "src"
    assert 1 <= len(rd.data) < sc.n_steps


def _wait_for_child(parent: int, flag: str, value: str, timeout: float) -> int:
    """pid of the child of ``parent`` whose command line has ``flag value``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for pid in os.listdir("/proc"):
            if not pid.isdigit():
                continue
            try:
                with open(f"/proc/{pid}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
                with open(f"/proc/{pid}/cmdline", "rb") as f:
                    args = f.read().split(b"\0")
            except OSError:
                continue
            if ppid == parent and flag.encode() in args:
                i = args.index(flag.encode())
                if args[i + 1] == value.encode():
                    return int(pid)
        time.sleep(0.1)
    raise AssertionError(f"no child with {flag} {value} within {timeout} s")


def test_missing_node_is_named_at_startup(fixture_fmus, tmp_path, bus_env):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path)
    t0 = time.monotonic()
    with pytest.raises(StartupFailure) as info:
        run_distributed(sc, spawn=False, startup_timeout=1.5)
    assert time.monotonic() - t0 < 5
    assert "not ready within 1.5 s" in str(info.value)
    for name in ("src", "amp", "integ", "fb"):
        assert name in str(info.value)


def test_node_refuses_unknown_component(fixture_fmus, tmp_path, bus_env):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "node", "--scenario", str(sc.path),
         "--component", "nobody", "--run-id", "r1"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2
    assert "component must be one of" in proc.stderr


def test_node_gives_up_without_a_master(fixture_fmus, tmp_path, bus_env):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "node", "--scenario", str(sc.path),
         "--component", "src", "--run-id", "lonely", "--wait-timeout", "1"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 1
    assert "no master for run lonely within 1 s" in proc.stderr


def test_fmu_error_inside_a_node_is_named(fixture_fmus, tmp_path, bus_env):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path, fail_at=0.3)
    t0 = time.monotonic()
    result = run_distributed(sc, log_dir=tmp_path / "logs")
    assert time.monotonic() - t0 < 30
    assert result.status == "failed"
    assert result.failed_component == "amp"
    assert "FMU error at t = 0.3 s" in result.error
    local = run_local(sc)
    assert local.failed_component == "amp"
    np.testing.assert_array_equal(result.data, local.data)  # the same partial rows


def test_nodes_stop_when_the_master_dies(fixture_fmus, tmp_path, bus_env):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path, stop=400.0, step=0.001)
    run_id = make_run_id(sc.name)
    paths = resolve_fmus(sc)
    procs, _ = spawn_nodes(sc, run_id, (bus_env,), fmu_paths=paths, log_dir=tmp_path / "logs")
    ready = tmp_path / "stepping"
    master = subprocess.Popen(
        [sys.executable, "-m", "cosim.cli", "run", str(sc.path), "--distributed", "--no-spawn",
         "--run-id", run_id, "--no-progress", "--publish-every", "0",
         "--out", str(tmp_path / "run"), "--ready-file", str(ready)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        wait_for_file(ready, master, timeout=120)
        assert master.poll() is None and all(p.poll() is None for p in procs.values())
        master.kill()
        t0 = time.monotonic()
        for p in procs.values():
            p.wait(timeout=10)
        assert time.monotonic() - t0 < 5.0
        assert all(p.returncode == 8 for p in procs.values())
        log = (tmp_path / "logs" / "node-integ.log").read_text()
        assert "the master went away" in log
    finally:
        if master.poll() is None:
            master.kill()
        stop_processes(procs, timeout=1.0)


@pytest.mark.parametrize("coupling", ["jacobi", "gauss-seidel"])
def test_grouped_nodes_equal_local_bitwise(fixture_fmus, tmp_path, bus_env, coupling):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path, coupling=coupling, stop=0.3, step=0.005)
    local = run_local(sc)
    groups = [["src", "integ"], ["amp", "fb"]]  # in Gauss-Seidel: different levels per node
    dist = run_distributed(sc, groups=groups, log_dir=tmp_path / "logs")
    assert dist.ok, dist.error
    np.testing.assert_array_equal(dist.data, local.data)
    assert (tmp_path / "logs" / "node-src+integ.log").is_file()
    with pytest.raises(ValueError, match="every component exactly once"):
        run_distributed(sc, groups=[["src", "amp"], ["integ"]])


def test_grouped_node_answers_once_per_level(fixture_fmus, tmp_path, bus_env):  # noqa: F811
    """A node hosting amp and integ (one Jacobi level) answers a step with one message keyed
    ``done/amp,integ`` that carries both outputs in that order, and a repeated step with the
    same bytes."""
    import queue

    from cosim.bus import control_key, open_session
    from cosim.run.lockstep import DONE_HEADER, STEP_HEADER, doubles
    from cosim.run.node import Node

    sc = _scenario(fixture_fmus, tmp_path)
    session = open_session(sc.bus.with_env())
    answers: queue.Queue = queue.Queue()
    sub = session.declare_subscriber(
        control_key("r-batch", "done", "*"),
        lambda s: answers.put((str(s.key_expr), s.payload.to_bytes())),
    )
    node = Node(sc, ["amp", "integ"], "r-batch", session=session)
    try:
        node._declare()
        # the node starts in Initialization Mode: the master's exit message, one answer each
        session.put(control_key("r-batch", "init"), json.dumps({"seq": 1, "exit": True}))
        inits = sorted(answers.get(timeout=30)[0] for _ in range(2))
        assert inits == [control_key("r-batch", "done", n) for n in ("amp", "integ")]
        h, u = 0.1, (9.0, 2.0, 4.0)  # the level's inputs: amp.u, integ.u, fb.u
        step = STEP_HEADER.pack(0, 0, 0.0, h) + doubles(3).pack(*u)
        session.put(control_key("r-batch", "step"), step)
        key, payload = answers.get(timeout=30)
        assert key == control_key("r-batch", "done", "amp,integ")
        assert DONE_HEADER.unpack_from(payload)[0] == 0
        assert len(payload) == DONE_HEADER.size + 2 * 8
        # amp: y = u; integ: y = y0 + k u h (k 0.5, y0 1)
        amp, integ = doubles(2).unpack_from(payload, DONE_HEADER.size)
        assert amp == u[0]
        assert integ == pytest.approx(1.0 + 0.5 * u[1] * h, rel=1e-15)
        session.put(control_key("r-batch", "step"), step)  # the master's resend
        assert answers.get(timeout=30) == (key, payload)
    finally:
        node.close()
        sub.undeclare()
        session.close()


def test_fmu_error_inside_a_grouped_node_is_named(fixture_fmus, tmp_path, bus_env):  # noqa: F811
    """amp fails after src stepped in the same answer: amp is named, the rows are local's."""
    sc = _scenario(fixture_fmus, tmp_path, fail_at=0.3)
    result = run_distributed(sc, groups=[["src", "amp"], ["integ", "fb"]])
    assert result.status == "failed"
    assert result.failed_component == "amp"
    assert "FMU error at t = 0.3 s" in result.error
    np.testing.assert_array_equal(result.data, run_local(sc).data)


def test_auto_groups_one_node_per_core_but_one(fixture_fmus, tmp_path, bus_env):  # noqa: F811
    from cosim.run.spawn import auto_groups

    sc = _scenario(fixture_fmus, tmp_path, stop=0.2, step=0.005)
    names = [c.name for c in sc.components]  # src, amp, integ, fb
    assert auto_groups(sc, cores=1) == auto_groups(sc, cores=2) == [names]
    assert auto_groups(sc, cores=3) == [names[:2], names[2:]]
    assert auto_groups(sc, cores=4) == [names[:2], [names[2]], [names[3]]]
    assert auto_groups(sc, cores=64) == [[n] for n in names]
    dist = run_distributed(sc, groups="auto", log_dir=tmp_path / "logs")
    assert dist.ok, dist.error
    np.testing.assert_array_equal(dist.data, run_local(sc).data)


def test_a_second_node_of_a_component_refuses_to_start(fixture_fmus, tmp_path, bus_env):  # noqa: F811
    """While a node of ``src`` serves run ``dup``, another one for ``src`` exits 4 at once,
    naming the first one's host and pid, and never joins the run."""
    import socket

    sc = _scenario(fixture_fmus, tmp_path)
    node = [sys.executable, "-m", "cosim.cli", "node", "--scenario", str(sc.path),
            "--component", "src", "--run-id", "dup", "--wait-timeout", "30"]  # fmt: skip
    env = dict(os.environ, COSIM_ZENOH_LISTEN="", COSIM_ZENOH_CONNECT=bus_env)
    log = tmp_path / "first.log"
    with open(log, "wb") as out:  # the first node listens where the second one connects
        first = subprocess.Popen(node, stdout=out, stderr=subprocess.STDOUT)
    try:
        wait_line(log, r"ready \(run dup", first)
        second = subprocess.run(node, capture_output=True, text=True, timeout=60, env=env)
        assert second.returncode == 4, second.stderr
        line = second.stderr.strip().splitlines()[-1]
        assert f"duplicate node for src on host {socket.gethostname()} (pid {first.pid})" in line
        assert first.poll() is None  # the first one goes on
    finally:
        first.kill()
        first.wait(timeout=10)


def test_malformed_and_stray_answers_are_ignored_not_blamed(
    fixture_fmus, tmp_path, bus_env, capfd  # noqa: F811
):
    """A 16-byte answer on amp's key and an error of a component the run does not have,
    put all through a run: ignored with one warning line each naming the key, the run as a
    local one."""
    from cosim.bus import control_key
    from cosim.run import RunSession
    from cosim.run.lockstep import DONE_HEADER

    sc = _scenario(fixture_fmus, tmp_path, stop=1.0, step=0.001)
    local = run_local(sc)
    run_id = "stray"
    done = threading.Event()
    with RunSession(sc) as s:
        session = s.bus()

        def stray():
            while not done.wait(0.002):
                session.put(control_key(run_id, "done", "amp"), DONE_HEADER.pack(3, 0.0))
                session.put(control_key(run_id, "error", "nosuch"), b"forged failure")

        t = threading.Thread(target=stray)
        t.start()
        try:
            dist = s.run(distributed=True, run_id=run_id, log_dir=tmp_path / "logs")
        finally:
            done.set()
            t.join()
    assert dist.ok, dist.error
    np.testing.assert_array_equal(dist.data, local.data)
    assert dist.stats["ignored_messages"] > 2
    err = capfd.readouterr().err
    warned = [ln for ln in err.splitlines() if "warning: ignored a message" in ln]
    assert len(warned) == 2, err
    assert f"on cosim/{run_id}/@ctl/done/amp: 16 bytes where an answer of amp has 24" in err
    assert "from an identity that is not amp" in err
    assert f"on cosim/{run_id}/@ctl/error/nosuch: an error of a component" in err
