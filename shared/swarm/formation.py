"""Formation slots: N members evenly on a circle about the virtual centre, spinning.

When a member is lost or added the survivors are re-spaced evenly; the new order follows the
members' current angles around the centre and the new angular offset is the circular mean of
their displacements, so the re-spacing moves every member as little as possible (no crossing).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from shared.swarm.types import Slot


class Formation:
    """Slot assignment for a changing set of members."""

    def __init__(self) -> None:
        self.order: tuple[str, ...] = ()
        self.offset_rad = 0.0  # angle of slot 0 relative to the spin phase

    def update_members(
        self,
        members: Sequence[str],
        positions_m: Mapping[str, tuple[float, float]],
        center_m: tuple[float, float],
        spin_phase_rad: float,
    ) -> bool:
        """Re-space when the member set changed; returns True if it did."""
        if set(members) == set(self.order):
            return False
        n = len(members)
        if n == 0:
            self.order = ()
            return True
        angles = {
            u: math.atan2(positions_m[u][1] - center_m[1], positions_m[u][0] - center_m[0])
            for u in members
        }
        order = sorted(members, key=lambda u: (angles[u], u))
        sx = sy = 0.0
        for k, u in enumerate(order):
            d = angles[u] - spin_phase_rad - 2 * math.pi * k / n
            sx += math.cos(d)
            sy += math.sin(d)
        self.order = tuple(order)
        self.offset_rad = math.atan2(sy, sx) if (sx or sy) else 0.0
        return True

    def slots(
        self,
        center_m: tuple[float, float],
        velocity_mps: tuple[float, float],
        radius_m: float,
        spin_phase_rad: float,
        spin_rate_radps: float,
    ) -> tuple[Slot, ...]:
        """Slot positions and their velocities (centre velocity + ω × r)."""
        n = len(self.order)
        out = []
        for k, u in enumerate(self.order):
            a = spin_phase_rad + self.offset_rad + 2 * math.pi * k / n
            ox, oy = radius_m * math.cos(a), radius_m * math.sin(a)
            out.append(
                Slot(
                    uas_id=u,
                    east_m=center_m[0] + ox,
                    north_m=center_m[1] + oy,
                    vel_east_mps=velocity_mps[0] - spin_rate_radps * oy,
                    vel_north_mps=velocity_mps[1] + spin_rate_radps * ox,
                )
            )
        return tuple(out)
