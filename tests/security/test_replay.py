"""Replay protection that cannot be poisoned, and that survives an agent restart.

Pure planner and state-file tests with injected times: a seq far ahead of the issuer's clock is
refused (not adopted, so the real brain keeps command), and commands accepted before a restart
are refused after it — from the persisted state, and from the restart-time floor when the file
is lost or lags behind its bounded write rate.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from services.swarm_ctrl.agent import Agent
from services.swarm_ctrl.config import AgentConfig
from services.swarm_ctrl.replay_state import (
    MAX_FILE_BYTES,
    ReplayFile,
    ReplayState,
    ReplayStateError,
    load_state,
    replay_path,
)
from services.swarm_ctrl.setpoints import MAX_BRAINS, SetpointPlanner

from .test_commands import FENCE, UAS, command

T0 = 1_800_000_000 * 10**9
SEQ0 = T0 // 1_000_000  # a brain's first seq is its clock in ms
MS = 1_000_000


def planner() -> SetpointPlanner:
    return SetpointPlanner(UAS, FENCE, max_speed_mps=5.0, mission_id="m1")


def snapshot(p: SetpointPlanner) -> ReplayState:
    return ReplayState(last_seqs=p.last_seqs, last_t_ns=p.last_t_ns)


def real(k: int, east_m: float = 10.0) -> object:
    """The real brain's k-th command: 10 Hz, seq from its clock."""
    return command(SEQ0 + k, T0 + k * 100 * MS, east_m=east_m)


def test_a_seq_far_ahead_is_refused_and_the_real_brain_keeps_command() -> None:
    p = planner()
    assert p.offer(real(0), T0) is None
    for forged in (2**62, 2**63 - 1, SEQ0 + 10**6):  # 2^62: the lock-out of the report
        bad = command(forged, T0 + 50 * MS, east_m=40.0)
        assert p.offer(bad, T0 + 60 * MS) == "seq_ahead"
    assert p.counters["rejected_seq_ahead"] == 3
    for k in range(1, 20):  # the real brain is not locked out
        assert p.offer(real(k), T0 + k * 100 * MS + 5 * MS) is None
    assert p.latest is not None and p.latest.seq == SEQ0 + 19
    assert p.setpoint(T0 + 1_905 * MS, (0.0, 0.0, 10.0)).east_m == pytest.approx(10.0)


def test_commands_accepted_before_a_restart_are_refused_after_it(tmp_path: Path) -> None:
    path = replay_path(tmp_path, UAS)
    store = ReplayFile(path, min_interval_s=1.0)
    first = planner()
    for k in range(5):
        assert first.offer(real(k), T0 + k * 100 * MS) is None
        store.save_if_due(snapshot(first), k * 0.1)
    store.save(snapshot(first))  # at shutdown

    restarted_ns = T0 + 450 * MS  # a restart fast enough that the captured ones are still fresh
    state = load_state(path)
    assert state is not None and state.last_seqs == {"b1": SEQ0 + 4}
    second = planner()
    second.restore(dict(state.last_seqs), max(state.last_t_ns, restarted_ns))
    for k in range(5):
        assert second.offer(real(k), restarted_ns + 10 * MS) == "replay"
    assert second.offer(real(5), T0 + 500 * MS) is None


def test_without_the_file_the_restart_time_floor_still_refuses_replays() -> None:
    restarted_ns = T0 + 450 * MS
    p = planner()
    p.restore({}, restarted_ns)  # the state file was lost
    assert p.offer(real(4), restarted_ns + 10 * MS) == "replay"
    assert p.offer(real(5), T0 + 510 * MS) is None


def test_the_file_protects_when_the_clock_stepped_back_over_the_restart() -> None:
    p = planner()
    p.restore({"b1": SEQ0 + 4}, T0 + 400 * MS)  # persisted floor above the (early) start time
    assert p.offer(real(3), T0 + 350 * MS) == "replay"


def test_writes_are_bounded_and_atomic(tmp_path: Path) -> None:
    path = replay_path(tmp_path, UAS)
    store = ReplayFile(path, min_interval_s=1.0)
    p = planner()
    for k in range(100):  # 10 s of commands at 10 Hz
        assert p.offer(real(k), T0 + k * 100 * MS) is None
        store.save_if_due(snapshot(p), k * 0.1)
    assert 9 <= store.writes <= 11
    assert sorted(q.name for q in tmp_path.iterdir()) == [path.name]  # no temporary left
    state = load_state(path)
    assert state is not None and state.last_seqs["b1"] >= SEQ0 + 89


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"{not json", "malformed|JSON"),
        (b'{"version": 1, "last_seqs": {"b1": -3}, "last_t_ns": 0}', "last_seqs"),
        (b'{"version": 2}', "version"),
        (b'{"version": 1, "evil": true}', "evil"),
        (b" " * (MAX_FILE_BYTES + 1), "larger than"),
    ],
)
def test_a_bad_state_file_is_an_error_naming_it(tmp_path: Path, content: bytes, match: str) -> None:
    path = replay_path(tmp_path, UAS)
    path.write_bytes(content)
    with pytest.raises(ReplayStateError, match=match) as error:
        load_state(path)
    assert str(path) in str(error.value)


class _Runtime:
    def __init__(self) -> None:
        self.counters: Counter[str] = Counter()

    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] += n


def test_the_agent_starts_on_a_corrupt_state_file_with_the_floor_and_counts_it(
    tmp_path: Path,
) -> None:
    config = AgentConfig(
        fleet="f", uas=UAS, autopilot="udpout:127.0.0.1:9", state_dir=str(tmp_path)
    )
    replay_path(tmp_path, UAS).write_bytes(b"\x00garbage")
    agent = Agent(config)
    rt = _Runtime()
    p = planner()
    agent.restore_replay(rt, p)  # type: ignore[arg-type]
    assert rt.counters["replay_state_errors"] == 1
    before_ns = agent.started_ns - 100 * MS  # issued before this run started
    old = command(before_ns // MS, before_ns)
    assert p.offer(old, agent.started_ns) == "replay"
    agent.save_replay(rt, p, None)  # type: ignore[arg-type]
    assert load_state(replay_path(tmp_path, UAS)) == ReplayState()


def test_the_remembered_brains_are_bounded() -> None:
    p = planner()
    for k in range(MAX_BRAINS + 10):
        cmd = command(SEQ0 + k, T0 + k * MS, brain_id=f"b{k}")
        assert p.offer(cmd, T0 + k * MS) is None
    assert len(p.last_seqs) == MAX_BRAINS
    assert f"b{MAX_BRAINS + 9}" in p.last_seqs and "b0" not in p.last_seqs
