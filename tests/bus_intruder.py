"""A misbehaving client of a run's bus, for the access-control tests: it joins with a zenoh
config (an identity of ``cosim bus certs``, or none) and, until SIGTERM or ``--seconds``:

- puts garbage on ``@ctl/step`` and ``@ctl/stop`` every ``--every`` s (``--ctl``);
- answers every step it sees (if it may subscribe to ``@ctl/step``) for ``--forge`` with
  absurd outputs on that component's done key and puts an error for it (``--forge NAME``).

It prints one JSON line at the end: how many puts of each kind it made and how many step
messages it saw (so a test knows the attack really went out)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading

from cosim.bus import BusConfig, control_key, open_session
from cosim.run.lockstep import DONE_HEADER, STEP_HEADER, doubles


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--zenoh-config", default="")
    p.add_argument("--run-id", required=True)
    p.add_argument("--ctl", action="store_true", help="put on @ctl/step and @ctl/stop")
    p.add_argument("--forge", help="answer the steps as this component")
    p.add_argument("--outputs", type=int, default=4, help="outputs of the forged component")
    p.add_argument("--every", type=float, default=0.01)
    p.add_argument("--seconds", type=float, default=120.0)
    args = p.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    cfg = BusConfig.from_env(BusConfig().with_config_file(args.zenoh_config, "--zenoh-config"))
    session = open_session(cfg)
    counts = {"ctl_puts": 0, "forged_puts": 0, "steps_seen": 0}
    lock = threading.Lock()
    run = args.run_id
    subs = []
    if args.forge:
        done_key = control_key(run, "done", args.forge)
        error_key = control_key(run, "error", args.forge)
        bogus = doubles(args.outputs).pack(*([1.0e6] * args.outputs))

        def on_step(sample):
            k = STEP_HEADER.unpack_from(sample.payload.to_bytes())[0]
            session.put(done_key, DONE_HEADER.pack(k, 0.0) + bogus)
            with lock:
                counts["steps_seen"] += 1
                counts["forged_puts"] += 1

        subs.append(session.declare_subscriber(control_key(run, "step"), on_step))
    print("intruder ready", file=sys.stderr, flush=True)
    garbage = STEP_HEADER.pack(0, 0, 0.0, 0.001)
    while not stop.wait(args.every):
        if args.seconds <= 0:
            break
        args.seconds -= args.every
        if args.ctl:
            session.put(control_key(run, "step"), garbage)
            session.put(control_key(run, "stop"), b"")
            with lock:
                counts["ctl_puts"] += 2
        if args.forge:
            session.put(error_key, b"forged failure")
            with lock:
                counts["forged_puts"] += 1
    for s in subs:
        s.undeclare()
    session.close()
    print(json.dumps(counts), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
