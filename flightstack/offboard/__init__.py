"""The offboard flight on a PX4 vehicle through MAVSDK: ``config`` (how to fly), ``pilot`` (the
connection, the vehicle's state and the helpers every phase shares), ``phases`` (connect, wait
for the vehicle and the estimator, arm, take off, anchor, engage, stream, hold, land, abort),
``senders`` (the setpoint transports), ``flight`` (the phases in order), ``outputs`` (what a
flight hands to its record and sink), ``telemetry`` (the vehicle's state)."""
