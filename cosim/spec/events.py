"""Scenario events: what changes while a run goes (``[[events]]`` in a scenario file).

An event fires at a communication point: at a time (``at = 12.0``, s: the first point at or
after it) or when a condition on a signal becomes true (``when = "body.z < -5"``, checked on
the outputs at every communication point; it fires once, the first time it holds). Then, before
the step from that point, it does any of:

- ``set = { "motor_3.efficiency" = 0.6 }``: set parameters (FMI: only ``tunable`` ones may
  change while stepping; checked against the FMUs before the run, ``cosim.fmi.variables``);
- ``override = { "motor_3.omega_ref" = 0.0 }``: hold inputs at a value instead of what their
  connection gives, for ``duration`` s (default: to the end of the run);
- ``stop = true``: end the run there (status ``stopped-by-event``, a normal end).

A condition compares one signal (``component.variable``, a single-quoted name allowed) with a
number: ``<``, ``<=``, ``>``, ``>=``, ``==``, ``!=``. Events fire in the order of the file when
several fall on one point. ``cosim.run.events`` applies them; every event that fired is kept in
run.json (``events``), summary.md and the plots, and published on ``cosim/<run>/@event``.
"""

from __future__ import annotations

import math
import operator
import re
from dataclasses import dataclass, field

#: the comparisons a condition may use
COMPARISONS = {"<=": operator.le, ">=": operator.ge, "==": operator.eq, "!=": operator.ne,
               "<": operator.lt, ">": operator.gt}  # fmt: skip
EVENT_KEYS = ("at", "when", "set", "override", "duration", "stop", "name")
_CONDITION = re.compile(r"^\s*(.+?)\s*(<=|>=|==|!=|<|>)\s*(\S+)\s*$")


@dataclass(frozen=True)
class Condition:
    """``component.variable OP value``."""

    component: str
    variable: str
    op: str
    value: float

    def holds(self, x: float) -> bool:
        return bool(COMPARISONS[self.op](x, self.value))

    def __str__(self) -> str:
        from cosim.spec.scenario import quote_name

        return f"{self.component}.{quote_name(self.variable)} {self.op} {self.value:g}"


@dataclass(frozen=True)
class Event:
    """One ``[[events]]`` entry (``index``: its place in the file, from 0)."""

    index: int
    at: float | None = None  # s
    when: Condition | None = None
    #: (component, parameter) -> value
    set: dict[tuple[str, str], float | int | bool | str] = field(default_factory=dict)
    #: (component, input) -> value
    override: dict[tuple[str, str], float] = field(default_factory=dict)
    duration: float | None = None  # s, of the override (None: to the end)
    stop: bool = False
    name: str = ""

    @property
    def label(self) -> str:
        return self.name or f"event {self.index + 1}"

    def describe(self) -> str:
        """What the event does, in one line (run.json, summary.md)."""
        parts = [f"{c}.{p} = {_shown(v)}" for (c, p), v in self.set.items()]
        for (c, i), v in self.override.items():
            during = f" for {self.duration:g} s" if self.duration is not None else ""
            parts.append(f"{c}.{i} held at {_shown(v)}{during}")
        if self.stop:
            parts.append("stop")
        return "; ".join(parts)


def _shown(v) -> str:
    return str(v).lower() if isinstance(v, bool) else (f"{v:g}" if isinstance(v, float) else
                                                       str(v))  # fmt: skip


def parse_condition(text: str):
    """``Condition`` of ``"body.z < -5"``, or a message saying what is wrong."""
    from cosim.spec.scenario import parse_signal

    m = _CONDITION.match(text) if isinstance(text, str) else None
    if m is None:
        return "a condition is 'component.variable OP number' (OP: < <= > >= == !=)"
    if re.search(r"[<>=!]\s*$", m.group(1)):  # an operator of two characters too many
        return "a condition is 'component.variable OP number' (OP: < <= > >= == !=)"
    sig = parse_signal(m.group(1))
    if sig is None or not sig[1]:
        return f"{m.group(1)!r} is not 'component.variable'"
    try:
        value = float(m.group(3))
    except ValueError:
        return f"{m.group(3)!r} is not a number"
    if not math.isfinite(value):
        return f"the threshold must be finite, got {m.group(3)}"
    return Condition(sig[0], sig[1], m.group(2), value)


def parse_events(r, names: set[str], start: float, stop: float) -> tuple[Event, ...]:
    """The ``[[events]]`` of a scenario file (``r``: its reader, ``names``: the components)."""
    raw = r.data.get("events", [])
    if not isinstance(raw, list) or not all(isinstance(e, dict) for e in raw):
        raise r.err(("events",), "events must be an array of tables: [[events]] at = ... / "
                    "when = ..., then set, override, duration or stop")  # fmt: skip
    return tuple(parse_event(r, i, e, names, start, stop) for i, e in enumerate(raw))


def watched_signals(events, record) -> tuple:
    """The (component, variable) pairs the events' conditions watch that ``record`` lacks:
    recorded too (the master reads them at each communication point)."""
    return tuple(dict.fromkeys((e.when.component, e.when.variable) for e in events
                               if e.when is not None and (e.when.component, e.when.variable)
                               not in record))  # fmt: skip


def parse_event(r, i: int, e: dict, names: set[str], start: float, stop: float) -> Event:
    """One event from its table ``e`` (as a scenario file's ``[[events]]`` entry: TOML, or
    the SSP annotation read into the same form); ``r`` gives ``err(key, message)`` naming the
    file and line of ``key`` and ``only_keys``."""
    key = ("events", i)
    r.only_keys(e, key, EVENT_KEYS, f" in events[{i}]")
    if ("at" in e) == ("when" in e):
        raise r.err(key, f"events[{i}] needs one of 'at' (a time, s) or 'when' (a condition)")
    at = cond = None
    if "at" in e:
        at = e["at"]
        if isinstance(at, bool) or not isinstance(at, int | float) or not math.isfinite(at):
            raise r.err((*key, "at"), f"events[{i}].at must be a time in s, got {at!r}")
        if not start <= at <= stop:
            raise r.err((*key, "at"), f"events[{i}].at = {at:g} s is outside the run "
                        f"[{start:g}, {stop:g}] s")  # fmt: skip
        at = float(at)
    else:
        cond = parse_condition(e["when"])
        if isinstance(cond, str):
            raise r.err((*key, "when"), f"events[{i}].when {e['when']!r}: {cond}")
        if cond.component not in names:
            raise r.err((*key, "when"), f"events[{i}].when: unknown component "
                        f"{cond.component!r} (components: {', '.join(sorted(names))})")
    sets = _assignments(r, key, e, "set", names, numbers_only=False)
    overrides = _assignments(r, key, e, "override", names, numbers_only=True)
    duration = e.get("duration")
    if duration is not None:
        if not overrides:
            raise r.err((*key, "duration"), f"events[{i}].duration is the length of an "
                        "override: give override = { ... } too")  # fmt: skip
        if (isinstance(duration, bool) or not isinstance(duration, int | float)
                or not (math.isfinite(duration) and duration > 0)):  # fmt: skip
            raise r.err((*key, "duration"), f"events[{i}].duration must be a time > 0 s, "
                        f"got {duration!r}")  # fmt: skip
        duration = float(duration)
    stop_run = e.get("stop", False)
    if not isinstance(stop_run, bool):
        raise r.err((*key, "stop"), f"events[{i}].stop must be true or false, got {stop_run!r}")
    if not sets and not overrides and not stop_run:
        raise r.err(key, f"events[{i}] does nothing: give set, override or stop = true")
    name = e.get("name", "")
    if not isinstance(name, str):
        raise r.err((*key, "name"), f"events[{i}].name must be a string, got {name!r}")
    return Event(i, at, cond, sets, overrides, duration, stop_run, name)


def _assignments(r, key, e, what: str, names: set[str], numbers_only: bool) -> dict:
    from cosim.spec.scenario import parse_signal

    raw = e.get(what, {})
    if not isinstance(raw, dict):
        raise r.err((*key, what), f"events[{key[1]}].{what} must be a table of "
                    "'component.variable' = value")  # fmt: skip
    out = {}
    for target, value in raw.items():
        where = (*key, what, target)
        sig = parse_signal(target)
        if sig is None or not sig[1]:
            raise r.err(where, f"events[{key[1]}].{what}: {target!r} is not "
                        "'component.variable'")  # fmt: skip
        if sig[0] not in names:
            raise r.err(where, f"events[{key[1]}].{what}: unknown component {sig[0]!r} "
                        f"(components: {', '.join(sorted(names))})")  # fmt: skip
        if numbers_only:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise r.err(where, f"events[{key[1]}].override: {target} must be held at a "
                            f"number, got {value!r}")  # fmt: skip
            value = float(value)
        elif not isinstance(value, bool | int | float | str):
            raise r.err(where, f"events[{key[1]}].set: {target} must be a number, a boolean "
                        f"or a string, got {value!r}")  # fmt: skip
        if isinstance(value, float) and not math.isfinite(value):
            raise r.err(where, f"events[{key[1]}].{what}: {target} must be finite")
        out[sig] = value
    return out


#: the component part of a sweep target that is an event's field (``cosim.sweep.spec``)
EVENT_TARGET = "@events"
_EVENT_FIELD = re.compile(r"^events\[(.+?)\]\.(at|set\.(.+))$")


def event_target(events, text: str):
    """``events[I].at`` or ``events[I].set.COMPONENT.PARAMETER`` (``I``: the event's place in
    the file, from 0, or its name) -> ``(index, field)`` with ``field`` ``"at"`` or
    ``("set", component, parameter)``; a message saying what is wrong instead when it names no
    timed event, no event or nothing the event sets; None when ``text`` is no event field."""
    from cosim.spec.scenario import parse_signal

    m = _EVENT_FIELD.match(text)
    if m is None:
        return "an event field is events[I].at or events[I].set.COMPONENT.PARAMETER" \
            if text.startswith("events[") else None  # fmt: skip
    which = m.group(1).strip("'\"")
    index = next((e.index for e in events if e.name and e.name == which), None)
    if index is None and which.isdigit() and int(which) < len(events):
        index = int(which)
    if index is None:
        shown = ", ".join(f"{e.index} ({e.label})" for e in events) or "none"
        return f"events[{which}] is no event of the scenario (its events: {shown})"
    event = events[index]
    if m.group(2) == "at":
        if event.at is None:
            return f"events[{which}] fires on a condition ({event.when}), it has no time 'at'"
        return index, "at"
    sig = parse_signal(m.group(3))
    if sig is None or sig not in event.set:
        sets = ", ".join(f"{c}.{v}" for c, v in event.set) or "nothing"
        return f"events[{which}] sets no {m.group(3)!r} (it sets {sets})"
    return index, ("set", *sig)


def with_event_value(events, index: int, field, value) -> tuple:
    """``events`` with event ``index``'s ``field`` (:func:`event_target`'s) replaced by
    ``value``."""
    import dataclasses

    e = events[index]
    if field == "at":
        e = dataclasses.replace(e, at=float(value))
    else:
        _, comp, name = field
        e = dataclasses.replace(e, set={**e.set, (comp, name): value})
    return (*events[:index], e, *events[index + 1:])
