"""Flight stack: fly the planner's trajectories offboard on PX4 through MAVSDK 4.x.

Layers, each importing only those before it (docs/flightstack.md):

- ``mission`` — what to fly and how it maps to PX4: missions, frames, setpoints, safety limits,
  tracking errors (plain data and pure functions, no MAVSDK, no I/O);
- ``offboard`` — the MAVSDK flight, one function per phase, and the vehicle's telemetry;
  ``px4`` — PX4 itself: the SITL launcher, the hil bring-up, parameters, sensor settings;
- ``record`` (the run folder), ``publish`` (zenoh) and ``report`` (summaries and plots);
- ``commands`` — one module per sub-command of ``flightstack`` (``cli``).

``testing`` holds the simulated autopilot the tests and dry runs fly against.
"""
