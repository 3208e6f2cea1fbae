"""Scenarios in code and back to text: ``scenario(...)`` builds one without a file, ``to_toml``
writes any scenario as the TOML the file reader takes, ``with_settings`` applies ``--set``-style
``component.parameter`` settings (component names may be shell globs: ``motor_*.R_e``).

A scenario built in code goes through the file reader itself (``parse_scenario`` on the TOML
this module writes), so it is checked with the same rules and the same messages as a file;
only the place differs: the messages name ``<name> (built in code)`` and the argument
(``components['motor'].parameters``, ``connections[2]``), not a line of generated text.
"""

from __future__ import annotations

import fnmatch
import json
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import fields, replace
from pathlib import Path

from cosim.spec.bus import BusConfig
from cosim.spec.locator import ScenarioError
from cosim.spec.scenario import (
    Connection,
    ParamValue,
    Scenario,
    parse_connection,
    parse_scenario,
    quote_name,
)
from cosim.spec.solver import SolverSpec

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def scenario(
    name: str,
    components: Mapping[str, Mapping[str, object]],
    connections: Iterable[object] = (),
    *,
    step: float = 0.001,
    stop_time: float = 1.0,
    start_time: float = 0.0,
    coupling: str = "jacobi",
    record: Iterable[str] = (),
    summary: Mapping[str, Iterable[str]] | None = None,
    output: str | Path = "out",
    description: str = "",
    plots: bool = True,
    output_interval: float | None = None,
    fmu_log: str = "warning",
    bus: Mapping[str, object] | None = None,
    events: Iterable[Mapping[str, object]] = (),
) -> Scenario:
    """A scenario without a file.

    ``components``: name -> ``{"kind": "bldc_motor"}`` or ``{"fmu": "model.fmu"}``, with
    optional ``"parameters"`` (a dict), ``"interface"`` (``"cs"``/``"me"``) and ``"solver"``
    (a dict, as ``[components.X.solver]``). ``events``: dicts as the file's ``[[events]]``
    (``{"at": 12.0, "set": {"motor_3.efficiency": 0.6}}``). ``connections``:
    ``"a.y -> b.u"`` strings (``~>`` for a one-step delay), ``(source, target)`` or
    ``(source, target, {"factor": ..., "offset": ...})`` tuples of ``"component.variable"``
    names, or dicts as the file's inline
    tables (``{"connect": "a.y -> b.u", "factor": 0.001}``). The rest as the file's keys
    (step, stop_time, start_time in s). Raises ``ScenarioError`` with the file reader's message.
    """
    data: dict[str, object] = {"name": name}
    given = {
        "description": description, "step": step, "start_time": start_time,
        "stop_time": stop_time, "output_interval": output_interval, "fmu_log": fmu_log,
        "coupling": coupling, "output": str(output), "plots": plots,
    }  # fmt: skip
    for key, value in given.items():
        if value is not None:
            data[key] = value
    where = _where(name)
    try:
        data["connections"] = [_connection(c, i) for i, c in enumerate(connections)]
    except ValueError as exc:
        raise ScenarioError(where, None, str(exc)) from None
    data["record"] = list(record)
    if not isinstance(components, Mapping):
        raise ScenarioError(
            where,
            None,
            "components must be a mapping of name -> "
            f"{{'kind': ...}} or {{'fmu': ...}}, got {type(components).__name__}",
        )
    for n, c in components.items():
        if not isinstance(c, Mapping):
            raise ScenarioError(
                where,
                None,
                f"components[{n!r}] must be a dict such as "
                f"{{'kind': 'gain'}} or {{'fmu': 'model.fmu'}}, got {c!r}",
            )
    data["components"] = {n: dict(c) for n, c in components.items()}
    if summary:
        data["summary"] = {role: list(sigs) for role, sigs in summary.items()}
    if bus:
        data["bus"] = dict(bus)
    events = [dict(e) for e in events]
    if events:
        data["events"] = events
    try:
        sc = parse_scenario(_dump(data), where)
    except ScenarioError as exc:
        raise ScenarioError(where, None, exc.message) from None
    # no locator, no lines: a later message (the FMUs' checks) names the scenario, not a line
    # of generated text
    return replace(
        sc,
        locator=None,
        connections=tuple(replace(c, line=None) for c in sc.connections),
        components=tuple(replace(c, line=None, parameter_lines={}) for c in sc.components),
    )


def _where(name: str) -> str:
    return f"{name} (built in code)"


def _connection(c: object, i: int) -> object:
    if isinstance(c, str | dict):
        return c
    if isinstance(c, tuple | list) and len(c) in (2, 3):
        src, dst = c[0], c[1]
        text = f"{src} -> {dst}"
        if len(c) == 2:
            return text
        if not isinstance(c[2], Mapping):
            raise ValueError(f"connections[{i}]: the third item must be a dict of factor/"
                             f"offset, got {c[2]!r}")  # fmt: skip
        return {"connect": text, **c[2]}
    raise ValueError(f"connections[{i}] must be 'a.y -> b.u', a (source, target[, options]) "
                     f"tuple or a dict, got {c!r}")  # fmt: skip


def to_toml(sc: Scenario) -> str:
    """``sc`` as the TOML text of a scenario file (``parse_scenario`` reads it back to an
    equal scenario; FMU paths absolute; the connections' factor and offset as written, before
    any unit conversion the FMUs' units add)."""
    data: dict[str, object] = {"name": sc.name}
    if sc.description:
        data["description"] = sc.description
    data.update(step=sc.step, start_time=sc.start_time, stop_time=sc.stop_time)
    if sc.output_interval is not None:
        data["output_interval"] = sc.output_interval
    data.update(fmu_log=sc.fmu_log, coupling=sc.coupling, output=str(sc.output),
                plots=sc.plots)  # fmt: skip
    data["connections"] = [_connection_table(c) for c in sc.connections]
    data["record"] = [f"{c}.{quote_name(v)}" for c, v in sc.record]
    comps: dict[str, dict[str, object]] = {}
    for c in sc.components:
        table: dict[str, object] = {}
        if c.kind is not None:
            table["kind"] = c.kind
        if c.fmu is not None:
            table["fmu"] = str(c.fmu)
        if c.interface is not None:
            table["interface"] = c.interface
        if c.parameters:
            table["parameters"] = dict(c.parameters)
        if c.solver is not None:
            table["solver"] = _solver_table(c.solver)
        comps[c.name] = table
    data["components"] = comps
    bus = _bus_table(sc.bus)
    if bus:
        data["bus"] = bus
    if sc.summary:
        data["summary"] = {r: [f"{c}.{quote_name(v)}" for c, v in s]
                           for r, s in sc.summary.items()}  # fmt: skip
    if sc.events:
        data["events"] = [event_table(e) for e in sc.events]
    if sc.export_outputs:
        data["export"] = {"outputs": [f"{c}.{quote_name(v)}" for c, v in sc.export_outputs]}
    return _dump(data)


def event_table(e) -> dict[str, object]:
    table: dict[str, object] = {}
    if e.name:
        table["name"] = e.name
    if e.at is not None:
        table["at"] = e.at
    else:
        table["when"] = str(e.when)
    if e.set:
        table["set"] = {f"{c}.{quote_name(p)}": v for (c, p), v in e.set.items()}
    if e.override:
        table["override"] = {f"{c}.{quote_name(p)}": v for (c, p), v in e.override.items()}
    if e.duration is not None:
        table["duration"] = e.duration
    if e.stop:
        table["stop"] = True
    return table


def with_settings(sc: Scenario, settings: Mapping[str, ParamValue],
                  origin: str = "setting") -> Scenario:  # fmt: skip
    """A copy with ``{"component.parameter": value}`` set; the component part may be a shell
    glob (``"motor_*.R_e"``: every matching component). ``ValueError`` naming the setting
    when nothing matches or it is malformed; a later message about a value names ``origin``
    and the setting (``--set motor_1.R_e=0.1: unknown parameter ...``)."""
    names = [c.name for c in sc.components]
    values: dict[str, dict[str, ParamValue]] = {}
    for key, value in settings.items():
        comp, dot, param = str(key).partition(".")
        if not dot or not comp or not param:
            raise ValueError(f"{origin} {key!r}: expected 'component.parameter' (a component "
                             "name or glob, then the parameter)")  # fmt: skip
        matched = [n for n in names if fnmatch.fnmatchcase(n, comp)]
        if not matched:
            raise ValueError(f"{origin} {key!r}: no component {comp!r} in scenario "
                             f"{sc.name!r} (components: {', '.join(names)})")  # fmt: skip
        if not isinstance(value, bool | int | float | str):
            raise ValueError(f"{origin} {key!r}: a value is a number, a boolean or a string, "
                             f"got {type(value).__name__}")  # fmt: skip
        for n in matched:
            values.setdefault(n, {})[param] = value
    try:
        return sc.with_parameters(values, origin=origin)
    except ValueError as exc:
        raise ValueError(f"{origin}: {exc}") from None


def with_record(sc: Scenario, signals, origin: str = "record") -> Scenario:
    """A copy recording ``signals`` too (``"component.variable"`` strings: outputs, locals,
    inputs); ``ValueError`` naming ``origin`` for a malformed one."""
    if isinstance(signals, str):
        signals = [signals]
    names = {c.name for c in sc.components}
    extra = []
    for text in signals:
        comp, dot, var = str(text).partition(".")
        if not dot or comp not in names or not var:
            raise ValueError(f"{origin} takes COMPONENT.VARIABLE with a component of "
                             f"{sc.name!r} ({', '.join(sorted(names))}), got {text!r}")
        if (comp, var) not in sc.record and (comp, var) not in extra:
            extra.append((comp, var))
    return replace(sc, record=sc.record + tuple(extra)) if extra else sc


def with_output_interval(sc: Scenario, interval: float | None,
                         origin: str = "output_interval") -> Scenario:  # fmt: skip
    """A copy writing a results row every ``interval`` s (a whole number of steps > 0)."""
    from cosim.spec.scenario import whole_steps

    if interval is None:
        return sc
    if not (math.isfinite(interval) and interval > 0) or not whole_steps(interval, sc.step):
        raise ValueError(f"{origin} must be a whole number of steps ({sc.step:g} s) > 0, got "
                         f"{interval:g}")  # fmt: skip
    return replace(sc, output_interval=float(interval))


def _connection_table(c: Connection) -> object:
    text = str(c)
    factor, offset = c.written
    if factor == 1.0 and offset == 0.0 and not c.suppress_unit_conversion:
        return text
    table: dict[str, object] = {"connect": text}
    if factor != 1.0:
        table["factor"] = factor
    if offset != 0.0:
        table["offset"] = offset
    if c.suppress_unit_conversion:
        table["suppress_unit_conversion"] = True
    return table


def _solver_table(s: SolverSpec) -> dict[str, object]:
    default = SolverSpec(name=s.name)
    table: dict[str, object] = {"name": s.name}
    for f in fields(SolverSpec):
        v = getattr(s, f.name)
        if f.name != "name" and v != getattr(default, f.name) and v is not None:
            table[f.name] = v
    return table


def _bus_table(b: BusConfig) -> dict[str, object]:
    default = BusConfig()
    table: dict[str, object] = {}
    for key in ("mode", "connect", "listen", "publish_every", "history", "config"):
        v = getattr(b, key)
        if v != getattr(default, key):
            table[key] = list(v) if isinstance(v, tuple) else v
    return table


# --------------------------------------------------------------------------- a TOML writer
def _dump(data: Mapping[str, object]) -> str:
    """TOML for the scenario's shape: scalars and arrays at the top, then ``[bus]``,
    ``[summary]`` and one ``[components.X]`` table each (nested tables inline), then one
    ``[[events]]`` table per event."""
    lines, tables, arrays = [], [], []
    for key, value in data.items():
        if key == "events" and isinstance(value, list):
            arrays.extend(("events", t) for t in value)
        elif key == "components" and isinstance(value, Mapping):
            for name, table in value.items():
                tables.append((f"components.{_key(name)}", table))
        elif isinstance(value, Mapping) and key in ("bus", "summary"):
            tables.append((_key(key), value))
        else:
            lines.append(f"{_key(key)} = {_value(value)}")
    for head, table in tables:
        lines.append(f"\n[{head}]")
        lines.extend(f"{_key(k)} = {_value(v)}" for k, v in table.items())
    for head, table in arrays:  # arrays of tables last: [[events]]
        lines.append(f"\n[[{head}]]")
        lines.extend(f"{_key(k)} = {_value(v)}" for k, v in table.items())
    return "\n".join(lines) + "\n"


def _key(k: object) -> str:
    k = str(k)
    return k if _BARE_KEY.match(k) else json.dumps(k)


def _value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str | Path):
        return json.dumps(str(v))
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, Iterable):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return json.dumps(str(v))


__all__ = ["scenario", "to_toml", "with_settings", "parse_connection"]
