"""Zenoh session profiles: ground router, drone router, service client and the hermetic test router.

The topology is fixed by a fact measured on zenoh 1.10 (docs/design.md §2): a router no longer
relays between peers behind it, so every drone runs one small router, every onboard service is a
*client* of it, and only the drone router dials the ground router. On-drone traffic keeps
flowing while the radio link is down.

Settings and why:
- multicast scouting and gossip off: deployments and tests name their endpoints; nothing joins
  by accident and tests stay hermetic.
- `scouting/delay: 0`: a router opens in ~2 ms instead of ~500 ms.
- every session uses `transport/link/tx/lease: 1000, keep_alive: 4`, so a silent radio link or
  a frozen process is noticed in under 1 s; the lease counts on the announcing side, so both
  ends of every link set it.
- `connect/retry` with a 100 ms initial period: reconnect ~0.4 s after a link heals.
- timestamping on: routers stamp samples; acquisition time still travels in the payload.
- shared memory off: it needs `mlock()` (refused under systemd-nspawn's and many hardened
  seccomp filters) and is useless between DynamicUser services (different UIDs, 0600
  segments), and crashed processes leave segments behind in /dev/shm.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from typing import Final

import zenoh

DEFAULT_ROUTER: Final = "tcp/127.0.0.1:7447"
LEASE_MS: Final = 1000
KEEP_ALIVE: Final = 4
RETRY: Final = {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}


def _base(mode: str) -> zenoh.Config:
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "false")
    config.insert_json5("scouting/delay", "0")
    config.insert_json5("timestamping/enabled", '{"router": true, "peer": true, "client": true}')
    config.insert_json5("transport/link/tx/lease", str(LEASE_MS))
    config.insert_json5("transport/link/tx/keep_alive", str(KEEP_ALIVE))
    config.insert_json5("connect/retry", json.dumps(RETRY))
    config.insert_json5("transport/shared_memory/enabled", "false")
    return config


def _endpoints(config: zenoh.Config, section: str, endpoints: Sequence[str]) -> None:
    config.insert_json5(f"{section}/endpoints", json.dumps(list(endpoints)))


def router_config(
    listen: Sequence[str] = (DEFAULT_ROUTER,),
    connect: Sequence[str] = (),
) -> zenoh.Config:
    """A router session. The ground router only listens (drone routers dial it); a drone router
    listens on loopback for its services and connects to the ground router.

    The admin space is enabled so that a router on port 0 can report the port it bound
    (`router_locators`) and `radswarm ls` can inspect it.
    """
    config = _base("router")
    _endpoints(config, "listen", listen)
    _endpoints(config, "connect", connect)
    config.insert_json5("adminspace/enabled", "true")
    return config


def client_config(router: str | Sequence[str] = DEFAULT_ROUTER) -> zenoh.Config:
    """A service session: a client of its drone's (or the ground's) router.

    The client reconnects and re-declares by itself once open; opening fails at once when the
    router is down (the service runtime retries the open, so it can still shut down cleanly).
    """
    routers = [router] if isinstance(router, str) else list(router)
    config = _base("client")
    _endpoints(config, "connect", routers)
    return config


def test_router_config() -> zenoh.Config:
    """A hermetic router on a free loopback port (port 0; ask `router_locators` which)."""
    return router_config(listen=("tcp/127.0.0.1:0",))


def router_locators(session: zenoh.Session) -> list[str]:
    """The endpoints a router session actually listens on, from its admin space.

    Needed for port 0: the OS picks the port and only the router knows it.
    """
    zid = str(session.info.zid())
    for reply in session.get(f"@/{zid}/router", timeout=2.0):
        if reply.ok is not None:
            info = json.loads(reply.ok.payload.to_bytes())
            return [str(locator) for locator in info.get("locators", [])]
    raise RuntimeError("router admin space did not answer with its locators")


_ENDPOINT_RE = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/[^\s/][^\s]*$")


def validate_endpoint(endpoint: str) -> str:
    """Check a Zenoh endpoint such as `tcp/127.0.0.1:7447`; raise ValueError saying why not."""
    if not _ENDPOINT_RE.match(endpoint):
        raise ValueError(
            f"{endpoint!r} is not a Zenoh endpoint (expected PROTOCOL/ADDRESS, e.g. "
            f"{DEFAULT_ROUTER} or tcp/[::1]:7447; protocols tcp, udp, tls, quic, ws)"
        )
    proto, _, address = endpoint.partition("/")
    if proto in ("tcp", "udp", "tls", "quic", "ws"):
        host, sep, port = address.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise ValueError(f"{endpoint!r}: expected HOST:PORT with a port 0-65535")
    return endpoint
