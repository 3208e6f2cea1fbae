"""Smooth-trajectory co-simulation: planner, physics, FMUs, zenoh master.

The public Python API (docs/python.md): ``simulate`` runs a scenario and returns a ``Result``;
``scenario`` builds a ``Scenario`` in code, ``load_scenario`` reads a file or a shipped name;
``export_ssp`` writes a scenario as an SSP archive; ``study`` runs a sweep over a design of
parameters (``SweepResult``: its case table); ``SimulationError`` is what a run that did not
complete raises; the planner is ``cosim.trajectory``. Everything else is internal
(the command line's modules, the run layer, the FMI host) and may change.

The names load on first use, so ``import cosim`` stays cheap.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = [
    "Result",
    "Scenario",
    "ScenarioError",
    "SimulationError",
    "__version__",
    "export_ssp",
    "load_scenario",
    "scenario",
    "shipped_scenarios",
    "simulate",
    "study",
    "SweepResult",
]

_WHERE = {
    "Result": "cosim.api",
    "SimulationError": "cosim.api",
    "simulate": "cosim.api",
    "export_ssp": "cosim.api",
    "study": "cosim.api",
    "SweepResult": "cosim.api",
    "Scenario": "cosim.spec",
    "ScenarioError": "cosim.spec",
    "load_scenario": "cosim.spec",
    "shipped_scenarios": "cosim.spec",
    "scenario": "cosim.spec.build",
}


def __getattr__(name: str):
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'cosim' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
