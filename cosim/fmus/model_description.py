"""The ``modelDescription.xml`` of a native FMU, generated from the model's C variable table.

The table (``fmus/<model>/*.c``, read through :mod:`cosim._native`) is the one the FMU binary
serves values from: row i is value reference i, with its name, unit, description, type,
causality, variability and start value; the GUID is the binary's own hash of that table
(``cosim_fmu_guid``, ``fmus/fmi2/cosim_fmu.c``), so a description and a binary from different
tables refuse each other at ``fmi2Instantiate``.

Mapping to FMI 2.0: a parameter is ``fixed`` with ``initial="exact"`` and its start value; an
input is ``continuous`` with its start value; an output is ``continuous`` and
``initial="calculated"`` (its initial value is what the model's initialisation computes from
the parameters), listed in ``<Outputs>`` with ``dependencies=""`` (an output changes only in
the step, never when an input is set) and in ``<InitialUnknowns>``; a constant output has
``initial="exact"`` and its value. A CHOICE row (an index into names such as
``quad_x|hexa_x``) is a String variable taking one of those names.

Model exchange (a model with ``cosim_fmu_me`` hooks, ``fmus/fmi2/cosim_fmu.h``: crane,
multirotor_body, controller): the description declares ``<ModelExchange>`` before
``<CoSimulation>`` (one binary serves both), ``numberOfEventIndicators`` (FMI 2.0), a local
``der(x)`` per continuous state (``derivative=`` the state, an existing output row) and a
local per event indicator, both after the table's rows (value references n + 1 + i: n is FMI
3.0's ``time``), ``<Derivatives>`` (FMI 3.0: ``<ContinuousStateDerivative>``, and
``<EventIndicator>``). The outputs of such a model list their true dependencies for model
exchange instead of ``""``: a state output its state, the others every state, and the outputs
the hooks name as direct (accelerations, drive forces, the controller's commands) every input
too. In co-simulation they still change only in the step.
"""

from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement, indent, tostring

from cosim import _csources
from cosim._native import ffi, lib, table

from .units import unit_definitions

#: the log categories of fmus/fmi2/fmi2_functions.c
LOG_CATEGORIES = {
    "logEvents": "state changes (instantiate, initialize, terminate, reset); with logging on",
    "logStatusWarning": "warnings",
    "logStatusDiscard": "fmi2Discard: a status query the FMU cannot answer (always logged)",
    "logStatusError": "errors: refused calls and the model's messages (always logged)",
}


def descriptor(kind: str):
    """The C ``cosim_fmu_model`` of a native FMU kind."""
    fn = getattr(lib, f"cosim_fmu_{kind}", None)
    if fn is None or kind not in _csources.FMU_SOURCES:
        have = ", ".join(_csources.FMU_SOURCES)
        raise ValueError(f"no native FMU of kind {kind!r} (have: {have})")
    return fn()


def guid(kind: str) -> str:
    """The GUID the binary of ``kind`` expects (a hash of its variable table)."""
    buf = ffi.new("char[64]")
    return ffi.string(lib.cosim_fmu_guid(descriptor(kind), buf, 64)).decode()


def _text(ptr) -> str:
    return ffi.string(ptr).decode() if ptr != ffi.NULL else ""


def can_get_and_set_state(kind: str) -> bool:
    """The capability flag canGetAndSetFMUstate of ``kind``: its C table's ``no_fmu_state``
    is NULL (``fmus/fmi2/cosim_fmu.h``; px4_bridge: its connection cannot be rewound)."""
    return descriptor(kind).no_fmu_state == ffi.NULL


def me_interface(kind: str) -> dict | None:
    """The model-exchange interface of ``kind`` (None: co-simulation only): ``states`` (the
    table rows holding the continuous states, in the order of x), ``der_units``,
    ``indicators`` (name, unit, description of each event indicator), ``direct`` (the output
    rows that depend directly on the inputs)."""
    me = descriptor(kind).me
    if me == ffi.NULL:
        return None
    states = [int(me.state_vr[i]) for i in range(me.n_states)]
    rows = table(descriptor(kind).variables)
    for vr in states:  # the C table of the hooks names real outputs
        assert rows[vr]["type"] == "Real" and rows[vr]["causality"] == "output", (kind, vr)
    return {
        "states": states,
        "der_units": [_text(me.der_unit[i]) for i in range(me.n_states)],
        "indicators": [
            (
                _text(me.indicator_name[j]),
                _text(me.indicator_unit[j]),
                _text(me.indicator_description[j]),
            )
            for j in range(me.n_indicators)
        ],  # fmt: skip
        "direct": [int(me.direct_vr[k]) for k in range(me.n_direct)],
    }


def me_variables(kind: str) -> list[dict]:
    """The model-exchange variables after the table's rows (value reference n + 1 + i, n = the
    number of rows): der(x) of each state (``derivative``: the state's value reference), then
    the event indicators; [] for a co-simulation-only kind."""
    me = me_interface(kind)
    if me is None:
        return []
    rows = variables(kind)
    n = len(rows)
    out = []
    for i, (vr, unit) in enumerate(zip(me["states"], me["der_units"], strict=True)):
        name = rows[vr]["name"]
        out.append(
            {
                "vr": n + 1 + i,
                "name": f"der({name})",
                "unit": unit,
                "derivative": vr,
                "description": f"time derivative of the continuous state {name}",
            }
        )
    for j, (name, unit, text) in enumerate(me["indicators"]):
        out.append(
            {
                "vr": n + 1 + len(me["states"]) + j,
                "name": name,
                "unit": unit,
                "derivative": None,
                "description": text,
            }
        )
    return out


def _output_dependencies(kind: str, rows: list[dict], vr: int, index) -> str:
    """The ``dependencies`` of output row ``vr`` (``index``: value reference -> what the
    description refers to, the 1-based index in FMI 2.0, the value reference in 3.0): "" for a
    co-simulation-only kind (an output changes only in the step); with model exchange its
    state, or every state and (direct outputs) every input."""
    me = me_interface(kind)
    if me is None:
        return ""
    if vr in me["states"]:
        deps = [vr]
    else:
        deps = list(me["states"])
        if vr in me["direct"]:
            deps += [i for i, r in enumerate(rows) if r["causality"] == "input"]
    return " ".join(str(index(d)) for d in sorted(deps))


def variables(kind: str) -> list[dict]:
    """The table rows of ``kind`` as dicts: name, unit, description, type (FMI), causality,
    variability, start (number, string or None for calculated), choices (CHOICE rows). The rows
    are those of :func:`cosim._native.table`, in FMI's terms (a CHOICE is an FMI String)."""
    out = []
    for v in table(descriptor(kind).variables):
        choice = v["type"] == "Choice"
        row = {k: v[k] for k in ("name", "unit", "description")}
        row["type"] = "String" if choice else v["type"]
        row["causality"], row["variability"] = v["causality"], v["variability"]
        row["choices"] = v["text"].split("|") if choice else None
        if v["causality"] == "output" and v["variability"] != "constant":
            row["start"] = None
        elif choice:
            row["start"] = row["choices"][v["start"]]
        elif v["type"] == "Boolean":
            row["start"] = bool(v["start"])
        else:
            row["start"] = v["start"]
        out.append(row)
    return out


def _header(kind: str, version: str, fmi_version: str) -> tuple:
    md = descriptor(kind)
    identifier = _text(md.identifier)
    attrs = {
        "fmiVersion": fmi_version,
        "modelName": identifier,
        ("guid" if fmi_version == "2.0" else "instantiationToken"): guid(kind),
        "description": _text(md.description),
        "author": "cosim-smooth",
        "version": version,
        "generationTool": "cosim-smooth cosim/fmus/model_description.py",
        "variableNamingConvention": "flat",
    }
    if fmi_version == "2.0":
        me = md.me
        attrs["numberOfEventIndicators"] = str(me.n_indicators if me != ffi.NULL else 0)
    return md, identifier, Element("fmiModelDescription", attrs)


def _common_sections(root, md, rows, extra_units=()) -> None:
    """UnitDefinitions (of the table's Reals and ``extra_units``), LogCategories,
    DefaultExperiment (the same in FMI 2.0 and 3.0)."""
    # (a Real without a unit, e.g. the table's columns, which carry the file's: none declared;
    # no units at all: no <UnitDefinitions>, which may not be empty)
    units = {r["unit"] for r in rows if r["type"] == "Real" and r["unit"]} | set(extra_units)
    if units:
        root.append(unit_definitions(units))
    cats = SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        SubElement(cats, "Category", {"name": name, "description": text})
    SubElement(
        root,
        "DefaultExperiment",
        {"startTime": repr(md.start_time), "stopTime": repr(md.stop_time),
         "stepSize": repr(md.step_size)},
    )  # fmt: skip


def _xml(root) -> bytes:
    indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8") + b"\n"


def _start_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _attributes(vr: int, r: dict) -> dict:
    attrs = {
        "name": r["name"],
        "valueReference": str(vr),
        "description": r["description"]
        + (f" (one of: {', '.join(r['choices'])})" if r["choices"] else ""),
        "causality": r["causality"],
        "variability": r["variability"],
    }
    if r["causality"] == "parameter" or r["variability"] == "constant":
        attrs["initial"] = "exact"
    elif r["causality"] == "output":
        attrs["initial"] = "calculated"
    return attrs


def model_description(kind: str, version: str = "0.1.0") -> bytes:
    """The FMI 2.0 ``modelDescription.xml`` of the native FMU ``kind`` (UTF-8)."""
    md, identifier, root = _header(kind, version, "2.0")
    rows = variables(kind)
    extra = me_variables(kind)
    state_flags = {
        "canGetAndSetFMUstate": "true" if can_get_and_set_state(kind) else "false",
        "canSerializeFMUstate": "false",
        "providesDirectionalDerivative": "false",
    }
    if me_interface(kind) is not None:  # (the schema's order: ModelExchange first)
        me = SubElement(root, "ModelExchange", {
            "modelIdentifier": identifier,
            "needsExecutionTool": "false",
            "completedIntegratorStepNotNeeded": "true",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "false",
            **state_flags,
        })  # fmt: skip
        files = SubElement(me, "SourceFiles")
        for src in _csources.FMU_SOURCES[kind]:
            SubElement(files, "File", {"name": src})
    cs = SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": identifier,
            "needsExecutionTool": "false",
            "canHandleVariableCommunicationStepSize": "true",
            "canInterpolateInputs": "false",
            "maxOutputDerivativeOrder": "0",
            "canRunAsynchronuously": "false",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "false",
            "canGetAndSetFMUstate": "true" if can_get_and_set_state(kind) else "false",
            "canSerializeFMUstate": "false",
            "providesDirectionalDerivative": "false",
        },
    )
    files = SubElement(cs, "SourceFiles")
    for src in _csources.FMU_SOURCES[kind]:
        SubElement(files, "File", {"name": src})
    _common_sections(root, md, rows, extra_units=[e["unit"] for e in extra])
    mv = SubElement(root, "ModelVariables")
    outputs, initial_unknowns = [], []
    index = {vr: vr + 1 for vr in range(len(rows))}  # value reference -> index
    index.update({e["vr"]: len(rows) + 1 + k for k, e in enumerate(extra)})
    for vr, r in enumerate(rows):
        sv = SubElement(mv, "ScalarVariable", _attributes(vr, r))
        typed = {}
        if r["type"] == "Real" and r["unit"]:
            typed["unit"] = r["unit"]
        if r["start"] is not None:
            typed["start"] = _start_text(r["start"])
        SubElement(sv, r["type"], typed)
        if r["causality"] == "output":
            outputs.append(vr)
            if r["variability"] != "constant":
                initial_unknowns.append(vr + 1)
    derivatives = []
    for e in extra:  # der(x) and the event indicators of model exchange
        sv = SubElement(mv, "ScalarVariable", {
            "name": e["name"], "valueReference": str(e["vr"]), "description": e["description"],
            "causality": "local", "variability": "continuous",
            "initial": "calculated"})  # fmt: skip
        typed = {"unit": e["unit"]}
        if e["derivative"] is not None:
            typed["derivative"] = str(index[e["derivative"]])
            derivatives.append(index[e["vr"]])
            initial_unknowns.append(index[e["vr"]])
        SubElement(sv, "Real", typed)
    ms = SubElement(root, "ModelStructure")
    out = SubElement(ms, "Outputs")
    for vr in outputs:  # co-simulation: changed only by fmi2DoStep (no direct dependency)
        deps = _output_dependencies(kind, rows, vr, index.__getitem__)
        SubElement(out, "Unknown", {"index": str(index[vr]), "dependencies": deps})
    if derivatives:
        der = SubElement(ms, "Derivatives")
        for i in derivatives:
            SubElement(der, "Unknown", {"index": str(i)})
    iu = SubElement(ms, "InitialUnknowns")
    for i in initial_unknowns:
        SubElement(iu, "Unknown", {"index": str(i)})
    return _xml(root)


#: FMI 3.0 element of each table type
_FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def model_description3(kind: str, version: str = "0.1.0") -> bytes:
    """The FMI 3.0 ``modelDescription.xml`` of the native FMU ``kind`` (the FMI 3.0 front end
    fmus/fmi3/ over the same binary code): the table's rows, plus the independent variable
    ``time`` at the value reference after the last row."""
    md, identifier, root = _header(kind, version, "3.0")
    rows = variables(kind)
    extra = me_variables(kind)
    if me_interface(kind) is not None:  # (the schema's order: ModelExchange first)
        SubElement(root, "ModelExchange", {
            "modelIdentifier": identifier,
            "canGetAndSetFMUState": "true" if can_get_and_set_state(kind) else "false",
            "canSerializeFMUState": "false",
            "providesDirectionalDerivatives": "false",
            "providesAdjointDerivatives": "false",
            "needsCompletedIntegratorStep": "false",
            "providesEvaluateDiscreteStates": "false",
        })  # fmt: skip
    SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": identifier,
            "canHandleVariableCommunicationStepSize": "true",
            "canGetAndSetFMUState": "true" if can_get_and_set_state(kind) else "false",
            "canSerializeFMUState": "false",
            "providesDirectionalDerivatives": "false",
            "providesAdjointDerivatives": "false",
            "hasEventMode": "false",
            "providesIntermediateUpdate": "false",
            "canReturnEarlyAfterIntermediateUpdate": "false",
            "maxOutputDerivativeOrder": "0",
        },
    )
    _common_sections(root, md, rows, extra_units=["s", *(e["unit"] for e in extra)])  # "s": time
    mv = SubElement(root, "ModelVariables")
    SubElement(mv, "Float64", {"name": "time", "valueReference": str(len(rows)),
                               "causality": "independent", "variability": "continuous",
                               "description": "simulation time", "unit": "s"})  # fmt: skip
    outputs, initial_unknowns = [], []
    for vr, r in enumerate(rows):
        attrs = _attributes(vr, r)
        if r["type"] == "Real" and r["unit"]:
            attrs["unit"] = r["unit"]
        if r["start"] is not None and r["type"] != "String":
            attrs["start"] = _start_text(r["start"])
        node = SubElement(mv, _FMI3_TYPES[r["type"]], attrs)
        if r["start"] is not None and r["type"] == "String":
            SubElement(node, "Start", {"value": r["start"]})
        if r["causality"] == "output":
            outputs.append(vr)
            if r["variability"] != "constant":
                initial_unknowns.append(vr)
    derivatives, indicators = [], []
    for e in extra:  # der(x) and the event indicators of model exchange
        attrs = {"name": e["name"], "valueReference": str(e["vr"]),
                 "description": e["description"], "causality": "local",
                 "variability": "continuous", "initial": "calculated",
                 "unit": e["unit"]}  # fmt: skip
        if e["derivative"] is not None:
            attrs["derivative"] = str(e["derivative"])
            derivatives.append(e["vr"])
            initial_unknowns.append(e["vr"])
        else:
            indicators.append(e["vr"])
        SubElement(mv, "Float64", attrs)
    ms = SubElement(root, "ModelStructure")
    for vr in outputs:  # co-simulation: changed only by fmi3DoStep (no direct dependency)
        deps = _output_dependencies(kind, rows, vr, lambda v: v)
        SubElement(ms, "Output", {"valueReference": str(vr), "dependencies": deps})
    for vr in derivatives:
        SubElement(ms, "ContinuousStateDerivative", {"valueReference": str(vr)})
    for vr in initial_unknowns:
        SubElement(ms, "InitialUnknown", {"valueReference": str(vr)})
    for vr in indicators:
        SubElement(ms, "EventIndicator", {"valueReference": str(vr)})
    return _xml(root)


def build_description3(kind: str) -> bytes:
    """``sources/buildDescription.xml`` of the FMI 3.0 FMU ``kind``."""
    root = Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = SubElement(root, "BuildConfiguration", {"modelIdentifier": kind})
    files = SubElement(config, "SourceFileSet", {"language": "C99"})
    for src in _csources.fmu3_sources(kind):
        SubElement(files, "SourceFile", {"name": src})
    return _xml(root)
