"""Distributed co-simulation: one FMU per node process, stepped in lockstep over zenoh.

Control namespace of a run (``@ctl`` is a zenoh verbatim chunk: ``cosim/<run>/**`` never matches
it, so signal subscribers do not see control traffic):

==============================================  ==================================================
``cosim/<run>/@ctl/ready/<component>``          queryable of a node: JSON hello (inputs, outputs,
                                                initial output values, pid)
``cosim/<run>/@ctl/step``                       master -> nodes, one message per stepping level
``cosim/<run>/@ctl/done/<component>``           node -> master, the outputs after the step
``cosim/<run>/@ctl/error/<component>``          node -> master, UTF-8 text of an FMU error
``cosim/<run>/@ctl/stop``                       master -> nodes: free the FMU and exit
``cosim/<run>/@ctl/alive/<component>``          liveliness token of a node (``@master``: master)
==============================================  ==================================================

Step message: ``struct "<qidd"`` (step index k, level, t_k, h) followed by float64 inputs of
every component of that level, in level order, each in its scenario input order. Done message:
``"<qd"`` k and the node's doStep time (s, for the overhead statistics), followed by the
component's float64 outputs (``Scenario.exported_outputs``). All
little-endian. One message to all nodes per level and one answer per node per step carry every
exchanged value; the per-signal publications (``cosim.bus``) are decimated separately.

A node answers a repeated step index with its cached answer (the master resends a step when no
answer came within ``resend_after`` s, which covers a subscription not yet propagated). A dead
node is named as soon as its liveliness token disappears; a stalled one after ``step_timeout``.
"""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from time import perf_counter

import zenoh

from cosim.bus import MASTER_TOKEN, BusConfig, claim_run, control_key, open_session_with_endpoints
from cosim.master import (
    ComponentFailure,
    FmuComponent,
    Wiring,
    read_description,
    resolve_fmus,
    validate_with_fmus,
)
from cosim.scenario import Scenario, check_variables

STEP_HEADER = struct.Struct("<qidd")
DONE_HEADER = struct.Struct("<qd")


def _doubles(n: int) -> struct.Struct:
    return struct.Struct(f"<{n}d")


def bus_config_for(sc: Scenario) -> BusConfig:
    """The scenario's bus settings with the ``COSIM_ZENOH_*`` environment applied on top."""
    base = BusConfig(mode=sc.bus.mode, connect=sc.bus.connect, listen=sc.bus.listen)
    return BusConfig.from_env(base)


# --------------------------------------------------------------------------- node side
class _Hosted:
    """One component inside a node: its FMU, its slice of the step messages, its last answer."""

    def __init__(self, sc: Scenario, wiring: Wiring, name: str, fmu_path: Path):
        self.name = name
        self.index = wiring.names.index(name)
        spec = sc.component(name)
        md = read_description(fmu_path)
        check_variables(_only(sc, name), {name: md})
        self.inputs = wiring.inputs[self.index]
        self.outputs = wiring.outputs[self.index]
        variables = {v.name: v for v in md.modelVariables}
        for names, causality in ((self.inputs, "input"), (self.outputs, "output")):
            for n in names:
                v = variables.get(n)
                if v is None or v.causality != causality or v.type != "Real":
                    raise ValueError(f"{fmu_path}: {name} has no Real {causality} {n!r}")
        self.level = next(i for i, lv in enumerate(wiring.levels) if self.index in lv)
        offset = 0
        for j in wiring.levels[self.level]:
            if j == self.index:
                break
            offset += len(wiring.inputs[j])
        lo = STEP_HEADER.size + 8 * offset
        self.in_slice = slice(lo, lo + 8 * len(self.inputs))
        self.in_struct = _doubles(len(self.inputs))
        self.out_struct = _doubles(len(self.outputs))
        self.last_k = -1
        self.last_reply = b""
        self.done_pub = None
        self.fmu = FmuComponent(spec, fmu_path, self.inputs, self.outputs, 0.0, sc.stop_time, md)

    def hello(self) -> bytes:
        return json.dumps(
            {
                "component": self.name,
                "inputs": self.inputs,
                "outputs": self.outputs,
                "initial": self.fmu.outputs(),
                "pid": os.getpid(),
            }
        ).encode()


class Node:
    """Hosts one component of a scenario (or a few: ``component`` may be a list) and serves
    the master's lockstep commands. Each hosted component keeps its own keys, answers and
    liveliness token, so the master sees no difference; fewer processes mean fewer wake-ups
    per step on a machine with few cores."""

    def __init__(
        self,
        sc: Scenario,
        component: str | list[str],
        run_id: str,
        fmu_path: Path | None = None,
        *,
        fmu_dir: str | Path = "build/fmus",
        session: zenoh.Session | None = None,
        log=None,
    ):
        names = [c.name for c in sc.components]
        wanted = [component] if isinstance(component, str) else list(component)
        for c in wanted:
            if c not in names:
                raise ValueError(f"component must be one of {names}, got {c!r}")
        if not wanted or len(set(wanted)) != len(wanted):
            raise ValueError(f"components must be distinct and at least one, got {wanted}")
        if fmu_path is not None and len(wanted) != 1:
            raise ValueError("an explicit FMU file needs exactly one component")
        self.sc, self.run_id = sc, run_id
        self.name = ",".join(wanted)
        self.log = log or (lambda msg: print(f"cosim node {self.name}: {msg}", file=sys.stderr))
        self.wiring = Wiring.from_scenario(sc)
        paths = {}
        for c in wanted:
            spec = sc.component(c)
            if fmu_path is not None:
                paths[c] = Path(fmu_path)
            elif spec.fmu is not None:
                paths[c] = spec.fmu
            else:
                paths[c] = resolve_fmus(_only(sc, c), fmu_dir)[c]
        self.hosted: list[_Hosted] = []
        try:
            for c in wanted:
                self.hosted.append(_Hosted(sc, self.wiring, c, paths[c]))
        except BaseException:
            for h in self.hosted:
                h.fmu.close()
            raise
        self.stopped = threading.Event()
        self.exit_code = 0
        self.master_seen = threading.Event()
        self._own_session = session is None
        self.session = session or open_session_with_endpoints(bus_config_for(sc))[0]
        self._entities = []
        self._steps = 0  # step messages served (for the idle timeout)
        self._linger = 0.0

    # ---- protocol
    def _on_ready(self, hosted: _Hosted, query: zenoh.Query) -> None:
        self.master_seen.set()
        query.reply(query.key_expr, hosted.hello())

    def _on_step(self, sample: zenoh.Sample) -> None:
        if self.stopped.is_set():
            return
        data = sample.payload.to_bytes()
        k, level, t, h = STEP_HEADER.unpack_from(data)
        self._steps += 1
        for c in self.hosted:
            if c.level != level:
                continue
            if k == c.last_k:
                c.done_pub.put(c.last_reply)
                continue
            if k != c.last_k + 1:
                self._fail(c, f"step {k} received after step {c.last_k} (lost lockstep)")
                return
            u = c.in_struct.unpack(data[c.in_slice])
            t0 = perf_counter()
            try:
                y = c.fmu.step(t, h, u)
            except ComponentFailure as exc:
                self._fail(c, exc.reason)
                return
            compute = perf_counter() - t0
            c.last_k = k
            c.last_reply = DONE_HEADER.pack(k, compute) + c.out_struct.pack(*y)
            c.done_pub.put(c.last_reply)

    def _fail(self, hosted: _Hosted, reason: str) -> None:
        self.log(f"error: {hosted.name}: {reason}")
        try:
            self.session.put(control_key(self.run_id, "error", hosted.name), reason.encode())
        finally:
            self.exit_code = 1
            self._linger = 0.3  # let the error reach the master before the token goes
            self.stopped.set()

    def _on_stop(self, sample: zenoh.Sample) -> None:
        self.stopped.set()

    def _on_master_alive(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self.master_seen.set()
        elif sample.kind == zenoh.SampleKind.DELETE and not self.stopped.is_set():
            self.log("error: the master went away; stopping")
            self.exit_code = 1
            self.stopped.set()

    def serve(self, wait_timeout: float = 120.0, idle_timeout: float = 60.0) -> int:
        """Serve until stopped; gives up after ``wait_timeout`` s without a master or
        ``idle_timeout`` s without a step once running. Returns the exit code."""
        s, run = self.session, self.run_id
        for c in self.hosted:
            c.done_pub = s.declare_publisher(
                control_key(run, "done", c.name),
                congestion_control=zenoh.CongestionControl.BLOCK,
                express=True,
            )
            self._entities.append(c.done_pub)
        self._entities += [
            s.declare_subscriber(control_key(run, "step"), self._on_step),
            s.declare_subscriber(control_key(run, "stop"), self._on_stop),
            s.liveliness().declare_subscriber(
                control_key(run, "alive", MASTER_TOKEN), self._on_master_alive, history=True
            ),
        ]
        for c in self.hosted:
            self._entities.append(
                s.declare_queryable(
                    control_key(run, "ready", c.name), lambda q, c=c: self._on_ready(c, q)
                )
            )
            self._entities.append(s.liveliness().declare_token(control_key(run, "alive", c.name)))
        n_in = sum(len(c.inputs) for c in self.hosted)
        n_out = sum(len(c.outputs) for c in self.hosted)
        self.log(f"ready (run {run}, inputs {n_in}, outputs {n_out})")
        start = time.monotonic()
        seen, last_change = -1, time.monotonic()
        try:
            while not self.stopped.wait(0.2):
                now = time.monotonic()
                if not self.master_seen.is_set() and now - start > wait_timeout:
                    self.log(f"error: no master for run {run} within {wait_timeout:g} s")
                    self.exit_code = 1
                    break
                if self._steps != seen:
                    seen, last_change = self._steps, now
                elif self.master_seen.is_set() and now - last_change > idle_timeout:
                    self.log(f"error: no step for {idle_timeout:g} s; stopping")
                    self.exit_code = 1
                    break
        except KeyboardInterrupt:
            self.exit_code = 130
        finally:
            if self._linger:
                time.sleep(self._linger)
            self.close()
        return self.exit_code

    def close(self) -> None:
        self.stopped.set()
        for ent in reversed(self._entities):
            try:
                ent.undeclare()
            except Exception:  # noqa: BLE001
                pass
        self._entities.clear()
        for c in self.hosted:
            c.fmu.close()
        if self._own_session:
            try:
                self.session.close()
            except Exception:  # noqa: BLE001
                pass


def _only(sc: Scenario, component: str) -> Scenario:
    """A view of ``sc`` whose FMU checks concern only ``component``'s own variables."""
    from dataclasses import replace

    comps = tuple(c for c in sc.components if c.name == component)
    conns = tuple(c for c in sc.connections if c.target == component and c.source == component)
    return replace(sc, components=comps, connections=conns, record=(), summary={})


# --------------------------------------------------------------------------- master side
class DistributedBackend:
    """The master's side of the lockstep: one step message per level, answers per node."""

    kind = "distributed"

    def __init__(
        self,
        sc: Scenario,
        wiring: Wiring,
        run_id: str,
        session: zenoh.Session,
        *,
        step_timeout: float = 4.0,
        startup_timeout: float = 60.0,
        resend_after: float = 0.5,
        processes: dict[str, subprocess.Popen] | None = None,
    ):
        if not (0 < step_timeout):
            raise ValueError(f"step_timeout must be > 0 s, got {step_timeout!r}")
        self.sc, self.w, self.run_id, self.session = sc, wiring, run_id, session
        self.step_timeout, self.resend_after = step_timeout, resend_after
        self.processes = processes or {}
        self._mu = threading.Lock()
        self._wake = threading.Semaphore(0)
        self._k = -1
        self._pending: set[str] = set()
        self._got: dict[str, bytes] = {}
        self._compute: dict[int, float] = {}  # node process -> doStep time of this step
        self._pid: dict[str, int] = {}
        self._faults: list = []
        self._out_structs = [_doubles(len(o)) for o in wiring.outputs]
        self._index = {n: i for i, n in enumerate(wiring.names)}
        self._entities = []
        self._alive: set[str] = set()
        self._failed = False
        #: statistics: wall time inside step_level, and the slowest node's doStep per level
        self.lockstep_time = 0.0
        self.compute_time = 0.0
        self.levels_stepped = 0
        self._pub = session.declare_publisher(
            control_key(run_id, "step"),
            congestion_control=zenoh.CongestionControl.BLOCK,
            express=True,
        )
        self._entities.append(self._pub)
        self._entities.append(
            session.declare_subscriber(control_key(run_id, "done", "*"), self._on_done)
        )
        self._entities.append(
            session.declare_subscriber(control_key(run_id, "error", "*"), self._on_error)
        )
        self._entities.append(
            session.liveliness().declare_subscriber(
                control_key(run_id, "alive", "*"), self._on_alive, history=True
            )
        )
        self._entities.append(claim_run(session, run_id))
        self._initial = self._handshake(startup_timeout)

    # ---- callbacks (zenoh threads)
    def _on_done(self, sample: zenoh.Sample) -> None:
        # answers are collected here; the stepping thread is woken once, by the last answer
        name = str(sample.key_expr).rsplit("/", 1)[1]
        payload = sample.payload.to_bytes()
        kk, compute = DONE_HEADER.unpack_from(payload)
        with self._mu:
            if kk != self._k or name not in self._pending:
                return  # a duplicate answer to a resent step
            self._got[name] = payload
            pid = self._pid.get(name, 0)
            self._compute[pid] = self._compute.get(pid, 0.0) + compute
            self._pending.discard(name)
            last = not self._pending
        if last:
            self._wake.release()

    def _fault(self, event) -> None:
        with self._mu:
            self._faults.append(event)
        self._wake.release()

    def _on_error(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[1]
        self._fault(("@error", (name, sample.payload.to_bytes().decode(errors="replace"))))

    def _on_alive(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[1]
        if name == MASTER_TOKEN:
            return
        if sample.kind == zenoh.SampleKind.PUT:
            self._alive.add(name)
        elif name in self._alive:
            self._alive.discard(name)
            self._fault(("@dead", name))

    # ---- handshake
    def _handshake(self, timeout: float) -> list[list[float]]:
        deadline = time.monotonic() + timeout
        hellos: dict[str, dict] = {}
        names = self.w.names
        while len(hellos) < len(names):
            self._check_processes(set(names) - set(hellos))
            if time.monotonic() > deadline:
                missing = sorted(set(names) - set(hellos))
                raise ComponentFailure(
                    ",".join(missing),
                    f"node(s) {', '.join(missing)} not ready within {timeout:g} s "
                    f"(start them with: cosim node --scenario ... --component NAME "
                    f"--run-id {self.run_id})",
                )
            for name in names:
                if name in hellos:
                    continue
                replies = self.session.get(control_key(self.run_id, "ready", name), timeout=1.0)
                for reply in replies:
                    if reply.ok is not None:
                        hellos[name] = json.loads(reply.ok.payload.to_bytes())
            if len(hellos) < len(names):
                time.sleep(0.05)
        initial = []
        for i, name in enumerate(names):
            h = hellos[name]
            if h["inputs"] != self.w.inputs[i] or h["outputs"] != self.w.outputs[i]:
                raise ComponentFailure(
                    name,
                    "node runs a different scenario (inputs/outputs differ from the master's)",
                )
            initial.append([float(x) for x in h["initial"]])
            self._pid[name] = int(h.get("pid", 0))
        # the subscriptions of the nodes reach this session before their queryables
        # answered, but give the first step a resend path anyway (see _wait)
        return initial

    def _check_processes(self, names) -> None:
        for name in names:
            p = self.processes.get(name)
            if p is not None and p.poll() is not None:
                raise ComponentFailure(name, f"node process exited with code {p.returncode}")

    def initial_outputs(self) -> list[list[float]]:
        return self._initial

    def step_level(self, level, k: int, t: float, h: float, inputs: list) -> list[list[float]]:
        t0 = perf_counter()
        try:
            out = self._step_level(level, k, t, h, inputs)
            self.lockstep_time += perf_counter() - t0
            self.levels_stepped += 1
            return out
        except ComponentFailure:
            self._failed = True
            raise

    def _step_level(self, level, k: int, t: float, h: float, inputs: list) -> list[list[float]]:
        flat = [x for u in inputs for x in u]
        msg = STEP_HEADER.pack(k, self._level_index(level), t, h) + _doubles(len(flat)).pack(*flat)
        names = [self.w.names[i] for i in level]
        with self._mu:
            self._k, self._pending, self._got, self._compute = k, set(names), {}, {}
        self._pub.put(msg)
        start = time.monotonic()
        last_send = start
        while True:
            woken = self._wake.acquire(timeout=self.resend_after)
            with self._mu:
                faults = list(self._faults)
                done = not self._pending
                pending = set(self._pending)
            if faults:
                if any(kind == "@dead" for kind, _ in faults):
                    time.sleep(0.2)  # an FMU error sent just before the exit names the cause
                    with self._mu:
                        faults = list(self._faults)
                for kind, payload in faults:
                    if kind == "@error":
                        comp, text = payload
                        raise ComponentFailure(comp, text)
                for kind, payload in faults:
                    if kind == "@dead" and payload in self._index:
                        raise ComponentFailure(
                            payload, f"node died during step {k} (t = {t:.6g} s)"
                        )
            if done:
                break
            if woken:
                continue  # a stale wake-up
            now = time.monotonic()
            if now - start > self.step_timeout:
                raise ComponentFailure(
                    ",".join(sorted(pending)),
                    f"no answer to step {k} (t = {t:.6g} s) within {self.step_timeout:g} s "
                    "(node stalled or unreachable)",
                )
            self._check_processes(pending)
            if now - last_send >= self.resend_after:
                self._pub.put(msg)
                last_send = now
        self.compute_time += max(self._compute.values(), default=0.0)
        got = self._got
        return [list(self._out_structs[self._index[n]].unpack_from(got[n], 16)) for n in names]

    def stats(self) -> dict[str, float]:
        """Per level stepped: wall time of the lockstep exchange, the slowest node's doStep
        (summed over the components a node process hosts), and their difference (the
        lockstep overhead)."""
        n = max(1, self.levels_stepped)
        return {
            "levels_stepped": self.levels_stepped,
            "lockstep_per_level_s": self.lockstep_time / n,
            "slowest_compute_per_level_s": self.compute_time / n,
            "overhead_per_level_s": (self.lockstep_time - self.compute_time) / n,
        }

    def _level_index(self, level) -> int:
        return self.w.levels.index(level)

    def close(self, linger: float = 3.0) -> None:
        """Tell the nodes to stop; wait (up to ``linger`` s) until their tokens are gone, so
        that they see ``stop`` before the master's own liveliness token disappears."""
        try:
            self.session.put(control_key(self.run_id, "stop"), b"stop")
            deadline = time.monotonic() + (0.2 if self._failed else linger)
            while self._alive and time.monotonic() < deadline:
                time.sleep(0.02)
        except Exception:  # noqa: BLE001
            pass
        for ent in reversed(self._entities):
            try:
                ent.undeclare()
            except Exception:  # noqa: BLE001
                pass
        self._entities.clear()
        stop_processes(self.processes)


# --------------------------------------------------------------------------- spawning
def check_groups(sc: Scenario, groups) -> list[list[str]]:
    """Node groups (lists of component names, each component exactly once); default: one
    component per node."""
    names = [c.name for c in sc.components]
    if groups is None:
        return [[n] for n in names]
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


def spawn_nodes(
    sc: Scenario,
    run_id: str,
    connect: tuple[str, ...],
    *,
    fmu_dir: str | Path = "build/fmus",
    fmu_paths: dict[str, Path] | None = None,
    bus_mode: str = "peer",
    log_dir: Path | None = None,
    low_latency: bool = False,
    groups: list[list[str]] | None = None,
) -> dict[str, subprocess.Popen]:
    """Start one ``cosim node`` process per component (or per group of components),
    connected to ``connect``; returns component name -> its process."""
    groups = check_groups(sc, groups)
    env = dict(os.environ)
    env["COSIM_ZENOH_MODE"] = bus_mode
    env["COSIM_ZENOH_CONNECT"] = ",".join(connect)
    env["COSIM_ZENOH_LISTEN"] = ""
    env["COSIM_ZENOH_LOWLATENCY"] = "1" if low_latency else "0"
    procs: dict[str, subprocess.Popen] = {}
    for group in groups:
        cmd = [
            sys.executable, "-m", "cosim.cli", "node",
            "--scenario", str(sc.path), "--component", ",".join(group),
            "--run-id", run_id, "--fmu-dir", str(fmu_dir),
            "--stop-time", repr(sc.stop_time), "--step", repr(sc.step),
            "--coupling", sc.coupling,
        ]  # fmt: skip
        if len(group) == 1 and fmu_paths and group[0] in fmu_paths:
            cmd += ["--fmu", str(fmu_paths[group[0]])]
        out = subprocess.DEVNULL
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
            out = open(log_dir / f"node-{'+'.join(group)}.log", "wb")  # noqa: SIM115
        proc = subprocess.Popen(
            cmd, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
        )
        for name in group:
            procs[name] = proc
    return procs


def stop_processes(procs: dict[str, subprocess.Popen], timeout: float = 3.0) -> None:
    """Wait for the node processes to exit after ``stop``; terminate, then kill stragglers."""
    deadline = time.monotonic() + timeout
    procs = {id(p): p for p in procs.values()}
    for p in procs.values():
        try:
            p.wait(timeout=max(0.05, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGTERM)
    for p in procs.values():
        try:
            p.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=1.0)


def run_distributed(
    sc: Scenario,
    *,
    run_id: str | None = None,
    spawn: bool = True,
    fmu_dir: str | Path = "build/fmus",
    fmu_paths: dict[str, Path] | None = None,
    step_timeout: float = 4.0,
    startup_timeout: float = 60.0,
    progress: bool = False,
    publish_every: int | None = None,
    log_dir: Path | None = None,
    stop_event=None,
    groups: list[list[str]] | None = None,
):
    """Run ``sc`` with one node per component (spawned here unless ``spawn=False``), or one
    node per group of ``groups``."""
    from cosim.master import Master, RunResult, make_run_id

    run_id = run_id or make_run_id(sc.name)
    cfg = bus_config_for(sc)
    if fmu_paths is None:
        fmu_paths = resolve_fmus(sc, fmu_dir)  # build once, before the nodes start
    validate_with_fmus(sc, fmu_paths)  # line-numbered errors here, not in a node's log
    session, endpoints = open_session_with_endpoints(cfg)
    procs: dict[str, subprocess.Popen] = {}
    try:
        if spawn:
            concrete = tuple(e for e in endpoints if not e.endswith(":0"))
            connect = concrete or cfg.connect
            if not connect:
                raise ValueError(
                    "bus listen endpoints need a concrete port for the spawned nodes to connect "
                    f"to, got {endpoints}"
                )
            mode = "client" if cfg.mode == "client" else "peer"
            procs = spawn_nodes(
                sc,
                run_id,
                connect,
                fmu_dir=fmu_dir,
                fmu_paths=fmu_paths,
                bus_mode=mode,
                log_dir=log_dir,
                low_latency=cfg.low_latency,
                groups=groups,
            )
        wiring = Wiring.from_scenario(sc)
        try:
            backend = DistributedBackend(
                sc,
                wiring,
                run_id,
                session,
                step_timeout=step_timeout,
                startup_timeout=startup_timeout,
                processes=procs,
            )
        except ComponentFailure as exc:
            try:
                session.put(control_key(run_id, "stop"), b"stop")
            finally:
                stop_processes(procs)
            import numpy as np

            data = np.zeros((0, 1 + len(wiring.columns)))
            return RunResult(
                run_id,
                sc,
                list(wiring.columns),
                data,
                status="failed",
                error=str(exc),
                failed_component=exc.component,
                mode="distributed",
            )
        master = Master(
            sc,
            run_id=run_id,
            session=session,
            distributed=backend,
            step_timeout=step_timeout,
            progress=progress,
            publish_every=publish_every,
            stop_event=stop_event,
        )
        return master.run()
    except BaseException:
        stop_processes(procs, timeout=0.5)
        raise
    finally:
        session.close()
