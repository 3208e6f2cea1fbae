"""A TCP relay that delays every byte by a fixed time each way, and optionally caps, per
connection, the bytes a client sends on: a slow link for the network-namespace fault tests
(tests/test_faults_netns.py), and a router that reads its clients slowly for the history test
of the network-namespace suite (tests/test_multihost.py: a capped sender's bytes wait in the
relay's socket, then in the sender's kernel buffer, then in the sender's zenoh transmit
queue -- where a history answer's replies and its final wait).

    python tests/delay_relay.py LISTEN_HOST:PORT TARGET_HOST:PORT DELAY_S [RATE]

Every connection accepted on LISTEN is relayed to TARGET; what arrives on either side is
written to the other ``DELAY_S`` seconds after it arrived (in order); with ``RATE`` (bytes/s)
no more of what a client sends is read than the cap allows since its connection began (the
other way is not limited). Prints ``relay ready`` once listening; at the end (SIGTERM or
SIGINT) one line ``relay bytes up=N down=M waited_s=W``: what it relayed each way, and how
long the client side's reads were held back by the cap in all."""

from __future__ import annotations

import asyncio
import signal
import sys

CHUNK = 16384  # bytes read at a time from a capped client: the cap's granularity


class Totals:
    def __init__(self):
        self.up = self.down = 0
        self.waited = 0.0


async def _pipe(reader, writer, delay: float, rate: float | None, totals: Totals, up: bool):
    """Copy ``reader`` to ``writer``, each chunk ``delay`` s after it arrived; with ``rate``
    (bytes/s) no more is read than the cap allows since the connection began."""
    loop = asyncio.get_running_loop()
    queue: asyncio.Queue = asyncio.Queue()
    start = loop.time()

    async def receive():
        sent = 0
        while data := await reader.read(CHUNK if rate else 65536):
            queue.put_nowait((loop.time() + delay, data))
            if up:
                totals.up += len(data)
            else:
                totals.down += len(data)
            if rate:
                sent += len(data)
                ahead = start + sent / rate - loop.time()
                if ahead > 0:  # over the cap: stop reading (TCP pushes back on the sender)
                    totals.waited += ahead
                    await asyncio.sleep(ahead)
        queue.put_nowait((loop.time() + delay, b""))

    async def send():
        while True:
            due, data = await queue.get()
            wait = due - loop.time()
            if wait > 0:
                await asyncio.sleep(wait)
            if not data:
                break
            writer.write(data)
            await writer.drain()
        writer.close()

    try:
        await asyncio.gather(receive(), send())
    except (ConnectionError, OSError):
        writer.close()


async def main(listen: str, target: str, delay: float, rate: float | None = None) -> None:
    lhost, lport = listen.rsplit(":", 1)
    thost, tport = target.rsplit(":", 1)
    totals = Totals()

    async def accepted(reader, writer):
        try:
            up_reader, up_writer = await asyncio.open_connection(thost, int(tport))
        except OSError:
            writer.close()
            return
        await asyncio.gather(_pipe(reader, up_writer, delay, rate, totals, True),
                             _pipe(up_reader, writer, delay, None, totals, False))  # fmt: skip

    server = await asyncio.start_server(accepted, lhost, int(lport))
    stop = asyncio.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        asyncio.get_running_loop().add_signal_handler(sig, stop.set)
    print("relay ready", flush=True)
    async with server:
        await stop.wait()
    print(f"relay bytes up={totals.up} down={totals.down} waited_s={totals.waited:.1f}",
          flush=True)  # fmt: skip


if __name__ == "__main__":
    if len(sys.argv) not in (4, 5):
        sys.exit("usage: delay_relay.py LISTEN_HOST:PORT TARGET_HOST:PORT DELAY_S [RATE]")
    asyncio.run(main(sys.argv[1], sys.argv[2], float(sys.argv[3]),
                     float(sys.argv[4]) if len(sys.argv) == 5 else None))  # fmt: skip
