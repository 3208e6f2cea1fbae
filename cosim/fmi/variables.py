"""The scenario checked against the FMUs' model descriptions, with ``file:line`` errors.

Names, causalities, types and declared units of every parameter, connection, recorded and
summarised signal.
"""

from __future__ import annotations

from cosim.fmi.host import NUMERIC_TYPES, settable_before_init
from cosim.spec import Scenario

#: causalities a record or summary entry may name: any variable with a value
_RECORDABLE = ("output", "local", "input", "parameter", "calculatedParameter",
               "structuralParameter", "independent")  # fmt: skip


_REAL = ("Real", "Float64", "Float32")
_INTEGER = ("Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")
#: types whose values a Real/Float input takes exactly (as the bus carries them: float64)
_EXACT_IN_FLOAT = (*_INTEGER[:7], "Boolean", "Enumeration")


def value_fits(fmi_type: str, value) -> bool:
    """Whether a TOML value can set a variable of the FMI type ``fmi_type`` (a bool is no
    number; an enumeration is set by its integer or its item's name)."""
    number = not isinstance(value, bool)
    if fmi_type in _REAL:
        return number and isinstance(value, int | float)
    if fmi_type in _INTEGER:
        return number and isinstance(value, int)
    return {
        "Enumeration": (number and isinstance(value, int)) or isinstance(value, str),
        "Boolean": isinstance(value, bool),
        "String": isinstance(value, str),
    }.get(fmi_type, False)


def connectable(source: str, target: str) -> bool:
    """Whether an output of type ``source`` may drive an input of type ``target``: the same
    type (Real and Float64 are one), or an integer, Boolean or enumeration into a Real/Float
    input (exact in float64); no rounding conversions."""
    same = source == target or (source in _REAL[:2] and target in _REAL[:2])
    return same or (target in _REAL[:2] and source in _EXACT_IN_FLOAT)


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
            v = tables[comp.name].get(pname)
            if v is None or not settable_before_init(v):
                names = sorted(n for n, x in tables[comp.name].items() if settable_before_init(x))
                shown = ", ".join(names[:40]) + (" ..." if len(names) > 40 else "")
                why = ("" if v is None else f" ({comp.name}.{pname} is {v.causality}, "
                       f"{v.variability}, initial {v.initial or 'default'}: not settable)")
                raise sc.error(key, f"unknown parameter {comp.name}.{pname}{why} (parameters "
                               f"and start values of the FMU: {shown})")  # fmt: skip
            if not value_fits(v.type, value):
                raise sc.error(
                    key,
                    f"type mismatch: parameter {comp.name}.{pname} is "
                    f"{v.type}, got {type(value).__name__} {value!r}",
                )
    for i, c in enumerate(sc.connections):
        key = ("connections", i)
        out = var(c.source, c.output, ("output",), key, "output")
        inp = var(c.target, c.input, ("input",), key, "input")
        for v in (out, inp):
            if getattr(v, "dimensions", None):
                raise sc.error(key, f"'{c}': {v.name} is an array; only scalar variables can "
                               "be connected")  # fmt: skip
            if v.type not in NUMERIC_TYPES:
                raise sc.error(key, f"'{c}': {v.name} is of type {v.type}; a connection "
                               "carries numbers (Real/Float, Integer/Int, Boolean, "
                               "Enumeration)")  # fmt: skip
        if not connectable(out.type, inp.type):
            raise sc.error(
                key,
                f"type mismatch in '{c}': {c.source}.{c.output} is {out.type}, "
                f"{c.target}.{c.input} is {inp.type}",
            )
        if c.transformed and inp.type not in _REAL:
            raise sc.error(key, f"'{c}': a factor or offset needs a Real/Float input, "
                           f"{c.target}.{c.input} is {inp.type}")  # fmt: skip
        uo, ui = _unit(out), _unit(inp)
        if uo and ui and uo != ui and not c.transformed:  # a linear transformation converts
            raise sc.error(
                key,
                f"unit mismatch in '{c}': {c.source}.{c.output} is in {uo}, "
                f"{c.target}.{c.input} in {ui}",
            )
    for role_key, signals in [(("record",), sc.record)] + [
        (("summary", role), sigs) for role, sigs in sc.summary.items()
    ]:
        for i, (comp, name) in enumerate(signals):
            v = var(comp, name, _RECORDABLE, (*role_key, i), "variable")
            if v.type not in NUMERIC_TYPES or getattr(v, "dimensions", None):
                raise sc.error((*role_key, i), f"{comp}.{name} must be a numeric scalar "
                               f"(Real/Float, Integer/Int, Boolean, Enumeration), got "
                               f"{v.type}")  # fmt: skip


def _unit(v) -> str | None:
    if v.unit:
        return v.unit
    dt = getattr(v, "declaredType", None)
    return getattr(dt, "unit", None) if dt is not None else None
