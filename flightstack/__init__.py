"""Flight stack: fly the planner's trajectories offboard on PX4 through MAVSDK 4.x.

Modules: ``mission`` (what to fly), ``frames`` (mission frame, z up, anchored where offboard
starts, to PX4's NED), ``safety`` (checks before arming), ``setpoints`` (the stream),
``adapter`` (the MAVSDK flight), ``telemetry`` (vehicle state), ``report`` (metrics and
files), ``publish`` (zenoh), ``sitl`` (PX4 SITL SIH runner), ``fakepilot`` (a MAVLink peer for
tests), ``cli`` (the ``flightstack`` command).
"""
