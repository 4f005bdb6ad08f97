"""The secure `radswarm demo` (the default; `--insecure` opts out): a throw-away fleet PKI in
the run directory and the flags that put every process of the demo on the secure profile
(mutual TLS, access control, signed commands and missions; docs/security.md).

Identities: the ground router `ground-g0`, the ground station `ground-gs` (signs the mission),
the demo's own live view `view-live` (read-only), the brain `brain-brain` (the brain's default
id; signs the commands) and one `drone-{uas}` per drone, shared by the drone's router and its
onboard services. Every process holds every certificate (one directory): each agent verifies
the brain's and the station's signatures against them.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import zenoh

from shared import pki

GROUND_ROUTER = ("ground", "g0")
GROUND_STATION = ("ground", "gs")
VIEW = ("view", "live")
BRAIN = ("brain", "brain")


@dataclass(frozen=True)
class DemoPki:
    """The demo's PKI directory and fleet."""

    pki_dir: Path
    fleet: str

    @classmethod
    def create(cls, run_dir: Path, fleet: str, uas_ids: Sequence[str]) -> DemoPki:
        """A fresh CA and every identity of the run (before the ground router starts: its
        access control is built from the certificates present then)."""
        now = dt.datetime.now(dt.UTC)
        root = run_dir / "pki"
        pki.init_ca(root, fleet, now=now, force=True)
        for role, ident in (GROUND_ROUTER, GROUND_STATION, VIEW, BRAIN):
            pki.issue(root, role, ident, now=now, force=True)
        for uas in uas_ids:
            pki.issue(root, "drone", uas, now=now, force=True)
        return cls(root, fleet)

    def check_drone(self, uas: str) -> None:
        """The world named a drone we issued no certificate for: say so before starting it."""
        if not (self.pki_dir / f"{pki.common_name('drone', uas)}.pem").is_file():
            raise RuntimeError(f"demo: no certificate for drone {uas!r} in {self.pki_dir}")

    def router_args(self, role: str, ident: str) -> list[str]:
        return ["--pki", str(self.pki_dir), "--role", role, "--id", ident, "--fleet", self.fleet]

    def service_args(self, role: str, ident: str) -> list[str]:
        return ["--pki", str(self.pki_dir), "--identity", pki.common_name(role, ident)]

    def view_config(self, router: str) -> zenoh.Config:
        from shared.mesh.secure import secure_client_config

        role, ident = VIEW
        return secure_client_config(self.pki_dir, role, ident, router, now=dt.datetime.now(dt.UTC))  # type: ignore[arg-type]
