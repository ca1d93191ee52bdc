"""A TCP relay that holds every byte for a fixed time in both directions: a real network delay
for the multi-host tests on kernels without tc netem (sch_netem).

    python -m tests.multihost.delay_proxy LISTEN_HOST LISTEN_PORT TARGET_HOST TARGET_PORT DELAY_MS
"""

from __future__ import annotations

import asyncio
import sys
import time


async def _pump(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, delay: float) -> None:
    queue: asyncio.Queue = asyncio.Queue()

    async def deliver() -> None:
        while True:
            due, data = await queue.get()
            if data is None:
                break
            wait = due - time.monotonic()
            if wait > 0:
                await asyncio.sleep(wait)
            writer.write(data)
            await writer.drain()
        writer.close()

    task = asyncio.create_task(deliver())
    try:
        while data := await reader.read(65536):
            queue.put_nowait((time.monotonic() + delay, data))
    finally:
        queue.put_nowait((0.0, None))
        await task


async def main(listen_host: str, listen_port: int, host: str, port: int, delay: float) -> None:
    async def handle(r_in: asyncio.StreamReader, w_in: asyncio.StreamWriter) -> None:
        r_out, w_out = await asyncio.open_connection(host, port)
        await asyncio.gather(_pump(r_in, w_out, delay), _pump(r_out, w_in, delay), return_exceptions=True)

    server = await asyncio.start_server(handle, listen_host, listen_port)
    print("delay proxy ready", flush=True)
    async with server:
        await server.serve_forever()


if __name__ == "__main__":
    lh, lp, th, tp, ms = sys.argv[1:6]
    asyncio.run(main(lh, int(lp), th, int(tp), float(ms) / 1e3))
