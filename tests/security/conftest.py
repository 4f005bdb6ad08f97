"""A fleet PKI and secure routers on free loopback ports, for the security tests."""

from __future__ import annotations

import datetime as dt
import json
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import zenoh

from shared import pki
from shared.mesh.profiles import _base, _endpoints, router_locators
from shared.mesh.secure import secure_client_config, secure_router_config

FLEET = "f"
NOW = dt.datetime.now(dt.UTC)
IDENTITIES = [
    ("ground", "g0"),  # the ground router
    ("ground", "gs"),  # the ground station
    ("brain", "b1"),
    ("drone", "u1"),
    ("drone", "u2"),
    ("view", "v1"),  # a dashboard: reads, writes and signs nothing
]


@pytest.fixture(scope="module")
def pki_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fleet CA with the identities above (module scope: key generation is the slow part)."""
    root = tmp_path_factory.mktemp("pki")
    pki.init_ca(root, FLEET, now=NOW)
    for role, ident in IDENTITIES:
        pki.issue(root, role, ident, now=NOW)
    return root


@dataclass
class Mesh:
    """Sessions opened in a test; all closed at teardown."""

    pki_dir: Path
    sessions: list[zenoh.Session] = field(default_factory=list)

    def router(self, role: str, ident: str, connect: tuple[str, ...] = ()) -> str:
        config = secure_router_config(
            self.pki_dir, role, ident, FLEET, ["tls/127.0.0.1:0"], connect, now=NOW
        )  # type: ignore[arg-type]
        session = zenoh.open(config)
        self.sessions.append(session)
        return router_locators(session)[0]

    def client(self, role: str, ident: str, router: str) -> zenoh.Session:
        config = secure_client_config(self.pki_dir, role, ident, router, now=NOW)  # type: ignore[arg-type]
        session = zenoh.open(config)
        self.sessions.append(session)
        return session

    def close(self) -> None:
        for session in reversed(self.sessions):
            session.close()


@pytest.fixture
def mesh(pki_dir: Path) -> Iterator[Mesh]:
    m = Mesh(pki_dir)
    try:
        yield m
    finally:
        m.close()


def bare_client(endpoint: str, tls: dict[str, object] | None = None) -> zenoh.Config:
    """An independent client config: the plain profile, optionally with its own TLS section."""
    config = _base("client")
    _endpoints(config, "connect", [endpoint])
    if tls is not None:
        config.insert_json5("transport/link/tls", json.dumps(tls))
    return config


class Collector:
    """Samples seen by a subscriber, with a wait for a marker sample.

    Denials are silent, so tests prove absence this way: the publisher puts the denied samples,
    then an allowed marker on the same session; samples of one session arrive in order, so once
    the marker is in, anything denied that was going to arrive would have.
    """

    def __init__(self) -> None:
        self.samples: list[tuple[str, bytes]] = []

    def __call__(self, sample: zenoh.Sample) -> None:
        self.samples.append((str(sample.key_expr), sample.payload.to_bytes()))

    def wait_for(
        self, predicate: Callable[[list[tuple[str, bytes]]], bool], timeout_s: float = 5.0
    ) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate(list(self.samples)):
                return
            time.sleep(0.02)
        raise AssertionError(f"timed out; seen {self.samples}")

    def payloads(self) -> list[bytes]:
        return [p for _, p in self.samples]


def wait_subscribed(publisher: zenoh.Session, key: str, collector: Collector) -> None:
    """Put a probe until the subscriber sees it (declarations travel asynchronously)."""
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        publisher.put(key, b"probe")
        time.sleep(0.05)
        if b"probe" in collector.payloads():
            collector.samples.clear()
            return
    raise AssertionError(f"no route for {key}")
