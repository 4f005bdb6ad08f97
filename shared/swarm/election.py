"""Which brain replica is active: a leader election over Zenoh liveliness tokens.

Every replica declares a *candidate* token `rs/{f}/swarm/candidate/{id}` and watches the
candidate and *leader* tokens of the fleet; the active replica also holds
`rs/{f}/swarm/leader/{id}`. The rule, evaluated by every replica on every tick:

- a replica decides nothing until it has *settled* (`settle_s` after it declared its
  candidacy and began to watch): by then the liveliness history has shown it every token that
  exists, so a replica starting next to a running leader never mistakes itself for the only one;
- a standby takes over when no other replica has held a leader token for `takeover_grace_s`
  and its id is the lowest among the live candidates (so two standbys never both take over).
  The grace is for a mesh outage: when the ground router restarts, the leader's token and the
  members' tokens vanish together but reach a replica on separate subscriber threads, the
  leader's possibly first; within the grace the members' are gone too and the brain holds the
  election (`hold`) instead of taking over from a leader that is only out of sight;
- an active replica steps down when another leader token with a lower id exists (only a race
  of simultaneous starts can produce that; the lower id wins deterministically);
- a leader is never pre-empted otherwise: a replica that restarts with a lower id stays
  standby while another one leads, so a restart does not interrupt the commands.

Liveliness tokens vanish when their session ends — at once for a killed process (its TCP
connection closes), within the Zenoh lease for a frozen one — so the standby takes over one
tick after the grace once the leader's token goes. Pure: tokens and time come in as arguments.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from shared import keys

TokenKind = Literal["candidate", "leader"]


candidate_key = keys.swarm_candidate
leader_key = keys.swarm_leader


def parse_token(fleet: str, key: str) -> tuple[TokenKind, str] | None:
    """(kind, brain id) of a candidate or leader token of `fleet`; None for any other key."""
    try:
        parsed = keys.parse_key(key)
    except keys.UnknownKeyError:
        return None
    if parsed.fleet != fleet or parsed.kind not in ("swarm_candidate", "swarm_leader"):
        return None
    kind: TokenKind = "candidate" if parsed.kind == "swarm_candidate" else "leader"
    return kind, parsed.service


@dataclass
class LeaderElection:
    """One replica's view of the election (see the module docstring for the rule)."""

    my_id: str
    settle_s: float = 1.0
    takeover_grace_s: float = 0.3
    started_s: float | None = None
    vacant_since_s: float | None = None
    """Since when no other replica's leader token is in sight (None: one is)."""
    candidates: set[str] = field(default_factory=set)
    leaders: set[str] = field(default_factory=set)
    active: bool = False
    changes: int = 0

    def start(self, now_s: float) -> None:
        """Candidacy declared and tokens watched from `now_s` on."""
        self.started_s = now_s
        self.vacant_since_s = now_s

    def hold(self) -> None:
        """Decide nothing until `start` again: keep the current role (the mesh is out of sight)."""
        self.started_s = None

    def on_token(self, kind: TokenKind, brain_id: str, alive: bool) -> None:
        """A candidate or leader token appeared or vanished (our own ones included)."""
        held = self.candidates if kind == "candidate" else self.leaders
        (held.add if alive else held.discard)(brain_id)

    def other_leaders(self) -> set[str]:
        return self.leaders - {self.my_id}

    def decide(self, now_s: float) -> bool:
        """Whether this replica is active now; updates `active` (and counts `changes`)."""
        if self.started_s is None or now_s - self.started_s < self.settle_s:
            return self.active
        others = self.other_leaders()
        if others:
            self.vacant_since_s = None
        elif self.vacant_since_s is None:
            self.vacant_since_s = now_s
        if self.active:
            want = not any(other < self.my_id for other in others)
        else:
            live = self.candidates | {self.my_id}
            vacant_s = 0.0 if self.vacant_since_s is None else now_s - self.vacant_since_s
            want = not others and vacant_s >= self.takeover_grace_s and self.my_id == min(live)
        if want != self.active:
            self.active = want
            self.changes += 1
        return self.active

    def leader(self) -> str | None:
        """Who leads, as far as this replica knows (itself, the lowest other leader, or None)."""
        if self.active:
            return self.my_id
        others = self.other_leaders()
        return min(others) if others else None
