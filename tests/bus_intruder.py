"""A misbehaving client of a run's bus, for the access-control tests: it joins with a zenoh
config (an identity of ``cosim bus certs``, or none) and, until SIGTERM or ``--seconds``:

- puts garbage on ``@ctl/step`` and ``@ctl/stop`` every ``--every`` s (``--ctl``);
- answers every step it sees (if it may subscribe to ``@ctl/step``) for ``--forge`` with
  absurd outputs on that component's done key and puts an error for it (``--forge NAME``);
- puts a 16-byte answer (no outputs) on ``@ctl/done/NAME`` and an error for a component the
  run does not have (``--short NAME``);
- puts 16 MiB on ``@ctl/done/NAME`` every 0.1 s (``--big NAME``);
- asks for the run's signal history ``--queries`` times a second (``cosim/<run>/**/@adv/**``,
  on a timetable: a late tick sends the queries it owes); these and the 16 MiB puts start
  once the file ``--after`` exists, if given;
- puts an error and a stop on every run at once: ``cosim/*/@ctl/error/NAME``,
  ``cosim/*/@ctl/stop`` (``--wild NAME``).

It prints one JSON line at the end: how many puts of each kind it made, how many step
messages it saw, how many history queries it asked, how many of them got an answer
(``answered``) and with how many replies, and how long it flooded (``flood_s``), so a test
knows the attack really went out and what came back."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time

import zenoh

from cosim.bus import CONTROL, BusConfig, control_key, open_session
from cosim.run.lockstep import DONE_HEADER, STEP_HEADER, doubles


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--zenoh-config", default="")
    p.add_argument("--run-id", required=True)
    p.add_argument("--ctl", action="store_true", help="put on @ctl/step and @ctl/stop")
    p.add_argument("--forge", help="answer the steps as this component")
    p.add_argument("--outputs", type=int, default=4, help="outputs of the forged component")
    p.add_argument("--short", help="put a 16-byte answer on @ctl/done/SHORT")
    p.add_argument("--big", help="put 16 MiB on @ctl/done/BIG every 0.1 s")
    p.add_argument("--queries", type=float, default=0.0, help="history queries per second")
    p.add_argument("--wild", help="put an error of WILD and a stop on cosim/*/@ctl/...")
    p.add_argument("--after", help="start the history queries and 16 MiB puts once this file "
                   "exists")  # fmt: skip
    p.add_argument("--every", type=float, default=0.01)
    p.add_argument("--seconds", type=float, default=120.0)
    args = p.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    cfg = BusConfig.from_env(BusConfig().with_config_file(args.zenoh_config, "--zenoh-config"))
    session = open_session(cfg)
    counts = {"ctl_puts": 0, "forged_puts": 0, "steps_seen": 0, "short_puts": 0, "big_puts": 0,
              "queries": 0, "replies": 0, "wild_puts": 0}  # fmt: skip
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
    big = bytes(16 << 20)
    history = f"cosim/{run}/**/@adv/**"

    answered: set[int] = set()  # the queries that got at least one reply

    def on_reply(query: int):
        def count(reply):
            with lock:
                counts["replies"] += 1
                answered.add(query)

        return count

    t0 = last_big = time.monotonic()
    flood_t0 = None  # when the flood began: the queries keep to a timetable from then on
    while not stop.wait(args.every):
        now = time.monotonic()
        if now - t0 >= args.seconds:
            break
        flood = not args.after or os.path.exists(args.after)
        if flood and flood_t0 is None:
            flood_t0 = now
        if args.short:
            session.put(control_key(run, "done", args.short), DONE_HEADER.pack(0, 0.0))
            session.put(control_key(run, "error", "no-such-component"), b"forged failure")
            counts["short_puts"] += 2
        if args.big and flood and now - last_big >= 0.1:
            session.put(control_key(run, "done", args.big), big)
            counts["big_puts"] += 1
            last_big = now
        # the queries due by now at --queries a second (a tick late sends the ones it owes,
        # at most 10 at once), so that 100 a second are 100, not one per tick
        due = 0 if not (args.queries and flood) else int((now - flood_t0) * args.queries) + 1
        for _ in range(min(10, due - counts["queries"])):
            # as an advanced subscriber asks: replies on the signals' keys, none merged
            session.get(history, on_reply(counts["queries"]), timeout=1.0,
                        accept_replies=zenoh.ReplyKeyExpr.ANY,
                        consolidation=zenoh.ConsolidationMode.NONE)  # fmt: skip
            counts["queries"] += 1
        if args.wild:
            session.put(f"cosim/*/{CONTROL}/error/{args.wild}", b"forged failure")
            session.put(f"cosim/*/{CONTROL}/stop", b"")
            counts["wild_puts"] += 2
        if args.ctl:
            session.put(control_key(run, "step"), garbage)
            session.put(control_key(run, "stop"), b"")
            with lock:
                counts["ctl_puts"] += 2
        if args.forge:
            session.put(error_key, b"forged failure")
            with lock:
                counts["forged_puts"] += 1
    end = time.monotonic()
    for s in subs:
        s.undeclare()
    session.close()
    counts["answered"] = len(answered)
    counts["flood_s"] = round(end - flood_t0, 3) if flood_t0 is not None else 0.0
    print(json.dumps(counts), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
