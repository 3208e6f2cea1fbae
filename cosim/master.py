"""The co-simulation master: loads FMI 2.0 co-simulation FMUs with fmpy and steps them.

Coupling scheme
---------------
Fixed communication step ``h``, communication points ``t_k = k h`` (computed as ``k * h``, never
accumulated). Every input is held constant over a step (zero-order hold).

- ``jacobi`` (the default of the shipped scenarios): every component steps from ``t_k`` to
  ``t_k+1`` with inputs = the outputs of its sources at ``t_k``. Every connection therefore
  carries a one-step delay ``h``; a chain of n components delays by n h. All components of a
  step are independent, so distributed nodes step in parallel (one lockstep round trip per
  step). This is also the scheme of FMPy's SSP master (``fmpy.ssp.simulation``).
- ``gauss-seidel``: components step in topological order of the direct (``->``) connections; a
  direct input sees its source's output at ``t_k+1`` (no delay), a delayed (``~>``) input the
  output at ``t_k`` (one step). A loop needs at least one ``~>`` (else: algebraic loop error).
  Distributed, one round trip per level.

Initial inputs: the sources' outputs after initialisation (``initial_inputs="outputs"``), or 0
(``"zero"``, what FMPy's SSP master does). Results: row 0 = outputs at ``t_0``, row k = outputs at
``t_k``. Local and distributed mode run this very algorithm; only the transport of inputs and
outputs differs, so their numbers are bit-identical.
"""

from __future__ import annotations

import ctypes
import operator
import os
import secrets
import shutil
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.scenario import ComponentSpec, Scenario, check_variables, order_levels


class ComponentFailure(RuntimeError):
    """A component failed (FMU error, dead or stalled node); ``component`` names it."""

    def __init__(self, component: str, reason: str):
        self.component, self.reason = component, reason
        super().__init__(f"component {component!r}: {reason}")


def make_run_id(scenario_name: str) -> str:
    """``<scenario>-<YYYYmmdd-HHMMSS>-<6 hex>``: unique per run, usable as a zenoh key chunk."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return f"{scenario_name}-{stamp}-{secrets.token_hex(3)}"


# --------------------------------------------------------------------------- FMU hosting
_EXTRACTED: dict[str, str] = {}
_EXTRACT_LOCK = threading.Lock()


def _unzipdir(fmu_path: Path) -> str:
    """One extraction per FMU file and process (instances of one FMU share it)."""
    from fmpy import extract

    key = str(Path(fmu_path).resolve())
    with _EXTRACT_LOCK:
        if key not in _EXTRACTED or not os.path.isdir(_EXTRACTED[key]):
            _EXTRACTED[key] = extract(key)
        return _EXTRACTED[key]


def cleanup_extracted() -> None:
    with _EXTRACT_LOCK:
        for d in _EXTRACTED.values():
            shutil.rmtree(d, ignore_errors=True)
        _EXTRACTED.clear()


_STATUS = {0: "OK", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}


def read_description(fmu_path: Path):
    from fmpy import read_model_description

    if not Path(fmu_path).is_file():
        raise ValueError(f"FMU file {str(fmu_path)!r} does not exist")
    return read_model_description(str(fmu_path), validate=False)


class FmuComponent:
    """One FMU instance hosted with fmpy, stepped with fixed input and output lists.

    ``step(t, h, inputs)`` sets all inputs in one ``fmi2SetReal``, calls ``fmi2DoStep`` and reads
    all outputs in one ``fmi2GetReal`` through preallocated ctypes buffers.
    """

    def __init__(
        self,
        spec: ComponentSpec,
        fmu_path: Path,
        inputs: list[str],
        outputs: list[str],
        start_time: float = 0.0,
        stop_time: float | None = None,
        description=None,
    ):
        from fmpy.fmi2 import FMU2Slave

        self.name = spec.name
        md = description or read_description(fmu_path)
        if md.coSimulation is None:
            raise ComponentFailure(self.name, f"{fmu_path} is not a co-simulation FMU")
        self.variables = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=_unzipdir(fmu_path),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=spec.name,
        )
        self._alive = False
        #: the FMU's log messages (status, category, text); the callbacks live as long as it
        self.log: list[tuple[int, str, str]] = []
        self._callbacks = _log_callbacks(self.log)
        try:
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
            self._alive = True
            self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
            for pname, value in spec.parameters.items():
                self._set_parameter(pname, value)
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()
        except Exception as exc:
            self.close()
            raise ComponentFailure(
                self.name, f"FMU initialisation failed: {exc}{self.log_text()}"
            ) from exc
        self.n_in, self.n_out = len(inputs), len(outputs)
        self._in_vr = (ctypes.c_uint * max(1, self.n_in))(
            *[self.variables[n].valueReference for n in inputs]
        )
        self._in_buf = (ctypes.c_double * max(1, self.n_in))()
        self._out_vr = (ctypes.c_uint * max(1, self.n_out))(
            *[self.variables[n].valueReference for n in outputs]
        )
        self._out_buf = (ctypes.c_double * max(1, self.n_out))()
        # the raw ctypes functions (fmpy's wrappers add a Python call and a logging check per
        # call; the status is checked here as fmpy does: > fmi2Warning is a failure)
        raw = getattr(self.fmu, "_functions", {})
        self._set = raw.get("fmi2SetReal", self.fmu.fmi2SetReal)
        self._get = raw.get("fmi2GetReal", self.fmu.fmi2GetReal)
        self._do = raw.get("fmi2DoStep", self.fmu.fmi2DoStep)
        self._c = self.fmu.component

    def _set_parameter(self, name: str, value) -> None:
        v = self.variables[name]
        vr = [v.valueReference]
        if v.type == "Real":
            self.fmu.setReal(vr, [float(value)])
        elif v.type in ("Integer", "Enumeration"):
            self.fmu.setInteger(vr, [int(value)])
        elif v.type == "Boolean":
            self.fmu.setBoolean(vr, [bool(value)])
        elif v.type == "String":
            self.fmu.setString(vr, [str(value)])
        else:
            raise ComponentFailure(self.name, f"parameter {name} has unsupported type {v.type}")

    def outputs(self) -> list[float]:
        if self.n_out:
            self._get(self._c, self._out_vr, self.n_out, self._out_buf)
        return self._out_buf[: self.n_out]

    def step(self, t: float, h: float, inputs) -> list[float]:
        c = self._c
        try:
            if self.n_in:
                self._in_buf[: self.n_in] = inputs
                if (self._set(c, self._in_vr, self.n_in, self._in_buf) or 0) > 1:
                    raise RuntimeError("fmi2SetReal failed")
            status = self._do(c, t, h, 1) or 0
            if status > 1:
                raise RuntimeError(f"fmi2DoStep returned status {status} ({_STATUS[status]})")
            if self.n_out and (self._get(c, self._out_vr, self.n_out, self._out_buf) or 0) > 1:
                raise RuntimeError("fmi2GetReal failed")
        except Exception as exc:
            raise ComponentFailure(
                self.name, f"FMU error at t = {t:.6g} s: {exc}{self.log_text()}"
            ) from exc
        return self._out_buf[: self.n_out]

    def log_text(self, last: int = 3) -> str:
        """The FMU's last warning/error messages, for a failure report ('' if none)."""
        texts = [text for status, _, text in self.log if status >= 1 and text][-last:]
        return f" (FMU log: {' | '.join(texts)})" if texts else ""

    def close(self) -> None:
        if not self._alive:
            return
        self._alive = False
        for call in (self.fmu.terminate, self.fmu.freeInstance):
            try:
                call()
            except Exception:  # noqa: BLE001 - best effort on shutdown
                pass


def _log_callbacks(log: list):
    """fmi2 callbacks whose logger appends (status, category, message) to ``log``."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    def logger(env, instance_name, status, category, message):
        log.append(
            (
                int(status),
                category.decode("utf-8", "replace") if category else "",
                message.decode("utf-8", "replace") if message else "",
            )
        )
        del log[:-50]  # keep the latest messages only

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return callbacks


def resolve_fmus(sc: Scenario, fmu_dir: str | Path = "build/fmus") -> dict[str, Path]:
    """Component name -> FMU file (explicit ``fmu`` paths, else ``fmus.build.ensure_built``)."""
    paths: dict[str, Path] = {}
    kinds = {c.kind for c in sc.components if c.fmu is None}
    built: dict[str, Path] = {}
    if kinds:
        try:
            from fmus.build import ensure_built
        except ImportError as exc:
            raise ValueError(
                f"FMU kinds {sorted(kinds)} need fmus.build, which is not available ({exc})"
            ) from exc
        built = {k: Path(p) for k, p in ensure_built(str(fmu_dir), kinds=sorted(kinds)).items()}
    for c in sc.components:
        if c.fmu is not None:
            if not c.fmu.is_file():
                raise sc.error(("components", c.name, "fmu"), f"FMU file {str(c.fmu)!r} not found")
            paths[c.name] = c.fmu
        else:
            if c.kind not in built:
                raise sc.error(
                    ("components", c.name, "kind"),
                    f"fmus.build provides no FMU of kind {c.kind!r} (has: {sorted(built)})",
                )
            paths[c.name] = built[c.kind]
    return paths


def validate_with_fmus(sc: Scenario, fmu_paths: dict[str, Path]) -> dict:
    """Check the scenario against the FMUs; returns component -> model description."""
    cache: dict[Path, object] = {}
    descriptions = {}
    for name, p in fmu_paths.items():
        if p not in cache:
            cache[p] = read_description(p)
        descriptions[name] = cache[p]
    check_variables(sc, descriptions)
    return descriptions


# --------------------------------------------------------------------------- wiring plan
@dataclass
class Wiring:
    """Index tables shared by the master and the nodes (derived from the scenario only)."""

    names: list[str]
    levels: list[list[int]]  # component indices per stepping level
    inputs: list[list[str]]  # input names per component
    outputs: list[list[str]]  # exported output names per component
    #: per component, per input: (source component index, output index, delayed)
    sources: list[list[tuple[int, int, bool]]]
    columns: list[str] = field(default_factory=list)  # "component.output", component order
    offsets: list[int] = field(default_factory=list)  # first column of each component

    @classmethod
    def from_scenario(cls, sc: Scenario) -> Wiring:
        names = [c.name for c in sc.components]
        index = {n: i for i, n in enumerate(names)}
        outputs = [sc.exported_outputs(n) for n in names]
        inputs, sources = [], []
        for n in names:
            conns = sc.inputs_of(n)
            inputs.append([c.input for c in conns])
            sources.append(
                [(index[c.source], outputs[index[c.source]].index(c.output), c.delayed)
                 for c in conns]
            )  # fmt: skip
        levels = [[index[n] for n in level] for level in order_levels(sc)]
        columns, offsets = [], []
        for n, outs in zip(names, outputs, strict=True):
            offsets.append(len(columns))
            columns.extend(f"{n}.{o}" for o in outs)
        return cls(names, levels, inputs, outputs, sources, columns, offsets)


# --------------------------------------------------------------------------- backends
class LocalBackend:
    """Every FMU in this process."""

    kind = "local"

    def __init__(self, sc: Scenario, wiring: Wiring, fmu_paths: dict[str, Path], descriptions):
        self.components: list[FmuComponent] = []
        try:
            for i, spec in enumerate(sc.components):
                self.components.append(
                    FmuComponent(
                        spec,
                        fmu_paths[spec.name],
                        wiring.inputs[i],
                        wiring.outputs[i],
                        0.0,
                        sc.stop_time,
                        descriptions[spec.name],
                    )
                )
        except BaseException:
            self.close()
            raise
        self.current: str | None = None  # the component inside doStep (for the watchdog)

    def initial_outputs(self) -> list[list[float]]:
        return [c.outputs() for c in self.components]

    def step_level(self, level, k: int, t: float, h: float, inputs: list) -> list[list[float]]:
        out = []
        for i, u in zip(level, inputs, strict=True):
            comp = self.components[i]
            self.current = comp.name
            out.append(comp.step(t, h, u))
        self.current = None
        return out

    def close(self) -> None:
        for c in self.components:
            c.close()


@dataclass
class RunResult:
    """Everything a run produced (complete or partial)."""

    run_id: str
    scenario: Scenario
    columns: list[str]
    data: np.ndarray  # (rows, 1 + n_columns): time first
    status: str = "ok"  # ok | failed | interrupted
    error: str = ""
    failed_component: str | None = None
    wall_time: float = 0.0
    mode: str = "local"
    out_dir: Path | None = None
    steps_done: int = 0
    stats: dict = field(default_factory=dict)  # e.g. the lockstep statistics (distributed)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def simulated_time(self) -> float:
        return float(self.data[-1, 0]) if len(self.data) else 0.0

    @property
    def real_time_factor(self) -> float:
        return self.simulated_time / self.wall_time if self.wall_time > 0 else float("inf")

    def column(self, name: str) -> np.ndarray:
        return self.data[:, 1 + self.columns.index(name)]


class Master:
    """Steps a scenario's components in lockstep (see the module docstring for the scheme).

    ``backend``: ``"local"`` (fmpy in-process) or a ready ``cosim.node.DistributedBackend``.
    Signals are published on ``cosim/<run>/<component>/<signal>`` every
    ``scenario.bus.publish_every`` steps when a zenoh ``session`` is given.
    """

    def __init__(
        self,
        sc: Scenario,
        fmu_paths: dict[str, Path] | None = None,
        *,
        run_id: str | None = None,
        session=None,
        distributed=None,
        initial_inputs: str = "outputs",
        step_timeout: float = 4.0,
        progress: bool = False,
        publish_every: int | None = None,
        stop_event: threading.Event | None = None,
    ):
        if initial_inputs not in ("outputs", "zero"):
            raise ValueError(f"initial_inputs must be 'outputs' or 'zero', got {initial_inputs!r}")
        if not (step_timeout > 0):
            raise ValueError(f"step_timeout must be > 0 s, got {step_timeout!r}")
        self.sc = sc
        self.run_id = run_id or make_run_id(sc.name)
        self.wiring = Wiring.from_scenario(sc)
        self.session = session
        self.initial_inputs = initial_inputs
        self.step_timeout = step_timeout
        self.progress = progress
        self.publish_every = sc.bus.publish_every if publish_every is None else publish_every
        self._distributed = distributed
        self.fmu_paths = fmu_paths
        self._watchdog_flag = threading.Event()
        #: set (e.g. by a SIGINT handler) to stop at the end of the current step
        self.stop_event = stop_event or threading.Event()

    # ---- publishing
    def _publishers(self):
        from cosim.bus import SignalPublisher

        pubs = []
        for name, outs in zip(self.wiring.names, self.wiring.outputs, strict=True):
            p = SignalPublisher(self.session, f"cosim/{self.run_id}/{name}")
            for o in outs:
                p.publisher(o)
            pubs.append((p, outs))
        return pubs

    def run(self, on_partial=None) -> RunResult:
        """Run to ``stop_time``; never raises for component faults (see ``RunResult.status``).

        ``on_partial(result)`` is called by the local watchdog before the process is ended
        when an FMU hangs inside doStep for longer than ``step_timeout``.
        """
        sc, w = self.sc, self.wiring
        n = sc.n_steps
        h = sc.step
        ncol = len(w.columns)
        data = np.full((n + 1, 1 + ncol), np.nan)
        data[:, 0] = np.arange(n + 1) * h
        result = RunResult(self.run_id, sc, list(w.columns), data, mode="local")
        t_wall = time.perf_counter()
        backend = None
        k_done = -1
        pbar = None
        watchdog = None
        token = None
        try:
            if self.session is not None and self._distributed is None:
                from cosim.bus import claim_run

                token = claim_run(self.session, self.run_id)
            if self._distributed is not None:
                backend = self._distributed
                result.mode = "distributed"
            else:
                if self.fmu_paths is None:
                    raise ValueError("fmu_paths is required in local mode")
                descriptions = validate_with_fmus(sc, self.fmu_paths)
                backend = LocalBackend(sc, w, self.fmu_paths, descriptions)
                watchdog = self._start_watchdog(backend, result, on_partial)
            current = [list(o) for o in backend.initial_outputs()]
            vals: list[float] = [x for o in current for x in o]
            if len(vals) != ncol:
                raise ComponentFailure(
                    "master", f"expected {ncol} initial outputs, got {len(vals)}"
                )
            data[0, 1:] = vals
            k_done = 0
            prev = [0.0] * ncol if self.initial_inputs == "zero" else vals
            pubs = self._publishers() if self.session is not None and self.publish_every else []
            if pubs:
                self._publish(pubs, 0.0, vals)
            if self.progress:
                from tqdm import tqdm

                pbar = tqdm(total=n, unit="step", desc=f"{sc.name} ({result.mode})", leave=True)
            levels = w.levels
            jacobi = len(levels) == 1
            gathers = [_gatherer(w, i, jacobi) for i in range(len(w.names))]
            spans = [(w.offsets[i], w.offsets[i] + len(w.outputs[i])) for i in range(len(w.names))]
            every = self.publish_every
            pb_every = max(1, n // 200)
            step_level = backend.step_level
            stop = self.stop_event.is_set
            for k in range(n):
                if stop():
                    raise KeyboardInterrupt
                t = k * h
                nxt = list(prev)
                for level in levels:
                    src = prev if jacobi else prev + nxt
                    ins = [gathers[i](src) for i in level]
                    self._heartbeat = time.monotonic()
                    outs = step_level(level, k, t, h, ins)
                    for i, o in zip(level, outs, strict=True):
                        lo, hi = spans[i]
                        nxt[lo:hi] = o
                prev = nxt
                data[k + 1, 1:] = nxt
                k_done = k + 1
                if every and pubs and k_done % every == 0:
                    self._publish(pubs, t + h, nxt)
                if pbar is not None and k_done % pb_every == 0:
                    pbar.update(pb_every)
            if pbar is not None:
                pbar.update(n - pbar.n)
        except ComponentFailure as exc:
            result.status, result.error, result.failed_component = "failed", str(exc), exc.component
        except KeyboardInterrupt:
            result.status, result.error = "interrupted", "interrupted (Ctrl-C)"
        except Exception as exc:  # an unexpected master-side error still yields partial results
            if isinstance(exc, ValueError) and k_done < 0:
                raise
            result.status, result.error = "failed", f"{type(exc).__name__}: {exc}"
        finally:
            if token is not None:
                token.undeclare()
            self._watchdog_flag.set()
            if watchdog is not None:
                watchdog.join(timeout=1.0)
            if pbar is not None:
                pbar.close()
            if backend is not None:
                try:
                    backend.close()
                except Exception:  # noqa: BLE001
                    pass
        result.wall_time = time.perf_counter() - t_wall
        if backend is not None and hasattr(backend, "stats"):
            result.stats = backend.stats()
        result.steps_done = max(0, k_done)
        result.data = data[: max(0, k_done) + 1]
        return result

    def _publish(self, pubs, t, flat):
        i = 0
        for p, names in pubs:
            m = len(names)
            if m:
                p.publish(t, dict(zip(names, flat[i : i + m], strict=True)))
            i += m

    def _start_watchdog(self, backend: LocalBackend, result: RunResult, on_partial):
        """Names an FMU that hangs inside doStep, writes partial results, ends the process."""
        self._heartbeat = time.monotonic()
        timeout = self.step_timeout

        def watch():
            while not self._watchdog_flag.wait(0.2):
                stuck = backend.current
                if stuck and time.monotonic() - self._heartbeat > timeout:
                    msg = f"component {stuck!r}: no answer from doStep within {timeout:g} s"
                    print(f"cosim run: error: {msg}", file=sys.stderr, flush=True)
                    rows = int(np.sum(~np.isnan(result.data[:, 1:]).any(axis=1)))
                    result.status, result.error, result.failed_component = "failed", msg, stuck
                    result.data = result.data[: max(1, rows)]
                    result.wall_time = time.perf_counter()
                    if on_partial is not None:
                        try:
                            on_partial(result)
                        except Exception as exc:  # noqa: BLE001
                            print(f"cosim run: partial results not written: {exc}", file=sys.stderr)
                    sys.stderr.flush()
                    os._exit(3)

        th = threading.Thread(target=watch, name="cosim-watchdog", daemon=True)
        th.start()
        return th


def _gatherer(w: Wiring, i: int, jacobi: bool):
    """A function mapping the flat output list(s) to component ``i``'s inputs.

    Jacobi: indices into the outputs at t_k. Gauss-Seidel: into ``prev + nxt`` (delayed
    inputs from t_k, direct inputs from the values already computed for t_k+1).
    """
    ncol = len(w.columns)
    idx = [
        w.offsets[j] + m + (0 if (jacobi or delayed) else ncol) for j, m, delayed in w.sources[i]
    ]
    if not idx:
        return lambda src: ()
    if len(idx) == 1:
        only = idx[0]
        return lambda src: (src[only],)
    return operator.itemgetter(*idx)


def run_local(
    sc: Scenario,
    fmu_paths: dict[str, Path] | None = None,
    *,
    fmu_dir: str | Path = "build/fmus",
    **kwargs,
) -> RunResult:
    """Resolve the FMUs and run ``sc`` in this process."""
    paths = fmu_paths if fmu_paths is not None else resolve_fmus(sc, fmu_dir)
    return Master(sc, paths, **kwargs).run()
