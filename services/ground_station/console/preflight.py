"""The go / no-go interface that starting a mission checks, per drone.

A `PreflightSource` answers, for the drones that are up, one `DroneVerdict` each: `go`, `warn`,
`no-go`, or `unknown` when no checks are available for it. Starting is refused while any drone
is `no-go` or `unknown`, unless the operator overrides with a typed reason (recorded with the
start). `NoPreflight` is the source used until the drones answer preflight queries: every drone
is `unknown`, so every start needs an override — the console never claims a check it did not
make.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

Verdict = Literal["go", "warn", "no-go", "unknown"]
BLOCKING: tuple[Verdict, ...] = ("no-go", "unknown")


@dataclass(frozen=True)
class DroneVerdict:
    uas_id: str
    verdict: Verdict
    reasons: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, object]:
        return {"uas_id": self.uas_id, "verdict": self.verdict, "reasons": list(self.reasons)}


class PreflightSource(Protocol):
    def verdicts(self, uas_ids: Sequence[str], now_ns: int) -> dict[str, DroneVerdict]:
        """One verdict per drone in `uas_ids`."""
        ...


class NoPreflight:
    """No preflight checks exist for these drones: each is `unknown`."""

    REASON = "no preflight checks available"

    def verdicts(self, uas_ids: Sequence[str], now_ns: int) -> dict[str, DroneVerdict]:
        return {u: DroneVerdict(u, "unknown", (self.REASON,)) for u in uas_ids}


def blockers(verdicts: Mapping[str, DroneVerdict]) -> list[DroneVerdict]:
    """The drones that stop a start without an override (no-go or unknown), by id."""
    return [v for _, v in sorted(verdicts.items()) if v.verdict in BLOCKING]
