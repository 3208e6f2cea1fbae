"""What the sub-commands share: list-valued arguments, and running a command again inside new
network and mount namespaces (``--isolate``)."""

from __future__ import annotations

import argparse
import signal
import sys

from flightstack.exitcodes import EXIT_FLIGHT


def listed(text: str, accepted, what: str) -> tuple[str, ...]:
    """The comma-separated items of ``text``, each one of ``accepted`` (in this order in the
    message); ``ArgumentTypeError`` naming them otherwise."""
    items = tuple(t.strip() for t in text.split(",") if t.strip())
    if not items or any(t not in accepted for t in items):
        raise argparse.ArgumentTypeError(
            f"{what} are a comma-separated list of {', '.join(accepted)}; got {text!r}"
        )
    return items


def unique(items) -> tuple:
    return tuple(dict.fromkeys(items))


def in_namespace(args, command: str, keep: list, body) -> int | None:
    """Re-run this command in new network and mount namespaces (``--isolate``); in there,
    bring up loopback and a private /tmp keeping ``keep``, then ``body()``. None: not isolated
    (the caller runs ``body`` itself)."""
    from flightstack.px4.sitl import bring_up_loopback, isolated_command, private_tmp

    if args.isolate and not args.in_namespace:
        import subprocess

        argv = [a for a in args.argv if a != "--isolate"]
        argv.insert(argv.index(command) + 1, "--in-namespace")
        child = subprocess.Popen(isolated_command(argv))
        # SIGTERM (e.g. from a timeout) goes on to the namespace, which stops PX4 cleanly
        previous = signal.signal(signal.SIGTERM, lambda *_: child.send_signal(signal.SIGTERM))
        try:
            while True:
                try:
                    return child.wait()
                except KeyboardInterrupt:  # Ctrl-C reaches the child through the terminal
                    continue
        finally:
            signal.signal(signal.SIGTERM, previous)
    if args.in_namespace:
        bring_up_loopback()
        try:
            with private_tmp(keep):
                return body()
        except RuntimeError as exc:
            print(f"flightstack {command}: {exc}", file=sys.stderr)
            return EXIT_FLIGHT
    return None


def on_px4_loop(then: list[str], flight, loop_rate: float, command: str) -> list[str]:
    """The flight's arguments ``then`` (parsed: ``flight``) with PX4's loop rate
    (``--px4-loop-rate``, unless given); ValueError (before anything starts) when a rates run's
    ``--rates-rate`` beats with it."""
    from flightstack.offboard.config import beat_reason

    loop = flight.px4_loop_rate if flight.px4_loop_rate is not None else loop_rate
    modes = [m for m, _ in flight.runs] if flight.runs else list(flight.setpoints)
    if "rates" in modes:
        why = beat_reason(flight.rates_rate, loop)
        if why is not None:
            raise ValueError(f"{command}: --rates-rate {why}")
    if flight.px4_loop_rate is None:
        then = [*then, "--px4-loop-rate", f"{loop_rate:g}"]
    return then
