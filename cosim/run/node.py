"""The node side of a distributed run: hosts one component (or a few) and serves the master's
lockstep commands (the protocol is in ``cosim.run.lockstep``).

A node that cannot start its FMU (unreadable file, a parameter the model rejects) still joins
the bus and answers the master's hello with the reason, so the master names it in one line;
a node whose FMU fails in a step sends the reason on ``@ctl/error/<component>``. Either way it
then waits for the master's ``stop`` (or for the master to go away) and exits: 4 when it could
not start, 1 when a step failed, 0 after a normal stop.

Each hosted component holds the liveliness token ``@ctl/alive/<component>/<host>/<pid>``
(``cosim.bus.node_token``): whoever sees it go can say where the node ran. A node refuses to
start (exit 4, "duplicate node for C on host H (pid P) ...") while another node of one of its
components serves the run (its token is on the bus): a second node joining in the middle of a
run would otherwise get steps it never had the start of. A step message that does not fit (its
size is not that of the level's inputs, or its index is one already stepped) is ignored with
one line on stderr; only a gap ahead is a lost lockstep.

How a node tells what went away (one line in its log, its exit code):

- the master's token went while the router is up: ``the master went away; stopping`` with the
  master's host and pid (exit 8);
- nothing from the master (no step, no heartbeat: ``cosim.run.lockstep.HEARTBEAT``) for
  ``master_timeout`` s while the router answers a probe of the node's own token: the master is
  unreachable, its host or link cut off (exit 8);
- the router's session closed (zenoh's transport event), or the router answers no probe: the
  bus went away or is unreachable, naming the router's endpoint (exit 7).
"""

from __future__ import annotations

import json
import os
import socket
import sys
import threading
import time
from pathlib import Path
from time import perf_counter

import zenoh

from cosim.bus import (
    MASTER_TOKEN,
    BusWatch,
    close_session,
    control_key,
    done_name,
    node_token,
    open_session,
    parse_token,
    undeclare_all,
)
from cosim.fmi import DEFAULT_FMU_DIR, FmuError, capture_stderr, describe, resolve_fmus
from cosim.fmi.variables import check_variables
from cosim.run.backend import instantiate, startup_failure
from cosim.run.faults import ExitCode, StartupFailure
from cosim.run.lockstep import DONE_HEADER, PRIORITY, STEP_HEADER, doubles
from cosim.run.wiring import Wiring
from cosim.spec import Scenario

#: how long a failed node waits for the master's stop before it exits anyway, s
FAILED_LINGER = 10.0
#: the query parameter of a node asking whether another node of its component is there
DUPLICATE_CHECK = "duplicate-check"
#: how long that check waits for the bus to answer, s
DUPLICATE_TIMEOUT = 1.0
#: s without a step or a heartbeat of the master (once one came) before the node asks the
#: router whether it is the master or the bus that went (``cosim node --master-timeout``)
MASTER_TIMEOUT = 3.5
#: s the router has to answer that probe
PROBE_TIMEOUT = 1.0
#: s for zenoh's events to settle after the master's token went (the router's session
#: closing takes every token with it: then it is the bus that went, not the master)
GONE_GRACE = 0.3


class _Hosted:
    """One component inside a node: its FMU, its slice of the step messages, its last answer."""

    def __init__(self, sc: Scenario, wiring: Wiring, name: str, fmu_path: Path):
        self.name = name
        self.index = wiring.names.index(name)
        self.inputs = wiring.inputs[self.index]
        self.outputs = wiring.outputs[self.index]
        self.level = wiring.level_of(self.index)
        offset = 0
        for j in wiring.levels[self.level]:
            if j == self.index:
                break
            offset += len(wiring.inputs[j])
        lo = STEP_HEADER.size + 8 * offset
        self.in_slice = slice(lo, lo + 8 * len(self.inputs))
        self.in_struct = doubles(len(self.inputs))
        self.last_k = -1
        own = sc.only(name)
        try:
            descriptions = describe(own, {name: fmu_path})
        except FmuError as exc:
            raise startup_failure(sc, exc) from None
        check_variables(own, descriptions)
        # left in Initialization Mode: the master sets the connected inputs, then says exit
        self.fmu = instantiate(sc, name, {name: fmu_path}, descriptions, wiring, self.index,
                               initialize=False)  # fmt: skip
        self.initial = self.fmu.outputs()
        self.out_struct = doubles(len(self.outputs))
        self.init_pub = None

    def hello(self) -> bytes:
        return json.dumps(
            {
                "component": self.name,
                "inputs": self.inputs,
                "outputs": self.outputs,
                "initial": self.initial,
                "feedthrough": sorted(self.fmu.feedthrough()),
                "pid": os.getpid(),
                "host": socket.gethostname(),
            }
        ).encode()


class _Answer:
    """The hosted components of one stepping level and their one answer per step: key
    ``done/<their names, comma-separated>``, payload the step index, the doStep time and the
    outputs of each of them in turn (the last one kept for a repeated step)."""

    def __init__(self, hosted: list[_Hosted]):
        self.hosted = hosted
        self.name = done_name(c.name for c in hosted)
        self.out_struct = doubles(sum(len(c.outputs) for c in hosted))
        #: the least size of a step message of this level: up to the last input read here
        self.step_size = max(c.in_slice.stop for c in hosted)
        self.last_k = -1
        self.last_reply = b""
        self.pub = None


class Node:
    """Hosts one component of a scenario (or a few: ``component`` may be a list) and serves
    the master's lockstep commands. Each hosted component keeps its own hello, error key and
    liveliness token, so the master names a failing component as with one node each; the
    answer to a step is one message for all the components the node hosts in that level
    (fewer processes and fewer messages: fewer wake-ups per step on a machine with few cores).
    ``fmu_paths``: component -> FMU file (default: the scenario's ``fmu``, or the kind's FMU
    built into ``fmu_dir``)."""

    def __init__(
        self,
        sc: Scenario,
        component: str | list[str],
        run_id: str,
        fmu_paths: dict[str, Path] | None = None,
        *,
        fmu_dir: str | Path = DEFAULT_FMU_DIR,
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
        for c in fmu_paths or {}:
            if c not in wanted:
                raise ValueError(f"--fmu names {c!r}, which this node does not host ({wanted})")
        self.sc, self.run_id = sc, run_id
        self.name = ",".join(wanted)
        err = sys.stderr
        self.log = log or (lambda msg: print(f"cosim node {self.name}: {msg}", file=err))
        self.wiring = Wiring.from_scenario(sc)
        self.wanted = wanted
        self.stopped = threading.Event()
        self.exit_code = 0
        self.master_seen = threading.Event()
        self._own_session = session is None
        self.session = session or open_session(sc.bus.with_env())
        self.bus = BusWatch(self.session, sc.bus.with_env().connect)
        self._entities: list = []
        self._attention = threading.Event()  # the master's token went
        self._master_gone: float | None = None
        self._heard: float | None = None  # when the master was last heard (a step, a beat)
        self._master = "?"  # where the master runs: "host H, pid P" (from its heartbeat)
        self._steps = 0  # step messages served (for the idle timeout)
        self._ignored: set[str] = set()  # the kinds of step messages ignored (logged once)
        self.hosted: list[_Hosted] = []
        self.answers: dict[int, _Answer] = {}  # stepping level -> its hosted components
        #: why this node could not start: (component, StartupFailure), else None
        self.failure: tuple[str, StartupFailure] | None = None
        self._host(fmu_paths or {}, fmu_dir)

    def _host(self, fmu_paths: dict[str, Path], fmu_dir) -> None:
        sc = self.sc
        current = self.wanted[0]
        try:
            for current in self.wanted:
                path = fmu_paths.get(current)
                if path is None:
                    path = resolve_fmus(sc.only(current), fmu_dir)[current]
                self.hosted.append(_Hosted(sc, self.wiring, current, Path(path)))
        except StartupFailure as exc:
            self.failure = (current, exc)
        except (FmuError, ValueError) as exc:  # a kind, a file or a variable of this node
            self.failure = (current, StartupFailure(current, _reason(exc)))
        if self.failure is not None:
            for h in self.hosted:
                h.fmu.close()
            self.hosted.clear()
        for level in sorted({c.level for c in self.hosted}):
            self.answers[level] = _Answer([c for c in self.hosted if c.level == level])

    # ---- protocol
    def _on_ready(self, hosted: _Hosted, query: zenoh.Query) -> None:
        if DUPLICATE_CHECK not in str(query.parameters):  # another node's check is no master
            self.master_seen.set()
        query.reply(query.key_expr, hosted.hello())

    def _on_ready_failed(self, query: zenoh.Query) -> None:
        if DUPLICATE_CHECK not in str(query.parameters):
            self.master_seen.set()
        name, exc = self.failure
        body = {"component": name, "error": exc.reason, "where": exc.where,
                "parameter": exc.parameter}  # fmt: skip
        query.reply(query.key_expr, json.dumps(body).encode())

    def _on_init(self, sample: zenoh.Sample) -> None:
        """Initialization Mode: set one component's inputs, or leave it (every component);
        answer the outputs (lockstep's init message)."""
        body = json.loads(sample.payload.to_bytes())
        if "heartbeat" in body:
            self._heard = time.monotonic()
            self._master = f"host {body.get('host', '?')}, pid {body.get('pid', '?')}"
            return
        if self.stopped.is_set() or self.exit_code:
            return
        self._heard = time.monotonic()
        k = -1 - int(body["seq"])
        for c in self.hosted:
            if not body.get("exit") and body.get("component") != c.name:
                continue
            try:
                if body.get("exit"):
                    c.fmu.exit_initialization()
                else:
                    c.fmu.set_inputs([float(x) for x in body["inputs"]])
                out = c.fmu.outputs()
            except (FmuError, ValueError) as exc:
                self._fail(c, _reason(exc))
                return
            c.init_pub.put(DONE_HEADER.pack(k, 0.0) + c.out_struct.pack(*out))

    def _on_step(self, sample: zenoh.Sample) -> None:
        if self.stopped.is_set() or self.exit_code:
            return
        self._heard = time.monotonic()
        data = sample.payload.to_bytes()
        if len(data) < STEP_HEADER.size:
            return self._ignore(f"a step message of {len(data)} bytes")
        k, level, t, h = STEP_HEADER.unpack_from(data)
        self._steps += 1
        answer = self.answers.get(level)
        if answer is None:
            return
        if len(data) < answer.step_size:
            return self._ignore(f"a step message of {len(data)} bytes for level {level}, "
                                f"whose inputs need {answer.step_size}")  # fmt: skip
        if k == answer.last_k:  # a resent step: the same answer again
            answer.pub.put(answer.last_reply)
            return
        if k < answer.last_k:
            return self._ignore(f"step {k}, after step {answer.last_k}")
        outputs: list[float] = []
        t0 = perf_counter()
        for c in answer.hosted:
            if k != c.last_k + 1:
                self._fail(c, f"step {k} received after step {c.last_k} (lost lockstep)")
                return
            try:
                outputs += c.fmu.do_step(t, h, c.in_struct.unpack(data[c.in_slice]))
            except FmuError as exc:
                self._fail(c, exc.reason)
                return
            c.last_k = k
        compute = perf_counter() - t0
        answer.last_k = k
        answer.last_reply = DONE_HEADER.pack(k, compute) + answer.out_struct.pack(*outputs)
        answer.pub.put(answer.last_reply)

    def _ignore(self, what: str) -> None:
        """A step message that does not fit: one line (the first of each kind), no answer."""
        kind = what.split(" of ")[0]
        if kind not in self._ignored:
            self._ignored.add(kind)
            self.log(f"warning: ignored {what}: not from this run's master")

    def _fail(self, hosted: _Hosted, reason: str) -> None:
        """Tell the master (it names the component and stops the run), then wait for stop."""
        self.log(f"error: component {hosted.name!r}: {reason}")
        self.exit_code = ExitCode.FAILED
        self._failed_at = time.monotonic()
        self.session.put(control_key(self.run_id, "error", hosted.name), reason.encode(),
                         priority=PRIORITY)  # fmt: skip

    def _on_stop(self, sample: zenoh.Sample) -> None:
        self.stopped.set()

    def _on_master_alive(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self.master_seen.set()
        elif sample.kind == zenoh.SampleKind.DELETE and not self.stopped.is_set():
            self._master_gone = time.monotonic()  # the bus, or the master? ``_wait`` tells
            self._attention.set()

    def _declare(self) -> None:
        s, run = self.session, self.run_id
        self._entities += [
            s.declare_subscriber(control_key(run, "stop"), self._on_stop),
            s.liveliness().declare_subscriber(
                control_key(run, "alive", MASTER_TOKEN), self._on_master_alive, history=True
            ),
        ]
        if self.failure is not None:
            for name in self.wanted:
                self._entities.append(
                    s.declare_queryable(control_key(run, "ready", name), self._on_ready_failed)
                )
            return
        for answer in self.answers.values():
            answer.pub = s.declare_publisher(
                control_key(run, "done", answer.name),
                congestion_control=zenoh.CongestionControl.BLOCK,
                express=True,
                priority=PRIORITY,
            )
            self._entities.append(answer.pub)
        self._entities.append(s.declare_subscriber(control_key(run, "step"), self._on_step))
        self._entities.append(s.declare_subscriber(control_key(run, "init"), self._on_init))
        for c in self.hosted:
            c.init_pub = s.declare_publisher(control_key(run, "done", c.name),
                                             congestion_control=zenoh.CongestionControl.BLOCK,
                                             priority=PRIORITY)  # fmt: skip
            self._entities.append(c.init_pub)
            self._entities.append(
                s.declare_queryable(
                    control_key(run, "ready", c.name), lambda q, c=c: self._on_ready(c, q)
                )
            )
            self._entities.append(s.liveliness().declare_token(node_token(run, c.name)))

    def serve(self, wait_timeout: float = 120.0, idle_timeout: float = 60.0,
              master_timeout: float = MASTER_TIMEOUT) -> int:  # fmt: skip
        """Serve until stopped; gives up after ``wait_timeout`` s without a master or
        ``idle_timeout`` s without a step once running; stops when the master or the bus
        went away (after ``master_timeout`` s without hearing the master, see the module
        docstring). Returns the exit code."""
        self.master_timeout = master_timeout
        other = self.duplicate()
        if other:
            self.log(f"error: {other}")
            self.exit_code = ExitCode.STARTUP
            self.close()
            return self.exit_code
        if self.failure is not None:  # said before the master can hear it (and end us)
            self.log(f"error: {self.failure[1]}")
            self.exit_code = ExitCode.STARTUP
            self._failed_at = time.monotonic()
        self._declare()
        if self.failure is None:
            n_in = sum(len(c.inputs) for c in self.hosted)
            n_out = sum(len(c.outputs) for c in self.hosted)
            self.log(f"ready (run {self.run_id}, inputs {n_in}, outputs {n_out})")
        try:
            with capture_stderr(self._note):
                self._wait(wait_timeout, idle_timeout)
                if self._master_gone is not None and not self.stopped.is_set():
                    self._gone()
        except KeyboardInterrupt:
            self.exit_code = ExitCode.INTERRUPTED
        finally:
            self.close()
        return self.exit_code

    def duplicate(self) -> str:
        """Why this node must not start: another node of one of its components serves the
        run already (its liveliness token is on the bus), named with the host and pid of its
        token; '' when there is none."""
        s, run = self.session, self.run_id
        for name in self.wanted:
            tokens = [str(r.ok.key_expr) for r in s.liveliness().get(
                control_key(run, "alive", name, "**"), timeout=DUPLICATE_TIMEOUT)
                if r.ok is not None]  # fmt: skip
            if not tokens:
                continue
            _, host, pid = parse_token(tokens[0]) or (name, "?", "?")
            return (f"duplicate node for {name} on host {host} (pid {pid}): it serves run "
                    f"{run} already (its liveliness token {tokens[0]} is on the bus); not "
                    "starting another")  # fmt: skip
        return ""

    def _wait(self, wait_timeout: float, idle_timeout: float) -> None:
        start = time.monotonic()
        seen, last_change = -1, start
        while not self.stopped.is_set():
            self._attention.wait(0.2)
            if self.stopped.is_set():
                return
            now = time.monotonic()
            if self._master_gone is not None:
                return  # ``_gone`` says why
            if self.exit_code:
                if now - self._failed_at > FAILED_LINGER:
                    return  # the master never said stop: it heard us or it is gone
                continue
            heard = self._heard
            if heard is not None and now - heard > self.master_timeout:
                if self._unreachable(now - heard):
                    return
                continue
            if not self.master_seen.is_set() and now - start > wait_timeout:
                self.log(f"error: no master for run {self.run_id} within {wait_timeout:g} s")
                self.exit_code = ExitCode.FAILED
                return
            if self._steps != seen:
                seen, last_change = self._steps, now
            elif self.master_seen.is_set() and now - last_change > idle_timeout:
                self.log(f"error: no step for {idle_timeout:g} s; stopping")
                self.exit_code = ExitCode.FAILED
                return

    def _end(self, code: int, line: str) -> None:
        self.log(f"error: {line}")
        self.exit_code = code

    def _own_token(self) -> str:
        name = self.hosted[0].name if self.hosted else self.wanted[0]
        return node_token(self.run_id, name)

    def _gone(self) -> None:
        """The master's token went: the master, or the router's session closing with it?"""
        deadline = self._master_gone + GONE_GRACE
        while self.bus.had_router() and not self.bus.lost() and time.monotonic() < deadline:
            time.sleep(0.02)
        failed = self.exit_code  # a failed node waiting for stop: its code stays
        if self.bus.lost():
            line = (f"the bus went away: the zenoh router at {self.bus.endpoint()} closed the "
                    "session (killed, or the link to it closed); stopping")  # fmt: skip
            code = ExitCode.BUS_LOST
        else:
            up = (f" while the router at {self.bus.endpoint()} answers"
                  if self.bus.had_router() else "")  # fmt: skip
            line = (f"the master went away; stopping (its liveliness token went{up}; the "
                    f"master ran on {self._master})")  # fmt: skip
            code = ExitCode.MASTER_LOST
        if failed:
            self.log(f"note: {line}")
        else:
            self._end(code, line)

    def _unreachable(self, silent: float) -> bool:
        """Nothing from the master for ``silent`` s: probe the router; say which went (True),
        or nothing when the master spoke again meanwhile (False)."""
        heard = self._heard
        ok = self.bus.probe(self._own_token(), PROBE_TIMEOUT)
        if self._heard != heard or self.stopped.is_set():
            return False
        if not ok or self.bus.lost():
            self._end(ExitCode.BUS_LOST, f"the bus is unreachable: the zenoh router at "
                      f"{self.bus.endpoint()} does not answer (frozen, or this host cut off "
                      f"from it); nothing from the master for {silent:.1f} s; stopping")
        else:
            self._end(ExitCode.MASTER_LOST, f"the master is unreachable: nothing from it for "
                      f"{silent:.1f} s while the router at {self.bus.endpoint()} answers (the "
                      f"master's host or its link cut off, or the master frozen); the master "
                      f"ran on {self._master}; stopping")
        return True

    def _note(self, text: str) -> None:
        for c in self.hosted:
            c.fmu._note(text)

    def close(self) -> None:
        self.stopped.set()
        undeclare_all(self._entities)
        self.bus.close()
        for c in self.hosted:
            c.fmu.close()
        if self._own_session:  # a lost bus has nobody to say goodbye to: no wait for it
            close_session(self.session, 0.1 if self.exit_code == ExitCode.BUS_LOST else 2.0)


def _reason(exc: Exception) -> str:
    return exc.reason if isinstance(exc, FmuError) else str(exc)
