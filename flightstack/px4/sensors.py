"""The sensor settings of ``flightstack hil --sensors``: each a set of parameters of the
sensors component (fmus/sensors/sensors.c, where every default and its source are written)
over its defaults, passed to the co-simulation as ``--set sensors.<name>=<value>``.

- ``default``: the component's defaults, the noise of PX4's own simulation of the x500 as PX4
  revised it in 2025-2026 (IIM-42653 IMU without a bias random walk, BMP390 barometer,
  IIS2MDC magnetometer, the Gauss-Markov GPS of PX4's simulated receiver).
- ``perfect``: no noise and no bias, only the dither PX4 needs to take a sensor for alive.
- ``px4_1_15``: the sensor models PX4 1.15 itself simulated with: the Gazebo Classic iris IMU
  and magnetometer (PX4-SITL_gazebo-classic da7206e0, models/iris/iris.sdf.jinja: white noise
  densities, turn-on biases, bias random walks and correlation times), the barometer of its
  gazebo_barometer_plugin (1 Pa), the white GPS noise of PX4 1.15's sensor_gps_sim (0.2 m per
  horizontal axis, 0.5 m vertical; velocity 0.06, 0.077, 0.158 m/s N, E, D) reported as that
  module reports it (eph 0.9 m, epv 1.78 m).
"""

from __future__ import annotations

#: setting -> {sensors parameter: value as given to ``--set``}
SENSOR_SETTINGS: dict[str, dict[str, str]] = {
    "default": {"perfect": "false"},
    "perfect": {"perfect": "true"},
    "px4_1_15": {
        "perfect": "false",
        "accel_noise_density": "1.86e-3",
        "accel_random_walk": "6e-3",
        "accel_bias_tau": "300",
        "accel_turn_on_bias": "0.196",
        "gyro_noise_density": "1.8665e-4",
        "gyro_random_walk": "3.8785e-5",
        "gyro_bias_tau": "1000",
        "gyro_turn_on_bias": "0.0087",
        "mag_noise_density": "4e-4",
        "mag_random_walk": "6.4e-6",
        "mag_bias_tau": "600",
        "baro_noise": "1",
        "gps_noise_h": "0.2",
        "gps_noise_v": "0.5",
        "gps_noise_tau": "0",
        "gps_velocity_noise[1]": "0.06",
        "gps_velocity_noise[2]": "0.077",
        "gps_velocity_noise[3]": "0.158",
        "gps_velocity_noise_tau": "0",
        "gps_accuracy_h": "0.9",
        "gps_accuracy_v": "1.78",
    },
}
