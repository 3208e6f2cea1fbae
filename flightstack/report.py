"""Tracking metrics and the output folder: CSV per run, PNG per run, summary.md and summary.json.

Tracking error = 3-D distance between the vehicle's position estimate and the trajectory's
position at the same tick (both in the mission frame). Reported per run:

- RMS and max over the mission (t in [0, duration]),
- final: the error at the last tick of the hold,
- time to settle: from the end of the trajectory until the error stays below the tolerance for
  the rest of the hold (``None`` if it never does),
- yaw error RMS and max (deg), and how well the stream kept its rate.
"""

from __future__ import annotations

import json
import math
import pathlib
from dataclasses import asdict, dataclass

import numpy as np

from flightstack.adapter import ESTIMATE_COLUMNS, FlightResult, RunRecord
from flightstack.frames import wrap_angle
from flightstack.setpoints import NED_COLUMNS, REFERENCE_COLUMNS, SETPOINT_MODES


@dataclass(frozen=True)
class TrackingMetrics:
    mode: str
    rms_error: float  # m, over the mission
    max_error: float  # m, over the mission
    final_error: float  # m, last tick of the hold
    settle_time: float | None  # s after the trajectory's end, None = not settled
    yaw_rms_deg: float
    yaw_max_deg: float
    ticks_sent: int
    missed_ticks: int
    achieved_rate: float  # Hz, from the send times
    max_interval: float  # s, the longest gap between two sends
    lag: float  # s, the delay of the vehicle behind the trajectory that minimises the RMS error
    rms_error_lagged: float  # m, RMS error against the trajectory delayed by ``lag``


def tracking_error(run: RunRecord) -> tuple[np.ndarray, np.ndarray]:
    """Per tick: the 3-D position error (m) and the yaw error (rad, wrapped)."""
    est = run.mission_frame_estimate()
    ref = run.table.reference
    err = np.sqrt(
        (est["x"] - ref[:, 0]) ** 2 + (est["y"] - ref[:, 1]) ** 2 + (est["z"] - ref[:, 2]) ** 2
    )
    yaw_err = wrap_angle(est["psi"] - ref[:, 3])
    return err, yaw_err


def settle_time(t, err, t_end: float, tolerance: float) -> float | None:
    """Time after ``t_end`` from which ``err`` stays below ``tolerance`` (valid samples only)."""
    after = (t >= t_end) & np.isfinite(err)
    if not np.any(after):
        return None
    ta, ea = t[after], err[after]
    if ea[-1] >= tolerance:
        return None
    above = np.nonzero(ea >= tolerance)[0]
    if above.size == 0:
        return 0.0
    return float(ta[above[-1] + 1] - t_end)


def response_lag(run: RunRecord, max_lag: float = 2.0, step: float = 0.01):
    """``(lag, rms)``: the delay τ in [0, max_lag] minimising RMS |p_est(t) − p_ref(t − τ)|.

    Over the mission's ticks with an estimate; the reference is interpolated between ticks.
    """
    est = run.mission_frame_estimate()
    t, ref = run.table.t, run.table.reference
    ok = (t <= run.table.duration) & np.isfinite(est["x"])
    if not np.any(ok):
        return math.nan, math.nan
    tt = t[ok]
    best = (math.inf, math.nan)
    for lag in np.arange(0.0, max_lag + step / 2, step):
        sq = sum((est[a][ok] - np.interp(tt - lag, t, ref[:, i])) ** 2 for i, a in enumerate("xyz"))
        rms = float(np.sqrt(np.mean(sq)))
        if rms < best[0]:
            best = (rms, float(lag))
    return best[1], best[0]


def metrics(run: RunRecord, tolerance: float) -> TrackingMetrics:
    err, yaw_err = tracking_error(run)
    t = run.table.t
    moving = (t <= run.table.duration) & np.isfinite(err)
    valid = np.isfinite(err)
    e = err[moving]
    y = np.abs(yaw_err[moving & np.isfinite(yaw_err)])
    sent = np.isfinite(run.send_times)
    st = run.send_times[sent]
    gaps = np.diff(st)
    lag, rms_lagged = response_lag(run)
    return TrackingMetrics(
        mode=run.mode,
        rms_error=float(np.sqrt(np.mean(e**2))) if e.size else math.nan,
        max_error=float(e.max()) if e.size else math.nan,
        final_error=float(err[valid][-1]) if np.any(valid) else math.nan,
        settle_time=settle_time(t, err, run.table.duration, tolerance),
        yaw_rms_deg=float(np.degrees(np.sqrt(np.mean(y**2)))) if y.size else math.nan,
        yaw_max_deg=float(np.degrees(y.max())) if y.size else math.nan,
        ticks_sent=int(run.ticks_sent),
        missed_ticks=int(run.missed_ticks),
        achieved_rate=float((st.size - 1) / (st[-1] - st[0])) if st.size > 1 else math.nan,
        max_interval=float(gaps.max()) if gaps.size else math.nan,
        lag=lag,
        rms_error_lagged=rms_lagged,
    )


def write_csv(run: RunRecord, path: pathlib.Path) -> None:
    err, yaw_err = tracking_error(run)
    est = run.mission_frame_estimate()
    est_cols = ("x", "y", "z", "psi", "vx", "vy", "vz")
    header = [
        "t",
        *(f"{c}_ref" for c in REFERENCE_COLUMNS),
        *(f"sp_{c}" for c in NED_COLUMNS),
        *ESTIMATE_COLUMNS,
        *(f"{c}_est" for c in est_cols),
        "error",
        "yaw_error",
        "send_time",
    ]
    data = np.column_stack(
        [
            run.table.t,
            run.table.reference,
            run.table.ned,
            run.estimate,
            *(est[c] for c in est_cols),
            err,
            yaw_err,
            run.send_times,
        ]
    )
    np.savetxt(path, data, delimiter=",", header=",".join(header), comments="", fmt="%.6g")


def write_plot(run: RunRecord, path: pathlib.Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    err, yaw_err = tracking_error(run)
    est = run.mission_frame_estimate()
    t, ref = run.table.t, run.table.reference
    fig, axes = plt.subplots(5, 1, figsize=(9, 11), sharex=True)
    for ax, name, i in zip(axes[:3], ("x", "y", "z"), range(3), strict=True):
        ax.plot(t, ref[:, i], "k--", lw=1, label="trajectory")
        ax.plot(t, est[name], "C0", lw=1.2, label="estimate")
        ax.set_ylabel(f"{name} (m)")
    axes[0].legend(loc="best", fontsize=8)
    # ψ unwrapped as the trajectory: the estimate drawn as reference + wrapped yaw error
    axes[3].plot(t, np.degrees(ref[:, 3]), "k--", lw=1)
    axes[3].plot(t, np.degrees(ref[:, 3] + yaw_err), "C0", lw=1.2)
    axes[3].set_ylabel("ψ (deg)")
    axes[4].plot(t, err, "C3", lw=1.2)
    axes[4].set_ylabel("position error (m)")
    axes[4].set_xlabel("t (s)")
    for ax in axes:
        ax.axvline(run.table.duration, color="0.6", lw=0.8)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_labels(runs: list[RunRecord]) -> list[str]:
    """File labels: the mode, numbered (``pva1``, ``pva2``) when a mode is flown more than once."""
    modes = [r.mode for r in runs]
    seen: dict[str, int] = {}
    labels = []
    for m in modes:
        seen[m] = seen.get(m, 0) + 1
        labels.append(m if modes.count(m) == 1 else f"{m}{seen[m]}")
    return labels


def _fmt(v, unit="", digits=3) -> str:
    if v is None:
        return "not settled"
    if isinstance(v, float) and not math.isfinite(v):
        return "n/a"
    return f"{v:.{digits}g}{unit}"


def write_outputs(
    result: FlightResult, out_dir, *, status: str = "completed", runs: list[RunRecord] | None = None
) -> list[TrackingMetrics]:
    """Write CSV + PNG per run, summary.md and summary.json into ``out_dir``."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg = result.config
    runs = result.runs if runs is None else runs
    all_metrics = []
    labels = run_labels(runs)
    for run, label in zip(runs, labels, strict=True):
        write_csv(run, out / f"telemetry_{label}.csv")
        write_plot(
            run,
            out / f"tracking_{label}.png",
            f"{result.mission.name}: {SETPOINT_MODES[run.mode]} at {cfg.rate:g} Hz",
        )
        all_metrics.append(metrics(run, cfg.settle_tolerance))
    pk = result.peaks
    lines = [
        f"# Flight: {result.mission.name}",
        "",
        f"Status: **{status}**",
        "",
        f"- connection `{cfg.connection}`, stream {cfg.rate:g} Hz, takeoff altitude "
        f"{cfg.takeoff_altitude:g} m, hold {cfg.hold:g} s, settle tolerance "
        f"{cfg.settle_tolerance:g} m",
        f"- mission: {pk.duration:.3g} s; peaks: horizontal speed {pk.horizontal_speed:.3g} m/s, "
        f"climb {pk.climb_rate:.3g} m/s, descent {pk.descent_rate:.3g} m/s, horizontal "
        f"acceleration {pk.horizontal_accel:.3g} m/s², tilt {pk.tilt_deg:.3g}°, yaw rate "
        f"{pk.yaw_rate_deg:.3g}°/s, altitude {pk.min_altitude:.3g}–{pk.max_altitude:.3g} m",
        "- frame: mission frame (z up) anchored where offboard started; error = distance between "
        "the position estimate and the trajectory at the same tick; RMS and max over the "
        "mission, final = last tick of the hold, settle = time after the trajectory's end until "
        "the error stays below the tolerance; lag = delay of the vehicle behind the trajectory "
        "that minimises the RMS error",
        "",
        "| run | setpoints | RMS error (m) | max error (m) | final error (m) | time to settle (s) "
        "| yaw RMS (°) | yaw max (°) | lag (s) | RMS after lag (m) | ticks sent | missed "
        "| rate (Hz) | longest gap (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, m in zip(labels, all_metrics, strict=True):
        lines.append(
            f"| {label} | {SETPOINT_MODES[m.mode]} | {_fmt(m.rms_error)} | {_fmt(m.max_error)} | "
            f"{_fmt(m.final_error)} | {_fmt(m.settle_time)} | {_fmt(m.yaw_rms_deg)} | "
            f"{_fmt(m.yaw_max_deg)} | {_fmt(m.lag)} | {_fmt(m.rms_error_lagged)} | "
            f"{m.ticks_sent} | {m.missed_ticks} | "
            f"{_fmt(m.achieved_rate, digits=4)} | {_fmt(m.max_interval)} |"
        )
    lines += [
        "",
        "Files: " + ", ".join(f"`telemetry_{x}.csv`, `tracking_{x}.png`" for x in labels),
    ]
    if result.messages:
        lines += ["", "Vehicle messages (latest):", ""] + [f"- {m}" for m in result.messages]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    summary = {
        "mission": result.mission.name,
        "status": status,
        "config": {k: v for k, v in asdict(cfg).items() if k != "limits"},
        "limits": asdict(cfg.limits),
        "peaks": asdict(pk),
        "runs": [{"label": x, **asdict(m)} for x, m in zip(labels, all_metrics, strict=True)],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    return all_metrics
