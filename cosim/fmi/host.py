"""The one FMU host: FMI 2.0 and FMI 3.0, co-simulation and model exchange, behind one protocol.

The master, the nodes, the tests and the benchmarks all use ``FmuInstance``; the kind comes
from the model description (``interface="cs" | "me"`` chooses when an FMU has both; the
default is co-simulation, as fmusim's), and ``FmuInstance(...)`` returns the adapter of that
interface: ``cosim.fmi.cs2.Fmi2CoSimulation``, ``cosim.fmi.cs3.Fmi3CoSimulation`` or
``cosim.fmi.me.ModelExchange`` (FMI 2.0 and 3.0, integrated between communication points by
``cosim.fmi.solvers``). Every adapter runs the same sequence:

1. read ``modelDescription.xml``; the archive's extracted folder comes from the extraction
   cache (``cosim.fmi.cache``: keyed by the file's sha256, extracted once for every run and
   process, nothing in the temporary folder; instances of one FMU share the folder);
2. instantiate with a logger callback (every message lands in ``.log`` as ``(status,
   category, text)``; ``warnings()`` gives those at warning and above);
3. FMI 2.0: ``fmi2SetupExperiment(tolerance, start, stop)``;
4. the parameters and start values, one set call each by the declared type (in the
   *instantiated* state, before initialisation: parameters and every variable whose
   ``initial`` is ``exact`` or ``approx``, as FMI 2.0 section 3.2.3 and FMI 3.0 allow);
5. enter Initialization Mode (FMI 3.0 with tolerance, start and stop time); with
   ``initialize=False`` the instance stays there, so a master can set the connected inputs
   from their sources' initial outputs (``set_inputs``, ``outputs``) before
   ``exit_initialization()``; model exchange then runs the initial event iteration;
6. per step: ``do_step(t, h, inputs)`` sets the bound inputs, advances to ``t + h`` (a
   co-simulation step, or the solver across the interval with its events), returns the bound
   outputs as floats (``bind`` fixes the two lists; every scalar type is carried as a
   float64 and converted back exactly where representable);
7. ``close()``: Terminate and FreeInstance after a normal run, FreeInstance alone after an
   Error, nothing after a Fatal (FMI 2.0 section 2.1.5, FMI 3.0 section 2.3.1).

Every failure is an ``FmuError`` naming the component and carrying the FMU's own message:
``FmuLoadError`` (the file is not a usable FMI 2.0/3.0 FMU, or instantiation failed),
``FmuInitError`` (setting a value or initialisation failed; ``.parameter`` names the value the
FMU rejected when it can be told), ``FmuStepError`` (a step failed) and ``FmuTerminated`` (the
model ended the simulation: ``fmi2Discard`` with ``fmi2Terminated``, FMI 3.0's
``terminateSimulation``; ``.time`` is the last successful time). What a Python-based FMU
prints on ``sys.stderr`` while it is initialised or stepped is kept in its log instead of the
terminal (``capture_stderr``; not with ``logging=False``, where the FMU's stderr is its only
channel): the failure line carries it once.

The logger callback is kept on the instance for its whole life: the FMU holds a pointer to it.
"""

from __future__ import annotations

import contextlib
import math
import re
import threading
import zipfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

STATUS = ("OK", "warning", "discard", "error", "fatal", "pending")
#: ``fmu_log`` levels: the lowest FMI status of the messages an instance keeps for run.json
LOG_LEVELS = {"ok": 0, "warning": 1, "error": 3}
_KEEP_LOG = 50  # messages kept per instance
INTERFACES = ("cs", "me")
_INTERFACE_NAMES = {"cs": "co-simulation", "me": "model exchange"}
#: the FMI types a signal can carry (as a float64 on the bus and in the results)
NUMERIC_TYPES = (
    "Real", "Integer", "Enumeration", "Boolean",  # FMI 2.0
    "Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
    "UInt64",  # FMI 3.0 (and Boolean, Enumeration)
)  # fmt: skip
_INTEGER_RANGE = {
    "Integer": (-(2**31), 2**31 - 1), "Enumeration": (-(2**63), 2**63 - 1),
    "Int8": (-(2**7), 2**7 - 1), "UInt8": (0, 2**8 - 1), "Int16": (-(2**15), 2**15 - 1),
    "UInt16": (0, 2**16 - 1), "Int32": (-(2**31), 2**31 - 1), "UInt32": (0, 2**32 - 1),
    "Int64": (-(2**63), 2**63 - 1), "UInt64": (0, 2**64 - 1),
}  # fmt: skip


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
    """The file is not a usable FMI 2.0/3.0 FMU, or instantiation failed."""


class FmuInitError(FmuError):
    """Setting a value or initialising failed; ``parameter`` is the one rejected (if known)."""

    def __init__(self, component: str, reason: str, *, parameter: str | None = None, **kw):
        super().__init__(component, reason, **kw)
        self.parameter = parameter


class FmuStepError(FmuError):
    """Setting the inputs, the step or reading the outputs failed."""


class FmuTerminated(FmuError):
    """The model ended the simulation at ``time`` (the last successful time); ``outputs``
    are the bound outputs then (None when they could not be read)."""

    def __init__(self, component: str, time: float, outputs: list[float] | None = None, **kw):
        super().__init__(component, f"terminated by {component} at t = {time:.6g} s", **kw)
        self.time, self.outputs = float(time), outputs


# --------------------------------------------------------------------------- files
def fmi_major(md) -> int:
    """2 or 3: the FMI version of a model description."""
    return 3 if str(md.fmiVersion).startswith("3") else 2


def interfaces(md) -> tuple[str, ...]:
    """The interfaces a model description declares, of ``INTERFACES``."""
    return tuple(k for k, e in (("cs", md.coSimulation), ("me", md.modelExchange)) if e)


def read_description(path: str | Path, component: str = "?"):
    """The model description of an FMI 2.0 or 3.0 FMU with a co-simulation or
    model-exchange interface; ``FmuLoadError`` naming file and component."""
    from fmpy import read_model_description

    from cosim.archive import ArchiveError, check_fmu

    path = Path(path)
    if not path.is_file():
        raise FmuLoadError(component, f"FMU file {str(path)!r} does not exist", path=path)
    try:
        check_fmu(path)  # hostile archives and XML (cosim/archive.py) before fmpy reads it
    except ArchiveError as exc:
        why = exc.why if exc.path == str(path) else str(exc)
        raise FmuLoadError(component, f"cannot read FMU file {str(path)!r}: {why}",
                           path=path) from None  # fmt: skip
    except OSError as exc:
        raise FmuLoadError(component, f"cannot read FMU file {str(path)!r}: "
                           f"{exc.strerror or exc}", path=path) from None  # fmt: skip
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
    version = str(md.fmiVersion)
    if version == "1.0":
        raise FmuLoadError(
            component, f"{str(path)!r} is an FMI 1.0 FMU: not supported (FMI 2.0 and 3.0 are)",
            path=path,
        )  # fmt: skip
    if not (version == "2.0" or version.startswith("3.")):
        raise FmuLoadError(component, f"{str(path)!r}: unknown FMI version {version}", path=path)
    if not interfaces(md):
        other = " (scheduled execution only: not supported)" if getattr(
            md, "scheduledExecution", None) else ""  # fmt: skip
        raise FmuLoadError(
            component,
            f"{str(path)!r} has no co-simulation or model-exchange interface{other}",
            path=path,
        )
    return md


def choose_interface(md, wanted: str | None, component: str = "?") -> str:
    """``wanted`` (``"cs"`` or ``"me"``) if the FMU has it, else the one it has (co-simulation
    first, as fmusim); ``FmuLoadError`` when ``wanted`` is not offered."""
    have = interfaces(md)
    if wanted is None:
        return have[0]
    if wanted not in INTERFACES:
        raise FmuLoadError(component, f"interface must be one of {INTERFACES}, got {wanted!r}")
    if wanted not in have:
        names = {"cs": "co-simulation", "me": "model exchange"}
        raise FmuLoadError(
            component,
            f"the FMU has no {names[wanted]} interface (it has: "
            f"{', '.join(names[k] for k in have)})",
        )
    return wanted


def settable_before_init(v) -> bool:
    """Whether a master may set ``v`` in the instantiated state: an input, or a non-constant
    variable with ``initial`` exact or approx (parameters have exact by default; FMI 2.0
    section 3.2.3, FMI 3.0 section 2.4.7.1)."""
    if v.causality == "input":
        return True
    if v.variability == "constant" or v.causality == "independent":
        return False
    initial = v.initial
    if initial is None:
        initial = "exact" if v.causality in ("parameter", "structuralParameter") else None
    return initial in ("exact", "approx")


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


# --------------------------------------------------------------------------- values
def to_float(fmi_type: str, value) -> float:
    """A value of an FMI type as the float64 the bus and the results carry (exact for every
    type but 64-bit integers beyond 2**53)."""
    return float(value)


def from_float(fmi_type: str, x: float, name: str = "value"):
    """The float64 ``x`` as a value of ``fmi_type``: Booleans are ``x != 0``, integers and
    enumerations must be whole numbers in range (``ValueError`` naming ``name`` else)."""
    if fmi_type in ("Real", "Float64"):
        return float(x)
    if fmi_type == "Float32":
        return float(x)
    if fmi_type == "Boolean":
        return bool(x)
    lo, hi = _INTEGER_RANGE.get(fmi_type, (None, None))
    if lo is None:
        raise ValueError(f"{name} is of type {fmi_type}, which a signal cannot carry")
    if isinstance(x, bool):
        x = int(x)
    if isinstance(x, float):
        if not (math.isfinite(x) and x.is_integer()):
            raise ValueError(f"{name} ({fmi_type}) must be a whole number, got {x!r}")
        x = int(x)
    if not lo <= int(x) <= hi:
        raise ValueError(f"{name} ({fmi_type}) must be in [{lo}, {hi}], got {x!r}")
    return int(x)


def _set_value(v, value):
    """A scenario value (TOML/SSP: number, bool, string) for variable ``v``: an enumeration
    also by its item's name."""
    if v.type == "Enumeration" and isinstance(value, str):
        items = getattr(getattr(v, "declaredType", None), "items", None) or []
        for item in items:
            if item.name == value:
                return int(item.value)
        names = ", ".join(repr(i.name) for i in items)
        raise ValueError(f"{v.name} has no enumeration item {value!r} (items: {names})")
    if v.type == "String":
        return str(value)
    if v.type == "Boolean":
        return bool(value)
    return from_float(v.type, value, v.name) if v.type not in ("Real", "Float64", "Float32") \
        else float(value)


# --------------------------------------------------------------------------- the host
_ONCE: dict[str, str] = {}  # GUID -> the live instance's name, of canBeInstantiatedOnlyOnce
_ONCE_LOCK = threading.Lock()


class FmuInstance:
    """One instance of an FMU through the adapter of its interface (module docstring).

    ``FmuInstance(path, "motor_1", {"L_e": 4e-5})``. By name (tools, tests): ``set``, ``get``,
    ``get_dict``, ``step(h, inputs)`` from ``.time``. The master's path: ``bind(inputs,
    outputs)`` once, then ``do_step(t, h, values)`` -> output values and ``outputs()``.
    """

    version = 2
    interface = "cs"

    def __new__(cls, path=None, *args, description=None, interface=None, **kwargs):
        if cls is not FmuInstance or path is None:
            return object.__new__(cls)
        name = args[0] if args else kwargs.get("name", "instance")
        md = description or read_description(Path(path), name)
        kind = choose_interface(md, interface, name)
        obj = object.__new__(adapter_class(fmi_major(md), kind))
        obj._read = md  # for __init__: the file is read once
        return obj

    def __init__(
        self,
        path: str | Path,
        name: str = "instance",
        parameters: Mapping | None = None,
        *,
        description=None,
        interface: str | None = None,
        solver=None,
        start_time: float = 0.0,
        stop_time: float | None = None,
        tolerance: float | None = None,
        logging: bool = True,
        initialize: bool = True,
        keep_log: str = "warning",
    ):
        if keep_log not in LOG_LEVELS:
            raise ValueError(f"fmu_log must be one of {', '.join(LOG_LEVELS)}, got {keep_log!r}")
        self._keep_from = LOG_LEVELS[keep_log]
        self.name = name
        self.path = Path(path)
        self.log: list[tuple[int, str, str]] = []
        #: the messages kept for run.json: at the ``keep_log`` level and above (the last 1000)
        self.warned: list[tuple[int, str, str]] = []
        self.fmu = None
        self.state = "new"  # instantiated, initialization, stepping, error, fatal, closed
        self.time = float(start_time)
        self.start_time, self.stop_time, self.tolerance = float(start_time), stop_time, tolerance
        md = description or getattr(self, "_read", None) or read_description(self.path, name)
        self.md = md
        self.interface = choose_interface(md, interface, name)
        if type(self) is FmuInstance:  # made by FmuInstance.__new__(FmuInstance): adapt now
            self.__class__ = adapter_class(fmi_major(md), self.interface)
        self.variables = {v.name: v for v in md.modelVariables}
        clocks = [v.name for v in md.modelVariables if v.type == "Clock"]
        if clocks:
            raise FmuLoadError(
                name, f"the FMU has clocks ({', '.join(clocks[:5])}): FMI 3.0 clocks are not "
                "supported", path=self.path)  # fmt: skip
        self.solver_spec = solver
        self._once_key = None
        self._offered = [e for e in (md.coSimulation, md.modelExchange) if e is not None]
        if any(getattr(e, "needsExecutionTool", False) for e in self._offered):
            # the host's note (with the FMU's warnings in run.json, not in the FMU's own log)
            self.warned.append((1, "cosim", f"{md.modelName} declares needsExecutionTool: it "
                                f"runs only where the tool that exported it "
                                f"({md.generationTool or '?'}) is installed"))  # fmt: skip
        unzipdir = _unzipdir(self.path, name)
        self._claim_once()
        quiet = capture_stderr(self._note) if logging else contextlib.nullcontext()
        try:
            with quiet:
                try:
                    self._instantiate(unzipdir, logging)
                except FmuError:
                    raise
                except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exceptions
                    raise FmuLoadError(
                        name, f"cannot instantiate {str(self.path)!r}: {exc}{self.log_text()}",
                        log=self.log, path=self.path,
                    ) from None  # fmt: skip
                self.state = "instantiated"
                self._initialise(dict(parameters or {}), initialize)
        except BaseException:
            self._release_once()
            raise
        self.bind([], [])

    # ---------------------------------------------------------------- adapter hooks
    def _instantiate(self, unzipdir: str, logging: bool) -> None:
        raise NotImplementedError

    def _setup_experiment(self) -> None:
        """FMI 2.0's fmi2SetupExperiment (FMI 3.0 passes these to EnterInitializationMode)."""

    def _enter_initialization(self) -> None:
        raise NotImplementedError

    def _exit_initialization(self) -> None:
        self.fmu.exitInitializationMode()

    def _advance(self, t: float, h: float) -> None:
        """From ``t`` to ``t + h`` with the inputs set; raises ``FmuTerminated`` (after
        setting ``self.time``) when the model ends the simulation."""
        raise NotImplementedError

    def _accessors(self, fmi_type: str) -> tuple[Callable, Callable]:
        """(set(vrs, values), get(vrs) -> values) of a type."""
        raise NotImplementedError

    # ---------------------------------------------------------------- initialisation
    def _claim_once(self) -> None:
        """``canBeInstantiatedOnlyOncePerProcess``: a second live instance in this process is
        refused in one line (a distributed run gives each its own process)."""
        if not any(getattr(e, "canBeInstantiatedOnlyOncePerProcess", False)
                   for e in self._offered):  # fmt: skip
            return
        key = str(self.md.guid)
        with _ONCE_LOCK:
            other = _ONCE.get(key)
            if other is not None:
                raise FmuLoadError(
                    self.name, f"{self.md.modelName} can be instantiated only once per process "
                    f"(canBeInstantiatedOnlyOncePerProcess) and {other!r} already is: run it "
                    "with --distributed (one process per component)", path=self.path)  # fmt: skip
            _ONCE[key] = self.name
            self._once_key = key

    def _release_once(self) -> None:
        key, self._once_key = self._once_key, None
        if key is not None:
            with _ONCE_LOCK:
                _ONCE.pop(key, None)

    def _initialise(self, parameters: dict, initialize: bool) -> None:
        current = None
        self._parameters = parameters
        try:
            self._setup_experiment()
            for current, value in parameters.items():
                self._set_one(current, value)
            current = None
            self._enter_initialization()
            self.state = "initialization"
            if initialize:
                self.exit_initialization()
        except FmuError:
            self.close()
            raise
        except Exception as exc:  # noqa: BLE001 - FMICallException and the FMU's own errors
            raise self._init_error(exc, current) from None

    def _init_error(self, exc: BaseException, current: str | None = None) -> FmuInitError:
        """The instance closed and the error of a failed initialisation, naming the parameter
        the model's message names (or the one being set)."""
        self._mark(exc)
        parameters = self._parameters
        message = self.model_message() or str(exc)
        parameter = current or _named_parameter(message, parameters)
        self.close()
        what = (f"parameter {parameter} = {parameters[parameter]!r} rejected"
                if parameter else "initialisation failed")  # fmt: skip
        return FmuInitError(self.name, f"{what}: {message}", parameter=parameter, log=self.log,
                            path=self.path)  # fmt: skip

    def exit_initialization(self) -> None:
        """Leave Initialization Mode (model exchange: the initial event iteration too)."""
        if self.state != "initialization":
            return
        try:
            self._exit_initialization()
        except FmuError:
            self.close()
            raise
        except Exception as exc:  # noqa: BLE001 - FMICallException and the FMU's own errors
            raise self._init_error(exc) from None
        self.state = "stepping"

    def _mark(self, exc: BaseException) -> None:
        """Remember an Error or Fatal status of a failed call (``close`` depends on it)."""
        status = getattr(exc, "status", None)
        if status == 4:
            self.state = "fatal"
        elif status == 3 and self.state != "fatal":
            self.state = "error"

    def _note(self, text: str) -> None:
        self.log.append((3, "stderr", text))
        del self.log[:-_KEEP_LOG]

    # ---------------------------------------------------------------- by name
    def vr(self, name: str) -> int:
        return self.var(name).valueReference

    def var(self, name: str):
        try:
            return self.variables[name]
        except KeyError:
            raise ValueError(f"{self.md.modelName} has no variable {name!r}") from None

    def _set_one(self, name: str, value) -> None:
        v = self.variables.get(name)
        if v is None:
            raise FmuInitError(self.name, f"the FMU has no variable {name!r}", parameter=name)
        if getattr(v, "dimensions", None):
            raise FmuInitError(self.name, f"variable {name} is an array: not supported",
                               parameter=name)  # fmt: skip
        if v.type not in (*NUMERIC_TYPES, "String"):
            raise FmuInitError(self.name, f"variable {name} has unsupported type {v.type}",
                               parameter=name)  # fmt: skip
        try:
            x = _set_value(v, value)
        except ValueError as exc:
            raise FmuInitError(self.name, str(exc), parameter=name) from None
        setter, _ = self._accessors(v.type)
        setter([v.valueReference], [x])

    def set(self, values: Mapping) -> None:
        """Set variables by name (the type comes from the model description)."""
        for name, value in values.items():
            self._set_one(name, value)

    def get(self, names: Iterable[str]) -> list[float]:
        """Values by name, as floats (any numeric type)."""
        out = []
        for n in names:
            v = self.var(n)
            _, getter = self._accessors(v.type)
            out.append(to_float(v.type, getter([v.valueReference])[0]))
        return out

    def get_strings(self, names: Sequence[str]) -> list[str]:
        """The values of String variables by name (decoded from UTF-8)."""
        vrs = [self._string(n).valueReference for n in names]
        _, getter = self._accessors("String")
        return [x.decode("utf-8", "replace") if isinstance(x, bytes) else ("" if x is None
                else str(x)) for x in getter(vrs)]  # fmt: skip

    def set_strings(self, names: Sequence[str], values: Sequence[str]) -> None:
        """Set String variables by name."""
        vrs = [self._string(n).valueReference for n in names]
        setter, _ = self._accessors("String")
        setter(vrs, [str(v) for v in values])

    def _string(self, name: str):
        v = self.var(name)
        if v.type != "String" or getattr(v, "dimensions", None):
            raise ValueError(f"variable {name} of {self.md.modelName} is not a scalar String")
        return v

    def get_dict(self, names: Iterable[str]) -> dict[str, float]:
        names = list(names)
        return dict(zip(names, self.get(names), strict=True))

    def names(self, causality: str) -> list[str]:
        """Variable names of a causality (``"output"``, ``"input"``, ``"parameter"``)."""
        return [v.name for v in self.md.modelVariables if v.causality == causality]

    def step(self, h: float, inputs: Mapping[str, float] | None = None) -> None:
        """Set ``inputs`` by name and step from ``.time`` by ``h`` (the same calls as
        ``do_step``)."""
        names = list(inputs or {})
        outs = list(getattr(self, "_out_names", []))
        self.bind(names, outs)
        self.do_step(self.time, h, [float(inputs[n]) for n in names])

    # ---------------------------------------------------------------- the master's path
    def bind(self, inputs: Sequence[str], outputs: Sequence[str]) -> None:
        """Fix the inputs and outputs of ``do_step`` (scalar variables of any numeric type),
        grouped by type for one set/get call per type."""
        ins = [self._scalar(n) for n in inputs]
        outs = [self._scalar(n) for n in outputs]
        self._in_names, self._out_names = list(inputs), list(outputs)
        self.n_in, self.n_out = len(ins), len(outs)
        self.in_refs = [v.valueReference for v in ins]
        self.out_refs = [v.valueReference for v in outs]
        self.in_types = [v.type for v in ins]
        self.out_types = [v.type for v in outs]
        self._in_groups = self._groups(ins, 0)
        self._out_groups = self._groups(outs, 1)
        self._bound()

    def _bound(self) -> None:
        """After ``bind``: an adapter's fast path (none by default)."""

    def _scalar(self, name: str):
        v = self.var(name)
        if getattr(v, "dimensions", None):
            raise ValueError(
                f"variable {name} of {self.md.modelName} is an array: arrays cannot be "
                "connected or recorded (only scalar variables)"
            )
        if v.type not in NUMERIC_TYPES:
            raise ValueError(
                f"variable {name} of {self.md.modelName} is of type {v.type}: a signal carries "
                "numbers (Real/Float, Integer/Int, Boolean, Enumeration)"
            )
        return v

    def _groups(self, variables, which: int) -> list[tuple]:
        """[(call, value references, positions, type)] per type, in first-use order."""
        groups: dict[str, tuple[list, list]] = {}
        for pos, v in enumerate(variables):
            vrs, where = groups.setdefault(v.type, ([], []))
            vrs.append(v.valueReference)
            where.append(pos)
        return [(self._accessors(t)[which], vrs, where, t) for t, (vrs, where) in groups.items()]

    def feedthrough(self) -> set[int]:
        """The positions of the bound inputs on which a bound output depends directly (the
        model structure's ``dependencies`` of the outputs; absent: on every input; a recorded
        input on itself only)."""
        if not self.n_in or not self.n_out:
            return set()
        position = {n: p for p, n in enumerate(self._in_names)}
        declared = {u.variable.name: u.dependencies for u in (self.md.outputs or [])
                    if u.variable is not None}  # fmt: skip
        out: set[int] = set()
        for name in self._out_names:
            if name not in declared and name in position:
                out.add(position[name])  # a recorded input: the value set, nothing else
                continue
            deps = declared.get(name)
            if deps is None:
                return set(range(self.n_in))
            out |= {position[d.name] for d in deps if d.name in position}
        return out

    def set_inputs(self, values: Sequence[float]) -> None:
        """Set the bound inputs (floats, converted to each input's type)."""
        names = self._in_names
        for setter, vrs, where, typ in self._in_groups:
            setter(vrs, [from_float(typ, values[i], names[i]) for i in where])

    def _read_outputs(self) -> list[float]:
        out = [0.0] * self.n_out
        for getter, vrs, where, _ in self._out_groups:
            for i, x in zip(where, getter(vrs), strict=True):
                out[i] = float(x)
        return out

    def outputs(self) -> list[float]:
        """The bound outputs now (e.g. after initialisation)."""
        try:
            return self._read_outputs()
        except Exception as exc:  # noqa: BLE001 - FMICallException and the FMU's own errors
            self._mark(exc)
            raise FmuStepError(self.name, f"reading the outputs failed: {exc}{self.log_text()}",
                               log=self.log) from None  # fmt: skip

    def do_step(self, t: float, h: float, inputs: Sequence[float]) -> list[float]:
        """Set the bound inputs, advance from ``t`` to ``t + h``, return the bound outputs.
        ``FmuTerminated`` when the model ended the simulation (its outputs then attached)."""
        try:
            if self.n_in:
                self.set_inputs(inputs)
            self._advance(t, h)
            out = self._read_outputs() if self.n_out else []
        except FmuTerminated as exc:
            with contextlib.suppress(Exception):
                exc.outputs = self._read_outputs() if self.n_out else []
            raise
        except FmuError:
            raise
        except Exception as exc:  # noqa: BLE001 - the FMU's own exceptions included
            self._mark(exc)
            raise self.step_error(t, _call_failure(exc)) from None
        self.time = t + h
        return out

    def step_error(self, t: float, what: str) -> FmuStepError:
        """The error of a step from ``t`` that failed with ``what`` (e.g. ``fmi2DoStep
        returned error``), with the FMU's last message."""
        return FmuStepError(
            self.name, f"FMU error at t = {t:.6g} s: {what}{self.log_text()}", log=self.log
        )

    def native(self) -> bool:
        """Whether the native C loop calls this instance's FMI functions itself
        (``c_functions``); else it calls back into ``do_step``."""
        return False

    def c_functions(self):
        """The C functions a native stepping loop calls (``cosim.run.native``); only FMI 2.0
        co-simulation instances with Real inputs and outputs have them."""
        raise FmuStepError(
            self.name,
            "the native backend steps FMI 2.0 co-simulation FMUs with Real signals; this is "
            f"FMI {self.version}.0 {_INTERFACE_NAMES[self.interface]} (use the default backend)",
        )

    # ---------------------------------------------------------------- messages
    def _logged(self, status: int, category: str, text: str) -> None:
        entry = (int(status), category, text)
        self.log.append(entry)
        del self.log[:-_KEEP_LOG]  # keep the latest messages only
        if status >= self._keep_from:
            self.warned.append(entry)
            del self.warned[:-1000]

    def model_message(self) -> str:
        """The FMU's last warning or error message, on one line ('' if none)."""
        texts = [_one_line(text) for status, _, text in self.log if status >= 1 and text]
        texts = [t for t in texts if t]
        return texts[-1] if texts else ""

    def log_text(self) -> str:
        """`` (FMU log: ...)`` with the FMU's last message, for a failure line ('' if none)."""
        msg = self.model_message()
        return f" (FMU log: {msg})" if msg else ""

    def warnings(self) -> list[tuple[str, str, str]]:
        """The messages kept (``keep_log``: warning and above by default): (status, category,
        text)."""
        return [(STATUS[s] if 0 <= s < len(STATUS) else str(s), c, t) for s, c, t in self.warned]

    # ---------------------------------------------------------------- life cycle
    def close(self) -> None:
        """Terminate and free (after an Error only free; after a Fatal nothing)."""
        fmu, self.fmu = self.fmu, None
        state, self.state = self.state, "closed"
        self._release_once()
        if fmu is None or state == "fatal":
            return
        calls = [fmu.freeInstance] if state in ("error", "instantiated") else [
            fmu.terminate, fmu.freeInstance]  # fmt: skip
        for call in calls:
            try:
                call()
            except Exception:  # noqa: BLE001 - best effort on shutdown
                pass

    def __enter__(self) -> FmuInstance:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def adapter_class(version: int, interface: str) -> type[FmuInstance]:
    """The adapter of an FMI version and interface."""
    if interface == "me":
        from cosim.fmi.me import ModelExchange

        return ModelExchange
    if version == 3:
        from cosim.fmi.cs3 import Fmi3CoSimulation

        return Fmi3CoSimulation
    from cosim.fmi.cs2 import Fmi2CoSimulation

    return Fmi2CoSimulation


def _call_failure(exc: BaseException) -> str:
    """A failed FMI call as a failure line says it (``fmi2DoStep returned error``)."""
    function, status = getattr(exc, "function", None), getattr(exc, "status", None)
    if function and status is not None:
        return failed_call(function, status)
    return str(exc)


def failed_call(call: str, status: int) -> str:
    """A failed FMI call of a step, as a failure line says it: ``fmi2DoStep returned error``,
    ``fmi2SetReal failed``."""
    if call.endswith("DoStep"):
        return f"{call} returned {STATUS[status] if 0 <= status < len(STATUS) else status}"
    return f"{call} failed"


def _named_parameter(message: str, parameters: Mapping) -> str | None:
    """The scenario parameter a model message names (the longest name that appears whole)."""
    for name in sorted(parameters, key=len, reverse=True):
        if re.search(rf"(?<![\w.\[]){re.escape(name)}(?![\w\[])", message):
            return name
    return None
