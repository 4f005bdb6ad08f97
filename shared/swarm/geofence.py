"""A rectangular geofence that the commanded centre and every slot stay inside.

Why clamp the centre to a shrunken box: slots lie on a circle of radius r about the centre, so
keeping the centre at least r + margin inside the fence keeps every slot inside whatever the
spin phase. The velocity component pointing out of the fence at its edge is removed, so the
next commanded position cannot leave either.
"""

from __future__ import annotations


class Geofence:
    """Axis-aligned box [min_m, max_m] in local ENU metres."""

    def __init__(self, min_m: tuple[float, float], max_m: tuple[float, float]):
        if not (min_m[0] < max_m[0] and min_m[1] < max_m[1]):
            raise ValueError(f"geofence min {min_m} must be below max {max_m} on both axes")
        self.min_m = (float(min_m[0]), float(min_m[1]))
        self.max_m = (float(max_m[0]), float(max_m[1]))

    def center_bounds(self, radius_m: float, margin_m: float) -> tuple[float, float, float, float]:
        """(x_lo, x_hi, y_lo, y_hi) for the centre; collapses to the middle if too small."""
        inset = radius_m + margin_m
        bounds = []
        for lo, hi in ((self.min_m[0], self.max_m[0]), (self.min_m[1], self.max_m[1])):
            if hi - lo <= 2 * inset:
                mid = 0.5 * (lo + hi)
                bounds += [mid, mid]
            else:
                bounds += [lo + inset, hi - inset]
        return bounds[0], bounds[1], bounds[2], bounds[3]

    def clamp(
        self,
        center_m: tuple[float, float],
        velocity_mps: tuple[float, float],
        radius_m: float,
        margin_m: float = 0.5,
    ) -> tuple[tuple[float, float], tuple[float, float], bool]:
        """Clamp the centre into the shrunken box and cancel outward velocity at its edges."""
        x_lo, x_hi, y_lo, y_hi = self.center_bounds(radius_m, margin_m)
        x, y = center_m
        vx, vy = velocity_mps
        cx = min(x_hi, max(x_lo, x))
        cy = min(y_hi, max(y_lo, y))
        if (cx <= x_lo and vx < 0) or (cx >= x_hi and vx > 0):
            vx = 0.0
        if (cy <= y_lo and vy < 0) or (cy >= y_hi and vy > 0):
            vy = 0.0
        touched = cx != x or cy != y or (vx, vy) != velocity_mps
        return (cx, cy), (vx, vy), touched

    def contains(self, x_m: float, y_m: float) -> bool:
        return self.min_m[0] <= x_m <= self.max_m[0] and self.min_m[1] <= y_m <= self.max_m[1]
