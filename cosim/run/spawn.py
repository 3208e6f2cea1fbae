"""Node processes: groups of components, spawning ``cosim node``, stopping them."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from cosim.runfolder import WriteFailure
from cosim.spec import Scenario


def auto_groups(sc: Scenario, cores: int | None = None) -> list[list[str]]:
    """One node per core left to the nodes (``cores - 1``, at least one, at most one per
    component), the components in scenario order split into groups of equal size: on a
    machine with few cores, fewer processes mean fewer wake-ups per lockstep step
    (docs/cosim.md, Speed)."""
    names = [c.name for c in sc.components]
    cores = cores or os.cpu_count() or 1
    n = max(1, min(len(names), cores - 1))
    size, extra = divmod(len(names), n)
    groups, start = [], 0
    for i in range(n):
        stop = start + size + (1 if i < extra else 0)
        groups.append(names[start:stop])
        start = stop
    return groups


def check_groups(sc: Scenario, groups) -> list[list[str]]:
    """Node groups (lists of component names, each component exactly once, or ``"auto"``:
    ``auto_groups``); default: one component per node."""
    names = [c.name for c in sc.components]
    if groups is None:
        return [[n] for n in names]
    if groups == "auto":
        return auto_groups(sc)
    groups = [list(g) for g in groups]
    flat = [n for g in groups for n in g]
    if sorted(flat) != sorted(names) or any(not g for g in groups):
        raise ValueError(
            f"node groups must place every component exactly once ({', '.join(names)}), "
            f"got {groups}"
        )
    return groups


def parse_groups(text: str) -> list[list[str]]:
    """``"trajectory,controller;motor_1,motor_2"`` -> ``[["trajectory", "controller"], ...]``."""
    return [[n.strip() for n in g.split(",") if n.strip()] for g in text.split(";") if g.strip()]


def log_path(log_dir: Path, group: list[str]) -> Path:
    return log_dir / f"node-{'+'.join(group)}.log"


def spawn_nodes(
    sc: Scenario,
    run_id: str,
    connect: tuple[str, ...],
    *,
    fmu_paths: dict[str, Path],
    bus_mode: str = "peer",
    log_dir: Path | None = None,
    low_latency: bool = False,
    groups: list[list[str]] | None = None,
    zenoh_config: str = "",
) -> tuple[dict[str, subprocess.Popen], dict[str, Path]]:
    """Start one ``cosim node`` process per component (or per group of components),
    connected to ``connect`` (with the master's zenoh config file ``zenoh_config``, if any),
    each given its FMU files (resolved once, by the master).
    Returns component name -> its process, and component name -> its log file. A log file
    that cannot be created is a ``WriteFailure`` naming it (the nodes started are ended)."""
    groups = check_groups(sc, groups)
    env = dict(os.environ)
    env["COSIM_ZENOH_MODE"] = bus_mode
    env["COSIM_ZENOH_CONNECT"] = ",".join(connect)
    env["COSIM_ZENOH_LISTEN"] = ""
    env["COSIM_ZENOH_LOWLATENCY"] = "1" if low_latency else "0"
    env["COSIM_ZENOH_CONFIG"] = zenoh_config
    procs: dict[str, subprocess.Popen] = {}
    logs: dict[str, Path] = {}
    try:
        _spawn_groups(sc, run_id, groups, fmu_paths, env, log_dir, procs, logs)
    except BaseException:
        kill_now(procs, list(procs))
        raise
    return procs, logs


def _spawn_groups(sc, run_id, groups, fmu_paths, env, log_dir, procs, logs) -> None:
    for group in groups:
        cmd = [
            sys.executable, "-m", "cosim.cli", "node",
            "--scenario", str(sc.path), "--component", ",".join(group),
            "--run-id", run_id,
            "--start-time", repr(sc.start_time), "--stop-time", repr(sc.stop_time),
            "--step", repr(sc.step), "--coupling", sc.coupling,
        ]  # fmt: skip
        for comp, var in sc.record:  # those of --record too (the file's are skipped there)
            cmd += ["--record", f"{comp}.{var}"]
        for name in group:
            cmd += ["--fmu", f"{name}={fmu_paths[name]}"]
        out = subprocess.DEVNULL
        if log_dir is not None:
            path = log_path(log_dir, group)
            try:
                log_dir.mkdir(parents=True, exist_ok=True)
                out = open(path, "wb")  # noqa: SIM115 - the child owns it
            except OSError as exc:
                raise WriteFailure(path, exc) from None
            logs.update(dict.fromkeys(group, path))
        proc = subprocess.Popen(
            cmd, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
        )
        if out is not subprocess.DEVNULL:
            out.close()
        for name in group:
            procs[name] = proc


def kill_now(procs: dict[str, subprocess.Popen], names) -> None:
    """End the processes hosting ``names`` at once (a stalled node cannot answer a stop)."""
    for name in names:
        p = procs.get(name)
        if p is not None and p.poll() is None:
            p.kill()


def stop_processes(procs: dict[str, subprocess.Popen], timeout: float = 2.0) -> None:
    """Wait (``timeout`` s in all) for the node processes to exit after ``stop``; terminate,
    then kill the stragglers."""
    unique = {id(p): p for p in procs.values()}.values()
    deadline = time.monotonic() + timeout
    for p in unique:
        try:
            p.wait(timeout=max(0.01, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + 0.5
    for p in unique:
        try:
            p.wait(timeout=max(0.01, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=1.0)


def last_log_line(path) -> str:
    """The last non-empty line of a node's log (its own one-line reason), or ''."""
    if path is None:
        return ""
    try:
        with open(path, "rb") as f:
            f.seek(0, 2)
            f.seek(max(0, f.tell() - 4096))
            lines = [ln.strip() for ln in f.read().decode(errors="replace").splitlines()]
    except OSError:
        return ""
    lines = [ln for ln in lines if ln]
    return lines[-1] if lines else ""
