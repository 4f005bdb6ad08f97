"""A Zenoh router in a Python process (no zenohd ships with the wheel, nor from Debian).

A session opened with `mode: "router"` routes for its clients and its router peers; this module
runs one until SIGTERM/SIGINT and always closes it.
"""

from __future__ import annotations

import asyncio
import logging
import signal
from collections.abc import Sequence

import zenoh

from shared.mesh.profiles import router_config, router_locators

log = logging.getLogger(__name__)


def open_router(
    listen: Sequence[str], connect: Sequence[str] = (), config: zenoh.Config | None = None
) -> zenoh.Session:
    """Open a router session listening on `listen` and dialling `connect` (plain profile), or
    with `config` (e.g. `shared.mesh.secure.secure_router_config`)."""
    return zenoh.open(config if config is not None else router_config(listen, connect))


async def run_router(
    listen: Sequence[str], connect: Sequence[str] = (), config: zenoh.Config | None = None
) -> int:
    """Run a router until SIGTERM/SIGINT; logs the bound endpoints first (one JSON line)."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for signum in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(signum, stop.set)
    try:
        session = await asyncio.to_thread(open_router, listen, connect, config)
    except zenoh.ZError as error:
        log.error("router failed to start", extra={"fields": {"reason": str(error)}})
        return 1
    try:
        locators = await asyncio.to_thread(router_locators, session)
        log.info(
            "router up",
            extra={
                "fields": {
                    "zid": str(session.info.zid()),
                    "listen": locators,
                    "connect": list(connect),
                }
            },
        )
        await stop.wait()
        log.info("router stopping")
        return 0
    finally:
        session.close()
