"""`radswarm service NAME --config FILE`: the config file becomes the ordinary verb's flags."""

from __future__ import annotations

import datetime as dt
import shlex
from pathlib import Path

import pytest

from services.cli import build_parser, main
from shared import pki
from shared.config import ConfigError, load_config
from shared.node_config import DroneConfig, GroundConfig, load_node_config, service_argv

REPO = Path(__file__).resolve().parents[2]
DRONE = REPO / "deploy/etc/drone.toml"
GROUND = REPO / "deploy/etc/ground.toml"


def _service(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(["service", *args])
    out, err = capsys.readouterr()
    return code, out, err


def test_print_shows_the_verb_with_overrides(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _service(
        capsys, "fusion", "--config", str(DRONE), "--set", "fusion.max_gap_s=0.5", "--print"
    )
    assert code == 0, err
    assert shlex.split(out) == [
        "radswarm", "fusion", "--uas", "uas1", "--fleet", "alpha",
        "--router", "tls/127.0.0.1:7447", "--pki", "/etc/radswarm/pki", "--identity", "drone-uas1",
        "--nav", "udpin:0.0.0.0:14550", "--max-gap-s", "0.5",
    ]  # fmt: skip


def test_bad_config_value_exits_2_naming_file_and_field(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, _, err = _service(capsys, "agent", "--config", str(DRONE), "--set", 'uas="no/slash"')
    assert code == 2
    assert "drone.toml" in err and "$.uas" in err


def test_a_value_the_verb_rejects_exits_2_naming_the_flag(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    pki.init_ca(tmp_path, "alpha", now=dt.datetime.now(dt.UTC))  # so that --pki is accepted
    code, _, err = _service(
        capsys, "fusion", "--config", str(DRONE), "--set", 'fusion.nav="bogus"',
        "--set", f'security.pki="{tmp_path}"',
    )  # fmt: skip
    assert code == 2
    assert "argument --nav" in err and "were rejected" in err


def test_every_argv_parses_with_the_real_verbs(tmp_path: Path) -> None:
    """What the file produces is accepted by the verbs' own argparse (types included)."""
    pki.init_ca(tmp_path, "alpha", now=dt.datetime.now(dt.UTC))  # --pki needs a ca.pem
    parser = build_parser()
    where = (f'security.pki="{tmp_path}"',)
    drone = load_config(DroneConfig, DRONE, where)
    ground = load_config(GroundConfig, GROUND, where)
    for service in ("router", "sensor-czt", "sensor-clyc", "fusion", "agent"):
        args = parser.parse_args(service_argv(service, drone))
        assert callable(args.handler)
    for service in ("ground-router", "brain", "ground-station"):
        args = parser.parse_args(service_argv(service, ground, "/var/lib/radswarm/ground"))
        assert callable(args.handler)
    assert parser.parse_args(service_argv("ground-station", ground, "/s")).out == Path(
        "/s/products"
    )


def test_sensor_without_table_and_ground_station_without_out_are_errors(tmp_path: Path) -> None:
    only_czt = tmp_path / "drone.toml"
    only_czt.write_text(DRONE.read_text().replace("[sensor.clyc]\nargs = []\n", ""))
    drone = load_config(DroneConfig, only_czt)
    assert service_argv("sensor-czt", drone)[:2] == ["sensor", "czt"]
    with pytest.raises(ConfigError, match=r"no \[sensor.clyc\] table"):
        service_argv("sensor-clyc", drone)
    with pytest.raises(ConfigError, match="STATE_DIRECTORY"):
        service_argv("ground-station", load_config(GroundConfig, GROUND), "")


def test_secure_by_default_every_service_gets_its_identity() -> None:
    drone = load_config(DroneConfig, DRONE)
    ground = load_config(GroundConfig, GROUND)

    def flags(argv: list[str], *wanted: str) -> list[str]:
        return [argv[argv.index(flag) + 1] for flag in wanted]

    router = service_argv("router", drone)
    assert flags(router, "--pki", "--role", "--id", "--fleet") == [
        "/etc/radswarm/pki", "drone", "uas1", "alpha"]  # fmt: skip
    assert flags(service_argv("ground-router", ground), "--role", "--id") == ["ground", "gs"]
    for service in ("sensor-czt", "sensor-clyc", "fusion", "agent"):
        assert flags(service_argv(service, drone), "--identity") == ["drone-uas1"]
    assert flags(service_argv("brain", ground), "--identity") == ["brain-brain"]
    assert flags(service_argv("ground-station", ground, "/s"), "--identity") == ["ground-gs"]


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
    assert not any("--pki" in service_argv(s, config) for s in ("router", "agent", "fusion"))
    ground = tmp_path / "ground.toml"
    ground.write_text(
        GROUND.read_text().replace('service_router = "tls/', 'service_router = "tcp/')
    )
    with pytest.raises(ConfigError, match=r"ground.toml: service_router: 'tcp/"):
        load_node_config("brain", ground)
    # with no listen given, the default follows the profile
    ground.write_text(GROUND.read_text().replace('listen = ["tls/0.0.0.0:7447"]\n', ""))
    assert load_node_config("ground-router", ground).router_listen == ["tls/0.0.0.0:7447"]


def test_ground_station_console_keys_become_flags(tmp_path: Path) -> None:
    pki.init_ca(tmp_path, "alpha", now=dt.datetime.now(dt.UTC))
    where = (
        f'security.pki="{tmp_path}"',
        'ground_station.http="10.0.0.5:8443"',
        'ground_station.operators="/etc/radswarm/operators.json"',
        "ground_station.staged=true",
    )
    args = build_parser().parse_args(
        service_argv("ground-station", load_config(GroundConfig, GROUND, where), "/s")
    )
    assert args.http == ("10.0.0.5", 8443) and args.staged
    assert args.operators == Path("/etc/radswarm/operators.json")
    plain = build_parser().parse_args(
        service_argv("ground-station", load_config(GroundConfig, GROUND, where[:1]), "/s")
    )
    assert plain.http is None and not plain.staged and plain.operators is None
