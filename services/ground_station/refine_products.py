"""The refinement in the mission products: its legs from the recorded mission revisions, and
where the main mission ends (its scores must not count the orbits).

Pure: revisions in, numbers out. Made from the recording, not from the refiner's memory, so a
restarted station (or an operator's legs without an automatic pass) reports the same.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from shared.messages import Mission


def _target(mission: Mission) -> tuple[float, float, float, str] | None:
    if mission.mode != "refine":
        return None
    return (mission.refine_east_m, mission.refine_north_m, mission.refine_radius_m,
            mission.refine_channel)  # fmt: skip


def in_order(revisions: Sequence[Mission]) -> list[Mission]:
    """The revisions by time, each once (the station may hold the last one twice)."""
    unique = {(m.t_ns, m.seq): m for m in revisions}
    return [unique[k] for k in sorted(unique)]


def main_mission_end_ns(revisions: Sequence[Mission]) -> int | None:
    """When the first refine leg was put (None: no refinement)."""
    return next((m.t_ns for m in in_order(revisions) if m.mode == "refine"), None)


def refine_entry(
    revisions: Sequence[Mission], end_ns: int, t0_ns: int | None = None
) -> dict[str, Any] | None:
    """metrics.json's `refine` (the keys of `radswarm sim run`'s, plus who put each leg and
    how long it flew): `t_start_s`, the seconds spent in mode refine and the legs; None when
    no leg was flown.

    A leg runs from its revision until the next revision that changes the target or the mode
    (a recall's revision keeps it); the last one until `end_ns` (the recording's end). Times
    are seconds from `t0_ns` (the track's epoch) when given."""
    ordered = in_order(revisions)
    legs: list[dict[str, Any]] = []
    open_leg: tuple[tuple[float, float, float, str], Mission] | None = None

    def close(until_ns: int) -> None:
        assert open_leg is not None
        (east, north, radius, channel), start = open_leg
        base = t0_ns if t0_ns is not None else ordered[0].t_ns
        legs.append({
            "east_m": east, "north_m": north, "radius_m": radius, "channel": channel or "gross",
            "issued_by": start.issued_by, "t_s": (start.t_ns - base) / 1e9,
            "duration_s": max(0, until_ns - start.t_ns) / 1e9,
        })  # fmt: skip

    for mission in ordered:
        target = _target(mission)
        if open_leg is not None and target == open_leg[0]:
            continue
        if open_leg is not None:
            close(mission.t_ns)
        open_leg = (target, mission) if target is not None else None
    if open_leg is not None:
        close(max(end_ns, open_leg[1].t_ns))
    if not legs:
        return None
    seconds = sum(leg["duration_s"] for leg in legs)
    return {"t_start_s": legs[0]["t_s"], "seconds": seconds, "legs": legs}
