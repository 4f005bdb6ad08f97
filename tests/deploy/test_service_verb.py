"""`radswarm service NAME --config FILE`: the config file becomes the service's config."""

from __future__ import annotations

import json
from pathlib import Path

import msgspec
import pytest

from services.cli import main
from shared.config import ConfigError, load_config
from shared.node_config import DroneConfig, GroundConfig, load_node_config, node_service

REPO = Path(__file__).resolve().parents[2]
DRONE = REPO / "deploy/etc/drone.toml"
GROUND = REPO / "deploy/etc/ground.toml"


def _service(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(["service", *args])
    out, err = capsys.readouterr()
    return code, out, err


def _printed(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    code, out, err = _service(capsys, *args, "--print")
    assert code == 0, err
    return json.loads(out)


def test_print_shows_the_validated_config_with_overrides(
    capsys: pytest.CaptureFixture[str],
) -> None:
    shown = _printed(
        capsys, "fusion", "--config", str(DRONE), "--set", "fusion.max_gap_s=0.5",
        "--set", 'fusion.args=["--datum", "47.5,8.25,488", "--log-level", "debug"]',
    )  # fmt: skip
    assert shown == {
        "service": "fusion",
        "config": {
            "uas": "uas1", "fleet": "alpha", "router": "tls/127.0.0.1:7447", "log_level": "debug",
            "nav": "udpin:0.0.0.0:14550", "store": None, "datum": [47.5, 8.25, 488.0],
            "max_gap_s": 0.5,
        },
        "environment": {"RADSWARM_PKI": "/etc/radswarm/pki", "RADSWARM_IDENTITY": "drone-uas1"},
    }  # fmt: skip


def test_bad_config_value_exits_2_naming_file_and_field(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, _, err = _service(capsys, "agent", "--config", str(DRONE), "--set", 'uas="no/slash"')
    assert code == 2
    assert "drone.toml" in err and "$.uas" in err


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ('fusion.nav="bogus"', "drone.toml: fusion.nav: connection 'bogus'"),
        ("fusion.max_gap_s=20", "drone.toml: fusion.max_gap_s: Expected `float` <= 10.0"),
        ('fusion.args=["--max-gap-s", "0"]', "[fusion] args: argument --max-gap-s: Expected"),
        ('fusion.args=["--bogus"]', "[fusion] args: unrecognized arguments: --bogus"),
    ],
)
def test_a_value_the_service_rejects_exits_2_naming_key_or_flag(
    capsys: pytest.CaptureFixture[str], override: str, message: str
) -> None:
    code, _, err = _service(capsys, "fusion", "--config", str(DRONE), "--set", override)
    assert code == 2
    assert message in err


def test_a_missing_pki_exits_2_naming_the_key(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code, _, err = _service(
        capsys, "agent", "--config", str(DRONE), "--set", f'security.pki="{tmp_path}"'
    )
    assert code == 2
    assert "drone.toml: security.pki:" in err and "no ca.pem" in err


def test_every_service_gets_a_valid_config_from_the_examples(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The shipped files give every service a config its own validation accepts."""
    monkeypatch.setenv("STATE_DIRECTORY", "/var/lib/radswarm/ground")
    for service in ("router", "sensor-czt", "sensor-clyc", "fusion", "agent"):
        assert _printed(capsys, service, "--config", str(DRONE))["service"] == service
    for service in ("ground-router", "brain", "ground-station"):
        assert _printed(capsys, service, "--config", str(GROUND))["service"] == service
    station = _printed(capsys, "ground-station", "--config", str(GROUND))["config"]
    assert station["out"] == "/var/lib/radswarm/ground/products"


def test_sensor_without_table_and_ground_station_without_out_are_errors(tmp_path: Path) -> None:
    only_czt = tmp_path / "drone.toml"
    only_czt.write_text(DRONE.read_text().replace("[sensor.clyc]\nargs = []\n", ""))
    drone = load_config(DroneConfig, only_czt)
    assert node_service("sensor-czt", drone).table == "sensor.czt"
    with pytest.raises(ConfigError, match=r"no \[sensor.clyc\] table"):
        node_service("sensor-clyc", drone)
    with pytest.raises(ConfigError, match="STATE_DIRECTORY"):
        node_service("ground-station", load_config(GroundConfig, GROUND), "")


def test_secure_by_default_every_service_gets_its_identity() -> None:
    drone = load_config(DroneConfig, DRONE)
    ground = load_config(GroundConfig, GROUND)
    router = node_service("router", drone).fields
    assert [router[k] for k in ("pki", "role", "id", "fleet")] == [
        "/etc/radswarm/pki", "drone", "uas1", "alpha"]  # fmt: skip
    ground_router = node_service("ground-router", ground).fields
    assert (ground_router["role"], ground_router["id"]) == ("ground", "gs")
    for service in ("sensor-czt", "sensor-clyc", "fusion", "agent"):
        node = node_service(service, drone)
        assert (node.pki, node.identity) == ("/etc/radswarm/pki", "drone-uas1")
    assert node_service("brain", ground).identity == "brain-brain"
    assert node_service("ground-station", ground, "/s").identity == "ground-gs"


def test_tcp_needs_an_explicit_insecure(tmp_path: Path) -> None:
    path = tmp_path / "drone.toml"
    path.write_text(DRONE.read_text().replace('connect = ["tls/', 'connect = ["tcp/'))
    with pytest.raises(ConfigError, match=r"drone.toml: router.connect: 'tcp/.*tls/ only"):
        load_node_config("agent", path)
    tcp = DRONE.read_text().replace('"tls/', '"tcp/')
    path.write_text(tcp)
    with pytest.raises(ConfigError, match=r"drone.toml: router.listen: 'tcp/.*insecure = true"):
        load_node_config("router", path)
    path.write_text(tcp.replace("insecure = false", "insecure = true"))
    config = load_node_config("router", path)
    assert "pki" not in node_service("router", config).fields
    assert all(node_service(s, config).pki is None for s in ("agent", "fusion"))
    ground = tmp_path / "ground.toml"
    ground.write_text(
        GROUND.read_text().replace('service_router = "tls/', 'service_router = "tcp/')
    )
    with pytest.raises(ConfigError, match=r"ground.toml: service_router: 'tcp/"):
        load_node_config("brain", ground)
    # with no listen given, the default follows the profile
    ground.write_text(GROUND.read_text().replace('listen = ["tls/0.0.0.0:7447"]\n', ""))
    assert load_node_config("ground-router", ground).router_listen == ["tls/0.0.0.0:7447"]


@pytest.mark.parametrize(
    ("service", "table", "argv"),
    [
        ("fusion", "fusion", ["fusion", "--uas", "uas1", "--fleet", "alpha", "--router",
                              "tcp/127.0.0.1:7447", "--nav", "udpin:0.0.0.0:14550",
                              "--max-gap-s", "0.25", "--datum", "47.5,8.25,488"]),
        ("sensor-czt", "sensor.czt", ["sensor", "czt", "--uas", "uas1", "--fleet", "alpha",
                                      "--router", "tcp/127.0.0.1:7447",
                                      "--roi", "cs137_662:661.66", "--gain", "40"]),
        ("agent", "agent", ["agent", "--uas", "uas1", "--fleet", "alpha", "--router",
                            "tcp/127.0.0.1:7447", "--autopilot", "serial:/dev/ttyAMA0,921600"]),
    ],
)  # fmt: skip
def test_flags_and_the_node_file_give_the_same_config(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, service: str, table: str, argv: list[str]
) -> None:
    """One config type, two sources: the verb's flags and drone.toml (+ its table's args)."""
    import argparse

    from services.commands import agent, fusion, sensor
    from services.commands._config import config_from_flags

    entry = {"fusion": fusion.ENTRY, "sensor-czt": sensor.CZT, "agent": agent.ENTRY}[service]
    parser = argparse.ArgumentParser()
    entry.add_arguments(parser)
    verb_argv = argv[2:] if service.startswith("sensor-") else argv[1:]
    from_flags = config_from_flags(parser, entry.config_type(), parser.parse_args(verb_argv))
    extra = {
        "fusion": '["--datum", "47.5,8.25,488"]',
        "sensor-czt": '["--roi", "cs137_662:661.66", "--gain", "40"]',
        "agent": "[]",
    }[service]
    insecure = tmp_path / "drone.toml"
    insecure.write_text(
        DRONE.read_text().replace('"tls/', '"tcp/').replace("insecure = false", "insecure = true")
    )
    shown = _printed(capsys, service, "--config", str(insecure), "--set", f"{table}.args={extra}")[
        "config"
    ]
    assert shown == json.loads(msgspec.json.encode(from_flags))


def test_ground_station_console_keys_reach_its_config(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("STATE_DIRECTORY", "/s")
    console = (
        'ground_station.http="10.0.0.5:8443"',
        'ground_station.operators="/etc/radswarm/operators.json"',
        "ground_station.staged=true",
    )
    sets = [a for override in console for a in ("--set", override)]
    shown = _printed(capsys, "ground-station", "--config", str(GROUND), *sets)["config"]
    assert shown["http"] == "10.0.0.5:8443" and shown["staged"] is True
    assert shown["operators"] == "/etc/radswarm/operators.json"
    plain = _printed(capsys, "ground-station", "--config", str(GROUND))["config"]
    assert plain["http"] is None and plain["staged"] is False and plain["operators"] is None
    code, _, err = _service(capsys, "ground-station", "--config", str(GROUND), "--set",
                            'ground_station.http="nohost:1"')  # fmt: skip
    assert code == 2 and "ground.toml: ground_station.http: host must be an IP address" in err
