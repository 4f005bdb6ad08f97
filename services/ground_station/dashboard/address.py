"""`--http HOST:PORT`: where the dashboard listens. Pure, light (imported by argparse setup)."""

from __future__ import annotations

import argparse
import ipaddress

DEFAULT_DEMO_HTTP = "127.0.0.1:8080"
OFF = "off"


def parse_http_address(text: str) -> tuple[str, int]:
    """`HOST:PORT` (IPv6 as `[::1]:PORT`) → (host, port); port 0 asks for any free port.

    The host must be an IP address, not a name, so that what is printed is what is bound.
    """
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"expected HOST:PORT (e.g. {DEFAULT_DEMO_HTTP}), got {text!r}")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    try:
        ipaddress.ip_address(host)
    except ValueError:
        raise ValueError(f"host must be an IP address (e.g. 127.0.0.1), got {host!r}") from None
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise ValueError(f"port must be 0..65535, got {port_text!r}")
    return host, int(port_text)


def http_address(text: str) -> tuple[str, int] | None:
    """argparse type for `--http`: `HOST:PORT`, or `off` for no dashboard (None)."""
    if text == OFF:
        return None
    try:
        return parse_http_address(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def url_of(host: str, port: int, https: bool = False) -> str:
    """The page's URL for a bound (host, port)."""
    shown = f"[{host}]" if ":" in host else host
    return f"{'https' if https else 'http'}://{shown}:{port}/"
