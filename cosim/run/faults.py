"""How a run can end, and the exit code of each ending (the same locally, distributed and
under compose).

=====  ===============================================================================
code   meaning
=====  ===============================================================================
0      the run completed, or a model ended it (status ``fmu-terminated``: FMI's
       terminateSimulation; the rows until then written)
1      a component failed during the run: its own error (an FMU error in a step), or the
       node process hosting it died (its liveliness token went while the bus stayed up;
       the line names the node's host and pid); partial results written
2      invalid input: a command-line flag or the scenario (``file:line``); nothing run
3      a component stalled: no answer from its step within ``--step-timeout`` while the
       bus answers (the line says whether its node still answers a hello: stalled inside
       its step, or not: frozen, or its host cut off); partial results written
4      a component could not be started: its FMU file is unreadable or not an FMI 2.0
       co-simulation FMU, the model rejected a parameter (``file:line`` of the parameter),
       or a node did not come up; nothing run
5      the zenoh bus could not be joined (an endpoint in use or unreachable, naming the
       endpoint and where it was set)
6      the results could not be written (disk full, an I/O error, a read-only folder),
       naming the file and the OS error; the rows written until then stay readable
7      the zenoh bus was lost during the run: the router closed the session (killed, its
       link closed) or does not answer (frozen, or this host cut off from it), naming the
       router's endpoint; the master writes the partial results, a node stops
8      (``cosim node`` only) the master went away (its liveliness token went while the
       router answers) or is unreachable (nothing from it for ``--master-timeout`` s while
       the router answers)
130    interrupted (SIGINT, Ctrl-C); partial results written once stepping had begun
143    terminated (SIGTERM); partial results written once stepping had begun
=====  ===============================================================================
"""

from __future__ import annotations

import signal
import threading
from enum import IntEnum


class ExitCode(IntEnum):
    OK = 0
    FAILED = 1
    USAGE = 2
    STALLED = 3
    STARTUP = 4
    BUS = 5
    WRITE = 6
    BUS_LOST = 7
    MASTER_LOST = 8
    INTERRUPTED = 130
    TERMINATED = 143


#: a run record's status -> the exit code of ``cosim run``
STATUS_EXIT = {
    "ok": ExitCode.OK,
    "fmu-terminated": ExitCode.OK,  # a model ended the simulation (FMI terminateSimulation)
    "stopped-by-event": ExitCode.OK,  # a scenario event said stop (cosim.spec.events)
    "failed": ExitCode.FAILED,
    "stalled": ExitCode.STALLED,
    "interrupted": ExitCode.INTERRUPTED,
    "terminated": ExitCode.TERMINATED,
    "write-failed": ExitCode.WRITE,
    "bus-lost": ExitCode.BUS_LOST,
}


class ComponentFailure(RuntimeError):
    """A component failed while the run stepped; ``status`` is ``failed`` or ``stalled``."""

    def __init__(self, component: str, reason: str, status: str = "failed"):
        self.component, self.reason, self.status = component, reason, status
        super().__init__(component, reason)

    def __str__(self) -> str:
        return f"component {self.component!r}: {self.reason}"


class BusLost(ComponentFailure):
    """The zenoh bus went away or froze while the run stepped (status ``bus-lost``, exit 7):
    not the fault of a component, so it names the router's endpoint instead of one."""

    def __init__(self, reason: str):
        super().__init__("bus", reason, "bus-lost")

    def __str__(self) -> str:
        return f"the zenoh bus: {self.reason}"


class ComponentTerminated(ComponentFailure):
    """A model ended the simulation (FMI 2.0 Discard + fmi2Terminated, FMI 3.0 and model
    exchange ``terminateSimulation``) at ``time``: the run ends there, exit code 0."""

    def __init__(self, component: str, time: float):
        super().__init__(component, f"terminated by {component} at t = {time:.6g} s",
                         "fmu-terminated")  # fmt: skip
        self.time = time

    def __str__(self) -> str:
        return self.reason


class StartupFailure(RuntimeError):
    """A component could not be started (nothing was stepped); ``where`` is ``file:line``."""

    def __init__(self, component: str, reason: str, where: str = "", parameter: str | None = None):
        self.component, self.reason, self.where = component, reason, where
        self.parameter = parameter  # the scenario parameter the model rejected, if known
        super().__init__(component, reason)

    def __str__(self) -> str:
        at = f" ({self.where})" if self.where else ""
        return f"component {self.component!r}{at}: {self.reason}"


def signal_name(signum: int) -> str:
    return signal.Signals(signum).name


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM before the stepping began (nothing to keep)."""

    def __init__(self, signum: int = signal.SIGINT):
        self.signum = signum
        super().__init__(signum)

    @property
    def status(self) -> str:
        return "terminated" if self.signum == signal.SIGTERM else "interrupted"

    def __str__(self) -> str:
        return f"{self.status} ({signal_name(self.signum)})"


class StopRequest:
    """Asks a running master to stop after the current step; remembers the signal."""

    def __init__(self):
        self._event = threading.Event()
        self.signum: int | None = None

    def set(self, signum: int = signal.SIGINT) -> None:
        self.signum = signum
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()

    @property
    def status(self) -> str:
        return "terminated" if self.signum == signal.SIGTERM else "interrupted"

    def describe(self) -> str:
        return f"{self.status} ({signal_name(self.signum or signal.SIGINT)})"
