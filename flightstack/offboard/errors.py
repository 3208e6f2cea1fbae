"""How a flight fails: every failure is a :class:`FlightError` naming the phase (``stage``)."""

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


def result_name(exc: BaseException) -> str:
    """MAVSDK's result enum name of an error (its ``.result``), else the exception's type."""
    result = getattr(exc, "result", None)
    name = getattr(result, "name", None)
    return name or type(exc).__name__
