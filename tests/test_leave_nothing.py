"""`cosim run` leaves nothing in the temporary folder, however it ends: each mode (python,
native, distributed) and each ending (done, an FMU error, a parameter the model rejects, a
stalled component, a killed node, SIGINT, SIGTERM, the master killed) run with TMPDIR set to an
empty folder, which is empty afterwards. The FMUs come from the extraction cache
(cosim.fmi.cache): a cold cache holds one entry per distinct FMU after a run, and a second run
extracts nothing."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import wait_for
from test_master_fixtures import fixture_fmus, loop_scenario  # noqa: F401

from cosim.bus import free_port
from cosim.fmi import cache
from cosim.fmi.catalogue import DEFAULT_FMU_DIR
from cosim.spec import shipped_scenarios

MODES = {"python": [], "native": ["--backend", "native"], "distributed": ["--distributed"]}


def _env(tmpdir: Path, **extra) -> dict[str, str]:
    tmpdir.mkdir(exist_ok=True)
    return dict(os.environ, TMPDIR=str(tmpdir), COSIM_ZENOH_MODE="peer", COSIM_ZENOH_CONNECT="",
                COSIM_ZENOH_LISTEN=f"tcp/127.0.0.1:{free_port()}", **extra)  # fmt: skip


def _cosim(*args) -> list[str]:
    return [sys.executable, "-m", "cosim.cli", "run", *args, "--no-progress",
            "--fmu-dir", DEFAULT_FMU_DIR]  # fmt: skip


def _left(tmpdir: Path) -> list[str]:
    return sorted(p.name for p in tmpdir.iterdir())


def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


def _children(parent: int) -> list[int]:
    kids = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/stat") as f:
                if int(f.read().rsplit(")", 1)[1].split()[1]) == parent:
                    kids.append(int(pid))
        except (OSError, ValueError, IndexError):
            continue
    return kids


def _bad_quad(tmp_path: Path) -> Path:
    """quad_cube with a parameter motor_1 rejects at initialisation (L_e = -1 H)."""
    text = shipped_scenarios()["quad_cube"].read_text()
    old = "parameters = { mode = 1, omega0 = 757.4823462631 }"
    assert old in text
    path = tmp_path / "bad_quad.toml"
    path.write_text(text.replace(old, old[:-2] + ", L_e = -1.0 }", 1))
    return path


@pytest.mark.parametrize("mode", list(MODES))
def test_a_complete_run_leaves_only_the_cache_and_a_second_run_extracts_nothing(mode, tmp_path):
    tmpdir, own_cache = tmp_path / "tmp", tmp_path / "tmp" / "cosim-cache"
    env = _env(tmpdir, COSIM_CACHE_DIR=str(own_cache))
    entries = []
    for i in range(2):
        run = subprocess.run(_cosim("--stop-time", "0.05", *MODES[mode], "--out",
                                    str(tmp_path / f"o{i}")),
                             env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
        assert run.returncode == 0, run.stderr
        assert (tmp_path / f"o{i}" / "trajectory.png").is_file()  # the plots drawn too
        assert _left(tmpdir) == ["cosim-cache"]
        folder = own_cache / "fmus"
        entries.append({p.name: p.stat().st_ino for p in folder.iterdir()
                        if not p.name.startswith(".")})  # fmt: skip
        assert sorted(p.name for p in folder.iterdir() if p.name.startswith(".")) == [".lock"]
    # one entry per distinct FMU file (four motors share one), the same folders the second time
    fmus = Path(DEFAULT_FMU_DIR)
    kinds = ("trajectory", "controller", "bldc_motor", "multirotor_body")
    assert set(entries[0]) == {cache.digest(fmus / f"{k}.fmu") for k in kinds}
    assert entries[1] == entries[0]


#: (mode, how the run ends)
ENDINGS = [
    (mode, ending)
    for ending in ("fmu-error", "bad-parameter", "stalled", "SIGINT", "SIGTERM", "master-killed")
    for mode in MODES
] + [("distributed", "node-killed")]


@pytest.mark.parametrize(("mode", "ending"), ENDINGS)
def test_every_ending_leaves_the_temporary_folder_empty(fixture_fmus, tmp_path, mode, ending):  # noqa: F811
    tmpdir = tmp_path / "tmp"
    env = _env(tmpdir)
    out, ready = tmp_path / "out", tmp_path / "stepping"
    flags = [*MODES[mode], "--out", str(out), "--no-plots", "--publish-every", "0"]
    if ending == "bad-parameter":
        run = subprocess.run(_cosim(str(_bad_quad(tmp_path)), "--stop-time", "0.05", *flags),
                             env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
        assert run.returncode == 4, run.stderr
        assert "L_e must be a finite number > 0" in run.stderr
    elif ending in ("fmu-error", "stalled"):
        faults = {"fail_at": 0.05} if ending == "fmu-error" else {"hang_at": 0.05}
        sc = loop_scenario(fixture_fmus, tmp_path, stop=1.0, **faults)
        run = subprocess.run(_cosim(str(sc.path), "--step-timeout", "1", *flags),
                             env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
        assert run.returncode == (1 if ending == "fmu-error" else 3), run.stderr
        assert "component 'amp'" in run.stderr
    else:
        sc = loop_scenario(fixture_fmus, tmp_path, stop=1000.0, step=0.001)
        proc = subprocess.Popen(_cosim(str(sc.path), "--ready-file", str(ready), *flags),
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                text=True)  # fmt: skip
        nodes: list[int] = []
        try:
            wait_for(lambda: ready.exists() or proc.poll() is not None, 180, "the first step")
            assert proc.poll() is None, proc.stderr.read()
            if mode == "distributed":
                nodes = _children(proc.pid)
                assert len(nodes) == len(sc.components), nodes
            if ending == "node-killed":
                os.kill(nodes[0], signal.SIGKILL)
                expected = 1
            elif ending == "master-killed":
                os.kill(proc.pid, signal.SIGKILL)
                expected = -signal.SIGKILL
            else:
                os.kill(proc.pid, getattr(signal, ending))
                expected = 130 if ending == "SIGINT" else 143
            _, err = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert proc.returncode == expected, err
        # the nodes end by themselves (stopped, or the master's liveliness token gone)
        wait_for(lambda: all(_gone(p) for p in nodes), 120, "the nodes to exit")
    assert (out / "results.csv").is_file() or ending == "bad-parameter"
    assert _left(tmpdir) == []


def test_a_killed_jsbsim_run_leaves_nothing(tmp_path):
    """JSBSim's model files come from the cache too (cosim.fmi.cache.stored): a run killed
    while the JSBSim body steps leaves no folder of them."""
    pytest.importorskip("jsbsim")
    tmpdir, ready, out = tmp_path / "tmp", tmp_path / "stepping", tmp_path / "out"
    proc = subprocess.Popen(_cosim("quad_cube_jsbsim", "--stop-time", "30", "--out", str(out),
                                   "--no-plots", "--ready-file", str(ready)),
                            env=_env(tmpdir), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        wait_for(lambda: ready.exists() or proc.poll() is not None, 300, "the first step")
        assert proc.poll() is None, proc.stderr.read()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert _left(tmpdir) == []


@pytest.mark.parametrize("command", [
    ["crane-table", "--multipliers", "4", "--dt", "0.004", "--workers", "2"],
    ["paper", "--only", "fmu", "table1", "--workers", "2"],
])  # fmt: skip
def test_the_paper_and_the_crane_table_leave_nothing(tmp_path, command):
    tmpdir = tmp_path / "tmp"
    if command[0] == "paper":
        command = [*command, "--out", str(tmp_path / "paper")]
    run = subprocess.run([sys.executable, "-m", "cosim.cli", *command, "--no-progress"],
                         env=_env(tmpdir), capture_output=True, text=True, timeout=600)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert _left(tmpdir) == []
