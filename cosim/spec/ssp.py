"""SSP 1.0 system structures -> the same typed ``Scenario`` the TOML reader makes.

``cosim run system.ssp`` (an archive: ``SystemStructure.ssd``, the FMUs and ``.ssv`` files
inside) and ``cosim run system.ssd`` (a file beside its FMUs) read the system here; the
wiring, the master, the nodes and the results then see a scenario like any other. What is
read (SSP 1.0 as FMPy, libcosim and OMSimulator write it):

- ``ssd:System`` with ``ssd:Elements``: ``ssd:Component`` (``source``: an FMU inside the
  archive, or a path relative to the ``.ssd``) and nested ``ssd:System`` elements, flattened:
  component ``c`` of sub-system ``s`` becomes ``s_c``; a connection through the sub-system's
  connectors becomes one connection from the component that drives it to each it feeds;
- ``ssd:Connectors`` (kind input, output, parameter, calculatedParameter, inout): when a
  component declares them, a connection must start at a declared output and end at a
  declared input;
- ``ssd:Connections``, with ``ssc:LinearTransformation`` (``factor``, ``offset``): the input
  receives ``factor * x + offset`` (at most one transformation along a flattened path), ``x``
  the output's value converted into the input's unit (``cosim.fmi.variables.resolve_units``,
  from the FMUs' unit definitions, as SSP 1.0 orders it: the conversion first) unless the
  connection says ``suppressUnitConversion="true"`` (on any connection of a flattened path);
- ``ssd:ParameterBindings`` on components and systems: inline
  ``ssd:ParameterValues/ssv:ParameterSet`` and external ``.ssv`` files (``source``), with
  ``prefix``; ``ssv:Real``, ``Integer``, ``Boolean``, ``String`` and ``Enumeration`` (its item
  name, set as a String: the host maps it to the item's value) values. A ``unit`` of an
  ``ssv:Real`` other than the variable's unit is converted into it through the units' BaseUnits
  (the ``ssv:Units`` of the parameter set, else the ``ssd:Units`` of the system structure, else
  the FMU's ``UnitDefinitions``): ``value="500" unit="mm"`` sets 0.5 into a variable in ``m``;
  an undefined unit or different exponents is an error. A binding of a system names
  ``component.parameter`` (after
  its prefix); the bindings of an enclosing system override those of the element, a later
  binding an earlier one;
- ``ssd:DefaultExperiment``: ``startTime`` (default 0 s: the scenario's ``start_time``) and
  ``stopTime`` (default 1 s); the communication step: the command line's ``--step``, else a
  fixed step named in an ``ssc:Annotation`` of the default experiment (libcosim's
  ``com.opensimulationplatform`` ``osp:FixedStepAlgorithm baseStepSize``, or this project's
  own ``org.cosim-smooth`` annotation), else ``DEFAULT_STEP``;
- the ``org.cosim-smooth`` annotation of the system that ``cosim export-ssp`` writes (the
  coupling, the delayed connections, the recorded and summarised signals, the output folder,
  the bus settings), so that a scenario exported and read back runs bit for bit as before.

Every connected output is recorded. Errors name the file and line of the XML element
(``quad.ssp/SystemStructure.ssd:42: ...`` for a file inside an archive), one line each,
before anything runs. The FMUs of an archive are extracted once into a content-addressed
cache (``ssp/`` in the project's cache folder: ``$COSIM_CACHE_DIR``, else
``$XDG_CACHE_HOME/cosim``, else ``~/.cache/cosim``), shared by every process that reads the
archive (the nodes of a distributed run).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from xml.parsers import expat

from cosim.archive import ArchiveError, check_fmu, open_zip, read_member
from cosim.cachedir import cache_root
from cosim.spec.bus import BusConfig
from cosim.spec.events import parse_event, watched_signals
from cosim.spec.locator import ScenarioError
from cosim.spec.scenario import (
    COUPLINGS,
    SUMMARY_ROLES,
    ComponentSpec,
    Connection,
    Scenario,
    parse_connection,
    whole_steps,
)

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSM = "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
#: the annotation type and namespace of this project's own settings
COSIM_ANNOTATION = "org.cosim-smooth"
COSIM_NS = "urn:cosim-smooth:ssp:1.0"  # a name, not an address
OSP_ANNOTATION = "com.opensimulationplatform"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
SSD_ENTRY = "SystemStructure.ssd"
#: the communication step when neither the command line nor the file names one, s (the TOML
#: scenarios' default)
DEFAULT_STEP = 0.001
#: the stop time when the file's DefaultExperiment names none, s (the TOML scenarios' default)
DEFAULT_STOP_TIME = 1.0
NEITHER = (
    "not a scenario: neither a TOML file (UTF-8 text) nor an SSP archive (.ssp, a zip with "
    "SystemStructure.ssd) nor an SSD file (.ssd, XML)"
)
_INPUT_KINDS = ("input", "inout")
_OUTPUT_KINDS = ("output", "inout", "calculatedParameter")
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


# --------------------------------------------------------------------------- XML with lines
@dataclass
class Node:
    """One XML element: ``tag`` as ``(namespace, local name)``, its attributes, children and
    the line it starts on."""

    ns: str
    tag: str
    attrib: dict[str, str]
    line: int
    children: list[Node] = field(default_factory=list)

    def find(self, ns: str, tag: str) -> Node | None:
        return next((c for c in self.children if c.ns == ns and c.tag == tag), None)

    def findall(self, ns: str, tag: str) -> list[Node]:
        return [c for c in self.children if c.ns == ns and c.tag == tag]


def parse_xml(data: bytes, where: str) -> Node:
    """The element tree of ``data`` with line numbers; a syntax error names ``where:line``."""
    parser = expat.ParserCreate(namespace_separator=" ")
    stack: list[Node] = []
    root: list[Node] = []

    def start(name: str, attrs: dict) -> None:
        ns, _, tag = name.rpartition(" ")
        node = Node(ns, tag, {k.rpartition(" ")[2]: v for k, v in attrs.items()},
                    parser.CurrentLineNumber)  # fmt: skip
        (stack[-1].children if stack else root).append(node)
        stack.append(node)

    def end(name: str) -> None:
        stack.pop()

    def doctype(*_args) -> None:  # entity definitions live there: refused (expansion attacks)
        raise ScenarioError(where, parser.CurrentLineNumber, "a DOCTYPE declaration (entity "
                            "definitions) is not accepted")  # fmt: skip

    parser.StartElementHandler, parser.EndElementHandler = start, end
    parser.StartDoctypeDeclHandler = parser.EntityDeclHandler = doctype
    try:
        parser.Parse(data, True)
    except expat.ExpatError as exc:
        message = expat.errors.messages[exc.code]
        raise ScenarioError(where, exc.lineno, f"XML syntax: {message}") from None
    except LookupError as exc:  # the XML declaration names an encoding Python does not know
        line = parser.CurrentLineNumber or 1
        raise ScenarioError(where, line, f"XML declaration: {exc}") from None
    return root[0]


# --------------------------------------------------------------------------- where things are
class SspLocator:
    """Key paths of the scenario (as the TOML locator has them) -> (file, line) of the XML
    element that wrote them."""

    def __init__(self, default: str):
        self.default = default
        self.places: dict[tuple, tuple[str, int]] = {}

    def put(self, key: tuple, file: str, line: int) -> None:
        self.places[tuple(key)] = (file, line)

    def _find(self, key: tuple) -> tuple[str, int] | None:
        key = tuple(key)
        while key:
            if key in self.places:
                return self.places[key]
            key = key[:-1]
        return None

    def line(self, key: tuple) -> int | None:
        found = self._find(key)
        return found[1] if found else None

    def file(self, key: tuple) -> str:
        found = self._find(key)
        return found[0] if found else self.default


#: the types an event's value is written with (``cosim:Set`` / ``cosim:Override``)
EVENT_VALUE_TYPES = ("Real", "Integer", "Boolean", "String")


def event_value_text(value) -> tuple[str, str]:
    """``(type, text)`` of an event's value as the annotation writes it."""
    if isinstance(value, bool):
        return "Boolean", "true" if value else "false"
    if isinstance(value, int):
        return "Integer", str(value)
    if isinstance(value, float):
        return "Real", repr(value)
    return "String", str(value)


def event_value(kind: str, text: str | None):
    """The value of ``(type, text)`` (:func:`event_value_text`'s inverse); None when the type
    is not one of :data:`EVENT_VALUE_TYPES` or the text is not of it."""
    if text is None:
        return None
    try:
        if kind == "Real":
            return float(text)
        if kind == "Integer":
            return int(text)
    except ValueError:
        return None
    if kind == "Boolean":
        return {"true": True, "false": False}.get(text)
    return text if kind == "String" else None


class _EventReader:
    """What ``cosim.spec.events.parse_event`` needs of a reader, for the SSP annotation: errors
    at the line of the element that wrote the key."""

    def __init__(self, ssp: _Reader):
        self.ssp = ssp

    def err(self, key: tuple, message: str) -> ScenarioError:
        return ScenarioError(self.ssp.loc.file(key), self.ssp.loc.line(key), message)

    def only_keys(self, table: dict, key: tuple, accepted, what: str) -> None:
        for k in table:
            if k not in accepted:
                raise self.err((*key, k), f"unknown attribute {k!r}{what} (accepted: "
                               f"{', '.join(sorted(accepted))})")  # fmt: skip


class _Files:
    """The files of an SSP archive or of the folder of an ``.ssd``, by relative path."""

    def __init__(self, path: Path):
        self.path = path
        self.archive = open_zip(path) if path.suffix.lower() != ".ssd" else None
        self.root = path.parent if self.archive is None else None

    def display(self, name: str) -> str:
        """How errors name a file: the .ssd itself, or ``archive.ssp/inner/path``."""
        if self.archive is None:
            return str(self.root / name) if name != self.path.name else str(self.path)
        return f"{self.path}/{name}"

    def resolve(self, base: str, source: str, where: str, line: int, what: str) -> str:
        """``source`` (a relative URI) seen from the file ``base`` -> a normalised relative
        path; a URI with a scheme other than ``file:`` or a path leaving the root is refused."""
        m = re.match(r"^([A-Za-z][A-Za-z0-9+.-]*):(.*)$", source)
        if m and len(m.group(1)) > 1:
            if m.group(1).lower() != "file" or m.group(2).startswith("//"):
                raise ScenarioError(
                    where, line, f"{what} {source!r}: only relative paths (or file: URIs "
                    "relative to the file) are supported")  # fmt: skip
            source = m.group(2)
        parts: list[str] = []
        for p in (PurePosixPath(base).parent / source).parts:
            if p in ("", "."):
                continue
            if p == "..":
                if not parts:
                    raise ScenarioError(where, line, f"{what} {source!r} leaves the "
                                        f"{'archive' if self.archive else 'folder'}")  # fmt: skip
                parts.pop()
            else:
                parts.append(p)
        return "/".join(parts)

    def read(self, name: str, where: str, line: int | None, what: str) -> bytes:
        try:
            if self.archive is not None:
                return read_member(self.archive, name, self.path)
            return (self.root / name).read_bytes()
        except (KeyError, FileNotFoundError, IsADirectoryError):
            inside = f" in {self.path}" if self.archive is not None else ""
            raise ScenarioError(where, line, f"{what} {name!r} not found{inside}") from None
        except OSError as exc:  # a name too long, no permission
            raise ScenarioError(where, line, f"{what} {name[:200]!r} cannot be read "
                                f"({exc.strerror or exc})") from None  # fmt: skip

    def fmu(self, name: str, where: str, line: int) -> Path:
        """A path on disk to the FMU ``name``: the file beside the .ssd, or its copy in the
        extraction cache (content-addressed: extracted once, then reused)."""
        if self.archive is None:
            p = self.root / name
            try:
                present = p.is_file()
            except OSError:  # a name too long: not there either
                present = False
            if not present:
                raise ScenarioError(where, line, f"FMU {name!r} not found beside {self.path}")
            return p.resolve()
        data = self.read(name, where, line, "FMU")
        digest = hashlib.sha256(data).hexdigest()[:20]
        folder = cache_dir() / digest
        target = folder / PurePosixPath(name).name
        if not target.is_file():
            folder.mkdir(parents=True, exist_ok=True)
            tmp = folder / f".{target.name}.{os.getpid()}.tmp"
            tmp.write_bytes(data)
            tmp.replace(target)  # atomic: concurrent readers see the whole file or none
        return target


def cache_dir() -> Path:
    """Where the FMUs of SSP archives are extracted (one folder per FMU content): ``ssp/`` in
    the project's cache folder (:func:`cosim.cachedir.cache_root`)."""
    return cache_root() / "ssp"


# --------------------------------------------------------------------------- recognising
def is_system_structure(path: Path) -> bool:
    """True for an SSP archive or an SSD file: by suffix (``.ssp``, ``.ssd``), else by content
    (a zip holding ``SystemStructure.ssd``, or XML whose root is a SystemStructureDescription)."""
    suffix = path.suffix.lower()
    if suffix in (".ssp", ".ssd"):
        return True
    if suffix == ".toml":
        return False
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError:
        return False
    if head.startswith(b"PK\x03\x04"):
        if zipfile.is_zipfile(path):
            try:
                with open_zip(path) as z:  # checked as any archive (cosim/archive.py)
                    if SSD_ENTRY in z.namelist():
                        return True
            except ArchiveError as exc:
                raise ScenarioError(str(path), None, exc.why) from None
        raise ScenarioError(str(path), None, NEITHER)
    text = head.lstrip(b"\xef\xbb\xbf").lstrip()
    return text.startswith(b"<") and b"SystemStructureDescription" in head


# --------------------------------------------------------------------------- the reader
@dataclass
class _Flat:
    """A component after flattening: its scenario name and where it was written."""

    name: str
    node: Node
    file: str
    connectors: dict[str, str] | None  # name -> kind, None when none declared
    fmu: Path
    parameters: dict = field(default_factory=dict)
    lines: dict = field(default_factory=dict)  # parameter -> (file, line)


class _Reader:
    def __init__(self, path: Path):
        self.path = path
        try:
            self.files = _Files(path)
        except zipfile.BadZipFile:
            raise ScenarioError(str(path), None, NEITHER) from None
        except ArchiveError as exc:  # a hostile or damaged archive (cosim/archive.py)
            raise ScenarioError(str(path), None, exc.why) from None
        self.ssd_name = SSD_ENTRY if self.files.archive is not None else path.name
        self.ssd_where = self.files.display(self.ssd_name)
        self.loc = SspLocator(self.ssd_where)
        self.components: dict[str, _Flat] = {}
        self.connections: list[tuple[Connection, str, int]] = []
        self.ssd_units: dict = {}  # the ssd:Units of the system structure, by name
        self._descriptions: dict[Path, object] = {}  # FMU -> its model description

    def err(self, node: Node | None, message: str, where: str | None = None) -> ScenarioError:
        return ScenarioError(where or self.ssd_where, node.line if node else None, message)

    # ---- the document
    def read(self) -> Scenario:
        data = self.files.read(self.ssd_name, str(self.path), None, "system structure")
        root = parse_xml(data, self.ssd_where)
        if (root.ns, root.tag) != (SSD, "SystemStructureDescription"):
            raise self.err(root, "the root element must be ssd:SystemStructureDescription "
                           f"(namespace {SSD}), got {root.tag!r}")  # fmt: skip
        version = root.attrib.get("version", "")
        if not version.startswith("1."):
            raise self.err(root, f"SSP version must be 1.x, got {version!r}")
        system = root.find(SSD, "System")
        if system is None:
            raise self.err(root, "ssd:SystemStructureDescription needs an ssd:System")
        ann = self._annotation(system, COSIM_ANNOTATION)
        settings = next((c for c in ann.children if c.tag == "Scenario"), None) if ann else None
        name = system.attrib.get("name") or root.attrib.get("name") or self.path.stem
        self.loc.put((), self.ssd_where, system.line)
        self.ssd_units = self._units(root.find(SSD, "Units"), self.ssd_where)
        self._system(system, prefix="")
        start, stop = self._experiment(root)
        step = self._step(root, settings)
        if stop - start < step * (1 - 1e-9):
            raise self.err(root.find(SSD, "DefaultExperiment"),
                           f"stopTime ({stop:g} s) must be >= startTime + the step ({start:g} + "
                           f"{step:g} s)")  # fmt: skip
        if not whole_steps(stop - start, step):
            raise self.err(root.find(SSD, "DefaultExperiment"), f"stopTime - startTime "
                           f"({stop - start:g} s) must be a whole number of steps ({step:g} s)")
        coupling = self._setting(settings, "coupling", "jacobi")
        if coupling not in COUPLINGS:
            raise self.err(settings, f"coupling must be one of {COUPLINGS}, got {coupling!r}")
        delayed = self._delayed(settings)
        conns = []
        for i, (c, file, line) in enumerate(self.connections):
            if delayed.pop(str(c), None) is not None:
                c = dataclasses.replace(c, delayed=True)
            conns.append(c)
            self.loc.put(("connections", i), file, line)
        if delayed:
            text, node = next(iter(delayed.items()))
            raise self.err(node, f"delayed connection {text!r} is not a connection of the system")
        comps = []
        for flat in self.components.values():
            key = ("components", flat.name)
            self.loc.put(key, flat.file, flat.node.line)
            for p, (file, line) in flat.lines.items():
                self.loc.put((*key, "parameters", p), file, line)
            comps.append(ComponentSpec(flat.name, None, flat.fmu,
                                       flat.parameters, flat.node.line,
                                       {p: ln for p, (_, ln) in flat.lines.items()}))  # fmt: skip
        names = set(self.components)
        events = self._events(settings, names, start, stop)
        record = self._signals(settings, "Record", ("record",), names)
        sc = Scenario(
            name=name,
            path=self.path,
            step=step,
            stop_time=stop,
            start_time=start,
            coupling=coupling,
            output=Path(self._setting(settings, "output", "out")),
            components=tuple(comps),
            connections=tuple(conns),
            bus=self._bus(settings),
            record=record + watched_signals(events, record),
            summary=self._summary(settings, names),
            plots=self._setting(settings, "plots", "true") == "true",
            description=self._setting(
                settings,
                "description",
                system.attrib.get("description", root.attrib.get("description", "")),
            ),  # fmt: skip
            locator=self.loc,
            events=events,
        )
        return sc

    def _events(self, settings: Node | None, names: set[str], start: float, stop: float):
        """The ``cosim:Event`` elements of the annotation, read into the ``[[events]]`` table
        form and checked by the scenario file's own rules (``cosim.spec.events``), their
        errors naming the element's line."""
        nodes = [n for n in (settings.children if settings is not None else [])
                 if n.tag == "Event"]  # fmt: skip
        reader = _EventReader(self)
        events = []
        for i, node in enumerate(nodes):
            key = ("events", i)
            self.loc.put(key, self.ssd_where, node.line)
            table: dict = {}
            for attr, text in node.attrib.items():
                if attr in ("at", "duration"):
                    try:
                        table[attr] = float(text)
                    except ValueError:
                        raise self.err(node, f"events[{i}].{attr} must be a time in s, got "
                                       f"{text!r}") from None  # fmt: skip
                elif attr == "stop":
                    if text not in ("true", "false"):
                        raise self.err(node, f"events[{i}].stop must be true or false, got "
                                       f"{text!r}")  # fmt: skip
                    table[attr] = text == "true"
                else:
                    table[attr] = text
                self.loc.put((*key, attr), self.ssd_where, node.line)
            for child in node.children:
                what = {"Set": "set", "Override": "override"}.get(child.tag)
                if what is None:
                    raise self.err(child, f"events[{i}]: unknown element cosim:{child.tag} "
                                   "(accepted: cosim:Set, cosim:Override)")  # fmt: skip
                target = child.attrib.get("variable", "")
                value = event_value(child.attrib.get("type", ""), child.attrib.get("value"))
                if isinstance(value, str) and what == "override" or value is None:
                    raise self.err(child, f"events[{i}].{what}: {target!r} needs type (Real, "
                                   "Integer, Boolean or String; an override a number) and "
                                   "value")  # fmt: skip
                table.setdefault(what, {})[target] = value
                self.loc.put((*key, what, target), self.ssd_where, child.line)
            events.append(parse_event(reader, i, table, names, start, stop))
        return tuple(events)

    def _experiment(self, root: Node) -> tuple[float, float]:
        exp = root.find(SSD, "DefaultExperiment")
        if exp is None:
            return 0.0, DEFAULT_STOP_TIME
        self.loc.put(("stop_time",), self.ssd_where, exp.line)
        start = self._number(exp, "startTime", 0.0, self.ssd_where)
        stop = self._number(exp, "stopTime", DEFAULT_STOP_TIME, self.ssd_where)
        if not math.isfinite(start):
            raise self.err(exp, f"startTime must be a finite number (s), got {start:g}")
        if not (math.isfinite(stop) and stop > start):
            raise self.err(exp, f"stopTime must be a finite number > startTime (s), got "
                           f"{stop:g}")  # fmt: skip
        return start, stop

    def _step(self, root: Node, settings: Node | None) -> float:
        exp = root.find(SSD, "DefaultExperiment")
        found: list[tuple[float, Node]] = []
        if settings is not None and "step" in settings.attrib:
            found.append((self._number(settings, "step", DEFAULT_STEP, self.ssd_where), settings))
        osp = self._annotation(exp, OSP_ANNOTATION) if exp is not None else None
        if osp is not None:
            alg = next((c for c in osp.children if c.tag == "Algorithm"), None)
            fixed = next((c for c in alg.children if c.tag == "FixedStepAlgorithm"), None) \
                if alg is not None else None  # fmt: skip
            if alg is not None and fixed is None:
                raise self.err(alg, "the only algorithm supported is osp:FixedStepAlgorithm")
            if fixed is not None:
                found.append((self._number(fixed, "baseStepSize", None, self.ssd_where), fixed))
        if not found:
            return DEFAULT_STEP
        step, node = found[0]
        if not (math.isfinite(step) and step > 0):
            raise self.err(node, f"the step must be a finite number > 0 (s), got {step:g}")
        self.loc.put(("step",), self.ssd_where, node.line)
        return step

    def _number(self, node: Node, attr: str, default, where: str) -> float:
        text = node.attrib.get(attr)
        if text is None:
            if default is None:
                raise self.err(node, f"{node.tag} needs the attribute {attr}", where)
            return default
        try:
            return float(text)
        except ValueError:
            raise self.err(node, f"{node.tag}.{attr} must be a number, got {text!r}",
                           where) from None  # fmt: skip

    # ---- annotations of this project (written by cosim export-ssp)
    def _annotation(self, node: Node, kind: str) -> Node | None:
        """The ``ssc:Annotation type=kind`` of ``node`` (in its ``ssd:Annotations``)."""
        for anns in node.findall(SSD, "Annotations") + node.findall(SSC, "Annotations"):
            for ann in anns.findall(SSC, "Annotation"):
                if ann.attrib.get("type") == kind:
                    return ann
        return None

    def _setting(self, settings: Node | None, attr: str, default: str) -> str:
        if settings is None:
            return default
        if attr in settings.attrib:
            self.loc.put((attr,), self.ssd_where, settings.line)
        return settings.attrib.get(attr, default)

    def _delayed(self, settings: Node | None) -> dict[str, Node]:
        out: dict[str, Node] = {}
        for node in settings.children if settings is not None else []:
            if node.tag == "Delayed":
                text = node.attrib.get("connection", "")
                parsed = parse_connection(text)
                if parsed is not None:  # the one form str(Connection) writes
                    text = str(Connection(*parsed[:4]))
                out[text] = node
        return out

    def _signals(self, settings, tag: str, key: tuple, names: set[str], role=None):
        out = []
        for node in settings.children if settings is not None else []:
            if node.tag != tag or (role is not None and node.attrib.get("role") != role):
                continue
            signal = node.attrib.get("signal", "")
            comp, dot, var = signal.partition(".")
            if not dot or comp not in names:
                raise self.err(node, f"{tag.lower()} signal must be 'component.variable' of a "
                               f"component of the system, got {signal!r}")  # fmt: skip
            self.loc.put((*key, len(out)), self.ssd_where, node.line)
            out.append((comp, var))
        return tuple(out)

    def _summary(self, settings, names):
        roles = {n.attrib.get("role") for n in (settings.children if settings is not None else [])
                 if n.tag == "Summary"}  # fmt: skip
        for node in settings.children if settings is not None else []:
            if node.tag == "Summary" and node.attrib.get("role") not in SUMMARY_ROLES:
                raise self.err(node, f"summary role must be one of {SUMMARY_ROLES}, got "
                               f"{node.attrib.get('role')!r}")  # fmt: skip
        summary = {r: self._signals(settings, "Summary", ("summary", r), names, r)
                   for r in SUMMARY_ROLES if r in roles}  # fmt: skip
        if len(summary.get("reference", ())) != len(summary.get("flown", ())):
            raise self.err(settings, "summary reference and flown must be pairs")
        return summary

    def _bus(self, settings: Node | None) -> BusConfig:
        node = next((c for c in settings.children if c.tag == "Bus"), None) \
            if settings is not None else None  # fmt: skip
        if node is None:
            return BusConfig()
        kw: dict = {}
        fields = bus_fields()
        for k, v in node.attrib.items():
            if k not in fields:
                raise self.err(node, f"unknown bus setting {k!r} (accepted: "
                               f"{', '.join(fields)})")  # fmt: skip
            kind = fields[k]
            try:
                kw[k] = (split(v) if kind is tuple else (v == "true") if kind is bool
                         else kind(v))  # fmt: skip
            except ValueError:
                raise self.err(node, f"bus setting {k} must be {kind.__name__}, got {v!r}") \
                    from None  # fmt: skip
        try:
            return BusConfig(**kw, origins={k: f"{self.ssd_where}:{node.line}" for k in kw})
        except ValueError as exc:
            raise self.err(node, str(exc)) from None

    # ---- systems, components, connections
    def _system(self, system: Node, prefix: str) -> dict:
        """Flatten ``system`` (its components named ``prefix + name``); returns, for each of
        its own connectors, where inside it leads (its connections are added)."""
        elements = system.find(SSD, "Elements")
        if elements is None:
            raise self.err(system, f"system {system.attrib.get('name', '?')!r} has no "
                           "ssd:Elements")  # fmt: skip
        # element name -> ("component", _Flat) or ("system", {connector: [targets]})
        local: dict[str, tuple] = {}
        for el in elements.children:
            name = el.attrib.get("name", "")
            if not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", name):
                raise self.err(el, f"element name must be an identifier (letters, digits, _), "
                               f"got {name!r}")  # fmt: skip
            if name in local:
                raise self.err(el, f"two elements named {name!r} in system "
                               f"{system.attrib.get('name', '?')!r}")  # fmt: skip
            if (el.ns, el.tag) == (SSD, "Component"):
                local[name] = ("component", self._component(el, prefix + name))
            elif (el.ns, el.tag) == (SSD, "System"):
                local[name] = ("system", self._system(el, f"{prefix}{name}_"))
            else:
                raise self.err(el, f"element ssd:{el.tag} {name!r} is not supported (only "
                               "ssd:Component and nested ssd:System)")  # fmt: skip
        self._bindings(system, prefix, local)
        return self._connections(system, prefix, local)

    def _component(self, el: Node, name: str) -> _Flat:
        if name in self.components:
            raise self.err(el, f"flattened component name {name!r} is taken twice (rename an "
                           "element or a sub-system)")  # fmt: skip
        typ = el.attrib.get("type", "application/x-fmu-sharedlibrary")
        if typ != "application/x-fmu-sharedlibrary":
            raise self.err(el, f"component {name!r}: type {typ!r} is not supported (only FMUs, "
                           "application/x-fmu-sharedlibrary)")  # fmt: skip
        source = el.attrib.get("source")
        if not source:
            raise self.err(el, f"component {name!r} needs a source (its FMU)")
        rel = self.files.resolve(self.ssd_name, source, self.ssd_where, el.line, "FMU")
        if not rel.lower().endswith(".fmu"):
            raise self.err(el, f"component {name!r}: source {source!r} must be an .fmu")
        fmu = self.files.fmu(rel, self.ssd_where, el.line)
        connectors = None
        cnode = el.find(SSD, "Connectors")
        if cnode is not None:
            connectors = {}
            for c in cnode.findall(SSD, "Connector"):
                connectors[c.attrib.get("name", "")] = c.attrib.get("kind", "")
        flat = _Flat(name, el, self.ssd_where, connectors, fmu)
        self.components[name] = flat
        self._bindings(el, "", {None: ("component", flat)})
        return flat

    def _connections(self, system: Node, prefix: str, local: dict) -> dict[str, list]:
        """Add the connections of ``system``; returns the routes of its own connectors:
        ``("in", c)`` -> the endpoints inside that input feeds, ``("out", c)`` -> the endpoint
        inside that drives the output. An endpoint: ``("comp", component, connector,
        (factor, offset) or None, suppressUnitConversion)``."""
        routes: dict[tuple, object] = {}
        conns = system.find(SSD, "Connections")
        sysname = system.attrib.get("name", "?")
        pending = []
        for c in conns.findall(SSD, "Connection") if conns is not None else []:
            a, b = c.attrib.get("startElement"), c.attrib.get("endElement")
            ac, bc = c.attrib.get("startConnector", ""), c.attrib.get("endConnector", "")
            text = f"{a + '.' if a else ''}{ac} -> {b + '.' if b else ''}{bc}"
            for el in (a, b):
                if el is not None and el not in local:
                    raise self.err(c, f"connection {text!r}: system {sysname!r} has no element "
                                   f"{el!r} (elements: {', '.join(sorted(local))})")  # fmt: skip
            lin = self._transformation(c, text)
            suppress = c.attrib.get("suppressUnitConversion", "false")
            if suppress not in ("true", "false", "1", "0"):
                raise self.err(c, f"connection {text!r}: suppressUnitConversion must be true "
                               f"or false, got {suppress!r}")  # fmt: skip
            pending.append((c, text, a, ac, b, bc, (lin, suppress in ("true", "1"))))
        for c, text, a, ac, b, bc, lin in pending:
            sources = self._sources(local, a, ac, c, text)
            targets = self._targets(local, b, bc, c, text)
            for src in sources:
                for tgt in targets:
                    self._link(src, tgt, lin, c, text, routes)
        return routes

    def _sources(self, local, element, connector, c, text) -> list:
        if element is None:
            return [("system-in", connector)]
        kind, obj = local[element]
        if kind == "component":
            self._check_kind(obj, connector, _OUTPUT_KINDS, "output", c, text)
            return [("comp", obj.name, connector, None, False)]
        route = obj.get(("out", connector))
        if route is None:
            raise self.err(c, f"connection {text!r}: sub-system {element!r} has no output "
                           f"{connector!r} driven inside it")  # fmt: skip
        return [route]

    def _targets(self, local, element, connector, c, text) -> list:
        if element is None:
            return [("system-out", connector)]
        kind, obj = local[element]
        if kind == "component":
            self._check_kind(obj, connector, _INPUT_KINDS, "input", c, text)
            return [("comp", obj.name, connector, None, False)]
        targets = obj.get(("in", connector), [])
        return list(targets)

    def _link(self, src, tgt, lin, c, text, routes) -> None:
        if src[0] == "system-in" and tgt[0] == "system-out":
            raise self.err(c, f"connection {text!r} joins two connectors of the system itself")
        if src[0] == "system-in":  # the system's input feeds tgt inside it
            routes.setdefault(("in", src[1]), []).append(self._with(tgt, lin, c, text))
            return
        if tgt[0] == "system-out":  # src inside drives the system's output
            routes[("out", tgt[1])] = self._with(src, lin, c, text)
            return
        lin, suppress = lin
        lins = [x for x in (src[3], tgt[3], lin) if x is not None]
        if len(lins) > 1:
            raise self.err(c, f"connection {text!r}: more than one LinearTransformation along "
                           "the flattened path (combine them into one)")  # fmt: skip
        factor, offset = lins[0] if lins else (1.0, 0.0)
        suppress = suppress or src[4] or tgt[4]
        conn = Connection(src[1], src[2], tgt[1], tgt[2], False, c.line, factor, offset,
                          suppress)  # fmt: skip
        for other, _, line in self.connections:
            if (other.target, other.input) == (conn.target, conn.input):
                raise self.err(c, f"input {conn.target}.{conn.input} is already driven by "
                               f"'{other}' (line {line})")  # fmt: skip
        self.connections.append((conn, self.ssd_where, c.line))

    def _with(self, end, lin, c, text):
        lin, suppress = lin
        if lin is None:
            return (*end[:4], end[4] or suppress)
        if end[3] is not None:
            raise self.err(c, f"connection {text!r}: more than one LinearTransformation along "
                           "the flattened path (combine them into one)")  # fmt: skip
        return (*end[:3], lin, end[4] or suppress)

    def _check_kind(self, flat: _Flat, connector: str, kinds, what, c, text) -> None:
        if flat.connectors is None:
            return
        kind = flat.connectors.get(connector)
        if kind not in kinds:
            got = f"its connector {connector!r} is {kind}" if kind else f"no {what} {connector!r}"
            raise self.err(c, f"connection {text!r}: component {flat.name} has {got}")

    def _transformation(self, c: Node, text: str) -> tuple[float, float] | None:
        for t in c.children:
            if t.ns == SSC and t.tag == "LinearTransformation":
                factor = self._number(t, "factor", 1.0, self.ssd_where)
                offset = self._number(t, "offset", 0.0, self.ssd_where)
                if not (math.isfinite(factor) and math.isfinite(offset)):
                    raise self.err(t, f"connection {text!r}: factor and offset must be finite")
                return (factor, offset) if (factor, offset) != (1.0, 0.0) else None
            if t.ns == SSC and t.tag.endswith("Transformation"):
                raise self.err(t, f"connection {text!r}: ssc:{t.tag} is not supported (only "
                               "ssc:LinearTransformation, on Real signals)")  # fmt: skip
        return None

    # ---- parameters
    def _bindings(self, node: Node, prefix: str, local: dict) -> None:
        """Apply the ssd:ParameterBindings of ``node`` (a component: ``local`` = {None: it};
        a system: names ``element.parameter`` relative to it, sub-systems' components by
        their flattened names)."""
        pb = node.find(SSD, "ParameterBindings")
        if pb is None:
            return
        for binding in pb.findall(SSD, "ParameterBinding"):
            bprefix = binding.attrib.get("prefix", "")
            if binding.find(SSD, "ParameterMapping") is not None:
                raise self.err(binding.find(SSD, "ParameterMapping"),
                               "ssd:ParameterMapping is not supported")  # fmt: skip
            typ = binding.attrib.get("type", "application/x-ssp-parameter-set")
            if typ != "application/x-ssp-parameter-set":
                raise self.err(binding, f"parameter binding type {typ!r} is not supported "
                               "(only application/x-ssp-parameter-set)")  # fmt: skip
            source = binding.attrib.get("source")
            if source:
                rel = self.files.resolve(self.ssd_name, source, self.ssd_where, binding.line,
                                         "parameter file")  # fmt: skip
                where = self.files.display(rel)
                pset = parse_xml(self.files.read(rel, self.ssd_where, binding.line,
                                                 "parameter file"), where)  # fmt: skip
                if (pset.ns, pset.tag) != (SSV, "ParameterSet"):
                    raise ScenarioError(
                        where, pset.line, "the root element of a parameter file must be "
                        f"ssv:ParameterSet, got {pset.tag!r}")  # fmt: skip
            else:
                values = binding.find(SSD, "ParameterValues")
                pset = values.find(SSV, "ParameterSet") if values is not None else None
                if pset is None:
                    raise self.err(binding, "ssd:ParameterBinding needs a source or an inline "
                                   "ssd:ParameterValues/ssv:ParameterSet")  # fmt: skip
                where = self.ssd_where
            params = pset.find(SSV, "Parameters")
            units = self._units(pset.find(SSV, "Units"), where)
            for p in params.findall(SSV, "Parameter") if params is not None else []:
                self._parameter(p, bprefix + p.attrib.get("name", ""), where, prefix, local,
                                units)  # fmt: skip

    def _units(self, node: Node | None, where: str) -> dict:
        """The ``ssc:Unit`` definitions of a ``Units`` element (SSD or SSV), by name."""
        from cosim.fmi.variables import BASE_UNITS, UnitDef

        out: dict = {}
        for u in node.children if node is not None else []:
            if u.tag != "Unit":
                continue
            base = next((b for b in u.children if b.tag == "BaseUnit"), None)
            name = u.attrib.get("name", "")
            if base is None or not name:
                raise ScenarioError(where, u.line, f"unit {name!r} needs a name and a BaseUnit")
            try:
                out[name] = UnitDef.from_base(name, {k: base.attrib[k] for k in
                                                     (*BASE_UNITS, "factor", "offset")
                                                     if k in base.attrib})  # fmt: skip
            except ValueError:
                raise ScenarioError(where, base.line, f"unit {name!r}: the BaseUnit exponents "
                                    "must be integers, factor and offset numbers") from None
        return out

    def _description(self, flat: _Flat):
        """The FMU's model description (read once per file; None when unreadable: the FMU
        check names that file later)."""
        if flat.fmu not in self._descriptions:
            try:
                from fmpy import read_model_description

                check_fmu(flat.fmu)  # no hostile archive or XML reaches fmpy (cosim/archive.py)
                self._descriptions[flat.fmu] = read_model_description(str(flat.fmu),
                                                                      validate=False)
            except Exception:  # noqa: BLE001 - any reason: reported when the FMU is loaded
                self._descriptions[flat.fmu] = None
        return self._descriptions[flat.fmu]

    def _in_unit(self, flat: _Flat, var: str, name: str, value, unit: str, units: dict,
                 where: str, line: int):  # fmt: skip
        """``value`` (in ``unit``) in the unit of the FMU's variable ``var``."""
        from cosim.fmi.variables import (
            UnitMismatch,
            convert_value,
            relative_quantity,
            unit_definitions,
            variable_unit,
        )

        md = self._description(flat)
        v = next((x for x in md.modelVariables if x.name == var), None) if md else None
        target = variable_unit(v) if v is not None else None
        if not target or target == unit:
            return value  # a variable without a unit takes the value as it is
        fmu_units = unit_definitions(md)
        src = units.get(unit) or self.ssd_units.get(unit) or fmu_units.get(unit)
        dst = fmu_units.get(target) or units.get(target) or self.ssd_units.get(target)
        if src is None or dst is None:
            missing = unit if src is None else target
            raise ScenarioError(where, line, f"parameter {name!r}: its value is in {unit}, "
                                f"{flat.name}.{var} in {target}; no BaseUnit definition of "
                                f"{missing!r} (in the parameter set's ssv:Units, the "
                                "ssd:Units or the FMU's UnitDefinitions) to convert "
                                "it")  # fmt: skip
        try:
            return convert_value(value, src, dst, relative_quantity(v))
        except UnitMismatch:
            raise ScenarioError(where, line, f"unit mismatch: parameter {name!r} is in {unit} "
                                f"({src.si}), {flat.name}.{var} in {target} "
                                f"({dst.si})") from None  # fmt: skip

    def _parameter(self, p: Node, name: str, where: str, prefix: str, local: dict,
                   units: dict) -> None:  # fmt: skip
        value, unit, vline = _value(p, name, where)
        if None in local:  # a component's own binding
            flat = local[None][1]
            var = name
        else:
            element, dot, var = name.partition(".")
            if not dot or element not in local:
                raise ScenarioError(where, p.line, f"parameter {name!r}: a system's parameter "
                                    "must be named element.parameter of one of its elements "
                                    f"({', '.join(sorted(k for k in local if k))})")  # fmt: skip
            kind, obj = local[element]
            if kind == "system":  # element.sub.parameter: a component of the sub-system
                sub, dot2, var = var.partition(".")
                flat = self.components.get(f"{prefix}{element}_{sub}")
                if not dot2 or flat is None:
                    raise ScenarioError(where, p.line, f"parameter {name!r}: no component "
                                        f"{sub!r} in sub-system {element!r}")  # fmt: skip
            else:
                flat = obj
        if unit:
            value = self._in_unit(flat, var, name, value, unit, units, where, vline)
        flat.parameters[var] = value  # the FMU check (cosim.fmi) names a wrong one
        flat.lines[var] = (where, p.line)


def bus_fields() -> dict[str, type]:
    """The settings of ``BusConfig`` an SSP annotation may carry, with their value types."""
    out = {}
    for f in dataclasses.fields(BusConfig):
        if f.name == "origins":
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        out[f.name] = tuple if isinstance(default, tuple) else type(default)
    return out


def split(text: str) -> tuple[str, ...]:
    return tuple(e.strip() for e in text.split(",") if e.strip())


def _value(p: Node, name: str, where: str):
    """The typed value of an ``ssv:Parameter``, the unit of an ``ssv:Real`` (or None) and the
    line of the value's element."""
    for t in p.children:
        if t.ns != SSV or t.tag not in _TYPES:
            continue
        text = t.attrib.get("value")
        if text is None:
            raise ScenarioError(where, t.line, f"parameter {name!r}: ssv:{t.tag} needs a value")
        try:
            if t.tag == "Real":
                v = float(text)
                if not math.isfinite(v):
                    raise ValueError
                return v, t.attrib.get("unit") or None, t.line
            if t.tag == "Integer":
                return int(text), None, t.line
            if t.tag == "Boolean":
                if text not in ("true", "false", "1", "0"):
                    raise ValueError
                return text in ("true", "1"), None, t.line
            if t.tag in ("String", "Enumeration"):
                return text, None, t.line
        except ValueError:
            raise ScenarioError(where, t.line, f"parameter {name!r}: {text!r} is not a valid "
                                f"{t.tag} value") from None  # fmt: skip
        raise ScenarioError(where, t.line, f"parameter {name!r}: ssv:Binary is not supported")
    raise ScenarioError(where, p.line, f"parameter {name!r} has no value (ssv:Real, Integer, "
                        "Boolean, String or Enumeration)")  # fmt: skip


def load_ssp(path: str | Path) -> Scenario:
    """Read an SSP archive (``.ssp``) or an SSD file (``.ssd``) as a ``Scenario``; raises
    ``ScenarioError`` naming the file and line of the offending element."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(str(path), None, "no such file")
    reader = _Reader(path)
    try:
        return reader.read()
    finally:
        if reader.files.archive is not None:
            reader.files.archive.close()
