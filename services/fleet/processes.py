"""Child processes of a fleet run: started with their own log file, stopped in order.

Services are separate processes that talk only over Zenoh. They are started with `subprocess`
(fork immediately followed by exec of a fresh interpreter, so no Zenoh state is ever shared).
Each child's stdout/stderr go to `logs/{name}.log`; routers announce their bound endpoint there
as a JSON line, which is how port-0 routers tell the orchestrator their port.

The group supervises its children as systemd supervises the deployed units (`Restart=always`,
`RestartSec`, `StartLimitBurst`/`StartLimitIntervalSec`, `RestartPreventExitStatus=2`): a child
that exits is started again with the same argv (a router on the port it had bound) after a
backoff, unless it is not restartable (the world: it is the hardware), exited with 2 (its
configuration is wrong; starting it again cannot help) or was started too often too quickly;
then it is given up and the orchestrator stops the fleet.
"""

from __future__ import annotations

import asyncio
import collections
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
    ("ground-station", 180.0),  # final gap fill, the recording read back, the products
    ("-fusion", 10.0),
    ("world", 10.0),
    ("router-uas", 10.0),
    ("router-ground", 10.0),
)
"""Child-name markers in stop order, with how long each stage may take."""


CONFIG_ERROR_EXIT = 2
"""Every verb's exit code for a bad argument or configuration (never restarted)."""


@dataclass(frozen=True)
class RestartPolicy:
    """When to start an exited child again (the deploy units' numbers, docs/reliability.md)."""

    backoff_initial_s: float = 0.5
    """Delay before the first restart; doubled for each further start within the interval."""
    backoff_max_s: float = 8.0
    burst: int = 10
    """At most this many starts within `interval_s` (StartLimitBurst)..."""
    interval_s: float = 120.0
    """...(StartLimitIntervalSec); one more and the child is given up."""


@dataclass
class Restarts:
    """One child's restart bookkeeping (pure: the caller passes the time)."""

    policy: RestartPolicy = field(default_factory=RestartPolicy)
    starts: collections.deque[float] = field(default_factory=collections.deque)
    count: int = 0

    def started(self, now_s: float) -> None:
        self.starts.append(now_s)
        while self.starts and now_s - self.starts[0] > self.policy.interval_s:
            self.starts.popleft()

    def delay_s(self, now_s: float) -> float | None:
        """Seconds to wait before starting again, or None: the start limit is reached."""
        recent = [t for t in self.starts if now_s - t <= self.policy.interval_s]
        if len(recent) >= self.policy.burst:
            return None
        doublings = max(0, len(recent) - 1)
        return min(self.policy.backoff_max_s, self.policy.backoff_initial_s * 2.0**doublings)


@dataclass
class Child:
    """One child process and its log."""

    name: str
    argv: list[str]
    log_path: Path
    process: subprocess.Popen[bytes] | None = None
    started_monotonic: float = 0.0
    restartable: bool = True
    restarts: Restarts = field(default_factory=Restarts)
    restart_at: float | None = None
    """When a pending restart is due (monotonic s); None when none is pending."""
    given_up: bool = False
    """Exited and not to be restarted (reported once)."""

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
        self.restarts.started(self.started_monotonic)
        self.given_up = False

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


def pin_listen(argv: list[str], endpoint: str) -> list[str]:
    """A router's argv listening on the endpoint it bound (a restart keeps its port, so its
    clients and the routers dialling it reconnect, as under systemd)."""
    out = list(argv)
    index = out.index("--listen")
    out[index + 1] = endpoint
    return out


@dataclass
class Supervision:
    """What one supervision pass did: lines to tell the operator, children given up."""

    lines: list[str] = field(default_factory=list)
    given_up: list[Child] = field(default_factory=list)


def radswarm(*args: str) -> list[str]:
    """argv of a `radswarm` verb run with this interpreter (works without the console script)."""
    return [sys.executable, "-m", "services", *args]


@dataclass
class ProcessGroup:
    """The children of a fleet run, stopped in reverse start order."""

    log_dir: Path
    children: list[Child] = field(default_factory=list)
    policy: RestartPolicy = field(default_factory=RestartPolicy)
    stopping: bool = False
    """Set by `shutdown`: children that exit now are not restarted."""

    def start(self, name: str, argv: list[str], *, restartable: bool = True) -> Child:
        child = Child(name, argv, self.log_dir / f"{name}.log", restartable=restartable)
        child.restarts = Restarts(self.policy)
        child.start()
        self.children.append(child)
        return child

    def supervise(self, now_s: float) -> Supervision:
        """Restart children that exited (after their backoff); report those given up."""
        report = Supervision()
        if self.stopping:
            return report
        for child in self.children:
            if child.process is None or child.alive() or child.given_up:
                continue
            code = child.exit_code()
            if child.restart_at is None:
                delay = child.restarts.delay_s(now_s) if child.restartable else None
                if not child.restartable or code == CONFIG_ERROR_EXIT or delay is None:
                    why = (
                        "it is not restarted" if not child.restartable
                        else "a configuration error" if code == CONFIG_ERROR_EXIT
                        else f"started {self.policy.burst} times in {self.policy.interval_s:g} s"
                    )  # fmt: skip
                    report.lines.append(f"{child.name} exited with {code}: {why}, giving up")
                    report.given_up.append(child)
                    child.given_up = True
                    continue
                child.restart_at = now_s + delay
                child.restarts.count += 1
                report.lines.append(
                    f"{child.name} exited with {code}: restart {child.restarts.count} "
                    f"in {delay:.1f} s (see {child.log_path})"
                )
            elif now_s >= child.restart_at:
                child.restart_at = None
                child.start()
        return report

    def failed(self) -> list[Child]:
        """Children that exited on their own."""
        return [c for c in self.children if c.process is not None and not c.alive()]

    async def stop(self, names: list[str], timeout_s: float = STOP_TIMEOUT_S) -> None:
        """Stop the named children concurrently."""
        await asyncio.gather(*(c.stop(timeout_s) for c in self.children if c.name in names))

    async def shutdown(self) -> None:
        """Stop everything in the order that loses nothing (see `SHUTDOWN_ORDER`)."""
        self.stopping = True
        names = [c.name for c in self.children]
        for marker, timeout_s in SHUTDOWN_ORDER:
            stage = [n for n in names if marker in n]
            if stage:
                await self.stop(stage, timeout_s)
        await self.stop(names)  # anything not named by a stage (none today)
