"""Exact WGS-84 conversions: geodetic ↔ ECEF ↔ local ENU about a datum, vectorized with numpy.

Why our own ~60 lines instead of pymap3d: the formulas are short and closed-form (ECEF→geodetic
uses Heikkinen's exact solution, no iteration), numpy broadcasting makes them vectorized for free,
and the fusion hot path converts one point per fix, where pymap3d's per-call overhead and its
generic ellipsoid/deg handling buy nothing. The tests check them against closed-form known values.

Conventions: latitudes/longitudes in degrees, heights above the WGS-84 ellipsoid in metres (not
MSL), ENU = east, north, up in metres in the tangent plane at the datum. Inputs may be scalars or
arrays of any broadcastable shape; outputs are float64 arrays (0-d for scalars).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

WGS84_A_M = 6_378_137.0
"""Semi-major axis."""
WGS84_F = 1.0 / 298.257_223_563
"""Flattening."""
WGS84_B_M = WGS84_A_M * (1.0 - WGS84_F)
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
"""First eccentricity squared."""
WGS84_EP2 = WGS84_E2 / (1.0 - WGS84_E2)
"""Second eccentricity squared."""

Array = NDArray[np.float64]


def geodetic_to_ecef(lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike) -> Array:
    """WGS-84 geodetic → ECEF metres, shape (..., 3)."""
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    lon = np.radians(np.asarray(lon_deg, dtype=np.float64))
    h = np.asarray(alt_m, dtype=np.float64)
    sin_lat = np.sin(lat)
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * sin_lat**2)
    x = (n + h) * np.cos(lat) * np.cos(lon)
    y = (n + h) * np.cos(lat) * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + h) * sin_lat
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(ecef_m: ArrayLike) -> tuple[Array, Array, Array]:
    """ECEF metres (..., 3) → (lat_deg, lon_deg, alt_m), Heikkinen's closed form (exact to µm).

    Reference: M. Heikkinen, "Geschlossene Formeln zur Berechnung räumlicher geodätischer
    Koordinaten aus rechtwinkligen Koordinaten", Z. Vermess. 107 (1982) 207–211.
    """
    xyz = np.asarray(ecef_m, dtype=np.float64)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    a, b, e2 = WGS84_A_M, WGS84_B_M, WGS84_E2
    p = np.hypot(x, y)
    f_ = 54.0 * b**2 * z**2
    g = p**2 + (1.0 - e2) * z**2 - e2 * (a**2 - b**2)
    c = e2**2 * f_ * p**2 / g**3
    s = np.cbrt(1.0 + c + np.sqrt(c**2 + 2.0 * c))
    k = s + 1.0 + 1.0 / s
    pp = f_ / (3.0 * k**2 * g**2)
    q = np.sqrt(1.0 + 2.0 * e2**2 * pp)
    under = a**2 / 2.0 * (1.0 + 1.0 / q) - pp * (1.0 - e2) * z**2 / (q * (1.0 + q)) - pp * p**2 / 2
    r0 = -(pp * e2 * p) / (1.0 + q) + np.sqrt(np.maximum(under, 0.0))
    u = np.sqrt((p - e2 * r0) ** 2 + z**2)
    v = np.sqrt((p - e2 * r0) ** 2 + (1.0 - e2) * z**2)
    z0 = b**2 * z / (a * v)
    alt = u * (1.0 - b**2 / (a * v))
    lat = np.arctan2(z + WGS84_EP2 * z0, p)
    lon = np.arctan2(y, x)
    return np.degrees(lat), np.degrees(lon), alt


def _enu_rotation(lat_deg: float, lon_deg: float) -> Array:
    """Rows are the east, north, up unit vectors at (lat, lon) in ECEF."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array(
        [
            [-so, co, 0.0],
            [-sl * co, -sl * so, cl],
            [cl * co, cl * so, sl],
        ]
    )


@dataclass(frozen=True)
class Datum:
    """The fleet's local ENU origin: a WGS-84 point (ellipsoidal height) and its tangent plane."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    _origin_ecef: Array = field(init=False, repr=False, compare=False)
    _rot: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (-90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"datum ({self.lat_deg}, {self.lon_deg}) is not a WGS-84 lat/lon")
        if not np.isfinite(self.alt_m):
            raise ValueError(f"datum height {self.alt_m} is not finite")
        object.__setattr__(
            self, "_origin_ecef", geodetic_to_ecef(self.lat_deg, self.lon_deg, self.alt_m)
        )
        object.__setattr__(self, "_rot", _enu_rotation(self.lat_deg, self.lon_deg))

    def ecef_to_enu(self, ecef_m: ArrayLike) -> Array:
        """ECEF (..., 3) → ENU (..., 3) about this datum."""
        return (np.asarray(ecef_m, dtype=np.float64) - self._origin_ecef) @ self._rot.T

    def enu_to_ecef(self, enu_m: ArrayLike) -> Array:
        """ENU (..., 3) about this datum → ECEF (..., 3)."""
        return np.asarray(enu_m, dtype=np.float64) @ self._rot + self._origin_ecef

    def to_enu(self, lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike) -> Array:
        """Geodetic → ENU (..., 3)."""
        return self.ecef_to_enu(geodetic_to_ecef(lat_deg, lon_deg, alt_m))

    def from_enu(self, enu_m: ArrayLike) -> tuple[Array, Array, Array]:
        """ENU (..., 3) → (lat_deg, lon_deg, alt_m)."""
        return ecef_to_geodetic(self.enu_to_ecef(enu_m))
