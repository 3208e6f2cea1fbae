"""Trajectory planning: the paper's smooth family, classical baselines, multi-axis paths."""

from .family import SmoothProfile
from .from_state import (
    FromProfile,
    MultiFromProfile,
    State,
    plan_from,
    plan_from_axes,
    plan_from_motion,
)
from .limits import AsymmetricLimits, Limits
from .profile import DERIVATIVE_NAMES, Profile
from .smooth import plan
from .windows import Windows, optimal_windows

__all__ = [
    "AsymmetricLimits",
    "DERIVATIVE_NAMES",
    "FromProfile",
    "Limits",
    "MultiFromProfile",
    "Profile",
    "SmoothProfile",
    "State",
    "Windows",
    "optimal_windows",
    "plan",
    "plan_from",
    "plan_from_axes",
    "plan_from_motion",
]
