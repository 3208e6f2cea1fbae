"""Validation helpers shared by the parameter dataclasses of :mod:`cosim.models`.

Every check raises ``ValueError`` naming the field and the accepted range.
"""

from __future__ import annotations

import math


def finite(name: str, value: float) -> float:
    """``value`` as a float; it must be a finite number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return v


def positive(name: str, value: float) -> float:
    """A finite number > 0."""
    v = finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def non_negative(name: str, value: float) -> float:
    """A finite number >= 0."""
    v = finite(name, value)
    if v < 0.0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


def in_range(name: str, value: float, lo: float, hi: float) -> float:
    """A finite number in the closed interval ``[lo, hi]``."""
    v = finite(name, value)
    if not lo <= v <= hi:
        raise ValueError(f"{name} must be in [{lo}, {hi}], got {value!r}")
    return v


def step_size(dt: float) -> float:
    """A communication step: finite and > 0."""
    return positive("dt", dt)
