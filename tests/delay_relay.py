"""A TCP relay that delays every byte by a fixed time each way: a slow link for the
network-namespace fault tests (tests/test_faults_netns.py).

    python tests/delay_relay.py LISTEN_HOST:PORT TARGET_HOST:PORT DELAY_S

Every connection accepted on LISTEN is relayed to TARGET; what arrives on either side is
written to the other ``DELAY_S`` seconds after it arrived (in order; the bandwidth is not
limited). Prints ``relay ready`` once listening; ends on SIGTERM or SIGINT."""

from __future__ import annotations

import asyncio
import signal
import sys


async def _pipe(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, delay: float):
    loop = asyncio.get_running_loop()
    queue: asyncio.Queue = asyncio.Queue()

    async def receive():
        while data := await reader.read(65536):
            queue.put_nowait((loop.time() + delay, data))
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


async def main(listen: str, target: str, delay: float) -> None:
    lhost, lport = listen.rsplit(":", 1)
    thost, tport = target.rsplit(":", 1)

    async def accepted(reader, writer):
        try:
            up_reader, up_writer = await asyncio.open_connection(thost, int(tport))
        except OSError:
            writer.close()
            return
        await asyncio.gather(_pipe(reader, up_writer, delay), _pipe(up_reader, writer, delay))

    server = await asyncio.start_server(accepted, lhost, int(lport))
    stop = asyncio.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        asyncio.get_running_loop().add_signal_handler(sig, stop.set)
    print("relay ready", flush=True)
    async with server:
        await stop.wait()


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit("usage: delay_relay.py LISTEN_HOST:PORT TARGET_HOST:PORT DELAY_S")
    asyncio.run(main(sys.argv[1], sys.argv[2], float(sys.argv[3])))
