"""String signals: connections from a String output to a String input, recorded Strings.

They travel beside the numbers (``Scenario.string_connections`` and ``string_record``, split
off by ``cosim.fmi.variables.resolve_units``): the numeric wiring, the C loop's value arrays,
the results' float64 rows and the bus never carry text. The same rules as the numbers:

- in Initialization Mode every String input is set from its source's initial output, in the
  order of the direct connections (``backend._init_order``; Strings are not iterated);
- a step from ``t_k``: a String input reads its source's value at ``t_k`` (Jacobi, a ``~>``
  connection, or a source that does not step before its target), or at ``t_k+1`` when the
  source steps in an earlier Gauss-Seidel level than its target (then already stepped);
- a recorded String keeps its value at ``t_0`` and every change after a step, as
  ``(row, value)``: ``strings.csv`` in the run folder (time, signal, value), the Python
  result's ``result["c.v"]`` (one value per row);
- published (a run with a bus) on ``cosim/<run>/<component>/@text/<signal>`` when changed:
  the time as ``<d``, then the text in UTF-8 (``Master._publish_strings``).

``StringChannel`` holds the values and is called around each component's step by both local
backends (the Python loop in ``LocalBackend.step_level``, the C loop through the host
callback of every component it touches: ``cosim.run.native``), so both give the same rows.
A distributed run refuses Strings in one line (``check_distributed``): the lockstep messages
carry float64 only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from cosim.spec import Scenario


@dataclass
class _Link:
    source: int  # component index
    output: str
    target: int
    input: str
    fresh: bool  # reads t_k+1 (its source steps in an earlier Gauss-Seidel level)


@dataclass
class StringChannel:
    """The String values of one run: ``before(i, t)`` sets component i's String inputs for
    the step from ``t`` (= ``t_k``), ``after(i, t)`` reads its String outputs after it (the
    values at ``t_k+1``); ``changes`` holds every recorded String's ``(row, value)``, in
    order. ``t0``, ``h``: the scenario's start time and step (``k`` from ``t``)."""

    t0: float
    h: float
    links: list[_Link]
    #: per component index: its String outputs that are connected or recorded
    sources: dict[int, list[str]]
    #: recorded (component index, variable) -> the signal's name "component.variable"
    recorded: dict[tuple[int, str], str]
    components: list = field(default_factory=list)  # FmuInstance per component index
    k: int = -1  # the step whose values ``nxt`` collects
    prev: dict[tuple[int, str], str] = field(default_factory=dict)  # values at t_k
    nxt: dict[tuple[int, str], str] = field(default_factory=dict)  # at t_k+1, so far
    last_set: dict[tuple[int, str], str] = field(default_factory=dict)
    changes: dict[str, list[tuple[int, str]]] = field(default_factory=dict)

    @classmethod
    def for_scenario(cls, sc: Scenario, levels: list[list[int]]) -> StringChannel | None:
        """The channel of ``sc`` (its ``string_connections`` and ``string_record``), None
        when it has neither; ``levels``: the stepping levels (``Wiring.levels``)."""
        if not sc.string_connections and not sc.string_record:
            return None
        index = {c.name: i for i, c in enumerate(sc.components)}
        level = {i: li for li, lv in enumerate(levels) for i in lv}
        links = [_Link(index[c.source], c.output, index[c.target], c.input,
                       not c.delayed and len(levels) > 1
                       and level[index[c.source]] < level[index[c.target]])
                 for c in sc.string_connections]  # fmt: skip
        sources: dict[int, list[str]] = {}
        for link in links:
            sources.setdefault(link.source, []).append(link.output)
        recorded = {(index[c], v): f"{c}.{v}" for c, v in sc.string_record}
        for i, v in recorded:
            sources.setdefault(i, []).append(v)
        sources = {i: list(dict.fromkeys(vs)) for i, vs in sources.items()}
        return cls(sc.start_time, sc.step, links, sources, recorded,
                   changes={n: [] for n in recorded.values()})

    @property
    def touched(self) -> set[int]:
        """The components whose steps this channel must surround."""
        return {x for link in self.links for x in (link.source, link.target)} | set(self.sources)

    def initialise(self, components: list, order: list[int]) -> None:
        """In Initialization Mode: each String input from its source's initial output, in
        ``order`` (sources before targets where the direct connections allow)."""
        self.components = components
        into: dict[int, list[_Link]] = {}
        for link in self.links:
            into.setdefault(link.target, []).append(link)
        for i in order:
            for link in into.get(i, ()):
                value = components[link.source].get_strings([link.output])[0]
                components[i].set_strings([link.input], [value])
                self.last_set[(i, link.input)] = value

    def start(self) -> None:
        """After Initialization Mode: the values at ``t_0`` (row 0 of the records)."""
        for i, names in self.sources.items():
            for name, value in zip(names, self.components[i].get_strings(names), strict=True):
                self.prev[(i, name)] = value
                if (i, name) in self.recorded:
                    self.changes[self.recorded[(i, name)]].append((0, value))
        self.k = 0

    def _turn(self, k: int) -> None:
        if k != self.k:  # a new step: the values of the one before are t_k's now
            self.prev.update(self.nxt)
            self.nxt = {}
            self.k = k

    def _step(self, t: float) -> int:
        return int(round((t - self.t0) / self.h))  # t_k = t0 + k h, computed so

    def before(self, i: int, t: float) -> None:
        """Set component i's String inputs for the step from t (from t_k, or t_k+1 when
        fresh)."""
        self._turn(self._step(t))
        comp = self.components[i]
        for link in self.links:
            if link.target != i:
                continue
            key = (link.source, link.output)
            value = self.nxt.get(key, self.prev[key]) if link.fresh else self.prev[key]
            if self.last_set.get((i, link.input)) != value:
                comp.set_strings([link.input], [value])
                self.last_set[(i, link.input)] = value

    def after(self, i: int, t: float) -> None:
        """Read component i's String outputs after the step from t (their values at t_k+1; a
        recorded one that changed is kept for row k + 1)."""
        k = self._step(t)
        self._turn(k)
        names = self.sources.get(i)
        if not names:
            return
        for name, value in zip(names, self.components[i].get_strings(names), strict=True):
            self.nxt[(i, name)] = value
            signal = self.recorded.get((i, name))
            if signal is not None and self.changes[signal][-1][1] != value:
                self.changes[signal].append((k + 1, value))

    def current(self) -> dict[tuple[int, str], str]:
        """Every String source's latest value: (component index, variable) -> text."""
        return {**self.prev, **self.nxt}

    def table(self, last_row: int) -> dict[str, list[tuple[int, str]]]:
        """The recorded changes up to row ``last_row`` (a run that ended early keeps only the
        rows it completed)."""
        return {n: [(r, v) for r, v in ch if r <= last_row] for n, ch in self.changes.items()}


def check_distributed(sc: Scenario) -> None:
    """``ValueError`` in one line for a distributed run with String signals."""
    if sc.string_connections or sc.string_record:
        what = [str(c) for c in sc.string_connections] + [f"{c}.{v}" for c, v in
                                                          sc.string_record]  # fmt: skip
        raise ValueError(f"String signals ({', '.join(what[:4])}{' ...' if len(what) > 4 else ''}"
                         ") run in one process (the Python or native backend): the lockstep "
                         "messages between nodes carry numbers only")  # fmt: skip
