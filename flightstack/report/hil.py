"""The report of a ``flightstack hil`` run folder: ``summary.md``, ``hil.json``'s metrics and
plots, made from what is on disk (``cosim/`` results, ``flight/`` record, ``hil.json``).

Per run of the flight, the tracking error (3-D distance between the trajectory and the vehicle
at each setpoint tick, over the mission) is given against three things, each named:

- **the co-simulation's truth**: the rigid body's position in ``cosim/results.csv`` at the
  wall-clock instant the tick's setpoint went out (the bridge records the monotonic clock of
  each step, the flight the one of each tick), mapped into PX4's local frame through the
  sensors' geodetic origin and the estimator's (GPS_GLOBAL_ORIGIN): the primary measure;
- **PX4's ground truth**: HIL_STATE_QUATERNION (which the bridge sends from the same body state)
  as MAVSDK's telemetry delivers it back, as received at the tick (the flight record's
  ``error_true``); the two truths are cross-checked (their RMS difference);
- **PX4's estimate** (``error_est``).

With them: how far PX4's estimate was off the co-simulation's truth, and the actuators over
the mission (from the BLDC motor FMUs): peak rotor speed, peak |rotor acceleration|, peak and
RMS current, electrical energy; and the co-simulation's pace (its real-time factor, the
bridge's lag behind wall time, the wall time spent waiting for PX4).

The co-simulation's own summary numbers (:func:`cosim.results.metrics`) are given again over
the flight's missions (from the first run's start to the last run's end): ``cosim/summary.md``
covers the whole run, whose peaks are PX4's arming spin-up (the ESCs jump from rest to the
idle speed, 150 rad/s) rather than the flight.
"""

from __future__ import annotations

import json
import math
import pathlib
from dataclasses import asdict, dataclass

import numpy as np

from flightstack.mission.frames import GeodeticOrigin
from flightstack.record import read_flight
from flightstack.report.flight import load_run, report_folder

AGAINST_COSIM = "against the co-simulation's truth (rigid-body state)"
AGAINST_PX4_TRUTH = "against PX4's ground truth (HIL_STATE_QUATERNION via MAVSDK)"
AGAINST_ESTIMATE = "against PX4's estimate"
MOTORS = 4


@dataclass(frozen=True)
class HilRunMetrics:
    label: str
    mode: str
    reference: str
    ticks: int  # mission ticks with a co-simulation truth
    rms_true: float  # m, against the co-simulation's truth
    max_true: float
    final_true: float  # at the end of the hold
    rms_px4_truth: float  # m, against PX4's ground truth (MAVSDK)
    max_px4_truth: float
    rms_est: float  # m, against PX4's estimate
    max_est: float
    truth_crosscheck_rms: float  # m, |co-simulation truth - PX4's ground truth as received|
    estimate_off_truth_rms: float  # m, |PX4's estimate - co-simulation truth|
    lag: float  # s, of the estimate behind the trajectory (flight report)
    max_rotor_speed: float  # rad/s
    max_rotor_acceleration: float  # rad/s2, |d omega/dt| of the motor FMUs
    p99_rotor_acceleration: float  # rad/s2, its 99th percentile (a peak without single glitches)
    rms_rotor_acceleration: float  # rad/s2
    max_current: float  # A
    rms_current: float  # A
    energy: float  # J, electrical, all motors, over the mission
    max_tilt_deg: float
    sim_window: tuple[float, float]  # co-simulated s of the mission
    missed_ticks: int = -1  # setpoint ticks skipped by the stream (the flight stack fell behind)
    max_send_gap: float = math.nan  # s, the longest gap between two setpoints sent
    rms_current_rate: float = math.nan  # A/s, RMS of d(current)/dt, all motors
    current_hf_rms: float = math.nan  # A, RMS of the currents' content above HF_CUTOFF
    current_hf_fraction: float = math.nan  # that content's share of the currents' AC power
    fallback: str | None = None  # rates runs: why and when the run fell back to a hold
    #: the roughness of the switch into the run (its first :data:`HANDOVER_WINDOW` s), of the
    #: switch out of it (the window after its last tick) and of its steady part (the mission
    #: after the switch in): :func:`roughness`
    handover_in: dict | None = None
    handover_out: dict | None = None
    steady: dict | None = None


#: Hz: the spectrum of the currents is reported above this frequency
HF_CUTOFF = 20.0
#: s of co-simulated time after a switch of setpoint stream counted as its handover: the
#: chatter seen at the rates runs' start lasted about 0.5 s (issue "The rates mode's own
#: roughness"), and a rates run's feedback ramps in over 0.5 s by default
HANDOVER_WINDOW = 1.0


def roughness(rec, lo: float, hi: float) -> dict:
    """The motors' roughness over co-simulated ``lo``..``hi`` s: peak, 99th percentile and
    median of |ω̇| (rad/s², all motors), RMS d(current)/dt (A/s) and the rows counted; NaN
    (and 0 rows) for a window without rows."""
    t = rec.rows[:, 0]
    w = (t >= lo) & (t <= hi) if math.isfinite(lo) and math.isfinite(hi) else t < -math.inf
    cols = set(rec.columns)
    names = [f"motor_{i}.omega_dot" for i in range(1, MOTORS + 1)]
    if w.sum() < 2 or not all(n in cols for n in names):
        nan = math.nan
        return {"window_s": [lo, hi], "rows": int(w.sum()), "max_rotor_acceleration": nan,
                "p99_rotor_acceleration": nan, "median_rotor_acceleration": nan,
                "rms_current_rate": nan}  # fmt: skip
    accel = np.abs(np.concatenate([rec.column(n)[w] for n in names]))
    tw = t[w]
    rates = [np.diff(rec.column(f"motor_{i}.current")[w]) / np.diff(tw)
             for i in range(1, MOTORS + 1) if f"motor_{i}.current" in cols]  # fmt: skip
    return {"window_s": [lo, hi], "rows": int(w.sum()),
            "max_rotor_acceleration": _max(accel),
            "p99_rotor_acceleration": float(np.nanpercentile(accel, 99)),
            "median_rotor_acceleration": float(np.nanmedian(accel)),
            "rms_current_rate": _rms(np.concatenate(rates)) if rates else math.nan}  # fmt: skip


def chatter(window: dict | None, steady: dict | None) -> float:
    """A handover window's peak |ω̇| over the steady part's median (NaN when either is
    missing): the bound the HIL test puts on a switch."""
    if not window or not steady:
        return math.nan
    med = steady.get("median_rotor_acceleration", math.nan)
    peak = window.get("max_rotor_acceleration", math.nan)
    return peak / med if med > 0 else math.nan


def current_spectrum(current, dt: float):
    """``(f, amplitude)`` of one motor's current (mean removed; one-sided amplitude, A)."""
    x = np.asarray(current, dtype=float)
    x = x[np.isfinite(x)] - np.nanmean(x)
    if x.size < 4:
        return np.zeros(0), np.zeros(0)
    spec = np.fft.rfft(x)
    f = np.fft.rfftfreq(x.size, dt)
    amp = np.abs(spec) * 2.0 / x.size
    return f, amp


def high_frequency(current, dt: float, cutoff: float = HF_CUTOFF) -> tuple[float, float]:
    """``(rms, fraction)``: the RMS (A) of one motor's current above ``cutoff`` Hz and its share
    of the current's power about its mean (Parseval over the rFFT)."""
    x = np.asarray(current, dtype=float)
    x = x[np.isfinite(x)] - np.nanmean(x)
    if x.size < 4:
        return math.nan, math.nan
    power = np.abs(np.fft.rfft(x)) ** 2
    power[1:] *= 2.0  # one-sided
    if x.size % 2 == 0:
        power[-1] /= 2.0  # the Nyquist bin is not doubled
    f = np.fft.rfftfreq(x.size, dt)
    total = power.sum()
    hf = power[f > cutoff].sum()
    rms = math.sqrt(hf) / x.size
    return rms, (float(hf / total) if total > 0 else math.nan)


@dataclass
class HilReport:
    status: str
    runs: list[HilRunMetrics]
    speed: dict
    info: dict


def _sensor_origin(meta_components: dict) -> GeodeticOrigin:
    from cosim._native import ffi, lib

    p = ffi.new("sensors_params *")
    lib.sensors_params_default(p)
    given = (meta_components.get("sensors") or {}).get("parameters", {})
    return GeodeticOrigin(
        float(given.get("origin_lat", p.origin_lat)),
        float(given.get("origin_lon", p.origin_lon)),
        float(given.get("origin_alt", p.origin_alt)),
    )


def _rms(x) -> float:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else math.nan


def _max(x) -> float:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else math.nan


def truth_in_mission_frame(rec, origin: GeodeticOrigin, estimator: GeodeticOrigin, frame, t_sim):
    """The co-simulation's body position at times ``t_sim`` in the mission frame: world ENU →
    NED about the sensors' origin → geodetic → PX4's local NED → mission frame."""
    t = rec.rows[:, 0]
    x, y, z = (np.interp(t_sim, t, rec.column(f"body.{a}")) for a in "xyz")
    lat, lon, alt = origin.from_ned(y, x, -z)
    n, e, d = estimator.to_ned(lat, lon, alt)
    return np.stack(frame.position_from_ned(n, e, d), axis=1)


def run_metrics(rec, origin, flight_dir: pathlib.Path, meta: dict, run: dict, flight_metrics):
    """The metrics of one run of the flight (see the module docstring)."""
    loaded = load_run(flight_dir, meta, run)
    r = loaded.record
    table = r.table
    d = r.tracking(float(meta.get("config", {}).get("stale_after", 0.1)))
    t0 = run.get("t0_monotonic")
    est_origin = run.get("estimator_origin")
    mission = table.t <= table.duration
    wall = rec.column("px4.wall_clock")
    ok = wall > 0
    tick_wall = (t0 + r.send_times) if t0 is not None else np.full(len(table.t), np.nan)
    sent = np.isfinite(tick_wall)
    t_sim = np.full(len(table.t), np.nan)
    t_sim[sent] = np.interp(tick_wall[sent], wall[ok], rec.rows[ok, 0], left=np.nan, right=np.nan)
    valid = np.isfinite(t_sim)
    true = np.full((len(table.t), 3), np.nan)
    if est_origin is not None and np.any(valid):
        true[valid] = truth_in_mission_frame(rec, origin, GeodeticOrigin(*est_origin),
                                             r.frame, t_sim[valid])  # fmt: skip
    ref = table.reference[:, :3]
    err = np.linalg.norm(true - ref, axis=1)
    est = np.stack([d["x_est"], d["y_est"], d["z_est"]], axis=1)
    px4_truth = np.stack([d["x_true"], d["y_true"], d["z_true"]], axis=1)
    m = mission & np.isfinite(err)
    cross = np.linalg.norm(true - px4_truth, axis=1)
    off = np.linalg.norm(est - true, axis=1)
    win = t_sim[m]
    lo, hi = (float(win.min()), float(win.max())) if win.size else (math.nan, math.nan)
    act = _actuators(rec, lo, hi)
    # the switches: into the run at its first tick, out of it after its last (end of the hold)
    ticks = t_sim[np.isfinite(t_sim)]
    start = float(ticks.min()) if ticks.size else math.nan
    last = float(ticks.max()) if ticks.size else math.nan
    handover_in = roughness(rec, start, start + HANDOVER_WINDOW)
    handover_out = roughness(rec, last, last + HANDOVER_WINDOW)
    steady = roughness(rec, max(lo, start + HANDOVER_WINDOW), hi)
    final = np.flatnonzero(np.isfinite(err))
    fm = flight_metrics.get(run["label"])
    fb = (run.get("rates") or {}).get("fallback")
    fallback = None if not fb else f"at t = {fb['t']:.2f} s: {fb['reason']}"
    return HilRunMetrics(
        label=run["label"],
        mode=run["mode"],
        reference=run.get("reference", "smooth"),
        ticks=int(m.sum()),
        rms_true=_rms(err[m]),
        max_true=_max(err[m]),
        final_true=float(err[final[-1]]) if final.size else math.nan,
        rms_px4_truth=_rms(d["error_true"][mission]),
        max_px4_truth=_max(d["error_true"][mission]),
        rms_est=_rms(d["error_est"][mission]),
        max_est=_max(d["error_est"][mission]),
        truth_crosscheck_rms=_rms(cross[m]),
        estimate_off_truth_rms=_rms(off[m]),
        lag=float(fm.lag) if fm is not None else math.nan,
        sim_window=(lo, hi),
        missed_ticks=int(fm.missed_ticks) if fm is not None else -1,
        max_send_gap=float(fm.max_interval) if fm is not None else math.nan,
        fallback=fallback,
        handover_in=handover_in,
        handover_out=handover_out,
        steady=steady,
        **act,
    ), (table, true, err, d, t_sim)


def _actuators(rec, lo: float, hi: float) -> dict:
    t = rec.rows[:, 0]
    w = (t >= lo) & (t <= hi) if math.isfinite(lo) else np.zeros(len(t), dtype=bool)
    if not np.any(w):
        nan = math.nan
        return dict(max_rotor_speed=nan, max_rotor_acceleration=nan, p99_rotor_acceleration=nan,
                    rms_rotor_acceleration=nan, max_current=nan, rms_current=nan, energy=nan,
                    max_tilt_deg=nan, rms_current_rate=nan, current_hf_rms=nan,
                    current_hf_fraction=nan)  # fmt: skip
    cols = set(rec.columns)
    get = lambda name: rec.column(name)[w] if name in cols else np.full(w.sum(), np.nan)  # noqa: E731
    speeds = [get(f"motor_{i}.omega") for i in range(1, MOTORS + 1)]
    accel = [np.abs(get(f"motor_{i}.omega_dot")) for i in range(1, MOTORS + 1)]
    current = [get(f"motor_{i}.current") for i in range(1, MOTORS + 1)]
    energy = [get(f"motor_{i}.energy") for i in range(1, MOTORS + 1)]
    roll, pitch = get("body.roll"), get("body.pitch")
    tilt = np.degrees(np.arccos(np.clip(np.cos(roll) * np.cos(pitch), -1.0, 1.0)))
    accel = np.concatenate(accel)
    tw = t[w]
    dt = float(np.median(np.diff(tw))) if tw.size > 1 else math.nan
    rates = [np.diff(c) / np.diff(tw) for c in current] if tw.size > 1 else []
    hf = [high_frequency(c, dt) for c in current] if math.isfinite(dt) else []
    hf_rms = math.sqrt(np.mean([h[0] ** 2 for h in hf])) if hf else math.nan
    hf_fraction = float(np.mean([h[1] for h in hf])) if hf else math.nan
    return dict(
        rms_current_rate=_rms(np.concatenate(rates)) if rates else math.nan,
        current_hf_rms=hf_rms,
        current_hf_fraction=hf_fraction,
        max_rotor_speed=_max(np.concatenate(speeds)),
        max_rotor_acceleration=_max(accel),
        p99_rotor_acceleration=float(np.nanpercentile(accel, 99)),
        rms_rotor_acceleration=_rms(accel),
        max_current=_max(np.abs(np.concatenate(current))),
        rms_current=_rms(np.concatenate(current)),
        energy=float(sum(e[-1] - e[0] for e in energy)),
        max_tilt_deg=_max(tilt),
    )


#: the co-simulation's summary numbers (cosim.results.metrics) given over the missions
MISSION_METRICS = ("max_rotor_speed_rad_s", "max_rotor_acceleration_rad_s2", "max_current_A",
                   "rms_current_A", "electrical_energy_J", "peak_power_W", "mean_power_W",
                   "max_tilt_deg")  # fmt: skip


def cosim_window_metrics(rec, lo: float, hi: float) -> dict:
    """The co-simulation's summary numbers (:func:`cosim.results.metrics`, the scenario's
    ``[summary]`` roles) over the rows of co-simulated time ``lo`` to ``hi`` s; {} when the
    window holds fewer than two rows."""
    from cosim.results import RunRecord, metrics

    if not (math.isfinite(lo) and math.isfinite(hi)):
        return {}
    rows = rec.rows
    w = (rows[:, 0] >= lo) & (rows[:, 0] <= hi)
    if int(w.sum()) < 2:
        return {}
    meta = {**rec.meta, "steps_done": int(w.sum()) - 1, "wall_time": 0.0}
    m = metrics(RunRecord.from_meta(rec.columns, rows[w], meta))
    return {k: m[k] for k in MISSION_METRICS if k in m}


def _speed(rec) -> dict:
    m = rec.meta.get("metrics", {}) if hasattr(rec, "meta") else {}
    cols = set(rec.columns)
    out = {
        "simulated_time_s": float(rec.rows[-1, 0]) if len(rec.rows) else math.nan,
        "wall_time_s": float(rec.meta.get("wall_time", math.nan)),
        "real_time_factor": float(m.get("real_time_factor", math.nan)),
    }
    if "px4.lag" in cols:
        out["max_lag_s"] = _max(rec.column("px4.lag"))
    if {"px4.wall_clock", "px4.replies"} <= cols and len(rec.rows):
        # from PX4's first reply on (the start-up before it runs at wall time without replies;
        # the run's own factor also counts loading and instantiating): the bridge's wall clock
        t, wall = rec.rows[:, 0], rec.column("px4.wall_clock")
        first = np.flatnonzero((wall > 0) & (rec.column("px4.replies") > 0))
        if first.size and wall[-1] > wall[first[0]]:
            i = first[0]
            out["lockstep_real_time_factor"] = float((t[-1] - t[i]) / (wall[-1] - wall[i]))
    if "px4.wait_time" in cols and len(rec.rows):
        out["px4_wait_s"] = float(rec.column("px4.wait_time")[-1])
    if "px4.exchanges" in cols and len(rec.rows):
        out["exchanges"] = int(rec.column("px4.exchanges")[-1])
        out["replies"] = int(rec.column("px4.replies")[-1])
    return out


def report(out, plots: bool = True) -> HilReport:
    """Read ``out`` (a ``flightstack hil`` folder), write ``summary.md``, the metrics into
    ``hil.json`` and the plots; return them. ValueError (one line) for a folder without a
    co-simulation result or flight record."""
    from cosim.results import load_run as load_cosim

    out = pathlib.Path(out)
    info = json.loads((out / "hil.json").read_text()) if (out / "hil.json").is_file() else {}
    flight_dir = out / "flight"
    rep = report_folder(flight_dir, plots=plots)
    fm = dict(zip(rep.labels, rep.metrics, strict=True))
    meta = read_flight(flight_dir)
    rec = load_cosim(out / "cosim")
    if "px4.wall_clock" not in rec.columns:
        raise ValueError(f"{out / 'cosim'}: no px4.wall_clock column: not a bridge run")
    origin = _sensor_origin(rec.meta.get("components", {}))
    runs, series = [], []
    for run in meta.get("runs", []):
        if not (flight_dir / run["file"]).is_file():
            continue
        m, s = run_metrics(rec, origin, flight_dir, meta, run, fm)
        runs.append(m)
        series.append(s)
    speed = _speed(rec)
    lows = [m.sim_window[0] for m in runs if math.isfinite(m.sim_window[0])]
    highs = [m.sim_window[1] for m in runs if math.isfinite(m.sim_window[1])]
    window = (min(lows), max(highs)) if lows else (math.nan, math.nan)
    whole = rec.meta.get("metrics") or {}
    cosim_summary = {
        "mission_window_s": list(window),
        "mission": cosim_window_metrics(rec, *window),
        "whole_run": {k: whole[k] for k in MISSION_METRICS if k in whole},
    }
    if plots:
        for m, s in zip(runs, series, strict=True):
            _plot_run(out / f"truth_{m.label}.png", m, s, rec)
    info["metrics"] = {"runs": [asdict(m) for m in runs], "speed": speed,
                       "cosim_summary": cosim_summary}  # fmt: skip
    from flightstack.report.hil_events import events_report
    from flightstack.report.hil_events import markdown as events_markdown

    events = events_report(out, rec, runs, series, info)  # --scenario-events only
    if events is not None:
        info["metrics"]["events"] = events
    (out / "hil.json").write_text(json.dumps(info, indent=2, default=str) + "\n")
    status = f"flight {meta.get('status', '?')}; co-simulation {_cosim_status(rec, info)}"
    if info.get("status"):
        status = f"{info['status']} ({status})"
    result = HilReport(status, runs, speed, info)
    text = _markdown(result, meta, rec)
    if events is not None:
        text = text.rstrip("\n") + "\n" + "\n".join(events_markdown(events, info)) + "\n"
    (out / "summary.md").write_text(text, encoding="utf-8")
    return result


def _cosim_status(rec, info: dict) -> str:
    """The co-simulation's status; an interruption by ``flightstack hil`` once the flight had
    ended (the stop time is only an upper bound) said as such."""
    if rec.status == "interrupted" and info.get("cosim_stopped_by_hil") == "after the flight":
        end = float(rec.rows[-1, 0]) if len(rec.rows) else math.nan
        return (f"completed: stopped by flightstack hil after the flight at t = {_fmt(end, 5)} s "
                "as planned, results written (its stop time is only an upper bound)")  # fmt: skip
    return rec.status


def combined_report(out, folders) -> str:
    """One ``<out>/summary.md`` over several ``flightstack hil`` folders (one per sensor
    setting, each with its own ``hil.json`` metrics): every run's tracking error against the
    co-simulation's truth and its actuator peaks in one table; returns the Markdown."""
    out = pathlib.Path(out)
    rows, speeds = [], []
    for folder in folders:
        folder = pathlib.Path(folder)
        path = folder / "hil.json"
        if not path.is_file():
            speeds.append(f"| {folder.name} | no hil.json (the bring-up failed early) | | | | |")
            continue
        info = json.loads(path.read_text())
        metrics = info.get("metrics") or {}
        if not metrics:
            speeds.append(f"| {folder.name} | no metrics (no flight record) | | | | |")
            continue
        sp = metrics.get("speed", {})
        status = "–"
        summary = folder / "summary.md"
        if summary.is_file():
            for line in summary.read_text(encoding="utf-8").splitlines():
                if "; status: " in line:
                    status = line.split("; status: ", 1)[1]
                    break
        speeds.append(
            f"| {folder.name} | {status} | {_fmt(sp.get('simulated_time_s'), 5)} "
            f"| {_fmt(sp.get('wall_time_s'), 5)} | {_fmt(sp.get('real_time_factor'))} "
            f"| {_fmt(sp.get('lockstep_real_time_factor'), 6)} |"
        )
        for m in metrics.get("runs", []):
            rows.append((info.get("sensors", folder.name), m))
    lines = [
        "# PX4 flies the co-simulated vehicle: all runs",
        "",
        "One PX4 SITL bring-up (airframe 10016 none_iris, lockstep 4 ms) per sensor setting, "
        "each flight's runs back to back; details in each setting's own folder.",
        "",
        "| sensors | status | simulated (s) | wall (s) | real-time factor | from PX4's first "
        "reply on |",
        "|---|---|---|---|---|---|",
        *speeds,
        "",
        f"Tracking error over the mission (3-D, m) {AGAINST_COSIM} (primary) and "
        f"{AGAINST_ESTIMATE}; actuators from the BLDC motor FMUs (all four motors):",
        "",
        "| sensors | run | setpoints | reference | RMS vs truth | max vs truth | RMS vs estimate "
        "| estimate off the truth, RMS | peak rotor speed (rad/s) | peak rotor acceleration "
        "(rad/s²) | its 99th percentile | RMS rotor acceleration | peak current (A) | RMS current "
        f"(A) | RMS d(current)/dt (A/s) | current above {HF_CUTOFF:g} Hz, RMS (A) | energy (J) "
        "| setpoint ticks missed | longest setpoint gap (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for sensors, m in rows:

        def g(key, digits=3, m=m):
            return _fmt(m.get(key), digits)

        lines.append(
            f"| {sensors} | {m['label']} | {m['mode']} | {m['reference']} | {g('rms_true')} "
            f"| {g('max_true')} | {g('rms_est')} | {g('estimate_off_truth_rms')} "
            f"| {g('max_rotor_speed', 4)} | {g('max_rotor_acceleration', 4)} "
            f"| {g('p99_rotor_acceleration', 4)} | {g('rms_rotor_acceleration', 4)} "
            f"| {g('max_current')} | {g('rms_current')} | {g('rms_current_rate', 4)} "
            f"| {g('current_hf_rms')} | {g('energy', 4)} "
            f"| {m.get('missed_ticks', '–')} | {g('max_send_gap', 2)} |"
        )
    if any(m.get("handover_in") for _, m in rows):
        lines += [
            "",
            f"The switches apart from the steady part (the first {HANDOVER_WINDOW:g} s of a "
            f"run, the {HANDOVER_WINDOW:g} s after its last setpoint; chatter = a window's peak "
            "ω̇ over the steady part's median, ω̇ in magnitude; each folder's summary.md has "
            "the full table):",
            "",
            "| sensors | run | steady: p99 ω̇ (rad/s²) | steady: RMS dI/dt (A/s) | into: p99 ω̇ "
            "| into: chatter | out of: p99 ω̇ | out of: chatter |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for sensors, m in rows:
            i, o, st = m.get("handover_in"), m.get("handover_out"), m.get("steady")
            lines.append(
                f"| {sensors} | {m['label']} | {_fmt((st or {}).get('p99_rotor_acceleration'), 4)} "
                f"| {_fmt((st or {}).get('rms_current_rate'), 4)} "
                f"| {_fmt((i or {}).get('p99_rotor_acceleration'), 4)} | {_fmt(chatter(i, st))} "
                f"| {_fmt((o or {}).get('p99_rotor_acceleration'), 4)} | {_fmt(chatter(o, st))} |"
            )
    lines += ["", "Folders: " + ", ".join(f"`{pathlib.Path(f).name}/`" for f in folders), ""]
    text = "\n".join(lines)
    (out / "summary.md").write_text(text, encoding="utf-8")
    return text


def _fmt(v, digits=3) -> str:
    return (
        "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}g}"
    )


def handover_lines(runs) -> list[str]:
    """summary.md's table of the switches apart from the steady parts (one bad switch no
    longer decides a comparison of runs)."""
    if not any(m.handover_in for m in runs):
        return []
    lines = [
        "",
        f"The switches apart from the steady part (motors, all four): into the run = its first "
        f"{HANDOVER_WINDOW:g} s from its first setpoint, out of it = the {HANDOVER_WINDOW:g} s "
        "after its last (the hold that follows, or the next run's start); steady = the "
        "mission after the switch in; ω̇ in magnitude; chatter = the window's peak ω̇ over "
        "the steady part's median:",
        "",
        "| run | into: peak ω̇ (rad/s²) | p99 | RMS dI/dt (A/s) | chatter | out of: peak ω̇ "
        "| p99 | RMS dI/dt | chatter | steady: p99 ω̇ | median | RMS dI/dt |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in runs:
        i, o, st = m.handover_in or {}, m.handover_out or {}, m.steady or {}
        lines.append(
            f"| {m.label} | {_fmt(i.get('max_rotor_acceleration'), 4)} "
            f"| {_fmt(i.get('p99_rotor_acceleration'), 4)} | {_fmt(i.get('rms_current_rate'), 4)} "
            f"| {_fmt(chatter(i, st), 3)} | {_fmt(o.get('max_rotor_acceleration'), 4)} "
            f"| {_fmt(o.get('p99_rotor_acceleration'), 4)} | {_fmt(o.get('rms_current_rate'), 4)} "
            f"| {_fmt(chatter(o, st), 3)} | {_fmt(st.get('p99_rotor_acceleration'), 4)} "
            f"| {_fmt(st.get('median_rotor_acceleration'), 4)} "
            f"| {_fmt(st.get('rms_current_rate'), 4)} |"
        )
    return lines


def _markdown(rep: HilReport, meta: dict, rec) -> str:
    info = rep.info
    lines = [
        "# PX4 flies the co-simulated vehicle",
        "",
        f"- mission: {meta.get('mission', '?')}; status: {rep.status}",
        f"- sensors: {info.get('sensors', '?')} (seed {info.get('seed', '?')}); "
        f"co-simulation `{info.get('scenario', '?')}`, PX4 airframe 10016 none_iris in lockstep "
        f"(4 ms), paced at {info.get('realtime_factor', '?')} x wall time",
        f"- co-simulation: {_fmt(rep.speed.get('simulated_time_s'), 5)} s simulated in "
        f"{_fmt(rep.speed.get('wall_time_s'), 5)} s (real-time factor "
        f"{_fmt(rep.speed.get('real_time_factor'))}; from PX4's first reply on "
        f"{_fmt(rep.speed.get('lockstep_real_time_factor'), 6)}), largest lag behind the pace "
        f"{_fmt(rep.speed.get('max_lag_s'))} s, {_fmt(rep.speed.get('px4_wait_s'))} s waiting "
        f"for PX4's {rep.speed.get('replies', '?')} replies; results every "
        f"{_fmt(1e3 * float(info.get('output_interval', 0.001)))} ms (`--output-interval`: the "
        "spectra, d(current)/dt and rotor accelerations below are of these rows)",
        "",
        "Tracking error over the mission (3-D, m), each against what it says:",
        "",
        f"| run | setpoints | reference | RMS {AGAINST_COSIM} | max | final | RMS "
        f"{AGAINST_PX4_TRUTH} | RMS {AGAINST_ESTIMATE} | estimate off the truth, RMS | the two "
        "truths apart, RMS | lag (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in rep.runs:
        lines.append(
            f"| {m.label} | {m.mode} | {m.reference} | {_fmt(m.rms_true)} | {_fmt(m.max_true)} "
            f"| {_fmt(m.final_true)} | {_fmt(m.rms_px4_truth)} | {_fmt(m.rms_est)} "
            f"| {_fmt(m.estimate_off_truth_rms)} | {_fmt(m.truth_crosscheck_rms)} "
            f"| {_fmt(m.lag, 2)} |"
        )
    lines += [
        "",
        "Actuators over the mission (the BLDC motor FMUs, all four motors):",
        "",
        "| run | peak rotor speed (rad/s) | peak rotor acceleration (rad/s²) | its 99th "
        "percentile | RMS rotor acceleration | peak current (A) | RMS current (A) | RMS "
        f"d(current)/dt (A/s) | current above {HF_CUTOFF:g} Hz, RMS (A) | its share of the "
        "current's AC power | energy (J) | max tilt (deg) | setpoint ticks missed | longest "
        "setpoint gap (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in rep.runs:
        lines.append(
            f"| {m.label} | {_fmt(m.max_rotor_speed, 4)} | {_fmt(m.max_rotor_acceleration, 4)} "
            f"| {_fmt(m.p99_rotor_acceleration, 4)} | {_fmt(m.rms_rotor_acceleration, 4)} "
            f"| {_fmt(m.max_current)} | {_fmt(m.rms_current)} | {_fmt(m.rms_current_rate, 4)} "
            f"| {_fmt(m.current_hf_rms)} | {_fmt(m.current_hf_fraction)} | {_fmt(m.energy, 4)} "
            f"| {_fmt(m.max_tilt_deg)} | {m.missed_ticks} | {_fmt(m.max_send_gap, 2)} |"
        )
    lines += handover_lines(rep.runs)
    cs = (info.get("metrics") or {}).get("cosim_summary") or {}
    if cs.get("mission"):
        lo, hi = cs["mission_window_s"]
        mission, whole = cs["mission"], cs.get("whole_run", {})

        def row(name, key, unit, digits=4):
            return (f"| {name} ({unit}) | {_fmt(mission.get(key), digits)} "
                    f"| {_fmt(whole.get(key), digits)} |")  # fmt: skip

        lines += [
            "",
            f"The co-simulation's summary numbers over the missions (co-simulated t = "
            f"{_fmt(lo, 5)} – {_fmt(hi, 5)} s, the rows of `cosim/results.csv`; rotor "
            "acceleration as finite differences of the recorded speeds) beside its whole run "
            "(`cosim/summary.md`: PX4's arming spin-up from rest to the ESCs' idle speed, "
            "take-off and landing included):",
            "",
            "| quantity | over the missions | whole run |",
            "|---|---|---|",
            row("max rotor speed", "max_rotor_speed_rad_s", "rad/s"),
            row("max rotor acceleration", "max_rotor_acceleration_rad_s2", "rad/s²"),
            row("max motor current", "max_current_A", "A", 3),
            row("RMS motor current", "rms_current_A", "A", 3),
            row("peak electrical power", "peak_power_W", "W"),
            row("electrical energy", "electrical_energy_J", "J"),
            row("max tilt", "max_tilt_deg", "deg", 3),
        ]
    falls = [m for m in rep.runs if m.fallback]
    if falls:
        lines += ["", "Fell back to a position hold: "
                  + "; ".join(f"{m.label} {m.fallback}" for m in falls)]  # fmt: skip
    params = info.get("px4_parameters") or {}
    if params:
        lines += ["", "PX4 parameters set for the x500 (flightstack/px4/params.py): "
                  + ", ".join(f"{k} = {v:.6g}" for k, v in params.items())]  # fmt: skip
    lines += [
        "",
        "Files: `cosim/` (results.csv, run.json, summary.md, plots), `flight/` (the offboard "
        "record, its summary and plots), `px4/` (px4.log, log/*.ulg), `truth_<run>.png`, "
        "`hil.json`.",
        "",
    ]
    return "\n".join(lines)


def _plot_run(path: pathlib.Path, m: HilRunMetrics, s, rec) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table, true, err, d, t_sim = s
    t = table.t
    fig, axes = plt.subplots(4, 1, figsize=(10, 12), sharex=False)
    ax = axes[0]
    for i, a in enumerate("xyz"):
        ax.plot(t, table.reference[:, i], lw=1, label=f"{a} reference")
        ax.plot(t, true[:, i], lw=1, ls="--", label=f"{a} co-simulation truth")
    ax.set_ylabel("position (m)")
    ax.set_xlabel("mission time (s)")
    ax.legend(ncol=3, fontsize=7)
    ax = axes[1]
    ax.plot(t, err, lw=1, label=AGAINST_COSIM)
    ax.plot(t, d["error_true"], lw=1, alpha=0.7, label=AGAINST_PX4_TRUTH)
    ax.plot(t, d["error_est"], lw=1, alpha=0.7, label=AGAINST_ESTIMATE)
    ax.axvline(table.duration, color="k", lw=0.5)
    ax.set_ylabel("tracking error (m)")
    ax.set_xlabel("mission time (s)")
    ax.legend(fontsize=7)
    ax = axes[2]
    lo, hi = m.sim_window
    if math.isfinite(lo):
        tt = rec.rows[:, 0]
        w = (tt >= lo) & (tt <= hi)
        for i in range(1, MOTORS + 1):
            ax.plot(tt[w] - lo, rec.column(f"motor_{i}.omega")[w], lw=0.6, label=f"motor {i}")
    ax.set_ylabel("rotor speed (rad/s)")
    ax.set_xlabel("mission time (s)")
    ax.legend(ncol=4, fontsize=7)
    ax = axes[3]
    if math.isfinite(lo) and np.sum(w) > 4:
        dt = float(np.median(np.diff(tt[w])))
        for i in range(1, MOTORS + 1):
            f, amp = current_spectrum(rec.column(f"motor_{i}.current")[w], dt)
            ax.semilogy(f[1:], amp[1:], lw=0.5, label=f"motor {i}")
        ax.axvline(HF_CUTOFF, color="k", lw=0.5)
        ax.set_xlim(0, min(250.0, 0.5 / dt))
    ax.set_ylabel("current amplitude (A)")
    ax.set_xlabel("frequency (Hz)")
    ax.legend(ncol=4, fontsize=7)
    fig.suptitle(f"{m.label}: {m.mode}, {m.reference} reference")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def summary_lines(rep: HilReport) -> list[str]:
    lines = [rep.status]
    for m in rep.runs:
        lines.append(
            f"{m.label}: RMS {_fmt(m.rms_true)} m {AGAINST_COSIM} (max {_fmt(m.max_true)} m); "
            f"{_fmt(m.rms_est)} m {AGAINST_ESTIMATE}; peak rotor acceleration "
            f"{_fmt(m.max_rotor_acceleration, 4)} rad/s², peak current {_fmt(m.max_current)} A"
        )
    s = rep.speed
    lines.append(f"co-simulation real-time factor {_fmt(s.get('real_time_factor'))} (from PX4's "
                 f"first reply on {_fmt(s.get('lockstep_real_time_factor'), 6)}), max lag "
                 f"{_fmt(s.get('max_lag_s'))} s")  # fmt: skip
    return lines
