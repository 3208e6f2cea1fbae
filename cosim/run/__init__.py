"""Running a scenario: wiring, the master loop and its backends, nodes, process spawning, and
the session that sets a run up once (see ``cosim.run.session``)."""

from cosim.run.backend import Backend, LocalBackend, SteppedBackend
from cosim.run.faults import (
    ComponentFailure,
    ExitCode,
    Interrupted,
    StartupFailure,
    StopRequest,
)
from cosim.run.master import Master, make_run_id
from cosim.run.native import NativeBackend
from cosim.run.session import RunSession, run_distributed, run_local
from cosim.run.wiring import Wiring

__all__ = [
    "Backend",
    "ComponentFailure",
    "ExitCode",
    "Interrupted",
    "LocalBackend",
    "Master",
    "NativeBackend",
    "RunSession",
    "StartupFailure",
    "SteppedBackend",
    "StopRequest",
    "Wiring",
    "make_run_id",
    "run_distributed",
    "run_local",
]
