"""A `radswarm` verb as a child process, for the suites that fly a whole fleet (`radswarm demo`).

Why a helper: the fleet and browser suites all start a demo, read its output on a thread until
a line says it is up, take the dashboard URL from it, ask `/api/state`, and stop it with
Ctrl-C so that the fleet shuts down in order and the station closes its recording.
"""

from __future__ import annotations

import contextlib
import json
import re
import signal
import subprocess
import sys
import threading
import urllib.request
from collections.abc import Iterator, Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DASHBOARD_LINE = "dashboard at"
"""What `radswarm demo` prints once its dashboard is up (the URL follows)."""


class RadswarmChild:
    """`python -m services ARGS` with its merged stdout/stderr collected line by line."""

    def __init__(self, args: Sequence[str], marker: str) -> None:
        self.args = list(args)
        self.marker = marker
        self.lines: list[str] = []
        self._found = threading.Event()
        self.process = subprocess.Popen(
            [sys.executable, "-m", "services", *self.args], cwd=REPO, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.append(line)
            if self.marker in line:
                self._found.set()

    @property
    def output(self) -> str:
        return "".join(self.lines)

    def wait_up(self, timeout_s: float) -> None:
        """Until the marker line appears; an AssertionError with the output otherwise."""
        if not self._found.wait(timeout_s):
            raise AssertionError(f"no {self.marker!r} from radswarm {self.args[0]}:\n{self.output}")

    def dashboard_url(self) -> str:
        match = re.search(rf"{DASHBOARD_LINE} (http://\S+)", self.output)
        assert match is not None, f"no dashboard URL from radswarm {self.args[0]}:\n{self.output}"
        return match.group(1)

    def stop(self, timeout_s: float = 150.0) -> None:
        """Ctrl-C (the fleet stops in order), then a kill if it does not end in time."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        try:
            self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


@contextlib.contextmanager
def radswarm_child(
    args: Sequence[str], marker: str = DASHBOARD_LINE, timeout_s: float = 180.0
) -> Iterator[RadswarmChild]:
    """A child that is up (its marker seen) inside the block and stopped when it ends."""
    child = RadswarmChild(args, marker)
    try:
        child.wait_up(timeout_s)
        yield child
    finally:
        child.stop()


def api_state(url: str) -> dict:
    """The dashboard's `/api/state` snapshot."""
    with urllib.request.urlopen(url + "api/state", timeout=30) as response:
        return json.loads(response.read())
