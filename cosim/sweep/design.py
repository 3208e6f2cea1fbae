"""Designs: the cases of a sweep, as one tuple of parameter values each (case id = position).

- ``grid``: the full product of the parameters' values (the first parameter varies slowest);
- ``random``: ``samples`` independent uniform draws (``numpy.random.default_rng(seed)``);
- ``lhs``: a Latin hypercube of ``samples`` points (``scipy.stats.qmc.LatinHypercube``);
- ``sobol``: the Saltelli design of Sobol' sensitivity indices from a scrambled Sobol' sequence
  (``scipy.stats.qmc.Sobol`` in 2 d dimensions): matrices A and B of ``samples`` points each,
  then for every parameter i the matrix AB_i (A with column i from B); cases in the order
  A, B, AB_0, ..., AB_{d-1}, i.e. ``samples · (d + 2)`` cases. ``scipy.stats.sobol_indices``
  turns their metrics into first-order and total indices (``cosim.sweep.report``).

A unit coordinate u in [0, 1) becomes a value by :meth:`Parameter.from_unit` (uniform or
log-uniform ranges, equally likely integers of a range, equally likely listed values). The
design depends only on the spec (and its seed), so ``--resume`` rebuilds the same cases.
"""

from __future__ import annotations

import hashlib
import itertools
import json

import numpy as np

from cosim.sweep.spec import SweepSpec, n_cases


def unit_points(spec: SweepSpec) -> np.ndarray:
    """The design's points in the unit cube, (cases, parameters); not for grids."""
    d, n = len(spec.parameters), spec.samples
    if spec.method == "random":
        return np.random.default_rng(spec.seed).random((n, d))
    from scipy.stats import qmc

    if spec.method == "lhs":
        return qmc.LatinHypercube(d=d, rng=np.random.default_rng(spec.seed)).random(n)
    if spec.method == "sobol":
        ab = qmc.Sobol(d=2 * d, scramble=True, rng=np.random.default_rng(spec.seed)).random(n)
        a, b = ab[:, :d], ab[:, d:]
        blocks = [a, b]
        for i in range(d):
            m = a.copy()
            m[:, i] = b[:, i]
            blocks.append(m)
        return np.vstack(blocks)
    raise ValueError(f"no unit points for method {spec.method!r}")


def cases(spec: SweepSpec) -> list[tuple]:
    """Every case's parameter values, in case-id order."""
    if spec.method == "grid":
        out = list(itertools.product(*(p.grid() for p in spec.parameters)))
    else:
        pts = unit_points(spec)
        out = [tuple(p.from_unit(float(u)) for p, u in zip(spec.parameters, row, strict=True))
               for row in pts]  # fmt: skip
    assert len(out) == n_cases(spec)
    return out


def design_hash(spec: SweepSpec, values: list[tuple]) -> str:
    """A digest of the cases (a resumed sweep must have the same)."""
    h = hashlib.sha256()
    h.update(json.dumps([p.name for p in spec.parameters]).encode())
    h.update(json.dumps(values, default=repr).encode())
    return h.hexdigest()[:16]
