"""Leader and UAS tokens are admitted only from identities allowed to hold them.

At the router (access control, observed from a second, legitimate session): a brain declares
only its own candidate and leader tokens; a view identity declares nothing and publishes
nothing. In the brain (its own check, for a token that reaches it anyway, e.g. from a brain
whose certificate was removed from the brain's directory): leader and candidate tokens of
brains it holds no certificate for, and `uas/*/alive` of drones it holds none for, are ignored
and counted, so a fake leader token does not step the brain down and a ghost drone gets no
slot.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import AsyncIterator
from pathlib import Path

import pytest

from services.swarm_ctrl.brain import Brain
from shared import keys
from shared.mesh.bridge import LivelinessChange
from shared.signing import TrustStore

from .conftest import FLEET, NOW, Collector, Mesh, wait_subscribed

LEADER = f"rs/{FLEET}/swarm/leader"
CANDIDATE = f"rs/{FLEET}/swarm/candidate"


@pytest.mark.mesh
@pytest.mark.timeout(60)
def test_a_brain_declares_only_its_own_election_tokens(mesh: Mesh) -> None:
    router = mesh.router("ground", "g0")
    tokens = Collector()
    gs = mesh.client("ground", "gs", router)
    gs.liveliness().declare_subscriber(f"rs/{FLEET}/**", tokens, history=True)
    b1 = mesh.client("brain", "b1", router)
    view = mesh.client("view", "v1", router)
    other_gs = mesh.client("ground", "gs", router)
    declared = [
        b1.liveliness().declare_token(f"{LEADER}/b0"),  # a lower id: would win the election
        b1.liveliness().declare_token(f"{CANDIDATE}/b0"),
        view.liveliness().declare_token(f"{LEADER}/v1"),
        other_gs.liveliness().declare_token(f"{LEADER}/gs"),  # (a session's own tokens
        # reach its own subscribers unchecked: the ground one comes from a second session)
        b1.liveliness().declare_token(f"{CANDIDATE}/b1"),
        b1.liveliness().declare_token(f"{LEADER}/b1"),
    ]
    tokens.wait_for(lambda s: {k for k, _ in s} >= {f"{LEADER}/b1", f"{CANDIDATE}/b1"})
    assert sorted(k for k, _ in tokens.samples) == [f"{CANDIDATE}/b1", f"{LEADER}/b1"]
    for token in declared:
        token.undeclare()


@pytest.mark.mesh
@pytest.mark.timeout(60)
def test_a_view_identity_reads_but_writes_nothing(mesh: Mesh) -> None:
    router = mesh.router("ground", "g0")
    seen = Collector()
    mesh.client("brain", "b1", router).declare_subscriber(f"rs/{FLEET}/**", seen)
    view_seen = Collector()
    view = mesh.client("view", "v1", router)
    view.declare_subscriber(f"rs/{FLEET}/**", view_seen)
    gs = mesh.client("ground", "gs", router)
    wait_subscribed(gs, f"rs/{FLEET}/mission", seen)
    view.put(f"rs/{FLEET}/swarm/cmd", b"view-cmd")
    view.put(f"rs/{FLEET}/mission", b"view-mission")
    gs.put(f"rs/{FLEET}/mission", b"marker")
    seen.wait_for(lambda s: (f"rs/{FLEET}/mission", b"marker") in s)
    assert seen.payloads() == [b"marker"]
    view_seen.wait_for(lambda s: (f"rs/{FLEET}/mission", b"marker") in s)  # it does read


class _Runtime:
    """What the brain's token handling touches of its runtime."""

    def __init__(self) -> None:
        self.counters: Counter[str] = Counter()

    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] += n


async def _changes(*changes: LivelinessChange) -> AsyncIterator[LivelinessChange]:
    for change in changes:
        yield change


def _brain(trust: TrustStore | None) -> tuple[Brain, _Runtime]:
    rt = _Runtime()
    return Brain(rt, FLEET, "b1", trust=trust), rt  # type: ignore[arg-type]


async def test_a_fake_leader_token_does_not_step_the_brain_down(pki_dir: Path) -> None:
    trust = TrustStore.from_pki(pki_dir, now=NOW)  # brains there: b1 only
    brain, rt = _brain(trust)
    brain.election.start(0.0)
    assert brain.election.decide(5.0)  # alone: b1 leads
    fake = LivelinessChange(keys.swarm_leader(FLEET, "a0"), True)  # "a0" < "b1"
    await brain._track_replicas(_changes(fake))  # type: ignore[arg-type]
    assert brain.election.decide(6.0) and brain.election.leaders == set()
    assert rt.counters["tokens_rejected_leader"] == 1

    insecure, _ = _brain(None)  # the insecure mesh believes every token (documented)
    insecure.election.start(0.0)
    assert insecure.election.decide(5.0)
    await insecure._track_replicas(_changes(fake))  # type: ignore[arg-type]
    assert not insecure.election.decide(6.0)


async def test_a_ghost_drone_gets_no_slot(pki_dir: Path) -> None:
    trust = TrustStore.from_pki(pki_dir, now=NOW)  # drones there: u1, u2
    brain, rt = _brain(trust)
    changes = [LivelinessChange(keys.uas_alive(FLEET, u), True) for u in ("u1", "ghost", "u2")]
    await brain._track_members(_changes(*changes))  # type: ignore[arg-type]
    assert brain.members == {"u1", "u2"} and rt.counters["tokens_rejected_member"] == 1
