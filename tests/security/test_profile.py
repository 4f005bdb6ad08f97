"""The secure profile's pure parts: the access-control document and the service identity."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import pytest

from services.cli import main as cli
from shared import pki
from shared.mesh.secure import (
    ENV_IDENTITY,
    ENV_PKI,
    access_control,
    env_identity,
    parse_identity,
    service_config_factory,
)

FLEET_IDS = [("brain", "b1"), ("drone", "u1"), ("drone", "u2"), ("ground", "g0")]


def _rules(acl: dict, cn: str) -> dict[str, dict]:
    (policy,) = [p for p in acl["policies"] if p["subjects"] == [cn]]
    by_id = {r["id"]: r for r in acl["rules"]}
    return {rid: by_id[rid] for rid in policy["rules"]}


def _writes(acl: dict, cn: str) -> list[str]:
    return _rules(acl, cn)[f"{cn}/write"]["key_exprs"]


def test_default_deny_and_tls_only_subjects() -> None:
    acl = access_control("f", FLEET_IDS, router_role="ground", router_id="g0")
    assert acl["enabled"] and acl["default_permission"] == "deny"
    assert {s["id"] for s in acl["subjects"]} == {"brain-b1", "drone-u1", "drone-u2", "ground-g0"}
    for subject in acl["subjects"]:
        assert subject["link_protocols"] == ["tls"]
        assert subject["cert_common_names"] == [subject["id"]]


def test_write_rights_per_role() -> None:
    acl = access_control("f", FLEET_IDS, router_role="ground", router_id="g0")
    assert _writes(acl, "drone-u1") == ["rs/f/uas/u1/**", "rs/f/uas/u1/**/@adv/**"]
    assert "rs/f/swarm/cmd" in _writes(acl, "brain-b1")
    assert "rs/f/mission" not in _writes(acl, "brain-b1")
    assert "rs/f/mission" in _writes(acl, "ground-g0")
    assert not any(k.startswith("rs/f/swarm") for k in _writes(acl, "ground-g0"))


def test_a_drone_router_admits_its_drone_and_trusts_the_ground_to_relay_commands() -> None:
    acl = access_control("f", FLEET_IDS, router_role="drone", router_id="u1")
    assert {s["id"] for s in acl["subjects"]} == {"drone-u1", "ground-g0"}
    assert "rs/f/swarm/cmd" in _writes(acl, "ground-g0")


def test_refusals() -> None:
    with pytest.raises(pki.PkiError, match="drone or ground router"):
        access_control("f", FLEET_IDS, router_role="brain", router_id="b1")
    with pytest.raises(pki.PkiError, match="no identity"):
        access_control("f", [("drone", "u2")], router_role="drone", router_id="u1")
    with pytest.raises(pki.PkiError, match="ROLE-ID"):
        parse_identity("u1")
    assert parse_identity("ground-gs-1") == ("ground", "gs-1")


def test_the_environment_selects_the_identity(tmp_path: Path) -> None:
    assert env_identity({}) is None
    assert env_identity({ENV_PKI: str(tmp_path)}, uas="u1") == (tmp_path, "drone", "u1")
    assert env_identity({ENV_PKI: "d", ENV_IDENTITY: "brain-b1"}) == (Path("d"), "brain", "b1")
    with pytest.raises(pki.PkiError, match="--identity"):
        env_identity({ENV_PKI: "d"})
    with pytest.raises(pki.PkiError, match="--pki"):
        env_identity({ENV_IDENTITY: "brain-b1"})


def test_a_service_fails_fast_on_a_missing_certificate(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pki.init_ca(tmp_path, "f", now=dt.datetime.now(dt.UTC))
    monkeypatch.setenv(ENV_PKI, str(tmp_path))
    monkeypatch.setenv(ENV_IDENTITY, "brain-b1")
    with pytest.raises(pki.PkiError, match=r"brain-b1\.pem not found"):
        service_config_factory("tls/127.0.0.1:7447")
    pki.issue(tmp_path, "brain", "b1", now=dt.datetime.now(dt.UTC))
    with pytest.raises(pki.PkiError, match="tls/ endpoints only"):
        service_config_factory("tcp/127.0.0.1:7447")
    assert service_config_factory("tls/127.0.0.1:7447")() is not None


def test_router_verb_flag_errors(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    for argv, message in [
        (["--role", "ground"], "argument --role: only in the secure profile, which needs pki"),
        (["--pki", str(tmp_path), "--role", "ground", "--fleet", "f"], "argument --pki: the "
         "secure profile needs id as well"),
    ]:  # fmt: skip
        with pytest.raises(SystemExit) as exit_info:
            cli(["router", *argv])
        assert exit_info.value.code == 2
        assert message in capsys.readouterr().err
    args = ["router", "--pki", str(tmp_path), "--role", "ground", "--id", "g0", "--fleet", "f"]
    assert cli(args) == 2
    assert "ca.pem not found" in capsys.readouterr().err


def test_the_demo_pki_has_every_identity_of_the_run(tmp_path: Path) -> None:
    from services.fleet.secure_demo import DemoPki

    demo = DemoPki.create(tmp_path, "demo", ["uas0", "uas1"])
    now = dt.datetime.now(dt.UTC)
    ids = pki.fleet_identities(demo.pki_dir, now=now)
    assert ("drone", "uas1") in ids and ("brain", "brain") in ids and ("ground", "gs") in ids
    acl = access_control("demo", ids, router_role="ground", router_id="g0")
    assert {"drone-uas0", "view-live", "brain-brain"} <= {s["id"] for s in acl["subjects"]}
    demo.check_drone("uas1")
    with pytest.raises(RuntimeError, match="no certificate for drone 'uas2'"):
        demo.check_drone("uas2")
    assert demo.service_args("drone", "uas0")[-1] == "drone-uas0"
    assert demo.router_args("ground", "g0")[-4:] == ["--id", "g0", "--fleet", "demo"]
