"""A Zenoh router in a Python process (no zenohd ships with the wheel, nor from Debian).

A session opened with `mode: "router"` routes for its clients and its router peers; this module
runs one until SIGTERM/SIGINT and always closes it. Under systemd (`Type=notify`) it sends
READY=1 once it listens, and WATCHDOG=1 only while its own admin space answers a query: a
router whose Zenoh runtime has wedged stops feeding the watchdog and is restarted.
"""

from __future__ import annotations

import asyncio
import logging
import signal
from collections.abc import Sequence

import zenoh

from shared.lifecycle import running
from shared.mesh.profiles import router_config, router_locators
from shared.mesh.systemd import Notifier

log = logging.getLogger(__name__)

SELF_CHECK_TIMEOUT_S = 3.0
"""Longer than the admin query's own 2 s timeout, so a slow answer is not a miss."""


def open_router(
    listen: Sequence[str], connect: Sequence[str] = (), config: zenoh.Config | None = None
) -> zenoh.Session:
    """Open a router session listening on `listen` and dialling `connect` (plain profile), or
    with `config` (e.g. `shared.mesh.secure.secure_router_config`)."""
    return zenoh.open(config if config is not None else router_config(listen, connect))


async def run_router(
    listen: Sequence[str],
    connect: Sequence[str] = (),
    notifier: Notifier | None = None,
    config: zenoh.Config | None = None,
) -> int:
    """Run a router until SIGTERM/SIGINT; logs the bound endpoints first (one JSON line).

    `notifier` (default: from the environment) gets READY=1 after the endpoints are known and
    WATCHDOG=1 after every successful self-check while systemd asks for a watchdog.
    """
    notifier = notifier or Notifier()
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
        notifier.ready(f"router up on {', '.join(locators)}")
        async with running(_feed_watchdog(session, notifier)):
            await stop.wait()
        log.info("router stopping")
        notifier.stopping()
        return 0
    finally:
        session.close()
        notifier.close()


async def _feed_watchdog(session: zenoh.Session, notifier: Notifier) -> None:
    """WATCHDOG=1 every third of the watchdog interval, each after the admin space answered."""
    if not notifier.watchdog_interval_s:
        return
    period_s = notifier.watchdog_interval_s / 3
    while True:
        try:
            await asyncio.wait_for(
                asyncio.to_thread(router_locators, session), SELF_CHECK_TIMEOUT_S
            )
        except (TimeoutError, RuntimeError, zenoh.ZError) as error:
            log.warning("router self-check failed", extra={"fields": {"reason": repr(error)}})
        else:
            notifier.watchdog()
        await asyncio.sleep(period_s)
