"""One `sources_estimated` entry of metrics.json: the same definition for every product.

Why one function: the fast simulator's and the mesh demo's metrics.json, the ground station's
`sources.geojson` and its live `SourceEstimates` are scored against the same truth by the
same readers; a key spelled or scaled differently in one of them would be a silent bug.
"""

from __future__ import annotations

import math
from typing import Any

from shared.localization.estimate import SourceEstimate


def finite_or_none(x: float | None) -> float | None:
    """JSON has no infinity: an unbounded semi-axis or uncertainty is `null`."""
    return float(x) if x is not None and math.isfinite(x) else None


def source_entry(
    source: SourceEstimate,
    *,
    channel: str,
    nuclide: str | None,
    to_gross: float = 1.0,
    activity_MBq: float | None = None,
    dose_uSv_h_at_1m: float | None = None,
) -> dict[str, Any]:
    """The entry of one estimated source (docs/localization.md, "API").

    `to_gross` converts the channel's strength (e.g. a photopeak channel's counts/s at 1 m) to
    the CZT gross rate at 1 m that `strength_cps_at_1m` is stated in; 1 for the gross channel.
    `nuclide` is None for a gross-channel estimate.
    """
    ellipse = source.ellipse_95
    return {
        "east_m": float(source.east_m),
        "north_m": float(source.north_m),
        "strength_cps_at_1m": float(source.strength_cps_at_1m * to_gross),
        "ellipse_95": {
            "major_m": finite_or_none(ellipse.major_m),
            "minor_m": finite_or_none(ellipse.minor_m),
            "angle_deg": float(ellipse.angle_deg),
        },
        "nuclide": nuclide,
        "channel": channel,
        "strength_unc": finite_or_none(source.strength_unc_cps * to_gross),
        "channel_strength_cps_at_1m": float(source.strength_cps_at_1m),
        "significance": finite_or_none(source.significance),
        "open": bool(source.open),
        "flags": list(source.flags),
        "activity_MBq": finite_or_none(activity_MBq),
        "dose_uSv_h_at_1m": finite_or_none(dose_uSv_h_at_1m),
    }
