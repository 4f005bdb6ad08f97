"""End-to-end authenticity of commands and missions: the issuer signs, every receiver verifies.

Mutual TLS and the routers' access control protect each *link*; a router still sees, and could
alter or forge, everything it relays. So the messages that move drones carry their own
signature, as MAVLink 2 signing does on a radio link: the swarm brain signs each
`SwarmCommand`, the ground station each `Mission`, with the fleet key of its certificate
(ECDSA P-256 with SHA-256: the keys `shared.pki` already issues, so there is no second key to
distribute). An agent accepts a command only if

- it is signed (`signer`, `sig`), by an identity whose certificate it holds in its PKI
  directory (issued by the fleet CA and valid now; the same certificates the routers' access
  control is built from, so removing one revokes both),
- that identity's role may issue the message (`ISSUERS`: brain → `swarm_cmd`, ground →
  `mission`; a `view` identity signs nothing), the message names its signer where it names an
  issuer (`brain_id` of a command is the signer's id),
- and the signature verifies over the message's canonical bytes.

The canonical bytes are the MessagePack map *as it arrived*, without its `sig` entry,
re-encoded (msgspec writes maps in order, integers in their shortest form and every float as
float64, so the issuer and the receivers compute the same bytes). They are taken from the
received payload, not from a re-encoding of the decoded struct: fields a newer issuer added
(which an older receiver ignores) stay covered by the signature. `schema` is in the map, so a
signature on one message type never verifies another; `signer` is too, so a signature cannot
be re-attributed.

Replay and ordering are not this module's job (a signed message can be recorded and sent
again): the agent's `SetpointPlanner` gates `seq` and `t_ns` of commands that passed here.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, TypeVar

import msgspec

from shared.mesh.codec import encode
from shared.messages import Message, Mission, SwarmCommand, schema_name
from shared.pki import PkiError, fleet_certificates, load_identity

if TYPE_CHECKING:
    from cryptography.hazmat.primitives.asymmetric import ec

M = TypeVar("M", SwarmCommand, Mission)

ISSUERS: Final[Mapping[str, tuple[str, ...]]] = {
    schema_name(SwarmCommand): ("brain",),
    schema_name(Mission): ("ground",),
}
"""Which certificate roles may issue each signed message type."""
_NAMED_ISSUER: Final[Mapping[str, str]] = {schema_name(SwarmCommand): "brain_id"}
"""The field in which a message names its issuer's id: it must be the signer's id."""
REASONS: Final = (
    "unsigned",
    "unknown_signer",
    "not_allowed",
    "expired",
    "signer_mismatch",
    "bad_signature",
)
"""Why `verify` refuses a message (the receivers count each as `rejected_{reason}`)."""
_COORDINATE_BYTES: Final = 32
_CANONICAL_ENCODER: Final = msgspec.msgpack.Encoder()


def _ecdsa() -> Any:
    """ECDSA with SHA-256. `cryptography` is imported when a key is used, not with this module:
    on the insecure mesh no service pays its import (~0.1 s on a loaded flight computer)."""
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.ECDSA(hashes.SHA256())


def canonical(payload: bytes) -> bytes:
    """The bytes a signature covers: the message's MessagePack map without its `sig`."""
    data = msgspec.msgpack.decode(payload)
    if not isinstance(data, dict):
        raise ValueError("a signed message is a MessagePack map")
    data.pop("sig", None)
    return _CANONICAL_ENCODER.encode(data)


@dataclass(frozen=True)
class SigningKey:
    """An issuer's private key and the common name it signs as (`brain-b`, `ground-gs`)."""

    common_name: str
    private_key: ec.EllipticCurvePrivateKey

    @classmethod
    def load(cls, pki_dir: str | Path, role: str, ident: str, *, now: dt.datetime) -> SigningKey:
        """The key of identity `{role}-{ident}`, checked as the mesh checks it (`load_identity`:
        certificate from the fleet CA, valid now, key not readable by others)."""
        from cryptography.hazmat.primitives import serialization
        from cryptography.hazmat.primitives.asymmetric import ec

        identity = load_identity(pki_dir, role, ident, now=now)
        try:
            key = serialization.load_pem_private_key(identity.key_path.read_bytes(), None)
        except (ValueError, TypeError) as error:
            raise PkiError(f"{identity.key_path}: not a PEM private key: {error}") from error
        if not isinstance(key, ec.EllipticCurvePrivateKey) or key.curve.name != "secp256r1":
            raise PkiError(f"{identity.key_path}: not an EC P-256 key")
        return cls(identity.common_name, key)


def sign(message: M, key: SigningKey) -> M:
    """`message` with `signer` set to the key's common name and `sig` over its canonical bytes."""
    from cryptography.hazmat.primitives.asymmetric.utils import decode_dss_signature

    unsigned = msgspec.structs.replace(message, signer=key.common_name, sig=b"")
    der = key.private_key.sign(canonical(encode(unsigned)), _ecdsa())
    r, s = decode_dss_signature(der)
    raw = r.to_bytes(_COORDINATE_BYTES, "big") + s.to_bytes(_COORDINATE_BYTES, "big")
    return msgspec.structs.replace(unsigned, sig=raw)


@dataclass(frozen=True)
class TrustedIssuer:
    """One certificate a receiver trusts: its role and id, public key and validity (ns)."""

    role: str
    ident: str
    public_key: ec.EllipticCurvePublicKey
    not_before_ns: int
    not_after_ns: int


class TrustStore:
    """The certificates a receiver verifies signatures against, by common name.

    Loaded once (at the service's start, like the routers' access control): verifying is then
    pure, with no file access per message.
    """

    def __init__(self, issuers: Mapping[str, TrustedIssuer]) -> None:
        from cryptography.exceptions import InvalidSignature
        from cryptography.hazmat.primitives.asymmetric.utils import encode_dss_signature

        self.issuers = dict(issuers)
        self._invalid = InvalidSignature
        self._encode_signature = encode_dss_signature
        self._ecdsa = _ecdsa()

    @classmethod
    def from_pki(cls, pki_dir: str | Path, *, now: dt.datetime) -> TrustStore:
        """Every certificate in `pki_dir` that the fleet CA issued and that is valid now."""
        from cryptography.hazmat.primitives.asymmetric import ec

        issuers: dict[str, TrustedIssuer] = {}
        for role, ident, cert in fleet_certificates(pki_dir, now=now):
            public = cert.public_key()
            if not isinstance(public, ec.EllipticCurvePublicKey):
                continue  # shared.pki issues EC keys only; anything else signs nothing here
            issuers[f"{role}-{ident}"] = TrustedIssuer(
                role,
                ident,
                public,
                _ns(cert.not_valid_before_utc),
                _ns(cert.not_valid_after_utc),
            )
        return cls(issuers)

    def verify(self, message: Message, payload: bytes, now_ns: int) -> str | None:
        """None when `message` (decoded from `payload`) is authentic, else why not (`REASONS`).

        `payload` may be empty for a message built in this process: it is then encoded.
        """
        schema = schema_name(type(message))
        allowed = ISSUERS.get(schema)
        if allowed is None:
            raise ValueError(f"{schema} messages are not signed")
        signer: str = getattr(message, "signer", "")
        sig: bytes = getattr(message, "sig", b"")
        if not signer or not sig:
            return "unsigned"
        issuer = self.issuers.get(signer)
        if issuer is None:
            return "unknown_signer"
        if issuer.role not in allowed:
            return "not_allowed"
        if not issuer.not_before_ns <= now_ns <= issuer.not_after_ns:
            return "expired"
        named = _NAMED_ISSUER.get(schema)
        if named is not None and getattr(message, named) != issuer.ident:
            return "signer_mismatch"
        if len(sig) != 2 * _COORDINATE_BYTES:
            return "bad_signature"
        r = int.from_bytes(sig[:_COORDINATE_BYTES], "big")
        s = int.from_bytes(sig[_COORDINATE_BYTES:], "big")
        try:
            data = canonical(payload or encode(message))
            issuer.public_key.verify(self._encode_signature(r, s), data, self._ecdsa)
        except (self._invalid, ValueError, msgspec.DecodeError):
            return "bad_signature"
        return None

    def identities(self, role: str) -> set[str]:
        """The ids of the trusted certificates of `role` (e.g. the brains that may lead)."""
        return {issuer.ident for issuer in self.issuers.values() if issuer.role == role}


def _ns(moment: dt.datetime) -> int:
    return int(moment.timestamp()) * 1_000_000_000


def from_environment(
    environ: Mapping[str, str], *, uas: str = ""
) -> tuple[SigningKey, TrustStore] | None:
    """The service's signing key and trust store when the environment names a PKI identity
    (`RADSWARM_PKI`, `RADSWARM_IDENTITY`: the secure profile), else None (the insecure mesh,
    where nothing is signed or verified). Raises `PkiError` naming what is wrong."""
    from shared.mesh.secure import env_identity

    found = env_identity(environ, uas=uas)
    if found is None:
        return None
    pki_dir, role, ident = found
    now = dt.datetime.now(dt.UTC)
    return SigningKey.load(pki_dir, role, ident, now=now), TrustStore.from_pki(pki_dir, now=now)
