"""Scenario files (TOML) -> validated dataclasses, with line-numbered errors.

A scenario names its components (FMU kind or file, instance name, parameters), the connections
between them, the communication step, stop time, coupling scheme, output folder and bus
settings. The format (see ``cosim/scenarios/quad_cube.toml`` for a full example)::

    name = "demo"
    step = 0.001              # communication step, s
    stop_time = 2.0           # s
    coupling = "jacobi"       # or "gauss-seidel"
    output = "out"            # results go to <output>/<run id>/
    record = ["plant.y"]      # extra outputs to record besides the connected ones
    connections = [
      "source.y -> plant.u",  # direct: in Gauss-Seidel the target sees the value of this step
      "plant.y ~> ctrl.u",    # delayed by one communication step (breaks a loop)
    ]

    [bus]                     # zenoh; COSIM_ZENOH_* environment variables override it
    mode = "peer"
    connect = []
    listen = []
    publish_every = 10        # publish signals every N macro steps (0 = never)

    [components.plant]
    kind = "bldc_motor"       # an FMU kind of fmus.build, or: fmu = "path/to/file.fmu"
    parameters = { R_e = 0.2 }

    [summary]                 # optional roles for the summary and plots (see cosim.results)
    reference = ["source.y"]
    flown = ["plant.y"]

``tomllib`` reports no line numbers for semantic errors, so ``KeyLocator`` finds every key,
table and array element in the text itself; every ``ScenarioError`` is ``file:line: message``.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

COUPLINGS = ("jacobi", "gauss-seidel")
BUS_MODES = ("peer", "client", "router")


def _fmu_kinds() -> tuple[str, ...]:
    """The FMU kinds ``fmus.build`` can build (default and optional ones)."""
    try:
        from fmus import build
    except ImportError:
        return ("trajectory", "bldc_motor", "multirotor_body", "controller", "crane")
    return tuple(build.KINDS) + tuple(getattr(build, "EXTRA_KINDS", {}))


FMU_KINDS = _fmu_kinds()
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
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_CONNECTION = re.compile(
    r"^\s*([A-Za-z_][A-Za-z0-9_]*)\.([A-Za-z_][A-Za-z0-9_.\[\]]*)\s*(->|~>)\s*"
    r"([A-Za-z_][A-Za-z0-9_]*)\.([A-Za-z_][A-Za-z0-9_.\[\]]*)\s*$"
)


class ScenarioError(ValueError):
    """A scenario problem, formatted ``<file>:<line>: <message>``."""

    def __init__(self, path: str, line: int | None, message: str):
        self.path, self.line, self.message = path, line, message
        where = f"{path}:{line}" if line else str(path)
        super().__init__(f"{where}: {message}")


# --------------------------------------------------------------------------- key locator
def _strip_comment(line: str) -> str:
    """The line without a trailing ``# comment`` (quotes respected)."""
    quote = None
    i = 0
    while i < len(line):
        ch = line[i]
        if quote:
            if ch == "\\" and quote == '"':
                i += 2
                continue
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            return line[:i]
        i += 1
    return line


def _dotted(text: str) -> tuple[str, ...]:
    parts = []
    for p in re.findall(r'"[^"]*"|\'[^\']*\'|[^.\s]+', text):
        parts.append(p[1:-1] if p[0] in "\"'" else p)
    return tuple(parts)


_STRING = re.compile(r'"(?:[^"\\]|\\.)*"|\'[^\']*\'')
_KEYVAL = re.compile(
    r"""^\s*((?:[A-Za-z0-9_\-]+|"[^"]*"|'[^']*')(?:\s*\.\s*(?:[A-Za-z0-9_\-]+|"[^"]*"|'[^']*'))*)\s*="""
)


class KeyLocator:
    """Maps key paths of a TOML text to their line numbers.

    ``line(("components", "motor_1", "kind"))`` is the line defining that key; the elements of
    an array are ``(..., "connections", 3)``; keys of inline tables are found as well. Falls back
    to the nearest enclosing key or table.
    """

    def __init__(self, text: str):
        self.lines: dict[tuple, int] = {}
        table: tuple = ()
        array_counts: dict[tuple, int] = {}
        open_array: tuple | None = None  # key of a multi-line array being read
        depth = 0
        count = 0
        for n, raw in enumerate(text.splitlines(), 1):
            s = _strip_comment(raw).strip()
            if not s:
                continue
            if open_array is not None:
                count = self._array_items(s, open_array, count, n)
                depth += s.count("[") - s.count("]")
                if depth <= 0:
                    open_array = None
                continue
            m = re.match(r"^\[\[\s*(.+?)\s*\]\]$", s)
            if m:
                base = _dotted(m.group(1))
                idx = array_counts.get(base, 0)
                array_counts[base] = idx + 1
                table = (*base, idx)
                self.lines.setdefault(table, n)
                self.lines.setdefault(base, n)
                continue
            m = re.match(r"^\[\s*(.+?)\s*\]$", s)
            if m:
                table = _dotted(m.group(1))
                for k in range(1, len(table) + 1):
                    self.lines.setdefault(table[:k], n)
                continue
            m = _KEYVAL.match(s)
            if not m:
                continue
            key = (*table, *_dotted(m.group(1)))
            for k in range(len(table) + 1, len(key) + 1):
                self.lines.setdefault(key[:k], n)
            value = s[m.end() :].strip()
            if value.startswith("{"):
                for im in re.finditer(r"[{,]\s*([A-Za-z0-9_\-]+|\"[^\"]*\")\s*=", value):
                    self.lines.setdefault((*key, _dotted(im.group(1))[0]), n)
            elif value.startswith("["):
                d = value.count("[") - value.count("]")
                c = self._array_items(value[1:], key, 0, n)
                if d > 0:
                    open_array, depth, count = key, d, c
        self._text_lines = text.splitlines()

    def _array_items(self, s: str, key: tuple, count: int, n: int) -> int:
        items = _STRING.findall(s)
        if not items:
            # numbers or other scalars: one per comma-separated token
            items = [t for t in re.split(r"[,\[\]]", s) if t.strip()]
        for _ in items:
            self.lines.setdefault((*key, count), n)
            count += 1
        return count

    def line(self, key: tuple) -> int | None:
        key = tuple(key)
        while key:
            if key in self.lines:
                return self.lines[key]
            key = key[:-1]
        return None


# --------------------------------------------------------------------------- dataclasses
ParamValue = float | int | bool | str


@dataclass(frozen=True)
class ComponentSpec:
    """One FMU instance: ``name`` (instance), ``kind`` (fmus.build kind) or ``fmu`` (file)."""

    name: str
    kind: str | None
    fmu: Path | None
    parameters: dict[str, ParamValue]
    line: int | None = None
    parameter_lines: dict[str, int | None] = field(default_factory=dict, compare=False)


@dataclass(frozen=True)
class Connection:
    """``source.output -> target.input`` (``delayed``: written ``~>``, one step late)."""

    source: str
    output: str
    target: str
    input: str
    delayed: bool = False
    line: int | None = None

    def __str__(self) -> str:
        arrow = "~>" if self.delayed else "->"
        return f"{self.source}.{self.output} {arrow} {self.target}.{self.input}"


@dataclass(frozen=True)
class BusSettings:
    """zenoh settings; ``publish_every`` = publish decimation in macro steps (0 = off)."""

    mode: str = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    publish_every: int = 10


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (structure only; ``check_variables`` checks it against FMUs)."""

    name: str
    path: Path
    step: float  # communication step, s
    stop_time: float  # s
    coupling: str
    output: Path
    components: tuple[ComponentSpec, ...]
    connections: tuple[Connection, ...]
    bus: BusSettings
    record: tuple[tuple[str, str], ...] = ()
    summary: dict[str, tuple[tuple[str, str], ...]] = field(default_factory=dict)
    plots: bool = True
    description: str = ""
    locator: KeyLocator | None = field(default=None, compare=False, repr=False)

    @property
    def n_steps(self) -> int:
        """Number of communication steps from 0 to stop_time."""
        return int(round(self.stop_time / self.step))

    def component(self, name: str) -> ComponentSpec:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)

    def error(self, key: tuple, message: str) -> ScenarioError:
        line = self.locator.line(key) if self.locator else None
        return ScenarioError(str(self.path), line, message)

    def with_overrides(self, **changes) -> Scenario:
        """A copy with some top-level fields replaced (e.g. ``stop_time``, ``step``)."""
        from dataclasses import replace

        if "stop_time" in changes:
            _check_positive(self, ("stop_time",), "stop_time", changes["stop_time"])
        if "step" in changes:
            _check_positive(self, ("step",), "step", changes["step"])
        if "coupling" in changes and changes["coupling"] not in COUPLINGS:
            raise ValueError(f"coupling must be one of {COUPLINGS}, got {changes['coupling']!r}")
        new = replace(self, **changes)
        if new.coupling == "gauss-seidel":
            order_levels(new)
        return new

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


def _check_positive(sc, key, what, value):
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise sc.error(key, f"{what} must be a number > 0, got {value!r}")
    if not (math.isfinite(value) and value > 0):
        raise sc.error(key, f"{what} must be a finite number > 0, got {value!r}")


# --------------------------------------------------------------------------- loading
def shipped_scenarios() -> dict[str, Path]:
    """Name -> path of the scenarios shipped in ``cosim/scenarios``."""
    folder = resources.files("cosim.scenarios")
    return {p.name[:-5]: Path(str(p)) for p in folder.iterdir() if p.name.endswith(".toml")}


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A shipped scenario name (``quad_cube``) or a path to a TOML file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise ValueError(f"scenario file {str(p)!r} does not exist")
        return p
    shipped = shipped_scenarios()
    if str(name_or_path) in shipped:
        return shipped[str(name_or_path)]
    raise ValueError(
        f"scenario must be a TOML file or one of {sorted(shipped)}, got {str(name_or_path)!r}"
    )


def load_scenario(name_or_path: str | Path = "quad_cube") -> Scenario:
    """Parse and structurally validate a scenario; raises ``ScenarioError`` (a ValueError)."""
    path = resolve_scenario_path(name_or_path)
    text = path.read_text(encoding="utf-8")
    return parse_scenario(text, path)


def parse_scenario(text: str, path: str | Path = "<scenario>") -> Scenario:
    path = Path(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column \d+\)", msg)
        line = int(m.group(1)) if m else None
        msg = re.sub(r" \(at line.*", "", msg)
        raise ScenarioError(str(path), line, f"TOML syntax: {msg}") from None
    loc = KeyLocator(text)

    def err(key, message):
        return ScenarioError(str(path), loc.line(key), message)

    known = {
        "name",
        "description",
        "step",
        "stop_time",
        "coupling",
        "output",
        "record",
        "connections",
        "components",
        "bus",
        "summary",
        "plots",
    }
    for k in data:
        if k not in known:
            raise err((k,), f"unknown key {k!r} (accepted: {', '.join(sorted(known))})")

    def get(key, typ, default, what):
        v = data.get(key, default)
        if not isinstance(v, typ) or (typ in (int, float) and isinstance(v, bool)):
            raise err((key,), f"{what} must be {_typename(typ)}, got {v!r}")
        return v

    name = get("name", str, path.stem, "name")
    description = get("description", str, "", "description")
    step = data.get("step", 0.001)
    stop_time = data.get("stop_time", 1.0)
    proto = Scenario(name, path, 1, 1, "jacobi", Path("out"), (), (), BusSettings(), locator=loc)
    _check_positive(proto, ("step",), "step", step)
    _check_positive(proto, ("stop_time",), "stop_time", stop_time)
    if stop_time < step:
        raise err(("stop_time",), f"stop_time must be >= step ({step}), got {stop_time}")
    coupling = get("coupling", str, "jacobi", "coupling")
    if coupling not in COUPLINGS:
        raise err(("coupling",), f"coupling must be one of {COUPLINGS}, got {coupling!r}")
    output = Path(get("output", str, "out", "output"))
    plots = get("plots", bool, True, "plots")

    # components
    comps_raw = data.get("components")
    if not isinstance(comps_raw, dict) or not comps_raw:
        raise err(("components",), "scenario needs at least one [components.<name>] table")
    components = []
    for cname, craw in comps_raw.items():
        key = ("components", cname)
        if not _NAME.match(cname):
            raise err(key, f"component name must be an identifier, got {cname!r}")
        if not isinstance(craw, dict):
            raise err(key, f"components.{cname} must be a table")
        for k in craw:
            if k not in ("kind", "fmu", "parameters"):
                raise err(
                    (*key, k),
                    f"unknown key {k!r} in components.{cname} (accepted: kind, fmu, parameters)",
                )
        kind = craw.get("kind")
        fmu = craw.get("fmu")
        if kind is None and fmu is None:
            raise err(key, f"components.{cname} needs 'kind' (one of {FMU_KINDS}) or 'fmu'")
        if kind is not None and (
            not isinstance(kind, str) or (fmu is None and kind not in FMU_KINDS)
        ):
            raise err(
                (*key, "kind"), f"components.{cname}.kind must be one of {FMU_KINDS}, got {kind!r}"
            )
        if fmu is not None:
            if not isinstance(fmu, str):
                raise err((*key, "fmu"), f"components.{cname}.fmu must be a path string")
            fmu = Path(fmu)
            if not fmu.is_absolute():
                fmu = (path.parent / fmu).resolve()
        params = craw.get("parameters", {})
        if not isinstance(params, dict):
            raise err((*key, "parameters"), f"components.{cname}.parameters must be a table")
        plines = {}
        for pname, pval in params.items():
            plines[pname] = loc.line((*key, "parameters", pname))
            if not isinstance(pval, bool | int | float | str):
                raise err(
                    (*key, "parameters", pname),
                    f"parameter {cname}.{pname} must be a number, boolean or string, "
                    f"got {type(pval).__name__}",
                )
        components.append(ComponentSpec(cname, kind, fmu, dict(params), loc.line(key), plines))
    names = {c.name for c in components}

    # connections
    conns_raw = data.get("connections", [])
    if not isinstance(conns_raw, list):
        raise err(("connections",), "connections must be an array of 'a.out -> b.in' strings")
    connections = []
    driven: dict[tuple[str, str], Connection] = {}
    for i, text_c in enumerate(conns_raw):
        key = ("connections", i)
        if not isinstance(text_c, str):
            raise err(key, f"connection must be a string 'a.out -> b.in', got {text_c!r}")
        m = _CONNECTION.match(text_c)
        if not m:
            raise err(
                key,
                f"malformed connection {text_c!r}: expected "
                "'component.output -> component.input' (or '~>' for a one-step delay)",
            )
        src, out, arrow, dst, inp = m.groups()
        for comp in (src, dst):
            if comp not in names:
                raise err(
                    key,
                    f"unknown component {comp!r} in connection {text_c!r} "
                    f"(components: {', '.join(sorted(names))})",
                )
        if src == dst and arrow == "->":
            raise err(
                key,
                f"algebraic loop without a delay: {text_c!r} feeds {src} back into "
                "itself; write '~>' for a one-step delay",
            )
        conn = Connection(src, out, dst, inp, arrow == "~>", loc.line(key))
        if (dst, inp) in driven:
            raise err(
                key,
                f"input {dst}.{inp} is already driven by "
                f"'{driven[(dst, inp)]}' (line {driven[(dst, inp)].line})",
            )
        driven[(dst, inp)] = conn
        connections.append(conn)

    def signal_list(key, values, what):
        if not isinstance(values, list):
            raise err(key, f"{what} must be an array of 'component.variable' strings")
        out = []
        for i, v in enumerate(values):
            if not isinstance(v, str) or v.count(".") < 1:
                raise err((*key, i), f"{what} entry must be 'component.variable', got {v!r}")
            comp, var = v.split(".", 1)
            if comp not in names:
                raise err((*key, i), f"unknown component {comp!r} in {what} entry {v!r}")
            out.append((comp, var))
        return tuple(out)

    record = signal_list(("record",), data.get("record", []), "record")
    summary_raw = data.get("summary", {})
    if not isinstance(summary_raw, dict):
        raise err(("summary",), "summary must be a table of role = [signals]")
    summary = {}
    for role, values in summary_raw.items():
        if role not in SUMMARY_ROLES:
            raise err(
                ("summary", role),
                f"unknown summary role {role!r} (accepted: {', '.join(SUMMARY_ROLES)})",
            )
        summary[role] = signal_list(("summary", role), values, f"summary.{role}")
    if len(summary.get("reference", ())) != len(summary.get("flown", ())):
        raise err(
            ("summary", "flown"),
            "summary.reference and summary.flown must have the "
            "same length (pairs of reference and flown signals)",
        )

    # bus
    bus_raw = data.get("bus", {})
    if not isinstance(bus_raw, dict):
        raise err(("bus",), "bus must be a table")
    for k in bus_raw:
        if k not in ("mode", "connect", "listen", "publish_every"):
            raise err(
                ("bus", k),
                f"unknown key {k!r} in bus (accepted: mode, connect, listen, publish_every)",
            )
    mode = bus_raw.get("mode", "peer")
    if mode not in BUS_MODES:
        raise err(("bus", "mode"), f"bus.mode must be one of {BUS_MODES}, got {mode!r}")
    endpoints = {}
    for k in ("connect", "listen"):
        v = bus_raw.get(k, [])
        if not isinstance(v, list) or not all(isinstance(e, str) and "/" in e for e in v):
            raise err(("bus", k), f"bus.{k} must be an array of endpoints like 'tcp/host:port'")
        endpoints[k] = tuple(v)
    every = bus_raw.get("publish_every", 10)
    if isinstance(every, bool) or not isinstance(every, int) or every < 0:
        raise err(
            ("bus", "publish_every"),
            f"bus.publish_every must be an integer >= 0 (0 = off), got {every!r}",
        )
    bus = BusSettings(mode, endpoints["connect"], endpoints["listen"], every)

    sc = Scenario(
        name=name,
        path=path,
        step=float(step),
        stop_time=float(stop_time),
        coupling=coupling,
        output=output,
        components=tuple(components),
        connections=tuple(connections),
        bus=bus,
        record=record,
        summary=summary,
        plots=plots,
        description=description,
        locator=loc,
    )
    if abs(sc.n_steps * sc.step - sc.stop_time) > 1e-9 * max(1.0, sc.stop_time):
        raise err(
            ("stop_time",), f"stop_time ({stop_time}) must be a whole number of steps ({step} s)"
        )
    if coupling == "gauss-seidel":
        order_levels(sc)
    return sc


def _typename(typ) -> str:
    return {str: "a string", bool: "true or false", int: "an integer", float: "a number"}.get(
        typ, getattr(typ, "__name__", str(typ))
    )


# --------------------------------------------------------------------------- ordering
def order_levels(sc: Scenario) -> list[list[str]]:
    """Components grouped in stepping order.

    Jacobi: one level with every component (all step in parallel from the outputs of the last
    communication point). Gauss-Seidel: topological levels of the direct (``->``) connections;
    a component steps after every component that feeds it directly. A cycle of direct
    connections is an algebraic loop: ``ScenarioError`` naming it.
    """
    names = [c.name for c in sc.components]
    if sc.coupling == "jacobi":
        return [names]
    deps = {n: set() for n in names}
    for c in sc.connections:
        if not c.delayed:
            deps[c.target].add(c.source)
    levels: list[list[str]] = []
    done: set[str] = set()
    while len(done) < len(names):
        level = [n for n in names if n not in done and deps[n] <= done]
        if not level:
            cycle = _find_cycle({n: deps[n] - done for n in names if n not in done})
            conn = next(
                (
                    c
                    for c in sc.connections
                    if not c.delayed and c.target == cycle[1] and c.source == cycle[0]
                ),
                None,
            )
            line = conn.line if conn else None
            raise ScenarioError(
                str(sc.path),
                line,
                "algebraic loop without a delay: "
                + " -> ".join(cycle)
                + " (mark one connection of the loop with '~>' or use coupling = \"jacobi\")",
            )
        levels.append(level)
        done.update(level)
    return levels


def _find_cycle(deps: dict[str, set[str]]) -> list[str]:
    """A cycle in the remaining dependency graph, as source -> ... -> source."""
    start = next(iter(deps))
    path = [start]
    seen = {start: 0}
    node = start
    while True:
        node = sorted(deps[node])[0]
        if node in seen:
            cyc = path[seen[node] :] + [node]
            return list(reversed(cyc))
        seen[node] = len(path)
        path.append(node)


# --------------------------------------------------------------------------- FMU variables
def check_variables(sc: Scenario, descriptions: dict) -> None:
    """Check names, causalities, types and units against the FMUs' model descriptions.

    ``descriptions`` maps component name -> ``fmpy.model_description.ModelDescription``.
    """
    tables = {}
    for comp in sc.components:
        md = descriptions[comp.name]
        tables[comp.name] = {v.name: v for v in md.modelVariables}

    def var(comp, name, causalities, key, what):
        v = tables[comp].get(name)
        if v is None or v.causality not in causalities:
            names = sorted(n for n, x in tables[comp].items() if x.causality in causalities)
            shown = ", ".join(names[:40]) + (" ..." if len(names) > 40 else "")
            raise sc.error(key, f"unknown {what} {comp}.{name} (the FMU's {what}s: {shown})")
        return v

    for comp in sc.components:
        for pname, value in comp.parameters.items():
            key = ("components", comp.name, "parameters", pname)
            v = var(comp.name, pname, ("parameter", "input"), key, "parameter")
            ok = {
                "Real": isinstance(value, int | float) and not isinstance(value, bool),
                "Integer": isinstance(value, int) and not isinstance(value, bool),
                "Enumeration": isinstance(value, int) and not isinstance(value, bool),
                "Boolean": isinstance(value, bool),
                "String": isinstance(value, str),
            }.get(v.type, False)
            if not ok:
                raise sc.error(
                    key,
                    f"type mismatch: parameter {comp.name}.{pname} is "
                    f"{v.type}, got {type(value).__name__} {value!r}",
                )
    for i, c in enumerate(sc.connections):
        key = ("connections", i)
        out = var(c.source, c.output, ("output",), key, "output")
        inp = var(c.target, c.input, ("input",), key, "input")
        if out.type != inp.type:
            raise sc.error(
                key,
                f"type mismatch in '{c}': {c.source}.{c.output} is {out.type}, "
                f"{c.target}.{c.input} is {inp.type}",
            )
        if out.type != "Real":
            raise sc.error(key, f"'{c}': only Real signals can be exchanged, got {out.type}")
        uo, ui = _unit(out), _unit(inp)
        if uo and ui and uo != ui:
            raise sc.error(
                key,
                f"unit mismatch in '{c}': {c.source}.{c.output} is in {uo}, "
                f"{c.target}.{c.input} in {ui}",
            )
    for role_key, signals in [(("record",), sc.record)] + [
        (("summary", role), sigs) for role, sigs in sc.summary.items()
    ]:
        for i, (comp, name) in enumerate(signals):
            v = var(comp, name, ("output",), (*role_key, i), "output")
            if v.type != "Real":
                raise sc.error((*role_key, i), f"{comp}.{name} must be Real, got {v.type}")


def _unit(v) -> str | None:
    if v.unit:
        return v.unit
    dt = getattr(v, "declaredType", None)
    return getattr(dt, "unit", None) if dt is not None else None
