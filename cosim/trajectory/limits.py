"""Limits on the derivatives of a 1-D motion, and the validation of scalar inputs.

"Unbounded" is ``math.inf`` in every Python API (``None`` accepted as its alias), plan files
and command lines (``inf``); only FMU parameters, which cannot portably hold inf, keep 0 =
unbounded (docs/planner.md, "Unbounded").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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


def check_limit(name: str, value) -> float:
    """A limit as float: a number > 0, ``math.inf`` (or its alias ``None``) = unbounded.

    Raises ``ValueError`` naming the parameter for anything else (NaN, 0, negative, text).
    """
    if value is None:
        return math.inf
    try:
        v = math.nan if isinstance(value, bool) else float(value)  # True is not a limit
    except (TypeError, ValueError):
        v = math.nan
    if not v > 0.0:  # also NaN
        raise ValueError(f"{name} must be a number > 0 (inf = unbounded), got {value!r}")
    return v


@dataclass(frozen=True)
class Limits:
    """Bounds on |derivative| of the motion; ``math.inf`` = unbounded (the default).

    ``None`` is accepted as an alias of ``math.inf`` and stored as ``math.inf``: every field
    reads as a float. Units are those of the axis per power of seconds: for metres, velocity
    m/s, acceleration m/s², jerk m/s³, snap m/s⁴, crackle m/s⁵, pop m/s⁶ (for yaw, rad/s^k).
    """

    velocity: float = math.inf
    acceleration: float = math.inf
    jerk: float = math.inf
    snap: float = math.inf
    crackle: float = math.inf
    pop: float = math.inf

    def __post_init__(self):
        for name in LIMIT_NAMES:
            object.__setattr__(self, name, check_limit(name, getattr(self, name)))

    def as_dict(self) -> dict[str, float]:
        """``{name: limit}`` for velocity .. pop (``inf`` where unbounded)."""
        return {name: getattr(self, name) for name in LIMIT_NAMES}

    def bound(self, name: str) -> float:
        """The limit ``name`` as a number (``inf`` when unbounded)."""
        if name not in LIMIT_NAMES:
            raise ValueError(f"name must be one of {', '.join(LIMIT_NAMES)}, got {name!r}")
        return getattr(self, name)

    def bounded(self, name: str) -> bool:
        """True when the limit ``name`` is finite."""
        return math.isfinite(self.bound(name))

    def finite(self) -> dict[str, float]:
        """Only the finite limits, ``{name: limit}``."""
        return {k: v for k, v in self.as_dict().items() if math.isfinite(v)}

    def scaled(self, factor: float) -> Limits:
        """Every limit multiplied by ``factor`` > 0 (e.g. to plan a unit path parameter)."""
        factor = check_positive("factor", factor)
        return Limits(**{k: v * factor for k, v in self.as_dict().items()})

    def along(self, direction: float) -> Limits:
        """The symmetric limits of a rest-to-rest move in the sign of ``direction`` (these)."""
        return self


@dataclass(frozen=True)
class AsymmetricLimits(Limits):
    """Limits whose velocity and acceleration bounds depend on the sign (e.g. a descent slower
    than a climb), in the manner of Ruckig's ``min_velocity`` / ``min_acceleration``.

    ``velocity`` and ``acceleration`` are the upper bounds (> 0), ``min_velocity`` and
    ``min_acceleration`` the lower ones (< 0; ``-math.inf`` = unbounded; ``None`` = the
    negative of the upper bound); jerk .. pop bound |derivative| as in :class:`Limits`.
    """

    min_velocity: float | None = None
    min_acceleration: float | None = None

    def __post_init__(self):
        super().__post_init__()
        for name, upper in (("velocity", self.velocity), ("acceleration", self.acceleration)):
            key = f"min_{name}"
            value = getattr(self, key)
            if value is None:
                lower = -upper
            else:
                try:
                    lower = -check_limit(key, -float(value))
                except (TypeError, ValueError):
                    raise ValueError(
                        f"{key} must be a number < 0 (-inf = unbounded), got {value!r}"
                    ) from None
            object.__setattr__(self, key, lower)

    def along(self, direction: float) -> Limits:
        """The symmetric :class:`Limits` that keep a rest-to-rest move in the sign of
        ``direction`` within these bounds.

        The family's velocity keeps the sign of the displacement, so only the bound on that
        side applies; its acceleration takes both signs with equal peaks (it accelerates and
        brakes alike: the profile is symmetric in time), so the tighter acceleration bound
        applies. Jerk .. pop are symmetric already.
        """
        sign = check_nonzero("direction", direction)
        values = Limits.as_dict(self)
        values["velocity"] = self.velocity if sign > 0 else -self.min_velocity
        values["acceleration"] = min(self.acceleration, -self.min_acceleration)
        return Limits(**values)

    def scaled(self, factor: float) -> AsymmetricLimits:
        """Every bound (both sides) multiplied by ``factor`` > 0."""
        factor = check_positive("factor", factor)
        values = {k: v * factor for k, v in Limits.as_dict(self).items()}
        return AsymmetricLimits(
            **values,
            min_velocity=self.min_velocity * factor,
            min_acceleration=self.min_acceleration * factor,
        )
