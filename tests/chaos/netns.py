"""A drone's radio link as a real network path: a network namespace joined by a veth pair,
with nftables rules for random loss and silent fades (docs/design.md §7: no `tc netem` here).

The drone's router runs inside the namespace (`ip netns exec`); everything else stays in the
root namespace. The ground router listens on the root end of the veth, the drone router on the
namespace end, and the drone's own services reach their router across the veth too. The rules
match only the traffic to and from the ground router's port, so only the drone↔ground link
suffers: `loss(30)` drops 30 % of its packets at random (`numgen random mod 100 < 30`), `fade()`
drops all of them (a silent fade: no RST, no FIN — only the Zenoh lease notices), `heal()`
removes the rules.
"""

from __future__ import annotations

import os
import secrets
import shutil
import subprocess


class NetnsUnavailable(RuntimeError):
    """Why the namespace variant cannot run here (the tests skip with this reason)."""


def _run(*argv: str) -> None:
    result = subprocess.run(argv, capture_output=True, text=True, check=False, timeout=10)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)}: {result.stderr.strip() or result.returncode}")


def check_available() -> None:
    """Raise `NetnsUnavailable` unless root, `ip` and `nft` are there."""
    if os.geteuid() != 0:
        raise NetnsUnavailable("needs root for ip netns and nftables")
    for tool in ("ip", "nft"):
        if shutil.which(tool) is None:
            raise NetnsUnavailable(f"{tool} is not installed (apt-get install iproute2 nftables)")


class NetnsLink:
    """One namespace `rsc-XXXX`, a veth pair and an nftables table inside the namespace."""

    def __init__(self) -> None:
        tag = secrets.token_hex(3)
        self.ns = f"rsc-{tag}"
        self.veth_root, self.veth_ns = f"rsa{tag}", f"rsb{tag}"
        octet = 16 + secrets.randbelow(200)
        self.root_ip, self.ns_ip = f"10.{octet}.77.1", f"10.{octet}.77.2"
        self.ground_port = 0
        self.state = "up"
        self._up = False

    def up(self) -> None:
        check_available()
        try:
            _run("ip", "netns", "add", self.ns)
        except RuntimeError as error:
            raise NetnsUnavailable(f"cannot create a network namespace: {error}") from error
        self._up = True
        _run("ip", "link", "add", self.veth_root, "type", "veth", "peer", "name", self.veth_ns)
        _run("ip", "link", "set", self.veth_ns, "netns", self.ns)
        _run("ip", "addr", "add", f"{self.root_ip}/30", "dev", self.veth_root)
        _run("ip", "link", "set", self.veth_root, "up")
        self.exec("ip", "addr", "add", f"{self.ns_ip}/30", "dev", self.veth_ns)
        self.exec("ip", "link", "set", self.veth_ns, "up")
        self.exec("ip", "link", "set", "lo", "up")
        self.exec("nft", "add", "table", "inet", "chaos")
        for chain, hook in (("in", "input"), ("out", "output")):
            self.exec(
                "nft", "add", "chain", "inet", "chaos", chain,
                f"{{ type filter hook {hook} priority 0 ; policy accept ; }}",
            )  # fmt: skip

    def down(self) -> None:
        if not self._up:
            return
        self._up = False
        _run("ip", "netns", "delete", self.ns)  # takes the veth pair and the table with it

    def exec(self, *argv: str) -> None:
        _run("ip", "netns", "exec", self.ns, *argv)

    def prefix(self) -> list[str]:
        """argv prefix that runs a command inside the namespace."""
        return ["ip", "netns", "exec", self.ns]

    def _rules(self, match: str) -> None:
        for chain in ("in", "out"):
            self.exec("nft", "flush", "chain", "inet", "chaos", chain)
        if not match:
            return
        port = str(self.ground_port)
        self.exec(
            "nft", "add", "rule", "inet", "chaos", "out", "tcp", "dport", port, *match.split()
        )
        self.exec("nft", "add", "rule", "inet", "chaos", "in", "tcp", "sport", port, *match.split())

    def loss(self, percent: int) -> None:
        """Drop `percent` % of the link's packets at random, each way."""
        if not 0 < percent < 100:
            raise ValueError(f"loss {percent} %: must be in 1..99")
        self.state = f"loss {percent} %"
        self._rules(f"numgen random mod 100 < {percent} drop")

    def fade(self) -> None:
        """Drop every packet of the link (silent: the TCP connection stays open)."""
        self.state = "fade"
        self._rules("drop")

    def heal(self) -> None:
        self.state = "up"
        self._rules("")
