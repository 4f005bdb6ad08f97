"""The secure profile against independent clients: who may connect, who may write what.

Every "nothing arrives" is observed from a second, legitimate session and closed by a marker
sample (see `Collector`), so absence is proven without sleeping on a guess.
"""

from __future__ import annotations

import datetime as dt
import shutil
from pathlib import Path

import pytest
import zenoh

from shared import pki

from .conftest import FLEET, NOW, Collector, Mesh, bare_client, wait_subscribed

pytestmark = [pytest.mark.mesh, pytest.mark.timeout(60)]

UAS1 = f"rs/{FLEET}/uas/u1/nav/fix"
UAS2 = f"rs/{FLEET}/uas/u2/nav/fix"
CMD = f"rs/{FLEET}/swarm/cmd"
MISSION = f"rs/{FLEET}/mission"


def observer(mesh: Mesh, router: str, key_expr: str = f"rs/{FLEET}/**") -> Collector:
    """The ground station, which may read everything of the fleet."""
    collector = Collector()
    mesh.client("ground", "gs", router).declare_subscriber(key_expr, collector)
    return collector


def test_a_client_without_a_certificate_cannot_connect(mesh: Mesh, pki_dir: Path) -> None:
    router = mesh.router("ground", "g0")
    # it trusts the fleet CA (so the router's certificate is fine) but presents none itself
    with pytest.raises(zenoh.ZError):
        zenoh.open(bare_client(router, {"root_ca_certificate": str(pki_dir / "ca.pem")}))


def test_a_certificate_from_another_ca_cannot_connect(
    mesh: Mesh, pki_dir: Path, tmp_path: Path
) -> None:
    router = mesh.router("ground", "g0")
    other = tmp_path / "other"
    pki.init_ca(other, FLEET, now=NOW)
    pki.issue(other, "drone", "u1", now=NOW)  # the same common name, the wrong issuer
    tls = {
        "root_ca_certificate": str(pki_dir / "ca.pem"),
        "connect_certificate": str(other / "drone-u1.pem"),
        "connect_private_key": str(other / "drone-u1.key"),
        "enable_mtls": True,
    }
    with pytest.raises(zenoh.ZError):
        zenoh.open(bare_client(router, tls))


def test_plain_tcp_to_the_secure_router_is_refused(mesh: Mesh) -> None:
    router = mesh.router("ground", "g0")
    with pytest.raises(zenoh.ZError):
        zenoh.open(bare_client(router.replace("tls/", "tcp/", 1)))


def test_the_secure_profile_refuses_plain_endpoints(pki_dir: Path) -> None:
    from shared.mesh.secure import secure_client_config, secure_router_config

    with pytest.raises(pki.PkiError, match="tls/ endpoints only"):
        secure_router_config(pki_dir, "ground", "g0", FLEET, ["tcp/127.0.0.1:0"], now=NOW)
    with pytest.raises(pki.PkiError, match="tls/ endpoints only"):
        secure_client_config(pki_dir, "drone", "u1", "tcp/127.0.0.1:7447", now=NOW)


def test_a_drone_writes_only_its_own_keys(mesh: Mesh) -> None:
    router = mesh.router("ground", "g0")
    seen = observer(mesh, router)
    u1 = mesh.client("drone", "u1", router)
    wait_subscribed(u1, UAS1, seen)
    u1.put(UAS2, b"forged-u2")
    u1.put(CMD, b"forged-cmd")
    u1.put(MISSION, b"forged-mission")
    u1.put(f"rs/{FLEET}/swarm/state", b"forged-state")
    u1.put(f"rs/{FLEET}/ground/health", b"forged-health")
    u1.put(UAS1, b"own")
    seen.wait_for(lambda s: (UAS1, b"own") in s)
    assert seen.samples == [(UAS1, b"own")]


def test_a_drone_cannot_declare_another_drones_liveliness(mesh: Mesh) -> None:
    router = mesh.router("ground", "g0")
    tokens = Collector()
    gs = mesh.client("ground", "gs", router)
    gs.liveliness().declare_subscriber(f"rs/{FLEET}/**", tokens, history=True)
    u1 = mesh.client("drone", "u1", router)
    forged = u1.liveliness().declare_token(f"rs/{FLEET}/uas/u2/alive")
    leader = u1.liveliness().declare_token(f"rs/{FLEET}/swarm/leader")
    own = u1.liveliness().declare_token(f"rs/{FLEET}/uas/u1/alive")
    tokens.wait_for(lambda s: any(k == f"rs/{FLEET}/uas/u1/alive" for k, _ in s))
    assert [k for k, _ in tokens.samples] == [f"rs/{FLEET}/uas/u1/alive"]
    for token in (forged, leader, own):
        token.undeclare()


def test_only_a_brain_commands_the_swarm_and_only_the_ground_sets_the_mission(mesh: Mesh) -> None:
    router = mesh.router("ground", "g0")
    seen = Collector()
    u1 = mesh.client("drone", "u1", router)
    u1.declare_subscriber(CMD, seen)
    u1.declare_subscriber(MISSION, seen)
    brain = mesh.client("brain", "b1", router)
    gs = mesh.client("ground", "gs", router)
    wait_subscribed(brain, CMD, seen)
    wait_subscribed(gs, MISSION, seen)
    gs.put(CMD, b"ground-cmd")
    brain.put(MISSION, b"brain-mission")
    brain.put(CMD, b"brain-cmd")
    gs.put(MISSION, b"ground-mission")
    seen.wait_for(lambda s: (MISSION, b"ground-mission") in s and (CMD, b"brain-cmd") in s)
    assert sorted(seen.samples) == [(MISSION, b"ground-mission"), (CMD, b"brain-cmd")]


def test_a_drone_cannot_read_another_drones_data(mesh: Mesh) -> None:
    router = mesh.router("ground", "g0")
    seen = Collector()
    u1 = mesh.client("drone", "u1", router)
    u1.declare_subscriber(UAS2, seen)
    u1.declare_subscriber(f"rs/{FLEET}/uas/*/nav/fix", seen)
    u1.declare_subscriber(CMD, seen)
    u2 = mesh.client("drone", "u2", router)
    gs_seen = observer(mesh, router, UAS2)
    wait_subscribed(u2, UAS2, gs_seen)  # u2's data does reach the ground station
    brain = mesh.client("brain", "b1", router)
    wait_subscribed(brain, CMD, seen)  # and u1's subscriptions are in place
    u2.put(UAS2, b"u2-data")
    gs_seen.wait_for(lambda s: (UAS2, b"u2-data") in s)
    brain.put(CMD, b"marker")
    seen.wait_for(lambda s: (CMD, b"marker") in s)
    assert seen.samples == [(CMD, b"marker")]


def test_queries_reach_a_drones_history_and_a_drone_cannot_answer_for_another(
    mesh: Mesh,
) -> None:
    router = mesh.router("ground", "g0")
    u1 = mesh.client("drone", "u1", router)
    u2 = mesh.client("drone", "u2", router)
    fused_u1 = f"rs/{FLEET}/uas/u1/fused"
    u1.declare_queryable(fused_u1, lambda q: q.reply(fused_u1, b"u1-history"))
    # u2 tries to serve u1's history and the mission
    u2.declare_queryable(fused_u1, lambda q: q.reply(fused_u1, b"u2-forged"))
    u2.declare_queryable(MISSION, lambda q: q.reply(MISSION, b"u2-mission"))
    gs = mesh.client("ground", "gs", router)
    replies: list[bytes] = []
    deadline = dt.datetime.now(dt.UTC) + dt.timedelta(seconds=5)
    while not replies and dt.datetime.now(dt.UTC) < deadline:
        replies = [r.ok.payload.to_bytes() for r in gs.get(fused_u1, timeout=1.0) if r.ok]
    assert replies == [b"u1-history"]
    assert [r.ok for r in gs.get(MISSION, timeout=1.0) if r.ok] == []


def test_commands_cross_a_drone_router_and_its_drone_cannot_reach_the_ground_as_another(
    mesh: Mesh,
) -> None:
    ground = mesh.router("ground", "g0")
    drone_router = mesh.router("drone", "u1", (ground,))
    agent_seen = Collector()
    agent = mesh.client("drone", "u1", drone_router)
    agent.declare_subscriber(CMD, agent_seen)
    gs_seen = observer(mesh, ground)
    brain = mesh.client("brain", "b1", ground)
    wait_subscribed(brain, CMD, agent_seen)
    wait_subscribed(agent, UAS1, gs_seen)
    agent.put(UAS2, b"forged-through-router")
    agent.put(CMD, b"forged-cmd-from-drone")
    agent.put(UAS1, b"own")
    gs_seen.wait_for(lambda s: (UAS1, b"own") in s)
    assert gs_seen.samples == [(UAS1, b"own")]
    brain.put(CMD, b"cmd")
    agent_seen.wait_for(lambda s: (CMD, b"cmd") in s)
    # the agent's own denied put shows in its own session only (zenoh delivers locally first)
    assert [p for p in agent_seen.payloads() if p != b"forged-cmd-from-drone"] == [b"cmd"]


def test_a_drone_router_admits_only_its_own_drone(mesh: Mesh) -> None:
    ground = mesh.router("ground", "g0")
    drone_router = mesh.router("drone", "u1", (ground,))
    seen = observer(mesh, ground)
    u2 = mesh.client("drone", "u2", drone_router)  # TLS accepts the fleet cert; the ACL does not
    agent = mesh.client("drone", "u1", drone_router)
    wait_subscribed(agent, UAS1, seen)
    u2.put(UAS2, b"u2-via-u1")
    u2.put(UAS1, b"u2-as-u1")
    agent.put(UAS1, b"marker")
    seen.wait_for(lambda s: (UAS1, b"marker") in s)
    assert seen.samples == [(UAS1, b"marker")]


def test_a_certificate_removed_from_the_routers_directory_loses_every_right(
    mesh: Mesh, pki_dir: Path, tmp_path: Path
) -> None:
    """Revocation by ACL removal: the router's copy of the PKI lacks drone-u2.pem."""
    router_dir = tmp_path / "router-pki"
    router_dir.mkdir()
    for name in ("ca.pem", "ground-g0.pem", "ground-g0.key", "ground-gs.pem", "drone-u1.pem"):
        shutil.copy2(pki_dir / name, router_dir / name)
    router_mesh = Mesh(router_dir)
    router = router_mesh.router("ground", "g0")
    try:
        seen = observer(mesh, router)
        revoked = mesh.client("drone", "u2", router)  # still a valid fleet certificate
        u1 = mesh.client("drone", "u1", router)
        wait_subscribed(u1, UAS1, seen)
        revoked.put(UAS2, b"revoked")
        u1.put(UAS1, b"marker")
        seen.wait_for(lambda s: (UAS1, b"marker") in s)
        assert (UAS2, b"revoked") not in seen.samples
    finally:
        mesh.close()  # the clients first, then the router
        mesh.sessions.clear()
        router_mesh.close()
