"""FMU ``trajectory``: the smooth trajectory (position .. pop) of x, y, z and yaw psi.

Two ways to say what it plays:

* ``mission`` non-empty: a named mission of :data:`cosim.trajectory.missions.MISSIONS` (e.g.
  ``"cube"``, the paper's section 6 flight, scaled by ``mission_scale``), or, when
  ``mission`` ends in ``.csv``/``.toml``, that waypoint file (:func:`load_waypoints`);
* ``mission`` empty (default): one synchronised point-to-point move
  (:func:`cosim.trajectory.multiaxis.point_to_point`) from ``start_<axis>`` by
  ``distance_<axis>``, with per-axis limits ``<derivative>_limit_<axis>``, limits on the
  (x, y, z) path norm ``path_<derivative>_limit``, ``period`` / ``settling_time`` /
  ``duration`` and up to four frequencies to suppress; 0 means "not given" for all of them.
  The default is the paper's base case: 64 m along x with P = 1 s (16 s, vmax 8 m/s).

The motion starts ``delay`` seconds after the start time. Outputs per axis ``a``: ``a, va, aa,
ja, sa, ca, pa`` (position .. pop) at the end of each communication step, plus
``motion_end``, the time at which the motion is complete. Axes a mission does not move stay 0.
"""

from __future__ import annotations

import sys

try:  # the FMU runs in the Python that loads it: that Python needs this project installed
    import cosim  # noqa: F401
    import fmus.adapter  # noqa: F401
except ModuleNotFoundError as exc:
    raise ModuleNotFoundError(
        f"trajectory FMU: the Python that loads it ({sys.executable}) needs the cosim-smooth "
        f"project installed (pip install -e <project>): {exc}"
    ) from exc

import math

import numpy as np

from cosim.trajectory.limits import LIMIT_NAMES, Limits
from cosim.trajectory.multiaxis import DEFAULT_AXES, DERIVATIVE_PREFIXES, Hold, point_to_point
from fmus.adapter import ModelFmu, VariableDoc

AXES = DEFAULT_AXES  # x, y, z, psi
ANGULAR = {"psi"}
DERIVATIVE_WORDS = ("position", "velocity", "acceleration", "jerk", "snap", "crackle", "pop")
#: default point-to-point move: the paper's base case along x
DEFAULT_DISTANCE = {"x": 64.0, "y": 0.0, "z": 0.0, "psi": 0.0}
N_SUPPRESS = 4


def axis_unit(axis: str, order: int) -> str:
    base = "rad" if axis in ANGULAR else "m"
    return base if order == 0 else f"{base}/s" if order == 1 else f"{base}/s{order}"


def _optional(value: float) -> float | None:
    """FMU convention for optional numbers: 0 (or less) = not given."""
    return None if value <= 0.0 else value


class CosimTrajectory(ModelFmu):
    """Smooth, feasible, time-optimal trajectory generator (sinusoidal pop)."""

    summary = "Smooth time-optimal trajectory of x, y, z, psi up to pop (cosim.trajectory)"
    experiment = (0.0, 16.0, 1e-2)

    def define(self) -> None:
        self.start_time = 0.0
        doc = VariableDoc
        self.parameter(
            "mission",
            "",
            doc(
                "name",
                "named mission (e.g. cube) or a .csv/.toml waypoint file; empty = "
                "point-to-point move from the parameters below",
            ),
        )
        self.parameter("mission_scale", 1.0, doc("1", "scale factor of a named mission"))
        self.parameter("delay", 0.0, doc("s", "time from the start time to the motion start"))
        for a in AXES:
            u = axis_unit(a, 0)
            self.parameter(f"start_{a}", 0.0, doc(u, f"start {a} of the point-to-point move"))
            self.parameter(
                f"distance_{a}",
                DEFAULT_DISTANCE[a],
                doc(u, f"signed displacement of {a} in the point-to-point move"),
            )
            for k, name in enumerate(LIMIT_NAMES, start=1):
                self.parameter(
                    f"{name}_limit_{a}",
                    0.0,
                    doc(axis_unit(a, k), f"limit on |{name}| of {a}; 0 = unbounded"),
                )
        for k, name in enumerate(LIMIT_NAMES, start=1):
            self.parameter(
                f"path_{name}_limit",
                0.0,
                doc(axis_unit("x", k), f"limit on the (x, y, z) norm of the {name}; 0 = none"),
            )
        self.parameter("period", 1.0, doc("s", "pop period P; 0 = chosen from the limits"))
        self.parameter(
            "settling_time",
            0.0,
            doc("s", "actuator settling time: P = its best integer multiple; 0 = not used"),
        )
        self.parameter(
            "duration", 0.0, doc("s", "stretch the move to exactly this duration; 0 = fastest")
        )
        for i in range(1, N_SUPPRESS + 1):
            self.parameter(
                f"suppress_{i}",
                0.0,
                doc("rad/s", "angular frequency left without residual vibration; 0 = unused"),
            )
        start = self._trajectory_from(self.values)
        first = self._sample(start, 0.0)
        for a in AXES:
            for k, prefix in enumerate(DERIVATIVE_PREFIXES):
                name = prefix + a
                self.output(
                    name, first[name], doc(axis_unit(a, k), f"{DERIVATIVE_WORDS[k]} of {a}")
                )
        self.output("motion_end", start.duration, doc("s", "time at which the motion is complete"))

    # ---------------------------------------------------------------- model
    def _trajectory_from(self, values):
        mission = values["mission"].strip()
        if mission:
            from cosim.trajectory.missions import MISSIONS, load_waypoints

            if mission.lower().endswith((".csv", ".toml")):
                trajectory = load_waypoints(mission)
            elif mission in MISSIONS:
                trajectory = MISSIONS[mission](scale=values["mission_scale"])
            else:
                raise ValueError(
                    f"mission must be one of {', '.join(sorted(MISSIONS))} or a .csv/.toml "
                    f"waypoint file, got {mission!r}"
                )
            unknown = [a for a in trajectory.axes if a not in AXES]
            if unknown:
                raise ValueError(
                    f"mission {mission!r} moves axes {unknown}; this FMU has {', '.join(AXES)}"
                )
            return trajectory
        start = [values[f"start_{a}"] for a in AXES]
        end = [values[f"start_{a}"] + values[f"distance_{a}"] for a in AXES]
        if all(values[f"distance_{a}"] == 0.0 for a in AXES):
            return Hold(start, 0.0, AXES)

        def limits(key):
            return Limits(**{n: _optional(values[key.format(n)]) for n in LIMIT_NAMES})

        path = limits("path_{}_limit")
        suppress = tuple(
            values[f"suppress_{i}"] for i in range(1, N_SUPPRESS + 1) if values[f"suppress_{i}"]
        )
        return point_to_point(
            start,
            end,
            axes=AXES,
            limits={a: limits("{}_limit_" + a) for a in AXES},
            path_limits=path if any(v is not None for v in path.as_dict().values()) else None,
            period=_optional(values["period"]),
            settling_time=_optional(values["settling_time"]),
            duration=_optional(values["duration"]),
            suppress=suppress,
        )

    @staticmethod
    def _sample(trajectory, t: float) -> dict[str, float]:
        """Outputs at time ``t`` of the trajectory (zeros for axes it does not move)."""
        d = trajectory.derivatives(np.asarray(t, dtype=float))  # (7, n_axes)
        names = [p + a for a in trajectory.axes for p in DERIVATIVE_PREFIXES]
        moved = dict(zip(names, d.T.ravel().tolist(), strict=True))  # axis-major
        if len(trajectory.axes) == len(AXES):
            return moved
        out = dict.fromkeys((p + a for a in AXES for p in DERIVATIVE_PREFIXES), 0.0)
        out.update(moved)
        return out

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.start_time = float(start_time)

    def build_model(self):
        delay = self.values["delay"]
        if not (math.isfinite(delay) and delay >= 0.0):
            raise ValueError(f"delay (s) must be a finite number >= 0, got {delay!r}")
        trajectory = self._trajectory_from(self.values)
        #: FMU output names of the trajectory's columns (axis-major, as columns_at)
        self._column_names = tuple(p + a for a in trajectory.axes for p in DERIVATIVE_PREFIXES)
        return trajectory

    def outputs_at(self, t: float) -> dict[str, float]:
        out = self._sample(self.model, t - self.start_time - self.values["delay"])
        out["motion_end"] = self.start_time + self.values["delay"] + self.model.duration
        return out

    def initial_outputs(self) -> dict[str, float]:
        return self.outputs_at(self.start_time)

    def advance(self, current_time: float, step_size: float) -> None:
        # the scalar path of outputs_at: only the moved axes change (the others stay 0, as
        # published at initialization), motion_end is constant
        t = current_time + step_size - self.start_time - self.values["delay"]
        self.values.update(zip(self._column_names, self.model.columns_at(t), strict=True))
