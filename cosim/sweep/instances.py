"""FMU instances kept by a sweep's worker from one case to the next.

Loading an FMU and instantiating it (``fmi2Instantiate`` / ``fmi3InstantiateCoSimulation``:
the shared library's functions looked up, the model's memory allocated) cost 11–16 ms per
quad_cube case of seven components here (a case of 0.01 s: 14–22 ms with new instances, 3–5
ms with these kept; docs/sweep.md), against its ~130 ms of stepping. A case that ended well
gives its instances back to the worker's :class:`InstancePool`; the next case takes them,
calls ``fmi2Reset`` / ``fmi3Reset`` (the instance is then as ``fmi2Instantiate`` left it) and
goes on exactly as a new instance would: ``fmi2SetupExperiment``, the case's parameters,
Initialization Mode, the initial inputs (``cosim.run.backend.initialise``), so the calls
after the reset are the fresh instance's, with the same values, and the case's results are
those of the case run alone — tests/test_sweep_reuse.py checks them bit for bit.

Only co-simulation FMUs built by this project (``generationTool`` :data:`OWN_TOOL`) are
kept: their Reset is the one FMI layer of ``fmus/common`` whose restored start state the
conformance tests check (tests/test_fmi_conformance.py). Another tool's FMU may implement
Reset as a no-op without saying so, which would carry one case's state into the next without
a trace: those, and model-exchange instances (their solver's state is the host's), are
instantiated for every case as before. A case the master ends as failed, interrupted or
stalled closes its instances: the next case makes new ones.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from cosim.fmi import FmuError, FmuInstance, capture_stderr
from cosim.run.backend import LocalBackend, initialise, instantiate, startup_failure
from cosim.run.native import NativeBackend

#: the ``generationTool`` of this project's FMUs (cosim/fmus/model_description.py)
OWN_TOOL = "cosim-smooth cosim/fmus/model_description.py"


def reusable(comp: FmuInstance) -> bool:
    """Whether ``comp`` may be kept for the next case (see the module docstring)."""
    return (comp.interface == "cs" and comp.fmu is not None and comp.state == "stepping"
            and (comp.md.generationTool or "") == OWN_TOOL)  # fmt: skip


def reset(comp: FmuInstance, parameters: dict) -> None:
    """``comp`` as ``FmuInstance(path, name, parameters, initialize=False)`` would make it,
    without loading the FMU again: fmi2Reset / fmi3Reset, then the host's own
    initialisation (fmi2SetupExperiment, the parameters, Initialization Mode); its logs start
    empty (the host's own notes stay). ``FmuError`` naming the component when Reset fails
    (the instance is then closed) or the model rejects a parameter (as a new instance)."""
    with capture_stderr(comp._note):
        try:
            comp.fmu.reset()
        except Exception as exc:  # noqa: BLE001 - FMICallException and the FMU's own errors
            comp._mark(exc)
            comp.close()
            raise FmuError(comp.name, f"fmi{comp.version}Reset failed: {exc}"
                           f"{comp.log_text()}") from None  # fmt: skip
        comp.log.clear()
        comp.warned[:] = [m for m in comp.warned if m[1] == "cosim"]
        comp.state = "instantiated"
        comp.time = comp.start_time
        comp._initialise(dict(parameters), False)


class InstancePool:
    """The instances a worker keeps between cases, by component name (one process, one
    case at a time: the worker's thread)."""

    def __init__(self) -> None:
        self._kept: dict[str, FmuInstance] = {}
        self.reused = 0  # instances reset and used again (for the tests and benchmarks)
        self.made = 0  # instances made afresh

    def take(self, sc, index: int, paths: dict, descriptions: dict, w) -> FmuInstance:
        """Component ``index`` of ``sc`` with its parameters, left in Initialization Mode
        (``cosim.run.backend.instantiate(..., initialize=False)``'s contract): a kept instance
        of the same FMU file and experiment reset, else a new one."""
        spec = sc.components[index]
        comp = self._kept.pop(spec.name, None)
        if comp is not None and (comp.path != Path(paths[spec.name])
                                 or comp.solver_spec != spec.solver
                                 or comp.start_time != float(sc.start_time)
                                 or comp.stop_time != sc.stop_time
                                 or comp._keep_from != _keep_level(sc)):  # fmt: skip
            comp.close()
            comp = None
        if comp is None:
            self.made += 1
            return instantiate(sc, spec.name, paths, descriptions, w, index, initialize=False)
        try:
            reset(comp, spec.parameters)
        except FmuError as exc:
            raise startup_failure(sc, exc) from None
        self.reused += 1
        return comp

    def give_back(self, components: list[FmuInstance]) -> None:
        """Keep the ``reusable`` ones, close the others."""
        for comp in components:
            old = self._kept.pop(comp.name, None)
            if old is not None and old is not comp:
                old.close()
            if reusable(comp):
                self._kept[comp.name] = comp
            else:
                comp.close()

    def close(self) -> None:
        kept, self._kept = self._kept, {}
        for comp in kept.values():
            with contextlib.suppress(Exception):
                comp.close()

    def __getstate__(self):  # a pool never travels: a worker makes its own
        return {"_kept": {}, "reused": 0, "made": 0}


def _keep_level(sc) -> int:
    from cosim.fmi.host import LOG_LEVELS

    return LOG_LEVELS[sc.fmu_log]


class _Keeping:
    """A backend whose instances come from and go back to an :class:`InstancePool`."""

    pool: InstancePool

    def initial_outputs(self) -> list[list[float]]:
        try:
            for i in range(len(self.sc.components)):
                self.components.append(self.pool.take(self.sc, i, self.fmu_paths,
                                                      self.descriptions, self.w))  # fmt: skip
            return initialise(self.sc, self.w, self.components, self.strings)
        except BaseException:
            self.close(failed=True)
            raise

    def close(self, failed: bool = False) -> None:
        components, self.components = self.components, []
        super().close(failed)  # the native loop's arrays go; no instance is closed there
        if failed:
            for c in components:
                c.close()
        else:
            self.pool.give_back(components)


class KeptLocalBackend(_Keeping, LocalBackend):
    """``LocalBackend`` with the instances of an :class:`InstancePool`."""

    def __init__(self, sc, fmu_paths, descriptions, pool: InstancePool, wiring=None):
        super().__init__(sc, fmu_paths, descriptions, wiring)
        self.pool = pool


class KeptNativeBackend(_Keeping, NativeBackend):
    """``NativeBackend`` with the instances of an :class:`InstancePool` (``recorded``,
    ``buffers``, ``reduce``: as ``NativeBackend``'s)."""

    def __init__(self, sc, fmu_paths, descriptions, pool: InstancePool, wiring=None, *,
                 recorded=None, buffers: dict | None = None, reduce=False):  # fmt: skip
        super().__init__(sc, fmu_paths, descriptions, wiring, recorded=recorded,
                         buffers=buffers, reduce=reduce)  # fmt: skip
        self.pool = pool


KEPT_BACKENDS = {"python": KeptLocalBackend, "native": KeptNativeBackend}
