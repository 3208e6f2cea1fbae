"""What a tracking error is measured against, tick by tick (one place for the CSV writer, the
report and the zenoh signals).

At each tick the reference (mission frame, z up) is compared with

- PX4's **estimate** (its local position, as received): ``error_est``;
- the **true position** (the simulator's ground truth mapped into PX4's local frame, see
  :mod:`flightstack.offboard.telemetry`), where the autopilot sends one: ``error_true``;

and ``estimate_error`` = |estimate − truth| tells how far PX4's estimate was off the truth;
the yaw likewise (``yaw_error`` against the estimate, ``yaw_error_true`` against the truth's
attitude, ``yaw_estimate_error`` the estimator's own).

**On PX4's clock.** Each sample is compared with the reference at the instant PX4 stamped it
(``time_boot_ms`` / ``time_usec`` mapped onto the run's clock, see
:class:`flightstack.offboard.telemetry.Px4Clock`), not at the tick it was read on: the
reference is interpolated over the table at ``send_time − position_px4_age`` (the truth at
``send_time − truth_px4_age``). Where PX4's stamp is unknown (NaN age) the tick's own
reference is used (arrival timing).
A tick whose estimate (or truth) is older than ``stale_after`` seconds when the setpoint goes
out is **stale**: what was recorded is kept, but it is not counted as tracking (its error is
NaN). That is what happens after a link loss, until the watchdog stops the stream.
"""

from __future__ import annotations

import numpy as np

from flightstack.mission.frames import LocalFrame, wrap_angle

#: what the setpoint loop records at every tick (the vehicle state's snapshot,
#: flightstack/offboard/telemetry.py): PX4's estimate (NED, m and m/s), attitude (rad), the
#: age of the latest position estimate (s), the true position (NED, m, in PX4's local frame;
#: NaN without a ground truth) and its age (s)
ESTIMATE_COLUMNS = (
    "est_north",
    "est_east",
    "est_down",
    "est_v_north",
    "est_v_east",
    "est_v_down",
    "roll",
    "pitch",
    "yaw_est",
    "position_age",
    "true_north",
    "true_east",
    "true_down",
    "truth_age",
    "position_px4_age",
    "truth_px4_age",
    "yaw_true",
)

#: default staleness bound (s): 5 periods of the 50 Hz position stream the flight stack asks
#: for (3 of PX4's default 30 Hz LOCAL_POSITION_NED on its onboard link)
STALE_AFTER = 0.1

#: derived columns, in CSV order: the estimate and the truth in the mission frame, the errors
#: (m; yaw rad), and the stale flag (1 = the estimate was older than the bound, NaN = skipped)
DERIVED_COLUMNS = (
    "x_est",
    "y_est",
    "z_est",
    "psi_est",
    "vx_est",
    "vy_est",
    "vz_est",
    "x_true",
    "y_true",
    "z_true",
    "error_est",
    "error_true",
    "estimate_error",
    "yaw_error",
    "psi_true",
    "yaw_error_true",
    "yaw_estimate_error",
    "stale",
)


def _distance(ax, ay, az, bx, by, bz):
    return np.sqrt((ax - bx) ** 2 + (ay - by) ** 2 + (az - bz) ** 2)


def reference_at(t, reference, times) -> np.ndarray:
    """Rows of ``reference`` (sampled at the grid ``t``) linearly interpolated at ``times``
    (NaN where a time is NaN or outside the grid); ψ interpolated as given (the table's ψ is
    continuous)."""
    t = np.asarray(t, dtype=float)
    ref = np.atleast_2d(np.asarray(reference, dtype=float))
    times = np.asarray(times, dtype=float)
    out = np.full((times.size, ref.shape[1]), np.nan)
    ok = np.isfinite(times) & (times >= (t[0] if t.size else np.inf)) & (
        times <= (t[-1] if t.size else -np.inf)
    )
    if np.any(ok):
        for j in range(ref.shape[1]):
            out[ok, j] = np.interp(times[ok], t, ref[:, j])
    return out


def derived(
    frame: LocalFrame,
    reference,
    estimate,
    stale_after: float,
    *,
    send_time=None,
    table_t=None,
    table_reference=None,
) -> dict[str, np.ndarray]:
    """The :data:`DERIVED_COLUMNS` of ticks: ``reference`` rows (REFERENCE_COLUMNS, at the
    ticks) and ``estimate`` rows (:data:`ESTIMATE_COLUMNS`), both 2-D with one row per tick.

    With ``send_time`` (s on the run's clock, per tick) and the whole table (``table_t``,
    ``table_reference``), each sample is compared with the reference at the instant PX4
    stamped it (see the module docstring); else with the tick's reference."""
    ref = np.atleast_2d(np.asarray(reference, dtype=float))
    e = np.atleast_2d(np.asarray(estimate, dtype=float))
    ref_est, ref_true = ref, ref
    if send_time is not None and table_t is not None and e.shape[1] > 14:
        send = np.asarray(send_time, dtype=float)
        ref_est = _stamped(ref, reference_at(table_t, table_reference, send - e[:, 14]))
        ref_true = _stamped(ref, reference_at(table_t, table_reference, send - e[:, 15]))
    x, y, z = frame.position_from_ned(e[:, 0], e[:, 1], e[:, 2])
    vx, vy, vz = frame.rotate_from_ned(e[:, 3], e[:, 4], e[:, 5])
    psi = frame.yaw_from_ned(e[:, 8])
    xt, yt, zt = frame.position_from_ned(e[:, 10], e[:, 11], e[:, 12])
    yaw_true = e[:, 16] if e.shape[1] > 16 else np.full(len(e), np.nan)
    psi_true = frame.yaw_from_ned(yaw_true)
    with np.errstate(invalid="ignore"):
        fresh = e[:, 9] <= stale_after  # NaN (skipped tick) and inf (never received): False
        truth_fresh = e[:, 13] <= stale_after
    nan = np.nan
    err_est = np.where(fresh, _distance(x, y, z, ref_est[:, 0], ref_est[:, 1], ref_est[:, 2]), nan)
    err_true = np.where(
        truth_fresh, _distance(xt, yt, zt, ref_true[:, 0], ref_true[:, 1], ref_true[:, 2]), nan
    )
    est_err = np.where(fresh & truth_fresh, _distance(x, y, z, xt, yt, zt), nan)
    yaw_err = np.where(fresh, wrap_angle(psi - ref_est[:, 3]), nan)
    yaw_err_true = np.where(truth_fresh, wrap_angle(psi_true - ref_true[:, 3]), nan)
    yaw_est_err = np.where(fresh & truth_fresh, wrap_angle(psi - psi_true), nan)
    stale = np.where(np.isnan(e[:, 9]), nan, (~fresh).astype(float))
    return {
        "x_est": x,
        "y_est": y,
        "z_est": z,
        "psi_est": psi,
        "vx_est": vx,
        "vy_est": vy,
        "vz_est": vz,
        "x_true": xt,
        "y_true": yt,
        "z_true": zt,
        "error_est": err_est,
        "error_true": err_true,
        "estimate_error": est_err,
        "yaw_error": yaw_err,
        "psi_true": psi_true,
        "yaw_error_true": yaw_err_true,
        "yaw_estimate_error": yaw_est_err,
        "stale": stale,
    }


def _stamped(tick_reference: np.ndarray, at_stamp: np.ndarray) -> np.ndarray:
    """The reference at PX4's stamps where known, else the tick's own."""
    return np.where(np.isfinite(at_stamp[:, :1]), at_stamp, tick_reference)
