"""The systemd units, udev rules and configs in deploy/: verified offline, hardening scored.

`systemd-analyze verify` runs on every unit as installed (a temporary root with the units in
/usr/local/lib/systemd/system, the host's own units beside them and a stand-in
/opt/radswarm/bin/radswarm, whose existence verify checks); any line on stderr fails, because
verify only *warns* on unknown keys. `systemd-analyze security --offline=true` scores each
service's exposure (0 = locked down, 10 = unprotected); we require at most
`MAX_EXPOSURE` (measured: 1.5 for router, fusion, brain, ground station, which join the radswarm
group for the PKI keys; 1.5 for the sensors,
which need their device class, their group and AF_NETLINK; 1.7 for the agent, which may open
serial ports).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest

from shared.config import load_config
from shared.mission import load_mission
from shared.node_config import (
    DRONE_SERVICES,
    GROUND_SERVICES,
    DroneConfig,
    GroundConfig,
    load_node_config,
    node_service,
)

REPO = Path(__file__).resolve().parents[2]
DEPLOY = REPO / "deploy"
UNIT_DIR = DEPLOY / "systemd"
MAX_EXPOSURE = 2.0

SERVICES = [
    "radswarm-router.service",
    "radswarm-sensor@czt.service",
    "radswarm-sensor@clyc.service",
    "radswarm-fusion.service",
    "radswarm-agent.service",
    "radswarm-ground-router.service",
    "radswarm-brain.service",
    "radswarm-ground-station.service",
]
TARGETS = ["radswarm-drone.target", "radswarm-ground.target"]

needs_systemd = pytest.mark.skipif(
    shutil.which("systemd-analyze") is None or not Path("/usr/lib/systemd/system").is_dir(),
    reason="systemd-analyze or /usr/lib/systemd/system missing (apt-get install systemd)",
)


@pytest.fixture(scope="module")
def install_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A root laid out as deploy/install.sh leaves a machine, for verify and security."""
    root = tmp_path_factory.mktemp("root")
    shutil.copytree("/usr/lib/systemd/system", root / "usr/lib/systemd/system", symlinks=True)
    shutil.copytree(UNIT_DIR, root / "usr/local/lib/systemd/system")
    binary = root / "opt/radswarm/bin/radswarm"
    binary.parent.mkdir(parents=True)
    binary.write_text("#!/bin/sh\nexit 0\n")
    binary.chmod(0o755)
    return root


def _analyze(root: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["systemd-analyze", *args, f"--root={root}"],
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_every_unit_file_is_covered() -> None:
    """A unit added to deploy/systemd must be added to the checks here too."""
    files = {p.name for p in UNIT_DIR.iterdir() if p.is_file()}
    expected = {u.replace("@czt", "@").replace("@clyc", "@") for u in SERVICES} | set(TARGETS)
    assert files == expected
    dropins = sorted(p.parent.name for p in UNIT_DIR.glob("*.d/*.conf"))
    assert dropins == ["radswarm-sensor@clyc.service.d", "radswarm-sensor@czt.service.d"]


@needs_systemd
def test_units_verify_without_any_warning(install_root: Path) -> None:
    result = _analyze(install_root, "verify", *SERVICES, *TARGETS)
    assert result.returncode == 0 and result.stderr == "", result.stderr


@needs_systemd
def test_verify_catches_an_unknown_key(install_root: Path, tmp_path: Path) -> None:
    """The check above can fail: a misspelt key is reported on stderr."""
    root = tmp_path / "root"
    shutil.copytree(install_root, root, symlinks=True)
    unit = root / "usr/local/lib/systemd/system/radswarm-fusion.service"
    unit.write_text(unit.read_text().replace("WatchdogSec=", "WatchdogSex="))
    result = _analyze(root, "verify", "radswarm-fusion.service")
    assert "Unknown key 'WatchdogSex'" in result.stderr


@needs_systemd
@pytest.mark.parametrize("unit", SERVICES)
def test_exposure_is_below_the_threshold(install_root: Path, unit: str) -> None:
    result = _analyze(install_root, "security", "--offline=true", unit)
    match = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", result.stdout)
    assert match, result.stdout[-500:] + result.stderr
    assert float(match.group(1)) <= MAX_EXPOSURE, result.stdout


@needs_systemd
@pytest.mark.parametrize(
    ("unit", "allowed", "other"),
    [
        ("radswarm-sensor@czt.service", "char-hidraw:rw", "char-ttyUSB"),
        ("radswarm-sensor@clyc.service", "char-ttyUSB:rw", "char-hidraw"),
    ],
)
def test_sensor_instances_get_only_their_device_class(
    install_root: Path, unit: str, allowed: str, other: str
) -> None:
    """The instance drop-ins are read: each sensor may open its own device class, no other."""
    result = _analyze(install_root, "security", "--offline=true", unit)
    (acl,) = [line for line in result.stdout.splitlines() if "DeviceAllow=" in line]
    assert allowed in acl and other not in acl, acl


def _unit_settings(name: str) -> dict[str, list[str]]:
    settings: dict[str, list[str]] = {}
    for line in (UNIT_DIR / name).read_text().splitlines():
        if "=" in line and not line.startswith("#"):
            key, _, value = line.partition("=")
            settings.setdefault(key, []).append(value)
    return settings


@pytest.mark.parametrize("unit", [u.replace("@czt", "@") for u in SERVICES if "@clyc" not in u])
def test_services_follow_the_contract(unit: str) -> None:
    """Type=notify with a watchdog, Restart=always with limits, DynamicUser, strict, config."""
    s = _unit_settings(unit)
    assert s["Type"] == ["notify"] and s["NotifyAccess"] == ["main"]
    assert s["Restart"] == ["always"] and "StartLimitBurst" in s and "WatchdogSec" in s
    assert s["DynamicUser"] == ["yes"] and s["ProtectSystem"] == ["strict"]
    assert "AF_NETLINK" in s["RestrictAddressFamilies"][0]
    assert s["SystemCallFilter"][0] == "@system-service"
    (command,) = s["ExecStart"]
    assert command.startswith("/opt/radswarm/bin/radswarm service ")
    config = command.split("--config ")[1]
    assert config in ("/etc/radswarm/drone.toml", "/etc/radswarm/ground.toml")
    assert s["ConfigurationDirectory"] == ["radswarm"]


def test_example_configs_load_and_run_every_service() -> None:
    drone = load_config(DroneConfig, DEPLOY / "etc/drone.toml")
    ground = load_config(GroundConfig, DEPLOY / "etc/ground.toml")
    for service in DRONE_SERVICES:
        assert node_service(service, drone, "/var/lib/radswarm/x").fields
    for service in GROUND_SERVICES:
        assert node_service(service, ground, "/var/lib/radswarm/ground").fields
    mission = load_mission(DEPLOY / "etc/mission.toml")
    assert mission.fleet_id == ground.fleet == drone.fleet


def test_the_fleet_example_is_a_valid_fleet_file() -> None:
    from services.fleet.fleetfile import load_fleet

    fleet, base = load_fleet(DEPLOY / "fleet/example.toml")
    assert len(fleet.drones) == 3 and fleet.ground.brain
    assert load_mission(base / fleet.mission).fleet_id == fleet.fleet


UDEV_KEYS = {
    "ACTION", "SUBSYSTEM", "ENV", "ATTR", "ATTRS", "GROUP", "MODE", "SYMLINK", "RUN",
}  # fmt: skip
UDEV_TOKEN = re.compile(r'\s*([A-Z]+)(?:\{([^}]+)\})?\s*(==|!=|\+=|:=|=)\s*"([^"]*)"\s*(,|$)')


def test_udev_rules_are_well_formed() -> None:
    """Each rule is KEY[{attr}] OP "value" pairs of known keys; matches before assignments."""
    rules = [
        line
        for line in (DEPLOY / "udev/70-radswarm.rules").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    assert len(rules) == 3
    for rule in rules:
        pos, tokens = 0, []
        while pos < len(rule):
            match = UDEV_TOKEN.match(rule, pos)
            assert match, f"cannot parse at {rule[pos : pos + 40]!r}"
            tokens.append(match.groups())
            pos = match.end()
        assert {key for key, *_ in tokens} <= UDEV_KEYS
        ops = [op for _, _, op, _, _ in tokens]
        first_assignment = next(i for i, op in enumerate(ops) if op not in ("==", "!="))
        assert all(op not in ("==", "!=") for op in ops[first_assignment:]), rule
    text = "\n".join(rules)
    assert 'ATTRS{idVendor}=="04d8", ATTRS{idProduct}=="0000|0101"' in text
    assert "ftdi_sio/new_id" in text and 'GROUP="radswarm"' in text


def test_node_config_errors_name_the_field(tmp_path: Path) -> None:
    from shared.config import ConfigError

    path = tmp_path / "drone.toml"
    text = (DEPLOY / "etc/drone.toml").read_text().replace('uas = "uas1"', 'uas = "a/b"')
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"drone.toml.*\$\.uas"):
        load_node_config("fusion", path)
    tomllib.loads(text)  # the file itself is valid TOML: the error is the value


def test_install_script_is_valid_bash() -> None:
    result = subprocess.run(["bash", "-n", str(DEPLOY / "install.sh")], capture_output=True)
    assert result.returncode == 0, result.stderr
