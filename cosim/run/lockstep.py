"""Distributed stepping: the lockstep protocol over zenoh and its master side.

Control namespace of a run (``@ctl`` is a zenoh verbatim chunk: ``cosim/<run>/**`` never matches
it, so signal subscribers do not see control traffic):

==============================================  ==================================================
``cosim/<run>/@ctl/ready/<component>``          queryable of a node: JSON hello (inputs, outputs,
                                                initial output values, pid), or the reason it
                                                could not start (``error``, ``parameter``)
``cosim/<run>/@ctl/init``                       master -> nodes, Initialization Mode: JSON
                                                ``{"seq", "component", "inputs"}`` (set them,
                                                answer the outputs) or ``{"seq", "exit": true}``
                                                (every node leaves Initialization Mode and
                                                answers the outputs of each component); and
                                                the master's heartbeat, every
                                                ``HEARTBEAT`` s from start-up to stop:
                                                ``{"seq": 0, "heartbeat": n, "host", "pid"}``
``cosim/<run>/@ctl/step``                       master -> nodes, one message per stepping level
``cosim/<run>/@ctl/done/<components>``          node -> master, the outputs after the step of
                                                the components it hosts in the level
                                                (names comma-separated)
``cosim/<run>/@ctl/error/<component>``          node -> master, UTF-8 text of an FMU error
``cosim/<run>/@ctl/stop``                       master -> nodes: free the FMU and exit
``cosim/<run>/@ctl/alive/<component>/<host>/<pid>``
                                                liveliness token of a node: its host name and
                                                process id (``cosim.bus.node_token``)
``cosim/<run>/@ctl/alive/@master``              the master's liveliness token
==============================================  ==================================================

Step message: ``struct "<qidd"`` (step index k, level, t_k, h) followed by float64 inputs of
every component of that level, in level order, each in its scenario input order. Done message:
``"<qd"`` k and the node's doStep time (s, for the overhead statistics), followed by the
float64 outputs (``Scenario.exported_outputs``) of each component named in its key, in that
order. All little-endian. One message to all nodes per level and one answer per node and
level carry every exchanged value (a node hosting several components answers once for them:
on a small machine every message costs a wake-up or two); the per-signal publications
(``cosim.bus``) are decimated separately.

An initialisation answer is a done message of one component (key ``done/<component>``) with
k = -1 - seq. The nodes start in Initialization Mode (the hello's ``initial`` are the outputs
then, ``feedthrough`` the inputs their outputs depend on); the master settles the connected
inputs as ``cosim.run.backend.settle_initial_inputs`` does locally, one init message per
component set, then the exit message.

Every lockstep message goes out at zenoh's highest priority (``PRIORITY``), ahead of the
signals and of their history replies (``cosim.bus``), so a subscriber flooding the master
with history queries cannot hold a step back. An answer that does not fit -- a key naming no
component of the level, a size other than the outputs', a step index ahead of the master's
-- is ignored with one warning line naming its key (``ignored``), never taken for the
component's answer nor blamed on it: on the secure bus only that component's identity may
put there (docs/multihost.md), so such an answer is a forgery or a node of another scenario.
An error for a component the run does not have is ignored the same way.

A node answers a repeated step index with its cached answer (the master resends a step when no
answer came within ``resend_after`` s, which covers a subscription not yet propagated). A node
that fails (at start-up or in a step) tells the master why over the bus, and waits for ``stop``.

What failed, as the master tells it (one line each; the exit codes in ``cosim.run.faults``):

- a component's own error: the node's ``@ctl/error`` message (exit 1);
- a node process that died: its liveliness token went while the bus is up -- zenoh's own
  transport events (``cosim.bus.BusWatch``) still show the router, which answers a probe --
  named with the host and pid of its token, at once (exit 1);
- the bus gone: the router's session closed (zenoh's transport event; the nodes' tokens go with
  it), named with the router's endpoint at once; or frozen / cut off from this host: a
  liveliness query of the master's own token, sent ``PROBE_AT`` x ``step_timeout`` s into a step
  without every answer, is not answered within ``PROBE_WAIT`` x ``step_timeout`` s (by 3.6 s
  with the default 4 s); every node silent at once is then one fault, the bus's (exit 7);
- a node stalled: no answer within ``step_timeout`` s while the router answers; a hello query of
  each silent node then tells a node stalled inside its step (it answers) from one frozen or
  cut off (it does not), each named with its host and pid (exit 3).

The nodes tell the master gone (its token went while their router is up), unreachable (no
step nor heartbeat for ``master_timeout`` s while the router answers their probe) and the bus
gone or unreachable apart the same way (``cosim.run.node``).
"""

from __future__ import annotations

import json
import os
import re
import socket
import struct
import subprocess
import sys
import threading
import time
from time import perf_counter

import zenoh

from cosim.bus import MASTER_TOKEN, BusWatch, control_key, parse_token, undeclare_all
from cosim.fmi.host import FmuInitError
from cosim.run.backend import SteppedBackend, settle_initial_inputs
from cosim.run.faults import BusLost, ComponentFailure, StartupFailure
from cosim.run.spawn import kill_now, last_log_line, stop_processes
from cosim.run.wiring import Wiring
from cosim.spec import Scenario

STEP_HEADER = struct.Struct("<qidd")
DONE_HEADER = struct.Struct("<qd")
#: the zenoh priority of every lockstep message (steps, answers, init, stop, errors)
PRIORITY = zenoh.Priority.REAL_TIME
#: s between two heartbeats of the master (a node takes it for gone after
#: ``cosim.run.node.MASTER_TIMEOUT`` s without one nor a step)
HEARTBEAT = 0.5
#: the router is probed this fraction of ``step_timeout`` into a step without every answer ...
PROBE_AT = 0.4
#: ... and found frozen or cut off when it has not answered within this fraction
PROBE_WAIT = 0.5
#: s for zenoh's events to settle when a node's token goes (the router's session closing
#: takes every token with it: that is the bus, not the node)
DEAD_GRACE = 0.3
#: at most this long (s) a stalled node's hello is waited for at the step timeout
HELLO_WAIT = 1.0


def doubles(n: int) -> struct.Struct:
    return struct.Struct(f"<{n}d")


class LockstepBackend(SteppedBackend):
    """The master's side of the lockstep: one step message per level, answers per node."""

    mode = "distributed"

    def __init__(
        self,
        sc: Scenario,
        run_id: str,
        session: zenoh.Session,
        *,
        wiring: Wiring | None = None,
        step_timeout: float = 4.0,
        startup_timeout: float = 60.0,
        resend_after: float = 0.5,
        processes: dict[str, subprocess.Popen] | None = None,
        logs: dict[str, object] | None = None,
        endpoints: tuple[str, ...] = (),
    ):
        if not (0 < step_timeout):
            raise ValueError(f"step_timeout must be > 0 s, got {step_timeout!r}")
        super().__init__(wiring or Wiring.from_scenario(sc))
        self.sc, self.run_id, self.session = sc, run_id, session
        self.step_timeout, self.startup_timeout = step_timeout, startup_timeout
        self.resend_after = resend_after
        self.processes = processes or {}
        self.logs = logs or {}
        self._mu = threading.Lock()
        self._wake = threading.Semaphore(0)
        self._k = -1
        self._pending: set[str] = set()
        self._got: dict[str, tuple[bytes, int]] = {}  # name -> (answer, its offset)
        self._compute: dict[int, float] = {}  # node process -> doStep time of this step
        self._pid: dict[str, int] = {}
        self._faults: list = []
        self._out_structs = [doubles(len(o)) for o in self.w.outputs]
        self._index = {n: i for i, n in enumerate(self.w.names)}
        self._entities: list = []
        #: component -> (host, pid) of its node's liveliness token, while it is there
        self._alive: dict[str, tuple[str, int]] = {}
        self._culprits: set[str] = set()
        #: answers and errors ignored (they did not fit): key -> (count, reason)
        self.ignored: dict[str, list] = {}
        self._sizes = {n: o.size for n, o in zip(self.w.names, self._out_structs, strict=True)}
        #: statistics: wall time inside step_level, and the slowest node's doStep per level
        self.lockstep_time = 0.0
        self.compute_time = 0.0
        self.levels_stepped = 0
        #: what this session knows of the bus: its router, the router's endpoint
        self.bus = BusWatch(session, endpoints)
        self._bus_lost = False
        self._own_token = control_key(run_id, "alive", MASTER_TOKEN)
        self._declare()
        self._beating = threading.Event()
        self._heart = threading.Thread(target=self._heartbeat, name="cosim-heartbeat",
                                       daemon=True)  # fmt: skip
        self._heart.start()

    def _heartbeat(self) -> None:
        """Tells the nodes the master is there, every ``HEARTBEAT`` s until ``close`` (on
        ``@ctl/init``: droppable, a node of an older version ignores it)."""
        key = control_key(self.run_id, "init")
        body = {"seq": 0, "heartbeat": 0, "host": socket.gethostname(), "pid": os.getpid()}
        while not self._beating.wait(HEARTBEAT):
            body["heartbeat"] += 1
            try:
                self.session.put(key, json.dumps(body).encode(), priority=PRIORITY,
                                 congestion_control=zenoh.CongestionControl.DROP)  # fmt: skip
            except Exception:  # noqa: BLE001 - a closed session: the run is over
                return

    def _declare(self) -> None:
        s, run = self.session, self.run_id
        self._pub = s.declare_publisher(
            control_key(run, "step"),
            congestion_control=zenoh.CongestionControl.BLOCK,
            express=True,
            priority=PRIORITY,
        )
        self._init_pub = s.declare_publisher(
            control_key(run, "init"), congestion_control=zenoh.CongestionControl.BLOCK,
            priority=PRIORITY,
        )
        self._entities += [
            self._pub,
            self._init_pub,
            s.declare_subscriber(control_key(run, "done", "*"), self._on_done),
            s.declare_subscriber(control_key(run, "error", "*"), self._on_error),
            s.liveliness().declare_subscriber(
                control_key(run, "alive", "**"), self._on_alive, history=True
            ),
        ]

    # ---- callbacks (zenoh threads)
    def _on_done(self, sample: zenoh.Sample) -> None:
        # answers are collected here; the stepping thread is woken once, by the last answer.
        # One answer carries the components a node hosts in the level, in the key's order.
        key = str(sample.key_expr)
        names = key.rsplit("/", 1)[1].split(",")
        payload = sample.payload.to_bytes()
        if not all(n in self._index for n in names):
            return self._ignore(key, "it names no component of this run")
        size = DONE_HEADER.size + sum(self._sizes[n] for n in names)
        if len(payload) != size:
            return self._ignore(key, f"{len(payload)} bytes where an answer of "
                                f"{','.join(names)} has {size}")  # fmt: skip
        kk, compute = DONE_HEADER.unpack_from(payload)
        with self._mu:
            ahead = kk >= 0 and kk > self._k  # (init answers count down from -2)
            if kk != self._k or not all(n in self._pending for n in names):
                if ahead:  # never asked for yet: not an answer of the node
                    self._ignore(key, f"an answer to step {kk}, ahead of the master's {self._k}")
                return  # a duplicate answer to a resent step
            offset = DONE_HEADER.size
            for name in names:
                self._got[name] = (payload, offset)
                offset += self._out_structs[self._index[name]].size
                self._pending.discard(name)
            pid = self._pid.get(names[0], 0)
            self._compute[pid] = self._compute.get(pid, 0.0) + compute
            last = not self._pending
        if last:
            self._wake.release()

    def _fault(self, event) -> None:
        with self._mu:
            self._faults.append(event)
        self._wake.release()

    def _ignore(self, key: str, reason: str) -> None:
        """Count an answer that does not fit; one warning line per key (see the module
        docstring)."""
        name = key.rsplit("/", 1)[1]
        first = key not in self.ignored
        entry = self.ignored.setdefault(key, [0, reason])
        entry[0] += 1
        if first:
            print(f"cosim run: warning: ignored a message on {key}: {reason}: from an identity "
                  f"that is not {name} (a forgery, or a node of another scenario)",
                  file=sys.stderr, flush=True)  # fmt: skip

    def _on_error(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        name = key.rsplit("/", 1)[1]
        if name not in self._index:
            return self._ignore(key, "an error of a component this run does not have")
        self._fault(("@error", (name, sample.payload.to_bytes().decode(errors="replace"))))

    def _on_alive(self, sample: zenoh.Sample) -> None:
        token = parse_token(str(sample.key_expr))
        if token is None:
            return
        name, host, pid = token
        if sample.kind == zenoh.SampleKind.PUT:
            self._alive[name] = (host, pid)
        elif name in self._alive:
            del self._alive[name]
            self._fault(("@dead", (name, host, pid)))

    # ---- start-up
    def initial_outputs(self) -> list[list[float]]:
        hellos = self._handshake()
        initial, through = [], []
        for i, name in enumerate(self.w.names):
            h = hellos[name]
            if h["inputs"] != self.w.inputs[i] or h["outputs"] != self.w.outputs[i]:
                raise StartupFailure(
                    name, "node runs a different scenario (inputs/outputs differ from the master's)"
                )
            initial.append([float(x) for x in h["initial"]])
            through.append(set(h.get("feedthrough", range(len(self.w.inputs[i])))))
            self._pid[name] = int(h.get("pid", 0))
        self._seq = 0
        try:
            settle_initial_inputs(self.w, initial, through, self._init_set)
            return self._init_exit()
        except ComponentFailure as exc:  # a node's FMU refused its inputs or to initialise
            self._culprits.update(exc.component.split(","))
            raise self._startup_failure(exc.component, exc.reason) from None
        except FmuInitError as exc:
            raise StartupFailure(exc.component, exc.reason) from None

    def _startup_failure(self, name: str, reason: str) -> StartupFailure:
        """A node's initialisation error placed in the scenario as locally: the line of the
        parameter the model rejected (the host's ``parameter X = v rejected: ...``), else of
        the component."""
        spec = self.sc.component(name) if name in self._index else None
        m = re.match(r"parameter (\S+) = ", reason)
        if spec is None:
            return StartupFailure(name, reason)
        if m and m.group(1) in spec.parameters:
            where = self.sc.where(("components", name, "parameters", m.group(1)))
            return StartupFailure(name, reason, where, m.group(1))
        key = ("components", name, "fmu" if spec.fmu is not None else "kind")
        return StartupFailure(name, reason, self.sc.where(key))

    def _init(self, body: dict, names: list[str]) -> list[list[float]]:
        self._seq += 1
        body["seq"] = self._seq
        got = self._exchange(self._init_pub, json.dumps(body).encode(), -1 - self._seq, names,
                             "initialisation")  # fmt: skip
        return [list(self._out_structs[self._index[n]].unpack_from(*got[n])) for n in names]

    def _init_set(self, i: int, inputs: list[float]) -> list[float]:
        name = self.w.names[i]
        return self._init({"component": name, "inputs": inputs}, [name])[0]

    def _init_exit(self) -> list[list[float]]:
        return self._init({"exit": True}, list(self.w.names))

    def _handshake(self) -> dict[str, dict]:
        timeout = self.startup_timeout
        deadline = time.monotonic() + timeout
        hellos: dict[str, dict] = {}
        names = self.w.names
        while len(hellos) < len(names):
            self._check_processes(set(names) - set(hellos), StartupFailure)
            if time.monotonic() > deadline:
                missing = sorted(set(names) - set(hellos))
                raise StartupFailure(
                    ",".join(missing),
                    f"node(s) {', '.join(missing)} not ready within {timeout:g} s "
                    f"(start them with: cosim node --scenario ... --component NAME "
                    f"--run-id {self.run_id})",
                )
            for name in names:
                if name not in hellos:
                    hello = self._ask(name)
                    if hello is not None:
                        hellos[name] = hello
            if len(hellos) < len(names):
                time.sleep(0.05)
        return hellos

    def _ask(self, name: str) -> dict | None:
        for reply in self.session.get(control_key(self.run_id, "ready", name), timeout=1.0):
            if reply.ok is None:
                continue
            hello = json.loads(reply.ok.payload.to_bytes())
            if "error" in hello:
                self._culprits.add(name)
                where = ""
                param = hello.get("parameter")
                if param and param in self.sc.component(name).parameters:
                    where = self.sc.where(("components", name, "parameters", param))
                raise StartupFailure(name, hello["error"], where or hello.get("where", ""))
            return hello
        return None

    def _check_processes(self, names, failure=ComponentFailure) -> None:
        for name in sorted(names):
            p = self.processes.get(name)
            if p is not None and p.poll() is not None:
                self._culprits.add(name)
                last = last_log_line(self.logs.get(name))
                tail = f": {last}" if last else ""
                raise failure(name, f"node process exited with code {p.returncode}{tail}")

    # ---- stepping
    def step_level(self, level: int, k: int, t: float, h: float, inputs: list) -> list:
        t0 = perf_counter()
        try:
            out = self._step_level(level, k, t, h, inputs)
        except ComponentFailure as exc:
            self._culprits.update(exc.component.split(","))
            self._bus_lost = isinstance(exc, BusLost)
            raise
        self.lockstep_time += perf_counter() - t0
        self.levels_stepped += 1
        return out

    def _step_level(self, level: int, k: int, t: float, h: float, inputs: list) -> list:
        flat = [x for u in inputs for x in u]
        msg = STEP_HEADER.pack(k, level, t, h) + doubles(len(flat)).pack(*flat)
        names = [self.w.names[i] for i in self.w.levels[level]]
        got = self._exchange(self._pub, msg, k, names, f"step {k} (t = {t:.6g} s)")
        self.compute_time += max(self._compute.values(), default=0.0)
        return [list(self._out_structs[self._index[n]].unpack_from(*got[n])) for n in names]

    def _exchange(self, pub, msg: bytes, k: int, names: list[str], what: str) -> dict:
        """Put ``msg`` (again after ``resend_after`` s without every answer) until each of
        ``names`` answered ``k``; their answers (payload, offset)."""
        with self._mu:
            self._k, self._pending, self._got, self._compute = k, set(names), {}, {}
        pub.put(msg)
        start = last_send = time.monotonic()
        deadline = start + self.step_timeout
        probe_at, probe = start + PROBE_AT * self.step_timeout, None
        # the silent nodes' hellos are asked for so that their answers are in by the deadline
        hello_wait = min(HELLO_WAIT, 0.25 * self.step_timeout)
        hello_at, asked = deadline - hello_wait, None
        while True:
            now = time.monotonic()
            wait = min(self.resend_after, max(0.0, deadline - now))
            if probe is None:
                wait = min(wait, max(0.0, probe_at - now))
            elif not probe.done:
                wait = min(wait, 0.05)
            if asked is None:
                wait = min(wait, max(0.0, hello_at - now))
            woken = self._wake.acquire(timeout=wait)
            with self._mu:
                faults = list(self._faults)
                done = not self._pending
                pending = sorted(self._pending)
            if faults:
                self._raise_fault(faults, what)
            if done:
                break
            if woken:
                continue  # a stale wake-up
            now = time.monotonic()
            if self.bus.lost():
                raise BusLost(self._closed(what))
            if probe is None and now >= probe_at:
                probe = self.bus.probe_async(self._own_token, PROBE_WAIT * self.step_timeout)
            if probe is not None and probe.ok is False:
                raise BusLost(self._frozen(what, now - start))
            if asked is None and now >= hello_at:
                asked = self._ask_hellos(pending, hello_wait)
            if now >= deadline:
                self._stalled(pending, what, asked or self._ask_hellos(pending, hello_wait),
                              hello_wait)  # fmt: skip
            self._check_processes(pending)
            if now - last_send >= self.resend_after:
                pub.put(msg)
                last_send = now
        return self._got

    def _where(self, names) -> str:
        """``node on host H, pid P`` for the nodes hosting ``names`` (from their tokens)."""
        places = sorted({self._alive.get(n, ("?", self._pid.get(n, 0))) for n in names})
        return "; ".join(f"node on host {h}, pid {p}" for h, p in places)

    def _closed(self, what: str) -> str:
        return (f"the router at {self.bus.endpoint()} closed the session during {what} "
                "(killed, or the link to it closed); every node's token went with it")  # fmt: skip

    def _frozen(self, what: str, silent: float) -> str:
        wait = PROBE_WAIT * self.step_timeout
        return (f"the router at {self.bus.endpoint()} does not answer (frozen, or this host "
                f"cut off from it): no node answered {what} for {silent:.1f} s and the router "
                f"not a probe within {wait:g} s")  # fmt: skip

    def _ask_hellos(self, pending: list[str], wait: float):
        """Ask the router once more, and each silent node for its hello (answers within
        ``wait`` s; collected by ``_stalled``)."""
        router = self.bus.probe_async(self._own_token, wait)
        return router, {n: self.session.get(control_key(self.run_id, "ready", n), timeout=wait)
                        for n in pending}  # fmt: skip

    def _up(self) -> str:
        return (f"the router at {self.bus.endpoint()} answers" if self.bus.had_router()
                else "the bus is up")  # fmt: skip

    def _stalled(self, pending: list[str], what: str, asked, wait: float) -> None:
        """The step timed out while the router answered: the hellos of the silent nodes (and
        the router's answer once more, ``_ask_hellos``) tell what; raise that fault."""
        router, hellos = asked
        answers = {n: any(r.ok is not None for r in hellos[n]) if n in hellos else False
                   for n in pending}  # fmt: skip
        deadline = time.monotonic() + wait + 0.5
        while not router.done and time.monotonic() < deadline:
            time.sleep(0.02)
        if router.ok is False or self.bus.lost():
            raise BusLost(self._frozen(what, self.step_timeout) if not self.bus.lost()
                          else self._closed(what))  # fmt: skip
        alive = [n for n in pending if answers[n]]
        silent = [n for n in pending if not answers[n]]
        parts = []
        if alive:
            verb = "answers" if len(alive) == 1 else "answer"
            parts.append(f"{','.join(alive)} ({self._where(alive)}) {verb} a hello: "
                         "stalled inside the step")  # fmt: skip
        if silent:
            verb = "answers" if len(silent) == 1 else "answer"
            parts.append(f"{','.join(silent)} ({self._where(silent)}) {verb} nothing, "
                         f"not even a hello within {wait:g} s, while {self._up()}: frozen, "
                         "or the host cut off")  # fmt: skip
        raise ComponentFailure(
            ",".join(pending),
            f"no answer to {what} within {self.step_timeout:g} s; {'; '.join(parts)}",
            status="stalled",
        )

    def _raise_fault(self, faults, what: str) -> None:
        for kind, payload in faults:
            if kind == "@error":
                comp, text = payload
                raise ComponentFailure(comp, text)
        dead = [p for kind, p in faults if kind == "@dead" and p[0] in self._index]
        if not dead:
            return
        if self.bus.had_router():  # the router's session closing takes every token with it
            deadline = time.monotonic() + DEAD_GRACE
            while not self.bus.lost() and time.monotonic() < deadline:
                time.sleep(0.02)
            if self.bus.lost():
                raise BusLost(self._closed(what))
            if not self.bus.probe(self._own_token, PROBE_WAIT * self.step_timeout):
                raise BusLost(self._frozen(what, 0.0))
        names = ",".join(sorted({n for n, _, _ in dead}))
        places = "; ".join(sorted({f"host {h}, pid {p}" for _, h, p in dead}))
        raise ComponentFailure(names, f"node died during {what} ({places}: its liveliness "
                               f"token went while {self._up()})")  # fmt: skip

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
            "ignored_messages": sum(c for c, _ in self.ignored.values()),
        }

    def close(self, failed: bool = False, linger: float = 2.0) -> None:
        """Tell the nodes to stop; end the processes of failed nodes at once (a stalled one
        cannot answer); wait up to ``linger`` s for the others' tokens to go, so that they
        see ``stop`` before the master's own token disappears."""
        self._beating.set()
        kill_now(self.processes, self._culprits)
        if self._bus_lost:  # no token can go over a lost bus: no wait for them
            linger = 0.0
        try:
            self.session.put(control_key(self.run_id, "stop"), b"stop", priority=PRIORITY)
            deadline = time.monotonic() + linger
            while set(self._alive) - self._culprits and time.monotonic() < deadline:
                time.sleep(0.02)
        except Exception:  # noqa: BLE001
            pass
        undeclare_all(self._entities)
        self.bus.close()
        stop_processes(self.processes, timeout=max(0.5, linger))
