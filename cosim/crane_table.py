"""The paper's Table 1: a 3D crane driven in feed-forward by classical and smooth trajectories.

Every trajectory moves the rail and the cart along a straight line from (0, 0) to (dx, dy) in a
duration T = m·T0 (T0 = 2π/ω0, ω0 = √(g/L): the pendulum period), for several multipliers m.
The crane model is run through :func:`cosim.models.crane.simulate_feedforward` (acceleration
mode). Its drive input at each sample is the second central difference of the trajectory's
exact position, ``(s(t+h) − 2 s(t) + s(t−h)) / h²``, on a grid that starts two samples before
the move: with the two-sample mean that simulate_feedforward holds over each step, the drive's
velocity at every sample is the central difference of the position (second order for smooth
profiles), it returns to exactly zero after the move, the drive ends exactly at the target, and
an instantaneous velocity jump (as in "Vmax lightning") becomes a three-sample pulse, its
discrete limit. After the move the run continues for ``settle`` pendulum periods (on a
coarser grid when the move needed a finer one) to measure the residual swing. Columns: the
paper's maximum swing Θ, maximum payload error in x and y, and the torque (electric energy) cost
∫(Fx² + Fy²) dt, plus the residual swing after the move.

One engine serves ``cosim crane-table``, ``cosim paper`` and ``cosim sweep``: a run is a
:class:`CraneCase` (a unit profile, the move, the crane, the grid), :func:`run_cases` runs a
list of them through the sweep layer (``cosim.sweep.engine``: on a local Dask cluster when the
work is large enough for that to pay, else in this process) and returns one
:class:`CaseResult` each, in order.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from cosim.models.crane import CraneMetrics, CraneParams, crane_metrics, simulate_feedforward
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

#: outputs kept in a :class:`CaseResult` series (plus ``t``, the errors and the payload's
#: horizontal accelerations)
SERIES = ("theta", "payload_x", "payload_y", "x_rail", "y_cart", "vx_rail", "vy_cart")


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


@dataclass(frozen=True)
class CraneCase:
    """One feed-forward run: ``profile`` (a unit move, distance 1) scaled to (dx, dy) m.

    ``dt``: sample step during the move [s]; ``settle``: time simulated after the move [s],
    sampled every ``dt_settle`` (default ``dt``); ``series``: keep the time series in the
    result. ``key`` names the run (results are matched to their cases by it)."""

    key: str
    profile: Profile
    dx: float
    dy: float
    params: CraneParams
    dt: float
    settle: float
    dt_settle: float | None = None
    series: bool = False

    def __post_init__(self) -> None:
        if self.params.mode != 0:
            raise ValueError("params.mode must be 0 (acceleration inputs) for a feed-forward run")
        if not (isinstance(self.dt, int | float) and math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a finite number > 0 (s), got {self.dt!r}")
        if not (isinstance(self.settle, int | float) and math.isfinite(self.settle)) or (
            self.settle < 0
        ):
            raise ValueError(f"settle must be a finite number >= 0 (s), got {self.settle!r}")
        if self.dt_settle is not None and not (
            math.isfinite(self.dt_settle) and self.dt_settle >= self.dt
        ):
            raise ValueError(
                f"dt_settle must be finite and >= dt={self.dt} (s), got {self.dt_settle!r}"
            )
        if not (math.isfinite(self.dx) and math.isfinite(self.dy)) or self.dx == self.dy == 0:
            raise ValueError(f"dx, dy must be finite and not both 0, got {self.dx!r}, {self.dy!r}")

    @property
    def samples(self) -> int:
        """Number of samples of the run (its cost, roughly)."""
        return sample_grid(self.profile.duration, self.dt, self.settle, self.dt_settle)[1].size


@dataclass
class CaseResult:
    """Metrics of one :class:`CraneCase` (and its series when asked for)."""

    key: str
    duration: float
    metrics: CraneMetrics
    #: largest |payload acceleration along y| during the run and after the move [m/s²]
    max_payload_acc_y: float
    residual_payload_acc_y: float
    #: |rail/cart position − target| at the end of the run [m] (drive fidelity)
    end_error: float
    samples: int
    #: t, the SERIES outputs, error_x, error_y, acc_x, acc_y (payload accelerations) — or None
    series: dict[str, np.ndarray] | None = field(default=None, repr=False)
    #: the model's error message when the run failed (the metrics are then NaN)
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def sample_grid(duration: float, dt: float, settle: float, dt_settle: float | None = None):
    """The run's times: ``-2 dt, -dt, 0, dt, ...`` up to two samples past the move, then
    ``dt_settle`` steps to ``duration + settle``. Returns (number of move samples, times)."""
    n = int(math.ceil(duration / dt - 1e-9)) + 2
    move = np.arange(-2, n + 1) * dt
    step = dt if dt_settle is None else dt_settle
    end = duration + settle
    extra = int(math.ceil((end - move[-1]) / step - 1e-9)) if end > move[-1] else 0
    after = move[-1] + np.arange(1, extra + 1) * step
    return move.size, np.concatenate([move, after])


def drive_inputs(profile: Profile, t_move: np.ndarray, total: int) -> np.ndarray:
    """Drive acceleration samples of a unit profile on the uniform move grid ``t_move``: the
    second central difference of the exact position, ``(s(t+h) − 2 s(t) + s(t−h)) / h²``
    (zero on the ``total - len(t_move)`` later samples, where the profile is at rest).

    Held as simulate_feedforward holds them (the mean of two samples per step), these inputs
    give the drive the velocity ``(s(t+h) − s(t−h)) / 2h`` at every sample and a position that
    telescopes to exactly the profile's distance, whatever the profile (jumps included)."""
    h = t_move[1] - t_move[0]
    s = profile.derivatives(np.concatenate([[t_move[0] - h], t_move, [t_move[-1] + h]]))[0]
    u = np.zeros(total)
    u[: t_move.size] = (s[2:] - 2.0 * s[1:-1] + s[:-2]) / (h * h)
    return u


def drive(
    profile: Profile,
    dx: float,
    dy: float,
    params: CraneParams,
    dt: float,
    settle: float,
    dt_settle: float | None = None,
) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """Feed-forward run of a unit profile scaled to (dx, dy); returns t, outputs, x_ref, y_ref
    (the references: the trajectory's exact positions at the sample times)."""
    if params.mode != 0:
        raise ValueError("params.mode must be 0 (acceleration inputs) for a feed-forward run")
    n_move, t = sample_grid(profile.duration, dt, settle, dt_settle)
    u = drive_inputs(profile, t[:n_move], t.size)
    out = simulate_feedforward(params, t, dx * u, dy * u)
    s = profile.derivatives(t)[0]
    return t, out, dx * s, dy * s


def _payload_accelerations(t: np.ndarray, out: dict[str, np.ndarray]):
    """Horizontal payload accelerations [m/s²] by second-order differences of the positions
    (NaN at the two samples of each end, where the differences are one-sided)."""
    acc = []
    for name in ("payload_x", "payload_y"):
        a = np.gradient(np.gradient(out[name], t), t)
        a[:2] = a[-2:] = np.nan
        acc.append(a)
    return acc


def _failed(case: CraneCase, error: str) -> CaseResult:
    nan = float("nan")
    metrics = CraneMetrics(nan, nan, nan, nan, nan)
    return CaseResult(case.key, case.profile.duration, metrics, nan, nan, nan, case.samples,
                      None, error)  # fmt: skip


def run_case(case: CraneCase) -> CaseResult:
    """Run one case (in this process). A run the model rejects (e.g. a swing through the
    singular β = ±90°) gives NaN metrics and the model's message in ``error``."""
    prof = case.profile
    try:
        t, out, x_ref, y_ref = drive(
            prof, case.dx, case.dy, case.params, case.dt, case.settle, case.dt_settle
        )
    except (ValueError, ZeroDivisionError, OverflowError) as exc:
        return _failed(case, f"{type(exc).__name__}: {exc}")
    metrics = crane_metrics(
        t, out["theta"], out["payload_x"], out["payload_y"], x_ref, y_ref,
        out["force_x"], out["force_y"], t_end=prof.duration,
    )  # fmt: skip
    ax, ay = _payload_accelerations(t, out)
    after = t >= prof.duration + 3.0 * case.dt  # clear of the difference stencils at the end
    tail = np.abs(ay[after])
    tail = tail[np.isfinite(tail)]
    residual_acc = float(tail.max()) if tail.size else float("nan")
    end_error = max(abs(out["x_rail"][-1] - case.dx), abs(out["y_cart"][-1] - case.dy))
    series = None
    if case.series:
        series = {"t": t, **{k: out[k] for k in SERIES}}
        series.update(error_x=out["payload_x"] - x_ref, error_y=out["payload_y"] - y_ref,
                      acc_x=ax, acc_y=ay)  # fmt: skip
    return CaseResult(
        key=case.key,
        duration=prof.duration,
        metrics=metrics,
        max_payload_acc_y=float(np.nanmax(np.abs(ay))),
        residual_payload_acc_y=residual_acc,
        end_error=float(end_error),
        samples=t.size,
        series=series,
    )


#: estimated serial wall time [s] above which :func:`run_cases` starts a local Dask cluster
#: (starting one costs a few seconds: below this, the cases run in this process)
PARALLEL_ABOVE = 5.0


def seconds_per_sample() -> float:
    """Wall time per sample of a whole feed-forward run (profile evaluation, crane model,
    metrics), measured on a short run of the smooth family.

    Only decides whether a cluster pays; it never changes a result."""
    probe = CraneCase("probe", plan(1.0, period=0.05), 0.5, 0.3, CraneParams(max_substep=2e-3),
                      2e-3, 0.0)  # fmt: skip
    run_case(probe)  # first call: caches and code paths warmed
    start = time.perf_counter()
    result = run_case(probe)
    return (time.perf_counter() - start) / result.samples


def choose_workers(cases: Sequence[CraneCase], workers: int | None) -> int:
    """``workers`` if given, else one worker per core when the estimated serial time exceeds
    :data:`PARALLEL_ABOVE` and the machine has several cores, else 1 (in this process)."""
    from cosim.sweep.engine import check_workers, default_workers

    if workers is not None:
        check_workers(workers, "workers")
        return workers
    cores = default_workers()
    if len(cases) < 2 or cores < 2:
        return 1
    substeps = [max(1, math.ceil(max(c.dt, c.dt_settle or c.dt) / c.params.max_substep - 1e-9))
                for c in cases]  # fmt: skip
    cost = sum(c.samples * n for c, n in zip(cases, substeps, strict=True))
    return cores if cost * seconds_per_sample() > PARALLEL_ABOVE else 1


@dataclass(frozen=True)
class CraneRunner:
    """The sweep layer's runner of crane cases (``cosim.sweep.engine``): :func:`run_case`,
    and the result of a case whose task failed as a whole."""

    def __call__(self, case: CraneCase) -> CaseResult:
        return run_case(case)

    def failed(self, case: CraneCase, message: str) -> CaseResult:
        return _failed(case, message)


def run_cases(
    cases: Sequence[CraneCase],
    workers: int | None = None,
    progress: Callable[[], object] | None = None,
    scheduler: str | None = None,
) -> list[CaseResult]:
    """Run every case through the sweep layer (``cosim.sweep.engine.execute``); results in
    the order of ``cases``. ``workers``: processes of a local Dask cluster (default:
    :func:`choose_workers`; 1: in this process), ``scheduler``: an existing Dask cluster.
    ``progress()`` is called once per finished case. The results do not depend on where the
    cases ran (every case is independent and deterministic)."""
    from cosim.sweep.engine import execute

    cases = list(cases)
    n = None if scheduler else choose_workers(cases, workers)
    # longest first, so the workers finish together
    order = sorted(range(len(cases)), key=lambda i: -cases[i].samples) if n != 1 else None
    ordered = [cases[i] for i in order] if order else cases
    results = execute(CraneRunner(), ordered, workers=n, scheduler=scheduler,
                      progress=progress)  # fmt: skip
    if order is None:
        return results
    out: list[CaseResult | None] = [None] * len(cases)
    for i, r in zip(order, results, strict=True):
        out[i] = r
    return out  # type: ignore[return-value]


def table_cases(
    params: CraneParams,
    dx: float,
    dy: float,
    multipliers,
    names,
    dt: float,
    settle: float,
    suppress: bool,
) -> list[tuple[str, float, CraneCase]]:
    """The (trajectory, multiplier, case) triples of :func:`crane_table`."""
    omega0 = params.omega0
    t0 = 2 * math.pi / omega0
    jobs = [(name, m) for m in multipliers for name in names]
    if suppress:
        jobs += [("smooth_suppressed", m) for m in multipliers]
    out = []
    for name, m in jobs:
        if not (isinstance(m, int | float) and math.isfinite(m) and m > 0):
            raise ValueError(f"multipliers must be finite numbers > 0, got {m!r}")
        duration = m * t0
        if name == "smooth_suppressed":
            profile = plan(1.0, period=duration / 16.0, suppress=[omega0])
        else:
            profile = TRAJECTORIES[name](1.0, duration)
        case = CraneCase(f"{name}@{m!r}", profile, dx, dy, params, dt, settle * t0)
        out.append((name, m, case))
    return out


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
    workers: int | None = None,
) -> list[Row]:
    """Rows for every trajectory type and duration multiplier (and the smooth family with its
    window widths chosen to cancel ω0, ``smooth_suppressed``, when ``suppress``).
    ``settle``: pendulum periods simulated after each move; ``workers``: see
    :func:`run_cases`."""
    params = params or CraneParams()
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
    if not (math.isfinite(dx) and math.isfinite(dy)) or dx == 0 and dy == 0:
        raise ValueError(f"dx, dy must be finite and not both 0, got {dx!r}, {dy!r}")
    names = list(trajectories or TRAJECTORIES)
    unknown = [n for n in names if n not in TRAJECTORIES]
    if unknown:
        raise ValueError(f"unknown trajectory {unknown}; accepted: {', '.join(TRAJECTORIES)}")
    triples = table_cases(params, dx, dy, multipliers, names, dt, settle, suppress)
    results = run_cases([c for _, _, c in triples], workers=workers, progress=progress)
    rows = []
    for (name, m, _), r in zip(triples, results, strict=True):
        k = r.metrics
        rows.append(Row(name, m, r.duration, k.max_theta, k.max_error_x, k.max_error_y,
                        k.torque_cost, k.residual_swing))  # fmt: skip
    return rows


def linear_residuals(
    profile: Profile, distance: float, lengths, gravity: float = 9.81, intervals: int = 3000
):
    """Small-angle theory: the residual swing [rad] after a move of ``distance`` along a
    straight line, for each cable length in ``lengths`` (θ'' + ω² θ = −a/L, ω = √(g/L)):
    ``|∫ a(t) e^{−iωt} dt| / (L ω)``. Gauss–Legendre quadrature (12 nodes on each of
    ``intervals`` intervals) of the profile's exact acceleration."""
    lengths = np.atleast_1d(np.asarray(lengths, dtype=float))
    omegas = np.sqrt(gravity / lengths)
    x, w = np.polynomial.legendre.leggauss(12)
    edges = np.linspace(0.0, profile.duration, intervals + 1)
    half, mid = np.diff(edges) / 2, (edges[1:] + edges[:-1]) / 2
    tau = (mid[:, None] + half[:, None] * x).ravel()
    weights = (half[:, None] * w).ravel()
    a = distance * profile.derivatives(tau)[2]
    spectrum = np.exp(-1j * np.outer(omegas, tau)) @ (weights * a)
    return np.abs(spectrum) / (lengths * omegas)


def linear_residual(profile: Profile, distance: float, params: CraneParams) -> float:
    """:func:`linear_residuals` for the cable length and gravity of ``params``."""
    return float(linear_residuals(profile, distance, [params.length], params.gravity)[0])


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
