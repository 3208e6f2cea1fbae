"""The part of a ``flightstack hil`` report about scenario events (``--scenario-events``):
tracking against the co-simulation's truth before and after the first event that fired, and
what PX4 reported meanwhile.

- **Before / after**: the co-simulation's run.json lists every event that fired with its
  co-simulated time; each run's mission ticks (their co-simulated time ``t_sim``, as in
  :func:`flightstack.report.hil.run_metrics`) are split there: RMS and maximum of the 3-D error
  against the truth on each side, and the ticks on each side.
- **PX4's own account**, from ``px4_status.jsonl`` (:mod:`flightstack.px4.hil_status`, PX4's
  GCS link): the estimator's ESTIMATOR_STATUS flags (MAVLink ESTIMATOR_STATUS_FLAGS) that
  changed, and when; the largest innovation test ratios before and after the event (above 1
  the EKF rejects a measurement); PX4's STATUSTEXT messages after the event, those of its
  failure detector and failsafes named; the system status (MAV_STATE) it went through; and,
  from the flight log (``px4/**/*.ulg``, :mod:`flightstack.report.hil_ulog`) if PX4 wrote one, its
  ``failure_detector_status`` flags and logged messages.

Times: the listener stamps each message with the monotonic clock; the bridge records the same
clock per co-simulated step (``px4.wall_clock``), which maps one onto the other.
"""

from __future__ import annotations

import json
import math
import pathlib
import re

import numpy as np

#: MAVLink ESTIMATOR_STATUS_FLAGS: bit -> name
ESTIMATOR_FLAGS = {
    1: "attitude", 2: "velocity_horiz", 4: "velocity_vert", 8: "pos_horiz_rel",
    16: "pos_horiz_abs", 32: "pos_vert_abs", 64: "pos_vert_agl", 128: "const_pos_mode",
    256: "pred_pos_horiz_rel", 512: "pred_pos_horiz_abs", 1024: "gps_glitch",
    2048: "accel_error",
}  # fmt: skip
#: flags whose appearance is bad news (the others' loss is)
BAD_FLAGS = 128 | 1024 | 2048
#: MAV_STATE
SYSTEM_STATES = {0: "uninit", 1: "boot", 2: "calibrating", 3: "standby", 4: "active",
                 5: "critical", 6: "emergency", 7: "poweroff", 8: "flight_termination"}  # fmt: skip
#: the words of PX4's failure detector and failsafe messages
FAILURE_WORDS = re.compile(
    r"fail|detect|lockdown|terminat|emergency|critical|imbalanc|motor|esc", re.IGNORECASE
)
RATIOS = ("vel_ratio", "pos_horiz_ratio", "pos_vert_ratio", "mag_ratio", "hagl_ratio")


def flag_names(flags: int) -> list[str]:
    return [name for bit, name in ESTIMATOR_FLAGS.items() if flags & bit]


def first_event(rec) -> dict | None:
    """The first event that fired in the co-simulation (run.json's ``events``), None if none."""
    fired = [e for e in (rec.meta.get("events") or []) if e.get("event") != "override ended"]
    return min(fired, key=lambda e: e["time"]) if fired else None


def before_after(t_sim, err, mission, t_event: float) -> dict:
    """RMS and maximum of ``err`` [m] over the ``mission`` ticks before ``t_event`` [s] and
    from it on (their co-simulated times ``t_sim``), with the tick counts."""
    ok = mission & np.isfinite(err) & np.isfinite(t_sim)
    out = {}
    for side, mask in (("before", ok & (t_sim < t_event)), ("after", ok & (t_sim >= t_event))):
        e = err[mask]
        out[side] = {"ticks": int(mask.sum()),
                     "rms": float(np.sqrt(np.mean(e**2))) if e.size else math.nan,
                     "max": float(e.max()) if e.size else math.nan}  # fmt: skip
    return out


def read_status(path: pathlib.Path) -> list[dict]:
    """The rows of a ``px4_status.jsonl`` (a torn last line is left out)."""
    rows = []
    if not path.is_file():
        return rows
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


def wall_to_sim(rec):
    """A function from the monotonic clock to co-simulated time (the bridge's record)."""
    wall = rec.column("px4.wall_clock")
    ok = wall > 0
    t = rec.rows[ok, 0]
    w = wall[ok]
    return lambda x: np.interp(x, w, t, left=np.nan, right=np.nan) if w.size else math.nan


def px4_account(rows: list[dict], to_sim, t_event: float | None) -> dict:
    """What PX4 reported (module docstring) from the listener's ``rows``; times co-simulated
    (``to_sim``), split at ``t_event`` (None: no event fired)."""
    for r in rows:
        r["t"] = float(to_sim(r["t_wall"]))
    est = [r for r in rows if r["type"] == "ESTIMATOR_STATUS"]
    changes, prev = [], None
    for r in est:
        if prev is not None and r["flags"] != prev:
            gained, lost = r["flags"] & ~prev, prev & ~r["flags"]
            changes.append({"t": r["t"], "gained": flag_names(gained), "lost": flag_names(lost),
                            "bad": bool((gained & BAD_FLAGS) or (lost & ~BAD_FLAGS))})  # fmt: skip
        prev = r["flags"]
    te = math.inf if t_event is None else t_event

    def peak(side):
        out = {}
        for name in RATIOS:
            vals = [r[name] for r in est if (r["t"] >= te) == side and math.isfinite(r["t"])
                    and r.get(name) is not None]  # fmt: skip
            out[name] = float(max(vals)) if vals else math.nan
        return out

    texts = [{"t": r["t"], "severity": r["severity"], "text": r["text"],
              "failure": bool(FAILURE_WORDS.search(r["text"]))}
             for r in rows if r["type"] == "STATUSTEXT"]  # fmt: skip
    states = [{"t": r["t"], "state": SYSTEM_STATES.get(r["system_status"], str(r["system_status"])),
               "armed": r["armed"]} for r in rows if r["type"] == "HEARTBEAT"]  # fmt: skip
    unhealthy = []
    for r in rows:
        if r["type"] == "SYS_STATUS":
            bad = r["present"] & r["enabled"] & ~r["health"]
            if bad:
                unhealthy.append({"t": r["t"], "bits": int(bad)})
    after = [c for c in changes if c["t"] >= te]
    return {
        "estimator_samples": len(est),
        "flags_at_end": flag_names(est[-1]["flags"]) if est else [],
        "flag_changes": changes,
        "flag_changes_after_event": len(after),
        "estimator_degraded_after_event": any(c["bad"] for c in after),
        "test_ratio_peaks_before": peak(False),
        "test_ratio_peaks_after": peak(True),
        "messages": texts,
        "failure_messages_after_event": [m for m in texts if m["failure"] and m["t"] >= te],
        "system_states": states,
        "unhealthy_sensors": unhealthy,
    }


def events_report(out: pathlib.Path, rec, runs, series, info: dict) -> dict | None:
    """The events part of ``hil.json``'s metrics (None for a flight without
    ``--scenario-events``): the first event, per run the error before/after it, PX4's
    account and the flight log's."""
    if "scenario_events" not in info:
        return None
    ev = first_event(rec)
    t_event = None if ev is None else float(ev["time"])
    per_run = []
    for m, s in zip(runs, series, strict=True):
        table, _true, err, _d, t_sim = s
        mission = table.t <= table.duration
        split = before_after(t_sim, err, mission, math.inf if t_event is None else t_event)
        per_run.append({"label": m.label, **split})
    status = read_status(out / info.get("px4_status", {}).get("file", "px4_status.jsonl"))
    result = {
        "first_event": ev,
        "fired": rec.meta.get("events") or [],
        "runs": per_run,
        "px4": px4_account(status, wall_to_sim(rec), t_event) if status else None,
        "ulog": None,
    }
    logs = sorted((out / "px4").rglob("*.ulg")) if (out / "px4").is_dir() else []
    if logs:
        from flightstack.report.hil_ulog import failure_summary

        try:
            result["ulog"] = failure_summary(logs[-1])
        except (OSError, ValueError) as exc:
            result["ulog"] = {"file": str(logs[-1]), "error": str(exc)}
    return result


def _f(x, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.{digits}g}"


def markdown(ev: dict | None, info: dict) -> list[str]:
    """The summary.md lines of :func:`events_report`'s result."""
    if ev is None:
        return []
    se = info.get("scenario_events", {})
    lines = ["", "## Wind and events (`--scenario-events`)", "",
             f"From `{se.get('source')}` (times moved by {se.get('offset_s', 0):g} s); wind: "
             + (", ".join(f"{k} = {v}" for k, v in se["wind"].items()) if se.get("wind")
                else "none") + "."]  # fmt: skip
    fired = ev["fired"]
    if fired:
        lines += ["", "| t (s) | event | what |", "|---|---|---|"]
        lines += [f"| {e['time']:.3f} | {e['event']} | {e['what']} |" for e in fired]
    else:
        lines += ["", "No event fired during the flight."]
    first = ev["first_event"]
    at = "the end" if first is None else f"t = {first['time']:.3f} s ({first['event']})"
    lines += ["", f"Tracking against the co-simulation's truth before and after {at}:", "",
              "| run | ticks before | RMS before (m) | max before (m) | ticks after | "
              "RMS after (m) | max after (m) |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in ev["runs"]:
        b, a = r["before"], r["after"]
        lines.append(f"| {r['label']} | {b['ticks']} | {_f(b['rms'])} | {_f(b['max'])} | "
                     f"{a['ticks']} | {_f(a['rms'])} | {_f(a['max'])} |")  # fmt: skip
    px4 = ev.get("px4")
    lines.append("")
    if px4 is None:
        lines.append("PX4's GCS link: nothing recorded (`px4_status.jsonl` missing or empty).")
    else:
        b, a = px4["test_ratio_peaks_before"], px4["test_ratio_peaks_after"]
        lines += [
            f"PX4's estimator (ESTIMATOR_STATUS, {px4['estimator_samples']} samples): flags at "
            f"the end {', '.join(px4['flags_at_end']) or 'none'}; "
            f"{px4['flag_changes_after_event']} flag changes after the event, "
            + ("a degraded solution among them" if px4["estimator_degraded_after_event"]
               else "none degrading the solution") + "; largest test ratios before / after: "
            + ", ".join(f"{k.removesuffix('_ratio')} {_f(b[k])} / {_f(a[k])}" for k in RATIOS)
            + " (above 1 a measurement is rejected).",
        ]  # fmt: skip
        for c in px4["flag_changes"]:
            lines.append(f"- t = {_f(c['t'], 6)} s: gained {', '.join(c['gained']) or '—'}, "
                         f"lost {', '.join(c['lost']) or '—'}")  # fmt: skip
        fails = px4["failure_messages_after_event"]
        lines.append("")
        lines.append("PX4's failure detector and failsafe messages after the event: "
                     + ("; ".join(f"t = {_f(m['t'], 6)} s: {m['text']}" for m in fails)
                        if fails else "none") + ".")  # fmt: skip
        states = sorted({s["state"] for s in px4["system_states"]})
        lines.append(f"System states reported: {', '.join(states) or '—'}.")
    ulog = ev.get("ulog")
    if ulog:
        lines.append("")
        if "error" in ulog:
            lines.append(f"Flight log {ulog['file']}: not read ({ulog['error']}).")
        else:
            flags = ", ".join(f"{k} (first at {_f(v, 6)} s of PX4's time)"
                              for k, v in ulog["failure_flags"].items())  # fmt: skip
            lines.append(f"Flight log `{pathlib.Path(ulog['file']).name}`: "
                         f"failure_detector_status {flags or 'never set'}; "
                         f"{len(ulog['messages'])} logged messages"
                         + (f", e.g. {ulog['messages'][0]['text']!r}" if ulog["messages"] else "")
                         + ".")  # fmt: skip
    return lines
