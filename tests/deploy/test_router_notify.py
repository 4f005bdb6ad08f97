"""`radswarm router` under systemd: READY=1 once it listens, WATCHDOG=1 from its self-check."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.mesh, pytest.mark.timeout(60)]


def test_router_sends_ready_then_watchdog(tmp_path: Path) -> None:
    path = tmp_path / "notify.sock"
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(str(path))
    server.settimeout(15)
    env = {**os.environ, "NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "300000"}
    router = subprocess.Popen(
        [sys.executable, "-m", "services", "router", "--listen", "tcp/127.0.0.1:0"],
        cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    try:
        ready = server.recv(512).decode()
        assert ready.startswith("READY=1\nSTATUS=router up on tcp/127.0.0.1:"), ready
        feeds = [server.recv(64) for _ in range(3)]  # every 0.1 s (a third of 0.3 s)
        assert feeds == [b"WATCHDOG=1"] * 3
        router.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 10
        messages = []
        while time.monotonic() < deadline:
            message = server.recv(64)
            if message != b"WATCHDOG=1":
                messages.append(message)
                break
        assert messages == [b"STOPPING=1"]
        assert router.wait(timeout=10) == 0
    finally:
        if router.poll() is None:
            router.kill()
            router.wait()
        server.close()


def test_router_feeds_no_watchdog_when_systemd_asks_for_none(tmp_path: Path) -> None:
    path = tmp_path / "notify.sock"
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(str(path))
    server.settimeout(15)
    env = {**os.environ, "NOTIFY_SOCKET": str(path)}
    env.pop("WATCHDOG_USEC", None)
    router = subprocess.Popen(
        [sys.executable, "-m", "services", "router", "--listen", "tcp/127.0.0.1:0"],
        cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        assert server.recv(512).startswith(b"READY=1")
        router.send_signal(signal.SIGTERM)
        assert server.recv(64) == b"STOPPING=1"  # nothing in between: no watchdog feeds
        assert router.wait(timeout=10) == 0
    finally:
        if router.poll() is None:
            router.kill()
            router.wait()
        server.close()
