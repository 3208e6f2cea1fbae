"""Execution: independent cases in batches, as tasks of a Dask cluster — or in this process
when the work is too small for a cluster to pay.

A *runner* is a picklable callable ``runner(case) -> result``; with a ``failed(case, message)``
method it also makes the result of a case whose task failed as a whole (a worker lost more
often than Dask retries). :func:`execute` runs ``cases`` through it:

- ``workers=1`` (and no scheduler): one after another in this process (the same runner and
  batches, no cluster);
- otherwise ``dask.distributed``: a ``LocalCluster`` of ``workers`` processes with one thread
  each (default: one per core) that only its own processes can reach (Dask's temporary TLS
  credentials, ``cosim.sweep.security.temporary``; every port on 127.0.0.1; no dashboard
  unless ``dashboard``, then on 127.0.0.1), or the scheduler at ``scheduler``
  (``tls://host:port`` with ``security``, ``cosim.sweep.security.load``; ``tcp://`` only with
  ``insecure``; the ``COSIM_DASK_SCHEDULER`` environment variable is read by the command
  line). The runner goes
  to every worker once, as a worker plugin (``cosim.sweep.plugin.RunnerPlugin``: the scheduler
  installs it on every worker that joins, a restarted one included): whatever it holds — for a
  scenario sweep the bytes of every FMU and the scenario — travels through Dask, so a worker
  needs this package installed, not this checkout or its files. Each task is a batch of
  cases; tasks are submitted as workers free up (at most two per worker waiting), and the batch
  size follows the measured case time (``TASK_TIME`` s per task, once the first cases are
  back), so scheduling overhead stays small for short cases and results come back at most
  about ``TASK_TIME`` s after they were computed. A task whose worker died is run again by
  Dask's scheduler (on another or the restarted worker, until it has killed
  ``distributed.scheduler.allowed-failures`` workers, 3 by default: then its cases are failed
  with that error); a task that raised is retried ``RETRIES`` times. A local cluster that has
  had no worker for ``NO_WORKER_TIMEOUT`` s (a restart that failed) raises :class:`ClusterLost`.

``on_results(items)`` receives every finished case as ``(index, result, seconds, worker)`` as
they come (``seconds``: the wall time of ``runner(case)`` on its worker). Interrupted
(``KeyboardInterrupt``), the futures are cancelled and the cluster closed before it propagates.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from cosim.sweep.batch import run_batch

#: wall time a task aims at once the case time is known [s] (a case's row is back at most
#: about this long after it was computed)
TASK_TIME = 1.0
#: largest batch (cases per task)
MAX_BATCH = 256
#: Dask retries of a task that raised (a dead worker is the scheduler's allowed-failures)
RETRIES = 2
#: tasks waiting per worker
QUEUE_PER_WORKER = 2
#: a local cluster without a worker this long has lost them for good [s]: a nanny restarts a
#: dead worker within seconds, but one whose restart failed (Dask logs it and goes on) leaves
#: the cluster empty, and the tasks would wait for a worker forever
NO_WORKER_TIMEOUT = 120.0
#: how often a wait for a result looks at the cluster [s]
RESULT_POLL = 1.0
#: a --scheduler whose connection has been down this long is gone [s] (Dask's client tries to
#: reconnect meanwhile; the driver then stops with the rows received kept for --resume)
SCHEDULER_LOST_TIMEOUT = 5.0
#: Dask's loggers whose messages about a lost scheduler connection (tracebacks of its
#: reconnection attempts; ``distributed.batched``'s "Batched Comm Closed" with the traceback
#: of a write under way when the scheduler went) the driver replaces by its one line
QUIET_LOGGERS = ("distributed.client", "distributed.utils", "distributed.comm.tcp",
                 "distributed.core", "distributed.batched")  # fmt: skip
#: the Dask event a worker's plugin logs when it refuses to run the sweep (another version)
REFUSED_TOPIC = "cosim-refused"

#: Dask settings of the local cluster that leave its workers' processes as a plain process
#: and take as little of the machine as Dask allows (benchmarks/sweep_throughput.py,
#: docs/sweep.md "Measured"):
#: - the nanny sets ``MALLOC_TRIM_THRESHOLD_=65536`` in a worker's environment by default
#:   (to give memory back to the system), which turns off glibc's adaptive mmap threshold:
#:   every array above 128 kB (a case's record, each column temporary of its metrics) is then
#:   mapped, page-faulted and unmapped again; ``cosim.results.metrics`` took 10.4 ms per
#:   quad_cube case on a worker against 3.8 ms with glibc's defaults, the finiteness check 2.0
#:   against 0.8 ms (unset: the worker inherits the driver's environment as is);
#: - the statistical profiler samples the worker's thread every 10 ms (its dashboard page);
#: - a worker imports the modules a case runs as it starts (``cosim.sweep.plugin.dask_setup``,
#:   within the cluster's start-up), not when the runner is unpickled and its first case runs
#:   (0.2 s of imports, which every worker paid within the sweep's time);
#: - every process of the cluster measures its event loop's latency every 20 ms by default
#:   (``distributed.admin.tick``: a warning when a loop is blocked for 3 s): every second
#:   here. The driver's event loop thread (the local scheduler and the client) took 60-70 ms
#:   of CPU per second of an idle cluster with 2 workers, 20-30 ms with this;
#: - no work stealing: at most ``QUEUE_PER_WORKER`` tasks wait per worker, sized to end
#:   together (its periodic balancing took about 10 ms of the 60-70).
LEAN_CLUSTER = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                "distributed.worker.profile.enabled": False,
                "distributed.worker.preload": ["cosim.sweep.plugin"],
                "distributed.admin.tick.interval": "1s",
                "distributed.scheduler.work-stealing": False}  # fmt: skip

Item = tuple[int, object, float, str]


class ClusterLost(RuntimeError):
    """The local cluster has had no worker for :data:`NO_WORKER_TIMEOUT` s, or the
    connection to the ``--scheduler`` has been down for :data:`SCHEDULER_LOST_TIMEOUT` s."""


@dataclass
class ClusterInfo:
    """What ran the cases (recorded in ``sweep.json``)."""

    kind: str  # "in-process" | "local" | "scheduler"
    workers: int
    address: str = ""
    threads_per_worker: int = 1
    worker_addresses: list[str] = field(default_factory=list)
    #: how the connections are secured (``cosim.sweep.security.ClusterSecurity.description``)
    security: str = ""
    #: the local cluster's dashboard (``http://127.0.0.1:<port>/``), "" when off
    dashboard: str = ""

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else (os.cpu_count() or 1))  # fmt: skip


def check_workers(workers: int | None, flag: str = "workers") -> None:
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):  # fmt: skip
        raise ValueError(f"{flag} must be an integer >= 1, got {workers!r}")


class Executor:
    """Runs cases for :func:`execute`; :meth:`open` starts or joins the cluster once, so one
    executor can serve several :meth:`map` calls (``cosim paper``'s stages)."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 batch: int | None = None, *, security=None, insecure: bool = False,
                 dashboard: bool = False):  # fmt: skip
        """``security``: the client's credentials for a ``tls://`` ``scheduler`` (a
        ``cosim.sweep.security.ClusterSecurity``, or the text ``cosim.sweep.security.load``
        reads; default: Dask's configuration); ``insecure``: accept a
        ``tcp://`` one; ``dashboard``: the local cluster's dashboard on 127.0.0.1. The
        scheduler's address is checked here: a refusal is one line, before anything starts."""
        check_workers(workers)
        if batch is not None and (isinstance(batch, bool) or not isinstance(batch, int)
                                  or batch < 1):  # fmt: skip
            raise ValueError(f"batch must be an integer >= 1, got {batch!r}")
        self.scheduler = scheduler or None
        self.workers = workers if workers is not None else (None if scheduler else
                                                             default_workers())  # fmt: skip
        self.batch = batch
        self.dashboard = bool(dashboard)
        self.security = None  # cosim.sweep.security.ClusterSecurity, once known
        if self.scheduler:
            from cosim.sweep.security import scheduler_security

            if self.dashboard:
                raise ValueError("--dashboard is for the local cluster; a --scheduler's "
                                 "dashboard is that scheduler's own")  # fmt: skip
            if isinstance(security, str):
                from cosim.sweep.security import load

                security = load(security)
            self.security = scheduler_security(self.scheduler, security, insecure)
        else:
            if security is not None:
                raise ValueError("--dask-security is for a tls:// --scheduler; the local cluster "
                                 "makes its own temporary credentials")  # fmt: skip
            if insecure:
                raise ValueError("--insecure is for a tcp:// --scheduler; the local cluster "
                                 "always uses TLS")  # fmt: skip
            if self.dashboard and self.workers == 1:
                raise ValueError("--dashboard needs a cluster; --workers 1 runs the cases in "
                                 "this process")  # fmt: skip
        self.client = None
        self.cluster = None
        self._scratch: str | None = None
        self._config = None
        self._no_worker_since: float | None = None
        self._down_since: float | None = None  # the --scheduler's connection down since
        self._lost = False  # the scheduler is gone: nothing more is asked of it
        self._loggers: dict[str, int] = {}  # Dask's loggers quietened, their levels
        #: the one-line refusals of workers that joined with another version of this package
        #: (``cosim.sweep.plugin``); each is also given to ``on_refused`` as it comes
        self.refused: list[str] = []
        self.on_refused: Callable[[str], None] = _stderr_line
        self.info = ClusterInfo("in-process", 1)

    @property
    def inline(self) -> bool:
        return self.scheduler is None and self.workers == 1

    def open(self) -> Executor:
        if self.inline or self.client is not None:
            return self
        try:
            return self._open()
        except BaseException:  # a cluster that failed to start: its scratch space and config go
            self.close()
            raise

    def _open(self) -> Executor:
        import logging

        from cosim._extras import need

        need("distributed", "sweep")
        from distributed import Client, LocalCluster

        dashboard = ""
        if self.scheduler:
            # a lost scheduler is the one line of ClusterLost, not the client's reconnection
            # tracebacks (restored by close)
            self._loggers = {n: logging.getLogger(n).level for n in QUIET_LOGGERS}
            for n in QUIET_LOGGERS:
                logging.getLogger(n).setLevel(logging.CRITICAL)
            self.client = Client(self.scheduler, timeout="30s", set_as_default=False,
                                 security=self.security.security)  # fmt: skip
            if self.workers:
                self.client.wait_for_workers(1, timeout=60)
            address = self.scheduler
            kind = "scheduler"
        else:
            import tempfile

            import dask

            from cosim.sweep.security import temporary

            self.security = temporary()
            # Dask's scratch space (the workers' local directories, their FMU files), removed
            # with the cluster
            self._scratch = tempfile.mkdtemp(prefix="cosim-dask-")
            settings: dict = {"temporary-directory": self._scratch, **LEAN_CLUSTER}
            if not self.dashboard:
                # the scheduler and the workers start an HTTP server whatever the dashboard
                # flag says (Dask's prometheus, info and health pages): on 127.0.0.1, and
                # without a page to serve
                settings |= {"distributed.scheduler.http.routes": [],
                             "distributed.worker.http.routes": []}  # fmt: skip
            self._config = dask.config.set(settings)
            self._config.__enter__()
            self.cluster = LocalCluster(
                n_workers=self.workers, threads_per_worker=1, processes=True,
                protocol="tls://", host="127.0.0.1", scheduler_port=0,
                security=self.security.security,
                # the HTTP server on 127.0.0.1 (":0" is every interface), the dashboard only
                # with --dashboard
                dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": self.dashboard},
                silence_logs=logging.CRITICAL, local_directory=self._scratch,
            )  # fmt: skip
            self.client = Client(self.cluster, set_as_default=False)
            address = self.cluster.scheduler_address
            kind = "local"
            if self.dashboard:
                port = self.cluster.scheduler.http_server.port
                dashboard = f"http://127.0.0.1:{port}/"
        workers = self.client.scheduler_info(n_workers=-1)["workers"]
        self.info = ClusterInfo(kind, len(workers), address, 1, sorted(workers),
                                self.security.description, dashboard)  # fmt: skip
        return self

    def close(self) -> None:
        client, cluster, self.client, self.cluster = self.client, self.cluster, None, None
        if client is not None:
            try:
                client.close(timeout=2 if self._lost else 10)
            except Exception:  # noqa: BLE001 - closing after a failure
                pass
        if cluster is not None:
            try:
                cluster.close(timeout=10)
            except Exception:  # noqa: BLE001
                pass
        if self._loggers:
            import logging

            for n, level in self._loggers.items():
                logging.getLogger(n).setLevel(level)
            self._loggers = {}
        if self._config is not None:
            self._config.__exit__(None, None, None)
            self._config = None
        if self._scratch is not None:
            import shutil

            shutil.rmtree(self._scratch, ignore_errors=True)
            self._scratch = None

    def __enter__(self) -> Executor:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ running
    def map(self, runner, cases: Sequence, on_results: Callable[[list[Item]], None],
            indices: Sequence[int] | None = None, tick: Callable[[], None] | None = None) -> None:
        """Run ``cases`` (their numbers: ``indices``, default 0..n-1) through ``runner``;
        ``on_results`` gets the finished ones as they come, ``tick()`` is called at least every
        ``0.25`` s while waiting (a writer's flush clock)."""
        indices = list(range(len(cases))) if indices is None else list(indices)
        if len(indices) != len(cases):
            raise ValueError("indices and cases differ in length")
        if not cases:
            return
        if self.inline:
            self._map_inline(runner, cases, indices, on_results, tick)
        else:
            self.open()
            self._map_dask(runner, cases, indices, on_results, tick)

    def _map_inline(self, runner, cases, indices, on_results, tick) -> None:
        try:
            for i, case in zip(indices, cases, strict=True):
                [(result, seconds, worker)] = run_batch(runner, [case])
                on_results([(i, result, seconds, worker)])
                if tick:
                    tick()
        finally:
            close = getattr(runner, "close", None)  # what the runner keeps between cases
            if close is not None:
                close()

    def _map_dask(self, runner, cases, indices, on_results, tick) -> None:
        import secrets

        from distributed import wait

        import cosim
        from cosim.sweep.plugin import RunnerPlugin, run_named_batch

        client = self.client
        nworkers = max(1, len(client.scheduler_info(n_workers=-1)["workers"]) or 1)
        name = f"cosim-runner-{secrets.token_hex(6)}"
        client.subscribe_topic(REFUSED_TOPIC, self._refusal)
        client.register_plugin(RunnerPlugin(name, runner, cosim.__version__), name=name)
        todo = list(zip(indices, cases, strict=True))
        todo.reverse()  # pop() from the end keeps the order
        pending: dict = {}
        times: list[float] = []  # measured seconds per case
        try:
            while todo or pending:
                while todo and len(pending) < QUEUE_PER_WORKER * nworkers:
                    size = self.batch or self._batch_size(times, len(todo), nworkers)
                    chunk = [todo.pop() for _ in range(min(size, len(todo)))]
                    fut = client.submit(run_named_batch, name, [c for _, c in chunk],
                                        pure=False, retries=RETRIES)  # fmt: skip
                    pending[fut] = chunk
                try:
                    with client.as_current():
                        done, _ = wait(list(pending), timeout=0.25,
                                       return_when="FIRST_COMPLETED")  # fmt: skip
                except TimeoutError:
                    done = set()
                except Exception:  # FuturesCancelledError: the scheduler's connection went
                    if self.scheduler and client.status != "running":
                        self._lost = True
                        raise self._scheduler_lost("the connection dropped") from None
                    raise
                self._check_workers()
                for fut in done:
                    chunk = pending.pop(fut)
                    items = self._collect(runner, fut, chunk)
                    times += [s for _, _, s, _ in items if s == s]  # not NaN
                    on_results(items)
                if tick:
                    tick()
        except BaseException:
            if not self._lost:  # a scheduler that is gone cannot be asked to cancel
                client.cancel(list(pending), force=True)
            raise
        finally:
            if not self._lost and client.status == "running":
                try:
                    client.unsubscribe_topic(REFUSED_TOPIC)
                    client.unregister_worker_plugin(name)
                except Exception:  # noqa: BLE001 - a cluster that is going away
                    pass

    def _refusal(self, event) -> None:
        """A worker's plugin refused the sweep (``cosim.sweep.plugin``): its one line."""
        msg = event[1] if isinstance(event, tuple) and len(event) == 2 else event
        line = msg.get("line", str(msg)) if isinstance(msg, dict) else str(msg)
        if line not in self.refused:
            self.refused.append(line)
            self.on_refused(line)

    def _check_workers(self) -> None:
        """Raise :class:`ClusterLost` when the local cluster has had no worker for
        :data:`NO_WORKER_TIMEOUT` s (a remote cluster's workers may come and go: not checked),
        or when the connection to the ``--scheduler`` has been down for
        :data:`SCHEDULER_LOST_TIMEOUT` s."""
        if self.cluster is None:
            self._check_scheduler()
            return
        if self.cluster.scheduler.workers:
            self._no_worker_since = None
            return
        import time

        now = time.monotonic()
        if self._no_worker_since is None:
            self._no_worker_since = now
        elif now - self._no_worker_since > NO_WORKER_TIMEOUT:
            raise ClusterLost(f"the local cluster has had no worker for {NO_WORKER_TIMEOUT:g} s "
                              "(every worker died and none was restarted)")  # fmt: skip

    def _check_scheduler(self) -> None:
        import time

        client = self.client
        if client is None or client.status == "running":
            self._down_since = None
            return
        now = time.monotonic()
        if self._down_since is None:
            self._down_since = now
        elif now - self._down_since > SCHEDULER_LOST_TIMEOUT:
            self._lost = True
            raise self._scheduler_lost(f"no connection for {SCHEDULER_LOST_TIMEOUT:g} s")

    def _scheduler_lost(self, why: str) -> ClusterLost:
        return ClusterLost(f"the scheduler at {self.scheduler} went away ({why}); the rows "
                           "received are kept: --resume the folder with a scheduler")

    def _result(self, fut):
        """``fut.result()``, looking at the cluster while it waits: a finished task's result
        lost with its worker is computed again, which needs a worker."""
        while True:
            try:
                return fut.result(timeout=RESULT_POLL)
            except TimeoutError:
                if fut.status == "error":  # the task itself raised TimeoutError
                    raise
                self._check_workers()

    def _collect(self, runner, fut, chunk) -> list[Item]:
        try:
            results = self._result(fut)
        except ClusterLost:
            raise
        except Exception as exc:  # noqa: BLE001 - the task failed as a whole
            if self.scheduler and self.client.status != "running":
                # the connection to the scheduler went and took the futures with it: the
                # cases did not fail, the cluster did
                self._lost = True
                raise self._scheduler_lost("the connection dropped") from None
            failed = getattr(runner, "failed", None)
            if failed is None:
                raise
            message = one_line(f"task failed: {type(exc).__name__}: {exc}")
            return [(i, failed(c, message), float("nan"), "") for i, c in chunk]
        return [(i, r, s, w) for (i, _), (r, s, w) in zip(chunk, results, strict=True)]

    @staticmethod
    def _batch_size(times: list[float], left: int, nworkers: int) -> int:
        if not times:
            return 1  # the first tasks measure the case time
        # the median: a worker's first case (loading the FMUs) is no guide
        per_case = max(float(sorted(times)[len(times) // 2]), 1e-6)
        size = max(1, int(TASK_TIME / per_case))
        # leave work for every worker at the end
        size = min(size, max(1, math.ceil(left / (QUEUE_PER_WORKER * nworkers))))
        return min(size, MAX_BATCH)


def execute(runner, cases: Sequence, *, workers: int | None = None, scheduler: str | None = None,
            batch: int | None = None, progress: Callable[[], object] | None = None,
            security=None, insecure: bool = False) -> list:  # fmt: skip
    """Every case through ``runner``; the results in the order of ``cases``. ``progress()`` is
    called once per finished case; ``security``, ``insecure``: as :class:`Executor`."""
    results: list = [None] * len(cases)

    def keep(items: list[Item]) -> None:
        for i, r, _, _ in items:
            results[i] = r
            if progress:
                progress()

    with Executor(workers, scheduler, batch, security=security, insecure=insecure) as ex:
        ex.map(runner, cases, keep)
    return results


def _stderr_line(line: str) -> None:
    import sys

    print(line, file=sys.stderr, flush=True)


def one_line(text: str, limit: int = 500) -> str:
    """The first line of ``text`` that says something, at most ``limit`` characters."""
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
    line = " | ".join(lines[:3]) if lines else ""
    return line if len(line) <= limit else line[: limit - 1] + "…"
