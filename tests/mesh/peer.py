"""Peer processes for the mesh tests (run as `python -m tests.mesh.peer MODE ENDPOINT ...`).

- `republish ENDPOINT`: read hex MessagePack payloads from stdin, decode each (validating),
  publish it with a typed publisher on `test/rt/{schema}`; prints `ready` first, `done` last.
- `token ENDPOINT KEY`: hold a liveliness token until killed; prints `ready`.
- `service ENDPOINT FLEET`: a radswarm service (runtime, health, token) that waits forever.
"""

from __future__ import annotations

import asyncio
import sys
import time

import zenoh

from shared.mesh.bridge import TypedPublisher
from shared.mesh.codec import ANY_DECODER
from shared.mesh.profiles import client_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, serve
from shared.messages import SwarmCommand


def republish(endpoint: str) -> None:
    session = zenoh.open(client_config(endpoint))
    publishers: dict[str, TypedPublisher] = {}
    try:
        print("ready", flush=True)
        for line in sys.stdin:
            message = ANY_DECODER.decode(bytes.fromhex(line.strip()))
            name = type(message).__struct_config__.tag
            if name not in publishers:
                publishers[name] = TypedPublisher(session, f"test/rt/{name}", type(message))
                time.sleep(0.3)  # let the declaration reach the subscriber's router
            publishers[name].put(message)
        time.sleep(0.3)
        print("done", flush=True)
    finally:
        for publisher in publishers.values():
            publisher.undeclare()
        session.close()


def token(endpoint: str, key: str) -> None:
    session = zenoh.open(client_config(endpoint))
    held = session.liveliness().declare_token(key)
    print("ready", flush=True)
    try:
        while True:
            time.sleep(1)
    finally:
        held.undeclare()
        session.close()


async def _service_main(runtime: ServiceRuntime) -> None:
    runtime.subscribe("rs/test/swarm/cmd", SwarmCommand)
    print("ready", flush=True)
    await asyncio.Event().wait()


def service(endpoint: str, fleet: str) -> int:
    identity = ServiceIdentity("testsvc", fleet, "u1")
    return asyncio.run(serve(identity, _service_main, router=endpoint, health_period_s=0.2))


if __name__ == "__main__":
    mode, *rest = sys.argv[1:]
    if mode == "republish":
        republish(*rest)
    elif mode == "token":
        token(*rest)
    elif mode == "service":
        sys.exit(service(*rest))
    else:
        sys.exit(f"unknown mode {mode}")
