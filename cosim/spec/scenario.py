"""Scenario files (TOML) -> validated dataclasses, with line-numbered errors.

A scenario names its components (FMU kind or file, instance name, parameters), the connections
between them, the communication step, stop time, coupling scheme, output folder and bus
settings. The format (see ``cosim/scenarios/quad_cube.toml`` for a full example)::

    name = "demo"
    step = 0.001              # communication step, s
    start_time = 0.0          # s (default 0)
    output_interval = 0.01    # s between the rows of the results file (default: every step)
    fmu_log = "warning"       # FMU messages kept in run.json: "ok" (all), "warning", "error"
    stop_time = 2.0           # s
    coupling = "jacobi"       # or "gauss-seidel"
    output = "out"            # results go to <output>/<run id>/
    record = ["plant.y"]      # extra outputs to record besides the connected ones
    connections = [
      "source.y -> plant.u",  # direct: in Gauss-Seidel the target sees the value of this step
      "plant.y ~> ctrl.u",    # delayed by one communication step (breaks a loop)
      # a linear transformation: the input receives factor * output + offset
      { connect = "plant.w -> ctrl.omega", factor = 0.10471975511965977, offset = 0.0 },
      # no automatic unit conversion on this one (SSP's suppressUnitConversion)
      { connect = "plant.i -> ctrl.i", suppress_unit_conversion = true },
    ]

    [bus]                     # zenoh; COSIM_ZENOH_* environment variables override it
    mode = "peer"
    connect = []
    listen = []
    publish_every = 10        # publish signals every N macro steps (0 = never)
    history = 2000            # samples per signal kept for late subscribers (0 = none)
    # config = "zenoh.json5"  # zenoh's own JSON5 config (TLS, access control), relative to
                              # this file; see docs/multihost.md

    [components.plant]
    kind = "bldc_motor"       # an FMU kind (see `cosim fmus build --help`), or:
    # fmu = "path/to/file.fmu"
    parameters = { R_e = 0.2 }  # parameters and start values (any variable FMI lets a
                                # master set before initialisation)
    # interface = "me"        # of an FMU with both: "cs" (default) or "me" (model exchange)
    # solver = { name = "cvode", rtol = 1e-6 }   # model exchange (cosim/spec/solver.py)

    [summary]                 # optional roles for the summary and plots (see cosim.results)
    reference = ["source.y"]
    flown = ["plant.y"]

    [export]                  # optional: the outputs of `cosim export-fmu` (default: the
    outputs = ["plant.y"]     # summary's signals; docs/export-fmu.md)

Names. A signal is ``component.variable``: the component an identifier, the variable the FMU's
own name, as it is (``a.y``, ``a.der(x)``, ``a.m.x[1,2]``: everything after the first dot), or
in single quotes when it holds white space, a quote or an arrow (``a.'my var' -> b.u``,
``"a.'der(x, y)' ~> b.u"``; a quote inside the name is doubled: ``a.'it''s'``). The same in
``record`` and ``[summary]`` entries. ``str(Connection)`` writes this form back, quoting only a
name that needs it.

Connections. Each entry of ``connections`` is a string ``"a.out -> b.in"`` (``~>``: delayed
one step) or an inline table with the keys ``connect`` (that string, required), ``factor``
(default 1), ``offset`` (default 0) and ``suppress_unit_conversion`` (default false). The input
receives ``factor * x + offset`` where ``x`` is the output's value converted to the input's
unit: as SSP 1.0 specifies for a connection's ``ssc:LinearTransformation``, unit conversions
happen first and the transformation is applied to the converted value ("the value of source is
already converted to the target unit in the formula above"). The conversion is automatic when
the two ends are in different units with the same SI base-unit exponents in their FMUs'
``UnitDefinitions`` (``cosim.fmi.variables.resolve_units`` folds it into ``factor`` and
``offset``); ``suppress_unit_conversion = true`` (SSP's ``suppressUnitConversion="true"``)
turns it off: then the transformation alone is applied, and units are not compared.

This layer checks structure only; a ``kind`` is any identifier here, and ``cosim.fmi`` checks it
against the catalogue of FMU kinds and the variables against the FMUs' model descriptions (with
the same ``file:line`` errors).
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

from cosim.spec.bus import HISTORY, MODES, PUBLISH_EVERY, BusConfig
from cosim.spec.events import parse_events, watched_signals
from cosim.spec.locator import KeyLocator, ScenarioError, toml_syntax_error
from cosim.spec.solver import SolverError, SolverSpec

COUPLINGS = ("jacobi", "gauss-seidel")
SUMMARY_ROLES = (
    "reference",  # reference path signals (x, y, z ...)
    "flown",  # the matching flown signals, same order
    "tilt",  # angles whose magnitude is the tilt (roll, pitch), rad
    "rotor_speed",  # rotor speeds, rad/s
    "current",  # motor currents, A
    "energy",  # electrical energy counters, J (final value summed)
    "power",  # electrical power, W
    "swing",  # swing angle(s), rad (max and residual after the reference ends)
)
TOP_KEYS = (
    "name",
    "description",
    "step",
    "start_time",
    "stop_time",
    "output_interval",
    "fmu_log",
    "coupling",
    "output",
    "record",
    "connections",
    "components",
    "bus",
    "summary",
    "plots",
    "events",
    "export",
)
COMPONENT_KEYS = ("kind", "fmu", "parameters", "interface", "solver")
BUS_KEYS = ("mode", "connect", "listen", "publish_every", "history", "config")
CONNECTION_KEYS = ("connect", "factor", "offset", "suppress_unit_conversion")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: a variable name written as it is: no white space, no quote, no arrow
_BARE = r"(?:(?![-~]>)[^\s'])+"
_ENDPOINT = re.compile(rf"\s*([A-Za-z_][A-Za-z0-9_]*)\.(?:'((?:[^']|'')*)'|({_BARE}))")
_ARROW = re.compile(r"\s*(->|~>)")

ParamValue = float | int | bool | str


@dataclass(frozen=True)
class ComponentSpec:
    """One FMU instance: ``name`` (instance), ``kind`` (catalogue name) or ``fmu`` (file)."""

    name: str
    kind: str | None
    fmu: Path | None
    parameters: dict[str, ParamValue]
    line: int | None = None
    parameter_lines: dict[str, int | None] = field(default_factory=dict, compare=False)
    interface: str | None = None  # "cs" or "me"; None: the FMU's (co-simulation first)
    solver: SolverSpec | None = None  # model exchange: how to integrate (None: defaults)


@dataclass(frozen=True)
class Connection:
    """``source.output -> target.input`` (``delayed``: written ``~>``, one step late).

    ``factor``, ``offset``: the input receives ``factor * output + offset`` (an SSP
    ``LinearTransformation``; 1 and 0 pass the value through untouched)."""

    source: str
    output: str
    target: str
    input: str
    delayed: bool = False
    line: int | None = None
    factor: float = 1.0
    offset: float = 0.0
    #: no automatic unit conversion (SSP ``suppressUnitConversion``): ``factor`` and
    #: ``offset`` alone, and the units of the two ends are not compared
    suppress_unit_conversion: bool = False
    #: set by ``cosim.fmi.variables.resolve_units``: (output unit, input unit) of the unit
    #: conversion folded into ``factor`` and ``offset``; None: none folded in
    units: tuple[str, str] | None = None
    #: the factor and offset as written, before a unit conversion was folded in (None: they
    #: are ``factor`` and ``offset``)
    given: tuple[float, float] | None = None

    @property
    def transformed(self) -> bool:
        """True when the input is not the output itself (a factor other than 1 or an offset)."""
        return self.factor != 1.0 or self.offset != 0.0

    @property
    def written(self) -> tuple[float, float]:
        """The factor and offset as written in the scenario (without a folded unit
        conversion): what an export writes as its ``LinearTransformation``."""
        return self.given if self.given is not None else (self.factor, self.offset)

    def __str__(self) -> str:
        arrow = "~>" if self.delayed else "->"
        return (f"{self.source}.{quote_name(self.output)} {arrow} "
                f"{self.target}.{quote_name(self.input)}")  # fmt: skip


def quote_name(name: str) -> str:
    """A variable name as a connection or signal string writes it: as it is, or in single
    quotes (a quote inside doubled) when it is empty or holds white space, a quote or an
    arrow."""
    if re.fullmatch(_BARE, name):
        return name
    return "'" + name.replace("'", "''") + "'"


def _endpoint(text: str, pos: int):
    """``(component, variable, end)`` of ``component.variable`` at ``pos``, or None."""
    m = _ENDPOINT.match(text, pos)
    if not m:
        return None
    var = m.group(2).replace("''", "'") if m.group(2) is not None else m.group(3)
    return m.group(1), var, m.end()


def parse_connection(text: str) -> tuple[str, str, str, str, bool] | None:
    """``(source, output, target, input, delayed)`` of ``"a.out -> b.in"`` (``~>``: delayed;
    a variable name may be single-quoted, see the module docstring), or None when malformed."""
    a = _endpoint(text, 0)
    if a is None:
        return None
    arrow = _ARROW.match(text, a[2])
    if arrow is None:
        return None
    b = _endpoint(text, arrow.end())
    if b is None or text[b[2]:].strip():
        return None
    return a[0], a[1], b[0], b[1], arrow.group(1) == "~>"


def parse_signal(text: str) -> tuple[str, str] | None:
    """``(component, variable)`` of ``"component.variable"`` (the variable as it is, or
    single-quoted), or None when malformed."""
    m = _endpoint(text, 0)
    if m is None or text[m[2]:].strip():
        return None
    return m[0], m[1]


@dataclass(frozen=True)
class Scenario:
    """A structurally valid scenario (``cosim.fmi`` checks it against the FMUs)."""

    name: str
    path: Path
    step: float  # communication step, s
    stop_time: float  # s
    coupling: str
    output: Path
    components: tuple[ComponentSpec, ...]
    connections: tuple[Connection, ...]
    bus: BusConfig
    record: tuple[tuple[str, str], ...] = ()
    summary: dict[str, tuple[tuple[str, str], ...]] = field(default_factory=dict)
    plots: bool = True
    description: str = ""
    locator: KeyLocator | None = field(default=None, compare=False, repr=False)
    start_time: float = 0.0  # s
    #: s between the rows written to the results file (None: every step; a whole number of
    #: steps); the record in memory and the summary keep every step
    output_interval: float | None = None
    #: the FMUs' messages kept in run.json: "warning" (and above, the default), "error", "ok"
    fmu_log: str = "warning"
    #: String connections and recorded String variables, moved here out of ``connections``
    #: and ``record`` by ``cosim.fmi.variables.resolve_units`` once the FMUs say which are
    #: Strings (the numeric wiring never sees them; ``cosim.run.strings`` carries them)
    #: what changes while the run goes (``[[events]]``: ``cosim.spec.events``)
    events: tuple = ()
    #: ``[export] outputs``: the outputs of the FMU ``cosim export-fmu`` writes (empty: the
    #: summary's signals; cosim/export_fmu.py)
    export_outputs: tuple[tuple[str, str], ...] = ()
    string_connections: tuple[Connection, ...] = ()
    string_record: tuple[tuple[str, str], ...] = ()
    #: key path -> where a value set after the file came from (``--set motor_1.R_e=0.1``):
    #: a message about that key names it instead of a line of the file
    origins: Mapping[tuple, str] = field(default_factory=dict, compare=False, repr=False)

    @property
    def n_steps(self) -> int:
        """Number of communication steps from start_time to stop_time."""
        return int(round((self.stop_time - self.start_time) / self.step))

    def point(self, k: int) -> float:
        """Communication point k: ``start_time + k step`` (computed so, never accumulated),
        the last one exactly ``stop_time``."""
        return self.start_time + k * self.step if k < self.n_steps else self.stop_time

    def step_size(self, k: int) -> float:
        """The step from point k: ``step``; the last one ends exactly at ``stop_time``."""
        return self.step if k < self.n_steps - 1 else self.stop_time - self.point(k)

    def component(self, name: str) -> ComponentSpec:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)

    def line(self, key: tuple) -> int | None:
        """The line of a key path (``("components", "motor", "parameters", "L_e")``)."""
        return self.locator.line(key) if self.locator else None

    def source(self, key: tuple) -> str:
        """The file a key path was written in: the scenario's own, or the one its locator
        names (an SSP archive's ``SystemStructure.ssd`` or ``.ssv`` files)."""
        file = getattr(self.locator, "file", None)
        return file(key) if file is not None else str(self.path)

    def where(self, key: tuple) -> str:
        """``file:line`` of a key path (``file`` alone when the line is unknown; the setting
        that gave the value, such as ``--set motor_1.R_e=0.1``, when it came from one)."""
        if key in self.origins:
            return self.origins[key]
        line = self.line(key)
        return f"{self.source(key)}:{line}" if line else self.source(key)

    def error(self, key: tuple, message: str) -> ScenarioError:
        if key in self.origins:
            return ScenarioError(self.origins[key], None, message)
        return ScenarioError(self.source(key), self.line(key), message)

    def with_overrides(self, **changes) -> Scenario:
        """A copy with ``start_time``, ``stop_time``, ``step`` or ``coupling`` replaced (e.g.
        from flags).

        Errors name the field, not a line of the file: the value did not come from it.
        """
        if "start_time" in changes:
            v = changes["start_time"]
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"start_time must be a finite number, got {v!r}")
            changes["start_time"] = float(v)
        for key in ("stop_time", "step"):
            if key in changes:
                v = changes[key]
                if (
                    isinstance(v, bool)
                    or not isinstance(v, int | float)
                    or not (math.isfinite(v) and v > 0)
                ):
                    raise ValueError(f"{key} must be a finite number > 0, got {v!r}")
        if "coupling" in changes and changes["coupling"] not in COUPLINGS:
            raise ValueError(f"coupling must be one of {COUPLINGS}, got {changes['coupling']!r}")
        new = replace(self, **changes)
        span = new.stop_time - new.start_time
        if span < new.step * (1 - 1e-9):
            raise ValueError(f"stop_time ({new.stop_time:g} s) must be >= start_time + step "
                             f"({new.start_time:g} + {new.step:g} s)")  # fmt: skip
        if not whole_steps(span, new.step):
            raise ValueError(
                f"stop_time - start_time ({span:g} s) must be a whole number of steps "
                f"({new.step:g} s)"
            )
        return new

    def with_(self, settings: dict[str, ParamValue] | None = None, **overrides) -> Scenario:
        """A copy with ``{"component.parameter": value}`` settings (the component part may be
        a glob: ``"motor_*.R_e"``) and ``start_time``, ``stop_time``, ``step`` or
        ``coupling`` replaced; the same checks as ``cosim run --set`` and its flags."""
        from cosim.spec.build import with_settings

        sc = with_settings(self, settings) if settings else self
        return sc.with_overrides(**overrides) if overrides else sc

    def to_toml(self) -> str:
        """The scenario as the TOML text of a scenario file (``parse_scenario`` reads it back
        to an equal scenario; ``cosim.spec.build.to_toml``)."""
        from cosim.spec.build import to_toml

        return to_toml(self)

    def with_parameters(self, values: dict[str, dict[str, ParamValue]],
                        origin: str | None = None) -> Scenario:  # fmt: skip
        """A copy with component parameters set (``{component: {parameter: value}}``, e.g.
        from ``--set``); they replace or add to the scenario's. The FMU checks names and types
        later, as for parameters written in the file; ``origin`` (e.g. ``"--set"``) is what
        their messages name: ``--set motor_1.R_e=0.1: unknown parameter ...``."""
        origins = dict(self.origins)
        comps = list(self.components)
        names = [c.name for c in comps]
        for comp, params in values.items():
            if comp not in names:
                raise ValueError(
                    f"no component {comp!r} in scenario {self.name!r} (components: "
                    f"{', '.join(names)})"
                )
            for key, value in params.items():
                if isinstance(value, float) and not math.isfinite(value):
                    raise ValueError(f"{comp}.{key} must be a finite number, got {value!r}")
            i = names.index(comp)
            comps[i] = replace(comps[i], parameters={**comps[i].parameters, **params})
            if origin:
                for key, value in params.items():
                    shown = str(value).lower() if isinstance(value, bool) else value
                    origins[("components", comp, "parameters", key)] = (
                        f"{origin} {comp}.{key}={shown}")
        return replace(self, components=tuple(comps), origins=origins)

    # ---- derived structure shared by the master and the nodes
    def inputs_of(self, name: str) -> list[Connection]:
        """Connections into component ``name``, in file order."""
        return [c for c in self.connections if c.target == name]

    def exported_outputs(self, name: str) -> list[str]:
        """Outputs of ``name`` the master needs: connected or recorded, sorted by first use."""
        seen: dict[str, None] = {}
        for c in self.connections:
            if c.source == name:
                seen.setdefault(c.output, None)
        for comp, var in self.record:
            if comp == name:
                seen.setdefault(var, None)
        for signals in self.summary.values():
            for comp, var in signals:
                if comp == name:
                    seen.setdefault(var, None)
        return list(seen)

    def only(self, component: str) -> Scenario:
        """A view whose FMU checks concern only ``component``'s own variables (a node's)."""
        comps = tuple(c for c in self.components if c.name == component)
        conns = tuple(
            c for c in self.connections if c.target == component and c.source == component
        )
        return replace(self, components=comps, connections=conns, record=(), summary={})


def flag_value(raw: str):
    """A command-line value (``--set``, ``--vary``, ``--solver``): true/false, an int, a
    float, or else the text itself."""
    raw = raw.strip()
    if raw.lower() in ("true", "false"):
        return raw.lower() == "true"
    for kind in (int, float):
        try:
            return kind(raw)
        except ValueError:
            continue
    return raw


def whole_steps(stop_time: float, step: float) -> bool:
    n = int(round(stop_time / step))
    return abs(n * step - stop_time) <= 1e-9 * max(1.0, stop_time)


# --------------------------------------------------------------------------- loading
def shipped_scenarios() -> dict[str, Path]:
    """Name -> path of the scenarios shipped in ``cosim/scenarios``."""
    folder = resources.files("cosim.scenarios")
    return {p.name[:-5]: Path(str(p)) for p in folder.iterdir() if p.name.endswith(".toml")}


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A shipped scenario name (``quad_cube``) or a path to a TOML, SSP or SSD file."""
    p = Path(name_or_path)
    try:
        exists, is_file = p.exists(), p.is_file()
    except (OSError, ValueError) as exc:  # a name too long, a NUL: no such file
        why = getattr(exc, "strerror", None) or str(exc)
        raise ValueError(f"scenario file {str(p)[:200]!r} cannot be read ({why})") from None
    if p.suffix in (".toml", ".ssp", ".ssd") or exists:
        if not is_file:
            raise ValueError(f"scenario file {str(p)!r} does not exist")
        return p
    shipped = shipped_scenarios()
    if str(name_or_path) in shipped:
        return shipped[str(name_or_path)]
    raise ValueError(
        f"scenario must be a TOML, .ssp or .ssd file or one of {sorted(shipped)}, "
        f"got {str(name_or_path)!r}"
    )


def load_scenario(name_or_path: str | Path = "quad_cube") -> Scenario:
    """Parse and structurally validate a scenario: a TOML file, or an SSP archive / SSD file
    (``cosim.spec.ssp``, by suffix or content); raises ``ScenarioError`` (a ValueError)."""
    from cosim.spec import ssp

    path = resolve_scenario_path(name_or_path)
    if ssp.is_system_structure(path):
        return ssp.load_ssp(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(str(path), None, ssp.NEITHER) from None
    return parse_scenario(text, path)


class _Reader:
    """The parsed TOML of one file and its locator: typed getters with ``file:line`` errors."""

    def __init__(self, text: str, path: Path):
        self.path = path
        try:
            self.data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise toml_syntax_error(path, text, exc) from None
        self.loc = KeyLocator(text)

    def err(self, key: tuple, message: str) -> ScenarioError:
        # a key the file lacks altogether (a missing top-level key or table): its first line
        return ScenarioError(str(self.path), self.loc.line(key) or 1, message)

    def only_keys(self, table: dict, key: tuple, accepted, what: str) -> None:
        for k in table:
            if k not in accepted:
                raise self.err(
                    (*key, k), f"unknown key {k!r}{what} (accepted: {', '.join(sorted(accepted))})"
                )

    def typed(self, key: str, typ, default):
        v = self.data.get(key, default)
        if not isinstance(v, typ) or (typ in (int, float) and isinstance(v, bool)):
            raise self.err((key,), f"{key} must be {_typename(typ)}, got {v!r}")
        return v

    def positive(self, key: str, default: float) -> float:
        v = self.data.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.err((key,), f"{key} must be a number > 0, got {v!r}")
        if not (math.isfinite(v) and v > 0):
            raise self.err((key,), f"{key} must be a finite number > 0, got {v!r}")
        return float(v)


def parse_scenario(text: str, path: str | Path = "<scenario>") -> Scenario:
    """Parse the TOML text of a scenario; raises ``ScenarioError`` naming ``file:line``."""
    r = _Reader(text, Path(path))
    r.only_keys(r.data, (), TOP_KEYS, "")
    step = r.positive("step", 0.001)
    start_time = r.data.get("start_time", 0.0)
    if isinstance(start_time, bool) or not isinstance(start_time, int | float) or not (
        math.isfinite(start_time)
    ):
        raise r.err(("start_time",), f"start_time must be a finite number, got {start_time!r}")
    start_time = float(start_time)
    stop_time = r.positive("stop_time", start_time + 1.0)
    if stop_time - start_time < step * (1 - 1e-9):
        raise r.err(("stop_time",), f"stop_time must be >= start_time + step ({start_time} + "
                    f"{step}), got {stop_time}")  # fmt: skip
    if not whole_steps(stop_time - start_time, step):
        raise r.err(
            ("stop_time",), f"stop_time - start_time ({stop_time - start_time:g}) must be a "
            f"whole number of steps ({step} s)"
        )
    coupling = r.typed("coupling", str, "jacobi")
    if coupling not in COUPLINGS:
        raise r.err(("coupling",), f"coupling must be one of {COUPLINGS}, got {coupling!r}")
    components = _components(r)
    names = {c.name for c in components}
    summary = _summary(r, names)
    events = parse_events(r, names, start_time, stop_time)
    record = _signal_list(r, ("record",), r.data.get("record", []), "record", names)
    # the signals the conditions watch are recorded (the master reads them at each point)
    watched = watched_signals(events, record)
    sc = Scenario(
        name=r.typed("name", str, r.path.stem),
        path=r.path,
        step=step,
        stop_time=stop_time,
        coupling=coupling,
        output=Path(r.typed("output", str, "out")),
        components=components,
        connections=_connections(r, names),
        bus=_bus(r),
        record=record + watched,
        summary=summary,
        plots=r.typed("plots", bool, True),
        description=r.typed("description", str, ""),
        locator=r.loc,
        start_time=start_time,
        output_interval=_output_interval(r, step),
        fmu_log=_fmu_log(r),
        events=events,
        export_outputs=_export_outputs(r, names),
    )
    return sc


FMU_LOG_LEVELS = ("ok", "warning", "error")


def _fmu_log(r: _Reader) -> str:
    v = r.typed("fmu_log", str, "warning")
    if v not in FMU_LOG_LEVELS:
        raise r.err(("fmu_log",), f"fmu_log must be one of {', '.join(FMU_LOG_LEVELS)}, "
                    f"got {v!r}")  # fmt: skip
    return v


def _output_interval(r: _Reader, step: float) -> float | None:
    if "output_interval" not in r.data:
        return None
    v = r.positive("output_interval", step)
    if not whole_steps(v, step):
        raise r.err(("output_interval",), f"output_interval ({v:g} s) must be a whole number "
                    f"of steps ({step:g} s)")  # fmt: skip
    return v


def output_stride(sc: Scenario) -> int:
    """Steps between the rows of the results file (``output_interval``; 1: every step)."""
    if sc.output_interval is None:
        return 1
    return max(1, int(round(sc.output_interval / sc.step)))


def _typename(typ) -> str:
    return {str: "a string", bool: "true or false", int: "an integer", float: "a number"}.get(
        typ, getattr(typ, "__name__", str(typ))
    )


def _components(r: _Reader) -> tuple[ComponentSpec, ...]:
    raw = r.data.get("components")
    if not isinstance(raw, dict) or not raw:
        raise r.err(("components",), "scenario needs at least one [components.<name>] table")
    return tuple(_component(r, name, table) for name, table in raw.items())


def _component(r: _Reader, name: str, table) -> ComponentSpec:
    key = ("components", name)
    if not _NAME.match(name):
        raise r.err(key, f"component name must be an identifier, got {name!r}")
    if not isinstance(table, dict):
        raise r.err(key, f"components.{name} must be a table")
    r.only_keys(table, key, COMPONENT_KEYS, f" in components.{name}")
    kind, fmu = table.get("kind"), table.get("fmu")
    if kind is None and fmu is None:
        raise r.err(key, f"components.{name} needs 'kind' (an FMU kind) or 'fmu' (a file)")
    if kind is not None and (not isinstance(kind, str) or not _NAME.match(kind)):
        raise r.err(
            (*key, "kind"),
            f"components.{name}.kind must be an FMU kind name "
            f"(see `cosim fmus build --help`), got {kind!r}",
        )
    if fmu is not None:
        if not isinstance(fmu, str):
            raise r.err((*key, "fmu"), f"components.{name}.fmu must be a path string")
        fmu = Path(fmu)
        if not fmu.is_absolute():
            fmu = (r.path.parent / fmu).resolve()
    params = table.get("parameters", {})
    if not isinstance(params, dict):
        raise r.err((*key, "parameters"), f"components.{name}.parameters must be a table")
    lines = {}
    for pname, value in params.items():
        lines[pname] = r.loc.line((*key, "parameters", pname))
        if not isinstance(value, bool | int | float | str):
            raise r.err(
                (*key, "parameters", pname),
                f"parameter {name}.{pname} must be a number, boolean or string, "
                f"got {type(value).__name__}",
            )
    interface = table.get("interface")
    if interface is not None and interface not in ("cs", "me"):
        raise r.err((*key, "interface"), f"components.{name}.interface must be \"cs\" "
                    f"(co-simulation) or \"me\" (model exchange), got {interface!r}")  # fmt: skip
    solver = None
    if "solver" in table:
        try:
            solver = SolverSpec.from_table(table["solver"])
        except SolverError as exc:
            where = (*key, "solver", exc.key) if exc.key else (*key, "solver")
            if r.loc.line(where) is None:
                where = (*key, "solver")
            raise r.err(where, f"components.{name}: {exc}") from None
    return ComponentSpec(name, kind, fmu, dict(params), r.loc.line(key), lines, interface,
                         solver)  # fmt: skip


def _connections(r: _Reader, names: set[str]) -> tuple[Connection, ...]:
    raw = r.data.get("connections", [])
    if not isinstance(raw, list):
        raise r.err(("connections",), "connections must be an array of 'a.out -> b.in' "
                    "strings (or { connect = 'a.out -> b.in', factor = ... } tables)")  # fmt: skip
    connections: list[Connection] = []
    driven: dict[tuple[str, str], Connection] = {}
    for i, item in enumerate(raw):
        conn = _connection(r, ("connections", i), item, names)
        first = driven.get((conn.target, conn.input))
        if first is not None:
            raise r.err(
                ("connections", i),
                f"input {conn.target}.{conn.input} is already "
                f"driven by '{first}' (line {first.line})",
            )
        driven[(conn.target, conn.input)] = conn
        connections.append(conn)
    return tuple(connections)


def _connection(r: _Reader, key: tuple, item, names: set[str]) -> Connection:
    factor, offset, suppress = 1.0, 0.0, False
    if isinstance(item, dict):
        r.only_keys(item, key, CONNECTION_KEYS, " in a connection table")
        text = item.get("connect")
        if not isinstance(text, str):
            raise r.err(key, "a connection table needs connect = 'component.output -> "
                        f"component.input', got {text!r}")  # fmt: skip
        for k in ("factor", "offset"):
            v = item.get(k, 1.0 if k == "factor" else 0.0)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise r.err((*key, k), f"connection {text!r}: {k} must be a finite number, "
                            f"got {v!r}")  # fmt: skip
        factor, offset = float(item.get("factor", 1.0)), float(item.get("offset", 0.0))
        suppress = item.get("suppress_unit_conversion", False)
        if not isinstance(suppress, bool):
            raise r.err((*key, "suppress_unit_conversion"),
                        f"connection {text!r}: suppress_unit_conversion must be true or "
                        f"false, got {suppress!r}")  # fmt: skip
    elif isinstance(item, str):
        text = item
    else:
        raise r.err(key, "connection must be a string 'a.out -> b.in' or a table { connect = "
                    f"'a.out -> b.in', factor = ..., offset = ... }}, got {item!r}")  # fmt: skip
    parsed = parse_connection(text)
    if parsed is None:
        raise r.err(
            key,
            f"malformed connection {text!r}: expected "
            "'component.output -> component.input' (or '~>' for a one-step delay; a variable "
            "name with spaces, quotes or arrows in single quotes: a.'my name' -> b.u)",
        )
    src, out, dst, inp, delayed = parsed
    for comp in (src, dst):
        if comp not in names:
            raise r.err(
                key,
                f"unknown component {comp!r} in connection {text!r} "
                f"(components: {', '.join(sorted(names))})",
            )
    for var in (out, inp):
        if not var:
            raise r.err(key, f"empty variable name in connection {text!r}")
    return Connection(src, out, dst, inp, delayed, r.loc.line(key), factor, offset,
                      suppress)  # fmt: skip


def _signal_list(r: _Reader, key: tuple, values, what: str, names: set[str]):
    if not isinstance(values, list):
        raise r.err(key, f"{what} must be an array of 'component.variable' strings")
    out = []
    for i, v in enumerate(values):
        parsed = parse_signal(v) if isinstance(v, str) else None
        if parsed is None or not parsed[1]:
            raise r.err((*key, i), f"{what} entry must be 'component.variable' (a variable "
                        f"name with spaces or quotes in single quotes), got {v!r}")  # fmt: skip
        comp, var = parsed
        if comp not in names:
            raise r.err((*key, i), f"unknown component {comp!r} in {what} entry {v!r}")
        out.append((comp, var))
    return tuple(out)


def _export_outputs(r: _Reader, names: set[str]) -> tuple[tuple[str, str], ...]:
    raw = r.data.get("export", {})
    if not isinstance(raw, dict):
        raise r.err(("export",), "export must be a table (outputs = [signals])")
    r.only_keys(raw, ("export",), ("outputs",), " in export")
    return _signal_list(r, ("export", "outputs"), raw.get("outputs", []), "export.outputs",
                        names)  # fmt: skip


def _summary(r: _Reader, names: set[str]) -> dict[str, tuple[tuple[str, str], ...]]:
    raw = r.data.get("summary", {})
    if not isinstance(raw, dict):
        raise r.err(("summary",), "summary must be a table of role = [signals]")
    r.only_keys(raw, ("summary",), SUMMARY_ROLES, " in summary")
    summary = {
        role: _signal_list(r, ("summary", role), values, f"summary.{role}", names)
        for role, values in raw.items()
    }
    if len(summary.get("reference", ())) != len(summary.get("flown", ())):
        raise r.err(
            ("summary", "flown"),
            "summary.reference and summary.flown must have the "
            "same length (pairs of reference and flown signals)",
        )
    return summary


def _bus(r: _Reader) -> BusConfig:
    raw = r.data.get("bus", {})
    if not isinstance(raw, dict):
        raise r.err(("bus",), "bus must be a table")
    r.only_keys(raw, ("bus",), BUS_KEYS, " in bus")
    mode = raw.get("mode", "peer")
    if mode not in MODES:
        raise r.err(("bus", "mode"), f"bus.mode must be one of {MODES}, got {mode!r}")
    endpoints = {}
    for k in ("connect", "listen"):
        v = raw.get(k, [])
        if not isinstance(v, list) or not all(isinstance(e, str) and "/" in e for e in v):
            raise r.err(("bus", k), f"bus.{k} must be an array of endpoints like 'tcp/host:port'")
        endpoints[k] = tuple(v)
    counts = {}
    for k, default in (("publish_every", PUBLISH_EVERY), ("history", HISTORY)):
        v = raw.get(k, default)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise r.err(("bus", k), f"bus.{k} must be an integer >= 0 (0 = off), got {v!r}")
        counts[k] = v
    config = raw.get("config", "")
    if not isinstance(config, str):
        raise r.err(("bus", "config"), f"bus.config must be a JSON5 file name, got {config!r}")
    if config:
        config = str(r.path.parent / config)
    origins = {k: f"{r.path}:{r.loc.line(('bus', k))}" for k in raw}
    return BusConfig(mode, endpoints["connect"], endpoints["listen"], **counts, config=config,
                     origins=origins)  # fmt: skip


# --------------------------------------------------------------------------- ordering
def stepping_order(sc: Scenario) -> tuple[list[list[str]], frozenset[int]]:
    """Components grouped in stepping order, and the direct connections read from the last
    communication point (indices into ``sc.connections``).

    Jacobi: one level with every component (all step in parallel from the outputs of the last
    communication point; the second item is empty: every connection reads ``t_k`` anyway).
    Gauss-Seidel: topological levels of the direct (``->``) connections; a component steps
    after every component that feeds it directly. A cycle of direct connections is broken
    where the scenario order says: of the components on the cycle, the one listed first steps
    first and takes its inputs from the cycle as they were at the last communication point
    (as if those connections were written ``~>``; they are the second item). Whether such a
    cycle is a real algebraic loop depends on the FMUs' declared dependencies:
    ``cosim.fmi.variables.check_variables`` refuses one (``algebraic_loop``). Derived from
    the scenario alone, so the master and every node agree.
    """
    names = [c.name for c in sc.components]
    if sc.coupling == "jacobi":
        return [names], frozenset()
    deps: dict[str, set[str]] = {n: set() for n in names}
    for c in sc.connections:
        if not c.delayed:
            deps[c.target].add(c.source)
    levels: list[list[str]] = []
    done: set[str] = set()
    lagged: set[int] = set()
    while len(done) < len(names):
        level = [n for n in names if n not in done and deps[n] <= done]
        if not level:
            left = {n: deps[n] - done for n in names if n not in done}
            first = next(n for n in names if n in left and _on_cycle(left, n))
            lagged |= {i for i, c in enumerate(sc.connections)
                       if not c.delayed and c.target == first and c.source not in done}
            level = [first]
            deps[first] = set(done)
        levels.append(level)
        done.update(level)
    return levels, frozenset(lagged)


def order_levels(sc: Scenario) -> list[list[str]]:
    """The stepping levels of ``stepping_order``."""
    return stepping_order(sc)[0]


def _on_cycle(deps: dict[str, set[str]], start: str) -> bool:
    """Whether ``start`` reaches itself through ``deps`` (component -> its direct sources)."""
    seen, todo = set(), list(deps[start])
    while todo:
        n = todo.pop()
        if n == start:
            return True
        if n not in seen and n in deps:
            seen.add(n)
            todo.extend(deps[n])
    return False
