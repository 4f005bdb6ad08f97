"""Signed commands and missions (`shared.signing`): who may sign what, and what breaks a signature.

The keys and certificates are real (`shared.pki`, a fresh fleet CA per module). Interoperability
is checked against an independent implementation: OpenSSL's command line verifies a signature
made here, and a signature made by OpenSSL verifies here, over canonical bytes written out by
hand (MessagePack spec), not by the encoder under test.
"""

from __future__ import annotations

import datetime as dt
import shutil
import subprocess
import time
from pathlib import Path

import msgspec
import pytest
from cryptography.hazmat.primitives.asymmetric.utils import decode_dss_signature

from shared import pki
from shared.mesh.codec import encode
from shared.messages import Geofence, Mission, Slot, SwarmCommand
from shared.signing import SigningKey, TrustStore, canonical, sign

NOW = dt.datetime.now(dt.UTC)
NOW_NS = time.time_ns()
FLEET = "f"


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("pki")
    pki.init_ca(root, FLEET, now=NOW)
    for role, ident in (("brain", "b1"), ("ground", "gs"), ("view", "v1"), ("drone", "u1")):
        pki.issue(root, role, ident, now=NOW)
    return root


@pytest.fixture(scope="module")
def trust(fleet: Path) -> TrustStore:
    return TrustStore.from_pki(fleet, now=NOW)


def key(fleet: Path, role: str, ident: str) -> SigningKey:
    return SigningKey.load(fleet, role, ident, now=NOW)


def command(brain_id: str = "b1", east_m: float = 3.0) -> SwarmCommand:
    return SwarmCommand(
        t_ns=NOW_NS, seq=NOW_NS // 1_000_000, brain_id=brain_id, mission_id="m1", mode="seek",
        center_east_m=east_m, center_north_m=0.0, altitude_m=10.0, vel_east_mps=0.0,
        vel_north_mps=0.0, heading_rad=0.0, radius_m=2.0, spin_phase_rad=0.0,
        spin_rate_radps=0.1, slots=[Slot(uas_id="u1", index=0, east_m=east_m + 2, north_m=0.0)],
    )  # fmt: skip


def mission(mode: str = "seek") -> Mission:
    return Mission(
        t_ns=NOW_NS, seq=0, fleet_id=FLEET, mission_id="m1", mode=mode, datum_lat_deg=47.0,
        datum_lon_deg=8.0, datum_alt_m=400.0, altitude_m=10.0,
        geofence=Geofence(min_east_m=-50, min_north_m=-50, max_east_m=50, max_north_m=50),
    )  # fmt: skip


def test_a_brain_signs_commands_and_the_ground_signs_missions(
    fleet: Path, trust: TrustStore
) -> None:
    signed = sign(command(), key(fleet, "brain", "b1"))
    assert signed.signer == "brain-b1" and len(signed.sig) == 64
    payload = encode(signed)
    assert trust.verify(msgspec.msgpack.decode(payload, type=SwarmCommand), payload, NOW_NS) is None
    signed_mission = sign(mission(), key(fleet, "ground", "gs"))
    assert trust.verify(signed_mission, encode(signed_mission), NOW_NS) is None


@pytest.mark.parametrize(
    ("role", "ident", "brain_id", "reason"),
    [
        ("view", "v1", "v1", "not_allowed"),  # the dashboard's view identity
        ("ground", "gs", "gs", "not_allowed"),  # a ground identity (a relaying router)
        ("drone", "u1", "u1", "not_allowed"),
        ("brain", "b1", "b2", "signer_mismatch"),  # a brain speaking for another brain
    ],
)
def test_only_the_brain_it_names_may_sign_a_command(
    fleet: Path, trust: TrustStore, role: str, ident: str, brain_id: str, reason: str
) -> None:
    signed = sign(command(brain_id=brain_id), key(fleet, role, ident))
    assert trust.verify(signed, encode(signed), NOW_NS) == reason


@pytest.mark.parametrize(("role", "ident"), [("brain", "b1"), ("view", "v1"), ("drone", "u1")])
def test_only_a_ground_identity_may_sign_a_mission(
    fleet: Path, trust: TrustStore, role: str, ident: str
) -> None:
    signed = sign(mission("abort"), key(fleet, role, ident))
    assert trust.verify(signed, encode(signed), NOW_NS) == "not_allowed"


def test_a_key_of_another_ca_with_the_same_name_is_refused(
    trust: TrustStore, tmp_path: Path
) -> None:
    pki.init_ca(tmp_path, FLEET, now=NOW)
    pki.issue(tmp_path, "brain", "b1", now=NOW)
    forged = sign(command(), SigningKey.load(tmp_path, "brain", "b1", now=NOW))
    assert forged.signer == "brain-b1"
    assert trust.verify(forged, encode(forged), NOW_NS) == "bad_signature"


def test_any_altered_byte_breaks_the_signature(fleet: Path, trust: TrustStore) -> None:
    signed = sign(command(), key(fleet, "brain", "b1"))
    for change in (
        {"center_east_m": 3.5},
        {"seq": signed.seq + 1},
        {"t_ns": signed.t_ns + 1},
        {"mode": "abort"},
        {"slots": [Slot(uas_id="u1", index=0, east_m=40.0, north_m=0.0)]},
        {"sig": bytes(64)},
        {"sig": signed.sig[:32]},
    ):
        altered = msgspec.structs.replace(signed, **change)
        assert trust.verify(altered, encode(altered), NOW_NS) == "bad_signature", change


def test_unsigned_unknown_and_expired_signers(
    fleet: Path, trust: TrustStore, tmp_path: Path
) -> None:
    plain = command()
    assert trust.verify(plain, encode(plain), NOW_NS) == "unsigned"
    renamed = msgspec.structs.replace(sign(command(), key(fleet, "brain", "b1")), signer="brain-x")
    assert trust.verify(renamed, encode(renamed), NOW_NS) == "unknown_signer"
    signed = sign(command(), key(fleet, "brain", "b1"))
    later = NOW_NS + 400 * 86_400 * 10**9  # the leaf is valid for 365 days
    assert trust.verify(signed, encode(signed), later) == "expired"
    # a certificate removed from the directory revokes its signatures too
    copy = tmp_path / "pki"
    shutil.copytree(fleet, copy)
    (copy / "brain-b1.pem").unlink()
    assert TrustStore.from_pki(copy, now=NOW).verify(signed, encode(signed), NOW_NS) == (
        "unknown_signer"
    )


def test_a_signature_covers_fields_this_receiver_does_not_know(
    fleet: Path, trust: TrustStore
) -> None:
    """A newer brain adds a field (with a default): an older agent ignores it when decoding,
    yet the signature, over the bytes as they arrived, still covers it."""
    k = key(fleet, "brain", "b1")
    newer = msgspec.msgpack.decode(encode(msgspec.structs.replace(command(), signer=k.common_name)))
    del newer["sig"]
    newer["gust_mps"] = 3.0  # the newer schema's field
    r, s = decode_dss_signature(k.private_key.sign(msgspec.msgpack.encode(newer), _ecdsa()))
    newer["sig"] = r.to_bytes(32, "big") + s.to_bytes(32, "big")
    payload = msgspec.msgpack.encode(newer)
    decoded = msgspec.msgpack.decode(payload, type=SwarmCommand)
    assert trust.verify(decoded, payload, NOW_NS) is None
    newer["gust_mps"] = 30.0
    tampered = msgspec.msgpack.encode(newer)
    decoded = msgspec.msgpack.decode(tampered, type=SwarmCommand)
    assert trust.verify(decoded, tampered, NOW_NS) == "bad_signature"


def _ecdsa():  # type: ignore[no-untyped-def]
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.ECDSA(hashes.SHA256())


def _msgpack_str(text: str) -> bytes:
    raw = text.encode()
    assert len(raw) < 32
    return bytes([0xA0 | len(raw)]) + raw


def test_canonical_bytes_are_the_map_without_sig_written_by_the_msgpack_spec() -> None:
    """Hand-written MessagePack (fixmap, fixstr, positive fixint, float64, bin8)."""
    import struct

    payload = (
        bytes([0x83])
        + _msgpack_str("schema") + _msgpack_str("x")
        + _msgpack_str("v") + b"\xcb" + struct.pack(">d", 1.5)
        + _msgpack_str("sig") + b"\xc4\x02\x01\x02"
    )  # fmt: skip
    expected = (
        bytes([0x82]) + _msgpack_str("schema") + _msgpack_str("x")
        + _msgpack_str("v") + b"\xcb" + struct.pack(">d", 1.5)
    )  # fmt: skip
    assert canonical(payload) == expected


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command")
def test_openssl_agrees_with_our_signatures_both_ways(
    fleet: Path, trust: TrustStore, tmp_path: Path
) -> None:
    from cryptography.hazmat.primitives.asymmetric.utils import encode_dss_signature

    signed = sign(command(), key(fleet, "brain", "b1"))
    data = tmp_path / "canonical.bin"
    data.write_bytes(canonical(encode(signed)))
    sig = tmp_path / "sig.der"
    r, s = int.from_bytes(signed.sig[:32], "big"), int.from_bytes(signed.sig[32:], "big")
    sig.write_bytes(encode_dss_signature(r, s))
    public = tmp_path / "brain.pub"
    subprocess.run(
        ["openssl", "x509", "-in", str(fleet / "brain-b1.pem"), "-pubkey", "-noout", "-out",
         str(public)], check=True, capture_output=True,
    )  # fmt: skip
    verified = subprocess.run(
        ["openssl", "dgst", "-sha256", "-verify", str(public), "-signature", str(sig), str(data)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert verified.returncode == 0 and "Verified OK" in verified.stdout

    # and the other way: OpenSSL signs a command's canonical bytes, we verify
    unsigned = msgspec.structs.replace(command(east_m=7.0), signer="brain-b1", sig=b"")
    data.write_bytes(canonical(encode(unsigned)))
    made = subprocess.run(
        ["openssl", "dgst", "-sha256", "-sign", str(fleet / "brain-b1.key"), str(data)],
        check=True, capture_output=True,
    ).stdout  # fmt: skip
    r, s = decode_dss_signature(made)
    theirs = msgspec.structs.replace(unsigned, sig=r.to_bytes(32, "big") + s.to_bytes(32, "big"))
    assert trust.verify(theirs, encode(theirs), NOW_NS) is None
