"""The exit codes of the ``flightstack`` commands (docs/flightstack.md), one per way a flight
ends:

====  ======================  =================================================================
code  status                  what happened
====  ======================  =================================================================
0     completed               every run flown, landed and disarmed (or a report written)
2     (bad arguments)         nothing was started
3     refused before arming   the mission, the fence or the vehicle's limits said no; nothing
                              was armed
4     failed                  a flight step failed (MAVSDK refused or timed out, a failed
                              write); the vehicle was told to land
5     link lost               no position for ``--link-timeout`` s: the stream stopped, PX4's
                              offboard-loss failsafe acts
6     interrupted by PX4      PX4 left offboard (a pilot, a ground station, a failsafe) or
                              disarmed: the stream stopped, nothing commanded over PX4's choice
7     refused in the air      a check made once flying (the real altitude, the vehicle at the
                              anchor) refused the next run; the vehicle was told to land
8     fence breached          the vehicle left the geofence around home; it was told to hold
                              and land (unless PX4 had already acted)
130   interrupted             Ctrl-C or SIGTERM; the vehicle was told to land
====  ======================  =================================================================
"""

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_REFUSED = 3
EXIT_FLIGHT = 4
EXIT_LINK = 5
EXIT_PX4 = 6
EXIT_REFUSED_IN_AIR = 7
EXIT_FENCE = 8
EXIT_INTERRUPTED = 130

#: code -> the status word flight.json starts with
STATUS_OF_EXIT = {
    EXIT_OK: "completed",
    EXIT_REFUSED: "refused before arming",
    EXIT_FLIGHT: "failed",
    EXIT_LINK: "link lost",
    EXIT_PX4: "interrupted by PX4",
    EXIT_REFUSED_IN_AIR: "refused in the air",
    EXIT_FENCE: "fence breached",
    EXIT_INTERRUPTED: "interrupted",
}
