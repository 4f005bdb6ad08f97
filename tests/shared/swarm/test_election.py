"""The brain replicas' leader election: one active at a time, deterministic, no pre-emption."""

from __future__ import annotations

import pytest

from shared import keys
from shared.swarm.election import LeaderElection, candidate_key, leader_key, parse_token


def _pair() -> tuple[LeaderElection, LeaderElection]:
    a, b = LeaderElection("brain-a", settle_s=1.0), LeaderElection("brain-b", settle_s=1.0)
    for e in (a, b):
        e.start(0.0)
        e.on_token("candidate", "brain-a", True)
        e.on_token("candidate", "brain-b", True)
    return a, b


def _publish(e: LeaderElection, peers: list[LeaderElection]) -> None:
    for p in peers:
        p.on_token("leader", e.my_id, e.active)


def test_nothing_is_decided_before_settling() -> None:
    a, _ = _pair()
    assert not a.decide(0.5)
    assert a.decide(1.0)


def test_simultaneous_start_gives_one_leader_the_lowest_id() -> None:
    a, b = _pair()
    assert (a.decide(1.0), b.decide(1.0)) == (True, False)
    _publish(a, [b])
    assert not b.decide(5.0) and b.leader() == "brain-a"


def test_standby_takes_over_when_the_leader_token_goes() -> None:
    a, b = _pair()
    a.decide(1.0)
    _publish(a, [b])
    b.decide(1.1)
    b.on_token("leader", "brain-a", False)
    b.on_token("candidate", "brain-a", False)
    assert not b.decide(1.2), "the grace: the rest of an outage may still be on its way"
    assert not b.decide(1.2 + b.takeover_grace_s / 2)
    assert b.decide(1.2 + b.takeover_grace_s) and b.changes == 1


def test_a_mesh_outage_within_the_grace_holds_the_election() -> None:
    a, b = _pair()
    a.decide(1.0)
    _publish(a, [b])
    b.decide(1.1)
    b.on_token("leader", "brain-a", False)  # the leader's token first ...
    b.decide(1.2)
    b.hold()  # ... then the members' (the brain holds when it sees none)
    b.on_token("candidate", "brain-a", False)
    assert not b.decide(5.0) and b.changes == 0
    b.on_token("candidate", "brain-a", True)  # the mesh is back, the leader too
    b.on_token("leader", "brain-a", True)
    b.start(6.0)
    assert not b.decide(7.5) and b.leader() == "brain-a"


def test_a_restarted_lower_id_does_not_preempt() -> None:
    b = LeaderElection("brain-b", settle_s=1.0)
    b.start(0.0)
    b.on_token("candidate", "brain-b", True)
    assert b.decide(1.0)
    a = LeaderElection("brain-a", settle_s=1.0)
    a.start(2.0)
    for e in (a, b):
        e.on_token("candidate", "brain-a", True)
    a.on_token("candidate", "brain-b", True)
    _publish(b, [a])
    assert not a.decide(3.0), "a leader exists: the newcomer stays standby"
    assert b.decide(3.0)


def test_a_race_of_two_leaders_is_resolved_by_the_lower_id() -> None:
    a = LeaderElection("brain-a", settle_s=0.0, active=True)
    b = LeaderElection("brain-b", settle_s=0.0, active=True)
    for e in (a, b):
        e.start(0.0)
    _publish(a, [b])
    _publish(b, [a])
    assert a.decide(0.1) and not b.decide(0.1)


def test_keys_round_trip() -> None:
    assert candidate_key("f1", "brain-a") == "rs/f1/swarm/candidate/brain-a"
    assert leader_key("f1", keys.ANY) == "rs/f1/swarm/leader/*"
    assert parse_token("f1", leader_key("f1", "b2")) == ("leader", "b2")
    assert parse_token("f1", "rs/f1/swarm/cmd") is None
    assert parse_token("f1", "rs/f2/swarm/leader/b2") is None
    with pytest.raises(ValueError):
        leader_key("f1", "bad/id")


def test_a_restarted_brain_continues_its_seqs() -> None:
    from services.swarm_ctrl.brain import first_command_seq

    t0 = 1_800_000_000 * 10**9
    before = first_command_seq(t0) + 100 * 60  # one minute of commands at the 100 Hz maximum
    assert first_command_seq(t0 + 61 * 10**9) > before
