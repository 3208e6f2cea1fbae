"""``flightstack offboard --follow KEY``: targets from a zenoh key, replanned in flight.

A target is a JSON object ``{"x": m, "y": m, "z": m, "psi": rad[, "vx": m/s, "vy": m/s,
"vz": m/s]}`` in the mission's frame as flown (z up; the ``x_ref .. psi_ref`` columns of the
telemetry), published on KEY. At the first tick after a new target arrived, the run's
reference is replanned from its commanded state at that tick — position .. pop of x, y, z and
ψ, the reference itself, so nothing the vehicle is sent jumps there — to the target (ψ at rest,
every higher derivative zero at the end), with :func:`cosim.trajectory.plan_from_axes`
(the C of fmus/trajectory/from_state.c): every axis planned at the period ``period`` and
stretched to the slowest, all arriving together. After the target is reached the reference
keeps moving at the target velocity (a moving target), the run's hold counted from there.

The per-axis limits (:func:`axis_limits`) come from the flight's safety limits with their
margin: x and y within the horizontal speed and acceleration over √2 (each component within
it keeps the norm within it), z within the smaller of the climb and descent rates and of the
up and down accelerations, ψ within the yaw rate; jerk .. pop unbounded (the fixed period
bounds them). The whole replanned reference is then checked as every mission is
(:func:`flightstack.mission.safety.check_mission` and the fence): a replan refused by the
planner (a state the limits cannot brake, a target velocity beyond them) or by these checks is
logged and the motion in progress continues.
"""

from __future__ import annotations

import json
import logging
import math
import threading
from dataclasses import dataclass

import numpy as np

from flightstack.mission.missions import FLIGHT_AXES, Mission

log = logging.getLogger("flightstack")

#: the replan period P (s) when --follow-period is not given: pulses of 0.5 s (a move of the
#: family lasts at least 8 P = 4 s however short; shorter P: faster, sharper motions)
DEFAULT_PERIOD = 0.5
TARGET_FIELDS = ("x", "y", "z", "psi")
VELOCITY_FIELDS = ("vx", "vy", "vz")


@dataclass(frozen=True)
class Target:
    """Where to go: position (m, mission frame, z up), yaw ψ (rad) and a velocity (m/s) to
    arrive with."""

    x: float
    y: float
    z: float
    psi: float
    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0

    def __post_init__(self):
        for name in (*TARGET_FIELDS, *VELOCITY_FIELDS):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and not isinstance(value, bool)
                    and math.isfinite(value)):  # fmt: skip
                raise ValueError(f"target {name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))


def parse_target(payload: bytes | str) -> Target:
    """A :class:`Target` from its JSON; ``ValueError`` in one line naming what is wrong."""
    try:
        data = json.loads(payload)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"target: not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"target must be a JSON object {{x, y, z, psi[, vx, vy, vz]}}, got "
                         f"{type(data).__name__}")  # fmt: skip
    missing = [k for k in TARGET_FIELDS if k not in data]
    if missing:
        raise ValueError(f"target: missing {', '.join(missing)} (needs x, y, z, psi)")
    unknown = sorted(set(data) - set(TARGET_FIELDS) - set(VELOCITY_FIELDS))
    if unknown:
        raise ValueError(f"target: unknown field {', '.join(unknown)} (x, y, z, psi, vx, vy, "
                         f"vz)")  # fmt: skip
    return Target(**data)


def axis_limits(limits):
    """The per-axis :class:`cosim.trajectory.Limits` of a replan within ``limits``
    (:class:`flightstack.mission.safety.SafetyLimits`, the margin applied): see the module
    docstring."""
    from cosim.trajectory import Limits

    r2 = math.sqrt(2.0)
    horizontal = Limits(velocity=limits.max_horizontal_speed / r2,
                        acceleration=limits.max_horizontal_accel / r2)  # fmt: skip
    vertical = Limits(velocity=min(limits.max_climb_rate, limits.max_descent_rate),
                      acceleration=min(limits.max_up_accel, limits.max_down_accel))  # fmt: skip
    yaw = Limits(velocity=math.radians(limits.max_yaw_rate_deg))
    return [horizontal, horizontal, vertical, yaw]


class FollowTrajectory:
    """``before`` (a :class:`~flightstack.mission.missions.Mission`, as flown) up to ``t0``,
    then ``plan`` (a :class:`cosim.trajectory.from_state.MultiFromProfile` of x, y, z, ψ)
    from there: the mission trajectory of a run after a replan."""

    axes = FLIGHT_AXES
    flown_z_up = True  # already as flown (frames.as_flown leaves it)

    def __init__(self, before: Mission, t0: float, plan):
        self.before, self.t0, self.plan = before, float(t0), plan
        self.duration = self.t0 + float(plan.duration)

    def derivatives(self, t) -> np.ndarray:
        """``(7, 4, *shape(t))``."""
        t = np.asarray(t, dtype=float)
        out = np.asarray(self.before.derivatives(t), dtype=float).copy()
        after = t >= self.t0
        if np.any(after):
            d = np.stack([a.derivatives(t[after] - self.t0) for a in self.plan.axes], axis=1)
            out[:, :, after] = d
        return out


def replanned(mission: Mission, t0: float, target: Target, limits, period: float) -> Mission:
    """``mission`` replanned at ``t0`` from its state there to ``target`` (``limits``: the
    per-axis :func:`axis_limits`); ``ValueError`` (the planner's line) when refused."""
    from cosim.trajectory import State, plan_from_axes

    now = mission.derivatives(np.array([float(t0)]))[:, :, 0]  # (7 orders, 4 axes)
    starts = [State(*(float(v) for v in now[:, j])) for j in range(len(FLIGHT_AXES))]
    goals = [State(target.x, target.vx), State(target.y, target.vy),
             State(target.z, target.vz), State(target.psi)]  # fmt: skip
    plan = plan_from_axes(starts, goals, limits, period=period, names=FLIGHT_AXES)
    return Mission(f"{mission.name} (followed)", FollowTrajectory(mission, t0, plan),
                   frame=mission.frame)  # fmt: skip


def check_follow_key(key) -> str:
    """``key`` if it is one zenoh key to follow: not empty, no wildcard or reserved character
    (``* $ ? #``), no empty chunk (a leading, trailing or double ``/``); else ValueError."""
    if (not isinstance(key, str) or not key or any(c in key for c in "*$?#")
            or "" in key.split("/")):  # fmt: skip
        raise ValueError(f"follow key must be a zenoh key without wildcards (not empty, none "
                         f"of * $ ? #, no empty chunk between /), got {key!r}")  # fmt: skip
    return key


def check_follow_period(period) -> float:
    """``period`` (s) if it can be the replans' pop period P: finite and > 0; else ValueError."""
    if not (isinstance(period, int | float) and not isinstance(period, bool)
            and math.isfinite(period) and period > 0):  # fmt: skip
        raise ValueError(f"follow period must be a finite number > 0 s, got {period!r}")
    return float(period)


class Follower:
    """The latest target published on ``key`` (thread-safe: zenoh calls :meth:`offer` from
    its own threads), taken once by the flight (:meth:`take`)."""

    def __init__(self, key: str, period: float = DEFAULT_PERIOD):
        self.period = check_follow_period(period)
        self.key = check_follow_key(key)
        self._lock = threading.Lock()
        self._target: Target | None = None
        self.received = 0
        self.rejected: list[str] = []  # payloads that were not targets (one line each)
        self.replans: list[dict] = []  # what the flight did with each target taken
        self._subscriber = None

    def offer(self, payload: bytes | str) -> None:
        try:
            target = parse_target(payload)
        except ValueError as exc:
            log.warning("follow %s: %s", self.key, exc)
            with self._lock:
                self.rejected.append(str(exc))
            return
        with self._lock:
            self._target = target
            self.received += 1

    def take(self) -> Target | None:
        with self._lock:
            target, self._target = self._target, None
        return target

    def subscribe(self, session) -> None:
        """Subscribe to ``key`` on a zenoh ``session``."""

        def on_sample(sample):
            self.offer(bytes(sample.payload.to_bytes()))

        self._subscriber = session.declare_subscriber(self.key, on_sample)

    def close(self) -> None:
        if self._subscriber is not None:
            try:
                self._subscriber.undeclare()
            except Exception:  # noqa: BLE001 - the session may be closed already
                pass
            self._subscriber = None
