"""A thin fmpy wrapper around one FMU instance, by variable name (tests, benchmarks, tools).

``FmuInstance(path, "m1", {"L_e": 4e-5})`` instantiates the FMU with logging on, sets the
parameters (by the type in modelDescription.xml), runs setup and initialization and collects
every log message in ``.log`` as ``(status, category, message)``. If initialization fails
(e.g. a parameter the model rejects) the instance is freed and :class:`FmuInitError` carries
the FMU's log, so the caller sees the model's own message. ``step(dt, inputs)`` sets the
inputs, does one step and advances ``.time``; ``get(names)`` reads Real outputs.

The logger callback is kept on the instance for its whole life: the FMU holds a pointer to
it. Free instances (``close()`` or ``with``) rather than dropping them.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

_STATUS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")


class FmuInitError(RuntimeError):
    """Instantiation or initialization failed; ``.log`` holds the FMU's messages."""

    def __init__(self, message: str, log: list[tuple[str, str, str]]):
        details = "; ".join(m for _, _, m in log if m)
        super().__init__(f"{message}: {details}" if details else message)
        self.log = log


class _Unpacked:
    """One extracted FMU, shared by all its instances in this process."""

    cache: dict[Path, _Unpacked] = {}

    def __init__(self, path: Path):
        self.path = path
        self.md = read_model_description(str(path))
        self.dir = extract(str(path))
        self.variables = {v.name: v for v in self.md.modelVariables}

    @classmethod
    def get(cls, path) -> _Unpacked:
        path = Path(path).resolve()
        stamp = path.stat().st_mtime_ns
        hit = cls.cache.get(path)
        if hit is None or hit.stamp != stamp:
            hit = cls(path)
            hit.stamp = stamp
            cls.cache[path] = hit
        return hit

    @classmethod
    def clear(cls) -> None:
        for item in cls.cache.values():
            shutil.rmtree(item.dir, ignore_errors=True)
        cls.cache.clear()


class FmuInstance:
    """One initialized co-simulation instance of an FMU (see the module docstring)."""

    def __init__(
        self,
        path,
        instance_name: str = "instance",
        parameters: dict | None = None,
        *,
        start_time: float = 0.0,
        logging: bool = True,
    ):
        self.unpacked = _Unpacked.get(path)
        self.md = self.unpacked.md
        self.variables = self.unpacked.variables
        self.log: list[tuple[str, str, str]] = []
        self.time = float(start_time)
        self._callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(self._on_log)
        self._callbacks.logger = self._logger
        from fmpy import calloc, free

        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unpacked.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        try:
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging)
        except Exception as exc:
            raise FmuInitError(f"{instance_name}: instantiation failed ({exc})", self.log) from exc
        try:
            self.fmu.setupExperiment(startTime=self.time)
            self.fmu.enterInitializationMode()
            self.set(parameters or {})
            self.fmu.exitInitializationMode()
        except FMICallException as exc:
            self.fmu.freeInstance()
            self.fmu = None
            raise FmuInitError(f"{instance_name}: initialization failed ({exc})", self.log) from exc
        self._real_vr = {n: v.valueReference for n, v in self.variables.items() if v.type == "Real"}

    def _on_log(self, env, instance_name, status, category, message):
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        self.log.append((_STATUS[status] if 0 <= status < len(_STATUS) else str(status), cat, text))

    # -------------------------------------------------------------- values
    def vr(self, name: str) -> int:
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise ValueError(f"{self.md.modelName} has no variable {name!r}") from None

    def set(self, values: dict) -> None:
        """Set variables by name; the type comes from modelDescription.xml."""
        by_type: dict[str, tuple[list, list]] = {}
        for name, value in values.items():
            vtype = self.variables[name].type if name in self.variables else None
            if vtype is None:
                raise ValueError(f"{self.md.modelName} has no variable {name!r}")
            refs, vals = by_type.setdefault(vtype, ([], []))
            refs.append(self.variables[name].valueReference)
            vals.append(value)
        for vtype, (refs, vals) in by_type.items():
            if vtype == "Real":
                self.fmu.setReal(refs, [float(v) for v in vals])
            elif vtype == "Integer":
                self.fmu.setInteger(refs, [int(v) for v in vals])
            elif vtype == "Boolean":
                self.fmu.setBoolean(refs, [bool(v) for v in vals])
            else:
                self.fmu.setString(refs, [str(v) for v in vals])

    def get(self, names) -> list[float]:
        """Real values by name."""
        return self.fmu.getReal([self._real_vr[n] for n in names])

    def get_dict(self, names) -> dict[str, float]:
        return dict(zip(names, self.get(names), strict=True))

    def step(self, dt: float, inputs: dict | None = None) -> None:
        """Set ``inputs`` (Real, by name), step from ``.time`` by ``dt``."""
        if inputs:
            names = list(inputs)
            self.fmu.setReal([self._real_vr[n] for n in names], [float(inputs[n]) for n in names])
        self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=dt)
        self.time += dt

    # -------------------------------------------------------------- life cycle
    def close(self) -> None:
        if self.fmu is not None:
            self.fmu.terminate()
            self.fmu.freeInstance()
            self.fmu = None

    def __enter__(self) -> FmuInstance:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def names(self, causality: str) -> list[str]:
        """Variable names of a causality (``"output"``, ``"input"``, ``"parameter"``)."""
        return [v.name for v in self.md.modelVariables if v.causality == causality]
