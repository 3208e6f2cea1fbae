"""Trajectory planning: the paper's smooth family, classical baselines, multi-axis paths."""

from .family import SmoothProfile
from .limits import AsymmetricLimits, Limits
from .profile import DERIVATIVE_NAMES, Profile
from .smooth import plan
from .windows import Windows, optimal_windows

__all__ = [
    "AsymmetricLimits",
    "DERIVATIVE_NAMES",
    "Limits",
    "Profile",
    "SmoothProfile",
    "Windows",
    "optimal_windows",
    "plan",
]
