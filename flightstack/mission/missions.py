"""Missions for the flight stack: planner trajectories seen as (x, y, z, ψ) in the mission frame.

Any multi-axis planner trajectory can be flown (``derivatives(t)`` of shape
``(7, n_axes, *t.shape)``, ``axes``, ``duration``); axes among ``x, y, z, psi`` are used and a
missing one is held at zero. Shipped: the named missions of ``cosim.trajectory.missions``
(``cube``, scaled by ``scale``) and waypoint files (CSV or TOML) read by
``cosim.trajectory.missions.load_waypoints``.
"""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass

import numpy as np

#: the axes the flight stack flies, in this order
FLIGHT_AXES = ("x", "y", "z", "psi")


@dataclass(frozen=True)
class Mission:
    """A trajectory to fly, with a name for reports."""

    name: str
    trajectory: object

    def __post_init__(self):
        traj = self.trajectory
        for attr in ("axes", "duration", "derivatives"):
            if not hasattr(traj, attr):
                raise ValueError(
                    f"trajectory must be a multi-axis trajectory (axes, duration, derivatives); "
                    f"{type(traj).__name__} has no {attr!r}"
                )
        axes = tuple(traj.axes)
        if not set(axes) & set(FLIGHT_AXES):
            raise ValueError(f"trajectory axes {axes} include none of {FLIGHT_AXES}")
        d = float(traj.duration)
        if not (math.isfinite(d) and d > 0):
            raise ValueError(f"trajectory duration (s) must be a finite number > 0, got {d!r}")

    @property
    def duration(self) -> float:
        return float(self.trajectory.duration)

    def derivatives(self, t) -> np.ndarray:
        """Array ``(7, 4, *shape(t))``: orders 0..6 of x, y, z, ψ (missing axes are zero)."""
        t = np.asarray(t, dtype=float)
        d = np.asarray(self.trajectory.derivatives(t), dtype=float)
        axes = tuple(self.trajectory.axes)
        out = np.zeros((7, len(FLIGHT_AXES), *t.shape))
        for j, axis in enumerate(FLIGHT_AXES):
            if axis in axes:
                out[:, j] = d[:, axes.index(axis)]
        return out

    def start(self) -> tuple[float, float, float, float]:
        p = self.derivatives(np.array([0.0]))[0, :, 0]
        return tuple(float(v) for v in p)


def available_missions() -> list[str]:
    from cosim.trajectory.missions import MISSIONS

    return sorted(MISSIONS)


def load_mission(spec: str, scale: float = 1.0, reference: str = "smooth") -> Mission:
    """A named mission (``cube``, scaled, its legs of profile ``reference``: the smooth family
    or a baseline of the same duration, see ``cosim.trajectory.missions.REFERENCES``) or a
    waypoint file path (``.csv`` / ``.toml``)."""
    if not (isinstance(scale, int | float) and math.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a finite number > 0, got {scale!r}")
    from cosim.trajectory.missions import MISSIONS, REFERENCES, load_waypoints

    if reference not in REFERENCES:
        raise ValueError(f"reference must be one of {', '.join(REFERENCES)}, got {reference!r}")
    if spec in MISSIONS:
        name = f"{spec} (scale {scale:g})" + ("" if reference == "smooth" else f", {reference}")
        return Mission(name, MISSIONS[spec](scale=scale, reference=reference))
    path = pathlib.Path(spec)
    if path.suffix.lower() in (".csv", ".toml"):
        if scale != 1.0:
            raise ValueError("scale applies to named missions only; a waypoint file is flown as is")
        if reference != "smooth":
            raise ValueError("reference applies to named missions only")
        return Mission(path.stem, load_waypoints(path))
    raise ValueError(
        f"mission must be one of {sorted(MISSIONS)} or a waypoint file (.csv or .toml), "
        f"got {spec!r}"
    )
