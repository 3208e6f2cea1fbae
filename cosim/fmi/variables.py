"""The scenario checked against the FMUs' model descriptions, with ``file:line`` errors.

Names, causalities, types and declared units of every parameter, connection, recorded and
summarised signal.

Units (FMI 2.0 section 2.2.2, FMI 3.0 ``UnitDefinitions``): a unit with a ``BaseUnit`` is
``factor * x + offset`` in the SI base units ``kg m s A K mol cd rad`` raised to its exponents.
A connection whose two ends are in units of different names is

- converted when both units have a ``BaseUnit`` with the same exponents (``Hz`` into ``1/s``:
  nothing to do; ``rad/s`` into ``rpm``, ``m`` into ``mm``: a linear map):
  ``x_in = (factor_o * x + offset_o - offset_i) / factor_i`` (offsets left out when either
  variable is a ``relativeQuantity``). ``resolve_units`` folds it into the connection's
  ``factor`` and ``offset`` ahead of a transformation written on the connection, which applies
  to the converted value (SSP 1.0, ``ssc:LinearTransformation``: "conversions based on
  different units are performed, unless prevented by suppressUnitConversion, prior to the
  application of the linear transformation"): ``factor * (a x + b) + offset``;
- an error ("unit mismatch", both units and their exponents) when the exponents differ, and,
  for a unit without a ``BaseUnit``, when the names differ — unless the connection has a
  transformation of its own (then it is taken as the conversion, as before) or suppresses unit
  conversion (SSP ``suppressUnitConversion``, TOML ``suppress_unit_conversion = true``: no
  conversion, no comparison).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from cosim.fmi.host import NUMERIC_TYPES, settable_before_init
from cosim.spec import Scenario

#: the exponents of a ``BaseUnit``, in this order
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class UnitDef:
    """A unit with its ``BaseUnit``: the value in SI units is ``factor * x + offset``."""

    name: str
    exponents: tuple[int, ...]  # of BASE_UNITS
    factor: float = 1.0
    offset: float = 0.0

    @classmethod
    def from_base(cls, name: str, base) -> UnitDef:
        """From anything with the attributes of a BaseUnit (fmpy's ``BaseUnit``, or a dict)."""
        get = base.get if isinstance(base, dict) else (lambda k, d: getattr(base, k, d))
        return cls(name, tuple(int(get(k, 0) or 0) for k in BASE_UNITS),
                   float(get("factor", 1.0)), float(get("offset", 0.0)))  # fmt: skip

    @property
    def si(self) -> str:
        """The exponents as a product of base units (``kg m2 s-2``; ``1``: none)."""
        parts = [k if e == 1 else f"{k}{e}" for k, e in zip(BASE_UNITS, self.exponents,
                                                             strict=True) if e]  # fmt: skip
        return " ".join(parts) or "1"


class UnitMismatch(ValueError):
    """Two units that cannot be converted into each other (the message says why)."""


def unit_definitions(md) -> dict[str, UnitDef]:
    """The units of a model description that have a ``BaseUnit``, by name."""
    out = {}
    for u in getattr(md, "unitDefinitions", None) or ():
        if u.name and getattr(u, "baseUnit", None) is not None:
            out[u.name] = UnitDef.from_base(u.name, u.baseUnit)
    return out


def conversion(src: UnitDef, dst: UnitDef, relative: bool = False) -> tuple[float, float]:
    """``(a, b)`` with ``x_dst = a * x_src + b``; ``UnitMismatch`` for different exponents.
    ``relative``: a relative quantity (a difference), converted without the offsets."""
    if src.exponents != dst.exponents:
        raise UnitMismatch(f"{src.name} is {src.si}, {dst.name} is {dst.si}")
    same_offset = relative or src.offset == dst.offset
    if src.factor == dst.factor and same_offset:
        return 1.0, 0.0
    a = src.factor / dst.factor
    b = 0.0 if same_offset else (src.offset - dst.offset) / dst.factor
    return a, b


def convert_value(x: float, src: UnitDef, dst: UnitDef, relative: bool = False) -> float:
    """``x`` in ``src`` expressed in ``dst`` (through SI: ``(f_s x + o_s - o_d) / f_d``)."""
    conversion(src, dst)  # the exponents
    if src.factor == dst.factor and (relative or src.offset == dst.offset):
        return x
    if relative:
        return src.factor * x / dst.factor
    return (src.factor * x + src.offset - dst.offset) / dst.factor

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
    tables, units = {}, {}
    for comp in sc.components:
        md = descriptions[comp.name]
        tables[comp.name] = {v.name: v for v in md.modelVariables}
        units[comp.name] = unit_definitions(md)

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
            if v.type not in (*NUMERIC_TYPES, "String"):
                raise sc.error(key, f"'{c}': {v.name} is of type {v.type}; a connection "
                               "carries numbers (Real/Float, Integer/Int, Boolean, "
                               "Enumeration) or a String into a String")  # fmt: skip
        if "String" in (out.type, inp.type):
            if out.type != inp.type:
                raise sc.error(key, f"type mismatch in '{c}': {c.source}.{c.output} is "
                               f"{out.type}, {c.target}.{c.input} is {inp.type} (a String "
                               "connects to a String only)")  # fmt: skip
            if c.transformed:
                raise sc.error(key, f"'{c}': a factor or offset needs a Real/Float input, "
                               f"{c.target}.{c.input} is a String")  # fmt: skip
            continue
        if not connectable(out.type, inp.type):
            raise sc.error(
                key,
                f"type mismatch in '{c}': {c.source}.{c.output} is {out.type}, "
                f"{c.target}.{c.input} is {inp.type}",
            )
        if c.transformed and inp.type not in _REAL:
            raise sc.error(key, f"'{c}': a factor or offset needs a Real/Float input, "
                           f"{c.target}.{c.input} is {inp.type}")  # fmt: skip
        try:
            conv = unit_conversion(c, out, inp, units[c.source], units[c.target])
        except UnitMismatch as exc:
            raise sc.error(key, str(exc)) from None
        if conv is not None and conv != (1.0, 0.0) and inp.type not in _REAL:
            raise sc.error(key, f"'{c}': converting {_unit(out)} into {_unit(inp)} needs a "
                           f"Real/Float input, {c.target}.{c.input} is {inp.type}")  # fmt: skip
    for e in sc.events:
        if e.when is not None:
            comp, name = e.when.component, e.when.variable
            v = tables[comp].get(name)
            if v is None or v.causality not in _RECORDABLE or v.type not in NUMERIC_TYPES:
                raise sc.error(("events", e.index, "when"), f"events[{e.index}].when: unknown "
                               f"variable {comp}.{name} (a numeric variable of the FMU)")
        for (comp, name), value in e.set.items():
            key = ("events", e.index, "set", f"{comp}.{name}")
            if sc.line(key) is None:
                key = ("events", e.index, "set")
            v = tables[comp].get(name)
            if v is None or v.causality != "parameter":
                names = sorted(n for n, x in tables[comp].items() if x.variability == "tunable"
                               and x.causality == "parameter")  # fmt: skip
                raise sc.error(key, f"events[{e.index}].set: unknown parameter {comp}.{name} "
                               f"(tunable parameters of the FMU: {', '.join(names) or 'none'})")
            if v.variability != "tunable":
                raise sc.error(key, f"events[{e.index}].set: {comp}.{name} is a "
                               f"{v.variability} parameter: only tunable parameters change "
                               "while a run goes (FMI)")  # fmt: skip
            if not value_fits(v.type, value):
                raise sc.error(key, f"events[{e.index}].set: type mismatch: {comp}.{name} is "
                               f"{v.type}, got {type(value).__name__} {value!r}")  # fmt: skip
        for comp, name in e.override:
            key = ("events", e.index, "override", f"{comp}.{name}")
            if sc.line(key) is None:
                key = ("events", e.index, "override")
            v = tables[comp].get(name)
            if v is None or v.causality != "input" or v.type not in NUMERIC_TYPES:
                raise sc.error(key, f"events[{e.index}].override: {comp}.{name} is not a "
                               "numeric input of the FMU")  # fmt: skip
    loop = algebraic_loop(sc, descriptions)
    if loop and sc.coupling == "gauss-seidel":
        raise sc.error(("connections", loop[0]), f"algebraic loop without a delay: "
                       f"{loop_text(sc, loop)}; mark one connection of the loop with '~>' "
                       "(a one-step delay) or use coupling = \"jacobi\"")  # fmt: skip
    for role_key, signals in [(("record",), sc.record)] + [
        (("summary", role), sigs) for role, sigs in sc.summary.items()
    ]:
        for i, (comp, name) in enumerate(signals):
            v = var(comp, name, _RECORDABLE, (*role_key, i), "variable")
            if v.type == "String" and role_key == ("record",) and not getattr(
                    v, "dimensions", None):  # fmt: skip
                continue  # recorded beside the numbers (cosim.run.strings)
            if v.type not in NUMERIC_TYPES or getattr(v, "dimensions", None):
                raise sc.error((*role_key, i), f"{comp}.{name} must be a numeric scalar "
                               f"(Real/Float, Integer/Int, Boolean, Enumeration), got "
                               f"{v.type}")  # fmt: skip


def algebraic_loop(sc: Scenario, descriptions: dict) -> list[int] | None:
    """A real algebraic loop of direct (``->``) connections, as indices into
    ``sc.connections`` in the loop's order, or None.

    A loop is real when, at every component on it, the output that leaves depends directly
    on the input that arrived: the model structure's ``dependencies`` of that output name the
    input (no ``dependencies`` attribute means every input, as FMI 2.0 section 2.2.8 and FMI
    3.0 section 2.4.8 say). A cycle of components whose outputs are computed from states only
    is no loop: Gauss-Seidel steps it in the scenario's order (``cosim.spec.stepping_order``).
    """
    depends: dict[str, dict[str, set[str] | None]] = {}
    for name, md in descriptions.items():
        outs: dict[str, set[str] | None] = {}
        for u in md.outputs or []:
            if u.variable is not None:
                deps = u.dependencies
                outs[u.variable.name] = None if deps is None else {d.name for d in deps}
        depends[name] = outs

    def through(comp: str, inp: str, out: str) -> bool:
        outs = depends.get(comp)
        if outs is None:
            return True  # no description here: assume the worst
        deps = outs.get(out)
        return deps is None or inp in deps

    direct = [i for i, c in enumerate(sc.connections) if not c.delayed]
    leaving: dict[str, list[int]] = {}
    for i in direct:
        leaving.setdefault(sc.connections[i].source, []).append(i)
    nxt = {i: [j for j in leaving.get(sc.connections[i].target, ())
               if through(sc.connections[i].target, sc.connections[i].input,
                          sc.connections[j].output)]
           for i in direct}  # fmt: skip
    state: dict[int, int] = {}  # 1: on the current path, 2: finished
    for root in direct:
        if root in state:
            continue
        path, stack = [root], [iter(nxt[root])]
        state[root] = 1
        while stack:
            j = next(stack[-1], None)
            if j is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(j) == 1:
                return path[path.index(j):]
            elif j not in state:
                state[j] = 1
                path.append(j)
                stack.append(iter(nxt[j]))
    return None


def loop_text(sc: Scenario, loop: list[int]) -> str:
    """An algebraic loop as its connections, in order: ``'a.y -> b.u', 'b.y -> a.u' (...)``."""
    return ", ".join(f"'{sc.connections[i]}'" for i in loop) + (
        " (at each component the output of the next connection depends directly on the "
        "input of the one before, by its model structure)"
    )


def _unit(v) -> str | None:
    if v.unit:
        return v.unit
    dt = getattr(v, "declaredType", None)
    return getattr(dt, "unit", None) if dt is not None else None


def variable_unit(v) -> str | None:
    """The unit of a model variable: its own ``unit``, else its declared type's."""
    return _unit(v)


def relative_quantity(v) -> bool:
    """Whether a variable is a relative quantity (its unit's offset does not apply)."""
    if getattr(v, "relativeQuantity", False):
        return True
    dt = getattr(v, "declaredType", None)
    return bool(getattr(dt, "relativeQuantity", False)) if dt is not None else False


def unit_conversion(c, out, inp, src_units: dict, dst_units: dict) -> tuple[float, float] | None:
    """The unit conversion of connection ``c`` from the variable ``out`` to ``inp``:
    ``(a, b)``, the input getting ``a * output + b`` before ``c``'s own transformation; None
    when there is nothing to convert (no unit at one end, the same unit, conversion suppressed
    or already folded in, or units the connection's own transformation joins). ``UnitMismatch``
    (the one-line message) when the units cannot be joined. ``src_units``, ``dst_units``: the
    two FMUs' ``unit_definitions``."""
    if c.suppress_unit_conversion or c.units is not None:
        return None
    uo, ui = _unit(out), _unit(inp)
    if not uo or not ui or uo == ui:
        return None
    do, di = src_units.get(uo), dst_units.get(ui)
    ends = f"{c.source}.{c.output} is in {uo}, {c.target}.{c.input} in {ui}"
    if do is None or di is None:
        if c.transformed:  # the connection's transformation is the conversion
            return None
        missing = " and ".join(f"{u!r}" for u, d in ((uo, do), (ui, di)) if d is None)
        raise UnitMismatch(f"unit mismatch in '{c}': {ends} (no BaseUnit definition of "
                           f"{missing} in the FMU: units compared by name)")  # fmt: skip
    if do.exponents != di.exponents:
        if c.transformed:
            return None
        raise UnitMismatch(f"unit mismatch in '{c}': {ends} (base units {do.si} against "
                           f"{di.si})")  # fmt: skip
    return conversion(do, di, relative_quantity(out) or relative_quantity(inp))


def split_strings(sc: Scenario, tables: dict[str, dict]) -> Scenario:
    """``sc`` with its String connections and recorded String variables moved out of
    ``connections`` and ``record`` into ``string_connections`` and ``string_record``
    (``tables``: component -> variable name -> model variable); ``sc`` itself when it has
    none. The numeric wiring, results and bus never see Strings; ``cosim.run.strings``
    carries them."""

    def is_string(comp: str, name: str) -> bool:
        v = tables.get(comp, {}).get(name)
        return v is not None and v.type == "String"

    strings = tuple(c for c in sc.connections if is_string(c.source, c.output)
                    and is_string(c.target, c.input))  # fmt: skip
    recorded = tuple(s for s in sc.record if is_string(*s))
    if not strings and not recorded:
        return sc
    return dataclasses.replace(
        sc,
        connections=tuple(c for c in sc.connections if c not in strings),
        record=tuple(s for s in sc.record if s not in recorded),
        string_connections=sc.string_connections + strings,
        string_record=sc.string_record + recorded,
    )


def resolve_units(sc: Scenario, descriptions: dict) -> Scenario:
    """A copy of ``sc`` whose connections carry their unit conversions folded into ``factor``
    and ``offset`` (``unit_conversion``; a connection's own transformation applies to the
    converted value: ``factor * (a x + b) + offset``), marked by ``Connection.units`` and
    ``Connection.given`` (the factor and offset as written); ``sc`` itself when there is
    nothing to convert. Idempotent (a connection already resolved is left as it is).
    Connections whose components have no description here (a node's view) are left as
    they are. ``ScenarioError`` (``file:line``) for units that cannot be joined. String
    connections and records move to ``string_connections`` and ``string_record``
    (``split_strings``)."""
    tables = {n: {v.name: v for v in md.modelVariables} for n, md in descriptions.items()}
    units = {n: unit_definitions(md) for n, md in descriptions.items()}
    sc = split_strings(sc, tables)
    conns = list(sc.connections)
    changed = False
    for i, c in enumerate(conns):
        if c.source not in tables or c.target not in tables:
            continue
        out, inp = tables[c.source].get(c.output), tables[c.target].get(c.input)
        if out is None or inp is None:
            continue  # check_variables names it
        try:
            conv = unit_conversion(c, out, inp, units[c.source], units[c.target])
        except UnitMismatch as exc:
            raise sc.error(("connections", i), str(exc)) from None
        if conv is None or conv == (1.0, 0.0):
            continue
        a, b = conv
        f, o = c.factor, c.offset
        conns[i] = dataclasses.replace(c, factor=f * a, offset=f * b + o,
                                       units=(_unit(out), _unit(inp)), given=(f, o))  # fmt: skip
        changed = True
    return dataclasses.replace(sc, connections=tuple(conns)) if changed else sc
