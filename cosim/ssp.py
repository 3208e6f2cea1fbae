"""Export a scenario as an SSP 1.0 archive (System Structure and Parameterization).

The archive holds ``SystemStructure.ssd`` (components, their input/output/parameter connectors,
the connections, with an ``ssc:LinearTransformation`` where a connection has one, and the
default experiment with the communication step as libcosim's ``osp:FixedStepAlgorithm``
annotation), the FMUs under ``resources/`` (one copy per FMU file, shared by its instances) and
each component's parameter values in ``resources/<component>.ssv`` (the FMU's names), bound to
the component (libcosim reads bindings of components only). The system's ``org.cosim-smooth``
annotation keeps what SSP has no element for (the coupling, the delayed connections, the
recorded and summarised signals, the output folder, the bus settings), so that ``cosim run
out.ssp`` (``cosim.spec.ssp``) gives the results of the scenario bit for bit; other tools
ignore it.

Running it under FMPy's own master, ``fmpy.ssp.simulation.simulate_ssp``: that master is a
Jacobi scheme whose inputs start at 0 and whose rows carry the outputs after each step labelled
with the step's start time, and it does not read parameter bindings itself: pass
``parameter_set=cosim.ssp.parameter_set(ssp)`` (the components' values as one set).
It sets Real, Integer and Boolean parameters only; the String parameters of the project's FMUs
start at the values that give the shipped scenarios (docs/cosim.md, "SSP").
"""

from __future__ import annotations

import zipfile
from dataclasses import replace
from pathlib import Path
from xml.sax.saxutils import quoteattr

from cosim.fmi import validate_with_fmus
from cosim.spec import Scenario
from cosim.spec.ssp import COSIM_ANNOTATION, COSIM_NS, OSP_ANNOTATION, OSP_NS, bus_fields

NS = (
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
)


def _type_element(var, value=None) -> str:
    # an Enumeration: ssv:Integer for an item's value (what libcosim reads), ssv:Enumeration
    # for an item's name (the SSP schema's form)
    named = var.type == "Enumeration" and isinstance(value, str)
    typ = "Integer" if var.type == "Enumeration" and not named else var.type
    attrs = ""
    if value is not None:
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif typ == "Real":
            text = repr(float(value))
        elif typ == "Integer":
            text = str(int(value))
        else:
            text = str(value)
        attrs += f" value={quoteattr(text)}"
    if typ == "Real" and var.unit and value is None:
        attrs += f" unit={quoteattr(var.unit)}"
    return f"<{'ssv' if value is not None else 'ssc'}:{typ}{attrs}/>"


def ssd_text(sc: Scenario, descriptions: dict, sources: dict[str, str]) -> str:
    """The SystemStructure.ssd of ``sc``; ``sources``: component -> path inside the archive."""
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        # the annotations' namespaces on the root: libcosim reads an attribute of osp:Algorithm
        # (an xmlns there too) as an algorithm
        f'<ssd:SystemStructureDescription {NS} xmlns:osp="{OSP_NS}" xmlns:cosim="{COSIM_NS}" '
        f'version="1.0" name={quoteattr(sc.name)}>',
        f"  <ssd:System name={quoteattr(sc.name)}>",
        "    <ssd:Elements>",
    ]
    for comp in sc.components:
        variables = {v.name: v for v in descriptions[comp.name].modelVariables}
        inputs = [c.input for c in sc.inputs_of(comp.name)]
        outputs = sc.exported_outputs(comp.name)
        lines.append(
            f"      <ssd:Component name={quoteattr(comp.name)} "
            f'source={quoteattr(sources[comp.name])} type="application/x-fmu-sharedlibrary">'
        )
        lines.append("        <ssd:Connectors>")
        for kind, names in (("parameter", list(comp.parameters)), ("input", inputs),
                            ("output", outputs)):  # fmt: skip
            for n in names:
                lines.append(
                    f"          <ssd:Connector name={quoteattr(n)} kind={quoteattr(kind)}>"
                    f"{_type_element(variables[n])}</ssd:Connector>"
                )
        lines.append("        </ssd:Connectors>")
        if exported_parameters(comp, variables):
            lines += [
                "        <ssd:ParameterBindings>",
                f"          <ssd:ParameterBinding source={quoteattr(ssv_entry(comp.name))}/>",
                "        </ssd:ParameterBindings>",
            ]
        lines.append("      </ssd:Component>")
    lines.append("    </ssd:Elements>")
    lines.append("    <ssd:Connections>")
    for c in sc.connections:
        ends = (f"startElement={quoteattr(c.source)} startConnector={quoteattr(c.output)} "
                f"endElement={quoteattr(c.target)} endConnector={quoteattr(c.input)}")  # fmt: skip
        if c.suppress_unit_conversion:
            ends += ' suppressUnitConversion="true"'
        # the transformation as written: a unit conversion folded in by resolve_units is not
        # part of it (the reader of the archive converts the units again, from the FMUs')
        factor, offset = c.written
        if (factor, offset) != (1.0, 0.0):
            lines.append(f"      <ssd:Connection {ends}>")
            lines.append(f"        <ssc:LinearTransformation factor={quoteattr(repr(factor))} "
                         f"offset={quoteattr(repr(offset))}/>")  # fmt: skip
            lines.append("      </ssd:Connection>")
        else:
            lines.append(f"      <ssd:Connection {ends}/>")
    lines.append("    </ssd:Connections>")
    lines += ["    " + x for x in _settings(sc)]
    lines.append("  </ssd:System>")
    lines += [
        f"  <ssd:DefaultExperiment startTime={quoteattr(repr(sc.start_time))} "
        f"stopTime={quoteattr(repr(sc.stop_time))}>",
        "    <ssd:Annotations>",
        f'      <ssc:Annotation type="{OSP_ANNOTATION}">',
        "        <osp:Algorithm>",
        f"          <osp:FixedStepAlgorithm baseStepSize={quoteattr(repr(sc.step))}/>",
        "        </osp:Algorithm>",
        "      </ssc:Annotation>",
        "    </ssd:Annotations>",
        "  </ssd:DefaultExperiment>",
    ]
    lines.append("</ssd:SystemStructureDescription>")
    return "\n".join(lines) + "\n"


def _settings(sc: Scenario) -> list[str]:
    """The system's ``org.cosim-smooth`` annotation: what the scenario says that SSP has no
    element for (read back by ``cosim.spec.ssp``)."""
    attrs = (f"coupling={quoteattr(sc.coupling)} output={quoteattr(str(sc.output))} "
             f"plots={quoteattr('true' if sc.plots else 'false')} "
             f"description={quoteattr(sc.description)}")  # fmt: skip
    body = [f"<cosim:Delayed connection={quoteattr(str(replace(c, delayed=False)))}/>"
            for c in sc.connections if c.delayed]  # fmt: skip
    body += [f"<cosim:Record signal={quoteattr(f'{a}.{b}')}/>" for a, b in sc.record]
    body += [f"<cosim:Summary role={quoteattr(role)} signal={quoteattr(f'{a}.{b}')}/>"
             for role, signals in sc.summary.items() for a, b in signals]  # fmt: skip
    body += _events(sc)
    bus = []
    for name, kind in bus_fields().items():
        v = getattr(sc.bus, name)
        text = (",".join(v) if kind is tuple else ("true" if v else "false") if kind is bool
                else str(v))  # fmt: skip
        bus.append(f"{name}={quoteattr(text)}")
    body.append(f"<cosim:Bus {' '.join(bus)}/>")
    return [
        "<ssd:Annotations>",
        f'  <ssc:Annotation type="{COSIM_ANNOTATION}">',
        f"    <cosim:Scenario {attrs}>",
        *("      " + b for b in body),
        "    </cosim:Scenario>",
        "  </ssc:Annotation>",
        "</ssd:Annotations>",
    ]


def _events(sc: Scenario) -> list[str]:
    """The scenario's ``[[events]]`` as ``cosim:Event`` elements (read back by
    ``cosim.spec.ssp``): the event table's keys as attributes, each ``set`` / ``override``
    entry a child with its value and type. A timed event outside the exported run (a stop
    time shortened from the command line) cannot fire in it and is not written."""
    from cosim.spec.build import event_table
    from cosim.spec.ssp import event_value_text

    lines = []
    for e in sc.events:
        if e.at is not None and not sc.start_time <= e.at <= sc.stop_time:
            continue
        table = event_table(e)
        attrs = []
        for key in ("name", "at", "when", "duration", "stop"):
            if key in table:
                v = table[key]
                text = repr(v) if isinstance(v, float) else ("true" if v is True else str(v))
                attrs.append(f"{key}={quoteattr(text)}")
        children = []
        for what, tag in (("set", "Set"), ("override", "Override")):
            for target, value in table.get(what, {}).items():
                kind, text = event_value_text(value)
                children.append(f"  <cosim:{tag} variable={quoteattr(target)} "
                                f"type={quoteattr(kind)} value={quoteattr(text)}/>")  # fmt: skip
        lines += [f"<cosim:Event {' '.join(attrs)}>", *children, "</cosim:Event>"]
    return lines


def ssv_entry(component: str) -> str:
    """The archive entry of a component's parameter values."""
    return f"resources/{component}.ssv"


def exported_parameters(comp, variables: dict) -> dict:
    """The parameters of ``comp`` its parameter file holds: all, but a String equal to the
    FMU's start value (the FMU starts with it, and a master that sets no String, as FMPy's,
    can then take the values as they are)."""
    out = {}
    for n, value in comp.parameters.items():
        v = variables[n]
        if not (v.type == "String" and str(value) == (v.start or "")):
            out[n] = value
    return out


def ssv_text(comp, variables: dict) -> str:
    """The parameter values of one component (``exported_parameters``), named as in its FMU:
    bound to the component, as libcosim, FMPy's reader and this project's read them."""
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<ssv:ParameterSet {NS} version="1.0" name={quoteattr(comp.name)}>',
        "  <ssv:Parameters>",
    ]
    for n, value in exported_parameters(comp, variables).items():
        lines.append(
            f"    <ssv:Parameter name={quoteattr(n)}>"
            f"{_type_element(variables[n], value)}</ssv:Parameter>"
        )
    lines.append("  </ssv:Parameters>")
    lines.append("</ssv:ParameterSet>")
    return "\n".join(lines) + "\n"


def export_ssp(
    sc: Scenario, fmu_paths: dict[str, Path], out: str | Path, descriptions: dict | None = None
) -> Path:
    """Write ``sc`` as an SSP archive to ``out`` (``.ssp``); returns the path.

    ``descriptions`` (component -> model description, e.g. ``RunSession.descriptions``): the
    FMUs already checked against the scenario; else they are checked here."""
    out = Path(out)
    if out.suffix != ".ssp":
        raise ValueError(f"SSP file name must end in .ssp, got {str(out)!r}")
    names = [c.name for c in sc.components]
    for a in names:
        for b in names:
            if a != b and b.startswith(a + "."):
                raise ValueError(f"component names {a!r} and {b!r} clash in SSP parameter names")
    if descriptions is None:
        descriptions = validate_with_fmus(sc, fmu_paths)
    sources: dict[str, str] = {}
    files: dict[str, Path] = {}
    for comp in sc.components:
        p = Path(fmu_paths[comp.name]).resolve()
        entry = next((k for k, v in files.items() if v == p), None)
        if entry is None:
            entry = f"resources/{p.stem}.fmu"
            i = 2
            while entry in files:
                entry = f"resources/{p.stem}_{i}.fmu"
                i += 1
            files[entry] = p
        sources[comp.name] = entry
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".ssp.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd_text(sc, descriptions, sources))
        for comp in sc.components:
            variables = {v.name: v for v in descriptions[comp.name].modelVariables}
            if exported_parameters(comp, variables):
                z.writestr(ssv_entry(comp.name), ssv_text(comp, variables))
        for entry, p in files.items():
            z.write(p, entry)
    tmp.replace(out)
    return out


def parameter_set(ssp_path: str | Path):
    """The parameter values bound to the archive's components, as one FMPy parameter set
    named ``<component>.<parameter>``, for ``simulate_ssp(..., parameter_set=...)`` (FMPy's
    master reads no bindings itself)."""
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    from cosim.archive import open_zip

    open_zip(ssp_path).close()  # FMPy unpacks it itself: only a checked archive (cosim/archive.py)
    ssd = read_ssd(str(ssp_path))
    params = []
    for comp in ssd.system.elements:
        for binding in comp.parameterBindings:
            prefix = binding.prefix or ""
            for pset in binding.parameterValues:
                for p in pset.parameters:
                    name = f"{comp.name}.{prefix}{p.name}"
                    params.append(Parameter(name=name, type=p.type, value=p.value, unit=p.unit))
    return ParameterSet(name=ssd.name, parameters=params)


def simulate_with_fmpy(ssp_path: str | Path, stop_time: float, step: float):
    """Run the archive under FMPy's SSP master; returns its structured array."""
    from fmpy.ssp.simulation import simulate_ssp

    return simulate_ssp(
        str(ssp_path), stop_time=stop_time, step_size=step, parameter_set=parameter_set(ssp_path)
    )
