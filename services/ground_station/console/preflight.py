"""The go / no-go interface that starting a mission checks, per drone.

A `PreflightSource` answers, for the drones that are up, one `DroneVerdict` each: `go`, `warn`,
`no-go`, or `unknown` when no checks are available for it. Starting is refused while any drone
is `no-go` or `unknown`, unless the operator overrides with a typed reason (recorded with the
start). `NoPreflight` is the source where nothing asks the drones: every drone is `unknown`, so
every start needs an override; the console never claims a check it did not make.
`MeshPreflight` (`preflight_poll.py`) asks them: `verdict_of` turns a drone's `Preflight` answer
into its verdict, and an answer that is missing or too old into `unknown`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol

from shared.messages import Preflight

Verdict = Literal["go", "warn", "no-go", "unknown"]
BLOCKING: tuple[Verdict, ...] = ("no-go", "unknown")


@dataclass(frozen=True)
class DroneVerdict:
    uas_id: str
    verdict: Verdict
    reasons: tuple[str, ...] = ()
    checks: tuple[dict[str, Any], ...] = ()
    """Every check of the drone's answer: {"name", "verdict", "reason"} (the board's detail)."""

    def as_dict(self) -> dict[str, object]:
        return {
            "uas_id": self.uas_id,
            "verdict": self.verdict,
            "reasons": list(self.reasons),
            "checks": list(self.checks),
        }


class PreflightSource(Protocol):
    def verdicts(self, uas_ids: Sequence[str], now_ns: int) -> dict[str, DroneVerdict]:
        """One verdict per drone in `uas_ids`."""
        ...


class NoPreflight:
    """No preflight checks exist for these drones: each is `unknown`."""

    REASON = "no preflight checks available"

    def verdicts(self, uas_ids: Sequence[str], now_ns: int) -> dict[str, DroneVerdict]:
        return {u: DroneVerdict(u, "unknown", (self.REASON,)) for u in uas_ids}


def verdict_of(
    uas_id: str, answer: tuple[Preflight, int] | None, now_ns: int, max_age_ns: int
) -> DroneVerdict:
    """A drone's verdict from its last answer `(Preflight, received_ns)`: the answer's, with the
    reasons of every check that is not go; `unknown` without an answer or with a stale one."""
    if answer is None:
        return DroneVerdict(uas_id, "unknown", ("no preflight answer from the drone",))
    preflight, received_ns = answer
    age_s = (now_ns - received_ns) * 1e-9
    if now_ns - received_ns > max_age_ns:
        return DroneVerdict(uas_id, "unknown", (f"last preflight answer {age_s:.0f} s old",))
    reasons = tuple(f"{c.name}: {c.reason}" for c in preflight.checks if c.verdict != "go")
    checks = tuple(
        {"name": c.name, "verdict": c.verdict, "reason": c.reason} for c in preflight.checks
    )
    return DroneVerdict(uas_id, preflight.verdict, reasons, checks)


def blockers(verdicts: Mapping[str, DroneVerdict]) -> list[DroneVerdict]:
    """The drones that stop a start without an override (no-go or unknown), by id."""
    return [v for _, v in sorted(verdicts.items()) if v.verdict in BLOCKING]
