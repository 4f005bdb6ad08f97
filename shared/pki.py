"""The fleet PKI: one certificate authority per fleet, one certificate per mesh identity.

Zenoh's TLS transport authenticates both ends of every link against the fleet CA (mutual TLS),
and the routers' access control matches a link's *certificate common name*. So the common name
is the identity: `{role}-{id}` with role `drone`, `brain`, `ground` or `view` (the
access-control rules in `shared.mesh.secure` are written per role and id). Layout of a PKI
directory:

    ca.pem, ca.key                   the fleet CA (the key stays on the operator's machine)
    {role}-{id}.pem, {role}-{id}.key one identity (the key goes only to the machine it names)

Keys are EC P-256 (small, fast handshakes on a flight computer; supported by rustls, which
Zenoh uses), PKCS#8 PEM, written 0600 and atomically (a crash never leaves half a key), and an
existing file is never overwritten without `force`. Leaf certificates carry serverAuth and
clientAuth (a router is a TLS server to its clients and a TLS client to its upstream router) and
the SANs `127.0.0.1` and `localhost`, which the on-drone loopback links and the tests verify.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
import stat
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal, get_args

from shared.ids import InvalidIdError, validate_id

Role = Literal["drone", "brain", "ground", "view"]
"""`view` is read-only (dashboards, `radswarm ls`/`tap`, the demo's live view): it may read the
fleet's keys at the ground router, write nothing and sign nothing (`shared.signing`)."""
ROLES: Final[tuple[str, ...]] = get_args(Role)
CA_CERT: Final = "ca.pem"
CA_KEY: Final = "ca.key"
CA_VALID_DAYS: Final = 3650
LEAF_VALID_DAYS: Final = 365
_SAN_DNS: Final = ("localhost",)
_SAN_IP: Final = ("127.0.0.1",)
_KEY_FORBIDDEN: Final = 0o037
"""A key may be read by its group (0640: the deployed units read it through the dedicated
`radswarm` group, systemd's DynamicUser owns no file), never written by it, nothing for others."""


class PkiError(ValueError):
    """A PKI directory, file or request that cannot be used; the message says what and where."""


def common_name(role: str, identity: str) -> str:
    """The certificate common name of an identity, `{role}-{id}` (what the ACL matches)."""
    if role not in ROLES:
        raise PkiError(f"role {role!r} is not one of {', '.join(ROLES)}")
    try:
        validate_id(identity, f"{role} id")
    except InvalidIdError as error:
        raise PkiError(str(error)) from error
    return f"{role}-{identity}"


@dataclass(frozen=True, slots=True)
class Identity:
    """One identity's files in a PKI directory (paths only; see `load_identity`)."""

    pki_dir: Path
    role: Role
    id: str

    @property
    def common_name(self) -> str:
        return common_name(self.role, self.id)

    @property
    def ca_path(self) -> Path:
        return self.pki_dir / CA_CERT

    @property
    def cert_path(self) -> Path:
        return self.pki_dir / f"{self.common_name}.pem"

    @property
    def key_path(self) -> Path:
        return self.pki_dir / f"{self.common_name}.key"


# --- writing ---------------------------------------------------------------------------------


def _write_private(path: Path, data: bytes, *, force: bool, mode: int) -> None:
    """Write `data` to `path` atomically with permissions `mode` (temp file + rename)."""
    if path.exists() and not force:
        raise PkiError(f"{path} exists; use --force to overwrite it")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, mode)
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _key_pem(key: object) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return key.private_bytes(  # type: ignore[attr-defined]
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )


def _cert_pem(cert: object) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return cert.public_bytes(serialization.Encoding.PEM)  # type: ignore[attr-defined]


def _prepare_dir(pki_dir: Path) -> None:
    if pki_dir.exists() and not pki_dir.is_dir():
        raise PkiError(f"{pki_dir} is not a directory")
    pki_dir.mkdir(parents=True, exist_ok=True, mode=0o700)


def init_ca(
    pki_dir: str | Path,
    fleet: str,
    *,
    now: dt.datetime,
    valid_days: int = CA_VALID_DAYS,
    force: bool = False,
) -> Path:
    """Create the fleet CA in `pki_dir` (`ca.pem`, `ca.key`); returns the certificate path.

    The CA is `basicConstraints CA:true, pathlen 0` (it signs leaves only), keyCertSign+cRLSign.
    """
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    try:
        validate_id(fleet, "fleet id")
    except InvalidIdError as error:
        raise PkiError(str(error)) from error
    if valid_days < 1:
        raise PkiError(f"CA validity must be at least 1 day, got {valid_days}")
    root = Path(pki_dir)
    _prepare_dir(root)
    for name in (CA_CERT, CA_KEY):
        if (root / name).exists() and not force:
            raise PkiError(f"{root / name} exists; use --force to replace the fleet CA")
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, f"radswarm fleet {fleet}"),
            x509.NameAttribute(NameOID.COMMON_NAME, f"radswarm-{fleet}-ca"),
        ]
    )
    public = key.public_key()
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(public)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=valid_days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(public), critical=False)
        .sign(key, hashes.SHA256())
    )
    _write_private(root / CA_KEY, _key_pem(key), force=force, mode=0o600)
    _write_private(root / CA_CERT, _cert_pem(cert), force=force, mode=0o644)
    return root / CA_CERT


def _load_ca(root: Path) -> tuple[object, object]:
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization

    cert_path, key_path = root / CA_CERT, root / CA_KEY
    for path in (cert_path, key_path):
        if not path.is_file():
            raise PkiError(f"{path} not found: run `radswarm pki init {root} --fleet F` first")
    try:
        cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
        key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
    except (ValueError, TypeError) as error:
        raise PkiError(f"{root}: the fleet CA cannot be read: {error}") from error
    return cert, key


def issue(
    pki_dir: str | Path,
    role: str,
    identity: str,
    *,
    now: dt.datetime,
    valid_days: int = LEAF_VALID_DAYS,
    extra_sans: tuple[str, ...] = (),
    force: bool = False,
) -> Identity:
    """Issue `{role}-{id}.pem/.key` signed by the fleet CA in `pki_dir`.

    `extra_sans` (DNS names or IP addresses) are for a router that clients reach by a name
    other than loopback: Zenoh's TLS client checks the router's name against them.
    """
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    cn = common_name(role, identity)
    sans = _subject_alt_names(extra_sans)
    if valid_days < 1:
        raise PkiError(f"certificate validity must be at least 1 day, got {valid_days}")
    root = Path(pki_dir)
    ca_cert, ca_key = _load_ca(root)
    result = Identity(root, role, identity)  # type: ignore[arg-type]
    for path in (result.cert_path, result.key_path):
        if path.exists() and not force:
            raise PkiError(f"{path} exists; use --force to re-issue {cn}")
    key = ec.generate_private_key(ec.SECP256R1())
    public = key.public_key()
    ca_ski = ca_cert.extensions.get_extension_for_class(  # type: ignore[attr-defined]
        x509.SubjectKeyIdentifier
    ).value
    cert = (
        x509.CertificateBuilder()
        .subject_name(
            x509.Name(
                [
                    *ca_cert.subject.get_attributes_for_oid(  # type: ignore[attr-defined]
                        NameOID.ORGANIZATION_NAME
                    ),
                    x509.NameAttribute(NameOID.COMMON_NAME, cn),
                ]
            )
        )
        .issuer_name(ca_cert.subject)  # type: ignore[attr-defined]
        .public_key(public)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=valid_days))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=True,
                key_cert_sign=False,
                crl_sign=False,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
            ),
            critical=False,
        )
        .add_extension(
            x509.SubjectAlternativeName(sans),
            critical=False,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(public), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_subject_key_identifier(ca_ski), critical=False
        )
        .sign(ca_key, hashes.SHA256())  # type: ignore[arg-type]
    )
    _write_private(result.key_path, _key_pem(key), force=force, mode=0o600)
    _write_private(result.cert_path, _cert_pem(cert), force=force, mode=0o644)
    return result


def _subject_alt_names(extra: tuple[str, ...]) -> list[object]:
    """Loopback names plus `extra`, each an IP address or a DNS name (validated)."""
    import re

    from cryptography import x509

    names: list[object] = []
    for host in (*_SAN_DNS, *_SAN_IP, *extra):
        try:
            name: object = x509.IPAddress(ipaddress.ip_address(host))
        except ValueError:
            if not re.fullmatch(
                r"(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]*[A-Za-z0-9])?"
                r"(\.[A-Za-z0-9]([A-Za-z0-9-]*[A-Za-z0-9])?)*",
                host,
            ):
                raise PkiError(f"--san {host!r} is neither an IP address nor a DNS name") from None
            name = x509.DNSName(host)
        if name not in names:
            names.append(name)
    return names


# --- reading ---------------------------------------------------------------------------------


def _verify_leaf(path: Path, ca_cert: object, now: dt.datetime) -> object:
    """Load a leaf certificate and check it was signed by the CA and is valid at `now`."""
    from cryptography import x509
    from cryptography.exceptions import InvalidSignature

    try:
        cert = x509.load_pem_x509_certificate(path.read_bytes())
    except ValueError as error:
        raise PkiError(f"{path}: not a PEM certificate: {error}") from error
    try:
        cert.verify_directly_issued_by(ca_cert)  # type: ignore[arg-type]
    except (InvalidSignature, ValueError, TypeError) as error:
        raise PkiError(
            f"{path}: not issued by this fleet's CA ({error or 'bad signature'})"
        ) from error
    if not cert.not_valid_before_utc <= now <= cert.not_valid_after_utc:
        raise PkiError(
            f"{path}: not valid now (valid {cert.not_valid_before_utc:%Y-%m-%d} to "
            f"{cert.not_valid_after_utc:%Y-%m-%d})"
        )
    return cert


def _read_ca_cert(root: Path) -> object:
    from cryptography import x509

    path = root / CA_CERT
    if not path.is_file():
        raise PkiError(f"{path} not found (is {root} a radswarm PKI directory?)")
    try:
        return x509.load_pem_x509_certificate(path.read_bytes())
    except ValueError as error:
        raise PkiError(f"{path}: not a PEM certificate: {error}") from error


def load_identity(pki_dir: str | Path, role: str, identity: str, *, now: dt.datetime) -> Identity:
    """The identity's files, checked before Zenoh sees them (whose errors are less clear):
    the CA, certificate and key exist; the certificate names `{role}-{id}`, comes from the CA
    and is valid now; the key is readable by no one but its owner and group."""
    from cryptography.x509.oid import NameOID

    cn = common_name(role, identity)
    root = Path(pki_dir)
    ca_cert = _read_ca_cert(root)
    result = Identity(root, role, identity)  # type: ignore[arg-type]
    for path in (result.cert_path, result.key_path):
        if not path.is_file():
            raise PkiError(
                f"{path} not found: run `radswarm pki issue {root} --role {role} --id {identity}`"
            )
    cert = _verify_leaf(result.cert_path, ca_cert, now)
    names = [a.value for a in cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)]  # type: ignore[attr-defined]
    if names != [cn]:
        raise PkiError(f"{result.cert_path}: common name {names} is not [{cn!r}]")
    mode = stat.S_IMODE(result.key_path.stat().st_mode)
    if mode & _KEY_FORBIDDEN:
        raise PkiError(
            f"{result.key_path}: permissions {mode:04o} expose the key (chmod 600, or 640 with "
            "a group of its own, e.g. root:radswarm for the systemd units)"
        )
    return result


def fleet_identities(pki_dir: str | Path, *, now: dt.datetime) -> list[tuple[Role, str]]:
    """Every identity whose certificate is in `pki_dir` (signed by its CA, valid now), sorted.

    This is the router's list of who may do what: a certificate removed from the router's
    directory loses every permission at the router's next start (see docs/security.md).
    """
    return [(role, ident) for role, ident, _ in fleet_certificates(pki_dir, now=now)]


def fleet_certificates(pki_dir: str | Path, *, now: dt.datetime) -> list[tuple[Role, str, Any]]:
    """(role, id, certificate) of every identity in `pki_dir`, each checked as in
    `fleet_identities`: the routers' rights and the signature checks (`shared.signing`) come
    from the same certificates, so removing one revokes both."""
    from cryptography.x509.oid import NameOID

    root = Path(pki_dir)
    ca_cert = _read_ca_cert(root)
    found: list[tuple[Role, str, Any]] = []
    for path in sorted(root.glob("*.pem")):
        if path.name == CA_CERT:
            continue
        role, sep, ident = path.stem.partition("-")
        if not sep or role not in ROLES:
            continue
        cert = _verify_leaf(path, ca_cert, now)
        names = [a.value for a in cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)]  # type: ignore[attr-defined]
        if names != [common_name(role, ident)]:
            raise PkiError(f"{path}: common name {names} does not match the file name")
        found.append((role, ident, cert))  # type: ignore[arg-type]
    return found
