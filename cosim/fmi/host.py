"""The one FMU host: an FMI 2.0 co-simulation instance run through fmpy.

The master, the nodes, the tests and the benchmarks all use ``FmuInstance``, so they all run the
same FMI call sequence:

1. read ``modelDescription.xml``; the archive's extracted folder comes from the extraction
   cache (``cosim.fmi.cache``: keyed by the file's sha256, extracted once for every run and
   process, nothing in the temporary folder; instances of one FMU share the folder);
2. ``fmi2Instantiate`` with a logger callback (every message lands in ``.log`` as
   ``(status, category, text)``);
3. ``fmi2SetupExperiment(start, stop)``;
4. the parameters, one ``fmi2Set<Type>`` each, by the type declared in the model description
   (in the *instantiated* state, before initialisation, as the FMI 2.0 standard allows for
   parameters and as FMPy's ``simulate_fmu`` does);
5. ``fmi2EnterInitializationMode``, ``fmi2ExitInitializationMode``;
6. per step: one ``fmi2SetReal`` of all inputs, ``fmi2DoStep``, one ``fmi2GetReal`` of all
   outputs (``bind`` fixes the two lists; preallocated buffers and the FMU's own functions
   called through cffi function pointers, whose status is checked here as fmpy does: above
   ``fmi2Warning`` fails);
7. ``fmi2Terminate``, ``fmi2FreeInstance`` (``close()`` or ``with``).

Every failure is an ``FmuError`` naming the component and carrying the FMU's own message:
``FmuLoadError`` (the file is not a readable FMI 2.0 co-simulation FMU, or instantiation
failed), ``FmuInitError`` (setting a parameter or initialisation failed; ``.parameter`` names
the parameter the FMU rejected when it can be told), ``FmuStepError`` (a step failed). What a
Python-based FMU prints on ``sys.stderr`` while it is initialised or stepped is kept in its log
instead of the terminal (``capture_stderr``; not with ``logging=False``, where the FMU's
stderr is its only channel): the failure line carries it once.

The logger callback is kept on the instance for its whole life: the FMU holds a pointer to it.
"""

from __future__ import annotations

import contextlib
import ctypes
import re
import zipfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

STATUS = ("OK", "warning", "discard", "error", "fatal", "pending")
_KEEP_LOG = 50  # messages kept per instance


class FmuError(RuntimeError):
    """An FMU failed; ``component`` names the instance, ``reason`` says what happened."""

    def __init__(
        self, component: str, reason: str, *, log=(), path: Path | None = None, where: str = ""
    ):
        self.component, self.reason, self.path, self.where = component, reason, path, where
        self.log = list(log)
        super().__init__(component, reason)

    def __str__(self) -> str:
        at = f" ({self.where})" if self.where else ""
        return f"component {self.component!r}{at}: {self.reason}"


class FmuLoadError(FmuError):
    """The file is not a readable FMI 2.0 co-simulation FMU, or instantiation failed."""


class FmuInitError(FmuError):
    """Setting a parameter or initialising failed; ``parameter`` is the one rejected (if known)."""

    def __init__(self, component: str, reason: str, *, parameter: str | None = None, **kw):
        super().__init__(component, reason, **kw)
        self.parameter = parameter


class FmuStepError(FmuError):
    """``fmi2SetReal``, ``fmi2DoStep`` or ``fmi2GetReal`` failed during a step."""


# --------------------------------------------------------------------------- files
def read_description(path: str | Path, component: str = "?"):
    """The model description of an FMU file; ``FmuLoadError`` naming file and component."""
    from fmpy import read_model_description

    path = Path(path)
    if not path.is_file():
        raise FmuLoadError(component, f"FMU file {str(path)!r} does not exist", path=path)
    try:
        md = read_model_description(str(path), validate=False)
    except zipfile.BadZipFile:
        raise FmuLoadError(
            component, f"cannot read FMU file {str(path)!r}: not a zip archive", path=path
        ) from None
    except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exceptions and lxml errors
        raise FmuLoadError(
            component, f"cannot read FMU file {str(path)!r}: {_one_line(str(exc))}", path=path
        ) from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise FmuLoadError(
            component,
            f"{str(path)!r} is not an FMI 2.0 co-simulation FMU (FMI {md.fmiVersion}, "
            f"co-simulation: {md.coSimulation is not None})",
            path=path,
        )
    return md


def _unzipdir(path: Path, component: str) -> str:
    """The FMU's extracted folder in the extraction cache (``cosim.fmi.cache.extracted``:
    keyed by the file's sha256, extracted once for every run and process)."""
    from cosim.fmi.cache import CacheError, extracted

    try:
        return str(extracted(path))
    except (CacheError, ValueError) as exc:
        raise FmuLoadError(
            component, f"cannot extract FMU file {str(path)!r}: {exc}", path=path
        ) from None
    except FileNotFoundError:
        raise FmuLoadError(component, f"FMU file {str(path)!r} does not exist", path=path) from None


# --------------------------------------------------------------------------- stderr
class _StderrToLog:
    """A ``sys.stderr`` stand-in that appends each line to a log (``sink(text)``)."""

    def __init__(self, sink: Callable[[str], None]):
        self.sink, self._part = sink, ""

    def write(self, text: str) -> int:
        self._part += text
        *lines, self._part = self._part.split("\n")
        for line in lines:
            if line.strip():
                self.sink(line)
        return len(text)

    def flush(self) -> None:
        if self._part.strip():
            self.sink(self._part)
        self._part = ""


@contextlib.contextmanager
def capture_stderr(sink: Callable[[str], None]):
    """Route Python-level ``sys.stderr`` writes (a Python-based FMU's messages) to ``sink``."""
    proxy = _StderrToLog(sink)
    with contextlib.redirect_stderr(proxy):
        try:
            yield
        finally:
            proxy.flush()


def _one_line(text: str) -> str:
    """The informative last line of a (possibly multi-line) FMU message.

    ``"Fatal py exception ...\\nValueError('L_e must be > 0')"`` -> ``"L_e must be > 0"``.
    """
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
    if not lines:
        return ""
    last = lines[-1]
    m = re.match(r"^[A-Za-z_][\w.]*\((['\"])(.*)\1\)$", last)
    return m.group(2) if m else last


# --------------------------------------------------------------------------- the host
class FmuInstance:
    """One initialised co-simulation instance of an FMU (see the module docstring).

    ``FmuInstance(path, "motor_1", {"L_e": 4e-5})``. By name (tools, tests): ``set``, ``get``,
    ``get_dict``, ``step(h, inputs)`` from ``.time``. The master's path: ``bind(inputs,
    outputs)`` once, then ``do_step(t, h, values)`` -> output values and ``outputs()``.
    """

    def __init__(
        self,
        path: str | Path,
        name: str = "instance",
        parameters: Mapping | None = None,
        *,
        description=None,
        start_time: float = 0.0,
        stop_time: float | None = None,
        logging: bool = True,
    ):
        from fmpy.fmi2 import FMU2Slave

        self.name = name
        self.path = Path(path)
        self.log: list[tuple[int, str, str]] = []
        self.fmu = None
        self.time = float(start_time)
        md = description or read_description(self.path, name)
        self.md = md
        self.variables = {v.name: v for v in md.modelVariables}
        unzipdir = _unzipdir(self.path, name)
        self._callbacks = _log_callbacks(self.log)
        quiet = capture_stderr(self._note) if logging else contextlib.nullcontext()
        with quiet:
            try:
                fmu = FMU2Slave(
                    guid=md.guid,
                    unzipDirectory=unzipdir,
                    modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name,
                )
                fmu.instantiate(callbacks=self._callbacks, loggingOn=logging)
            except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exceptions
                raise FmuLoadError(
                    name, f"cannot instantiate {str(self.path)!r}: {exc}{self.log_text()}",
                    log=self.log, path=self.path,
                ) from None  # fmt: skip
            self.fmu = fmu
            self._initialise(dict(parameters or {}), start_time, stop_time)
        self.bind([], [])

    def _initialise(self, parameters: dict, start_time, stop_time) -> None:
        name = self.name
        current = None
        try:
            self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
            for current, value in parameters.items():
                self._set_one(current, value)
            current = None
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()
        except FmuError:
            self.close()
            raise
        except Exception as exc:  # noqa: BLE001 - FMICallException and the FMU's own errors
            message = self.model_message() or str(exc)
            parameter = current or _named_parameter(message, parameters)
            self.close()
            what = (f"parameter {parameter} = {parameters[parameter]!r} rejected"
                    if parameter else "initialisation failed")  # fmt: skip
            raise FmuInitError(
                name, f"{what}: {message}", parameter=parameter, log=self.log, path=self.path
            ) from None

    def _note(self, text: str) -> None:
        self.log.append((3, "stderr", text))
        del self.log[:-_KEEP_LOG]

    # ---------------------------------------------------------------- by name
    def vr(self, name: str) -> int:
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise ValueError(f"{self.md.modelName} has no variable {name!r}") from None

    def _set_one(self, name: str, value) -> None:
        v = self.variables.get(name)
        if v is None:
            raise FmuInitError(self.name, f"the FMU has no variable {name!r}", parameter=name)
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
            raise FmuInitError(self.name, f"variable {name} has unsupported type {v.type}")

    def set(self, values: Mapping) -> None:
        """Set variables by name (the type comes from the model description)."""
        for name, value in values.items():
            self._set_one(name, value)

    def get(self, names: Iterable[str]) -> list[float]:
        """Real values by name."""
        return self.fmu.getReal([self.vr(n) for n in names])

    def get_dict(self, names: Iterable[str]) -> dict[str, float]:
        names = list(names)
        return dict(zip(names, self.get(names), strict=True))

    def names(self, causality: str) -> list[str]:
        """Variable names of a causality (``"output"``, ``"input"``, ``"parameter"``)."""
        return [v.name for v in self.md.modelVariables if v.causality == causality]

    def step(self, h: float, inputs: Mapping[str, float] | None = None) -> None:
        """Set Real ``inputs`` by name and step from ``.time`` by ``h`` (the same calls as
        ``do_step``)."""
        names = list(inputs or {})
        self.bind(names, [])
        self.do_step(self.time, h, [float(inputs[n]) for n in names])

    # ---------------------------------------------------------------- the master's path
    def bind(self, inputs: Sequence[str], outputs: Sequence[str]) -> None:
        """Fix the Real inputs and outputs of ``do_step``: value references and buffers, and
        the FMU's own fmi2SetReal, fmi2DoStep and fmi2GetReal called directly (through cffi
        function pointers, ``_step_calls``), without fmpy's per-call wrappers."""
        for n in (*inputs, *outputs):
            self.vr(n)
        self.n_in, self.n_out = len(inputs), len(outputs)
        self.in_refs = [self.vr(n) for n in inputs]
        self.out_refs = [self.vr(n) for n in outputs]
        (self._c, self._set, self._do, self._get, self._in_vr, self._in_buf, self._out_vr,
         self._out_buf, self._unpack) = _step_calls(self)  # fmt: skip

    def outputs(self) -> list[float]:
        """The bound outputs now (e.g. after initialisation)."""
        if self.n_out and self._get(self._c, self._out_vr, self.n_out, self._out_buf) > 1:
            raise FmuStepError(self.name, f"fmi2GetReal failed{self.log_text()}", log=self.log)
        return self._unpack(self._out_buf, self.n_out)

    def do_step(self, t: float, h: float, inputs: Sequence[float]) -> list[float]:
        """Set the bound inputs, ``fmi2DoStep(t, h)``, return the bound outputs."""
        c, n_in, n_out = self._c, self.n_in, self.n_out
        try:
            if n_in:
                self._in_buf[0:n_in] = inputs
                if (status := self._set(c, self._in_vr, n_in, self._in_buf)) > 1:
                    raise RuntimeError(failed_call("fmi2SetReal", status))
            if (status := self._do(c, t, h, 1)) > 1:
                raise RuntimeError(failed_call("fmi2DoStep", status))
            if n_out and (status := self._get(c, self._out_vr, n_out, self._out_buf)) > 1:
                raise RuntimeError(failed_call("fmi2GetReal", status))
        except Exception as exc:  # noqa: BLE001 - the FMU's own exceptions included
            raise self.step_error(t, str(exc)) from None
        self.time = t + h
        return self._unpack(self._out_buf, n_out)

    def step_error(self, t: float, what: str) -> FmuStepError:
        """The error of a step from ``t`` that failed with ``what`` (e.g. ``fmi2DoStep
        returned error``), with the FMU's last message."""
        return FmuStepError(
            self.name, f"FMU error at t = {t:.6g} s: {what}{self.log_text()}", log=self.log
        )

    def c_functions(self) -> tuple[int, int, int, int]:
        """The addresses of the fmi2Component and of the FMU's fmi2SetReal, fmi2DoStep and
        fmi2GetReal, for a stepping loop in C over this instance (``cosim.run.native``; the
        instance stays owned, initialised and freed here)."""
        if self.fmu is None:
            raise FmuStepError(self.name, "the instance is closed")
        dll = self.fmu.dll
        funcs = [ctypes.cast(getattr(dll, f), ctypes.c_void_p).value for f in _STEP_FUNCTIONS]
        return (int(self.fmu.component), *funcs)

    # ---------------------------------------------------------------- messages
    def model_message(self) -> str:
        """The FMU's last warning or error message, on one line ('' if none)."""
        texts = [_one_line(text) for status, _, text in self.log if status >= 1 and text]
        texts = [t for t in texts if t]
        return texts[-1] if texts else ""

    def log_text(self) -> str:
        """`` (FMU log: ...)`` with the FMU's last message, for a failure line ('' if none)."""
        msg = self.model_message()
        return f" (FMU log: {msg})" if msg else ""

    # ---------------------------------------------------------------- life cycle
    def close(self) -> None:
        fmu, self.fmu = self.fmu, None
        if fmu is None:
            return
        for call in (fmu.terminate, fmu.freeInstance):
            try:
                call()
            except Exception:  # noqa: BLE001 - best effort on shutdown
                pass

    def __enter__(self) -> FmuInstance:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def failed_call(call: str, status: int) -> str:
    """A failed FMI call of a step, as a failure line says it: ``fmi2DoStep returned error``,
    ``fmi2SetReal failed``."""
    if call == "fmi2DoStep":
        return f"{call} returned {STATUS[status] if 0 <= status < len(STATUS) else status}"
    return f"{call} failed"


_STEP_FUNCTIONS = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")


def _step_calls(inst: FmuInstance) -> tuple:
    """(component, fmi2SetReal, fmi2DoStep, fmi2GetReal, input value references, input
    buffer, output value references, output buffer, unpack) for ``inst``'s bound variables:
    the FMU's own three functions as cffi function pointers of the project's extension (a
    call costs about a third of a ctypes call through fmpy's function objects; the same
    doubles cross). A status comes back as an ``int``."""
    from cosim._native import ffi

    c, set_real, do_step, get_real = inst.c_functions()
    return (
        ffi.cast("void *", c),
        ffi.cast("cosim_fmi2_set_real", set_real),
        ffi.cast("cosim_fmi2_do_step", do_step),
        ffi.cast("cosim_fmi2_get_real", get_real),
        ffi.new("unsigned int[]", inst.in_refs or [0]),
        ffi.new("double[]", max(1, inst.n_in)),
        ffi.new("unsigned int[]", inst.out_refs or [0]),
        ffi.new("double[]", max(1, inst.n_out)),
        ffi.unpack,
    )


def _named_parameter(message: str, parameters: Mapping) -> str | None:
    """The scenario parameter a model message names (the longest name that appears whole)."""
    for name in sorted(parameters, key=len, reverse=True):
        if re.search(rf"(?<![\w.\[]){re.escape(name)}(?![\w\[])", message):
            return name
    return None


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
        del log[:-_KEEP_LOG]  # keep the latest messages only

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return callbacks
