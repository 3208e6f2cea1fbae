"""The wind model (fmus/wind/wind.c) against analytic facts: the 1-cos gust's shape, the Dryden
intensities and scale lengths of MIL-F-8785C, the turbulence's variance, autocorrelation and
spectrum against the Dryden forms within stated statistical bounds (seeded, so each check is
deterministic), the mean wind's direction; the body's drift in a mean wind; the FMU in both
interfaces of the body; bad parameters in one line.

Statistical bounds: for N samples of a stationary Gaussian process with autocorrelation
rho_k, the sample variance has relative standard deviation sqrt(2/N sum_k rho_k^2) (all lags
k); the sample autocorrelation at a lag, about 1/sqrt(N_eff); a Welch estimate averaged over
M bins of K segments, 1/sqrt(K M). Every check allows 5 such standard deviations.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import welch

from cosim.models.multirotor import Aerodynamics, MultirotorBody, x500
from cosim.models.wind import (
    LEVELS,
    PARAMETERS,
    TUNABLE,
    Wind,
    dryden_parameters,
    dryden_psd,
    gust,
)

FT, KT = 0.3048, 1852.0 / 3600.0


def samples(wind: Wind, n: int, dt: float) -> dict[str, np.ndarray]:
    out = {k: np.empty(n) for k in ("t", "turb_u", "turb_v", "turb_w", "wind_x", "wind_y",
                                     "wind_z", "gust")}  # fmt: skip
    for k in range(n):
        wind.step(dt)
        y = wind.outputs()
        out["t"][k] = wind.time
        for name in out:
            if name != "t":
                out[name][k] = y[name]
    return out


def rho_u(tau, T):
    """Dryden u: the autocorrelation of 1/(1 + T s), exp(-tau/T)."""
    return np.exp(-np.abs(tau) / T)


def rho_vw(tau, T):
    """Dryden v, w: the autocorrelation of (1 + sqrt(3) T s)/(1 + T s)^2,
    (1 - tau/(2T)) exp(-tau/T)."""
    a = np.abs(tau) / T
    return (1.0 - 0.5 * a) * np.exp(-a)


# ------------------------------------------------------------------ parameters


def test_table_faults_and_defaults():
    assert LEVELS == ("none", "light", "moderate", "severe")
    assert set(TUNABLE) == {"mean_speed", "mean_heading", "gust_amplitude", "gust_heading",
                            "gust_start", "gust_length"}  # fmt: skip
    assert PARAMETERS["turbulence"] == "none" and PARAMETERS["mean_speed"] == 0.0
    w = Wind()
    w.step(0.01)
    assert all(v == 0.0 for v in w.outputs().values())  # calm by default


@pytest.mark.parametrize("level, w20_kt", [("light", 15.0), ("moderate", 30.0),
                                           ("severe", 45.0)])  # fmt: skip
def test_dryden_intensities_and_scales_are_mil_f_8785c(level, w20_kt):
    sw = 0.1 * w20_kt * KT
    # at 1000 ft the low-altitude formulas meet the medium-altitude values: L = 1000 ft for
    # every component, sigma_u = sigma_v = sigma_w (0.177 + 0.000823 * 1000 = 1)
    d = dryden_parameters(level, 1000 * FT)
    assert d["L_u"] == d["L_v"] == pytest.approx(1000 * FT, rel=1e-12)
    assert d["L_w"] == pytest.approx(1000 * FT, rel=1e-15)
    assert d["sigma_u"] == d["sigma_v"] == pytest.approx(sw, rel=1e-12)
    assert d["sigma_w"] == pytest.approx(sw, rel=1e-15)
    # at 100 ft: L_u = 100/(0.2593)^1.2 ft, sigma_u = sigma_w/(0.2593)^0.4
    d = dryden_parameters(level, 100 * FT)
    base = 0.177 + 0.000823 * 100
    assert d["L_u"] == pytest.approx(100 / base**1.2 * FT, rel=1e-12)
    assert d["L_w"] == pytest.approx(100 * FT, rel=1e-12)
    assert d["sigma_u"] == pytest.approx(sw / base**0.4, rel=1e-12)
    # below 10 ft the model's lower bound holds
    assert dryden_parameters(level, 0.0) == dryden_parameters(level, 10 * FT)
    assert dryden_parameters("none", 50.0)["sigma_u"] == 0.0


def test_dryden_psd_integrates_to_the_variance():
    from scipy.integrate import quad

    for axis in "uvw":
        total, _ = quad(lambda w, a=axis: dryden_psd(a, 1.7, 40.0, 5.0, w), 0, np.inf, limit=200)
        assert total == pytest.approx(1.7**2, rel=1e-8)


# ------------------------------------------------------------------ gust and mean wind


def test_gust_is_the_1_cos_shape_exactly():
    a, t0, length = 4.0, 0.5, 2.0
    w = Wind(gust_amplitude=a, gust_heading=90.0, gust_start=t0, gust_length=length)
    s = samples(w, 3000, 1e-3)
    t = s["t"]
    inside = (t >= t0) & (t <= t0 + length)
    expected = np.where(inside, 0.5 * a * (1.0 - np.cos(2.0 * math.pi * (t - t0) / length)), 0.0)
    np.testing.assert_array_equal(s["gust"], expected)  # the formula, bit for bit
    assert gust(a, t0, length, t0 + 0.5 * length) == a  # the peak at the middle
    assert gust(a, t0, length, t0 - 1e-9) == 0.0 == gust(a, t0, length, t0 + length + 1e-9)
    # towards +y (heading 90 deg): wind_y is the gust, wind_x only cos(90 deg) of it
    np.testing.assert_allclose(s["wind_y"], s["gust"], rtol=1e-15, atol=0)
    assert np.max(np.abs(s["wind_x"])) <= 1e-15 * a
    # symmetric about its middle, continuous with a continuous slope at both ends
    mid = t0 + 0.5 * length
    for dt in (0.1, 0.37, 0.9):
        assert gust(a, t0, length, mid - dt) == pytest.approx(gust(a, t0, length, mid + dt),
                                                              rel=1e-12)  # fmt: skip
    assert gust(a, t0, length, t0 + 1e-4) == pytest.approx(a * (math.pi * 1e-4 / length) ** 2,
                                                           rel=1e-6)  # fmt: skip


def test_mean_wind_direction_and_a_tunable_shift():
    w = Wind(mean_speed=5.0, mean_heading=30.0)
    w.step(0.01)
    y = w.outputs()
    assert (y["wind_x"], y["wind_y"], y["wind_z"]) == pytest.approx(
        (5.0 * math.cos(math.radians(30)), 5.0 * math.sin(math.radians(30)), 0.0), abs=1e-15
    )
    w.set(mean_heading=-90.0, mean_speed=2.0)  # between steps, as an FMU host may
    w.step(0.01)
    assert (w.outputs()["wind_x"], w.outputs()["wind_y"]) == pytest.approx((0.0, -2.0),
                                                                           abs=1e-15)  # fmt: skip
    with pytest.raises(ValueError, match="'turbulence' is not a tunable wind parameter"):
        w.set(turbulence=2)


# ------------------------------------------------------------------ Dryden turbulence

#: seeded runs: sweep speed 40 m/s at 30 m (moderate): T_u = L_u/V = 2.6 s, T_w = 0.75 s
DT = 0.02
N = 100_000  # 2000 s: 770 T_u, 2700 T_w


@pytest.fixture(scope="module")
def field():
    w = Wind(turbulence="moderate", altitude=30.0, sweep_speed=40.0, mean_speed=2.0,
             mean_heading=0.0, seed=7)  # fmt: skip
    return w.dryden(), samples(w, N, DT)


def _variance_bound(rho, T):
    k = np.arange(-int(40 * T / DT), int(40 * T / DT) + 1)
    return math.sqrt(2.0 / N * np.sum(rho(k * DT, T) ** 2))


@pytest.mark.parametrize("axis", "uvw")
def test_turbulence_variance_is_sigma_squared(field, axis):
    d, s = field
    x = s[f"turb_{axis}"]
    T = d[f"L_{axis}"] / d["V"]
    rel = _variance_bound(rho_u if axis == "u" else rho_vw, T)
    assert abs(np.mean(x)) < 5 * d[f"sigma_{axis}"] * math.sqrt(2 * T / (N * DT))
    assert np.var(x) / d[f"sigma_{axis}"] ** 2 == pytest.approx(1.0, abs=5 * rel)
    assert rel < 0.1  # the bound is tight enough to mean something


@pytest.mark.parametrize("axis", "uvw")
def test_turbulence_autocorrelation_is_drydens(field, axis):
    d, s = field
    x = s[f"turb_{axis}"] - np.mean(s[f"turb_{axis}"])
    T = d[f"L_{axis}"] / d["V"]
    rho = rho_u if axis == "u" else rho_vw
    n_eff = N * DT / (2 * T)
    for tau in (0.25 * T, 0.5 * T, T, 2 * T):
        k = int(round(tau / DT))
        r = np.dot(x[:-k], x[k:]) / np.dot(x, x)
        assert r == pytest.approx(rho(k * DT, T), abs=5 / math.sqrt(n_eff))


@pytest.mark.parametrize("axis", "uvw")
def test_turbulence_spectrum_is_drydens(field, axis):
    d, s = field
    x = s[f"turb_{axis}"]
    nper = 4096
    f, p = welch(x, fs=1.0 / DT, nperseg=nper, detrend=False)  # one-sided, per Hz
    k_segments = 2 * N // nper - 1  # (half overlap)
    omega = 2 * math.pi * f
    model = np.array([2 * math.pi * dryden_psd(axis, d[f"sigma_{axis}"], d[f"L_{axis}"],
                                               d["V"], w) for w in omega])  # fmt: skip
    # bands of 16 bins from the fourth bin up to a tenth of the Nyquist frequency (where
    # the sampled process's aliasing is below 1 %): estimate/model within 5 sigma
    top = int(0.1 * len(f))
    worst = 0.0
    for lo in range(4, top - 16, 16):
        ratio = np.mean(p[lo : lo + 16]) / np.mean(model[lo : lo + 16])
        worst = max(worst, abs(ratio - 1.0))
        assert ratio == pytest.approx(1.0, abs=5 / math.sqrt(0.5 * k_segments * 16))
    assert worst > 0.0


def test_turbulence_is_seeded_and_streams_are_independent():
    a = samples(Wind(turbulence="light", mean_speed=5.0, seed=3), 500, 0.01)
    b = samples(Wind(turbulence="light", mean_speed=5.0, seed=3), 500, 0.01)
    c = samples(Wind(turbulence="light", mean_speed=5.0, seed=4), 500, 0.01)
    for k in ("turb_u", "turb_v", "turb_w"):
        np.testing.assert_array_equal(a[k], b[k])
        assert not np.array_equal(a[k], c[k])
    assert abs(np.corrcoef(a["turb_u"], a["turb_v"])[0, 1]) < 0.9


def test_turbulence_axes_follow_the_mean_wind():
    w = Wind(turbulence="severe", mean_speed=4.0, mean_heading=90.0, seed=5)
    s = samples(w, 200, 0.01)
    # heading 90 deg: u along +y, v (to the left) along -x, w up
    np.testing.assert_allclose(s["wind_y"], 4.0 + s["turb_u"], rtol=0, atol=1e-14)
    np.testing.assert_allclose(s["wind_x"], -s["turb_v"], rtol=0, atol=1e-14)
    np.testing.assert_array_equal(s["wind_z"], s["turb_w"])


@pytest.mark.parametrize("params, message", [
    ({"turbulence": "light"}, "sweep_speed must be > 0 when there is turbulence"),
    ({"altitude": 350.5}, "altitude must be in [0.0, 304.8], got 350.5"),
    ({"gust_length": 0.0}, "gust_length must be a finite number > 0, got 0.0"),
    ({"mean_speed": -1.0}, "mean_speed must be a finite number >= 0, got -1.0"),
    ({"seed": -2}, "seed must be an integer >= 0, got -2"),
    ({"turbulence": "gale"}, "turbulence must be one of none, light, moderate, severe"),
])  # fmt: skip
def test_bad_parameters_in_one_line(params, message):
    with pytest.raises(ValueError, match=None) as err:
        Wind(**params)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_bad_tunable_value_stops_the_step():
    w = Wind()
    w.set(gust_length=-1.0)
    with pytest.raises(ValueError, match="gust_length must be a finite number > 0, got -1.0"):
        w.step(0.01)


# ------------------------------------------------------------------ the body in the wind


def _hover_drift(heading_deg, aero, speed=5.0):
    af = x500()
    body = MultirotorBody(af, aero=aero)
    hover = af.hover_omega()
    wind = Wind(mean_speed=speed, mean_heading=heading_deg)
    for _ in range(500):  # 0.5 s
        y = wind.outputs()
        body.step(1e-3, **{f"omega_{i}": hover for i in range(1, 5)},
                  wind_x=y["wind_x"], wind_y=y["wind_y"], wind_z=y["wind_z"])  # fmt: skip
        wind.step(1e-3)
    out = body.outputs()
    return out["x"], out["y"], out["vx"], out["vy"]


@pytest.mark.parametrize("heading", [30.0, 135.0, -100.0])
def test_a_hovering_body_drifts_downwind(heading):
    # rotor drag only (isotropic across the rotor axis): the drift is along the wind exactly,
    # up to rounding (the quad-X's inertia is symmetric: the drag torque tilts it in the
    # wind's plane)
    iso = Aerodynamics(drag_area=(0.0, 0.0, 0.0), rolling_moment=0.0)
    x, y, vx, vy = _hover_drift(heading, iso)
    assert math.degrees(math.atan2(vy, vx)) == pytest.approx(heading, abs=1e-6)
    assert math.degrees(math.atan2(y, x)) == pytest.approx(heading, abs=1e-6)
    assert 0.05 < math.hypot(vx, vy) < 5.0  # towards the wind speed, not beyond it
    # the x500's air: downwind within 10 degrees (measured 6.2-8.2: the rotors' rolling
    # moment, about the airspeed's axis, tilts the thrust across the wind; the body drag
    # differs along x and y)
    x, y, vx, vy = _hover_drift(heading, Aerodynamics())
    off = math.degrees(math.atan2(vy, vx)) - heading
    assert 1.0 < abs((off + 180) % 360 - 180) < 10.0
    # in a vacuum the wind does nothing (bit for bit the calm hover)
    assert _hover_drift(heading, None) == _hover_drift(heading, None, speed=0.0)


# ------------------------------------------------------------------ the FMUs


@pytest.fixture(scope="module")
def fmus():
    from conftest import session_fmu_dir

    from cosim.fmi.catalogue import build_fmus

    return build_fmus(session_fmu_dir(), ["wind", "multirotor_body"])


def test_wind_fmu_gust_and_tunable_parameters(fmus):
    from fmpy import read_model_description, simulate_fmu

    md = read_model_description(str(fmus["wind"]))
    var = {v.name: v for v in md.modelVariables}
    assert {n for n, v in var.items() if v.variability == "tunable"} == set(TUNABLE)
    assert var["turbulence"].variability == "fixed" and md.modelExchange is None
    start = {"gust_amplitude": 3.0, "gust_start": 0.2, "gust_length": 0.4, "mean_speed": 1.0,
             "mean_heading": 180.0}  # fmt: skip
    r = simulate_fmu(str(fmus["wind"]), start_values=start, stop_time=1.0, output_interval=1e-3,
                     step_size=1e-3, output=["gust", "wind_x", "wind_y"])  # fmt: skip
    # the shape at the host's communication points (the FMU samples at t + dt of the host)
    t = r["time"]
    inside = (t >= 0.2) & (t <= 0.6)
    ref = np.where(inside, 1.5 * (1.0 - np.cos(2.0 * math.pi * (t - 0.2) / 0.4)), 0.0)
    np.testing.assert_allclose(r["gust"], ref, rtol=0, atol=1e-13)
    assert np.max(r["gust"]) == pytest.approx(3.0, rel=1e-12)
    # (the gust towards +x, its default heading; the mean wind towards -x)
    np.testing.assert_allclose(r["wind_x"], -1.0 + r["gust"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(r["wind_y"], 0.0, rtol=0, atol=1e-15)


def test_body_in_wind_me_equals_cs(fmus):
    """The wind inputs in both interfaces: a hovering x500 (its air) pushed by a 4 m/s wind
    towards +x and 2 m/s towards -y, ME under CVode against the co-simulation step."""
    from fmpy import simulate_fmu

    from cosim.fmi.cache import extracted

    path = str(extracted(fmus["multirotor_body"]))
    start = {f"omega_{i}": x500().hover_omega() for i in range(1, 5)}
    start.update(wind_x=4.0, wind_y=-2.0)
    out = ["x", "y", "z", "vx", "vy", "air_x", "air_y"]
    kw = dict(start_values=start, stop_time=1.0, output_interval=0.01, output=out)
    me = simulate_fmu(path, fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-8,
                      **kw)  # fmt: skip
    cs = simulate_fmu(path, fmi_type="CoSimulation", **kw)
    for name in ("x", "y", "vx", "vy"):
        assert np.max(np.abs(me[name][-1] - cs[name][-1])) < 1e-6, name
    # downwind (within 15 degrees: the rolling moments tilt the thrust across the wind)
    heading = math.degrees(math.atan2(cs["vy"][-1], cs["vx"][-1]))
    assert heading == pytest.approx(math.degrees(math.atan2(-2.0, 4.0)), abs=15.0)
    assert math.hypot(cs["vx"][-1], cs["vy"][-1]) > 0.5
