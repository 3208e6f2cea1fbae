"""What a tracking error is measured against, tick by tick (one place for the CSV writer, the
report and the zenoh signals).

At each tick the reference (mission frame, z up) is compared with

- PX4's **estimate** (its local position, as received): ``error_est``;
- the **true position** (the simulator's ground truth mapped into PX4's local frame, see
  :mod:`flightstack.offboard.telemetry`), where the autopilot sends one: ``error_true``;

and ``estimate_error`` = |estimate − truth| tells how far PX4's estimate was off the truth.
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
    "stale",
)


def _distance(ax, ay, az, bx, by, bz):
    return np.sqrt((ax - bx) ** 2 + (ay - by) ** 2 + (az - bz) ** 2)


def derived(frame: LocalFrame, reference, estimate, stale_after: float) -> dict[str, np.ndarray]:
    """The :data:`DERIVED_COLUMNS` of ticks: ``reference`` rows (REFERENCE_COLUMNS) and
    ``estimate`` rows (:data:`ESTIMATE_COLUMNS`), both 2-D with one row per tick."""
    ref = np.atleast_2d(np.asarray(reference, dtype=float))
    e = np.atleast_2d(np.asarray(estimate, dtype=float))
    x, y, z = frame.position_from_ned(e[:, 0], e[:, 1], e[:, 2])
    vx, vy, vz = frame.rotate_from_ned(e[:, 3], e[:, 4], e[:, 5])
    psi = frame.yaw_from_ned(e[:, 8])
    xt, yt, zt = frame.position_from_ned(e[:, 10], e[:, 11], e[:, 12])
    with np.errstate(invalid="ignore"):
        fresh = e[:, 9] <= stale_after  # NaN (skipped tick) and inf (never received): False
        truth_fresh = e[:, 13] <= stale_after
    nan = np.nan
    err_est = np.where(fresh, _distance(x, y, z, ref[:, 0], ref[:, 1], ref[:, 2]), nan)
    err_true = np.where(truth_fresh, _distance(xt, yt, zt, ref[:, 0], ref[:, 1], ref[:, 2]), nan)
    est_err = np.where(fresh & truth_fresh, _distance(x, y, z, xt, yt, zt), nan)
    yaw_err = np.where(fresh, wrap_angle(psi - ref[:, 3]), nan)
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
        "stale": stale,
    }
