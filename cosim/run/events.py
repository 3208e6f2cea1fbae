"""Scenario events applied while the run goes (``cosim.spec.events`` says what they are).

The master asks ``EventRunner.boundary(k)`` where its next chunk of steps must end (a time
event, the end of an override, or every point while a condition waits), and calls
``fire(k, row)`` at each communication point ``t_k`` it reaches, with the outputs there:
the events due fire in file order, before the step from ``t_k``:

- ``set``: ``backend.set_parameters(component, {name: value})`` (tunable parameters);
- ``override``: ``backend.set_override(component, input, value)`` — a connected input takes
  the value instead of its connection's (applied where the inputs are gathered: the Python
  loop, the C loop's host callback of that component, the lockstep master), an unconnected
  one is set on the FMU; ``None`` releases it when ``duration`` is over;
- ``stop``: the run ends at ``t_k`` (``Master``: status ``stopped-by-event``).

Each event that fired is kept as ``{"time", "event", "what"}`` (``fired``): run.json's
``events``, summary.md, the plots' markers, ``cosim/<run>/@event``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from cosim.spec import Scenario


@dataclass
class EventRunner:
    sc: Scenario
    columns: list[str]  # the wiring's output columns, "component.variable"
    backend: object
    fired: list[dict] = field(default_factory=list)
    _done: set[int] = field(default_factory=set)
    #: (component, input) -> the step index where its override ends
    _until: dict[tuple[str, str], int] = field(default_factory=dict)

    @property
    def pending(self) -> list:
        """The events still to fire (one timed after a shortened run's stop never does)."""
        stop = self.sc.stop_time + 1e-9 * max(1.0, abs(self.sc.stop_time))
        return [e for e in self.sc.events if e.index not in self._done
                and (e.at is None or e.at <= stop)]

    def _point(self, t: float) -> int:
        """The first communication point at or after ``t`` (within 1e-9 of a step)."""
        sc = self.sc
        k = math.ceil((t - sc.start_time) / sc.step - 1e-9)
        return min(sc.n_steps, max(0, k))

    def boundary(self, k: int) -> int:
        """The next point after ``k`` where the master must stop to look (at most n)."""
        n = self.sc.n_steps
        nxt = n
        for e in self.pending:
            if e.when is not None:
                return min(k + 1, n)  # a condition is checked at every point
            p = self._point(e.at)
            if p > k:
                nxt = min(nxt, p)
        for end in self._until.values():
            if end > k:
                nxt = min(nxt, end)
        return nxt

    def live(self, k: int, op: str, comp: str, name: str, value, duration: float | None) -> str:
        """A live command (``cosim.run.control``) applied at point k, recorded as an event."""
        t = self.sc.point(k)
        if op == "set":
            self.backend.set_parameters(comp, {name: value})
            what = f"{comp}.{name} = {value}"
        else:
            self.backend.set_override(comp, name, float(value))
            if duration is not None:
                self._until[(comp, name)] = self._point(t + duration)
            during = f" for {duration:g} s" if duration is not None else ""
            what = f"{comp}.{name} held at {float(value):g}{during}"
        self.fired.append({"time": t, "event": "cosim ctl", "what": what})
        return what

    def note(self, k: int, what: str) -> None:
        """A live command without a target (pause, resume, stop), recorded."""
        self.fired.append({"time": self.sc.point(k), "event": "cosim ctl", "what": what})

    def fire(self, k: int, row) -> bool:
        """Apply what is due at point k (``row``: the outputs there, ``columns`` order);
        True when an event stops the run."""
        t = self.sc.point(k)
        for key, end in list(self._until.items()):
            if end <= k:  # an override's time is over: the connection again
                del self._until[key]
                self.backend.set_override(*key, None)
                self.fired.append({"time": t, "event": "override ended",
                                   "what": f"{key[0]}.{key[1]} from its connection again"})
        stop = False
        for e in self.pending:
            if e.at is not None:
                due = self._point(e.at) <= k
            else:
                c = e.when
                x = float(row[self.columns.index(f"{c.component}.{c.variable}")])
                due = c.holds(x)
            if not due:
                continue
            self._done.add(e.index)
            for (comp, name), value in e.set.items():
                self.backend.set_parameters(comp, {name: value})
            for (comp, name), value in e.override.items():
                self.backend.set_override(comp, name, value)
                if e.duration is not None:
                    self._until[(comp, name)] = self._point(t + e.duration)
            what = e.describe()
            if e.when is not None:
                what = f"{e.when} held; {what}"
            self.fired.append({"time": t, "event": e.label, "what": what})
            stop = stop or e.stop
        return stop


def check_distributed(sc: Scenario, wiring) -> None:
    """``ValueError`` in one line for events a distributed run cannot apply yet: setting a
    parameter or holding an unconnected input needs a call into the node's FMU (the
    lockstep messages carry inputs only); connected overrides and stops work."""
    for e in sc.events:
        unconnected = [f"{c}.{n}" for c, n in e.override
                       if n not in wiring.inputs[wiring.names.index(c)]]  # fmt: skip
        if e.set or unconnected:
            what = ", ".join([f"{c}.{p}" for c, p in e.set] + unconnected)
            raise ValueError(f"{sc.where(('events', e.index))}: {e.label} sets {what}: a "
                             "distributed run applies only overrides of connected inputs and "
                             "stops (run it locally)")  # fmt: skip
