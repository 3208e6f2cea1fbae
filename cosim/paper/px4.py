"""The paper's claim "snap jumps make currents jump: multirotors need pop continuity" judged
under a real autopilot: PX4 SITL flying the co-simulated x500 (``flightstack hil``, docs/hil.md)
with the ``rates`` offboard mode, which carries the reference's jerk and snap into PX4's rate
loop, for the smooth (pop-continuous), minimum-snap and minimum-jerk references of equal
duration.

Reads a given hil folder (``cosim paper --hil DIR``): every ``hil.json`` under it (one per
bring-up: per sensor setting and seed), the metrics its report wrote (actuators from the BLDC
motor FMUs, tracking against the co-simulation's truth). Without one the section says the
flights were not run. Nothing here runs PX4.

Verdict per sensor setting and per measure of the currents (RMS of d(current)/dt, RMS above
20 Hz) and the rotors (99th percentile of |dω/dt|): the claim **holds** when every seed of both
baselines is above every seed of the smooth reference, **does not hold** when a baseline is on
average not above the smooth reference, and is **unresolved** otherwise (the seeds overlap).
Over the settings: holds / does not hold / holds only when (the settings where it does).

A measure is judged on the runs' steady part (the mission after the switch into the run:
``steady`` in the hil report, flightstack/report/hil.py) wherever every run judged has it, so
one rough switch of setpoint stream cannot decide the comparison; the switches are reported
apart there. A measure the steady part lacks (the current above 20 Hz), and hil folders written
before the switches were measured apart, are judged over the whole mission, and the section says
which.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from .document import Bullets, Table, Text, num

TITLE = "Under PX4: do snap jumps make the motor currents jump?"
NEEDS: tuple[str, ...] = ()

#: the measures judged: (key in the hil metrics, label, unit)
MEASURES = (
    ("rms_current_rate", "RMS d(current)/dt", "A/s"),
    ("current_hf_rms", "current above 20 Hz, RMS", "A"),
    ("p99_rotor_acceleration", "rotor acceleration, 99th percentile", "rad/s²"),
)
#: the references compared, all flown with the rates mode
SMOOTH, BASELINES = "smooth", ("min_snap", "min_jerk")
#: the runs tabulated, as (setpoint mode, reference)
FLOWN = (("pvay", SMOOTH), ("rates", SMOOTH), *(("rates", b) for b in BASELINES))
#: the tracking measure reported beside them (against the co-simulation's truth)
TRACKING = ("rms_true", "tracking RMS vs truth", "m")


def runs_of(folder: Path) -> list[dict]:
    """Every run of every ``hil.json`` under ``folder``, with its sensor setting and seed."""
    found = []
    for path in sorted(Path(folder).rglob("hil.json")):
        try:
            info = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: unreadable ({exc})") from None
        order = 0
        for run in (info.get("metrics") or {}).get("runs", []):
            order += run.get("mode") == "rates"
            found.append({**run, "sensors": info.get("sensors", "?"), "seed": info.get("seed"),
                          "folder": str(path.parent.relative_to(folder)),
                          "order": order if run.get("mode") == "rates" else 0})  # fmt: skip
    return found


#: the parts of a run a measure is judged on
STEADY, MISSION = "steady", "mission"


def _value(run: dict, key: str, part: str):
    return (run.get("steady") or {}).get(key) if part == STEADY else run.get(key)


def _values(runs, sensors, mode, reference, key, part: str = MISSION) -> list[float]:
    out = []
    for r in runs:
        if (r["sensors"], r["mode"], r.get("reference", "smooth")) == (sensors, mode, reference):
            v = _value(r, key, part)
            if isinstance(v, int | float) and math.isfinite(v):
                out.append(float(v))
    return out


def judged_part(runs: list[dict], key: str) -> str:
    """:data:`STEADY` when every rates run has the measure ``key`` of its steady part (finite),
    else :data:`MISSION`."""
    rates = [r for r in runs if r.get("mode") == "rates"]
    ok = rates and all(isinstance(v := _value(r, key, STEADY), int | float) and math.isfinite(v)
                       for r in rates)  # fmt: skip
    return STEADY if ok else MISSION


def verdict(smooth: list[float], baselines: list[list[float]]) -> str:
    """``holds`` / ``does not hold`` / ``unresolved`` for one measure (see the module
    docstring)."""
    if not smooth or any(not b for b in baselines):
        return "not measured"
    mean = sum(smooth) / len(smooth)
    if all(min(b) > max(smooth) for b in baselines):
        return "holds"
    if any(sum(b) / len(b) <= mean for b in baselines):
        return "does not hold"
    return "unresolved"


def compute(ctx):
    folder = getattr(ctx, "hil", None)
    if folder is None:
        return None
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"--hil {folder}: not a folder")
    runs = runs_of(folder)
    settings = sorted({r["sensors"] for r in runs})
    table, verdicts = [], {}
    parts = {key: judged_part(runs, key) for key, _, _ in MEASURES}
    parts[TRACKING[0]] = MISSION
    for sensors in settings:
        for key, _, _ in (TRACKING, *MEASURES):
            row = {}
            for mode, ref in FLOWN:
                row[f"{mode}:{ref}"] = _values(runs, sensors, mode, ref, key, parts[key])
            table.append((sensors, key, row))
        for key, _, _ in MEASURES:
            smooth = _values(runs, sensors, "rates", SMOOTH, key, parts[key])
            base = [_values(runs, sensors, "rates", b, key, parts[key]) for b in BASELINES]
            verdicts[(sensors, key)] = verdict(smooth, base)
    seeds = sorted({r["seed"] for r in runs if r.get("seed") is not None})
    orders = {ref: sorted({r["order"] for r in runs if r["mode"] == "rates"
                           and r.get("reference", "smooth") == ref})
              for ref in (SMOOTH, *BASELINES)}  # fmt: skip
    return {"folder": folder, "runs": runs, "settings": settings, "table": table,
            "verdicts": verdicts, "seeds": seeds, "orders": orders, "parts": parts}  # fmt: skip


def overall(verdicts: dict, settings: list[str]) -> str:
    """The claim over the sensor settings and measures."""
    per_setting = {}
    for s in settings:
        v = [verdicts[(s, key)] for key, _, _ in MEASURES]
        per_setting[s] = "holds" if all(x == "holds" for x in v) else (
            "does not hold" if all(x == "does not hold" for x in v) else "mixed")  # fmt: skip
    holding = [s for s, v in per_setting.items() if v == "holds"]
    if settings and len(holding) == len(settings):
        return "holds"
    if holding:
        return f"holds only with the {', '.join(holding)} sensors"
    if settings and all(v == "does not hold" for v in per_setting.values()):
        return "does not hold"
    return "unresolved (the measures or the seeds disagree)" if settings else "not measured"


def _spread(values: list[float], digits: int = 3) -> str:
    if not values:
        return "–"
    mean = sum(values) / len(values)
    if len(values) == 1:
        return num(mean, digits)
    return f"{num(mean, digits)} ({num(min(values), digits)}–{num(max(values), digits)})"


def render(ctx, data) -> list:
    if data is None:
        return [Text(
            "Not run: no hil folder was given (`cosim paper --hil DIR`, DIR written by "
            "`flightstack hil ... -- offboard --runs pvay:smooth,rates:smooth,rates:min_snap,"
            "rates:min_jerk`; docs/hil.md). The claim is judged under PX4 only from such "
            "flights."
        )]  # fmt: skip
    if not data["runs"]:
        return [Text(f"The folder `{data['folder']}` holds no hil metrics (no `hil.json` with "
                     "a report): nothing to judge.")]  # fmt: skip
    parts = data.get("parts", {})
    labels = {key: f"{label} ({unit})" + (", steady part" if parts.get(key) == STEADY else "")
              for key, label, unit in (TRACKING, *MEASURES)}  # fmt: skip
    cols = tuple(f"{mode}:{ref}" for mode, ref in FLOWN)
    rows = tuple(
        (sensors, labels[key], *(_spread(row.get(c, [])) for c in cols))
        for sensors, key, row in data["table"]
    )
    names = {key: label for key, label, _ in MEASURES}
    bullets = [f"{s}, {names[key]}: **{v}**" for (s, key), v in sorted(data["verdicts"].items())]
    seeds = ", ".join(str(s) for s in data["seeds"]) or "?"
    claim = overall(data["verdicts"], data["settings"])
    keys = [k for k, _, _ in (TRACKING, *MEASURES)]
    steady = [k for k, _, _ in MEASURES if parts.get(k) == STEADY]
    csv = ctx.write_csv(
        "px4_hil_runs.csv",
        ("sensors", "seed", "folder", "order", "label", "mode", "reference", *keys,
         *(f"steady_{k}" for k in steady)),
        [(r["sensors"], r.get("seed"), r["folder"], r["order"], r["label"], r["mode"],
          r.get("reference"), *(r.get(k) for k in keys),
          *(_value(r, k, STEADY) for k in steady)) for r in data["runs"]],
    )  # fmt: skip
    return [
        Text(
            f"From `{data['folder']}`: {len(data['runs'])} runs, sensor settings "
            f"{', '.join(data['settings'])}, seeds {seeds}. PX4 1.15 SITL flies the co-simulated "
            "x500 in lockstep; the cube at scale 0.15, every reference of equal duration (34 s); "
            "the rates runs send body rates and thrust from the geometric controller with the "
            "flatness feed-forward (jerk → rates, snap → angular acceleration), so the "
            "reference's jerk and snap reach PX4's rate loop (the pvay run stops at "
            "acceleration). Actuators over the mission from the BLDC motor FMUs (all four "
            "motors); tracking against the co-simulation's truth. Mean over the seeds (range)."
        ),
        Table(("sensors", "measure", *cols), rows, f"Measured per run ({csv})"),
        Text(part_note(parts)),
        Text(
            f"The claim under PX4: **{claim}**. Per setting and measure (holds = every seed "
            "of both baselines above every seed of the smooth reference):"
        ),  # fmt: skip
        Bullets(tuple(bullets)),
        Text(order_note(data["orders"])),
    ]


def part_note(parts: dict) -> str:
    """Which part of the runs each measure was judged on, and why."""
    names = {key: label for key, label, _ in MEASURES}
    steady = [names[k] for k, _, _ in MEASURES if parts.get(k) == STEADY]
    whole = [names[k] for k, _, _ in MEASURES if parts.get(k) != STEADY]
    said = []
    if steady:
        said.append(f"{', '.join(steady)}: judged on each run's steady part (after the switch "
                    "into it), so one rough switch of setpoint stream cannot decide the "
                    "comparison; each flight's summary.md gives the switches apart")  # fmt: skip
    if whole:
        said.append(f"{', '.join(whole)}: over the whole mission (the hil report has no "
                    "steady-part figure of it for every run)")  # fmt: skip
    return "; ".join(said) + ". Tracking over the whole mission."


def order_note(orders: dict) -> str:
    """What the order of the runs in their flights allows: a reference always flown at the
    same place among a flight's rates runs cannot be told apart from that place."""
    where = "; ".join(f"{ref}: {', '.join(str(o) for o in places) or '–'}"
                      for ref, places in orders.items())  # fmt: skip
    fixed = all(len(places) == 1 for places in orders.values() if places)
    if fixed:
        return (
            f"Place of each reference among its flight's rates runs ({where}): every "
            "reference was always flown at the same place, so the reference is not told "
            "apart from the order of the runs (the verdicts above hold for this order "
            "only). Fly the runs in another order as well to separate them."
        )
    return (
        f"Place of each reference among its flight's rates runs ({where}): the orders are "
        "mixed, so the reference and the order are not confounded one to one."
    )
