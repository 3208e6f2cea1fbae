"""`cosim ctl`: a running co-simulation set, held, paused, resumed and stopped from outside over
the bus (cosim.run.control); under `cosim bus certs` only the `control` identity may do it.
The runs are paced to the wall clock so that they are still going when the commands come;
what is checked does not depend on the machine's load: each command's answer, the run's rows
and its record."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import wait_for
from multihost_helpers import router_cmd, wait_line

from cosim.bus import free_port
from cosim.buscerts import write_certs
from cosim.cli import main
from cosim.fmus.testmodels.build import build_test_fmu
from cosim.results import load_run
from cosim.spec import load_scenario
from cosim.spec.bus import ENV_CONFIG


@pytest.fixture
def ctl(monkeypatch, capsys):
    monkeypatch.setattr(sys, "_cosim_no_hard_exit", True, raising=False)

    def call(*args):
        capsys.readouterr()
        code = main(["ctl", *args])
        out = capsys.readouterr()
        return code, (out.out + out.err).strip()

    return call


def _scenario(tmp_path: Path) -> Path:
    ft = build_test_fmu("feedthrough", 2, tmp_path / "fmus")
    path = tmp_path / "live.toml"
    path.write_text(f"""
name = "live"
step = 0.01
stop_time = 600.0
connections = ["src.y -> f.float64_continuous_in"]
record = ["f.float64_continuous_out", "f.p_real_out"]
[components.src]
kind = "gain"
parameters = {{ offset = 1.0 }}
[components.f]
fmu = "{ft}"
""")
    return path


def _start(path: Path, run_id: str, out: Path, env: dict) -> subprocess.Popen:
    ready = out.with_name(out.name + ".ready")
    proc = subprocess.Popen([sys.executable, "-W", "ignore", "-m", "cosim.cli", "run", str(path),
                             "--real-time", "1", "--run-id", run_id, "--out", str(out),
                             "--no-progress", "--no-plots", "--ready-file", str(ready)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    wait_for(lambda: ready.exists() or proc.poll() is not None, timeout=120,
             what="the run stepping")  # fmt: skip
    assert proc.poll() is None, proc.communicate()[1]
    return proc


def _end(proc: subprocess.Popen) -> str:
    try:
        return proc.communicate(timeout=60)[1]
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=30)


def _time(text: str) -> float:
    return float(text.split("t = ")[1].split(" s")[0])


def test_a_running_run_is_set_held_paused_resumed_and_stopped(tmp_path, ctl):
    path = _scenario(tmp_path)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    env = dict(os.environ, COSIM_ZENOH_MODE="peer", COSIM_ZENOH_CONNECT="",
               COSIM_ZENOH_LISTEN=endpoint)  # fmt: skip
    env.pop(ENV_CONFIG, None)
    out = tmp_path / "run"
    proc = _start(path, "live-1", out, env)
    try:
        bus = ("--connect", endpoint)
        code, text = ctl("live-1", "set", "f.p_real=4.5", *bus)
        assert code == 0 and text.startswith("applied at t = ") and "f.p_real = 4.5" in text
        t_set = _time(text)
        code, text = ctl("live-1", "override", "f.float64_continuous_in=7", "--for", "0.05",
                         *bus)  # fmt: skip
        assert code == 0 and "held at 7 for 0.05 s" in text, text
        t_held = _time(text)
        code, text = ctl("live-1", "set", "f.p_integer=3", *bus)
        assert code == 2 and "fixed parameter" in text, text
        code, paused = ctl("live-1", "pause", *bus)
        code2, resumed = ctl("live-1", "resume", *bus)
        assert code == code2 == 0
        # nothing stepped while paused: resume takes effect at the point pause did
        assert _time(paused) == _time(resumed), (paused, resumed)
        code, text = ctl("live-1", "stop", *bus)
        assert code == 0, text
    finally:
        err = _end(proc)
    assert proc.returncode == 0, err
    rec = load_run(out)
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "stopped-by-event" and "cosim ctl" in meta["error"]
    whats = [e["what"] for e in meta["events"] if e["event"] == "cosim ctl"]
    assert whats[:2] == ["f.p_real = 4.5", "f.float64_continuous_in held at 7 for 0.05 s"]
    assert whats[2:] == ["pause", "resume", "stop"]
    t, p, y = rec.rows[:, 0], rec.column("f.p_real_out"), rec.column("f.float64_continuous_out")
    after = t > t_set + 1e-9
    assert np.all(p[after] == 4.5) and np.all(p[1:][~after[1:]] == 1.5)
    held = (t > t_held + 1e-9) & (t <= t_held + 0.05 + 1e-9)
    # held for 5 steps of 0.01 s (fewer when the stop came first), the connection before/after
    assert np.all(y[held] == 7.0) and held.sum() == min(5, np.count_nonzero(t > t_held + 1e-9))
    assert np.all(y[1:][~held[1:]] == 1.0)


def test_under_certificates_only_the_control_identity_controls(tmp_path, ctl):
    """Behind the certificates' router (TLS, access control): the watch identity's command
    reaches no master (no answer: exit 5), the control identity's is applied."""
    path = _scenario(tmp_path)
    certs = tmp_path / "certs"
    write_certs(certs, load_scenario(path), router=f"127.0.0.1:{free_port()}",
                run_id="live-acl")  # fmt: skip
    log = tmp_path / "router.log"
    with open(log, "wb") as f:
        router = subprocess.Popen(router_cmd(certs / "router.json5"), stdout=f,
                                  stderr=subprocess.STDOUT)  # fmt: skip
    out = tmp_path / "run"
    try:
        wait_line(log, "listening on", router)
        env = {k: v for k, v in os.environ.items() if not k.startswith("COSIM_ZENOH_")}
        env[ENV_CONFIG] = str(certs / "master.json5")
        proc = _start(path, "live-acl", out, env)
        try:
            code, text = ctl("live-acl", "set", "f.p_real=2.5", "--zenoh-config",
                             str(certs / "watch.json5"), "--timeout", "2")  # fmt: skip
            assert code == 5 and "no master of run 'live-acl' answered" in text, text
            code, text = ctl("live-acl", "set", "f.p_real=2.5", "--zenoh-config",
                             str(certs / "control.json5"))  # fmt: skip
            assert code == 0 and "f.p_real = 2.5" in text, text
            code, text = ctl("live-acl", "stop", "--zenoh-config", str(certs / "control.json5"))
            assert code == 0, text
        finally:
            err = _end(proc)
        assert proc.returncode == 0, err
    finally:
        router.terminate()
        router.wait(timeout=30)
    whats = [e["what"] for e in json.loads((out / "run.json").read_text())["events"]]
    assert whats == ["f.p_real = 2.5", "stop"]


def test_a_run_that_is_not_there_is_one_line(ctl):
    code, text = ctl("nobody-here", "stop", "--connect", f"tcp/127.0.0.1:{free_port()}",
                     "--timeout", "0.5")  # fmt: skip
    assert code == 5 and len(text.splitlines()) == 1, text
