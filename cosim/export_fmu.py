"""Export a whole co-simulation as one co-simulation FMU (``cosim export-fmu``).

The FMU is a container: its binary (``fmus/master/container.c`` and ``container_fmi2.c`` over
the C master loop ``fmus/master/master_loop.c``, the loop of ``cosim run --backend native``)
loads the scenario's FMUs, which it carries under ``resources/<folder>/`` as their archives'
files unchanged (one folder per FMU file, shared by its instances), and steps them inside each
``fmi2DoStep``. ``resources/container.txt`` is the configuration this module writes: the
children, the scenario's parameter values, the wiring as the C loop takes it (value references,
input columns, linear transformations, output columns, stepping order), the Initialization
Mode's order and feed-through, the time grid, and the outer variables. Format, one token per
word: numbers as Python's ``repr`` (read back exactly by ``strtod``), strings as ``=`` then
their UTF-8 bytes with everything but ``[A-Za-z0-9._/:+-]`` percent-encoded.

Its variables: the scenario's chosen outputs (``outputs``, else the scenario's ``[export]
outputs = [...]``, else the signals of its ``[summary]`` roles) named ``component.signal``
as in results.csv; the children's unconnected Real inputs (``component.input``; an
unconnected input of another type keeps its start value); every child parameter as
``component.parameter`` with its type, unit, start (the scenario's value where it sets one)
and range (an Enumeration parameter is exposed as an Integer). The default experiment is the
scenario's (start, stop, communication step), the GUID a hash of everything in the archive
but the model description.

A ``fmi2DoStep`` may be any whole number of the scenario's step; another size is refused with
one log line and ``fmi2Error``. Children supported: FMI 2.0 and FMI 3.0 co-simulation FMUs,
and FMI 2.0 and 3.0 model-exchange FMUs (``interface = "me"``, or an FMU with no
co-simulation interface) integrated by the scenario's fixed-step solver (``euler``, ``rk4``)
in C (``fmus/master/container_me.c``, the calls and arithmetic of ``cosim/fmi/me.py``), whose
connected, recorded and exported signals are all Real / Float64 (an FMI 3.0 child's
parameters of type Float64, Int32, Boolean and String are exposed and can be set); refused
here in one line: FMI 1.0, and model exchange integrated by ``cvode`` (the container has no
CVODE).
"""

from __future__ import annotations

import hashlib
import io
import os
import re
import shutil
import tempfile
import uuid
import zipfile
from dataclasses import replace
from pathlib import Path
from xml.sax.saxutils import quoteattr

from cosim.archive import open_zip, read_member
from cosim.fmi.host import _set_value
from cosim.run.backend import _init_order
from cosim.run.wiring import Wiring, input_columns
from cosim.spec import Scenario
from cosim.spec.solver import SolverSpec

#: the C sources of the container's binary (relative to fmus/), per outer FMI version
CONTAINER_SOURCES = {
    2: ("master/container.c", "master/container_me.c", "master/container_fmi2.c",
        "master/master_loop.c", "master/me_rhs.c"),
    3: ("master/container.c", "master/container_me.c", "master/container_fmi3.c",
        "master/master_loop.c", "master/me_rhs.c"),
}
_FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
_TYPE_CODE = {"Real": "R", "Integer": "I", "Enumeration": "I", "Boolean": "B", "String": "S",
              "Float64": "R", "Int32": "I"}  # fmt: skip
#: the outer type of a child's type (FMI 2.0 names; FMI 3.0's Float64 and Int32 as Real and
#: Integer; an FMI 2.0 Enumeration as Integer)
_OUTER_TYPE = {"Real": "Real", "Float64": "Real", "Integer": "Integer", "Int32": "Integer",
               "Enumeration": "Integer", "Boolean": "Boolean", "String": "String"}  # fmt: skip
_REAL = ("Real", "Float64")
_SAFE = re.compile(rb"[A-Za-z0-9._/:+-]")


class ExportError(ValueError):
    """A scenario that cannot be exported as one FMU (one line naming why)."""


def _text(s: str) -> str:
    return "=" + "".join(chr(b) if _SAFE.fullmatch(bytes([b])) else f"%{b:02X}"
                         for b in str(s).encode("utf-8"))  # fmt: skip


def _num(x: float) -> str:
    return repr(float(x))


def _value(code: str, x) -> str:
    if code == "R":
        return _num(x)
    if code in ("I", "B"):
        return str(int(x))
    return _text(x)


def default_outputs(sc: Scenario, w: Wiring) -> list[str]:
    """The signals of the scenario's ``[summary]`` roles (reference, position, attitude, rotor
    speeds, currents ...), in role order without repeats; without a summary every recorded or
    connected output."""
    seen: dict[str, None] = {}
    for signals in sc.summary.values():
        for comp, var in signals:
            seen.setdefault(f"{comp}.{var}", None)
    return list(seen) or list(w.columns)


def _check_child(name: str, md, interface: str | None = None, solver=None) -> str:
    """The interface the container hosts component ``name`` through (``"cs"`` or ``"me"``:
    the scenario's ``interface``, else the FMU's, co-simulation first, as ``cosim run``);
    ``ExportError`` in one line for what it cannot host: FMI 1.0, model exchange with CVODE."""
    kinds = []
    if md.coSimulation is not None:
        kinds.append("co-simulation")
    if md.modelExchange is not None:
        kinds.append("model exchange")
    version = str(md.fmiVersion)
    if not version.startswith(("2.", "3.")) or not kinds:
        raise ExportError(
            f"component {name}: an FMI {md.fmiVersion} {' and '.join(kinds) or '?'} FMU cannot "
            "be a child of an exported FMU (supported: FMI 2.0 and 3.0 co-simulation and "
            "model-exchange FMUs with Real / Float64 signals)"
        )
    if interface not in (None, "cs", "me"):
        raise ExportError(f"component {name}: interface must be cs or me, got {interface!r}")
    have = [k for k, e in (("cs", md.coSimulation), ("me", md.modelExchange)) if e is not None]
    kind = interface or have[0]
    if kind not in have:
        raise ExportError(f"component {name}: the FMU has no "
                          f"{'co-simulation' if kind == 'cs' else 'model exchange'} "
                          "interface")  # fmt: skip
    if kind == "me" and (solver is None or solver.name == "cvode") and not sundials_files():
        raise ExportError(
            f"component {name}: an FMI {md.fmiVersion} model-exchange FMU integrated by "
            "cvode cannot be a child of an exported FMU here (FMPy's SUNDIALS libraries for "
            "this platform, which the FMU would carry, were not found): give it solver = "
            '{ name = "rk4", substeps = N } (or "euler")'
            + (" or use its co-simulation interface" if "cs" in have else "")
        )
    return kind


#: the SUNDIALS libraries a container with a CVODE child carries (resources/sundials/)
SUNDIALS_LIBS = ("sundials_core", "sundials_nvecserial", "sundials_sunmatrixdense",
                 "sundials_sunlinsoldense", "sundials_cvode")  # fmt: skip


def sundials_files() -> dict[str, Path]:
    """The SUNDIALS libraries ``cosim run`` integrates with (FMPy's build, the one
    ``cosim/fmi/me.py`` loads), by file name, for the container's platform (Linux x86-64);
    empty when they are not there."""
    import platform

    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        return {}
    try:
        import fmpy
    except ImportError:
        return {}
    folder = Path(fmpy.__file__).parent / "sundials" / "x86_64-linux"
    files = {f"{n}.so": folder / f"{n}.so" for n in SUNDIALS_LIBS}
    return files if all(p.is_file() for p in files.values()) else {}


def sundials_license() -> str:
    """The SUNDIALS licence as FMPy's licence file carries it (its binary redistribution
    condition: the notice goes with the libraries)."""
    from importlib import metadata

    try:
        text = metadata.distribution("fmpy").read_text("licenses/LICENSE.txt") or ""
    except metadata.PackageNotFoundError:
        text = ""
    start = text.find("SUNDIALS\n========")
    if start < 0:
        return ("SUNDIALS (CVODE), BSD 3-Clause licence, Copyright (c) Lawrence Livermore "
                "National Security; the libraries are FMPy's build.\n")  # fmt: skip
    body = text[start:]
    nxt = re.search(r"\n\n[^\n]+\n=+\n", body[len("SUNDIALS\n========"):])
    return body[: len("SUNDIALS\n========") + nxt.start()] + "\n" if nxt else body


def _me_line(name: str, md, solver) -> str:
    """The solver line of a model-exchange child (fmus/master/container.c: read_interface)."""
    from cosim.fmi.me import _state_names

    me = md.modelExchange
    nx = int(md.numberOfContinuousStates or 0)
    nz = int(md.numberOfEventIndicators or 0)
    needs = bool(getattr(me, "needsCompletedIntegratorStep", True))  # as cosim/fmi/me.py
    names = " ".join(_text(n) for n in _state_names(md, nx))
    solver = solver or SolverSpec()
    code = {"euler": "E", "rk4": "K", "cvode": "C"}[solver.name]
    cvode = ""
    if code == "C":  # rtol, atol, max_step; 0: none
        cvode = (f" {_num(solver.rtol)} {_num(solver.atol or 0.0)} "
                 f"{_num(solver.max_step or 0.0)}")  # fmt: skip
    return (f"me {code} {solver.substeps} {int(solver.locate_events)} "
            f"{_num(solver.event_tolerance)} {solver.max_events} {solver.max_iterations} "
            f"{int(needs)} {nx} {nz}{cvode} {names}").rstrip()  # fmt: skip


def _major(md) -> int:
    return 3 if str(md.fmiVersion).startswith("3.") else 2


def _feedthrough(md, inputs: list[str], outputs: list[str]) -> list[int]:
    """cosim.fmi.host.FmuInstance.feedthrough over a model description."""
    if not inputs or not outputs:
        return []
    position = {n: p for p, n in enumerate(inputs)}
    declared = {u.variable.name: u.dependencies for u in (md.outputs or [])
                if u.variable is not None}  # fmt: skip
    out: set[int] = set()
    for name in outputs:
        if name not in declared and name in position:
            out.add(position[name])
            continue
        deps = declared.get(name)
        if deps is None:
            return list(range(len(inputs)))
        out |= {position[d.name] for d in deps if d.name in position}
    return sorted(out)


def _identifier(name: str) -> str:
    ident = re.sub(r"\W", "_", name, flags=re.ASCII) or "system"
    return ident if not ident[0].isdigit() else "s_" + ident


def build_container(sc: Scenario, fmu_paths: dict[str, Path], descriptions: dict,
                    outputs: list[str] | None = None, threads: int = 1) -> dict:  # fmt: skip
    """The parts of the exported FMU: ``config`` (container.txt without its GUID line),
    ``variables`` (the outer ScalarVariables as dicts), ``folders`` (component -> folder under
    resources/), ``files`` (folder -> FMU file), ``can_state``, ``once``, ``scenario`` (with
    the outputs recorded)."""
    kinds = {c.name: _check_child(c.name, descriptions[c.name], c.interface, c.solver)
             for c in sc.components}  # fmt: skip
    if getattr(sc, "events", ()):
        raise ExportError(
            f"{sc.name}: a scenario with [[events]] cannot be exported as one FMU "
            "(the container has no events; the host changes parameters itself)"
        )
    strings = [str(c) for c in getattr(sc, "string_connections", ())] + [
        f"{c}.{v}" for c, v in getattr(sc, "string_record", ())]  # fmt: skip
    if strings:
        raise ExportError(f"{sc.name}: String signals ({', '.join(strings[:3])}) cannot cross "
                          "the container (its loop carries Real signals)")  # fmt: skip
    w0 = Wiring.from_scenario(sc)
    scenario_outputs = [f"{c}.{v}" for c, v in getattr(sc, "export_outputs", ())]
    chosen = list(outputs or scenario_outputs or default_outputs(sc, w0))
    names = {c.name for c in sc.components}
    extra = []
    for text in chosen:
        comp, dot, var = text.partition(".")
        if not dot or comp not in names:
            raise ExportError(f"output {text!r}: not 'component.signal' with a component of "
                              f"{sc.name!r} ({', '.join(sorted(names))})")  # fmt: skip
        if var not in {v.name for v in descriptions[comp].modelVariables}:
            raise ExportError(f"output {text!r}: {comp} has no variable {var!r}")
        if text not in w0.columns:
            extra.append((comp, var))
    if extra:
        sc = replace(sc, record=sc.record + tuple(extra))
    w = Wiring.from_scenario(sc)
    jacobi = len(w.levels) == 1
    if not isinstance(threads, int) or not 1 <= threads <= 256:
        raise ExportError(f"threads must be a whole number in 1 .. 256, got {threads!r}")
    if threads > 1 and not jacobi:
        raise ExportError(
            f"--threads {threads}: {sc.name} is coupled {sc.coupling}; the threads "
            'step the components of one Jacobi level (coupling = "jacobi")'
        )
    threads = min(threads, len(sc.components))
    n_child_cols = len(w.columns)

    # the FMU files, one folder each (shared by the instances of one file)
    folders: dict[str, str] = {}
    files: dict[str, Path] = {}
    for comp in sc.components:
        p = Path(fmu_paths[comp.name]).resolve()
        folder = next((k for k, v in files.items() if v == p), None)
        if folder is None:
            base = _identifier(p.stem)
            folder, i = base, 2
            while folder in files or folder == "container.txt":
                folder, i = f"{base}_{i}", i + 1
            files[folder] = p
        folders[comp.name] = folder

    tables = {c.name: {v.name: v for v in descriptions[c.name].modelVariables}
              for c in sc.components}  # fmt: skip
    # outer variables: outputs, then the unconnected inputs (extra columns), then parameters
    variables: list[dict] = []
    for text in chosen:
        comp, _, var = text.partition(".")
        v = tables[comp][var]
        if v.type not in _REAL:
            raise ExportError(f"output {text!r} is of type {v.type}: the exported outputs are "
                              "Real signals")  # fmt: skip
        variables.append({"name": text, "kind": "O", "type": "Real", "col": w.columns.index(text),
                          "var": v})  # fmt: skip
    ext: dict[int, list[tuple[str, int]]] = {}  # component -> [(input, column)]
    col = n_child_cols
    for i, comp in enumerate(sc.components):
        connected = set(w.inputs[i])
        for v in descriptions[comp.name].modelVariables:
            if v.causality != "input" or v.name in connected or v.type not in _REAL:
                continue
            if getattr(v, "dimensions", None):
                continue
            ext.setdefault(i, []).append((v.name, col))
            variables.append({"name": f"{comp.name}.{v.name}", "kind": "U", "type": "Real",
                              "col": col, "var": v,
                              "start": float(v.start) if v.start is not None else 0.0})  # fmt: skip
            col += 1
    n_cols = col
    for i, comp in enumerate(sc.components):
        for v in descriptions[comp.name].modelVariables:
            if v.causality != "parameter" or getattr(v, "dimensions", None):
                continue
            code = _TYPE_CODE.get(v.type)
            if code is None or (v.type == "Enumeration" and _major(descriptions[comp.name]) == 3):
                continue
            if v.name in comp.parameters:
                start = _set_value(v, comp.parameters[v.name])
            elif v.start is not None:
                start = _set_value(v, v.start) if code == "S" else (
                    float(v.start) if code == "R" else int(
                        str(v.start).lower() in ("true", "1") if code == "B" else
                        int(v.start)))  # fmt: skip
            else:
                continue
            typ = _OUTER_TYPE[v.type]
            variables.append({"name": f"{comp.name}.{v.name}", "kind": "P", "type": typ,
                              "child": i, "vr": v.valueReference, "start": start,
                              "var": v})  # fmt: skip

    lines = ["cosim-container 1",
             f"grid {_num(sc.start_time)} {_num(sc.stop_time)} {_num(sc.step)} {sc.n_steps}",
             f"cols {n_cols}", f"children {len(sc.components)}"]  # fmt: skip
    can_state = True
    once = False
    uses_cvode = False
    for i, comp in enumerate(sc.components):
        md = descriptions[comp.name]
        table = tables[comp.name]
        cs = md.coSimulation if kinds[comp.name] == "cs" else md.modelExchange
        cvode = kinds[comp.name] == "me" and (comp.solver or SolverSpec()).name == "cvode"
        uses_cvode |= cvode
        # CVODE's memory is not part of an FMU state
        child_state = bool(cs.canGetAndSetFMUstate) and not cvode
        can_state &= child_state
        once |= bool(getattr(cs, "canBeInstantiatedOnlyOncePerProcess", False))
        for name in (*w.inputs[i], *w.outputs[i]):
            if table[name].type not in _REAL:
                raise ExportError(f"component {comp.name}: signal {name} is of type "
                                  f"{table[name].type}: the children's connected and recorded "
                                  "signals must be Real")  # fmt: skip
        lines.append(f"child {_text(comp.name)} {_text(folders[comp.name])} "
                     f"{_text(cs.modelIdentifier)} {_text(md.guid)} "
                     f"{int(child_state)} {_major(md)}")  # fmt: skip
        lines.append("cs" if kinds[comp.name] == "cs" else _me_line(comp.name, md, comp.solver))
        pars = []
        for pname, value in comp.parameters.items():
            v = table[pname]
            code = _TYPE_CODE.get(v.type)
            if code is None or (v.type == "Enumeration" and _major(md) == 3):
                raise ExportError(f"component {comp.name}: parameter {pname} of type {v.type} "
                                  "cannot be set by the container")  # fmt: skip
            pars.append(f"{v.valueReference} {code} {_value(code, _set_value(v, value))}")
        lines.append(f"par {len(pars)}" + "".join(f"\n  {p}" for p in pars))
        # a Gauss-Seidel direct source is n_cols + column in the container's loop
        # (master_loop.h), whose n_cols counts the outer inputs' columns too
        src = [c if c < n_child_cols else c - n_child_cols + n_cols
               for c in input_columns(w, i, jacobi)]  # fmt: skip
        lin = w.transforms[i] if w.transforms else [None] * len(src)
        ins = []
        for m, (name, s) in enumerate(zip(w.inputs[i], src, strict=True)):
            j, k, _ = w.sources[i][m]
            f, o = lin[m] if lin[m] is not None else (1.0, 0.0)
            ins.append(f"{table[name].valueReference} {s} {w.offsets[j] + k} {_num(f)} {_num(o)}")
        for name, c in ext.get(i, []):
            ins.append(f"{table[name].valueReference} {c} {c} 1.0 0.0")
        lines.append(f"in {len(ins)} {len(w.inputs[i])}" + "".join(f"\n  {x}" for x in ins))
        outs = [str(table[n].valueReference) for n in w.outputs[i]]
        lines.append(f"out {len(outs)} {w.offsets[i]} {' '.join(outs)}".rstrip())
        thr = _feedthrough(md, w.inputs[i], w.outputs[i])
        lines.append(f"thr {len(thr)} {' '.join(map(str, thr))}".rstrip())
    order = [i for level in w.levels for i in level]
    lines.append(f"order {len(order)} {' '.join(map(str, order))}")
    init = _init_order(w)
    lines.append(f"init {len(init)} {' '.join(map(str, init))}")
    # the units in stepping order dealt round the threads
    lines.append(f"threads {threads} {' '.join(str(p % threads) for p in range(len(order)))}")
    lines.append(f"vars {len(variables)}")
    for x in variables:
        code = _TYPE_CODE[x["type"]]
        if x["kind"] == "O":
            lines.append(f"var O R {x['col']}")
        elif x["kind"] == "U":
            lines.append(f"var U R {x['col']} {_num(x['start'])}")
        else:
            lines.append(f"var P {code} {x['child']} {x['vr']} {_value(code, x['start'])}")
    lines.append("end")
    return {"config": "\n".join(lines) + "\n", "variables": variables, "folders": folders,
            "files": files, "can_state": can_state, "once": once, "scenario": sc,
            "cvode": uses_cvode}  # fmt: skip


def _xml_value(x: dict) -> str:
    if x["type"] == "Boolean":
        return "true" if x["start"] else "false"
    if x["type"] == "Real":
        return repr(float(x["start"]))
    return str(x["start"])


def model_description(sc: Scenario, parts: dict, guid: str, identifier: str) -> str:
    """The FMI 2.0 modelDescription.xml of the container."""
    units = sorted({x["var"].unit for x in parts["variables"]
                    if x["type"] == "Real" and x["var"].unit})  # fmt: skip
    caps = (f'canHandleVariableCommunicationStepSize="true" '
            f'canGetAndSetFMUstate="{str(parts["can_state"]).lower()}" '
            f'canBeInstantiatedOnlyOncePerProcess="{str(parts["once"]).lower()}" '
            'canNotUseMemoryManagementFunctions="true"')  # fmt: skip
    desc = sc.description or f"the co-simulation {sc.name} as one FMU"
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(sc.name)} '
           f'guid={quoteattr(guid)} description={quoteattr(desc)} '
           'generationTool="cosim export-fmu" variableNamingConvention="flat" '
           f'numberOfEventIndicators="0">',
           f"  <CoSimulation modelIdentifier={quoteattr(identifier)} {caps}/>"]  # fmt: skip
    if units:
        out.append("  <UnitDefinitions>")
        out += [f"    <Unit name={quoteattr(u)}/>" for u in units]
        out.append("  </UnitDefinitions>")
    out.append(f'  <DefaultExperiment startTime="{sc.start_time!r}" '
               f'stopTime="{float(sc.stop_time)!r}" stepSize="{float(sc.step)!r}"/>')  # fmt: skip
    out.append("  <ModelVariables>")
    outputs = []
    for vr, x in enumerate(parts["variables"], start=1):
        v = x["var"]
        attrs = f'name={quoteattr(x["name"])} valueReference="{vr}"'
        if v.description:
            attrs += f" description={quoteattr(v.description)}"
        inner = ""
        if x["type"] == "Real":
            if v.unit:
                inner += f" unit={quoteattr(v.unit)}"
        if x["kind"] != "O" and x["type"] in ("Real", "Integer"):
            for bound in ("min", "max"):
                b = getattr(v, bound, None)
                if b is not None:
                    inner += f" {bound}={quoteattr(str(b))}"
        if x["kind"] == "O":
            attrs += ' causality="output" variability="continuous" initial="calculated"'
            outputs.append(vr)
        elif x["kind"] == "U":
            attrs += ' causality="input" variability="continuous"'
            inner += f' start="{x["start"]!r}"'
        else:
            variability = v.variability if v.variability in ("fixed", "tunable") else "fixed"
            attrs += f' causality="parameter" variability="{variability}" initial="exact"'
            inner += f" start={quoteattr(_xml_value(x))}"
        out.append(f"    <ScalarVariable {attrs}>")
        out.append(f"      <{x['type']}{inner}/>")
        out.append("    </ScalarVariable>")
    out.append("  </ModelVariables>")
    out.append("  <ModelStructure>")
    if outputs:
        # an output changes only in doStep: no direct dependency on the inputs
        out.append("    <Outputs>")
        out += [f'      <Unknown index="{i}" dependencies=""/>' for i in outputs]
        out.append("    </Outputs>")
        out.append("    <InitialUnknowns>")
        out += [f'      <Unknown index="{i}" dependencies=""/>' for i in outputs]
        out.append("    </InitialUnknowns>")
    out.append("  </ModelStructure>")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def model_description3(sc: Scenario, parts: dict, token: str, identifier: str) -> str:
    """The FMI 3.0 modelDescription.xml of the container (value reference 0: ``time``)."""
    units = sorted({"s", *(x["var"].unit for x in parts["variables"]
                           if x["type"] == "Real" and x["var"].unit)})  # fmt: skip
    caps = ('canHandleVariableCommunicationStepSize="true" '
            f'canGetAndSetFMUState="{str(parts["can_state"]).lower()}" '
            'canSerializeFMUState="false" '
            f'canBeInstantiatedOnlyOncePerProcess="{str(parts["once"]).lower()}" '
            'providesDirectionalDerivatives="false" providesAdjointDerivatives="false" '
            'hasEventMode="false" providesIntermediateUpdate="false" '
            'canReturnEarlyAfterIntermediateUpdate="false" '
            'maxOutputDerivativeOrder="0"')  # fmt: skip
    desc = sc.description or f"the co-simulation {sc.name} as one FMU"
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<fmiModelDescription fmiVersion="3.0" modelName={quoteattr(sc.name)} '
           f'instantiationToken={quoteattr(token)} description={quoteattr(desc)} '
           'generationTool="cosim export-fmu" variableNamingConvention="flat">',
           f"  <CoSimulation modelIdentifier={quoteattr(identifier)} {caps}/>",
           "  <UnitDefinitions>", *(f"    <Unit name={quoteattr(u)}/>" for u in units),
           "  </UnitDefinitions>",
           f'  <DefaultExperiment startTime="{sc.start_time!r}" '
           f'stopTime="{float(sc.stop_time)!r}" stepSize="{float(sc.step)!r}"/>',
           "  <ModelVariables>",
           '    <Float64 name="time" valueReference="0" causality="independent" '
           'variability="continuous" description="simulation time" unit="s"/>']  # fmt: skip
    outputs = []
    for vr, x in enumerate(parts["variables"], start=1):
        v = x["var"]
        attrs = f'name={quoteattr(x["name"])} valueReference="{vr}"'
        if v.description:
            attrs += f" description={quoteattr(v.description)}"
        if x["kind"] == "O":
            attrs += ' causality="output" variability="continuous" initial="calculated"'
            outputs.append(vr)
        elif x["kind"] == "U":
            attrs += f' causality="input" variability="continuous" start="{x["start"]!r}"'
        else:
            variability = v.variability if v.variability in ("fixed", "tunable") else "fixed"
            attrs += f' causality="parameter" variability="{variability}" initial="exact"'
            if x["type"] != "String":
                attrs += f" start={quoteattr(_xml_value(x))}"
        if x["type"] == "Real" and v.unit:
            attrs += f" unit={quoteattr(v.unit)}"
        if x["kind"] != "O" and x["type"] in ("Real", "Integer"):
            for bound in ("min", "max"):
                b = getattr(v, bound, None)
                if b is not None:
                    attrs += f" {bound}={quoteattr(str(b))}"
        tag = _FMI3_TYPES[x["type"]]
        if x["type"] == "String" and x["kind"] == "P":
            out.append(f"    <{tag} {attrs}><Start value={quoteattr(str(x['start']))}/></{tag}>")
        else:
            out.append(f"    <{tag} {attrs}/>")
    out.append("  </ModelVariables>")
    out.append("  <ModelStructure>")
    out += [f'    <Output valueReference="{vr}" dependencies=""/>' for vr in outputs]
    out += [f'    <InitialUnknown valueReference="{vr}" dependencies=""/>' for vr in outputs]
    out.append("  </ModelStructure>")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def compile_container(out: Path, temp: Path, fmi: int = 2) -> Path:
    """Compile the container's binary (``CONTAINER_SOURCES[fmi]``, the project's C flags,
    exported symbols: the FMI functions only) into ``out``."""
    from distutils.ccompiler import new_compiler
    from distutils.sysconfig import customize_compiler

    import setuptools  # noqa: F401  (provides distutils)

    from cosim._csources import FMU_CFLAGS, FMUS

    compiler = new_compiler()
    customize_compiler(compiler)
    objects = compiler.compile([str(FMUS / s) for s in CONTAINER_SOURCES[fmi]],
                               output_dir=str(temp / f"fmi{fmi}"), include_dirs=[str(FMUS)],
                               extra_postargs=[*FMU_CFLAGS, "-pthread"])  # fmt: skip
    out.parent.mkdir(parents=True, exist_ok=True)
    compiler.link_shared_object(objects, str(out), libraries=["dl", "m"],
                                extra_postargs=["-fvisibility=hidden", "-pthread"])  # fmt: skip
    return out


def container_binary(fmi: int = 2) -> bytes:
    """The container's binary for the outer FMI version ``fmi``, compiled once per content of
    its sources, headers and flags into the project's cache folder (``cosim.cachedir``)."""
    from cosim._csources import FMU_CFLAGS, FMUS, binary_name
    from cosim.cachedir import cache_root

    h = hashlib.sha256(repr([*FMU_CFLAGS, "-pthread", "-ldl", "-lm"]).encode())
    for rel in (*CONTAINER_SOURCES[fmi], "master/container.h", "master/master_loop.h",
                "master/me_rhs.h",
                "fmi2/fmi2.h", "fmi2/fmi2_me.h", "fmi3/fmi3.h"):  # fmt: skip
        h.update(rel.encode() + b"\0" + (FMUS / rel).read_bytes() + b"\0")
    cached = (
        cache_root() / "container" / f"{h.hexdigest()[:16]}-fmi{fmi}" / binary_name("container")
    )
    if not cached.is_file():
        with tempfile.TemporaryDirectory(prefix="cosim-export-") as tmp:
            so = compile_container(Path(tmp) / cached.name, Path(tmp), fmi)
            cached.parent.mkdir(parents=True, exist_ok=True)
            part = cached.with_name(f"{cached.name}.{os.getpid()}.part")
            shutil.copyfile(so, part)
            part.replace(cached)
    return cached.read_bytes()


def export_fmu(sc: Scenario, fmu_paths: dict[str, Path], descriptions: dict, out: str | Path,
               outputs: list[str] | None = None, fmi: int = 2,
               threads: int = 1) -> Path:  # fmt: skip
    """Write ``sc`` (units resolved, as ``RunSession.sc``) as one co-simulation FMU ``out``;
    returns its path."""
    from cosim._csources import binary_name, fmi3_platform, fmi_platform

    out = Path(out)
    if out.suffix != ".fmu":
        raise ExportError(f"the FMU's file name must end in .fmu, got {str(out)!r}")
    if fmi not in CONTAINER_SOURCES:
        raise ExportError(f"fmi must be 2 or 3 (the outer interface's FMI version), got {fmi!r}")
    parts = build_container(sc, fmu_paths, descriptions, outputs, threads)
    sc = parts["scenario"]
    identifier = _identifier(sc.name)
    entries: list[tuple[str, bytes]] = []
    for folder, path in parts["files"].items():
        with open_zip(path) as z:  # every member checked (cosim/archive.py)
            for info in z.infolist():
                if not info.is_dir():
                    entries.append((f"resources/{folder}/{info.filename}",
                                    read_member(z, info, path)))  # fmt: skip
    if parts["cvode"]:  # the CVODE of `cosim run`, for the container (container_me.c)
        for name, path in sundials_files().items():
            entries.append((f"resources/sundials/{name}", path.read_bytes()))
        entries.append(("resources/sundials/LICENSE.txt", sundials_license().encode()))
    binary = container_binary(fmi)
    platform = fmi_platform() if fmi == 2 else fmi3_platform()
    entries.append((f"binaries/{platform}/{binary_name(identifier)}", binary))
    h = hashlib.sha256(parts["config"].encode())
    for name, data in sorted(entries):
        h.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
    guid = "{" + str(uuid.UUID(bytes=h.digest()[:16])) + "}"
    config = parts["config"] + f"guid {_text(guid)}\n"
    md = (model_description if fmi == 2 else model_description3)(sc, parts, guid, identifier)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = out.with_suffix(".fmu.tmp")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", md)
        z.writestr("resources/container.txt", config)
        for name, data in entries:
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (
                0o755 if name.endswith((".so", ".dylib", ".dll")) else 0o644
            ) << 16
            z.writestr(info, data)
    tmp_out.write_bytes(buf.getvalue())
    tmp_out.replace(out)
    return out
