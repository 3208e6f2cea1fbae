"""The paper's Table 1: a 3D crane driven in feed-forward by classical and smooth trajectories.

Every trajectory moves the rail and the cart along a straight line from (0, 0) to (dx, dy) in a
duration T = m·T0 (T0 = 2π/ω0, ω0 = √(g/L): the pendulum period), for several multipliers m.
The crane model (`cosim.models.crane.Crane`, acceleration mode) is driven with the
interval-mean acceleration Δv/Δt of each sample interval, so the drive velocities follow the
trajectory exactly at the samples (an instantaneous velocity jump, as in "Vmax lightning",
becomes a one-interval pulse, its discrete limit). After the move the run continues for
``settle`` pendulum periods to measure the residual swing. Columns: the paper's maximum swing
Θ, maximum payload error in x and y, and the torque (electric energy) cost ∫(Fx² + Fy²) dt,
plus the residual swing after the move.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cosim.models.crane import Crane, CraneParams, crane_metrics
from cosim.trajectory import Profile, plan
from cosim.trajectory.baselines import BASELINES

#: the trajectory types of the table, in the paper's order: name -> unit profile of duration T
TRAJECTORIES: dict[str, Callable[[float, float], Profile]] = {
    "min_jerk": BASELINES["min_jerk"],
    "bang_bang": BASELINES["bang_bang"],
    "min_snap": BASELINES["min_snap"],
    "min_crackle": BASELINES["min_crackle"],
    "min_torque": BASELINES["min_torque"],
    "min_acceleration": BASELINES["min_acceleration"],
    "vmax": BASELINES["vmax"],
    # the smooth family at the minimal nesting: P = T/16 gives exactly T
    "smooth": lambda distance, duration: plan(distance, period=duration / 16.0),
    # the sine at snap (two boxes, the paper's choice for cranes): P = T/4 gives exactly T
    "smooth_snap": lambda distance, duration: plan(distance, period=duration / 4.0, sine_at="snap"),
}


@dataclass(frozen=True)
class Row:
    """One line of the table (SI units, angles in rad)."""

    trajectory: str
    multiplier: float  # duration / T0 (before suppression)
    duration: float
    max_theta: float
    max_error_x: float
    max_error_y: float
    torque_cost: float
    residual_swing: float


def drive(
    profile: Profile, dx: float, dy: float, params: CraneParams, dt: float, settle: float
) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """Feed-forward run of a unit profile scaled to (dx, dy); returns t, outputs, x_ref, y_ref."""
    if params.mode != 0:
        raise ValueError("params.mode must be 0 (acceleration inputs) for a feed-forward run")
    end = profile.duration + settle
    n = int(math.ceil(end / dt))
    t = np.arange(n + 1) * dt
    d = profile.derivatives(t)
    x_ref, y_ref = dx * d[0], dy * d[0]
    acc = np.diff(d[1]) / dt  # interval-mean acceleration of the unit profile
    crane = Crane(params)
    out = {k: np.empty(t.size) for k in Crane.output_names}
    for i in range(t.size):
        if i:
            crane.step(dt, ax=dx * acc[i - 1], ay=dy * acc[i - 1], ar=0.0)
        for k, v in crane.outputs().items():
            if k in out:
                out[k][i] = v
    return t, out, x_ref, y_ref


def crane_table(
    params: CraneParams | None = None,
    dx: float = 0.5,
    dy: float = 0.3,
    multipliers=(1.0, 2.0, 4.0, 8.0, 16.0, 32.0),
    trajectories=None,
    dt: float = 0.002,
    settle: float = 3.0,
    suppress: bool = True,
    progress: Callable | None = None,
) -> list[Row]:
    """Rows for every trajectory type and duration multiplier (and the smooth family with its
    window widths chosen to cancel ω0, ``smooth_suppressed``, when ``suppress``)."""
    params = params or CraneParams()
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
    if not (math.isfinite(dx) and math.isfinite(dy)) or dx == 0 and dy == 0:
        raise ValueError(f"dx, dy must be finite and not both 0, got {dx!r}, {dy!r}")
    omega0 = params.omega0
    t0 = 2 * math.pi / omega0
    names = list(trajectories or TRAJECTORIES)
    unknown = [n for n in names if n not in TRAJECTORIES]
    if unknown:
        raise ValueError(f"unknown trajectory {unknown}; accepted: {', '.join(TRAJECTORIES)}")
    jobs = [(name, m) for m in multipliers for name in names]
    if suppress:
        jobs += [("smooth_suppressed", m) for m in multipliers]
    rows = []
    for name, m in jobs:
        if not (math.isfinite(m) and m > 0):
            raise ValueError(f"multipliers must be finite numbers > 0, got {m!r}")
        duration = m * t0
        if name == "smooth_suppressed":
            profile = plan(1.0, period=duration / 16.0, suppress=[omega0])
        else:
            profile = TRAJECTORIES[name](1.0, duration)
        t, out, x_ref, y_ref = drive(profile, dx, dy, params, dt, settle * t0)
        metrics = crane_metrics(
            t, out["theta"], out["payload_x"], out["payload_y"], x_ref, y_ref,
            out["force_x"], out["force_y"], t_end=profile.duration,
        )  # fmt: skip
        rows.append(
            Row(
                name,
                m,
                profile.duration,
                metrics.max_theta,
                metrics.max_error_x,
                metrics.max_error_y,
                metrics.torque_cost,
                metrics.residual_swing,
            )
        )
        if progress:
            progress()
    return rows


def linear_residual(profile: Profile, distance: float, params: CraneParams) -> float:
    """Small-angle theory: residual swing = |∫ a(t) e^{-iω0 t} dt| / (L ω0) for a move of
    ``distance`` along a straight line (θ'' + ω0² θ = -a/L)."""
    omega = params.omega0
    x, w = np.polynomial.legendre.leggauss(12)
    edges = np.linspace(0.0, profile.duration, 3001)
    half, mid = np.diff(edges) / 2, (edges[1:] + edges[:-1]) / 2
    tau = (mid[:, None] + half[:, None] * x).ravel()
    weights = (half[:, None] * w).ravel()
    a = distance * profile.derivatives(tau)[2]
    spectrum = np.sum(weights * a * np.exp(-1j * omega * tau))
    return float(abs(spectrum) / (params.length * omega))


def markdown(rows: list[Row], params: CraneParams) -> str:
    head = (
        f"Crane feed-forward, cable {params.length:g} m, ω0 = {params.omega0:.4g} rad/s, "
        f"T0 = {2 * math.pi / params.omega0:.4g} s\n\n"
        "| trajectory | T/T0 | duration s | max Θ rad | max error x m | max error y m | "
        "torque cost N²s | residual Θ rad |\n|---|---|---|---|---|---|---|---|\n"
    )
    lines = [
        f"| {r.trajectory} | {r.multiplier:g} | {r.duration:.4g} | {r.max_theta:.3e} | "
        f"{r.max_error_x:.3e} | {r.max_error_y:.3e} | {r.torque_cost:.4g} | "
        f"{r.residual_swing:.2e} |"
        for r in rows
    ]
    return head + "\n".join(lines) + "\n"
