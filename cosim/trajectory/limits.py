"""Limits on the derivatives of a 1-D motion, and the validation of scalar inputs."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

#: the limit fields, lowest derivative first
LIMIT_NAMES = ("velocity", "acceleration", "jerk", "snap", "crackle", "pop")


def check_positive(name: str, value, *, allow_none: bool = False) -> float | None:
    """Return ``value`` as float if it is a finite number > 0, else raise ``ValueError``."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}") from None
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return value


def check_nonzero(name: str, value) -> float:
    """Return ``value`` as float if it is finite and not zero, else raise ``ValueError``."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite non-zero number, got {value!r}") from None
    if not math.isfinite(value) or value == 0.0:
        raise ValueError(f"{name} must be a finite non-zero number, got {value!r}")
    return value


@dataclass(frozen=True)
class Limits:
    """Bounds on |derivative| of the motion; ``None`` = unbounded.

    Units are those of the axis per power of seconds: for metres, velocity m/s, acceleration
    m/s², jerk m/s³, snap m/s⁴, crackle m/s⁵, pop m/s⁶ (for yaw, rad/s^k).
    """

    velocity: float | None = None
    acceleration: float | None = None
    jerk: float | None = None
    snap: float | None = None
    crackle: float | None = None
    pop: float | None = None

    def __post_init__(self):
        for f in fields(self):
            value = check_positive(f.name, getattr(self, f.name), allow_none=True)
            object.__setattr__(self, f.name, value)

    def as_dict(self) -> dict[str, float | None]:
        return {name: getattr(self, name) for name in LIMIT_NAMES}

    def bound(self, name: str) -> float:
        """The limit as a number, ``inf`` when unbounded."""
        value = getattr(self, name)
        return math.inf if value is None else value

    def scaled(self, factor: float) -> Limits:
        """Every limit multiplied by ``factor`` (e.g. to plan a unit path parameter)."""
        return Limits(**{k: (None if v is None else v * factor) for k, v in self.as_dict().items()})
