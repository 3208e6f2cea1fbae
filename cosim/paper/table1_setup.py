"""Which set-up is behind Table 1? A sweep over what the paper leaves open — the cable length
L, the length D and direction φ of the straight-line rail/cart move, and the reading of the
row names' durations (a "w0" row lasting one period 2π/ω0, as in the Table 1 section, or one
radian 1/ω0) — every Table 1 row run for every set-up (through the sweep layer, like every
crane run of the report), scored by how far apart the rows' log(ours/paper) are.

Score of a set-up: for each of the columns maxTheta, maxErrorX and maxErrorY, the standard
deviation over the 23 rows of log(ours/paper); their root mean square is the spread (0: one
constant factor between ours and the paper's in every row of every column; a factor e^s
typical between rows). The torque cost is left out (the paper states neither its unit nor its
definition). A set-up with a failed run (a swing the model rejects) is not scored. A set-up
*reproduces* the table when every ratio of the three columns lies within ×2 of 1; it
reproduces it *up to a scale* when every ratio lies within ×2 of its column's median.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np

from . import paperdata
from .context import CraneSetup
from .cranecases import trajectory_case
from .document import Figure, Table, Text, num

TITLE = "Table 1: identifying the set-up behind the paper's numbers"
NEEDS: tuple[str, ...] = ()

#: the swept set-up (the stated range of the search)
LENGTHS = (0.1, 0.25, 0.5, 1.0, 2.0)  # cable length L [m]
DISTANCES = (0.05, math.hypot(0.5, 0.3), 2.0)  # straight-line move D [m]
ANGLES = (20.0, 31.0, 60.0, 73.0)  # direction φ of the move from the rail axis [deg]
READINGS = {"period": 1.0, "radian": 1.0 / (2.0 * math.pi)}  # "w0" row lasts 2π/ω0 or 1/ω0
COLUMNS = ("max_theta", "max_error_x", "max_error_y")
#: within this factor counts as reproduced
WITHIN = 2.0
#: the row scored apart (see ``Scored.spread_without``)
EXCLUDED = "Vmax_Lightning w0"


@dataclass(frozen=True)
class SetUp:
    length: float
    distance: float
    angle: float  # deg
    reading: str

    @property
    def dx(self) -> float:
        return self.distance * math.cos(math.radians(self.angle))

    @property
    def dy(self) -> float:
        return self.distance * math.sin(math.radians(self.angle))

    def label(self) -> str:
        return (f"L = {num(self.length)} m, D = {num(self.distance)} m, φ = {num(self.angle)}°, "
                f"“w0” = {'2π/ω0' if self.reading == 'period' else '1/ω0'}")  # fmt: skip


def setups() -> list[SetUp]:
    return [SetUp(*v) for v in itertools.product(LENGTHS, DISTANCES, ANGLES, READINGS)]


def _case(ctx, s: SetUp, row: paperdata.PaperRow):
    base = ctx.setup
    setup = CraneSetup(length=s.length, dx=s.dx, dy=s.dy,
                       samples_per_period=base.samples_per_period,
                       samples_per_move=base.samples_per_move,
                       settle_periods=base.settle_periods)  # fmt: skip
    case = trajectory_case(setup, row.kind, row.multiplier * READINGS[s.reading])
    return replace(case, key=f"{case.key}|dx={s.dx!r}|dy={s.dy!r}|{s.reading}")


def cases(ctx):
    return [_case(ctx, s, row) for s in setups() for row in paperdata.TABLE1]


@dataclass
class Scored:
    setup: SetUp
    spread: float  # RMS over the columns of the std of log(ours/paper) over the rows
    per_column: tuple[float, ...]
    medians: tuple[float, ...]  # median ours/paper per column
    log_ratios: np.ndarray  # (rows, columns)
    reproduces: bool
    up_to_scale: bool
    #: the spread without the row the physics cannot reach (Vmax_Lightning: Θ = 2.5 rad and
    #: payload errors of 15.8 m after a move the paper does not size)
    spread_without: float


@dataclass
class Data:
    scored: list[Scored]  # best first
    failed: int  # set-ups with a run the model rejected
    assumed: Scored | None  # the report's own set-up (L, move and reading of Table 1)


def score(s: SetUp, results) -> Scored | None:
    if not all(r.ok for r in results):
        return None
    logs = np.array([[math.log(getattr(r.metrics, c) / getattr(row, c)) for c in COLUMNS]
                     for row, r in zip(paperdata.TABLE1, results, strict=True)])  # fmt: skip
    sd = logs.std(axis=0)
    med = np.median(logs, axis=0)
    lim = math.log(WITHIN)
    keep = [i for i, row in enumerate(paperdata.TABLE1) if row.name != EXCLUDED]
    sd_without = logs[keep].std(axis=0)
    return Scored(s, float(np.sqrt(np.mean(sd**2))), tuple(float(x) for x in sd),
                  tuple(float(math.exp(m)) for m in med), logs,
                  bool(np.all(np.abs(logs) <= lim)),
                  bool(np.all(np.abs(logs - med) <= lim)),
                  float(np.sqrt(np.mean(sd_without**2))))  # fmt: skip


def compute(ctx) -> Data:
    scored, failed = [], 0
    for s in setups():
        sc = score(s, [ctx.result(_case(ctx, s, row)) for row in paperdata.TABLE1])
        if sc is None:
            failed += 1
        else:
            scored.append(sc)
    scored.sort(key=lambda x: x.spread)
    base = ctx.setup
    assumed = next((x for x in scored if x.setup.reading == "period"
                    and math.isclose(x.setup.length, base.length)
                    and math.isclose(x.setup.distance, base.distance)
                    and math.isclose(x.setup.angle, math.degrees(math.atan2(base.dy, base.dx)),
                                     abs_tol=0.6)), None)  # fmt: skip
    return Data(scored, failed, assumed)


def render(ctx, data: Data) -> list:
    from . import figures

    n = len(setups())
    best = data.scored[0]
    header = ("set-up", "spread (RMS of the std of ln ratio)", "maxTheta std", "maxErrorX std",
              "maxErrorY std", "median ours/paper: maxTheta, maxErrorX, maxErrorY",
              f"spread without {EXCLUDED}")
    top = [(x.setup.label(), num(x.spread), *(num(v) for v in x.per_column),
            ", ".join("×" + num(m) for m in x.medians), num(x.spread_without))
           for x in data.scored[:8]]  # fmt: skip
    if data.assumed is not None and data.assumed not in data.scored[:8]:
        a = data.assumed
        rank = data.scored.index(a) + 1
        top.append((f"the report's set-up (rank {rank}): {a.setup.label()}", num(a.spread),
                    *(num(v) for v in a.per_column),
                    ", ".join("×" + num(m) for m in a.medians),
                    num(a.spread_without)))  # fmt: skip
    rows = []
    for row, logs in zip(paperdata.TABLE1, best.log_ratios, strict=True):
        rows.append((row.name, *("×" + num(math.exp(v)) for v in logs),
                     *("×" + num(math.exp(v - math.log(m))) for v, m in
                       zip(logs, best.medians, strict=True))))  # fmt: skip
    ctx.write_csv("table1_setup.csv", ("length_m", "distance_m", "angle_deg", "reading",
                  "spread", *[f"std_{c}" for c in COLUMNS], *[f"median_ratio_{c}" for c in
                  COLUMNS], "reproduces", "reproduces_up_to_scale"),
                  [(x.setup.length, x.setup.distance, x.setup.angle, x.setup.reading, x.spread,
                    *x.per_column, *x.medians, x.reproduces, x.up_to_scale)
                   for x in data.scored])  # fmt: skip
    plt = figures.pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for reading, style in (("period", "o-"), ("radian", "s--")):
        ys = [min((x.spread for x in data.scored if x.setup.length == L
                   and x.setup.reading == reading), default=np.nan) for L in LENGTHS]
        ax.semilogx(LENGTHS, ys, style, ms=4, lw=1,
                    label=f"“w0” = {'2π/ω0' if reading == 'period' else '1/ω0'}")  # fmt: skip
    ax.set_xlabel("cable length L [m]")
    ax.set_ylabel("smallest spread over D and φ [ln ratio]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    name = figures.save(fig, ctx.out, "table1_setup.png")
    any_exact = [x for x in data.scored if x.reproduces]
    any_scale = [x for x in data.scored if x.up_to_scale]
    verdict = (
        f"Of the {n} set-ups ({len(data.scored)} scored, {data.failed} with a run the model "
        f"rejected), {len(any_exact)} reproduce the table (every maxTheta, maxErrorX and "
        f"maxErrorY within ×{num(WITHIN)} of the paper's) and {len(any_scale)} reproduce it up "
        f"to one scale per column (every ratio within ×{num(WITHIN)} of its column's median)."
    )
    if not any_scale:
        verdict += (" No set-up in the range explains the paper's numbers: the rows disagree "
                    "with each other by more than any cable, move or time unit can change.")
    worst = float(np.max(np.abs(best.log_ratios - np.log(best.medians))))
    alt = min(data.scored, key=lambda x: x.spread_without)
    keep = [i for i, row in enumerate(paperdata.TABLE1) if row.name != EXCLUDED]
    alt_worst = float(np.max(np.abs(alt.log_ratios[keep] - np.median(alt.log_ratios[keep],
                                                                       axis=0))))
    return [
        Text(
            "The paper states neither its cable length, nor its move, nor the unit of the "
            "durations its row names encode. Searched: L ∈ {"
            + ", ".join(num(v) for v in LENGTHS) + "} m, straight-line move D ∈ {"
            + ", ".join(num(v) for v in DISTANCES) + "} m in the direction φ ∈ {"
            + ", ".join(num(v) for v in ANGLES) + "}° from the rail (dx = D cos φ, dy = D sin φ), "
            "and a “w0” row lasting 2π/ω0 or 1/ω0: "
            f"{n} set-ups × {len(paperdata.TABLE1)} rows = {n * len(paperdata.TABLE1)} crane "
            "runs. Score: the spread of ln(ours/paper) over the rows (see the module's "
            "docstring, `cosim/paper/table1_setup.py`); the torque cost is left out."
        ),
        Text(
            f"Best fit: {best.setup.label()} — spread {num(best.spread)} (a factor "
            f"{num(math.exp(best.spread))} typical between rows), median ratios "
            + ", ".join(f"{c} ×{num(m)}" for c, m in zip(("maxTheta", "maxErrorX",
                        "maxErrorY"), best.medians, strict=True))
            + f"; after dividing by those medians the worst row is still off by "
              f"×{num(math.exp(worst))}. " + verdict
        ),  # fmt: skip
        Text(
            f"Without the row {EXCLUDED} (a swing of 2.5 rad and payload errors of 15.8 m, "
            f"which no straight move of the others' size gives), the best fit is "
            f"{alt.setup.label()}, spread {num(alt.spread_without)} (a factor "
            f"{num(math.exp(alt.spread_without))} typical between rows); the worst of the other "
            f"rows is still ×{num(math.exp(alt_worst))} away from its column's median ratio. "
            "Small swings scale with D/L at durations that follow 2π/ω0, so cable and move "
            "change the ratios of every row alike: only the reading of the durations and the "
            "direction (through maxErrorX/maxErrorY) move the rows against each other."
        ),
        Table(header, tuple(top), "The best-scoring set-ups (and the report's own)"),
        Table(("row", "maxTheta ours/paper", "maxErrorX", "maxErrorY",
               "maxTheta / column median", "maxErrorX / median", "maxErrorY / median"),
              tuple(rows), f"Every row at the best fit ({best.setup.label()})"),  # fmt: skip
        Figure(name, "Smallest spread of ln(ours/paper) against the cable length, for each "
                     "reading of the row names (minimised over the move's length and "
                     "direction)"),  # fmt: skip
    ]
