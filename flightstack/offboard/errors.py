"""How a flight fails: every failure is a :class:`FlightError` naming the phase (``stage``);
its subclasses are the ways a flight ends other than a failed step (each with its own exit
code, :mod:`flightstack.exitcodes`)."""

from __future__ import annotations


class FlightError(RuntimeError):
    """A flight step failed; ``stage`` names it."""

    def __init__(self, stage: str, message: str):
        self.stage = stage
        super().__init__(f"{stage}: {message}")


class LinkLost(FlightError):
    """The vehicle stopped answering during the flight."""


class Aborted(FlightError):
    """The operator interrupted the flight (the vehicle was told to land)."""


class YieldedToPX4(FlightError):
    """PX4 left offboard or disarmed on its own (a pilot, a ground station, a failsafe): the
    stream stopped and nothing was commanded over PX4's choice. ``mode`` is PX4's mode then,
    ``t`` the time (s) on the run's clock (None outside a run)."""

    def __init__(self, stage: str, message: str, mode: str = "", t: float | None = None):
        self.mode, self.t = mode, t
        super().__init__(stage, message)


class FenceBreached(FlightError):
    """The vehicle left the geofence around home (the vehicle was told to hold and land)."""


class RefusedInAir(FlightError):
    """A check made in the air refused the next run (the vehicle was told to land)."""


def result_name(exc: BaseException) -> str:
    """MAVSDK's result enum name of an error (its ``.result``), else the exception's type."""
    result = getattr(exc, "result", None)
    name = getattr(result, "name", None)
    return name or type(exc).__name__
