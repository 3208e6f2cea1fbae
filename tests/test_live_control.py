"""`cosim ctl`: a running co-simulation set, held, paused, resumed and stopped from outside over
the bus (cosim.run.control). The run is paced to the wall clock so that it is still going when
the commands come; what is checked does not depend on the machine's load: each command's
answer, the run's rows and its record."""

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

from cosim.bus import free_port
from cosim.cli import main
from cosim.results import load_run
from fmus.testmodels.build import build_test_fmu


@pytest.fixture
def ctl(monkeypatch, capsys):
    monkeypatch.setattr(sys, "_cosim_no_hard_exit", True, raising=False)

    def call(*args):
        capsys.readouterr()
        code = main(["ctl", *args])
        out = capsys.readouterr()
        return code, (out.out + out.err).strip()

    return call


def test_a_running_run_is_set_held_paused_resumed_and_stopped(tmp_path, ctl):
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
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    env = dict(os.environ, COSIM_ZENOH_MODE="peer", COSIM_ZENOH_CONNECT="",
               COSIM_ZENOH_LISTEN=endpoint)  # fmt: skip
    ready, out = tmp_path / "ready", tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-W", "ignore", "-m", "cosim.cli", "run", str(path),
                             "--real-time", "1", "--run-id", "live-1", "--out", str(out),
                             "--no-progress", "--no-plots", "--ready-file", str(ready)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: ready.exists() or proc.poll() is not None, timeout=120,
                 what="the run stepping")  # fmt: skip
        assert proc.poll() is None, proc.communicate()[1]
        bus = ("--connect", endpoint)
        code, text = ctl("live-1", "set", "f.p_real=4.5", *bus)
        assert code == 0 and text.startswith("applied at t = ") and "f.p_real = 4.5" in text
        t_set = float(text.split("t = ")[1].split(" s")[0])
        code, text = ctl("live-1", "override", "f.float64_continuous_in=7", "--for", "0.05",
                         *bus)  # fmt: skip
        assert code == 0 and "held at 7 for 0.05 s" in text, text
        t_held = float(text.split("t = ")[1].split(" s")[0])
        code, text = ctl("live-1", "set", "f.p_integer=3", *bus)
        assert code == 2 and "fixed parameter" in text, text
        code, paused = ctl("live-1", "pause", *bus)
        code2, resumed = ctl("live-1", "resume", *bus)
        assert code == code2 == 0
        # nothing stepped while paused: resume takes effect at the point pause did
        assert paused.split(":")[0] == resumed.split(":")[0], (paused, resumed)
        code, text = ctl("live-1", "stop", *bus)
        assert code == 0, text
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    rec = load_run(out)
    meta = json.loads((Path(out) / "run.json").read_text())
    assert meta["status"] == "stopped-by-event" and "cosim ctl" in meta["error"]
    whats = [e["what"] for e in meta["events"] if e["event"] == "cosim ctl"]
    assert whats[:2] == ["f.p_real = 4.5", "f.float64_continuous_in held at 7 for 0.05 s"]
    assert whats[2:] == ["pause", "resume", "stop"]
    t, p, y = rec.rows[:, 0], rec.column("f.p_real_out"), rec.column("f.float64_continuous_out")
    after = t > t_set + 1e-9
    assert np.all(p[after] == 4.5) and np.all(p[1:][~after[1:]] == 1.5)
    held = (t > t_held + 1e-9) & (t <= t_held + 0.05 + 1e-9)
    assert np.all(y[held] == 7.0) and held.sum() == 5 and y[-1] == 1.0


def test_a_run_that_is_not_there_is_one_line(ctl):
    code, text = ctl("nobody-here", "stop", "--connect", f"tcp/127.0.0.1:{free_port()}",
                     "--timeout", "0.5")  # fmt: skip
    assert code in (5,) and len(text.splitlines()) == 1, text
