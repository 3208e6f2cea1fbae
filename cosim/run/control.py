"""Live control of a running co-simulation: ``cosim ctl RUN set C.P=V | override C.IN=V [--for
T] | pause | resume | stop``.

The master of a run with a bus declares a queryable on ``cosim/<run>/@ctl/command``. A command
is a query whose payload is JSON — ``{"op": "set", "target": "motor_3.efficiency", "value":
0.6}``, ``{"op": "override", "target": "motor_3.omega_ref", "value": 0, "for": 0.5}``,
``{"op": "pause"}``, ``{"op": "resume"}``, ``{"op": "stop"}``. It is checked at once (a
parameter that is not tunable, an input that does not exist, a bad value: the reply is an error
naming it, and nothing changes), then applied at the next communication point the master stops
at (at most a chunk of steps later, ``CHUNK_TIME`` of wall time), and answered with the
simulated time it took effect. Applied commands are recorded like scripted events ("cosim
ctl" in run.json's ``events``, summary.md, the plots and ``cosim/<run>/@event``). While paused,
the master waits (no core busy), its real-time pacing shifted by the pause; ``stop`` ends the
run with its rows (status ``stopped-by-event``). A command that arrives after the run ended is
answered "the run has ended". Under ``cosim bus certs`` only the master and the ``control``
identity may reach the key (cosim/buscerts.py).
"""

from __future__ import annotations

import json
import math
import queue
import threading

from cosim.spec import Scenario
from cosim.spec.scenario import parse_signal

OPS = ("set", "override", "pause", "resume", "stop")


def command_key(run_id: str) -> str:
    return f"cosim/{run_id}/@ctl/command"


def parse_command(payload: bytes | str) -> dict:
    """The command of a query's JSON payload, its fields checked (``ValueError`` naming the
    field otherwise)."""
    try:
        cmd = json.loads(payload or b"{}")
    except ValueError as exc:
        raise ValueError(f"a command is JSON: {exc}") from None
    if not isinstance(cmd, dict) or cmd.get("op") not in OPS:
        raise ValueError(f"op must be one of {', '.join(OPS)}, got {cmd!r}")
    op = cmd["op"]
    if op in ("set", "override"):
        sig = parse_signal(str(cmd.get("target", "")))
        if sig is None or not sig[1]:
            raise ValueError(f"{op}: target must be 'component.variable', got "
                             f"{cmd.get('target')!r}")  # fmt: skip
        value = cmd.get("value")
        if op == "override" and (isinstance(value, bool) or not isinstance(value, int | float)):
            raise ValueError(f"override: the value must be a number, got {value!r}")
        if not isinstance(value, bool | int | float | str) or (
                isinstance(value, float) and not math.isfinite(value)):  # fmt: skip
            raise ValueError(f"{op}: the value must be a finite number, a boolean or a string, "
                             f"got {value!r}")  # fmt: skip
        duration = cmd.get("for")
        if duration is not None and (op != "override" or isinstance(duration, bool) or
                                     not isinstance(duration, int | float) or
                                     not (math.isfinite(duration) and duration > 0)):  # fmt: skip
            raise ValueError(f"for: a duration > 0 s of an override, got {duration!r}")
        cmd["component"], cmd["variable"] = sig
    return cmd


class ControlServer:
    """The master's side: the queryable, the queue of checked commands, their replies."""

    def __init__(self, session, run_id: str, sc: Scenario, tables: dict[str, dict]):
        self.sc, self.tables = sc, tables
        self.queue: queue.Queue = queue.Queue()
        self.paused = False
        self.closed = False
        self._lock = threading.Lock()
        self._arrived = threading.Event()
        self.queryable = session.declare_queryable(command_key(run_id), self._on_query)

    def _check(self, cmd: dict) -> None:
        if cmd["op"] not in ("set", "override"):
            return
        comp, name = cmd["component"], cmd["variable"]
        names = [c.name for c in self.sc.components]
        if comp not in names:
            raise ValueError(f"unknown component {comp!r} (components: {', '.join(names)})")
        v = self.tables.get(comp, {}).get(name)
        if cmd["op"] == "set":
            if v is None or v.causality != "parameter":
                raise ValueError(f"set: unknown parameter {comp}.{name}")
            if v.variability != "tunable":
                raise ValueError(f"set: {comp}.{name} is a {v.variability} parameter: only "
                                 "tunable parameters change while a run goes (FMI)")
        elif v is None or v.causality != "input":
            raise ValueError(f"override: {comp}.{name} is not an input of the FMU")

    def _on_query(self, query) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        try:
            cmd = parse_command(payload)
            self._check(cmd)
        except ValueError as exc:
            query.reply(query.key_expr, json.dumps({"error": str(exc)}))
            query.drop()
            return
        with self._lock:
            if self.closed:
                query.reply(query.key_expr, json.dumps({"error": "the run has ended"}))
                query.drop()
                return
            self.queue.put((cmd, query))
            self._arrived.set()

    def apply(self, k: int, runner) -> bool:
        """The commands waiting, applied at communication point ``k`` through ``runner`` (the
        master's ``EventRunner``); True for a stop."""
        t = self.sc.point(k)
        stop = False
        while True:
            try:
                cmd, query = self.queue.get_nowait()
            except queue.Empty:
                return stop
            op = cmd["op"]
            try:
                if op in ("set", "override"):
                    what = runner.live(k, op, cmd["component"], cmd["variable"],
                                       cmd["value"], cmd.get("for"))  # fmt: skip
                else:
                    what = op
                    self.paused = op == "pause" or (self.paused and op != "resume")
                    stop = stop or op == "stop"
                    runner.note(k, op)
                query.reply(query.key_expr, json.dumps({"applied_at": t, "what": what}))
            except Exception as exc:  # noqa: BLE001 - the run goes on; the sender is told
                query.reply(query.key_expr, json.dumps({"error": f"{type(exc).__name__}: {exc}"}))
            query.drop()

    def wait(self, timeout: float) -> None:
        """While paused: block until a command comes (or ``timeout`` s)."""
        if self.queue.empty():
            self._arrived.wait(timeout)
        self._arrived.clear()

    def close(self) -> None:
        with self._lock:
            self.closed = True
        self.queryable.undeclare()
        while True:
            try:
                _, query = self.queue.get_nowait()
            except queue.Empty:
                break
            query.reply(query.key_expr, json.dumps({"error": "the run has ended"}))
            query.drop()
