"""The mission layer: what to fly and how it maps to PX4, as plain data and pure functions.

``missions`` (what to fly), ``frames`` (the mission frame, z up, anchored where offboard
starts, to PX4's NED), ``safety`` (checks before arming), ``setpoints`` (the stream),
``tracking`` (what an error is measured against), ``rates`` (the body-rate and thrust law of
the ``rates`` mode). No MAVSDK, no I/O.
"""
