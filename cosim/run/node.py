"""The node side of a distributed run: hosts one component (or a few) and serves the master's
lockstep commands (the protocol is in ``cosim.run.lockstep``).

A node that cannot start its FMU (unreadable file, a parameter the model rejects) still joins
the bus and answers the master's hello with the reason, so the master names it in one line;
a node whose FMU fails in a step sends the reason on ``@ctl/error/<component>``. Either way it
then waits for the master's ``stop`` (or for the master to go away) and exits: 4 when it could
not start, 1 when a step failed, 0 after a normal stop.

A node refuses to start (exit 4, "duplicate node for C on host H ...") while another node of
one of its components serves the run (its liveliness token is on the bus): a second node
joining in the middle of a run would otherwise get steps it never had the start of. A step
message that does not fit (its size is not that of the level's inputs, or its index is one
already stepped) is ignored with one line on stderr; only a gap ahead is a lost lockstep.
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

from cosim.bus import MASTER_TOKEN, control_key, done_name, open_session, undeclare_all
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
        self._entities: list = []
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
        if self.stopped.is_set() or self.exit_code:
            return
        body = json.loads(sample.payload.to_bytes())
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
            if not self.exit_code:
                self.log("error: the master went away; stopping")
                self.exit_code = ExitCode.FAILED
            self.stopped.set()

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
            self._entities.append(s.liveliness().declare_token(control_key(run, "alive", c.name)))

    def serve(self, wait_timeout: float = 120.0, idle_timeout: float = 60.0) -> int:
        """Serve until stopped; gives up after ``wait_timeout`` s without a master or
        ``idle_timeout`` s without a step once running. Returns the exit code."""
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
        except KeyboardInterrupt:
            self.exit_code = ExitCode.INTERRUPTED
        finally:
            self.close()
        return self.exit_code

    def duplicate(self) -> str:
        """Why this node must not start: another node of one of its components serves the
        run already (its liveliness token is on the bus), named with its host and pid from
        its hello; '' when there is none."""
        s, run = self.session, self.run_id
        for name in self.wanted:
            token = control_key(run, "alive", name)
            if not any(r.ok is not None for r in s.liveliness().get(token,
                                                                  timeout=DUPLICATE_TIMEOUT)):
                continue
            where = ""
            for reply in s.get(f"{control_key(run, 'ready', name)}?{DUPLICATE_CHECK}",
                               timeout=DUPLICATE_TIMEOUT):  # fmt: skip
                if reply.ok is not None:
                    try:
                        hello = json.loads(reply.ok.payload.to_bytes())
                        where = f" on host {hello.get('host', '?')} (pid {hello.get('pid', '?')})"
                    except (ValueError, AttributeError):
                        pass
                    break
            return (f"duplicate node for {name}{where}: it serves run {run} already (its "
                    f"liveliness token {token} is on the bus); not starting another")  # fmt: skip
        return ""

    def _wait(self, wait_timeout: float, idle_timeout: float) -> None:
        start = time.monotonic()
        seen, last_change = -1, start
        while not self.stopped.wait(0.2):
            now = time.monotonic()
            if self.exit_code:
                if now - self._failed_at > FAILED_LINGER:
                    return  # the master never said stop: it heard us or it is gone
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

    def _note(self, text: str) -> None:
        for c in self.hosted:
            c.fmu._note(text)

    def close(self) -> None:
        self.stopped.set()
        undeclare_all(self._entities)
        for c in self.hosted:
            c.fmu.close()
        if self._own_session:
            try:
                self.session.close()
            except Exception:  # noqa: BLE001
                pass


def _reason(exc: Exception) -> str:
    return exc.reason if isinstance(exc, FmuError) else str(exc)
