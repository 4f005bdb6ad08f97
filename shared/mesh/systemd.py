"""The systemd notify protocol (READY=1, WATCHDOG=1, STATUS=…) without a library.

It is one datagram to the AF_UNIX socket named by `NOTIFY_SOCKET` (a leading `@` means the
abstract namespace). Outside systemd the variable is unset and every call is a no-op.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping


class Notifier:
    """Sends notify datagrams to the service manager, if there is one."""

    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        address = env.get("NOTIFY_SOCKET", "")
        self._address = "\0" + address[1:] if address.startswith("@") else address
        watchdog_usec = env.get("WATCHDOG_USEC", "")
        self.watchdog_interval_s = int(watchdog_usec) / 1e6 if watchdog_usec.isdigit() else 0.0
        self._socket: socket.socket | None = None

    @property
    def enabled(self) -> bool:
        """True when running under a service manager that listens for notifications."""
        return bool(self._address)

    def notify(self, *fields: str) -> None:
        """Send `KEY=VALUE` fields in one datagram (no-op outside systemd)."""
        if not self._address:
            return
        if self._socket is None:
            self._socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
        self._socket.sendto("\n".join(fields).encode(), self._address)

    def ready(self, status: str = "") -> None:
        """READY=1: the service finished starting and passed its first health check."""
        self.notify("READY=1", *([f"STATUS={status}"] if status else []))

    def watchdog(self) -> None:
        """WATCHDOG=1: keep-alive, sent only while the service's health check passes."""
        self.notify("WATCHDOG=1")

    def stopping(self) -> None:
        """STOPPING=1: shutdown has begun."""
        self.notify("STOPPING=1")

    def close(self) -> None:
        if self._socket is not None:
            self._socket.close()
            self._socket = None
