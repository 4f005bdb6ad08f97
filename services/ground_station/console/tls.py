"""HTTPS for the console: a server TLS context from a certificate and key.

In a deployed fleet the certificate is the ground's identity from the fleet PKI
(`radswarm pki issue DIR --role ground --id ID --san ADDRESS`), so browsers and `radswarm
mission` that trust the fleet's `ca.pem` can verify the console they log in to.
"""

from __future__ import annotations

import ssl
from pathlib import Path


class TlsError(ValueError):
    """A certificate or key that cannot be used (the message names the file)."""


def server_context(cert: Path, key: Path) -> ssl.SSLContext:
    """TLS ≥ 1.2 server context with `cert` (PEM chain) and `key`."""
    context = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    context.minimum_version = ssl.TLSVersion.TLSv1_2
    try:
        context.load_cert_chain(cert, key)
    except (OSError, ssl.SSLError) as error:
        raise TlsError(f"cannot use {cert} / {key} for HTTPS: {error}") from error
    return context


def pki_files(pki_dir: Path, identity: str) -> tuple[Path, Path]:
    """The certificate and key of `identity` (e.g. `ground-gs`) in a fleet PKI directory."""
    cert, key = pki_dir / f"{identity}.pem", pki_dir / f"{identity}.key"
    for path in (cert, key):
        if not path.is_file():
            raise TlsError(f"{path}: no such file (the console's HTTPS uses {identity}'s)")
    return cert, key
