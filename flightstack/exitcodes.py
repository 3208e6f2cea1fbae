"""The exit codes of the ``flightstack`` commands (docs/flightstack.md).

0 the flight (or report) completed; 2 bad arguments; 3 refused before arming (the safety
checks, an unsafe mission); 4 a failed flight step (MAVSDK refused or timed out, a failed
write); 5 the link to the vehicle was lost; 130 Ctrl-C or SIGTERM.
"""

EXIT_OK, EXIT_USAGE, EXIT_REFUSED, EXIT_FLIGHT, EXIT_LINK, EXIT_INTERRUPTED = 0, 2, 3, 4, 5, 130
