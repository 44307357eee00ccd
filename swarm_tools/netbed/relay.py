"""A delaying TCP relay: what this kernel cannot do (no netem), done in user space.

``python -m swarm_tools.netbed.relay --listen HOST:PORT --to HOST:PORT --delay S`` accepts
connections on ``--listen``, opens one to ``--to`` for each, and forwards the bytes of
each direction ``--delay`` s after they arrived, in order (a one-way delay on that link in
both directions). It runs in the accepting host's namespace in front of a listener bound
to loopback, so each link of the mesh passes exactly one relay. Loss stays in the kernel
(:mod:`swarm_tools.netbed.impair`): TCP then retransmits across the relay as it would over
a lossy radio. A connection that fails closes its partner; the relay itself goes on.

The bed no longer runs it: ten of them (one per host) cost about five times the CPU of
:mod:`swarm_tools.netbed.hub`, one process for every link. It stays as the baseline of
:mod:`swarm_tools.bench.relay_cpu`.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import signal
import sys


def _endpoint(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host, int(port)


async def _pump(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, delay: float) -> None:
    loop = asyncio.get_running_loop()
    queue: asyncio.Queue[tuple[float, bytes]] = asyncio.Queue()

    async def take() -> None:
        with contextlib.suppress(OSError):
            while data := await reader.read(65536):
                queue.put_nowait((loop.time() + delay, data))
        queue.put_nowait((loop.time() + delay, b""))

    taker = asyncio.create_task(take())
    try:
        while True:
            due, data = await queue.get()
            if (wait := due - loop.time()) > 0:
                await asyncio.sleep(wait)
            if not data:
                break
            writer.write(data)
            await writer.drain()
    except OSError:
        pass
    finally:
        taker.cancel()
        writer.close()


async def _serve(listen: tuple[str, int], to: tuple[str, int], delay: float) -> None:
    async def on_client(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        try:
            tr, tw = await asyncio.open_connection(*to)
        except OSError:
            w.close()
            return
        await asyncio.gather(_pump(r, tw, delay), _pump(tr, w, delay))

    server = await asyncio.start_server(on_client, *listen, reuse_address=True)
    stop = asyncio.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        asyncio.get_running_loop().add_signal_handler(sig, stop.set)
    print(f"relay {listen[0]}:{listen[1]} -> {to[0]}:{to[1]}, {delay * 1000:g} ms", flush=True)
    async with server:
        await stop.wait()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m swarm_tools.netbed.relay")
    p.add_argument("--listen", required=True, type=_endpoint, help="HOST:PORT")
    p.add_argument("--to", required=True, type=_endpoint, help="HOST:PORT")
    p.add_argument("--delay", type=float, default=0.2, help="s, each direction")
    a = p.parse_args(argv)
    asyncio.run(_serve(a.listen, a.to, max(0.0, a.delay)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
