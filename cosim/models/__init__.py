"""Physics of the system, written once: BLDC motor, multirotor body, mixer, flatness inverse
dynamics, geometric controller, 3D overhead crane. See ``docs/physics.md``."""

from .bldc import (
    BldcMotor,
    BldcParams,
    settling_time,
    stationary_omega,
    stationary_voltage,
)
from .controller import ControllerParams, GeometricController
from .crane import Crane, CraneMetrics, CraneParams, crane_metrics, simulate_feedforward
from .mixer import Mixer
from .multirotor import Airframe, MultirotorBody, hexa_x500, x500

__all__ = [
    "Airframe",
    "BldcMotor",
    "BldcParams",
    "ControllerParams",
    "Crane",
    "CraneMetrics",
    "CraneParams",
    "GeometricController",
    "Mixer",
    "MultirotorBody",
    "crane_metrics",
    "hexa_x500",
    "settling_time",
    "simulate_feedforward",
    "stationary_omega",
    "stationary_voltage",
    "x500",
]
