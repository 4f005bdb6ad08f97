"""`radswarm service NAME --config FILE`: the config file becomes the ordinary verb's flags."""

from __future__ import annotations

import shlex
from pathlib import Path

import pytest

from services.cli import build_parser, main
from shared.config import ConfigError, load_config
from shared.node_config import DroneConfig, GroundConfig, service_argv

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
        "--router", "tcp/127.0.0.1:7447", "--nav", "udpin:0.0.0.0:14550", "--max-gap-s", "0.5",
    ]  # fmt: skip


def test_bad_config_value_exits_2_naming_file_and_field(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, _, err = _service(capsys, "agent", "--config", str(DRONE), "--set", 'uas="no/slash"')
    assert code == 2
    assert "drone.toml" in err and "$.uas" in err


def test_a_value_the_verb_rejects_exits_2_naming_the_flag(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, _, err = _service(capsys, "fusion", "--config", str(DRONE), "--set", 'fusion.nav="bogus"')
    assert code == 2
    assert "argument --nav" in err and "were rejected" in err


def test_every_argv_parses_with_the_real_verbs() -> None:
    """What the file produces is accepted by the verbs' own argparse (types included)."""
    parser = build_parser()
    drone = load_config(DroneConfig, DRONE)
    ground = load_config(GroundConfig, GROUND)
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
