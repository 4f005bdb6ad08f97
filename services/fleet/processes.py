"""Child processes of a fleet run: started with their own log file, stopped in order.

Services are separate processes that talk only over Zenoh. They are started with `subprocess`
(fork immediately followed by exec of a fresh interpreter, so no Zenoh state is ever shared).
Each child's stdout/stderr go to `logs/{name}.log`; routers announce their bound endpoint there
as a JSON line, which is how port-0 routers tell the orchestrator their port.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from shared.lifeline import child_environment

STOP_TIMEOUT_S = 10.0
SHUTDOWN_ORDER: tuple[tuple[str, float], ...] = (
    ("brain", 10.0),  # no new commands: agents hold
    ("-agent", 10.0),
    ("-sensor-", 10.0),  # no new measurements
    ("ground-station", 60.0),  # final gap fill from fusion's history, then the products
    ("-fusion", 10.0),
    ("world", 10.0),
    ("router-uas", 10.0),
    ("router-ground", 10.0),
)
"""Child-name markers in stop order, with how long each stage may take."""


@dataclass
class Child:
    """One child process and its log."""

    name: str
    argv: list[str]
    log_path: Path
    process: subprocess.Popen[bytes] | None = None
    started_monotonic: float = 0.0

    def start(self, env: dict[str, str] | None = None) -> None:
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with self.log_path.open("ab") as log:
            self.process = subprocess.Popen(
                self.argv,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                env={**os.environ, **child_environment(), **(env or {})},
                start_new_session=True,  # Ctrl-C reaches the orchestrator, which stops us in order
            )
        self.started_monotonic = time.monotonic()

    @property
    def pid(self) -> int:
        return self.process.pid if self.process is not None else 0

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def exit_code(self) -> int | None:
        return None if self.process is None else self.process.poll()

    def signal(self, signum: int) -> None:
        if self.alive():
            assert self.process is not None
            self.process.send_signal(signum)

    async def stop(self, timeout_s: float = STOP_TIMEOUT_S) -> int | None:
        """SIGTERM, then SIGKILL after `timeout_s`; returns the exit code."""
        if self.process is None:
            return None
        self.signal(signal.SIGTERM)
        deadline = time.monotonic() + timeout_s
        while self.alive() and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        if self.alive():
            self.signal(signal.SIGKILL)
            await asyncio.to_thread(self.process.wait)
        return self.process.poll()

    async def wait_for_log(self, predicate: str, timeout_s: float = 15.0) -> dict[str, object]:
        """Wait until a JSON log line whose `msg` equals `predicate` appears; return it."""
        deadline = time.monotonic() + timeout_s
        offset = 0
        while time.monotonic() < deadline:
            if not self.alive():
                raise RuntimeError(
                    f"{self.name} exited with {self.exit_code()}: see {self.log_path}"
                )
            data = self.log_path.read_bytes() if self.log_path.exists() else b""
            for line in data[offset:].splitlines():
                try:
                    record = json.loads(line)
                except ValueError:
                    continue
                if isinstance(record, dict) and record.get("msg") == predicate:
                    return record
            offset = data.rfind(b"\n") + 1 if b"\n" in data else offset
            await asyncio.sleep(0.05)
        raise TimeoutError(f"{self.name}: no {predicate!r} within {timeout_s} s ({self.log_path})")


def radswarm(*args: str) -> list[str]:
    """argv of a `radswarm` verb run with this interpreter (works without the console script)."""
    return [sys.executable, "-m", "services", *args]


@dataclass
class ProcessGroup:
    """The children of a fleet run, stopped in reverse start order."""

    log_dir: Path
    children: list[Child] = field(default_factory=list)

    def start(self, name: str, argv: list[str]) -> Child:
        child = Child(name, argv, self.log_dir / f"{name}.log")
        child.start()
        self.children.append(child)
        return child

    def failed(self) -> list[Child]:
        """Children that exited on their own."""
        return [c for c in self.children if c.process is not None and not c.alive()]

    async def stop(self, names: list[str], timeout_s: float = STOP_TIMEOUT_S) -> None:
        """Stop the named children concurrently."""
        await asyncio.gather(*(c.stop(timeout_s) for c in self.children if c.name in names))

    async def shutdown(self) -> None:
        """Stop everything in the order that loses nothing (see `SHUTDOWN_ORDER`)."""
        names = [c.name for c in self.children]
        for marker, timeout_s in SHUTDOWN_ORDER:
            stage = [n for n in names if marker in n]
            if stage:
                await self.stop(stage, timeout_s)
        await self.stop(names)  # anything not named by a stage (none today)
