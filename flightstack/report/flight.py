"""Tracking metrics and the report of a run folder: summary.md, summary.json and a PNG per run.

The report is always made from what is on disk (``flight.json`` and ``telemetry_<run>.csv``,
see :mod:`flightstack.record`): at the end of a flight, and again at any time with
``flightstack report DIR`` — also on the folder of a flight whose process was killed, whose
record then ends where the disk does (the summary says "incomplete (process ended at t = …)";
a torn last line is ignored).

Tracking error = 3-D distance between the trajectory's position and the vehicle's at the same
tick (mission frame), measured **against PX4's estimate** and, where the autopilot sends a
ground truth (PX4 SITL), **against the simulator's true position** (see
:mod:`flightstack.mission.tracking`). Stale ticks are not counted. Reported per run and per
reference:

- RMS and max over the mission (t in [0, duration]),
- final: the error at the last fresh tick (its time ``final_time_*`` is given; after a link
  loss that is the last tick before the estimate went stale),
- time to settle (against the estimate): from the end of the trajectory until the error stays
  below the tolerance for the rest of the hold (``None`` if it never does),
- how far the estimate was off the truth (RMS over the mission),
- yaw error RMS and max (deg, against the estimate), how well the stream kept its rate, and
  the response lag (against the estimate).
"""

from __future__ import annotations

import json
import math
import pathlib
from dataclasses import asdict, dataclass

import numpy as np

from cosim.runfolder import writer_alive
from flightstack.mission.setpoints import (
    NED_COLUMNS,
    REFERENCE_COLUMNS,
    SETPOINT_MODES,
    SetpointTable,
)
from flightstack.mission.tracking import ESTIMATE_COLUMNS, STALE_AFTER
from flightstack.offboard.outputs import RunRecord
from flightstack.record import frame_from_dict, read_flight, read_rows

AGAINST_ESTIMATE = "against PX4's estimate"
AGAINST_TRUTH = "against the simulator's true position"


@dataclass(frozen=True)
class TrackingMetrics:
    mode: str
    # against PX4's estimate (m, s)
    rms_error_est: float
    max_error_est: float
    final_error_est: float
    final_time_est: float  # t of the last fresh tick
    settle_time: float | None  # s after the trajectory's end, None = not settled
    # against the simulator's true position (NaN without a ground truth)
    rms_error_true: float
    max_error_true: float
    final_error_true: float
    final_time_true: float
    truth_ticks: int  # ticks of the mission with a fresh truth
    rms_estimate_error: float  # |estimate - truth| over the mission
    yaw_rms_deg: float  # against PX4's estimate
    yaw_max_deg: float
    yaw_rms_true_deg: float  # against the truth's attitude (NaN without one)
    yaw_max_true_deg: float
    yaw_estimate_error_rms_deg: float  # the estimator's own yaw error (estimate − truth)
    ticks_sent: int
    missed_ticks: int
    stale_ticks: int  # sent with an estimate older than stale_after
    ticks_recorded: int
    ticks_planned: int
    achieved_rate: float  # Hz, from the send times
    max_interval: float  # s, the longest gap between two sends
    lag: float  # s, delay of the vehicle (its estimate) behind the trajectory minimising the RMS
    rms_error_lagged: float  # m, RMS error against the trajectory delayed by ``lag``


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


def response_lag(run: RunRecord, stale_after: float = STALE_AFTER, max_lag=2.0, step=0.01):
    """``(lag, rms)``: the delay τ in [0, max_lag] minimising RMS |p_est(t) − p_ref(t − τ)|.

    Over the mission's ticks with a fresh estimate; the reference is interpolated between ticks.
    """
    d = run.tracking(stale_after)
    t, ref = run.table.t, run.table.reference
    ok = (t <= run.table.duration) & np.isfinite(d["error_est"])
    if not np.any(ok):
        return math.nan, math.nan
    tt = t[ok]
    best = (math.inf, math.nan)
    for lag in np.arange(0.0, max_lag + step / 2, step):
        sq = sum(
            (d[f"{a}_est"][ok] - np.interp(tt - lag, t, ref[:, i])) ** 2
            for i, a in enumerate("xyz")
        )
        rms = float(np.sqrt(np.mean(sq)))
        if rms < best[0]:
            best = (rms, float(lag))
    return best[1], best[0]


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else math.nan


def _max(x) -> float:
    return float(x.max()) if x.size else math.nan


def _final(t, err) -> tuple[float, float]:
    ok = np.isfinite(err)
    if not np.any(ok):
        return math.nan, math.nan
    i = np.flatnonzero(ok)[-1]
    return float(err[i]), float(t[i])


def metrics(
    run: RunRecord, tolerance: float, stale_after: float = STALE_AFTER, planned: int | None = None
) -> TrackingMetrics:
    d = run.tracking(stale_after)
    t = run.table.t
    mission = t <= run.table.duration
    e_est, e_true = d["error_est"], d["error_true"]
    m_est = e_est[mission & np.isfinite(e_est)]
    m_true = e_true[mission & np.isfinite(e_true)]
    m_off = d["estimate_error"][mission & np.isfinite(d["estimate_error"])]
    y = np.abs(d["yaw_error"][mission & np.isfinite(d["yaw_error"])])
    yt = np.abs(d["yaw_error_true"][mission & np.isfinite(d["yaw_error_true"])])
    ye = np.abs(d["yaw_estimate_error"][mission & np.isfinite(d["yaw_estimate_error"])])
    sent = np.isfinite(run.send_times)
    st = run.send_times[sent]
    gaps = np.diff(st)
    lag, rms_lagged = response_lag(run, stale_after)
    final_est, final_time_est = _final(t, e_est)
    final_true, final_time_true = _final(t, e_true)
    return TrackingMetrics(
        mode=run.mode,
        rms_error_est=_rms(m_est),
        max_error_est=_max(m_est),
        final_error_est=final_est,
        final_time_est=final_time_est,
        settle_time=settle_time(t, e_est, run.table.duration, tolerance),
        rms_error_true=_rms(m_true),
        max_error_true=_max(m_true),
        final_error_true=final_true,
        final_time_true=final_time_true,
        truth_ticks=int(m_true.size),
        rms_estimate_error=_rms(m_off),
        yaw_rms_deg=float(np.degrees(_rms(y))),
        yaw_max_deg=float(np.degrees(_max(y))),
        yaw_rms_true_deg=float(np.degrees(_rms(yt))),
        yaw_max_true_deg=float(np.degrees(_max(yt))),
        yaw_estimate_error_rms_deg=float(np.degrees(_rms(ye))),
        ticks_sent=int(run.ticks_sent),
        missed_ticks=int(run.missed_ticks),
        stale_ticks=int(np.sum(d["stale"] == 1.0)),
        ticks_recorded=len(t),
        ticks_planned=len(t) if planned is None else int(planned),
        achieved_rate=float((st.size - 1) / (st[-1] - st[0])) if st.size > 1 else math.nan,
        max_interval=float(gaps.max()) if gaps.size else math.nan,
        lag=lag,
        rms_error_lagged=rms_lagged,
    )


# -- the folder -----------------------------------------------------------------------------------
@dataclass
class LoadedRun:
    label: str
    record: RunRecord
    planned: int
    torn: int  # 1 when a last line cut by a kill was ignored


def load_run(folder: pathlib.Path, meta: dict, run: dict) -> LoadedRun:
    path = folder / run["file"]
    rows, torn, header = read_rows(path)
    col = {name: i for i, name in enumerate(header)}
    needed = ("t", *(f"{c}_ref" for c in REFERENCE_COLUMNS), *(f"sp_{c}" for c in NED_COLUMNS),
              *ESTIMATE_COLUMNS[:14], "send_time")  # fmt: skip
    missing = [c for c in needed if c not in col]
    if missing:
        raise ValueError(f"{path}: unexpected columns (written by another version?): no "
                         f"{', '.join(missing[:3])}")  # fmt: skip

    def columns(names):
        out = np.full((len(rows), len(names)), np.nan)
        for j, name in enumerate(names):
            if name in col:  # columns added later (PX4's stamps, the true yaw) may be absent
                out[:, j] = rows[:, col[name]]
        return out

    t = rows[:, col["t"]]
    reference = columns([f"{c}_ref" for c in REFERENCE_COLUMNS])
    ned = columns([f"sp_{c}" for c in NED_COLUMNS])
    estimate = columns(ESTIMATE_COLUMNS)
    send = rows[:, col["send_time"]]
    table = SetpointTable(run["mode"], run["rate"], t, reference, ned, run["duration"])
    sent = int(np.isfinite(send).sum())
    record = RunRecord(
        run["mode"], frame_from_dict(run["frame"]), table, estimate, send, len(t) - sent, sent
    )
    return LoadedRun(run["label"], record, int(run["ticks"]), torn)


def describe_status(meta: dict, runs: list[LoadedRun]) -> str:
    """The flight's status; for a record left "running" by a process that is gone, where the
    record ends."""
    status = meta.get("status", "unknown")
    if status != "running":
        return status
    pid = meta.get("pid")
    alive = writer_alive(meta)
    if alive:
        return f"running (process {pid} is still flying: partial)"
    if alive is None:
        return f"running on host {meta.get('host')} (process {pid}) or ended there: partial"
    with_rows = [r for r in runs if len(r.record.table)]
    if not with_rows:
        return "incomplete (process ended before the first setpoint)"
    last = with_rows[-1]
    t = float(last.record.table.t[-1])
    return f"incomplete (process ended at t = {t:.2f} s of run {last.label})"


def _fmt(v, unit="", digits=3) -> str:
    if v is None:
        return "not settled"
    if isinstance(v, float) and not math.isfinite(v):
        return "n/a"
    return f"{v:.{digits}g}{unit}"


def _at(value, t) -> str:
    if not math.isfinite(value):
        return "n/a"
    return f"{value:.3g} (t = {t:.2f} s)"


def write_plot(run: RunRecord, path: pathlib.Path, title: str, stale_after: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = run.tracking(stale_after)
    t, ref = run.table.t, run.table.reference
    truth = bool(np.any(np.isfinite(d["error_true"])))
    fig, axes = plt.subplots(5, 1, figsize=(9, 11), sharex=True)
    for ax, name, i in zip(axes[:3], ("x", "y", "z"), range(3), strict=True):
        ax.plot(t, ref[:, i], "k--", lw=1, label="trajectory")
        ax.plot(t, d[f"{name}_est"], "C0", lw=1.2, label="PX4's estimate")
        if truth:
            ax.plot(t, d[f"{name}_true"], "C2", lw=1.0, label="true position (simulator)")
        ax.set_ylabel(f"{name} (m)")
    axes[0].legend(loc="best", fontsize=8)
    # ψ unwrapped as the trajectory: the estimate drawn as reference + wrapped yaw error
    axes[3].plot(t, np.degrees(ref[:, 3]), "k--", lw=1)
    axes[3].plot(t, np.degrees(ref[:, 3] + d["yaw_error"]), "C0", lw=1.2)
    axes[3].set_ylabel("ψ (deg)")
    axes[4].plot(t, d["error_est"], "C3", lw=1.2, label=AGAINST_ESTIMATE)
    if truth:
        axes[4].plot(t, d["error_true"], "C2", lw=1.0, label=AGAINST_TRUTH)
    axes[4].legend(loc="best", fontsize=8)
    axes[4].set_ylabel("position error (m)")
    axes[4].set_xlabel("t (s)")
    for ax in axes:
        ax.axvline(run.table.duration, color="0.6", lw=0.8)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@dataclass
class Report:
    status: str
    labels: list[str]
    metrics: list[TrackingMetrics]
    torn: int


def report_folder(folder, *, plots: bool = True) -> Report:
    """Read a run folder, write summary.md, summary.json and the plots; return the metrics.

    ValueError (one line) for a folder that is not a flight record.
    """
    out = pathlib.Path(folder)
    meta = read_flight(out)
    cfg = meta.get("config", {})
    stale_after = float(cfg.get("stale_after", STALE_AFTER))
    tolerance = float(cfg.get("settle_tolerance", 0.15))
    runs = [load_run(out, meta, r) for r in meta.get("runs", []) if (out / r["file"]).is_file()]
    status = describe_status(meta, runs)
    all_metrics = [metrics(r.record, tolerance, stale_after, r.planned) for r in runs]
    labels = [r.label for r in runs]
    if plots:
        for r in runs:
            if len(r.record.table):
                write_plot(
                    r.record,
                    out / f"tracking_{r.label}.png",
                    f"{meta.get('mission', '')}: {SETPOINT_MODES[r.record.mode]} at "
                    f"{r.record.table.rate:g} Hz",
                    stale_after,
                )
    torn = sum(r.torn for r in runs)
    _write_summary(out, meta, status, labels, all_metrics, torn, stale_after)
    return Report(status, labels, all_metrics, torn)


def _write_summary(out, meta, status, labels, all_metrics, torn, stale_after) -> None:
    cfg, pk = meta.get("config", {}), meta.get("peaks", {})
    truth = any(m.truth_ticks > 0 for m in all_metrics)
    lines = [
        f"# Flight: {meta.get('mission', '?')}",
        "",
        f"Status: **{status}**",
        "",
        f"- started {meta.get('started', '?')}"
        + (f", ended {meta['ended']}" if "ended" in meta else ""),
        f"- connection `{cfg.get('connection')}`, stream {cfg.get('rate', math.nan):g} Hz, "
        f"takeoff altitude {cfg.get('takeoff_altitude', math.nan):g} m, hold "
        f"{cfg.get('hold', math.nan):g} s, settle tolerance "
        f"{cfg.get('settle_tolerance', math.nan):g} m",
    ]
    if pk:
        lines.append(
            f"- mission: {pk['duration']:.3g} s; peaks: horizontal speed "
            f"{pk['horizontal_speed']:.3g} m/s, climb {pk['climb_rate']:.3g} m/s, descent "
            f"{pk['descent_rate']:.3g} m/s, horizontal acceleration "
            f"{pk['horizontal_accel']:.3g} m/s², tilt {pk['tilt_deg']:.3g}°, yaw rate "
            f"{pk['yaw_rate_deg']:.3g}°/s, altitude {pk['min_altitude']:.3g}–"
            f"{pk['max_altitude']:.3g} m"
        )
    st, fence, anchor = meta.get("stream"), meta.get("fence"), meta.get("anchor")
    if anchor:
        lines.append(
            f"- one mission frame for every run ({anchor.get('frame')}), anchored "
            f"{anchor.get('settled_after_s', math.nan):.2f} s after the climb, once the "
            f"vehicle's mean speed was {anchor.get('mean_speed', math.nan):.3f} m/s (bound "
            f"{(anchor.get('bounds') or {}).get('speed', math.nan):g} m/s)"
        )
    if fence:
        lines.append(
            f"- fence: {fence['radius']:g} m around home up to {fence['max_altitude']:g} m, "
            f"uploaded to PX4 (GF_ACTION {fence['action']})"
        )
    if st:
        loss = st.get("com_of_loss_t")
        lines.append(
            f"- longest gap between two setpoints in offboard: {st['longest_gap_s']:.3f} s "
            f"({st.get('longest_gap_at') or 'n/a'})"
            + (f"; PX4's COM_OF_LOSS_T {loss:g} s" if loss is not None else "")
            + (f"; {st['held_by_mavsdk_plugin']} hold(s) between runs left to MAVSDK's offboard "
               "plugin's own 20 Hz re-sending" if st.get("held_by_mavsdk_plugin") else "")
        )  # fmt: skip
    lines += [
        "- error = 3-D distance between the trajectory and the vehicle's position at the same "
        "tick, in the mission frame (z up, anchored where offboard started), measured "
        f"**{AGAINST_ESTIMATE}** (its local position as received) and **{AGAINST_TRUTH}** "
        "(the HIL_STATE_QUATERNION ground truth, mapped into PX4's local frame through the "
        "estimator's global origin), each sample at the instant PX4 stamped it (its "
        "time_boot_ms / time_usec on the run's clock), the yaw likewise (the truth's attitude)"
        + ("" if truth else "; this vehicle sent no ground truth: only the estimate is known")
        + f". Ticks whose estimate (or truth) was older than {stale_after:g} s are stale and "
        "not counted. RMS and max over the mission; final = the last fresh tick (its time); "
        "settle = time after the trajectory's end until the error against the estimate stays "
        "below the tolerance; lag = delay of the estimate behind the trajectory minimising "
        "the RMS error",
        "",
        f"| run | setpoints | RMS {AGAINST_ESTIMATE} (m) | max (m) | final (m) "
        f"| RMS {AGAINST_TRUTH} (m) | max (m) | final (m) | estimate off the truth, RMS (m) "
        "| time to settle (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, m in zip(labels, all_metrics, strict=True):
        lines.append(
            f"| {label} | {SETPOINT_MODES[m.mode]} | {_fmt(m.rms_error_est)} | "
            f"{_fmt(m.max_error_est)} | {_at(m.final_error_est, m.final_time_est)} | "
            f"{_fmt(m.rms_error_true)} | {_fmt(m.max_error_true)} | "
            f"{_at(m.final_error_true, m.final_time_true)} | {_fmt(m.rms_estimate_error)} | "
            f"{_fmt(m.settle_time)} |"
        )
    lines += [
        "",
        f"| run | yaw RMS {AGAINST_ESTIMATE} (°) | max (°) | yaw RMS {AGAINST_TRUTH} (°) | "
        "max (°) | estimate's yaw off the truth, RMS (°) | lag (s) | RMS after lag (m) "
        "| ticks recorded / planned | sent | skipped | stale | rate (Hz) | longest gap (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, m in zip(labels, all_metrics, strict=True):
        lines.append(
            f"| {label} | {_fmt(m.yaw_rms_deg)} | {_fmt(m.yaw_max_deg)} | "
            f"{_fmt(m.yaw_rms_true_deg)} | {_fmt(m.yaw_max_true_deg)} | "
            f"{_fmt(m.yaw_estimate_error_rms_deg)} | {_fmt(m.lag)} | "
            f"{_fmt(m.rms_error_lagged)} | {m.ticks_recorded} / {m.ticks_planned} | "
            f"{m.ticks_sent} | {m.missed_ticks} | {m.stale_ticks} | "
            f"{_fmt(m.achieved_rate, digits=4)} | {_fmt(m.max_interval)} |"
        )
    files = ", ".join(f"`telemetry_{x}.csv`, `tracking_{x}.png`" for x in labels)
    lines += ["", "Files: `flight.json`" + (f", {files}" if files else "")]
    if torn:
        lines += ["", f"{torn} torn last line(s) (cut by the end of the process) ignored."]
    if (out / "px4").is_dir():
        ulgs = sorted(str(p.relative_to(out)) for p in (out / "px4").rglob("*.ulg"))
        lines += [
            "",
            "PX4's console output: `px4/px4.log`; its flight logs: "
            + (", ".join(f"`{u}`" for u in ulgs) if ulgs else "none written"),
        ]
    if meta.get("messages"):
        lines += ["", "Vehicle messages (latest):", ""] + [f"- {m}" for m in meta["messages"]]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    summary = {
        "mission": meta.get("mission"),
        "status": status,
        "recorded_status": meta.get("status"),
        "error_reference": {"*_est": AGAINST_ESTIMATE, "*_true": AGAINST_TRUTH},
        "stale_after": stale_after,
        "config": cfg,
        "limits": meta.get("limits"),
        "peaks": pk,
        "torn_lines": torn,
        "runs": [{"label": x, **asdict(m)} for x, m in zip(labels, all_metrics, strict=True)],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")


def summary_lines(rep: Report) -> list[str]:
    """One line per run for the terminal, each error with what it is measured against."""
    lines = []
    for label, m in zip(rep.labels, rep.metrics, strict=True):
        settle = "not settled" if m.settle_time is None else f"{m.settle_time:.2f} s"
        truth = (
            f"; {AGAINST_TRUTH}: RMS {m.rms_error_true:.3f} m, max {m.max_error_true:.3f} m"
            if m.truth_ticks
            else "; no ground truth"
        )
        lines.append(
            f"{label}: {AGAINST_ESTIMATE}: RMS {m.rms_error_est:.3f} m, max "
            f"{m.max_error_est:.3f} m, final {m.final_error_est:.3f} m at t = "
            f"{m.final_time_est:.2f} s, settle {settle}{truth}; {m.achieved_rate:.1f} Hz"
        )
    return lines
