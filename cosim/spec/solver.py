"""How the host integrates a model-exchange FMU between communication points: the
``[components.<name>.solver]`` table of a scenario, ``--solver`` of ``cosim run model.fmu``.

    [components.ball]
    fmu = "BouncingBall.fmu"
    interface = "me"
    solver = { name = "cvode", rtol = 1e-6, atol = 1e-8 }
    # or: solver = { name = "euler", substeps = 10 }       # fixed step h / substeps
    # or: solver = { name = "rk4", substeps = 4, locate_events = false }

Every key has a stated default (``SolverSpec``); a key of another solver (``substeps`` on
``cvode``) is refused, so a table says what it does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

SOLVERS = ("cvode", "euler", "rk4")
#: the keys each solver reads
SOLVER_KEYS = {
    "cvode": ("name", "rtol", "atol", "max_step", "max_events", "max_iterations"),
    "euler": ("name", "substeps", "locate_events", "event_tolerance", "max_events",
              "max_iterations"),
    "rk4": ("name", "substeps", "locate_events", "event_tolerance", "max_events",
            "max_iterations"),
}  # fmt: skip


@dataclass(frozen=True)
class SolverSpec:
    """A model-exchange solver and its settings (defaults stated per field)."""

    #: ``cvode`` (SUNDIALS CVODE, BDF with Newton iteration and a dense linear solver, FMPy's
    #: build of it), ``euler`` (explicit, fixed step) or ``rk4`` (classical Runge-Kutta,
    #: fixed step)
    name: str = "cvode"
    #: CVODE's relative tolerance (1e-6)
    rtol: float = 1e-6
    #: CVODE's absolute tolerance of every state, in the state's unit (None: rtol times the
    #: state's nominal value, as fmusim and FMPy)
    atol: float | None = None
    #: CVODE's largest internal step, s (None: the communication step)
    max_step: float | None = None
    #: fixed-step solvers: steps per communication step (1: one step of h, as fmusim's Euler)
    substeps: int = 1
    #: fixed-step solvers: locate a state event by bisection of the step (True), or take it
    #: at the end of the step in which an indicator changed sign (False, as fmusim)
    locate_events: bool = True
    #: fixed-step solvers: a located state event's time is within this of the crossing, s
    event_tolerance: float = 1e-10
    #: more events than this in one communication step is chattering: the run fails
    max_events: int = 1000
    #: more event iterations (newDiscreteStates) than this at one event time: failure
    max_iterations: int = 100

    @property
    def fixed_step(self) -> bool:
        return self.name != "cvode"

    @classmethod
    def from_table(cls, table: dict, default: str = "cvode") -> SolverSpec:
        """A spec from a TOML table; ``SolverError(key, message)`` naming the key and its
        accepted range."""
        if not isinstance(table, dict):
            raise SolverError(None, f"solver must be a table like {{ name = \"cvode\" }}, got "
                              f"{table!r}")  # fmt: skip
        name = table.get("name", default)
        if name not in SOLVERS:
            raise SolverError("name", f"solver.name must be one of {SOLVERS}, got {name!r}")
        for key in table:
            if key not in SOLVER_KEYS[name]:
                known = {f.name for f in fields(cls)}
                why = f"is not a setting of {name}" if key in known else "is unknown"
                raise SolverError(key, f"solver key {key!r} {why} (accepted for {name}: "
                                  f"{', '.join(SOLVER_KEYS[name])})")  # fmt: skip
        values = {}
        for key, value in table.items():
            if key == "name":
                continue
            values[key] = _checked(key, value)
        return cls(name=name, **values)


class SolverError(ValueError):
    """A bad solver setting; ``key`` names it (None: the table itself)."""

    def __init__(self, key: str | None, message: str):
        self.key = key
        super().__init__(message)


def _checked(key: str, value):
    if key == "locate_events":
        if not isinstance(value, bool):
            raise SolverError(key, f"solver.{key} must be true or false, got {value!r}")
        return value
    if key in ("substeps", "max_events", "max_iterations"):
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 10**9:
            raise SolverError(key, f"solver.{key} must be an integer in [1, 1e9], got {value!r}")
        return value
    ok = not isinstance(value, bool) and isinstance(value, int | float)
    if not ok or not (math.isfinite(value) and value > 0):
        raise SolverError(key, f"solver.{key} must be a finite number > 0, got {value!r}")
    if key == "rtol" and value >= 1:
        raise SolverError(key, f"solver.rtol must be in (0, 1), got {value!r}")
    return float(value)
