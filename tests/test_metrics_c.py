"""The summary's reductions in C (fmus/master/metrics.c, ``cosim.results.Reductions``) against
the numpy formulas they replaced, on random records: every metric to rounding (1e-12 of its
scale; the tilt also within the rounding of its cosine, which acos amplifies near 0), the same
NaN and infinity semantics (a NaN anywhere a metric reads makes it NaN), 1-row and empty
records, roles whose columns the record lacks. And the same bits however the rows are fed: in
one call over a row-major or a column-major record, or one row at a time as the native loop
feeds them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim.results import Reductions, RunRecord, metrics

EPS = np.finfo(float).eps
ROLES = ("reference", "flown", "tilt", "rotor_speed", "current", "energy", "power", "swing")


def numpy_metrics(rd: RunRecord) -> dict[str, float]:
    """The reductions as cosim.results.metrics computed them with numpy before they moved to C,
    with a NaN in any signal propagating through the max over the signals (numpy's max over
    them all; Python's max() over per-signal maxima dropped a NaN after the first signal)."""
    with np.errstate(all="ignore"):  # the NaN and infinities the records hold
        return _numpy_metrics(rd)


def _numpy_metrics(rd: RunRecord) -> dict[str, float]:
    roles = rd.meta.get("summary_roles", {})
    out: dict[str, float] = {}
    t = rd.rows[:, 0]
    if not len(t):
        return out
    have = set(rd.columns)

    def cols(role):
        return [rd.column(n) for n in roles.get(role, []) if n in have]

    def amax(arrays):
        return float(np.max(np.abs(np.stack(arrays))))

    ref, flown = cols("reference"), cols("flown")
    if ref and len(ref) == len(flown):
        err = np.sqrt(sum((f - r) ** 2 for r, f in zip(ref, flown, strict=True)))
        out["tracking_error_rms_m"] = float(np.sqrt(np.mean(err**2)))
        out["tracking_error_max_m"] = float(np.max(err))
        out["final_error_m"] = float(err[-1])
    tilt = cols("tilt")
    if len(tilt) >= 2:
        c = np.cos(tilt[0]) * np.cos(tilt[1])
        out["max_tilt_deg"] = float(np.degrees(np.max(np.arccos(np.clip(c, -1.0, 1.0)))))
    elif len(tilt) == 1:
        out["max_tilt_deg"] = float(np.degrees(np.max(np.abs(tilt[0]))))
    rotors = cols("rotor_speed")
    if rotors and len(t) > 1:
        dt = np.diff(t)
        out["max_rotor_speed_rad_s"] = amax(rotors)
        out["max_rotor_acceleration_rad_s2"] = amax([np.diff(w) / dt for w in rotors])
    currents = cols("current")
    if currents:
        out["max_current_A"] = amax(currents)
        out["rms_current_A"] = float(np.sqrt(np.mean([np.mean(i**2) for i in currents])))
    energy = cols("energy")
    if energy:
        out["electrical_energy_J"] = float(sum(e[-1] - e[0] for e in energy))
    power = cols("power")
    if power:
        total = sum(power)
        out["peak_power_W"] = float(np.max(total))
        out["mean_power_W"] = float(np.mean(total))
    swing = cols("swing")
    if swing:
        out["max_swing_deg"] = float(np.degrees(amax(swing)))
        if ref:
            moving = np.zeros(len(t), dtype=bool)
            for r in ref:
                moving[1:] |= np.abs(np.diff(r)) > 1e-12
            idx = np.nonzero(moving)[0]
            end = int(idx[-1]) + 1 if len(idx) else 0
            if end < len(t) - 1:
                out["reference_end_s"] = float(t[end])
                out["residual_swing_deg"] = float(np.degrees(amax([s[end:] for s in swing])))
    return out


def scales(rd: RunRecord, ref: dict[str, float]) -> dict[str, float]:
    """What each metric's rounding is relative to: itself, or for the sums of signed terms
    the sum of their magnitudes; the tilt, also the rounding of its cosine through acos."""
    roles, have = rd.meta["summary_roles"], set(rd.columns)

    def cols(role):
        return [np.abs(rd.column(n)) for n in roles.get(role, []) if n in have]

    out = {k: abs(v) for k, v in ref.items()}
    if "electrical_energy_J" in ref:
        out["electrical_energy_J"] = float(sum(e[-1] + e[0] for e in cols("energy")))
    if "mean_power_W" in ref:
        out["mean_power_W"] = float(np.mean(sum(cols("power"))))
    if "max_tilt_deg" in ref and len(cols("tilt")) >= 2:
        theta = math.radians(ref["max_tilt_deg"])
        # d acos(c) = -dc / sin(theta): a few ulps of c, in degrees, relative to 1e-12
        out["max_tilt_deg"] += math.degrees(8 * EPS / max(math.sin(theta), 1e-300)) / 1e-12
    return out


def assert_close(got: dict, ref: dict, scale: dict) -> None:
    assert list(got) == list(ref)  # the same metrics, in the summary's order
    for k, b in ref.items():
        a = got[k]
        if math.isnan(b) or math.isnan(a):
            assert math.isnan(a) and math.isnan(b), (k, a, b)
        elif a != b:
            assert math.isfinite(a) and math.isfinite(b), (k, a, b)
            assert abs(a - b) <= 1e-12 * scale[k], (k, a, b, scale[k])


SPECIAL = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0])


@st.composite
def records(draw):
    """A record of 0..40 rows with random roles over its columns, some of a role's signals
    missing from the record; values moderate, a few NaN or infinite, references often at
    rest (repeated values)."""
    n = draw(st.integers(0, 40))
    roles: dict[str, list[str]] = {}
    columns: list[str] = []
    pairs = draw(st.integers(0, 3))
    for role in ROLES:
        k = pairs if role in ("reference", "flown") else draw(st.integers(0, 4))
        names = [f"{role}{i}" for i in range(k)]
        roles[role] = names
        for name in names:
            if draw(st.integers(0, 9)) > 0:  # 1 in 10 missing from the record
                columns.append(name)
    special = draw(st.booleans())
    elements = st.floats(-1e3, 1e3, allow_nan=False)
    if special:
        elements = st.one_of(elements, SPECIAL)
    data = np.empty((n, 1 + len(columns)))
    data[:, 0] = np.cumsum(draw(st.lists(st.floats(1e-3, 1.0), min_size=n, max_size=n)))
    for j, name in enumerate(columns, 1):
        if name.startswith("reference"):
            levels = draw(st.lists(st.sampled_from([0.0, 0.5, 2.0]), min_size=n, max_size=n))
            data[:, j] = levels
        elif name.startswith("tilt"):
            data[:, j] = draw(st.lists(st.floats(-3.5, 3.5), min_size=n, max_size=n))
        else:
            data[:, j] = draw(st.lists(elements, min_size=n, max_size=n))
    if special and n and columns and draw(st.booleans()):
        data[draw(st.integers(0, n - 1)), draw(st.integers(1, len(columns)))] = draw(SPECIAL)
    meta = {"summary_roles": roles, "steps_done": max(0, n - 1), "wall_time": 0.0}
    return RunRecord.from_meta(columns, data, meta)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(records())
def test_the_c_reductions_are_the_numpy_formulas_to_rounding(rd):
    got = metrics(rd)
    assert got.pop("simulated_time_s") == (float(rd.rows[-1, 0] - rd.rows[0, 0]) if len(rd.rows)
                                            else 0.0)  # fmt: skip
    ref = numpy_metrics(rd)
    assert_close(got, ref, scales(rd, ref))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(records())
def test_the_same_bits_however_the_rows_are_fed(rd):
    """One call over a row-major or a column-major record, or row by row as the native loop
    (its outputs in another order than the record's columns)."""
    roles, rows = rd.meta["summary_roles"], rd.rows
    whole = metrics(rd)
    fortran = Reductions(roles, rd.columns)
    fortran.feed(np.asfortranarray(rows))
    order = rd.columns[::-1]  # the loop's own columns
    loop = Reductions(roles, order)
    for r in rows:
        loop.row(r[0], r[1:][::-1])
    assert fortran.rows == loop.rows == len(rows)
    for m in (fortran, loop):
        assert {k: np.float64(v).tobytes() for k, v in metrics(rd, m).items()} == {
            k: np.float64(v).tobytes() for k, v in whole.items()}  # fmt: skip


def quad_like(n: int) -> RunRecord:
    roles = {r: [f"{r}{i}" for i in range(2 if r == "tilt" else 3)] for r in ROLES}
    columns = [c for names in roles.values() for c in names]
    rng = np.random.default_rng(5)
    data = np.column_stack([np.arange(n) * 0.001, rng.uniform(-1, 1, (n, len(columns)))])
    meta = {"summary_roles": roles, "steps_done": max(0, n - 1), "wall_time": 0.0}
    return RunRecord.from_meta(columns, data, meta)


def test_one_row_and_an_empty_record():
    one = metrics(quad_like(1))
    assert "max_rotor_speed_rad_s" not in one and "max_rotor_acceleration_rad_s2" not in one
    assert "residual_swing_deg" not in one  # no row after the reference's rest
    assert one["final_error_m"] == one["tracking_error_max_m"] == one["tracking_error_rms_m"]
    assert_close(one, {**numpy_metrics(quad_like(1)), "simulated_time_s": 0.0},
                 {k: abs(v) + 1 for k, v in one.items()})  # fmt: skip
    empty = quad_like(1)
    empty.data = empty.data[:0]
    assert metrics(empty) == {"simulated_time_s": 0.0}


def test_repeated_times_give_numpys_infinite_or_nan_acceleration():
    rd = quad_like(4)
    rd.data[2, 0] = rd.data[1, 0]  # dt = 0: a jump is infinite, no change 0/0 = NaN
    w = "rotor_speed0"
    rd.data[2, 1 + rd.columns.index(w)] = rd.data[1, 1 + rd.columns.index(w)]
    got, ref = metrics(rd), numpy_metrics(rd)
    assert math.isnan(ref["max_rotor_acceleration_rad_s2"])
    assert math.isnan(got["max_rotor_acceleration_rad_s2"])
    for j in range(3):  # every rotor jumps: infinite
        c = 1 + rd.columns.index(f"rotor_speed{j}")
        rd.data[2, c] = rd.data[1, c] + 1.0
    assert metrics(rd)["max_rotor_acceleration_rad_s2"] == math.inf
    assert numpy_metrics(rd)["max_rotor_acceleration_rad_s2"] == math.inf


@pytest.mark.parametrize("role", ["rotor_speed", "current", "swing"])
def test_a_nan_in_any_signal_makes_its_max_nan(role):
    rd = quad_like(6)
    rd.data[3, 1 + rd.columns.index(f"{role}2")] = math.nan  # not the role's first signal
    key = {"rotor_speed": "max_rotor_speed_rad_s", "current": "max_current_A",
           "swing": "max_swing_deg"}[role]  # fmt: skip
    assert math.isnan(metrics(rd)[key])
