"""The sensors model (fmus/sensors/sensors.c) against invariants and closed forms: the
accelerometer reads -g along body z (FRD) at rest, frames are PX4's (FRD, NED) for any
attitude, the magnetometer sees the configured Earth field, the barometer follows the ISA, the
noise has the configured statistics, a seed reproduces its noise, the perfect setting carries
only the dither, the GPS comes late by its latency."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from cosim.models.sensors import PARAMETERS, Sensors, isa_altitude, isa_pressure, isa_temperature
from flightstack.mission.frames import GeodeticOrigin

G = 9.80665
DT = 0.001


def quat(roll, pitch, yaw):
    """Body FLU -> world ENU quaternion of ZYX Euler angles."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)  # fmt: skip


def rotation(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


ENU_TO_NED = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]])
FRD_TO_FLU = np.diag([1, -1, -1])


def run(s: Sensors, seconds: float, **inputs) -> list[dict]:
    out = []
    for _ in range(int(round(seconds / DT))):
        s.step(DT, **inputs)
        out.append(s.outputs())
    return out


def last(s: Sensors, seconds: float, **inputs) -> dict:
    """The outputs after ``seconds`` (``run(...)[-1]`` without reading every step's: the
    inputs are held, so they are set once)."""
    s.set_inputs(**inputs)
    for _ in range(int(round(seconds / DT))):
        s.step(DT)
    return s.outputs()


def level_at_rest(yaw=0.0):
    q = quat(0.0, 0.0, yaw)
    return dict(qw=q[0], qx=q[1], qy=q[2], qz=q[3], sfz=G)


def test_at_rest_the_accelerometer_reads_minus_g_on_frd_z():
    for yaw in (0.0, 1.0, -2.5):
        s = Sensors(perfect=True)
        y = run(s, 0.1, **level_at_rest(yaw))[-1]
        assert (y["acc_x"], y["acc_y"], y["acc_z"]) == (0.0, 0.0, -G)
        assert (y["gyro_x"], y["gyro_y"], y["gyro_z"]) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("seed", range(5))
def test_frames_are_px4s_for_any_attitude(seed):
    """The truth quaternion maps FRD onto NED as the project's maps FLU onto ENU; the sensor
    vectors are the FLU inputs in FRD; the field is R_nb^T m_NED with the configured strength."""
    rng = np.random.default_rng(seed)
    roll, pitch, yaw = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3)
    q = quat(roll, pitch, yaw)
    sf, rates = rng.normal(size=3), rng.normal(size=3)
    s = Sensors(perfect=True, mag_dither=0.0)
    inputs = dict(qw=q[0], qx=q[1], qy=q[2], qz=q[3], sfx=sf[0], sfy=sf[1], sfz=sf[2],
                  p=rates[0], q=rates[1], r=rates[2])  # fmt: skip
    y = run(s, 0.02, **inputs)[-1]
    r_nb = rotation((y["true_qw"], y["true_qx"], y["true_qy"], y["true_qz"]))
    expected = ENU_TO_NED @ rotation(q) @ FRD_TO_FLU
    assert np.allclose(r_nb, expected, atol=1e-12) and y["true_qw"] >= 0
    assert np.allclose([y["acc_x"], y["acc_y"], y["acc_z"]], FRD_TO_FLU @ sf, atol=1e-15)
    assert np.allclose([y["gyro_x"], y["gyro_y"], y["gyro_z"]], FRD_TO_FLU @ rates, atol=1e-15)
    assert y["true_rollspeed"] == rates[0] and y["true_yawspeed"] == -rates[2]
    dec = math.radians(PARAMETERS["mag_declination"])
    inc = math.radians(PARAMETERS["mag_inclination"])
    F = PARAMETERS["mag_strength"]
    m_ned = F * np.array([math.cos(inc) * math.cos(dec), math.cos(inc) * math.sin(dec),
                          math.sin(inc)])  # fmt: skip
    mag = np.array([y["mag_x"], y["mag_y"], y["mag_z"]])
    assert np.allclose(mag, r_nb.T @ m_ned, atol=1e-12)
    assert np.linalg.norm(mag) == pytest.approx(F, rel=1e-12)


def test_facing_north_the_magnetometer_gives_the_declination():
    s = Sensors(perfect=True, mag_dither=0.0, mag_declination=10.0, mag_inclination=60.0,
                mag_strength=0.5)  # fmt: skip
    y = run(s, 0.02, **level_at_rest(math.pi / 2))[-1]  # ENU yaw 90 deg: body x north
    assert math.degrees(math.atan2(y["mag_y"], y["mag_x"])) == pytest.approx(10.0, abs=1e-9)
    assert math.degrees(math.atan2(y["mag_z"], math.hypot(y["mag_x"], y["mag_y"]))) == (
        pytest.approx(60.0, abs=1e-9)
    )
    assert y["true_qw"] == pytest.approx(1.0, abs=1e-12)  # FRD = NED facing north, level


def test_baro_follows_the_isa():
    # US Standard Atmosphere 1976 (= ISA below 11 km): pressure and temperature at 0, 1, 2 km
    for h, p, t in ((0.0, 101325.0, 288.15), (1000.0, 89874.6, 281.65),
                    (2000.0, 79495.2, 275.15)):  # fmt: skip
        assert isa_pressure(h) == pytest.approx(p, abs=0.5)
        assert isa_temperature(h) == pytest.approx(t, abs=1e-9)
        assert isa_altitude(isa_pressure(h)) == pytest.approx(h, abs=1e-6)
    s = Sensors(perfect=True, baro_dither=0.0, origin_alt=500.0)
    for z in (0.0, 100.0, 1500.0):
        y = run(s, 0.04, **level_at_rest(), z=z)[-1]
        assert y["pressure"] * 100.0 == pytest.approx(isa_pressure(500.0 + z), rel=1e-12)
        assert y["temperature"] == pytest.approx(isa_temperature(500.0 + z) - 273.15, abs=1e-9)
        assert y["pressure_alt"] == pytest.approx(500.0 + z, abs=1e-6)
    # hydrostatics: dp/dh = -rho g with the ideal gas rho = p M / (R T)
    h = 488.0
    rho = isa_pressure(h) * 0.0289644 / (8.3144598 * isa_temperature(h))
    assert isa_pressure(h - 0.5) - isa_pressure(h + 0.5) == pytest.approx(rho * G, rel=1e-5)


def test_gps_and_truth_are_the_position_through_px4s_map():
    origin = GeodeticOrigin(PARAMETERS["origin_lat"], PARAMETERS["origin_lon"],
                            PARAMETERS["origin_alt"])  # fmt: skip
    s = Sensors(perfect=True)
    y = run(s, 0.2, **level_at_rest(), x=30.0, y=-40.0, z=12.0, vx=1.0, vy=2.0, vz=-0.5)[-1]
    n, e, d = origin.to_ned(y["gps_lat"], y["gps_lon"], y["gps_alt"])
    assert (n, e, d) == pytest.approx((-40.0, 30.0, -12.0), abs=1e-6)  # NED = (y, x, -z)
    assert (y["gps_vn"], y["gps_ve"], y["gps_vd"]) == (2.0, 1.0, 0.5)
    assert (y["true_lat"], y["true_lon"], y["true_alt"]) == (y["gps_lat"], y["gps_lon"],
                                                             y["gps_alt"])  # fmt: skip
    assert y["gps_fix"] == 3 and y["gps_satellites"] == 10
    # by default the accuracy PX4's simulated GPS reports; with gps_accuracy_* = 0 the model's
    # own: 1 cm at least for perfect sensors, the noise and wander combined otherwise
    assert (y["gps_eph"], y["gps_epv"]) == (0.9, 1.78)
    own = dict(gps_accuracy_h=0.0, gps_accuracy_v=0.0)
    y = run(Sensors(perfect=True, **own), 0.2, **level_at_rest())[-1]
    assert (y["gps_eph"], y["gps_epv"]) == (0.01, 0.01)
    noisy = Sensors(gps_noise_h=0.3, gps_wander_h=0.4, gps_noise_v=0.5, gps_wander_v=1.2, **own)
    y = run(noisy, 0.2, **level_at_rest())[-1]
    assert (y["gps_eph"], y["gps_epv"]) == pytest.approx((0.5, 1.3), rel=1e-12)


def test_sample_rates_and_counts():
    s = Sensors(perfect=True, imu_rate=250.0, mag_rate=100.0, baro_rate=50.0, gps_rate=8.0)
    y = run(s, 2.0, **level_at_rest())
    last = y[-1]
    assert (last["imu_count"], last["mag_count"], last["baro_count"], last["gps_count"]) == (
        500.0, 200.0, 100.0, 16.0)  # fmt: skip
    counts = np.array([r["gps_count"] for r in y])
    steps = np.flatnonzero(np.diff(counts)) + 1  # a fix every 125 steps of 1 ms
    assert set(np.diff(steps)) == {125}


def test_white_noise_has_the_configured_density():
    """sigma = density * sqrt(rate) per sample (the discrete equivalent of white noise of that
    density), no bias when the bias terms are off."""
    s = Sensors(seed=3, accel_random_walk=0.0, accel_turn_on_bias=0.0, gyro_random_walk=0.0,
                gyro_turn_on_bias=0.0, mag_random_walk=0.0, gps_noise_h=0.2, gps_noise_v=0.5,
                gps_noise_tau=0.0, gps_velocity_noise_tau=0.0)  # fmt: skip
    y = run(s, 40.0, **level_at_rest())
    imu = np.flatnonzero(np.diff([r["imu_count"] for r in y])) + 1
    acc = np.array([y[i]["acc_x"] for i in imu])
    gyro = np.array([y[i]["gyro_z"] for i in imu])
    assert acc.size == 10000
    assert acc.std() == pytest.approx(PARAMETERS["accel_noise_density"] * math.sqrt(250), rel=0.03)
    assert gyro.std() == pytest.approx(PARAMETERS["gyro_noise_density"] * math.sqrt(250), rel=0.03)
    assert abs(acc.mean()) < 4 * acc.std() / math.sqrt(acc.size)
    baro = np.flatnonzero(np.diff([r["baro_count"] for r in y])) + 1
    p = np.array([y[i]["pressure"] for i in baro]) * 100.0
    assert (p - isa_pressure(PARAMETERS["origin_alt"])).std() == pytest.approx(
        PARAMETERS["baro_noise"], rel=0.05)  # fmt: skip
    gps = np.flatnonzero(np.diff([r["gps_count"] for r in y])) + 1
    origin = GeodeticOrigin(PARAMETERS["origin_lat"], PARAMETERS["origin_lon"],
                            PARAMETERS["origin_alt"])  # fmt: skip
    n, e, d = origin.to_ned(*(np.array([y[i][k] for i in gps]) for k in
                              ("gps_lat", "gps_lon", "gps_alt")))  # fmt: skip
    assert n.size == 320
    for v, sigma in ((n, 0.2), (e, 0.2), (d, 0.5)):
        assert v.std() == pytest.approx(sigma, rel=0.15)
        assert abs(np.corrcoef(v[:-1], v[1:])[0, 1]) < 4 / math.sqrt(v.size)  # white
    vd = np.array([y[i]["gps_vd"] for i in gps])
    assert vd.std() == pytest.approx(PARAMETERS["gps_velocity_noise[3]"], rel=0.15)


def gps_noise_series(s: Sensors, fixes: int) -> np.ndarray:
    """The GPS errors (north, east, down, v_north, v_east, v_down) of ``fixes`` fixes at rest
    at the origin, one step per fix."""
    origin = GeodeticOrigin(PARAMETERS["origin_lat"], PARAMETERS["origin_lon"],
                            PARAMETERS["origin_alt"])  # fmt: skip
    dt, rows = 1.0 / PARAMETERS["gps_rate"], []
    for _ in range(fixes):
        s.step(dt, **level_at_rest())
        y = s.outputs()
        rows.append((*origin.to_ned(y["gps_lat"], y["gps_lon"], y["gps_alt"]), y["gps_vn"],
                     y["gps_ve"], y["gps_vd"]))  # fmt: skip
    return np.array(rows)


def test_default_gps_noise_is_the_gauss_markov_process_configured():
    """The default GPS noise is first-order Gauss-Markov: each component has the configured
    standard deviation and the lag-one autocorrelation exp(-dt/tau) of its correlation time,
    the six are uncorrelated with each other, and the process starts stationary (the first fix
    of many seeds has the same spread as a long series)."""
    dt = 1.0 / PARAMETERS["gps_rate"]
    sigma = [PARAMETERS["gps_noise_h"]] * 2 + [PARAMETERS["gps_noise_v"]] + [
        PARAMETERS[f"gps_velocity_noise[{i}]"] for i in (1, 2, 3)]  # fmt: skip
    phi = [math.exp(-dt / PARAMETERS["gps_noise_tau"])] * 3 + [
        math.exp(-dt / PARAMETERS["gps_velocity_noise_tau"])] * 3  # fmt: skip
    x = gps_noise_series(Sensors(seed=11), 16000)
    for k in range(6):
        v = x[:, k]
        # standard errors of an AR(1) series of n samples: of its std, relative,
        # sqrt((1 + phi^2) / (2 n (1 - phi^2))) <= 0.011; of its lag-one correlation,
        # sqrt((1 - phi^2) / n) <= 0.007: the bounds are 4-6 of them
        assert v.std() == pytest.approx(sigma[k], rel=0.05), k
        assert np.corrcoef(v[:-1], v[1:])[0, 1] == pytest.approx(phi[k], abs=0.03), k
    c = np.corrcoef(x.T)
    assert np.abs(c[np.triu_indices(6, 1)]).max() < 0.05
    first = np.array([gps_noise_series(Sensors(seed=seed), 1)[0] for seed in range(400)])
    for k in range(6):
        assert first[:, k].std() == pytest.approx(sigma[k], rel=0.15), k


def test_bias_statistics_over_seeds():
    """Across seeds: the turn-on bias has the configured standard deviation; a pure random walk
    (tau = 0) has variance sigma_b^2 t after t; a Gauss-Markov bias stays at sigma_b^2 tau / 2."""
    n, t = 300, 4.0
    on, walk, gm = [], [], []
    rest = level_at_rest()
    for seed in range(n):
        s = Sensors(seed=seed, accel_noise_density=0.0, accel_random_walk=0.0,
                    accel_turn_on_bias=0.196)  # fmt: skip
        on.append(last(s, 0.005, **rest)["acc_x"])
        s = Sensors(seed=seed, gyro_noise_density=0.0,
                    gyro_random_walk=0.01, gyro_bias_tau=0.0)  # fmt: skip
        walk.append(last(s, t, **rest)["gyro_x"])
        s = Sensors(seed=seed, mag_noise_density=0.0, mag_random_walk=0.01, mag_bias_tau=0.5,
                    mag_dither=0.0)  # fmt: skip
        y = last(s, t, **rest)
        gm.append(y["mag_z"])
    on, walk = np.array(on), np.array(walk)
    assert on.std() == pytest.approx(0.196, rel=0.15)
    assert walk.var() == pytest.approx(0.01**2 * t, rel=0.2)
    field_z = PARAMETERS["mag_strength"] * math.sin(math.radians(PARAMETERS["mag_inclination"]))
    assert (np.array(gm) - field_z).var() == pytest.approx(0.01**2 * 0.5 / 2, rel=0.2)


def test_the_seed_reproduces_and_streams_are_independent():
    a = run(Sensors(seed=5), 0.5, **level_at_rest())
    b = run(Sensors(seed=5), 0.5, **level_at_rest())
    c = run(Sensors(seed=6), 0.5, **level_at_rest())
    assert a == b
    assert a[-1]["acc_x"] != c[-1]["acc_x"]
    # the IMU's noise does not depend on what the GPS draws
    d = run(Sensors(seed=5, gps_rate=20.0, gps_noise_h=1.0), 0.5, **level_at_rest())
    assert [r["acc_x"] for r in a] == [r["acc_x"] for r in d]


def test_perfect_sensors_carry_only_the_dither_and_it_survives_float32():
    s = Sensors(perfect=True)
    y = run(s, 1.0, **level_at_rest())
    mags = np.array([r["mag_z"] for r in y])
    changes = np.flatnonzero(np.diff([r["mag_count"] for r in y])) + 1
    field_z = PARAMETERS["mag_strength"] * math.sin(math.radians(PARAMETERS["mag_inclination"]))
    dev = mags[changes] - field_z
    assert np.allclose(np.abs(dev), PARAMETERS["mag_dither"], rtol=0, atol=1e-15)
    assert set(np.sign(dev[:-1] * dev[1:])) == {-1.0}  # alternating
    p = np.array([r["pressure"] for r in y])[np.flatnonzero(np.diff([r["baro_count"] for r in y]))
                                             + 1]  # fmt: skip
    f32 = [struct.unpack("<f", struct.pack("<f", v))[0] for v in p[:4]]
    assert f32[0] != f32[1] and f32[0] == f32[2]  # PX4 gets two distinct float32 pressures
    assert [r["acc_x"] for r in y if r["imu_count"]] == [0.0] * sum(1 for r in y if r["imu_count"])


def test_gps_latency_delivers_the_state_of_delay_seconds_before():
    s = Sensors(perfect=True, gps_delay=0.25, gps_rate=10.0)
    origin = GeodeticOrigin(PARAMETERS["origin_lat"], PARAMETERS["origin_lon"],
                            PARAMETERS["origin_alt"])  # fmt: skip
    rows = []
    for k in range(1, 2001):  # moving east at 1 m/s
        t = k * DT
        s.step(DT, **level_at_rest(), x=t, vx=1.0)
        rows.append((t, s.outputs()))
    first = next(t for t, y in rows if y["gps_count"] > 0)
    assert first == pytest.approx(0.35, abs=1e-9)  # the fix of 0.1 s, 0.25 s later
    t, y = rows[-1]
    n, e, _ = origin.to_ned(y["gps_lat"], y["gps_lon"], y["gps_alt"])
    assert e == pytest.approx(1.7, abs=1e-6)  # at t = 2.0: the fix of 1.7 s


def test_bad_parameters_say_which_and_the_range():
    with pytest.raises(ValueError, match="gps_rate must be a finite number > 0"):
        Sensors(gps_rate=0.0)
    with pytest.raises(ValueError, match=r"origin_lat must be in \[-89.0, 89.0\]"):
        Sensors(origin_lat=95.0)
    with pytest.raises(ValueError, match="gps_delay must hold at most"):
        Sensors(gps_delay=10.0)
    with pytest.raises(ValueError, match="unknown sensors parameter"):
        Sensors(noise=1.0)
    s = Sensors()
    with pytest.raises(ValueError, match="sfz must be a finite number"):
        s.step(DT, sfz=math.nan)
