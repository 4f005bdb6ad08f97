"""Supervision of the laptop fleet: exited services restart with a backoff and a start limit,
as under systemd; a SIGKILLed ground station comes back and the products are complete."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from services.fleet.processes import ProcessGroup, RestartPolicy, Restarts, pin_listen
from services.ground_station.replay import is_complete

REPO = Path(__file__).resolve().parents[2]


def test_backoff_doubles_and_the_start_limit_gives_up() -> None:
    policy = RestartPolicy(backoff_initial_s=0.5, backoff_max_s=3.0, burst=4, interval_s=60.0)
    restarts = Restarts(policy)
    delays = []
    now = 0.0
    for _ in range(4):
        restarts.started(now)
        delay = restarts.delay_s(now + 0.1)
        delays.append(delay)
        now += 0.1 + (delay or 0.0)
    assert delays == [0.5, 1.0, 2.0, None]  # the 4th start in 60 s was the last allowed
    later = Restarts(policy)
    for t in (0.0, 100.0, 200.0, 300.0, 400.0):  # starts far apart never reach the limit
        later.started(t)
        assert later.delay_s(t + 1.0) == 0.5


def test_pin_listen_keeps_the_bound_port() -> None:
    argv = ["py", "-m", "services", "router", "--listen", "tcp/127.0.0.1:0", "--connect", "x"]
    assert pin_listen(argv, "tcp/127.0.0.1:40123")[5] == "tcp/127.0.0.1:40123"


def _supervise_until(group: ProcessGroup, done, timeout_s: float = 30.0) -> list[str]:
    """Supervise until `done(children given up so far)`; every line reported meanwhile."""
    lines: list[str] = []
    given_up: list[object] = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        report = group.supervise(time.monotonic())
        lines += report.lines
        given_up += report.given_up
        if done(given_up):
            return lines
        time.sleep(0.02)
    raise AssertionError(f"not done in {timeout_s} s: {lines}")


def test_a_crashing_child_is_restarted_until_the_start_limit(tmp_path: Path) -> None:
    policy = RestartPolicy(backoff_initial_s=0.05, backoff_max_s=0.2, burst=3, interval_s=60.0)
    group = ProcessGroup(tmp_path / "logs", policy=policy)
    crash = group.start("crash", [sys.executable, "-c", "print('up'); raise SystemExit(1)"])
    lines = _supervise_until(group, bool)
    assert [line.split(":")[0] for line in lines] == ["crash exited with 1"] * 3
    assert "restart 1 in 0.1 s" in lines[0] and "restart 2 in 0.1 s" in lines[1]
    assert "started 3 times in 60 s, giving up" in lines[2]
    assert crash.restarts.count == 2
    assert (tmp_path / "logs" / "crash.log").read_text().count("up") == 3  # log appended


def test_config_errors_and_unrestartable_children_are_given_up_at_once(tmp_path: Path) -> None:
    group = ProcessGroup(tmp_path / "logs", policy=RestartPolicy(backoff_initial_s=0.01))
    group.start("bad-config", [sys.executable, "-c", "raise SystemExit(2)"])
    group.start("world", [sys.executable, "-c", "raise SystemExit(0)"], restartable=False)
    lines = _supervise_until(group, lambda given_up: len(given_up) == 2)
    assert group.supervise(time.monotonic()).lines == []  # each is reported once
    assert sorted(lines) == [
        "bad-config exited with 2: a configuration error, giving up",
        "world exited with 0: it is not restarted, giving up",
    ]


def test_a_killed_child_comes_back_and_shutdown_does_not_restart(tmp_path: Path) -> None:
    group = ProcessGroup(tmp_path / "logs", policy=RestartPolicy(backoff_initial_s=0.01))
    child = group.start("svc", [sys.executable, "-c", "import time; time.sleep(60)"])
    first = child.pid
    child.signal(signal.SIGKILL)
    _supervise_until(group, lambda _: child.alive() and child.pid != first)
    group.stopping = True
    child.signal(signal.SIGKILL)
    assert child.process is not None
    child.process.wait(timeout=10)
    assert group.supervise(time.monotonic()).lines == []
    assert not child.alive()


def _pid_of(out: Path, verb: str) -> int | None:
    """The pid of this demo's `radswarm VERB` child (its argv names our output directory)."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"services" in argv and verb.encode() in argv and str(out).encode() in argv:
            return int(entry.name)
    return None


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_a_sigkilled_ground_station_restarts_and_the_products_are_complete(
    tmp_path: Path,
) -> None:
    out = tmp_path / "demo"
    demo = subprocess.Popen(
        [sys.executable, "-m", "services", "demo", "--duration", "70", "--out", str(out),
         "--no-live", "--http", "off"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 200
        recording = out / "mission.mcap"
        while time.monotonic() < deadline:  # recording for a while: fused measurements in
            if recording.exists() and recording.stat().st_size > 200_000:
                break
            time.sleep(0.5)
        pid = _pid_of(out, "ground")
        assert pid is not None, "no ground station process"
        os.kill(pid, signal.SIGKILL)
        stdout, stderr = demo.communicate(timeout=300)
    finally:
        if demo.poll() is None:
            demo.send_signal(signal.SIGINT)
            demo.wait(timeout=60)
    assert "ground-station exited with -9: restart 1" in stderr, stderr
    assert demo.returncode == 0, stdout + stderr
    assert "mission succeeded" in stdout
    assert "products in" in stdout and "report.html" in stdout
    assert is_complete(out / "mission.1.mcap")  # the cut recording, recovered
    assert is_complete(out / "mission.mcap")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["fused_lost"] == 0
    assert metrics["uas"] == ["uas0", "uas1", "uas2"]
    rows = (out / "measurements.csv").read_text().count("\n") - 1
    assert rows == metrics["fused_measurements"] > 0
    log = (out / "logs" / "ground-station.log").read_text()
    assert "previous recording was cut off: recovered" in log


def test_the_closing_line_names_only_products_that_exist(tmp_path: Path) -> None:
    from services.fleet.demo import existing_products

    assert existing_products(tmp_path) == []  # no products.json: nothing to name
    listed = ["report.html", "track.csv", "metrics.json", "products.json", "logs/x.log",
              "spectra/uas0_czt-A1.n42", "spectra/uas0_clyc-B1.n42"]  # fmt: skip
    (tmp_path / "products.json").write_text(json.dumps(listed))
    for name in ("report.html", "metrics.json", "spectra/uas0_czt-A1.n42", "logs/x.log"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("x")
    assert existing_products(tmp_path) == ["report.html", "metrics.json", "1 more"]
