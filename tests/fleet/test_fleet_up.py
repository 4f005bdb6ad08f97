"""`radswarm fleet up`: a fleet file starts every part; `--only` starts one host's part."""

from __future__ import annotations

import datetime as dt
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from services.fleet.fleetfile import fleet_problems, load_fleet, missing_certificates
from services.fleet.up import plan
from shared import pki
from shared.config import ConfigError
from shared.geo import Datum
from shared.mission import write_mission
from shared.scenario import load_scenario, mission_from_scenario

REPO = Path(__file__).resolve().parents[2]


def _free_port(kind: int = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _pki(tmp_path: Path) -> Path:
    """The fleet's PKI: the ground (router and station), the brain and drone uas0."""
    now = dt.datetime.now(dt.UTC)
    root = tmp_path / "pki"
    pki.init_ca(root, "alpha", now=now)
    for role, ident in (("ground", "gs"), ("brain", "brain"), ("drone", "uas0")):
        pki.issue(root, role, ident, now=now)
    return root


def _fleet_file(tmp_path: Path, ground_port: int, scheme: str = "tls") -> Path:
    scenario, _ = load_scenario(REPO / "services/sim/scenarios/cs137_contour.toml")
    write_mission(
        tmp_path / "mission.toml",
        mission_from_scenario(scenario, Datum(36, -115, 700), "alpha", "m1"),
    )
    (tmp_path / "devices").mkdir(exist_ok=True)
    if scheme == "tls" and not (tmp_path / "pki").exists():
        _pki(tmp_path)
    drone_port = _free_port()
    path = tmp_path / "fleet.toml"
    profile = 'pki = "pki"' if scheme == "tls" else "insecure = true"
    path.write_text(
        f"""fleet = "alpha"
mission = "mission.toml"
{profile}
[ground]
listen = ["{scheme}/127.0.0.1:{ground_port}"]
out = "out"
[[drones]]
uas = "uas0"
ground = "{scheme}/127.0.0.1:{ground_port}"
listen = ["{scheme}/127.0.0.1:{drone_port}"]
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


def test_secure_plan_gives_every_process_its_identity(tmp_path: Path) -> None:
    fleet, base = load_fleet(_fleet_file(tmp_path, 7447))
    argv = dict(plan(fleet, base, None))
    pki_dir = str(tmp_path / "pki")

    def flags(name: str, *wanted: str) -> list[str]:
        args = argv[name]
        return [args[args.index(flag) + 1] for flag in wanted]

    assert flags("router-ground", "--pki", "--role", "--id", "--fleet") == [
        pki_dir, "ground", "gs", "alpha"]  # fmt: skip
    assert flags("router-uas0", "--role", "--id") == ["drone", "uas0"]
    assert flags("ground-station", "--pki", "--identity") == [pki_dir, "ground-gs"]
    assert flags("brain", "--identity", "--id") == ["brain-brain", "brain"]
    for name in ("uas0-sensor-czt", "uas0-sensor-clyc", "uas0-fusion", "uas0-agent"):
        assert flags(name, "--pki", "--identity") == [pki_dir, "drone-uas0"]
    insecure, base = load_fleet(_fleet_file(tmp_path, 7447, scheme="tcp"))
    assert not any("--pki" in args for _, args in plan(insecure, base, None))


def test_secure_is_the_default_and_endpoints_must_match(tmp_path: Path) -> None:
    text = _fleet_file(tmp_path, 7447).read_text()
    cases = {
        # neither pki nor insecure: refused, and the message says how to fix it
        text.replace('pki = "pki"\n', ""): r"x.toml: no pki: .*pki init .*insecure = true",
        text.replace('pki = "pki"', 'pki = "pki"\ninsecure = true'): r"x.toml: .*contradict",
        text.replace('ground = "tls/', 'ground = "tcp/'): r"x.toml: drones\[0\]\.ground: .*tls/",
        text.replace('listen = ["tls/127.0.0.1:7447"]', 'listen = ["tcp/127.0.0.1:7447"]'):
            r"x.toml: ground\.listen: .*tls/ only",
        text.replace('pki = "pki"', "insecure = true"): r"x.toml: drones\[0\]\.ground: .*tcp/",
    }  # fmt: skip
    for bad, message in cases.items():
        assert bad != text
        (tmp_path / "x.toml").write_text(bad)
        with pytest.raises(ConfigError, match=message):
            load_fleet(tmp_path / "x.toml")
    # the listen defaults follow the profile
    (tmp_path / "x.toml").write_text(text.replace('listen = ["tls/127.0.0.1:7447"]\n', ""))
    fleet, _ = load_fleet(tmp_path / "x.toml")
    assert fleet.ground.listen == ["tls/0.0.0.0:7447"]


def test_missing_certificates_are_listed_before_anything_starts(tmp_path: Path) -> None:
    path = _fleet_file(tmp_path, 7447)
    now = dt.datetime.now(dt.UTC)
    fleet, base = load_fleet(path)
    assert missing_certificates(fleet, base, None, now=now) == []
    (tmp_path / "pki" / "drone-uas0.key").unlink()
    (tmp_path / "pki" / "brain-brain.pem").unlink()
    problems = missing_certificates(fleet, base, None, now=now)
    assert len(problems) == 2
    assert "brain-brain.pem not found" in problems[0] and "drone-uas0.key" in problems[1]
    assert missing_certificates(fleet, base, "ground", now=now) == problems[:1]
    ca = tmp_path / "pki" / "ca.pem"
    ca_pem = ca.read_bytes()
    ca.unlink()  # said once, not once per identity
    assert [p.endswith("radswarm PKI directory?)") for p in
            missing_certificates(fleet, base, None, now=now)] == [True]  # fmt: skip
    ca.write_bytes(ca_pem)
    result = subprocess.run(
        [sys.executable, "-m", "services", "fleet", "up", str(path), "--logs",
         str(tmp_path / "logs")],
        cwd=REPO, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2
    assert "nothing started" in result.stderr and "drone-uas0.key" in result.stderr
    assert not (tmp_path / "logs").exists()


def test_the_whole_fleet_file_is_checked_before_anything_starts(tmp_path: Path) -> None:
    """A bad mission, a missing device directory, a bad link and two routers on one port are
    all listed at once, with a certificate problem, and no process is started."""
    path = _fleet_file(tmp_path, 7447, scheme="tcp")
    text = path.read_text()
    nav = text.split("nav = ")[1].split("\n")[0]
    drone_listen = text.split("[[drones]]")[1].split("listen = ")[1].split("\n")[0]
    text = text.replace(f"nav = {nav}", 'nav = "udpin:127.0.0.1:notaport"')
    text = text.replace(f"listen = {drone_listen}", 'listen = ["tcp/127.0.0.1:7447"]')
    text = text.replace('devices = "devices"', 'devices = "no-such-dir"')
    path.write_text(text)
    (tmp_path / "mission.toml").write_text('fleet_id = "alpha"\n')
    fleet, base = load_fleet(path)
    problems = fleet_problems(fleet, base, None)
    assert len(problems) == 4, problems
    assert problems[0].startswith("mission: ") and "mission.toml" in problems[0]
    assert "no-such-dir is not a directory" in problems[1]
    assert "drones[0] (uas0).nav" in problems[2] and "notaport" in problems[2]
    assert "tcp/127.0.0.1:7447 is also ground.listen" in problems[3]
    assert fleet_problems(fleet, base, "ground") == problems[:1]
    result = subprocess.run(
        [sys.executable, "-m", "services", "fleet", "up", str(path), "--logs",
         str(tmp_path / "logs")],
        cwd=REPO, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2
    assert "4 problem(s), nothing started" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "logs").exists()


@pytest.mark.mesh
@pytest.mark.slow
def test_fleet_up_runs_every_part_and_stops_cleanly(tmp_path: Path) -> None:
    ground_port = _free_port()
    path = _fleet_file(tmp_path, ground_port)
    # a ground identity reads rs/alpha/**: ls must ask no wider
    viewer = ["--pki", str(tmp_path / "pki"), "--identity", "ground-gs", "--fleet", "alpha"]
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
                 "--router", f"tls/127.0.0.1:{ground_port}", *viewer],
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
