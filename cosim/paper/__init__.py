"""``cosim paper``: the paper's figures and tables regenerated beside its own numbers, and its
claims checked (see ``docs/paper.md``).

One module per part of the report, in the paper's order (``SECTIONS``). Each defines
``TITLE``, ``NEEDS`` (the sections whose data it uses), optionally ``cases(ctx)`` (the crane
runs it needs) and ``jobs(ctx)`` (a runner and other cases for the sweep layer, e.g. the
disturbance flights), ``compute(ctx)`` (its data) and ``render(ctx, data)`` (its blocks, figures and
CSV files). :func:`cosim.paper.report.build` runs them.
"""

from __future__ import annotations

#: section name -> module (in report order)
SECTIONS = {
    "figure2": "cosim.paper.figure2",
    "algorithm": "cosim.paper.algorithm",
    "motor": "cosim.paper.motor",
    "cube": "cosim.paper.cube",
    "figure6": "cosim.paper.figure6",
    "figure7": "cosim.paper.figure7",
    "table1": "cosim.paper.table1",
    "table1_setup": "cosim.paper.table1_setup",
    "durations": "cosim.paper.durations",
    "shaping": "cosim.paper.shaping",
    "fmu": "cosim.paper.fmu",
    "disturbances": "cosim.paper.disturbances",
    "px4": "cosim.paper.px4",
    "claims": "cosim.paper.claims",
}
