"""Exact WGS-84 conversions: geodetic ↔ ECEF ↔ local ENU about a datum, vectorized with numpy.

Why our own ~60 lines instead of pymap3d: the formulas are short and closed-form (ECEF→geodetic
uses Heikkinen's exact solution, no iteration), numpy broadcasting makes them vectorized for free,
and the fusion hot path converts one point per fix, where pymap3d's per-call overhead and its
generic ellipsoid/deg handling buy nothing. The tests check them against closed-form known values.

Conventions: latitudes/longitudes in degrees, heights above the WGS-84 ellipsoid in metres (not
MSL), ENU = east, north, up in metres in the tangent plane at the datum. Inputs may be scalars or
arrays of any broadcastable shape; outputs are float64 arrays (0-d for scalars).

The `*_xyz` functions and methods are the same formulas for one point in plain floats (the
`math` module, no arrays): numpy's fixed cost per call is ~30 µs on a 3-vector, which made the
conversion the largest single cost of a 20 Hz fix stream; these take 1–3 µs and agree with the
array versions to rounding (≪ 1 µm). `RigidEnuMap` is the exact map between two datums' ENU
frames (both are Cartesian and tied to ECEF, so it is a rotation plus an offset), in floats.
"""

from __future__ import annotations

import math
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


def geodetic_to_ecef_xyz(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, ...]:
    """`geodetic_to_ecef` for one point, in floats: (x, y, z) metres."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sin_lat, cos_lat = math.sin(lat), math.cos(lat)
    n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sin_lat**2)
    return (
        (n + alt_m) * cos_lat * math.cos(lon),
        (n + alt_m) * cos_lat * math.sin(lon),
        (n * (1.0 - WGS84_E2) + alt_m) * sin_lat,
    )


def ecef_to_geodetic_xyz(x: float, y: float, z: float) -> tuple[float, float, float]:
    """`ecef_to_geodetic` (Heikkinen's closed form) for one point, in floats."""
    a, b, e2 = WGS84_A_M, WGS84_B_M, WGS84_E2
    p = math.hypot(x, y)
    f_ = 54.0 * b**2 * z**2
    g = p**2 + (1.0 - e2) * z**2 - e2 * (a**2 - b**2)
    c = e2**2 * f_ * p**2 / g**3
    s = math.cbrt(1.0 + c + math.sqrt(c**2 + 2.0 * c))
    k = s + 1.0 + 1.0 / s
    pp = f_ / (3.0 * k**2 * g**2)
    q = math.sqrt(1.0 + 2.0 * e2**2 * pp)
    under = a**2 / 2.0 * (1.0 + 1.0 / q) - pp * (1.0 - e2) * z**2 / (q * (1.0 + q)) - pp * p**2 / 2
    r0 = -(pp * e2 * p) / (1.0 + q) + math.sqrt(max(under, 0.0))
    u = math.sqrt((p - e2 * r0) ** 2 + z**2)
    v = math.sqrt((p - e2 * r0) ** 2 + (1.0 - e2) * z**2)
    z0 = b**2 * z / (a * v)
    alt = u * (1.0 - b**2 / (a * v))
    return math.degrees(math.atan2(z + WGS84_EP2 * z0, p)), math.degrees(math.atan2(y, x)), alt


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
    _origin_xyz: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _rot_rows: tuple[tuple[float, ...], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (-90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"datum ({self.lat_deg}, {self.lon_deg}) is not a WGS-84 lat/lon")
        if not np.isfinite(self.alt_m):
            raise ValueError(f"datum height {self.alt_m} is not finite")
        object.__setattr__(
            self, "_origin_ecef", geodetic_to_ecef(self.lat_deg, self.lon_deg, self.alt_m)
        )
        object.__setattr__(self, "_rot", _enu_rotation(self.lat_deg, self.lon_deg))
        object.__setattr__(self, "_origin_xyz", tuple(self._origin_ecef.tolist()))
        object.__setattr__(self, "_rot_rows", tuple(tuple(r) for r in self._rot.tolist()))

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

    def to_enu_xyz(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, ...]:
        """`to_enu` for one point, in floats: (east, north, up) metres."""
        x, y, z = geodetic_to_ecef_xyz(lat_deg, lon_deg, alt_m)
        ox, oy, oz = self._origin_xyz
        dx, dy, dz = x - ox, y - oy, z - oz
        (e0, e1, e2), (n0, n1, n2), (u0, u1, u2) = self._rot_rows
        return e0 * dx + e1 * dy + e2 * dz, n0 * dx + n1 * dy + n2 * dz, u0 * dx + u1 * dy + u2 * dz

    def from_enu_xyz(self, east_m: float, north_m: float, up_m: float) -> tuple[float, ...]:
        """`from_enu` for one point, in floats: (lat_deg, lon_deg, alt_m)."""
        (e0, e1, e2), (n0, n1, n2), (u0, u1, u2) = self._rot_rows
        ox, oy, oz = self._origin_xyz
        return ecef_to_geodetic_xyz(
            east_m * e0 + north_m * n0 + up_m * u0 + ox,
            east_m * e1 + north_m * n1 + up_m * u1 + oy,
            east_m * e2 + north_m * n2 + up_m * u2 + oz,
        )


class RigidEnuMap:
    """The exact map from `src`-ENU to `dst`-ENU coordinates: p_dst = R · p_src + t, in floats.

    Both frames are Cartesian and tied to ECEF, so the map is a rotation plus an offset; it is
    built once from the two datums' rotations and then costs nine multiplications a point (a
    geodetic round trip per point costs ~60 µs with numpy).
    """

    def __init__(self, src: Datum, dst: Datum) -> None:
        # p_dst = R_dst (x − o_dst) with x = R_srcᵀ p_src + o_src (the rows of `_rot` are the
        # ENU unit vectors in ECEF): R = R_dst R_srcᵀ, t = R_dst (o_src − o_dst), both exact
        # to rounding of the rotations themselves (1e-16), not of ECEF coordinates (1e-9 m)
        rot = dst._rot @ src._rot.T
        offset = dst._rot @ (src._origin_ecef - dst._origin_ecef)
        self.rows: tuple[tuple[float, ...], ...] = tuple(tuple(r) for r in rot.tolist())
        """R, row by row."""
        self.offset: tuple[float, ...] = tuple(offset.tolist())
        """t: `src`'s origin in `dst`-ENU."""

    def apply(self, e: float, n: float, u: float) -> tuple[float, float, float]:
        """A position: R · (e, n, u) + t."""
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = self.rows
        o0, o1, o2 = self.offset
        return (
            a0 * e + a1 * n + a2 * u + o0,
            b0 * e + b1 * n + b2 * u + o1,
            c0 * e + c1 * n + c2 * u + o2,
        )

    def rotate(self, e: float, n: float, u: float) -> tuple[float, float, float]:
        """A vector (a velocity): R · (e, n, u)."""
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = self.rows
        return a0 * e + a1 * n + a2 * u, b0 * e + b1 * n + b2 * u, c0 * e + c1 * n + c2 * u
