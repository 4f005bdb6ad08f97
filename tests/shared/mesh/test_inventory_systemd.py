"""`radswarm ls` grouping, and the systemd notify datagrams."""

from __future__ import annotations

import socket
from pathlib import Path

from shared.mesh.inventory import build_inventory
from shared.mesh.systemd import Notifier


def test_inventory_lines() -> None:
    inventory = build_inventory(
        [
            "rs/f1/uas/u2/svc/fusion",
            "rs/f1/uas/u1/alive",
            "rs/f1/uas/u1/sensor/czt-9",
            "rs/f1/ground/svc/brain",
            "rs/f1/swarm/leader/brain-a",
            "rs/f1/swarm/candidate/brain-a",
            "rs/f1/something/else",
        ]
    )
    assert inventory.lines() == [
        "fleet   f1  leader brain-a",
        "svc     f1/ground/brain",
        "uas     f1/u1  alive",
        "sensor  f1/u1/czt-9",
        "uas     f1/u2",
        "svc     f1/u2/fusion",
        "other   rs/f1/something/else",
    ]


def test_notifier_sends_datagrams(tmp_path: Path) -> None:
    path = tmp_path / "notify.sock"
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(str(path))
    server.settimeout(2)
    try:
        notifier = Notifier({"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "3000000"})
        assert notifier.enabled and notifier.watchdog_interval_s == 3.0
        notifier.ready("ok")
        assert server.recv(256) == b"READY=1\nSTATUS=ok"
        notifier.watchdog()
        assert server.recv(256) == b"WATCHDOG=1"
        notifier.close()
    finally:
        server.close()


def test_notifier_is_silent_outside_systemd() -> None:
    notifier = Notifier({})
    assert not notifier.enabled
    notifier.ready()
    notifier.watchdog()
