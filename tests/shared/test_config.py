"""Config files: unknown fields are errors naming file and field; overrides win."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest

from shared.config import ConfigError, load_config


class Mesh(msgspec.Struct, forbid_unknown_fields=True):
    router: str = "tcp/127.0.0.1:7447"
    lease_ms: int = 1000


class Service(msgspec.Struct, forbid_unknown_fields=True):
    uas: str
    mesh: Mesh = msgspec.field(default_factory=Mesh)
    radius_m: float = 2.0


def test_file_then_overrides(tmp_path: Path) -> None:
    path = tmp_path / "svc.toml"
    path.write_text('uas = "u1"\n[mesh]\nlease_ms = 500\n')
    config = load_config(Service, path, ["mesh.router=tcp/10.1.1.1:7447", "radius_m=2.5"])
    assert config == Service(uas="u1", mesh=Mesh("tcp/10.1.1.1:7447", 500), radius_m=2.5)


def test_unknown_field_names_file_and_field(tmp_path: Path) -> None:
    path = tmp_path / "svc.toml"
    path.write_text('uas = "u1"\n[mesh]\nlease = 5\n')
    with pytest.raises(ConfigError, match=r"svc.toml: .*unknown field `lease`.*\$\.mesh"):
        load_config(Service, path)


def test_wrong_type_and_bad_toml(tmp_path: Path) -> None:
    path = tmp_path / "svc.toml"
    path.write_text('uas = "u1"\nradius_m = "wide"\n')
    with pytest.raises(ConfigError, match=r"\$\.radius_m"):
        load_config(Service, path)
    path.write_text("uas = \n")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_config(Service, path)
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(Service, tmp_path / "missing.toml")


def test_bad_override_syntax() -> None:
    with pytest.raises(ConfigError, match=r"dotted\.key=VALUE"):
        load_config(Service, None, ["uas"])
    with pytest.raises(ConfigError, match="not a table"):
        load_config(Service, None, ["uas=u1", "uas.x=1"])
