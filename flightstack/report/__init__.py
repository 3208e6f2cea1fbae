"""Reports made from a run folder: ``flight`` (an offboard flight's record) and ``hil`` (a
``flightstack hil`` folder: the flight against the co-simulation's truth)."""
