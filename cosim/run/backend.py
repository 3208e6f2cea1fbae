"""What steps the FMUs: the backend protocol of the master loop, and the local backend.

The master loop (``cosim.run.master``) owns the record, the publishing, the progress and the
stop requests; a backend owns the FMUs and how they are stepped. It sees a backend only
through ``Backend``:

- ``start(initial_inputs) -> list[float]``: instantiate and initialise everything; return the
  outputs at ``t_0`` in ``Wiring.columns`` order (row 0 of the results);
- ``advance(k, n, h, out)``: step from ``t_k = k h`` to ``t_{k+n}``; write the outputs at
  ``t_{k+1} .. t_{k+n}`` into the rows of ``out`` (an ``n`` x columns float64 array); keep
  ``completed`` (steps done in total) current, also when raising ``ComponentFailure``;
- ``busy() -> (component, since) | None``: the component inside a step and since when
  (``time.monotonic``), for the watchdog of backends whose steps can hang in this process;
- ``stats() -> dict``, ``close(failed)``.

Two backends step the scheme level by level through ``SteppedBackend`` (the Jacobi and
Gauss-Seidel bookkeeping below, written once): ``LocalBackend`` (every FMU in this process,
through ``cosim.fmi.FmuInstance``) and ``cosim.run.lockstep.LockstepBackend`` (one node process
per component over zenoh). A native backend that steps a whole system in one call (FMPy's
container FMU, or a C loop over native FMUs given the ``Wiring`` tables) implements ``advance``
directly, ``n`` steps per call, and needs nothing else from the master.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Protocol

import numpy as np

from cosim.fmi import (
    FmuError,
    FmuInitError,
    FmuInstance,
    FmuTerminated,
    capture_stderr,
    validate_with_fmus,
)
from cosim.fmi.variables import resolve_units
from cosim.run.faults import ComponentFailure, ComponentTerminated, StartupFailure
from cosim.run.strings import StringChannel
from cosim.run.wiring import Wiring, gatherer, transformed
from cosim.spec import Scenario

INITIAL_INPUTS = ("outputs", "zero")


class Backend(Protocol):
    """The master loop's view of whatever steps the FMUs (see the module docstring)."""

    mode: str
    completed: int

    def start(self, initial_inputs: str = "outputs") -> list[float]: ...

    def advance(self, k: int, n: int, h: float, out: np.ndarray) -> None: ...

    def busy(self) -> tuple[str, float] | None: ...

    def stats(self) -> dict: ...

    def close(self, failed: bool = False) -> None: ...


class SteppedBackend:
    """``advance`` for backends that step one level of components at a time.

    Jacobi: one level; every component steps from the outputs at ``t_k``. Gauss-Seidel: the
    levels in order; a direct input reads its source's output at ``t_{k+1}`` when that source
    is in an earlier level, a delayed input the output at ``t_k``. Subclasses provide
    ``initial_outputs()`` (per component) and ``step_level(level, k, t, h, inputs)`` (per
    component of the level: its outputs after the step).
    """

    mode = "stepped"
    #: (start time, number of steps, stop time): t_k = start + k h, the last step ends at the
    #: stop time exactly (the master sets it from the scenario; n = 0: nothing clamped)
    time_grid: tuple[float, int, float] = (0.0, 0, 0.0)

    def __init__(self, wiring: Wiring):
        self.w = wiring
        self.completed = 0
        self._terminated: FmuTerminated | None = None
        self._jacobi = len(wiring.levels) == 1
        self._gathers = [gatherer(wiring, i, self._jacobi) for i in range(len(wiring.names))]
        self._spans = [
            (wiring.offsets[i], wiring.offsets[i] + len(wiring.outputs[i]))
            for i in range(len(wiring.names))
        ]
        self._prev: list[float] = []
        #: component index -> {input position: value} held instead of the connection's
        #: (scenario events: ``set_override``)
        self._overrides: dict[int, dict[int, float]] = {}

    def initial_outputs(self) -> list[list[float]]:
        raise NotImplementedError

    # ---- scenario events (cosim.run.events)
    def set_override(self, component: str, name: str, value: float | None) -> None:
        """Hold input ``name`` of ``component`` at ``value`` from the next step on (None:
        its connection again). An input without a connection is set on the FMU
        (``set_unconnected``)."""
        i = self.w.names.index(component)
        if name not in self.w.inputs[i]:
            self.set_unconnected(i, name, value)
            return
        held = self._overrides.setdefault(i, {})
        p = self.w.inputs[i].index(name)
        if value is None:
            held.pop(p, None)
            if not held:
                del self._overrides[i]
        else:
            held[p] = float(value)

    def set_parameters(self, component: str, values: dict) -> None:
        raise ValueError("this backend cannot set parameters while the run goes")

    def set_unconnected(self, i: int, name: str, value: float | None) -> None:
        raise ValueError("this backend cannot override an input without a connection")

    def _held(self, i: int, u: list[float]) -> list[float]:
        """Component i's inputs with its overrides in place."""
        held = self._overrides.get(i)
        if held:
            u = list(u)
            for p, v in held.items():
                u[p] = v
        return u

    def step_level(self, level: int, k: int, t: float, h: float, inputs: list) -> list:
        raise NotImplementedError

    def start(self, initial_inputs: str = "outputs") -> list[float]:
        if initial_inputs not in INITIAL_INPUTS:
            raise ValueError(
                f"initial_inputs must be one of {INITIAL_INPUTS}, got {initial_inputs!r}"
            )
        per = self.initial_outputs()
        vals = [float(x) for o in per for x in o]
        if len(vals) != len(self.w.columns):
            raise StartupFailure(
                "master", f"expected {len(self.w.columns)} initial outputs, got {len(vals)}"
            )
        self._prev = [0.0] * len(vals) if initial_inputs == "zero" else vals
        return vals

    def advance(self, k: int, n: int, h: float, out: np.ndarray) -> None:
        levels = self.w.levels
        gathers, spans = self._gathers, self._spans
        jacobi = self._jacobi
        step_level = self.step_level
        prev = self._prev
        t0, last, t_stop = self.time_grid
        last -= 1
        for j in range(n):
            kk = k + j
            t = t0 + kk * h
            hk = t_stop - t if kk == last else h
            nxt = list(prev)
            held = self._overrides
            for li, level in enumerate(levels):
                src = prev if jacobi else prev + nxt
                ins = [gathers[i](src) for i in level]
                if held:
                    ins = [self._held(i, u) for i, u in zip(level, ins, strict=True)]
                outs = step_level(li, kk, t, hk, ins)
                for i, o in zip(level, outs, strict=True):
                    lo, hi = spans[i]
                    nxt[lo:hi] = o
            ended = self._terminated
            if ended is not None and ended.time < t + hk - 1e-9 * max(1.0, abs(t + hk)):
                raise ComponentTerminated(ended.component, ended.time)  # t_k is the last row
            prev = self._prev = nxt
            out[j] = nxt
            self.completed = kk + 1
            if ended is not None:
                raise ComponentTerminated(ended.component, ended.time)

    def busy(self) -> tuple[str, float] | None:
        return None

    def stats(self) -> dict:
        return {}

    def close(self, failed: bool = False) -> None:
        pass


class LocalBackend(SteppedBackend):
    """Every FMU in this process, each through the one host ``cosim.fmi.FmuInstance``."""

    mode = "local"

    def __init__(
        self,
        sc: Scenario,
        fmu_paths: dict[str, Path],
        descriptions: dict | None = None,
        wiring: Wiring | None = None,
    ):
        if descriptions is None:  # else the caller checked and resolved (RunSession)
            descriptions = validate_with_fmus(sc, fmu_paths)
            sc = resolve_units(sc, descriptions)
        super().__init__(wiring or Wiring.from_scenario(sc))
        self.sc, self.fmu_paths = sc, fmu_paths
        self.descriptions = descriptions
        self.components: list[FmuInstance] = []
        self.current: str | None = None  # the component inside doStep (for the watchdog)
        self.since = 0.0
        #: the String signals (``cosim.run.strings``), None without any
        self._saved_inputs: dict[tuple[int, str], float] = {}  # before an event's override
        self.strings = StringChannel.for_scenario(sc, self.w.levels)
        self._touched = self.strings.touched if self.strings is not None else set()

    def set_parameters(self, component: str, values: dict) -> None:
        """Set (tunable) parameters of a component between steps."""
        comp = self.components[self.w.names.index(component)]
        try:
            comp.set(values)
        except FmuError as exc:
            raise ComponentFailure(exc.component, exc.reason) from None

    def set_unconnected(self, i: int, name: str, value: float | None) -> None:
        comp = self.components[i]
        saved = self._saved_inputs
        if value is None:
            comp.set({name: saved.pop((i, name))})
            return
        saved.setdefault((i, name), comp.get([name])[0])
        comp.set({name: value})

    def initial_outputs(self) -> list[list[float]]:
        try:
            for i, spec in enumerate(self.sc.components):
                self.components.append(instantiate(self.sc, spec.name, self.fmu_paths,
                                                   self.descriptions, self.w, i,
                                                   initialize=False))  # fmt: skip
            return initialise(self.sc, self.w, self.components, self.strings)
        except BaseException:
            self.close()
            raise

    def advance(self, k: int, n: int, h: float, out: np.ndarray) -> None:
        with capture_stderr(self._note):
            try:
                super().advance(k, n, h, out)
            except FmuError as exc:
                raise ComponentFailure(exc.component, exc.reason) from None

    def _note(self, text: str) -> None:
        for c in self.components:
            if c.name == self.current:
                c._note(text)

    def step_level(self, level: int, k: int, t: float, h: float, inputs: list) -> list:
        out = []
        comps = self.components
        self.since = time.monotonic()
        touched, strings = self._touched, self.strings
        for i, u in zip(self.w.levels[level], inputs, strict=True):
            comp = comps[i]
            self.current = comp.name
            if i in touched:
                strings.before(i, t)
            try:
                out.append(comp.do_step(t, h, u))
            except FmuTerminated as exc:  # the others finish the step; then the run ends
                self._terminated = self._terminated or exc
                out.append(exc.outputs if exc.outputs is not None else comp.outputs())
            if i in touched:
                strings.after(i, t)
        self.current = None
        return out

    def busy(self) -> tuple[str, float] | None:
        current = self.current
        return (current, self.since) if current else None

    def stats(self) -> dict:
        """``fmu_log``: per component, the messages it logged at the scenario's ``fmu_log``
        level and above (status, category, text; the last ``FMU_LOG_KEEP``), for run.json."""
        log = {c.name: [list(m) for m in c.warnings()[-FMU_LOG_KEEP:]] for c in self.components
               if c.warned}  # fmt: skip
        return {"fmu_log": log} if log else {}

    def close(self, failed: bool = False) -> None:
        for c in self.components:
            c.close()


def instantiate(
    sc: Scenario,
    name: str,
    fmu_paths: dict[str, Path],
    descriptions: dict,
    wiring: Wiring,
    index: int,
    initialize: bool = True,
) -> FmuInstance:
    """One component's FMU, with its scenario parameters and start values, bound to its
    wiring, initialised (``initialize=False``: left in Initialization Mode for
    ``initialise``); a failure is a ``StartupFailure`` naming the component and the
    ``file:line`` of the parameter the model rejected (else of the component)."""
    spec = sc.component(name)
    try:
        fmu = FmuInstance(
            fmu_paths[name],
            name,
            spec.parameters,
            description=descriptions.get(name),
            interface=spec.interface,
            solver=spec.solver,
            start_time=sc.start_time,
            stop_time=sc.stop_time,
            initialize=False,
            keep_log=sc.fmu_log,
        )
    except FmuError as exc:
        raise startup_failure(sc, exc) from None
    try:
        fmu.bind(wiring.inputs[index], wiring.outputs[index])
        if initialize:
            fmu.exit_initialization()
    except FmuError as exc:
        fmu.close()
        raise startup_failure(sc, exc) from None
    except ValueError as exc:
        fmu.close()
        raise StartupFailure(name, str(exc), sc.where(("components", name))) from None
    return fmu


def initialise(sc: Scenario, w: Wiring, components: list[FmuInstance],
               strings: StringChannel | None = None) -> list[list[float]]:  # fmt: skip
    """Initialization Mode of the instances in this process (``settle_initial_inputs``; the
    String inputs of ``strings`` after the numbers), then every one leaves it; the outputs
    after that, per component."""

    def set_and_read(i: int, u: list[float]) -> list[float]:
        components[i].set_inputs(u)
        return components[i].outputs()

    try:
        settle_initial_inputs(w, [c.outputs() for c in components],
                              [c.feedthrough() for c in components], set_and_read)  # fmt: skip
        if strings is not None:
            strings.initialise(components, _init_order(w))
        for c in components:
            c.exit_initialization()
        if strings is not None:
            strings.start()
    except FmuError as exc:
        raise startup_failure(sc, exc) from None
    except ValueError as exc:
        raise StartupFailure("master", f"initialisation: {exc}") from None
    return [c.outputs() for c in components]


def settle_initial_inputs(w: Wiring, values: list[list[float]], through: list[set[int]],
                          set_and_read) -> None:  # fmt: skip
    """Initialization Mode as FMI 2.0 section 3.2.3 and libcosim do it: every component's
    connected inputs are set from its sources' initial outputs (``values``: per component,
    its outputs in Initialization Mode; updated here), in the order of the direct
    dependencies (a source before what it feeds; in a loop, each takes its sources' values as
    they are when its turn comes). ``set_and_read(i, inputs)`` sets component i's inputs and
    returns its outputs. An input that reaches an output of its FMU (``through[i]``: the
    positions the model structure's ``dependencies`` name; absent means every input) makes a
    real algebraic loop of a cycle: passes repeat until no such input changes by more than
    ``INIT_ULPS`` units in the last place, at most ``INIT_PASSES`` (else ``FmuInitError``
    naming the loop's components)."""
    order = _init_order(w)
    inputs: list[list[float] | None] = [None] * len(values)

    def gather(i: int) -> list[float]:
        return transformed(w, i, [values[j][m] for j, m, _ in w.sources[i]])

    for _ in range(INIT_PASSES):
        changed = False
        for i in order:
            if not w.sources[i]:
                continue
            u, old = gather(i), inputs[i]
            if old is None or u != old:
                values[i] = set_and_read(i, u)
                inputs[i] = u
                # another pass only when an input that reaches an output changed
                changed |= bool(through[i]) if old is None else any(
                    not _settled(u[p], old[p]) for p in through[i])  # fmt: skip
        if not changed:
            return
    names = [w.names[i] for i in order if w.sources[i]]
    raise FmuInitError(names[0], "the initial values of a loop did not settle in "
                       f"{INIT_PASSES} passes (components {', '.join(names)})")  # fmt: skip


def _settled(a: float, b: float) -> bool:
    """Two passes' values of an input equal to ``INIT_ULPS`` units in the last place (a
    contraction can end in a cycle of its last bits instead of a fixed point)."""
    return a == b or abs(a - b) <= INIT_ULPS * sys.float_info.epsilon * max(abs(a), abs(b))


#: how close two passes' values must be for Initialization Mode's loop to be settled, in
#: units of the last place
INIT_ULPS = 4
#: messages at warning and above kept per component in run.json
FMU_LOG_KEEP = 100
#: fixed-point passes over the connected inputs in Initialization Mode
INIT_PASSES = 50


def _init_order(w: Wiring) -> list[int]:
    """Components with every direct source before them where the direct connections allow
    (a topological order; the rest of a loop in scenario order)."""
    n = len(w.names)
    deps = [{j for j, _, delayed in w.sources[i] if not delayed and j != i} for i in range(n)]
    done: list[int] = []
    left = list(range(n))
    while left:
        ready = [i for i in left if deps[i] <= set(done)]
        if not ready:
            ready = [left[0]]
        for i in ready:
            done.append(i)
            left.remove(i)
    return done


def startup_failure(sc: Scenario, exc: FmuError, parameter: str | None = None) -> StartupFailure:
    """An FMU's start-up error placed in the scenario (the parameter's line, or the line that
    chose the FMU)."""
    name = exc.component
    parameter = parameter or (exc.parameter if isinstance(exc, FmuInitError) else None)
    spec = sc.component(name)
    if parameter not in spec.parameters:
        parameter = None
    if exc.where:
        where = exc.where
    elif parameter:
        where = sc.where(("components", name, "parameters", parameter))
    else:
        where = sc.where(("components", name, "fmu" if spec.fmu is not None else "kind"))
    return StartupFailure(name, exc.reason, where, parameter)
