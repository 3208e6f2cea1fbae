"""What every section of the report shares: the assumed crane set-up, the crane runs (made
once, in one batch, for all sections), the computed data of other sections and the output
folder."""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from cosim.crane_table import CaseResult, CraneCase
from cosim.models.crane import CraneParams
from cosim.trajectory import Profile


@dataclass(frozen=True)
class CraneSetup:
    """The crane and the move assumed for the paper's section 7 (the paper states neither).

    Defaults: the INTECO 3D crane of :class:`~cosim.models.crane.CraneParams` with its 0.5 m
    cable, and the move of ``cosim crane-table`` — 0.5 m along the rail, 0.3 m along the cart
    (a straight line of 0.583 m). Grid: ``T0/samples_per_period`` (T0 = 2π/ω0), finer during
    short moves (at least ``samples_per_move`` samples per move); one RK4 step per sample of
    the coarse grid; ``settle_periods`` pendulum periods simulated after every move (the
    residual swing is the largest Θ over them: an undamped swing's amplitude). Against a grid
    2.5 times finer, the maxima change by less than 1e-3 relative — the sampling of a peak
    (``tests/test_paper.py``)."""

    length: float = 0.5
    dx: float = 0.5
    dy: float = 0.3
    samples_per_period: int = 120
    samples_per_move: int = 400
    settle_periods: float = 2.0

    def __post_init__(self) -> None:
        for name in ("length", "settle_periods"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        for name in ("samples_per_period", "samples_per_move"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 20):
                raise ValueError(f"{name} must be an integer >= 20, got {value!r}")
        if not (math.isfinite(self.dx) and math.isfinite(self.dy)) or self.dx == self.dy == 0:
            raise ValueError(f"dx, dy must be finite and not both 0, got {self.dx!r}, {self.dy!r}")

    @property
    def distance(self) -> float:
        return math.hypot(self.dx, self.dy)

    def params(self, length: float | None = None) -> CraneParams:
        """The crane, with a cable of ``length`` (default the set-up's)."""
        length = self.length if length is None else length
        t0 = 2 * math.pi / math.sqrt(CraneParams().gravity / length)
        return CraneParams(length=length, max_substep=t0 / self.samples_per_period)

    def period(self, length: float | None = None) -> float:
        """The pendulum period T0 = 2π/√(g/L) [s]."""
        return 2 * math.pi / self.params(length).omega0

    def case(
        self,
        label: str,
        profile: Profile,
        *,
        length: float | None = None,
        scale: float = 1.0,
        series: bool = False,
    ) -> CraneCase:
        """The run of a unit ``profile`` named ``label`` (the label must identify the profile)
        with a cable of ``length`` and the move scaled by ``scale``."""
        length = self.length if length is None else float(length)
        params = self.params(length)
        t0 = 2 * math.pi / params.omega0
        coarse = t0 / self.samples_per_period
        fine = min(coarse, profile.duration / self.samples_per_move)
        key = f"{label}|L={length!r}|scale={scale!r}"
        return CraneCase(key, profile, self.dx * scale, self.dy * scale, params, fine,
                         self.settle_periods * t0, coarse, series)  # fmt: skip

    def describe(self) -> str:
        p = self.params()
        return (
            f"INTECO-type 3D crane (`CraneParams`: payload {p.payload_mass:g} kg, cart "
            f"{p.cart_mass:g} kg, rail {p.rail_mass:g} kg, drive friction {p.friction_x:g} / "
            f"{p.friction_y:g} N s/m), cable L = {self.length:g} m (ω0 = {p.omega0:.4g} rad/s, "
            f"2π/ω0 = {self.period():.4g} s), move ({self.dx:g}, {self.dy:g}) m "
            f"({self.distance:.3g} m along a straight line), accelerations imposed on rail and "
            f"cart (feed-forward, actuator dynamics neglected as in the paper)"
        )


class Context:
    """Shared state of one report run (nothing persists between runs)."""

    def __init__(self, out: Path, setup: CraneSetup, compute: Callable[[Context, str], object],
                 hil: Path | None = None, disturbances=None):  # fmt: skip
        self.out = Path(out)
        self.setup = setup
        #: a ``flightstack hil`` folder for the PX4 section (None: not run)
        self.hil = None if hil is None else Path(hil)
        #: what the disturbance section flies (``cosim.paper.disturbances.DisturbanceSetup``;
        #: None: its full preset)
        self.disturbances = disturbances
        self.results: dict[str, CaseResult] = {}
        self.cases: list[CraneCase] = []
        #: section -> the results of its ``jobs(ctx)`` cases, in their order
        self.jobs: dict[str, list] = {}
        #: section -> its ``jobs(ctx)`` (runner, cases), as listed before they run
        self.job_cases: dict[str, tuple] = {}
        self._data: dict[str, object] = {}
        self._compute = compute

    def result(self, case: CraneCase | str) -> CaseResult:
        key = case if isinstance(case, str) else case.key
        try:
            return self.results[key]
        except KeyError:
            raise KeyError(f"crane run {key!r} was not scheduled (missing from cases())") from None

    def data(self, name: str):
        """The computed data of section ``name`` (computed on first use, once per run)."""
        if name not in self._data:
            try:
                self._data[name] = self._compute(self, name)
            except Exception as exc:
                self._data[name] = _Failed(exc)
        value = self._data[name]
        if isinstance(value, _Failed):
            raise RuntimeError(f"section {name!r} failed: {value.error}") from value.error
        return value

    def write_csv(self, name: str, header, rows) -> str:
        """Write ``rows`` under ``header`` to ``out/name``; returns the file name."""
        with open(self.out / name, "w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow(header)
            writer.writerows(rows)
        return name


@dataclass(frozen=True)
class _Failed:
    error: Exception


def merge_cases(cases) -> list[CraneCase]:
    """One case per key, in first-seen order; ``series`` kept when any duplicate asks for it.
    Duplicates must describe the same run."""
    merged: dict[str, CraneCase] = {}
    for case in cases:
        seen = merged.get(case.key)
        if seen is None:
            merged[case.key] = case
            continue
        same = (seen.profile.duration, seen.dx, seen.dy, seen.params, seen.dt, seen.settle) == (
            case.profile.duration, case.dx, case.dy, case.params, case.dt, case.settle)  # fmt: skip
        if not same:
            raise ValueError(f"two different crane runs share the key {case.key!r}")
        if case.series and not seen.series:
            merged[case.key] = replace(seen, series=True)
    return list(merged.values())
