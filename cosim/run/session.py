"""One run's set-up, done once: the FMUs resolved (built when stale) and checked against the
scenario, the zenoh bus opened, the run id claimed; then the run, local or distributed.

``cosim run``, ``cosim export-ssp`` and the benchmarks all go through ``RunSession``::

    with RunSession(load_scenario("quad_cube")) as s:
        record = s.run()                        # every FMU in this process
        record = s.run(backend="native")        # the same FMUs, stepped by the C loop
        record = s.run(distributed=True)        # one node process per component

A distributed run hands each node the FMU files resolved here, so no node builds or resolves
again; each node checks only its own component's variables.
"""

from __future__ import annotations

import subprocess
from collections.abc import Callable, Sequence
from pathlib import Path

from cosim.bus import claim_run, close_session, describe, open_bus, resolve_config
from cosim.fmi import DEFAULT_FMU_DIR, resolve_fmus, validate_with_fmus
from cosim.fmi.variables import algebraic_loop, loop_text, resolve_units
from cosim.results import RowSink, RunRecord
from cosim.run.backend import LocalBackend
from cosim.run.faults import StopRequest
from cosim.run.history import HistoryBus
from cosim.run.lockstep import LockstepBackend
from cosim.run.master import Master, make_run_id
from cosim.run.native import NativeBackend
from cosim.run.spawn import check_groups, spawn_nodes, stop_processes
from cosim.run.strings import check_distributed
from cosim.spec import Scenario

#: local backends: ``python`` (``LocalBackend``: the master's loop in Python, one fmpy call
#: per FMI function) and ``native`` (``NativeBackend``: the same instances, stepped in C)
BACKENDS = {"python": LocalBackend, "native": NativeBackend}


def check_backend(backend: str, distributed: bool, flag: str = "backend") -> None:
    """``ValueError`` in one line for an unknown backend, or a local one asked to run
    distributed."""
    if backend not in BACKENDS:
        raise ValueError(f"{flag} must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if distributed and backend != "python":
        raise ValueError(
            f"{flag} {backend} steps every FMU in this process: it cannot be combined with "
            "a distributed run (the nodes step their own FMUs)"
        )


class ProgressBar:
    """A row sink that draws a tqdm progress bar on stderr."""

    def __init__(self, desc: str):
        self.desc, self.bar = desc, None

    def open(self, record: RunRecord) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=len(record.data) - 1, unit="step", desc=self.desc, leave=True)

    def rows(self, record: RunRecord, start: int, stop: int) -> None:
        self.bar.update(stop - start)

    def close(self, record: RunRecord) -> None:
        if self.bar is not None:
            self.bar.close()


class BusRecord:
    """A row sink that puts what the run used of the bus (``cosim.bus.describe``: mode, zenoh
    config file, endpoints) into the record before the other sinks see it (run.json)."""

    def __init__(self, bus: dict):
        self.bus = bus

    def open(self, record: RunRecord) -> None:
        record.bus = dict(self.bus)

    def rows(self, record: RunRecord, start: int, stop: int) -> None:
        pass

    def close(self, record: RunRecord) -> None:
        pass


class RunSession:
    """Resolve and validate the FMUs of ``sc`` once; open the bus once (when a run needs it).

    ``fmu_paths`` (component -> file) skips the resolution; ``fmu_dir`` is where FMUs of a
    ``kind`` are built. Raises ``ScenarioError`` / ``FmuError`` naming ``file:line``.
    """

    def __init__(
        self,
        sc: Scenario,
        *,
        fmu_dir: str | Path = DEFAULT_FMU_DIR,
        fmu_paths: dict[str, Path] | None = None,
    ):
        self.fmu_paths = dict(fmu_paths) if fmu_paths else resolve_fmus(sc, fmu_dir)
        self.descriptions = validate_with_fmus(sc, self.fmu_paths)
        # the connections' unit conversions folded into their factor and offset: every
        # backend applies them where it gathers the inputs (the nodes get computed inputs)
        self.sc = sc = resolve_units(sc, self.descriptions)
        #: what the user should know before the run (one line each): an algebraic loop under
        #: Jacobi (Gauss-Seidel refuses one in ``validate_with_fmus``)
        self.notes: list[str] = []
        loop = algebraic_loop(sc, self.descriptions) if sc.coupling == "jacobi" else None
        if loop:
            self.notes.append(
                f"{sc.where(('connections', loop[0]))}: algebraic loop {loop_text(sc, loop)}: "
                "under Jacobi each of its inputs is the value of the last communication point "
                "(a one-step lag at every step); write one connection with '~>' to say so"
            )
        self.bus_config = sc.bus.with_env()
        self._session = None
        self._bus_lost = False  # the last run lost its bus: closing the session is moot
        self.endpoints: tuple[str, ...] = ()
        self.connected: tuple[str, ...] = ()  # the endpoints the session connected to

    def bus(self):
        """The zenoh session (opened on first use; ``BusError`` names a refused endpoint)."""
        if self._session is None:
            self.bus_config = resolve_config(self.bus_config)  # its zenoh config file, if any
            opened = open_bus(self.bus_config)
            self._session, self.endpoints, self.connected = opened.session, opened.listen, \
                opened.connect  # fmt: skip
        return self._session

    def _history_bus(self, session) -> HistoryBus | None:
        """Where the run's history process joins the bus -- when its session connected to a
        router or to peers (transports it shares with others: a long history answer there
        could hold up what else they carry; docs/multihost.md, "Bounded clients") -- else
        None: a session that only listens (the default ``cosim run``: its own socket in a
        0700 folder, each watcher on a transport of its own, no lockstep on it) keeps the
        history in the master's session, and its stepping the core a process beside it
        would take (on a 2-core machine the quad's stepping was 10-30 % slower with one)."""
        if session is None or not self.connected:
            return None
        return HistoryBus.of(self.bus_config, self.endpoints)

    def run(
        self,
        *,
        distributed: bool = False,
        backend: str = "python",
        run_id: str | None = None,
        publish_every: int | None = None,
        initial_inputs: str = "outputs",
        step_timeout: float = 4.0,
        progress: bool = False,
        stop: StopRequest | None = None,
        sinks: Sequence[RowSink] = (),
        on_stepping: Callable[[], None] | None = None,
        on_stall: Callable[[RunRecord], None] | None = None,
        spawn: bool = True,
        groups: list[list[str]] | str | None = None,
        startup_timeout: float = 60.0,
        log_dir: Path | None = None,
        real_time: float | None = None,
    ) -> RunRecord:
        """Run the scenario once (see ``Master`` for the arguments: ``real_time`` paces it to
        that factor of the wall clock); locally with ``backend``
        (``BACKENDS``); distributed: one node per component (or per group of ``groups``;
        ``"auto"``: ``cosim.run.spawn.auto_groups``), spawned here unless ``spawn=False``."""
        sc = self.sc
        check_backend(backend, distributed)
        if distributed:
            check_distributed(sc)
            if sc.events:
                from cosim.run.events import check_distributed as check_events
                from cosim.run.wiring import Wiring

                check_events(sc, Wiring.from_scenario(sc))
        run_id = run_id or make_run_id(sc.name)
        every = sc.bus.publish_every if publish_every is None else publish_every
        mode = "distributed" if distributed else BACKENDS[backend].mode
        if distributed and spawn:
            _once_per_process(check_groups(sc, groups), self.descriptions)
        session = self.bus() if (distributed or every) else None
        token = claim_run(session, run_id) if session is not None else None
        procs: dict[str, subprocess.Popen] = {}
        try:
            if distributed:
                procs, logs = self._spawn(run_id, groups, log_dir) if spawn else ({}, {})
                stepper = LockstepBackend(sc, run_id, session, step_timeout=step_timeout,
                                          startup_timeout=startup_timeout, processes=procs,
                                          logs=logs, endpoints=self.connected)  # fmt: skip
            else:
                stepper = BACKENDS[backend](sc, self.fmu_paths, self.descriptions)
            used = describe(self.bus_config, self.endpoints, self.connected)
            tables = {n: {v.name: v for v in md.modelVariables}
                      for n, md in self.descriptions.items()}  # fmt: skip
            bus = [BusRecord(used)] if session else []
            all_sinks = [*bus, *sinks, *([ProgressBar(f"{sc.name} ({mode})")] if progress else [])]
            master = Master(sc, stepper, run_id=run_id, session=session,
                            initial_inputs=initial_inputs, step_timeout=step_timeout,
                            publish_every=every, stop=stop, sinks=all_sinks,
                            on_stepping=on_stepping, on_stall=on_stall,
                            real_time=real_time, control_tables=tables,
                            history_bus=self._history_bus(session))  # fmt: skip
            record = master.run()
            self._bus_lost = record.status == "bus-lost"
            return record
        except BaseException:
            stop_processes(procs, timeout=0.5)
            raise
        finally:
            if token is not None:
                token.undeclare()

    def _spawn(self, run_id: str, groups, log_dir: Path | None):
        cfg = self.bus_config
        concrete = tuple(e for e in self.endpoints if not e.endswith(":0"))
        connect = concrete or cfg.connect
        if not connect:
            raise ValueError(
                "bus listen endpoints need a concrete port for the spawned nodes to connect "
                f"to, got {self.endpoints}"
            )
        return spawn_nodes(
            self.sc,
            run_id,
            connect,
            fmu_paths=self.fmu_paths,
            bus_mode="client" if cfg.mode == "client" else "peer",
            log_dir=log_dir,
            low_latency=cfg.low_latency,
            groups=groups,
            zenoh_config=cfg.config,
        )

    def close(self) -> None:
        if self._session is not None:  # bounded: a router cut off makes zenoh wait
            close_session(self._session, 0.1 if self._bus_lost else 2.0)
            self._session = None

    def __enter__(self) -> RunSession:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _once_per_process(groups: list[list[str]], descriptions: dict) -> None:
    """Two components of one FMU that may be instantiated only once per process
    (``canBeInstantiatedOnlyOncePerProcess``) cannot share a node: ``ValueError`` naming
    them."""
    for group in groups:
        seen: dict[str, str] = {}
        for name in group:
            md = descriptions.get(name)
            offered = [e for e in (md.coSimulation, md.modelExchange) if e is not None] \
                if md is not None else []  # fmt: skip
            if not any(getattr(e, "canBeInstantiatedOnlyOncePerProcess", False) for e in offered):
                continue
            other = seen.setdefault(str(md.guid), name)
            if other != name:
                raise ValueError(
                    f"node groups: {other} and {name} use {md.modelName}, which can be "
                    "instantiated only once per process (canBeInstantiatedOnlyOncePerProcess): "
                    "put them in different node groups"
                )


def run_local(sc: Scenario, fmu_paths: dict[str, Path] | None = None, *,
              fmu_dir: str | Path = DEFAULT_FMU_DIR, **kwargs) -> RunRecord:  # fmt: skip
    """Resolve the FMUs and run ``sc`` in this process."""
    with RunSession(sc, fmu_dir=fmu_dir, fmu_paths=fmu_paths) as s:
        return s.run(**kwargs)


def run_distributed(sc: Scenario, fmu_paths: dict[str, Path] | None = None, *,
                    fmu_dir: str | Path = DEFAULT_FMU_DIR, **kwargs) -> RunRecord:  # fmt: skip
    """Resolve the FMUs and run ``sc`` with one node process per component."""
    with RunSession(sc, fmu_dir=fmu_dir, fmu_paths=fmu_paths) as s:
        return s.run(distributed=True, **kwargs)
