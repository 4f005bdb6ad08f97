"""Fleet children die with their orchestrator, even when it is SIGKILLed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from shared.lifeline import PARENT_PID_ENV, die_with_parent

REPO = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.mesh  # a real router child process

ORCHESTRATOR = """
import sys, time
from pathlib import Path
from services.fleet.processes import Child, radswarm
child = Child("router", radswarm("router", "--listen", "tcp/127.0.0.1:0"), Path(sys.argv[1]))
child.start()
print(child.pid, flush=True)
time.sleep(120)
"""


def _gone(pid: int) -> bool:
    """Dead or a zombie (an orphan's new parent may be slow to reap it)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return True
    return state in ("Z", "X")


def test_children_stop_when_the_orchestrator_is_killed(tmp_path: Path) -> None:
    orchestrator = subprocess.Popen(
        [sys.executable, "-c", ORCHESTRATOR, str(tmp_path / "router.log")],
        cwd=REPO,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert orchestrator.stdout is not None
    child_pid = int(orchestrator.stdout.readline())
    try:
        deadline = time.monotonic() + 20
        while b"router up" not in (tmp_path / "router.log").read_bytes():
            assert time.monotonic() < deadline, (tmp_path / "router.log").read_text()
            time.sleep(0.05)
        assert not _gone(child_pid)
        orchestrator.kill()
        orchestrator.wait()
        deadline = time.monotonic() + 10
        while not _gone(child_pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _gone(child_pid), "the child outlived its SIGKILLed orchestrator"
    finally:
        if not _gone(child_pid):
            os.kill(child_pid, signal.SIGKILL)


def test_without_the_variable_nothing_happens() -> None:
    die_with_parent({})  # a systemd unit or a shell: no lifeline, no error


def test_a_bad_parent_pid_is_a_clear_error() -> None:
    with pytest.raises(SystemExit, match=f"{PARENT_PID_ENV}='x1' is not a process id"):
        die_with_parent({PARENT_PID_ENV: "x1"})
