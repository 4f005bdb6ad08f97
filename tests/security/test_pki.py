"""The fleet PKI: files, permissions, certificate contents, refusals and clear errors."""

from __future__ import annotations

import datetime as dt
import stat
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from services.cli import main as cli
from shared import pki

NOW = dt.datetime(2026, 6, 1, tzinfo=dt.UTC)


def _cert(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def test_init_and_issue_write_the_files_the_issue_names(tmp_path: Path) -> None:
    pki.init_ca(tmp_path, "f1", now=NOW)
    ident = pki.issue(tmp_path, "drone", "u1", now=NOW)
    assert (
        ident.cert_path == tmp_path / "drone-u1.pem" and ident.key_path == tmp_path / "drone-u1.key"
    )
    for key in (tmp_path / "ca.key", ident.key_path):
        assert stat.S_IMODE(key.stat().st_mode) == 0o600
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temp files

    ca = _cert(tmp_path / "ca.pem")
    constraints = ca.extensions.get_extension_for_class(x509.BasicConstraints)
    assert constraints.critical and constraints.value.ca
    assert isinstance(ca.public_key(), ec.EllipticCurvePublicKey)
    assert ca.public_key().curve.name == "secp256r1"

    leaf = _cert(ident.cert_path)
    leaf.verify_directly_issued_by(ca)
    assert leaf.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == "drone-u1"
    assert not leaf.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    usages = leaf.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert set(usages) == {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH}
    sans = leaf.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert sans.get_values_for_type(x509.DNSName) == ["localhost"]
    assert [str(a) for a in sans.get_values_for_type(x509.IPAddress)] == ["127.0.0.1"]
    assert leaf.not_valid_after_utc - NOW == dt.timedelta(days=pki.LEAF_VALID_DAYS)


def test_extra_sans_for_a_router_reached_by_name(tmp_path: Path) -> None:
    pki.init_ca(tmp_path, "f1", now=NOW)
    ident = pki.issue(tmp_path, "ground", "g0", now=NOW, extra_sans=("10.0.0.1", "ground.local"))
    sans = _cert(ident.cert_path).extensions.get_extension_for_class(x509.SubjectAlternativeName)
    assert sans.value.get_values_for_type(x509.DNSName) == ["localhost", "ground.local"]
    with pytest.raises(pki.PkiError, match="neither an IP address nor a DNS name"):
        pki.issue(tmp_path, "ground", "g1", now=NOW, extra_sans=("bad name",))


def test_nothing_is_overwritten_without_force(tmp_path: Path) -> None:
    pki.init_ca(tmp_path, "f1", now=NOW)
    first = pki.issue(tmp_path, "brain", "b1", now=NOW)
    before = first.key_path.read_bytes()
    with pytest.raises(pki.PkiError, match="exists; use --force"):
        pki.issue(tmp_path, "brain", "b1", now=NOW)
    with pytest.raises(pki.PkiError, match="exists; use --force"):
        pki.init_ca(tmp_path, "f1", now=NOW)
    assert first.key_path.read_bytes() == before
    pki.issue(tmp_path, "brain", "b1", now=NOW, force=True)
    assert first.key_path.read_bytes() != before


@pytest.mark.parametrize(
    ("role", "ident", "match"),
    [("pilot", "x", "not one of"), ("drone", "u/1", "not allowed"), ("drone", "", "empty")],
)
def test_bad_roles_and_ids_are_refused(tmp_path: Path, role: str, ident: str, match: str) -> None:
    pki.init_ca(tmp_path, "f1", now=NOW)
    with pytest.raises(pki.PkiError, match=match):
        pki.issue(tmp_path, role, ident, now=NOW)


def test_issue_without_a_ca_says_what_to_run(tmp_path: Path) -> None:
    with pytest.raises(pki.PkiError, match="radswarm pki init"):
        pki.issue(tmp_path, "drone", "u1", now=NOW)


def test_load_identity_checks_before_zenoh_does(tmp_path: Path) -> None:
    pki.init_ca(tmp_path, "f1", now=NOW)
    ident = pki.issue(tmp_path, "drone", "u1", now=NOW, valid_days=30)
    assert pki.load_identity(tmp_path, "drone", "u1", now=NOW) == ident
    with pytest.raises(pki.PkiError, match="radswarm pki issue"):
        pki.load_identity(tmp_path, "drone", "u2", now=NOW)
    with pytest.raises(pki.PkiError, match="not valid now"):
        pki.load_identity(tmp_path, "drone", "u1", now=NOW + dt.timedelta(days=31))
    for exposed in (0o644, 0o604, 0o660, 0o650):  # others read, group write or execute
        ident.key_path.chmod(exposed)
        with pytest.raises(pki.PkiError, match="expose the key"):
            pki.load_identity(tmp_path, "drone", "u1", now=NOW)
    ident.key_path.chmod(0o640)  # root:radswarm under systemd (docs/deploy.md)
    assert pki.load_identity(tmp_path, "drone", "u1", now=NOW) == ident
    ident.key_path.chmod(0o600)
    # a certificate renamed to pose as another identity
    (tmp_path / "drone-u9.pem").write_bytes(ident.cert_path.read_bytes())
    (tmp_path / "drone-u9.key").write_bytes(ident.key_path.read_bytes())
    (tmp_path / "drone-u9.key").chmod(0o600)
    with pytest.raises(pki.PkiError, match="common name"):
        pki.load_identity(tmp_path, "drone", "u9", now=NOW)


def test_a_certificate_of_another_ca_is_refused(tmp_path: Path) -> None:
    ours, theirs = tmp_path / "ours", tmp_path / "theirs"
    pki.init_ca(ours, "f1", now=NOW)
    pki.init_ca(theirs, "f1", now=NOW)
    pki.issue(ours, "ground", "g0", now=NOW)
    foreign = pki.issue(theirs, "drone", "u1", now=NOW)
    (ours / "drone-u1.pem").write_bytes(foreign.cert_path.read_bytes())
    with pytest.raises(pki.PkiError, match="not issued by this fleet's CA"):
        pki.fleet_identities(ours, now=NOW)


def test_fleet_identities_lists_the_certificates(tmp_path: Path) -> None:
    pki.init_ca(tmp_path, "f1", now=NOW)
    for role, ident in [("drone", "u2"), ("ground", "g0"), ("brain", "b1"), ("drone", "u1")]:
        pki.issue(tmp_path, role, ident, now=NOW)
    (tmp_path / "notes.pem").write_text("not an identity")  # ignored: not ROLE-ID
    assert pki.fleet_identities(tmp_path, now=NOW) == [
        ("brain", "b1"),
        ("drone", "u1"),
        ("drone", "u2"),
        ("ground", "g0"),
    ]


def test_the_cli_verbs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = str(tmp_path / "pki")
    assert cli(["pki", "init", d, "--fleet", "f1"]) == 0
    assert cli(["pki", "init", d, "--fleet", "f1"]) == 2
    assert "use --force" in capsys.readouterr().err
    assert cli(["pki", "issue", d, "--role", "drone", "--id", "u1"]) == 0
    assert "drone-u1" in capsys.readouterr().out
    assert cli(["pki", "issue", d, "--role", "drone", "--id", "u1"]) == 2
    assert cli(["pki", "issue", d, "--role", "drone", "--id", "u1", "--force"]) == 0
    assert cli(["pki", "issue", str(tmp_path / "none"), "--role", "brain", "--id", "b"]) == 2
    assert "radswarm pki init" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli(["pki", "issue", d, "--role", "pilot", "--id", "x"])
