"""The contour the dashboard draws, estimated live from the followed rate's measurements. Pure.

The same estimator as the mission products (`shared.mapping.rate_map`: binned kernel map,
local-linear log-rate regression, marching squares), so the line the operator watches during
the mission is the one `contour.geojson` will hold at the end. The server runs it every few
seconds in a worker thread on a copy of the measurements (O(cells), a few ms).
"""

from __future__ import annotations

from collections.abc import Iterable

from shared.mapping.rate_map import MapOptions, contour_enu, rate_map, samples
from shared.messages import FusedMeasurement

MIN_MEASUREMENTS = 20
"""Fewer usable windows than this make no map worth drawing."""


def estimate_contour(
    measurements: Iterable[FusedMeasurement],
    roi: str,
    level_cps: float,
    kind: str = "czt",
    options: MapOptions | None = None,
) -> list[list[tuple[float, float]]]:
    """Polylines (east, north m) of the `level_cps` contour of the estimated map; [] if none."""
    if not level_cps > 0.0:
        return []
    data = samples(measurements, roi, kind)
    if len(data) < MIN_MEASUREMENTS:
        return []
    lines = contour_enu(rate_map(data, options), level_cps)
    return [[(round(float(e), 2), round(float(n), 2)) for e, n in line] for line in lines]
