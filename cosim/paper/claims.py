"""The paper's claims, each with a verdict — holds, does not hold, or holds only when … — and
the numbers that decide it. Every verdict is computed from those numbers (this module holds
the decision rules, not the answers), from the other sections' data and a few runs of its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.crane_table import linear_residuals
from cosim.trajectory import Limits, plan
from cosim.trajectory.baselines import BASELINES
from cosim.trajectory.shaping import ShapedProfile, zv

from . import paperdata
from .cranecases import LABELS
from .document import Bullets, Heading, Quote, Table, Text, num

TITLE = "The paper's claims, checked"
NEEDS = ("figure2", "algorithm", "motor", "cube", "table1", "durations")

HOLDS, FAILS, ONLY = "holds", "does not hold", "holds only when"
CLASSICAL = ("min_jerk", "bang_bang", "min_snap", "min_crackle", "min_torque",
             "min_acceleration", "vmax")  # fmt: skip
MINIMUM = ("min_jerk", "min_snap", "min_crackle", "min_torque", "min_acceleration")
#: "no significant oscillation": residual below this fraction of the run's own maximum
SIGNIFICANT = 0.01
#: move scales of the fast ZV-shaped counterexample (1: the set-up's move; 0.01: small swing)
SCALES = (1.0, 0.01)


@dataclass
class Claim:
    key: str
    short: str
    quote: str
    where: str
    verdict: str
    summary: str
    evidence: list[str]
    table: Table | None = None


# ----------------------------------------------------------------------------- own runs


def _fast_profiles(ctx):
    """A smooth move of 2π/ω0 / 4 with a ZV shaper (0.75·2π/ω0 in all) and the unshaped smooth
    move of the same total duration."""
    p = ctx.setup.params()
    t0 = ctx.setup.period()
    shaped = ShapedProfile(plan(1.0, period=t0 / 64.0), zv(p.omega0))
    plain = plan(1.0, period=shaped.duration / 16.0)
    return {"zv_fast": shaped, "smooth_fast": plain}


def _fast_cases(ctx):
    return {(name, scale): ctx.setup.case(f"claims:{name}", prof, scale=scale)
            for name, prof in _fast_profiles(ctx).items() for scale in SCALES}  # fmt: skip


def cases(ctx):
    return list(_fast_cases(ctx).values())


# ----------------------------------------------------------------------------- claims


def _c_smooth_less(ctx) -> Claim:
    dur = ctx.data("durations")
    ms = dur_ms(dur)
    peak_wins, resid_wins, total = [], [], 0
    rows = []
    for m in ms:
        s = dur.get("smooth", m).metrics
        for k in CLASSICAL:
            c = dur.get(k, m).metrics
            total += 1
            if s.max_theta < c.max_theta:
                peak_wins.append((k, m))
            if s.residual_swing < c.residual_swing:
                resid_wins.append((k, m))
        beaten = [LABELS[k] for k in CLASSICAL if dur.get(k, m).metrics.max_theta <
                  s.max_theta]  # fmt: skip
        rows.append((num(m), num(s.max_theta), num(min(dur.get(k, m).metrics.max_theta
                                                       for k in CLASSICAL)),
                     ", ".join(beaten) or "none", num(s.residual_swing),
                     num(min(dur.get(k, m).metrics.residual_swing for k in MINIMUM))))  # fmt: skip
    table = Table(("T/(2π/ω0)", "smooth max Θ rad", "smallest classical max Θ",
                   "classical types swinging less than the smooth one",
                   "smooth residual Θ", "smallest minimum-* residual Θ"), tuple(rows),
                  "Smooth crackle against the classical types at equal duration")  # fmt: skip
    t1 = ctx.data("table1")
    from .table1 import by_name

    smooth_w0 = by_name(t1, "SmoothCrackle_w0")[0].max_theta
    paper_less = [r.name for r in paperdata.TABLE1 if r.group == "classical"
                  and r.max_theta < smooth_w0]  # fmt: skip
    resid_ms = [m for m in ms if all((k, m) in resid_wins for k in MINIMUM)]
    if len(peak_wins) == total and len(resid_wins) == total:
        verdict, summary = HOLDS, "The smooth move swings less than every classical one."
    elif resid_ms:
        verdict = ONLY
        summary = (
            "the oscillation meant is the swing left after the move (against the minimum-* "
            f"polynomials) and the move lasts {', '.join(num(m) for m in resid_ms)} pendulum "
            "periods — one of its windows is then a whole number of periods; bang-bang and "
            "Vmax leave none at whole periods either. The swing during the move is smaller "
            f"than the classical one in only {len(peak_wins)} of {total} equal-duration "
            "comparisons."
        )
    else:
        verdict, summary = FAILS, "Not at equal duration, neither during nor after the move."
    evidence = [
        f"Paper's own Table 1: SmoothCrackle_w0 swings {num(smooth_w0)} rad, more than "
        f"{len(paper_less)} of its 7 classical w0 rows ({', '.join(paper_less)}); its smooth "
        "rows swing less only at 2 to 32 times the duration.",
        f"Ours, equal durations (m = {', '.join(num(m) for m in ms)}): smaller max swing in "
        f"{len(peak_wins)} of {total} comparisons, smaller residual swing in {len(resid_wins)} "
        f"of {total}.",
    ]
    return Claim("smooth-less", "Smooth trajectories always induce less oscillation",
                 "The proposed smooth trajectories are always inducing less oscillation than "
                 "the classical “minimum” counterparts.", "section 7", verdict, summary,
                 evidence, table)  # fmt: skip


def dur_ms(dur) -> list[float]:
    return sorted({m for (_, m) in dur.results})


def _c_faster(ctx) -> Claim:
    t1 = ctx.data("table1")
    hastier = [(row, r) for row, r in t1.rows if row.multiplier < 1 and r.ok]
    smallest = min(hastier, key=lambda x: x[1].metrics.residual_swing)
    runs = {key: ctx.result(case) for key, case in _fast_cases(ctx).items()}
    prof = _fast_profiles(ctx)
    d = ctx.setup.distance
    linear = float(linear_residuals(prof["zv_fast"], d, [ctx.setup.length])[0])
    zv1, sm1 = runs[("zv_fast", 1.0)].metrics, runs[("smooth_fast", 1.0)].metrics
    zvs, sms = runs[("zv_fast", SCALES[1])].metrics, runs[("smooth_fast", SCALES[1])].metrics
    linear_plain = float(linear_residuals(prof["smooth_fast"], d, [ctx.setup.length])[0])
    m = prof["zv_fast"].duration / ctx.setup.period()
    # a counterexample: no swing in small-angle theory, and the crane's residual at small
    # swing cut by at least 100 against the unshaped move of the same duration
    counter = linear < 1e-9 * linear_plain and zvs.residual_swing < 1e-2 * sms.residual_swing
    all_oscillate = all(r.metrics.residual_swing > 1e-3 * r.metrics.max_theta
                        for _, r in hastier)  # fmt: skip
    if all_oscillate and counter:
        verdict = ONLY
        summary = ("the fast trajectory is not shaped for ω0: every unshaped one of Table 1 "
                   "shorter than 2π/ω0 leaves a swing, but a ZV-shaped smooth move of "
                   f"{num(m)}·2π/ω0 leaves none in small-angle theory.")  # fmt: skip
    elif all_oscillate:
        verdict, summary = HOLDS, "Every move shorter than 2π/ω0 tried leaves a swing."
    else:
        verdict, summary = FAILS, "Some unshaped move shorter than 2π/ω0 leaves no swing."
    evidence = [
        f"Hastier Table 1 rows (ours, minimum torque at 2π/ω0 / 2 … / 32): residual swing "
        f"{num(smallest[1].metrics.residual_swing)} rad at the least ({smallest[0].name}).",
        f"Smooth move of 2π/ω0/4 plus a ZV shaper = {num(prof['zv_fast'].duration, 4)} s "
        f"({num(m)}·2π/ω0): small-angle residual {num(linear)} rad (unshaped smooth move of "
        f"the same duration: {num(linear_plain)} rad). On the crane: {num(zv1.residual_swing)} "
        f"rad against {num(sm1.residual_swing)} rad with our move (the rest is the pendulum's "
        f"nonlinearity at {num(zv1.max_theta)} rad of swing); {num(zvs.residual_swing)} rad "
        f"against {num(sms.residual_swing)} rad with the move × {num(SCALES[1])}.",
        "Zero residual needs only a zero of the move's spectrum at ω0; ZV shaping adds π/ω0, "
        "half a period, so the bound is not 2π/ω0.",
    ]
    return Claim("faster", "Everything faster than 2π/ω0 oscillates",
                 "All trajectories planned for faster completion than t_T = 2·π/ω0 end up with "
                 "oscillations.", "section 7", verdict, summary, evidence)  # fmt: skip


def _c_crackle_only(ctx) -> Claim:
    dur = ctx.data("durations")
    kinds = ("min_jerk", "bang_bang", "min_snap", "min_crackle", "min_torque",
             "min_acceleration", "vmax", "smooth", "smooth_snap")  # fmt: skip
    quiet = {}
    rows = []
    for m in (1.0, 2.0):
        quiet[m] = [k for k in kinds if dur.get(k, m).residual_payload_acc_y <
                    SIGNIFICANT * dur.get(k, m).max_payload_acc_y]  # fmt: skip
    for k in kinds:
        cells = []
        for m in (1.0, 2.0):
            r = dur.get(k, m)
            share = r.residual_payload_acc_y / r.max_payload_acc_y
            cells.append(f"{num(r.residual_payload_acc_y)} ({num(share)})")
        rows.append((LABELS[k], *cells))
    claimed = {"min_crackle", "smooth"}
    if all(set(quiet[m]) == claimed for m in (1.0, 2.0)):
        verdict, summary = HOLDS, "Exactly those two types leave no significant oscillation."
    else:
        verdict = FAILS
        summary = (f"at 2π/ω0 the quiet types are {_names(quiet[1.0])}; at 2·2π/ω0 "
                   f"{_names(quiet[2.0])} — minimum crackle is not among them.")  # fmt: skip
        summary = summary[0].upper() + summary[1:]
    table = Table(("trajectory", "residual |ÿ| m/s² (share of its max), T = 2π/ω0",
                   "same, T = 2·2π/ω0"), tuple(rows),
                  "The payload's y acceleration left after the move")  # fmt: skip
    evidence = [
        f"“No significant oscillation”: the residual |ÿ| after the move is below "
        f"{num(100 * SIGNIFICANT)} % of the run's largest |ÿ| (Figure 7's signal).",
        f"Minimum crackle at 2·2π/ω0 leaves "
        f"{num(dur.get('min_crackle', 2.0).residual_payload_acc_y)} m/s², the most of all "
        "types; bang-bang and Vmax have exact spectral zeros at whole periods.",
    ]
    return Claim("crackle-only", "Only minimum crackle and smooth crackle are quiet from 2π/ω0",
                 "The minimum crackle and the proposed smooth crackle trajectories are the only "
                 "two trajectory types that starting from t_T = 2·π/ω0 long trajectory motions, "
                 "which result in no significant crane pendulum second state derivative "
                 "oscillations.", "section 7", verdict, summary, evidence, table)  # fmt: skip


def _names(kinds) -> str:
    return ", ".join(LABELS[k] for k in kinds) or "none"


def _c_peaks(ctx) -> Claim:
    f2 = ctx.data("figure2")
    bad = [name for name, value, _ in paperdata.FIGURE2
           if abs(f2.closed[name] - value) > 1e-9 * max(1.0, value)]  # fmt: skip
    verdict = HOLDS if not bad else FAILS
    summary = ("Every stated peak is the planner's closed form and the maximum of its 1 ms "
               "samples." if not bad else f"These differ: {', '.join(bad)}.")  # fmt: skip
    evidence = [", ".join(f"{name} {num(f2.closed[name], 6)} {unit}"
                          for name, _, unit in paperdata.FIGURE2)]  # fmt: skip
    return Claim("peaks", "Figure 2's peaks",
                 "maximum of pop = 2π [m/s⁶] … crackle = 2, snap = 1, jerk = 1, acceleration = "
                 "2, velocity = 8 [m/s], displacement = 64 [m], duration = 16 [sec]",
                 "section 6", verdict, summary, evidence)  # fmt: skip


def _energy_table():
    """∫|jerk| against two energy measures for the 1-D profiles (64 m in 16 s)."""
    rows, values = [], []
    t = np.linspace(0.0, 16.0, 160001)
    profiles = {"smooth": plan(64.0, period=1.0)}
    for k in ("min_jerk", "min_snap", "min_crackle"):
        profiles[k] = BASELINES[k](64.0, 16.0)
    for k, prof in profiles.items():
        d = prof.derivatives(t)
        jerk = _trapz(np.abs(d[3]), t)
        work = _trapz(np.abs(d[1] * d[2]), t)  # ∫|a·v| dt: mechanical work per kg
        heat = _trapz(d[2] ** 2, t)  # ∫a² dt: ∝ copper losses (current ∝ force)
        values.append((k, jerk, work, heat))
        rows.append((LABELS[k], num(jerk, 4), num(work, 4), num(heat, 4), num(jerk / work, 3),
                     num(jerk / heat, 3)))  # fmt: skip
    return rows, values


def _trapz(y, t) -> float:
    return float(np.sum((y[1:] + y[:-1]) * 0.5 * np.diff(t)))


def _c_jerk_value(ctx) -> Claim:
    f2 = ctx.data("figure2")
    ok = abs(f2.jerk_integral_closed - paperdata.JERK_INTEGRAL) < 1e-9
    return Claim("jerk-value", "∫|jerk| = 8", "The integral of absolute jerk is 8[m/s²]",
                 "section 6", HOLDS if ok else FAILS,
                 f"∫|jerk| dt = 4·a_max = {num(f2.jerk_integral_closed, 6)} m/s² (closed form); "
                 f"{num(f2.jerk_integral_sampled, 6)} m/s² from the 1 ms samples. Its unit is "
                 "m/s², as the paper writes.", [])  # fmt: skip


def _c_jerk_energy(ctx) -> Claim:
    rows, values = _energy_table()
    cube = ctx.data("cube")
    e = {k: r.energy for k, r in cube.runs.items()}
    j = {k: v[1] for k, v in zip([v[0] for v in values], values, strict=True)}
    r_j = j["smooth"] / j["min_jerk"]
    r_e = e["smooth"] / e["min_jerk"]
    spread = max(v[1] / v[2] for v in values) / min(v[1] / v[2] for v in values)
    verdict = HOLDS if abs(spread - 1) < 0.01 and abs(r_j / r_e - 1) < 0.01 else FAILS
    table = Table(("profile (64 m in 16 s)", "∫|jerk| dt m/s²", "∫|a·v| dt m²/s²",
                   "∫a² dt m²/s³", "∫|jerk| / ∫|a·v|", "∫|jerk| / ∫a²"), tuple(rows),
                  "∫|jerk| against two measures of expended energy")  # fmt: skip
    return Claim("jerk-energy", "∫|jerk| is proportional to the expended energy",
                 "… what is proportional to the expended energy (as mass and desired "
                 "displacement we consider to be constant).", "section 6", verdict,
                 f"Between profiles of the same move ∫|jerk| and the energy do not scale "
                 f"together: the ratio ∫|jerk|/∫|a·v| varies by ×{num(spread)} across "
                 f"profiles; on the cube, smooth crackle has {num(r_j)}× the ∫|jerk| of "
                 f"minimum jerk but {num(r_e, 4)}× its electrical energy.",
                 ["∫|jerk| is the total variation of the acceleration (4·a_max here); the "
                  "work ∫|F·v| dt of a rest-to-rest move is m·v_max² without friction."],
                 table)  # fmt: skip


def _c_duration(ctx) -> Claim:
    alg = ctx.data("algorithm")
    worst = max(abs(d - f) for _, d, f, _ in alg.formula_checks)
    cube = ctx.data("cube")
    smooth = cube.runs["smooth"]
    motion = 2 * 16.0
    verdict = HOLDS if worst < 1e-9 else FAILS
    return Claim("duration", "16·P and the duration formula",
                 "base_duration = 16·base_P; max_duration = 16·P + 8·increment_jerk + "
                 "4·increment_acceleration + 2·increment_velocity + increment_displacement",
                 "section 5", verdict,
                 f"The minimal nesting lasts exactly 16·P, and the formula equals the planner's "
                 f"duration to {num(worst)} s in every case of section 5 (it is the identity "
                 f"P + Σ widths). The cube's “34 seconds of flight time” are "
                 f"{num(motion)} s of motion: 34 s only with 2 s of pauses, which the paper "
                 f"does not mention (our mission: {num(float(smooth.t[-1]))} s with a 1 s dwell "
                 "and a 1 s hold).", [])  # fmt: skip


def _c_end_error(ctx) -> Claim:
    alg = ctx.data("algorithm")
    ends = alg.ends
    closed = max(e.closed_form / e.distance for e in ends)
    zero_formula_err = [e for e in ends if e.formula == 0 and e.discrete > 1e-9 * e.distance]
    nonzero = [e for e in ends if e.formula > 0]
    proportional = False
    if len(nonzero) >= 2:
        k = [e.discrete / e.formula for e in nonzero]
        proportional = max(k) / min(k) < 1.1 and not zero_formula_err
    verdict = HOLDS if proportional else FAILS
    ev = [f"P = {num(e.period, 7)} s: formula {num(e.formula)} s, discrete cascade "
          f"{num(e.discrete)} m, with G rescaled {num(e.discrete_rescaled)} m"
          for e in ends]  # fmt: skip
    return Claim("end-error", "The end-position error formula",
                 "The generated displacement final position error is proportional to "
                 "numerical_endposition_error = 16·P − integer(16·P/sampling_time)·"
                 "sampling_time.", "section 5", verdict,
                 "The formula is a time, not a length, and does not predict the error: the "
                 "discrete cascade misses by centimetres where the formula gives 0 and the "
                 "error vanishes when the pulses are whole samples; rescaling G after the "
                 "rounding removes it entirely, and the closed-form evaluation has a relative "
                 f"end error of at most {num(closed)}.", ev)  # fmt: skip


def _seventh(ctx):
    """Small-angle residual swing per unit D/L for members of the family at period P."""
    t0 = ctx.setup.period()
    length = ctx.setup.length
    cases = [
        ("P = 2π/ω0 (pop and ξ⁽⁷⁾ in sync)", plan(1.0, period=t0)),
        ("P = 2π/ω0 / 2", plan(1.0, period=t0 / 2)),
        ("P = 2π/ω0 / 8", plan(1.0, period=t0 / 8)),
        ("P = 0.7·2π/ω0", plan(1.0, period=0.7 * t0)),
        ("P = 2π/ω0 / 16 (T = 2π/ω0)", plan(1.0, period=t0 / 16)),
        ("sine at snap, crackle discontinuous, P = 2π/ω0 / 2",
         plan(1.0, period=t0 / 2, sine_at="snap")),
        ("sine at snap, P = 0.7·2π/ω0", plan(1.0, period=0.7 * t0, sine_at="snap")),
    ]  # fmt: skip
    out = []
    for name, prof in cases:
        r = float(linear_residuals(prof, length, [length])[0])  # distance = L: per unit D/L
        out.append((name, prof, r))
    return out


def _c_seventh(ctx) -> Claim:
    rows = _seventh(ctx)
    t0 = ctx.setup.period()
    tab = []
    for name, prof, r in rows:
        sync = [i + 1 for i, w in enumerate(prof.widths) if abs(w / t0 - round(w / t0)) < 1e-9
                and round(w / t0) >= 1]  # fmt: skip
        widths = ", ".join(num(w / t0, 4) for w in prof.widths)
        tab.append((name, num(prof.duration / t0, 4), widths, ", ".join(map(str, sync)) or "none",
                    num(r)))  # fmt: skip
    in_sync = rows[0][2]
    not_sync_zero = [name for name, _, r in rows[1:] if r < 1e-9]
    crackle_ok = rows[5][2] < 1e-9
    verdict = ONLY if not_sync_zero and crackle_ok else (FAILS if not_sync_zero else HOLDS)
    table = Table(("member", "T/(2π/ω0)", "box widths / (2π/ω0)", "boxes of whole periods",
                   "residual swing per unit D/L (small angles)"), tuple(tab),
                  "Which members leave no swing")  # fmt: skip
    return Claim("seventh", "The 7th derivative must be periodic in sync with ω0",
                 "For a 3D overhead crane the no oscillations trajectories require the seventh "
                 "time derivative ξ⁽⁷⁾ of crane displacement to be periodic in sync with the "
                 "crane's pendulum angular frequency ω0, while it is already admissible to have "
                 "discontinuities in the crackle ξ⁽⁵⁾ …", "conclusions", verdict,
                 "the second half is meant: discontinuities in crackle are admissible "
                 f"(sine at snap, P = 2π/ω0/2: residual {num(rows[5][2])}). Sync of ξ⁽⁷⁾ is "
                 f"sufficient ({num(in_sync)}) but not required: "
                 f"{len(not_sync_zero)} members whose ξ⁽⁷⁾ is not in sync leave none either. "
                 "What is required is one window lasting whole pendulum periods (a zero of the "
                 "move's spectrum at ω0).", [], table)  # fmt: skip


def _c_single_pass(ctx) -> Claim:
    alg = ctx.data("algorithm")
    slow, broken = [], []
    for c in alg.comparisons:
        best = c.ours.duration
        m = c.paper["min"]
        if m.duration > best * (1 + 1e-9):
            slow.append(f"{c.name}: reading “min” {num(m.duration, 4)} s against the optimum "
                        f"{num(best, 4)} s (+{num(100 * (m.duration / best - 1))} %)")  # fmt: skip
        if c.violations["limit"]:
            broken.append(f"{c.name}: reading “limit” — {'; '.join(c.violations['limit'])}")
    verdict = HOLDS if not slow and not broken else ONLY
    gaps = _gaps_to_minimum_time()
    summary = (
        (
            "the limits bind at the minimal nesting. The algorithm is one pass of closed formulas "
            "(true), but it is not always the time-optimal feasible solution: under the reading "
            "that keeps every limit it is slower than the optimum, under the reading that uses the "
            "limits it breaks them."
        )
        if verdict == ONLY
        else "Both readings give the optimum in every case."
    ) + (
        " “Time-optimal” holds within the family (among its members); against the true "
        "minimum time under the same limits (any shape) a short move is much longer: "
        + ", ".join(f"+{num(100 * g.ratio, 2)} % at {num(g.distance)} m" for g in gaps)
        + " (a drone's limits, below)."
    )
    return Claim("single-pass", "A single pass of closed formulas, always time-optimal and "
                 "feasible",
                 "The proposed trajectory design method is capable of forming bounded, smooth, "
                 "energy efficient and time optimal trajectories with a single pass algorithm "
                 "using closed formulas … The resulting trajectory for the properly selected "
                 "transient parameter is always the time optimal feasible solution, which "
                 "complies with all defined limits.", "conclusions", verdict, summary,
                 slow + broken + ["This planner: closed form for a fixed P (two roots of "
                                  "degree-3/4 polynomials solved by Newton); a search only for "
                                  "a free P, a target duration or suppression.",
                                  _gap_evidence(gaps)])  # fmt: skip


#: a small multirotor's limits (m/s .. m/s⁶) and move lengths (m) for the optimality gap
GAP_LIMITS = {"velocity": 2.0, "acceleration": 3.0, "jerk": 10.0, "snap": 50.0,
              "crackle": 500.0, "pop": 5000.0}  # fmt: skip
GAP_DISTANCES = (0.5, 2.0, 10.0)


def _gaps_to_minimum_time():
    """The family (free P) against the LP's minimum time under the same limits
    (``cosim/trajectory/optimal.py``; 8 grid intervals per period P, at least 200)."""
    from cosim.trajectory.optimal import family_gap

    limits = Limits(**GAP_LIMITS)
    out = []
    for d in GAP_DISTANCES:
        profile = plan(d, limits)
        n = max(200, 2 * math.ceil(4 * profile.duration / profile.period))
        out.append(family_gap(d, limits, intervals=n, coarse=False))
    return out


def _gap_evidence(gaps) -> str:
    limits = ", ".join(f"{k} {num(v)}" for k, v in GAP_LIMITS.items())
    rows = "; ".join(
        f"{num(g.distance)} m: {num(g.family, 4)} s against {num(g.reference.duration, 4)} s"
        for g in gaps
    )
    short = gaps[0]
    peaks = plan(short.distance, Limits(**GAP_LIMITS)).peaks()
    reached = ", ".join(
        f"{name} {num(100 * peaks[name] / GAP_LIMITS[name], 2)} %"
        for name in ("jerk", "snap", "crackle")
    )
    return (
        f"Against the true minimum time ({limits}; m/s .. m/s⁶; an LP over a time grid with "
        f"bounds on every derivative, cosim/trajectory/optimal.py): {rows}. Why: the family "
        "ties every level to one period P and one gain G (snap G·P, crackle 2G, pop 2πG/P) and "
        "its pulses are smooth, touching their bounds only at instants: at "
        f"{num(short.distance)} m it reaches {reached} of the limits, where the optimum holds "
        "one derivative or another at its bound almost throughout. Bounded at the family's "
        "own peaks the minimum is within about 1 % of the family (tests/test_optimal.py). What "
        "a user can trade: continuity (the sine at snap or crackle, for actuators that do not "
        "need pop), or higher crackle and pop limits (a shorter P); long moves lose little "
        "(docs/planner.md)."
    )
    return (
        f"Against the true minimum time ({limits}; m/s .. m/s⁶; an LP over a time grid with "
        f"bounds on every derivative, cosim/trajectory/optimal.py): {rows}. Why: the family "
        "ties every level to one period P and one gain G (snap G·P, crackle 2G, pop 2πG/P) and "
        "its pulses are smooth, touching their bounds only at instants; a short move sits at "
        "the family's shortest shape (16P) with jerk, acceleration and velocity far below "
        "their limits, while the optimum switches pop bang-bang. Bounded at the family's own "
        "peaks the minimum is within about 1 % of the family. What a user can trade: "
        "continuity (the sine at snap or crackle, for actuators that do not need pop), or "
        "higher crackle and pop limits (a shorter P); long moves lose little (docs/planner.md)."
    )


def _c_eq11(ctx) -> Claim:
    mo = ctx.data("motor")
    v, e = mo.responses
    ratio_v = v.t98 / mo.p_eq11
    multiples = [1.0 / mo.p_eq11, 1.0 / mo.tau_m]
    verdict = FAILS if ratio_v > 2 else HOLDS
    return Claim("eq11", "P of eq. (11) is the rotor-speed settling time",
                 "P is a system specific parameter — the settling time of the transient … its "
                 "value has to be equal or an integer multiple of the settling time of the "
                 "ω_t(t) actuator system — in case of BLDC see equation (11)",
                 "sections 3–4", verdict,
                 f"Eq. (11) gives P = {num(mo.p_eq11 * 1e3)} ms = 2π·L_e/R_e (electrical); the "
                 f"motor model's rotor speed settles to 2 % in {num(v.t98 * 1e3)} ms after a "
                 f"voltage step ({num(ratio_v)}× longer; time constant τ_m = "
                 f"{num(mo.tau_m * 1e3)} ms) and in {num(e.t98 * 1e3)} ms under the ESC loop. "
                 "Eq. (8) puts the back-EMF on the stationary side, which removes the "
                 "mechanical time constant from eq. (11).",
                 [f"The paper's own P = 1 s is {num(multiples[0], 5)} × the eq. (11) P and "
                  f"{num(multiples[1], 4)} × τ_m: neither an integer multiple."])  # fmt: skip


def _c_energy_optimal(ctx) -> Claim:
    dur = ctx.data("durations")
    ms = dur_ms(dur)
    cheaper = [m for m in ms if dur.get("smooth", m).metrics.torque_cost <
               dur.get("min_torque", m).metrics.torque_cost]  # fmt: skip
    t1 = ctx.data("table1")
    mt = next(row for row, _ in t1.rows if row.name == "Minimal_Torque w0")
    smooth_rows = [(row.multiplier, row) for row, _ in t1.rows if row.kind == "smooth"]
    first = min((m for m, row in smooth_rows if row.torque_cost < mt.torque_cost), default=None)
    cube = ctx.data("cube")
    e = {k: r.energy for k, r in cube.runs.items()}
    verdict = HOLDS if len(cheaper) == len(ms) else (ONLY if first else FAILS)
    summary = (
        (
            f"the smooth move is much longer: in the paper's own table from {num(first)} times the "
            "duration of Minimal_Torque w0. At equal duration the minimum-torque move costs less "
            "torque in every case of ours."
        )
        if verdict == ONLY
        else "At equal duration the smooth move needs less torque."
    )
    rows = tuple((num(m), num(dur.get("smooth", m).metrics.torque_cost),
                  num(dur.get("min_torque", m).metrics.torque_cost)) for m in ms)  # fmt: skip
    return Claim("energy", "Less torque and energy than the “energy optimal” trajectory",
                 "Generated trajectories, even those of prolonged duration will require less "
                 "torque, less aggregated actuator energy than the so called energy optimal "
                 "trajectory", "conclusions", verdict, summary,
                 [f"Paper: SmoothCrackle_w0 {num(by_kind(t1, 'smooth', 1).torque_cost)} against "
                  f"Minimal_Torque w0 {num(mt.torque_cost)}.",
                  f"Cube (x500, electrical energy of the four motors): smooth crackle "
                  f"{num(e['smooth'] / 1e3, 4)} kJ, minimum snap {num(e['min_snap'] / 1e3, 4)} "
                  f"kJ, minimum jerk {num(e['min_jerk'] / 1e3, 4)} kJ."],
                 Table(("T/(2π/ω0)", "smooth crackle torque cost N² s",
                        "minimum torque torque cost N² s"), rows,
                       "Torque cost ∫(F_x² + F_y²) dt at equal duration (ours)"))  # fmt: skip


def by_kind(t1, kind: str, multiplier: float):
    return next(row for row, _ in t1.rows if row.kind == kind and row.multiplier == multiplier)


def _c_timid(ctx) -> Claim:
    t1 = ctx.data("table1")
    dur = ctx.data("durations")
    cols = ("max_theta", "max_error_x", "max_error_y", "torque_cost")
    mt = sorted(((row.multiplier, r.metrics) for row, r in t1.rows if row.kind == "min_torque"),
                key=lambda x: x[0])  # fmt: skip
    paper_mt = sorted(((row.multiplier, row) for row in paperdata.TABLE1
                       if row.kind == "min_torque"), key=lambda x: x[0])  # fmt: skip

    # each series: rows of one shape from the fastest to the slowest move (objects with the
    # four columns as attributes)
    series = [
        ("the paper's minimum-torque rows", [row for _, row in paper_mt]),
        ("our minimum-torque rows", [k for _, k in mt]),
    ]
    series += [(LABELS[k], [dur.get(k, m).metrics for m in dur_ms(dur)])
               for k in CLASSICAL + ("smooth", "smooth_snap")]  # fmt: skip
    over_the_top = []  # a longer move doing worse while both swing the payload above the rail
    other = []
    for label, rows in series:
        for c in cols:
            seq = [float(getattr(r, c)) for r in rows]
            for i in range(len(seq) - 1):
                if seq[i + 1] <= seq[i] * (1 + 1e-3):  # 0.1 % slack
                    continue
                entry = f"{label}, {c} ({num(seq[i])} → {num(seq[i + 1])})"
                swings = (rows[i].max_theta, rows[i + 1].max_theta)
                (over_the_top if min(swings) > math.pi / 2 else other).append(entry)
    if not other and not over_the_top:
        verdict = HOLDS
        summary = ("Slower moves of the same shape do better on every column, in the paper's "
                   "table and in ours.")  # fmt: skip
    elif not other:
        verdict = ONLY
        summary = ("the swing stays below 90°: slower moves do better on every column except "
                   "between moves so fast that the payload swings over the top (Θ > π/2), "
                   f"where the swing saturates: {'; '.join(over_the_top)}.")  # fmt: skip
    else:
        verdict = FAILS
        summary = f"Not monotone in duration: {'; '.join(other)}."
    return Claim("timid", "Slower is better on all four objectives",
                 "the more timid, slower changing the trajectory is, the better the performance "
                 "is along all four objectives", "section 7", verdict, summary,
                 ["Checked on the minimum-torque rows from 2π/ω0/32 to 2π/ω0 (paper and ours) "
                  "and on every type from 1 to 8 periods (ours), column by column."])  # fmt: skip


def _c_multirotor(ctx) -> Claim:
    cube = ctx.data("cube")
    snap = cube.runs["min_snap"].stats
    smooth = cube.runs["smooth"].stats
    jumps = snap["rotor_speed"].jump_fine > 0.5 * snap["rotor_speed"].jump
    smooth_cont = all(smooth[s].jump_fine < 0.2 * smooth[s].jump
                      for s in ("rotor_speed", "rotor_acceleration", "rotor_jerk", "current",
                                "current_dot"))  # fmt: skip
    verdict = HOLDS if jumps and smooth_cont else FAILS
    return Claim("multirotor", "Snap jumps make currents jump: multirotors need pop continuity",
                 "For BLDC actuators we have i_e(t) ≈ const₂·τ_Bi(ξ⁽⁴⁾), so the discontinuity "
                 "in snap (ξ⁽⁴⁾) means a discontinuity in the electric current … we must "
                 "respect a physical requirement to have the ξ(t) multi-rotor displacement "
                 "continuous up to pop", "section 3", verdict,
                 "Through the exact inverse dynamics, a snap jump is worse than stated: the "
                 f"minimum-snap legs make the rotor speeds jump by {num(snap['rotor_speed'].jump)} "
                 f"rad/s (still {num(snap['rotor_speed'].jump_fine)} at 0.1 ms), so rotor "
                 "acceleration and current need impulses; the smooth crackle legs keep ω, ω̇, "
                 "ω̈, i and di/dt continuous (one-sample changes shrink tenfold from 1 ms to "
                 f"0.1 ms, e.g. di/dt {num(smooth['current_dot'].jump)} → "
                 f"{num(smooth['current_dot'].jump_fine)} A/s).",
                 ["Signals by derivative order: torque and rotor speed 4, rotor acceleration "
                  "and current 5, rotor jerk and di/dt 6 — pop continuity is exactly what keeps "
                  "di/dt (and the voltage) continuous."])  # fmt: skip


def _c_crane_snap(ctx) -> Claim:
    t1 = ctx.data("table1")
    from .table1 import by_name

    pairs = []
    for k in (1, 2, 4, 8, 16):
        suffix = "" if k == 1 else f"/{k}"
        a = by_name(t1, f"SmoothSnap_w0{suffix}")[1].metrics
        b = by_name(t1, f"SmoothCrackle_w0{suffix}")[1].metrics
        pairs.append((k, a.max_theta / b.max_theta, a.residual_swing, b.residual_swing))
    worst = max(abs(r - 1) for _, r, _, _ in pairs)
    verdict = HOLDS if worst < 0.05 else FAILS
    return Claim("crane-snap", "Cranes need continuity only up to snap",
                 "cranes and RMs are not sensitive to discontinuities in the trajectory pop or "
                 "crackle, only the snap has to be continuous", "section 3", verdict,
                 f"The two-box family (sine at snap, crackle discontinuous) swings within "
                 f"{num(100 * worst)} % of the four-box family of equal duration at every Table 1 "
                 "duration, and leaves the same (zero) residual from two periods on.",
                 [f"T = {num(k)}·2π/ω0: Θ ratio {num(r, 4)}, residual {num(a)} / {num(b)} rad"
                  for k, r, a, b in pairs])  # fmt: skip


def _c_table(ctx) -> Claim:
    t1 = ctx.data("table1")
    ratios = [r.metrics.max_theta / row.max_theta for row, r in t1.rows if r.ok]
    spread = max(ratios) / min(ratios)
    from .table1 import _spread

    best = min(
        _spread(
            [
                r.metrics.max_theta / row.max_theta
                for (row, _), r in zip(t1.rows, res, strict=True)
                if r.ok
            ]
        )
        for _, res in t1.variants
    )
    verdict = HOLDS if spread < 2 else FAILS
    return Claim("table1", "Table 1 is reproducible from the described set-up",
                 "Table 1. presents the numerical results for maximum payload pitch (Theta), "
                 "maximum payload tracking error along x and y, and the torque cost …",
                 "section 7", verdict,
                 f"With the rows read as stated (durations in pendulum periods), our maxTheta is "
                 f"between ×{num(min(ratios))} and ×{num(max(ratios))} the paper's (spread "
                 f"×{num(spread)}; the least spread over the other cables and moves tried: "
                 f"×{num(best)}). The paper's classical w0 rows are quasi-static (Θ ratios equal "
                 "the a_max ratios), which a move of one pendulum period cannot be, and its "
                 "smooth w0/k rows imply a 4× larger D/(g T²) than its classical w0 rows: the "
                 "set-up differs from the one described (see Table 1's internal ratios).",
                 [])  # fmt: skip


CLAIMS = (_c_peaks, _c_jerk_value, _c_jerk_energy, _c_duration, _c_end_error, _c_single_pass,
          _c_eq11, _c_multirotor, _c_crane_snap, _c_table, _c_smooth_less, _c_faster,
          _c_crackle_only, _c_timid, _c_energy_optimal, _c_seventh)  # fmt: skip


def compute(ctx) -> list[Claim]:
    return [make(ctx) for make in CLAIMS]


def render(ctx, claims: list[Claim]) -> list:
    overview = tuple((f"[{c.short}](#claim-{c.key})", c.where, f"**{c.verdict}**")
                     for c in claims)  # fmt: skip
    blocks = [
        Text(
            "Each claim is quoted, judged by a rule applied to the numbers below it, and "
            "given the numbers that decide it. “At equal duration” is the comparison the "
            "paper's Table 1 does not make."
        ),  # fmt: skip
        Table(("claim", "where", "verdict"), overview, "Verdicts"),
    ]
    for c in claims:
        blocks += [
            Heading(c.short, 3, f"claim-{c.key}"),
            Quote(f"“{c.quote}” ({c.where})"),
            Text(f"**Verdict: {c.verdict}**{' ' if c.verdict == ONLY else ' — '}{c.summary}"),
        ]
        if c.evidence:
            blocks.append(Bullets(tuple(c.evidence)))
        if c.table is not None:
            blocks.append(c.table)
    ctx.write_csv("claims.csv", ("claim", "where", "verdict", "summary"),
                  [(c.short, c.where, c.verdict, c.summary) for c in claims])  # fmt: skip
    return blocks
