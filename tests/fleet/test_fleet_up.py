"""`radswarm fleet up`: a fleet file starts every part; `--only` starts one host's part."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from services.fleet.fleetfile import load_fleet
from services.fleet.up import plan
from services.sim.scenario import load_scenario
from services.sim.world import mission_from_scenario
from shared.config import ConfigError
from shared.geo import Datum
from shared.mission import write_mission

REPO = Path(__file__).resolve().parents[2]


def _free_port(kind: int = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _fleet_file(tmp_path: Path, ground_port: int) -> Path:
    scenario, _ = load_scenario(REPO / "services/sim/scenarios/cs137_contour.toml")
    write_mission(
        tmp_path / "mission.toml",
        mission_from_scenario(scenario, Datum(36, -115, 700), "alpha", "m1"),
    )
    (tmp_path / "devices").mkdir()
    drone_port = _free_port()
    path = tmp_path / "fleet.toml"
    path.write_text(
        f"""fleet = "alpha"
mission = "mission.toml"
[ground]
listen = ["tcp/127.0.0.1:{ground_port}"]
out = "out"
[[drones]]
uas = "uas0"
ground = "tcp/127.0.0.1:{ground_port}"
listen = ["tcp/127.0.0.1:{drone_port}"]
devices = "devices"
nav = "udpin:127.0.0.1:{_free_port(socket.SOCK_DGRAM)}"
autopilot = "udpout:127.0.0.1:{_free_port(socket.SOCK_DGRAM)}"
"""
    )
    return path


def test_plan_and_validation(tmp_path: Path) -> None:
    fleet, base = load_fleet(_fleet_file(tmp_path, 7447))
    names = [name for name, _ in plan(fleet, base, None)]
    assert names == [
        "router-ground", "ground-station", "brain", "router-uas0", "uas0-sensor-czt",
        "uas0-sensor-clyc", "uas0-fusion", "uas0-agent",
    ]  # fmt: skip
    assert next(n for n, _ in plan(fleet, base, "uas0")) == "router-uas0"
    with pytest.raises(ValueError, match="--only 'uas9'"):
        plan(fleet, base, "uas9")
    bad = tmp_path / "bad.toml"
    bad.write_text((tmp_path / "fleet.toml").read_text().replace('uas = "uas0"', 'uas = "u/0"'))
    with pytest.raises(ConfigError, match=r"bad.toml: .*\$\.drones\[0\]\.uas"):
        load_fleet(bad)


@pytest.mark.slow
def test_fleet_up_runs_every_part_and_stops_cleanly(tmp_path: Path) -> None:
    ground_port = _free_port()
    path = _fleet_file(tmp_path, ground_port)
    fleet = subprocess.Popen(
        [sys.executable, "-m", "services", "fleet", "up", str(path),
         "--logs", str(tmp_path / "logs")],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        wanted = {
            "svc     alpha/ground/brain", "svc     alpha/ground/ground-station",
            "svc     alpha/uas0/sensor-czt", "svc     alpha/uas0/sensor-clyc",
            "svc     alpha/uas0/fusion", "svc     alpha/uas0/agent",
        }  # fmt: skip
        listed: set[str] = set()
        deadline = time.monotonic() + 60
        while not wanted <= listed and time.monotonic() < deadline:
            time.sleep(1.0)
            out = subprocess.run(
                [sys.executable, "-m", "services", "ls",
                 "--router", f"tcp/127.0.0.1:{ground_port}"],
                cwd=REPO, capture_output=True, text=True, timeout=30,
            ).stdout  # fmt: skip
            listed = set(out.splitlines())
        assert wanted <= listed, f"missing: {wanted - listed}"
        fleet.send_signal(signal.SIGINT)
        assert fleet.wait(timeout=90) == 0, fleet.stderr.read() if fleet.stderr else ""
        assert (tmp_path / "out" / "metrics.json").exists()
    finally:
        if fleet.poll() is None:
            fleet.kill()
            fleet.wait()
