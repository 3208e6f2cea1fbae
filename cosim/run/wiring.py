"""The wiring of a scenario as index tables: who feeds which input, which column is which.

Derived from the scenario alone, so the master, the nodes and any backend agree on the order
of every input, output and result column.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass, field

from cosim.spec import Scenario, stepping_order


@dataclass
class Wiring:
    """Index tables shared by the master and the nodes (derived from the scenario only)."""

    names: list[str]
    levels: list[list[int]]  # component indices per stepping level
    inputs: list[list[str]]  # input names per component
    outputs: list[list[str]]  # exported output names per component
    #: per component, per input: (source component index, output index, delayed): delayed
    #: when the input reads its source at the last communication point (a ``~>`` connection,
    #: or one of a Gauss-Seidel cycle the stepping order breaks: ``lagged``)
    sources: list[list[tuple[int, int, bool]]]
    columns: list[str] = field(default_factory=list)  # "component.output", component order
    offsets: list[int] = field(default_factory=list)  # first column of each component
    #: per component, per input: (factor, offset) of a linear transformation, or None (the
    #: output's value itself)
    transforms: list[list[tuple[float, float] | None]] = field(default_factory=list)
    #: (component index, input position) of the direct connections the Gauss-Seidel order
    #: reads from the last communication point (``cosim.spec.stepping_order``)
    lagged: list[tuple[int, int]] = field(default_factory=list)

    @classmethod
    def from_scenario(cls, sc: Scenario) -> Wiring:
        names = [c.name for c in sc.components]
        index = {n: i for i, n in enumerate(names)}
        outputs = [sc.exported_outputs(n) for n in names]
        order, lagged_at = stepping_order(sc)
        lag = {id(sc.connections[i]) for i in lagged_at}
        inputs, sources, transforms, lagged = [], [], [], []
        for i, n in enumerate(names):
            conns = sc.inputs_of(n)
            inputs.append([c.input for c in conns])
            transforms.append([(c.factor, c.offset) if c.transformed else None for c in conns])
            sources.append(
                [(index[c.source], outputs[index[c.source]].index(c.output),
                  c.delayed or id(c) in lag) for c in conns]
            )  # fmt: skip
            lagged.extend((i, p) for p, c in enumerate(conns) if id(c) in lag)
        levels = [[index[n] for n in level] for level in order]
        columns, offsets = [], []
        for n, outs in zip(names, outputs, strict=True):
            offsets.append(len(columns))
            columns.extend(f"{n}.{o}" for o in outs)
        return cls(names, levels, inputs, outputs, sources, columns, offsets, transforms, lagged)

    def level_of(self, i: int) -> int:
        """The stepping level of component ``i``."""
        return next(li for li, lv in enumerate(self.levels) if i in lv)


def input_columns(w: Wiring, i: int, jacobi: bool) -> list[int]:
    """Where each input of component ``i`` comes from, as indices into ``prev + nxt`` (the
    outputs at t_k, then those at t_k+1): Jacobi and delayed inputs read t_k, Gauss-Seidel
    direct inputs the values already computed for t_k+1 (``len(w.columns)`` + column)."""
    ncol = len(w.columns)
    return [
        w.offsets[j] + m + (0 if (jacobi or delayed) else ncol) for j, m, delayed in w.sources[i]
    ]


def transformed(w: Wiring, i: int, values: list[float]) -> list[float]:
    """Component ``i``'s input values with the connections' linear transformations applied
    (``factor * value + offset``, the arithmetic of ``gatherer`` and of the native loop)."""
    lin = w.transforms[i] if w.transforms else []
    if not any(t is not None for t in lin):
        return values
    return [x if t is None else x * t[0] + t[1] for x, t in zip(values, lin, strict=True)]


def gatherer(w: Wiring, i: int, jacobi: bool):
    """A function mapping the flat output list(s) to component ``i``'s inputs.

    Jacobi: indices into the outputs at t_k. Gauss-Seidel: into ``prev + nxt`` (delayed
    inputs from t_k, direct inputs from the values already computed for t_k+1). An input with
    a linear transformation gets ``factor * output + offset`` (the native loop computes the
    same product and sum in C).
    """
    idx = input_columns(w, i, jacobi)
    if not idx:
        return lambda src: ()
    lin = w.transforms[i] if w.transforms else []
    if any(t is not None for t in lin):  # input = factor * output + offset
        pairs = list(zip(idx, lin, strict=True))
        return lambda src: tuple(src[c] if t is None else src[c] * t[0] + t[1] for c, t in pairs)
    if len(idx) == 1:
        only = idx[0]
        return lambda src: (src[only],)
    return operator.itemgetter(*idx)
