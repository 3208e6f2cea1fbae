"""The scenario checked against the FMUs' model descriptions, with ``file:line`` errors.

Names, causalities, types and declared units of every parameter, connection, recorded and
summarised signal.
"""

from __future__ import annotations

from cosim.spec import Scenario


def value_fits(fmi_type: str, value) -> bool:
    """Whether a TOML value can set a variable of the FMI type ``fmi_type`` (a bool is no
    number; an enumeration is set by its integer)."""
    number = not isinstance(value, bool)
    return {
        "Real": number and isinstance(value, int | float),
        "Integer": number and isinstance(value, int),
        "Enumeration": number and isinstance(value, int),
        "Boolean": isinstance(value, bool),
        "String": isinstance(value, str),
    }.get(fmi_type, False)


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
        if out.type != inp.type:
            raise sc.error(
                key,
                f"type mismatch in '{c}': {c.source}.{c.output} is {out.type}, "
                f"{c.target}.{c.input} is {inp.type}",
            )
        if out.type != "Real":
            raise sc.error(key, f"'{c}': only Real signals can be exchanged, got {out.type}")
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
            v = var(comp, name, ("output",), (*role_key, i), "output")
            if v.type != "Real":
                raise sc.error((*role_key, i), f"{comp}.{name} must be Real, got {v.type}")


def _unit(v) -> str | None:
    if v.unit:
        return v.unit
    dt = getattr(v, "declaredType", None)
    return getattr(dt, "unit", None) if dt is not None else None
